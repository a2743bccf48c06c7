"""Builds the bundled meshes (GLB with named parts) of the default scene.

Run: .venv/bin/python assets/make_meshes.py  (writes assets/meshes/*.glb; deterministic)

The shapes are built z-up (the world's frame) and written y-up, as glTF specifies, so the scene
loader's glTF default (`up: y`) stands them up again exactly (the turn only swaps and negates
coordinates).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

OUT = Path(__file__).parent / "meshes"


#: z-up to y-up: (x, y, z) -> (x, z, -y), the inverse of the loader's y-up turn
Z_UP_TO_Y_UP = np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1]], dtype=np.float64)


def _scene(parts: dict[str, trimesh.Trimesh]) -> trimesh.Scene:
    """A node per part, written y-up."""
    s = trimesh.Scene()
    for name, m in parts.items():
        m.apply_transform(Z_UP_TO_Y_UP)
        s.add_geometry(m, node_name=name, geom_name=name)
    return s


def knife() -> trimesh.Scene:
    # Blade 3 mm thick: a tapered slab; handle: a rounded box. Lies along +x, lowest point z = 0.
    blade = trimesh.creation.box((0.16, 0.03, 0.003))
    v = blade.vertices.copy()
    tip = v[:, 0] > 0
    v[tip, 1] = np.where(v[tip, 1] > 0, 0.004, v[tip, 1])  # taper towards the tip
    blade.vertices = v
    blade.apply_translation([0.08, 0.0, 0.0])
    handle = trimesh.creation.box((0.10, 0.024, 0.018))
    handle.apply_translation([-0.05, 0.0, 0.0])
    return _scene({"blade": blade, "handle": handle})


def jelly() -> trimesh.Scene:
    return _scene({"body": trimesh.creation.box((0.12, 0.12, 0.12))})


def duck() -> trimesh.Scene:
    body = trimesh.creation.icosphere(subdivisions=3, radius=0.06)
    body.apply_scale([1.25, 1.0, 0.8])
    head = trimesh.creation.icosphere(subdivisions=3, radius=0.035)
    head.apply_translation([0.05, 0.0, 0.07])
    beak = trimesh.creation.cone(radius=0.014, height=0.035, sections=24)
    beak.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    beak.apply_translation([0.08, 0.0, 0.07])
    return _scene({"body": body, "head": head, "beak": beak})


def sand_heap() -> trimesh.Scene:
    return _scene({"heap": trimesh.creation.cone(radius=0.09, height=0.08, sections=48)})


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    for name, fn in (("knife", knife), ("jelly", jelly), ("duck", duck), ("sand_heap", sand_heap)):
        fn().export(OUT / f"{name}.glb")
        print("wrote", OUT / f"{name}.glb")


if __name__ == "__main__":
    main()
