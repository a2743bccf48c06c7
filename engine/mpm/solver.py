"""3D MLS-MPM kernels (Hu et al. 2018): quadratic B-splines, APIC transfers, float32.

One step (``MPMSimulation.step`` drives it):

1. P2G, fused with the constitutive update: the step's impulse, F <- (I + dt C) F, per-material
   return mapping and Kirchhoff stress tau, then scatter m w_ip and
   w_ip (m v_p + (m C_p - dt V0 4/dx^2 tau)(x_i - x_p)); the scatter marks the grid blocks
   (BLOCK^3 nodes) it touches;
2. grid update on the marked blocks: v_i = p_i / m_i + dt g, pinned nodes, walls; the ground
   plane with Coulomb friction per grid column (bounded by the column's net normal impulse) on
   the particles' box (nodes beyond the ground or a wall keep no normal velocity);
3. G2P: v_p = sum w v_i, C_p = 4/dx^2 sum w v_i (x_i - x_p)^T, x_p += dt v_p (clamped into the
   domain), with the reductions the host needs (active box, max speed max(|v|, dx |C|) for the
   CFL dt, non-finite flag);
4. the marked blocks are cleared, so the grid is zero at the start of every step;
5. rigid bodies (only when some particle is rigid): momentum projection per body (on the CPU on
   one thread: a fixed summation order, and no dispatch for a few hundred particles).

A step is ONE launch of the `step` kernel (its stages are separate loops, run in order; on the
CPU two of them parallel, stress and G2P, the others on the launching thread; it returns the
reductions), through a cached launch (engine/mpm/_launch.py). On the one-thread CPU path the
`steps` kernel runs the same stages for a given dt, or for every step up to a frame time with
each dt chosen on the device (MPMSimulation.advance). (A liquid beside other materials
steps through engine/mpm/liquid.py's kernel, on the same marked blocks.) All arrays are
Taichi ndarrays passed as arguments, so one compiled kernel serves every particle count and grid
size (and Taichi's offline cache keeps it between runs). What a scene uses is a
compile-time bit set ``cfg`` (``ti.static``): the material models present, single-material,
ground, per-particle friction. Everything the user may change every step (E, nu, rho, material,
pinned, accel) is an array, never a constant.

Array layout (N particles, B body slots, grid X x Y x Z nodes):
  x, v: (N,) vec3 m, m/s; C: (N,) mat3 1/s; F: (N,) mat3; q: (N,) f32 plastic state (sand volume
  correction, metal accumulated plastic strain); rq: (N,) vec4 quaternion (elastic: rotation of
  F; sand: V of F's SVD), the next step's warm start;
  vol0: (N,) f32 m^3; extra: (N,) vec4, slots EX_* (yield stress Pa, hardening modulus Pa,
  Drucker-Prager alpha, viscosity Pa s); fric: (N,) f32; body: (N,) i32;
  prm: (N,) vec3, slots PRM_* (E Pa, nu, rho kg/m^3); mat, pin: (N,) i32; acc, imp: (N,) vec3;
  grid: (X,Y,Z) vec4 (momentum or velocity xyz, mass); gpin: (X,Y,Z) i32; gmu: (X,Y,Z) f32;
  gblk: block_shape(X,Y,Z) i32, the blocks this step's P2G touched;
  geo: (16,) f32, see GEO_*. The G2P reductions are 0-D fields (R_*).
"""

import os

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
import taichi as ti  # noqa: E402

from ..materials import ELASTIC, FLUID, METAL, PLASTIC, RIGID, SAND  # noqa: E402
from . import elastic, fluid, metal, plastic, sand  # noqa: E402
from ._launch import CachedLaunch  # noqa: E402
from .rigid import point_inertia, skew  # noqa: E402
from .slots import EX_DP_ALPHA, EX_HARDENING, EX_VISCOSITY, EX_YIELD, PRM_E, PRM_NU, PRM_RHO  # noqa: E402

#: Padding nodes on every side of the domain box (walls live there).
PAD = 2
#: Particles within this many cells above z = 0 scatter their friction to the grid.
FRICTION_BAND = 3.0
BIG = 1 << 29

# cfg bits (compile-time)
CFG_SINGLE = 1 << 6
CFG_GROUND = 1 << 7
CFG_PP_FRICTION = 1 << 8
CFG_SERIAL = 1 << 9  # CPU: P2G as parallel stress + serial scatter
CFG_ONE_THREAD = 1 << 10  # CPU: every loop of the step on the launching thread (no dispatch)
#: CPU scenes up to this many particles run every loop of a step on the launching thread
#: (CFG_ONE_THREAD): handing a loop over a few thousand particles to Taichi's thread pool costs
#: about what the other threads gain. Measured on 2 cores (one process, both modes, best of 4
#: rounds of the speed benchmark's uniform block, one thread against the pool): 0.51x the time
#: at 1,000 particles, 0.92x at 4,913, 0.94x at 10,648, 1.04x at 50,653.
ONE_THREAD_MAX_PARTICLES = 12_000

# geo layout
GEO_ORIGIN = 0  # 3 floats
GEO_DX = 3
GEO_INV_DX = 4
GEO_XMIN = 5  # 3 floats
GEO_XMAX = 8  # 3 floats
GEO_GROUND = 11  # ground height in grid units
GEO_MU = 12  # uniform ground friction
GEO_SIZE = 16

nd = ti.types.ndarray()

# Reductions of G2P: 0-D fields (shared by all solvers of the process, steps run one at a time),
# so that Taichi reduces them thread-locally instead of contending on one address per particle.
R_LO = [ti.field(ti.i32, shape=()) for _ in range(3)]
R_HI = [ti.field(ti.i32, shape=()) for _ in range(3)]
R_V2 = ti.field(ti.f32, shape=())
R_BAD = ti.field(ti.i32, shape=())


def make_cfg(materials, ground: bool, per_particle_friction: bool) -> int:
    cfg = 0
    for m in materials:
        cfg |= 1 << int(m)
    if len(set(materials)) == 1:
        cfg |= CFG_SINGLE
    if ground:
        cfg |= CFG_GROUND
    if per_particle_friction:
        cfg |= CFG_PP_FRICTION
    return cfg


@ti.func
def _is(m, mid: ti.template(), cfg: ti.template()):
    """Material test; a constant True when only one model is compiled."""
    r = True
    if ti.static(not (cfg & CFG_SINGLE)):
        r = m == mid
    return r


@ti.func
def _origin(geo: ti.template()):
    return ti.Vector([geo[GEO_ORIGIN], geo[GEO_ORIGIN + 1], geo[GEO_ORIGIN + 2]])


@ti.func
def _speed2(vp, Cp, dx):
    """The squared speed the CFL dt uses for one particle: max(|v|, dx |C|_F)^2, the larger of
    its speed and the velocity difference its APIC field v + C (x - x_p) makes across a cell.
    dt = cfl dx / (c + that) keeps both |v| dt <= cfl dx and dt |C| <= cfl, so that the
    deformation update F <- (I + dt C) F can neither invert F nor flip its sign. (With the
    particle speed alone, particles stopped by the ground right after an impact keep the
    impact's large C while their speed, and so the CFL, relaxes: dt |C| > 1 turned F inside out
    every step, with a growing |det F|, until the state blew up.)"""
    c2 = (
        Cp[0, 0] * Cp[0, 0]
        + Cp[0, 1] * Cp[0, 1]
        + Cp[0, 2] * Cp[0, 2]
        + Cp[1, 0] * Cp[1, 0]
        + Cp[1, 1] * Cp[1, 1]
        + Cp[1, 2] * Cp[1, 2]
        + Cp[2, 0] * Cp[2, 0]
        + Cp[2, 1] * Cp[2, 1]
        + Cp[2, 2] * Cp[2, 2]
    )
    return ti.max(vp.dot(vp), (dx * dx) * c2)  # the larger square: no square roots


@ti.func
def _reduce(xp, v2, origin, inv_dx):
    """Active box (B-spline base cells), max squared speed v2 (see _speed2) and the non-finite
    flag."""
    Xp = (xp - origin) * inv_dx
    base = ti.cast(Xp - 0.5, ti.i32)
    for d in ti.static(range(3)):
        ti.atomic_min(R_LO[d][None], base[d])
        ti.atomic_max(R_HI[d][None], base[d])
    if not (v2 < 1e30 and xp.dot(xp) < 1e30):
        R_BAD[None] = 1
    else:
        ti.atomic_max(R_V2[None], v2)


@ti.func
def _clamp_x(xp, geo: ti.template()):
    return ti.Vector(
        [
            ti.min(ti.max(xp[0], geo[GEO_XMIN]), geo[GEO_XMAX]),
            ti.min(ti.max(xp[1], geo[GEO_XMIN + 1]), geo[GEO_XMAX + 1]),
            ti.min(ti.max(xp[2], geo[GEO_XMIN + 2]), geo[GEO_XMAX + 2]),
        ]
    )


# ---------------------------------------------------------------------- small kernels
@ti.kernel
def reduce_all(x: nd, v: nd, C: nd, geo: nd, n: ti.i32):
    """Recompute the reductions from the current particles (after set_state / build)."""
    origin = _origin(geo)
    dx = geo[GEO_DX]
    inv_dx = geo[GEO_INV_DX]
    for p in range(n):
        _reduce(x[p], _speed2(v[p], C[p], dx), origin, inv_dx)


@ti.func
def _read_reductions():
    """(lo xyz, hi xyz, max |v|^2, non-finite), and reset them for the next step."""
    out = ti.Vector(
        [
            ti.cast(R_LO[0][None], ti.f32),
            ti.cast(R_LO[1][None], ti.f32),
            ti.cast(R_LO[2][None], ti.f32),
            ti.cast(R_HI[0][None], ti.f32),
            ti.cast(R_HI[1][None], ti.f32),
            ti.cast(R_HI[2][None], ti.f32),
            R_V2[None],
            ti.cast(R_BAD[None], ti.f32),
        ]
    )
    for d in ti.static(range(3)):
        R_LO[d][None] = BIG
        R_HI[d][None] = -BIG
    R_V2[None] = 0.0
    R_BAD[None] = 0
    return out


