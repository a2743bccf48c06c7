"""`physchoreo bench speed`: particle-substeps per second of our MPM solver against the minimal
reference kernel (app/bench/_reference.py) on the same particles, grid and dt, in the same
process; peak memory per particle; end-to-end time of the bundled demo.

Each particle count runs in a fresh worker process (``python -m app.bench.speed N``) so that its
peak resident memory (VmHWM) belongs to that size alone. In a worker: an elastic block of N
particles (2 per cell along each axis, cells of 1/64 m) in a box that fits it with 4 empty
cells on each side falls under gravity; both solvers are built and warmed up (kernels
compiled), then timed in interleaved rounds over the same steps with the same fixed dt.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

SIZES = (10_000, 50_000, 200_000)
QUICK_SIZES = (3_000,)
GRID = 64
QUICK_GRID = 32
DT = 1e-4
E, NU, RHO = 1e5, 0.3, 1000.0
#: Particle-steps timed per size (steps = this / N, at least 10).
WORK = 4e6
QUICK_WORK = 2e5
#: Empty cells around the block on each side.
MARGIN = 4
#: Interleaved timing rounds per solver.
ROUNDS = 4


def _vm(key: str) -> int:
    """VmRSS / VmHWM of this process in bytes (Linux), 0 elsewhere."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(key + ":"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def _field_bytes(sim, n: int) -> tuple[float | None, int | None]:
    """Bytes per particle of the solver's per-particle Taichi fields, and bytes of its other
    (grid, body) fields, counted from their shapes and dtypes."""
    try:
        import taichi as ti
        from taichi.lang._ndarray import Ndarray
        from taichi.lang.field import Field

        solver = getattr(sim, "solver", None)
        if solver is None:
            return None, None
        bits_of = {ti.f32: 4, ti.i32: 4, ti.i8: 1, ti.f64: 8, ti.i64: 8, ti.u8: 1, ti.i16: 2, ti.f16: 2}
        per_particle = 0
        other = 0
        for v in vars(solver).values():
            for f in v if isinstance(v, list) else [v]:
                if not isinstance(f, Field | Ndarray):
                    continue
                shape = tuple(f.shape)
                elems = int(np.prod(shape)) if shape else 1
                k = 1
                if hasattr(f, "n"):
                    k = int(f.n) * int(getattr(f, "m", 1) or 1)
                dt = getattr(f, "dtype", None)
                bits = bits_of.get(dt, 4)
                if shape == (n,):
                    per_particle += k * bits
                else:
                    other += elems * k * bits
        return float(per_particle), int(other)
    except Exception:  # noqa: BLE001 (a report detail, never a failure)
        return None, None


def block_layout(n: int, grid: int):
    """Boxes, SimConfig and spacing of an elastic block of about n particles (2 per cell along
    each axis, cell size 1/grid m) in a domain that fits it with MARGIN cells on every side, so
    that neither solver spends its time on empty grid nodes (the block barely moves in the
    timed steps)."""
    from ._cases import Box, sim_config

    dx = 1.0 / grid
    spacing = dx / 2
    k = round(n ** (1 / 3))
    side = k * spacing
    cells = math.ceil(side / dx) + 2 * MARGIN
    size = cells * dx
    lo = (MARGIN * dx,) * 3
    hi = (MARGIN * dx + side,) * 3
    cfg = sim_config(grid=cells, domain=((0.0, 0.0, 0.0), (size, size, size)), ground=True, c_max=None)
    return [Box("block", lo, hi, "elastic", E, NU, RHO)], cfg, spacing


