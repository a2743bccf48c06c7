"""The XPBD rigid solver on particles filled from meshes (random surface samples with face
normals, as `physchoreo simulate` makes them), not lattices."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from engine.control import StaticController
from engine.fields import Fields
from engine.materials import RIGID
from engine.meshes import load_object_mesh
from engine.particles import fill_scene
from engine.rigid import RigidSimulation
from engine.scene import ObjectSpec, PartSpec, Scene, SimConfig

G = 9.81


def _scene(tmp_path, objects, **sim):
    specs = []
    for name, mesh, kw in objects:
        path = tmp_path / f"{name}.obj"
        mesh.export(path)
        part = PartSpec(name="body", material="rigid", E=1e10, nu=0.3, rho=1000.0)
        specs.append(ObjectSpec(name=name, mesh=path, parts=(part,), **kw))
    scene = Scene(path=tmp_path / "scene.yaml", objects=tuple(specs), sim=SimConfig(**sim))
    meshes = [load_object_mesh(o) for o in scene.objects]
    return scene, meshes


def _world(tmp_path, objects, spacing, **sim):
    scene, meshes = _scene(tmp_path, objects, **sim)
    p = fill_scene(scene, meshes, spacing=spacing)
    n = p.n
    f = Fields(
        material=np.full(n, RIGID, np.int8),
        E=np.full(n, 1e10, np.float32),
        nu=np.full(n, 0.3, np.float32),
        rho=np.full(n, 1000.0, np.float32),
        yield_stress=np.zeros(n, np.float32),
        friction_angle=np.zeros(n, np.float32),
        viscosity=np.zeros(n, np.float32),
        hardening=np.zeros(n, np.float32),
    )
    sim = RigidSimulation(p, f, scene)
    return sim, StaticController(p, f, scene).control(0.0, 0.0), p


def _run(sim, c, duration):
    t = 0.0
    while t < duration - 1e-12:
        dt = min(sim.max_dt(c), duration - t)
        sim.step(c, dt)
        t += dt


def test_mesh_box_mass_and_inertia():
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        box = trimesh.creation.box((0.4, 0.2, 0.1))
        sim, c, p = _world(
            Path(d), [("box", box, {"position": (0, 0, 0.5)})], 0.02, domain=((-1, -1, 0), (1, 1, 1))
        )
    m = 1000.0 * 0.4 * 0.2 * 0.1
    assert sim.mass[0] == pytest.approx(m, rel=1e-3)  # the mesh volume spread over the particles
    assert np.allclose(sim.body_x[0], (0, 0, 0.5), atol=5e-3)  # random surface samples: not exact
    I = np.diag(sim.inertia_body[0])
    exact = m / 12 * np.array([0.2**2 + 0.1**2, 0.4**2 + 0.1**2, 0.4**2 + 0.2**2])
    print(f"mesh box inertia {I}, solid box {exact}")
    assert np.allclose(I, exact, rtol=0.03)


def test_mesh_boxes_stack(tmp_path):
    base = trimesh.creation.box((0.4, 0.4, 0.1))
    top = trimesh.creation.box((0.2, 0.2, 0.1))
    sim, c, p = _world(
        tmp_path,
        [
            ("base", base, {"position": (0, 0, 0.05)}),
            ("top", top, {"position": (0.05, 0.0, 0.16)}),
        ],  # 1 cm drop
        0.02,
        domain=((-1, -1, 0), (1, 1, 1)),
    )
    x0 = sim.body_x.copy()
    _run(sim, c, 1.0)
    x = sim.positions()
    top_i = p.object == 1
    print(
        f"mesh stack: base moved {np.abs(sim.body_x[0] - x0[0]).max() * 1000:.3f} mm, top's lowest z "
        f"{x[top_i, 2].min():.5f} m (base top at 0.1), "
        f"top sideways {np.abs(sim.body_x[1, :2] - x0[1, :2]).max() * 1000:.3f} mm"
    )
    assert sim.finite()
    assert np.abs(sim.body_x[0] - x0[0]).max() < 2e-3
    assert abs(x[top_i, 2].min() - 0.1) < 2e-3
    assert np.abs(sim.body_x[1, :2] - x0[1, :2]).max() < 3e-3
    info = sim.contacts()
    assert info.ground[0] and not info.ground[1] and info.touches(0, 1)


def test_mesh_ball_slides_then_rolls(tmp_path):
    """A ball launched sliding (v0, no spin) rolls after t = 2 v0 / (7 mu g) at v = 5/7 v0, omega = v / r."""
    r, v0, mu = 0.06, 0.5, 0.8
    ball = trimesh.creation.icosphere(subdivisions=3, radius=r)
    sim, c, p = _world(
        tmp_path,
        [("ball", ball, {"position": (0, 0, r), "velocity": (v0, 0.0, 0.0), "friction": mu})],
        0.01,
        domain=((-1, -1, 0), (1, 1, 1)),
    )
    _run(sim, c, 0.1)
    vx, wy = sim.body_v[0, 0], sim.body_omega[0, 1]
    print(f"mesh ball after 0.1 s: v_x {vx:.4f} (5/7 v0 = {5 / 7 * v0:.4f}), omega_y r {wy * r:.4f}")
    assert vx == pytest.approx(5 / 7 * v0, rel=0.1)
    assert wy * r == pytest.approx(vx, rel=0.1)