@ti.kernel
def read_reductions() -> ti.types.vector(8, ti.f32):
    """The reductions accumulated since the last read (see _read_reductions), reset."""
    return _read_reductions()


@ti.func
def _add_impulse(v: ti.template(), imp: ti.template(), n):
    for p in range(n):
        v[p] += imp[p]


# ---------------------------------------------------------------------- P2G
@ti.func
def _constitutive(
    p,
    v: ti.template(),
    C: ti.template(),
    F: ti.template(),
    q: ti.template(),
    rq: ti.template(),
    vol0: ti.template(),
    extra: ti.template(),
    prm: ti.template(),
    mat: ti.template(),
    acc: ti.template(),
    inv_dx,
    dt,
    has_accel,
    cfg: ti.template(),
):
    """F <- (I + dt C) F, the material's return mapping and Kirchhoff stress tau; returns the
    particle's MLS-APIC affine matrix m C - dt V0 4/dx^2 tau, its momentum m v and mass m."""
    pr = prm[p]
    E = pr[PRM_E]
    nu = pr[PRM_NU]
    vol = vol0[p]
    mass = pr[PRM_RHO] * vol
    Cp = C[p]
    m = 0
    if ti.static(not (cfg & CFG_SINGLE)):
        m = mat[p]
    I3 = ti.Matrix.identity(ti.f32, 3)
    tau = ti.Matrix.zero(ti.f32, 3, 3)
    Fp = (I3 + dt * Cp) @ F[p]
    mu = E / (2.0 * (1.0 + nu))
    la = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    if ti.static(cfg & (1 << ELASTIC)):
        if _is(m, ELASTIC, cfg):
            qr = ti.Vector([1.0, 0.0, 0.0, 0.0])
            Fp, tau, qr = elastic.update(Fp, mu, la, rq[p])
            rq[p] = qr
    if ti.static(cfg & (1 << PLASTIC)):
        if _is(m, PLASTIC, cfg):
            ex = extra[p]
            Fp, tau, _dg = plastic.von_mises(Fp, mu, la, ex[EX_YIELD])
    if ti.static(cfg & (1 << METAL)):
        if _is(m, METAL, cfg):
            ex = extra[p]
            qn = 0.0
            Fp, tau, qn = metal.hardening_von_mises(Fp, mu, la, ex[EX_YIELD], ex[EX_HARDENING], q[p])
            q[p] = qn
    if ti.static(cfg & (1 << SAND)):
        if _is(m, SAND, cfg):
            qn = 0.0
            qv = ti.Vector([1.0, 0.0, 0.0, 0.0])
            # the SVD warm-started from last step's V (its quaternion kept in rq)
            Fp, tau, qn, qv = sand.drucker_prager_warm(Fp, mu, la, extra[p][EX_DP_ALPHA], q[p], rq[p])
            q[p] = qn
            rq[p] = qv
    if ti.static(cfg & (1 << FLUID)):
        if _is(m, FLUID, cfg):
            Fp, tau = fluid.weakly_compressible(Fp, Cp, E, nu, extra[p][EX_VISCOSITY])
    if ti.static(cfg & (1 << RIGID)):
        if _is(m, RIGID, cfg):
            Fp = I3
    F[p] = Fp
    affine = (-dt * vol * 4.0 * inv_dx * inv_dx) * tau + mass * Cp
    vp = v[p]
    if has_accel:
        vp += dt * acc[p]
    return affine, mass * vp, mass


@ti.func
def _scatter_fast(
    p,
    xp,
    affine,
    mv,
    mass,
    fric: ti.template(),
    pin: ti.template(),
    grid: ti.template(),
    gpin: ti.template(),
    gmu: ti.template(),
    gblk: ti.template(),
    origin,
    dx,
    inv_dx,
    ground_g,
    has_pin,
    cfg: ti.template(),
):
    """P2G scatter, MLS form (Hu et al. 2018, eq. 29): node i gets w_ip (m v + A (x_i - x_p), m),
    in separable form, and the stencil's blocks are marked: with o the node's integer offset,
    m v + A (x_i - x_p) = b + dx A o, b = m v - dx A fx, summed up along o one axis at a time."""
    Xp = (xp - origin) * inv_dx
    base = ti.cast(Xp - 0.5, ti.i32)
    fx = Xp - ti.cast(base, ti.f32)
    w = [0.5 * (1.5 - fx) ** 2, 0.75 - (fx - 1.0) ** 2, 0.5 * (fx - 0.5) ** 2]
    Ad = dx * affine
    a0 = ti.Vector([Ad[0, 0], Ad[1, 0], Ad[2, 0]])
    a1 = ti.Vector([Ad[0, 1], Ad[1, 1], Ad[2, 1]])
    a2 = ti.Vector([Ad[0, 2], Ad[1, 2], Ad[2, 2]])
    b = mv - Ad @ fx
    for i in ti.static(range(3)):
        bi = b + ti.static(float(i)) * a0
        for j in ti.static(range(3)):
            bij = bi + ti.static(float(j)) * a1
            wij = w[i][0] * w[j][1]
            for k in ti.static(range(3)):
                mom = bij + ti.static(float(k)) * a2
                weight = wij * w[k][2]
                grid[base + ti.Vector([i, j, k])] += weight * ti.Vector([mom[0], mom[1], mom[2], mass])
    if ti.static((cfg & CFG_PP_FRICTION) and (cfg & CFG_GROUND)):
        if Xp[2] - ground_g < FRICTION_BAND:
            mf = mass * fric[p]
            for i, j, k in ti.static(ti.ndrange(3, 3, 3)):
                gmu[base + ti.Vector([i, j, k])] += w[i][0] * w[j][1] * w[k][2] * mf
    if has_pin:
        if pin[p]:
            for i, j, k in ti.static(ti.ndrange(3, 3, 3)):
                gpin[base + ti.Vector([i, j, k])] = 1
    _mark_blocks(gblk, base)


@ti.func
def _p2g(
    x: ti.template(),
    v: ti.template(),
    C: ti.template(),
    F: ti.template(),
    q: ti.template(),
    rq: ti.template(),
    vol0: ti.template(),
    extra: ti.template(),
    fric: ti.template(),
    prm: ti.template(),
    mat: ti.template(),
    pin: ti.template(),
    acc: ti.template(),
    grid: ti.template(),
    gpin: ti.template(),
    gmu: ti.template(),
    gblk: ti.template(),
    geo: ti.template(),
    n,
    dt,
    has_accel,
    has_pin,
    cfg: ti.template(),
):
    """Fused P2G (one parallel loop, atomic scatter): the GPU path."""
    origin = _origin(geo)
    dx = geo[GEO_DX]
    inv_dx = geo[GEO_INV_DX]
    ground_g = geo[GEO_GROUND]
    for p in range(n):
        affine, mv, mass = _constitutive(
            p, v, C, F, q, rq, vol0, extra, prm, mat, acc, inv_dx, dt, has_accel, cfg
        )
        _scatter_fast(
            p,
            x[p],
            affine,
            mv,
            mass,
            fric,
            pin,
            grid,
            gpin,
            gmu,
            gblk,
            origin,
            dx,
            inv_dx,
            ground_g,
            has_pin,
            cfg,
        )


@ti.func
def _p2g_stress(
    v: ti.template(),
    C: ti.template(),
    F: ti.template(),
    q: ti.template(),
    rq: ti.template(),
    vol0: ti.template(),
    extra: ti.template(),
    prm: ti.template(),
    mat: ti.template(),
    acc: ti.template(),
    A: ti.template(),
    P4: ti.template(),
    geo: ti.template(),
    n,
    dt,
    has_accel,
    cfg: ti.template(),
):
    """CPU path, part 1 (parallel): constitutive update; A = affine, P4 = (m v, m)."""
    inv_dx = geo[GEO_INV_DX]
    for p in range(n):
        affine, mv, mass = _constitutive(
            p, v, C, F, q, rq, vol0, extra, prm, mat, acc, inv_dx, dt, has_accel, cfg
        )
        A[p] = affine
        P4[p] = ti.Vector([mv[0], mv[1], mv[2], mass])


@ti.func
def _p2g_stress_imp(
    v: ti.template(),
    C: ti.template(),
    F: ti.template(),
    q: ti.template(),
    rq: ti.template(),
    vol0: ti.template(),
    extra: ti.template(),
    prm: ti.template(),
    mat: ti.template(),
    acc: ti.template(),
    imp: ti.template(),
    A: ti.template(),
    P4: ti.template(),
    geo: ti.template(),
    n,
    dt,
    has_accel,
    has_imp,
    cfg: ti.template(),
):
    """_p2g_stress with the step's impulse added to v first (in the same loop: one parallel
    loop fewer to dispatch)."""
    inv_dx = geo[GEO_INV_DX]
    if ti.static(cfg & CFG_ONE_THREAD):
        ti.loop_config(serialize=True)
    for p in range(n):
        if has_imp:
            v[p] = v[p] + imp[p]
        affine, mv, mass = _constitutive(
            p, v, C, F, q, rq, vol0, extra, prm, mat, acc, inv_dx, dt, has_accel, cfg
        )
        A[p] = affine
        P4[p] = ti.Vector([mv[0], mv[1], mv[2], mass])


