"""Liquids and coupling (issue 19): bodies sink, float and settle as Archimedes and the drag law
say. Small grids; the sweeps are in `physchoreo bench accuracy` (app/bench/accuracy.py)."""

from __future__ import annotations

import numpy as np
import pytest

from app.bench import accuracy as A
from app.bench._cases import Box, build, run, sim_config


@pytest.fixture(scope="module", autouse=True)
def _taichi():
    from engine.runtime import init_taichi

    init_taichi("cpu")


@pytest.mark.parametrize("layout", ["_float_layout", "_float_rigid_layout"])
def test_light_box_floats_at_its_archimedes_depth(layout):
    """A block of half the water's density, released with its bottom at the surface, settles
    with half its height under water (within 15 % at 3 cells per block height), as an elastic
    MPM block and as a rigid one (the rigid projection, two-way coupled through the grid). The
    liquid's contact impulses on a rigid body's nodes are solved against the velocity of the
    whole body; with the node's own share of the body's mass as the partner (a node free to move
    alone) the rigid block floated at 0.78 of its height."""
    boxes, cfg, spacing = getattr(A, layout)(16)
    b = build(boxes, cfg, spacing)
    try:
        err, r = A.float_error(b, 10.0, A.BASE_CFL, ratios=(0.5,), duration=1.0)
    finally:
        b.close()
    assert r.finite
    assert err < 0.15, r.detail


def test_rigid_box_floats_at_its_depth_with_liquid_beside_it():
    """A rigid block of 0.8 of the water's density floats with 0.8 of its height under water
    (within 8 %, grid 16), and the water reaches its sides. Before the contact at a rigid node
    asked whether the body and the liquid touch there (liquid.py, 2c), the body's fringe nodes
    held the water off about a cell: an empty column beside the block, and it floated at 0.70
    (0.69 on grid 32). Measured with the test: 0.82."""
    boxes, cfg, spacing = A._float_rigid_layout(16)
    b = build(boxes, cfg, spacing)
    try:
        err, r = A.float_error(b, 10.0, A.BASE_CFL, ratios=(0.8,))
    finally:
        b.close()
    assert r.finite
    assert err < 0.08, r.detail
    pos = r.positions[-1].astype(np.float64)
    blk = b.particles.object == 1
    w = pos[~blk]
    s = b.particles.spacing
    bottom = float(pos[blk, 2].min())
    x0, x1 = float(pos[blk, 0].min()) - s / 2, float(pos[blk, 0].max()) + s / 2  # the block's faces
    side = w[(w[:, 2] > bottom + 0.005) & (w[:, 2] < bottom + 0.015)]  # beside the submerged sides
    gap = np.minimum(np.abs(side[:, 0] - x0), np.abs(side[:, 0] - x1))
    # water particle centres within one spacing of a face (none before: the gap was 2 spacings)
    assert np.count_nonzero(gap < s) >= 8, np.sort(gap)[:8]


def _neutral_drift(material: str) -> float:
    """Largest |dz| (m) over 0.3 s of a block of the water's own density held under water
    (released at rest, the water at its hydrostatic compression)."""
    W, D, z0 = 0.16, 0.09, 0.03
    dx = W / 16
    dom = ((-W / 2, 0.0, 0.0), (W / 2, 4 * dx, 0.12))
    cfg = sim_config(grid=16, domain=dom, ground=True, gravity=(0.0, 0.0, -9.81), c_max=None)
    E = 1e10 if material == "rigid" else 1e6
    T = 4 * dx
    boxes = [
        Box("water", (-W / 2, 0.0, 0.0), (W / 2, T, D), "fluid", 2e6, 0.3, 1000.0, friction=0.0, carve=True),
        Box("block", (-0.03, 0.0, z0), (0.03, T, z0 + 0.03), material, E, 0.3, 1000.0, friction=0.0),
    ]
    b = build(boxes, cfg, dx / 2)
    try:
        ctrl = A._static(b, 10.0)
        r = run(b, 0.3, 50.0, controller=ctrl, F0=A._hydrostatic_F(b, ctrl, D))
    finally:
        b.close()
    blk = b.particles.object == 1
    z = r.positions[:, blk, 2].astype(np.float64).mean(axis=1)
    assert r.finite
    return float(np.max(np.abs(z - z[0])))


def test_neutral_rigid_body_neither_sinks_nor_rises():
    """Archimedes with no added mass or drag in the way: a rigid body as dense as the water
    around it has no net force. Measured 1.2 mm over 0.3 s; with the node's own share of the
    body's mass as the contact partner the block sank 14 mm in that time (held still, it got
    0.65-0.8 of rho g V). (An elastic block drifts 4 mm: docs/limitations.md.)"""
    assert _neutral_drift("rigid") < 0.003


