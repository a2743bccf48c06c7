"""MLS-MPM solver against closed forms and invariants (fast cases; CPU backend).

Particles are numpy boxes (engine.mpm.boxes), no meshes.
"""

import dataclasses

import numpy as np
import pytest

from engine.control import StaticController
from engine.materials import MATERIAL_ID, RIGID
from engine.mpm import MPMSimulation
from engine.mpm.boxes import make_scene
from engine.rollout import rollout
from engine.scene import SimConfig

G = 9.81


def _sim(boxes, spacing, **cfg):
    sim_cfg = SimConfig(**cfg)
    p, f, sc = make_scene(boxes, spacing, sim_cfg)
    sim = MPMSimulation(p, f, sc, arch="cpu")
    return p, f, sc, sim


def _inside(sim, x):
    lo, hi = sim.domain
    eps = 1e-5
    return bool(np.all(x >= lo - eps) and np.all(x <= hi + eps))


def test_free_fall_matches_closed_form():
    """Centre of mass of a block in free fall: z(t) = z0 - g t^2 / 2, fall distance within 2%."""
    p, f, sc, sim = _sim(
        [dict(name="block", lo=(0.4, 0.4, 0.6), hi=(0.6, 0.6, 0.8), E=1e5, nu=0.3, rho=1000)],
        1 / 64,
        duration=0.3,
        fps=30,
        grid=32,
        domain=((0, 0, 0), (1, 1, 1)),
    )
    r = rollout(sim, StaticController(p, f, sc), 0.3, 30)
    assert r.diverged is None
    z0 = r.positions[0, :, 2].mean()
    drop = z0 - r.positions[:, :, 2].mean(axis=1)
    exact = 0.5 * G * r.times**2
    k = r.times > 0.1
    rel = np.abs(drop[k] - exact[k]) / exact[k]
    print(f"free fall: largest relative error of the fall distance {rel.max():.4f}")
    assert rel.max() < 0.02, rel
    # no spread sideways in free fall
    assert np.ptp(r.positions[-1, :, 0]) == pytest.approx(np.ptp(r.positions[0, :, 0]), rel=0.02)


def test_bar_axial_vibration_period():
    """A hanging bar released into gravity, its top held: tip oscillation period T = 4L/sqrt(E/rho)
    (fixed-free bar, nu = 0 so the P-wave speed is the bar speed), within 10%."""
    L, E, rho = 0.5, 1e5, 1000.0
    top = 0.7
    dx_grid = 0.8 / 40
    pin_h = 2 * dx_grid
    p, f, sc, sim = _sim(
        [dict(name="bar", lo=(-0.04, -0.04, top - L), hi=(0.04, 0.04, top + pin_h), E=E, nu=0.0, rho=rho)],
        dx_grid / 2,
        grid=40,
        domain=((-0.4, -0.4, 0.0), (0.4, 0.4, 0.8)),
        ground=False,
        c_max=None,
    )
    ctl = StaticController(p, f, sc)
    c0 = ctl.control(0.0, 0.0)
    c0.pinned[:] = p.x[:, 2] > top  # the clamp above z = top
    fps = 400
    T_exact = 4 * L / np.sqrt(E / rho)
    r = rollout(sim, ctl, 3.2 * T_exact, fps)
    assert r.diverged is None
    tip = p.x[:, 2] < p.x[:, 2].min() + 0.011
    z = r.positions[:, tip, 2].mean(axis=1)
    s = z - z.mean()
    up = np.nonzero((s[:-1] < 0) & (s[1:] >= 0))[0]
    assert len(up) >= 2, "no oscillation"
    # crossing times (linear interpolation), mean spacing = period
    tc = r.times[up] + (r.times[1] - r.times[0]) * (-s[up] / (s[up + 1] - s[up]))
    T = float(np.mean(np.diff(tc)))
    print(f"bar: period {T:.4f} s vs 4L/c = {T_exact:.4f} s; tip swing {z.max() - z.min():.4f} m")
    assert abs(T - T_exact) / T_exact < 0.10, (T, T_exact)
    # amplitude: the static stretch rho g L^2 / (2E), the tip swinging about it to twice
    static = rho * G * L**2 / (2 * E)
    assert (z.max() - z.min()) == pytest.approx(2 * static, rel=0.35)


