"""A tiny scene (one jelly cube, coarse grid) copied into a temporary folder, and a fake solver."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

ASSETS = Path(__file__).resolve().parents[2] / "assets"

TINY_SCENE = """\
# tiny viewer test scene
objects:
  - name: jelly
    mesh: jelly.glb
    prompt: a wobbly strawberry jelly cube
    parts:
      body: a soft rubber block
    position: [0.0, 0.0, 0.08]
  - name: block
    mesh: jelly.glb
    prompt: a wooden block
    parts:
      body: {{prompt: an oak block, material: rigid, E: 1.0e10, nu: 0.3, rho: 700}}
    position: [0.3, 0.0, 0.08]
    scale: 0.5
sim:
  duration: {duration}
  fps: 24
  grid: {grid}
  domain: [[-0.3, -0.3, 0.0], [0.5, 0.3, 0.4]]
  c_max: 30.0
"""


def tiny_scene(folder: Path, duration: float = 0.25, grid: int = 20, two_objects: bool = True) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(ASSETS / "meshes" / "jelly.glb", folder / "jelly.glb")
    text = TINY_SCENE.format(duration=duration, grid=grid)
    if not two_objects:
        a = text.index("  - name: block")
        b = text.index("sim:")
        text = text[:a] + text[b:]
    p = folder / "tiny.yaml"
    p.write_text(text)
    return p


class FakeSim:
    """Moves every particle with its velocity plus the control's impulses and gravity (no grid):
    enough for the rollout loop, the checkpoints and the viewer's wiring."""

    def __init__(self, particles, fields, scene, **_):
        self.x = particles.x.astype(np.float64).copy()
        self.v = np.zeros_like(self.x)
        self.n = len(self.x)
        self.steps = 0
        self.built = {"backend": "fake"}
        self.object = particles.object
        self.n_obj = len(particles.object_names)

    def max_dt(self, control) -> float:
        return 1.0 / 96.0

    def step(self, c, dt) -> None:
        self.v += c.impulse + dt * (np.asarray(c.gravity)[None] + c.accel)
        self.v[c.pinned] = 0.0
        self.x += dt * self.v
        self.steps += 1

    def get_state(self) -> dict:
        return {"x": self.x.copy(), "v": self.v.copy()}

    def set_state(self, s: dict) -> None:
        self.x, self.v = s["x"].copy(), s["v"].copy()

    def positions(self):
        return self.x.astype(np.float32)

    def finite(self) -> bool:
        return bool(np.isfinite(self.x).all())

    def contacts(self):
        from engine.control import ContactInfo

        return ContactInfo(ground=np.zeros(self.n_obj, bool), touching=[set() for _ in range(self.n_obj)])
