"""The page shown while ``physchoreo view`` fills the scene: a progress bar and Cancel.

The server starts first and the fill runs in a background job (:func:`.jobs.fill_scene_files`,
the same progress callback as the Studio's reload), so a scene with a big mesh never leaves the
page blank or frozen. Cancel stops the fill between two chunks of the inside test; the page then
offers Load, which reads the scene file again (for instance after lowering an object's ``size``
or raising ``sim.spacing``). A scene that cannot be filled ends the command with its problems,
as before the server started.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

from . import files
from .jobs import Job, fill_progress, fill_scene_files, run_job

#: How often the page's progress bar is updated (s).
TICK_S = 0.25


class LoadingScreen:
    """Fill `scene_path` in the background with a progress bar and Cancel on `server`'s page;
    :meth:`wait` returns the Studio once it is loaded (raises the InputError of a scene that
    cannot be filled)."""

    def __init__(
        self, server: Any, scene_path: str | Path, timeline_path: str | Path | None = None, **studio_kw: Any
    ):
        self.server = server
        self.scene_path = Path(scene_path).resolve()
        self.timeline_path = timeline_path
        self.studio_kw = studio_kw
        self.job = Job("fill")
        self.lock = threading.RLock()
        self.studio: Any = None
        self.error: BaseException | None = None
        self._ended = threading.Event()
        self._finished = threading.Event()  # loaded, or failed
        gui = server.gui
        self.md = gui.add_markdown(f"**Loading {self.scene_path.name}** …")
        self.bar = gui.add_progress_bar(0.0)
        self.cancel_btn = gui.add_button("Cancel", color="red")
        self.load_btn = gui.add_button("Load", color="green", visible=False)

        @self.cancel_btn.on_click
        def _(_e) -> None:
            self.cancel()

        @self.load_btn.on_click
        def _(_e) -> None:
            self.start()

    def cancel(self) -> None:
        self.job.cancel.set()

    def start(self, on_progress: Any = None) -> Job:
        """Start (or, after a cancel, start again) the fill of the scene file."""
        from engine.loader import load_scene

        self._ended.clear()
        self.load_btn.visible = False
        self.cancel_btn.visible = True
        self.bar.value = 0.0
        self.md.content = f"**Loading {self.scene_path.name}** …"

        def work(job: Job) -> Any:
            from .studio import Studio

            scene = load_scene(self.scene_path)
            tl = (
                Path(self.timeline_path).resolve()
                if self.timeline_path
                else files.default_timeline_path(self.scene_path)
            )
            prep = fill_scene_files(scene, tl, fill_progress(job, on_progress))
            job.message = "predicting materials"
            return Studio(self.scene_path, self.timeline_path, prep=prep, **self.studio_kw)

        return run_job(self.job, work, self.lock, lambda _j: self._on_end)

    def _on_end(self, job: Job) -> None:
        if job.state == "done":
            self.studio = job.result
            self._finished.set()
        elif job.state == "cancelled":
            self.md.content = (
                f"**{self.scene_path.name}: {job.message.split(':')[0]}.** Lower an object's `size` "
                "or give a larger `sim.spacing` in the scene file, then press Load."
            )
            self.cancel_btn.visible = False
            self.load_btn.visible = True
            for client in list(self.server.get_clients().values()):
                client.add_notification("Fill cancelled", job.message, auto_close_seconds=15.0)
        else:
            self.error = _error_of(job)
            self._finished.set()
        self._ended.set()

    def _tick(self) -> None:
        j = self.job
        if j.running:
            self.bar.value = 100.0 * min(max(j.progress, 0.0), 1.0)
            self.md.content = f"**Loading {self.scene_path.name}**: {j.message}"

    def wait(self, timeout: float | None = None) -> Any:
        """Block until the scene is loaded (the Studio) or cannot be (raises); None on timeout.
        A cancelled fill waits for Load."""
        import time

        end = None if timeout is None else time.monotonic() + timeout
        while not self._finished.wait(TICK_S):
            self._tick()
            if end is not None and time.monotonic() > end:
                return None
        if self.error is not None:
            raise self.error
        return self.studio

    def remove(self) -> None:
        for h in (self.md, self.bar, self.cancel_btn, self.load_btn):
            h.remove()


def _error_of(job: Job) -> BaseException:
    if job.error is not None:
        return job.error
    return RuntimeError(f"loading ended as {job.state}: {job.message}")
