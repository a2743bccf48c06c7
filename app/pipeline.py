"""The headless pipeline behind `predict` and `simulate`: scene -> particles -> fields -> rollout."""

from __future__ import annotations

import logging
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from engine.assemble import assemble_fields, needs_prediction, part_prompts
from engine.fields import Fields, ParticleSet
from engine.loader import load_scene
from engine.materials import MATERIALS
from engine.meshes import MeshError, load_object_mesh
from engine.particles import fill_scene
from engine.scene import Scene
from engine.yamlio import InputError, Problem

from .io import write_json_atomic, write_npz_atomic

log = logging.getLogger("physchoreo")
logging.getLogger("trimesh").setLevel(logging.ERROR)


@dataclass
class Prepared:
    scene: Scene
    meshes: list
    particles: ParticleSet
    timings: dict


def prepare(scene: Scene | str | Path) -> Prepared:
    """Load meshes and fill particles."""
    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    t0 = time.perf_counter()
    meshes = []
    for i, obj in enumerate(scene.objects):
        try:
            meshes.append(load_object_mesh(obj))
        except MeshError as exc:
            raise InputError([Problem(str(scene.path), None, f"objects[{i}].mesh", str(exc))]) from None
    t1 = time.perf_counter()
    particles = fill_scene(scene, meshes)
    scene = _apply_paint_sidecar(scene, particles)
    t2 = time.perf_counter()
    if particles.n > scene.sim.max_particles:
        raise InputError(
            [
                Problem(
                    str(scene.path),
                    None,
                    "sim.grid",
                    f"the scene fills {particles.n} particles, more than sim.max_particles = "
                    f"{scene.sim.max_particles}; lower sim.grid or raise sim.max_particles",
                )
            ]
        )
    for w in particles.warnings:
        print(f"warning: {w}", file=sys.stderr)
    return Prepared(scene, meshes, particles, {"mesh_s": t1 - t0, "fill_s": t2 - t1})


def _apply_paint_sidecar(scene: Scene, particles: ParticleSet) -> Scene:
    """Parts painted in the viewer (SCENE.paint.npz beside the scene) become real parts here too,
    so `simulate`, `predict` and timelines see them as the viewer does."""
    from app.viewer.files import apply_paint, load_paint, paint_path, scene_with_painted

    paint = load_paint(paint_path(scene.path))
    if paint is None:
        return scene
    return scene_with_painted(scene, apply_paint(particles, paint))


def predict_particles(scene: Scene, particles: ParticleSet, checkpoint=None) -> dict[str, np.ndarray]:
    """Run the predictor object by object: per-particle material, E, nu, rho and the assignment."""
    from app.predictor.api import predict_object

    prompts = part_prompts(scene, particles)
    n = particles.n
    out: dict[str, np.ndarray] = {
        "material": np.zeros(n, np.int8),
        "E": np.zeros(n, np.float32),
        "nu": np.zeros(n, np.float32),
        "rho": np.zeros(n, np.float32),
    }
    assign_blocks = []
    all_prompts: list[str] = []
    for oi, oname in enumerate(particles.object_names):
        sel = np.flatnonzero(particles.object == oi)
        obj_parts = [k for k, pn in enumerate(particles.part_names) if pn.startswith(oname + "/")]
        local = {k: j for j, k in enumerate(obj_parts)}
        part_index = np.array([local[int(p)] for p in particles.part[sel]], dtype=np.int32)
        obj = scene.object(oname)
        res = predict_object(
            particles.x[sel],
            part_index,
            prompts[oname],
            obj.prompt if obj is not None else None,
            checkpoint=checkpoint,
        )
        for key in ("material", "E", "nu", "rho"):
            out[key][sel] = res[key]
        assign_blocks.append((sel, len(all_prompts), res["assignment"]))
        all_prompts += prompts[oname]
    A = np.zeros((n, len(all_prompts)), np.float32)
    for sel, off, a in assign_blocks:
        A[sel, off : off + a.shape[1]] = a
    out["assignment"] = A
    out["prompts"] = np.array(all_prompts)
    return out


def fields_for(
    prep: Prepared, fields_path: str | Path | None = None, checkpoint=None
) -> tuple[Fields, dict | None]:
    """Fields for a prepared scene: from a fields.npz, else predicted where the scene leaves values open."""
    scene, ps = prep.scene, prep.particles
    predicted = None
    if fields_path is not None:
        predicted = load_fields_npz(fields_path, ps)
    elif needs_prediction(scene, ps):
        predicted = predict_particles(scene, ps, checkpoint=checkpoint)
    return assemble_fields(scene, ps, predicted), predicted


def load_fields_npz(path: str | Path, ps: ParticleSet) -> dict[str, np.ndarray]:
    """Read fields.npz and carry it onto the particles by nearest point (same scene, any sampling)."""
    from scipy.spatial import cKDTree

    path = Path(path)
    try:
        z = np.load(path, allow_pickle=False)
        pts = z["points"]
        data = {k: z[k] for k in ("material", "E", "nu", "rho")}
    except FileNotFoundError:
        raise InputError([Problem(str(path), None, "", "file not found")]) from None
    except Exception as exc:
        raise InputError(
            [Problem(str(path), None, "", f"not a fields.npz with points, material, E, nu, rho ({exc})")]
        ) from None
    _, nn = cKDTree(pts).query(ps.x, k=1)
    return {k: v[nn] for k, v in data.items()}


