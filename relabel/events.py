"""Event detection and segmentation: gripper closedness + approach vectors + height -> labeled segments.

Everything per frame or per grasp-release cycle (gripper state with hysteresis and debouncing, transitions,
grasp-segment ends, lift peaks, mode runs and reorientations) is computed with numpy over every frame of a
shard at once; only the handful of segments per episode are built in Python.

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

import functools
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from relabel import templates
from relabel.anchors import ANCHOR_KEYS, LabelMap
from steer_common.rotations import approach_side

__all__ = [
    "EpisodeLabels",
    "EventConfig",
    "GraspInfo",
    "Segment",
    "detect_reorientations",
    "gripper_state",
    "Reorientation",
    "name_grasp_sides",
    "segment_episodes",
    "transitions",
]

#: A reorientation inside a held window: ``(start, end, direction)``, frames relative to the window start.
Reorientation = tuple[int, int, str]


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
# Gripper state and its transitions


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
    last_set = np.where(np.isnan(s), 0, np.arange(n))
    np.maximum.accumulate(last_set, out=last_set)
    state = s[last_set].astype(np.int8)
    if min_run > 1 and n:
        boundary = np.zeros(n, dtype=bool)
        boundary[1:] = state[1:] != state[:-1]
        boundary[starts] = True
        run_starts = np.flatnonzero(boundary)
        run_stops = np.append(run_starts[1:], n)
        episode_end = np.zeros(n, dtype=bool)
        episode_end[stops - 1] = True
        touches_start = boundary[run_starts] & np.isin(run_starts, starts)
        touches_end = episode_end[run_stops - 1]
        short = (run_stops - run_starts < min_run) & ~touches_start & ~touches_end
        if short.any():
            flip = short[np.cumsum(boundary) - 1]
            state = np.where(flip, 1 - state, state).astype(np.int8)
    return state


def transitions(state: np.ndarray, starts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Global frame indices of grasps (open -> closed) and releases (closed -> open), never across episodes."""
    d = np.zeros(state.size, dtype=np.int8)
    d[1:] = np.diff(state)
    d[starts] = 0
    return np.flatnonzero(d == 1), np.flatnonzero(d == -1)


# ---------------------------------------------------------------------------------------------------------
# Window helpers: many disjoint frame windows ``[a[i], b[i])`` of global frame arrays at once


