# mypy: ignore-errors
# (Taichi kernel signatures, ti.template() and ndarrays, are not Python type annotations.)
"""The MPM step of scenes with a liquid: two velocity fields on one grid, contact between them,
and J-bar for viscous liquids.

Why (issue 19, measured): with one grid velocity field for every material, the transfers make a
solid and the liquid that touches it move as one at every shared node, step after step. The
relative (slip) velocity inside the B-spline support of the solid's surface is removed once per
step, so a ball denser than the liquid meets a drag that grows with the number of steps per
second, i.e. with the wave speed (dt = cfl dx / c): an elastic ball of 3x the liquid's density
sank at 0.10 m/s at c_max = 30 and 0.18 m/s at c_max = 10, and at c_max = 10 with the CFL
number cut to a third (the same dt as c_max = 30) at 0.12 m/s; at the default c_max and coarse
grids it hovered. Per-particle J adds volumetric locking (8 particles a cell, each its own
incompressibility constraint, against 3 velocity unknowns a node), a stiffness that grows with
the bulk modulus.

What this step does instead (for scenes with a liquid and another material; a scene of liquid
alone keeps the solver's own step):

1. two grids: the liquid (every ``fluid`` particle) scatters to its own grid, every other
   material to the solver's grid, each with its own momentum, mass, gravity, walls and ground;
2. contact at the nodes where both have mass, on the momenta before the boundary conditions
   (gravity is the same for both, so the relative velocity is that of the stresses alone):
   normal n = grad(m_liquid - m_solid) / |.| (from the solid into the liquid). Where they
   approach, (v_l - v_s).n < 0, the relative normal velocity is removed (both get the
   mass-weighted normal velocity: momentum kept, no interpenetration); where they separate,
   nothing (a liquid has no tension). The relative tangential velocity decays by the viscous
   wall shear of the liquid, mu dv_t / (dx/2) over a node's face dx^2, i.e. by the fraction
   min(1, 2 mu dx dt / m_red) per step (m_red = m_s m_l / (m_s + m_l), mu the node's liquid
   viscosity): free slip for water at grid resolution (the real boundary layer is far thinner
   than a cell), no slip for a viscous liquid such as honey, where the boundary layer is
   resolved (Stokes drag needs it);
   2b. At a node of a rigid body (its particles bring most of the node's solid mass) the
   partner of the liquid is the whole body, not the node's share of its mass: the node cannot
   move alone, the rigid projection after G2P averages its velocity with every other node of
   the body. Measured with the node's share as the partner (reduced mass m_s m_l / (m_s + m_l)):
   a rigid block held still under water got 0.65-0.8 of rho g V (decreasing with time), a block
   of the water's density sank 25 mm in 0.4 s, and blocks of 0.3 / 0.5 / 0.8 floated at 0.56 /
   0.78 / 1.17 of their height. Taking the node as infinitely heavy (the liquid stopped against
   the body's velocity before the exchange) overshoots (0.16 / 0.31 / 0.55): the body's
   predicted velocity then has gravity but no buoyancy, and it carries the weight of the liquid
   on its nodes too. So the exchange is solved implicitly per body for the translation: the
   liquid's impulse at node i is -m_i P_i (dv_i - dV) with P_i the contact's projection (normal
   where the liquid approaches, the viscous tangential fraction, everything at a node inside)
   and dV the body's velocity change, (M I + sum m_i P_i) dV = sum m_i P_i dv_i, one 3x3 solve
   per body; the solid nodes get the opposite impulses, so the rigid projection then gives the
   body exactly M dV (and the torque of the impulses; the rotation is explicit).
   2c. With the whole body as the partner, a node at the fringe of the body's B-spline support
   (a few per cent of its mass, the rest liquid) stops the liquid there as a wall would: the
   liquid is held off about a cell from the body, and the body meets the pressure over a larger
   and deeper footprint. Measured: blocks of 0.3 / 0.5 / 0.8 of the water's density floated at
   0.26 / 0.45 / 0.70 of their height on grid 16 and 0.29 / 0.45 / 0.69 on grid 32 (so not a
   resolution error), with an empty column beside the block. So a rigid node takes part only
   where the body and the liquid touch there (position-based contact detection, as in
   multi-material MPM contact): the two fields' mass centroids at the node, c_r and c_l (each
   particle's w m (x_p - x_i) scattered beside its mass), are no further apart along the normal
   than two continua meeting at a flat interface, d0(q) for the body's mass share q, plus
   GAP_TOL. With it: 0.26 / 0.52 / 0.82 on grid 16 and 0.33 / 0.52 / 0.78 on grid 32, and a
   rigid ball settling in honey at R = 2 cells reaches 0.64 of the expected velocity (0.48
   before; the elastic ball's 0.64). Elsewhere the partner is the node's own solid mass, and a
   fringe node's reduced mass is small, so the premature contact costs little there; the same
   test at every node let the water seep into elastic blocks (0.35 / 0.56 / 0.87 on grid 16,
   against 0.32 / 0.49 / 0.76 without), so it acts at rigid nodes only.
3. G2P from each particle's own field, APIC with a FLIP share for the liquid: v_p = v_grid(x_p)
   + FLIP (v_p - v_grid,old(x_p)), v_grid,old the velocity the particles brought (a second scatter
   of m (v + C (x_i - x_p)), without this step's forces); the particles move with the grid's
   velocity (PIC positions, consistent with the J that C integrates). Why: APIC's transfer
   alone smooths the liquid's velocity at grid scale once per step, a drag that grows with the
   number of steps per second (a block of half the water's density rose 2.5 / 7.8 / 10 mm in
   0.2 s at c_max 30 / 10 / 5); rigid bodies projected as in the solver;
4. J-bar for viscous liquids (``JBAR_DEFAULT``, ``JBAR_RE``). Each liquid particle's own J is
   an incompressibility constraint of its own, eight a cell against three velocity unknowns a
   node, so the liquid locks: it keeps a gel-like stiffness that slows a body settling through
   it. With J-bar a particle's pressure comes from the grid average of the particles' J
   (weighted by V0) instead of its own; each particle's own J (``jown``) still advances by its
   own det(I + dt C), so the volume follows the particles. The pass runs before the
   constitutive update and sets F so that F <- (I + dt C) F gives the averaged J. A particle
   whose det F is not the J the pass left there (the start, a state set from outside, a
   material switched to fluid) restarts its own J from det F. The price: disorder of the
   particles at the scale of a cell no longer meets a pressure of its own, and the quadrature
   error of a disordered particle set then drives a slow circulation that only viscosity holds
   back. So J-bar acts only on the liquid particles whose grid Reynolds number
   rho sqrt(g0 dx) dx / mu is at most JBAR_RE (honey at 5 mm cells: 0.16; water: about 1000);
   the others keep their own J. Measured: a ball of twice the density of a 10 Pa s liquid
   settles at 9.3 mm/s with it, 6.2 mm/s without, R = 2 cells, 14.5 mm/s expected; water at
   rest with J-bar circulated at 5 cm/s (largest displacement 25 mm in 0.5 s, 3.7 mm without).
   Variants that did not do better: averaging the volumetric rate tr C instead of J circulates
   the same; storing the average back (J <- J_bar) holds water still but carries volume from the
   surface to the floor every step (a column sank 4.4 mm in 1 s); a linear-exact (least-squares)
   average was unstable; going a quarter of the way to the average kept water still but
   settled the ball only 6 % faster.

The solver's per-particle functions (``solver._constitutive``, ``solver._scatter_fast``,
``solver._grid_update_blocks``, the rigid projection) do the physics of each field unchanged.
"""

