"""Longer MPM validations (marked slow): granular column collapse against Lube et al. 2005,
dam break against Martin & Moyce 1952, Coulomb sliding, and each material alone on the ground.

    .venv/bin/python -m pytest -q -m slow tests/engine/test_mpm_slow.py
"""

from __future__ import annotations

import numpy as np
import pytest

from engine.control import StaticController
from engine.materials import MATERIALS
from engine.mpm import MPMSimulation
from engine.mpm.boxes import make_scene
from engine.rollout import rollout
from engine.scene import SimConfig

G = 9.81
pytestmark = pytest.mark.slow


def _front(x: np.ndarray, q: float = 99.5) -> float:
    """Front position: a high percentile of x (a few stray grains or droplets do not count)."""
    return float(np.percentile(x, q))


@pytest.mark.parametrize("a", [0.6, 1.2])
def test_granular_column_collapse_runout(a):
    """Quasi-2D column of sand (width L0, height a L0) against a wall, released: final run-out
    (L_inf - L0) / L0 = 1.2 a for a < 1.8 (Lube et al. 2005), within 30%
    (the front: the 99.9th percentile of x).
    Drucker-Prager, friction angle 30 deg, basal friction tan(22 deg) = 0.4, slab 0.04 m thick
    between slip walls. The run-out depends mostly on the basal friction: at a = 0.6 it measured
    0.54 with 0.5 and 0.91 with 0.3."""
    L0 = 0.1
    H0 = a * L0
    length = L0 * (1 + 1.2 * a) * 1.6
    thick = 0.04
    grid = 56
    dx = length / grid
    E = 1.2e5  # P-wave speed ~10 m/s: stiff enough (own-weight strain ~1%), cheap steps
    boxes = [
        dict(
            name="sand",
            lo=(0, 0, 0),
            hi=(L0, thick, H0),
            material="sand",
            E=E,
            nu=0.3,
            rho=1600,
            friction=0.4,
            friction_angle=30.0,
        )
    ]
    cfg = SimConfig(grid=grid, domain=((0, 0, 0), (length, thick, max(H0 * 1.3, 0.1))))
    p, f, sc = make_scene(boxes, dx / 2, cfg)
    sim = MPMSimulation(p, f, sc, arch="cpu")
    t_end = 6.0 * np.sqrt(H0 / G) + 0.15
    r = rollout(sim, StaticController(p, f, sc), t_end, 20)
    assert r.diverged is None
    L_inf = _front(r.positions[-1, :, 0], 99.9)
    runout = (L_inf - L0) / L0
    print(f"a={a}: runout {runout:.3f} vs Lube 1.2a = {1.2 * a:.3f}")
    assert runout == pytest.approx(1.2 * a, rel=0.30)
    # at rest at the end
    assert np.percentile(np.abs(sim.velocities()), 99) < 0.05


def test_dam_break_front_martin_moyce():
    """Water column of width a and height 2a released along a slip floor: front Z = x/a against
    T = t sqrt(2g/a) follows Martin & Moyce 1952 within 15% at T = 0.832, 1.997, 3.345."""
    a = 0.1
    length = 0.5
    thick = 0.04
    grid = 64
    dx = length / grid
    # weakly compressible: bulk wave speed ~20 m/s, about 10x the fastest flow
    boxes = [
        dict(
            name="water",
            lo=(0, 0, 0),
            hi=(a, thick, 2 * a),
            material="fluid",
            E=4.8e5,
            nu=0.3,
            rho=1000,
            friction=0.0,
            viscosity=1e-3,
        )
    ]
    cfg = SimConfig(grid=grid, domain=((0, 0, 0), (length, thick, 0.25)))
    p, f, sc = make_scene(boxes, dx / 2, cfg)
    sim = MPMSimulation(p, f, sc, arch="cpu")
    scale = np.sqrt(a / (2 * G))
    data = [(0.832, 1.217), (1.997, 2.292), (3.345, 4.134)]  # (T, Z)
    fps = 1.0 / (0.05 * scale)  # frames every 0.05 in T
    r = rollout(sim, StaticController(p, f, sc), 3.4 * scale, fps)
    assert r.diverged is None
    T = r.times / scale
    Z = np.array([_front(x[:, 0]) for x in r.positions]) / a
    for Tm, Zm in data:
        z = float(np.interp(Tm, T, Z))
        print(f"T={Tm}: Z={z:.3f} vs Martin & Moyce {Zm}")
        assert z == pytest.approx(Zm, rel=0.15)


