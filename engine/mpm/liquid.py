# mypy: ignore-errors
# (Taichi kernel signatures, ti.template() and ndarrays, are not Python type annotations.)
"""The MPM step of scenes with a liquid: two velocity fields on one grid, contact between them,
and the liquid's J-bar.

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
3. G2P from each particle's own field; rigid bodies projected as in the solver;
4. J-bar (optional, off by default: see JBAR_DEFAULT): the volumetric rate tr C of each liquid
   particle, which the next step turns into its J, is replaced by its grid average over the
   liquid particles (volume-weighted, so the total volume rate is kept): one incompressibility
   constraint a node instead of eight a cell, no locking. It acts through F (the next
   F <- (I + dt C) F gives J (I + dt C_bar), with this step's dt); C and the APIC transfer are
   unchanged.

The solver's per-particle functions (``solver._constitutive``, ``solver._scatter``,
``solver._grid_update``, the rigid projection) do the physics of each field unchanged.
"""

import os

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
import taichi as ti  # noqa: E402

from ..materials import FLUID, RIGID  # noqa: E402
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
CFG_SERIAL = S.CFG_SERIAL if hasattr(S, "CFG_SERIAL") else 1 << 9


@ti.func
def _weights(xp, origin, inv_dx):
    Xp = (xp - origin) * inv_dx
    base = ti.cast(Xp - 0.5, ti.i32)
    fx = Xp - ti.cast(base, ti.f32)
    w = [0.5 * (1.5 - fx) ** 2, 0.75 - (fx - 1.0) ** 2, 0.5 * (fx - 0.5) ** 2]
    return base, fx, w