import os

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
import taichi as ti  # noqa: E402

from ..materials import FLUID, RIGID  # noqa: E402
from . import fluid  # noqa: E402
from . import solver as S  # noqa: E402
from .slots import EX_VISCOSITY  # noqa: E402

nd = ti.types.ndarray()

#: cfg bits of this step (above the solver's): both fields present (a liquid and another
#: material), and the liquid's J-bar.
CFG_TWO_FIELD = 1 << 16
CFG_JBAR = 1 << 17
#: A shared node where the solid's mass exceeds the liquid's this many times is inside the
#: solid: the liquid there moves with it (no slip), so that liquid cannot seep through a body
#: along a direction the mass-gradient normal misses. Measured (block of 0.8 x the water's
#: density, 4 cells tall; ball of 4 x, R = 2 cells): without the rule the block sank through
#: the water at about 4 mm/s; with a ratio of 1 it sinks about 0.6 mm/s but the ball takes 0.316 s
#: (a liquid blob of the same density 0.273 s); with 3, about 1 mm/s and 0.276 s.
INSIDE_RATIO = 3.0
#: A node is a rigid body's where that body's particles bring more than this share of the solid
#: mass.
RIGID_NODE = 0.5
#: Contact at a rigid body's node only where the body and the liquid touch there (module
#: docstring, 2c): d0(q), the separation in cells of the two mass centroids at a node where two
#: continua meet at a flat interface, as a polynomial in t = sqrt(1 - |2 q - 1|), q one side's
#: share of the node's mass (quadratic B-spline; fit error below 0.02 cells; 0.81 at q = 1/2,
#: 1.46 at a node the interface barely reaches) ...
D0_POLY = (1.30896, -3.26936, 3.41453, -2.09256, 1.45715)
#: ... and the tolerance, in cells: half the spacing of particles two a cell along each axis
#: (a lattice of particles touching a flat interface has its centroids 0.03-0.12 cells further
#: apart than the continua). Measured on the floating rigid block (grid 16, 0.8 of the water's
#: density): submerged fraction 0.909 / 0.837 / 0.788 at a tolerance of 0 / 0.15 / 0.3 (0.70
#: without the test).
GAP_TOL = 0.25
CFG_SERIAL = S.CFG_SERIAL if hasattr(S, "CFG_SERIAL") else 1 << 9
#: FLIP share of the liquid particles' velocity update (0: APIC alone); module docstring, 3.
#: Measured (ball of 4 x the water's density, R = 2 cells, c_max 10): 0.296 s to sink 3.5 R with
#: APIC alone, 0.232 s at 0.9, 0.220 s at 0.97 (drag law 0.150 s); a block at rest in the water
#: leaves the water's largest speed after 0.5 s at 11, 13 and 50 mm/s.
FLIP = 0.9
#: J-bar: a liquid particle whose det F differs from the J the last J-bar pass set by more than
#: this has had its F set from outside (module docstring, 4).
JBAR_TOL = 1e-5


@ti.func
def _weights(xp, origin, inv_dx):
    Xp = (xp - origin) * inv_dx
    base = ti.cast(Xp - 0.5, ti.i32)
    fx = Xp - ti.cast(base, ti.f32)
    w = [0.5 * (1.5 - fx) ** 2, 0.75 - (fx - 1.0) ** 2, 0.5 * (fx - 0.5) ** 2]
    return base, fx, w


@ti.func
def _scatter_old(p, base, fx, w, v: ti.template(), C: ti.template(), mass, gvo: ti.template(), dx):
    """The momentum the particle brings, without this step's forces: w (m v + m C (x_i - x_p))."""
    # separable, as solver._scatter_fast: v + C (o - fx) dx = b + dx C o, b = v - dx C fx
    Cd = dx * C[p]
    a0 = ti.Vector([Cd[0, 0], Cd[1, 0], Cd[2, 0]])
    a1 = ti.Vector([Cd[0, 1], Cd[1, 1], Cd[2, 1]])
    a2 = ti.Vector([Cd[0, 2], Cd[1, 2], Cd[2, 2]])
    b = v[p] - Cd @ fx
    for i in ti.static(range(3)):
        bi = b + ti.static(float(i)) * a0
        for j in ti.static(range(3)):
            bij = bi + ti.static(float(j)) * a1
            wij = w[i][0] * w[j][1] * mass
            for k in ti.static(range(3)):
                gvo[base + ti.Vector([i, j, k])] += (wij * w[k][2]) * (bij + ti.static(float(k)) * a2)


