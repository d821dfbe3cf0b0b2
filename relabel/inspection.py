"""``steer relabel SRC --inspect``: a dataset's features, a suggested profile, and sanity checks of it.

Suggestion: the built-in whose features fit and whose declared names match best (our sim names ``eef_quat.*``,
RT-1's ``rx, ry, rz, rw``, DROID's ``observation.state.cartesian_position`` ...), else ``robosuite-panda``-like
guesses by shape. Checks on a sample of the data (first shard), per orientation reading:

* **unit norm**: quaternions whose norm is not ~1 mean the slice is not a quaternion (axis-angle, Euler);
* **continuity**: the 99th percentile of per-frame rotation steps; large jumps mean a wrong format (e.g. Euler
  read as axis-angle) or wrong slice;
* **approach plausibility**: at detected grasps the approach vector should not point up; a wrong quaternion
  order (xyzw vs wxyz) keeps unit norm and continuity (the dot product is permutation-invariant) but turns the
  approach vectors, so the check is run for both orders and the better one is reported.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from relabel import signals
from relabel.events import gripper_state
from relabel.profiles import BUILTIN_PROFILES, OrientationSpec, Profile, check_profile_fits
from steer_common.lerobot_io import DatasetLayout, episode_bounds, read_columns

_NAME_HINTS = {
    "steer-sim": ("eef_quat.x", "gripper_qpos.left"),
    "robosuite-panda": ("robot0_eef_quat", "eef_quat"),
    "rt1-fractal": ("rx", "rw", "gripper_closed"),
    "libero": ("axis_angle", "eef_axis_angle"),
    "bridge": ("roll", "pitch", "yaw"),
}


def suggest_profile(layout: DatasetLayout) -> tuple[str | None, dict[str, int]]:
    """Best-fitting built-in profile name (``None`` if none fits) and each fitting built-in's name score."""
    scores: dict[str, int] = {}
    names = " ".join(" ".join(layout.feature_names(k) or []) for k in layout.features)
    keys = " ".join(layout.features)
    for pname, prof in BUILTIN_PROFILES.items():
        if check_profile_fits(prof, layout.features):
            continue
        s = sum(2 for h in _NAME_HINTS.get(pname, ()) if h in names or h in keys)
        if pname == "steer-sim" and "action" in layout.features:
            s += 1
        if pname == "droid" and "observation.state.cartesian_position" in layout.features:
            s += 5
        scores[pname] = s
    best = max(scores, key=lambda k: scores[k]) if scores else None
    return best, scores


def orientation_checks(raw: np.ndarray, spec: OrientationSpec, starts: np.ndarray) -> dict[str, Any]:
    """Norm and continuity statistics of one orientation reading."""
    x = np.asarray(raw[:, spec.start : spec.stop], dtype=np.float64)
    out: dict[str, Any] = {"format": spec.format, "nan_frames": int((~np.isfinite(x)).any(axis=1).sum())}
    if spec.format.startswith("quat"):
        n = np.linalg.norm(np.nan_to_num(x), axis=1)
        out["norm_min"], out["norm_max"] = float(n.min()), float(n.max())
        out["unit_norm"] = bool(np.all(np.abs(n - 1) < 0.05))
    bad = signals.orientation_problems(raw, spec)
    safe = raw.astype(np.float64, copy=True)
    if bad.any():
        safe = safe[~bad]
    if len(safe) < 2:
        out["step_deg_p99"] = None
        return out
    mats = signals.orientation_matrices(safe, spec)
    rel = np.einsum("nji,njk->nik", mats[:-1], mats[1:])
    ang = np.degrees(np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1)))
    keep = np.ones(len(ang), dtype=bool)
    if not bad.any():
        keep[starts[1:] - 1] = False  # ignore steps across episodes
    out["step_deg_p99"] = float(np.percentile(ang[keep], 99)) if keep.any() else None
    out["continuous"] = out["step_deg_p99"] is not None and out["step_deg_p99"] < 20.0
    return out


