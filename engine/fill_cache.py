"""Filled particles and mesh part names kept on disk between runs.

Running ``simulate`` again after editing a timeline, a prompt or a material value fills the same
particles from the same meshes. The fill and the mesh reading (trimesh's import alone is about half
a second) are then skipped: the particle set is read back from a file keyed by everything the fill
depends on:

- each mesh file's content (SHA-256 of its bytes, not its name or date; a .gltf's external
  buffers too), the object's name, part names, position, rotation, scale, size and up axis;
- the whole ``sim`` block and each object's motion as the fitted domain sees it (velocity, pins,
  the timeline's impulses and accelerations, gravity changes), since they size the domain;
- the source of the modules that read meshes and fill them, and the versions of numpy, trimesh,
  embreex and libigl, so a new version of any of them fills anew.

The files live in ``$PHYSCHOREO_CACHE/fill`` (default ``~/.cache/physchoreo/fill``); at most
``MAX_ENTRIES`` of them and ``MAX_BYTES`` in all are kept, the least recently used dropped
first. ``PHYSCHOREO_FILL_CACHE=0`` turns the cache off. A file that cannot be read is ignored
and filled anew; writes are atomic.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from .fields import ParticleSet

#: Entries kept, and their total size at most (a particle set takes about 37 bytes a particle:
#: 0.2 MB for the default demo, 7 MB at 200,000 particles).
MAX_ENTRIES = 64
MAX_BYTES = 256 << 20
MAX_NAME_FILES = 256
_FORMAT = 1
_CODE = ("meshes.py", "particles.py", "domain.py", "fields.py", "fill_cache.py")
_LIBS = ("numpy", "trimesh", "embreex", "libigl")
_DIGESTS: dict[tuple[str, int, int], str] = {}
_CODE_DIGEST: list[str] = []


def enabled() -> bool:
    return os.environ.get("PHYSCHOREO_FILL_CACHE", "1").strip() not in ("0", "off", "false", "no")


def cache_dir() -> Path:
    root = os.environ.get("PHYSCHOREO_CACHE")
    return (Path(root) if root else Path.home() / ".cache" / "physchoreo") / "fill"


def file_digest(path: Path) -> str:
    """SHA-256 of a file's bytes (remembered per path, size and modification time)."""
    st = path.stat()
    key = (str(path.resolve()), st.st_size, st.st_mtime_ns)
    if key not in _DIGESTS:
        h = hashlib.sha256()
        with open(path, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
        if len(_DIGESTS) > 256:
            _DIGESTS.clear()
        _DIGESTS[key] = h.hexdigest()
    return _DIGESTS[key]


def mesh_digest(path: Path) -> str:
    """The digest of a mesh file and of the files it draws its geometry from (a .gltf's external
    buffers)."""
    d = file_digest(path)
    if path.suffix.lower() != ".gltf":
        return d
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        uris = [b.get("uri") for b in doc.get("buffers") or [] if isinstance(b, dict)]
    except (ValueError, AttributeError, TypeError):
        return d
    from urllib.parse import unquote

    extra = [
        file_digest(path.parent / unquote(u))
        for u in uris
        if isinstance(u, str) and not u.startswith("data:")
    ]
    return hashlib.sha256(" ".join([d, *extra]).encode()).hexdigest() if extra else d


def code_digest() -> str:
    """The fill's own code and libraries: a change to either fills anew."""
    if not _CODE_DIGEST:
        from importlib import metadata

        h = hashlib.sha256(f"format {_FORMAT}".encode())
        here = Path(__file__).resolve().parent
        for name in _CODE:
            h.update((here / name).read_bytes())
        for lib in _LIBS:
            try:
                h.update(f"{lib} {metadata.version(lib)}".encode())
            except metadata.PackageNotFoundError:
                h.update(f"{lib} -".encode())
        _CODE_DIGEST.append(h.hexdigest())
    return _CODE_DIGEST[0]


def _plain(v: Any) -> Any:
    """JSON-able form of scene values (tuples, numpy arrays, paths, dataclasses)."""
    if isinstance(v, np.ndarray):
        return [_plain(x) for x in v.tolist()]
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (np.floating, float)):
        return repr(float(v))  # exact
    if isinstance(v, (np.integer, int, bool, str)) or v is None:
        return v if not isinstance(v, np.integer) else int(v)
    if hasattr(v, "__dataclass_fields__"):
        return {k: _plain(getattr(v, k)) for k in v.__dataclass_fields__}
    return str(v)