@ti.func
def _mass_diff(grid: ti.template(), grid_f: ti.template(), I, lo, hi):
    """m_liquid - m_solid at node I, 0 outside the active box [lo, hi). I is first
    brought back inside the domain's walls (nodes PAD .. shape - 1 - PAD): a slip wall is a
    mirror, so the mass gradient has no component across it (the empty padding beyond a wall
    would tilt the normals of every node along it)."""
    J = I
    for d in ti.static(range(3)):
        J[d] = ti.min(ti.max(J[d], S.PAD), grid.shape[d] - 1 - S.PAD)
    r = 0.0
    inside = True
    for d in ti.static(range(3)):
        if J[d] < lo[d] or J[d] >= hi[d]:
            inside = False
    if inside:
        r = grid_f[J][3] - grid[J][3]
    return r


@ti.func
def _scatter_rigid(
    p,
    xp,
    mass,
    body: ti.template(),
    grig: ti.template(),
    gbid: ti.template(),
    r_m: ti.template(),
    origin,
    inv_dx,
):
    """A rigid particle's mass on the rigid-mass grid with its first moment about the node
    (m, m (x_p - x_i) / dx), its body's id + 1 and its body's mass."""
    base, fx, w = _weights(xp, origin, inv_dx)
    b = body[p]
    r_m[b] += mass
    for a, bb, c in ti.static(ti.ndrange(3, 3, 3)):
        offset = ti.Vector([a, bb, c])
        I = base + offset
        wm = w[a][0] * w[bb][1] * w[c][2] * mass
        d = fx - ti.cast(offset, ti.f32)
        grig[I] += ti.Vector([wm, wm * d[0], wm * d[1], wm * d[2]])
        ti.atomic_max(gbid[I], b + 1)


@ti.func
def _rigid_body_of(grig: ti.template(), gbid: ti.template(), I, ms):
    """The rigid body whose node I is (its solid mass mostly that body's), else -1."""
    r = -1
    if grig[I][0] > RIGID_NODE * ms:
        r = gbid[I] - 1
    return r


@ti.func
def _contact_normal(grid: ti.template(), grid_f: ti.template(), I, lo, hi, ms, mf):
    """Unit normal from the solid into the liquid at node I (zero where undefined)."""
    g = ti.Vector([0.0, 0.0, 0.0])
    for d in ti.static(range(3)):
        e = ti.Vector([1 if c == d else 0 for c in range(3)])
        g[d] = _mass_diff(grid, grid_f, I + e, lo, hi) - _mass_diff(grid, grid_f, I - e, lo, hi)
    gn = g.norm()
    nrm = ti.Vector([0.0, 0.0, 0.0])
    if gn > 1e-6 * (ms + mf):
        nrm = g / gn
    return nrm


@ti.func
def _touching(nrm, grig: ti.template(), gvisc: ti.template(), I, mf):
    """Whether the rigid body and the liquid touch at node I: the separation of their mass
    centroids there along the normal, (c_l - c_r).n in cells, is at most that of two continua
    touching at a flat interface, d0(q), q the body's share of the node's mass, plus GAP_TOL."""
    r = grig[I]
    f = gvisc[I]
    mr = r[0]
    sep = (ti.Vector([f[1], f[2], f[3]]) / mf - ti.Vector([r[1], r[2], r[3]]) / mr).dot(nrm)
    q = mr / (mr + mf)
    t = ti.sqrt(ti.max(1.0 - ti.abs(2.0 * q - 1.0), 0.0))
    d0 = (((D0_POLY[0] * t + D0_POLY[1]) * t + D0_POLY[2]) * t + D0_POLY[3]) * t + D0_POLY[4]
    return sep <= d0 + GAP_TOL


@ti.func
def _rigid_P(nrm, dv0, mf, mu, dx, dt, inside):
    """The contact's projection at a rigid body's node: the liquid's impulse there is
    -mf P (dv - dV), P = a n n^T + f (I - n n^T), a = 1 where the liquid approaches (dv0.n < 0),
    f the viscous tangential fraction (1 at a node inside the body)."""
    frac = ti.min(1.0, 2.0 * mu * dx * dt / mf)
    if inside:
        frac = 1.0
    nn = nrm.outer_product(nrm)
    P = frac * (ti.Matrix.identity(ti.f32, 3) - nn)
    if dv0.dot(nrm) < 0.0:
        P += nn
    return P


@ti.func
def _each_node(
    gblk: ti.template(),
    shape,
    body: ti.template(),
    args: ti.template(),
    unmark: ti.template(),
    cfg: ti.template(),
):
    """body(I, *args) at every node I of the blocks marked in gblk (on the launching thread in
    one-thread mode); unmark: each block's mark is cleared as it is visited."""
    if ti.static(cfg & S.CFG_ONE_THREAD):
        ti.loop_config(serialize=True)
    for bi, bj, bk in ti.ndrange(gblk.shape[0], gblk.shape[1], gblk.shape[2]):
        if gblk[bi, bj, bk]:
            if ti.static(unmark):
                gblk[bi, bj, bk] = 0
            o = ti.Vector([bi, bj, bk]) << S.BLOCK_SHIFT
            e = ti.min(o + S.BLOCK, shape)
            for i in range(o[0], e[0]):
                for j in range(o[1], e[1]):
                    for k in range(o[2], e[2]):
                        body(ti.Vector([i, j, k]), *args)


