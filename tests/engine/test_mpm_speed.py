"""Throughput of MPMSimulation against a minimal single-material MLS-MPM kernel (same particles,
same grid, same process). Marked `benchmark` (off by default):

    .venv/bin/python -m pytest -q -m benchmark tests/engine/test_mpm_speed.py -s

The minimal kernel: 3D MLS-MPM, quadratic B-splines, APIC, fixed-corotated elastic stress fused
into P2G, gravity and box walls on a dense grid, no control, no reductions.
"""

import os
import time

import numpy as np
import pytest

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")


def make_minimal(n: int, grid: int, x0: np.ndarray, E: float, nu: float, rho: float, vol: float):
    import taichi as ti

    dx = 1.0 / grid
    inv_dx = float(grid)
    mu0 = E / (2 * (1 + nu))
    la0 = E * nu / ((1 + nu) * (1 - 2 * nu))
    mass = rho * vol
    x = ti.Vector.field(3, ti.f32, n)
    v = ti.Vector.field(3, ti.f32, n)
    C = ti.Matrix.field(3, 3, ti.f32, n)
    F = ti.Matrix.field(3, 3, ti.f32, n)
    gv = ti.Vector.field(3, ti.f32, (grid, grid, grid))
    gm = ti.field(ti.f32, (grid, grid, grid))

    @ti.kernel
    def substep(dt: ti.f32):
        for I in ti.grouped(gm):
            gv[I] = ti.Vector.zero(ti.f32, 3)
            gm[I] = 0.0
        for p in x:
            Xp = x[p] * inv_dx
            base = ti.cast(Xp - 0.5, ti.i32)
            fx = Xp - base
            w = [0.5 * (1.5 - fx) ** 2, 0.75 - (fx - 1) ** 2, 0.5 * (fx - 0.5) ** 2]
            F[p] = (ti.Matrix.identity(ti.f32, 3) + dt * C[p]) @ F[p]
            U, sig, V = ti.svd(F[p])
            R = U @ V.transpose()
            J = sig[0, 0] * sig[1, 1] * sig[2, 2]
            tau = 2 * mu0 * (F[p] - R) @ F[p].transpose() + ti.Matrix.identity(ti.f32, 3) * la0 * J * (J - 1)
            affine = (-dt * vol * 4 * inv_dx * inv_dx) * tau + mass * C[p]
            for i, j, k in ti.static(ti.ndrange(3, 3, 3)):
                off = ti.Vector([i, j, k])
                dpos = (off - fx) * dx
                weight = w[i][0] * w[j][1] * w[k][2]
                gv[base + off] += weight * (mass * v[p] + affine @ dpos)
                gm[base + off] += weight * mass
        for I in ti.grouped(gm):
            if gm[I] > 0:
                gv[I] = gv[I] / gm[I] + dt * ti.Vector([0.0, 0.0, -9.81])
                for d in ti.static(range(3)):
                    if I[d] < 3 and gv[I][d] < 0:
                        gv[I][d] = 0
                    if I[d] > grid - 3 and gv[I][d] > 0:
                        gv[I][d] = 0
        for p in x:
            Xp = x[p] * inv_dx
            base = ti.cast(Xp - 0.5, ti.i32)
            fx = Xp - base
            w = [0.5 * (1.5 - fx) ** 2, 0.75 - (fx - 1) ** 2, 0.5 * (fx - 0.5) ** 2]
            nv = ti.Vector.zero(ti.f32, 3)
            nC = ti.Matrix.zero(ti.f32, 3, 3)
            for i, j, k in ti.static(ti.ndrange(3, 3, 3)):
                off = ti.Vector([i, j, k])
                dpos = off - fx
                weight = w[i][0] * w[j][1] * w[k][2]
                g = gv[base + off]
                nv += weight * g
                nC += 4 * inv_dx * weight * g.outer_product(dpos)
            v[p] = nv
            C[p] = nC
            x[p] += dt * nv

    x.from_numpy(x0)
    v.fill(0)
    C.fill(0)
    F.from_numpy(np.tile(np.eye(3, dtype=np.float32), (n, 1, 1)))
    return substep


def measure(n_target: int = 50_000, grid: int = 64, steps: int = 20, rounds: int = 3):
    """Particle-substeps/s of the minimal kernel and of MPMSimulation (elastic block on a unit-cube
    domain, grid^3 cells). Returns a dict."""
    from engine.control import StaticController
    from engine.mpm import MPMSimulation
    from engine.mpm.boxes import make_scene
    from engine.runtime import init_taichi
    from engine.scene import SimConfig

    init_taichi("auto")
    side = (n_target ** (1 / 3)) / (2 * grid)  # 2 particles per cell per axis
    sp = 1.0 / (2 * grid)
    lo = np.array([0.5 - side / 2, 0.5 - side / 2, 0.2])
    boxes = [dict(name="b", lo=tuple(lo), hi=tuple(lo + side), E=1e5, nu=0.3, rho=1000)]
    # domain chosen so that MPMSimulation's grid is grid^3 cells over the unit cube
    p, f, sc = make_scene(boxes, sp, SimConfig(grid=grid, domain=((0, 0, 0), (1, 1, 1))))
    n = p.n
    dt = 2e-4
    mini = make_minimal(n, grid + 1, p.x, 1e5, 0.3, 1000.0, float(p.volume[0]))
    sim = MPMSimulation(p, f, sc)
    c = StaticController(p, f, sc).control(0.0, dt)
    import taichi as ti

    def run_min():
        for _ in range(steps):
            mini(dt)
        ti.sync()

    def run_sim():
        for _ in range(steps):
            sim.max_dt(c)
            sim.step(c, dt)
        ti.sync()

    mini(dt)
    sim.step(c, dt)
    # interleaved rounds, best of each: the machine is shared, single timings are noisy
    t_min = t_sim = float("inf")
    for _ in range(rounds):
        t0 = time.perf_counter()
        run_min()
        t_min = min(t_min, time.perf_counter() - t0)
        t0 = time.perf_counter()
        run_sim()
        t_sim = min(t_sim, time.perf_counter() - t0)
    return {
        "particles": n,
        "grid": grid,
        "minimal_pss": n * steps / t_min,
        "sim_pss": n * steps / t_sim,
        "ratio": t_min / t_sim,
    }


@pytest.mark.benchmark
def test_speed_ratio():
    r = measure()
    print(r)
    assert r["ratio"] > 0.5