@ti.func
def _mass_diff(grid: ti.template(), grid_f: ti.template(), I, lo, hi):
    """m_liquid - m_solid at node I, 0 outside the active box [lo, hi) (stale there). I is first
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
def _contact(
    grid: ti.template(),
    grid_f: ti.template(),
    gvisc: ti.template(),
    l0,
    l1,
    l2,
    h0,
    h1,
    h2,
    dx,
    dt,
    cfg: ti.template(),
):
    """Contact of the two fields on the momenta (see the module docstring, 2)."""
    lo = ti.Vector([l0, l1, l2])
    hi = ti.Vector([h0, h1, h2])
    for i, j, k in ti.ndrange((l0, h0), (l1, h1), (l2, h2)):
        I = ti.Vector([i, j, k])
        ns = grid[I]
        nf = grid_f[I]
        ms = ns[3]
        mf = nf[3]
        if ms > 0.0 and mf > 0.0:
            g = ti.Vector([0.0, 0.0, 0.0])
            for d in ti.static(range(3)):
                e = ti.Vector([1 if c == d else 0 for c in range(3)])
                g[d] = _mass_diff(grid, grid_f, I + e, lo, hi) - _mass_diff(grid, grid_f, I - e, lo, hi)
            gn = g.norm()
            if gn > 1e-6 * (ms + mf):
                nrm = g / gn
                vs = ti.Vector([ns[0], ns[1], ns[2]]) / ms
                vf = ti.Vector([nf[0], nf[1], nf[2]]) / mf
                dv = vf - vs
                vn = dv.dot(nrm)
                mr = ms * mf / (ms + mf)
                imp = ti.Vector([0.0, 0.0, 0.0])  # impulse on the liquid (the solid gets -imp)
                if vn < 0.0:
                    imp -= mr * vn * nrm
                mu = gvisc[I] / mf
                frac = ti.min(1.0, 2.0 * mu * dx * dt / mr)
                if ms > mf * INSIDE_RATIO:
                    frac = 1.0  # a node inside the solid: liquid there moves with it
                imp -= frac * mr * (dv - vn * nrm)
                grid_f[I] = ti.Vector([nf[0] + imp[0], nf[1] + imp[1], nf[2] + imp[2], mf])
                grid[I] = ti.Vector([ns[0] - imp[0], ns[1] - imp[1], ns[2] - imp[2], ms])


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
    """One step of a scene with a liquid (module docstring); returns the solver's reductions."""
    origin = S._origin(geo)
    dx = geo[S.GEO_DX]
    inv_dx = geo[S.GEO_INV_DX]
    ground_g = geo[S.GEO_GROUND]
    S._clear_grid(grid, gpin, gmu, l0, l1, l2, h0, h1, h2, has_pin, cfg)
    if ti.static(cfg & CFG_TWO_FIELD):
        for i, j, k in ti.ndrange((l0, h0), (l1, h1), (l2, h2)):
            grid_f[i, j, k] = ti.Vector([0.0, 0.0, 0.0, 0.0])
            gvisc[i, j, k] = 0.0
            if ti.static(cfg & S.CFG_PP_FRICTION):
                gmu_f[i, j, k] = 0.0
    # P2G: constitutive update in parallel, then the scatter, each particle to its own field
    for p in range(n):
        if has_imp:
            v[p] += imp[p]
        affine, mv, mass = S._constitutive(
            p, v, C, F, q, rq, vol0, extra, prm, mat, acc, inv_dx, dt, has_accel, cfg
        )
        A[p] = affine
        P4[p] = ti.Vector([mv[0], mv[1], mv[2], mass])
    if ti.static(cfg & CFG_SERIAL):
        ti.loop_config(serialize=True)
    for p in range(n):
        pv = P4[p]
        mv = ti.Vector([pv[0], pv[1], pv[2]])
        fl = False
        if ti.static(cfg & CFG_TWO_FIELD):
            fl = mat[p] == FLUID
        if fl:
            S._scatter(
                p, x[p], A[p], mv, pv[3], fric, pin, grid_f, gpin, gmu_f, origin, dx, inv_dx, ground_g,
                has_pin, cfg,
            )  # fmt: skip
            base, _fx, w = _weights(x[p], origin, inv_dx)
            mvisc = pv[3] * extra[p][EX_VISCOSITY]  # mass x viscosity
            for a, b, c in ti.static(ti.ndrange(3, 3, 3)):
                gvisc[base + ti.Vector([a, b, c])] += w[a][0] * w[b][1] * w[c][2] * mvisc
        else:
            S._scatter(
                p, x[p], A[p], mv, pv[3], fric, pin, grid, gpin, gmu, origin, dx, inv_dx, ground_g,
                has_pin, cfg,
            )  # fmt: skip
    if ti.static(cfg & CFG_TWO_FIELD):
        _contact(grid, grid_f, gvisc, l0, l1, l2, h0, h1, h2, dx, dt, cfg)
    S._grid_update(grid, gpin, gmu, geo, l0, l1, l2, h0, h1, h2, dt, gx, gy, gz, has_pin, cfg)
    if ti.static(cfg & CFG_TWO_FIELD):
        S._grid_update(grid_f, gpin, gmu_f, geo, l0, l1, l2, h0, h1, h2, dt, gx, gy, gz, has_pin, cfg)
    has_rigid = 0
    if nb_rigid > 0:
        has_rigid = 1
    # G2P, each particle from its own field
    for p in range(n):
        xp = x[p]
        base, fx, w = _weights(xp, origin, inv_dx)
        fl = False
        if ti.static(cfg & CFG_TWO_FIELD):
            fl = mat[p] == FLUID
        new_v = ti.Vector.zero(ti.f32, 3)
        new_C = ti.Matrix.zero(ti.f32, 3, 3)
        for a, b, c in ti.static(ti.ndrange(3, 3, 3)):
            offset = ti.Vector([a, b, c])
            dpos = ti.cast(offset, ti.f32) - fx
            weight = w[a][0] * w[b][1] * w[c][2]
            node = grid[base + offset]
            if ti.static(cfg & CFG_TWO_FIELD):
                if fl:
                    node = grid_f[base + offset]
            gv = ti.Vector([node[0], node[1], node[2]])
            new_v += weight * gv
            new_C += (4.0 * inv_dx * weight) * gv.outer_product(dpos)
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
                xp = S._clamp_x(xp + dt * new_v, geo)
                x[p] = xp
            S._reduce(xp, S._speed2(new_v, new_C, dx), origin, inv_dx)
    if ti.static(cfg & (1 << RIGID)):
        n_r = n * has_rigid
        S._rigid_sums(
            x, v, prm, vol0, mat, body, pin, b_m, b_mx, b_mv, b_L, b_I, b_pin, b_c, b_V, b_W, C, geo,
            n_r, nb_rigid, has_pin,
        )  # fmt: skip
        S._rigid_apply(x, v, C, mat, body, pin, b_c, b_V, b_W, geo, n_r, dt, has_pin)
    if ti.static(cfg & CFG_JBAR):
        # J-bar on the liquid grid (grid_f, or the solver's grid when there is no second field):
        # the volumetric rate tr C of each liquid particle (what the next step's F <- (I + dt C) F
        # turns into its J) is replaced by its grid average over the liquid particles, weighted
        # by their volume V0 J (sum_p V_p tr C_p kept), through F.
        gj = ti.static(grid_f if cfg & CFG_TWO_FIELD else grid)
        for i, j, k in ti.ndrange((l0, h0), (l1, h1), (l2, h2)):
            gj[i, j, k] = ti.Vector([0.0, 0.0, 0.0, 0.0])
        if ti.static(cfg & CFG_SERIAL):
            ti.loop_config(serialize=True)
        for p in range(n):
            if mat[p] == FLUID:
                base, _fx, w = _weights(x[p], origin, inv_dx)
                vj = vol0[p] * F[p].determinant()
                Cp = C[p]
                tr = Cp[0, 0] + Cp[1, 1] + Cp[2, 2]
                for a, b, c in ti.static(ti.ndrange(3, 3, 3)):
                    weight = w[a][0] * w[b][1] * w[c][2] * vj
                    gj[base + ti.Vector([a, b, c])] += ti.Vector([weight * tr, weight, 0.0, 0.0])
        for p in range(n):
            if mat[p] == FLUID:
                base, _fx, w = _weights(x[p], origin, inv_dx)
                s = 0.0
                ws = 0.0
                for a, b, c in ti.static(ti.ndrange(3, 3, 3)):
                    node = gj[base + ti.Vector([a, b, c])]
                    weight = w[a][0] * w[b][1] * w[c][2]
                    if node[1] > 0.0:
                        s += weight * node[0] / node[1]
                        ws += weight
                Cp = C[p]
                I3 = ti.Matrix.identity(ti.f32, 3)
                tr = Cp[0, 0] + Cp[1, 1] + Cp[2, 2]
                tr_bar = s / ti.max(ws, 1e-12)
                # the next step's F <- (I + dt C) F then gives J (I + dt C_bar) (with this step's
                # dt); C itself, and so the APIC transfer, is left as it is (changing its trace
                # changed the affine kinetic energy: a column at rest began to circulate)
                d_own = (I3 + dt * Cp).determinant()
                d_bar = (I3 + dt * (Cp + I3 * ((tr_bar - tr) / 3.0))).determinant()
                J = F[p].determinant()
                if d_own > 1e-6 and d_bar > 1e-6:
                    J = J * d_bar / d_own
                F[p] = I3 * ti.pow(ti.max(J, 1e-6), 1.0 / 3.0)
    return S._read_reductions()