def test_sliding_block_stops_at_coulomb_distance():
    """An elastic block sliding on the ground at v0 stops after v0^2 / (2 mu g), within 15%."""
    v0, mu = 1.0, 0.3
    boxes = [
        dict(
            name="b",
            lo=(0.1, 0.45, 0.0),
            hi=(0.2, 0.55, 0.05),
            E=2e5,
            nu=0.3,
            rho=1000,
            friction=mu,
            velocity=(v0, 0, 0),
        )
    ]
    p, f, sc = make_scene(boxes, 1 / 128, SimConfig(grid=64, domain=((0, 0, 0), (1, 1, 0.3))))
    sim = MPMSimulation(p, f, sc, arch="cpu")
    r = rollout(sim, StaticController(p, f, sc), 1.5 * v0 / (mu * G), 20)
    assert r.diverged is None
    d = r.positions[-1, :, 0].mean() - r.positions[0, :, 0].mean()
    exact = v0**2 / (2 * mu * G)
    print(f"sliding distance {d:.4f} vs {exact:.4f}")
    assert d == pytest.approx(exact, rel=0.15)


@pytest.mark.parametrize("material", MATERIALS)
def test_single_material_drop(material):
    """Each material alone (its own compiled kernel): dropped from 0.2 m, finite, inside, never above
    where it started, and seen touching the ground by contacts() (called from on_frame)."""
    E = {"metal": 2e11, "rigid": 1e10}.get(material, 3e5)
    boxes = [
        dict(name="b", lo=(0.4, 0.4, 0.2), hi=(0.55, 0.55, 0.35), material=material, E=E, nu=0.3, rho=1200)
    ]
    p, f, sc = make_scene(boxes, 1 / 64, SimConfig(grid=32, domain=((0, 0, 0), (1, 1, 0.6))))
    sim = MPMSimulation(p, f, sc, arch="cpu")
    assert sim.built["materials"] == [material]
    touched = []
    r = rollout(
        sim,
        StaticController(p, f, sc),
        0.6,
        10,
        on_frame=lambda i, t, s: touched.append(s.contacts().ground[0]),
    )
    assert r.diverged is None
    x = r.positions[-1]
    lo, hi = sim.domain
    assert np.all(x >= lo - 1e-5) and np.all(x <= hi + 1e-5)
    # no energy gained: never above where it started (an elastic block may still be bouncing)
    assert r.positions[1:, :, 2].max() < 0.35
    assert any(touched) and len(touched) == 6


def test_per_object_friction():
    """Two blocks sliding side by side with friction 0.3 and 0.6 (per-object friction scattered to
    the grid): each stops after v0^2 / (2 mu g), within 15%."""
    v0 = 1.0
    boxes = [
        dict(
            name=f"b{i}",
            lo=(0.1, y, 0.0),
            hi=(0.2, y + 0.1, 0.05),
            E=2e5,
            rho=1000,
            friction=mu,
            velocity=(v0, 0, 0),
        )
        for i, (y, mu) in enumerate([(0.2, 0.3), (0.6, 0.6)])
    ]
    p, f, sc = make_scene(boxes, 1 / 128, SimConfig(grid=64, domain=((0, 0, 0), (1, 1, 0.3))))
    sim = MPMSimulation(p, f, sc, arch="cpu")
    assert sim.solver.per_particle_friction
    r = rollout(sim, StaticController(p, f, sc), 1.5 * v0 / (0.3 * G), 10)
    assert r.diverged is None
    for i, mu in enumerate([0.3, 0.6]):
        k = p.object == i
        d = r.positions[-1, k, 0].mean() - r.positions[0, k, 0].mean()
        exact = v0**2 / (2 * mu * G)
        print(f"mu {mu}: sliding distance {d:.4f} vs {exact:.4f}")
        assert d == pytest.approx(exact, rel=0.15)
