"""The viewer's state and every edit it supports, without a browser.

A :class:`Studio` holds one scene: its particles (with painted part labels), prompts, fields
(explicit values plus predictions), keyframes, the last rollout with its checkpoints, and the
export. Each edit is saved at once (autosave, atomic writes): prompts of the mesh's parts into
the scene YAML, painted parts into ``SCENE.paint.npz`` (format in :mod:`.files`), keyframes into
the timeline YAML (``--timeline``, else ``SCENE.timeline.yaml``). A new Studio on the same files
restores every part, prompt and keyframe. The viser glue (:mod:`.app`) only calls these methods.

Thread safety: edits and the background jobs (simulate, export) take ``self.lock``; a job works on
copies of what it needs, so the user can keep editing while it runs.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import re
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from engine.fields import Fields, ParticleSet
from engine.scene import PartSpec, Scene
from engine.yamlio import InputError, Problem

from . import files
from .colors import Legend, colorize, part_summary
from .keyframes import make_keyframe, sort_keyframes
from .selection import CameraView, brush_select, rect_select

NAME_RE = re.compile(r"^[A-Za-z0-9_-]+$")
#: Memory the re-simulation checkpoints may hold (MiB; PHYSCHOREO_CHECKPOINT_MB overrides): beyond
#: it they are kept every k-th frame, and an edit re-simulates from the checkpoint before it.
CHECKPOINT_BUDGET_MB = 1024.0


def checkpoint_budget_bytes() -> float:
    try:
        mb = float(os.environ.get("PHYSCHOREO_CHECKPOINT_MB", CHECKPOINT_BUDGET_MB))
    except ValueError:
        mb = CHECKPOINT_BUDGET_MB
    return max(mb, 1e-3) * 2**20


class Cancelled(Exception):
    """Raised inside a background job when the user pressed Cancel."""


@dataclass
class Job:
    """A background job's status as the GUI shows it."""

    kind: str = ""  #: "simulate" | "export"
    state: str = "idle"  #: idle | running | done | cancelled | failed | diverged
    progress: float = 0.0  #: 0..1
    message: str = ""
    started: float = 0.0
    finished: float = 0.0
    result: Any = None
    cancel: threading.Event = field(default_factory=threading.Event)
    thread: threading.Thread | None = None

    @property
    def running(self) -> bool:
        return self.state == "running"


def _problem(msg: str, field_: str = "") -> InputError:
    return InputError([Problem("viewer", None, field_, msg)])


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


