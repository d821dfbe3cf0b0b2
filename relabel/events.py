"""Event detection and segmentation: gripper closedness + approach vectors + height -> labeled segments.

The per-frame work (gripper state with hysteresis and debouncing, transitions, nearest approach anchor) is
vectorized over every frame of a shard at once; only the handful of events per episode are walked in Python.

Rules (STEER, thesis chapter 8, made explicit):

* **Grasp**: the debounced gripper state goes open -> closed. The grasp *time* is the first closed frame; the
  ``grasp`` segment runs from the end of the previous segment (episode start for the first cycle) until the
  arm starts to rise (height above the grasp height by ``lift_start_m``), or ``grasp_settle_s`` after the grasp
  time when it never rises, so the closing of the fingers belongs to the grasp.
* **Release**: closed -> open. Every grasp-release cycle is segmented, not only the first.
* **Approach**: the approach vector at the grasp time, named by its nearest anchor (:mod:`relabel.anchors`).
* **Reorientation**: while held, every frame's approach vector gets its anchor name (its *grasp mode*); runs
  shorter than ``mode_min_s`` are merged away. A switch between two modes whose elevation differs by at least
  ``reorient_min_deg`` is a reorientation; its segment runs from the last frame still within
  ``reorient_settle_deg`` of the old mode's orientation to the first frame within that of the new one.
  **Direction rule**: the approach vector becoming *more vertical* (pointing further down, e.g. side ->
  top-down) means the held object goes from standing to lying, so the instruction is "... to be horizontal";
  becoming *more horizontal* (top-down -> side) means "... to be vertical". (Our demonstrators reorient by
  rotating about the finger axis while holding, which is what makes this rule right; a dataset whose robot
  reorients differently needs its own rule.)
* **Lift / place**: held frames before a reorientation where the arm rose by ``min_lift_m`` are ``lift``. After
  a release the tail of the cycle is ``place`` (without a reorientation, the held frames until the arm reaches 95%
  of its peak height are ``lift`` and the rest ``place``); a non-final ``place`` ends ``release_settle_s`` after
  the release, where the next ``grasp`` segment starts. Held until the end of the episode: the final segment is ``lift``
  (a warning is recorded when the arm did not rise). The last cycle's ``place`` runs to the episode end.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from relabel import templates
from relabel.anchors import ANCHOR_KEYS, ANCHORS, LabelMap, nearest_anchor
from steer_common.rotations import approach_side


@dataclass(frozen=True)
class EventConfig:
    """Thresholds of the event rules (see the module docstring). Times in seconds, distances in metres."""

    min_lift_m: float = 0.03
    lift_start_m: float = 0.005
    grasp_settle_s: float = 0.5
    reorient_min_deg: float = 30.0
    reorient_settle_deg: float = 3.0
    mode_min_s: float = 0.25
    release_settle_s: float = 0.2


@dataclass
class Segment:
    """One labeled sub-trajectory, frames ``[start, end)`` relative to the episode."""

    label: str
    start: int
    end: int
    instruction: str
    approach: str | None = None
    direction: str | None = None

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "label": self.label,
            "start": self.start,
            "end": self.end,
            "instruction": self.instruction,
        }
        if self.approach is not None:
            d["approach"] = self.approach
        if self.direction is not None:
            d["direction"] = self.direction
        return d


@dataclass
class GraspInfo:
    """A detected grasp: its frame, approach vector, nearest anchor and name."""

    frame: int
    vector: list[float]
    anchor: str
    approach: str


@dataclass
class EpisodeLabels:
    """Everything the relabeler found in one episode (frames relative to the episode start)."""

    episode_index: int
    length: int
    task: str
    object: str | None = None
    segments: list[Segment] = field(default_factory=list)
    grasps: list[GraspInfo] = field(default_factory=list)
    release_frames: list[int] = field(default_factory=list)
    reorientations: list[dict[str, Any]] = field(default_factory=list)
    skipped: str | None = None
    warnings: list[str] = field(default_factory=list)

    @property
    def grasp_frames(self) -> list[int]:
        return [g.frame for g in self.grasps]

    def frame_instructions(self) -> list[str]:
        """The dense instruction of every frame (the original task where no segment covers it)."""
        out = [self.task] * self.length
        for s in self.segments:
            out[s.start : s.end] = [s.instruction] * (s.end - s.start)
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "episode_index": self.episode_index,
            "length": self.length,
            "task": self.task,
            "object": self.object,
            "segments": [s.to_dict() for s in self.segments],
            "grasp_frames": self.grasp_frames,
            "release_frames": list(self.release_frames),
            "grasps": [
                {"frame": g.frame, "vector": list(g.vector), "anchor": g.anchor, "approach": g.approach}
                for g in self.grasps
            ],
            "reorientations": [dict(r) for r in self.reorientations],
            "skipped": self.skipped,
            "warnings": list(self.warnings),
        }


# ---------------------------------------------------------------------------------------------------------
# Vectorized per-frame parts


def gripper_state(
    closedness: np.ndarray,
    starts: np.ndarray,
    stops: np.ndarray,
    close_threshold: float,
    open_threshold: float,
    min_run: int,
) -> np.ndarray:
    """Debounced binary gripper state (``1`` closed) for all frames of several episodes at once.

    Hysteresis: closed from ``closedness >= close_threshold``, open again from ``<= open_threshold``; in between
    (and on NaN) the previous state holds; each episode starts open unless its first frame is closed. Then
    runs shorter than ``min_run`` frames that touch neither end of their episode are flipped (flicker).
    """
    c = np.asarray(closedness, dtype=np.float64)
    n = c.size
    s = np.full(n, np.nan)
    s[c >= close_threshold] = 1.0
    s[c <= open_threshold] = 0.0
    first = s[starts]
    s[starts] = np.where(np.isnan(first), 0.0, first)
    idx = np.where(np.isnan(s), 0, np.arange(n))
    np.maximum.accumulate(idx, out=idx)
    state = s[idx].astype(np.int8)
    if min_run > 1 and n:
        boundary = np.zeros(n, dtype=bool)
        boundary[1:] = state[1:] != state[:-1]
        boundary[starts] = True
        run_starts = np.flatnonzero(boundary)
        run_stops = np.append(run_starts[1:], n)
        lengths = run_stops - run_starts
        ep_end = np.zeros(n, dtype=bool)
        ep_end[stops - 1] = True
        touches_start = boundary[run_starts] & np.isin(run_starts, starts)
        touches_end = ep_end[run_stops - 1]
        short = (lengths < min_run) & ~touches_start & ~touches_end
        if short.any():
            run_id = np.cumsum(boundary) - 1
            flip = short[run_id]
            state = np.where(flip, 1 - state, state).astype(np.int8)
    return state


def transitions(state: np.ndarray, starts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Global frame indices of grasps (open -> closed) and releases (closed -> open), never across episodes."""
    d = np.zeros(state.size, dtype=np.int8)
    d[1:] = np.diff(state)
    d[starts] = 0
    return np.flatnonzero(d == 1), np.flatnonzero(d == -1)


