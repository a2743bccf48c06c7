"""A tiny scene (one jelly cube, coarse grid) copied into a temporary folder, and a fake solver."""

from __future__ import annotations

import shutil
from pathlib import Path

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


from tests.conftest import FakeSim  # noqa: E402,F401  (the one fake simulation of the tests)
