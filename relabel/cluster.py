"""Cluster review, as in the STEER paper: cluster a sample of grasp approach vectors and name the clusters.

:func:`review` samples up to ``sample`` grasps, runs spherical k-means (cosine, numpy, deterministic seed) with
``k`` clusters, and writes into ``out_dir``:

* ``label_map.json``: ``{"version": 1, "clusters": [{"id", "centroid", "count", "anchor", "name", "examples"}]}``
  where ``name`` is pre-filled from the default anchor names; the user edits the names, then passes the
  file to later runs with ``--label-map`` (every anchor takes the name of the nearest named centroid);
* ``clusters.png``: the 3D plot of the sampled approach vectors coloured by cluster, centroids marked;
* ``review.html``: the plot beside a table of the clusters (id, count, anchor, suggested name, examples) and,
  when ``dataset`` is given and has camera features (video or image), ``thumbs/cluster_XX.png``: a strip of
  each cluster's example frames at grasp time, one row per camera (:mod:`relabel.thumbnails`).

Each cluster lists up to ``examples`` ``(episode, frame)`` grasp examples.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from relabel.anchors import ANCHOR_KEYS, DEFAULT_ANCHOR_NAMES, nearest_anchor
from relabel.events import EpisodeLabels
from steer_common.files import atomic_write, atomic_write_text


def spherical_kmeans(x: np.ndarray, k: int, iters: int = 50, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Cluster unit vectors by cosine: returns ``(centroids (k, 3), assignment (N,))``."""
    rng = np.random.default_rng(seed)
    k = max(1, min(k, len(x)))
    # k-means++ style seeding on cosine distance
    cents = [x[rng.integers(len(x))]]
    for _ in range(1, k):
        # a vector's cosine with itself can round to just above 1: its distance is 0, not -2e-16
        d = np.maximum(0.0, 1.0 - np.max(x @ np.asarray(cents).T, axis=1))
        p = d / d.sum() if d.sum() > 0 else None
        cents.append(x[rng.choice(len(x), p=p)])
    c = np.asarray(cents)
    assign = np.zeros(len(x), dtype=np.int64)
    for _ in range(iters):
        new = np.argmax(x @ c.T, axis=1)
        for j in range(k):
            m = new == j
            if m.any():
                v = x[m].sum(axis=0)
                c[j] = v / max(np.linalg.norm(v), 1e-12)
        if np.array_equal(new, assign):
            break
        assign = new
    return c, assign


