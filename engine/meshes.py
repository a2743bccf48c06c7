"""Mesh files to named parts in the world frame (trimesh; no taichi, no torch).

Parts come from the file's named geometries: GLB/GLTF nodes (their world transforms through the
node hierarchy applied; an instanced mesh gives a part per node; a node's primitives are
node_0, node_1, ...), OBJ objects and groups (``o`` / ``g``), 3MF objects. A file with one
unnamed geometry (STL, PLY, OFF) has a single part ``body``. The object's ``up`` axis (glTF: y
by its specification, other formats z) is turned to the world's +z before rotation and scale.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import unquote

import numpy as np

from .scene import MESH_SUFFIXES, ObjectSpec

SINGLE_PART = "body"


class MeshError(Exception):
    """A mesh file that cannot be used; the message says why."""


_FORMAT = {
    ".glb": "GLB",
    ".gltf": "glTF",
    ".obj": "OBJ",
    ".ply": "PLY",
    ".stl": "STL",
    ".3mf": "3MF",
    ".off": "OFF",
}
_GENERATED = re.compile(r"^geometry(_\d+)?$")  # names trimesh makes up for unnamed geometry


def _check_gltf(path: Path) -> None:
    """A .gltf is JSON that may point at external buffers: say clearly when it is broken or one is missing."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise MeshError("not a valid glTF file (not UTF-8 JSON text)") from None
    except json.JSONDecodeError as exc:
        raise MeshError(f"not a valid glTF file (JSON error on line {exc.lineno}: {exc.msg})") from None
    if not isinstance(doc, dict):
        raise MeshError("not a valid glTF file (the JSON is not an object)")
    buffers = doc.get("buffers") or []
    for i, b in enumerate(buffers if isinstance(buffers, list) else []):
        uri = b.get("uri") if isinstance(b, dict) else None
        if not isinstance(uri, str) or uri.startswith("data:"):
            continue
        ext = path.parent / unquote(uri)
        if not ext.is_file():
            raise MeshError(
                f"missing external buffer '{uri}' (buffers[{i}] of the .gltf; it must sit at {ext})"
            )


def _load_scene(path: Path):
    import trimesh

    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise MeshError(f"unsupported mesh format '{suffix}'; allowed: {', '.join(MESH_SUFFIXES)}")
    try:
        if path.is_dir():
            raise MeshError("is a folder, not a mesh file")
        if not path.is_file():
            raise MeshError("mesh file not found")
        if path.stat().st_size == 0:
            raise MeshError("mesh file is empty (0 bytes)")
        with open(path, "rb"):
            pass
    except PermissionError:
        raise MeshError("cannot read mesh: permission denied") from None
    except (OSError, ValueError) as exc:
        raise MeshError(f"cannot read mesh: {exc.__class__.__name__}: {str(exc)[:120]}") from None
    if suffix == ".gltf":
        _check_gltf(path)
    fmt = _FORMAT[suffix]
    try:
        if suffix == ".obj":
            scene = trimesh.load_scene(path, split_objects=True, split_groups=True, group_material=False)
        else:
            scene = trimesh.load_scene(path)
    except MeshError:
        raise
    except FileNotFoundError as exc:
        raise MeshError(
            f"cannot read mesh: the {fmt} file refers to a missing file ({str(exc)[:120]})"
        ) from None
    except ImportError as exc:  # an optional reader trimesh needs (3MF: lxml)
        found = re.search(r"No module named '([^']+)'", str(exc))
        pkg = getattr(exc, "name", None) or (found.group(1) if found else str(exc)[:60])
        raise MeshError(
            f"cannot read {fmt} files here: trimesh needs the Python package '{pkg}' for them; "
            "convert the file to .glb, .obj or .stl"
        ) from None
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as exc:  # trimesh raises many kinds on corrupt files
        msg = " ".join(str(exc).split())[:120]
        raise MeshError(
            f"cannot read mesh: corrupt or truncated {fmt} file? ({exc.__class__.__name__}: {msg})"
        ) from None
    return scene


_PRIM_FRAME = re.compile(r"^(.*)_[0-9a-f]{6}$")  # trimesh's frame for a glTF primitive after the first


def _named_parts(scene) -> list[tuple[str, np.ndarray, Any]]:
    """(name, 4x4 transform, Trimesh) for every triangle geometry of a trimesh Scene, in the
    file's order. The transform is the node's world transform (parents' transforms applied); a
    geometry used by several nodes (instancing) gives a part per node."""
    import trimesh

    out = []
    for node in scene.graph.nodes_geometry:
        transform, gname = scene.graph[node]
        geom = scene.geometry.get(gname)
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            continue
        out.append((str(node), np.asarray(transform, dtype=np.float64), geom))
    return out


