"""``walk_forward`` on the quadruped with the shipped ROAM behaviors."""

from __future__ import annotations

import numpy as np
import pytest

from skills_api import LocomotionError, LocomotionSkill


def test_bad_locomotion_input_is_named():
    with pytest.raises(LocomotionError, match="valid: stiffness, friction"):
        LocomotionSkill("ice")
    skill = LocomotionSkill("friction")
    with pytest.raises(LocomotionError, match="positive"):
        skill.walk_forward(0)
    with pytest.raises(LocomotionError, match="max_steps"):
        skill.walk_forward(1.0, max_steps=0)


def test_walk_forward_selects_behaviors_and_moves():
    skill = LocomotionSkill("friction", online_finetune=False)
    values = skill.values(seed=0)
    assert len(values) >= 2 and all(np.isfinite(v) for v in values.values())
    res = skill.walk_forward(0.3, seed=0, max_steps=150)
    names = res.behaviors
    assert list(values) == names
    assert res.steps == len(res.chosen) == len(res.probabilities) <= 150
    assert all(0 <= c < len(names) for c in res.chosen)
    np.testing.assert_allclose(np.sum(res.probabilities, axis=1), 1.0, atol=1e-3)
    # the shipped walking behaviors cover ~0.4 m/s: 0.3 m within 150 steps (7.5 s) unless something broke
    assert res.reached and res.distance >= 0.3, res.to_dict() | {"probabilities": "..."}