def elevation_deg(v: np.ndarray) -> np.ndarray:
    """Downward elevation of unit vectors in degrees (+90 straight down, 0 horizontal, -90 up)."""
    return np.degrees(np.arcsin(np.clip(-np.asarray(v)[..., 2], -1.0, 1.0)))


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    return v / n if n > 1e-12 else v


def _angles_deg(vs: np.ndarray, ref: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(vs @ ref, -1.0, 1.0)))


# ---------------------------------------------------------------------------------------------------------
# Per-episode segmentation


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
    """Unit mean direction of ``(k, 3)`` approach vectors and its downward elevation in degrees.

    Scalar ``math`` instead of ``np.linalg.norm`` / ``elevation_deg`` on one 3-vector: those are a few
    microseconds of call overhead each, and this runs per mode switch of every held window.
    """
    m = block.mean(axis=0)
    x, y, z = m.tolist()
    n = math.sqrt(x * x + y * y + z * z)
    if n > 1e-12:
        m = m / n
        z /= n
    return m, math.degrees(math.asin(min(1.0, max(-1.0, -z))))


def detect_reorientations(
    approach: np.ndarray,
    names: np.ndarray | None,
    fps: float,
    cfg: EventConfig,
    codes: np.ndarray | None = None,
) -> list[tuple[int, int, str]]:
    """Reorientations ``(start, end, direction)`` within one held window (frames relative to the window).

    ``codes``: integer codes of ``names`` (equal names, equal codes), when the caller has them for the whole
    dataset; ``np.unique`` over an object array of names is the slowest step otherwise.
    """
    n = approach.shape[0]
    if n < 2:
        return []
    if codes is None:
        _, codes = np.unique(np.asarray(names), return_inverse=True)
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


