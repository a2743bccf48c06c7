"""3D MLS-MPM kernels (Hu et al. 2018): quadratic B-splines, APIC transfers, float32.

One step (``MPMSimulation.step`` drives it):

1. clear the active grid box (the nodes the particles can touch, found at the end of last step);
2. P2G, fused with the constitutive update: F <- (I + dt C) F, per-material return mapping and
   Kirchhoff stress tau, then scatter m w_ip, w_ip (m v_p + (m C_p - dt V0 4/dx^2 tau) (x_i - x_p));
3. grid update on the active box: v_i = p_i / m_i + dt g, pinned nodes, ground plane with Coulomb
   friction, slip domain walls;
4. G2P: v_p = sum w v_i, C_p = 4/dx^2 sum w v_i (x_i - x_p)^T, x_p += dt v_p (clamped into the
   domain), with the reductions the host needs (active box, max speed, non-finite flag);
5. rigid bodies (only compiled when rigid is used): momentum projection per body.

Only the material models in ``materials`` are compiled (``ti.static``). Everything that the user
may change every step (E, nu, rho, material, pinned, accel) is a field, never a constant.
"""


import os

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
import numpy as np  # noqa: E402
import taichi as ti  # noqa: E402

from ..materials import ELASTIC, FLUID, METAL, PLASTIC, RIGID, SAND  # noqa: E402
from . import elastic, fluid, metal, plastic, sand  # noqa: E402
from .rigid import point_inertia, skew  # noqa: E402

#: Padding nodes on every side of the domain box (walls live there).
PAD = 2
#: Particles within this many cells above z = 0 scatter their friction to the grid.
FRICTION_BAND = 3.0
BIG = 1 << 29


