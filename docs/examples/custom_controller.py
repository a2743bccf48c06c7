"""A custom Controller: a steady wind that pushes a falling box sideways.

    python docs/examples/custom_controller.py [--out DIR] [--grid 16] [--duration 0.3] [--wind 3]

What it shows: the engine drives every solver step through a Controller (`engine.control`).
`control(t, dt)` returns the step's Control (E, nu, rho, material, gravity, extra acceleration,
impulses, pins); `begin_step` and `commit` bracket each step; `get_state` / `set_state` let
checkpoints capture it. Here the wind controller wraps the no-timeline controller and adds a
sideways acceleration. In the air nothing else pushes sideways, so the centre of mass drifts by
a t^2 / 2; the script prints the drift against that closed form.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")  # before anything imports taichi
sys.path.insert(0, str(Path(__file__).resolve().parent))  # the sibling example's scene writer

from drop_box import write_scene  # noqa: E402


class WindController:
    """The static controller's values plus a steady acceleration `wind` (m/s^2) along x.

    Satisfies engine.control.Controller: no base class is needed, only the five methods."""

    def __init__(self, base: Any, n_particles: int, wind: float):
        self.base = base  # an engine.control.StaticController (constant fields, wave-speed bound)
        self.accel = np.zeros((n_particles, 3), np.float32)
        self.accel[:, 0] = wind
        self.steps = 0  # our own state: how many steps were taken

    def begin_step(self, t: float, sim: Any) -> None:
        self.base.begin_step(t, sim)  # events would fire here (sim.contacts() tells who touches)

    def control(self, t: float, dt: float):
        # no side effects: the rollout may ask twice per step when the CFL condition shortens dt
        return dataclasses.replace(self.base.control(t, dt), accel=self.accel)

    def commit(self, t: float, dt: float) -> None:
        self.base.commit(t, dt)
        self.steps += 1

    def get_state(self) -> dict:
        return {"steps": self.steps, "base": self.base.get_state()}

    def set_state(self, state: dict) -> None:
        self.steps = int(state["steps"])
        self.base.set_state(state["base"])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, help="folder for the scene (default: a temp folder)")
    ap.add_argument("--grid", type=int, default=16)
    ap.add_argument("--duration", type=float, default=0.3)
    ap.add_argument("--wind", type=float, default=3.0, help="sideways acceleration, m/s^2")
    args = ap.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="custom_controller_"))

    from app.pipeline import fields_for, prepare
    from engine import StaticController, make_simulation
    from engine.rollout import rollout

    prep = prepare(write_scene(out, args.grid, args.duration))
    fields, _ = fields_for(prep)
    scene, particles = prep.scene, prep.particles
    sim = make_simulation(particles, fields, scene, arch="cpu")
    wind = WindController(StaticController(particles, fields, scene), particles.n, args.wind)
    res = rollout(sim, wind, scene.sim.duration, scene.sim.fps)

    x = res.positions[:, :, 0].mean(axis=1)
    drift, closed = x - x[0], 0.5 * args.wind * res.times**2
    lowest = res.positions[:, :, 2].min(axis=1)
    in_air = lowest[0] - 0.5 * 9.81 * res.times**2 > 0.05  # well before touch-down
    err = float(np.max(np.abs(drift[in_air] - closed[in_air])))
    print(f"{particles.n} particles, {wind.steps} steps through WindController")
    for t, d, c in zip(res.times, drift, closed, strict=True):
        print(f"t {t:5.3f} s  drift {d * 1000:7.2f} mm  a t^2/2 {c * 1000:7.2f} mm")
    print(f"wind drift error before landing: {err * 1000:.2f} mm")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