def _sink(material: str, ratio: float = 4.0):
    boxes, cfg, spacing = A._sink_layout(18, material, quarter=True)
    b = build(boxes, cfg, spacing)
    try:
        return A.sink_error(b, 10.0, A.BASE_CFL, ratios=(ratio,))
    finally:
        b.close()


def test_dense_ball_sinks_like_a_liquid_blob_of_its_density():
    """A ball of 4x the water's density reaches the floor, and no slower than a blob of liquid
    of the same density (within 15 %): the liquid's own transfers set the pace, not the
    coupling. With one velocity field for both the ball had not arrived after 0.375 s; with two
    and APIC alone for the liquid it took 0.296 s, with the FLIP share 0.232 s, against the drag
    law's 0.150 s at R = 2 cells (the rest: the contact's reach of about a cell, the locking)."""
    err_ball, r_ball = _sink("elastic")
    err_blob, r_blob = _sink("fluid")
    assert r_ball.detail["reached"] == [True], r_ball.detail
    assert r_blob.detail["reached"] == [True], r_blob.detail
    assert r_ball.detail["time_s"][0] < 1.15 * r_blob.detail["time_s"][0], (r_ball.detail, r_blob.detail)
    assert err_ball < 1.2, r_ball.detail


def test_liquid_and_body_keep_their_total_momentum():
    """No gravity, no walls reached: an elastic ball shot into a blob of liquid; the contact
    between the two velocity fields exchanges momentum and keeps the total."""
    dom = ((-0.1, -0.1, -0.1), (0.1, 0.1, 0.1))
    cfg = sim_config(grid=16, domain=dom, ground=False, gravity=(0.0, 0.0, 0.0), c_max=10.0)
    boxes = [
        Box("water", (-0.04, -0.04, -0.04), (0.04, 0.04, 0.04), "fluid", 2e6, 0.3, 1000.0, carve=True),
        Box("ball", (-0.065, -0.02, -0.02), (-0.025, 0.02, 0.02), "elastic", 1e6, 0.3, 3000.0, shape="ball"),
    ]
    b = build(boxes, cfg, 0.2 / 16 / 2)
    try:
        ball = b.particles.object == 1
        v0 = np.zeros_like(b.particles.x)
        v0[ball, 0] = 1.0
        r = run(b, 0.04, 50.0, v0=v0)
        v = b.sim.velocities().astype(np.float64)
    finally:
        b.close()
    m = r.mass
    p0 = float(np.sum(m[ball]) * 1.0)
    p1 = np.sum(m[:, None] * v, axis=0)
    assert r.finite
    # the ball has hit the liquid and handed it momentum ...
    assert float(np.sum(m[~ball] * v[~ball, 0])) > 0.05 * p0
    # ... and the total is kept
    assert abs(p1[0] / p0 - 1.0) < 0.02, p1
    assert np.all(np.abs(p1[1:]) < 0.02 * p0), p1


@pytest.mark.slow
@pytest.mark.parametrize("layout", ["_float_layout", "_float_rigid_layout"])
def test_floating_fractions_archimedes(layout):
    """rho_b / rho_w = 0.3, 0.5, 0.8: submerged fraction within 15 % at 6 cells per block height
    (elastic block at 3 cells: 2.8 %, 4.3 %, 9.4 %)."""
    boxes, cfg, spacing = getattr(A, layout)(32)
    b = build(boxes, cfg, spacing)
    try:
        err, r = A.float_error(b, 10.0, A.BASE_CFL)
    finally:
        b.close()
    assert err < 0.15, r.detail


@pytest.mark.slow
@pytest.mark.parametrize("material", ["elastic", "rigid", "metal"])
def test_sinking_times_drag_law(material):
    """Density ratios 2, 4, 8: each ball reaches 2.5 R above the floor within 2.3x the drag law's
    time at R = 3 cells (the excess is the liquid's own transfer dissipation, see
    test_dense_ball_sinks_like_a_liquid_blob_of_its_density)."""
    boxes, cfg, spacing = A._sink_layout(27, material, quarter=True)
    b = build(boxes, cfg, spacing)
    try:
        err, r = A.sink_error(b, 10.0, A.BASE_CFL)
    finally:
        b.close()
    assert all(r.detail["reached"]), r.detail
    assert err < 1.3, r.detail


@pytest.mark.slow
def test_hydrostatic_column_pressure():
    """A column at rest keeps p = rho g h (mean error under 10 % of rho g H; measured 9.2 % at 8
    cells across, the particles' J noise) and does not drift (largest displacement 3.7 mm, the
    initial settling)."""
    boxes, cfg, spacing = A._hydro_layout(32)
    b = build(boxes, cfg, spacing)
    try:
        err, r = A.hydro_error(b, 10.0, A.BASE_CFL)
    finally:
        b.close()
    assert err < 0.10, r.detail
    assert r.detail["max_displacement_m"] < 0.005, r.detail