def test_momentum_conserved_in_collision():
    """Two elastic blocks collide with no gravity and no walls in reach: total momentum kept
    (relative error < 1%) while the struck block gains most of it."""
    boxes = [
        dict(
            name="a", lo=(0.2, 0.4, 0.4), hi=(0.36, 0.56, 0.56), E=2e5, nu=0.3, rho=1000, velocity=(2.0, 0, 0)
        ),
        dict(name="b", lo=(0.42, 0.38, 0.38), hi=(0.62, 0.58, 0.58), E=2e5, nu=0.3, rho=500),
    ]
    p, f, sc, sim = _sim(
        boxes, 1 / 80, grid=40, domain=((0, 0, 0), (1, 1, 1)), gravity=(0, 0, 0), ground=False
    )
    m = f.rho * p.volume
    p0 = (m[:, None] * sim.velocities()).sum(axis=0)
    touch = []
    r = rollout(
        sim, StaticController(p, f, sc), 0.15, 100, on_frame=lambda i, t, s: touch.append(s.contacts())
    )
    assert r.diverged is None
    v = sim.velocities()
    # contacts(): apart at first, touching during the collision, never the ground (none here)
    assert not sim.contacts().ground.any()
    assert any(1 in ci.touching[0] and 0 in ci.touching[1] for ci in touch)
    assert 1 not in touch[0].touching[0]
    p1 = (m[:, None] * v).sum(axis=0)
    print(f"collision: momentum relative error {np.linalg.norm(p1 - p0) / np.linalg.norm(p0):.2e}")
    assert np.linalg.norm(p1 - p0) / np.linalg.norm(p0) < 0.01
    vb = v[p.object == 1, 0].mean()
    assert vb > 0.5, "block b was not struck"
    assert _inside(sim, r.positions[-1])


def test_state_round_trip():
    """step, save, step more, restore, step again: the same positions."""
    boxes = [
        dict(name="a", lo=(0.3, 0.3, 0.3), hi=(0.5, 0.5, 0.5), material="sand", E=1e6, nu=0.3, rho=1600),
        dict(name="b", lo=(0.55, 0.3, 0.1), hi=(0.7, 0.45, 0.3), material="rigid", E=1e6, nu=0.3, rho=800),
    ]
    p, f, sc, sim = _sim(boxes, 1 / 64, grid=32, domain=((0, 0, 0), (1, 1, 1)))
    ctl = StaticController(p, f, sc)
    c = ctl.control(0.0, 0.0)
    dt = 0.5 * sim.max_dt(c)
    for _ in range(20):
        sim.step(c, dt)
    saved = sim.get_state()
    for _ in range(30):
        sim.step(c, dt)
    x_a = sim.positions()
    sim.set_state(saved)
    assert np.array_equal(sim.positions(), saved["x"])
    for _ in range(30):
        sim.step(c, dt)
    x_b = sim.positions()
    assert np.abs(x_a - x_b).max() < 1e-5
    assert np.abs(x_a - saved["x"]).max() > 2e-4  # it did move


def test_each_material_dropped_on_ground_stays_finite_and_inside():
    """One block of each of the six materials dropped on the ground side by side."""
    boxes = []
    mats = ["elastic", "plastic", "metal", "sand", "fluid", "rigid"]
    props = {"metal": (2e11, 0.29, 7850), "rigid": (1e10, 0.3, 800), "fluid": (2e6, 0.3, 1000)}
    for i, m in enumerate(mats):
        E, nu, rho = props.get(m, (3e5, 0.35, 1200))
        x0 = 0.1 + 0.15 * i
        boxes.append(
            dict(name=m, lo=(x0, 0.4, 0.2), hi=(x0 + 0.1, 0.5, 0.3), material=m, E=E, nu=nu, rho=rho)
        )
    p, f, sc, sim = _sim(boxes, 1 / 80, grid=40, domain=((0, 0, 0), (1, 1, 0.6)))
    assert sim.built["materials"] == mats
    touched = np.zeros(len(mats), bool)

    def on_frame(i, t, s):
        touched[:] |= s.contacts().ground

    r = rollout(sim, StaticController(p, f, sc), 0.4, 20, on_frame=on_frame)
    assert r.diverged is None, r.diverged
    x = r.positions[-1]
    assert np.all(np.isfinite(x)) and _inside(sim, x)
    assert x[:, 2].min() >= 0.0
    # everything came down to rest near the ground
    assert x[:, 2].max() < 0.3
    v = sim.velocities()
    rigid = p.object == mats.index("rigid")
    # the rigid block kept its shape: pairwise distances of a few particles unchanged
    idx = np.nonzero(rigid)[0][::37]
    d0 = np.linalg.norm(p.x[idx, None] - p.x[None, idx], axis=-1)
    d1 = np.linalg.norm(x[idx, None] - x[None, idx], axis=-1)
    assert np.abs(d1 - d0).max() < 2e-3
    assert np.abs(v[rigid]).max() < 0.5
    # ground contact seen by contacts()
    # every block reached the ground (metal, bounded to c_max and far below yield, may bounce)
    assert touched.all(), touched
    assert r.stats["scale_min"] < 1.0  # metal 2e11 was bounded