def fill_key(scene: Any, timeline: Any = None) -> str | None:
    """The cache key of a scene's fill (None when the cache is off or a mesh cannot be read)."""
    if not enabled():
        return None
    from .domain import scene_motions

    try:
        objs = [
            {
                "name": o.name,
                "mesh": mesh_digest(Path(o.mesh)),
                "suffix": Path(o.mesh).suffix.lower(),
                "parts": [p.name for p in o.parts],
                "position": o.position,
                "rotation": o.rotation,
                "scale": o.scale,
                "size": o.size,
                "up": o.up_axis,
            }
            for o in scene.objects
        ]
        motions, gravity = scene_motions(scene, timeline)
    except OSError:
        return None
    doc = {"code": code_digest(), "objects": objs, "sim": scene.sim, "motions": motions, "gravity": gravity}
    return hashlib.sha256(json.dumps(_plain(doc), sort_keys=True).encode()).hexdigest()[:32]


_ARRAYS = ("x", "volume", "object", "part", "surface", "normal")


def load(key: str | None) -> ParticleSet | None:
    """The particle set stored under ``key``, or None (no entry, or one that cannot be read)."""
    if not key:
        return None
    path = cache_dir() / f"{key}.npz"
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            arrays = {k: np.array(z[k]) for k in _ARRAYS}
            domain = np.array(z["domain"]) if "domain" in z.files else None
        os.utime(path)  # recently used
    except (OSError, ValueError, KeyError):
        return None
    return ParticleSet(
        **arrays,
        object_names=list(meta["object_names"]),
        part_names=list(meta["part_names"]),
        spacing=float(meta["spacing"]),
        warnings=list(meta["warnings"]),
        domain=domain,
    )


def store(key: str | None, ps: ParticleSet) -> None:
    """Keep ``ps`` under ``key`` (atomic; a failure to write only costs the next run a fill)."""
    if not key:
        return
    d = cache_dir()
    meta = {
        "object_names": list(ps.object_names),
        "part_names": list(ps.part_names),
        "spacing": float(ps.spacing),
        "warnings": list(ps.warnings),
        "written": time.time(),
    }
    arrays: dict[str, Any] = {k: getattr(ps, k) for k in _ARRAYS}
    arrays["meta"] = np.array(json.dumps(meta))
    if ps.domain is not None:
        arrays["domain"] = np.asarray(ps.domain)
    tmp = d / f"{key}.{os.getpid()}.tmp.npz"
    try:
        d.mkdir(parents=True, exist_ok=True)
        np.savez(tmp, **arrays)
        os.replace(tmp, d / f"{key}.npz")
        _trim(d)
    except OSError:
        try:
            tmp.unlink()
        except OSError:
            pass


def _trim(d: Path) -> None:
    """Drop the least recently used entries past MAX_ENTRIES or MAX_BYTES (and part-name files
    past MAX_NAME_FILES)."""
    for pattern, keep, limit in (("*.npz", MAX_ENTRIES, MAX_BYTES), ("names-*.json", MAX_NAME_FILES, None)):
        files = []
        for p in d.glob(pattern):
            try:
                st = p.stat()
            except OSError:
                continue
            if ".tmp" not in p.name:
                files.append((st.st_mtime, st.st_size, p))
        files.sort(key=lambda f: -f[0])  # newest first
        total = 0
        for i, (_, size, p) in enumerate(files):
            total += size
            if i >= keep or (limit is not None and total > limit and i > 0):
                try:
                    p.unlink()
                except OSError:
                    pass


def part_names_key(path: Path) -> Path | None:
    """Where the part names of a mesh file are kept (by content and the reader's code)."""
    if not enabled():
        return None
    try:
        return cache_dir() / f"names-{mesh_digest(path)[:24]}-{code_digest()[:12]}.json"
    except OSError:
        return None


def load_part_names(path: Path) -> list[str] | None:
    f = part_names_key(path)
    if f is None:
        return None
    try:
        names = json.loads(f.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return [str(n) for n in names] if isinstance(names, list) else None


def store_part_names(path: Path, names: list[str]) -> None:
    f = part_names_key(path)
    if f is None:
        return
    tmp = f.with_name(f.name + f".{os.getpid()}.tmp")
    try:
        f.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(json.dumps(list(names)), encoding="utf-8")
        os.replace(tmp, f)
        _trim(f.parent)
    except OSError:
        pass
