"""The reference segmentation, one episode and one held window at a time: the oracle the tests compare
:func:`relabel.events.segment_episodes` and :func:`relabel.events.detect_reorientations` against.

Written for reading, not speed: every rule of :mod:`relabel.events` is a plain loop over one episode's frames.
"""

from __future__ import annotations

import math

import numpy as np

from relabel import templates
from relabel.anchors import ANCHOR_KEYS, LabelMap
from relabel.events import EpisodeLabels, EventConfig, GraspInfo, Segment


def _runs(codes: np.ndarray, min_len: int) -> list[list[int]]:
    """``[code, start, stop]`` runs of ``codes``, short interior runs merged into their predecessor."""
    if codes.size == 0:
        return []
    cut = np.flatnonzero(codes[1:] != codes[:-1]) + 1
    st = np.concatenate(([0], cut))
    sp = np.append(cut, codes.size)
    return _merge_runs([[int(codes[a]), int(a), int(b)] for a, b in zip(st, sp, strict=True)], min_len)


def _merge_runs(runs: list[list[int]], min_len: int) -> list[list[int]]:
    """The merging part of :func:`_runs`, on raw ``[code, start, stop]`` runs (modified in place)."""
    merged: list[list[int]] = []
    for r in runs:
        if merged and (r[2] - r[1] < min_len or merged[-1][0] == r[0]):
            merged[-1][2] = r[2]
        else:
            merged.append(r)
    # a short first run is merged forward
    if len(merged) > 1 and merged[0][2] - merged[0][1] < min_len:
        merged[1][1] = merged[0][1]
        merged.pop(0)
    # merging can make neighbours equal again
    out: list[list[int]] = []
    for r in merged:
        if out and out[-1][0] == r[0]:
            out[-1][2] = r[2]
        else:
            out.append(r)
    return out


def _mean_unit(block: np.ndarray) -> tuple[np.ndarray, float]:
    """Unit mean direction of ``(k, 3)`` approach vectors and its downward elevation in degrees."""
    m = block.mean(axis=0)
    x, y, z = m.tolist()
    n = math.sqrt(x * x + y * y + z * z)
    if n > 1e-12:
        m = m / n
        z /= n
    return m, math.degrees(math.asin(min(1.0, max(-1.0, -z))))


def reference_reorientations(
    approach: np.ndarray, codes: np.ndarray, fps: float, cfg: EventConfig
) -> list[tuple[int, int, str]]:
    """Reorientations ``(start, end, direction)`` within one held window (frames relative to the window);
    ``codes``: the grasp-mode code of every frame of the window."""
    n = approach.shape[0]
    if n < 2:
        return []
    min_len = max(1, round(cfg.mode_min_s * fps))
    runs = _runs(np.asarray(codes, dtype=np.int64), min_len)
    if len(runs) < 2:
        return []
    # within ``settle`` degrees of a reference  <=>  cosine above cos(settle) (arccos is decreasing)
    cos_settle = math.cos(math.radians(cfg.reorient_settle_deg))
    out: list[tuple[int, int, str]] = []
    prev_end = 0
    for (_, a0, b0), (_, a1, b1) in zip(runs[:-1], runs[1:], strict=True):
        k = max(1, min(min_len, b0 - a0))
        old_ref, old_el = _mean_unit(approach[a0 : a0 + k])
        k1 = max(1, min(min_len, b1 - a1))
        new_ref, new_el = _mean_unit(approach[b1 - k1 : b1])
        d_el = new_el - old_el
        if abs(d_el) < cfg.reorient_min_deg:
            continue
        near_old = np.flatnonzero(approach[prev_end:a1] @ old_ref > cos_settle)
        start = prev_end + int(near_old[-1]) if near_old.size else prev_end
        near_new = np.flatnonzero(approach[a1:b1] @ new_ref > cos_settle)
        end = a1 + int(near_new[0]) + 1 if near_new.size else b1
        direction = "horizontal" if d_el > 0 else "vertical"
        if out and out[-1][2] == direction and start - out[-1][1] <= min_len:
            # passing through an intermediate mode (side -> diagonal -> top-down) is one reorientation
            start = out.pop()[0]
        out.append((start, max(end, start + 1), direction))
        prev_end = end
    return out