#: J-bar is off by default: it removes the locking (a block of 0.8 x the water's density floats
#: at 0.77 of its height with it, 0.72 without, at 4 cells a block height) but a column of water
#: at rest then circulates (largest displacement 2.2 cm after 0.5 s at 8 cells across, 3.7 mm
#: without), so it stays an option (``LiquidStep(solver, jbar=True)``) until that is understood.
JBAR_DEFAULT = False


class LiquidStep:
    """The arrays of the liquid step for one MPMSolver, and its launch. ``two_field``: the scene
    has the liquid and another material (else only J-bar runs, on the solver's grid)."""

    def __init__(self, solver, two_field: bool | None = None, jbar: bool = JBAR_DEFAULT):
        s = solver
        self.s = s
        mats = set(s.materials)
        if two_field is None:
            two_field = FLUID in mats and len(mats - {FLUID}) > 0
        self.two_field = bool(two_field)
        self.jbar = bool(jbar)
        f32 = ti.f32
        shape = s.shape if self.two_field else (1, 1, 1)
        self.grid_f = ti.Vector.ndarray(4, f32, shape)
        self.gvisc = ti.ndarray(f32, shape)
        self.gmu_f = ti.ndarray(f32, shape if (self.two_field and s.per_particle_friction) else (1, 1, 1))
        for a in (self.grid_f, self.gvisc, self.gmu_f):
            a.fill(0)
        self.A = ti.Matrix.ndarray(3, 3, f32, s.n)
        self.P4 = ti.Vector.ndarray(4, f32, s.n)
        cfg = s.cfg | (CFG_SERIAL if s.serial_scatter else 0)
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
            s.b_pin, s.b_c, s.b_V, s.b_W, self.grid_f, self.gmu_f, self.gvisc,
            s.n, 0, 0, 0.0, 0.0, 0.0, 0.0, 0, 0, 0, 1, 1, 1, 0, 0, self.cfg,
        ]  # fmt: skip

    def step(self, dt, g, box, has_accel, has_pin, has_rigid, has_impulse=False):
        """One step, one launch; returns the reductions (lo xyz, hi xyz, max speed^2, bad)."""
        if self._launch is None:
            from ._launch import CachedLaunch

            self._launch = CachedLaunch(liquid_step, self._args())
        s = self.s
        l0, l1, l2, h0, h1, h2 = box
        nb_rigid = s.n_bodies if (has_rigid and s.has_rigid) else 0
        vals = {
            34: int(bool(has_impulse)), 35: nb_rigid, 36: dt, 37: g[0], 38: g[1], 39: g[2],
            40: l0, 41: l1, 42: l2, 43: h0, 44: h1, 45: h2, 46: has_accel, 47: has_pin,
        }  # fmt: skip
        return self._launch.launch(vals)