@pytest.mark.parametrize(("layout", "tol"), [("_stokes_layout", 0.15), ("_stokes_rigid_layout", 0.35)])
def test_stokes_settling_velocity(layout, tol):
    """A ball of twice the density of a honey-like liquid (10 Pa s, Re about 0.05) settles at
    Stokes' velocity with the retardation of the duct's slip walls, slip floor and free surface
    (``stokes_velocity``) at R = 2 cells: measured 3.2 % slow as an elastic ball over 0.16 s and
    27 % slow as a rigid one over the bench's 0.25 s (the whole ball; a quarter ball against
    symmetry walls settled 52 % slow either way against this reference). J-bar is on for this
    liquid (grid Reynolds number 0.16)."""
    boxes, cfg, spacing = getattr(A, layout)(26)
    b = build(boxes, cfg, spacing)
    try:
        # the rigid ball over the bench's whole run (it still speeds up after 0.16 s)
        err, r = A.stokes_error(b, 10.0, A.BASE_CFL, duration=A.STK_T if "rigid" in layout else 0.16)
        jbar = b.sim.solver.liquid.jbar
    finally:
        b.close()
    assert jbar
    assert r.finite
    assert r.detail["reynolds"] < 0.5, r.detail
    assert r.detail["velocity_m_s"] > 0.0, r.detail
    assert err < tol, r.detail


def test_slip_box_factor_matches_a_free_surface_alone():
    """The settling reference's image sum: one free surface (or slip floor) at distance h gives
    the first reflection 1 - 3 r / (4 h); the bench's duct 0.634 of Stokes' speed."""
    r, h, far = 0.01, 0.06, 1e4
    one = 1.0 - 0.75 * r / h
    assert abs(A.slip_box_factor(r, far, far, h, columns=0, images=1) - one) < 1e-6
    assert abs(A.slip_box_factor(r, far, h, far, columns=0, images=1) - one) < 1e-6
    assert abs(A.slip_box_factor() - 0.6337) < 5e-4
    assert abs(A.slip_box_factor(columns=16, images=20000) - A.slip_box_factor()) < 1e-4


def test_viscous_liquid_with_jbar_stays_at_rest():
    """J-bar takes away the particles' own pressure against disorder at the scale of a cell;
    in a viscous liquid that must not set the liquid moving. The settling layout with a ball of
    the honey's own density, 0.16 s from rest at its hydrostatic compression: measured largest
    displacement of the liquid 1.81 mm and largest speed 13.7 mm/s at the end, both at the duct's
    corners by the surface (1.61 mm and 11.0 mm/s without J-bar; water with J-bar circulated at
    5 cm/s)."""
    boxes, cfg, spacing = A._stokes_layout(26)
    b = build(boxes, cfg, spacing)
    try:
        ball = b.particles.object == 1
        f = A._with_rho(b.fields, ball, A.STK_RHO_W)
        ctrl = A._static(b, 10.0, f)
        F0 = A._hydrostatic_F(b, ctrl, A.STK_DEPTH, rho=A.STK_RHO_W)
        x0 = b.particles.x.astype(np.float64)
        r = run(b, 0.16, 50.0, controller=ctrl, fields=f, F0=F0)
        v = np.linalg.norm(b.sim.velocities().astype(np.float64), axis=1)
        jbar = b.sim.solver.liquid.jbar
    finally:
        b.close()
    assert jbar and r.finite
    d = np.linalg.norm(r.positions[-1].astype(np.float64) - x0, axis=1)
    assert float(np.max(d[~ball])) < 0.0025, float(np.max(d[~ball]))
    assert float(np.max(v[~ball])) < 0.018, float(np.max(v[~ball]))


def test_jbar_only_for_viscous_liquids():
    """J-bar acts on a liquid of grid Reynolds number rho sqrt(g dx) dx / mu at most JBAR_RE:
    the honey of the settling case (0.16), not water (about 1000), whose particles keep their
    own J."""
    from engine.mpm.liquid import jbar_wanted

    for layout, grid, want in ((A._stokes_layout, 26, True), (A._sink_layout, 18, False)):
        boxes, cfg, spacing = layout(grid)
        b = build(boxes, cfg, spacing)
        try:
            assert jbar_wanted(b.sim.solver) is want, layout.__name__
        finally:
            b.close()