@pytest.mark.parametrize(
    "E,nu,rho,vel",
    [
        (1e2, 0.3, 1000.0, 0.0),
        (1e12, 0.3, 1000.0, 0.0),
        (1e6, 0.499, 1000.0, 0.0),
        (1e5, 0.3, 1.0, 0.0),
        (1e5, 0.3, 20000.0, 0.0),
        (1e7, 0.3, 2000.0, 50.0),
    ],
    ids=["E1e2", "E1e12", "nu0.499", "rho1", "rho2e4", "impact50"],
)
def test_extremes_finish_finite_and_inside(E, nu, rho, vel):
    """Extreme properties and a 50 m/s impact into a wall finish finite and inside the domain
    (default wave-speed bound c_max = 30 m/s)."""
    boxes = [
        dict(name="b", lo=(0.4, 0.4, 0.2), hi=(0.55, 0.55, 0.35), E=E, nu=nu, rho=rho, velocity=(vel, 0, 0))
    ]
    p, f, sc, sim = _sim(boxes, 1 / 64, grid=32, domain=((0, 0, 0), (1, 1, 1)))
    r = rollout(sim, StaticController(p, f, sc), 0.15, 20)
    assert r.diverged is None, r.diverged
    x = r.positions[-1]
    assert np.all(np.isfinite(x)) and _inside(sim, x)
    if vel > 0:
        assert x[:, 0].max() > 0.95  # it reached the wall at x = 1


def test_extreme_unbounded_stiff_steps_finite():
    """Without the bound (c_max null), E = 1e12: the CFL dt follows c = sqrt((lam+2mu)/rho) and the
    state stays finite over a few hundred steps."""
    boxes = [dict(name="b", lo=(0.4, 0.4, 0.0), hi=(0.5, 0.5, 0.1), E=1e12, nu=0.3, rho=1000)]
    p, f, sc, sim = _sim(boxes, 1 / 64, grid=32, domain=((0, 0, 0), (1, 1, 1)), c_max=None)
    ctl = StaticController(p, f, sc)
    c = ctl.control(0.0, 0.0)
    dt = sim.max_dt(c)
    cp = np.sqrt(1e12 * 1.35 / 1000)
    assert dt == pytest.approx(0.4 * (1 / 32) / cp, rel=0.02)
    for _ in range(300):
        sim.step(c, dt)
    assert sim.finite()
    assert np.abs(sim.velocities()).max() < 0.1


def test_pinned_and_material_switch():
    """A pinned block does not move; an elastic block turned fluid mid-air spreads on the ground;
    a block turned rigid moves as one body; switching back keeps the state finite."""
    boxes = [
        dict(name="pin", lo=(0.1, 0.4, 0.5), hi=(0.2, 0.5, 0.6), pinned=True),
        dict(name="jelly", lo=(0.4, 0.4, 0.2), hi=(0.55, 0.55, 0.35)),
        dict(name="stone", lo=(0.7, 0.4, 0.3), hi=(0.8, 0.5, 0.4)),
    ]
    p, f, sc = make_scene(boxes, 1 / 64, SimConfig(grid=32, domain=((0, 0, 0), (1, 1, 1))))
    sim = MPMSimulation(p, f, sc, materials_used=["fluid", "rigid"], arch="cpu")
    ctl = StaticController(p, f, sc)
    c = ctl.control(0.0, 0.0)
    x0 = sim.positions()
    dt = 0.5 * sim.max_dt(c)
    for _ in range(40):
        sim.step(c, dt)
    c.material[p.object == 1] = MATERIAL_ID["fluid"]
    c.material[p.object == 2] = RIGID
    for _ in range(400):
        sim.step(c, dt)
    x = sim.positions()
    assert sim.finite()
    assert np.abs(x[p.object == 0] - x0[p.object == 0]).max() == 0.0
    jelly = x[p.object == 1]
    assert np.ptp(jelly[:, 0]) > 1.3 * np.ptp(x0[p.object == 1, 0])  # spread as a fluid
    stone = p.object == 2
    idx = np.nonzero(stone)[0][::13]
    d0 = np.linalg.norm(x0[idx, None] - x0[None, idx], axis=-1)
    d1 = np.linalg.norm(x[idx, None] - x[None, idx], axis=-1)
    assert np.abs(d1 - d0).max() < 2e-3
    c.material[:] = MATERIAL_ID["elastic"]
    for _ in range(50):
        sim.step(c, dt)
    assert sim.finite() and _inside(sim, sim.positions())
    with pytest.raises(ValueError):
        c.material[0] = MATERIAL_ID["sand"]
        sim.step(c, dt)


