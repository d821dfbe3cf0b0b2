"""Scoring against the collector's ground-truth sidecar (``groundtruth.jsonl``, one JSON object per episode).

Metrics:

* event precision / recall of grasp and release frames, a detection matching a true event within ``±k``
  frames (greedy one-to-one matching in time order);
* approach accuracy: per matched grasp, our approach name against the true grasp segment's ``approach``
  (the episode's ``approach`` when the segment has none);
* reorientation direction accuracy over matched reorientations (true segment and ours overlapping);
* frame label accuracy: fraction of frames whose segment label (grasp/lift/reorient/place) agrees.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from relabel.errors import ScoreError
from relabel.events import EpisodeLabels


@dataclass
class Score:
    """Aggregated scores (fractions in ``[0, 1]``; ``nan``-free: empty sets count as 1.0)."""

    tolerance: int
    episodes_scored: int
    episodes_missing: int
    grasp_precision: float
    grasp_recall: float
    release_precision: float
    release_recall: float
    event_precision: float
    event_recall: float
    approach_accuracy: float
    reorient_direction_accuracy: float
    frame_label_accuracy: float
    counts: dict[str, int]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def format(self) -> str:
        lines = [
            f"scored {self.episodes_scored} episodes (missing from labels: {self.episodes_missing}), "
            f"tolerance ±{self.tolerance} frames",
            f"  grasp    precision {self.grasp_precision:.3f}  recall {self.grasp_recall:.3f}",
            f"  release  precision {self.release_precision:.3f}  recall {self.release_recall:.3f}",
            f"  events   precision {self.event_precision:.3f}  recall {self.event_recall:.3f}",
            f"  approach accuracy {self.approach_accuracy:.3f}",
            f"  reorientation direction accuracy {self.reorient_direction_accuracy:.3f}",
            f"  frame label accuracy {self.frame_label_accuracy:.3f}",
        ]
        return "\n".join(lines)


def load_sidecar(path: str | Path) -> dict[int, dict[str, Any]]:
    """Read ``groundtruth.jsonl`` into ``episode_index -> record``.

    Raises:
        ScoreError: missing file or malformed line (the message gives the line number).
    """
    p = Path(path)
    if not p.is_file():
        raise ScoreError(
            f"ground-truth sidecar {p} does not exist (the collector writes <dataset>/groundtruth.jsonl)"
        )
    out: dict[int, dict[str, Any]] = {}
    for i, line in enumerate(p.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
            out[int(rec["episode_index"])] = rec
        except (ValueError, KeyError, TypeError) as exc:
            raise ScoreError(f"{p}:{i}: not a ground-truth record with an episode_index ({exc})") from exc
    return out


def match_events(pred: list[int], true: list[int], k: int) -> list[tuple[int, int]]:
    """Greedy one-to-one matches ``(pred_i, true_j)`` with ``|pred - true| <= k``, closest first."""
    pairs = sorted(
        ((abs(p - t), i, j) for i, p in enumerate(pred) for j, t in enumerate(true) if abs(p - t) <= k)
    )
    used_p: set[int] = set()
    used_t: set[int] = set()
    out: list[tuple[int, int]] = []
    for _, i, j in pairs:
        if i not in used_p and j not in used_t:
            used_p.add(i)
            used_t.add(j)
            out.append((i, j))
    return out


def _ratio(a: int, b: int) -> float:
    return 1.0 if b == 0 else a / b


def score(episodes: list[EpisodeLabels], truth: dict[int, dict[str, Any]], tolerance: int = 3) -> Score:
    """Compare labels with ground truth (see the module docstring)."""
    by_ep = {e.episode_index: e for e in episodes}
    c = dict.fromkeys(
        [
            "grasp_tp",
            "grasp_pred",
            "grasp_true",
            "release_tp",
            "release_pred",
            "release_true",
            "approach_ok",
            "approach_n",
            "reorient_ok",
            "reorient_n",
            "frames_ok",
            "frames_n",
        ],
        0,
    )
    missing = 0
    for ep, gt in truth.items():
        e = by_ep.get(ep)
        if e is None:
            missing += 1
            continue
        pred_g = [] if e.skipped else e.grasp_frames
        pred_r = [] if e.skipped else e.release_frames
        true_g = list(gt.get("grasp_frames", []))
        true_r = list(gt.get("release_frames", []))
        mg = match_events(pred_g, true_g, tolerance)
        mr = match_events(pred_r, true_r, tolerance)
        c["grasp_tp"] += len(mg)
        c["grasp_pred"] += len(pred_g)
        c["grasp_true"] += len(true_g)
        c["release_tp"] += len(mr)
        c["release_pred"] += len(pred_r)
        c["release_true"] += len(true_r)
        true_grasp_segs = [s for s in gt.get("segments", []) if s.get("label") == "grasp"]
        for i, j in mg:
            want = true_grasp_segs[j].get("approach") if j < len(true_grasp_segs) else None
            want = want or gt.get("approach")
            c["approach_n"] += 1
            c["approach_ok"] += int(e.grasps[i].approach == want)
        if not e.skipped:
            for ts in (s for s in gt.get("segments", []) if s.get("label") == "reorient"):
                ours = [
                    s
                    for s in e.segments
                    if s.label == "reorient" and s.start < ts["end"] and s.end > ts["start"]
                ]
                c["reorient_n"] += 1
                c["reorient_ok"] += int(bool(ours) and ours[0].direction == ts.get("direction"))
        length = int(gt.get("length", e.length))
        true_lab = [""] * length
        for s in gt.get("segments", []):
            true_lab[s["start"] : s["end"]] = [s["label"]] * (s["end"] - s["start"])
        ours_lab = [""] * length
        if not e.skipped:
            for s in e.segments:
                ours_lab[s.start : min(s.end, length)] = [s.label] * (min(s.end, length) - s.start)
        c["frames_n"] += length
        c["frames_ok"] += sum(1 for a, b in zip(true_lab, ours_lab, strict=True) if a == b and a)
    return Score(
        tolerance=tolerance,
        episodes_scored=len(truth) - missing,
        episodes_missing=missing,
        grasp_precision=_ratio(c["grasp_tp"], c["grasp_pred"]),
        grasp_recall=_ratio(c["grasp_tp"], c["grasp_true"]),
        release_precision=_ratio(c["release_tp"], c["release_pred"]),
        release_recall=_ratio(c["release_tp"], c["release_true"]),
        event_precision=_ratio(c["grasp_tp"] + c["release_tp"], c["grasp_pred"] + c["release_pred"]),
        event_recall=_ratio(c["grasp_tp"] + c["release_tp"], c["grasp_true"] + c["release_true"]),
        approach_accuracy=_ratio(c["approach_ok"], c["approach_n"]),
        reorient_direction_accuracy=_ratio(c["reorient_ok"], c["reorient_n"]),
        frame_label_accuracy=_ratio(c["frames_ok"], c["frames_n"]),
        counts=c,
    )
