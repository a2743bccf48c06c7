"""Atomic file writes for files that users keep.

Each helper writes to a temporary file in the destination folder, flushes and fsyncs it, then
renames it over the destination with ``os.replace`` (atomic on POSIX and Windows). A reader never
sees a half-written file; on any error the temporary file is removed and the old file (if any)
is left untouched. Parent folders are created as needed.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import numpy as np

__all__ = [
    "atomic_path",
    "write_bytes_atomic",
    "write_json_atomic",
    "write_npz_atomic",
    "write_text_atomic",
]


def _write_with(path: str | os.PathLike, writer: Callable[[IO[bytes]], Any]) -> Path:
    """Run ``writer(fileobj)`` on a temp file beside ``path``, then move it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            writer(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically. Returns the path."""
    return _write_with(path, lambda f: f.write(data))


def write_text_atomic(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (UTF-8 by default). Returns the path."""
    return write_bytes_atomic(path, text.encode(encoding))


def _json_default(o: Any) -> Any:
    """Make numpy scalars/arrays and paths JSON-serialisable."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, os.PathLike):
        return os.fspath(o)
    if isinstance(o, set | frozenset):
        return sorted(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def write_json_atomic(path: str | os.PathLike, obj: Any, indent: int | None = 2) -> Path:
    """Write ``obj`` as JSON atomically (numpy values and paths converted; NaN/inf -> null)."""
    text = json.dumps(_sanitize(obj), indent=indent, default=_json_default, allow_nan=False)
    return write_text_atomic(path, text + "\n")


def _sanitize(obj: Any) -> Any:
    """Replace non-finite floats by None so the JSON stays standard (no NaN/Infinity tokens)."""
    if isinstance(obj, float | np.floating):
        f = float(obj)
        return f if np.isfinite(f) else None
    if isinstance(obj, dict):
        return {str(k): _sanitize(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_sanitize(v) for v in obj]
    if isinstance(obj, np.ndarray) and obj.dtype.kind == "f":
        return [_sanitize(v) for v in obj.tolist()]
    return obj


def write_npz_atomic(path: str | os.PathLike, compressed: bool = False, **arrays: Any) -> Path:
    """Write ``arrays`` to an ``.npz`` file atomically (``np.savez``; ``compressed=True`` for
    ``np.savez_compressed``). Lists of strings are stored as unicode arrays. The file name is
    used as given (numpy's automatic ``.npz`` suffix is not applied)."""
    save: Callable[..., None] = np.savez_compressed if compressed else np.savez
    prepared = {k: np.asarray(v) for k, v in arrays.items()}

    return _write_with(path, lambda f: save(f, **prepared))


def atomic_path(path: str | os.PathLike) -> _AtomicPath:
    """Context manager for writers that need a file *name* (ffmpeg, rerun, ...)::

    with atomic_path("out.mp4") as tmp:
        write_video(tmp)          # writes the temp file
    # now moved to out.mp4; removed if the block raised
    """
    return _AtomicPath(Path(path))


class _AtomicPath:
    def __init__(self, path: Path) -> None:
        self.path = path
        self.tmp: Path | None = None

    def __enter__(self) -> Path:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(
            prefix=f".{self.path.stem}.", suffix=".tmp" + self.path.suffix, dir=self.path.parent
        )
        os.close(fd)
        self.tmp = Path(tmp)
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> None:
        assert self.tmp is not None
        if exc_type is None:
            os.chmod(self.tmp, 0o644)
            os.replace(self.tmp, self.path)
        else:
            try:
                os.unlink(self.tmp)
            except FileNotFoundError:
                pass