def test_fused_gpu_path_matches_cpu_split_path():
    """The fused parallel P2G (the GPU path) and the CPU path (parallel stress, serial scatter)
    give the same steps; checked on the CPU backend with both."""
    boxes = [
        dict(
            name="a", lo=(0.3, 0.3, 0.3), hi=(0.45, 0.45, 0.45), material="plastic", E=3e5, nu=0.3, rho=1000
        ),
        dict(name="b", lo=(0.5, 0.3, 0.05), hi=(0.7, 0.5, 0.25), material="fluid", E=1e5, nu=0.3, rho=1000),
    ]
    p, f, sc, sim = _sim(boxes, 1 / 64, grid=32, domain=((0, 0, 0), (1, 1, 1)))
    assert sim.solver.serial_scatter
    c = StaticController(p, f, sc).control(0.0, 0.0)
    dt = sim.max_dt(c)
    s0 = sim.get_state()
    for _ in range(40):
        sim.step(c, dt)
    x_split = sim.positions()
    sim.set_state(s0)
    sim.solver.serial_scatter = False
    for _ in range(40):
        sim.step(c, dt)
    x_fused = sim.positions()
    assert np.abs(x_split - x_fused).max() < 1e-5
    assert np.abs(x_split - s0["x"]).max() > 1e-3


def test_rigid_body_spins_with_constant_angular_velocity():
    """A rigid block given a spin (impulse v = w x r) with no gravity and nothing to hit keeps its
    angular velocity (within 2%) and its shape while it turns about 90 degrees."""
    boxes = [dict(name="r", lo=(0.4, 0.45, 0.45), hi=(0.6, 0.55, 0.55), material="rigid", E=1e6, rho=500)]
    p, f, sc, sim = _sim(
        boxes, 1 / 64, grid=32, domain=((0, 0, 0), (1, 1, 1)), gravity=(0, 0, 0), ground=False
    )
    ctl = StaticController(p, f, sc)
    c = ctl.control(0.0, 0.0)
    w = np.array([0.0, 0.0, 4.0])
    xc = p.x.mean(axis=0)
    kick = np.cross(w, p.x - xc).astype(np.float32)
    dt = 2e-3
    sim.step(dataclasses.replace(c, impulse=kick), dt)

    def omega_z():
        x, v = sim.positions(), sim.velocities()
        r = x - x.mean(axis=0)
        return float(np.sum(r[:, 0] * v[:, 1] - r[:, 1] * v[:, 0]) / np.sum(r[:, 0] ** 2 + r[:, 1] ** 2))

    w1 = omega_z()
    # the kick carries no APIC affine part, so the first projection spreads it over the particles'
    # own inertia too (2 m dx^2/4 each): w1 = w I_points / (I_points + M dx^2 / 2)
    i_pts = np.sum((p.x[:, 0] - xc[0]) ** 2 + (p.x[:, 1] - xc[1]) ** 2) / p.n
    assert w1 == pytest.approx(4.0 * i_pts / (i_pts + 0.5 * (1 / 32) ** 2), rel=0.02)
    steps = int((np.pi / 2) / (w1 * dt))
    for _ in range(steps):
        sim.step(c, dt)
    x = sim.positions()
    print(f"rigid spin: w after kick {w1:.4f}, after 90 deg {omega_z():.4f} rad/s")
    assert omega_z() == pytest.approx(w1, rel=0.02)
    # turned by about 90 degrees: the long side now lies along y
    assert np.ptp(x[:, 1]) > 1.5 * np.ptp(x[:, 0])
    idx = np.arange(0, p.n, 17)
    d0 = np.linalg.norm(p.x[idx, None] - p.x[None, idx], axis=-1)
    d1 = np.linalg.norm(x[idx, None] - x[None, idx], axis=-1)
    assert np.abs(d1 - d0).max() < 2e-3


def test_plastic_deforms_permanently_elastic_recovers():
    """Dropped side by side from 0.15 m: the plastic block (low yield stress, 1e-3 E) stays
    flattened, the elastic block of the same E, nu, rho keeps its height; a steel block (2e11 Pa,
    yield 400 MPa, bounded to c_max) keeps its shape too: the bound scales E, not the yield
    stress, and the impact stress rho c v stays far below yield, as for real steel."""

    def drop(materials, E, rho):
        boxes = []
        for i, m in enumerate(materials):
            x0 = 0.15 + 0.25 * i
            boxes.append(
                dict(name=m, lo=(x0, 0.4, 0.15), hi=(x0 + 0.12, 0.52, 0.27), material=m, E=E, rho=rho)
            )
        p, f, sc, sim = _sim(boxes, 1 / 64, grid=32, domain=((0, 0, 0), (1, 1, 0.5)))
        r = rollout(sim, StaticController(p, f, sc), 0.8, 5)
        assert r.diverged is None
        x = r.positions[-1]
        h0 = float(np.ptp(p.x[p.object == 0, 2]))  # particle centres: 0.12 m less one spacing
        return {m: float(np.ptp(x[p.object == i, 2])) / h0 for i, m in enumerate(materials)}

    heights = drop(["elastic", "plastic"], 2e5, 1000.0)
    assert heights["plastic"] < 0.75, heights
    assert heights["elastic"] > 0.9, heights
    heights = drop(["metal"], 2e11, 7850.0)
    assert heights["metal"] > 0.97, heights


def _rot(a):
    """Rotation matrix of the rotation vector a (Rodrigues)."""
    th = np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]]) / th
    return np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K


