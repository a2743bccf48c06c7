"""A minimal single-material MLS-MPM kernel, the yardstick of `bench speed`.

3D MLS-MPM (Hu et al. 2018) with quadratic B-splines and APIC transfers, fixed-corotated
elasticity with one E, nu, rho for every particle, gravity, slip walls on the grid border and a
sticky-free floor (no outward normal velocity at the border nodes). Nothing else: no per-particle
parameters, no active-box bookkeeping, no reductions, no materials switch. It takes the same
particles, grid (shape, origin, dx) and dt as the solver under test.
"""

import os

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
import numpy as np  # noqa: E402
import taichi as ti  # noqa: E402

#: Border nodes on each side where the walls act (as in the solver: a particle's stencil never
#: leaves the grid).
BOUND = 3


@ti.data_oriented
class ReferenceMPM:
    """x0: (N, 3) float32 m; vol: rest volume per particle m^3; shape: grid nodes per axis;
    origin: (3,) m of node (0, 0, 0); dx: m; E (Pa), nu, rho (kg/m^3); gravity (3,) m/s^2."""

    def __init__(
        self,
        x0: np.ndarray,
        vol: float,
        shape,
        origin,
        dx: float,
        E: float,
        nu: float,
        rho: float,
        gravity=(0.0, 0.0, -9.81),
    ):
        n = int(x0.shape[0])
        self.n = n
        self.shape = tuple(int(s) for s in shape)
        self.dx = float(dx)
        self.inv_dx = 1.0 / self.dx
        self.origin = [float(o) for o in origin]
        self.vol = float(vol)
        self.mass = float(vol * rho)
        self.mu = float(E / (2 * (1 + nu)))
        self.la = float(E * nu / ((1 + nu) * (1 - 2 * nu)))
        self.g = [float(v) for v in gravity]
        self.x_lo = [self.origin[d] + BOUND * self.dx for d in range(3)]
        self.x_hi = [self.origin[d] + (self.shape[d] - 1 - BOUND) * self.dx for d in range(3)]
        self.x = ti.Vector.field(3, ti.f32, shape=n)
        self.v = ti.Vector.field(3, ti.f32, shape=n)
        self.C = ti.Matrix.field(3, 3, ti.f32, shape=n)
        self.F = ti.Matrix.field(3, 3, ti.f32, shape=n)
        # momentum (then velocity) xyz and mass w of a node together: one cache line per node
        self.grid = ti.Vector.field(4, ti.f32, shape=self.shape)
        self.x.from_numpy(np.ascontiguousarray(x0, dtype=np.float32))
        self.v.fill(0.0)
        self.C.fill(0.0)
        self.F.from_numpy(np.tile(np.eye(3, dtype=np.float32), (n, 1, 1)))

    @ti.kernel
    def clear(self):
        for I in ti.grouped(self.grid):
            self.grid[I] = ti.Vector.zero(ti.f32, 4)

    @ti.kernel
    def p2g(self, dt: ti.f32):
        inv_dx = self.inv_dx
        origin = ti.Vector(self.origin)
        for p in range(self.n):
            Xp = (self.x[p] - origin) * inv_dx
            base = ti.cast(Xp - 0.5, ti.i32)
            fx = Xp - ti.cast(base, ti.f32)
            w = [0.5 * (1.5 - fx) ** 2, 0.75 - (fx - 1.0) ** 2, 0.5 * (fx - 0.5) ** 2]
            F = (ti.Matrix.identity(ti.f32, 3) + dt * self.C[p]) @ self.F[p]
            self.F[p] = F
            U, sig, V = ti.svd(F)
            J = sig[0, 0] * sig[1, 1] * sig[2, 2]
            R = U @ V.transpose()
            tau = 2.0 * self.mu * (F - R) @ F.transpose() + ti.Matrix.identity(ti.f32, 3) * (
                self.la * J * (J - 1.0)
            )
            affine = (-dt * self.vol * 4.0 * inv_dx * inv_dx) * tau + self.mass * self.C[p]
            mv = self.mass * self.v[p]
            for i, j, k in ti.static(ti.ndrange(3, 3, 3)):
                offset = ti.Vector([i, j, k])
                dpos = (ti.cast(offset, ti.f32) - fx) * self.dx
                weight = w[i][0] * w[j][1] * w[k][2]
                mom = weight * (mv + affine @ dpos)
                self.grid[base + offset] += ti.Vector([mom[0], mom[1], mom[2], weight * self.mass])

    @ti.kernel
    def grid_op(self, dt: ti.f32):
        g = ti.Vector(self.g)
        for I in ti.grouped(self.grid):
            node = self.grid[I]
            m = node[3]
            if m > 0:
                v = ti.Vector([node[0], node[1], node[2]]) / m + dt * g
                for d in ti.static(range(3)):
                    if I[d] < BOUND and v[d] < 0:
                        v[d] = 0.0
                    if I[d] > ti.static(self.shape[d] - 1 - BOUND) and v[d] > 0:
                        v[d] = 0.0
                self.grid[I] = ti.Vector([v[0], v[1], v[2], m])

    @ti.kernel
    def g2p(self, dt: ti.f32):
        inv_dx = self.inv_dx
        origin = ti.Vector(self.origin)
        for p in range(self.n):
            Xp = (self.x[p] - origin) * inv_dx
            base = ti.cast(Xp - 0.5, ti.i32)
            fx = Xp - ti.cast(base, ti.f32)
            w = [0.5 * (1.5 - fx) ** 2, 0.75 - (fx - 1.0) ** 2, 0.5 * (fx - 0.5) ** 2]
            new_v = ti.Vector.zero(ti.f32, 3)
            new_C = ti.Matrix.zero(ti.f32, 3, 3)
            for i, j, k in ti.static(ti.ndrange(3, 3, 3)):
                dpos = ti.Vector([i, j, k]).cast(ti.f32) - fx
                weight = w[i][0] * w[j][1] * w[k][2]
                node = self.grid[base + ti.Vector([i, j, k])]
                gv = ti.Vector([node[0], node[1], node[2]])
                new_v += weight * gv
                new_C += 4.0 * inv_dx * weight * gv.outer_product(dpos)
            self.v[p] = new_v
            self.C[p] = new_C
            # keep the stencil on the grid (the walls stop motion first; this is only a guard)
            self.x[p] = ti.min(ti.max(self.x[p] + dt * new_v, ti.Vector(self.x_lo)), ti.Vector(self.x_hi))

    def step(self, dt: float) -> None:
        self.clear()
        self.p2g(dt)
        self.grid_op(dt)
        self.g2p(dt)

    def positions(self) -> np.ndarray:
        return self.x.to_numpy()