@ti.func
def _p2g_scatter(
    x: ti.template(),
    A: ti.template(),
    P4: ti.template(),
    fric: ti.template(),
    pin: ti.template(),
    grid: ti.template(),
    gpin: ti.template(),
    gmu: ti.template(),
    gblk: ti.template(),
    geo: ti.template(),
    n,
    has_pin,
    cfg: ti.template(),
):
    """CPU path, part 2 (one thread, plain adds): on a CPU the atomic adds of a parallel
    scatter cost far more than the scatter itself (measured about 10x on 2 cores)."""
    origin = _origin(geo)
    dx = geo[GEO_DX]
    inv_dx = geo[GEO_INV_DX]
    ground_g = geo[GEO_GROUND]
    ti.loop_config(serialize=True)
    for p in range(n):
        pv = P4[p]
        mv = ti.Vector([pv[0], pv[1], pv[2]])
        _scatter_fast(
            p,
            x[p],
            A[p],
            mv,
            pv[3],
            fric,
            pin,
            grid,
            gpin,
            gmu,
            gblk,
            origin,
            dx,
            inv_dx,
            ground_g,
            has_pin,
            cfg,
        )


# ---------------------------------------------------------------------- grid update
@ti.func
def _walls(I, v, hi_wall):
    """Domain walls, slip: no outward motion on the wall nodes, no normal motion at all on the
    padding nodes beyond them (for the same reason as below the ground)."""
    for d in ti.static(range(3)):
        if I[d] < PAD:
            v[d] = 0.0
        elif I[d] == PAD and v[d] < 0.0:
            v[d] = 0.0
        if I[d] > hi_wall[d]:
            v[d] = 0.0
        elif I[d] == hi_wall[d] and v[d] > 0.0:
            v[d] = 0.0
    return v


@ti.func
def _node_update(
    grid: ti.template(), gpin: ti.template(), I, dt, g, ground_g, hi_wall, has_pin, cfg: ti.template()
):
    """One node of the grid update: momentum to velocity, gravity, pins, walls (the ground band's
    walls come with the column pass)."""
    node = grid[I]
    m = node[3]
    if m > 0.0:
        v = ti.Vector([node[0], node[1], node[2]]) / m + dt * g
        if has_pin:
            if gpin[I]:
                v = ti.Vector([0.0, 0.0, 0.0])
        band = False
        if ti.static(cfg & CFG_GROUND):
            band = ti.cast(I[2], ti.f32) <= ground_g + 1e-4
        if not band:  # the ground band gets its walls in the column pass below
            v = _walls(I, v, hi_wall)
        grid[I] = ti.Vector([v[0], v[1], v[2], m])


@ti.func
def _ground_columns(
    grid: ti.template(),
    gmu: ti.template(),
    geo: ti.template(),
    l0,
    l1,
    l2,
    h0,
    h1,
    h2,
    hi_wall,
    cfg: ti.template(),
):
    ground_g = geo[GEO_GROUND]
    mu_uniform = geo[GEO_MU]
    # Ground plane z = 0, a band of nodes per column (unilateral contact with Coulomb friction):
    # nodes at and below it get no penetration, those strictly below it (inside the ground) keep
    # no normal velocity out of it either (a node inside the ground moving up would let a layer
    # of particles pressed onto the ground keep a compressive APIC velocity field at zero
    # particle velocity, step after step). Per column, the push J+ = sum m max(-v_n, 0) of its
    # band nodes and the pull J- = sum m max(v_n, 0) of those inside. Where the column's material
    # as a whole moves off the ground (its total momentum over all its nodes points up) and
    # J- > J+, the ground may not pull: the nodes inside keep the fraction 1 - J+/J- of their
    # outward velocity and the column gets no friction. Elsewhere the tangential momentum P_t of
    # the column's contact nodes drops by mu (J+ - J-), mu times the net normal impulse (to zero
    # when |P_t| is smaller). (Friction from each node's own push, ignoring the pull, took 1.8 %
    # more than mu times the normal force from a block sliding on the grid, and the pull held
    # down the rear of the block, which a Coulomb contact lets lift: 3 % less travel in all.)
    if ti.static(cfg & CFG_GROUND):
        kb = ti.min(ti.cast(ti.floor(ground_g + 1e-4), ti.i32), h2 - 1)
        if ti.static(cfg & CFG_SERIAL):
            ti.loop_config(serialize=True)  # a few nodes per column: cheaper than a dispatch
        for i, j in ti.ndrange((l0, h0), (l1, h1)):
            push = 0.0  # sum mu m dv_n of the nodes moving into the ground
            pull = 0.0  # the same of the nodes inside moving out
            jp = 0.0  # sum m dv_n of the nodes moving into the ground
            jm = 0.0  # the same of the nodes inside moving out
            pt = ti.Vector([0.0, 0.0])  # tangential momentum of its contact nodes
            for k in range(l2, kb + 1):
                node = grid[i, j, k]
                m = node[3]
                if m > 0.0:
                    vz = node[2]
                    if vz < 0.0 or ti.cast(k, ti.f32) < ground_g - 1e-4:
                        mu_f = mu_uniform
                        if ti.static(cfg & CFG_PP_FRICTION):
                            mu_f = gmu[i, j, k] / m
                        if vz < 0.0:
                            jp += -m * vz
                            push += -mu_f * m * vz
                        else:
                            jm += m * vz
                            pull += mu_f * m * vz
                        pt += m * ti.Vector([node[0], node[1]])
            lifting = False
            if jm > jp:  # only then is the column's total normal momentum needed (rare)
                pc = 0.0
                for k in range(l2, h2):
                    node = grid[i, j, k]
                    pc += node[3] * node[2]
                lifting = pc > 0.0
            keep = 0.0  # fraction of the outward velocity the nodes inside keep
            s = 1.0  # tangential velocity factor of the contact nodes
            if lifting:
                keep = 1.0 - jp / jm
            else:
                budget = push - pull
                if budget > 0.0:
                    ptn = ti.sqrt(pt.dot(pt))
                    s = 0.0
                    if ptn > budget:
                        s = 1.0 - budget / ptn
            for k in range(l2, kb + 1):
                I = ti.Vector([i, j, k])
                node = grid[I]
                m = node[3]
                if m > 0.0:
                    v = ti.Vector([node[0], node[1], node[2]])
                    if v[2] < 0.0:
                        v = ti.Vector([v[0] * s, v[1] * s, 0.0])
                    elif ti.cast(k, ti.f32) < ground_g - 1e-4:
                        v = ti.Vector([v[0] * s, v[1] * s, v[2] * keep])
                    vz = v[2]
                    v = _walls(I, v, hi_wall)
                    if ground_g >= PAD - 1e-4:
                        v[2] = vz  # the ground, not the padding below the domain, is the floor
                    grid[I] = ti.Vector([v[0], v[1], v[2], m])


# ---------------------------------------------------------------------- grid blocks
# The main step works on the grid blocks (BLOCK^3 nodes) its particles touch, not on their
# whole bounding box: P2G marks the blocks of each particle's 3x3x3 stencil in gblk, the grid
# update visits the marked blocks, and after G2P the marked blocks are cleared (grid, gmu,
# gpin and the mark), so that the grid is zero everywhere at the start of every step.
BLOCK_SHIFT = 2
BLOCK = 1 << BLOCK_SHIFT


def block_shape(shape) -> tuple[int, int, int]:
    """Blocks per axis of a grid of `shape` nodes."""
    return tuple((int(s) + BLOCK - 1) >> BLOCK_SHIFT for s in shape)  # type: ignore[return-value]


@ti.func
def _mark_blocks(gblk: ti.template(), base):
    """Mark the blocks of the stencil base .. base + 2 (one to eight blocks)."""
    lo = base >> BLOCK_SHIFT
    hi = (base + 2) >> BLOCK_SHIFT
    for a, b, c in ti.static(ti.ndrange(2, 2, 2)):
        gblk[lo[0] + a * (hi[0] - lo[0]), lo[1] + b * (hi[1] - lo[1]), lo[2] + c * (hi[2] - lo[2])] = 1


@ti.func
def _grid_update_blocks(
    grid: ti.template(),
    gpin: ti.template(),
    gmu: ti.template(),
    gblk: ti.template(),
    geo: ti.template(),
    l0,
    l1,
    l2,
    h0,
    h1,
    h2,
    dt,
    gx,
    gy,
    gz,
    has_pin,
    cfg: ti.template(),
):
    """The grid update (_node_update) on the marked blocks; the ground's column pass on the box."""
    g = ti.Vector([gx, gy, gz])
    ground_g = geo[GEO_GROUND]
    hi_wall = ti.Vector([grid.shape[0] - 1 - PAD, grid.shape[1] - 1 - PAD, grid.shape[2] - 1 - PAD])
    if ti.static(cfg & (CFG_ONE_THREAD | CFG_SERIAL)):  # CPU: a few thousand nodes, no dispatch
        ti.loop_config(serialize=True)
    for bi, bj, bk in ti.ndrange(gblk.shape[0], gblk.shape[1], gblk.shape[2]):
        if gblk[bi, bj, bk]:
            o = ti.Vector([bi, bj, bk]) << BLOCK_SHIFT
            e = ti.min(o + BLOCK, ti.Vector([grid.shape[0], grid.shape[1], grid.shape[2]]))
            for i in range(o[0], e[0]):
                for j in range(o[1], e[1]):
                    for k in range(o[2], e[2]):
                        _node_update(grid, gpin, ti.Vector([i, j, k]), dt, g, ground_g, hi_wall, has_pin, cfg)
    _ground_columns(grid, gmu, geo, l0, l1, l2, h0, h1, h2, hi_wall, cfg)


