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
    # one face normal per sample, as mesh sampling gives (edges and corners: z, then x, then y faces)
    normal = np.zeros_like(x)
    for k in (1, 0, 2):
        lo, hi = idx[:, k] == 0, idx[:, k] == counts[k] - 1
        normal[lo | hi] = 0.0
        normal[lo, k] = -1.0
        normal[hi, k] = 1.0
    surface = np.abs(normal).sum(axis=1) > 0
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
        E=f32(1e10),
        nu=f32(0.3),
        rho=f32(1000.0),
        yield_stress=f32(0),
        friction_angle=f32(30),
        viscosity=f32(0),
        hardening=f32(0),
    )
    scene = Scene(
        path=Path("/dev/null/scene.yaml"),
        objects=tuple(specs),
        sim=SimConfig(gravity=gravity, ground=ground, domain=domain),
    )
    sim = RigidSimulation(particles, fields, scene, **kw)
    control = SimpleNamespace(
        E=fields.E,
        nu=fields.nu,
        rho=fields.rho,
        material=fields.material,
        gravity=np.asarray(gravity, dtype=np.float64),
        accel=np.zeros((N, 3), np.float32),
        impulse=np.zeros((N, 3), np.float32),
        pinned=np.array([specs[o].pinned is True for o in obj]),
        scale=1.0,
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
    print(
        f"bounce e={e}: apex {state['apex']:.4f} m, closed form e^2 h = {exact:.4f} m, "
        f"ratio {state['apex'] / exact:.3f}"
    )
    assert state["hit"]
    assert abs(state["apex"] / exact - 1) < 0.15


def test_resting_box_does_not_drift():
    h = 0.025
    shape = box_points((0.2, 0.2, 0.1), (0, 0, 0.05), h)
    sim, control, p = make_world([("box", shape, {"friction": 0.5})], h)
    x0 = sim.positions().copy()
    worst = [0.0]
    run(
        sim,
        control,
        2.0,
        record=lambda t, s: worst.__setitem__(0, max(worst[0], float(np.abs(s.positions() - x0).max()))),
    )
    print(f"resting box: largest particle displacement over 2 s {worst[0] * 1000:.4f} mm")
    assert worst[0] < 1e-3
    assert sim.contacts().ground[0]


def test_colliding_bodies_conserve_linear_momentum():
    h = 0.025
    a = box_points((0.2, 0.2, 0.2), (-0.3, 0, 1.0), h)
    b = sphere_points(0.12, (0.3, 0.03, 1.02), h)
    sim, control, p = make_world(
        [
            ("a", a, {"velocity": (2.0, 0, 0), "restitution": 0.5}),
            ("b", b, {"velocity": (-1.0, 0, 0), "restitution": 0.5}),
        ],
        h,
        gravity=(0.0, 0.0, 0.0),
        ground=False,
    )
    P0 = (sim.mass[:, None] * sim.body_v).sum(axis=0)
    touched = [False]
    run(
        sim,
        control,
        0.5,
        record=lambda t, s: touched.__setitem__(0, touched[0] or s.contacts().touches(0, 1)),
    )
    P1 = (sim.mass[:, None] * sim.body_v).sum(axis=0)
    err = np.linalg.norm(P1 - P0) / np.linalg.norm(P0)
    print(
        f"collision: momentum before {P0}, after {P1}, relative change {err:.2e}; "
        f"velocities after {sim.body_v[:, 0]}"
    )
    assert touched[0]
    assert sim.body_v[0, 0] < 2.0 - 0.5 and sim.body_v[1, 0] > -1.0 + 0.5  # they did exchange momentum
    assert err < 0.02


@pytest.mark.parametrize("e", [0.0, 0.5, 1.0])
def test_head_on_boxes_restitution_without_spin(e):
    h = 0.025
    a = box_points((0.2, 0.2, 0.2), (-0.3, 0, 1.0), h)
    b = box_points((0.2, 0.2, 0.2), (0.3, 0, 1.0), h)
    sim, control, p = make_world(
        [
            ("a", a, {"velocity": (2.0, 0, 0), "restitution": e}),
            ("b", b, {"velocity": (-1.0, 0, 0), "restitution": e}),
        ],
        h,
        gravity=(0.0, 0.0, 0.0),
        ground=False,
    )
    run(sim, control, 0.3)
    v = sim.body_v[:, 0]
    e_eff = (v[1] - v[0]) / 3.0
    spin = float(np.abs(sim.body_omega).max())
    print(
        f"head-on boxes e={e}: separation/approach speed {e_eff:.4f}, velocities {v}, largest spin {spin:.2e}"
    )
    assert e_eff == pytest.approx(e, abs=0.03)
    assert (sim.mass * v).sum() == pytest.approx(sim.mass[0] * 2.0 - sim.mass[1] * 1.0, rel=1e-6)
    assert spin < 1e-2


def _ramp_world(mu, h, theta_deg=30.0):
    """A pinned plate tilted by theta about y (rising towards +x) with a block resting on it."""
    th = np.radians(theta_deg)
    R = np.array([[np.cos(th), 0, -np.sin(th)], [0, 1, 0], [np.sin(th), 0, np.cos(th)]])
    x, s, n = box_points((1.6, 0.4, 0.1), (0, 0, 0), h)
    ramp = (x @ R.T + [0, 0, 0.6], s, n @ R.T)
    up = R @ np.array([0, 0, 1.0])
    bx, bs, bn = box_points((0.1, 0.1, 0.1), (0, 0, 0), h)
    block = (bx @ R.T + np.array([0, 0, 0.6]) + 0.1 * up, bs, bn @ R.T)
    sim, control, p = make_world(
        [("ramp", ramp, {"pinned": True, "friction": mu}), ("block", block, {"friction": mu})],
        h,
        domain=((-3, -3, 0), (3, 3, 3)),
    )
    return sim, control, R @ np.array([-1.0, 0, 0]), th


def test_block_slides_down_a_ramp_at_g_sin_minus_mu_cos():
    mu, T = 0.2, 0.4
    sim, control, down, th = _ramp_world(mu, 0.025)
    x0 = sim.body_x[1].copy()
    run(sim, control, T)
    d = float((sim.body_x[1] - x0) @ down)
    exact = 0.5 * G * (np.sin(th) - mu * np.cos(th)) * T**2
    print(f"ramp 30 deg, mu {mu}: slid {d:.4f} m in {T} s, closed form {exact:.4f} m, ratio {d / exact:.3f}")
    assert d == pytest.approx(exact, rel=0.05)
    assert sim.contacts().touches(0, 1)


def test_block_holds_on_a_ramp_when_mu_exceeds_tan_theta():
    sim, control, down, th = _ramp_world(0.8, 0.025)  # tan 30 deg = 0.577
    x0 = sim.body_x[1].copy()
    run(sim, control, 1.0)
    d = float(np.abs(sim.body_x[1] - x0).max())
    print(f"ramp 30 deg, mu 0.8: block moved {d * 1000:.4f} mm in 1 s")
    assert d < 2e-4


@pytest.mark.parametrize(
    "footprints, h, duration",
    [
        ((0.3, 0.3, 0.3), 0.05, 1.0),
        ((0.4, 0.3, 0.2), 0.05, 1.0),
        pytest.param((0.3, 0.3, 0.3), 0.025, 2.0, marks=pytest.mark.slow),
        pytest.param((0.4, 0.3, 0.2), 0.025, 2.0, marks=pytest.mark.slow),
    ],
)
def test_stacked_boxes_stay_stacked(footprints, h, duration):
    shapes, z = [], 0.0
    for i, w in enumerate(footprints):
        shapes.append((f"b{i}", box_points((w, w, 0.1), (0, 0, z + 0.05), h), {"friction": 0.5}))
        z += 0.1
    sim, control, p = make_world(shapes, h)
    x0 = sim.body_x.copy()
    run(sim, control, duration)
    moved = np.abs(sim.body_x - x0).max()
    print(
        f"stack {footprints} h={h}: largest centre-of-mass displacement "
        f"over {duration} s {moved * 1000:.3f} mm"
    )
    assert sim.finite()
    assert moved < 3e-3
    info = sim.contacts()
    assert info.ground[0] and not info.ground[1:].any()
    assert info.touches(0, 1) and info.touches(1, 2)


@pytest.mark.parametrize("ratio, tol_mm", [(3.0, 0.1), (10.0, 0.5), (100.0, 6.0)])
def test_heavy_box_on_light_box(ratio, tol_mm):
    """A light box squeezed between a heavy one (its centre 1 cm off) and the ground: one
    Gauss-Seidel pass per substep lets it creep sideways (0.3 mm/s at 3:1, 2 mm/s at 10:1,
    26 mm/s at 100:1 here); the STACK_ITERATIONS passes while bodies touch hold it to
    about 0.01, 0.1 and 2.3 mm/s."""
    h = 0.05
    shapes = [
        ("light", box_points((0.3, 0.3, 0.1), (0, 0, 0.05), h), {"friction": 0.5}),
        ("heavy", box_points((0.3, 0.3, 0.1), (0.01, 0, 0.15), h), {"friction": 0.5}),
    ]
    moved = {}
    for passes in (1, None):
        sim, control, p = make_world(shapes, h, iterations=passes)
        rho = np.array(control.rho)
        rho[p.object == 1] *= ratio
        control.rho = rho
        x0 = sim.body_x.copy()
        run(sim, control, 1.0)
        assert sim.finite()
        moved[passes] = float(np.abs(sim.body_x - x0).max())
    print(
        f"heavy on light {ratio}:1: largest centre-of-mass displacement over 1 s "
        f"{moved[None] * 1000:.3f} mm (one pass per substep: {moved[1] * 1000:.3f} mm)"
    )
    assert moved[None] < tol_mm * 1e-3
    assert moved[None] < 0.5 * moved[1]  # the stack passes are what holds it


def test_50_m_per_s_impact_into_ground_stays_finite_and_above():
    h = 0.02
    shape = sphere_points(0.1, (0, 0, 0.4), h)
    sim, control, p = make_world([("ball", shape, {"velocity": (3.0, 0, -50.0), "restitution": 0.3})], h)
    lowest = [np.inf]
    run(
        sim,
        control,
        0.3,
        record=lambda t, s: lowest.__setitem__(0, min(lowest[0], float(s.positions()[:, 2].min()))),
    )
    print(f"50 m/s impact: lowest particle z {lowest[0] * 1000:.3f} mm, final v {sim.body_v[0]}")
    assert sim.finite()
    assert lowest[0] > -0.5 * h
    assert np.linalg.norm(sim.body_v[0]) < 0.3 * 51.0  # no energy gained: rebound at most e * |v|


@pytest.mark.parametrize("pinned", [True, False])
def test_50_m_per_s_into_a_thin_plate_does_not_tunnel(pinned):
    h = 0.025
    plate = box_points((0.05, 0.6, 0.6), (0.5, 0, 0.5), h)  # two particle layers thick
    box = box_points((0.1, 0.1, 0.1), (0.0, 0.0, 0.5), h)
    sim, control, p = make_world(
        [("plate", plate, {"pinned": pinned, "restitution": 0.3}), ("box", box, {"velocity": (50.0, 0, 0)})],
        h,
        gravity=(0, 0, 0),
        ground=False,
        domain=((-3, -3, -3), (3, 3, 3)),
    )
    P0 = (sim.mass[:, None] * sim.body_v).sum(axis=0)
    front = []
    run(sim, control, 0.05, record=lambda t, s: front.append(float(s.positions()[p.object == 1, 0].max())))
    print(
        f"50 m/s into a plate (pinned {pinned}): box front reached x = {max(front):.5f} (plate face 0.475), "
        f"velocities {sim.body_v[:, 0]}"
    )
    assert sim.finite()
    assert max(front) < 0.475 + 0.5 * h
    e = 0.5 * (0.3 + 0.0)  # the pair's restitution: the average of the two objects'
    assert sim.body_v[0, 0] - sim.body_v[1, 0] == pytest.approx(e * 50.0, rel=0.02)
    if not pinned:
        assert np.allclose((sim.mass[:, None] * sim.body_v).sum(axis=0), P0, rtol=1e-9, atol=1e-9)


def test_50_m_per_s_into_a_wall_stays_inside_domain():
    h = 0.02
    shape = box_points((0.1, 0.1, 0.1), (0.3, 0, 0.3), h)
    dom = ((-0.5, -0.5, 0.0), (0.5, 0.5, 1.0))
    sim, control, p = make_world(
        [("box", shape, {"velocity": (50.0, 5.0, 0.0), "restitution": 0.5})], h, domain=dom
    )
    lo, hi = np.array(dom)
    worst = [0.0]

    def rec(t, s):
        x = s.positions()
        worst[0] = max(worst[0], float(np.max(lo - x)), float(np.max(x - hi)))

    run(sim, control, 0.3, record=rec)
    print(f"50 m/s wall impact: largest excursion outside the domain {worst[0] * 1000:.3f} mm")
    assert sim.finite()
    assert worst[0] < 0.5 * h


def test_tilted_box_tumbles_and_settles_flat():
    h = 0.025
    x, s, n = box_points((0.2, 0.1, 0.3), (0, 0, 0), h)
    a, b = np.radians(35.0), np.radians(20.0)
    Rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    Ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    R = Ry @ Rx
    x = x @ R.T
    x[:, 2] += 0.3 - x[:, 2].min()
    sim, control, p = make_world([("box", (x, s, n @ R.T), {"friction": 0.6, "restitution": 0.2})], h)
    run(sim, control, 2.5)
    z = sim.positions()[:, 2]
    print(
        f"tilted drop: final lowest z {z.min() * 1000:.3f} mm, |v| {np.linalg.norm(sim.body_v[0]):.2e}, "
        f"|omega| {np.linalg.norm(sim.body_omega[0]):.2e}"
    )
    assert sim.finite()
    assert z.min() > -0.5 * h
    assert np.linalg.norm(sim.body_v[0]) < 0.02 and np.linalg.norm(sim.body_omega[0]) < 0.1
    # resting on a face: its four corners at the ground
    assert np.sum(z < 1e-3) >= 4


# ---------------------------------------------------------------------------------------------
# interface
# ---------------------------------------------------------------------------------------------


def test_pinned_body_holds_and_unpins():
    h = 0.025
    shelf = box_points((0.4, 0.4, 0.1), (0, 0, 0.5), h)
    cube = box_points((0.1, 0.1, 0.1), (0, 0, 0.7), h)
    sim, control, p = make_world([("shelf", shelf, {"pinned": True}), ("cube", cube, {})], h)
    x0 = sim.positions()
    run(sim, control, 0.6)
    x1 = sim.positions()
    shelf_i = p.object == 0
    assert np.abs(x1[shelf_i] - x0[shelf_i]).max() == 0.0
    cube_bottom = x1[~shelf_i, 2].min()
    assert abs(cube_bottom - 0.55) < 2e-3  # resting on the shelf top
    assert sim.contacts().touches(0, 1)
    control.pinned = np.zeros(p.n, dtype=bool)  # the timeline unpins the shelf
    run(sim, control, 0.2)
    assert sim.positions()[shelf_i, 2].mean() < 0.5 - 0.1


def test_state_round_trip_is_exact():
    h = 0.025
    shape = box_points((0.2, 0.1, 0.1), (0, 0, 0.3), h)
    sim, control, p = make_world([("box", shape, {"velocity": (1.0, 0.5, 0.0)})], h)
    run(sim, control, 0.2)
    s = sim.get_state()
    assert all(isinstance(v, np.ndarray) for v in s.values())
    run(sim, control, 0.3)
    a = sim.positions().copy()
    sim.set_state(s)
    run(sim, control, 0.3)
    assert np.array_equal(a, sim.positions())


def test_impulse_and_acceleration_controls():
    h = 0.025
    shape = box_points((0.2, 0.2, 0.2), (0, 0, 1.0), h)
    sim, control, p = make_world([("box", shape, {})], h, gravity=(0, 0, 0), ground=False)
    control.impulse = np.tile(np.float32([1.0, 0, 0]), (p.n, 1))
    sim.step(control, 1e-3)
    assert np.allclose(sim.body_v[0], [1.0, 0, 0], atol=1e-6)
    control.impulse = np.zeros((p.n, 3), np.float32)
    # opposite pushes on the two halves: a pure torque about z
    r = p.x - p.x.mean(axis=0)
    control.accel = np.zeros((p.n, 3), np.float32)
    control.accel[:, 1] = np.where(r[:, 0] > 1e-4, 2.0, np.where(r[:, 0] < -1e-4, -2.0, 0.0))
    sim.step(control, 0.01)
    assert np.allclose(sim.body_v[0], [1.0, 0, 0], atol=1e-5)
    assert sim.body_omega[0, 2] > 0.0 and abs(sim.body_omega[0, 0]) < 1e-6


def test_max_dt_limits_motion_per_step():
    h = 0.02
    shape = sphere_points(0.1, (0, 0, 1.0), h)
    sim, control, p = make_world([("ball", shape, {"velocity": (0, 0, -40.0)})], h)
    assert sim.max_dt(control) == pytest.approx(0.5 * h / 40.0)
    sim.body_v[:] = 0.0
    assert sim.max_dt(control) == pytest.approx(1.0 / 240.0)


def test_interface_shapes_and_built():
    h = 0.025
    sim, control, p = make_world(
        [
            ("a", box_points((0.1, 0.1, 0.1), (0, 0, 0.05), h), {}),
            ("b", sphere_points(0.05, (0.5, 0, 0.3), h), {}),
        ],
        h,
    )
    assert sim.n == p.n
    assert sim.positions().shape == (p.n, 3) and sim.positions().dtype == np.float32
    assert np.allclose(sim.positions(), p.x, atol=1e-6)
    sim.step(control, 1.0 / 240.0)
    assert sim.velocities().shape == (p.n, 3)
    assert sim.built["solver"] == "xpbd" and sim.built["mpm_grid"] is None and sim.built["bodies"] == 2
    info = sim.contacts()
    assert (
        isinstance(info, ContactInfo) and info.ground.shape == (2,) and info.ground[0] and not info.ground[1]
    )
    assert sim.finite()


def test_rejects_deformable_particles():
    h = 0.025
    sim, control, p = make_world([("a", box_points((0.1, 0.1, 0.1), (0, 0, 0.05), h), {})], h)
    fields = Fields(
        **{k: np.array(v) for k, v in control.__dict__.items() if k in ("E", "nu", "rho")},
        material=np.zeros(p.n, np.int8),
        yield_stress=np.zeros(p.n),
        friction_angle=np.zeros(p.n),
        viscosity=np.zeros(p.n),
        hardening=np.zeros(p.n),
    )
    with pytest.raises(ValueError, match="rigid"):
        RigidSimulation(p, fields, sim.scene)


def test_density_edit_keeps_particles_in_place():
    h = 0.025
    shape = box_points((0.2, 0.1, 0.1), (0, 0, 1.0), h)
    sim, control, p = make_world([("box", shape, {})], h, gravity=(0, 0, 0), ground=False)
    m0 = sim.mass[0]
    rho = np.array(control.rho)
    rho[p.x[:, 0] > 0] *= 3.0
    control.rho = rho
    x0 = sim.positions()
    sim.step(control, 1e-3)
    assert sim.mass[0] == pytest.approx(m0 * 2.0, rel=0.15)
    assert np.abs(sim.positions() - x0).max() < 1e-6
    mi = rho * p.volume
    assert sim.body_x[0, 0] == pytest.approx(float((mi * p.x[:, 0]).sum() / mi.sum()), abs=1e-6)


def test_rollout_drives_the_rigid_solver():
    """make_simulation picks the XPBD solver for an all-rigid scene; the shared rollout loop
    with the StaticController drives it (pinned parts from the scene, checkpoint restart)."""
    from engine.control import StaticController
    from engine.rollout import rollout
    from engine.simulation import make_simulation

    h = 0.025
    sim0, _, p = make_world(
        [
            ("ball", sphere_points(0.1, (0, 0, 1.0), h), {}),
            ("post", box_points((0.1, 0.1, 0.1), (1, 0, 1), h), {"pinned": True}),
        ],
        h,
    )
    fields = Fields(
        material=np.full(p.n, RIGID, dtype=np.int8),
        E=np.full(p.n, 1e10, np.float32),
        nu=np.full(p.n, 0.3, np.float32),
        rho=np.full(p.n, 1000.0, np.float32),
        yield_stress=np.zeros(p.n, np.float32),
        friction_angle=np.zeros(p.n, np.float32),
        viscosity=np.zeros(p.n, np.float32),
        hardening=np.zeros(p.n, np.float32),
    )
    sim = make_simulation(p, fields, sim0.scene)
    assert isinstance(sim, RigidSimulation) and sim.built["mpm_grid"] is None
    res = rollout(
        sim, StaticController(p, fields, sim0.scene), duration=0.3, fps=20, checkpoint_every_frame=True
    )
    assert res.diverged is None and res.positions.shape == (7, p.n, 3)
    ball = p.object == 0
    z = res.positions[:, ball, 2].mean(axis=1)
    assert np.allclose(z, 1.0 - 0.5 * G * res.times**2, atol=2e-3)
    assert np.abs(res.positions[:, ~ball] - p.x[~ball]).max() < 1e-6  # pinned by the scene
    # restart from the frame-3 checkpoint reproduces the same frames
    res2 = rollout(sim, StaticController(p, fields, sim0.scene), 0.3, 20, start_state=res.checkpoints[3])
    assert np.allclose(res2.positions, res.positions[3:], atol=1e-6)


def test_quaternion_helpers_round_trip():
    from engine.rigid._quat import (
        omega_from_quats_py,
        quat_to_mat,
        quat_to_mat_py,
        rotate,
        rotate_by_small_angle,
    )

    rng = np.random.default_rng(3)
    q = rng.normal(size=4)
    q = list(q / np.linalg.norm(q))
    v = rng.normal(size=3)
    R = quat_to_mat(np.array(q))
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12) and np.linalg.det(R) == pytest.approx(1.0)
    assert np.allclose(rotate(q, v), R @ v) and np.allclose(quat_to_mat_py(q), R)
    w, h = np.array([0.3, -1.2, 2.0]), 1e-4
    q2 = rotate_by_small_angle(q, tuple(h * w))
    assert np.allclose(omega_from_quats_py(q2, q, h), w, rtol=1e-6)
