"""`physchoreo bench speed`: particle-substeps per second of our MPM solver against the minimal
reference kernel (app/bench/_reference.py) on the same particles, grid and dt, in the same
process; peak memory per particle; time per step against particle count for the uniform block
and a mixed scene (elastic + sand + fluid + a rigid brick, a timeline smoothing E and rho), with
the fitted intercept as the host overhead per step; end-to-end time of the bundled demo; and
(not in --quick) a tiny `physchoreo sweep` on a local Ray instance with 1 and 2 workers:
variants per minute, their ratio, and the per-task overheads.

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

SIZES = (5_000, 10_000, 50_000, 200_000)
#: Particle counts of the time-per-step sweep (host overhead fit), per scene.
SCALING_SIZES = (1_000, 5_000, 10_000, 50_000, 200_000)
QUICK_SCALING_SIZES = (1_000, 4_000)
#: Particle-steps timed per size in the sweep (steps = this / N, at least SCALING_MIN_STEPS).
SCALING_WORK = 1.5e6
QUICK_SCALING_WORK = 1e5
SCALING_MIN_STEPS = 30
SCALING_ROUNDS = 3
#: The sweep's scenes.
SCALING_SCENES = ("block", "mixed")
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


def mixed_layout(n: int, grid: int):
    """Boxes, SimConfig and spacing of the mixed scene of about n particles: an elastic cube, a
    sand block, a water block and a rigid brick above the cube (n/4 particles each, 2 per cell
    along each axis, cells of 1/grid m) side by side on the ground, with the wave-speed bound
    (c_max 30 m/s, clamp) of the default scene."""
    from ._cases import Box, sim_config

    dx = 1.0 / grid
    spacing = dx / 2
    k = max(2, round((n / 4) ** (1 / 3)))
    side = k * spacing
    gap = 3 * dx
    x0 = MARGIN * dx
    boxes = []
    specs = [
        ("jelly", "elastic", 2e4, 0.3, 1000.0, 0.0),
        ("sand", "sand", 1e5, 0.3, 1600.0, 0.0),
        ("water", "fluid", 1e5, 0.3, 1000.0, 0.0),
    ]
    for i, (name, mat, E_, nu_, rho_, z0) in enumerate(specs):
        lo = (x0 + i * (side + gap), MARGIN * dx, z0)
        boxes.append(Box(name, lo, (lo[0] + side, lo[1] + side, z0 + side), mat, E_, nu_, rho_))
    lo = (x0, MARGIN * dx, side + 2 * dx)
    boxes.append(Box("brick", lo, (lo[0] + side, lo[1] + side, lo[2] + side), "rigid", 1e6, 0.3, 800.0))
    size_x = x0 + 3 * side + 2 * gap + MARGIN * dx
    size_y = side + 2 * MARGIN * dx
    size_z = 2 * side + 2 * dx + MARGIN * dx + 0.1
    cells = math.ceil(max(size_x, size_y, size_z) / dx)
    cfg = sim_config(
        grid=cells, domain=((0.0, 0.0, 0.0), (size_x, size_y, size_z)), ground=True, c_max=30.0, bound="clamp"
    )
    return boxes, cfg, spacing


def mixed_timeline():
    """Keyframes at t = 0 that keep the smoothing running for the whole timed window: the jelly's
    E towards 6e4 Pa (tau 0.5 s), the sand's density towards 1800 kg/m^3 (tau 0.3 s)."""
    from timeline.schema import Keyframe, Timeline

    return Timeline(
        keyframes=(
            Keyframe(index=0, line=None, t=0.0, target="jelly", E=6e4, tau=0.5),
            Keyframe(index=1, line=None, t=0.0, target="sand", rho=1800.0, tau=0.3),
        )
    )


class _LaunchCounter:
    """Counts Taichi kernel launches (plain calls and the solver's cached launches)."""

    def __init__(self):
        self.n = 0
        self._undo = []
        try:
            from taichi.lang.kernel_impl import Kernel

            orig = Kernel.launch_kernel

            def counted(k, *a, **kw):
                self.n += 1
                return orig(k, *a, **kw)

            Kernel.launch_kernel = counted
            self._undo.append((Kernel, "launch_kernel", orig))
        except Exception:  # noqa: BLE001 (a report detail)
            pass
        try:
            from engine.mpm._launch import CachedLaunch

            orig2 = CachedLaunch.launch

            def counted2(la, *a, **kw):
                if la.fast:
                    self.n += 1
                return orig2(la, *a, **kw)

            CachedLaunch.launch = counted2
            self._undo.append((CachedLaunch, "launch", orig2))
        except Exception:  # noqa: BLE001 (older engines have no cached launch)
            pass

    def close(self):
        for obj, name, fn in self._undo:
            setattr(obj, name, fn)