@ti.func
def _clear_blocks(
    grid: ti.template(), gpin: ti.template(), gmu: ti.template(), gblk: ti.template(), cfg: ti.template()
):
    """Zero the marked blocks (grid, gmu, gpin) and their marks."""
    if ti.static(cfg & (CFG_ONE_THREAD | CFG_SERIAL)):  # CPU: a few thousand nodes, no dispatch
        ti.loop_config(serialize=True)
    for bi, bj, bk in ti.ndrange(gblk.shape[0], gblk.shape[1], gblk.shape[2]):
        if gblk[bi, bj, bk]:
            gblk[bi, bj, bk] = 0
            o = ti.Vector([bi, bj, bk]) << BLOCK_SHIFT
            e = ti.min(o + BLOCK, ti.Vector([grid.shape[0], grid.shape[1], grid.shape[2]]))
            for i in range(o[0], e[0]):
                for j in range(o[1], e[1]):
                    for k in range(o[2], e[2]):
                        grid[i, j, k] = ti.Vector([0.0, 0.0, 0.0, 0.0])
                        gpin[i, j, k] = 0
                        if ti.static(cfg & CFG_PP_FRICTION):
                            gmu[i, j, k] = 0.0


# ---------------------------------------------------------------------- G2P
@ti.func
def _g2p(
    x: ti.template(),
    v: ti.template(),
    C: ti.template(),
    mat: ti.template(),
    pin: ti.template(),
    grid: ti.template(),
    geo: ti.template(),
    n,
    dt,
    has_pin,
    has_rigid,
    cfg: ti.template(),
):
    origin = _origin(geo)
    inv_dx = geo[GEO_INV_DX]
    if ti.static(cfg & CFG_ONE_THREAD):
        ti.loop_config(serialize=True)
    for p in range(n):
        xp = x[p]
        Xp = (xp - origin) * inv_dx
        base = ti.cast(Xp - 0.5, ti.i32)
        fx = Xp - ti.cast(base, ti.f32)
        w = [0.5 * (1.5 - fx) ** 2, 0.75 - (fx - 1.0) ** 2, 0.5 * (fx - 0.5) ** 2]
        # v = sum w v_i; C = 4/dx^2 sum w v_i (x_i - x_p)^T = 4/dx (sum w v_i o^T - v fx^T) with
        # o the node's integer offset, so that the terms with a zero offset drop out
        new_v = ti.Vector.zero(ti.f32, 3)
        mo = [ti.Vector.zero(ti.f32, 3) for _ in ti.static(range(3))]
        for i in ti.static(range(3)):
            for j in ti.static(range(3)):
                wij = w[i][0] * w[j][1]
                for k in ti.static(range(3)):
                    weight = wij * w[k][2]
                    node = grid[base + ti.Vector([i, j, k])]
                    wv = weight * ti.Vector([node[0], node[1], node[2]])
                    new_v += wv
                    if ti.static(i > 0):
                        mo[0] += wv if ti.static(i == 1) else 2.0 * wv
                    if ti.static(j > 0):
                        mo[1] += wv if ti.static(j == 1) else 2.0 * wv
                    if ti.static(k > 0):
                        mo[2] += wv if ti.static(k == 1) else 2.0 * wv
        new_C = (4.0 * inv_dx) * (ti.Matrix.cols([mo[0], mo[1], mo[2]]) - new_v.outer_product(fx))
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
                xp = _clamp_x(xp + dt * new_v, geo)
                x[p] = xp
            _reduce(xp, _speed2(new_v, new_C, geo[GEO_DX]), origin, inv_dx)


# ---------------------------------------------------------------------- rigid bodies
@ti.func
def _rigid_sums(
    x: ti.template(),
    v: ti.template(),
    prm: ti.template(),
    vol0: ti.template(),
    mat: ti.template(),
    body: ti.template(),
    pin: ti.template(),
    b_m: ti.template(),
    b_mx: ti.template(),
    b_mv: ti.template(),
    b_L: ti.template(),
    b_I: ti.template(),
    b_pin: ti.template(),
    b_c: ti.template(),
    b_V: ti.template(),
    b_W: ti.template(),
    C: ti.template(),
    geo: ti.template(),
    n,
    nb,
    has_pin,
    serial: ti.template(),
):
    """Per body: mass, centre of mass, momentum, angular momentum and inertia about the centre;
    V = P / M, omega = I^-1 L (zero for a body with a pinned particle); sums reset.

    APIC particles carry angular momentum in C too: with quadratic B-splines (D = dx^2/4 I) a
    particle's share is m d axial(C) with axial(C)_a = eps_abc C_cb (2 w for C = [w]x), and its
    inertia m 2d I. Counting both, the projection keeps the angular momentum of the transfer.

    serial: every loop on one thread (the CPU's main step: few rigid particles, no dispatch to
    the thread pool, and the sums in a fixed order, so bit-for-bit repeatable)."""
    d = 0.25 * geo[GEO_DX] * geo[GEO_DX]
    if ti.static(serial):
        ti.loop_config(serialize=True)
    for p in range(n):
        if mat[p] == RIGID:
            b = body[p]
            m = prm[p][PRM_RHO] * vol0[p]
            b_m[b] += m
            b_mx[b] += m * x[p]
            b_mv[b] += m * v[p]
            if has_pin:
                if pin[p]:
                    b_pin[b] = 1
    if ti.static(serial):
        ti.loop_config(serialize=True)
    for b in range(nb):
        if b_m[b] > 0.0:
            b_c[b] = b_mx[b] / b_m[b]
    if ti.static(serial):
        ti.loop_config(serialize=True)
    for p in range(n):
        if mat[p] == RIGID:
            b = body[p]
            m = prm[p][PRM_RHO] * vol0[p]
            r = x[p] - b_c[b]
            Cp = C[p]
            axial = ti.Vector([Cp[2, 1] - Cp[1, 2], Cp[0, 2] - Cp[2, 0], Cp[1, 0] - Cp[0, 1]])
            b_L[b] += m * (r.cross(v[p]) + d * axial)
            b_I[b] += point_inertia(m, r, 12.0 * d)
    if ti.static(serial):
        ti.loop_config(serialize=True)
    for b in range(nb):
        V = ti.Vector.zero(ti.f32, 3)
        W = ti.Vector.zero(ti.f32, 3)
        if b_m[b] > 0.0 and b_pin[b] == 0:
            V = b_mv[b] / b_m[b]
            W = b_I[b].inverse() @ b_L[b]
        b_V[b] = V
        b_W[b] = W
        b_m[b] = 0.0
        b_mx[b] = ti.Vector.zero(ti.f32, 3)
        b_mv[b] = ti.Vector.zero(ti.f32, 3)
        b_L[b] = ti.Vector.zero(ti.f32, 3)
        b_I[b] = ti.Matrix.zero(ti.f32, 3, 3)
        b_pin[b] = 0


@ti.func
def _rigid_apply(
    x: ti.template(),
    v: ti.template(),
    C: ti.template(),
    mat: ti.template(),
    body: ti.template(),
    pin: ti.template(),
    b_c: ti.template(),
    b_V: ti.template(),
    b_W: ti.template(),
    b_mx: ti.template(),
    b_mv: ti.template(),
    geo: ti.template(),
    n,
    nb,
    dt,
    has_pin,
    serial: ti.template(),
):
    """v_p = V + omega x r_p, C_p = [omega]x, x_p += dt v_p for every rigid particle.

    The domain's walls hold a rigid body as a whole: before the move, V is corrected by the
    deepest any of its particles would go beyond each wall (over dt), so the body stops at the
    wall without losing its shape (clamping each particle on its own flattened a body pressed
    into a wall). b_mx and b_mv, zero between _rigid_sums and the next step's sums, hold the
    depths beyond the lower and the upper walls meanwhile, and are zero again after."""
    origin = _origin(geo)
    inv_dx = geo[GEO_INV_DX]
    lo = ti.Vector([geo[GEO_XMIN], geo[GEO_XMIN + 1], geo[GEO_XMIN + 2]])
    hi = ti.Vector([geo[GEO_XMAX], geo[GEO_XMAX + 1], geo[GEO_XMAX + 2]])
    if ti.static(serial):
        ti.loop_config(serialize=True)
    for p in range(n):
        if mat[p] == RIGID:
            pinned = 0
            if has_pin:
                pinned = pin[p]
            if not pinned:
                b = body[p]
                xn = x[p] + dt * (b_V[b] + b_W[b].cross(x[p] - b_c[b]))
                for k in ti.static(range(3)):
                    ti.atomic_max(b_mx[b][k], lo[k] - xn[k])
                    ti.atomic_max(b_mv[b][k], xn[k] - hi[k])
    if ti.static(serial):
        ti.loop_config(serialize=True)
    for b in range(nb):
        if dt > 0.0:  # (dt 0: a projection without a move, after a material switch)
            b_V[b] += (b_mx[b] - b_mv[b]) / dt
        b_mx[b] = ti.Vector.zero(ti.f32, 3)
        b_mv[b] = ti.Vector.zero(ti.f32, 3)
    if ti.static(serial):
        ti.loop_config(serialize=True)
    for p in range(n):
        if mat[p] == RIGID:
            b = body[p]
            r = x[p] - b_c[b]
            W = b_W[b]
            vp = b_V[b] + W.cross(r)
            v[p] = vp
            C[p] = skew(W)
            xp = x[p]
            pinned = 0
            if has_pin:
                pinned = pin[p]
            if not pinned:
                xp = _clamp_x(xp + dt * vp, geo)
                x[p] = xp
            _reduce(xp, _speed2(vp, C[p], geo[GEO_DX]), origin, inv_dx)


@ti.kernel
def upload_prm(E: nd, nu: nd, rho: nd, prm: nd, n: ti.i32, one_thread: ti.template()):
    """prm[p] = (E, nu, rho) from three (N,) float32 host arrays, in one launch (on the launching
    thread in one-thread mode)."""
    if ti.static(one_thread):
        ti.loop_config(serialize=True)
    for p in range(n):
        prm[p] = ti.Vector([E[p], nu[p], rho[p]])


