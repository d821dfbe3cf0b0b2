"""Instruction embeddings and the side code (:mod:`steer.policies.steer_policy.embeddings`)."""

from __future__ import annotations

import numpy as np


def test_side_code_separates_left_from_right_and_leaves_other_instructions_alone():
    """Two instructions with the same embedding (as MiniLM nearly gives "left" and "right") end
    ``2 * side_code`` apart, along a fixed direction; other texts and a code of 0 leave them as they were."""
    from steer.policies.steer_policy.embeddings import code_sides, side_direction

    texts = [
        "grasp the pink cup from the left side",
        "grasp the pink cup from the right side",
        "grasp the pink cup from the side",
        "lift the pink cup",
    ]
    emb = np.tile(np.linspace(-1, 1, 384, dtype=np.float32), (4, 1))
    coded = code_sides(texts, emb, 0.75)
    assert np.allclose(coded[0] - coded[1], 1.5 * side_direction(), atol=1e-6)
    assert np.array_equal(coded[2:], emb[2:]) and np.array_equal(code_sides(texts, emb, 0.0), emb)
    assert (
        np.array_equal(side_direction(), side_direction())
        and abs(np.linalg.norm(side_direction()) - 1) < 1e-6
    )
    assert coded is not emb and np.array_equal(emb[0], emb[1])  # the input is not modified