@pytest.mark.parametrize("axis", [0, 2])
def test_rigid_body_stays_whole_at_a_wall(axis):
    """A rigid MPM block thrown at a domain wall (axis 0) or at the ground (axis 2) and held
    against it by gravity stays whole: no particle beyond the wall and its shape kept (each
    particle's distance from the centre of mass unchanged; 3.4 mm off at the wall when the wall
    clamped each particle on its own). A rigid quarter ball pressed into the corner of two walls
    by a viscous liquid flattened that way (56 particles on each wall plane, rms radius 5.64 ->
    5.46 mm in 0.25 s) and settled 1.39 times the then expected speed (no-slip walls) at R = 3
    cells (1.09 since)."""
    dom = ((0.0, 0.0, 0.0), (0.16, 0.16, 0.16))
    g = [0.0, 0.0, 0.0]
    g[axis] = -9.81
    cfg = sim_config(grid=16, domain=dom, ground=axis == 2, gravity=tuple(g), c_max=10.0)
    lo, hi = [0.05, 0.05, 0.05], [0.09, 0.09, 0.09]
    lo[axis], hi[axis] = 0.02, 0.06
    boxes = [
        Box("block", tuple(lo), tuple(hi), "rigid", 1e10, 0.3, 1000.0, friction=0.0),
        # an elastic cube far from it: the scene runs on the MPM solver (rigid bodies alone: XPBD)
        Box("cube", (0.11, 0.11, 0.11), (0.13, 0.13, 0.13), "elastic", 1e5, 0.3, 1000.0),
    ]
    b = build(boxes, cfg, 0.16 / 16 / 2)
    blk = b.particles.object == 0
    try:
        v0 = np.zeros_like(b.particles.x)
        v0[blk, axis] = -1.0
        r = run(b, 0.5, 50.0, v0=v0)
        from engine.mpm import solver as S

        x_min = float(b.sim.solver.geo.to_numpy()[S.GEO_XMIN + axis])
    finally:
        b.close()
    x0 = r.positions[0][blk].astype(np.float64)
    x1 = r.positions[-1][blk].astype(np.float64)
    assert r.finite
    assert x1[:, axis].min() >= x_min - 1e-6  # no particle beyond the wall
    # each particle's distance from the centre of mass (blind to the body's rotation)
    d0 = np.linalg.norm(x0 - x0.mean(0), axis=1)
    d1 = np.linalg.norm(x1 - x1.mean(0), axis=1)
    assert np.abs(d1 - d0).max() < 1e-5, np.abs(d1 - d0).max()


def test_liquid_stages_cover_every_section_once(monkeypatch):
    """The kernels of a liquid step take the step's five sections in order, each once (so the
    step is the one kernel's, loop for loop); PHYSCHOREO_LIQUID_ONE_KERNEL=1 makes it one."""
    from engine.mpm import liquid as L

    for env, n_kernels in (("", len(L.LIQUID_STAGES)), ("1", 1)):
        monkeypatch.setenv("PHYSCHOREO_LIQUID_ONE_KERNEL", env)
        groups = L.liquid_stages()
        assert len(groups) == n_kernels
        flat = [k for g in groups for k in g]
        assert flat == [0, 1, 2, 3, 4]  # every section once, in order
        assert 4 in groups[-1]  # the last kernel returns the reductions


@pytest.mark.slow
def test_staged_liquid_step_equals_one_kernel(monkeypatch):
    """The step launched as LIQUID_STAGES kernels and as one kernel give the same state bit for
    bit (an elastic ball shot into a blob of liquid; slow: the one kernel compiles for about a
    minute)."""
    dom = ((-0.1, -0.1, -0.1), (0.1, 0.1, 0.1))
    cfg = sim_config(grid=16, domain=dom, ground=False, gravity=(0.0, 0.0, -9.81), c_max=10.0)
    boxes = [
        Box("water", (-0.04, -0.04, -0.04), (0.04, 0.04, 0.04), "fluid", 2e6, 0.3, 1000.0, carve=True),
        Box("ball", (-0.065, -0.02, -0.02), (-0.025, 0.02, 0.02), "elastic", 1e6, 0.3, 3000.0, shape="ball"),
    ]
    states = []
    for env in ("", "1"):
        monkeypatch.setenv("PHYSCHOREO_LIQUID_ONE_KERNEL", env)
        b = build(boxes, cfg, 0.2 / 16 / 2)
        try:
            v0 = np.zeros_like(b.particles.x)
            v0[b.particles.object == 1, 0] = 1.0
            r = run(b, 0.03, 50.0, v0=v0)
            assert r.finite
            states.append(b.sim.get_state())
        finally:
            b.close()
    for k in ("x", "v", "C", "F"):
        np.testing.assert_array_equal(states[0][k], states[1][k], err_msg=k)