def measure(n: int, grid: int, work: float) -> dict:
    """Time both solvers for one size, in this process."""
    from engine.control import StaticController
    from engine.runtime import init_taichi

    from ._cases import bench_arch, build
    from ._reference import ReferenceMPM

    backend = init_taichi(bench_arch())
    boxes, cfg, spacing = block_layout(n, grid)
    rss0 = _vm("VmHWM")
    cur0 = _vm("VmRSS")
    t0 = time.perf_counter()
    b = build(boxes, cfg, spacing)
    build_s = time.perf_counter() - t0
    sim = b.sim
    n = b.particles.n
    steps = max(10, int(work / n))
    ctrl = StaticController(b.particles, b.fields, b.scene)
    c = ctrl.control(0.0, DT)
    assert sim.max_dt(c) >= DT, "the fixed dt must satisfy the solver's CFL condition"
    for _ in range(3):
        sim.step(c, DT)
    sim.positions()
    hwm_ours = _vm("VmHWM")
    rss_ours = _vm("VmRSS")
    field_bytes, grid_bytes = _field_bytes(sim, n)

    lo = np.asarray(sim.domain[0]) if hasattr(sim, "domain") else np.zeros(3)
    shape = tuple(getattr(sim, "grid_shape", (grid + 5,) * 3))
    from engine.mpm.solver import PAD

    origin = lo - PAD * sim.dx
    ref = ReferenceMPM(
        b.particles.x, float(b.particles.volume[0]), shape, origin, sim.dx, E, NU, RHO, cfg.gravity
    )
    t0 = time.perf_counter()
    for _ in range(3):
        ref.step(DT)
    ref.positions()
    ref_compile_s = time.perf_counter() - t0
    import taichi as ti

    # Interleaved rounds (ours, reference, ours, ...) so that a change of machine load hits both;
    # the best round of each gives the throughput.
    per_round = max(3, steps // ROUNDS)
    steps = per_round * ROUNDS
    t_ours: list[float] = []
    t_ref: list[float] = []
    for _ in range(ROUNDS):
        t0 = time.perf_counter()
        for _ in range(per_round):
            sim.step(c, DT)
        sim.positions()
        t_ours.append(time.perf_counter() - t0)
        ti.sync()
        t0 = time.perf_counter()
        for _ in range(per_round):
            ref.step(DT)
        ti.sync()
        t_ref.append(time.perf_counter() - t0)
    ours_s, ref_s = min(t_ours), min(t_ref)
    x_ours = sim.positions()
    x_ref = ref.positions()
    # same motion: both started from rest and took the same steps; the blocks should agree closely
    diff = float(np.max(np.abs(x_ours - x_ref)))
    b.close()
    return {
        "particles": n,
        "grid": list(shape),
        "dx": sim.dx,
        "dt": DT,
        "steps": steps,
        "rounds": ROUNDS,
        "ours_round_s": t_ours,
        "reference_round_s": t_ref,
        "ours_throughput": n * per_round / ours_s,
        "reference_throughput": n * per_round / ref_s,
        "ratio_vs_reference": ref_s / ours_s,
        "ratio_median_rounds": float(np.median(t_ref) / np.median(t_ours)),
        "ours_compile_s": b.compile_s,
        "ours_build_s": build_s,
        "reference_compile_s": ref_compile_s,
        "peak_memory_bytes_per_particle": (hwm_ours - rss0) / n if hwm_ours and rss0 else None,
        "resident_growth_bytes_per_particle": (rss_ours - cur0) / n if rss_ours and cur0 else None,
        "field_bytes_per_particle": field_bytes,
        "grid_field_bytes": grid_bytes,
        "max_position_difference_m": diff,
        "backend": backend,
    }


def _worker(n: int, grid: int, work: float, timeout: float) -> dict:
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON", HF_HUB_OFFLINE="1")
    cmd = [sys.executable, "-m", "app.bench.speed", str(n), str(grid), str(work)]
    root = Path(__file__).resolve().parents[2]
    p = subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=timeout, env=env, cwd=root)
    for line in reversed(p.stdout.splitlines()):
        if line.startswith("{"):
            return json.loads(line)
    raise RuntimeError(f"speed worker for {n} particles failed (exit {p.returncode}): {p.stderr[-2000:]}")


def end_to_end(out: Path, timeout: float = 600) -> dict:
    """Bundled demo: predict + fill + simulate (app.pipeline.simulate) and export (tracking +
    depth video), in a fresh process; times from its report.json and export.json."""
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON", HF_HUB_OFFLINE="1")
    root = Path(__file__).resolve().parents[2]
    code = (
        "import json, sys, time\n"
        "t0 = time.perf_counter()\n"
        "from app.pipeline import simulate\n"
        "from app.export import export\n"
        "from app.cli import DEFAULT_SCENE\n"
        "out = sys.argv[1]\n"
        "rep = simulate(str(DEFAULT_SCENE), out_dir=out)\n"
        "t1 = time.perf_counter()\n"
        "ex = export(out, video=out + '/control.mp4')\n"
        "t2 = time.perf_counter()\n"
        "print(json.dumps({'simulate_s': t1 - t0, 'export_s': t2 - t1, 'total_s': t2 - t0,\n"
        "  'report': {k: rep.get(k) for k in ('wall_s','compile_s','sim_wall_s','predict_s',\n"
        "  'fill_s','build_s',\n"
        "  'steps','particles','frames','backend','diverged')}, 'export_wall_s': ex['wall_s']}))\n"
    )
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    p = subprocess.run(
        [sys.executable, "-c", code, str(out / "demo")],
        check=False,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        cwd=root,
    )
    wall = time.perf_counter() - t0
    for line in reversed(p.stdout.splitlines()):
        if line.startswith("{"):
            d = json.loads(line)
            d["process_wall_s"] = wall
            return d
    return {"error": (p.stderr or p.stdout)[-1500:], "returncode": p.returncode, "process_wall_s": wall}