def _quat(R):
    """Unit quaternion (w, x, y, z) of a rotation matrix R of less than a half turn."""
    w = np.sqrt(max(1e-12, 1 + np.trace(R))) / 2
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / (4 * w)
    return np.array([w, *v])


def _rotation_inputs(Fs, q0):
    """Taichi arrays of the F matrices and the guess quaternions, and one for the results."""
    import taichi as ti

    n = len(Fs)
    F = ti.Matrix.ndarray(3, 3, ti.f32, n)
    F.from_numpy(np.asarray(Fs, np.float32))
    Q = ti.Vector.ndarray(4, ti.f32, n)
    Q.from_numpy(np.asarray(q0, np.float32))
    return F, Q, ti.Matrix.ndarray(3, 3, ti.f32, n)


def test_rotation_extraction_matches_svd_stress():
    """The fixed-corotated stress with R from the rotation extraction equals the SVD-based one:
    random rotations (up to 180 degrees) of stretched F started cold from the identity, and
    inverted F (det F < 0) started warm from a guess within 30 degrees, as in a rollout where R
    moves a little per step."""
    import taichi as ti

    from engine.mpm import elastic
    from engine.runtime import init_taichi

    init_taichi("cpu")
    rng = np.random.default_rng(0)

    n = 400
    Fs, q0 = [], []
    for i in range(n):
        a = rng.normal(size=3)
        a *= rng.uniform(0.01, np.pi) / np.linalg.norm(a)
        R = _rot(a)
        S = np.diag(rng.uniform(0.5, 1.6, 3))
        guess = np.array([1.0, 0, 0, 0])
        if i % 2:
            S = np.diag(np.sort(rng.uniform(0.2, 1.5, 3))[::-1]) * np.array([1, 1, -1])  # inverted
            b = rng.normal(size=3)
            b *= rng.uniform(0.01, np.radians(30)) / np.linalg.norm(b)
            guess = _quat(_rot(b) @ R)
        U = _rot(rng.normal(size=3))
        Fs.append(R @ U @ S @ U.T)
        q0.append(guess)
    F, Q, out = _rotation_inputs(Fs, q0)
    ref = ti.Matrix.ndarray(3, 3, ti.f32, n)

    @ti.kernel
    def run(F: ti.types.ndarray(), Q: ti.types.ndarray(), out: ti.types.ndarray(), ref: ti.types.ndarray()):
        for p in range(F.shape[0]):
            tau, _q = elastic.kirchhoff(F[p], 1.0, 1.0, Q[p])
            out[p] = tau
            ref[p] = elastic.kirchhoff_svd(F[p], 1.0, 1.0)

    run(F, Q, out, ref)
    a, b = out.to_numpy(), ref.to_numpy()
    err = np.abs(a - b).max(axis=(1, 2)) / np.maximum(1.0, np.abs(b).max(axis=(1, 2)))
    print(f"rotation extraction vs SVD: largest relative stress difference {err.max():.2e}")
    assert err.max() < 1e-3, np.nonzero(err > 1e-3)


def test_rotation_extraction_converges_quadratically_when_warm():
    """Warm-started within 0.05 rad of the answer (as from the previous step), two iterations
    of the rotation extraction give R to 2e-6 for stretches from 0.6 to 1.5: its Newton step
    converges quadratically. With Müller's step alone (a third of the error left per step near
    the identity, more with anisotropic stretch) two iterations leave about 9e-3."""
    import taichi as ti

    from engine.mpm import elastic
    from engine.runtime import init_taichi

    init_taichi("cpu")
    rng = np.random.default_rng(3)

    n = 256
    Fs, q0, Rs = [], [], []
    for _ in range(n):
        a = rng.normal(size=3)
        a *= rng.uniform(0.01, np.pi * 0.9) / np.linalg.norm(a)
        R = _rot(a)
        U = _rot(rng.normal(size=3))
        Fs.append(R @ U @ np.diag(rng.uniform(0.6, 1.5, 3)) @ U.T)
        b = rng.normal(size=3)
        b *= rng.uniform(0.005, 0.05) / np.linalg.norm(b)
        q0.append(_quat(_rot(b) @ R))
        Rs.append(R)
    F, Q, out = _rotation_inputs(Fs, q0)
    old_iters = elastic.ROT_ITERS
    elastic.ROT_ITERS = 2  # read when the kernel below compiles
    try:

        @ti.kernel
        def run(F: ti.types.ndarray(), Q: ti.types.ndarray(), out: ti.types.ndarray()):
            for p in range(F.shape[0]):
                out[p] = elastic.quat_to_mat(elastic.extract_rotation(F[p], Q[p]))

        run(F, Q, out)
    finally:
        elastic.ROT_ITERS = old_iters
    err = np.abs(out.to_numpy() - np.asarray(Rs)).max()
    print(f"two warm-started iterations: largest |R - R_exact| {err:.2e}")
    assert err < 2e-6, err


