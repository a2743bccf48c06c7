"""The viewer's state without a browser: one :class:`Studio` per scene being authored.

A Studio holds the scene's particles (with painted part labels), prompts, fields (explicit values
plus predictions), keyframes, the last rollout with its checkpoints, and the export. Its parts
live in separate modules: the selection (:mod:`.selection`), the edits with autosave and undo
(:mod:`.edits`: prompts into the scene YAML, painted parts into ``SCENE.paint.npz``, keyframes
into the timeline YAML, ``--timeline`` or else ``SCENE.timeline.yaml``), and the background jobs
(:mod:`.jobs`: simulate, re-simulate from a checkpoint, export). A new Studio on the same files
restores every part, prompt and keyframe. The viser glue (:mod:`.app`) only calls these methods.

Thread safety: edits and the background jobs take ``self.lock``; a job works on copies of what it
needs, so the user can keep editing while it runs.
"""

from __future__ import annotations

import dataclasses
import hashlib
import re
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from engine.fields import Fields, ParticleSet
from engine.scene import PartSpec, Scene

from . import files
from .colors import Legend, colorize, part_summary
from .edits import NAME_RE, EditsMixin, Snapshot
from .jobs import CHECKPOINT_BUDGET_MB, Cancelled, Job, JobsMixin, checkpoint_budget_bytes
from .keyframes import sort_keyframes
from .selection import SelectionMixin
from .tracks import UndoStack


def keyword_predict(
    x: np.ndarray, part_index: np.ndarray, prompts: list[str], global_prompt: str | None, **_: Any
) -> dict:
    """Stand-in for app.predictor.api.predict_object when the trained predictor is missing: the
    first material name of the handbook table found in each part's prompt (else the global
    prompt), at the middle of its ranges (geometric for E and rho); no match: elastic defaults.
    The assignment is each point's own part."""
    from app.predictor.materials_table import TABLE, lookup_names
    from engine.materials import DEFAULT_PROPS, MATERIAL_ID

    names = sorted(lookup_names(), key=lambda p: -len(p[0]))

    def one(text: str | None):
        t = (text or "").lower()
        for phrase, i in names:
            if re.search(r"\b" + re.escape(phrase.lower()) + r"\b", t):
                m = TABLE[i]
                return (
                    MATERIAL_ID[m.tag],
                    float(np.sqrt(m.E[0] * m.E[1])),
                    0.5 * (m.nu[0] + m.nu[1]),
                    float(np.sqrt(m.rho[0] * m.rho[1])),
                )
        return None

    n = len(x)
    out: dict[str, np.ndarray] = {k: np.zeros(n, np.float32) for k in ("E", "nu", "rho")}
    out["material"] = np.zeros(n, np.int8)
    for k, p in enumerate(prompts):
        v = one(p) or one(global_prompt)
        if v is None:
            d = DEFAULT_PROPS["elastic"]
            v = (MATERIAL_ID["elastic"], d[0], d[1], d[2])
        sel = part_index == k
        out["material"][sel] = v[0]
        out["E"][sel], out["nu"][sel], out["rho"][sel] = v[1], v[2], v[3]
    A = np.zeros((n, max(len(prompts), 1)), np.float32)
    A[np.arange(n), np.clip(part_index, 0, A.shape[1] - 1)] = 1.0
    out["assignment"] = A
    return out


class _DefaultPredictor:
    """app.predictor.api.predict_object when it and its checkpoint are there, else
    keyword_predict (the reason is kept in ``name``, which the Parts panel shows)."""

    def __init__(self) -> None:
        self.name = "app.predictor.api.predict_object"
        self._fn: Callable | None = None

    def __call__(self, x, part_index, prompts, global_prompt, **kw: Any) -> dict:
        if self._fn is None:
            try:
                from app.predictor.api import predict_object  # type: ignore[import-not-found]

                self._fn = predict_object
            except ImportError as exc:
                self._fn, self.name = keyword_predict, f"keyword table (predictor unavailable: {exc})"
        try:
            return self._fn(x, part_index, prompts, global_prompt, **kw)
        except FileNotFoundError as exc:  # no trained checkpoint shipped yet
            self._fn, self.name = keyword_predict, f"keyword table ({exc})"
            return self._fn(x, part_index, prompts, global_prompt, **kw)


def default_predictor() -> tuple[Callable, str]:
    """(predict_object, name): the trained predictor, falling back to keyword_predict."""
    p = _DefaultPredictor()
    return p, p.name