def segment_episode(
    *,
    episode_index: int,
    task: str,
    obj: str,
    near: str | None = None,
    state: np.ndarray,
    approach: np.ndarray,
    anchor_idx: np.ndarray,
    height: np.ndarray,
    fps: float,
    label_map: LabelMap,
    cfg: EventConfig,
) -> EpisodeLabels:
    """Segment one episode; all arrays are that episode's frames. Sets ``skipped`` instead of raising.

    ``near`` names the object a "move X near Y" episode carries ``obj`` to: its place segments become
    "place X near Y".
    """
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
        reos = detect_reorientations(approach[window], None, fps, cfg, codes=codes[window])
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


def anchors_for(approach: np.ndarray) -> np.ndarray:
    """Nearest-anchor index per frame (alias of :func:`relabel.anchors.nearest_anchor`)."""
    return nearest_anchor(approach)


__all__ = [
    "ANCHORS",
    "EpisodeLabels",
    "EventConfig",
    "GraspInfo",
    "Segment",
    "anchors_for",
    "detect_reorientations",
    "elevation_deg",
    "gripper_state",
    "segment_episode",
    "transitions",
]


# ---------------------------------------------------------------------------------------------------------
# Vectorized segmentation of many episodes at once


def _window_frames(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frames of the disjoint windows ``[a[i], b[i])`` concatenated: ``(frame index, window id, window start)``."""
    lens = b - a
    cum = np.zeros(lens.size, dtype=np.int64)
    if lens.size:
        np.cumsum(lens[:-1], out=cum[1:])
    idx = np.arange(int(lens.sum()), dtype=np.int64) + np.repeat(a - cum, lens)
    return idx, np.repeat(np.arange(lens.size), lens), cum


def _first_true(flag: np.ndarray, wid: np.ndarray, cum: np.ndarray, nwin: int) -> np.ndarray:
    """Offset of the first true ``flag`` inside each window (``-1`` when none)."""
    first = np.full(nwin, -1, dtype=np.int64)
    pos = np.flatnonzero(flag)
    if pos.size:
        w, i = np.unique(wid[pos], return_index=True)
        first[w] = pos[i] - cum[w]
    return first


def _window_max(values: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``values[a[i]:b[i]].max()`` of non-empty windows."""
    if not a.size:
        return np.zeros(0)
    idx, _, cum = _window_frames(a, b)
    return np.maximum.reduceat(values[idx], cum)


def _range_means(values: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``values[a[i]:b[i]].mean(axis=0)`` of non-empty ranges (sequential sums, as ``mean`` along axis 0)."""
    idx, _, cum = _window_frames(a, b)
    return np.add.reduceat(values[idx], cum, axis=0) / (b - a)[:, None]


def detect_reorientations_many(
    approach: np.ndarray, codes: np.ndarray, wa: np.ndarray, wb: np.ndarray, fps: float, cfg: EventConfig
) -> list[list[tuple[int, int, str]]]:
    """:func:`detect_reorientations` of every held window ``[wa[i], wb[i])`` of global frame arrays at once.

    The raw mode runs, the reference directions of every mode switch, their elevations and the settle frames
    are computed with numpy over all windows; only the run merging and the chaining of accepted switches
    (each starts no earlier than the previous one ended) are walked in Python, on a few numbers per window.
    The start rule ``last settled frame in [prev_end, a1)`` is ``max(prev_end, last settled frame in
    [0, a1))``, which is what makes the settle search independent of the chaining.
    """
    out: list[list[tuple[int, int, str]]] = [[] for _ in range(wa.size)]
    keep = np.flatnonzero(wb - wa >= 2)
    if not keep.size:
        return out
    min_len = max(1, round(cfg.mode_min_s * fps))
    ka, kb = wa[keep], wb[keep]
    idx, wid, cum = _window_frames(ka, kb)
    c = codes[idx]
    brk = np.ones(idx.size, dtype=bool)
    brk[1:] = c[1:] != c[:-1]
    brk[cum] = True
    rs = np.flatnonzero(brk)
    re_ = np.append(rs[1:], idx.size)
    rw = wid[rs]
    # run stops never cross a window end: the next window's first frame is always a break
    r_code, r_a, r_b, r_w = c[rs].tolist(), (rs - cum[rw]).tolist(), (re_ - cum[rw]).tolist(), rw.tolist()
    t_w: list[int] = []
    t_runs: list[tuple[int, int, int, int]] = []
    j = 0
    n_runs = len(r_w)
    while j < n_runs:
        w = r_w[j]
        k = j
        while k < n_runs and r_w[k] == w:
            k += 1
        if k - j >= 2:
            merged = _merge_runs([[r_code[i], r_a[i], r_b[i]] for i in range(j, k)], min_len)
            for (_, a0, b0), (_, a1, b1) in zip(merged[:-1], merged[1:], strict=False):
                t_w.append(w)
                t_runs.append((a0, b0, a1, b1))
        j = k
    if not t_w:
        return out
    tw = np.asarray(t_w, dtype=np.int64)
    a0, b0, a1, b1 = (np.asarray(x, dtype=np.int64) for x in zip(*t_runs, strict=True))
    base = ka[tw]
    k0 = np.maximum(1, np.minimum(min_len, b0 - a0))
    k1 = np.maximum(1, np.minimum(min_len, b1 - a1))

    def unit_and_elevation(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x, y, z = m[:, 0], m[:, 1], m[:, 2]
        n = np.sqrt(x * x + y * y + z * z)
        ok = n > 1e-12
        u = np.where(ok[:, None], m / np.where(ok, n, 1.0)[:, None], m)
        return u, np.degrees(np.arcsin(np.clip(-u[:, 2], -1.0, 1.0)))

    old_ref, old_el = unit_and_elevation(_range_means(approach, base + a0, base + a0 + k0))
    new_ref, new_el = unit_and_elevation(_range_means(approach, base + b1 - k1, base + b1))
    d_el = new_el - old_el
    acc = np.flatnonzero(np.abs(d_el) >= cfg.reorient_min_deg)
    if not acc.size:
        return out
    cos_settle = math.cos(math.radians(cfg.reorient_settle_deg))
    # last frame in [0, a1) settled at the old direction, first in [a1, b1) settled at the new one (-1: none)
    sa, sb = base[acc], base[acc] + a1[acc]
    fi, fw, fc = _window_frames(sa, sb)
    near = np.einsum("ij,ij->i", approach[fi], np.repeat(old_ref[acc], sb - sa, axis=0)) > cos_settle
    local = np.arange(fi.size) - np.repeat(fc, sb - sa)
    last_old = np.maximum.reduceat(np.where(near, local, -1), fc)
    sa, sb = base[acc] + a1[acc], base[acc] + b1[acc]
    fi, fw, fc = _window_frames(sa, sb)
    near = np.einsum("ij,ij->i", approach[fi], np.repeat(new_ref[acc], sb - sa, axis=0)) > cos_settle
    local = np.arange(fi.size) - np.repeat(fc, sb - sa)
    big = np.iinfo(np.int64).max
    first_new = np.minimum.reduceat(np.where(near, local, big), fc)
    ends = np.where(first_new < big, a1[acc] + first_new + 1, b1[acc])
    prev_end: dict[int, int] = {}
    for w, lo, en, de in zip(
        tw[acc].tolist(), last_old.tolist(), ends.tolist(), d_el[acc].tolist(), strict=True
    ):
        res = out[int(keep[w])]
        pe = prev_end.get(w, 0)
        start = max(lo, pe)
        direction = "horizontal" if de > 0 else "vertical"
        if res and res[-1][2] == direction and start - res[-1][1] <= min_len:
            # passing through an intermediate mode (side -> diagonal -> top-down) is one reorientation
            start = res.pop()[0]
        res.append((start, max(en, start + 1), direction))
        prev_end[w] = en
    return out


def segment_episodes(
    *,
    episode_index: np.ndarray,
    starts: np.ndarray,
    stops: np.ndarray,
    tasks: list[str],
    objs: list[str],
    nears: list[str | None] | None = None,
    state: np.ndarray,
    approach: np.ndarray,
    anchor_idx: np.ndarray,
    height: np.ndarray,
    fps: float,
    label_map: LabelMap,
    cfg: EventConfig,
) -> list[EpisodeLabels | None]:
    """:func:`segment_episode` for many episodes at once (global frame arrays, episodes ``[starts, stops)``).

    Grasps, releases, grasp-segment ends, lift peaks, held-to-end checks and the reorientations of held
    windows whose approach name changes (:func:`detect_reorientations_many`) are computed for every cycle of
    every episode with numpy; only the objects are built per cycle. Episodes this fast path does not cover
    (shorter than 2 frames, without a grasp, or with a grasp approach that has no phrase: they are skipped
    with a reason) come back as ``None``: the caller segments those with :func:`segment_episode`. Results are
    identical to :func:`segment_episode` (a test checks it). ``nears`` holds each episode's place target
    (``segment_episode``'s ``near``), default none.
    """
    n_ep = starts.size
    out: list[EpisodeLabels | None] = [None] * n_ep
    if not n_ep:
        return out
    grasps, releases = transitions(state, starts)

    def inside(f: np.ndarray) -> np.ndarray:  # frames of the given episodes only
        e = np.searchsorted(starts, f, side="right") - 1
        return f[(e >= 0) & (f < stops[np.maximum(e, 0)])]

    grasps, releases = inside(grasps), inside(releases)
    ep_of_g = np.searchsorted(starts, grasps, side="right") - 1
    stop_g = stops[ep_of_g]
    ri = np.searchsorted(releases, grasps, side="right")
    r_cand = releases[np.minimum(ri, max(releases.size - 1, 0))] if releases.size else np.zeros_like(grasps)
    has_r = (ri < releases.size) & (r_cand < stop_g) if releases.size else np.zeros(grasps.size, dtype=bool)
    last = np.ones(grasps.size, dtype=bool)
    last[:-1] = ep_of_g[1:] != ep_of_g[:-1]
    nxt = np.where(last, stop_g, np.append(grasps[1:], 0))
    hold_end = np.where(has_r, r_cand, stop_g)
    # episodes the fast path leaves to segment_episode
    phrase_ok = np.array([str(n) in templates.APPROACH_PHRASES for n in label_map.names])
    code = label_map.codes[anchor_idx]
    chg = np.zeros(state.size, dtype=np.int64)
    chg[1:] = code[1:] != code[:-1]
    csum = np.cumsum(chg)
    changes = csum[hold_end - 1] - csum[grasps]
    bad_g = ~phrase_ok[anchor_idx[grasps]]
    fallback = np.zeros(n_ep, dtype=bool)
    fallback[ep_of_g[bad_g]] = True
    fallback |= stops - starts < 2
    n_grasps = np.bincount(ep_of_g, minlength=n_ep)
    fallback |= n_grasps == 0
    # grasp segment ends: first rise above the grasp height, else the settle time
    settle = max(1, round(cfg.grasp_settle_s * fps))
    idx, wid, cum = _window_frames(grasps, hold_end)
    rise = _first_true(
        height[idx] - np.repeat(height[grasps], hold_end - grasps) > cfg.lift_start_m, wid, cum, grasps.size
    )
    gs = np.where(rise >= 0, grasps + rise, np.minimum(grasps + settle, hold_end))
    gs = np.maximum(gs, grasps + 1)
    # held to the end: did the arm rise after the grasp segment?
    held = ~has_r & (gs < stop_g)
    rose_end = np.ones(grasps.size, dtype=bool)
    if held.any():
        m = _window_max(height, gs[held], stop_g[held])
        rose_end[held] = ~(m - height[gs[held]] < cfg.min_lift_m)
    # released: lift until 95% of the peak height, when it rose by min_lift
    lw = has_r & (gs < hold_end)
    peak = np.full(grasps.size, -1, dtype=np.int64)
    if lw.any():
        a, b = gs[lw], hold_end[lw]
        h0 = height[a]
        hmax = _window_max(height, a, b)
        up = hmax - h0 >= cfg.min_lift_m
        thr = h0 + 0.95 * (hmax - h0)
        idx, wid, cum = _window_frames(a, b)
        first = _first_true(height[idx] >= np.repeat(thr, b - a), wid, cum, a.size)
        pk = np.where(up, np.maximum(first + a, a + 1), -1)
        peak[lw] = pk
    release_settle = max(1, round(cfg.release_settle_s * fps))
    place_end = np.where(last, stop_g, np.minimum(hold_end + release_settle, nxt))
    # reorientations of the held windows whose grasp mode changes (the others have a single mode run)
    reo_of: list[list[tuple[int, int, str]]] = [[] for _ in range(grasps.size)]
    chg_g = np.flatnonzero(changes > 0)
    if chg_g.size:
        found = detect_reorientations_many(approach, code, grasps[chg_g], hold_end[chg_g], fps, cfg)
        for k, r in zip(chg_g.tolist(), found, strict=True):
            reo_of[k] = r
    # build the objects
    names = label_map.names
    g_list = grasps.tolist()
    first_g = np.searchsorted(ep_of_g, np.arange(n_ep)).tolist()
    n_list = n_grasps.tolist()
    cols = [x.tolist() for x in (has_r, hold_end, gs, held, rose_end, peak, place_end, anchor_idx[grasps])]
    vec = approach[grasps].tolist()
    st_list, sp_list = starts.tolist(), stops.tolist()
    cache: dict[tuple[str, ...], str] = {}

    def text(kind: str, obj: str, arg: str | None = None) -> str:
        key = (kind, obj, arg)
        s = cache.get(key)
        if s is None:
            if kind == "grasp":
                s = templates.grasp_instruction(obj, arg)
            elif kind == "reorient":
                s = templates.reorient_instruction(obj, arg)
            elif kind == "lift":
                s = templates.lift_instruction(obj)
            else:
                s = templates.place_instruction(obj, arg)
            cache[key] = s
        return s

    for i in range(n_ep):
        if fallback[i]:
            continue
        a0, length = st_list[i], sp_list[i] - st_list[i]
        obj = objs[i]
        near = nears[i] if nears is not None else None
        ep = EpisodeLabels(episode_index=int(episode_index[i]), length=length, task=tasks[i], object=obj)
        segs: list[Segment] = []
        cursor = 0
        for k in range(first_g[i], first_g[i] + n_list[i]):
            g = g_list[k] - a0
            ai = cols[7][k]
            name = str(names[ai])
            ep.grasps.append(
                GraspInfo(
                    frame=g, vector=[round(v, 5) for v in vec[k]], anchor=ANCHOR_KEYS[ai], approach=name
                )
            )
            hr = cols[0][k]
            if hr:
                ep.release_frames.append(cols[1][k] - a0)
            gsk = cols[2][k] - a0
            segs.append(Segment("grasp", cursor, gsk, text("grasp", obj, name), approach=name))
            cursor = gsk
            reos = reo_of[k]
            if not hr and not cols[3][k]:
                continue  # held to the end, nothing after the grasp segment
            hold_end_k = cols[1][k] - a0
            for rs, re_, direction in reos:
                # as segment_episode: a lift before the turn when the arm rose, else the turn starts earlier
                rs, re_ = max(rs + g, cursor), re_ + g
                if rs > cursor:
                    if height[a0 + cursor : a0 + rs].max() - height[a0 + cursor] >= cfg.min_lift_m:
                        segs.append(Segment("lift", cursor, rs, text("lift", obj)))
                    else:
                        rs = cursor
                re_ = min(max(re_, rs + 1), hold_end_k)
                if re_ <= rs:
                    continue
                segs.append(
                    Segment("reorient", rs, re_, text("reorient", obj, direction), direction=direction)
                )
                ep.reorientations.append({"start": rs, "end": re_, "direction": direction})
                cursor = re_
            if not hr:
                if cursor < length:  # held to the end after the grasp segment (and any turns)
                    if not reos and not cols[4][k]:
                        ep.warnings.append(
                            f"held from frame {g} to the end without lifting by {cfg.min_lift_m} m"
                        )
                    segs.append(Segment("lift", cursor, length, text("lift", obj)))
                    cursor = length
                continue
            pk = cols[5][k] if not reos else -1
            if pk >= 0:
                segs.append(Segment("lift", cursor, pk - a0, text("lift", obj)))
                cursor = pk - a0
            pe = cols[6][k] - a0
            if pe > cursor:
                segs.append(Segment("place", cursor, pe, text("place", obj, near)))
                cursor = pe
        if cursor < length and segs:
            segs[-1].end = length
        ep.segments = [s for s in segs if s.end > s.start]
        out[i] = ep
    return out


def name_grasp_sides(labels: EpisodeLabels, left_axis: Sequence[float] = (0.0, 1.0, 0.0)) -> int:
    """Name the side of each side grasp in its instruction: "grasp the pink cup from the left side".

    The side is read from the approach vector at the grasp (:func:`steer_common.rotations.approach_side`, the
    robot's left along ``left_axis``); a side grasp whose approach points too nearly ahead keeps the plain
    "from the side". The segment's ``approach`` stays ``"side"``, so scoring against a ground truth is
    unchanged. Grasp segments and :attr:`EpisodeLabels.grasps` correspond in order (one segment per grasp).

    Returns:
        How many grasp instructions were given a side.
    """
    if labels.object is None:
        return 0
    segs = [s for s in labels.segments if s.label == "grasp"]
    named = 0
    for seg, g in zip(segs, labels.grasps, strict=False):
        if seg.approach != "side":
            continue
        side = approach_side(g.vector, left_axis)
        if side is not None:
            seg.instruction = templates.grasp_instruction(labels.object, "side", side)
            named += 1
    return named
