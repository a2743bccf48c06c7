"""The viser glue of the authoring app: panels, scene nodes and callbacks over a :class:`Studio`.

Everything that decides something lives in the Studio and the plain modules; this file only
turns GUI events into Studio calls and Studio state into scene nodes and GUI values.
Playback follows viser's record3d demo: one point-cloud node per frame, switched by visibility,
so scrubbing sends two visibility flags, never the points. While a rollout runs, each computed
frame replaces its node at once (streaming), and with "Follow re-simulation" the playhead shows it.
The Timeline panel (transport, playhead, plot, lanes, hotkeys) is :mod:`.panel`.
"""

from __future__ import annotations

import signal
import threading
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np

from engine.materials import MATERIALS
from engine.yamlio import InputError

from .colors import COLOR_MODES
from .keyframes import KIND_HELP, KINDS, describe, form_fields
from .panel import TimelinePanel
from .selection import CameraView
from .studio import Job, Studio

NEW_KEYFRAME = "(new keyframe)"
#: How particles are drawn (viser point-cloud options).
POINT_SHAPE = "rounded"
POINT_SHADING = "gradient"
REGIONS = ("all", "surface", "interior")
#: While the frame changes (scrubbing, playback) the surface particles of each frame are shown;
#: the full cloud of the current frame replaces them once the frame has stayed this long (s).
SCRUB_REST_S = 0.3
#: The surface preview is used only when it draws at most this share of the particles.
SCRUB_LOD_MAX_SHARE = 0.5
#: Send a frame switch at once rather than in viser's next 60 Hz message window.
SCRUB_FLUSH = True
#: The time text of a switch is sent this much later, in its own message: a GUI update in the same
#: batch as the visibility flags costs the page several ms before it draws the new frame.
SCRUB_TEXT_DELAY_S = 0.05


#: Without a scene camera, the view aims this many particle-extents below their centre.
CAMERA_AIM_BELOW = 0.45


def _err_text(exc: BaseException) -> str:
    if isinstance(exc, InputError):
        return "; ".join(str(p) for p in exc.problems)
    return f"{exc.__class__.__name__}: {exc}"