@ti.func
def _rigid_node(
    I,
    grid: ti.template(),
    grid_f: ti.template(),
    gvisc: ti.template(),
    grig: ti.template(),
    gbid: ti.template(),
    r_A: ti.template(),
    r_b: ti.template(),
    lo,
    hi,
    dx,
    dt,
):
    """Node I's share of its rigid body's exchange (_rigid_response)."""
    ns = grid[I]
    nf = grid_f[I]
    ms = ns[3]
    mf = nf[3]
    if ms > 0.0 and mf > 0.0:
        rb = _rigid_body_of(grig, gbid, I, ms)
        if rb >= 0:
            nrm = _contact_normal(grid, grid_f, I, lo, hi, ms, mf)
            if nrm.dot(nrm) > 0.5 and _touching(nrm, grig, gvisc, I, mf):
                dv = ti.Vector([nf[0], nf[1], nf[2]]) / mf - ti.Vector([ns[0], ns[1], ns[2]]) / ms
                P = _rigid_P(nrm, dv, mf, gvisc[I][0] / mf, dx, dt, ms > mf * INSIDE_RATIO)
                r_A[rb] += mf * P
                r_b[rb] += mf * (P @ dv)


@ti.func
def _rigid_response(
    grid: ti.template(),
    grid_f: ti.template(),
    gvisc: ti.template(),
    grig: ti.template(),
    gbid: ti.template(),
    r_m: ti.template(),
    r_A: ti.template(),
    r_b: ti.template(),
    r_dv: ti.template(),
    gblk: ti.template(),
    nb,
    lo,
    hi,
    dx,
    dt,
    cfg: ti.template(),
):
    """Per rigid body, the change dV (r_dv) of its velocity that the liquid's contact impulses on
    all its nodes make together (module docstring, 2b): M dV = sum_i m_i P_i (dv_i - dV), dv_i the
    liquid's velocity relative to the body at node i, i.e. (M I + sum m_i P_i) dV = sum m_i P_i dv_i
    (an implicit solve: the liquid meets the body's velocity after the exchange)."""
    shape = ti.Vector([grid.shape[0], grid.shape[1], grid.shape[2]])
    if ti.static(cfg & S.CFG_ONE_THREAD):
        ti.loop_config(serialize=True)
    for b in range(nb):
        r_A[b] = ti.Matrix.zero(ti.f32, 3, 3)
        r_b[b] = ti.Vector([0.0, 0.0, 0.0])
    _each_node(
        gblk, shape, _rigid_node, (grid, grid_f, gvisc, grig, gbid, r_A, r_b, lo, hi, dx, dt), False, cfg
    )
    if ti.static(cfg & S.CFG_ONE_THREAD):
        ti.loop_config(serialize=True)
    for b in range(nb):
        dV = ti.Vector([0.0, 0.0, 0.0])
        if r_m[b] > 0.0:
            dV = (r_A[b] + r_m[b] * ti.Matrix.identity(ti.f32, 3)).inverse() @ r_b[b]
        r_dv[b] = dV


@ti.func
def _contact_node(
    I,
    grid: ti.template(),
    grid_f: ti.template(),
    gvisc: ti.template(),
    grig: ti.template(),
    gbid: ti.template(),
    r_dv: ti.template(),
    lo,
    hi,
    has_rigid,
    dx,
    dt,
    cfg: ti.template(),
):
    """Contact of the two fields at node I, on the momenta (see the module docstring, 2)."""
    ns = grid[I]
    nf = grid_f[I]
    ms = ns[3]
    mf = nf[3]
    if ms > 0.0 and mf > 0.0:
        nrm = _contact_normal(grid, grid_f, I, lo, hi, ms, mf)
        if nrm.dot(nrm) > 0.5:
            vs = ti.Vector([ns[0], ns[1], ns[2]]) / ms
            vf = ti.Vector([nf[0], nf[1], nf[2]]) / mf
            dv = vf - vs
            mu = gvisc[I][0] / mf
            inside = ms > mf * INSIDE_RATIO  # a node inside the solid: liquid there moves with it
            rb = -1
            if ti.static(cfg & (1 << RIGID)):
                if has_rigid:
                    rb = _rigid_body_of(grig, gbid, I, ms)
            imp = ti.Vector([0.0, 0.0, 0.0])  # impulse on the liquid (the solid gets -imp)
            if rb >= 0:
                # a rigid body's node: the liquid meets the velocity of the whole body after
                # the exchange (u + dV), whatever the node's share of its mass (2b)
                if _touching(nrm, grig, gvisc, I, mf):
                    P = _rigid_P(nrm, dv, mf, mu, dx, dt, inside)
                    imp = -mf * (P @ (dv - r_dv[rb]))
            else:
                vn = dv.dot(nrm)
                mr = ms * mf / (ms + mf)
                if vn < 0.0:
                    imp -= mr * vn * nrm
                frac = ti.min(1.0, 2.0 * mu * dx * dt / mr)
                if inside:
                    frac = 1.0
                imp -= frac * mr * (dv - vn * nrm)
            grid_f[I] = ti.Vector([nf[0] + imp[0], nf[1] + imp[1], nf[2] + imp[2], mf])
            grid[I] = ti.Vector([ns[0] - imp[0], ns[1] - imp[1], ns[2] - imp[2], ms])


@ti.func
def _flip_node(I, gl: ti.template(), gvo: ti.template()):
    """The liquid's transferred velocity at node I from the momentum it brought (step, 3)."""
    mf = gl[I][3]
    vo = ti.Vector([0.0, 0.0, 0.0])
    if mf > 0.0:
        vo = gvo[I] / mf
    gvo[I] = vo


