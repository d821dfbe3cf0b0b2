"""The relabeling report: one self-contained HTML file with PNG figures (matplotlib, Agg backend).

Contents: event counts (grasps, releases, reorientations by direction, lifts, places), the approach-label
distribution, a 3D plot of grasp approach vectors coloured by label, per-episode timelines (first
``max_timelines`` episodes) and the table of skipped episodes with their reasons.
"""

from __future__ import annotations

import base64
import html
import io
from collections import Counter
from pathlib import Path

import numpy as np

from relabel.events import EpisodeLabels
from steer_common.files import atomic_write_bytes, atomic_write_text

LABEL_COLORS = {"grasp": "#1f77b4", "lift": "#2ca02c", "reorient": "#ff7f0e", "place": "#9467bd"}
APPROACH_COLORS = {"top-down": "#d62728", "side": "#1f77b4", "diagonal": "#2ca02c"}


def _png(fig: object) -> str:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")  # type: ignore[attr-defined]
    plt.close(fig)  # type: ignore[arg-type]
    return base64.b64encode(buf.getvalue()).decode()


def event_counts(episodes: list[EpisodeLabels]) -> dict[str, int]:
    """Counts of detected events and segment labels over labeled episodes."""
    c: Counter[str] = Counter()
    for e in episodes:
        if e.skipped:
            continue
        c["grasp events"] += len(e.grasps)
        c["release events"] += len(e.release_frames)
        for r in e.reorientations:
            c[f"reorient to {r['direction']}"] += 1
        for s in e.segments:
            if s.label in ("lift", "place"):
                c[f"{s.label} segments"] += 1
    return dict(c)


def grasp_vectors_figure(
    vectors: np.ndarray, labels: list[str], title: str = "grasp approach vectors"
) -> object:
    """3D scatter of unit approach vectors coloured by approach label."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(5, 5))
    ax = fig.add_subplot(111, projection="3d")
    for name in sorted(set(labels)):
        m = np.asarray([lab == name for lab in labels])
        if m.any():
            v = vectors[m]
            ax.scatter(
                v[:, 0], v[:, 1], v[:, 2], s=8, label=f"{name} ({m.sum()})", color=APPROACH_COLORS.get(name)
            )
    ax.set_xlim(-1, 1)
    ax.set_ylim(-1, 1)
    ax.set_zlim(-1, 1)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")
    ax.set_title(title)
    if labels:
        ax.legend(loc="upper left", fontsize=7)
    return fig


def write_report(
    out_dir: Path,
    episodes: list[EpisodeLabels],
    *,
    title: str = "STEER relabel report",
    max_timelines: int = 40,
) -> Path:
    """Write ``report.html`` (and the PNGs beside it) into ``out_dir``; returns the HTML path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    labeled = [e for e in episodes if not e.skipped]
    skipped = [e for e in episodes if e.skipped]
    images: dict[str, str] = {}

    counts = event_counts(episodes)
    fig, ax = plt.subplots(figsize=(6, 3))
    if counts:
        ax.barh(list(counts), list(counts.values()), color="#4c72b0")
    ax.set_title("event counts")
    images["events"] = _png(fig)

    approaches = [g.approach for e in labeled for g in e.grasps]
    dist = Counter(approaches)
    seg_dist = Counter(s.label for e in labeled for s in e.segments)
    fig, axes = plt.subplots(1, 2, figsize=(8, 3))
    axes[0].bar(list(dist), list(dist.values()), color=[APPROACH_COLORS.get(k, "#777") for k in dist])
    axes[0].set_title("approach labels")
    axes[1].bar(
        list(seg_dist), list(seg_dist.values()), color=[LABEL_COLORS.get(k, "#777") for k in seg_dist]
    )
    axes[1].set_title("segment labels")
    images["labels"] = _png(fig)

    vecs = np.asarray([g.vector for e in labeled for g in e.grasps]).reshape(-1, 3)
    images["vectors"] = _png(grasp_vectors_figure(vecs, approaches))

    shown = labeled[:max_timelines]
    fig, ax = plt.subplots(figsize=(9, 0.3 * len(shown) + 1))
    for row, e in enumerate(shown):
        for s in e.segments:
            ax.barh(
                row, s.end - s.start, left=s.start, color=LABEL_COLORS.get(s.label, "#777"), edgecolor="white"
            )
        for g in e.grasp_frames:
            ax.plot([g], [row], "k|", markersize=10)
        for r in e.release_frames:
            ax.plot([r], [row], "kx", markersize=5)
    ax.set_yticks(range(len(shown)))
    ax.set_yticklabels([f"ep {e.episode_index}" for e in shown], fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("frame (| grasp, x release)")
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in LABEL_COLORS.values()]
    ax.legend(handles, list(LABEL_COLORS), loc="lower right", fontsize=7)
    ax.set_title(f"per-episode timelines (first {len(shown)} of {len(labeled)} labeled)")
    images["timelines"] = _png(fig)

    for name, data in images.items():
        atomic_write_bytes(out_dir / f"report_{name}.png", base64.b64decode(data))

    rows = "".join(
        f"<tr><td>{e.episode_index}</td><td>{html.escape(e.task)}</td><td>{html.escape(e.skipped or '')}</td></tr>"
        for e in skipped
    )
    warn_rows = "".join(
        f"<tr><td>{e.episode_index}</td><td>{html.escape(w)}</td></tr>" for e in labeled for w in e.warnings
    )
    body = f"""<!doctype html><html><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body{{font-family:sans-serif;margin:2em}} td,th{{border:1px solid #ccc;padding:2px 6px}}
table{{border-collapse:collapse}}</style></head><body>
<h1>{html.escape(title)}</h1>
<p>{len(episodes)} episodes: {len(labeled)} labeled, {len(skipped)} skipped;
{sum(e.length for e in labeled)} labeled frames.</p>
<h2>Event counts</h2><img src="data:image/png;base64,{images["events"]}">
<h2>Label distribution</h2><img src="data:image/png;base64,{images["labels"]}">
<h2>Grasp approach vectors</h2><img src="data:image/png;base64,{images["vectors"]}">
<h2>Per-episode timelines</h2><img src="data:image/png;base64,{images["timelines"]}">
<h2>Skipped episodes ({len(skipped)})</h2>
<table><tr><th>episode</th><th>task</th><th>reason</th></tr>{rows}</table>
<h2>Warnings</h2><table><tr><th>episode</th><th>warning</th></tr>{warn_rows}</table>
</body></html>"""
    return atomic_write_text(out_dir / "report.html", body)
