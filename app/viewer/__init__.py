"""The browser authoring app (`physchoreo view`), built on viser.

Light on import: viser, taichi and torch are imported only when the viewer starts. The app logic
(state, edits with undo, saving, background jobs, selection math, colours, schedule plot data,
the Timeline panel's track model) lives in plain modules that run without a browser:
:mod:`.studio` (with :mod:`.selection`, :mod:`.edits`, :mod:`.jobs`), :mod:`.files`,
:mod:`.colors`, :mod:`.keyframes`, :mod:`.tracks`; :mod:`.app` and :mod:`.panel` are the thin
viser glue.
"""

from __future__ import annotations


def run_viewer(
    scene_path: str, timeline: str | None = None, host: str = "127.0.0.1", port: int = 8080
) -> int:
    """Open the authoring app on `scene_path`; prints the URL and serves until Ctrl-C. Returns 0."""
    from .app import serve

    return serve(scene_path, timeline=timeline, host=host, port=port)


__all__ = ["run_viewer"]