@ti.func
def _clear_node(
    I,
    grid: ti.template(),
    gpin: ti.template(),
    gmu: ti.template(),
    grid_f: ti.template(),
    gvisc: ti.template(),
    gvo: ti.template(),
    gmu_f: ti.template(),
    grig: ti.template(),
    gbid: ti.template(),
    gj: ti.template(),
    cfg: ti.template(),
):
    """Zero node I of every grid array the step uses."""
    grid[I] = ti.Vector([0.0, 0.0, 0.0, 0.0])
    gpin[I] = 0
    if ti.static(cfg & S.CFG_PP_FRICTION):
        gmu[I] = 0.0
    if ti.static(cfg & CFG_TWO_FIELD):
        grid_f[I] = ti.Vector([0.0, 0.0, 0.0, 0.0])
        gvisc[I] = ti.Vector([0.0, 0.0, 0.0, 0.0])
        if ti.static(FLIP > 0.0):
            gvo[I] = ti.Vector([0.0, 0.0, 0.0])
        if ti.static(cfg & S.CFG_PP_FRICTION):
            gmu_f[I] = 0.0
        if ti.static(cfg & (1 << RIGID)):
            grig[I] = ti.Vector([0.0, 0.0, 0.0, 0.0])
            gbid[I] = 0
    if ti.static(cfg & CFG_JBAR):
        gj[I] = ti.Vector([0.0, 0.0])


@ti.func
def _jbar_on(p, extra: ti.template(), prm: ti.template(), dx):
    """Whether liquid particle p takes part in J-bar: its grid Reynolds number
    rho sqrt(g0 dx) dx / mu is at most JBAR_RE (module docstring, 4)."""
    mu = extra[p][EX_VISCOSITY]
    rho = prm[p][S.PRM_RHO]
    return mu > 0.0 and rho * ti.sqrt(JBAR_G0 * dx) * dx <= JBAR_RE * mu


@ti.func
def _jbar(
    x: ti.template(),
    C: ti.template(),
    F: ti.template(),
    vol0: ti.template(),
    extra: ti.template(),
    prm: ti.template(),
    mat: ti.template(),
    jown: ti.template(),
    jset: ti.template(),
    gj: ti.template(),
    n,
    dt,
    origin,
    dx,
    inv_dx,
    cfg: ti.template(),
):
    """J-bar of the viscous liquid particles (module docstring, 4), before the constitutive
    update: each one's own volume ratio jown advances by its own det(I + dt C); the J its
    pressure is computed from is the grid average of jown (weighted by V0, over the J-bar
    particles), and F is set so that the constitutive update's F <- (I + dt C) F gives that J.
    A particle whose det F is not the J this pass left there (the start, a state set from
    outside, a material switched to fluid) starts its jown from det F."""
    I3 = ti.Matrix.identity(ti.f32, 3)  # gj is zero here: the step clears its blocks at its end
    if ti.static(cfg & (CFG_SERIAL | S.CFG_ONE_THREAD)):
        ti.loop_config(serialize=True)
    for p in range(n):
        if mat[p] == FLUID and _jbar_on(p, extra, prm, dx):
            Jf = F[p].determinant()
            if ti.abs(Jf - jset[p]) > JBAR_TOL:
                jown[p] = ti.min(ti.max(Jf, fluid.J_MIN), 1.0)
            jt = ti.min(ti.max(jown[p] * (I3 + dt * C[p]).determinant(), fluid.J_MIN), 1.0)
            jown[p] = jt
            base, _fx, w = _weights(x[p], origin, inv_dx)
            v0 = vol0[p]
            for a, b, c in ti.static(ti.ndrange(3, 3, 3)):
                weight = w[a][0] * w[b][1] * w[c][2] * v0
                gj[base + ti.Vector([a, b, c])] += ti.Vector([weight * jt, weight])
    if ti.static(cfg & S.CFG_ONE_THREAD):
        ti.loop_config(serialize=True)
    for p in range(n):
        if mat[p] == FLUID:
            on = _jbar_on(p, extra, prm, dx)
            d_own = (I3 + dt * C[p]).determinant()
            if on and d_own > 1e-6:
                base, _fx, w = _weights(x[p], origin, inv_dx)
                s = 0.0
                ws = 0.0
                for a, b, c in ti.static(ti.ndrange(3, 3, 3)):
                    node = gj[base + ti.Vector([a, b, c])]
                    if node[1] > 0.0:
                        weight = w[a][0] * w[b][1] * w[c][2]
                        s += weight * node[0] / node[1]
                        ws += weight
                jb = ti.min(ti.max(s / ti.max(ws, 1e-12), fluid.J_MIN), 1.0)
                F[p] = I3 * ti.pow(jb / d_own, 1.0 / 3.0)
                jset[p] = jb
            else:
                jset[p] = -1.0  # left to the particle's own J: restart from it when it takes part


#: The liquid step's sections (0 the constitutive update after the J-bar pass, 1 the scatter,
#: 2 the node passes, 3 G2P, 4 clearing the grid and the rigid bodies), grouped into the kernels
#: a step launches in turn: the same loops in the same order as one kernel, so the same results
#: bit for bit. Taichi's optimization passes take time that grows faster than a kernel's size:
#: the default scene with liquefy_on_collision.yaml compiled its step as one kernel in about
#: 155 s on two cores the first time, as these two in 69 s (36.5 / 32.1 s; as five, 28 s), the
#: positions of 2,434 steps equal bit for bit. A second launch a step costs about 20-25 us (a
#: launch with no particles); ten interleaved 0.3 s rollouts of that scene in one process took
#: the same time a step either way (median ratio 0.997). PHYSCHOREO_LIQUID_ONE_KERNEL=1
#: compiles one kernel.
LIQUID_STAGES = ((0, 1), (2, 3, 4))
ONE_KERNEL = ((0, 1, 2, 3, 4),)


