"""Files that are never half-written, and names safe to use in paths and feature names.

Every writer in the project goes through :func:`atomic_write`: the content is written to a temporary file in
the destination's folder and moved into place with ``os.replace``, so a crash mid-write leaves the previous
file (or none), never a truncated one.
"""

from __future__ import annotations

import os
import re
import tempfile
from collections.abc import Callable
from pathlib import Path


def atomic_write(path: str | os.PathLike[str], write: Callable[[str], object], suffix: str = ".tmp") -> Path:
    """Call ``write(tmp_path)`` on a temporary file beside ``path``, then move it into place.

    Args:
        path: the destination; its folder is created when missing.
        write: writes the whole content to the path it is given (e.g. ``lambda p: np.savez(p, **arrays)``).
        suffix: the temporary file's suffix, for writers that add their own unless it is there (``.npz``).

    Returns:
        ``path`` as a :class:`~pathlib.Path`. The file gets ordinary permissions (``0o666`` less the umask);
        the temporary file is removed whatever happens.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return path


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_write`), flushed to disk before the move."""

    def write(tmp: str) -> None:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())

    return atomic_write(path, write)


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`atomic_write_bytes`)."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def slug(text: str, sep: str = "_", lower: bool = False, max_len: int | None = None) -> str:
    """``text`` with every run of characters other than ASCII letters and digits replaced by ``sep``.

    ``slug("pink cup") == "pink_cup"`` (feature, MuJoCo and scene-node names cannot hold spaces);
    ``slug("Pour the balls!", "-", lower=True, max_len=48) == "pour-the-balls"`` (a folder name). Leading
    and trailing separators are stripped before ``max_len`` cuts.
    """
    out = re.sub(r"[^A-Za-z0-9]+", sep, text.lower() if lower else text).strip(sep)
    return out if max_len is None else out[:max_len]