class ViewerApp:
    """Builds the GUI on `server` for `studio` and keeps them in sync."""

    def __init__(self, studio: Studio, server: Any):
        self.studio = studio
        self.server = server
        self.frame_nodes: list[Any] = []
        #: per frame, its surface particles only: what scrubbing and playback show (cheap to draw)
        self.lod_nodes: list[Any] = []
        self._frames_of: Any = None  # the rollout the frame nodes show
        self.frame_shown = -1
        self._full_on = -1  # the frame whose full node is visible (-1: none)
        self._lod_on = -1  # the frame whose surface node is visible (-1: none)
        self._frame_lock = threading.RLock()
        self._settle_at: tuple[float, int] | None = None  # (monotonic deadline, frame)
        self._time_at: tuple[float, int] | None = None  # when to show frame's time in the text
        self._settle_cv = threading.Condition(self._frame_lock)
        self._play_thread: threading.Thread | None = None
        self._resim_pending = False  # an edit came while a rollout ran: run again when it ends
        self._pending_asked = 0.0  # when that edit asked for its re-simulation (time.time())
        #: a playhead key after this time (the edit or click that asked for the running
        #: simulation) stops the run from pulling the playhead to each new frame
        self._follow_from = 0.0
        self._frame_cols: list[np.ndarray] = []  # per frame colours of the frame nodes
        self._node_idx: Any = slice(None)  # which particles the full frame nodes draw
        self._node_surf: np.ndarray | None = None  # which the surface previews draw (None: none)
        self._streamed_now: set[int] = set()  # frames the running rollout has streamed
        self._streamed_stale: set[int] = set()  # frames a cancelled or failed run streamed
        self.stream_shown: list[tuple[int, float]] = []  # (frame, monotonic s) streamed frames
        self.edit_at: float | None = None  # monotonic time of the last edit that re-simulates
        self._paint_cbs: list[Any] = []
        self._stop = threading.Event()
        self.last_error = ""
        self.notices: list[tuple[str, str]] = []  # (title, body) of every notification sent
        self.frame_switches: list[float] = []  # server-side time to issue each frame switch (s)
        studio.on_job_end = self._on_job_end
        studio.on_frame = self._on_frame
        self._setup_scene()
        self._build_gui()
        self.refresh_colors()
        self.refresh_keyframes()
        self._ticker = threading.Thread(target=self._tick, name="physchoreo-ticker", daemon=True)
        self._ticker.start()
        self._settler = threading.Thread(target=self._settle_loop, name="physchoreo-settle", daemon=True)
        self._settler.start()

    # ------------------------------------------------------------------ scene
    def _setup_scene(self) -> None:
        st, sv = self.studio, self.server
        ps = st.particles
        cam = st.base_scene.camera
        lo, hi = ps.x.min(axis=0), ps.x.max(axis=0)
        center = 0.5 * (lo + hi)
        if cam is not None:
            sv.initial_camera.position = tuple(cam.position)
            sv.initial_camera.look_at = tuple(cam.look_at)
            sv.initial_camera.fov = float(np.radians(cam.fov))
        else:
            size = max(float(np.max(hi - lo)), 0.05)
            # aim a little below the particles: they sit in the upper part of the view, above the
            # Timeline panel along the bottom
            aim = center - np.array([0.0, 0.0, CAMERA_AIM_BELOW * size])
            sv.initial_camera.position = tuple(aim + np.array([2.0, -2.0, 1.4]) * size)
            sv.initial_camera.look_at = tuple(aim)
        sv.initial_camera.up = (0.0, 0.0, 1.0)
        sv.scene.set_up_direction("+z")
        # no shadow maps: each render is cheaper (software WebGL renders them on the CPU)
        sv.scene.configure_default_lights(True, cast_shadow=False)
        extent = float(max(np.max(hi - lo), 0.1))
        sv.scene.add_grid(
            "/ground",
            width=4 * extent,
            height=4 * extent,
            cell_size=extent / 10,
            section_size=extent / 2,
            shadow_opacity=0.0,
            position=(center[0], center[1], 0.0),
        )
        self._add_particle_nodes()

    def _add_particle_nodes(self) -> None:
        """The meshes (hidden), the rest particles and the selection of the Studio's particles."""
        from .colors import palette

        st, sv = self.studio, self.server
        ps = st.particles
        self.mesh_nodes = []
        pal = palette(len(st.mesh_part_names))
        k = 0
        for om in st.prep.meshes:
            for pname, m in zip(om.part_names, om.parts, strict=True):
                self.mesh_nodes.append(
                    sv.scene.add_mesh_simple(
                        f"/meshes/{om.name}/{pname}",
                        np.asarray(m.vertices, np.float32),
                        np.asarray(m.faces, np.uint32),
                        color=tuple(int(c) for c in pal[k % len(pal)]),
                        opacity=0.25,
                        visible=bool(getattr(getattr(self, "show_meshes", None), "value", False)),
                        cast_shadow=False,
                        receive_shadow=False,
                    )
                )
                k += 1
        self.point_size = float(ps.spacing)
        self.rest_node = sv.scene.add_point_cloud(
            "/particles",
            ps.x,
            np.full((ps.n, 3), 200, np.uint8),
            point_size=self.point_size,
            precision="float32",
            point_shape=POINT_SHAPE,
            point_shading=POINT_SHADING,
        )
        self.sel_node = sv.scene.add_point_cloud(
            "/selection",
            np.zeros((1, 3), np.float32),
            (255, 40, 40),
            point_size=self.point_size * 1.3,
            visible=False,
        )

    # ------------------------------------------------------------------ GUI
    def _build_gui(self) -> None:
        st, gui = self.studio, self.server.gui
        gui.configure_theme(control_width="large", show_share_button=False)
        self.status = gui.add_markdown(self._status_text())
        self.msg = gui.add_markdown("")
        tabs = gui.add_tab_group()
        self.tabs = tabs
        with tabs.add_tab("Parts"):
            self._build_parts(gui)
        with tabs.add_tab("Fields"):
            self._build_fields(gui)
        with tabs.add_tab("Keyframe"):
            self._build_timeline(gui)
        with tabs.add_tab("Simulate"):
            self._build_simulate(gui)
        with tabs.add_tab("Export"):
            self._build_export(gui)
        del st
        self.tl = TimelinePanel(self)
        self.frame_slider = self.tl.frame  # the app's one frame control
        self.time_txt = self.tl.time_txt

    def _status_text(self) -> str:
        st = self.studio
        saves = st.saves
        return (
            f"**{st.scene_path.name}** · {st.particles.n} particles · {len(st.part_names)} parts · "
            f"{len(st.keyframes)} keyframes · saved: scene {saves['scene']}, paint {saves['paint']}, "
            f"timeline {saves['timeline']}"
        )

    def _say(self, text: str, error: bool = False) -> None:
        if error:
            self.last_error = text
        self.msg.content = ("**Error:** " if error else "") + text
        self.status.content = self._status_text()

    def _notify(self, title: str, body: str, color: str | None = None) -> None:
        """A notification on every open page (kept in ``notices`` for the tests; a page that
        opens later sees the message in the panels)."""
        self.notices.append((title, body))
        for client in list(self.server.get_clients().values()):
            try:
                client.add_notification(title, body, auto_close_seconds=15.0, color=color)
            except Exception:  # noqa: BLE001  (a page that went away)
                traceback.print_exc()

    def _guard(self, fn):
        """Wrap a callback: user errors are shown, never raised into viser."""

        def run(*a, **kw):
            try:
                return fn(*a, **kw)
            except InputError as exc:
                self._say(_err_text(exc), error=True)
            except Exception as exc:  # noqa: BLE001
                traceback.print_exc()
                self._say(_err_text(exc), error=True)

        return run

    # --- Parts
    def _build_parts(self, gui) -> None:
        st = self.studio
        self.obj_dd = gui.add_dropdown("Object", st.particles.object_names)
        self.obj_prompt = gui.add_text("Object prompt", st.object_prompts.get(self.obj_dd.value) or "")
        self.part_dd = gui.add_dropdown("Part", st.part_names)
        self.part_prompt = gui.add_text("Part prompt", st.part_prompts.get(self.part_dd.value, ""))
        self.parts_md = gui.add_markdown(self._parts_text())

        @self.obj_dd.on_update
        def _(_e) -> None:
            self.obj_prompt.value = st.object_prompts.get(self.obj_dd.value) or ""

        @self.obj_prompt.on_update
        @self._guard
        def _(_e) -> None:
            st.set_object_prompt(self.obj_dd.value, self.obj_prompt.value)
            self._after_parts_change()

        @self.part_dd.on_update
        def _(_e) -> None:
            self.part_prompt.value = st.part_prompts.get(self.part_dd.value, "")

        @self.part_prompt.on_update
        @self._guard
        def _(_e) -> None:
            st.set_prompt(self.part_dd.value, self.part_prompt.value)
            self._after_parts_change()

        with gui.add_folder("Paint"):
            self.paint_cb = gui.add_checkbox("Paint mode", False, hint="drag: rectangle select; click: brush")
            self.paint_action = gui.add_dropdown(
                "Brush action", ("add", "remove", "replace"), initial_value="add"
            )
            self.brush = gui.add_slider("Brush radius", 0.005, 0.25, 0.005, 0.04)
            self.visible_only = gui.add_checkbox("Visible points only", True)
            self.sel_md = gui.add_markdown("Selected: 0")
            clear = gui.add_button("Clear selection")
            self.new_name = gui.add_text("New part name", "painted")
            self.new_prompt = gui.add_text("New part prompt", "")
            new_btn = gui.add_button("New part from selection")
            add_btn = gui.add_button("Add selection to part")

        self.predict_btn = gui.add_button("Predict changed parts", color="green")
        self.predict_md = gui.add_markdown(f"Predictor: {st.predictor_name}")

        @self.paint_cb.on_update
        def _(_e) -> None:
            self._set_paint_mode(self.paint_cb.value)

        @clear.on_click
        def _(_e) -> None:
            st.clear_selection()
            self._show_selection()

        @new_btn.on_click
        @self._guard
        def _(_e) -> None:
            full = st.new_part(self.new_name.value, self.new_prompt.value)
            self._show_selection()
            self._after_parts_change()
            self.part_dd.value = full
            self._say(f"new part {full} ({st.part_counts()[full]} particles)")

        @add_btn.on_click
        @self._guard
        def _(_e) -> None:
            n = st.add_to_part(self.part_dd.value)
            self._show_selection()
            self._after_parts_change()
            self._say(f"{n} particles added to {self.part_dd.value}")

        @self.predict_btn.on_click
        @self._guard
        def _(_e) -> None:
            self.predict_btn.disabled = True
            try:
                t0 = time.perf_counter()
                done = st.predict()
                self._say(
                    f"predicted {', '.join(done) or 'nothing (no change)'} "
                    f"in {time.perf_counter() - t0:.1f} s"
                )
                self.predict_md.content = f"Predictor: {st.predictor_name}"
            finally:
                self.predict_btn.disabled = False
            self._after_parts_change()

    def _parts_text(self) -> str:
        from app.predictor.grounding import LOW_CONFIDENCE

        st = self.studio
        counts = st.part_counts()
        stale = st.stale_objects()
        preds = st.part_predictions()
        lines = []
        for n in st.part_names:
            tag = " (painted)" if n in st.painted else ""
            r = preds.get(n)
            low = ""
            if r is not None and float(r.get("model_probability", 1.0)) < LOW_CONFIDENCE:
                low = (
                    f" — **low confidence** ({r.get('model')} {float(r['model_probability']):.2f}):"
                    " name the material in the prompt"
                )
            lines.append(
                f"- `{n}`{tag}: {counts[n]} particles — {st.part_prompts.get(n) or '(object prompt)'}{low}"
            )
        if stale:
            lines.append(f"\n**Changed since the last prediction:** {', '.join(stale)}")
        return "\n".join(lines)

    def _after_parts_change(self) -> None:
        st = self.studio
        names = st.part_names
        cur = self.part_dd.value
        self.part_dd.options = names
        if cur in names:
            self.part_dd.value = cur
        self.parts_md.content = self._parts_text()
        targets = st.targets()
        if tuple(self.kf_target.options) != tuple(targets):
            v = self.kf_target.value
            self.kf_target.options = targets
            if v in targets:
                self.kf_target.value = v
        self.status.content = self._status_text()
        self.refresh_colors()
        self.refresh_plot()

    def _set_paint_mode(self, on: bool) -> None:
        sc = self.server.scene
        sc.remove_click_callback("all")
        sc.remove_rect_select_callback("all")
        if not on:
            return

        @sc.on_rect_select()
        @self._guard
        def _(ev) -> None:
            cam = CameraView.from_client(ev.client.camera)
            n = self.studio.select_rect(
                cam, ev.screen_min, ev.screen_max, self.paint_action.value, self.visible_only.value
            )
            self._show_selection()
            self._say(f"rectangle: {n} selected")

        @sc.on_click()
        @self._guard
        def _(ev) -> None:
            cam = CameraView.from_client(ev.client.camera)
            n = self.studio.select_brush(
                cam, ev.screen_pos, float(self.brush.value), self.paint_action.value, self.visible_only.value
            )
            self._show_selection()
            self._say(f"brush: {n} selected")

    def _show_selection(self) -> None:
        st = self.studio
        sel = st.selection
        self.sel_md.content = f"Selected: {sel.size}"
        if sel.size == 0:
            self.sel_node.visible = False
            return
        self.sel_node = self.server.scene.add_point_cloud(
            "/selection",
            st.particles.x[sel],
            (255, 40, 40),
            point_size=self.point_size * 1.3,
            precision="float32",
        )

    # --- Fields
    def _build_fields(self, gui) -> None:
        self.color_dd = gui.add_dropdown("Colour by", COLOR_MODES, initial_value="part")
        self.legend = gui.add_html("")
        self.show_meshes = gui.add_checkbox("Show meshes", False)
        gui.add_markdown("**Per-part summary**")
        self.summary_md = gui.add_markdown("")

        @self.color_dd.on_update
        def _(_e) -> None:
            self.refresh_colors()
            self._upload_frames()

        @self.show_meshes.on_update
        def _(_e) -> None:
            for m in self.mesh_nodes:
                m.visible = self.show_meshes.value

    def refresh_colors(self) -> None:
        from .colors import summary_markdown

        st = self.studio
        c, leg = st.colors(self.color_dd.value)
        self.legend_data = leg
        self.rest_node.colors = c
        self.legend.content = leg.to_html()
        self.summary_md.content = summary_markdown(st.summary(), st.part_predictions())

    # --- Timeline
    def _build_timeline(self, gui) -> None:
        st = self.studio
        gui.add_markdown(
            "The keyframe selected in the Timeline panel (or below); K there adds one at the playhead."
        )
        self.kf_list_md = gui.add_markdown("")
        hist = gui.add_button_group("History", ("Undo", "Redo"))
        self.hist_md = gui.add_markdown("")

        @hist.on_click
        @self._guard
        def _(_e) -> None:
            self.undo() if hist.value == "Undo" else self.redo()

        self.kf_dd = gui.add_dropdown("Keyframes", (NEW_KEYFRAME,))
        self.kf_kind = gui.add_dropdown("Kind", KINDS, initial_value="set")
        self.kf_help = gui.add_markdown(KIND_HELP["set"])
        self.kf_target = gui.add_dropdown("Target", st.targets())
        self.kf_region = gui.add_dropdown("Region", REGIONS, initial_value="all")
        self.kf_E = gui.add_text("E [Pa]", "")
        self.kf_nu = gui.add_text("nu", "")
        self.kf_rho = gui.add_text("rho [kg/m³]", "")
        self.kf_tau = gui.add_number("tau [s]", 0.0, min=0.0, step=0.01)
        self.kf_mat = gui.add_dropdown("Material", ("(none)", *MATERIALS), initial_value="(none)")
        self.kf_vec = gui.add_text("Vector x, y, z", "")
        self.kf_tend = gui.add_text("t end [s]", "")
        self.kf_contact = gui.add_dropdown(
            "Contact", ("ground", *st.particles.object_names), initial_value="ground"
        )
        add = gui.add_button("Add at current time", color="green")
        upd = gui.add_button("Update selected")
        dele = gui.add_button("Delete selected", color="red")

        @self.kf_kind.on_update
        def _(_e) -> None:
            self.kf_help.content = KIND_HELP[self.kf_kind.value]

        @self.kf_target.on_update
        def _(_e) -> None:
            self.refresh_plot()

        @self.kf_dd.on_update
        def _(e) -> None:
            i = self._kf_index()
            if i is not None:
                self._fill_form(st.keyframes[i])
            if e.client is not None:  # picked by the user: the panel selects it too
                self.tl.select(i)

        @add.on_click
        @self._guard
        def _(_e) -> None:
            i = st.add_keyframe(**self._form(self.current_time()))
            self._after_timeline_edit()  # the re-simulation first: its frames stream meanwhile
            self.tl.select(i)
            self._say(f"keyframe added: {describe(st.keyframes[i])}")

        @upd.on_click
        @self._guard
        def _(_e) -> None:
            i = self._kf_index()
            if i is None:
                raise InputError([])
            t = form_fields(st.keyframes[i])["t"]
            j = st.update_keyframe(i, **self._form(t))
            self._after_timeline_edit()  # the re-simulation first: its frames stream meanwhile
            self.tl.select(j)
            self._say(f"keyframe updated: {describe(st.keyframes[j])}")

        @dele.on_click
        @self._guard
        def _(_e) -> None:
            i = self._kf_index()
            if i is None:
                return
            st.delete_keyframe(i)
            self._after_timeline_edit()  # the re-simulation first: its frames stream meanwhile
            self.tl.select(None)
            self._say("keyframe deleted")

    def _kf_index(self) -> int | None:
        v = self.kf_dd.value
        if v == NEW_KEYFRAME:
            return None
        try:
            return int(v.split(" ", 1)[0].lstrip("#"))
        except ValueError:
            return None

    def _form(self, t: float) -> dict:
        mat = self.kf_mat.value
        return dict(
            kind=self.kf_kind.value,
            t=t,
            target=self.kf_target.value,
            region=self.kf_region.value,
            E=self.kf_E.value,
            nu=self.kf_nu.value,
            rho=self.kf_rho.value,
            tau=self.kf_tau.value,
            material=None if mat == "(none)" else mat,
            vector=self.kf_vec.value,
            t_end=self.kf_tend.value,
            contact=self.kf_contact.value,
        )

    def _fill_form(self, kf: dict) -> None:
        f = form_fields(kf)
        self.kf_kind.value = f["kind"]
        if f["target"] in self.kf_target.options:
            self.kf_target.value = f["target"]
        self.kf_region.value = f["region"]
        for box, key in ((self.kf_E, "E"), (self.kf_nu, "nu"), (self.kf_rho, "rho")):
            box.value = "" if f[key] is None else f"{f[key]:g}"
        self.kf_tau.value = f["tau"]
        self.kf_mat.value = f["material"] or "(none)"
        self.kf_vec.value = "" if f["vector"] is None else ", ".join(f"{v:g}" for v in f["vector"])
        self.kf_tend.value = "" if f["t_end"] is None else f"{f['t_end']:g}"
        if f["contact"]:
            self.kf_contact.value = f["contact"]

    def refresh_keyframes(self, select: int | None = None) -> None:
        st = self.studio
        opts = [NEW_KEYFRAME] + [f"#{i} {describe(k)}" for i, k in enumerate(st.keyframes)]
        self.kf_dd.options = opts
        self.kf_dd.value = opts[select + 1] if select is not None and select + 1 < len(opts) else NEW_KEYFRAME
        self.kf_list_md.content = (
            "\n".join(f"{i}. {describe(k)}" for i, k in enumerate(st.keyframes)) or "(no keyframes)"
        )
        done, undone = st.history.labels()
        self.hist_md.content = (
            f"History: {len(done)} step(s)"
            + (f", last: {done[-1]}" if done else "")
            + (f" · redo: {undone[0]}" if undone else "")
        )
        self.status.content = self._status_text()
        if hasattr(self, "tl"):
            self.tl.refresh_lanes()
        self.refresh_plot()

    def refresh_plot(self) -> None:
        try:
            d = self.studio.schedule(self.kf_target.value)
        except Exception as exc:  # noqa: BLE001  (a plot must never break the panel)
            self.plot_data = None
            self._say(f"schedule plot: {_err_text(exc)}", error=True)
            return
        self.plot_data = d
        if hasattr(self, "tl"):
            self.tl.update_plot()

    def _after_timeline_edit(self) -> None:
        """After an edit: re-simulate when that is on and there is a rollout (a rollout still
        running is cancelled and run again with the edit)."""
        st = self.studio
        if st.result is None or not self.auto_resim.value:
            return
        self.edit_at = time.monotonic()
        asked = time.time()
        pressed = self.tl.action_pressed_at() if hasattr(self, "tl") else None
        if pressed is not None:
            asked = min(asked, pressed)
        if not st.sim_job.running:
            try:
                self._start_sim(asked)
                return
            except InputError:
                if not st.sim_job.running:  # refused for another reason
                    raise
                # a queued re-run started between the check and the start: run again after it
        self._resim_pending, self._pending_asked = True, asked
        st.cancel()

    # --- undo / redo (every edit of the Studio)
    def undo(self) -> None:
        label = self.studio.undo()
        self._after_history(f"undone: {label}" if label else "nothing to undo")

    def redo(self) -> None:
        label = self.studio.redo()
        self._after_history(f"redone: {label}" if label else "nothing to redo")

    def _after_history(self, text: str) -> None:
        st = self.studio
        with st.lock:
            self.obj_prompt.value = st.object_prompts.get(self.obj_dd.value) or ""
            if self.part_dd.value in st.part_names:
                self.part_prompt.value = st.part_prompts.get(self.part_dd.value, "")
            self.bound_dd.value = st.base_scene.sim.bound
        self._show_selection()
        self._after_parts_change()
        sel = self.tl.selected
        self._after_timeline_edit()  # the re-simulation first: its frames stream meanwhile
        self.tl.select(sel if sel is not None and sel < len(st.keyframes) else None)
        self._say(text)

    # --- Simulate / playback
    def _build_simulate(self, gui) -> None:
        st = self.studio
        sim = st.base_scene.sim
        self.sim_info_md = gui.add_markdown(self._sim_info_text())
        self.sim_btn = gui.add_button("Simulate", color="green")
        self.cancel_btn = gui.add_button("Cancel", disabled=True, color="red")
        self.sim_bar = gui.add_progress_bar(0.0, animated=False)
        self.sim_md = gui.add_markdown("not simulated yet")
        self.auto_resim = gui.add_checkbox("Re-simulate after edits", True)
        self.bound_dd = gui.add_dropdown(
            "Wave-speed bound",
            ("shared", "clamp"),
            initial_value=sim.bound,
            hint="how c_max bounds stiffness: shared scales every deformable E by one factor "
            "(the paper's rule); clamp scales only the particles faster than c_max",
        )
        with gui.add_folder("Scene file", expand_by_default=False):
            self.reload_btn = gui.add_button(
                "Reload scene", hint="read the scene file again and fill it (meshes, sizes, spacing)"
            )
            self.fill_bar = gui.add_progress_bar(0.0, visible=False)
            self.fill_md = gui.add_markdown("")
        self.show_rest = gui.add_checkbox("Show rest particles", True)
        self.surface_only = gui.add_checkbox(
            "Surface particles only",
            False,
            hint="faster playback on slow graphics: the fill inside is not drawn",
        )

        @self.surface_only.on_update
        def _(_e) -> None:
            self._frames_of = None
            self._upload_frames()

        @self.bound_dd.on_update
        @self._guard
        def _(_e) -> None:
            st.set_bound(str(self.bound_dd.value))
            self._say(f"wave-speed bound: {self.bound_dd.value} (saved to the scene)")
            self.refresh_plot()
            self._after_timeline_edit()  # re-simulates (from frame 0) when that is on

        @self.sim_btn.on_click
        @self._guard
        def _(_e) -> None:
            self._start_sim()

        @self.cancel_btn.on_click
        def _(_e) -> None:
            st.cancel()
            st.cancel(st.export_job)
            st.cancel(st.fill_job)

        @self.reload_btn.on_click
        @self._guard
        def _(_e) -> None:
            self.start_reload()

        @self.show_rest.on_update
        def _(_e) -> None:
            self._update_rest_visibility()

    def _sim_info_text(self) -> str:
        st = self.studio
        sim, ps = st.base_scene.sim, st.particles
        rep = st.last_report or {}
        grid = f", grid {rep['grid']} cells" if rep.get("grid") else ""
        return (
            f"{sim.duration:g} s at {sim.fps:g} fps ({sim.n_frames} frames), {ps.n} particles at "
            f"{ps.spacing * 1000:.3g} mm{grid}"
        )

    def start_reload(self) -> Any:
        """Fill the scene file again in the background: the progress bar and Cancel show it; the
        particles are replaced once the fill is complete."""
        job = self.studio.reload()
        self.playing = False
        self.reload_btn.disabled = self.sim_btn.disabled = True
        self.cancel_btn.disabled = False
        self.fill_bar.value, self.fill_bar.visible = 0.0, True
        self.fill_md.content = "filling…"
        return job

    def _after_reload(self) -> None:
        """New particles (a reload): new scene nodes, no rollout, every panel from the Studio."""
        st = self.studio
        with self._frame_lock, self.server.atomic():
            for node in [*self.frame_nodes, *self.lod_nodes, *self.mesh_nodes, self.rest_node, self.sel_node]:
                node.remove()
            self.frame_nodes, self.lod_nodes = [], []
            self._frames_of, self.frame_shown, self._full_on, self._lod_on = None, -1, -1, -1
            self._frame_cols, self._node_idx, self._node_surf = [], slice(None), None
            self._streamed_now, self._streamed_stale = set(), set()
            self._add_particle_nodes()
        names = st.particles.object_names
        self.obj_dd.options = names
        self.obj_prompt.value = st.object_prompts.get(self.obj_dd.value) or ""
        self.kf_contact.options = ("ground", *names)
        if st.base_scene.sim.bound in self.bound_dd.options:
            self.bound_dd.value = st.base_scene.sim.bound
        self.tl.set_frames(st.base_scene.sim.n_frames)
        self.sim_md.content = "not simulated yet"
        self.sim_bar.value = 0.0
        self.sim_info_md.content = self._sim_info_text()
        self.predict_md.content = f"Predictor: {st.predictor_name}"
        self._show_selection()
        self._after_parts_change()
        self.refresh_keyframes()
        self._update_rest_visibility()

    def _start_sim(self, asked: float | None = None) -> None:
        """asked: when the edit that wants this run was made (a queued re-run starts later)."""
        self.playing = False
        self._follow_from = time.time() if asked is None else asked
        with self._frame_lock:
            self._streamed_stale |= self._streamed_now
            self._streamed_now = set()
        self.studio.simulate()
        self.sim_btn.disabled = self.reload_btn.disabled = True
        self.cancel_btn.disabled = False
        self.sim_md.content = "running…"

    def current_time(self) -> float:
        return self.tl.current_time()

    @property
    def playing(self) -> bool:
        return self.tl.playing

    @playing.setter
    def playing(self, on: bool) -> None:
        if on:
            self.tl.play()
        else:
            self.tl.pause()

    def _tick(self) -> None:
        while not self._stop.wait(0.25):
            for job, bar, md in (
                (self.studio.sim_job, self.sim_bar, self.sim_md),
                (self.studio.export_job, self.exp_bar, self.exp_md),
                (self.studio.fill_job, self.fill_bar, self.fill_md),
            ):
                if job.running:
                    bar.value = 100.0 * job.progress
                    md.content = f"running: {job.message}"

    def _on_job_end(self, job: Job) -> None:
        st = self.studio
        if job.kind == "fill":
            self._on_fill_end(job)
        elif job.kind == "simulate":
            self.sim_btn.disabled = False
            self.reload_btn.disabled = False
            self.cancel_btn.disabled = True
            self.sim_bar.value = 100.0 * job.progress
            text = f"{job.state}: {job.message} ({job.finished - job.started:.1f} s)"
            walls = st.wall_warning if job.state in ("done", "diverged") else None
            if walls:
                text += f"\n\n**Warning:** {walls}"
            self.sim_md.content = text
            self.sim_info_md.content = self._sim_info_text()
            if walls:
                self._notify("Particles reached the domain walls", walls, color="yellow")
            if job.state in ("done", "diverged"):
                self._upload_frames(from_frame=job.start_frame)
                self.tl.refresh_lanes()  # contact events: where they fired in this rollout
            if self._resim_pending and not self._stop.is_set():
                self._resim_pending = False
                try:
                    self._start_sim(self._pending_asked)
                except Exception as exc:  # noqa: BLE001
                    if not st.sim_job.running:  # else an edit started the run with every change
                        self._say(_err_text(exc), error=True)
        else:
            self.exp_bar.value = 100.0 * job.progress
            self.exp_md.content = f"{job.state}: {job.message}"
            self._refresh_downloads()
        self.status.content = self._status_text()

    def _on_fill_end(self, job: Job) -> None:
        self.sim_btn.disabled = self.reload_btn.disabled = False
        self.cancel_btn.disabled = True
        self.fill_bar.visible = False
        self.fill_md.content = f"{job.state}: {job.message} ({job.finished - job.started:.1f} s)"
        if job.state == "done":
            self._after_reload()
            self._say(f"scene reloaded: {job.message}")
        elif job.state == "cancelled":
            self._say(job.message)
            self._notify("Fill cancelled", job.message)
        else:
            self._say(f"reload failed: {job.message}", error=True)
            self._notify("Reload failed", job.message, color="red")

    def _upload_frames(self, from_frame: int = 0) -> None:
        """One point cloud per frame, all hidden but the current one. When only the colour mode
        changed (same rollout), only the colours are sent. After a re-simulation from
        `from_frame` (same particles and frame count) only the frames after it are sent again
        (and the colours of the earlier ones that changed)."""
        st = self.studio
        res = st.result
        if res is None:
            return
        cols, _ = st.frame_colors(self.color_dd.value)
        sv = self.server
        nf = len(res.times)
        keep = min(max(self.frame_shown, 0), nf - 1)
        surf = np.flatnonzero(st.particles.surface)
        idx = surf if self.surface_only.value else slice(None)
        # the scrub preview: worth it when the surface is a small part of the particles
        lod = not self.surface_only.value and 0 < len(surf) <= SCRUB_LOD_MAX_SHARE * st.particles.n

        def cloud(name: str, i: int, sub: Any, visible: bool) -> Any:
            return sv.scene.add_point_cloud(
                name,
                res.positions[i][sub],
                cols[i][sub],
                point_size=self.point_size,
                precision="float32",
                point_shape=POINT_SHAPE,
                point_shading=POINT_SHADING,
                visible=visible,
            )

        with self._frame_lock, sv.atomic():
            same_nodes = len(self.frame_nodes) == nf and len(self.lod_nodes) == nf * lod
            if self._frames_of is res and same_nodes:
                # the same rollout (a colour change, or a run that found nothing to redo): new
                # colours; frames a cancelled run streamed get the rollout's points back
                resend = self._streamed_stale | self._streamed_now
                for i, c in enumerate(cols):
                    if i in resend:
                        self.frame_nodes[i] = cloud(f"/frames/f{i:04d}", i, idx, i == self._full_on)
                        if lod:
                            self.lod_nodes[i] = cloud(f"/frames_lod/f{i:04d}", i, surf, i == self._lod_on)
                        continue
                    self.frame_nodes[i].colors = c[idx]
                    if lod:
                        self.lod_nodes[i].colors = c[surf]
                self._frame_cols = cols
                self._streamed_now, self._streamed_stale = set(), set()
                return
            if same_nodes and self._frames_of is not None and from_frame > 0 and len(self._frame_cols) == nf:
                # frames this run streamed hold its points already; frames after the start it did
                # not stream, and frames an earlier cancelled run streamed, are sent again
                now, stale = self._streamed_now, self._streamed_stale
                for i in range(nf):
                    if (i > from_frame or i in stale) and i not in now:
                        self.frame_nodes[i] = cloud(f"/frames/f{i:04d}", i, idx, i == self._full_on)
                        if lod:
                            self.lod_nodes[i] = cloud(f"/frames_lod/f{i:04d}", i, surf, i == self._lod_on)
                    elif not np.array_equal(cols[i], self._frame_cols[i]):
                        self.frame_nodes[i].colors = cols[i][idx]
                        if lod:
                            self.lod_nodes[i].colors = cols[i][surf]
                self._frame_cols, self._frames_of = cols, res
                self._node_idx, self._node_surf = idx, (surf if lod else None)
                self._streamed_now, self._streamed_stale = set(), set()
                return
            for node in self.frame_nodes[nf:] + self.lod_nodes[nf if lod else 0 :]:
                node.remove()
            self.frame_nodes = [cloud(f"/frames/f{i:04d}", i, idx, i == keep) for i in range(nf)]
            self.lod_nodes = (
                [cloud(f"/frames_lod/f{i:04d}", i, surf, False) for i in range(nf)] if lod else []
            )
            self._full_on, self._lod_on = keep, -1
            self._frames_of = res
            self._frame_cols = cols
            self._node_idx, self._node_surf = idx, (surf if lod else None)
            self._streamed_now, self._streamed_stale = set(), set()
        self.frame_shown = keep
        self.tl.set_frames(nf)
        self._update_rest_visibility()

    def _on_frame(self, f: int, pos: np.ndarray) -> None:
        """A frame of the running rollout was computed: replace its nodes now (streaming) and,
        with "Follow re-simulation", show it."""
        sv = self.server
        with self._frame_lock:
            nodes = self.frame_nodes
            if not nodes or f >= len(nodes) or len(self._frame_cols) != len(nodes):
                return  # the first rollout: its frames are uploaded when it ends
            c = self._frame_cols[f]
            idx, surf = self._node_idx, self._node_surf

            def cloud(name: str, sub: Any, visible: bool) -> Any:
                return sv.scene.add_point_cloud(
                    name,
                    pos[sub],
                    c[sub],
                    point_size=self.point_size,
                    precision="float32",
                    point_shape=POINT_SHAPE,
                    point_shading=POINT_SHADING,
                    visible=visible,
                )

            with sv.atomic():
                nodes[f] = cloud(f"/frames/f{f:04d}", idx, f == self._full_on)
                if surf is not None and len(self.lod_nodes) == len(nodes):
                    self.lod_nodes[f] = cloud(f"/frames_lod/f{f:04d}", surf, f == self._lod_on)
            sv.flush()
            self._streamed_now.add(f)
        self.stream_shown.append((f, time.monotonic()))
        with self.tl.seek_lock:  # a playhead key pressed now waits, then wins
            if self.tl.follow.value and not self.tl.playing and self.tl.user_seek_t < self._follow_from:
                self.tl.seek(f)

    def _update_rest_visibility(self) -> None:
        with self._frame_lock:
            has_frames = bool(self.frame_nodes)
            self.rest_node.visible = self.show_rest.value or not has_frames
            if has_frames and self.frame_shown >= 0:
                if self.show_rest.value:
                    self._show_nodes(-1, -1)
                else:
                    self._show_nodes(self.frame_shown, -1)

    def _show_nodes(self, full: int, lod: int) -> None:
        """Make the full node of frame `full` and the surface node of frame `lod` the visible
        ones (-1: none), in one message batch."""

        def swap(nodes: list[Any], on: int, new: int) -> int:
            if on != new:
                if 0 <= on < len(nodes):
                    nodes[on].visible = False
                if 0 <= new < len(nodes):
                    nodes[new].visible = True
            return new

        with self._frame_lock:
            with self.server.atomic():
                self._full_on = swap(self.frame_nodes, self._full_on, full)
                self._lod_on = swap(self.lod_nodes, self._lod_on, lod)
            # send now: viser otherwise holds a batch up to one 60 Hz window (~17 ms)
            if SCRUB_FLUSH:
                self.server.flush()

    def _settle_loop(self) -> None:
        """Deferred work of a frame switch: the time text once the new frame is drawn
        (SCRUB_TEXT_DELAY_S), and the full cloud in place of the preview once the shown frame has
        stayed SCRUB_REST_S."""
        with self._settle_cv:
            while not self._stop.is_set():
                pending = [d for d in (self._settle_at, self._time_at) if d is not None]
                if not pending:
                    self._settle_cv.wait(0.5)
                    continue
                left = min(d[0] for d in pending) - time.monotonic()
                if left > 0:
                    self._settle_cv.wait(left)
                    continue
                now = time.monotonic()
                if self._time_at is not None and self._time_at[0] <= now:
                    i, self._time_at = self._time_at[1], None
                    self._set_time_text(i)
                if self._settle_at is not None and self._settle_at[0] <= now:
                    i, self._settle_at = self._settle_at[1], None
                    if self.frame_shown == i and self._lod_on == i and not self.show_rest.value:
                        self._show_nodes(i, -1)

    def _set_time_text(self, i: int) -> None:
        fps = float(self.studio.base_scene.sim.fps)
        self.time_txt.value = f"{i / fps:.3f} s (frame {i})"
        self.tl.update_plot()  # the playhead on the plot, with the time text (not on each switch)

    def show_frame(self, i: int) -> None:
        """Show frame `i`: its surface preview at once when the app has one (the full cloud follows
        once the frame stays SCRUB_REST_S), else its full node (a few visibility flags, no points).
        The time text follows a moment later, so that the page draws the frame first."""
        t0 = time.perf_counter()
        if not self.frame_nodes:
            self._set_time_text(i)
            return
        i = max(0, min(i, len(self.frame_nodes) - 1))
        if self.show_rest.value:  # scrubbing means looking at the rollout
            self.show_rest.value = False
            self.rest_node.visible = False
        with self._frame_lock:
            if self.lod_nodes and len(self.lod_nodes) == len(self.frame_nodes):
                if i != self._full_on:  # a new frame: its surface first, the full cloud once it stays
                    self._show_nodes(-1, i)
                    self._settle_at = (time.monotonic() + SCRUB_REST_S, i)
            else:
                self._show_nodes(i, -1)
            self.frame_shown = i
            # throttled, not debounced: a burst of switches shows its latest frame's time every
            # SCRUB_TEXT_DELAY_S
            due = time.monotonic() + SCRUB_TEXT_DELAY_S if self._time_at is None else self._time_at[0]
            self._time_at = (due, i)
            self._settle_cv.notify()
        self.frame_switches.append(time.perf_counter() - t0)

    def play(self) -> None:
        self.tl.play()

    # --- Export
    def _build_export(self, gui) -> None:
        st = self.studio
        self.exp_folder = gui.add_text(
            "Folder", str(st.out_dir.relative_to(st.folder)), hint="inside the scene's folder"
        )
        self.exp_video = gui.add_checkbox("Video (tracking + depth)", True)
        self.exp_rrd = gui.add_checkbox("Rerun .rrd", True)
        self.exp_ply = gui.add_checkbox("PLY sequence", True)
        self.exp_frames = gui.add_number("Video frames (4k+1)", 121, min=5, step=4)
        self.exp_fps = gui.add_number("Video fps", 24.0, min=1.0, step=1.0)
        self.exp_size = gui.add_text("Size WxH", "1280x704")
        exp_btn = gui.add_button("Export", color="green")
        self.exp_bar = gui.add_progress_bar(0.0)
        self.exp_md = gui.add_markdown("")
        self.dl_buttons: dict[str, Any] = {}
        for name in ("video", "depth video", "rrd", "ply"):
            b = gui.add_button(f"Download {name}", visible=False)
            self.dl_buttons[name] = b
            b.on_click(self._guard(lambda e, n=name: self._download(e, n)))

        @exp_btn.on_click
        @self._guard
        def _(_e) -> None:
            w, h = (int(v) for v in self.exp_size.value.lower().split("x"))
            st.export(
                self.exp_folder.value,
                video=self.exp_video.value,
                rrd=self.exp_rrd.value,
                ply=self.exp_ply.value,
                frames=int(self.exp_frames.value),
                fps=float(self.exp_fps.value),
                size=(w, h),
            )
            self.exp_md.content = "running…"

    def _refresh_downloads(self) -> None:
        for name, b in self.dl_buttons.items():
            b.visible = name in self.studio.exports

    def _download(self, event, name: str) -> None:
        fname, data = self.studio.download(name)
        event.client.send_file_download(fname, data, save_immediately=True)
        self._say(f"sent {fname} ({len(data) / 1e6:.1f} MB)")

    def close(self) -> None:
        self.playing = False
        self._stop.set()
        t = self.tl._drag_timer
        if t is not None:
            t.cancel()
        with self._settle_cv:
            self._settle_cv.notify()


