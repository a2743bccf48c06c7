"""Mesh files to named parts in the world frame (trimesh; no taichi, no torch).

Parts come from the file's named geometries: GLB/GLTF nodes, OBJ objects and groups
(``o`` / ``g``). A file with one unnamed geometry (STL, PLY) has a single part ``body``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .scene import MESH_SUFFIXES, ObjectSpec

SINGLE_PART = "body"


class MeshError(Exception):
    """A mesh file that cannot be used; the message says why."""


def _load_scene(path: Path):
    import trimesh

    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise MeshError(f"unsupported mesh format '{suffix}'; allowed: {', '.join(MESH_SUFFIXES)}")
    if not path.is_file():
        raise MeshError("mesh file not found")
    try:
        if suffix == ".obj":
            scene = trimesh.load_scene(path, split_objects=True, split_groups=True, group_material=False)
        else:
            scene = trimesh.load_scene(path)
    except Exception as exc:  # trimesh raises many kinds on corrupt files
        raise MeshError(f"cannot read mesh ({exc.__class__.__name__}: {str(exc)[:120]})") from None
    return scene


def _named_parts(scene) -> list[tuple[str, np.ndarray, object]]:
    """(name, 4x4 transform, Trimesh) for every triangle geometry of a trimesh Scene."""
    import trimesh

    out = []
    for node in scene.graph.nodes_geometry:
        transform, gname = scene.graph[node]
        geom = scene.geometry.get(gname)
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            continue
        out.append((str(node), np.asarray(transform, dtype=np.float64), geom))
    return out


def part_names(path: str | Path) -> list[str]:
    """The part names a mesh file offers (raises MeshError if the file is unusable)."""
    path = Path(path)
    parts = _named_parts(_load_scene(path))
    if not parts:
        raise MeshError("mesh has no triangles")
    if len(parts) == 1:
        return [SINGLE_PART if parts[0][0] in (path.name, path.stem, "geometry_0") else parts[0][0]]
    names = [p[0] for p in parts]
    seen: dict[str, int] = {}
    out = []
    for n in names:  # make duplicates unique: name, name_1, ...
        k = seen.get(n, 0)
        out.append(n if k == 0 else f"{n}_{k}")
        seen[n] = k + 1
    return out


def rotation_matrix(euler_deg) -> np.ndarray:
    """R = Rz·Ry·Rx for Euler XYZ angles in degrees (rotate about x, then y, then z, fixed axes)."""
    ax, ay, az = np.radians(np.asarray(euler_deg, dtype=np.float64))
    cx, sx, cy, sy, cz, sz = np.cos(ax), np.sin(ax), np.cos(ay), np.sin(ay), np.cos(az), np.sin(az)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def object_transform(obj: ObjectSpec) -> np.ndarray:
    """4x4 world transform of an object: world = R·(s ⊙ v) + position."""
    s = np.broadcast_to(np.asarray(obj.scale, dtype=np.float64), (3,))
    m = np.eye(4)
    m[:3, :3] = rotation_matrix(obj.rotation) @ np.diag(s)
    m[:3, 3] = obj.position
    return m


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
    raw = _named_parts(_load_scene(path))
    if not raw:
        raise MeshError("mesh has no triangles")
    names = part_names(path)
    world = object_transform(obj)
    parts = []
    for (_, t, geom), _name in zip(raw, names, strict=True):
        m = geom.copy()
        m.apply_transform(world @ t)
        parts.append(m)
    if len(parts) == 1 and len(obj.parts) == 1:
        names = [obj.parts[0].name]  # a single-geometry file takes the scene's part name
    return ObjectMesh(obj.name, names, parts)
