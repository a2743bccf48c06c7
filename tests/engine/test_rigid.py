"""XPBD rigid solver against closed forms (engine.rigid).

Particle sets are numpy lattices (boxes, spheres): the outer lattice points are the surface
samples, with outward normals, as engine/particles.py would give them.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from engine.fields import Fields, ParticleSet
from engine.materials import RIGID
from engine.rigid import ContactInfo, RigidSimulation
from engine.scene import ObjectSpec, Scene, SimConfig

G = 9.81


# ---------------------------------------------------------------------------------------------
# builders
# ---------------------------------------------------------------------------------------------


def box_points(size, centre, h):
    """Lattice points of a box of outer size `size` (the lattice spans it corner to corner):
    (x (n, 3), surface (n,), normal (n, 3))."""
    counts = [max(2, int(round(s / h)) + 1) for s in size]
    axes = [np.linspace(-s / 2, s / 2, c) for s, c in zip(size, counts, strict=True)]
    idx = np.stack(np.meshgrid(*[np.arange(c) for c in counts], indexing="ij"), -1).reshape(-1, 3)
    x = np.stack([axes[k][idx[:, k]] for k in range(3)], axis=1)
    normal = np.zeros_like(x)
    for k in range(3):
        normal[idx[:, k] == 0, k] -= 1.0
        normal[idx[:, k] == counts[k] - 1, k] += 1.0
    surface = np.abs(normal).sum(axis=1) > 0
    normal[surface] /= np.linalg.norm(normal[surface], axis=1, keepdims=True)
    return x + np.asarray(centre), surface, normal


def sphere_points(radius, centre, h):
    n = int(np.ceil(radius / h))
    g = np.arange(-n, n + 1) * h
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    r = np.linalg.norm(x, axis=1)
    x = x[r <= radius + 1e-9]
    r = np.linalg.norm(x, axis=1)
    surface = r > radius - h
    normal = np.zeros_like(x)
    normal[surface] = x[surface] / r[surface, None]
    return x + np.asarray(centre), surface, normal


def make_world(shapes, h, *, gravity=(0.0, 0.0, -G), ground=True, domain=((-5, -5, 0), (5, 5, 5)), **kw):
    """shapes: list of (name, (x, surface, normal), ObjectSpec kwargs). Density 1000."""
    xs, surfs, norms, objs, specs = [], [], [], [], []
    for i, (name, (x, s, n), okw) in enumerate(shapes):
        xs.append(x)
        surfs.append(s)
        norms.append(n)
        objs.append(np.full(len(x), i, dtype=np.int32))
        specs.append(ObjectSpec(name=name, mesh=Path("/dev/null/none.glb"), **okw))
    x = np.concatenate(xs).astype(np.float32)
    N = len(x)
    obj = np.concatenate(objs)
    names = [s[0] for s in shapes]
    particles = ParticleSet(
        x=x,
        volume=np.full(N, h**3, dtype=np.float32),
        object=obj,
        object_names=names,
        part=obj.copy(),
        part_names=[f"{n}/body" for n in names],
        surface=np.concatenate(surfs),
        normal=np.concatenate(norms).astype(np.float32),
        spacing=h,
    )
    f32 = lambda v: np.full(N, v, dtype=np.float32)  # noqa: E731 - tiny table builder
    fields = Fields(
        material=np.full(N, RIGID, dtype=np.int8),
        E=f32(1e10), nu=f32(0.3), rho=f32(1000.0),
        yield_stress=f32(0), friction_angle=f32(30), viscosity=f32(0), hardening=f32(0),
    )
    scene = Scene(
        path=Path("/dev/null/scene.yaml"),
        objects=tuple(specs),
        sim=SimConfig(gravity=gravity, ground=ground, domain=domain),
    )
    sim = RigidSimulation(particles, fields, scene, **kw)
    control = SimpleNamespace(
        E=fields.E, nu=fields.nu, rho=fields.rho, material=fields.material,
        gravity=np.asarray(gravity, dtype=np.float64),
        accel=np.zeros((N, 3), np.float32), impulse=np.zeros((N, 3), np.float32),
        pinned=np.array([specs[o].pinned is True for o in obj]), scale=1.0,
    )
    return sim, control, particles


def run(sim, control, duration, record=None):
    """Step to `duration` with max_dt; record(sim) after each step if given."""
    t = 0.0
    while t < duration - 1e-12:
        dt = min(sim.max_dt(control), duration - t)
        sim.step(control, dt)
        t += dt
        if record is not None:
            record(t, sim)
    return t


def com(sim, particles, o=0):
    return sim.positions()[particles.object == o].mean(axis=0)


# ---------------------------------------------------------------------------------------------
# closed forms
# ---------------------------------------------------------------------------------------------


def test_free_fall_matches_closed_form():
    h = 0.04
    z0 = 2.0
    sim, control, p = make_world([("ball", sphere_points(0.1, (0, 0, z0), h), {})], h)
    zs = []
    run(sim, control, 0.5, record=lambda t, s: zs.append((t, float(s.body_x[0, 2]))))
    t, z = np.array(zs).T
    exact = z0 - 0.5 * G * t**2
    err = np.abs(z - exact).max()
    print(f"free fall: max |z - (z0 - g t^2/2)| = {err * 1000:.3f} mm over {t[-1]:.2f} s")
    assert err < 2e-3
    assert sim.contacts().ground[0] == False  # noqa: E712 - numpy bool


def test_sliding_box_stops_at_v2_over_2_mu_g():
    h = 0.025
    v0, mu = 2.0, 0.3
    shape = box_points((0.2, 0.2, 0.1), (0, 0, 0.05), h)
    sim, control, p = make_world([("box", shape, {"velocity": (v0, 0, 0), "friction": mu})], h)
    x0 = com(sim, p)[0]
    run(sim, control, 1.2 * v0 / (mu * G))
    d = com(sim, p)[0] - x0
    exact = v0**2 / (2 * mu * G)
    print(f"sliding: distance {d:.4f} m, closed form {exact:.4f} m, ratio {d / exact:.3f}")
    assert abs(d / exact - 1) < 0.10
    assert np.linalg.norm(sim.body_v[0]) < 1e-3
    assert sim.contacts().ground[0]


@pytest.mark.parametrize("e", [0.5, 0.8])
def test_bounce_height_is_e_squared_h(e):
    h = 0.02
    drop = 0.5
    shape = sphere_points(0.1, (0, 0, 0.1 + drop), h)
    sim, control, p = make_world([("ball", shape, {"restitution": e})], h)
    bottom0 = float(sim.positions()[:, 2].min())
    state = {"hit": False, "apex": 0.0}

    def rec(t, s):
        zmin = float(s.positions()[:, 2].min())
        if s.contacts().ground[0]:
            state["hit"] = True
        elif state["hit"]:
            state["apex"] = max(state["apex"], zmin)

    t_fall = np.sqrt(2 * drop / G)
    run(sim, control, t_fall * (1 + 2 * e) + 0.05, record=rec)
    exact = e * e * bottom0
    print(f"bounce e={e}: apex {state['apex']:.4f} m, closed form e^2 h = {exact:.4f} m, "
          f"ratio {state['apex'] / exact:.3f}")
    assert state["hit"]
    assert abs(state["apex"] / exact - 1) < 0.15
