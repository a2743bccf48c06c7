"""The Studio's background jobs: the fill (loading the scene, or reloading it after the file
changed), simulate (whole rollout, or re-simulation from the checkpoint before the first change)
and export, each in its own thread with progress and Cancel.

A fill that is cancelled (its progress callback returns False, ``engine.particles.FillCancelled``)
or fails keeps the Studio as it was: the new particles replace the old ones only once complete.

A job works on copies of what it needs (taken under ``self.lock``), so the user keeps editing
while it runs. While a rollout runs, each frame is handed to ``on_frame(frame, positions)`` as
soon as it is computed (the viewer streams it to the browser); ``on_job_end(job)`` is called when
a job ends. Both are called from the job's thread.
"""

from __future__ import annotations

import dataclasses
import os
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from engine.yamlio import InputError

from . import files
from .files import user_error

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
    """Raised inside a background job when the user pressed Cancel (its text, when given, is the
    job's message)."""


#: The message of a cancelled fill.
FILL_CANCELLED = "fill cancelled: the previous particles are kept"


@dataclass
class Job:
    """A background job's status as the GUI shows it."""

    kind: str = ""  #: "fill" | "simulate" | "export"
    state: str = "idle"  #: idle | running | done | cancelled | failed | diverged
    progress: float = 0.0  #: 0..1
    message: str = ""
    started: float = 0.0
    finished: float = 0.0
    result: Any = None
    cancel: threading.Event = field(default_factory=threading.Event)
    thread: threading.Thread | None = None
    #: simulate: the first frame this run computes (-1 until known); frames before it are kept
    start_frame: int = -1
    #: the exception a failed job ended with (None otherwise)
    error: BaseException | None = None

    @property
    def running(self) -> bool:
        return self.state == "running"


def run_job(
    job: Job,
    work: Callable[[Job], Any],
    lock: Any,
    end_hook: Callable[[Job], Callable[[Job], None] | None] | None = None,
) -> Job:
    """Run ``work(job)`` in a daemon thread: ``job`` holds its state, progress and message
    (Cancelled: "cancelled", InputError: "failed" with its problems, other errors: "failed"
    with a traceback on stderr); ``end_hook(job)`` gives the callback called when it ends."""
    with lock:
        if job.running:
            raise user_error(f"{job.kind} is already running", job.kind)
        job.cancel = threading.Event()
        job.state, job.progress, job.message, job.result = "running", 0.0, "starting", None
        job.started, job.finished, job.error = time.time(), 0.0, None

    def body() -> None:
        try:
            job.result = work(job)
            if job.state == "running":
                job.state = "done"
        except Cancelled as exc:
            job.state, job.message = "cancelled", str(exc) or "cancelled"
        except InputError as exc:
            job.state, job.message, job.error = "failed", "; ".join(str(p) for p in exc.problems), exc
        except Exception as exc:  # noqa: BLE001  (shown to the user; the app keeps running)
            job.state, job.message, job.error = "failed", f"{exc.__class__.__name__}: {exc}", exc
            traceback.print_exc()
        finally:
            job.finished = time.time()
            cb = end_hook(job) if end_hook is not None else None
            if cb is not None:
                try:
                    cb(job)
                except Exception:  # noqa: BLE001
                    traceback.print_exc()

    job.thread = threading.Thread(target=body, name=f"physchoreo-{job.kind}", daemon=True)
    job.thread.start()
    return job


def fill_progress(
    job: Job, on_progress: Callable[[float, str], Any] | None = None
) -> Callable[[float, str], bool]:
    """The fill's progress callback for a job (engine.particles.fill_scene's ``progress``): it
    records the fraction and what is being filled, calls ``on_progress(fraction, what)`` (an
    observer), and returns False, which stops the fill, once the job's Cancel is set."""

    def cb(frac: float, what: str) -> bool:
        job.progress = float(frac)
        job.message = f"filling {what}" if what else "filling"
        if on_progress is not None:
            on_progress(frac, what)
        return not job.cancel.is_set()

    return cb


def fill_timeline(scene: Any, timeline_path: Path) -> Any:
    """The timeline whose impulses and accelerations the fitted domain makes room for (as
    ``simulate`` does), or None without a timeline file or with one that does not check (its
    problems are reported when the Studio reads it)."""
    if not Path(timeline_path).is_file():
        return None
    from engine.paint import scene_with_paint
    from timeline.loader import load_timeline

    try:
        targets, _paint = scene_with_paint(scene)
        return load_timeline(timeline_path, targets)
    except InputError:
        return None


def fill_scene_files(
    scene: Any,
    timeline_path: Path,
    progress: Callable[[float, str], Any] | None,
) -> Any:
    """app.pipeline.prepare for the viewer: meshes and particles of ``scene`` with the domain
    made room for the timeline's pushes; ``progress`` as in fill_progress. A cancelled fill
    raises Cancelled(FILL_CANCELLED)."""
    from app.pipeline import prepare
    from engine.particles import FillCancelled

    try:
        return prepare(scene, timeline=fill_timeline(scene, timeline_path), progress=progress)
    except FillCancelled:
        raise Cancelled(FILL_CANCELLED) from None


