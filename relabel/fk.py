"""Forward kinematics for joint-space datasets: joint positions + an MJCF -> wrist orientation and position.

MuJoCo is imported only here and only when a profile has an ``fk`` section. The loop over frames calls
``mj_kinematics`` once per frame (a few microseconds each); it is the one non-vectorized path, used only for
datasets that store joints instead of end-effector poses.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from relabel.errors import ProfileError
from relabel.profiles import FKSpec


def forward_kinematics(joint_positions: np.ndarray, spec: FKSpec) -> tuple[np.ndarray, np.ndarray]:
    """Wrist body rotation matrices ``(N, 3, 3)`` and positions ``(N, 3)`` for joint positions ``(N, J)``.

    Raises:
        ProfileError: the MJCF cannot be loaded, the wrist body or a named joint does not exist, or the
            number of joints does not match ``spec.stop - spec.start``.
    """
    import mujoco

    path = Path(spec.mjcf)
    if not path.is_file():
        raise ProfileError(f"fk: MJCF file {path} does not exist; set fk.mjcf to the robot's MJCF")
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except Exception as exc:  # mujoco raises ValueError with the parser message
        raise ProfileError(f"fk: cannot load MJCF {path}: {exc}") from exc
    body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, spec.wrist_body)
    if body_id < 0:
        bodies = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(model.nbody)]
        raise ProfileError(f"fk: no body {spec.wrist_body!r} in {path}; bodies: {bodies}")
    q = np.asarray(joint_positions, dtype=np.float64)[:, spec.start : spec.stop]
    if spec.joints:
        addrs = []
        for name in spec.joints:
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if jid < 0:
                raise ProfileError(f"fk: no joint {name!r} in {path}")
            addrs.append(int(model.jnt_qposadr[jid]))
    else:
        scalar = [
            j
            for j in range(model.njnt)
            if model.jnt_type[j] in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)
        ]
        addrs = [int(model.jnt_qposadr[j]) for j in scalar[: q.shape[1]]]
    if len(addrs) != q.shape[1]:
        raise ProfileError(
            f"fk: {q.shape[1]} joint values per frame but {len(addrs)} joints selected in {path}; "
            "list them in fk.joints"
        )
    data = mujoco.MjData(model)
    n = q.shape[0]
    mats = np.empty((n, 3, 3))
    pos = np.empty((n, 3))
    addr = np.asarray(addrs)
    for i in range(n):
        data.qpos[addr] = q[i]
        mujoco.mj_kinematics(model, data)
        mats[i] = data.xmat[body_id].reshape(3, 3)
        pos[i] = data.xpos[body_id]
    return mats, pos