def liquid_stages() -> tuple[tuple[int, ...], ...]:
    """The kernels of a liquid step: LIQUID_STAGES, or one kernel with
    PHYSCHOREO_LIQUID_ONE_KERNEL=1."""
    return ONE_KERNEL if os.environ.get("PHYSCHOREO_LIQUID_ONE_KERNEL", "") == "1" else LIQUID_STAGES


@ti.kernel
def liquid_step(
    x: nd,
    v: nd,
    C: nd,
    F: nd,
    q: nd,
    rq: nd,
    vol0: nd,
    extra: nd,
    fric: nd,
    prm: nd,
    mat: nd,
    pin: nd,
    acc: nd,
    imp: nd,
    A: nd,
    P4: nd,
    grid: nd,
    gpin: nd,
    gmu: nd,
    geo: nd,
    body: nd,
    b_m: nd,
    b_mx: nd,
    b_mv: nd,
    b_L: nd,
    b_I: nd,
    b_pin: nd,
    b_c: nd,
    b_V: nd,
    b_W: nd,
    grid_f: nd,
    gmu_f: nd,
    gvisc: nd,
    gvo: nd,
    grig: nd,
    gbid: nd,
    r_m: nd,
    r_A: nd,
    r_b: nd,
    r_dv: nd,
    jown: nd,
    jset: nd,
    gj: nd,
    gblk: nd,
    n: ti.i32,
    has_imp: ti.i32,
    nb_rigid: ti.i32,
    dt: ti.f32,
    gx: ti.f32,
    gy: ti.f32,
    gz: ti.f32,
    l0: ti.i32,
    l1: ti.i32,
    l2: ti.i32,
    h0: ti.i32,
    h1: ti.i32,
    h2: ti.i32,
    has_accel: ti.i32,
    has_pin: ti.i32,
    cfg: ti.template(),
    stage: ti.template(),
) -> ti.types.vector(8, ti.f32):
    """The sections of one step of a scene with a liquid (module docstring) in the bit mask
    `stage` (LIQUID_STAGES); the one with section 4 returns the solver's reductions, the others
    zeros. Every grid array is zero at the start: P2G marks the blocks its particles touch
    (gblk), the node passes visit the marked blocks, and the step clears them at its end."""
    origin = S._origin(geo)
    dx = geo[S.GEO_DX]
    inv_dx = geo[S.GEO_INV_DX]
    ground_g = geo[S.GEO_GROUND]
    lo = ti.Vector([l0, l1, l2])
    hi = ti.Vector([h0, h1, h2])
    shape = ti.Vector([grid.shape[0], grid.shape[1], grid.shape[2]])
    has_rigid = 0
    if nb_rigid > 0:
        has_rigid = 1
    if ti.static((stage >> 0) & 1):  # the constitutive update (after the J-bar pass)
        if ti.static((cfg & CFG_TWO_FIELD) != 0 and (cfg & (1 << RIGID)) != 0):
            if ti.static(cfg & S.CFG_ONE_THREAD):
                ti.loop_config(serialize=True)
            for b in range(nb_rigid):
                r_m[b] = 0.0
        if ti.static(cfg & CFG_JBAR):
            _jbar(x, C, F, vol0, extra, prm, mat, jown, jset, gj, n, dt, origin, dx, inv_dx, cfg)
        # P2G: constitutive update in parallel, then the scatter, each particle to its own field
        if ti.static(cfg & S.CFG_ONE_THREAD):
            ti.loop_config(serialize=True)
        for p in range(n):
            if has_imp:
                v[p] += imp[p]
            affine, mv, mass = S._constitutive(
                p, v, C, F, q, rq, vol0, extra, prm, mat, acc, inv_dx, dt, has_accel, cfg
            )
            A[p] = affine
            P4[p] = ti.Vector([mv[0], mv[1], mv[2], mass])
    if ti.static((stage >> 1) & 1):  # the scatter (P2G), each particle to its own field
        if ti.static(cfg & CFG_SERIAL):
            ti.loop_config(serialize=True)
        for p in range(n):
            pv = P4[p]
            mv = ti.Vector([pv[0], pv[1], pv[2]])
            fl = False
            if ti.static(cfg & CFG_TWO_FIELD):
                fl = mat[p] == FLUID
            base, fxp, w = _weights(x[p], origin, inv_dx)
            if fl:
                S._scatter_fast(
                    p, x[p], A[p], mv, pv[3], fric, pin, grid_f, gpin, gmu_f, gblk, origin, dx, inv_dx,
                    ground_g, has_pin, cfg,
                )  # fmt: skip
                mvisc = pv[3] * extra[p][EX_VISCOSITY]  # mass x viscosity
                for a, b, c in ti.static(ti.ndrange(3, 3, 3)):
                    offset = ti.Vector([a, b, c])
                    weight = w[a][0] * w[b][1] * w[c][2]
                    if ti.static(cfg & (1 << RIGID)):  # with the first moment of the mass (2c)
                        wm = weight * pv[3]
                        d = fxp - ti.cast(offset, ti.f32)
                        gvisc[base + offset] += ti.Vector([weight * mvisc, wm * d[0], wm * d[1], wm * d[2]])
                    else:
                        gvisc[base + offset][0] += weight * mvisc
                if ti.static(FLIP > 0.0 and (cfg & CFG_TWO_FIELD) != 0):
                    _scatter_old(p, base, fxp, w, v, C, pv[3], gvo, dx)
            else:
                S._scatter_fast(
                    p, x[p], A[p], mv, pv[3], fric, pin, grid, gpin, gmu, gblk, origin, dx, inv_dx, ground_g,
                    has_pin, cfg,
                )  # fmt: skip
                if ti.static((cfg & CFG_TWO_FIELD) != 0 and (cfg & (1 << RIGID)) != 0):
                    if has_rigid and mat[p] == RIGID:
                        _scatter_rigid(p, x[p], pv[3], body, grig, gbid, r_m, origin, inv_dx)
    if ti.static((stage >> 2) & 1):  # the node passes
        gl = ti.static(grid_f if cfg & CFG_TWO_FIELD else grid)
        if ti.static(FLIP > 0.0 and (cfg & CFG_TWO_FIELD) != 0):
            # the liquid's transferred velocity, before any force (stress, gravity, contact, walls):
            # the FLIP increment is measured from it
            _each_node(gblk, shape, _flip_node, (gl, gvo), False, cfg)
        if ti.static((cfg & CFG_TWO_FIELD) != 0 and (cfg & (1 << RIGID)) != 0):
            if has_rigid:
                _rigid_response(
                    grid, grid_f, gvisc, grig, gbid, r_m, r_A, r_b, r_dv, gblk, nb_rigid, lo, hi, dx, dt, cfg
                )  # fmt: skip
        if ti.static(cfg & CFG_TWO_FIELD):
            # the contact (module docstring, 2)
            _each_node(
                gblk,
                shape,
                _contact_node,
                (grid, grid_f, gvisc, grig, gbid, r_dv, lo, hi, has_rigid, dx, dt, cfg),
                False,
                cfg,
            )
        S._grid_update_blocks(
            grid, gpin, gmu, gblk, geo, l0, l1, l2, h0, h1, h2, dt, gx, gy, gz, has_pin, cfg
        )  # fmt: skip
        if ti.static(cfg & CFG_TWO_FIELD):
            S._grid_update_blocks(
                grid_f, gpin, gmu_f, gblk, geo, l0, l1, l2, h0, h1, h2, dt, gx, gy, gz, has_pin, cfg
            )  # fmt: skip
    if ti.static((stage >> 3) & 1):  # G2P, each particle from its own field
        if ti.static(cfg & S.CFG_ONE_THREAD):
            ti.loop_config(serialize=True)
        for p in range(n):
            xp = x[p]
            base, fx, w = _weights(xp, origin, inv_dx)
            fl = False
            if ti.static(cfg & CFG_TWO_FIELD):
                fl = mat[p] == FLUID
            # v = sum w v_i, C = 4/dx (sum w v_i o^T - v fx^T), o the node's integer offset (as
            # solver._g2p)
            new_v = ti.Vector.zero(ti.f32, 3)
            mo = ti.Matrix.zero(ti.f32, 3, 3)  # sum w v_i o^T, column by column
            old_v = ti.Vector.zero(ti.f32, 3)
            for i in ti.static(range(3)):
                for j in ti.static(range(3)):
                    wij = w[i][0] * w[j][1]
                    for k in ti.static(range(3)):
                        offset = ti.Vector([i, j, k])
                        weight = wij * w[k][2]
                        node = grid[base + offset]
                        if ti.static(cfg & CFG_TWO_FIELD):
                            if fl:
                                node = grid_f[base + offset]
                        wv = weight * ti.Vector([node[0], node[1], node[2]])
                        new_v += wv
                        mo += wv.outer_product(ti.Vector([float(i), float(j), float(k)]))
                        if ti.static(FLIP > 0.0 and (cfg & CFG_TWO_FIELD) != 0):
                            if fl:
                                old_v += weight * gvo[base + offset]
            new_C = (4.0 * inv_dx) * (mo - new_v.outer_product(fx))
            move_v = new_v  # particles move with the grid's velocity (the FLIP part only in v)
            if ti.static(FLIP > 0.0 and (cfg & CFG_TWO_FIELD) != 0):
                if fl:
                    new_v += FLIP * (v[p] - old_v)
            pinned = 0
            if has_pin:
                pinned = pin[p]
            if pinned:
                new_v = ti.Vector.zero(ti.f32, 3)
                new_C = ti.Matrix.zero(ti.f32, 3, 3)
            v[p] = new_v
            C[p] = new_C
            rigid = 0
            if ti.static(cfg & (1 << RIGID)):
                if has_rigid:
                    rigid = mat[p] == RIGID
            if not rigid:
                if not pinned:
                    xp = S._clamp_x(xp + dt * move_v, geo)
                    x[p] = xp
                S._reduce(xp, S._speed2(new_v, new_C, dx), origin, inv_dx)
    if ti.static((stage >> 4) & 1):  # clearing the grid, the rigid bodies
        # every grid array back to zero on the blocks this step used, and their marks
        _each_node(
            gblk, shape, _clear_node, (grid, gpin, gmu, grid_f, gvisc, gvo, gmu_f, grig, gbid, gj, cfg),
            True, cfg,
        )  # fmt: skip
        if ti.static(cfg & (1 << RIGID)):
            n_r = n * has_rigid
            serial = ti.static(bool(cfg & (CFG_SERIAL | S.CFG_ONE_THREAD)))  # as the main step's
            S._rigid_sums(
                x, v, prm, vol0, mat, body, pin, b_m, b_mx, b_mv, b_L, b_I, b_pin, b_c, b_V, b_W, C, geo,
                n_r, nb_rigid, has_pin, serial,
            )  # fmt: skip
            S._rigid_apply(
                x, v, C, mat, body, pin, b_c, b_V, b_W, b_mx, b_mv, geo, n_r, nb_rigid, dt, has_pin, serial
            )  # fmt: skip
    out = ti.Vector.zero(ti.f32, 8)
    if ti.static((stage >> 4) & 1):
        out = S._read_reductions()
    return out