def make_app(studio: Studio, host: str = "127.0.0.1", port: int = 8080) -> ViewerApp:
    """Start a viser server on host:port for `studio` (never 0.0.0.0 unless asked)."""
    import viser

    server = viser.ViserServer(host=host, port=port, label="PhysChoreo Studio", verbose=False)
    return ViewerApp(studio, server)


def serve(scene_path: str, timeline: str | None = None, host: str = "127.0.0.1", port: int = 8080) -> int:
    """`physchoreo view`: check the scene, start the server and print the URL, fill the scene in
    the background (the page shows a progress bar and Cancel meanwhile), then serve the Studio
    until Ctrl-C. A scene that cannot be loaded ends with its problems (exit 2)."""
    import viser

    from engine.loader import load_scene

    from .loading import LoadingScreen

    print(f"loading {scene_path} …", flush=True)
    load_scene(scene_path)  # a bad scene file: its problems, before any server starts
    server = viser.ViserServer(host=host, port=port, label="PhysChoreo Studio", verbose=False)
    # Ctrl-C and SIGTERM stop the server even when started where SIGINT is ignored (a background
    # job of a script inherits SIG_IGN, and Python then keeps it); put back in the finally below
    before = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    for sig in before:
        signal.signal(sig, _interrupt)
    app = None
    try:
        shown = "127.0.0.1" if host in ("127.0.0.1", "localhost") else host
        print(f"PhysChoreo Studio: http://{shown}:{server.get_port()}  (Ctrl-C to stop)", flush=True)
        loader = LoadingScreen(server, scene_path, timeline)
        loader.start()
        studio = loader.wait()
        loader.remove()
        app = ViewerApp(studio, server)
        # (the initial camera it sets is sent to pages already open too)
        print(f"  scene {studio.scene_path}", flush=True)
        print(f"  timeline {studio.timeline_path}; output {studio.out_dir}", flush=True)
        # short sleeps: Ctrl-C's handler may run on another thread, and a long sleep of the main
        # thread would not wake for it (Python raises KeyboardInterrupt only in the main thread)
        while True:
            time.sleep(0.25)
    except KeyboardInterrupt:
        pass
    finally:
        if app is not None:
            app.close()
        server.stop()
        for sig, h in before.items():
            if h is not None:  # (None: set outside Python, cannot be put back)
                signal.signal(sig, h)
    return 0


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


__all__ = ["ViewerApp", "make_app", "serve", "Path"]
