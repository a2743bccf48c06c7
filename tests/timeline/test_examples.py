"""The example timelines shipped with the default scene: valid, and (slow) runnable."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from engine.loader import load_scene
from timeline import load_timeline, validate_timeline

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "assets" / "scenes" / "default.yaml"
EXAMPLES = sorted((ROOT / "assets" / "timelines").glob("*.yaml"))
EFFECTS = {
    "liquefy_on_collision",
    "collapse_on_landing",
    "counter_intuitive_bounce",
    "hollow_deflate",
    "bullet_time",
    "transform_midflight",
}

#: Stand-in fields for the parts the default scene leaves to the predictor.
STAND_IN = {
    "jelly/body": ("elastic", 1e4, 0.45, 1050.0),
    "duck/beak": ("elastic", 5e5, 0.4, 1100.0),
    "duck/head": ("elastic", 1e5, 0.45, 1100.0),
    "duck/body": ("elastic", 1e5, 0.45, 1100.0),
    "sand/heap": ("sand", 1e6, 0.3, 1600.0),
}


def test_every_effect_is_shipped():
    assert EFFECTS <= {p.stem for p in EXAMPLES}


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_example_is_valid(path):
    scene = load_scene(SCENE)
    assert validate_timeline(path, scene) == []
    tl = load_timeline(path, scene)
    assert len(tl) >= 1 and tl.warnings == ()


@pytest.fixture(scope="module")
def default_prepared():
    from app.pipeline import prepare
    from engine.assemble import assemble_fields
    from engine.materials import MATERIAL_ID

    prep = prepare(SCENE)
    p = prep.particles
    pred = {
        "material": np.zeros(p.n, np.int8),
        "E": np.ones(p.n, np.float32),
        "nu": np.full(p.n, 0.3, np.float32),
        "rho": np.full(p.n, 1000.0, np.float32),
    }
    for k, name in enumerate(p.part_names):
        if name in STAND_IN:
            m, E, nu, rho = STAND_IN[name]
            s = p.part == k
            pred["material"][s], pred["E"][s], pred["nu"][s], pred["rho"][s] = MATERIAL_ID[m], E, nu, rho
    return prep.scene, p, assemble_fields(prep.scene, p, pred)


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_example_compiles_against_the_default_particles(path, default_prepared):
    from timeline.schedule import TimelineController

    scene, p, f = default_prepared
    tl = load_timeline(path, scene, p)
    ctrl = TimelineController(tl, p, f, scene)
    assert ctrl.warnings == []  # every target region has particles
    c = ctrl.control(0.0, 1e-4)
    assert c.E.shape == (p.n,) and 0 < c.scale <= 1


@pytest.mark.slow
@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_example_runs_on_the_default_scene(path, default_prepared):
    import dataclasses

    from engine.rollout import rollout
    from engine.simulation import make_simulation
    from timeline.schedule import TimelineController

    scene, p, f = default_prepared
    scene = dataclasses.replace(scene, sim=dataclasses.replace(scene.sim, duration=0.5))
    tl = load_timeline(path, scene, p)
    sim = make_simulation(p, f, scene, materials_used=tl.materials_used(), arch="cpu")
    res = rollout(sim, TimelineController(tl, p, f, scene), 0.5, scene.sim.fps)
    assert res.diverged is None
    assert np.isfinite(res.positions).all()