def _steps(sim, ctrl, k: int, t: float, label: str) -> float:
    """k steps from time t with the rollout's per-step calls (controller.begin_step, the CFL dt
    of the last control when the control depends on dt, control, sim.max_dt, control again when
    the CFL dt is shorter, sim.step, controller.commit, sim.finite), dt = min(CFL dt, 1.5 x the
    last dt, 1/240 s); returns the time reached."""
    from engine.rollout import TRIAL_MARGIN

    prev = None
    c = None
    depends_on_dt = getattr(ctrl, "control_depends_on_dt", None) or (lambda: False)
    for _ in range(k):
        ctrl.begin_step(t, sim)
        dt = 1.0 / 240.0 if prev is None else min(1.0 / 240.0, prev * 1.5)
        if c is not None and depends_on_dt():
            dt = min(dt, TRIAL_MARGIN * sim.max_dt(c))
        c = ctrl.control(t, dt)
        dt_cfl = sim.max_dt(c)
        if dt_cfl < dt:
            dt = dt_cfl
            c = ctrl.control(t, dt)
        sim.step(c, dt)
        ctrl.commit(t, dt)
        if not sim.finite():
            raise RuntimeError(f"{label} scene diverged in the speed sweep")
        t += dt
        prev = dt
    return t


def scaling(kind: str, n: int, grid: int, work: float) -> dict:
    """Time per step of one scene at about n particles, in this process: the rollout's per-step
    calls (controller.begin_step, control, sim.max_dt, control again when the CFL dt is shorter,
    sim.step, controller.commit, sim.finite), dt = min(CFL dt, 1/240 s), frames left out."""
    from engine.control import StaticController
    from engine.runtime import init_taichi

    from ._cases import bench_arch, build

    backend = init_taichi(bench_arch())
    if kind == "block":
        boxes, cfg, spacing = block_layout(n, grid)
    elif kind == "mixed":
        boxes, cfg, spacing = mixed_layout(n, grid)
    else:
        raise ValueError(f"unknown scaling scene {kind!r}")
    b = build(boxes, cfg, spacing)
    sim = b.sim
    n = b.particles.n

    def controller():
        if kind == "mixed":
            from timeline.schedule import TimelineController

            return TimelineController(mixed_timeline(), b.particles, b.fields, b.scene)
        return StaticController(b.particles, b.fields, b.scene)

    def run_steps(ctrl, k: int, t: float) -> float:
        return _steps(sim, ctrl, k, t, kind)

    steps = max(SCALING_MIN_STEPS, int(work / n))
    ctrl = controller()
    t = run_steps(ctrl, 5, 0.0)  # warm-up: every code path of a step has run once
    counter = _LaunchCounter()
    rounds = []
    try:
        for _ in range(SCALING_ROUNDS):
            t0 = time.perf_counter()
            t = run_steps(ctrl, steps, t)
            sim.positions()
            rounds.append((time.perf_counter() - t0) / steps)
    finally:
        counter.close()
    b.close()
    return {
        "scene": kind,
        "particles": n,
        "steps": steps,
        "rounds_ms_per_step": [1e3 * r for r in rounds],
        "ms_per_step": 1e3 * min(rounds),
        "launches_per_step": counter.n / (steps * SCALING_ROUNDS),
        "sim_time_s": t,
        "backend": backend,
    }


#: Sizes of the one-thread comparison (the uniform block).
THREAD_SIZES = (1_000, 5_000, 10_000, 50_000)
QUICK_THREAD_SIZES = (1_000,)


def threads_ab(n: int, grid: int, work: float, rounds: int = SCALING_ROUNDS + 1) -> dict:
    """Time per step of the uniform block at about n particles with every loop of the step on
    the launching thread (PHYSCHOREO_MPM_ONE_THREAD=1) and with Taichi's thread pool (=0): both
    simulations in this process, their rounds taken in turn, best round of each; the positions
    of the two after the same steps are compared."""
    from engine.control import StaticController
    from engine.runtime import init_taichi

    from ._cases import bench_arch, build

    backend = init_taichi(bench_arch())
    built = {}
    old = os.environ.get("PHYSCHOREO_MPM_ONE_THREAD")
    try:
        for mode in ("1", "0"):
            os.environ["PHYSCHOREO_MPM_ONE_THREAD"] = mode
            boxes, cfg, spacing = block_layout(n, grid)
            b = build(boxes, cfg, spacing)
            built[mode] = (b, StaticController(b.particles, b.fields, b.scene), [0.0])
    finally:
        if old is None:
            os.environ.pop("PHYSCHOREO_MPM_ONE_THREAD", None)
        else:
            os.environ["PHYSCHOREO_MPM_ONE_THREAD"] = old

    def run(mode: str, k: int) -> None:
        b, ctrl, tt = built[mode]
        tt[0] = _steps(b.sim, ctrl, k, tt[0], "block")
        b.sim.positions()

    n_p = built["1"][0].particles.n
    steps = max(SCALING_MIN_STEPS, int(work / n_p))
    best = {"1": math.inf, "0": math.inf}
    for mode in best:
        run(mode, 5)  # warm-up
    for _ in range(rounds):
        for mode in best:
            t0 = time.perf_counter()
            run(mode, steps)
            best[mode] = min(best[mode], (time.perf_counter() - t0) / steps)
    diff = float(np.max(np.abs(built["1"][0].sim.positions() - built["0"][0].sim.positions())))
    for b, _, _ in built.values():
        b.close()
    return {
        "particles": n_p,
        "steps": steps,
        "rounds": rounds,
        "one_thread_ms_per_step": 1e3 * best["1"],
        "pool_ms_per_step": 1e3 * best["0"],
        "ratio_one_thread_to_pool": best["1"] / best["0"],
        "max_position_difference_m": diff,
        "backend": backend,
    }