def review(
    episodes: list[EpisodeLabels],
    out_dir: str | Path,
    *,
    k: int = 20,
    sample: int = 1000,
    seed: int = 0,
    dataset: str | Path | None = None,
    examples: int = 4,
) -> Path:
    """Write the review files (see the module docstring); returns the label-map path.

    ``dataset``: the labeled dataset's root, for frame thumbnails at grasp time (none without it).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    grasps = [(e.episode_index, g) for e in episodes for g in e.grasps]
    rng = np.random.default_rng(seed)
    if len(grasps) > sample:
        idx = np.sort(rng.choice(len(grasps), sample, replace=False))
        grasps = [grasps[i] for i in idx]
    if not grasps:
        empty = {"version": 1, "clusters": [], "anchors": DEFAULT_ANCHOR_NAMES}
        return atomic_write_text(out / "label_map.json", json.dumps(empty, indent=2))
    x = np.asarray([g.vector for _, g in grasps], dtype=np.float64)
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    cents, assign = spherical_kmeans(x, k, seed=seed)
    anchors = nearest_anchor(cents)
    clusters: list[dict[str, Any]] = []
    for j in range(len(cents)):
        members = np.flatnonzero(assign == j)
        if members.size == 0:
            continue
        key = ANCHOR_KEYS[int(anchors[j])]
        clusters.append(
            {
                "id": j,
                "centroid": [round(float(v), 4) for v in cents[j]],
                "count": int(members.size),
                "anchor": key,
                "name": DEFAULT_ANCHOR_NAMES[key],
                "examples": [[int(grasps[i][0]), int(grasps[i][1].frame)] for i in members[:examples]],
            }
        )
    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(111, projection="3d")
    cmap = plt.get_cmap("tab20")
    for j, cl in enumerate(clusters):
        m = assign == cl["id"]
        ax.scatter(
            x[m, 0],
            x[m, 1],
            x[m, 2],
            s=6,
            color=cmap(j % 20),
            label=f"{cl['id']}: {cl['name']} ({cl['count']})",
        )
        cx, cy, cz = cl["centroid"]
        ax.scatter([cx], [cy], [cz], s=80, marker="*", color=cmap(j % 20), edgecolor="k")
    ax.set_xlim(-1, 1)
    ax.set_ylim(-1, 1)
    ax.set_zlim(-1, 1)
    ax.legend(fontsize=6, loc="upper left")
    ax.set_title("grasp approach clusters (edit names in label_map.json)")
    atomic_write(
        out / "clusters.png", lambda p: fig.savefig(p, format="png", dpi=90, bbox_inches="tight"), ".png"
    )
    plt.close(fig)
    thumbs, problems = _thumbnails(out, clusters, dataset)
    _write_html(out, clusters, thumbs, problems)
    note = "edit each cluster's 'name' (top-down, side, diagonal, ...) and pass this file with --label-map"
    label_map = {"version": 1, "note": note, "clusters": clusters}
    return atomic_write_text(out / "label_map.json", json.dumps(label_map, indent=2))


def _thumbnails(
    out: Path, clusters: list[dict[str, Any]], dataset: str | Path | None
) -> tuple[dict[int, str], list[str]]:
    """Write ``thumbs/cluster_XX.png`` per cluster (rows: cameras, columns: examples); returns id -> file."""
    if dataset is None:
        return {}, []
    from PIL import Image

    from relabel.thumbnails import camera_keys, grasp_frames, thumbnail_strip
    from steer_common.lerobot_io import open_layout

    layout = open_layout(dataset)
    keys = camera_keys(layout)
    if not keys:
        return {}, ["the dataset has no video or image features: no thumbnails"]
    wanted = [tuple(ex) for cl in clusters for ex in cl["examples"]]
    frames, problems = grasp_frames(layout, wanted, keys)
    files: dict[int, str] = {}
    (out / "thumbs").mkdir(exist_ok=True)
    for cl in clusters:
        rows = []
        for key in keys:
            imgs = [frames[tuple(ex)][key] for ex in cl["examples"] if key in frames.get(tuple(ex), {})]
            if imgs:
                rows.append(thumbnail_strip(imgs))
        if not rows:
            continue
        width = max(r.shape[1] for r in rows)
        grid = np.full((sum(r.shape[0] for r in rows) + 4 * (len(rows) - 1), width, 3), 255, dtype=np.uint8)
        y = 0
        for r in rows:
            grid[y : y + r.shape[0], : r.shape[1]] = r
            y += r.shape[0] + 4
        name = f"thumbs/cluster_{cl['id']:02d}.png"
        image = Image.fromarray(grid)
        atomic_write(out / name, lambda p, image=image: image.save(p, format="PNG"), ".png")
        files[cl["id"]] = name
    return files, problems


def _write_html(
    out: Path, clusters: list[dict[str, Any]], thumbs: dict[int, str], problems: list[str]
) -> Path:
    import html

    rows = "".join(
        f"<tr><td>{cl['id']}</td><td>{cl['count']}</td><td>{cl['anchor']}</td><td>{html.escape(cl['name'])}</td>"
        f"<td>{', '.join(f'ep {e} frame {f}' for e, f in cl['examples'])}</td>"
        + (f'<td><img src="{thumbs[cl["id"]]}"></td>' if cl["id"] in thumbs else "<td>(no frames)</td>")
        + "</tr>"
        for cl in clusters
    )
    notes = "".join(f"<li>{html.escape(p)}</li>" for p in problems[:20])
    body = f"""<!doctype html><html><head><meta charset="utf-8"><title>STEER cluster review</title>
<style>body{{font-family:sans-serif;margin:2em}} td,th{{border:1px solid #ccc;padding:2px 6px;vertical-align:top}}
table{{border-collapse:collapse}} .row{{display:flex;gap:2em;align-items:flex-start}}</style></head><body>
<h1>Grasp approach clusters</h1>
<p>Name each cluster in <code>label_map.json</code> (its <code>name</code> field), then pass the file with
<code>--label-map</code>. Thumbnails show example frames at grasp time, one row per camera.</p>
<div class="row"><img src="clusters.png">
<table><tr><th>cluster</th><th>grasps</th><th>anchor</th><th>name</th><th>examples</th><th>frames at grasp</th></tr>
{rows}</table></div>
{f"<h2>Notes</h2><ul>{notes}</ul>" if notes else ""}
</body></html>"""
    return atomic_write_text(out / "review.html", body)