@ti.data_oriented
class MPMSolver:
    """Fields and kernels of one MPM scene.

    n: particles. shape: grid nodes per axis. origin: (3,) world position of node (0,0,0), m.
    dx: cell size, m. materials: the material ids compiled. n_bodies: rigid body slots (objects).
    ground: the plane z = 0 is a floor. uniform_friction: None when friction differs per particle,
    else that one coefficient.
    """

    def __init__(
        self,
        n: int,
        shape: tuple[int, int, int],
        origin: np.ndarray,
        dx: float,
        materials: set[int],
        n_bodies: int,
        ground: bool,
        uniform_friction: float | None,
    ):
        self.n = int(n)
        self.shape = tuple(int(s) for s in shape)
        self.origin = [float(o) for o in origin]
        self.dx = float(dx)
        self.inv_dx = 1.0 / self.dx
        self.materials = set(int(m) for m in materials)
        self.single = len(self.materials) == 1
        self.has_elastic = ELASTIC in self.materials
        self.has_plastic = PLASTIC in self.materials
        self.has_metal = METAL in self.materials
        self.has_sand = SAND in self.materials
        self.has_fluid = FLUID in self.materials
        self.has_rigid = RIGID in self.materials
        self.needs_extra = self.has_plastic or self.has_metal or self.has_sand or self.has_fluid
        self.n_bodies = max(1, int(n_bodies))
        self.ground = bool(ground)
        self.uniform_friction = uniform_friction
        self.per_particle_friction = uniform_friction is None
        # Particle-safe range in grid coordinates (the domain box) and the ground in grid z.
        self.lo_g = float(PAD)
        self.hi_g = [float(s - 1 - PAD) for s in self.shape]
        self.ground_g = (0.0 - self.origin[2]) * self.inv_dx
        self.x_min = [self.origin[d] + PAD * self.dx for d in range(3)]
        self.x_max = [self.origin[d] + self.hi_g[d] * self.dx for d in range(3)]
        if self.ground:
            self.x_min[2] = max(self.x_min[2], 0.0)

        f32, i32 = ti.f32, ti.i32
        self.fb = ti.FieldsBuilder()
        # State
        self.x = ti.Vector.field(3, f32)  # (N,) vec3 m
        self.v = ti.Vector.field(3, f32)  # (N,) vec3 m/s
        self.C = ti.Matrix.field(3, 3, f32)  # (N,) APIC affine velocity 1/s
        self.F = ti.Matrix.field(3, 3, f32)  # (N,) deformation gradient
        self.q = ti.field(f32)  # (N,) plastic state: sand volume correction, metal alpha
        # Model (fixed per rollout)
        self.vol0 = ti.field(f32)  # (N,) m^3 rest volume
        self.extra = ti.Vector.field(4, f32)  # (N,) yield strain, hardening, DP alpha, viscosity Pa s
        self.fric = ti.field(f32)  # (N,) Coulomb coefficient
        self.body = ti.field(i32)  # (N,) rigid body slot (object index)
        # Control (may change every step)
        self.prm = ti.Vector.field(3, f32)  # (N,) E Pa, nu, rho kg/m^3
        self.mat = ti.field(i32)  # (N,) material id
        self.pin = ti.field(i32)  # (N,) 1 pinned
        self.acc = ti.Vector.field(3, f32)  # (N,) extra acceleration m/s^2
        self.imp = ti.Vector.field(3, f32)  # (N,) impulse m/s
        self.fb.dense(ti.i, self.n).place(
            self.x, self.v, self.C, self.F, self.q, self.vol0, self.extra, self.fric, self.body
        )
        self.fb.dense(ti.i, self.n).place(self.prm, self.mat, self.pin, self.acc, self.imp)
        # Grid: momentum (xyz) and mass (w) together, so one node is one cache line part.
        self.grid = ti.Vector.field(4, f32)
        self.grid_pin = ti.field(ti.i32)
        self.fb.dense(ti.ijk, self.shape).place(self.grid)
        self.fb.dense(ti.ijk, self.shape).place(self.grid_pin)
        if self.per_particle_friction:
            self.grid_mu = ti.field(f32)
            self.fb.dense(ti.ijk, self.shape).place(self.grid_mu)
        # Contacts (on demand): min / max object index per cell.
        self.cell_lo = ti.field(i32)
        self.cell_hi = ti.field(i32)
        self.fb.dense(ti.ijk, self.shape).place(self.cell_lo, self.cell_hi)
        # Rigid bodies
        nb = self.n_bodies
        self.b_m = ti.field(f32)
        self.b_mx = ti.Vector.field(3, f32)
        self.b_mv = ti.Vector.field(3, f32)
        self.b_L = ti.Vector.field(3, f32)
        self.b_I = ti.Matrix.field(3, 3, f32)
        self.b_pin = ti.field(i32)
        self.b_c = ti.Vector.field(3, f32)
        self.b_V = ti.Vector.field(3, f32)
        self.b_W = ti.Vector.field(3, f32)
        self.fb.dense(ti.i, nb).place(
            self.b_m, self.b_mx, self.b_mv, self.b_L, self.b_I, self.b_pin, self.b_c, self.b_V, self.b_W
        )
        self.touch = ti.field(i32)
        self.b_ground = ti.field(i32)
        self.fb.dense(ti.ij, (nb, nb)).place(self.touch)
        self.fb.dense(ti.i, nb).place(self.b_ground)
        # Reductions of G2P (0-D so that Taichi can reduce them thread-locally)
        self.r_lo = [ti.field(i32) for _ in range(3)]
        self.r_hi = [ti.field(i32) for _ in range(3)]
        self.r_v2 = ti.field(f32)
        self.r_bad = ti.field(i32)
        self.fb.place(*self.r_lo, *self.r_hi, self.r_v2, self.r_bad)
        self.tree = self.fb.finalize()

    def destroy(self) -> None:
        """Free the fields (the solver cannot be used afterwards)."""
        if self.tree is not None:
            self.tree.destroy()
            self.tree = None

    # ------------------------------------------------------------------ helpers
    @ti.func
    def _is(self, m, mid: ti.template()):
        """Material test; a constant True when only one model is compiled."""
        r = True
        if ti.static(not self.single):
            r = m == mid
        return r

    @ti.func
    def _reduce(self, xp, vp):
        """Active box (B-spline base cells), max speed squared and the non-finite flag."""
        Xp = (xp - ti.Vector(self.origin)) * self.inv_dx
        base = ti.cast(Xp - 0.5, ti.i32)
        for d in ti.static(range(3)):
            ti.atomic_min(self.r_lo[d][None], base[d])
            ti.atomic_max(self.r_hi[d][None], base[d])
        v2 = vp.dot(vp)
        if not (v2 < 1e30 and xp.dot(xp) < 1e30):
            self.r_bad[None] = 1
        else:
            ti.atomic_max(self.r_v2[None], v2)

    @ti.func
    def _clamp_x(self, xp):
        return ti.Vector(
            [
                ti.min(ti.max(xp[0], self.x_min[0]), self.x_max[0]),
                ti.min(ti.max(xp[1], self.x_min[1]), self.x_max[1]),
                ti.min(ti.max(xp[2], self.x_min[2]), self.x_max[2]),
            ]
        )

    # ------------------------------------------------------------------ kernels
    @ti.kernel
    def reduce_all(self):
        """Recompute the reductions from the current particles (after set_state / build)."""
        for p in self.x:
            self._reduce(self.x[p], self.v[p])

    @ti.kernel
    def read_reductions(self) -> ti.types.vector(8, ti.f32):
        """(lo xyz, hi xyz, max |v|^2, non-finite) and reset them for the next step."""
        out = ti.Vector(
            [
                ti.cast(self.r_lo[0][None], ti.f32),
                ti.cast(self.r_lo[1][None], ti.f32),
                ti.cast(self.r_lo[2][None], ti.f32),
                ti.cast(self.r_hi[0][None], ti.f32),
                ti.cast(self.r_hi[1][None], ti.f32),
                ti.cast(self.r_hi[2][None], ti.f32),
                self.r_v2[None],
                ti.cast(self.r_bad[None], ti.f32),
            ]
        )
        for d in ti.static(range(3)):
            self.r_lo[d][None] = BIG
            self.r_hi[d][None] = -BIG
        self.r_v2[None] = 0.0
        self.r_bad[None] = 0
        return out

    @ti.kernel
    def add_impulse(self):
        for p in self.v:
            self.v[p] += self.imp[p]

    @ti.kernel
    def clear_grid(self, l0: ti.i32, l1: ti.i32, l2: ti.i32, h0: ti.i32, h1: ti.i32, h2: ti.i32, has_pin: ti.i32):
        for I in ti.grouped(ti.ndrange((l0, h0), (l1, h1), (l2, h2))):
            self.grid[I] = ti.Vector([0.0, 0.0, 0.0, 0.0])
            if ti.static(self.per_particle_friction):
                self.grid_mu[I] = 0.0
            if has_pin:
                self.grid_pin[I] = 0

    @ti.kernel
    def p2g(self, dt: ti.f32, has_accel: ti.i32, has_pin: ti.i32):
        inv_dx = self.inv_dx
        dx = self.dx
        origin = ti.Vector(self.origin)
        I3 = ti.Matrix.identity(ti.f32, 3)
        for p in self.x:
            Xp = (self.x[p] - origin) * inv_dx
            base = ti.cast(Xp - 0.5, ti.i32)
            fx = Xp - ti.cast(base, ti.f32)
            w = [0.5 * (1.5 - fx) ** 2, 0.75 - (fx - 1.0) ** 2, 0.5 * (fx - 0.5) ** 2]
            prm = self.prm[p]
            E = prm[0]
            nu = prm[1]
            vol = self.vol0[p]
            mass = prm[2] * vol
            C = self.C[p]
            m = 0
            if ti.static(not self.single):
                m = self.mat[p]
            # --- constitutive update (F <- (I + dt C) F, return mapping, Kirchhoff stress)
            tau = ti.Matrix.zero(ti.f32, 3, 3)
            F = (I3 + dt * C) @ self.F[p]
            mu = E / (2.0 * (1.0 + nu))
            la = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
            if ti.static(self.has_elastic):
                if self._is(m, ELASTIC):
                    tau = elastic.kirchhoff(F, mu, la)
            if ti.static(self.has_plastic):
                if self._is(m, PLASTIC):
                    ex = self.extra[p]
                    F, tau, _dg = plastic.von_mises(F, mu, la, ex[0] * E)
            if ti.static(self.has_metal):
                if self._is(m, METAL):
                    ex = self.extra[p]
                    F, tau, self.q[p] = metal.hardening_von_mises(F, mu, la, E, ex[0] * E, ex[1], self.q[p])
            if ti.static(self.has_sand):
                if self._is(m, SAND):
                    F, tau, self.q[p] = sand.drucker_prager(F, mu, la, self.extra[p][2], self.q[p])
            if ti.static(self.has_fluid):
                if self._is(m, FLUID):
                    F, tau = fluid.weakly_compressible(F, C, E, nu, self.extra[p][3])
            if ti.static(self.has_rigid):
                if self._is(m, RIGID):
                    F = I3
            self.F[p] = F
            # --- P2G: APIC momentum + stress, MLS form (Hu et al. 2018, eq. 29)
            affine = (-dt * vol * 4.0 * inv_dx * inv_dx) * tau + mass * C
            vp = self.v[p]
            if has_accel:
                vp += dt * self.acc[p]
            mv = mass * vp
            for i, j, k in ti.static(ti.ndrange(3, 3, 3)):
                offset = ti.Vector([i, j, k])
                dpos = (ti.cast(offset, ti.f32) - fx) * dx
                weight = w[i][0] * w[j][1] * w[k][2]
                mom = weight * (mv + affine @ dpos)
                self.grid[base + offset] += ti.Vector([mom[0], mom[1], mom[2], weight * mass])
            if ti.static(self.per_particle_friction and self.ground):
                if Xp[2] - self.ground_g < FRICTION_BAND:
                    mf = mass * self.fric[p]
                    for i, j, k in ti.static(ti.ndrange(3, 3, 3)):
                        self.grid_mu[base + ti.Vector([i, j, k])] += w[i][0] * w[j][1] * w[k][2] * mf
            if has_pin:
                if self.pin[p]:
                    for i, j, k in ti.static(ti.ndrange(3, 3, 3)):
                        self.grid_pin[base + ti.Vector([i, j, k])] = 1

    @ti.kernel
    def grid_update(
        self,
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
        has_pin: ti.i32,
    ):
        g = ti.Vector([gx, gy, gz])
        for I in ti.grouped(ti.ndrange((l0, h0), (l1, h1), (l2, h2))):
            node = self.grid[I]
            m = node[3]
            if m > 0.0:
                v = ti.Vector([node[0], node[1], node[2]]) / m + dt * g
                if has_pin:
                    if self.grid_pin[I]:
                        v = ti.Vector([0.0, 0.0, 0.0])
                # Ground plane z = 0: no penetration, Coulomb friction |v_t| -= mu |v_n|.
                if ti.static(self.ground):
                    if ti.cast(I[2], ti.f32) <= self.ground_g + 1e-4 and v[2] < 0.0:
                        mu_f = 0.0
                        if ti.static(self.per_particle_friction):
                            mu_f = self.grid_mu[I] / m
                        else:
                            mu_f = ti.static(float(self.uniform_friction))
                        vn = -v[2]
                        vt = ti.sqrt(v[0] * v[0] + v[1] * v[1])
                        k = 0.0
                        if vt > mu_f * vn:
                            k = 1.0 - mu_f * vn / vt
                        v = ti.Vector([v[0] * k, v[1] * k, 0.0])
                # Domain walls: slip, no outward motion.
                for d in ti.static(range(3)):
                    if I[d] <= PAD and v[d] < 0.0:
                        v[d] = 0.0
                    if I[d] >= ti.static(self.shape[d] - 1 - PAD) and v[d] > 0.0:
                        v[d] = 0.0
                self.grid[I] = ti.Vector([v[0], v[1], v[2], m])

    @ti.kernel
    def g2p(self, dt: ti.f32, has_pin: ti.i32):
        inv_dx = self.inv_dx
        origin = ti.Vector(self.origin)
        for p in self.x:
            xp = self.x[p]
            Xp = (xp - origin) * inv_dx
            base = ti.cast(Xp - 0.5, ti.i32)
            fx = Xp - ti.cast(base, ti.f32)
            w = [0.5 * (1.5 - fx) ** 2, 0.75 - (fx - 1.0) ** 2, 0.5 * (fx - 0.5) ** 2]
            new_v = ti.Vector.zero(ti.f32, 3)
            new_C = ti.Matrix.zero(ti.f32, 3, 3)
            for i, j, k in ti.static(ti.ndrange(3, 3, 3)):
                offset = ti.Vector([i, j, k])
                dpos = ti.cast(offset, ti.f32) - fx
                weight = w[i][0] * w[j][1] * w[k][2]
                node = self.grid[base + offset]
                gv = ti.Vector([node[0], node[1], node[2]])
                new_v += weight * gv
                new_C += (4.0 * inv_dx * weight) * gv.outer_product(dpos)
            pinned = 0
            if has_pin:
                pinned = self.pin[p]
            if pinned:
                new_v = ti.Vector.zero(ti.f32, 3)
                new_C = ti.Matrix.zero(ti.f32, 3, 3)
            self.v[p] = new_v
            self.C[p] = new_C
            rigid = 0
            if ti.static(self.has_rigid):
                rigid = self.mat[p] == RIGID
            if not rigid:
                if not pinned:
                    xp = self._clamp_x(xp + dt * new_v)
                    self.x[p] = xp
                self._reduce(xp, new_v)

    # ------------------------------------------------------------------ rigid bodies
    @ti.kernel
    def rigid_sums(self, has_pin: ti.i32):
        for p in self.x:
            if self.mat[p] == RIGID:
                b = self.body[p]
                m = self.prm[p][2] * self.vol0[p]
                self.b_m[b] += m
                self.b_mx[b] += m * self.x[p]
                self.b_mv[b] += m * self.v[p]
                if has_pin:
                    if self.pin[p]:
                        self.b_pin[b] = 1
        for b in self.b_m:
            if self.b_m[b] > 0.0:
                self.b_c[b] = self.b_mx[b] / self.b_m[b]
        for p in self.x:
            if self.mat[p] == RIGID:
                b = self.body[p]
                m = self.prm[p][2] * self.vol0[p]
                r = self.x[p] - self.b_c[b]
                self.b_L[b] += m * r.cross(self.v[p])
                self.b_I[b] += point_inertia(m, r, self.vol0[p] ** (2.0 / 3.0))
        for b in self.b_m:
            V = ti.Vector.zero(ti.f32, 3)
            W = ti.Vector.zero(ti.f32, 3)
            if self.b_m[b] > 0.0 and self.b_pin[b] == 0:
                V = self.b_mv[b] / self.b_m[b]
                W = self.b_I[b].inverse() @ self.b_L[b]
            self.b_V[b] = V
            self.b_W[b] = W
            self.b_m[b] = 0.0
            self.b_mx[b] = ti.Vector.zero(ti.f32, 3)
            self.b_mv[b] = ti.Vector.zero(ti.f32, 3)
            self.b_L[b] = ti.Vector.zero(ti.f32, 3)
            self.b_I[b] = ti.Matrix.zero(ti.f32, 3, 3)
            self.b_pin[b] = 0

    @ti.kernel
    def rigid_apply(self, dt: ti.f32, has_pin: ti.i32):
        for p in self.x:
            if self.mat[p] == RIGID:
                b = self.body[p]
                r = self.x[p] - self.b_c[b]
                W = self.b_W[b]
                vp = self.b_V[b] + W.cross(r)
                self.v[p] = vp
                self.C[p] = skew(W)
                xp = self.x[p]
                pinned = 0
                if has_pin:
                    pinned = self.pin[p]
                if not pinned:
                    xp = self._clamp_x(xp + dt * vp)
                    self.x[p] = xp
                self._reduce(xp, vp)

    # ------------------------------------------------------------------ contacts
    @ti.kernel
    def contacts(self, l0: ti.i32, l1: ti.i32, l2: ti.i32, h0: ti.i32, h1: ti.i32, h2: ti.i32, z_touch: ti.f32):
        """Objects sharing a cell neighbourhood (within about two cells) touch; an object with a
        particle below z_touch touches the ground."""
        for I in ti.grouped(ti.ndrange((l0, h0), (l1, h1), (l2, h2))):
            self.cell_lo[I] = BIG
            self.cell_hi[I] = -1
        for a, b in self.touch:
            self.touch[a, b] = 0
        for b in self.b_ground:
            self.b_ground[b] = 0
        origin = ti.Vector(self.origin)
        for p in self.x:
            c = ti.cast((self.x[p] - origin) * self.inv_dx, ti.i32)
            o = self.body[p]
            ti.atomic_min(self.cell_lo[c], o)
            ti.atomic_max(self.cell_hi[c], o)
            if self.x[p][2] < z_touch:
                self.b_ground[o] = 1
        for p in self.x:
            c = ti.cast((self.x[p] - origin) * self.inv_dx, ti.i32)
            o = self.body[p]
            for i, j, k in ti.static(ti.ndrange((-1, 2), (-1, 2), (-1, 2))):
                nb = c + ti.Vector([i, j, k])
                lo = self.cell_lo[nb]
                hi = self.cell_hi[nb]
                if hi >= 0:
                    if lo != o:
                        self.touch[o, lo] = 1
                    if hi != o:
                        self.touch[o, hi] = 1