def _gltf_names(scene, parts: list[tuple[str, np.ndarray, Any]]) -> list[str]:
    """Readable names for glTF parts: the node's name; a node's extra primitives (which trimesh
    names node_<random hex>) become node_0, node_1, ... in file order; an unnamed node (trimesh
    uses its index) takes its mesh's name, else node<index>."""
    parents = scene.graph.transforms.parents
    geom_of = {n: scene.graph[n][1] for n, _, _ in parts}
    owner: list[str] = []
    for node, _, _ in parts:
        m = _PRIM_FRAME.match(node)
        par = parents.get(node)
        owner.append(par if m and par is not None and m.group(1) == par else node)
    groups: dict[str, int] = {}
    for o in owner:
        groups[o] = groups.get(o, 0) + 1

    def readable(o: str, gname: str) -> str:
        if not o.isdigit():
            return o
        base = re.sub(r"_\d+$", "", gname or "")
        if base and base != "GLTF" and not _GENERATED.match(base):
            return base
        return f"node{o}"

    out: list[str] = []
    seen: dict[str, int] = {}
    for (node, _, _), o in zip(parts, owner, strict=True):
        name = readable(o, geom_of[node])
        if groups[o] > 1 or o != node:
            k = seen.get(o, 0)
            seen[o] = k + 1
            name = f"{name}_{k}"
        out.append(name)
    return out


def _obj_group_names(path: Path, names: list[str]) -> list[str]:
    """OBJ parts named 'object_group' by trimesh (a file with both `o` and `g`) take the group name
    when the group names are unique, as the scene file's parts are the file's groups."""
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return names
    objs, groups = set(), set()
    for line in text.splitlines():
        tok = line.strip().split(None, 1)
        if len(tok) == 2 and tok[0] == "o":
            objs.add(tok[1].strip())
        elif len(tok) == 2 and tok[0] == "g":
            groups.add(tok[1].strip())
    out = []
    for n in names:
        short = n
        for o in objs:
            if n.startswith(o + "_") and n[len(o) + 1 :] in groups:
                short = n[len(o) + 1 :]
                break
        out.append(short)
    return out if len(set(out)) == len(out) else names


def _check_geometry(parts: list[tuple[str, np.ndarray, Any]], names: list[str]) -> None:
    for (_, t, geom), name in zip(parts, names, strict=True):
        v = np.asarray(geom.vertices, dtype=np.float64)
        label = f"part '{name}'" if len(names) > 1 else "the mesh"
        if not np.isfinite(v).all() or not np.isfinite(t).all():
            raise MeshError(f"{label} has vertex coordinates that are not finite (nan or inf)")
        area = float(np.asarray(geom.area_faces, dtype=np.float64).sum()) if len(geom.faces) else 0.0
        if not area > 0:
            raise MeshError(f"{label} has zero surface area (every triangle is degenerate)")


def read_parts(path: str | Path) -> tuple[list[str], list[tuple[str, np.ndarray, Any]]]:
    """(part names, [(file node, 4x4 node transform, Trimesh)]) of a mesh file, in the file's
    frame (raises MeshError when the file is unusable)."""
    path = Path(path)
    scene = _load_scene(path)
    parts = _named_parts(scene)
    if not parts:
        raise MeshError("mesh has no triangles (only points or lines?); a surface mesh is needed")
    suffix = path.suffix.lower()
    if len(parts) == 1:
        n0 = parts[0][0]
        single = (
            suffix in (".stl", ".ply", ".off")
            or n0 in (path.name, path.stem)
            or _GENERATED.match(n0)
            or (suffix in (".glb", ".gltf") and (n0.isdigit() or _PRIM_FRAME.match(n0) is not None))
        )
        names = [SINGLE_PART if single else n0]
        _check_geometry(parts, names)
        return names, parts
    names = [p[0] for p in parts]
    if suffix == ".obj":
        names = _obj_group_names(path, names)
    elif suffix in (".glb", ".gltf"):
        names = _gltf_names(scene, parts)
    seen: dict[str, int] = {}
    out: list[str] = []
    for n in names:  # make duplicates unique: name, name_1, ...
        k = seen.get(n, 0)
        u = n if k == 0 else f"{n}_{k}"
        while u in out or (u != n and u in names):
            k += 1
            u = f"{n}_{k}"
        out.append(u)
        seen[n] = k + 1
    _check_geometry(parts, out)
    return out, parts


_READ_CACHE: dict[tuple[str, int, int], tuple[list[str], list]] = {}