class Studio(SelectionMixin, EditsMixin, JobsMixin):
    """One scene being authored. See the module docstring."""

    def __init__(
        self,
        scene_path: str | Path,
        timeline_path: str | Path | None = None,
        *,
        predictor: Callable | None = None,
        autosave: bool = True,
        arch: str | None = None,
        out_dir: str | Path | None = None,
        prep: Any = None,
    ):
        """``prep``: the scene's app.pipeline.Prepared when the caller filled it already (the
        viewer fills in a background thread with a progress bar, jobs.fill_scene_files); else
        the scene is filled here."""
        from engine.loader import load_scene

        self.lock = threading.RLock()
        self.scene_path = Path(scene_path).resolve()
        self.folder = self.scene_path.parent
        self.base_scene: Scene = load_scene(self.scene_path)
        # The command line may name a timeline anywhere (the user typed it); the browser may not.
        self.timeline_path = (
            Path(timeline_path).resolve() if timeline_path else files.default_timeline_path(self.scene_path)
        )
        self.paint_path = files.paint_path(self.scene_path)
        self.out_dir = (
            files.safe_path(self.folder, out_dir, "output folder")
            if out_dir
            else files.default_output_dir(self.scene_path)
        )
        self.autosave = autosave
        self.arch = arch or self.base_scene.sim.arch
        if predictor is None:
            predictor, _ = default_predictor()
        self._predict_object = predictor
        self.messages: list[str] = []
        self.saves: dict[str, int] = {"scene": 0, "paint": 0, "timeline": 0}
        self.version = 0  # bumps on every change of particles' labels or fields
        self.sim_job = Job("simulate")
        self.export_job = Job("export")
        self.fill_job = Job("fill")
        self.exports: dict[str, Path] = {}
        #: called (from the job's thread) when a background job ends; the GUI sets it
        self.on_job_end: Callable[[Job], None] | None = None
        #: called (from the simulate thread) with each frame as soon as it is computed
        self.on_frame: Callable[[int, np.ndarray], None] | None = None
        if prep is None:
            from .jobs import fill_scene_files

            prep = fill_scene_files(self.base_scene, self.timeline_path, None)
        self._adopt(self.base_scene, prep)

    def _adopt(self, scene: Scene, prep: Any) -> None:
        """Take the particles of a complete fill of `scene` (``prep``: app.pipeline.Prepared):
        parts, prompts, paint and keyframes from the files, fresh predictions, no rollout, a new
        history. On an error the Studio is left as it was."""
        saved = dict(self.__dict__)
        try:
            with self.lock:
                self._adopt_now(scene, prep)
        except BaseException:
            self.__dict__.clear()
            self.__dict__.update(saved)
            raise

    def _adopt_now(self, scene: Scene, prep: Any) -> None:
        from engine.assemble import part_specs

        self.base_scene = scene
        self.prep = prep
        self.particles: ParticleSet = prep.particles
        self.mesh_part_names = list(self.particles.part_names)
        self.painted: dict[str, str] = {}
        self.object_prompts: dict[str, str | None] = {o.name: o.prompt for o in scene.objects}
        self.part_prompts: dict[str, str] = {}
        for name, spec in zip(self.particles.part_names, part_specs(scene, self.particles), strict=True):
            self.part_prompts[name] = spec.prompt or ""
        self.selection = np.zeros(0, np.int64)
        self.history = UndoStack()
        self._edit_depth = 0
        self._load_paint()
        self.keyframes: list[dict] = sort_keyframes(files.load_timeline_data(self.timeline_path))
        if self.keyframes:
            self.timeline()  # check it now: a bad file is an InputError at start, with its lines
        # fields: predictions per object, keyed by what they were computed from
        self._pred: dict[str, dict] = {}
        self._pred_sig: dict[str, str] = {}
        self.fields: Fields = None  # type: ignore[assignment]  # set by predict() just below
        self.predicted_objects: list[str] = []
        self.predict()
        # rollout
        self.result: Any = None
        self.store: Any = None
        self._sim: Any = None
        self._sim_key: tuple | None = None
        self.last_resim_frame: int | None = None
        self.last_report: dict | None = None
        self.wall_warning: str | None = None

    @property
    def predictor_name(self) -> str:
        p = self._predict_object
        return str(getattr(p, "name", None) or getattr(p, "__name__", "custom"))

    # ------------------------------------------------------------------ scene with edits
    @property
    def scene(self) -> Scene:
        """The scene with the edited prompts and the painted parts (in memory only)."""
        objs = []
        for o in self.base_scene.objects:
            parts = []
            names = [n.split("/", 1)[1] for n in self.particles.part_names if n.split("/", 1)[0] == o.name]
            for pname in names:
                full = f"{o.name}/{pname}"
                spec = o.part(pname)
                if (
                    spec is None
                    and len(o.parts) == 1
                    and len(self.mesh_part_names_of(o.name)) == 1
                    and full not in self.painted
                ):
                    spec = o.parts[0]
                prompt = self.part_prompts.get(full) or None
                spec = (
                    PartSpec(name=pname, prompt=prompt)
                    if spec is None
                    else dataclasses.replace(spec, name=pname, prompt=prompt)
                )
                parts.append(spec)
            objs.append(dataclasses.replace(o, parts=tuple(parts), prompt=self.object_prompts.get(o.name)))
        return dataclasses.replace(self.base_scene, objects=tuple(objs))

    def mesh_part_names_of(self, obj: str) -> list[str]:
        return [n for n in self.mesh_part_names if n.split("/", 1)[0] == obj]

    @property
    def part_names(self) -> list[str]:
        return list(self.particles.part_names)

    def targets(self) -> list[str]:
        """Keyframe targets: "*", each object, each object/part (painted parts included)."""
        out = ["*"]
        for o in self.particles.object_names:
            out.append(o)
            out += [n for n in self.particles.part_names if n.split("/", 1)[0] == o]
        return out

    def part_counts(self) -> dict[str, int]:
        c = np.bincount(self.particles.part, minlength=len(self.particles.part_names))
        return {n: int(c[i]) for i, n in enumerate(self.particles.part_names)}

    # ------------------------------------------------------------------ prediction
    def _object_signature(self, oi: int, scene: Scene) -> str:
        ps = self.particles
        sel = ps.object == oi
        name = ps.object_names[oi]
        h = hashlib.sha1()
        h.update(np.ascontiguousarray(ps.part[sel]).tobytes())
        obj = scene.object(name)
        h.update(
            repr(
                (
                    obj.prompt if obj else None,
                    [(p.name, p.prompt, p.material, p.E, p.nu, p.rho) for p in (obj.parts if obj else ())],
                )
            ).encode()
        )
        return h.hexdigest()

    def stale_objects(self) -> list[str]:
        """Objects whose parts or prompts changed since their last prediction."""
        scene = self.scene
        return [
            n
            for oi, n in enumerate(self.particles.object_names)
            if self._pred_sig.get(n) != self._object_signature(oi, scene)
        ]

    def predict(self, force: bool = False) -> list[str]:
        """Re-run the predictor for the objects whose parts or prompts changed (all with force),
        then reassemble the fields (explicit scene values win). Returns the objects predicted."""
        from engine.assemble import assemble_fields, part_prompts, part_specs

        with self.lock:
            scene = self.scene
            ps = self.particles
            prompts = part_prompts(scene, ps)
            specs = part_specs(scene, ps)
            done = []
            for oi, oname in enumerate(ps.object_names):
                sig = self._object_signature(oi, scene)
                if not force and self._pred_sig.get(oname) == sig:
                    continue
                sel = np.flatnonzero(ps.object == oi)
                obj_parts = [k for k, pn in enumerate(ps.part_names) if pn.split("/", 1)[0] == oname]
                local = {k: j for j, k in enumerate(obj_parts)}
                part_index = np.array([local[int(p)] for p in ps.part[sel]], dtype=np.int32)
                need = any(not specs[k].explicit for k in obj_parts)
                if need:
                    obj = scene.object(oname)
                    res = self._predict_object(
                        ps.x[sel], part_index, prompts[oname], obj.prompt if obj else None
                    )
                    res = {k: np.asarray(v) for k, v in res.items() if k != "prompts"}
                else:  # every part explicit: nothing to predict, one-hot assignment
                    A = np.zeros((sel.size, len(obj_parts)), np.float32)
                    A[np.arange(sel.size), part_index] = 1.0
                    res = {
                        "material": np.zeros(sel.size, np.int8),
                        "E": np.zeros(sel.size, np.float32),
                        "nu": np.zeros(sel.size, np.float32),
                        "rho": np.zeros(sel.size, np.float32),
                        "assignment": A,
                    }
                self._pred[oname] = {"sel": sel, "prompts": list(prompts[oname]), "need": need, **res}
                self._pred_sig[oname] = sig
                if need:
                    done.append(oname)
            self.fields = assemble_fields(scene, ps, self._predicted_arrays())
            self.predicted_objects = done
            self.version += 1
            return done

    def _predicted_arrays(self) -> dict[str, np.ndarray]:
        ps = self.particles
        out: dict[str, np.ndarray] = {
            "material": np.zeros(ps.n, np.int8),
            "E": np.zeros(ps.n, np.float32),
            "nu": np.zeros(ps.n, np.float32),
            "rho": np.zeros(ps.n, np.float32),
        }
        for p in self._pred.values():
            for k in out:
                out[k][p["sel"]] = p[k]
        return out

    def assignment(self) -> tuple[np.ndarray, list[str]]:
        """(N, K) each particle's distribution over the part prompts, and the K prompts."""
        ps = self.particles
        prompts: list[str] = []
        blocks = []
        for oname in ps.object_names:
            p = self._pred.get(oname)
            if p is None:
                continue
            blocks.append((p["sel"], len(prompts), p["assignment"]))
            prompts += [f"{oname}: {q}" for q in p["prompts"]]
        A = np.zeros((ps.n, len(prompts)), np.float32)
        for sel, off, a in blocks:
            A[sel, off : off + a.shape[1]] = a
        return A, prompts

    def colors(self, mode: str) -> tuple[np.ndarray, Legend]:
        """Colours of the rest particles for a colour mode of the Fields panel."""
        with self.lock:
            f = self.fields
            ps = self.particles
            A, prompts = self.assignment() if mode == "assignment" else (None, None)
            return colorize(
                mode,
                part=ps.part,
                part_names=ps.part_names,
                material=f.material,
                E=f.E,
                nu=f.nu,
                rho=f.rho,
                assignment=A,
                prompts=prompts,
            )

    def summary(self) -> list[dict]:
        with self.lock:
            f = self.fields
            return part_summary(self.particles.part_names, self.particles.part, f.material, f.E, f.nu, f.rho)

    def part_predictions(self) -> dict[str, dict]:
        """Per predicted part ("object/part"): the predictor's row for its prompt (material, its
        probability, the simulator model's probability, the next two alternatives, source)."""
        out: dict[str, dict] = {}
        with self.lock:
            names = self.particles.part_names
            for oname, pred in self._pred.items():
                rows = list(pred.get("parts", ()))
                obj_parts = [n for n in names if n.split("/", 1)[0] == oname]
                if pred.get("need") and len(rows) == len(obj_parts):
                    out.update({n: dict(r) for n, r in zip(obj_parts, rows, strict=True)})
        return out

    # ------------------------------------------------------------------ timeline
    def schedule(self, target: str, substeps: int = 4) -> dict[str, np.ndarray]:
        """Plot data of the schedule: t, E(t) of `target`, E'(t) and the bound's s(t)."""
        from .keyframes import schedule_series

        with self.lock:
            tl = self.timeline()
            sim = self.base_scene.sim
            return schedule_series(
                tl, self.particles, self.fields, self.scene, target, sim.duration, sim.fps, substeps
            )

    def frame_colors(self, mode: str) -> tuple[list[np.ndarray], Legend]:
        """Per frame of the last rollout, the colours of a colour mode (one range for all frames)."""
        with self.lock:
            res = self.result
            ps = self.particles
            if res is None:
                return [], Legend(mode)
            A, prompts = self.assignment() if mode == "assignment" else (None, None)
            out = []
            leg = Legend(mode)
            allv = {"E": res.E, "nu": res.nu, "rho": res.rho}.get(mode)
            for i in range(len(res.times)):
                c, leg = colorize(
                    mode,
                    part=ps.part,
                    part_names=ps.part_names,
                    material=res.material[i],
                    E=res.E[i],
                    nu=res.nu[i],
                    rho=res.rho[i],
                    assignment=A,
                    prompts=prompts,
                    value_range_of=allv,
                )
                out.append(c)
            return out, leg


__all__ = [
    "CHECKPOINT_BUDGET_MB",
    "NAME_RE",
    "Cancelled",
    "Job",
    "Snapshot",
    "Studio",
    "checkpoint_budget_bytes",
    "default_predictor",
    "keyword_predict",
]
