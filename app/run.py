"""The one run path: scene files -> particles -> fields -> controller -> rollout -> files.

`physchoreo simulate`, `physchoreo sweep` (one call per variant) and the viewer's Simulate button
all run a rollout through the functions here, so they do the same thing the same way:

1. :func:`load_inputs` reads the scene, its paint sidecar (painted parts are timeline targets)
   and the timeline, every problem an ``InputError``.
2. ``app.pipeline.prepare`` / ``app.pipeline.fields_for``: meshes, particles (paint applied),
   fields (explicit values plus the predictor where the scene leaves them open).
3. :func:`run_rollout` builds the simulation (or reuses the caller's), the controller
   (``timeline.schedule.make_controller``, or the checkpointed run of ``timeline.checkpoints``
   when asked, which also re-simulates from a checkpoint after a timeline edit) and rolls out.
4. :func:`build_report` is the one builder of ``report.json``; :func:`write_run` writes
   ``trajectory.npz``, ``report.json`` and, after a divergence, ``last_good_state.npz``, each
   atomically.

:func:`simulate` is steps 1-4 for a scene on disk (what the command line runs).
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from engine.fields import Fields, ParticleSet
from engine.materials import MATERIALS
from engine.scene import Scene

from .io import write_json_atomic, write_npz_atomic

__all__ = [
    "RunInputs",
    "RunOutcome",
    "build_report",
    "grid_cells",
    "load_inputs",
    "run_rollout",
    "simulate",
    "walls_entry",
    "write_last_good_state",
    "write_rollout",
    "write_run",
]


# ---------------------------------------------------------------------------- 1. inputs
@dataclass
class RunInputs:
    """What the files say: the scene as written (its paint sidecar is applied by ``prepare``)
    and the checked timeline (None without one)."""

    scene: Scene
    timeline: Any = None  #: timeline.schema.Timeline | None
    timeline_path: Path | None = None
    warnings: list[str] = field(default_factory=list)


def load_inputs(scene_path: str | Path, timeline_path: str | Path | None = None) -> RunInputs:
    """Read the scene and the timeline (checked against the scene's parts and its painted ones).
    Raises InputError with every problem; timeline warnings are in ``.warnings``."""
    from engine.loader import load_scene
    from engine.paint import scene_with_paint

    scene = load_scene(scene_path)
    if timeline_path is None:
        return RunInputs(scene)
    from timeline.loader import load_timeline

    targets, _paint = scene_with_paint(scene)  # painted parts are targets too
    timeline = load_timeline(timeline_path, targets)
    warnings = [str(w) for w in (getattr(timeline, "warnings", ()) or ())]
    return RunInputs(scene, timeline, Path(timeline_path).resolve(), warnings)


# ---------------------------------------------------------------------------- 3. rollout
@dataclass
class RunOutcome:
    """One rollout and what made it.

    result: engine.rollout.RolloutResult (all frames, also after a re-simulation). sim: the
    simulation (kept by the viewer for the next edit). controller: the one that ran the last
    part (None when a re-simulation found nothing to redo). store: the CheckpointStore when
    checkpoints were asked for, else None. start_frame: the frame simulation started from (0,
    or after an edit the checkpoint's frame; len(result.times) when nothing changed).
    build_s: seconds spent building the simulation (0 when reused).
    """

    result: Any
    sim: Any
    controller: Any
    store: Any = None
    start_frame: int = 0
    build_s: float = 0.0


def run_rollout(
    scene: Scene,
    particles: ParticleSet,
    fields: Fields,
    timeline: Any = None,
    *,
    arch: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    checkpoints: bool = False,
    budget_bytes: float | None = None,
    sim: Any = None,
    store: Any = None,
    on_sim: Callable[[Any], None] | None = None,
) -> RunOutcome:
    """Simulate ``scene.sim.duration`` seconds.

    ``sim``: a simulation to reuse (else one is built with ``engine.simulation.make_simulation``
    for the fields' materials and those the timeline switches to). ``checkpoints``: keep
    frame-boundary checkpoints (``timeline.checkpoints.run_with_checkpoints``; ``budget_bytes``
    bounds their memory). ``store``: the CheckpointStore of the previous rollout of this ``sim``:
    only what the new ``timeline`` changes is re-simulated (``resimulate_from``).
    ``progress(frame, n_frames)`` is called after each frame and may raise to cancel;
    ``on_sim(sim)`` once the simulation is there, before the first step."""
    from engine import simulation as simulation_mod

    ran: list[Any] = []

    def roll(sim_: Any, controller: Any, *args: Any, **kw: Any) -> Any:
        from engine.rollout import rollout

        ran.append(controller)
        return rollout(sim_, controller, *args, **kw)

    build_s = 0.0
    if sim is None:
        store = None  # checkpoints belong to the simulation that made them
        used = set(timeline.materials_used()) if timeline is not None else set()
        t0 = time.perf_counter()
        sim = simulation_mod.make_simulation(
            particles, fields, scene, materials_used=used, arch=arch or scene.sim.arch
        )
        build_s = time.perf_counter() - t0
    if on_sim is not None:
        on_sim(sim)
    start_frame = 0
    if store is not None or checkpoints:
        from timeline.checkpoints import resimulate_from, run_with_checkpoints
        from timeline.loader import empty_timeline

        tl = timeline if timeline is not None else empty_timeline(scene)
        if store is not None:
            sim.set_state(store.checkpoints[0].sim_state)  # a restart from frame 0 needs the initial state
            res, store, start_frame = resimulate_from(
                store, sim, tl, particles, fields, scene, rollout_fn=roll, progress=progress
            )
            if start_frame < 0:  # nothing changed
                start_frame = len(res.times)
        else:
            res, store = run_with_checkpoints(
                sim,
                tl,
                particles,
                fields,
                scene,
                rollout_fn=roll,
                progress=progress,
                budget_bytes=budget_bytes,
            )
    else:
        from timeline.schedule import make_controller

        controller = make_controller(timeline, particles, fields, scene)
        res = roll(sim, controller, scene.sim.duration, scene.sim.fps, progress=progress)
    return RunOutcome(res, sim, ran[-1] if ran else None, store, int(start_frame), build_s)


# ---------------------------------------------------------------------------- 4. report and files
def walls_entry(scene: Scene, particles: ParticleSet, outcome: RunOutcome) -> dict | None:
    """report.json "walls": null, or when particles first reached a domain wall, the share that
    did and their objects. The rule is ``engine.domain.wall_contacts``; this is the one place the
    report asks for it."""
    try:
        from engine.domain import wall_contacts
    except ImportError:  # pragma: no cover  (older engine without the domain module)
        return None
    res = outcome.result
    return wall_contacts(
        res.positions,
        res.times,
        particles.domain,
        particles.object,
        particles.object_names,
        particles.spacing,
        ground=bool(scene.sim.ground),
    )


def grid_cells(scene: Scene, particles: ParticleSet, built: dict) -> int:
    """report.json "grid": the cells along the longest side of the domain actually used (what
    `sim.grid` means in the scene file, also when the spacing came from the objects): the MPM
    solver's domain over its cell size (``built["domain"]``, ``built["dx"]``; ``built["mpm_grid"]``
    is that grid's node counts with the padding); without an MPM grid (rigid bodies only) the
    domain's longest side over the cell size the spacing gives (``engine.domain.cell_size``)."""
    if built.get("dx") and built.get("domain") is not None:
        dom, dx = np.asarray(built["domain"], np.float64), float(built["dx"])
    elif particles.domain is not None and particles.n:
        from engine.domain import cell_size

        dom = np.asarray(particles.domain, np.float64)
        dx = cell_size(dom, float(particles.spacing), scene.sim, particles.x)
    else:
        return int(scene.sim.grid)
    return max(1, int(round(float(np.max(dom[1] - dom[0])) / dx)))


def build_report(
    scene: Scene,
    particles: ParticleSet,
    outcome: RunOutcome,
    *,
    timeline_path: str | Path | None = None,
    wall_s: float | None = None,
    timings: dict | None = None,
    source: str = "physchoreo simulate",
    extra: dict | None = None,
) -> dict:
    """report.json for one rollout: the keys of INTERFACES.md and more (one builder for every
    caller). ``wall_s``: the caller's total seconds (default: the rollout's). ``timings``:
    predict_s, fill_s (seconds; absent: null). ``extra``: further keys (they win)."""
    res, sim = outcome.result, outcome.sim
    stats = dict(res.stats)
    timings = dict(timings or {})
    built = dict(getattr(sim, "built", {}) or {})
    store = outcome.store
    controller = outcome.controller
    report: dict[str, Any] = {
        "scene": str(scene.path),
        "timeline": str(Path(timeline_path).resolve()) if timeline_path else None,
        "source": source,
        "frames": int(len(res.times)),
        "particles": int(particles.n),
        "grid": grid_cells(scene, particles, built),
        "c_max": scene.sim.c_max,
        "bound": scene.sim.bound,
        "cfl": scene.sim.cfl,
        "spacing": float(particles.spacing),
        "domain": np.asarray(particles.domain).tolist() if particles.domain is not None else None,
        "wall_s": float(stats.get("wall_s", 0.0) if wall_s is None else wall_s),
        "compile_s": float(stats.get("compile_s", 0.0)),
        "sim_wall_s": float(stats.get("wall_s", 0.0)),
        "predict_s": timings.get("predict_s"),
        "fill_s": timings.get("fill_s"),
        "fill_cached": bool(timings.get("fill_cached", False)),
        "build_s": float(outcome.build_s),
        "steps": int(stats.get("steps", 0)),
        "dt_min": stats.get("dt_min"),
        "dt_max": stats.get("dt_max"),
        "scale_min": stats.get("scale_min"),
        "diverged": res.diverged if res.diverged else False,
        "last_good_state": "last_good_state.npz" if _has_last_good(res) else None,
        "backend": built.get("backend", "cpu"),
        "built": built,
        "walls": walls_entry(scene, particles, outcome),
        "warnings": list(particles.warnings),
        "events": list(getattr(controller, "events", []) or []) if controller is not None else [],
        "resimulated_from_frame": int(outcome.start_frame),
        "checkpoint_every": int(store.every) if store is not None else None,
        "checkpoint_mb": float(store.nbytes()) / 2**20 if store is not None else None,
    }
    for k, v in stats.items():
        report.setdefault(k, v)
    report.update(extra or {})
    return report


def _has_last_good(res: Any) -> bool:
    return bool(res.diverged) and bool(getattr(res, "last_good_state", None))


def write_rollout(out_dir: str | Path, ps: ParticleSet, res: Any) -> None:
    """trajectory.npz per INTERFACES.md (atomic)."""
    write_npz_atomic(
        Path(out_dir) / "trajectory.npz",
        positions=np.asarray(res.positions, np.float32),
        times=np.asarray(res.times, np.float64),
        object=ps.object.astype(np.int32),
        object_names=np.array(ps.object_names),
        part=ps.part.astype(np.int32),
        part_names=np.array(ps.part_names),
        surface=ps.surface.astype(bool),
        material=np.asarray(res.material, np.int8),
        material_names=np.array(MATERIALS),
        E=np.asarray(res.E, np.float32),
        nu=np.asarray(res.nu, np.float32),
        rho=np.asarray(res.rho, np.float32),
    )


def _state_arrays(state: Any) -> dict[str, np.ndarray]:
    """The arrays of a solver state (a dict, or a dataclass of arrays)."""
    if dataclasses.is_dataclass(state) and not isinstance(state, type):
        state = {f.name: getattr(state, f.name) for f in dataclasses.fields(state)}
    items = state.items() if hasattr(state, "items") else vars(state).items()
    return {str(k): np.asarray(v) for k, v in items if isinstance(v, np.ndarray)}


def write_last_good_state(path: str | Path, last_good: tuple) -> None:
    """The NaN guard's dump: the last finite solver state (arrays) and its frame index."""
    frame, sim_state, _ctrl_state = last_good
    arrays = _state_arrays(sim_state)
    write_npz_atomic(path, frame=np.int32(frame), **arrays)  # type: ignore[arg-type]  # state keys only


def write_run(out_dir: str | Path, particles: ParticleSet, outcome: RunOutcome, report: dict) -> Path:
    """Write trajectory.npz, last_good_state.npz (after a divergence) and report.json (last, so
    a folder with a report.json is complete). Returns the folder."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_rollout(out, particles, outcome.result)
    if _has_last_good(outcome.result):
        write_last_good_state(out / "last_good_state.npz", outcome.result.last_good_state)
    write_json_atomic(out / "report.json", report)
    return out


# ---------------------------------------------------------------------------- the whole path
def progress_bar(n_frames: int, enabled: bool) -> Callable[[int, int], None] | None:
    """A tqdm bar of frames on stderr (None when not enabled or tqdm is missing)."""
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        return None
    bar = tqdm(total=n_frames - 1, unit="frame", file=sys.stderr, leave=False, dynamic_ncols=True)

    def cb(frame: int, total: int) -> None:
        bar.n = frame
        bar.refresh()
        if frame >= total - 1:
            bar.close()

    return cb


def simulate(
    scene_path: str | Path,
    out_dir: str | Path,
    timeline_path: str | Path | None = None,
    fields_path: str | Path | None = None,
    arch: str | None = None,
    progress: bool | Callable[[int, int], None] = False,
    source: str = "physchoreo simulate",
    extra: dict | None = None,
) -> dict:
    """`physchoreo simulate`: writes trajectory.npz and report.json into ``out_dir`` (and
    last_good_state.npz after a divergence); returns the report. ``progress``: True for a frame
    bar on stderr, or a callback ``(frame, n_frames)``."""
    from .pipeline import fields_for, prepare

    t_start = time.perf_counter()
    inputs = load_inputs(scene_path, timeline_path)
    for w in inputs.warnings:
        print(f"warning: {w}", file=sys.stderr)
    # the fill's bar (shown when it runs long) goes with the frame bar: none when quiet
    prep = prepare(inputs.scene, timeline=inputs.timeline, progress=None if progress else False)
    t0 = time.perf_counter()
    fields, _ = fields_for(prep, fields_path)
    t_predict = time.perf_counter() - t0
    scene = prep.scene
    cb = progress if callable(progress) else progress_bar(scene.sim.n_frames, bool(progress))
    outcome = run_rollout(scene, prep.particles, fields, inputs.timeline, arch=arch, progress=cb)
    report = build_report(
        scene,
        prep.particles,
        outcome,
        timeline_path=inputs.timeline_path,
        wall_s=time.perf_counter() - t_start,
        timings={
            "predict_s": float(t_predict),
            "fill_s": float(prep.timings["fill_s"]),
            "fill_cached": bool(prep.timings.get("fill_cached")),
        },
        source=source,
        extra=extra,
    )
    write_run(out_dir, prep.particles, outcome, report)
    from engine.domain import wall_warning

    wall_line = wall_warning(report.get("walls"), fitted=scene.sim.domain is None)
    if wall_line:
        print(f"warning: {wall_line}", file=sys.stderr)
    return report