def _impact_sim(E, nu, v):
    """The stability bench's cube (0.15 m, 1,000 particles, grid 20) 3 cm above the ground,
    moving down at v."""
    h = 0.075
    boxes = [
        dict(name="cube", lo=(-h, -h, 0.03), hi=(h, h, 0.18), E=E, nu=nu, rho=1000.0, velocity=(0, 0, -v))
    ]
    return _sim(boxes, 0.6 / 20 / 2, grid=20, domain=((-0.3, -0.3, 0.0), (0.3, 0.3, 0.6)), ground=True)


@pytest.mark.parametrize(
    "E,nu",
    [(1e4, 0.2), (1e4, 0.3), (1e5, 0.2), (1e5, 0.3)],
    ids=["E1e4nu.2", "E1e4nu.3", "E1e5nu.2", "E1e5nu.3"],
)
def test_elastic_impact_far_above_wave_speed_stays_finite(E, nu):
    """Regression: a soft elastic cube hitting the ground at 50 m/s (4 to 13 times its wave
    speed) is crushed flat; it used to diverge (F turned inside out every step, the CFL dt
    collapsing to ~1e-9 s). Now it ends finite, inside the domain and above the ground, and no
    particle's F is ever inverted."""
    p, f, sc, sim = _impact_sim(E, nu, 50.0)
    min_J = []

    def on_frame(i, t, s):
        min_J.append(float(np.linalg.det(s.get_state()["F"].astype(np.float64)).min()))

    r = rollout(sim, StaticController(p, f, sc), 0.15, 40, on_frame=on_frame)
    assert r.diverged is None, r.diverged
    assert sim.finite() and np.all(np.isfinite(r.positions))
    assert all(_inside(sim, x) for x in r.positions)
    assert r.positions[..., 2].min() >= 0.0
    assert r.stats["dt_min"] > 1e-5, r.stats
    assert min(min_J) > 0.0, min_J


def test_cfl_bounds_velocity_gradient():
    """max_dt keeps dt |C| <= cfl: particles at rest with a large velocity gradient C (as right
    after an impact) get a step that cannot turn I + dt C, and so F, inside out."""
    p, f, sc, sim = _impact_sim(1e5, 0.3, 0.0)
    c = StaticController(p, f, sc).control(0.0, 0.0)
    dt0 = sim.max_dt(c)
    st = sim.get_state()
    st["C"][:] = np.diag([0.0, 0.0, -2000.0]).astype(np.float32)
    sim.set_state(st)
    dt = sim.max_dt(c)
    assert dt * 2000.0 <= sim.cfl * (1 + 1e-5), (dt0, dt)
    sim.step(c, dt)
    assert np.linalg.det(sim.get_state()["F"].astype(np.float64)).min() > 0.0


def test_layer_on_ground_loses_compressive_gradient():
    """A layer of particles pressed onto the ground (z = 0, at rest) with a compressive C_zz:
    the nodes inside the ground take no normal velocity, so the gradient dies out within a few
    steps instead of sustaining itself through the APIC transfer."""
    p, f, sc, sim = _impact_sim(1e5, 0.3, 0.0)
    st = sim.get_state()
    st["x"][:, 2] = 0.0
    st["C"][:] = np.diag([0.0, 0.0, -2000.0]).astype(np.float32)
    sim.set_state(st)
    c = dataclasses.replace(StaticController(p, f, sc).control(0.0, 0.0), gravity=np.zeros(3))
    for _ in range(10):
        sim.step(c, sim.max_dt(c))
    czz = np.abs(sim.get_state()["C"][:, 2, 2]).max()
    assert czz < 200.0, czz


def test_elastic_update_keeps_f_away_from_flat_and_inverted():
    """elastic.update: F with J > J_FAST_MIN comes back unchanged (stress as kirchhoff); a flat
    or inverted F comes back with singular values >= SIG_FLOOR (det > 0)."""
    import taichi as ti

    from engine.mpm import elastic
    from engine.runtime import init_taichi

    init_taichi("cpu")
    rng = np.random.default_rng(1)
    n = 64
    Fs = []
    for i in range(n):
        Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        Q *= np.sign(np.linalg.det(Q))
        S = rng.uniform(0.5, 1.5, 3)
        if i % 2:
            S[2] = rng.uniform(-0.5, 0.01)  # flat or inverted
        Fs.append(Q @ np.diag(S) @ Q.T)
    F = ti.Matrix.ndarray(3, 3, ti.f32, n)
    F.from_numpy(np.asarray(Fs, np.float32))
    Fo = ti.Matrix.ndarray(3, 3, ti.f32, n)
    tau = ti.Matrix.ndarray(3, 3, ti.f32, n)
    ref = ti.Matrix.ndarray(3, 3, ti.f32, n)

    @ti.kernel
    def run(F: ti.types.ndarray(), Fo: ti.types.ndarray(), tau: ti.types.ndarray(), ref: ti.types.ndarray()):
        for p in range(F.shape[0]):
            q0 = ti.Vector([1.0, 0.0, 0.0, 0.0])
            a, t, _q = elastic.update(F[p], 1.0, 1.0, q0)
            Fo[p] = a
            tau[p] = t
            ref[p] = elastic.kirchhoff_svd(a, 1.0, 1.0)

    run(F, Fo, tau, ref)
    Fin, Fout = np.asarray(Fs), Fo.to_numpy().astype(np.float64)
    ok = np.linalg.det(Fin) > elastic.J_FAST_MIN
    assert np.abs(Fout[ok] - Fin[ok]).max() < 1e-6
    assert not ok.all()
    sig = np.linalg.svd(Fout[~ok], compute_uv=False)
    assert np.linalg.det(Fout[~ok]).min() > 0.0
    assert sig.min() >= elastic.SIG_FLOOR * (1 - 1e-4), sig.min()
    assert np.abs(tau.to_numpy() - ref.to_numpy()).max() < 1e-3