def inspect_dataset(layout: DatasetLayout, profile: Profile | None = None) -> dict[str, Any]:
    """Everything ``--inspect`` prints, as data (see the module docstring)."""
    best, scores = suggest_profile(layout)
    prof = profile or (BUILTIN_PROFILES[best] if best else None)
    report: dict[str, Any] = {
        "root": str(layout.root),
        "fps": layout.fps,
        "robot_type": layout.info.get("robot_type"),
        "total_episodes": layout.info.get("total_episodes"),
        "total_frames": layout.info.get("total_frames"),
        "features": {
            k: {
                "dtype": v.get("dtype"),
                "shape": list(v.get("shape") or []),
                "names": layout.feature_names(k),
            }
            for k, v in layout.features.items()
        },
        "suggested_profile": best,
        "fitting_profiles": scores,
        "checks": {},
    }
    if prof is None:
        report["problems"] = ["no built-in profile fits; write a YAML/JSON profile (see relabel.profiles)"]
        return report
    problems = check_profile_fits(prof, layout.features)
    report["profile"] = prof.name
    report["problems"] = problems
    if problems or prof.orientation is None:
        return report
    cols = ["episode_index"] + prof.needed_columns()
    data = read_columns(layout.data_files[0], cols)
    _, starts, stops = episode_bounds(data["episode_index"])
    raw = data[prof.orientation.feature]
    readings = [prof.orientation]
    if prof.orientation.format in ("quat_xyzw", "quat_wxyz"):
        other = "quat_wxyz" if prof.orientation.format == "quat_xyzw" else "quat_xyzw"
        readings.append(replace(prof.orientation, format=other))
    closed = signals.gripper_closedness(data[prof.gripper.feature], prof.gripper)
    state = gripper_state(closed, starts, stops, prof.gripper.close_threshold, prof.gripper.open_threshold, 3)
    d = np.zeros(state.size, dtype=np.int8)
    d[1:] = np.diff(state)
    d[starts] = 0
    grasp_idx = np.flatnonzero(d == 1)
    report["checks"]["grasps_in_sample"] = int(grasp_idx.size)
    report["checks"]["gripper_closed_fraction"] = float(state.mean()) if state.size else 0.0
    for spec in readings:
        c = orientation_checks(raw, spec, starts)
        bad = signals.orientation_problems(raw, spec)
        if grasp_idx.size and not bad[grasp_idx].any():
            mats = signals.orientation_matrices(raw[grasp_idx], replace(spec, start=spec.start))
            v = signals.approach_vectors(mats, prof.approach_axis)
            c["approach_up_fraction_at_grasps"] = float((v[:, 2] > 0.3).mean())
        report["checks"][spec.format] = c
    first = report["checks"].get(prof.orientation.format, {})
    warnings = []
    if first.get("unit_norm") is False:
        warnings.append(
            f"{prof.orientation.format} slice is not unit-norm (norms {first.get('norm_min'):.3f}..{first.get('norm_max'):.3f}): "
            "it is probably not a quaternion (axis-angle or Euler?)"
        )
    if first.get("continuous") is False:
        warnings.append(
            f"orientation jumps (p99 step {first.get('step_deg_p99'):.1f} deg): wrong format or slice?"
        )
    up = first.get("approach_up_fraction_at_grasps")
    if up is not None and up > 0.5:
        alt = [k for k in report["checks"] if k != prof.orientation.format and k.startswith("quat")]
        hint = ""
        if alt and (report["checks"][alt[0]].get("approach_up_fraction_at_grasps") or 1.0) < up:
            hint = f"; {alt[0]} looks more plausible"
        warnings.append(
            f"approach points up at {up:.0%} of grasps: wrong approach_axis or quaternion order{hint}"
        )
    if not grasp_idx.size:
        warnings.append(
            "no grasp in the first shard: check the gripper feature, open/closed values and thresholds"
        )
    report["warnings"] = warnings
    return report


def format_inspection(rep: dict[str, Any]) -> str:
    """Human-readable text of :func:`inspect_dataset`'s result."""
    lines = [
        f"dataset {rep['root']}: {rep.get('total_episodes')} episodes, {rep.get('total_frames')} frames, "
        f"{rep['fps']} fps, robot {rep.get('robot_type')}",
        "features:",
    ]
    for k, v in rep["features"].items():
        names = v["names"]
        ns = (
            ""
            if not names
            else " names=" + ",".join(map(str, names[:12])) + ("..." if len(names) > 12 else "")
        )
        lines.append(f"  {k}: {v['dtype']} {v['shape']}{ns}")
    lines.append(
        f"suggested profile: {rep.get('suggested_profile')} (fitting: {rep.get('fitting_profiles')})"
    )
    for p in rep.get("problems", []):
        lines.append(f"  PROBLEM: {p}")
    for k, v in rep.get("checks", {}).items():
        lines.append(f"  check {k}: {v}")
    for w in rep.get("warnings", []):
        lines.append(f"  WARNING: {w}")
    if not rep.get("problems") and not rep.get("warnings"):
        lines.append("  all checks passed")
    return "\n".join(lines)