# ---------------------------------------------------------------------- one step, one launch
@ti.func
def _step_body(
    x: ti.template(),
    v: ti.template(),
    C: ti.template(),
    F: ti.template(),
    q: ti.template(),
    rq: ti.template(),
    vol0: ti.template(),
    extra: ti.template(),
    fric: ti.template(),
    prm: ti.template(),
    mat: ti.template(),
    pin: ti.template(),
    acc: ti.template(),
    imp: ti.template(),
    A: ti.template(),
    P4: ti.template(),
    grid: ti.template(),
    gpin: ti.template(),
    gmu: ti.template(),
    geo: ti.template(),
    body: ti.template(),
    b_m: ti.template(),
    b_mx: ti.template(),
    b_mv: ti.template(),
    b_L: ti.template(),
    b_I: ti.template(),
    b_pin: ti.template(),
    b_c: ti.template(),
    b_V: ti.template(),
    b_W: ti.template(),
    gblk: ti.template(),
    n,
    has_imp,
    nb_rigid,
    dt,
    gx,
    gy,
    gz,
    l0,
    l1,
    l2,
    h0,
    h1,
    h2,
    has_accel,
    has_pin,
    cfg: ti.template(),
):
    """One whole step (each stage is its own loop, run in order): the impulse (when has_imp),
    clear, P2G (fused, or parallel stress + serial scatter with CFG_SERIAL), grid update, G2P,
    the rigid projection (nb_rigid body slots when some particle is rigid, else 0). The
    reductions accumulate in R_* (see _read_reductions)."""
    if ti.static(not (cfg & CFG_SERIAL)):
        _add_impulse(v, imp, n * has_imp)
    # the grid is zero here: the blocks the last step used were cleared at its end
    if ti.static(cfg & CFG_SERIAL):
        _p2g_stress_imp(
            v, C, F, q, rq, vol0, extra, prm, mat, acc, imp, A, P4, geo, n, dt, has_accel, has_imp, cfg
        )
        _p2g_scatter(x, A, P4, fric, pin, grid, gpin, gmu, gblk, geo, n, has_pin, cfg)
    else:
        _p2g(
            x, v, C, F, q, rq, vol0, extra, fric, prm, mat, pin, acc, grid, gpin, gmu, gblk, geo, n, dt,
            has_accel, has_pin, cfg,
        )  # fmt: skip
    _grid_update_blocks(grid, gpin, gmu, gblk, geo, l0, l1, l2, h0, h1, h2, dt, gx, gy, gz, has_pin, cfg)
    has_rigid = 0
    if nb_rigid > 0:
        has_rigid = 1
    _g2p(x, v, C, mat, pin, grid, geo, n, dt, has_pin, has_rigid, cfg)
    _clear_blocks(grid, gpin, gmu, gblk, cfg)
    if ti.static(cfg & (1 << RIGID)):
        n_r = n * has_rigid
        serial = ti.static(bool(cfg & CFG_SERIAL))
        _rigid_sums(
            x, v, prm, vol0, mat, body, pin, b_m, b_mx, b_mv, b_L, b_I, b_pin, b_c, b_V, b_W, C, geo,
            n_r, nb_rigid, has_pin, serial,
        )  # fmt: skip
        _rigid_apply(
            x, v, C, mat, body, pin, b_c, b_V, b_W, b_mx, b_mv, geo, n_r, nb_rigid, dt, has_pin, serial
        )


@ti.kernel
def step(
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
) -> ti.types.vector(8, ti.f32):
    """One whole step in one launch (_step_body); returns the reductions (see _read_reductions)
    and resets them."""
    _step_body(
        x, v, C, F, q, rq, vol0, extra, fric, prm, mat, pin, acc, imp, A, P4, grid, gpin, gmu, geo, body,
        b_m, b_mx, b_mv, b_L, b_I, b_pin, b_c, b_V, b_W, gblk,
        n, has_imp, nb_rigid, dt, gx, gy, gz, l0, l1, l2, h0, h1, h2, has_accel, has_pin, cfg,
    )  # fmt: skip
    return _read_reductions()


# ---------------------------------------------------------------------- many steps, one launch
#: Layout of the vector `steps` returns (float64): the time reached, the last dt, the steps
#: taken, the smallest and largest dt, the status (ADV_*), then the last step's reductions as
#: _read_reductions gives them (lo xyz, hi xyz, max |v|^2, non-finite).
ADV_T, ADV_PREV_DT, ADV_STEPS, ADV_DT_MIN, ADV_DT_MAX, ADV_STATUS, ADV_RED = 0, 1, 2, 3, 4, 5, 6
ADV_SIZE = 16
ADV_DONE = 0  # reached t_next (or took its one fixed step)
ADV_BAD = 1  # the last step left a non-finite particle
ADV_COLLAPSED = 2  # the CFL dt fell to dt_floor or below: no step was taken there
ADV_LIMIT = 3  # max_steps taken before t_next
ADV_EVENT = 4  # a step would start at or past t_limit, or with a contact not allowed: not taken
#: Slots of the float64 values `steps` takes in one array (see there).
F64_NAMES = (
    "v2", "t0", "t_next", "prev_dt", "fixed_dt", "cfl_dx", "c_speed", "dt_cap", "dt_floor", "growth",
    "split_eps", "speed_eps", "end_tol", "t_limit", "time_tol",
)  # fmt: skip
(
    F64_V2, F64_T0, F64_T_NEXT, F64_PREV_DT, F64_FIXED_DT, F64_CFL_DX, F64_C_SPEED, F64_DT_CAP, F64_DT_FLOOR,
    F64_GROWTH, F64_SPLIT_EPS, F64_SPEED_EPS, F64_END_TOL, F64_T_LIMIT, F64_TIME_TOL,
) = range(len(F64_NAMES))  # fmt: skip


@ti.kernel
def steps(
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
    gblk: nd,
    n: ti.i32,
    has_imp: ti.i32,
    nb_rigid: ti.i32,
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
    f64s: nd,
    max_steps: ti.i32,
    watch: ti.i32,
    ground_on: ti.i32,
    z_touch: ti.f32,
    allow_pair: nd,
    allow_ground: nd,
    log_t: nd,
    log_dt: nd,
    cell_lo: nd,
    cell_hi: nd,
    touch: nd,
    c_ground: nd,
    c_lo: nd,
    c_hi: nd,
    c_touch: nd,
    nb_obj: ti.i32,
    cfg: ti.template(),
    masks: ti.template(),
) -> ti.types.vector(ADV_SIZE, ti.f64):
    """Steps with one control on the launching thread (CFG_ONE_THREAD), from t0 up to the frame
    time t_next, each dt chosen on the device by the rule engine/rollout.py applies on the host,
    in the same float64 operations (so the same dt): the trial min(time left, growth x the last
    dt; prev_dt <= 0: none), split evenly over the time left; the CFL dt
    min(cfl_dx / (c_speed + sqrt(v2) + speed_eps), dt_cap), v2 the last step's max speed^2; a
    CFL dt at or below dt_floor stops before the step (ADV_COLLAPSED), a step that leaves a
    non-finite particle stops after it (ADV_BAD). fixed_dt >= 0: one step of that dt instead
    (the impulse only ever goes into the first step). The active box follows each step's reductions as
    MPMSimulation._read derives it. The float64 values come in f64s (F64_*: v2, t0, t_next,
    prev_dt, fixed_dt, cfl_dx, c_speed, dt_cap, dt_floor, growth, split_eps, speed_eps, end_tol,
    t_limit, time_tol), keeping the kernel within Taichi's 64 arguments. Before each step (not
    with fixed_dt) the loop also stops (ADV_EVENT) where the controller has something to do at
    the step's start: at or past t_limit (t_limit <= t + time_tol max(1, |t|)), or, with watch,
    where the contacts at its start
    (_contacts_body; ground ones only with ground_on) hold a touch of objects a, b (either way
    round) with allow_pair[a, b] = 0 or a ground touch of b with allow_ground[b] = 0. Each step's
    start time and dt go into log_t, log_dt (max_steps long). Returns the ADV_* vector."""
    v2 = f64s[F64_V2]
    t0 = f64s[F64_T0]
    t_next = f64s[F64_T_NEXT]
    prev_dt = f64s[F64_PREV_DT]
    fixed_dt = f64s[F64_FIXED_DT]
    cfl_dx = f64s[F64_CFL_DX]
    c_speed = f64s[F64_C_SPEED]
    dt_cap = f64s[F64_DT_CAP]
    dt_floor = f64s[F64_DT_FLOOR]
    growth = f64s[F64_GROWTH]
    split_eps = f64s[F64_SPLIT_EPS]
    speed_eps = f64s[F64_SPEED_EPS]
    end_tol = f64s[F64_END_TOL]
    t_limit = f64s[F64_T_LIMIT]
    time_tol = f64s[F64_TIME_TOL]
    t = t0
    pdt = prev_dt
    vv = v2
    b = ti.Vector([l0, l1, l2])
    e = ti.Vector([h0, h1, h2])
    k = 0
    status = ADV_DONE
    dt_min = dt_cap
    dt_max = ti.f64(0.0)
    red = ti.Vector.zero(ti.f64, 8)
    ti.loop_config(serialize=True)
    for _s in range(max_steps):
        dt = fixed_dt
        remaining = t_next - t
        if fixed_dt < 0.0:
            if not (t < t_next - end_tol):
                break
            if t_limit <= t + time_tol * ti.max(1.0, ti.abs(t)):
                status = ADV_EVENT
                break
            if watch:
                _contacts_body(
                    x, body, cell_lo, cell_hi, touch, c_ground, c_lo, c_hi, c_touch, allow_pair, geo, n,
                    nb_obj, z_touch, True, masks,
                )  # fmt: skip
                new_touch = False
                for oa in range(nb_obj):
                    if ground_on and c_ground[oa] and not allow_ground[oa]:
                        new_touch = True
                    for ob in range(nb_obj):
                        if oa != ob and (touch[oa, ob] or touch[ob, oa]) and not allow_pair[oa, ob]:
                            new_touch = True
                if new_touch:
                    status = ADV_EVENT
                    break
            dt = remaining
            if pdt > 0.0:
                dt = ti.min(remaining, pdt * growth)
            dt = remaining / ti.ceil(remaining / dt - split_eps)
            dt_cfl = ti.min(cfl_dx / (c_speed + ti.sqrt(ti.max(vv, 0.0)) + speed_eps), dt_cap)
            if not (dt_cfl > dt_floor):
                status = ADV_COLLAPSED
                break
            if dt_cfl < dt:
                dt = ti.min(remaining / ti.ceil(remaining / dt_cfl - split_eps), dt_cfl)
        imp_now = 0
        if k == 0:
            imp_now = has_imp
        log_t[k] = t
        log_dt[k] = dt
        _step_body(
            x, v, C, F, q, rq, vol0, extra, fric, prm, mat, pin, acc, imp, A, P4, grid, gpin, gmu, geo, body,
            b_m, b_mx, b_mv, b_L, b_I, b_pin, b_c, b_V, b_W, gblk,
            n, imp_now, nb_rigid, ti.cast(dt, ti.f32), gx, gy, gz, b[0], b[1], b[2], e[0], e[1], e[2],
            has_accel, has_pin, cfg,
        )  # fmt: skip
        r = _read_reductions()
        for j in ti.static(range(8)):
            red[j] = ti.cast(r[j], ti.f64)
        k += 1
        dt_min = ti.min(dt_min, dt)
        dt_max = ti.max(dt_max, dt)
        pdt = dt
        vv = red[6]
        empty = False
        for d in ti.static(range(3)):
            b[d] = ti.max(ti.cast(red[d], ti.i32) - 1, 0)
            e[d] = ti.min(ti.cast(red[3 + d], ti.i32) + 4, grid.shape[d])
            if e[d] <= b[d]:
                empty = True
        if empty:
            b = ti.Vector([0, 0, 0])
            e = ti.Vector([grid.shape[0], grid.shape[1], grid.shape[2]])
        if fixed_dt < 0.0:
            if remaining - dt > end_tol:
                t = t + dt
            else:
                t = t_next
        if red[7] > 0.0:
            status = ADV_BAD
            break
        if fixed_dt >= 0.0:
            break
    if status == ADV_DONE and fixed_dt < 0.0 and t < t_next - end_tol:
        status = ADV_LIMIT
    out = ti.Vector.zero(ti.f64, ADV_SIZE)
    out[ADV_T] = t
    out[ADV_PREV_DT] = pdt
    out[ADV_STEPS] = ti.cast(k, ti.f64)
    out[ADV_DT_MIN] = dt_min
    out[ADV_DT_MAX] = dt_max
    out[ADV_STATUS] = ti.cast(status, ti.f64)
    for j in ti.static(range(8)):
        out[ADV_RED + j] = red[j]
    return out


