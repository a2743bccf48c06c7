"""The headless pipeline behind `predict` and `simulate`: scene -> particles -> fields.

The rollout and its files are the run service (app/run.py); ``simulate`` is re-exported here."""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from engine import fill_cache
from engine.assemble import assemble_fields, needs_prediction, part_prompts
from engine.fields import Fields, ParticleSet
from engine.loader import load_scene
from engine.materials import MATERIALS
from engine.meshes import MeshError, load_object_mesh
from engine.particles import fill_scene
from engine.scene import Scene
from engine.yamlio import InputError, Problem

from .io import write_npz_atomic
from .run import simulate, write_last_good_state, write_rollout  # noqa: F401  (the run service, re-exported)

log = logging.getLogger("physchoreo")
logging.getLogger("trimesh").setLevel(logging.ERROR)


@dataclass
class Prepared:
    scene: Scene
    meshes: Sequence  # the ObjectMesh of each object, read on first use when the fill was cached
    particles: ParticleSet
    timings: dict


def prepare(scene: Scene | str | Path, timeline=None, progress=None) -> Prepared:
    """Load meshes and fill particles (timeline: its impulses and accelerations widen the fitted
    domain; progress: engine.particles.fill_scene's callback (fraction, what) -> False to cancel,
    None for a bar on stderr when the fill runs long)."""
    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    t0 = time.perf_counter()
    key = fill_cache.fill_key(scene, timeline)
    particles = fill_cache.load(key)
    cached = particles is not None
    meshes: Sequence = _Meshes(scene)  # with a cached fill, read only when asked for
    if particles is None:
        meshes = list(meshes)
        t1 = time.perf_counter()
        particles = fill_scene(scene, meshes, timeline=timeline, progress=progress)
        fill_cache.store(key, particles)
    else:
        t1 = time.perf_counter()
    scene = _apply_paint_sidecar(scene, particles)
    t2 = time.perf_counter()
    if particles.n > scene.sim.max_particles:
        raise InputError([_too_many_particles(scene, particles)])
    for w in particles.warnings:
        print(f"warning: {w}", file=sys.stderr)
    return Prepared(scene, meshes, particles, {"mesh_s": t1 - t0, "fill_s": t2 - t1, "fill_cached": cached})


def _load_meshes(scene: Scene) -> list:
    meshes = []
    for i, obj in enumerate(scene.objects):
        try:
            meshes.append(load_object_mesh(obj))
        except MeshError as exc:
            raise InputError([Problem(str(scene.path), None, f"objects[{i}].mesh", str(exc))]) from None
    return meshes


class _Meshes(Sequence):
    """The scene's meshes (engine.meshes.ObjectMesh), read on first use."""

    def __init__(self, scene: Scene):
        self._scene = scene
        self._meshes: list | None = None

    def _get(self) -> list:
        if self._meshes is None:
            self._meshes = _load_meshes(self._scene)
        return self._meshes

    def __getitem__(self, i):  # type: ignore[override]
        return self._get()[i]

    def __len__(self) -> int:
        return len(self._get())


def _too_many_particles(scene: Scene, particles: ParticleSet) -> Problem:
    """The max_particles refusal, naming what to change: the explicit sim.spacing or sim.grid
    (leaving both out lets the spacing follow the objects' sizes, within the limit), else the
    objects' sizes."""
    sim = scene.sim
    head = (
        f"the scene fills {particles.n} particles at spacing {particles.spacing * 1000:.3g} mm, more "
        f"than sim.max_particles = {sim.max_particles}"
    )
    auto = "or leave sim.spacing and sim.grid out (the spacing then follows the objects' sizes)"
    if sim.spacing:
        field, fix = "sim.spacing", f"raise sim.spacing, {auto}, or raise sim.max_particles"
    elif not sim.fit_spacing:
        field, fix = "sim.grid", f"lower sim.grid, {auto}, or raise sim.max_particles"
    else:
        field = "sim.max_particles"
        fix = (
            "give the objects smaller sizes (size or scale), set a larger sim.spacing, "
            "or raise sim.max_particles"
        )
    return Problem(str(scene.path), None, field, f"{head}; {fix}")


def _apply_paint_sidecar(scene: Scene, particles: ParticleSet) -> Scene:
    """Parts painted in the viewer (SCENE.paint.npz beside the scene) become real parts here too,
    so `simulate`, `predict` and timelines see them as the viewer does."""
    from engine.paint import apply_paint, load_paint, paint_path, scene_with_painted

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
    prompt_rows: list[dict] = []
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
        rows = list(res.get("parts") or [])  # per prompt: material, probability, alternatives
        prompt_rows += rows if len(rows) == len(prompts[oname]) else [{}] * len(prompts[oname])
    A = np.zeros((n, len(all_prompts)), np.float32)
    for sel, off, a in assign_blocks:
        A[sel, off : off + a.shape[1]] = a
    out["assignment"] = A
    out["prompts"] = np.array(all_prompts)
    from app.predictor.grounding import prompt_arrays

    out.update(prompt_arrays(prompt_rows))  # how sure the predictor is, per prompt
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
        **{k: v for k, v in pred.items() if k.startswith("prompt_")},
    )
    write_npz_atomic(out, **arrays)  # type: ignore[arg-type]  # keys never include 'compressed'
    return arrays