def reference_segment_episode(
    *,
    episode_index: int,
    task: str,
    obj: str,
    near: str | None = None,
    over: str | None = None,
    state: np.ndarray,
    approach: np.ndarray,
    anchor_idx: np.ndarray,
    height: np.ndarray,
    fps: float,
    label_map: LabelMap,
    cfg: EventConfig,
) -> EpisodeLabels:
    """Segment one episode (all arrays are its frames; ``near``: the place target, ``over``: the object a
    held-to-the-end carry goes over); ``skipped`` on failure."""
    length = int(state.size)
    out = EpisodeLabels(episode_index=episode_index, length=length, task=task, object=obj)
    if length < 2:
        out.skipped = f"episode has {length} frame(s); at least 2 are needed to see a grasp"
        return out
    d = np.diff(state.astype(np.int8))
    grasp_frames = (np.flatnonzero(d == 1) + 1).tolist()
    release_frames = (np.flatnonzero(d == -1) + 1).tolist()
    if not grasp_frames:
        out.skipped = (
            "no grasp: the gripper never went from open to closed"
            + (" (it is closed from the first frame)" if state[0] == 1 else "")
            + "; check the profile's gripper feature, open/closed values and thresholds"
        )
        return out
    names = label_map.names[anchor_idx]
    codes = label_map.codes[anchor_idx]
    settle = max(1, round(cfg.grasp_settle_s * fps))
    cursor = 0
    segments: list[Segment] = []
    for k, g in enumerate(grasp_frames):
        nxt_grasp = grasp_frames[k + 1] if k + 1 < len(grasp_frames) else length
        rel = [r for r in release_frames if g < r <= nxt_grasp]
        r = rel[0] if rel else None
        last = k + 1 == len(grasp_frames)
        hold_end = r if r is not None else length
        vec = approach[g]
        name = str(names[g])
        out.grasps.append(
            GraspInfo(
                frame=int(g),
                vector=[round(float(x), 5) for x in vec],
                anchor=ANCHOR_KEYS[int(anchor_idx[g])],
                approach=name,
            )
        )
        if name not in templates.APPROACH_PHRASES:
            out.skipped = (
                f"grasp at frame {g} has approach {name!r} (anchor {ANCHOR_KEYS[int(anchor_idx[g])]}) with no "
                f"instruction phrase (known: {', '.join(templates.APPROACH_PHRASES)}); rename it in a label map "
                "(--label-map) or check the profile's approach_axis"
            )
            return out
        if r is not None:
            out.release_frames.append(int(r))
        # grasp segment: until the arm starts rising, else settle time
        rise = np.flatnonzero(height[g:hold_end] - height[g] > cfg.lift_start_m)
        gs = g + int(rise[0]) if rise.size else min(g + settle, hold_end)
        gs = max(gs, g + 1)
        segments.append(Segment("grasp", cursor, gs, templates.grasp_instruction(obj, name), approach=name))
        cursor = gs
        if cursor >= hold_end and r is None:
            continue
        # reorientations while held
        window = slice(g, hold_end)
        reos = reference_reorientations(approach[window], codes[window], fps, cfg)
        for rs, re_, direction in reos:
            rs, re_ = rs + g, re_ + g
            rs = max(rs, cursor)
            if rs > cursor:
                rose = height[cursor:rs].max() - height[cursor] >= cfg.min_lift_m
                if rose:
                    segments.append(Segment("lift", cursor, rs, templates.lift_instruction(obj)))
                else:
                    rs = cursor  # short hold before the turn belongs to the reorientation
            re_ = max(re_, rs + 1)
            re_ = min(re_, hold_end)
            if re_ <= rs:
                continue
            segments.append(
                Segment(
                    "reorient", rs, re_, templates.reorient_instruction(obj, direction), direction=direction
                )
            )
            out.reorientations.append({"start": int(rs), "end": int(re_), "direction": direction})
            cursor = re_
        if r is None:
            # held until the end
            if cursor < length:
                if height[cursor:].max() - height[cursor] < cfg.min_lift_m and not reos:
                    out.warnings.append(
                        f"held from frame {g} to the end without lifting by {cfg.min_lift_m} m"
                    )
                tail = height[cursor:]
                rise = tail.max() - tail[0]
                carry = -1
                if over and not reos and rise >= cfg.min_lift_m:
                    at_peak = next(i for i, h in enumerate(tail) if h >= tail[0] + 0.95 * rise)
                    carry = cursor + max(at_peak, 1)
                if cursor < carry < length - 1:
                    segments.append(Segment("lift", cursor, carry, templates.lift_instruction(obj)))
                    segments.append(Segment("move", carry, length, templates.move_instruction(obj, over)))
                else:
                    segments.append(Segment("lift", cursor, length, templates.lift_instruction(obj)))
                cursor = length
            continue
        place_end = length if last else min(r + max(1, round(cfg.release_settle_s * fps)), nxt_grasp)
        if not reos and cursor < r:
            h = height[cursor:r]
            h0 = h[0]
            if h.max() - h0 >= cfg.min_lift_m:
                peak = int(np.flatnonzero(h >= h0 + 0.95 * (h.max() - h0))[0]) + cursor
                peak = max(peak, cursor + 1)
                segments.append(Segment("lift", cursor, peak, templates.lift_instruction(obj)))
                cursor = peak
        if place_end > cursor:
            segments.append(Segment("place", cursor, place_end, templates.place_instruction(obj, near)))
            cursor = place_end
    if cursor < length and segments:
        segments[-1].end = length
    out.segments = [s for s in segments if s.end > s.start]
    return out


def reference_segment_episodes(
    *,
    episode_index: np.ndarray,
    starts: np.ndarray,
    stops: np.ndarray,
    tasks: list[str],
    objs: list[str],
    nears: list[str | None] | None = None,
    overs: list[str | None] | None = None,
    state: np.ndarray,
    approach: np.ndarray,
    anchor_idx: np.ndarray,
    height: np.ndarray,
    fps: float,
    label_map: LabelMap,
    cfg: EventConfig,
) -> list[EpisodeLabels]:
    """:func:`reference_segment_episode` of every episode, with :func:`relabel.events.segment_episodes`'s
    arguments."""
    return [
        reference_segment_episode(
            episode_index=int(episode_index[i]),
            task=tasks[i],
            obj=objs[i],
            near=nears[i] if nears is not None else None,
            over=overs[i] if overs is not None else None,
            state=state[a:b],
            approach=approach[a:b],
            anchor_idx=anchor_idx[a:b],
            height=height[a:b],
            fps=fps,
            label_map=label_map,
            cfg=cfg,
        )
        for i, (a, b) in enumerate(zip(starts.tolist(), stops.tolist(), strict=True))
    ]