@ti.kernel
def rigid(
    x: nd,
    v: nd,
    C: nd,
    prm: nd,
    vol0: nd,
    mat: nd,
    body: nd,
    pin: nd,
    b_m: nd,
    b_mx: nd,
    b_mv: nd,
    b_L: nd,
    b_I: nd,
    b_pin: nd,
    b_c: nd,
    b_V: nd,
    b_W: nd,
    geo: nd,
    n: ti.i32,
    nb: ti.i32,
    dt: ti.f32,
    has_pin: ti.i32,
):
    """The rigid projection alone (new rigid bodies after a material switch)."""
    _rigid_sums(
        x, v, prm, vol0, mat, body, pin, b_m, b_mx, b_mv, b_L, b_I, b_pin, b_c, b_V, b_W, C, geo, n, nb,
        has_pin, False,
    )  # fmt: skip
    _rigid_apply(x, v, C, mat, body, pin, b_c, b_V, b_W, b_mx, b_mv, geo, n, nb, dt, has_pin, False)


# ---------------------------------------------------------------------- contacts
# Two objects touch where a particle of one has a particle of the other in its cell or a
# neighbouring one (about two cells apart at most). Each cell keeps the highest object id of its
# particles and either the lowest (a scene of more than MASK_BODIES objects) or the set of all
# of them as a bit mask; a particle of object o touches the lowest and the highest object of each
# of its 27 cells (other than o itself). With the masks this is found per cell, not per
# particle: the objects of a cell touch the lowest and highest objects of its 27 cells (a
# cell holds about eight particles in a filled object). Only the cells where two objects' cell
# boxes, grown by one cell, overlap can hold a touch, so only those are filled and looked at (a
# cell anywhere else holds particles of at most one object, and none near another), and they are
# emptied again afterwards: the cell arrays stay empty between calls, and objects apart cost one
# pass over the particles. The result is the same as the test per particle over every cell.
#: Most objects (body slots) the per-cell test with bit masks takes (one i32 bit each).
MASK_BODIES = 32
#: Most steps one launch of `steps` takes (the length of its log of step times).
STEPS_LOG = 4096


@ti.func
def _near_two(c, b_clo: ti.template(), b_chi: ti.template(), nb):
    """Whether cell c lies in the grown cell boxes of at least two objects."""
    k = 0
    for b in range(nb):
        if k < 2:
            lo = b_clo[b] - 1
            hi = b_chi[b] + 1
            if lo[0] <= c[0] <= hi[0] and lo[1] <= c[1] <= hi[1] and lo[2] <= c[2] <= hi[2]:
                k += 1
    return k >= 2


@ti.func
def _near(c, b_clo: ti.template(), b_chi: ti.template(), nb, allow: ti.template(), masks: ti.template()):
    """Whether cell c lies in the grown cell boxes of two objects whose touch is looked for:
    with masks, a pair (a, b) with allow[a, b] or allow[b, a] 0 (every pair of other objects
    when nothing is allowed); else any two objects (_near_two)."""
    r = False
    if ti.static(masks):
        m = 0  # the objects whose grown box holds c
        for b in range(nb):
            lo = b_clo[b] - 1
            hi = b_chi[b] + 1
            if lo[0] <= c[0] <= hi[0] and lo[1] <= c[1] <= hi[1] and lo[2] <= c[2] <= hi[2]:
                m |= 1 << b
        if m & (m - 1):  # two or more
            for a in range(nb):
                if (m >> a) & 1:
                    for b in range(nb):
                        if b != a and (m >> b) & 1 and not (allow[a, b] and allow[b, a]):
                            r = True
    else:
        r = _near_two(c, b_clo, b_chi, nb)
    return r


@ti.func
def _looked_at(a, b, allow: ti.template(), masks: ti.template()):
    """Whether the pair's overlap is part of the test's cells (see _near)."""
    r = True
    if ti.static(masks):
        r = not (allow[a, b] and allow[b, a])
    return r


@ti.kernel
def contacts(
    x: nd,
    body: nd,
    cell_lo: nd,
    cell_hi: nd,
    touch: nd,
    b_ground: nd,
    b_clo: nd,
    b_chi: nd,
    b_touch: nd,
    allow: nd,
    geo: nd,
    n: ti.i32,
    nb: ti.i32,
    z_touch: ti.f32,
    one_thread: ti.template(),
    masks: ti.template(),
):
    """_contacts_body in one launch."""
    _contacts_body(
        x, body, cell_lo, cell_hi, touch, b_ground, b_clo, b_chi, b_touch, allow, geo, n, nb, z_touch,
        one_thread, masks,
    )  # fmt: skip