def fit_overhead(rows: list[dict]) -> dict:
    """Least-squares line ms_per_step = a + b N over the sweep, weighted by 1/ms^2 (relative
    errors, so that the small sizes, where the intercept shows, count as much as the large
    ones). a is the host overhead per step, b the cost per particle."""
    n = np.array([r["particles"] for r in rows], dtype=np.float64)
    t = np.array([r["ms_per_step"] for r in rows], dtype=np.float64)
    if len(n) < 2:
        return {"host_overhead_ms": float(t[0]) if len(t) else None, "ms_per_1k_particles": None}
    w = 1.0 / np.maximum(t, 1e-9)
    A = np.stack([np.ones_like(n), n], axis=1) * w[:, None]
    (a, b), *_ = np.linalg.lstsq(A, t * w, rcond=None)
    return {"host_overhead_ms": float(a), "ms_per_1k_particles": float(b * 1000.0)}


def _child(
    args: list[str], timeout: float, **env
) -> tuple[dict | None, subprocess.CompletedProcess, float, float]:
    """Run ``python ARGS`` in a fresh process at the repository root (offline, no Taichi version
    check, plus env); returns the last JSON line it printed (None if none), the process, its
    start (time.time()) and its wall seconds."""
    full_env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON", HF_HUB_OFFLINE="1", **env)
    root = Path(__file__).resolve().parents[2]
    t0 = time.time()
    p = subprocess.run(
        [sys.executable, *args],
        check=False,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=full_env,
        cwd=root,
    )
    wall = time.time() - t0
    line = next((ln for ln in reversed(p.stdout.splitlines()) if ln.startswith("{")), None)
    return (json.loads(line) if line else None), p, t0, wall


def _scaling_worker(kind: str, n: int, grid: int, work: float, timeout: float) -> dict:
    d, p, _, _ = _child(["-m", "app.bench.speed", "scale", kind, str(n), str(grid), str(work)], timeout)
    if d is None:
        raise RuntimeError(
            f"speed sweep worker ({kind}, {n}) failed (exit {p.returncode}): {p.stderr[-2000:]}"
        )
    return d


def _worker(n: int, grid: int, work: float, timeout: float) -> dict:
    d, p, _, _ = _child(["-m", "app.bench.speed", str(n), str(grid), str(work)], timeout)
    if d is None:
        raise RuntimeError(f"speed worker for {n} particles failed (exit {p.returncode}): {p.stderr[-2000:]}")
    return d


#: Repeats of the edited run in `end_to_end` (the median is reported).
E2E_REPEATS = 3


