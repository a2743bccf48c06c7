"""Small meshes written to a test folder: GLB with named nodes, OBJ with groups, open and thin shapes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

#: z-up (the world's) to y-up (glTF's): (x, y, z) -> (x, z, -y)
Z_UP_TO_Y_UP = np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1]], dtype=np.float64)


def write_glb(path: Path, parts: dict[str, trimesh.Trimesh], y_up: bool = True) -> Path:
    """A GLB with a node per part. The parts are given z-up (the world's frame); y_up (default)
    writes them y-up as glTF specifies, so the loader's default (`up: y`) brings them back as given."""
    s = trimesh.Scene()
    for name, part in parts.items():
        m = part.copy()
        if y_up:
            m.apply_transform(Z_UP_TO_Y_UP)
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


# --------------------------------------------------------------------------- meshes as they come


def flat_square(size: float = 0.2) -> trimesh.Trimesh:
    """A flat square (two triangles): a surface with no volume."""
    v = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=np.float64) * size / 2
    m = trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], process=False)
    m.apply_translation([0, 0, 0.05])
    return m


def soup(r: float = 0.1, seed: int = 0) -> trimesh.Trimesh:
    """A self-intersecting triangle soup: an open sphere overlaid with a turned, shrunk copy,
    triangles shuffled, a fifth flipped, no shared vertices."""
    rng = np.random.default_rng(seed)
    s = trimesh.creation.icosphere(subdivisions=3, radius=r)
    tri = s.triangles[s.triangles_center[:, 2] < 0.8 * r]
    rot = trimesh.transformations.rotation_matrix(0.5, [1, 0.3, 0])[:3, :3]
    tri = np.concatenate([tri, (tri.reshape(-1, 3) @ rot.T * 0.95).reshape(-1, 3, 3)])
    flip = rng.random(len(tri)) < 0.2
    tri[flip] = tri[flip][:, ::-1]
    tri = tri[rng.permutation(len(tri))] + np.array([0, 0, r])
    return trimesh.Trimesh(**trimesh.triangles.to_kwargs(tri), process=False)


def two_bodies(r: float = 0.05) -> trimesh.Trimesh:
    """Two separate closed spheres in one geometry (a multi-body part)."""
    a = trimesh.creation.icosphere(subdivisions=2, radius=r)
    b = a.copy()
    a.apply_translation([-2 * r, 0, r])
    b.apply_translation([2 * r, 0, r])
    return trimesh.util.concatenate([a, b])


def big_sphere(triangles: int, r: float = 0.1, open_top: bool = True) -> trimesh.Trimesh:
    """A UV sphere of about `triangles` triangles (open at the top unless told)."""
    n = max(8, int(round(np.sqrt(triangles / 4.0))))  # a UV sphere has about 4 n^2 triangles
    s = trimesh.creation.uv_sphere(radius=r, count=[n, n])
    if open_top:
        s = trimesh.Trimesh(s.vertices, s.faces[s.triangles_center[:, 2] < 0.9 * r], process=False)
    s.apply_translation([0, 0, r])
    return s


def write_broken(folder: Path) -> dict[str, Path]:
    """Broken and odd files by name: empty, point cloud, wireframe, NaN vertices, all-degenerate,
    garbage bytes, a truncated GLB."""
    folder.mkdir(parents=True, exist_ok=True)
    out = {}
    out["empty"] = folder / "empty.stl"
    out["empty"].write_bytes(b"")
    out["points"] = folder / "points.ply"
    trimesh.PointCloud(np.random.default_rng(0).random((50, 3))).export(out["points"])
    out["wireframe"] = folder / "wire.obj"
    out["wireframe"].write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nl 1 2\nl 2 3\nl 3 1\n")
    out["nan"] = folder / "nan.obj"
    out["nan"].write_text("v 0 0 0\nv nan 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\nf 1 2 4\nf 2 3 4\n")
    out["degenerate"] = folder / "degenerate.obj"
    out["degenerate"].write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")
    out["garbage"] = folder / "garbage.glb"
    out["garbage"].write_bytes(b"glTF" + bytes(range(256)) * 4)
    good = folder / "good.glb"
    write_glb(good, knife_parts())
    out["truncated"] = folder / "truncated.glb"
    out["truncated"].write_bytes(good.read_bytes()[:200])
    return out