def test_kernel_cache_keeps_far_more_than_taichis_default(monkeypatch):
    """Taichi drops the least recently used quarter of its kernel cache past 100 MiB, about 28
    step kernels: the process starts it with a limit of gigabytes ($PHYSCHOREO_CACHE_MB to
    change it), so that kernels once compiled stay compiled."""
    from taichi.lang import impl

    from engine import runtime
    from engine.runtime import cache_max_bytes, init_taichi

    init_taichi("cpu")
    assert impl.current_cfg().offline_cache_max_size_of_files == cache_max_bytes() >= 1 << 30
    monkeypatch.setenv("PHYSCHOREO_CACHE_MB", "512")
    assert cache_max_bytes() == 512 << 20
    monkeypatch.setenv("PHYSCHOREO_CACHE_MB", "99999")
    assert cache_max_bytes() == (1 << 31) - 1
    for bad in ("0", "-3", "lots"):
        monkeypatch.setenv("PHYSCHOREO_CACHE_MB", bad)
        assert cache_max_bytes() == runtime.CACHE_MAX_BYTES


def test_quick_class_check_answers_as_taichis(tmp_path):
    """The start-up patch of Taichi's "defined inside a class?" check (engine.runtime) gives
    Taichi's own answer at every frame it may be asked about: a function, a call spread over
    lines, a class body, a one-line class (the one case it says yes), code with no source."""
    import taichi as ti
    from taichi.lang import kernel_impl

    from engine.runtime import init_taichi

    init_taichi("cpu")
    quick = kernel_impl._inside_class
    orig = kernel_impl._physchoreo_original_inside_class
    assert quick is not orig and kernel_impl._physchoreo_quick

    def both(level=1):  # level 1: the frame that called both()
        return quick(level_of_class_stackframe=level + 1), orig(level_of_class_stackframe=level + 1)

    got = [both(), both(2), both(3)]
    got.append(
        both(
            1,
        )
    )

    class Body:
        inside = both()

    src = "class OneLine: inside = both()\n"
    one = tmp_path / "one_line.py"
    one.write_text(src, encoding="utf-8")
    ns: dict = {"both": both}
    exec(compile(src, str(one), "exec"), ns)  # noqa: S102  (a source file on disk)
    exec(compile(src.replace("OneLine", "Made"), "<no file>", "exec"), ns)  # noqa: S102
    got += [Body.inside, ns["OneLine"].inside, ns["Made"].inside]
    assert all(a == b for a, b in got), got
    assert ns["OneLine"].inside == (True, True) and Body.inside == (False, False)

    @ti.data_oriented
    class Holder:  # a real decoration inside a data-oriented class
        @ti.kernel
        def k(self) -> ti.i32:
            return 1

    assert Holder().k() == 1


def test_source_lookups_once_answer_as_taichis():
    """The start-up patch that keeps each Taichi function's source lines (engine.runtime) answers
    as Taichi's own lookup, hands every caller its own list, and a kernel built through it
    still runs."""
    import taichi as ti
    from taichi.lang import _wrap_inspect, kernel_impl

    from engine.mpm import elastic
    from engine.runtime import init_taichi

    init_taichi("cpu")
    assert kernel_impl._physchoreo_source_once
    assert kernel_impl.getsourcelines is not _wrap_inspect.getsourcelines
    fns = (elastic.extract_rotation.__wrapped__, elastic.quat_to_mat.__wrapped__)
    for fn in (*fns, test_source_lookups_once_answer_as_taichis):
        want = _wrap_inspect.getsourcelines(fn)
        a = kernel_impl.getsourcelines(fn)
        a[0].append("changed by a caller\n")
        b = kernel_impl.getsourcelines(fn)
        assert b == want and a[0] is not b[0]
        assert kernel_impl.getsourcefile(fn) == _wrap_inspect.getsourcefile(fn)

    @ti.func
    def twice(x):
        return 2.0 * x

    @ti.kernel
    def k(y: ti.f32) -> ti.f32:
        return twice(y) + twice(1.0)

    assert k(3.0) == 8.0