def predict(scene_path: str | Path, out: str | Path, arch=None, checkpoint=None) -> dict:
    """`physchoreo predict`: fill the scene and write fields.npz (explicit values kept)."""
    prep = prepare(scene_path)
    ps = prep.particles
    pred = predict_particles(prep.scene, ps, checkpoint=checkpoint)
    f = assemble_fields(prep.scene, ps, pred)
    arrays = dict(
        points=ps.x.astype(np.float32),
        object=ps.object.astype(np.int32),
        object_names=np.array(ps.object_names),
        part=ps.part.astype(np.int32),
        part_names=np.array(ps.part_names),
        surface=ps.surface.astype(bool),
        material=f.material.astype(np.int8),
        material_names=np.array(MATERIALS),
        E=f.E.astype(np.float32),
        nu=f.nu.astype(np.float32),
        rho=f.rho.astype(np.float32),
        assignment=pred["assignment"].astype(np.float32),
        prompts=pred["prompts"],
    )
    write_npz_atomic(out, **arrays)  # type: ignore[arg-type]  # keys never include 'compressed'
    return arrays


def _progress_bar(n_frames: int, enabled: bool):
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


def write_rollout(out_dir: Path, ps: ParticleSet, res) -> None:
    """trajectory.npz per INTERFACES.md (atomic)."""
    write_npz_atomic(
        out_dir / "trajectory.npz",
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


def write_last_good_state(path: Path, last_good) -> None:
    """The NaN guard's dump: the last finite solver state (arrays) and its frame index."""
    frame, sim_state, _ctrl_state = last_good
    arrays = {k: np.asarray(v) for k, v in sim_state.items() if isinstance(v, np.ndarray)}
    write_npz_atomic(path, frame=np.int32(frame), **arrays)  # type: ignore[arg-type]  # state keys only


def simulate(
    scene_path: str | Path,
    out_dir: str | Path,
    timeline_path: str | Path | None = None,
    fields_path: str | Path | None = None,
    arch: str | None = None,
    progress: bool = False,
) -> dict:
    """`physchoreo simulate`: writes trajectory.npz and report.json; returns the report."""
    t_start = time.perf_counter()
    out_dir = Path(out_dir)
    scene = load_scene(scene_path)
    timeline = None
    if timeline_path is not None:
        from timeline.loader import load_timeline

        timeline = load_timeline(timeline_path, scene)
        for w in getattr(timeline, "warnings", ()) or ():
            print(f"warning: {w}", file=sys.stderr)
    prep = prepare(scene)
    ps = prep.particles
    t0 = time.perf_counter()
    fields, _ = fields_for(prep, fields_path)
    t_predict = time.perf_counter() - t0

    from engine.control import StaticController
    from engine.rollout import rollout
    from engine.simulation import make_simulation

    extra_materials = set()
    if timeline is not None:
        extra_materials = set(timeline.materials_used())
    t0 = time.perf_counter()
    sim = make_simulation(ps, fields, scene, materials_used=extra_materials, arch=arch or scene.sim.arch)
    t_build = time.perf_counter() - t0
    controller: Any
    if timeline is not None:
        from timeline.schedule import TimelineController

        controller = TimelineController(timeline, ps, fields, scene)
    else:
        controller = StaticController(ps, fields, scene)
    res = rollout(
        sim,
        controller,
        scene.sim.duration,
        scene.sim.fps,
        progress=_progress_bar(scene.sim.n_frames, progress),
    )
    out_dir.mkdir(parents=True, exist_ok=True)
    write_rollout(out_dir, ps, res)
    if res.diverged and getattr(res, "last_good_state", None):
        write_last_good_state(out_dir / "last_good_state.npz", res.last_good_state)
    stats = dict(res.stats)
    report = {
        "scene": str(scene.path),
        "timeline": str(Path(timeline_path).resolve()) if timeline_path else None,
        "frames": int(len(res.times)),
        "particles": int(ps.n),
        "grid": int(scene.sim.grid),
        "c_max": scene.sim.c_max,
        "bound": scene.sim.bound,
        "cfl": scene.sim.cfl,
        "spacing": float(ps.spacing),
        "domain": ps.domain.tolist() if ps.domain is not None else None,
        "wall_s": float(time.perf_counter() - t_start),
        "compile_s": float(stats.get("compile_s", 0.0)),
        "sim_wall_s": float(stats.get("wall_s", 0.0)),
        "predict_s": float(t_predict),
        "fill_s": float(prep.timings["fill_s"]),
        "build_s": float(t_build),
        "steps": int(stats.get("steps", 0)),
        "dt_min": stats.get("dt_min"),
        "dt_max": stats.get("dt_max"),
        "scale_min": stats.get("scale_min"),
        "diverged": res.diverged if res.diverged else False,
        "backend": sim.built.get("backend", "cpu") if hasattr(sim, "built") else "cpu",
        "built": getattr(sim, "built", {}),
        "warnings": list(ps.warnings),
        "events": list(getattr(controller, "events", []) or []),
    }
    for k, v in stats.items():
        report.setdefault(k, v)
    write_json_atomic(out_dir / "report.json", report)
    return report