class Studio:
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
    ):
        from app.pipeline import prepare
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
        self.prep = prepare(self.base_scene)
        self.particles: ParticleSet = self.prep.particles
        self.mesh_part_names = list(self.particles.part_names)
        self.painted: dict[str, str] = {}
        self.object_prompts: dict[str, str | None] = {o.name: o.prompt for o in self.base_scene.objects}
        self.part_prompts: dict[str, str] = {}
        from engine.assemble import part_specs

        for name, spec in zip(
            self.particles.part_names, part_specs(self.base_scene, self.particles), strict=True
        ):
            self.part_prompts[name] = spec.prompt or ""
        self.selection = np.zeros(0, np.int64)
        self.messages: list[str] = []
        self.saves: dict[str, int] = {"scene": 0, "paint": 0, "timeline": 0}
        self._load_paint()
        self.keyframes: list[dict] = sort_keyframes(files.load_timeline_data(self.timeline_path))
        if self.keyframes:
            self.timeline()  # check it now: a bad file is an InputError at start, with its lines
        # fields: predictions per object, keyed by what they were computed from
        self._pred: dict[str, dict] = {}
        self._pred_sig: dict[str, str] = {}
        self.fields: Fields = None  # type: ignore[assignment]  # set by predict() just below
        self.predicted_objects: list[str] = []
        self.version = 0  # bumps on every change of particles' labels or fields
        self.predict()
        # rollout
        self.result: Any = None
        self.store: Any = None
        self._sim: Any = None
        self._sim_key: tuple | None = None
        self.last_resim_frame: int | None = None
        self.sim_job = Job("simulate")
        self.export_job = Job("export")
        self.exports: dict[str, Path] = {}
        #: called (from the job's thread) when a background job ends; the GUI sets it
        self.on_job_end: Callable[[Job], None] | None = None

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

    # ------------------------------------------------------------------ paint
    def _load_paint(self) -> None:
        paint = files.load_paint(self.paint_path)
        if paint is None:
            return
        for full, prompt in files.apply_paint(self.particles, paint).items():
            self.painted[full] = prompt
            self.part_prompts[full] = prompt
        self._drop_empty_painted()

    def select(self, idx: np.ndarray, mode: str = "add") -> int:
        """Change the selection: mode "replace", "add" or "remove". Returns its size."""
        idx = np.unique(np.asarray(idx, np.int64))
        with self.lock:
            if mode == "replace":
                self.selection = idx
            elif mode == "remove":
                self.selection = np.setdiff1d(self.selection, idx)
            else:
                self.selection = np.union1d(self.selection, idx)
            return int(self.selection.size)

    def select_rect(self, cam: CameraView, lo, hi, mode: str = "add", visible_only: bool = True) -> int:
        sp = self.particles.spacing
        return self.select(rect_select(self.particles.x, cam, lo, hi, visible_only, sp), mode)

    def select_brush(
        self, cam: CameraView, center, radius: float, mode: str = "add", visible_only: bool = True
    ) -> int:
        sp = self.particles.spacing
        return self.select(brush_select(self.particles.x, cam, center, radius, visible_only, sp), mode)

    def clear_selection(self) -> None:
        with self.lock:
            self.selection = np.zeros(0, np.int64)

    def new_part(self, name: str, prompt: str) -> str:
        """Make the selected particles a new part of the object most of them belong to (the
        others are left out). Returns "object/name"."""
        name = (name or "").strip()
        if not NAME_RE.match(name):
            raise _problem(f"part name must use only letters, digits, _ and -, got {name!r}", "part name")
        with self.lock:
            sel = self.selection
            if sel.size == 0:
                raise _problem(
                    "nothing selected: drag a rectangle or click with the brush first", "selection"
                )
            ps = self.particles
            oi = int(np.bincount(ps.object[sel]).argmax())
            obj = ps.object_names[oi]
            full = f"{obj}/{name}"
            if full in ps.part_names:
                raise _problem(f"part {full} exists; use 'Add to part' to grow it", "part name")
            ps.part_names = [*ps.part_names, full]
            k = len(ps.part_names) - 1
            mine = sel[ps.object[sel] == oi]
            ps.part = ps.part.copy()
            ps.part[mine] = k
            self.painted[full] = (prompt or "").strip()
            self.part_prompts[full] = self.painted[full]
            left = sel.size - mine.size
            if left:
                self.messages.append(f"{left} selected particles of other objects were left out of {full}")
            self._drop_empty_painted()
            self.selection = np.zeros(0, np.int64)
            self._labels_changed()
            return full

    def add_to_part(self, full: str) -> int:
        """Move the selected particles of `full`'s object into part `full`. Returns how many moved."""
        with self.lock:
            ps = self.particles
            if full not in ps.part_names:
                raise _problem(f"unknown part {full!r}", "part")
            oi = ps.object_names.index(full.split("/", 1)[0])
            sel = self.selection[ps.object[self.selection] == oi]
            if sel.size == 0:
                raise _problem(f"no selected particle belongs to {full.split('/', 1)[0]}", "selection")
            ps.part = ps.part.copy()
            ps.part[sel] = ps.part_names.index(full)
            self._drop_empty_painted()
            self.selection = np.zeros(0, np.int64)
            self._labels_changed()
            return int(sel.size)

    def _drop_empty_painted(self) -> None:
        ps = self.particles
        counts = np.bincount(ps.part, minlength=len(ps.part_names))
        drop = [i for i, n in enumerate(ps.part_names) if n in self.painted and counts[i] == 0]
        if not drop:
            return
        keep = [i for i in range(len(ps.part_names)) if i not in drop]
        remap = np.full(len(ps.part_names), -1, np.int32)
        remap[keep] = np.arange(len(keep), dtype=np.int32)
        for i in drop:
            n = ps.part_names[i]
            self.painted.pop(n, None)
            self.part_prompts.pop(n, None)
            self.messages.append(f"painted part {n} has no particles left and was removed")
        ps.part = remap[ps.part]
        ps.part_names = [ps.part_names[i] for i in keep]

    def _labels_changed(self) -> None:
        self.version += 1
        if self.autosave:
            self.save_paint()

    # ------------------------------------------------------------------ prompts
    def set_prompt(self, full: str, prompt: str) -> None:
        """The prompt of part "object/part"."""
        with self.lock:
            if full not in self.particles.part_names:
                raise _problem(f"unknown part {full!r}", "part")
            prompt = (prompt or "").strip()
            if self.part_prompts.get(full, "") == prompt:
                return
            self.part_prompts[full] = prompt
            if full in self.painted:
                self.painted[full] = prompt
                if self.autosave:
                    self.save_paint()
            elif self.autosave:
                self.save_scene()

    def set_object_prompt(self, obj: str, prompt: str) -> None:
        with self.lock:
            if obj not in self.object_prompts:
                raise _problem(f"unknown object {obj!r}", "object")
            text = (prompt or "").strip() or None
            if self.object_prompts[obj] == text:
                return
            self.object_prompts[obj] = text
            if self.autosave:
                self.save_scene()

    def set_bound(self, mode: str) -> None:
        """How c_max bounds stiffness (sim.bound: shared | clamp); saved into the scene file. The
        next rollout starts from frame 0 (the bound changes every step's values)."""
        from engine.materials import BOUND_MODES

        with self.lock:
            if mode not in BOUND_MODES:
                raise _problem(f"bound must be one of {', '.join(BOUND_MODES)}, got {mode!r}", "bound")
            if self.base_scene.sim.bound == mode:
                return
            self.base_scene = dataclasses.replace(
                self.base_scene, sim=dataclasses.replace(self.base_scene.sim, bound=mode)
            )
            self.version += 1  # no checkpoint of the old rollout applies
            if self.autosave and files.save_scene_value(self.scene_path, ("sim", "bound"), mode):
                self.saves["scene"] += 1

    # ------------------------------------------------------------------ saving
    def save_scene(self) -> bool:
        with self.lock:
            mesh_prompts = {n: p for n, p in self.part_prompts.items() if n not in self.painted and p}
            wrote = files.save_scene_prompts(self.scene_path, self.object_prompts, mesh_prompts)
            if wrote:
                self.saves["scene"] += 1
            return wrote

    def save_paint(self) -> None:
        with self.lock:
            ps = self.particles
            files.save_paint(self.paint_path, ps.x, ps.part, ps.part_names, self.painted)
            self.saves["paint"] += 1

    def save_timeline(self) -> None:
        with self.lock:
            files.save_timeline_data(self.timeline_path, self.keyframes)
            self.saves["timeline"] += 1

    def save_all(self) -> None:
        self.save_scene()
        self.save_paint()
        self.save_timeline()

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

    # ------------------------------------------------------------------ timeline
    def timeline(self, keyframes: list[dict] | None = None):
        """The checked Timeline of `keyframes` (default: the current ones). Raises InputError."""
        from timeline.loader import parse_timeline, scene_targets

        kfs = self.keyframes if keyframes is None else keyframes
        targets = scene_targets(self.base_scene, self.particles)
        tl, problems, _ = parse_timeline(
            {"keyframes": kfs}, None, self.timeline_path, targets, float(self.base_scene.sim.duration)
        )
        if problems or tl is None:
            raise InputError(problems)
        return tl

    def _set_keyframes(self, kfs: list[dict]) -> None:
        kfs = sort_keyframes(kfs)
        self.timeline(kfs)  # raises on a bad edit; the current list is kept
        self.keyframes = kfs
        if self.autosave:
            self.save_timeline()

    def add_keyframe(self, kf: dict | None = None, **form: Any) -> int:
        """Add a keyframe (a mapping, or the form's fields for make_keyframe). Returns its index
        in the time-ordered list."""
        with self.lock:
            if kf is None:
                try:
                    kf = make_keyframe(**form)
                except ValueError as exc:
                    raise _problem(str(exc), "keyframe") from None
            self._set_keyframes([*self.keyframes, kf])
            return next(i for i, k in enumerate(self.keyframes) if k is kf)

    def update_keyframe(self, index: int, kf: dict | None = None, **form: Any) -> int:
        with self.lock:
            if not 0 <= index < len(self.keyframes):
                raise _problem(f"no keyframe {index}", "keyframe")
            if kf is None:
                try:
                    kf = make_keyframe(**form)
                except ValueError as exc:
                    raise _problem(str(exc), "keyframe") from None
            kfs = list(self.keyframes)
            kfs[index] = kf
            self._set_keyframes(kfs)
            return next(i for i, k in enumerate(self.keyframes) if k is kf)

    def delete_keyframe(self, index: int) -> None:
        with self.lock:
            if not 0 <= index < len(self.keyframes):
                raise _problem(f"no keyframe {index}", "keyframe")
            self._set_keyframes(self.keyframes[:index] + self.keyframes[index + 1 :])

    def schedule(self, target: str, substeps: int = 4) -> dict[str, np.ndarray]:
        """Plot data of the schedule: t, E(t) of `target`, E'(t) and the bound's s(t)."""
        from .keyframes import schedule_series

        with self.lock:
            tl = self.timeline()
            sim = self.base_scene.sim
            return schedule_series(
                tl, self.particles, self.fields, self.scene, target, sim.duration, sim.fps, substeps
            )

    # ------------------------------------------------------------------ simulate
    def _run_job(self, job: Job, work: Callable[[Job], Any]) -> Job:
        with self.lock:
            if job.running:
                raise _problem(f"{job.kind} is already running", job.kind)
            job.cancel = threading.Event()
            job.state, job.progress, job.message, job.result = "running", 0.0, "starting", None
            job.started, job.finished = time.time(), 0.0

        def body() -> None:
            try:
                job.result = work(job)
                if job.state == "running":
                    job.state = "done"
            except Cancelled:
                job.state, job.message = "cancelled", "cancelled"
            except InputError as exc:
                job.state, job.message = "failed", "; ".join(str(p) for p in exc.problems)
            except Exception as exc:  # noqa: BLE001  (shown to the user; the app keeps running)
                job.state, job.message = "failed", f"{exc.__class__.__name__}: {exc}"
                traceback.print_exc()
            finally:
                job.finished = time.time()
                cb = getattr(self, "on_job_end", None)
                if cb is not None:
                    try:
                        cb(job)
                    except Exception:  # noqa: BLE001
                        traceback.print_exc()

        job.thread = threading.Thread(target=body, name=f"physchoreo-{job.kind}", daemon=True)
        job.thread.start()
        return job

    def simulate(self, wait: bool = False) -> Job:
        """Start the rollout in a background thread (progress in ``sim_job``). When only the
        keyframes changed since the last rollout, it re-simulates from the checkpoint before the
        first change; otherwise from the start."""
        job = self._run_job(self.sim_job, self._simulate_work)
        if wait and job.thread is not None:
            job.thread.join()
        return job

    def cancel(self, job: Job | None = None) -> None:
        (job or self.sim_job).cancel.set()

    def _simulate_work(self, job: Job) -> Any:
        from app.pipeline import write_rollout
        from engine.simulation import make_simulation
        from timeline.checkpoints import resimulate_from, run_with_checkpoints

        with self.lock:
            if self.stale_objects():
                job.message = "predicting changed parts"
                self.predict()
            tl = self.timeline()
            scene = self.scene
            ps = dataclasses.replace(
                self.particles, part=self.particles.part.copy(), part_names=list(self.particles.part_names)
            )
            fields = self.fields.copy()
            key = (self.version, tuple(sorted(tl.materials_used())))
            store, sim = self.store, self._sim

        def progress(frame: int, total: int) -> None:
            if job.cancel.is_set():
                raise Cancelled()
            job.progress = frame / max(total - 1, 1)
            job.message = f"frame {frame} / {total - 1}"

        start_frame = 0
        reuse = (
            store is not None
            and sim is not None
            and self._sim_key is not None
            and self._sim_key[0] == key[0]
            and set(key[1]) <= set(self._sim_key[1])
        )
        if reuse:
            job.message = "re-simulating from the checkpoint before the edit"
            sim.set_state(store.checkpoints[0].sim_state)  # a restart from frame 0 needs the initial state
            res, new_store, start_frame = resimulate_from(
                store, sim, tl, ps, fields, scene, progress=progress
            )
            if start_frame < 0:
                start_frame = len(res.times)  # nothing changed
        else:
            job.message = "building the simulation (first time: compiling kernels)"
            sim = make_simulation(ps, fields, scene, materials_used=tl.materials_used(), arch=self.arch)
            res, new_store = run_with_checkpoints(
                sim, tl, ps, fields, scene, progress=progress, budget_bytes=checkpoint_budget_bytes()
            )
        with self.lock:
            self.result, self.store, self._sim, self._sim_key = res, new_store, sim, key
            self.last_resim_frame = start_frame
            self.out_dir.mkdir(parents=True, exist_ok=True)
            write_rollout(self.out_dir, ps, res)
            self._write_report(res, sim, start_frame)
        if res.diverged:
            job.state = "diverged"
            job.message = f"diverged at t = {res.diverged.get('time', 0):.3f} s: {res.diverged.get('reason')}"
        else:
            job.message = f"{len(res.times)} frames (simulated from frame {start_frame})"
        job.progress = 1.0
        return res

    def _write_report(self, res: Any, sim: Any, start_frame: int) -> None:
        from app.io import write_json_atomic

        st = dict(res.stats)
        write_json_atomic(
            self.out_dir / "report.json",
            {
                "scene": str(self.scene_path),
                "timeline": str(self.timeline_path),
                "frames": int(len(res.times)),
                "particles": int(self.particles.n),
                "grid": int(self.base_scene.sim.grid),
                "c_max": self.base_scene.sim.c_max,
                "bound": self.base_scene.sim.bound,
                "spacing": float(self.particles.spacing),
                "wall_s": float(st.get("wall_s", 0.0)),
                "compile_s": float(st.get("compile_s", 0.0)),
                "steps": int(st.get("steps", 0)),
                "dt_min": st.get("dt_min"),
                "dt_max": st.get("dt_max"),
                "scale_min": st.get("scale_min"),
                "diverged": res.diverged or False,
                "backend": getattr(sim, "built", {}).get("backend", "cpu"),
                "resimulated_from_frame": start_frame,
                "checkpoint_every": int(self.store.every) if self.store is not None else None,
                "checkpoint_mb": float(self.store.nbytes()) / 2**20 if self.store is not None else None,
                "source": "physchoreo view",
            },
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

    # ------------------------------------------------------------------ export
    def export(
        self,
        folder: str = "",
        video: bool = True,
        rrd: bool = True,
        ply: bool = True,
        frames: int = 121,
        fps: float = 24.0,
        size: tuple[int, int] = (1280, 704),
        wait: bool = False,
    ) -> Job:
        """Export the last rollout into `folder` (relative to the scene's folder; default the
        output folder) in the background: control.mp4 (+ control_depth.mp4), rollout.rrd, ply/."""
        from app.export import check_video_settings

        dest = files.safe_path(self.folder, folder, "export folder") if folder.strip() else self.out_dir
        wh = (int(size[0]), int(size[1]))
        check_video_settings(int(frames), float(fps), wh, "both", where="Export panel")
        if self.result is None or not (self.out_dir / "trajectory.npz").is_file():
            raise _problem("nothing to export yet: press Simulate first", "export")

        def work(job: Job) -> dict:
            from app.export import export

            def progress(k: int, n: int) -> None:
                if job.cancel.is_set():
                    raise Cancelled()
                job.progress = 0.9 * k / max(n, 1)
                job.message = f"video frame {k} / {n}"

            paths: dict[str, Any] = {}
            if video:
                paths["video"] = dest / "control.mp4"
            if rrd:
                paths["rrd"] = dest / "rollout.rrd"
            if ply:
                paths["ply"] = dest / "ply"
            if not paths:
                raise _problem("choose at least one of video, rrd, PLY", "export")
            summary = export(
                self.out_dir,
                frames=int(frames),
                fps=float(fps),
                size=(int(size[0]), int(size[1])),
                scene_path=self.scene_path,
                progress=progress,
                **paths,
            )
            out = {}
            if video:
                out["video"] = paths["video"]
                dv = Path(summary.get("depth_video", {}).get("path", dest / "control_depth.mp4"))
                if dv.is_file():
                    out["depth video"] = dv
            if rrd:
                out["rrd"] = paths["rrd"]
            if ply:
                out["ply"] = paths["ply"]
            with self.lock:
                self.exports = out
            job.progress = 1.0
            job.message = "wrote " + ", ".join(str(p.relative_to(self.folder)) for p in out.values())
            return summary

        job = self._run_job(self.export_job, work)
        if wait and job.thread is not None:
            job.thread.join()
        return job

    def download(self, name: str) -> tuple[str, bytes]:
        """(file name, bytes) of an exported file for the browser; the PLY folder is zipped.
        Only files of the last export, inside the scene's folder."""
        import io
        import zipfile

        with self.lock:
            if name not in self.exports:
                raise _problem(f"nothing exported as {name!r}", "download")
            p = files.safe_path(self.folder, self.exports[name], "download")
        if p.is_dir():
            buf = io.BytesIO()
            with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
                for f in sorted(p.glob("*.ply")):
                    z.write(f, f"{p.name}/{f.name}")
            return p.name + ".zip", buf.getvalue()
        return p.name, p.read_bytes()