@ti.func
def _contacts_body(
    x: ti.template(),
    body: ti.template(),
    cell_lo: ti.template(),
    cell_hi: ti.template(),
    touch: ti.template(),
    b_ground: ti.template(),
    b_clo: ti.template(),
    b_chi: ti.template(),
    b_touch: ti.template(),
    allow: ti.template(),
    geo: ti.template(),
    n,
    nb,
    z_touch,
    one_thread: ti.template(),
    masks: ti.template(),
):
    """touch[a, b] = 1 where objects a and b touch (see above), b_ground[b] = 1 where object b
    has a particle below z_touch; b_clo, b_chi: each object's cell box, b_touch: each object's
    touches as a bit mask (scratch). allow (B, B): with masks, the pairs with allow[a, b] and
    allow[b, a] both 1 are not looked for (their cells are left out unless another pair needs
    them, and their touch may then be missed); all 0: every pair. masks: cell_lo holds bit masks
    (nb <= MASK_BODIES). cell_lo and cell_hi must be empty on entry (0 with masks, else BIG; -1)
    and are so again on return. one_thread: every loop over the particles on the launching
    thread."""
    if ti.static(one_thread):
        ti.loop_config(serialize=True)
    for a, b in ti.ndrange(nb, nb):
        touch[a, b] = 0
    if ti.static(one_thread):
        ti.loop_config(serialize=True)
    for b in range(nb):
        b_ground[b] = 0
        b_touch[b] = 0
        b_clo[b] = ti.Vector([BIG, BIG, BIG])
        b_chi[b] = ti.Vector([-BIG, -BIG, -BIG])
    origin = _origin(geo)
    inv_dx = geo[GEO_INV_DX]
    if ti.static(one_thread):
        ti.loop_config(serialize=True)
    for p in range(n):
        c = ti.cast((x[p] - origin) * inv_dx, ti.i32)
        o = body[p]
        for d in ti.static(range(3)):
            ti.atomic_min(b_clo[o][d], c[d])
            ti.atomic_max(b_chi[o][d], c[d])
        if x[p][2] < z_touch:
            b_ground[o] = 1
    if ti.static(one_thread):
        ti.loop_config(serialize=True)
    for p in range(n):
        c = ti.cast((x[p] - origin) * inv_dx, ti.i32)
        if _near(c, b_clo, b_chi, nb, allow, masks):
            o = body[p]
            if ti.static(masks):
                ti.atomic_or(cell_lo[c], 1 << o)
            else:
                ti.atomic_min(cell_lo[c], o)
            ti.atomic_max(cell_hi[c], o)
    if ti.static(masks):
        # per cell, over the overlaps of two grown boxes (a cell in several is seen again: the
        # same bits)
        ti.loop_config(serialize=True)
        for a in range(nb):
            for b in range(a + 1, nb):
                lo = ti.max(b_clo[a], b_clo[b]) - 1
                hi = ti.min(b_chi[a], b_chi[b]) + 1
                if not _looked_at(a, b, allow, masks):
                    hi = lo - 1  # (the loops below run over nothing)
                for i in range(lo[0], hi[0] + 1):
                    for j in range(lo[1], hi[1] + 1):
                        for k in range(lo[2], hi[2] + 1):
                            m = cell_lo[i, j, k]
                            if m != 0:
                                near = 0  # the lowest and highest object of each of the 27 cells
                                for di, dj, dk in ti.static(ti.ndrange((-1, 2), (-1, 2), (-1, 2))):
                                    hn = cell_hi[i + di, j + dj, k + dk]
                                    if hn >= 0:
                                        mn = cell_lo[i + di, j + dj, k + dk]
                                        near |= (mn & -mn) | (1 << hn)
                                for o in range(nb):
                                    if (m >> o) & 1:
                                        b_touch[o] |= near
        ti.loop_config(serialize=True)
        for a, b in ti.ndrange(nb, nb):
            if a != b and (b_touch[a] >> b) & 1:
                touch[a, b] = 1
    else:
        if ti.static(one_thread):
            ti.loop_config(serialize=True)
        for p in range(n):
            c = ti.cast((x[p] - origin) * inv_dx, ti.i32)
            if _near_two(c, b_clo, b_chi, nb):  # (no masks: every pair)
                o = body[p]
                for i, j, k in ti.static(ti.ndrange((-1, 2), (-1, 2), (-1, 2))):
                    nbc = c + ti.Vector([i, j, k])
                    lo = cell_lo[nbc]
                    hi = cell_hi[nbc]
                    if hi >= 0:
                        if lo != o:
                            touch[o, lo] = 1
                        if hi != o:
                            touch[o, hi] = 1
    # empty the filled cells again: each overlap of two grown boxes (none when objects are apart)
    empty_lo = BIG
    if ti.static(masks):
        empty_lo = 0
    ti.loop_config(serialize=True)
    for a in range(nb):
        for b in range(a + 1, nb):
            lo = ti.max(b_clo[a], b_clo[b]) - 1
            hi = ti.min(b_chi[a], b_chi[b]) + 1
            if not _looked_at(a, b, allow, masks):
                hi = lo - 1
            for i in range(lo[0], hi[0] + 1):
                for j in range(lo[1], hi[1] + 1):
                    for k in range(lo[2], hi[2] + 1):
                        cell_lo[i, j, k] = empty_lo
                        cell_hi[i, j, k] = -1


def step_values(first: int, has_impulse, nb_rigid: int, dt, g, box, has_accel, has_pin) -> dict:
    """The per-step scalar arguments of a one-step kernel (`step`, the liquid's `liquid_step`),
    keyed by argument slot from `first` on: has_imp, nb_rigid, dt, gravity, the box, has_accel,
    has_pin."""
    vals = [int(bool(has_impulse)), nb_rigid, dt, g[0], g[1], g[2], *box, has_accel, has_pin]
    return {first + i: v for i, v in enumerate(vals)}


def one_thread_mode(n: int, serial: bool) -> bool:
    """Whether a CPU solver of n particles runs its step on one thread: PHYSCHOREO_MPM_ONE_THREAD
    "1" always, "0" never, unset up to ONE_THREAD_MAX_PARTICLES. Only the CPU path (serial
    scatter) has the mode; the two differ by float rounding only (the compiled loops differ)."""
    env = os.environ.get("PHYSCHOREO_MPM_ONE_THREAD", "")
    if not serial:
        return False
    if env in ("0", "1"):
        return env == "1"
    return n <= ONE_THREAD_MAX_PARTICLES