def end_to_end(out: Path, timeout: float = 600) -> dict:
    """Bundled demo: predict + fill + simulate (app.pipeline.simulate) and export (tracking +
    depth video), each run in a fresh process; times from its report.json and export.json.

    Runs in turn: one that fills the caches (kernels, the fill), then one that fills the
    particles anew (``PHYSCHOREO_FILL_CACHE=0``: a new scene whose kernels exist), then
    E2E_REPEATS repeats of an edited run (kernels and fill cached); the section's own figures are
    those of the median repeat (by total time), and ``repeats_total_s`` lists them all (the same
    run's time moves by a fifth from run to run on a shared machine)."""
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
        "  'fill_s','fill_cached','build_s',\n"
        "  'steps','particles','frames','backend','diverged')}, 'export_wall_s': ex['wall_s']}))\n"
    )
    out.mkdir(parents=True, exist_ok=True)
    runs: dict[str, dict] = {}
    plan = [("first", {}), ("fill_anew", {"PHYSCHOREO_FILL_CACHE": "0"})]
    plan += [(f"repeat{i}", {}) for i in range(E2E_REPEATS)]
    for name, env in plan:
        d, p, _, wall = _child(["-c", code, str(out / "demo")], timeout, **env)
        if d is None:
            err = (p.stderr or p.stdout)[-1500:]
            return {"error": err, "returncode": p.returncode, "process_wall_s": wall, "run": name}
        d["process_wall_s"] = wall
        runs[name] = d
    repeats = [runs[f"repeat{i}"] for i in range(E2E_REPEATS)]
    res = dict(sorted(repeats, key=lambda r: r["total_s"])[len(repeats) // 2])
    res["repeats_total_s"] = [r["total_s"] for r in repeats]
    res["repeats_rollout_s"] = [r["report"].get("sim_wall_s") for r in repeats]
    res["first"] = runs["first"]
    res["fill_anew"] = runs["fill_anew"]
    return res


#: The timeline section: the default demo with this bundled timeline (a contact event), this long.
TIMELINE_DEMO = "collapse_on_landing.yaml"
TIMELINE_DURATION = 1.0
#: Its child: the checkpointed run the viewer makes (contacts looked at every step), the same
#: scene without the timeline, and contacts() alone on the state the run ends in.
_TIMELINE_CODE = (
    "import json, sys, time\n"
    "from dataclasses import replace\n"
    "from app.cli import DEFAULT_SCENE\n"
    "from app.pipeline import fields_for, prepare\n"
    "from app.run import load_inputs, run_rollout\n"
    "tl, dur = DEFAULT_SCENE.parents[1] / 'timelines' / sys.argv[1], float(sys.argv[2])\n"
    "inputs = load_inputs(DEFAULT_SCENE, tl)\n"
    "prep = prepare(inputs.scene, timeline=inputs.timeline, progress=False)\n"
    "fields, _ = fields_for(prep, None)\n"
    "scene = replace(prep.scene, sim=replace(prep.scene.sim, duration=dur))\n"
    "out = run_rollout(scene, prep.particles, fields, inputs.timeline, checkpoints=True)\n"
    "st = out.result.stats\n"
    "t = time.perf_counter()\n"
    "for _ in range(500):\n"
    "    out.sim.contacts()\n"
    "c_us = (time.perf_counter() - t) / 500 * 1e6\n"
    "plain = run_rollout(scene, prep.particles, fields, None)\n"
    "ps = plain.result.stats\n"
    "print(json.dumps({'timeline': sys.argv[1], 'duration_s': dur, 'steps': st['steps'],\n"
    "  'rollout_s': st['wall_s'], 'ms_per_step': 1e3 * st['wall_s'] / st['steps'],\n"
    "  'events': [e.get('t') for e in out.controller.events], 'contacts_us': c_us,\n"
    "  'no_timeline_steps': ps['steps'], 'no_timeline_ms_per_step': 1e3 * ps['wall_s'] / ps['steps']}))\n"
)


def timeline_section(timeout: float = 600) -> dict:
    """The default demo with TIMELINE_DEMO for TIMELINE_DURATION s through the viewer's
    checkpointed run (contacts looked at every step, every contact recorded), in a fresh process
    with cached kernels: time per step, the time of one contacts() call, and the same scene
    without a timeline (its steps to a frame in one launch) for comparison."""
    d, p, _, wall = _child(["-c", _TIMELINE_CODE, TIMELINE_DEMO, str(TIMELINE_DURATION)], timeout)
    if d is None:
        return {"error": (p.stderr or p.stdout)[-1500:], "returncode": p.returncode}
    d["process_wall_s"] = wall
    return d


#: The predictor section's child: a two-part object of 10k points with the default scene's duck
#: prompts (so their embeddings are cached); prints one JSON line.
_PREDICTOR_CODE = (
    "import json, sys, time\n"
    "t0 = time.perf_counter()\n"
    "import numpy as np\n"
    "from app.predictor.api import predict_object\n"
    "t_import = time.perf_counter() - t0\n"
    "def obj(seed, n=10_000):\n"
    "    x = np.random.default_rng(seed).uniform(-0.05, 0.05, size=(n, 3)).astype(np.float32)\n"
    "    return x, (x[:, 2] > 0.02).astype(np.int32)\n"
    "prompts, g = ['a soft rubber body', 'a hard plastic beak'], 'a yellow rubber duck'\n"
    "x, pi = obj(0)\n"
    "predict_object(x, pi, prompts, g)\n"
    "t_first, wall_first = time.perf_counter() - t0, time.time()\n"
    "per = []\n"
    "for s in (1, 2, 3):\n"
    "    x, pi = obj(s)\n"
    "    t = time.perf_counter()\n"
    "    predict_object(x, pi, prompts, g)\n"
    "    per.append(time.perf_counter() - t)\n"
    "print(json.dumps({'import_s': t_import, 'first_prediction_s': t_first, 'first_wall': wall_first,\n"
    "  'per_10k_s': sorted(per)[1], 'per_10k_runs_s': per, 'torch_imported': 'torch' in sys.modules}))\n"
)


def predictor_section(timeout: float = 300, backends: tuple[str, ...] = ("numpy", "torch")) -> dict:
    """The predictor in a fresh process: seconds from launching Python to the first
    ``predict_object`` result on 10k points (``ready_s``; ``first_prediction_s`` counts from the
    child's first line), then the median of three further 10k-point calls (``per_10k_s``). One
    unmeasured run first fills the caches (text embeddings, converted weights). Per backend
    (``PHYSCHOREO_PREDICTOR_BACKEND``); the first is the default."""
    out: dict = {"points": 10_000, "backends": {}}
    for i, be in enumerate(backends):
        runs = []
        for _ in range(2):  # the first run fills the caches
            d, p, t0, wall = _child(["-c", _PREDICTOR_CODE], timeout, PHYSCHOREO_PREDICTOR_BACKEND=be)
            if d is None:
                runs.append({"error": (p.stderr or p.stdout)[-1500:], "returncode": p.returncode})
                break
            d["ready_s"] = d.pop("first_wall") - t0
            d["process_wall_s"] = wall
            runs.append(d)
        res = dict(runs[-1])
        if len(runs) == 2 and "error" not in runs[0]:
            res["cold_cache_ready_s"] = runs[0]["ready_s"]
        out["backends"][be] = res
        if i == 0:
            out.update({k: res.get(k) for k in ("ready_s", "first_prediction_s", "per_10k_s")})
            out["backend"] = be
    return out


#: The sweep section: a tiny elastic cube (grid 12, 0.2 s), trajectory only, each worker count.
SWEEP_VARIANTS = 6
SWEEP_WORKERS = (1, 2)
SWEEP_SCENE = """objects:
  - name: cube
    mesh: box.obj
    parts:
      body: {material: elastic, E: 2.0e4, nu: 0.3, rho: 1000}
    position: [0, 0, 0.06]
sim: {duration: 0.2, fps: 20, grid: 12, c_max: null, domain: [[-0.15, -0.15, 0.0], [0.15, 0.15, 0.3]]}
"""


def _sweep_files(folder: Path, n_variants: int) -> Path:
    """A sweep file of n_variants stiffnesses of the tiny cube (outputs: trajectory only)."""
    import trimesh

    folder.mkdir(parents=True, exist_ok=True)
    trimesh.creation.box(extents=(0.06, 0.06, 0.06)).export(folder / "box.obj")
    (folder / "scene.yaml").write_text(SWEEP_SCENE)
    values = ", ".join(f"{2.0e4 * (1.0 + 0.25 * i):.4g}" for i in range(n_variants))
    text = f"scene: scene.yaml\nvary:\n  objects.cube.parts.body.E: [{values}]\noutputs: [trajectory]\n"
    (folder / "sweep.yaml").write_text(text)
    return folder / "sweep.yaml"


def _sweep_run(sweep_path: Path, out: Path, workers: int) -> dict:
    """One sweep on a local Ray instance of ``workers`` CPUs (1 CPU per task), and its overheads:
    task_overhead_s = mean(task wall - the variant's own simulate wall); first_variant_extra_s =
    mean compile_s of each worker process's first variant - mean compile_s of the later ones, the
    kernel cache warm of a fresh process; scheduling_s = (sweep wall - Ray start -
    the busiest worker's task time) / variants: worker start, task dispatch, tables, shutdown."""
    from app.sweep import run_sweep

    res = run_sweep(sweep_path, out, cpus_per_task=1.0, progress=False, ray_init={"num_cpus": int(workers)})
    recs = res["variants"]
    rows = []
    for r in recs:
        try:
            rep = json.loads((out / r["dir"] / "report.json").read_text())
        except (OSError, ValueError):
            rep = {}
        rows.append(
            {
                "id": r["id"],
                "status": r["status"],
                "pid": r.get("pid"),
                "task_wall_s": r.get("wall_s"),
                "simulate_wall_s": rep.get("wall_s"),
                "compile_s": rep.get("compile_s"),
                "build_s": rep.get("build_s"),
            }
        )
    timed = [x for x in rows if x["task_wall_s"] is not None and x["simulate_wall_s"] is not None]
    task_overhead = (
        float(np.mean([x["task_wall_s"] - x["simulate_wall_s"] for x in timed])) if timed else None
    )
    by_pid: dict = {}
    for x in rows:
        by_pid.setdefault(x["pid"], []).append(x)
    # the records do not keep the order a process ran them in: its first variant is taken to be
    # the one that compiled longest (the later ones find the kernels in the process's cache)
    firsts, rest = [], []
    for xs in by_pid.values():
        cs = [x["compile_s"] for x in xs if x["compile_s"] is not None]
        if cs:
            i = int(np.argmax(cs))
            firsts.append(cs[i])
            rest += cs[:i] + cs[i + 1 :]
    first_extra = float(np.mean(firsts) - (np.mean(rest) if rest else 0.0)) if firsts else None
    busiest = max(
        (sum(x["task_wall_s"] or 0.0 for x in xs) for xs in by_pid.values()),
        default=0.0,
    )
    n = len(recs)
    wall = float(res["wall_s"])
    return {
        "workers": int(workers),
        "variants": n,
        "done": sum(r["status"] == "done" for r in recs),
        "exit_code": res["exit_code"],
        "worker_processes": len(by_pid),
        "wall_s": wall,
        "variants_per_minute": 60.0 * n / wall if wall > 0 else None,
        # the same without the Ray start, which a long sweep (or a running cluster) pays once
        "variants_per_minute_after_start": (
            60.0 * n / (wall - float(res["ray_start_s"])) if wall > float(res["ray_start_s"]) else None
        ),
        "ray_start_s": float(res["ray_start_s"]),
        "task_overhead_s": task_overhead,
        "first_variant_extra_s": first_extra,
        "first_variant_compile_s": float(np.mean(firsts)) if firsts else None,
        "later_variant_compile_s": float(np.mean(rest)) if rest else None,
        "scheduling_s": (wall - float(res["ray_start_s"]) - busiest) / n if n else None,
        "mean_simulate_wall_s": float(np.mean([x["simulate_wall_s"] for x in timed])) if timed else None,
        "rows": rows,
    }


def sweep_section(
    n_variants: int = SWEEP_VARIANTS, workers: tuple[int, ...] = SWEEP_WORKERS, log=print
) -> dict:
    """`physchoreo sweep` of a tiny scene on a local Ray instance with each worker count (each
    into a fresh folder, Ray stopped after each): variants per minute, the ratio of the last
    worker count to the first, and the per-task overheads of :func:`_sweep_run`."""
    import tempfile

    runs = []
    with tempfile.TemporaryDirectory(prefix="physchoreo-bench-sweep-") as tmp:
        path = _sweep_files(Path(tmp) / "files", n_variants)
        for w in workers:
            r = _sweep_run(path, Path(tmp) / f"out_{w}", w)
            runs.append(r)
            log(
                f"  sweep, {w} worker(s): {r['variants']} variants in {r['wall_s']:.1f} s = "
                f"{r['variants_per_minute']:.1f} variants/min (Ray start {r['ray_start_s']:.1f} s, "
                f"task overhead {_f(r['task_overhead_s'])} s, first variant "
                f"+{_f(r['first_variant_extra_s'])} s compile, scheduling {_f(r['scheduling_s'])} s/variant)"
            )
    a, b = runs[0], runs[-1]
    ratio = (
        b["variants_per_minute"] / a["variants_per_minute"]
        if len(runs) > 1 and a["variants_per_minute"] and b["variants_per_minute"]
        else None
    )
    after = (
        b["variants_per_minute_after_start"] / a["variants_per_minute_after_start"]
        if len(runs) > 1 and a["variants_per_minute_after_start"] and b["variants_per_minute_after_start"]
        else None
    )
    if ratio is not None:
        log(
            f"  sweep: {b['workers']} vs {a['workers']} worker(s): {ratio:.2f}x variants per minute"
            + ("" if after is None else f" ({after:.2f}x without the Ray start)")
        )
    return {
        "variants": n_variants,
        "scene": "elastic cube, grid 12, 0.2 s, outputs [trajectory]",
        "runs": runs,
        "ratio": ratio,
        "ratio_after_start": after,
        "ratio_workers": [a["workers"], b["workers"]],
        "ray_start_s": float(np.mean([r["ray_start_s"] for r in runs])),
        "task_overhead_s": _mean_of(runs, "task_overhead_s"),
        "first_variant_extra_s": _mean_of(runs, "first_variant_extra_s"),
        "scheduling_s": _mean_of(runs, "scheduling_s"),
    }


def _f(v) -> str:
    return "-" if v is None else f"{v:.2f}"


def _mean_of(runs: list[dict], key: str) -> float | None:
    vals = [r[key] for r in runs if r.get(key) is not None]
    return float(np.mean(vals)) if vals else None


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
    at5 = min(rows, key=lambda r: abs(math.log(r["particles"] / 5_000)))
    scaling_sizes = QUICK_SCALING_SIZES if quick else SCALING_SIZES
    scaling_work = QUICK_SCALING_WORK if quick else SCALING_WORK
    sweep: dict = {}
    for kind in SCALING_SCENES:
        srows = []
        for n in scaling_sizes:
            if quick:
                r = scaling(kind, n, grid, scaling_work)
            else:
                r = _scaling_worker(kind, n, grid, scaling_work, timeout=900)
            srows.append(r)
            log(
                f"  {kind:5s} {r['particles']:7d} particles: {r['ms_per_step']:8.3f} ms/step, "
                f"{r['launches_per_step']:.1f} kernel launches/step"
            )
        fit = fit_overhead(srows)
        sweep[kind] = {"rows": srows, **fit}
        log(f"  {kind}: host overhead (fitted intercept) {fit['host_overhead_ms']:.3f} ms/step")
    threads = []
    for n in QUICK_THREAD_SIZES if quick else THREAD_SIZES:
        if quick:
            r = threads_ab(n, grid, scaling_work)
        else:
            args = ["-m", "app.bench.speed", "threads", str(n), str(grid), str(scaling_work)]
            d, p, _, _ = _child(args, 900)
            if d is None:
                err = p.stderr[-2000:]
                raise RuntimeError(f"thread comparison ({n}) failed (exit {p.returncode}): {err}")
            r = d
        threads.append(r)
        log(
            f"  block {r['particles']:7d} particles: one thread {r['one_thread_ms_per_step']:.3f} ms/step, "
            f"thread pool {r['pool_ms_per_step']:.3f} ms/step, ratio {r['ratio_one_thread_to_pool']:.2f}, "
            f"|x_one - x_pool| {r['max_position_difference_m']:.1e} m"
        )
    report = {
        "quick": quick,
        "rows": rows,
        "threads": threads,
        "ratio_vs_reference": at50["ratio_vs_reference"],
        "ratio_at_particles": at50["particles"],
        "throughput_at_50k": at50["ours_throughput"],
        "ratio_vs_reference_5k": at5["ratio_vs_reference"],
        "throughput_at_5k": at5["ours_throughput"],
        "reference_throughput_at_5k": at5["reference_throughput"],
        "ratio_5k_at_particles": at5["particles"],
        "scaling": sweep,
        "host_overhead_ms": max(v["host_overhead_ms"] for v in sweep.values()),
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
        log(f"  the demo with {TIMELINE_DEMO} through the viewer's checkpointed run ...")
        report["timeline"] = d = timeline_section()
        if "ms_per_step" in d:
            log(
                f"  with {d['timeline']}: {d['ms_per_step']:.3f} ms/step over {d['steps']} steps, contacts "
                f"{d['contacts_us']:.0f} us a call; without a timeline "
                f"{d['no_timeline_ms_per_step']:.3f} ms/step"
            )
        else:
            log(f"  timeline run failed: {d.get('error', '')[-300:]}")
        log("  predictor in a fresh process (first prediction, then per 10k points) ...")
        report["predictor"] = predictor_section()
        for be, r in report["predictor"]["backends"].items():
            if "ready_s" in r:
                log(
                    f"  predictor ({be}): ready {r['ready_s']:.2f} s after launch (imports "
                    f"{r['import_s']:.2f} s), then {r['per_10k_s']:.3f} s per 10k points"
                )
            else:
                log(f"  predictor ({be}) failed: {r.get('error', '')[-300:]}")
    if not quick:  # a Ray start and two small sweeps: left out of the quick run
        log("  sweep on a local Ray instance (1 and 2 workers) ...")
        try:
            report["sweep"] = sweep_section(log=log)
        except Exception as exc:  # noqa: BLE001 (a report detail, the other figures stand)
            report["sweep"] = {"error": f"{exc.__class__.__name__}: {' '.join(str(exc).split())[:500]}"}
            log(f"  sweep failed: {report['sweep']['error']}")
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
    if "ratio_vs_reference_5k" in report:
        ours5, ref5 = report["throughput_at_5k"] / 1e6, report["reference_throughput_at_5k"] / 1e6
        lines.append(
            f"at {report['ratio_5k_at_particles']} particles: ours {ours5:.2f} M/s, reference {ref5:.2f} M/s,"
            " "
            f"ratio {report['ratio_vs_reference_5k']:.2f}"
        )
    for kind, sw in (report.get("scaling") or {}).items():
        cells = ", ".join(f"{r['particles']}: {r['ms_per_step']:.2f}" for r in sw["rows"])
        per_k = sw.get("ms_per_1k_particles")
        lines.append(
            f"{kind} ms/step ({cells}); host overhead {sw['host_overhead_ms']:.3f} ms/step"
            + ("" if per_k is None else f", {per_k:.3f} ms per 1k particles")
        )
    if "host_overhead_ms" in report:
        lines.append(f"host_overhead_ms (largest of the scenes): {report['host_overhead_ms']:.3f}")
    if report.get("threads"):
        cells = ", ".join(f"{r['particles']}: {r['ratio_one_thread_to_pool']:.2f}" for r in report["threads"])
        lines.append(f"block, one thread / thread pool time per step ({cells})")
    d = report.get("end_to_end")
    if d and "total_s" in d:
        rep = d.get("report", {})
        reps = d.get("repeats_total_s") or []
        median_of = f"; median of {len(reps)} repeats: " + ", ".join(f"{x:.1f}" for x in reps) + " s"
        lines.append(
            f"end-to-end demo: {d['total_s']:.1f} s (simulate {d['simulate_s']:.1f} s of which compile "
            f"{rep.get('compile_s') or 0:.1f} s, predict {rep.get('predict_s') or 0:.1f} s; export "
            f"{d['export_s']:.1f} s; {rep.get('particles')} particles, {rep.get('steps')} steps)"
            + (median_of if reps else "")
        )
    elif d:
        lines.append("end-to-end demo: failed (see speed.json)")
    d = report.get("timeline")
    if d and "ms_per_step" in d:
        lines.append(
            f"demo with {d['timeline']} ({d['duration_s']:g} s, the viewer's checkpointed run): "
            f"{d['ms_per_step']:.3f} ms/step over {d['steps']} steps, contacts() {d['contacts_us']:.0f} us "
            f"a call; without the timeline {d['no_timeline_ms_per_step']:.3f} ms/step"
        )
    for be, r in ((report.get("predictor") or {}).get("backends") or {}).items():
        if "ready_s" in r:
            lines.append(
                f"predictor ({be}), fresh process: first prediction {r['ready_s']:.2f} s after launch, "
                f"then {r['per_10k_s']:.3f} s per 10k points"
            )
    sw = report.get("sweep")
    if sw and sw.get("runs"):
        per = ", ".join(f"{r['workers']} worker(s) {r['variants_per_minute']:.1f}" for r in sw["runs"])
        lines.append(
            f"sweep of {sw['variants']} variants: variants/min {per}"
            + ("" if sw.get("ratio") is None else f" (ratio {sw['ratio']:.2f}")
            + (
                ""
                if sw.get("ratio_after_start") is None
                else f", {sw['ratio_after_start']:.2f} after Ray start"
            )
            + ("" if sw.get("ratio") is None else ")")
            + f"; Ray start {sw['ray_start_s']:.1f} s, task overhead {_f(sw['task_overhead_s'])} s, "
            f"first variant +{_f(sw['first_variant_extra_s'])} s, "
            f"scheduling {_f(sw['scheduling_s'])} s/variant"
        )
    elif sw:
        lines.append("sweep: failed (see speed.json)")
    return "\n".join(lines)


def plot(report: dict, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = report["rows"]
    n = [r["particles"] for r in rows]
    sweep = report.get("scaling") or {}
    if sweep:
        fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4.5), dpi=120)
        for kind, sw in sweep.items():
            sn = np.array([r["particles"] for r in sw["rows"]], dtype=float)
            st = [r["ms_per_step"] for r in sw["rows"]]
            (line,) = ax2.plot(sn, st, "o", label=f"{kind}: host overhead {sw['host_overhead_ms']:.3f} ms")
            if sw.get("ms_per_1k_particles") is not None:
                xs = np.geomspace(max(sn.min() / 2, 1.0), sn.max(), 50)
                ax2.plot(xs, sw["host_overhead_ms"] + sw["ms_per_1k_particles"] * xs / 1000.0, "--",
                         color=line.get_color(), alpha=0.7)  # fmt: skip
        ax2.set_xscale("log")
        ax2.set_yscale("log")
        ax2.set_xlabel("particles")
        ax2.set_ylabel("ms per step")
        ax2.set_title("Time per step (points) and the fitted a + b N (dashed)", fontsize=10)
        ax2.grid(True, which="both", alpha=0.3)
        ax2.legend(fontsize=8)
    else:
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


if __name__ == "__main__":  # worker: python -m app.bench.speed N GRID WORK | scale KIND N GRID WORK
    os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
    if sys.argv[1] == "threads":  # python -m app.bench.speed threads N GRID WORK
        print(json.dumps(threads_ab(int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4]))))
    elif sys.argv[1] == "scale":  # python -m app.bench.speed scale KIND N GRID WORK
        kind_, n_, grid_, work_ = sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), float(sys.argv[5])
        print(json.dumps(scaling(kind_, n_, grid_, work_)))
    else:
        n_, grid_, work_ = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
        print(json.dumps(measure(n_, grid_, work_)))
