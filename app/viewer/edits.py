"""The Studio's edits, each saved at once (autosave, atomic writes) and undoable.

Prompts of the mesh's parts go into the scene YAML (in place, comments kept), painted parts into
``SCENE.paint.npz`` (format in :mod:`.files`), keyframes into the timeline YAML, the bound into
the scene's ``sim.bound``. Every public edit records one step of history: the editable state and
the bytes of the three files before and after it. Undo and redo put both back as they were, so
each file returns byte for byte to the state it came from (each write atomic). The history lives
in the server, so it survives a reload of the page (not a restart of ``physchoreo view``).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from engine.yamlio import InputError

from . import files
from .files import user_error
from .keyframes import make_keyframe, sort_keyframes
from .tracks import UndoStack, retime, shifted

NAME_RE = re.compile(r"^[A-Za-z0-9_-]+$")

F = TypeVar("F", bound=Callable[..., Any])


@dataclass
class Snapshot:
    """The editable state of a Studio and its saved files (None: the file did not exist)."""

    keyframes: list[dict]
    object_prompts: dict[str, str | None]
    part_prompts: dict[str, str]
    painted: dict[str, str]
    part: np.ndarray
    part_names: list[str]
    bound: str
    files: dict[str, bytes | None]

    def same(self, other: Snapshot) -> bool:
        return (
            self.keyframes == other.keyframes
            and self.object_prompts == other.object_prompts
            and self.part_prompts == other.part_prompts
            and self.painted == other.painted
            and self.part_names == other.part_names
            and np.array_equal(self.part, other.part)
            and self.bound == other.bound
            and self.files == other.files
        )


def undoable(label: str) -> Callable[[F], F]:
    """Make a Studio edit one step of history (edits called inside it are part of the same step;
    an edit that raises or changes nothing records nothing). The keyword ``merge`` (not passed
    on) makes quick repeats with the same key one step (:meth:`UndoStack.push`)."""

    def wrap(fn: F) -> F:
        @functools.wraps(fn)
        def run(self: Any, *a: Any, merge: Any = None, **kw: Any) -> Any:
            with self.lock:
                if self._edit_depth:
                    return fn(self, *a, **kw)
                before = self.snapshot()
                self._edit_depth += 1
                try:
                    out = fn(self, *a, **kw)
                finally:
                    self._edit_depth -= 1
                after = self.snapshot()
                if not after.same(before):
                    self.history.push(label, before, after, merge=merge)
                return out

        return run  # type: ignore[return-value]

    return wrap


class EditsMixin:
    """Paint, prompts, bound and keyframes, with autosave and undo (part of
    :class:`~app.viewer.studio.Studio`)."""

    lock: Any
    autosave: bool
    particles: Any
    keyframes: list[dict]
    history: UndoStack
    _edit_depth: int
    scene_path: Path
    timeline_path: Path
    paint_path: Path
    base_scene: Any
    object_prompts: dict[str, str | None]
    part_prompts: dict[str, str]
    painted: dict[str, str]
    selection: np.ndarray
    messages: list[str]
    saves: dict[str, int]
    version: int

    # ------------------------------------------------------------------ history
    def _file_paths(self) -> dict[str, Path]:
        return {"scene": self.scene_path, "timeline": self.timeline_path, "paint": self.paint_path}

    def snapshot(self) -> Snapshot:
        """The editable state now, with the bytes of the saved files."""
        with self.lock:
            ps = self.particles
            return Snapshot(
                keyframes=copy.deepcopy(self.keyframes),
                object_prompts=dict(self.object_prompts),
                part_prompts=dict(self.part_prompts),
                painted=dict(self.painted),
                part=ps.part.copy(),
                part_names=list(ps.part_names),
                bound=str(self.base_scene.sim.bound),
                files={k: (p.read_bytes() if p.is_file() else None) for k, p in self._file_paths().items()},
            )

    def _restore(self, s: Snapshot) -> None:
        from app.io import write_bytes_atomic

        ps = self.particles
        labels = s.part_names != ps.part_names or not np.array_equal(s.part, ps.part)
        self.keyframes = copy.deepcopy(s.keyframes)
        self.object_prompts = dict(s.object_prompts)
        self.part_prompts = dict(s.part_prompts)
        self.painted = dict(s.painted)
        if labels:
            ps.part = s.part.copy()
            ps.part_names = list(s.part_names)
            self.version += 1
        base = self.base_scene
        if base.sim.bound != s.bound:
            self.base_scene = dataclasses.replace(base, sim=dataclasses.replace(base.sim, bound=s.bound))
            self.version += 1
        if not self.autosave:
            return
        for key, path in self._file_paths().items():
            data = s.files.get(key)
            cur = path.read_bytes() if path.is_file() else None
            if data == cur:
                continue
            if data is None:
                path.unlink(missing_ok=True)  # the edit created it: undoing removes it again
            else:
                write_bytes_atomic(path, data)
            self.saves[key] += 1

    def undo(self) -> str | None:
        """Undo the last edit (its files restored byte for byte). Returns its label (None: nothing
        to undo)."""
        with self.lock:
            step = self.history.undo()
            if step is None:
                return None
            self._restore(step.before)
            return step.label

    def redo(self) -> str | None:
        """Redo the last undone edit. Returns its label (None: nothing to redo)."""
        with self.lock:
            step = self.history.redo()
            if step is None:
                return None
            self._restore(step.after)
            return step.label

    # ------------------------------------------------------------------ paint
    def _load_paint(self) -> None:
        paint = files.load_paint(self.paint_path)
        if paint is None:
            return
        for full, prompt in files.apply_paint(self.particles, paint).items():
            self.painted[full] = prompt
            self.part_prompts[full] = prompt
        self._drop_empty_painted()

    @undoable("new part")
    def new_part(self, name: str, prompt: str) -> str:
        """Make the selected particles a new part of the object most of them belong to (the
        others are left out). Returns "object/name"."""
        name = (name or "").strip()
        if not NAME_RE.match(name):
            raise user_error(f"part name must use only letters, digits, _ and -, got {name!r}", "part name")
        with self.lock:
            sel = self.selection
            if sel.size == 0:
                raise user_error(
                    "nothing selected: drag a rectangle or click with the brush first", "selection"
                )
            ps = self.particles
            oi = int(np.bincount(ps.object[sel]).argmax())
            obj = ps.object_names[oi]
            full = f"{obj}/{name}"
            if full in ps.part_names:
                raise user_error(f"part {full} exists; use 'Add to part' to grow it", "part name")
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

    @undoable("add to part")
    def add_to_part(self, full: str) -> int:
        """Move the selected particles of `full`'s object into part `full`. Returns how many moved."""
        with self.lock:
            ps = self.particles
            if full not in ps.part_names:
                raise user_error(f"unknown part {full!r}", "part")
            oi = ps.object_names.index(full.split("/", 1)[0])
            sel = self.selection[ps.object[self.selection] == oi]
            if sel.size == 0:
                raise user_error(f"no selected particle belongs to {full.split('/', 1)[0]}", "selection")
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
    @undoable("part prompt")
    def set_prompt(self, full: str, prompt: str) -> None:
        """The prompt of part "object/part"."""
        with self.lock:
            if full not in self.particles.part_names:
                raise user_error(f"unknown part {full!r}", "part")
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

    @undoable("object prompt")
    def set_object_prompt(self, obj: str, prompt: str) -> None:
        with self.lock:
            if obj not in self.object_prompts:
                raise user_error(f"unknown object {obj!r}", "object")
            text = (prompt or "").strip() or None
            if self.object_prompts[obj] == text:
                return
            self.object_prompts[obj] = text
            if self.autosave:
                self.save_scene()

    @undoable("wave-speed bound")
    def set_bound(self, mode: str) -> None:
        """How c_max bounds stiffness (sim.bound: shared | clamp); saved into the scene file. The
        next rollout starts from frame 0 (the bound changes every step's values)."""
        from engine.materials import BOUND_MODES

        with self.lock:
            if mode not in BOUND_MODES:
                raise user_error(f"bound must be one of {', '.join(BOUND_MODES)}, got {mode!r}", "bound")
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

    @undoable("add keyframe")
    def add_keyframe(self, kf: dict | None = None, **form: Any) -> int:
        """Add a keyframe (a mapping, or the form's fields for make_keyframe). Returns its index
        in the time-ordered list."""
        with self.lock:
            if kf is None:
                try:
                    kf = make_keyframe(**form)
                except ValueError as exc:
                    raise user_error(str(exc), "keyframe") from None
            self._set_keyframes([*self.keyframes, kf])
            return next(i for i, k in enumerate(self.keyframes) if k is kf)

    @undoable("change keyframe")
    def update_keyframe(self, index: int, kf: dict | None = None, **form: Any) -> int:
        with self.lock:
            if not 0 <= index < len(self.keyframes):
                raise user_error(f"no keyframe {index}", "keyframe")
            if kf is None:
                try:
                    kf = make_keyframe(**form)
                except ValueError as exc:
                    raise user_error(str(exc), "keyframe") from None
            kfs = list(self.keyframes)
            kfs[index] = kf
            self._set_keyframes(kfs)
            return next(i for i, k in enumerate(self.keyframes) if k is kf)

    @undoable("delete keyframe")
    def delete_keyframe(self, index: int) -> None:
        with self.lock:
            if not 0 <= index < len(self.keyframes):
                raise user_error(f"no keyframe {index}", "keyframe")
            self._set_keyframes(self.keyframes[:index] + self.keyframes[index + 1 :])

    @undoable("retime keyframe")
    def retime_keyframe(self, index: int, t: float, end: bool = False, merge: Any = None) -> int:
        """Move keyframe `index` (or, with `end`, the end of its interval) to time `t`, clamped to
        the rollout. Returns its new index in the time-ordered list. `merge`: retimes with the
        same key in quick succession are one undo step (one drag; taken by :func:`undoable`)."""
        with self.lock:
            if not 0 <= index < len(self.keyframes):
                raise user_error(f"no keyframe {index}", "keyframe")
            sim = self.base_scene.sim
            try:
                kf = retime(self.keyframes[index], t, end, float(sim.duration), gap=1.0 / float(sim.fps))
            except ValueError as exc:
                raise user_error(str(exc), "keyframe") from None
            if kf == self.keyframes[index]:
                return index
            return self.update_keyframe(index, kf)

    @undoable("paste keyframe")
    def paste_keyframe(self, kf: dict, t: float, target: str | None = None) -> int:
        """Add a copy of `kf` at time `t` (on `target` when given). Returns its index."""
        with self.lock:
            return self.add_keyframe(shifted(kf, t, target))

    @undoable("duplicate keyframe")
    def duplicate_keyframe(self, index: int, t: float) -> int:
        """Add a copy of keyframe `index` starting at `t`. Returns the copy's index."""
        with self.lock:
            if not 0 <= index < len(self.keyframes):
                raise user_error(f"no keyframe {index}", "keyframe")
            return self.add_keyframe(shifted(self.keyframes[index], t))