class JobsMixin:
    """Simulate and export in the background (part of :class:`~app.viewer.studio.Studio`)."""

    lock: Any
    sim_job: Job
    export_job: Job
    fill_job: Job
    #: report.json of the last rollout, and its wall warning (None: no particle reached a wall)
    last_report: dict | None
    wall_warning: str | None
    on_job_end: Callable[[Job], None] | None
    #: called from the simulate thread with (frame, (N, 3) float32 positions) for every frame
    #: the run computes, as soon as it is computed
    on_frame: Callable[[int, np.ndarray], None] | None
    # provided by the Studio
    particles: Any
    fields: Any
    version: int
    arch: str
    folder: Path
    out_dir: Path
    scene_path: Path
    timeline_path: Path
    result: Any
    store: Any
    _sim: Any
    _sim_key: tuple | None
    last_resim_frame: int | None
    exports: dict[str, Path]
    scene: Any
    stale_objects: Callable[[], list[str]]
    predict: Callable[..., list[str]]
    timeline: Callable[..., Any]
    _adopt: Callable[..., None]

    # ------------------------------------------------------------------ simulate
    def _run_job(self, job: Job, work: Callable[[Job], Any]) -> Job:
        return run_job(job, work, self.lock, lambda j: getattr(self, "on_job_end", None))

    def simulate(self, wait: bool = False) -> Job:
        """Start the rollout in a background thread (progress in ``sim_job``). When only the
        keyframes changed since the last rollout, it re-simulates from the checkpoint before the
        first change; otherwise from the start."""
        if self.fill_job.running:
            raise user_error("the scene is being filled: simulate once it is loaded", "simulate")
        job = self._run_job(self.sim_job, self._simulate_work)
        if wait and job.thread is not None:
            job.thread.join()
        return job

    def cancel(self, job: Job | None = None) -> None:
        (job or self.sim_job).cancel.set()

    # ------------------------------------------------------------------ fill (reload)
    def reload(self, wait: bool = False, on_progress: Callable[[float, str], Any] | None = None) -> Job:
        """Read the scene file again and fill it in the background (progress and Cancel in
        ``fill_job``; ``on_progress(fraction, what)`` observes the fill). Once the fill is
        complete the new particles, parts, prompts, paint and keyframes (from the files) replace
        the current ones and the last rollout is dropped; a cancelled or failed fill changes
        nothing."""
        with self.lock:
            if self.sim_job.running:
                raise user_error("a rollout is running: cancel it before reloading the scene", "reload")
        job = self._run_job(self.fill_job, lambda j: self._reload_work(j, on_progress))
        if wait and job.thread is not None:
            job.thread.join()
        return job

    def _reload_work(self, job: Job, on_progress: Callable[[float, str], Any] | None) -> Any:
        from engine.loader import load_scene

        job.message = "reading the scene"
        scene = load_scene(self.scene_path)
        prep = fill_scene_files(scene, self.timeline_path, fill_progress(job, on_progress))
        job.message = "predicting the new particles"
        with self.lock:
            if self.sim_job.running:
                raise user_error("a rollout started during the fill: reload again once it ends", "reload")
            self._adopt(scene, prep)
        job.progress = 1.0
        job.message = f"{prep.particles.n} particles in {prep.timings.get('fill_s', 0.0):.1f} s"
        return prep

    def _simulate_work(self, job: Job) -> Any:
        from app.run import RunOutcome, build_report, run_rollout, write_run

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

        holder: dict[str, Any] = {}

        def progress(frame: int, total: int) -> None:
            if job.cancel.is_set():
                raise Cancelled()
            job.progress = frame / max(total - 1, 1)
            job.message = f"frame {frame} / {total - 1}"
            if job.start_frame < 0:
                job.start_frame = frame  # the first call is the frame the run starts from
            elif frame > job.start_frame:
                cb, s = getattr(self, "on_frame", None), holder.get("sim")
                if cb is not None and s is not None:
                    try:
                        cb(frame, np.asarray(s.positions(), np.float32))
                    except Exception:  # noqa: BLE001  (a display hook never breaks the rollout)
                        traceback.print_exc()

        reuse = (
            store is not None
            and sim is not None
            and self._sim_key is not None
            and self._sim_key[0] == key[0]
            and set(key[1]) <= set(self._sim_key[1])
        )
        job.start_frame = -1
        if reuse:
            job.message = "re-simulating from the checkpoint before the edit"
        else:
            job.message = "building the simulation (first time: compiling kernels)"
            sim = store = None
        outcome: RunOutcome = run_rollout(
            scene,
            ps,
            fields,
            tl,
            arch=self.arch,
            progress=progress,
            checkpoints=True,
            budget_bytes=checkpoint_budget_bytes(),
            sim=sim,
            store=store,
            on_sim=lambda s: holder.__setitem__("sim", s),
        )
        res, start_frame = outcome.result, outcome.start_frame
        report = build_report(
            scene,
            ps,
            outcome,
            timeline_path=self.timeline_path,
            source="physchoreo view",
        )
        from engine.domain import wall_warning

        with self.lock:
            self.result, self.store, self._sim, self._sim_key = res, outcome.store, outcome.sim, key
            self.last_resim_frame = start_frame
            self.last_report = report
            self.wall_warning = wall_warning(report.get("walls"), fitted=scene.sim.domain is None)
            write_run(self.out_dir, ps, outcome, report)
        if res.diverged:
            job.state = "diverged"
            job.message = f"diverged at t = {res.diverged.get('time', 0):.3f} s: {res.diverged.get('reason')}"
        else:
            job.message = f"{len(res.times)} frames (simulated from frame {start_frame})"
        job.progress = 1.0
        return res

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
            raise user_error("nothing to export yet: press Simulate first", "export")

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
                raise user_error("choose at least one of video, rrd, PLY", "export")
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
                raise user_error(f"nothing exported as {name!r}", "download")
            p = files.safe_path(self.folder, self.exports[name], "download")
        if p.is_dir():
            buf = io.BytesIO()
            with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
                for f in sorted(p.glob("*.ply")):
                    z.write(f, f"{p.name}/{f.name}")
            return p.name + ".zip", buf.getvalue()
        return p.name, p.read_bytes()
