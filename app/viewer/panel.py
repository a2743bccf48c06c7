"""The Timeline panel: transport, the playhead (the app's one frame control), the property plot
on the rollout's time axis, one lane of keyframe handles per target, and the hotkeys.

viser 1.1.1 docks panels only to the left or right edge (or stacks them in a column), so the
panel floats along the bottom of the 3D view; the user can drag, dock or minimise it. Lanes are
viser multi-sliders (one handle per timed keyframe, two for an interval); viser sends a drag as a
stream of values, so a retime is committed once the handle has rested ``DRAG_SETTLE_S``: one
saved, undoable edit, then the re-simulation from the checkpoint before the earlier of the old
and new times. Pressing a handle selects its keyframe (a small script in the page reports the
press: viser's multi-slider itself sends nothing until the handle moves).

The model (lanes, retime, transport, undo stack, hotkey table) is :mod:`.tracks`; this module
only wires it to viser.
"""

from __future__ import annotations

import copy
import threading
import time
import traceback
from typing import TYPE_CHECKING, Any

import numpy as np

from .keyframes import describe, make_keyframe
from .tracks import (
    HOTKEYS,
    Lane,
    Transport,
    build_lanes,
    key_text,
    lane_text,
    moved_handle,
    shortcut_markdown,
    snap,
)

if TYPE_CHECKING:
    from .app import ViewerApp

#: A dragged handle is committed (saved, re-simulated) once no new value came for this long (s).
DRAG_SETTLE_S = 0.35
SPEEDS = ("0.25×", "0.5×", "1×", "2×", "4×")
TRANSPORT = ("|◀", "◀", "Play", "▶", "▶|")
PANEL_WIDTH = 860
PANEL_HEIGHT = 380
#: In the page: a mouse press on a lane's handle reports "slider id|handle index|nonce" through
#: the hidden text box __UUID__ (a press on a handle selects its keyframe even without a drag).
PICK_JS = """
if (!window.__pcPickInstalled) {
  window.__pcPickInstalled = true;
  document.addEventListener("mousedown", (e) => {
    const thumb = e.target && e.target.closest ? e.target.closest(".multi-slider-thumb") : null;
    const m = window.__viserMutable;
    if (!thumb || !m) return;
    const slider = thumb.closest(".multi-slider");
    if (!slider || !slider.id) return;
    const thumbs = Array.from(slider.querySelectorAll(".multi-slider-thumb"));
    const value = slider.id + "|" + thumbs.indexOf(thumb) + "|" + Date.now();
    m.sendMessage({ type: "GuiUpdateMessage", uuid: "__UUID__", updates: { value: value } });
  }, true);
}
"""
NONE_SELECTED = "**Selected keyframe:** none (drag a handle, or pick one in the list)"


def _speed(text: str) -> float:
    return float(text.rstrip("×"))