def _contacts_everywhere(x, body, origin, inv_dx, nb, z_touch):
    """contacts() as defined, filling every cell: each cell's lowest and highest object id,
    and each particle's 27 cells (numpy and dicts, float32 cell indices as the kernel's)."""
    c = ((x.astype(np.float32) - origin) * inv_dx).astype(np.int32)
    lo: dict = {}
    hi: dict = {}
    for ci, o in zip(map(tuple, c), body.tolist(), strict=True):
        lo[ci] = min(lo.get(ci, o), o)
        hi[ci] = max(hi.get(ci, o), o)
    touch = np.zeros((nb, nb), np.int32)
    offs = [(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)]
    for ci, o in zip(map(tuple, c), body.tolist(), strict=True):
        for d in offs:
            nbc = (ci[0] + d[0], ci[1] + d[1], ci[2] + d[2])
            if nbc in hi:
                if lo[nbc] != o:
                    touch[o, lo[nbc]] = 1
                if hi[nbc] != o:
                    touch[o, hi[nbc]] = 1
    ground = np.zeros(nb, np.int32)
    np.maximum.at(ground, body, (x[:, 2] < z_touch).astype(np.int32))
    return touch, ground


@pytest.mark.parametrize("masks", [True, False])
def test_contacts_match_the_test_over_every_cell(masks, monkeypatch):
    """contacts() fills and reads only the cells where two objects' cell boxes (grown by a cell)
    overlap, per cell with bit masks of the objects (or per particle, past MASK_BODIES objects):
    the same touches and ground flags as the test per particle over every cell, for objects
    apart, near, interleaved (three in one cell) and on the ground, in consecutive calls (the
    cell arrays are left empty for the next)."""
    from engine.runtime import init_taichi

    init_taichi("cpu")
    import engine.mpm.solver as solver_mod  # once Taichi has started

    if not masks:
        monkeypatch.setattr(solver_mod, "MASK_BODIES", 0)
    boxes = [
        dict(name=f"o{i}", lo=(0.1 + 0.2 * i, 0.4, 0.3), hi=(0.2 + 0.2 * i, 0.5, 0.4), E=1e5, nu=0.3, rho=1e3)
        for i in range(4)
    ]
    p, f, sc, sim = _sim(boxes, 1 / 40, grid=16, domain=((0, 0, 0), (1, 1, 1)))
    s = sim.solver
    assert s._mask_mode() == masks
    geo = s.geo.to_numpy()
    origin, inv_dx = geo[0:3], geo[4]
    lo_x, hi_x = np.asarray(s.x_min, np.float32), np.asarray(s.x_max, np.float32)
    body = np.asarray(p.object, np.int32)
    rng = np.random.default_rng(3)
    z_touch = sim.dx + 0.5 * float(p.spacing)
    seen_touch = seen_apart = seen_ground = 0
    for trial in range(12):
        kind = trial % 3
        if kind == 0:  # interleaved: all four around one point
            centres = np.tile(rng.uniform(0.3, 0.7, size=3) * np.array([1, 1, 0.3]), (4, 1))
            spread = 0.03
        elif kind == 1:  # near one another
            centres = rng.uniform(0.35, 0.55, size=(4, 3)) * np.array([1, 1, 0.4])
            spread = 0.05
        else:  # apart: a row along x, 0.23 m (3.7 cells) between centres
            row = [np.linspace(0.15, 0.84, 4), np.full(4, 0.5), rng.uniform(0.02, 0.6, 4)]
            centres = np.stack(row, axis=1)
            spread = 0.01
        x = centres[body] + rng.normal(scale=spread, size=(p.n, 3))
        x = np.clip(x, lo_x, hi_x).astype(np.float32)
        st = sim.get_state()
        st.x[:] = x
        sim.set_state(st)
        touch, ground = s.contacts(z_touch)
        ref_t, ref_g = _contacts_everywhere(x, body, origin, inv_dx, s.n_bodies, z_touch)
        np.testing.assert_array_equal(touch, ref_t, err_msg=f"trial {trial}")
        np.testing.assert_array_equal(ground, ref_g, err_msg=f"trial {trial}")
        seen_touch += int(ref_t.any())
        seen_apart += int(not ref_t.any())
        seen_ground += int(ref_g.any())
    assert seen_touch >= 4 and seen_apart >= 2 and seen_ground >= 2, (seen_touch, seen_apart, seen_ground)
    empty_lo = 0 if masks else solver_mod.BIG
    assert (s.cell_lo.to_numpy() == empty_lo).all() and (s.cell_hi.to_numpy() == -1).all()