class MPMSolver:
    """The ndarrays of one MPM scene and the calls of one step.

    n: particles. shape: grid nodes per axis. origin: (3,) world position of node (0,0,0), m.
    dx: cell size, m. materials: the material ids compiled. n_bodies: rigid body slots (objects).
    ground: the plane z = 0 is a floor. uniform_friction: None when friction differs per particle,
    else that one coefficient.
    """

    def __init__(
        self, n, shape, origin, dx, materials, n_bodies, ground, uniform_friction, serial_scatter=False
    ):
        self.n = int(n)
        self.serial_scatter = bool(serial_scatter)
        self.one_thread = one_thread_mode(self.n, self.serial_scatter)
        self.shape = tuple(int(s) for s in shape)
        self.origin = [float(o) for o in origin]
        self.dx = float(dx)
        self.materials = set(int(m) for m in materials)
        self.has_rigid = RIGID in self.materials
        self.n_bodies = max(1, int(n_bodies))
        self.ground = bool(ground)
        self.per_particle_friction = uniform_friction is None
        self.cfg = make_cfg(self.materials, self.ground, self.per_particle_friction)
        inv_dx = 1.0 / self.dx
        self.x_min = [self.origin[d] + PAD * self.dx for d in range(3)]
        self.x_max = [self.origin[d] + (self.shape[d] - 1 - PAD) * self.dx for d in range(3)]
        if self.ground:
            self.x_min[2] = max(self.x_min[2], 0.0)
        import numpy as np

        geo = np.zeros(GEO_SIZE, np.float32)
        geo[0:3] = self.origin
        geo[GEO_DX] = self.dx
        geo[GEO_INV_DX] = inv_dx
        geo[GEO_XMIN : GEO_XMIN + 3] = self.x_min
        geo[GEO_XMAX : GEO_XMAX + 3] = self.x_max
        geo[GEO_GROUND] = (0.0 - self.origin[2]) * inv_dx
        geo[GEO_MU] = 0.0 if uniform_friction is None else float(uniform_friction)
        f32, i32 = ti.f32, ti.i32
        N = self.n
        V3 = lambda: ti.Vector.ndarray(3, f32, N)  # noqa: E731
        M3 = lambda: ti.Matrix.ndarray(3, 3, f32, N)  # noqa: E731
        self.geo = ti.ndarray(f32, GEO_SIZE)
        self.geo.from_numpy(geo)
        # State
        self.x, self.v, self.C, self.F = V3(), V3(), M3(), M3()
        self.q = ti.ndarray(f32, N)
        self.rq = ti.Vector.ndarray(4, f32, N)  # elastic: rotation of F as a quaternion (w, x, y, z)
        # Model
        self.vol0 = ti.ndarray(f32, N)
        self.extra = ti.Vector.ndarray(4, f32, N)
        self.fric = ti.ndarray(f32, N)
        self.body = ti.ndarray(i32, N)
        # Control
        self.prm = V3()
        self.mat = ti.ndarray(i32, N)
        self.pin = ti.ndarray(i32, N)
        self.acc, self.imp = V3(), V3()
        if self.serial_scatter:
            self.A = M3()
            self.P4 = ti.Vector.ndarray(4, f32, N)
        self._dummy_m3 = ti.Matrix.ndarray(3, 3, f32, 1)  # A, P4 of the fused (GPU) P2G: unused
        self._dummy_v4 = ti.Vector.ndarray(4, f32, 1)
        self._launch: dict = {}  # cached launches: True/False (serial P2G), 'prm'
        self.liquid = None  # scenes with a liquid step through engine/mpm/liquid.py (issue 19)
        # Grid
        self.grid = ti.Vector.ndarray(4, f32, self.shape)
        self.gpin = ti.ndarray(i32, self.shape)
        self.gmu = ti.ndarray(f32, self.shape if self.per_particle_friction else (1, 1, 1))
        self.gblk = ti.ndarray(i32, block_shape(self.shape))  # blocks marked by this step's P2G
        self.cell_lo: ti.Ndarray | None = None  # contacts, allocated on first use
        self.cell_hi: ti.Ndarray | None = None
        nb = self.n_bodies
        self.b_m = ti.ndarray(f32, nb)
        self.b_mx, self.b_mv, self.b_L = (ti.Vector.ndarray(3, f32, nb) for _ in range(3))
        self.b_I = ti.Matrix.ndarray(3, 3, f32, nb)
        self.b_pin = ti.ndarray(i32, nb)
        self.b_c, self.b_V, self.b_W = (ti.Vector.ndarray(3, f32, nb) for _ in range(3))
        for a in (
            self.grid,
            self.gblk,
            self.gpin,
            self.gmu,
            self.b_m,
            self.b_mx,
            self.b_mv,
            self.b_L,
            self.b_I,
            self.b_pin,
        ):
            a.fill(0)

    # ------------------------------------------------------------------ calls
    def reduce_all(self):
        reduce_all(self.x, self.v, self.C, self.geo, self.n)

    def read_reductions(self):
        return read_reductions()

    def _step_args(self, serial: bool) -> list:
        """The full argument list of the fused `step` kernel (scalars at rest values)."""
        A = self.A if serial else self._dummy_m3
        P4 = self.P4 if serial else self._dummy_v4
        cfg = self.cfg | (CFG_SERIAL if serial else 0)
        if serial and self.one_thread:
            cfg |= CFG_ONE_THREAD
        return [
            self.x, self.v, self.C, self.F, self.q, self.rq, self.vol0, self.extra, self.fric,
            self.prm, self.mat, self.pin, self.acc, self.imp, A, P4, self.grid, self.gpin, self.gmu,
            self.geo, self.body, self.b_m, self.b_mx, self.b_mv, self.b_L, self.b_I, self.b_pin,
            self.b_c, self.b_V, self.b_W, self.gblk,
            self.n, 0, 0, 0.0, 0.0, 0.0, 0.0, 0, 0, 0, 1, 1, 1, 0, 0, cfg,
        ]  # fmt: skip

    def _launcher(self):
        serial = bool(self.serial_scatter)
        la = self._launch.get(serial)
        if la is None:
            if serial and not hasattr(self, "A"):
                self.A = ti.Matrix.ndarray(3, 3, ti.f32, self.n)
                self.P4 = ti.Vector.ndarray(4, ti.f32, self.n)
            la = self._launch[serial] = CachedLaunch(step, self._step_args(serial))
        return la

    def step(self, dt, g, box, has_accel, has_pin, has_rigid, has_impulse=False):
        """One step, one launch; returns the reductions (lo xyz, hi xyz, max speed^2, bad)."""
        if self._liquid_step():  # two velocity fields: engine/mpm/liquid.py
            if self.liquid is None:
                from .liquid import LiquidStep

                self.liquid = LiquidStep(self)
            return self.liquid.step(dt, g, box, has_accel, has_pin, has_rigid, has_impulse)
        if self.can_advance():  # one step of the many-step kernel: one kernel compiled, not two
            r = self.advance(
                g, box, has_accel, has_pin, has_rigid, 0.0, 0.0, 0.0, -1.0, float(dt), 0.0, 0.0,
                1.0, 0.0, 1.5, 0.0, 0.0, 0.0, 1, has_impulse,
            )  # fmt: skip
            return r[ADV_RED : ADV_RED + 8]
        nb_rigid = self.n_bodies if (has_rigid and self.has_rigid) else 0
        return self._launcher().launch(step_values(32, has_impulse, nb_rigid, dt, g, box, has_accel, has_pin))

    def can_advance(self) -> bool:
        """Whether `advance` runs here: the one-thread CPU step (CFG_ONE_THREAD), not a liquid's."""
        return bool(self.one_thread and self.serial_scatter) and not self._liquid_step()

    def _liquid_step(self) -> bool:
        return FLUID in self.materials and len(self.materials) > 1

    def _steps_launcher(self):
        la = self._launch.get("steps")
        if la is None:
            import numpy as np

            if not hasattr(self, "A"):
                self.A = ti.Matrix.ndarray(3, 3, ti.f32, self.n)
                self.P4 = ti.Vector.ndarray(4, ti.f32, self.n)
            full = self._step_args(True)
            nb = self.n_bodies
            self._allow_pair = np.ones((nb, nb), np.int32)
            self._allow_ground = np.ones(nb, np.int32)
            self._log_t = np.zeros(STEPS_LOG, np.float64)
            self._log_dt = np.zeros(STEPS_LOG, np.float64)
            one = ti.ndarray(ti.i32, (1, 1, 1))  # the cell arrays until contacts are watched
            touch, ground = self._contact_outputs()
            c_lo, c_hi, c_touch = self._contact_scratch()
            self._steps_cells = False
            self._f64s = np.zeros(len(F64_NAMES), np.float64)
            vals = dict(
                n=self.n, has_imp=0, nb_rigid=0, gx=0.0, gy=0.0, gz=0.0, l0=0, l1=0, l2=0, h0=1, h1=1,
                h2=1, has_accel=0, has_pin=0, f64s=self._f64s, max_steps=1, watch=0,
                ground_on=0, z_touch=0.0, allow_pair=self._allow_pair, allow_ground=self._allow_ground,
                log_t=self._log_t, log_dt=self._log_dt, cell_lo=one, cell_hi=one,
                touch=touch, c_ground=ground, c_lo=c_lo, c_hi=c_hi, c_touch=c_touch, nb_obj=nb,
                cfg=full[-1], masks=self._mask_mode(),
            )  # fmt: skip
            names = [a.name for a in steps._primal.arguments]
            self._steps_pos = {k: i for i, k in enumerate(names)}
            args = full[:31] + [vals[k] for k in names[31:]]
            la = self._launch["steps"] = CachedLaunch(steps, args)
        return la

    def _mask_mode(self) -> bool:
        """Whether the contact test keeps bit masks of the objects per cell (decided once)."""
        if not hasattr(self, "_masks"):
            self._masks = self.n_bodies <= MASK_BODIES
        return self._masks

    def _contact_outputs(self):
        """(touch (B, B), ground (B,)) int32 numpy arrays the contact tests write."""
        if not hasattr(self, "_touch_np"):
            import numpy as np

            nb = self.n_bodies
            self._touch_np = np.zeros((nb, nb), np.int32)
            self._ground_np = np.zeros(nb, np.int32)
        return self._touch_np, self._ground_np

    def _contact_scratch(self):
        """Per object: cell box low and high corners, touches as a bit mask (Taichi arrays)."""
        if not hasattr(self, "_cbox_lo"):
            nb = self.n_bodies
            self._cbox_lo = ti.Vector.ndarray(3, ti.i32, nb)
            self._cbox_hi = ti.Vector.ndarray(3, ti.i32, nb)
            self._ctouch = ti.ndarray(ti.i32, nb)
        return self._cbox_lo, self._cbox_hi, self._ctouch

    def _contact_cells(self):
        """The cell arrays of the contact test (allocated on first use, then always empty)."""
        if self.cell_lo is None:
            self.cell_lo = ti.ndarray(ti.i32, self.shape)
            self.cell_hi = ti.ndarray(ti.i32, self.shape)
            self.cell_lo.fill(0 if self._mask_mode() else BIG)
            self.cell_hi.fill(-1)
        return self.cell_lo, self.cell_hi

    def advance(
        self, g, box, has_accel, has_pin, has_rigid, v2, t0, t_next, prev_dt, fixed_dt, cfl_dx,
        c_speed, dt_cap, dt_floor, growth, split_eps, speed_eps, end_tol, max_steps, has_impulse=False,
        t_limit=1e300, time_tol=0.0, watch=None, z_touch=0.0, ground_on=True,
    ):  # fmt: skip
        """Steps of the `steps` kernel (only where can_advance()): returns its ADV_* vector.
        watch: None, or (allow_pair (B, B), allow_ground (B,)) to stop at a contact not allowed.
        The steps' start times and dts are in log_t, log_dt (at most STEPS_LOG a call)."""
        l0, l1, l2, h0, h1, h2 = box
        nb_rigid = self.n_bodies if (has_rigid and self.has_rigid) else 0
        la = self._steps_launcher()
        vals = dict(
            has_imp=int(bool(has_impulse)), nb_rigid=nb_rigid, gx=g[0], gy=g[1], gz=g[2], l0=l0, l1=l1,
            l2=l2, h0=h0, h1=h1, h2=h2, has_accel=has_accel, has_pin=has_pin,
            max_steps=min(int(max_steps), STEPS_LOG), watch=int(watch is not None),
            ground_on=int(bool(ground_on)), z_touch=float(z_touch),
        )  # fmt: skip
        f = self._f64s  # the float64 values, in place (the launch holds the array's address)
        f[:] = (
            v2, t0, t_next, prev_dt, fixed_dt, cfl_dx, c_speed, dt_cap, dt_floor, growth, split_eps,
            speed_eps, end_tol, t_limit, time_tol,
        )  # fmt: skip
        if watch is not None:
            self._allow_pair[...] = watch[0]
            self._allow_ground[...] = watch[1]
            if not self._steps_cells:
                vals["cell_lo"], vals["cell_hi"] = self._contact_cells()
                self._steps_cells = True
        pos = self._steps_pos
        return la.launch({pos[k]: v for k, v in vals.items()})

    def step_log(self, k: int):
        """Start times and dts of the last advance()'s k steps (float64 copies)."""
        return self._log_t[:k].copy(), self._log_dt[:k].copy()

    def set_prm(self, E, nu, rho) -> None:
        """Upload E, nu, rho ((N,) float32, C-contiguous) as the per-particle values."""
        la = self._launch.get("prm")
        if la is None:
            la = self._launch["prm"] = CachedLaunch(
                upload_prm, [E, nu, rho, self.prm, self.n, bool(self.one_thread)]
            )
        la.launch({0: E, 1: nu, 2: rho})

    def substep(self, dt, g, box, has_accel, has_pin, has_rigid):
        """Same as step() (the older name)."""
        return self.step(dt, g, box, has_accel, has_pin, has_rigid)

    def rigid(self, dt, has_pin):
        rigid(
            self.x, self.v, self.C, self.prm, self.vol0, self.mat, self.body, self.pin, self.b_m,
            self.b_mx, self.b_mv, self.b_L, self.b_I, self.b_pin, self.b_c, self.b_V, self.b_W,
            self.geo, self.n, self.n_bodies, dt, has_pin,
        )  # fmt: skip

    def contacts(self, z_touch):
        """Contacts at the current positions, one cached launch that writes straight into two
        numpy arrays: returns (touch (B, B) int32, ground (B,) int32), reused by the next call."""
        la = self._launch.get("contacts")
        if la is None:
            import numpy as np

            nb = self.n_bodies
            cell_lo, cell_hi = self._contact_cells()
            touch, ground = self._contact_outputs()
            c_lo, c_hi, c_touch = self._contact_scratch()
            self._allow_none = np.zeros((nb, nb), np.int32)  # every pair looked for
            args = [self.x, self.body, cell_lo, cell_hi, touch, ground, c_lo, c_hi, c_touch]
            args += [self._allow_none, self.geo, self.n, nb, 0.0, bool(self.one_thread), self._mask_mode()]
            la = self._launch["contacts"] = CachedLaunch(contacts, args)
        la.launch({13: float(z_touch)})
        return self._touch_np, self._ground_np

    def destroy(self):
        """Drop the arrays (memory is returned when they are collected)."""
        self._launch = {}
        for k in list(self.__dict__):
            if isinstance(self.__dict__[k], ti.Ndarray):
                self.__dict__[k] = None