#: J-bar is on by default for the liquids it helps (module docstring, 4): the viscous ones, grid
#: Reynolds number rho sqrt(JBAR_G0 dx) dx / mu at most JBAR_RE. Measured (column of liquid at
#: rest, rho 1400, 8 cells across, dx 5 mm, largest displacement after 0.3 s with J-bar /
#: without): mu 10 Pa s (Re 0.16) 1.40 / 1.17 mm, 5 (0.31) 2.57 / 1.86 mm, 1 (1.6) 7.4 mm,
#: 0.1 12.8 / 3.4 mm; mu 5 at dx 3.3 mm (Re 0.17) 2.24 / 1.85 mm. Water (Re about 1000) with
#: J-bar: 25 mm after 0.5 s, a steady circulation at 5 cm/s (3.7 mm without).
JBAR_DEFAULT = True
JBAR_RE = 0.2
JBAR_G0 = 9.81  #: m/s^2, the velocity scale sqrt(g0 dx) of the grid Reynolds number


def jbar_wanted(solver) -> bool:
    """Whether any particle of the solver's scene is a liquid J-bar would act on (its viscosity
    and density against JBAR_RE on this grid): only then is the pass compiled into the step."""
    import numpy as np

    mu = solver.extra.to_numpy()[:, EX_VISCOSITY].astype(np.float64)
    rho = solver.prm.to_numpy()[:, S.PRM_RHO].astype(np.float64)
    dx = float(solver.geo.to_numpy()[S.GEO_DX])
    return bool(np.any((mu > 0.0) & (rho * np.sqrt(JBAR_G0 * dx) * dx <= JBAR_RE * mu)))