class TimelinePanel:
    """Builds the panel on `app.server` and keeps it in sync with `app.studio`."""

    def __init__(self, app: ViewerApp):
        import viser

        self.app = app
        st = app.studio
        gui = app.server.gui
        sim = st.base_scene.sim
        self.fps = float(sim.fps)
        self.duration = float(sim.duration)
        self.transport = Transport(n_frames=int(sim.n_frames))
        self.selected: int | None = None  #: index of the selected keyframe (studio.keyframes)
        self.clipboard: dict | None = None
        self.lanes: list[Lane] = []
        self.lane_sliders: dict[str, Any] = {}
        self._lane_values: dict[str, tuple[float, ...]] = {}
        self._drag: tuple[str, int, float] | None = None  # (lane, handle, time) being dragged
        self._drag_timer: threading.Timer | None = None
        self._lock = threading.RLock()
        self.actions_run: list[str] = []  # every hotkey action run (for tests and the status)
        self.action_at = 0.0  # when the last one arrived (monotonic s)
        self.user_seek_t = 0.0  # when the user last moved the playhead by a key (time.time())
        self._action = threading.local()  # .t: when the shortcut this thread runs was pressed
        # held by a playhead key from setting user_seek_t to its seek, and by a re-simulation's
        # frame while it decides to follow and seeks: one cannot come between the other's two
        self.seek_lock = threading.RLock()

        self.panel = gui.add_panel()
        with self.panel.add_tab("Timeline", viser.Icon.TIMELINE):
            self.buttons = gui.add_button_group("Transport", TRANSPORT)
            nf = max(self.transport.n_frames - 1, 1)
            marks = tuple((int(round(s * self.fps)), f"{s:g} s") for s in self._second_marks())
            self.frame = gui.add_slider("Frame", 0, nf, 1, 0, marks=marks)
            # a read-only text field, not markdown: it changes with the frame, and a markdown
            # update costs the page several ms of parsing before it draws the new frame
            self.time_txt = gui.add_text("Time", "0.000 s (frame 0)", disabled=True)
            rng = f"rollout 0 – {self.duration:g} s, {self.fps:g} fps, {self.transport.n_frames} frames"
            self.lanes_folder = gui.add_folder(f"Tracks · {rng}")
            self.sel_md = gui.add_markdown(NONE_SELECTED)
            self.plot = gui.add_uplot(
                data=(np.zeros(2), np.ones(2), np.ones(2), np.ones(2), np.full(2, np.nan)),
                series=(
                    {"label": "t [s]"},
                    {
                        "label": "log₁₀ E(t)",
                        "stroke": "#2f7ed8",
                        "scale": "E",
                        "width": 2,
                        "points": {"show": False},
                    },
                    {
                        "label": "log₁₀ E′(t) = s E",
                        "stroke": "#7fb3e8",
                        "scale": "E",
                        "width": 1.5,
                        "dash": [5, 4],
                        "points": {"show": False},
                    },
                    {
                        "label": "s(t)",
                        "stroke": "#d8572f",
                        "scale": "s",
                        "width": 2,
                        "points": {"show": False},
                    },
                    {
                        "label": "playhead",
                        "stroke": "#222222",
                        "scale": "s",
                        "width": 2,
                        "spanGaps": False,
                        "points": {"show": False},
                    },
                ),
                scales={"x": {"time": False, "range": [0.0, self.duration]}, "s": {"range": [0.0, 1.05]}},
                axes=(
                    {"label": "t [s]"},
                    {"scale": "E", "label": "log₁₀ E", "size": 56},
                    {"scale": "s", "side": 1, "label": "s", "grid": {"show": False}, "size": 40},
                ),
                title="selected target: E(t), E′(t) and the bound's s(t)",
                height=130,
            )
            with gui.add_folder("Playback", expand_by_default=False):
                self.loop = gui.add_checkbox("Loop", True)
                self.speed = gui.add_dropdown("Speed", SPEEDS, initial_value="1×")
                self.follow = gui.add_checkbox(
                    "Follow re-simulation",
                    True,
                    hint="while a re-simulation runs, the playhead shows each new frame as it is computed",
                )
        with self.panel.add_tab("Shortcuts", viser.Icon.KEYBOARD):
            gui.add_markdown(shortcut_markdown())
            gui.add_markdown("Ctrl+K opens the command palette with every command.")
        self.panel.float(x=12, y=-12, width=PANEL_WIDTH, height=PANEL_HEIGHT)
        # a click on a handle (viser's multi-slider sends nothing until the handle moves): a small
        # script in the page reports the slider and handle index through this hidden text box
        self.pick = gui.add_text("lane pick", "", visible=False)
        self.pick.on_update(self._on_pick)
        self._install_pick_script()

        self.commands = []
        for h in HOTKEYS:
            cmd = gui.add_command(h.label, description=key_text(h), hotkey=h.key, modifier=h.modifier)  # type: ignore[arg-type]
            cmd.on_trigger(lambda _e, a=h.action: self.run_action(a))
            self.commands.append(cmd)

        @self.buttons.on_click
        def _(e) -> None:
            v = self.buttons.value
            act = {"|◀": "home", "◀": "prev", "▶": "next", "▶|": "end"}.get(v, "play")
            self.run_action(act)

        @self.loop.on_update
        def _(_e) -> None:
            self.transport.loop = bool(self.loop.value)

        @self.speed.on_update
        def _(_e) -> None:
            self.transport.speed = _speed(self.speed.value)

        @self.frame.on_update
        def _(e) -> None:
            i = int(self.frame.value)
            self.transport.frame = self.transport.clamp(i)
            app.show_frame(i)

        self.refresh_lanes()

    def _second_marks(self) -> list[float]:
        step = 0.5 if self.duration <= 3 else (1.0 if self.duration <= 10 else 5.0)
        if self.duration < 1.0:
            step = 0.1 if self.duration > 0.3 else 0.05
        n = int(self.duration / step + 1e-9)
        return [round(k * step, 6) for k in range(n + 1)]

    # ------------------------------------------------------------------ transport
    def seek(self, i: int) -> int:
        """Move the playhead to frame i (clamped); the frame is shown."""
        i = self.transport.seek(i)
        if int(self.frame.value) != i:
            self.frame.value = i  # its callback shows the frame
        else:
            self.app.show_frame(i)
        return i

    def set_frames(self, n_frames: int) -> None:
        self.transport.n_frames = max(int(n_frames), 1)
        self.frame.max = max(n_frames - 1, 1)

    def current_time(self) -> float:
        return float(self.frame.value) / self.fps

    def toggle_play(self) -> None:
        if self.transport.playing:
            self.pause()
        else:
            self.play()

    def play(self) -> None:
        app = self.app
        if not app.frame_nodes or self.transport.playing:
            return
        self.transport.frame = int(self.frame.value)
        if not self.transport.toggle():
            return
        self.buttons.options = tuple("Pause" if o == "Play" else o for o in TRANSPORT)

        def loop() -> None:
            while self.transport.playing and not app._stop.is_set():
                t0 = time.monotonic()
                nxt = self.transport.advance()
                if nxt is None:
                    break
                self.frame.value = nxt
                left = self.transport.interval(self.fps) - (time.monotonic() - t0)
                if left > 0:
                    time.sleep(left)
            self.transport.playing = False
            self.buttons.options = TRANSPORT

        app._play_thread = threading.Thread(target=loop, name="physchoreo-play", daemon=True)
        app._play_thread.start()

    def pause(self) -> None:
        self.transport.playing = False
        self.buttons.options = TRANSPORT

    @property
    def playing(self) -> bool:
        return self.transport.playing

    # ------------------------------------------------------------------ hotkeys
    def run_action(self, action: str) -> None:
        """Run one command of the shortcut table (user errors are shown, never raised)."""
        fn = {
            "play": self.toggle_play,
            "prev": lambda: self.seek(int(self.frame.value) - 1),
            "next": lambda: self.seek(int(self.frame.value) + 1),
            "home": lambda: self.seek(0),
            "end": lambda: self.seek(self.transport.n_frames - 1),
            "key": self.key_at_playhead,
            "delete": self.delete_selected,
            "undo": self.app.undo,
            "redo": self.app.redo,
            "copy": self.copy_selected,
            "paste": self.paste,
            "duplicate": self.duplicate,
        }.get(action)
        if fn is None:
            return
        self.actions_run.append(action)
        self.action_at = time.monotonic()
        pressed = time.time()
        self._action.t = pressed
        try:
            if action in ("prev", "next", "home", "end"):
                with self.seek_lock:  # the user moved the playhead: a re-simulation stops pulling it
                    self.user_seek_t = pressed
                    self.app._guard(fn)()
            else:
                self.app._guard(fn)()
        finally:
            self._action.t = None

    def action_pressed_at(self) -> float | None:
        """When the shortcut that the calling thread is running was pressed (time.time()), or
        None outside a shortcut: an edit made by a key counts from the key, so that a playhead
        key pressed after it always wins over the re-simulation it starts."""
        return getattr(self._action, "t", None)

    def key_at_playhead(self) -> None:
        """K: a keyframe for the selected target at the playhead: the form's keyframe when it
        makes one, else a "set E" that keys the target's current E(t) there."""
        app, st = self.app, self.app.studio
        t = self.current_time()
        form = app._form(t)
        try:
            kf = make_keyframe(**form)
        except ValueError:
            E = self.value_at(t)
            if E is None:
                raise
            kf = {"t": round(t, 6), "target": form["target"], "set": {"E": float(f"{E:.4g}")}}
        i = st.add_keyframe(kf)
        app._after_timeline_edit()  # the re-simulation first: its frames stream meanwhile
        self.select(i)
        app._say(f"keyframe added (K): {describe(st.keyframes[i])}")

    def value_at(self, t: float) -> float | None:
        d = self.app.plot_data
        if d is None or not len(d["t"]):
            return None
        v = float(np.interp(t, d["t"], d["E"]))
        return v if np.isfinite(v) and v > 0 else None

    def delete_selected(self) -> None:
        app, st = self.app, self.app.studio
        i = self.selected
        if i is None or not 0 <= i < len(st.keyframes):
            app._say("nothing selected to delete: drag a handle or pick a keyframe first", error=True)
            return
        text = describe(st.keyframes[i])
        st.delete_keyframe(i)
        app._after_timeline_edit()  # the re-simulation first: its frames stream meanwhile
        self.select(None)
        app._say(f"keyframe deleted: {text}")

    def copy_selected(self) -> None:
        st = self.app.studio
        if self.selected is None or not 0 <= self.selected < len(st.keyframes):
            self.app._say("nothing selected to copy", error=True)
            return
        self.clipboard = copy.deepcopy(st.keyframes[self.selected])
        self.app._say(f"copied: {describe(self.clipboard)}")

    def paste(self) -> None:
        app, st = self.app, self.app.studio
        if self.clipboard is None:
            app._say("nothing copied yet (Ctrl+C copies the selected keyframe)", error=True)
            return
        i = st.paste_keyframe(self.clipboard, self.current_time(), app.kf_target.value)
        app._after_timeline_edit()  # the re-simulation first: its frames stream meanwhile
        self.select(i)
        app._say(f"pasted: {describe(st.keyframes[i])}")

    def duplicate(self) -> None:
        app, st = self.app, self.app.studio
        if self.selected is None or not 0 <= self.selected < len(st.keyframes):
            app._say("nothing selected to duplicate", error=True)
            return
        i = st.duplicate_keyframe(self.selected, self.current_time())
        app._after_timeline_edit()  # the re-simulation first: its frames stream meanwhile
        self.select(i)
        app._say(f"duplicated: {describe(st.keyframes[i])}")

    # ------------------------------------------------------------------ selection
    def select(self, i: int | None) -> None:
        """Select keyframe i (None: none): the form shows it, the panel names it."""
        st = self.app.studio
        if i is not None and not 0 <= i < len(st.keyframes):
            i = None
        self.selected = i
        self.app.refresh_keyframes(select=i)
        self.sel_md.content = (
            f"**Selected keyframe:** #{i} {describe(st.keyframes[i])}" if i is not None else NONE_SELECTED
        )

    # ------------------------------------------------------------------ lanes
    def _fired(self, i: int) -> float | None:
        st = self.app.studio
        store = st.store
        if store is None:
            return None
        from timeline.checkpoints import keyframe_start

        try:
            tl = st.timeline()
        except Exception:  # noqa: BLE001  (a lane never breaks the panel)
            return None
        for k in tl.keyframes:
            if k.index == i and k.when is not None:
                t = keyframe_start(k, store.first_contact, store.object_names)
                return float(t) if np.isfinite(t) else None
        return None

    def refresh_lanes(self) -> None:
        """Lanes from the keyframes: one multi-slider per target, created or updated in place
        (a lane being dragged is left alone until its drag is committed)."""
        from viser._gui_api import _build_slider_marks

        st = self.app.studio
        gui = self.app.server.gui
        with self._lock:
            targets = st.targets()
            self.lanes = build_lanes(st.keyframes, targets, self._fired)
            names = [ln.target for ln in self.lanes]
            for name in list(self.lane_sliders):
                if name not in names:
                    self.lane_sliders.pop(name).remove()
                    self._lane_values.pop(name, None)
            step = 1.0 / self.fps
            for order, lane in enumerate(self.lanes):
                vals = lane.values()
                marks = lane.marks(st.keyframes)
                hint = lane_text(lane, st.keyframes)
                s = self.lane_sliders.get(lane.target)
                if s is None:
                    with self.lanes_folder:
                        s = gui.add_multi_slider(
                            lane.target,
                            0.0,
                            self.duration,
                            step,
                            vals,
                            min_range=0.0,
                            marks=marks,
                            hint=hint,
                            order=float(order),
                        )
                    s.on_update(lambda e, name=lane.target: self._on_lane(name, e))
                    self.lane_sliders[lane.target] = s
                elif self._drag is None or self._drag[0] != lane.target:
                    s._marks = _build_slider_marks(marks)
                    s.hint = hint
                    if tuple(s.value) != vals:
                        s.value = vals
                self._lane_values[lane.target] = vals

    def _install_pick_script(self) -> None:
        """Send the page the click-to-select script (viser has no public call for this; the
        message is the one viser itself uses to load plotly.js, kept for pages that connect
        later)."""
        from viser import _messages

        src = PICK_JS.replace("__UUID__", self.pick._impl.uuid)
        self.app.server.gui._websock_interface.queue_message(_messages.RunJavascriptMessage(source=src))

    def _on_pick(self, event: Any) -> None:
        if event.client is None:
            return
        try:
            slider_id, j_text, _nonce = str(self.pick.value).split("|")
            j = int(j_text)
        except ValueError:
            return
        with self._lock:
            name = next((n for n, sl in self.lane_sliders.items() if sl._impl.uuid == slider_id), None)
            lane = self._lane(name) if name is not None else None
        if lane is None or not 0 <= j < len(lane.handles):
            return
        if name in self.app.kf_target.options:
            self.app.kf_target.value = name
        self.select(lane.handles[j].index)

    def _lane(self, name: str) -> Lane | None:
        return next((ln for ln in self.lanes if ln.target == name), None)

    def _on_lane(self, name: str, event: Any) -> None:
        if event.client is None:  # set by the server (a refresh), not dragged
            return
        with self._lock:
            lane = self._lane(name)
            old = self._lane_values.get(name, ())
            new = tuple(float(v) for v in self.lane_sliders[name].value)
            j = moved_handle(old, new)
            if lane is None or j is None or j >= len(lane.handles):
                return
            h = lane.handles[j]
            first = self._drag is None or self._drag[:2] != (name, j)
            self._drag = (name, j, new[j])
            if self._drag_timer is not None:
                self._drag_timer.cancel()
            self._drag_timer = threading.Timer(DRAG_SETTLE_S, self._commit_drag)
            self._drag_timer.daemon = True
            self._drag_timer.start()
        if first:
            self.app.kf_target.value = (
                name if name in self.app.kf_target.options else self.app.kf_target.value
            )
            self.select(h.index)

    def _commit_drag(self) -> None:
        with self._lock:
            drag, self._drag = self._drag, None
            self._drag_timer = None
            if drag is None:
                return
            name, j, t = drag
            lane = self._lane(name)
        if lane is None or j >= len(lane.handles):
            return
        h = lane.handles[j]
        app, st = self.app, self.app.studio
        try:
            before = describe(st.keyframes[h.index])
            # a drag the browser sent in pieces (the handle rested mid-way) is one undo step
            i = st.retime_keyframe(h.index, snap(t, self.fps), end=h.end, merge=("retime", name, j))
            app._after_timeline_edit()  # the re-simulation first: its frames stream meanwhile
            self.select(i)
            app._say(f"retimed: {before} → {describe(st.keyframes[i])}")
        except Exception as exc:  # noqa: BLE001  (shown; the lane is put back)
            traceback.print_exc()
            from .app import _err_text

            app._say(_err_text(exc), error=True)
        finally:
            self.refresh_lanes()

    # ------------------------------------------------------------------ plot
    def plot_series(self, d: dict[str, np.ndarray], frame: int) -> tuple[np.ndarray, ...]:
        """The plot's arrays (E and E′ as log₁₀ Pa) with the playhead: two extra samples at its
        time (the curves interpolated there), the playhead series 0 and 1.05 on them and gaps elsewhere, so it
        draws as a vertical line on the same time axis as the curves."""
        t = np.asarray(d["t"], np.float64)
        tp = min(max(frame / self.fps, 0.0), self.duration)
        k = int(np.searchsorted(t, tp))

        def log(a: np.ndarray) -> np.ndarray:
            a = np.asarray(a, np.float64)
            return np.where(np.isfinite(a) & (a > 0), np.log10(np.where(a > 0, a, 1.0)), np.nan)

        E, Ee = log(d["E"]), log(d["E_eff"])
        s = np.asarray(d["s"], np.float64)

        def ins(a: np.ndarray) -> np.ndarray:
            v = float(np.interp(tp, t, a)) if len(t) else np.nan
            return np.concatenate([a[:k], [v, v], a[k:]])

        ph = np.full(len(t) + 2, np.nan)
        ph[k], ph[k + 1] = 0.0, 1.05
        return (np.concatenate([t[:k], [tp, tp], t[k:]]), ins(E), ins(Ee), ins(s), ph)

    def update_plot(self) -> None:
        d = self.app.plot_data
        if d is None:
            return
        self.plot.data = self.plot_series(d, int(self.frame.value))
