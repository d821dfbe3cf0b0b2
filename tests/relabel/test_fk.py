"""Forward-kinematics orientation path against an analytic two-joint arm."""

from __future__ import annotations

import numpy as np
import pytest

from relabel.errors import ProfileError
from relabel.fk import forward_kinematics
from relabel.profiles import FKSpec

ARM = """<mujoco><worldbody>
  <body name="base"><joint name="yaw" type="hinge" axis="0 0 1"/><geom type="sphere" size="0.05"/>
    <body name="link" pos="0 0 0.5"><joint name="pitch" type="hinge" axis="0 1 0"/><geom type="sphere" size="0.05"/>
      <body name="hand" pos="0.3 0 0"><geom type="sphere" size="0.02"/></body>
    </body>
  </body></worldbody></mujoco>"""


def test_fk_matches_analytic_rotation(tmp_path):
    mjcf = tmp_path / "arm.xml"
    mjcf.write_text(ARM)
    q = np.array([[0.0, 0.0, 9.0], [np.pi / 2, 0.0, 9.0], [0.0, np.pi / 2, 9.0], [0.3, -0.4, 9.0]])
    mats, pos = forward_kinematics(q, FKSpec(str(mjcf), "hand", "observation.state", 0, 2, ("yaw", "pitch")))
    for (a, b, _), m, p in zip(q, mats, pos, strict=True):
        rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
        np.testing.assert_allclose(m, rz @ ry, atol=1e-9)
        np.testing.assert_allclose(p, np.array([0, 0, 0.5]) + rz @ ry @ np.array([0.3, 0, 0]), atol=1e-9)
    # top-down approach when the hand's +x points down (pitch +90 deg)
    np.testing.assert_allclose(mats[2] @ np.array([1.0, 0, 0]), [0, 0, -1], atol=1e-9)


def test_fk_errors_name_the_problem(tmp_path):
    mjcf = tmp_path / "arm.xml"
    mjcf.write_text(ARM)
    with pytest.raises(ProfileError, match="no body 'wrist'"):
        forward_kinematics(np.zeros((1, 2)), FKSpec(str(mjcf), "wrist", "s", 0, 2))
    with pytest.raises(ProfileError, match="does not exist"):
        forward_kinematics(np.zeros((1, 2)), FKSpec(str(tmp_path / "none.xml"), "hand", "s", 0, 2))
    with pytest.raises(ProfileError, match="joint values per frame"):
        forward_kinematics(np.zeros((1, 3)), FKSpec(str(mjcf), "hand", "s", 0, 3))