class LiquidStep:
    """The arrays of the liquid step for one MPMSolver, and its launch. ``two_field``: the scene
    has the liquid and another material (else only J-bar runs, on the solver's grid). ``jbar``:
    the J-bar pass (default: when a liquid of the scene is viscous enough, see JBAR_RE)."""

    def __init__(self, solver, two_field: bool | None = None, jbar: bool | None = None):
        s = solver
        self.s = s
        mats = set(s.materials)
        if two_field is None:
            two_field = FLUID in mats and len(mats - {FLUID}) > 0
        self.two_field = bool(two_field)
        if jbar is None:
            jbar = JBAR_DEFAULT and FLUID in mats and jbar_wanted(s)
        self.jbar = bool(jbar)
        f32 = ti.f32
        shape = s.shape if self.two_field else (1, 1, 1)
        self.grid_f = ti.Vector.ndarray(4, f32, shape)
        self.gvisc = ti.Vector.ndarray(4, f32, shape)
        self.gvo = ti.Vector.ndarray(3, f32, s.shape if (FLIP > 0.0 and self.two_field) else (1, 1, 1))
        rig = self.two_field and s.has_rigid
        self.grig = ti.Vector.ndarray(4, f32, s.shape if rig else (1, 1, 1))
        self.gbid = ti.ndarray(ti.i32, s.shape if rig else (1, 1, 1))
        nb = s.n_bodies
        self.r_m = ti.ndarray(f32, nb)
        self.r_A = ti.Matrix.ndarray(3, 3, f32, nb)
        self.r_b = ti.Vector.ndarray(3, f32, nb)
        self.r_dv = ti.Vector.ndarray(3, f32, nb)
        self.gmu_f = ti.ndarray(f32, shape if (self.two_field and s.per_particle_friction) else (1, 1, 1))
        # J-bar: each liquid particle's own J, the J the pass set, and the grid of the two means
        self.jown = ti.ndarray(f32, s.n if self.jbar else 1)
        self.jset = ti.ndarray(f32, s.n if self.jbar else 1)
        self.gj = ti.Vector.ndarray(2, f32, s.shape if self.jbar else (1, 1, 1))
        for a in (
            self.grid_f,
            self.gvisc,
            self.gmu_f,
            self.gvo,
            self.grig,
            self.gbid,
            self.r_m,
            self.r_A,
            self.r_b,
            self.r_dv,
            self.jown,
            self.gj,
        ):
            a.fill(0)
        self.jset.fill(-1.0)  # no J set yet: the first pass starts each particle's J from det F
        self.A = ti.Matrix.ndarray(3, 3, f32, s.n)
        self.P4 = ti.Vector.ndarray(4, f32, s.n)
        cfg = s.cfg | (CFG_SERIAL if s.serial_scatter else 0) | (S.CFG_ONE_THREAD if s.one_thread else 0)
        if self.two_field:
            cfg |= CFG_TWO_FIELD
        if self.jbar:
            cfg |= CFG_JBAR
        self.cfg = cfg
        self._launch = None

    def _args(self) -> list:
        s = self.s
        return [
            s.x, s.v, s.C, s.F, s.q, s.rq, s.vol0, s.extra, s.fric, s.prm, s.mat, s.pin, s.acc, s.imp,
            self.A, self.P4, s.grid, s.gpin, s.gmu, s.geo, s.body, s.b_m, s.b_mx, s.b_mv, s.b_L, s.b_I,
            s.b_pin, s.b_c, s.b_V, s.b_W, self.grid_f, self.gmu_f, self.gvisc, self.gvo,
            self.grig, self.gbid, self.r_m, self.r_A, self.r_b, self.r_dv, self.jown, self.jset, self.gj,
            s.gblk,
            s.n, 0, 0, 0.0, 0.0, 0.0, 0.0, 0, 0, 0, 1, 1, 1, 0, 0, self.cfg,
        ]  # fmt: skip

    def step(self, dt, g, box, has_accel, has_pin, has_rigid, has_impulse=False):
        """One step, a launch per stage; returns the reductions (lo xyz, hi xyz, max speed^2,
        bad)."""
        if self._launch is None:
            from ._launch import CachedLaunch

            self._launch = [
                CachedLaunch(liquid_step, [*self._args(), sum(1 << k for k in group)])
                for group in liquid_stages()
            ]
        s = self.s
        nb_rigid = s.n_bodies if (has_rigid and s.has_rigid) else 0
        vals = S.step_values(45, has_impulse, nb_rigid, dt, g, box, has_accel, has_pin)
        for la in self._launch[:-1]:
            la.launch(vals, result=False)
        return self._launch[-1].launch(vals)
