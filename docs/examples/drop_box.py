"""Drop an elastic box onto the ground through the Python API, and check the fall.

    python docs/examples/drop_box.py [--out DIR] [--grid 16] [--duration 0.3]

What it shows: a scene file written from Python (a box mesh from trimesh, explicit physics so
nothing needs the predictor), the steps `physchoreo simulate` takes one by one (fill, fields,
simulation, controller, rollout) and what the result holds. Before the box lands its centre of
mass follows z0 - g t^2 / 2; the script prints both and how far apart they are.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

import numpy as np

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")  # before anything imports taichi

SCENE = """\
objects:
  - name: box
    mesh: box.obj
    parts:
      body: {{prompt: a rubber block, material: elastic, E: 2.0e5, nu: 0.3, rho: 1000}}
    position: [0, 0, {z0}]
sim:
  duration: {duration}
  fps: 30
  grid: {grid}
  domain: [[-0.3, -0.3, 0.0], [0.3, 0.3, 0.6]]
"""


def write_scene(folder: Path, grid: int, duration: float, z0: float = 0.35) -> Path:
    """A 10 cm box mesh and a scene dropping it from z0 (m); returns the scene file."""
    import trimesh

    folder.mkdir(parents=True, exist_ok=True)
    trimesh.creation.box(extents=(0.1, 0.1, 0.1)).export(folder / "box.obj")
    path = folder / "scene.yaml"
    path.write_text(SCENE.format(z0=z0, duration=duration, grid=grid))
    return path


def drop(scene_path: Path, arch: str = "cpu"):
    """The rollout of a scene file without a timeline: the steps of `physchoreo simulate`."""
    from app.pipeline import fields_for, prepare
    from engine import StaticController, make_simulation
    from engine.rollout import rollout

    prep = prepare(scene_path)  # meshes -> particles (surface samples + interior fill)
    fields, _ = fields_for(prep)  # the scene's explicit values (the predictor fills any gap)
    scene, particles = prep.scene, prep.particles
    sim = make_simulation(particles, fields, scene, arch=arch)
    controller = StaticController(particles, fields, scene)  # constant fields, wave-speed bound
    return rollout(sim, controller, scene.sim.duration, scene.sim.fps), particles


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, help="folder for the scene and positions.npy (default: temporary)")
    ap.add_argument("--grid", type=int, default=16)
    ap.add_argument("--duration", type=float, default=0.3)
    args = ap.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="drop_box_"))

    res, particles = drop(write_scene(out, args.grid, args.duration))
    z = res.positions[:, :, 2].mean(axis=1)  # centre-of-mass height per frame (equal masses)
    lowest = res.positions[:, :, 2].min(axis=1)
    g = 9.81
    free = z[0] - 0.5 * g * res.times**2
    in_air = lowest[0] - 0.5 * g * res.times**2 > 0.05  # frames well before the box can touch down
    err = float(np.max(np.abs(z[in_air] - free[in_air])))
    print(f"{particles.n} particles, {len(res.times)} frames, {res.stats['steps']} steps")
    for t, zi, fi, lo in zip(res.times, z, free, lowest, strict=True):
        print(f"t {t:5.3f} s  centre z {zi:6.4f} m  free fall {fi:7.4f} m  lowest {lo:6.4f} m")
    print(f"free-fall error before landing: {err * 1000:.2f} mm; lowest point at the end {lowest[-1]:.4f} m")
    np.save(out / "positions.npy", res.positions)
    print(f"wrote {out / 'positions.npy'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
