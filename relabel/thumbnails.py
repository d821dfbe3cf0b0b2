"""Frame thumbnails for the cluster review: decode chosen ``(episode, frame)`` images from a LeRobot v3 dataset.

Camera features are either ``video`` (frames live in ``videos/<key>/chunk-XXX/file-XXX.mp4``, many episodes per
file; ``meta/episodes`` gives each episode's file and ``from_timestamp``), decoded with PyAV (installed with
lerobot), or ``image`` (PNG/JPEG bytes in the data parquet), decoded with Pillow. Only the requested frames
are decoded: one seek per frame, no pass over whole videos.
"""

from __future__ import annotations

import io
from collections import defaultdict
from pathlib import Path

import numpy as np

from steer_common.lerobot_io import DatasetLayout, open_layout


def camera_keys(layout: DatasetLayout) -> list[str]:
    """Features holding camera frames (``video`` or ``image`` dtype)."""
    return [k for k, v in layout.features.items() if v.get("dtype") in ("video", "image")]


def _episode_meta(layout: DatasetLayout, columns: list[str]) -> dict[int, dict]:
    import pyarrow.parquet as pq

    out: dict[int, dict] = {}
    for p in layout.episode_files:
        pf = pq.ParquetFile(p)
        have = [c for c in ["episode_index", *columns] if c in pf.schema_arrow.names]
        for row in pf.read(columns=have).to_pylist():
            out[int(row["episode_index"])] = row
    return out


def _decode_video(path: Path, times: list[float], fps: float) -> dict[float, np.ndarray]:
    """RGB frames of ``path`` at each of ``times`` (seconds in the file): the first frame at or after ``t``."""
    import av

    got: dict[float, np.ndarray] = {}
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        tb = float(stream.time_base)
        for t in sorted(set(times)):
            container.seek(max(0, int(t / tb)), stream=stream, backward=True, any_frame=False)
            for frame in container.decode(stream):
                if frame.pts is None or frame.pts * tb >= t - 0.5 / fps:
                    got[t] = frame.to_ndarray(format="rgb24")
                    break
    return got


def grasp_frames(
    root: str | Path | DatasetLayout, examples: list[tuple[int, int]], keys: list[str] | None = None
) -> tuple[dict[tuple[int, int], dict[str, np.ndarray]], list[str]]:
    """Decode the frames ``(episode, frame)`` of every camera; returns ``(frames, problems)``.

    ``frames[(episode, frame)][camera] = (H, W, 3) uint8``. A camera that cannot be decoded is skipped and
    named in ``problems`` (the review still works without its thumbnails).
    """
    layout = root if isinstance(root, DatasetLayout) else open_layout(root)
    keys = camera_keys(layout) if keys is None else keys
    out: dict[tuple[int, int], dict[str, np.ndarray]] = defaultdict(dict)
    problems: list[str] = []
    if not keys or not examples:
        return {}, problems
    fps = layout.fps
    video = [k for k in keys if layout.features[k].get("dtype") == "video"]
    image = [k for k in keys if layout.features[k].get("dtype") == "image"]
    cols = [f"videos/{k}/{c}" for k in video for c in ("chunk_index", "file_index", "from_timestamp")]
    meta = _episode_meta(layout, [*cols, "dataset_from_index", "data/chunk_index", "data/file_index"])
    tmpl = layout.info.get(
        "video_path", "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
    )
    for key in video:
        by_file: dict[Path, list[tuple[tuple[int, int], float]]] = defaultdict(list)
        for ep, fr in examples:
            m = meta.get(ep)
            if m is None or m.get(f"videos/{key}/file_index") is None:
                problems.append(f"{key}: episode {ep} has no video entry in meta/episodes")
                continue
            path = layout.root / tmpl.format(
                video_key=key,
                chunk_index=int(m[f"videos/{key}/chunk_index"]),
                file_index=int(m[f"videos/{key}/file_index"]),
            )
            t = float(m[f"videos/{key}/from_timestamp"]) + fr / fps
            by_file[path].append(((ep, fr), t))
        for path, reqs in by_file.items():
            try:
                frames = _decode_video(path, [t for _, t in reqs], fps)
            except Exception as exc:  # a broken or missing video only costs its thumbnails
                problems.append(f"{key}: cannot decode {path.name}: {exc}")
                continue
            for ex, t in reqs:
                if t in frames:
                    out[ex][key] = frames[t]
    if image:
        import pyarrow as pa
        import pyarrow.compute as pc
        import pyarrow.parquet as pq
        from PIL import Image

        tmpl_d = layout.info.get("data_path", "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet")
        by_file_i: dict[Path, list[tuple[tuple[int, int], int]]] = defaultdict(list)
        for ep, fr in examples:
            m = meta.get(ep)
            if m is None or m.get("dataset_from_index") is None:
                problems.append(f"images: episode {ep} has no dataset_from_index in meta/episodes")
                continue
            path = layout.root / tmpl_d.format(
                chunk_index=int(m.get("data/chunk_index") or 0), file_index=int(m.get("data/file_index") or 0)
            )
            by_file_i[path].append(((ep, fr), int(m["dataset_from_index"]) + fr))
        for path, reqs in by_file_i.items():
            try:
                t = pq.read_table(path, columns=["index", *image])
                want = [g for _, g in reqs]
                t = t.filter(pc.is_in(t.column("index"), value_set=pa.array(want, pa.int64())))
                rows = {int(r["index"]): r for r in t.to_pylist()}
            except Exception as exc:
                problems.append(f"images: cannot read {path.name}: {exc}")
                continue
            for ex, g in reqs:
                for key in image:
                    cell = (rows.get(g) or {}).get(key)
                    data = cell.get("bytes") if isinstance(cell, dict) else None
                    if data:
                        out[ex][key] = np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))
    return dict(out), problems


def thumbnail_strip(images: list[np.ndarray], height: int = 96, pad: int = 4) -> np.ndarray:
    """Images side by side, each scaled to ``height`` pixels (nearest neighbour), on a white background."""
    from PIL import Image

    tiles = []
    for img in images:
        h, w = img.shape[:2]
        nw = max(1, round(w * height / h))
        tiles.append(np.asarray(Image.fromarray(img).resize((nw, height), Image.NEAREST)))
    if not tiles:
        return np.full((height, height, 3), 255, dtype=np.uint8)
    width = sum(t.shape[1] for t in tiles) + pad * (len(tiles) - 1)
    strip = np.full((height, width, 3), 255, dtype=np.uint8)
    x = 0
    for t in tiles:
        strip[:, x : x + t.shape[1]] = t
        x += t.shape[1] + pad
    return strip