def _cached_read(path: Path) -> tuple[list[str], list]:
    """read_parts, once per file version (validation and the fill read the same file)."""
    st = path.stat()
    key = (str(path.resolve()), st.st_mtime_ns, st.st_size)
    if key not in _READ_CACHE:
        while len(_READ_CACHE) >= 8:
            _READ_CACHE.pop(next(iter(_READ_CACHE)))
        _READ_CACHE[key] = read_parts(path)
    names, parts = _READ_CACHE[key]
    return list(names), parts


def part_names(path: str | Path) -> list[str]:
    """The part names a mesh file offers (raises MeshError if the file is unusable)."""
    path = Path(path)
    try:
        return _cached_read(path)[0]
    except OSError:
        return read_parts(path)[0]


def rotation_matrix(euler_deg) -> np.ndarray:
    """R = Rz·Ry·Rx for Euler XYZ angles in degrees (rotate about x, then y, then z, fixed axes)."""
    ax, ay, az = np.radians(np.asarray(euler_deg, dtype=np.float64))
    cx, sx, cy, sy, cz, sz = np.cos(ax), np.sin(ax), np.cos(ay), np.sin(ay), np.cos(az), np.sin(az)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


#: Y-up to Z-up: a rotation of +90 degrees about x ((x, y, z) -> (x, -z, y)).
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def up_matrix(up: str) -> np.ndarray:
    """3x3 rotation taking a mesh whose up axis is `up` ("y" or "z") to the world's +z up."""
    return Y_UP_TO_Z_UP.copy() if up == "y" else np.eye(3)


def _scale_rotate(obj: ObjectSpec, file_bounds: np.ndarray | None) -> np.ndarray:
    """4x4 R·diag(s) + position: everything of the object transform after the up axis."""
    if obj.size is not None:
        if file_bounds is None:
            raise ValueError("size needs the mesh's bounds")
        side = float(np.max(np.asarray(file_bounds[1]) - np.asarray(file_bounds[0])))
        s = np.full(3, float(obj.size) / side if side > 0 else 1.0)
    else:
        s = np.broadcast_to(np.asarray(obj.scale, dtype=np.float64), (3,))
    m = np.eye(4)
    m[:3, :3] = rotation_matrix(obj.rotation) @ np.diag(s)
    m[:3, 3] = obj.position
    return m


def object_transform(obj: ObjectSpec, file_bounds: np.ndarray | None = None) -> np.ndarray:
    """4x4 world transform of an object: world = R·(s ⊙ (U·v)) + position, U the up-axis rotation
    (applied first), s the scale, or, with `size`, the factor that makes the longest side of
    file_bounds ((2, 3), the file's frame) `size` metres."""
    u = np.eye(4)
    u[:3, :3] = up_matrix(obj.up_axis)
    return _scale_rotate(obj, file_bounds) @ u


def file_bounds(raw: list[tuple[str, np.ndarray, Any]]) -> np.ndarray:
    """(2, 3) bounds of a file's parts with their node transforms, in the file's frame."""
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for _, t, geom in raw:
        v = np.asarray(geom.vertices, np.float64) @ t[:3, :3].T + t[:3, 3]
        lo, hi = np.minimum(lo, v.min(axis=0)), np.maximum(hi, v.max(axis=0))
    return np.stack([lo, hi])


@dataclass
class ObjectMesh:
    """An object's parts as world-frame triangle meshes."""

    name: str
    part_names: list[str]
    parts: list  # list[trimesh.Trimesh], world frame, same order as part_names

    @property
    def combined(self):
        import trimesh

        return trimesh.util.concatenate(self.parts)

    @property
    def bounds(self) -> np.ndarray:
        b = np.array([p.bounds for p in self.parts])
        return np.stack([b[:, 0].min(axis=0), b[:, 1].max(axis=0)])


def load_object_mesh(obj: ObjectSpec) -> ObjectMesh:
    """Load an object's mesh, split into its named parts, in the world frame."""
    path = Path(obj.mesh)
    names, raw = _cached_read(path)
    world = _scale_rotate(obj, file_bounds(raw))
    u = np.eye(4)
    u[:3, :3] = up_matrix(obj.up_axis)
    parts = []
    for _, t, geom in raw:
        m = geom.copy()
        # in two steps: the up rotation (exact: it only swaps and negates coordinates), then
        # rotation, scale and position, so a y-up file comes out as its z-up twin would
        m.apply_transform(u @ t)
        m.apply_transform(world)
        parts.append(m)
    if len(parts) == 1 and len(obj.parts) == 1:
        names = [obj.parts[0].name]  # a single-geometry file takes the scene's part name
    return ObjectMesh(obj.name, names, parts)
