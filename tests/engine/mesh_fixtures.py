"""Small meshes written to a test folder: GLB with named nodes, OBJ with groups, open and thin shapes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh


def write_glb(path: Path, parts: dict[str, trimesh.Trimesh]) -> Path:
    s = trimesh.Scene()
    for name, m in parts.items():
        s.add_geometry(m, node_name=name, geom_name=name)
    s.export(path)
    return path


def write_obj_groups(path: Path, parts: dict[str, trimesh.Trimesh], keyword: str = "g") -> Path:
    lines, off = [], 1
    for name, m in parts.items():
        lines.append(f"{keyword} {name}")
        lines += [f"v {v[0]:.6f} {v[1]:.6f} {v[2]:.6f}" for v in m.vertices]
        lines += [f"f {f[0]} {f[1]} {f[2]}" for f in m.faces + off]
        off += len(m.vertices)
    path.write_text("\n".join(lines) + "\n")
    return path


def knife_parts() -> dict[str, trimesh.Trimesh]:
    blade = trimesh.creation.box((0.16, 0.03, 0.003))
    blade.apply_translation([0.08, 0, 0.05])
    handle = trimesh.creation.box((0.1, 0.024, 0.018))
    handle.apply_translation([-0.05, 0, 0.05])
    return {"blade": blade, "handle": handle}


def open_box(size: float = 0.2) -> trimesh.Trimesh:
    """A box missing its top face (open top)."""
    b = trimesh.creation.box((size, size, size))
    keep = b.face_normals[:, 2] < 0.5
    m = trimesh.Trimesh(b.vertices, b.faces[keep], process=False)
    m.apply_translation([0, 0, size / 2])
    return m


def holed_sphere(r: float = 0.1) -> trimesh.Trimesh:
    s = trimesh.creation.icosphere(subdivisions=3, radius=r)
    c = s.triangles_center
    keep = ~(c[:, 2] > 0.8 * r)  # cut a cap: a hole at the top
    m = trimesh.Trimesh(s.vertices, s.faces[keep], process=False)
    m.apply_translation([0, 0, r])
    return m


def sphere(r: float = 0.1) -> trimesh.Trimesh:
    s = trimesh.creation.icosphere(subdivisions=3, radius=r)
    s.apply_translation([0, 0, r])
    return s


__all__ = ["write_glb", "write_obj_groups", "knife_parts", "open_box", "holed_sphere", "sphere", "np"]