def run_speed(quick: bool = False, out: Path | None = None, log=print, e2e: bool | None = None) -> dict:
    sizes = QUICK_SIZES if quick else SIZES
    grid = QUICK_GRID if quick else GRID
    work = QUICK_WORK if quick else WORK
    rows = []
    t_start = time.perf_counter()
    for n in sizes:
        if quick:
            row = measure(n, grid, work)  # in process: one Taichi start for the test
        else:
            row = _worker(n, grid, work, timeout=900)
        rows.append(row)
        mem = row["peak_memory_bytes_per_particle"]
        log(
            f"    fields {row.get('field_bytes_per_particle')} B/particle, resident growth "
            f"{row.get('resident_growth_bytes_per_particle')} B/particle"
        )
        log(
            f"  {row['particles']:7d} particles: ours {row['ours_throughput'] / 1e6:7.2f} M/s, reference "
            f"{row['reference_throughput'] / 1e6:7.2f} M/s, ratio {row['ratio_vs_reference']:.2f}, "
            f"peak {'-' if mem is None else f'{mem:.0f}'} B/particle, |x_ours - x_ref| "
            f"{row['max_position_difference_m']:.2e} m"
        )
    at50 = min(rows, key=lambda r: abs(math.log(r["particles"] / 50_000)))
    report = {
        "quick": quick,
        "rows": rows,
        "ratio_vs_reference": at50["ratio_vs_reference"],
        "ratio_at_particles": at50["particles"],
        "grid": grid,
        "dt": DT,
    }
    if e2e is None:
        e2e = not quick
    if e2e and out is not None:
        log("  end-to-end demo (simulate incl. predict + fill, then export) ...")
        report["end_to_end"] = end_to_end(Path(out))
        d = report["end_to_end"]
        if "total_s" in d:
            log(
                f"  end-to-end: {d['total_s']:.1f} s (simulate {d['simulate_s']:.1f} s, "
                f"export {d['export_s']:.1f} s)"
            )
        else:
            log(f"  end-to-end failed: {d.get('error', '')[-300:]}")
    report["total_s"] = time.perf_counter() - t_start
    return report


def table(report: dict) -> str:
    lines = [
        f"{'particles':>9s} {'ours M/s':>9s} {'ref M/s':>9s} {'ratio':>6s} {'B/particle':>10s} {'steps':>6s}"
    ]
    for r in report["rows"]:
        mem = r["peak_memory_bytes_per_particle"]
        lines.append(
            f"{r['particles']:9d} {r['ours_throughput'] / 1e6:9.2f} {r['reference_throughput'] / 1e6:9.2f} "
            f"{r['ratio_vs_reference']:6.2f} {'-' if mem is None else f'{mem:.0f}':>10s} {r['steps']:6d}"
        )
    lines.append(
        f"ratio_vs_reference at {report['ratio_at_particles']} particles: {report['ratio_vs_reference']:.2f}"
    )
    d = report.get("end_to_end")
    if d and "total_s" in d:
        rep = d.get("report", {})
        lines.append(
            f"end-to-end demo: {d['total_s']:.1f} s (simulate {d['simulate_s']:.1f} s of which compile "
            f"{rep.get('compile_s') or 0:.1f} s, predict {rep.get('predict_s') or 0:.1f} s; export "
            f"{d['export_s']:.1f} s; {rep.get('particles')} particles, {rep.get('steps')} steps)"
        )
    elif d:
        lines.append("end-to-end demo: failed (see speed.json)")
    return "\n".join(lines)


def plot(report: dict, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = report["rows"]
    n = [r["particles"] for r in rows]
    fig, ax = plt.subplots(figsize=(6.5, 4.5), dpi=120)
    ax.plot(n, [r["ours_throughput"] for r in rows], "o-", label="PhysChoreo MPM")
    ax.plot(n, [r["reference_throughput"] for r in rows], "s--", label="minimal MLS-MPM reference")
    ax.set_xscale("log")
    ax.set_xlabel("particles")
    ax.set_ylabel("particle-substeps per second")
    ax.set_title(f"Throughput, cells of 1/{report['grid']} m, dt {report['dt']:g} s", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


if __name__ == "__main__":  # worker: python -m app.bench.speed N GRID WORK
    os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
    n_, grid_, work_ = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
    print(json.dumps(measure(n_, grid_, work_)))