def _window_frames(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frames of the windows ``[a[i], b[i])`` concatenated: ``(frame index, window id, window's first slot)``."""
    lens = b - a
    first_slot = np.zeros(lens.size, dtype=np.int64)
    if lens.size:
        np.cumsum(lens[:-1], out=first_slot[1:])
    frames = np.arange(int(lens.sum()), dtype=np.int64) + np.repeat(a - first_slot, lens)
    return frames, np.repeat(np.arange(lens.size), lens), first_slot


def _first_true(flag: np.ndarray, window: np.ndarray, first_slot: np.ndarray, n_windows: int) -> np.ndarray:
    """Offset of the first true ``flag`` inside each window (``-1`` when none)."""
    first = np.full(n_windows, -1, dtype=np.int64)
    pos = np.flatnonzero(flag)
    if pos.size:
        w, i = np.unique(window[pos], return_index=True)
        first[w] = pos[i] - first_slot[w]
    return first


def _window_max(values: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``values[a[i]:b[i]].max()`` of non-empty windows."""
    if not a.size:
        return np.zeros(0)
    frames, _, first_slot = _window_frames(a, b)
    return np.maximum.reduceat(values[frames], first_slot)


def _window_means(values: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``values[a[i]:b[i]].mean(axis=0)`` of non-empty windows (sequential sums, as ``mean`` along axis 0)."""
    frames, _, first_slot = _window_frames(a, b)
    return np.add.reduceat(values[frames], first_slot, axis=0) / (b - a)[:, None]


# ---------------------------------------------------------------------------------------------------------
# Reorientations


def _merge_mode_runs(runs: list[list[int]], min_len: int) -> list[list[int]]:
    """Merge raw ``[code, start, stop]`` mode runs of one window (the list is modified in place).

    A run shorter than ``min_len`` frames joins its predecessor (a short first run joins its successor),
    and neighbours of equal code join.
    """
    merged: list[list[int]] = []
    for r in runs:
        if merged and (r[2] - r[1] < min_len or merged[-1][0] == r[0]):
            merged[-1][2] = r[2]
        else:
            merged.append(r)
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


def _mode_switches(
    codes: np.ndarray, starts: np.ndarray, stops: np.ndarray, min_len: int
) -> tuple[np.ndarray, np.ndarray]:
    """Every pair of consecutive merged mode runs of the windows ``[starts[i], stops[i])``.

    Returns ``(window, runs)``: the window id of each switch and its ``(old_start, old_stop, new_start,
    new_stop)`` frames relative to the window start, shape ``(switches, 4)``.
    """
    frames, window, first_slot = _window_frames(starts, stops)
    c = codes[frames]
    is_run_start = np.ones(frames.size, dtype=bool)
    is_run_start[1:] = c[1:] != c[:-1]
    is_run_start[first_slot] = True
    run_start = np.flatnonzero(is_run_start)
    run_stop = np.append(run_start[1:], frames.size)  # never across a window end: its next frame starts a run
    run_window = window[run_start]
    rows = zip(
        run_window.tolist(),
        c[run_start].tolist(),
        (run_start - first_slot[run_window]).tolist(),
        (run_stop - first_slot[run_window]).tolist(),
        strict=True,
    )
    switch_window: list[int] = []
    switch_runs: list[tuple[int, int, int, int]] = []
    for w, group in itertools.groupby(rows, key=lambda row: row[0]):
        raw = [[code, a, b] for _, code, a, b in group]
        if len(raw) < 2:
            continue
        merged = _merge_mode_runs(raw, min_len)
        for (_, a0, b0), (_, a1, b1) in zip(merged[:-1], merged[1:], strict=False):
            switch_window.append(w)
            switch_runs.append((a0, b0, a1, b1))
    return np.asarray(switch_window, dtype=np.int64), np.asarray(switch_runs, dtype=np.int64).reshape(-1, 4)


def _unit_and_elevation(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit directions of ``(k, 3)`` mean vectors and their downward elevations in degrees."""
    x, y, z = m[:, 0], m[:, 1], m[:, 2]
    n = np.sqrt(x * x + y * y + z * z)
    ok = n > 1e-12
    u = np.where(ok[:, None], m / np.where(ok, n, 1.0)[:, None], m)
    return u, np.degrees(np.arcsin(np.clip(-u[:, 2], -1.0, 1.0)))


def _settled(
    approach: np.ndarray, refs: np.ndarray, a: np.ndarray, b: np.ndarray, cos_settle: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per frame of the windows ``[a[i], b[i])``: within the settle angle of ``refs[i]``, offset in the window.

    Within ``settle`` degrees of a reference is a cosine above ``cos(settle)`` (arccos is decreasing).
    Returns ``(settled, offset, first_slot)``.
    """
    frames, _, first_slot = _window_frames(a, b)
    lens = b - a
    settled = np.einsum("ij,ij->i", approach[frames], np.repeat(refs, lens, axis=0)) > cos_settle
    return settled, np.arange(frames.size) - np.repeat(first_slot, lens), first_slot


def detect_reorientations(
    approach: np.ndarray,
    codes: np.ndarray,
    window_starts: np.ndarray,
    window_stops: np.ndarray,
    fps: float,
    cfg: EventConfig,
) -> list[list[Reorientation]]:
    """Reorientations of every held window ``[window_starts[i], window_stops[i])`` of global frame arrays.

    ``codes`` are the integer grasp-mode codes per frame (:attr:`relabel.anchors.LabelMap.codes` of the
    nearest anchor). The mode runs, the reference directions of every mode switch (the mean of up to
    ``mode_min_s`` frames at the start of the old run and at the end of the new one), their elevations and
    the settle frames are computed with numpy over all windows; the run merging and the chaining of accepted
    switches (each starts no earlier than the previous one ended) are walked in Python, a few numbers per
    window. The start rule "last settled frame in ``[prev_end, new_start)``" is ``max(prev_end, last
    settled frame in [0, new_start))``, which makes the settle search independent of the chaining.
    """
    out: list[list[Reorientation]] = [[] for _ in range(window_starts.size)]
    usable = np.flatnonzero(window_stops - window_starts >= 2)
    if not usable.size:
        return out
    min_len = max(1, round(cfg.mode_min_s * fps))
    win_start = window_starts[usable]
    switch_window, runs = _mode_switches(codes, win_start, window_stops[usable], min_len)
    if not switch_window.size:
        return out
    old_start, old_stop, new_start, new_stop = runs.T
    base = win_start[switch_window]
    old_len = np.maximum(1, np.minimum(min_len, old_stop - old_start))
    new_len = np.maximum(1, np.minimum(min_len, new_stop - new_start))
    old_ref, old_el = _unit_and_elevation(
        _window_means(approach, base + old_start, base + old_start + old_len)
    )
    new_ref, new_el = _unit_and_elevation(_window_means(approach, base + new_stop - new_len, base + new_stop))
    d_el = new_el - old_el
    acc = np.flatnonzero(np.abs(d_el) >= cfg.reorient_min_deg)
    if not acc.size:
        return out
    cos_settle = math.cos(math.radians(cfg.reorient_settle_deg))
    base, new_start, new_stop = base[acc], new_start[acc], new_stop[acc]
    # last frame in [0, new_start) settled at the old direction (-1: none)
    settled, offset, first_slot = _settled(approach, old_ref[acc], base, base + new_start, cos_settle)
    last_old = np.maximum.reduceat(np.where(settled, offset, -1), first_slot)
    # first frame in [new_start, new_stop) settled at the new direction; the turn ends after it
    settled, offset, first_slot = _settled(
        approach, new_ref[acc], base + new_start, base + new_stop, cos_settle
    )
    none = np.iinfo(np.int64).max
    first_new = np.minimum.reduceat(np.where(settled, offset, none), first_slot)
    ends = np.where(first_new < none, new_start + first_new + 1, new_stop)
    prev_end: dict[int, int] = {}
    for w, last_settled, end, de in zip(
        switch_window[acc].tolist(), last_old.tolist(), ends.tolist(), d_el[acc].tolist(), strict=True
    ):
        found = out[int(usable[w])]
        start = max(last_settled, prev_end.get(w, 0))
        direction = "horizontal" if de > 0 else "vertical"
        if found and found[-1][2] == direction and start - found[-1][1] <= min_len:
            # passing through an intermediate mode (side -> diagonal -> top-down) is one reorientation
            start = found.pop()[0]
        found.append((start, max(end, start + 1), direction))
        prev_end[w] = end
    return out


# ---------------------------------------------------------------------------------------------------------
# Grasp-release cycles of many episodes at once


@dataclass
class _Cycles:
    """Every grasp-release cycle of the segmented episodes, in frame order (global frame indices)."""

    grasp: np.ndarray  # first closed frame
    episode: np.ndarray  # position of the cycle's episode in ``starts``
    episode_stop: np.ndarray
    released: np.ndarray  # a release follows within the episode
    hold_end: np.ndarray  # the release frame, else the episode stop
    is_last: np.ndarray  # the episode's last cycle
    next_grasp: np.ndarray  # the next cycle's grasp frame, else the episode stop


def _find_cycles(state: np.ndarray, starts: np.ndarray, stops: np.ndarray) -> _Cycles:
    """The grasp-release cycles of the episodes ``[starts[i], stops[i])`` from the debounced gripper state."""
    grasps, releases = transitions(state, starts)

    def inside(f: np.ndarray) -> np.ndarray:  # frames of the given episodes only
        e = np.searchsorted(starts, f, side="right") - 1
        return f[(e >= 0) & (f < stops[np.maximum(e, 0)])]

    grasps, releases = inside(grasps), inside(releases)
    episode = np.searchsorted(starts, grasps, side="right") - 1
    episode_stop = stops[episode]
    # between two grasps there is always a release: the first one after a grasp is its own
    ri = np.searchsorted(releases, grasps, side="right")
    if releases.size:
        release = releases[np.minimum(ri, releases.size - 1)]
        released = (ri < releases.size) & (release < episode_stop)
    else:
        release, released = np.zeros_like(grasps), np.zeros(grasps.size, dtype=bool)
    is_last = np.ones(grasps.size, dtype=bool)
    is_last[:-1] = episode[1:] != episode[:-1]
    return _Cycles(
        grasp=grasps,
        episode=episode,
        episode_stop=episode_stop,
        released=released,
        hold_end=np.where(released, release, episode_stop),
        is_last=is_last,
        next_grasp=np.where(is_last, episode_stop, np.append(grasps[1:], 0)),
    )


def _grasp_segment_ends(height: np.ndarray, cy: _Cycles, settle: int, lift_start_m: float) -> np.ndarray:
    """End of each grasp segment: the first frame above the grasp height by ``lift_start_m``, else the
    settle time (at most the hold end), at least one frame after the grasp."""
    g, hold_end = cy.grasp, cy.hold_end
    frames, window, first_slot = _window_frames(g, hold_end)
    risen = height[frames] - np.repeat(height[g], hold_end - g) > lift_start_m
    rise = _first_true(risen, window, first_slot, g.size)
    ends = np.where(rise >= 0, g + rise, np.minimum(g + settle, hold_end))
    return np.maximum(ends, g + 1)


def _rose_when_held_to_end(
    height: np.ndarray, cy: _Cycles, grasp_end: np.ndarray, held: np.ndarray, min_lift_m: float
) -> np.ndarray:
    """Per cycle ``held`` to the episode end after its grasp segment: did the arm rise by ``min_lift_m``
    after it? (True for the other cycles.)"""
    rose = np.ones(cy.grasp.size, dtype=bool)
    if held.any():
        peak = _window_max(height, grasp_end[held], cy.episode_stop[held])
        rose[held] = ~(peak - height[grasp_end[held]] < min_lift_m)
    return rose


def _lift_peaks(height: np.ndarray, cy: _Cycles, grasp_end: np.ndarray, min_lift_m: float) -> np.ndarray:
    """Per released cycle: the end of its lift (first frame at 95% of the peak height between the grasp
    segment and the release, at least one frame in), ``-1`` when the arm did not rise by ``min_lift_m``."""
    lifted = cy.released & (grasp_end < cy.hold_end)
    peak = np.full(cy.grasp.size, -1, dtype=np.int64)
    if lifted.any():
        a, b = grasp_end[lifted], cy.hold_end[lifted]
        h0 = height[a]
        h_max = _window_max(height, a, b)
        threshold = h0 + 0.95 * (h_max - h0)
        frames, window, first_slot = _window_frames(a, b)
        first = _first_true(height[frames] >= np.repeat(threshold, b - a), window, first_slot, a.size)
        peak[lifted] = np.where(h_max - h0 >= min_lift_m, np.maximum(first + a, a + 1), -1)
    return peak


def _held_reorientations(
    approach: np.ndarray, codes: np.ndarray, cy: _Cycles, fps: float, cfg: EventConfig
) -> list[list[Reorientation]]:
    """Reorientations of every cycle's held window (only windows whose grasp mode changes can have one)."""
    changed = np.zeros(codes.size, dtype=np.int64)
    changed[1:] = codes[1:] != codes[:-1]
    n_changes = np.cumsum(changed)
    with_change = np.flatnonzero(n_changes[cy.hold_end - 1] - n_changes[cy.grasp] > 0)
    out: list[list[Reorientation]] = [[] for _ in range(cy.grasp.size)]
    if with_change.size:
        found = detect_reorientations(
            approach, codes, cy.grasp[with_change], cy.hold_end[with_change], fps, cfg
        )
        for k, reos in zip(with_change.tolist(), found, strict=True):
            out[k] = reos
    return out


@dataclass
class _Cycle:
    """One grasp-release cycle, frames relative to its episode start."""

    grasp: int
    anchor: int  # index into ANCHORS of the approach at the grasp
    approach: str  # its name
    vector: list[float]
    released: bool
    hold_end: int
    grasp_end: int
    held_to_end: bool  # not released, with frames after the grasp segment
    rose_when_held: bool
    lift_peak: int  # -1: none
    place_end: int
    reorientations: list[Reorientation]


@functools.lru_cache(maxsize=4096)
def _instruction(kind: str, obj: str, arg: str | None = None) -> str:
    if kind == "move":
        return templates.move_instruction(obj, str(arg))
    if kind == "grasp":
        return templates.grasp_instruction(obj, str(arg))
    if kind == "reorient":
        return templates.reorient_instruction(obj, str(arg))
    if kind == "lift":
        return templates.lift_instruction(obj)
    return templates.place_instruction(obj, arg)


def _carry_start(height: np.ndarray, a: int, b: int, cfg: EventConfig) -> int:
    """First frame of ``[a, b)`` at 95% of the window's peak height (the lift's end, as for released cycles),
    or -1 when the arm did not rise by ``min_lift_m`` or the peak is the window's end (no carry after it)."""
    h = height[a:b]
    rise = float(h.max() - h[0])
    if rise < cfg.min_lift_m:
        return -1
    first = int(np.argmax(h >= h[0] + 0.95 * rise))
    return a + max(first, 1) if a + max(first, 1) < b - 1 else -1


def _cycle_segments(
    c: _Cycle,
    cursor: int,
    ep: EpisodeLabels,
    segs: list[Segment],
    height: np.ndarray,
    near: str | None,
    cfg: EventConfig,
    over: str | None = None,
) -> int:
    """Append one cycle's segments to ``segs`` from frame ``cursor`` on (``height``: the episode's); returns
    the frame the next segment starts at. Reorientations and warnings go to ``ep``. ``over``: the object a
    "move X over Y" episode carries X over (the held tail after the lift becomes "move X over Y")."""
    obj = str(ep.object)
    segs.append(
        Segment("grasp", cursor, c.grasp_end, _instruction("grasp", obj, c.approach), approach=c.approach)
    )
    cursor = c.grasp_end
    if not c.released and not c.held_to_end:
        return cursor
    for start, end, direction in c.reorientations:
        # a lift before the turn when the arm rose, else the short hold before it belongs to the turn
        start, end = max(start + c.grasp, cursor), end + c.grasp
        if start > cursor:
            if height[cursor:start].max() - height[cursor] >= cfg.min_lift_m:
                segs.append(Segment("lift", cursor, start, _instruction("lift", obj)))
            else:
                start = cursor
        end = min(max(end, start + 1), c.hold_end)
        if end <= start:
            continue
        segs.append(
            Segment("reorient", start, end, _instruction("reorient", obj, direction), direction=direction)
        )
        ep.reorientations.append({"start": start, "end": end, "direction": direction})
        cursor = end
    if not c.released:
        if cursor < ep.length:  # held to the end after the grasp segment (and any turns)
            if not c.reorientations and not c.rose_when_held:
                ep.warnings.append(
                    f"held from frame {c.grasp} to the end without lifting by {cfg.min_lift_m} m"
                )
            split = _carry_start(height, cursor, ep.length, cfg) if over and not c.reorientations else -1
            if split > cursor:  # "move X over Y": the rise is the lift, the carry after its peak the move
                segs.append(Segment("lift", cursor, split, _instruction("lift", obj)))
                segs.append(Segment("move", split, ep.length, _instruction("move", obj, over)))
            else:
                segs.append(Segment("lift", cursor, ep.length, _instruction("lift", obj)))
            cursor = ep.length
        return cursor
    if c.lift_peak >= 0 and not c.reorientations:
        segs.append(Segment("lift", cursor, c.lift_peak, _instruction("lift", obj)))
        cursor = c.lift_peak
    if c.place_end > cursor:
        segs.append(Segment("place", cursor, c.place_end, _instruction("place", obj, near)))
        cursor = c.place_end
    return cursor


def _label_episode(
    ep: EpisodeLabels,
    cycles: list[_Cycle],
    closed_at_start: bool,
    height: np.ndarray,
    near: str | None,
    cfg: EventConfig,
    over: str | None = None,
) -> EpisodeLabels:
    """Fill ``ep`` from its cycles (``height``: the episode's), or set ``skipped`` with the reason."""
    if ep.length < 2:
        ep.skipped = f"episode has {ep.length} frame(s); at least 2 are needed to see a grasp"
        return ep
    if not cycles:
        ep.skipped = (
            "no grasp: the gripper never went from open to closed"
            + (" (it is closed from the first frame)" if closed_at_start else "")
            + "; check the profile's gripper feature, open/closed values and thresholds"
        )
        return ep
    segs: list[Segment] = []
    cursor = 0
    for c in cycles:
        ep.grasps.append(
            GraspInfo(frame=c.grasp, vector=c.vector, anchor=ANCHOR_KEYS[c.anchor], approach=c.approach)
        )
        if c.approach not in templates.APPROACH_PHRASES:
            ep.skipped = (
                f"grasp at frame {c.grasp} has approach {c.approach!r} (anchor {ANCHOR_KEYS[c.anchor]}) with no "
                f"instruction phrase (known: {', '.join(templates.APPROACH_PHRASES)}); rename it in a label map "
                "(--label-map) or check the profile's approach_axis"
            )
            return ep
        if c.released:
            ep.release_frames.append(c.hold_end)
        cursor = _cycle_segments(c, cursor, ep, segs, height, near, cfg, over)
    if cursor < ep.length and segs:
        segs[-1].end = ep.length
    ep.segments = [s for s in segs if s.end > s.start]
    return ep


def _episode_cycles(
    cy: _Cycles,
    episode_start: np.ndarray,
    approach: np.ndarray,
    anchor_idx: np.ndarray,
    height: np.ndarray,
    fps: float,
    label_map: LabelMap,
    cfg: EventConfig,
) -> list[_Cycle]:
    """Every cycle's frames and events (vectorized over all cycles), relative to its episode start."""
    grasp_end = _grasp_segment_ends(height, cy, max(1, round(cfg.grasp_settle_s * fps)), cfg.lift_start_m)
    peak = _lift_peaks(height, cy, grasp_end, cfg.min_lift_m)
    release_settle = max(1, round(cfg.release_settle_s * fps))
    place_end = np.where(cy.is_last, cy.episode_stop, np.minimum(cy.hold_end + release_settle, cy.next_grasp))
    held = ~cy.released & (grasp_end < cy.episode_stop)
    names = [str(n) for n in label_map.names]
    columns = (
        cy.grasp - episode_start,
        anchor_idx[cy.grasp],
        cy.released,
        cy.hold_end - episode_start,
        grasp_end - episode_start,
        held,
        _rose_when_held_to_end(height, cy, grasp_end, held, cfg.min_lift_m),
        np.where(peak >= 0, peak - episode_start, -1),
        place_end - episode_start,
    )
    reos = _held_reorientations(approach, label_map.codes[anchor_idx], cy, fps, cfg)
    vectors = approach[cy.grasp].tolist()
    return [
        _Cycle(
            grasp=g,
            anchor=a,
            approach=names[a],
            vector=[round(v, 5) for v in vec],
            released=released,
            hold_end=hold_end,
            grasp_end=g_end,
            held_to_end=held,
            rose_when_held=rose,
            lift_peak=pk,
            place_end=p_end,
            reorientations=r,
        )
        for (g, a, released, hold_end, g_end, held, rose, pk, p_end), vec, r in zip(
            zip(*(col.tolist() for col in columns), strict=True), vectors, reos, strict=True
        )
    ]


def segment_episodes(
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
    """Segment the episodes ``[starts[i], stops[i])`` of global frame arrays (see the module docstring).

    ``state`` is the debounced gripper state (:func:`gripper_state`), ``anchor_idx`` the nearest anchor of
    every frame's ``approach`` vector, ``height`` the end-effector height. ``objs`` names each episode's
    object, ``nears`` its place target ("place X near Y"; default none), ``overs`` the object a held-to-the-end
    episode carries its object over ("move X over Y"; default none). An episode that cannot be labeled
    (shorter than 2 frames, without a grasp, or with a grasp approach that has no instruction phrase) comes
    back with ``skipped`` set to the reason instead of raising.
    """
    if not starts.size:
        return []
    cy = _find_cycles(state, starts, stops)
    cycles = _episode_cycles(cy, starts[cy.episode], approach, anchor_idx, height, fps, label_map, cfg)
    first = np.searchsorted(cy.episode, np.arange(starts.size)).tolist()
    count = np.bincount(cy.episode, minlength=starts.size).tolist()
    out: list[EpisodeLabels] = []
    for i, (a, b) in enumerate(zip(starts.tolist(), stops.tolist(), strict=True)):
        ep = EpisodeLabels(episode_index=int(episode_index[i]), length=b - a, task=tasks[i], object=objs[i])
        near = nears[i] if nears is not None else None
        over = overs[i] if overs is not None else None
        own = cycles[first[i] : first[i] + count[i]]
        out.append(_label_episode(ep, own, b > a and bool(state[a] == 1), height[a:b], near, cfg, over))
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
