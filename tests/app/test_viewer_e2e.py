"""End to end in a real headless Chromium (Debian's /usr/bin/chromium driven by Playwright):
load, paint a region and give it a prompt, predict, add a keyframe, simulate, scrub, press K at
frame 3 (re-simulated from its checkpoint, the new frames streamed: the time from the key press
to the first re-simulated frame on screen is measured and must be <= 2 s), drag the keyframe's
handle on its lane (file saved, re-simulated from the earlier time), the transport hotkeys, four
more edits by key then five undos and redos compared byte for byte with the file's states,
export and download, reload and reopen. Asserts on what the app then holds and on the saved
files. Screenshots go to test-artifacts/viewer/; with PHYSCHOREO_README_SHOTS=1 the panel shots
also replace the README's docs/screenshots/*.png (off by default, so `make test` leaves tracked files alone).

The viewer runs in this process (a thread), so the test can read its state directly.

Why every input is confirmed on the server before the next one: viser's browser client sends GUI
changes through one shared sender throttled to 50 ms that keeps only the latest message, so an
input followed within 50 ms by another input or a click is dropped (often on a loaded machine,
where the browser's timers run late). `enter` therefore waits until the app's handle holds the
value and re-enters it if it was lost. Jobs count as finished once their thread (which runs the
app's end-of-job callback: frame nodes, download buttons) has exited. Waits that depend on
machine load are generous (WAIT) but return as soon as their condition holds.
"""

from __future__ import annotations

import os
import re
import shutil
import socket
import time
from pathlib import Path

import numpy as np
import pytest

from app.viewer.bench_scrub import ARGS as LAUNCH_ARGS
from app.viewer.bench_scrub import CHROMIUM as CHROMIUM_PATH
from tests.app.viewer_util import tiny_scene

CHROMIUM = Path(CHROMIUM_PATH)
ROOT = Path(__file__).resolve().parents[2]
ARTIFACTS = ROOT / "test-artifacts" / "viewer"
SHOTS = ROOT / "docs" / "screenshots"

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(not CHROMIUM.exists(), reason=f"{CHROMIUM} is missing (apt-get install chromium)"),
]

JS_VISIBLE = """(name) => {
  const m = window.__viserMutable;
  const o = m && m.nodeRefFromName ? m.nodeRefFromName[name] : null;
  return o ? o.visible : null;
}"""


#: a watcher in the page: the time of the last key press, and when (and which) one of `names` is
#: first visible with new points (a frame the server sent again); checked on every animation
#: frame of the page
JS_WATCH = """(names) => {
  const m = window.__viserMutable;
  // the points a node draws: the position buffer of the first mesh under it (a new buffer when
  // the server sent the node again; the node object itself is reused for the same name)
  const pts = (o) => {
    let a = null;
    if (o) o.traverse((c) => {
      const p = c.geometry && c.geometry.attributes ? c.geometry.attributes.position : null;
      if (!a && p) a = p.array;
    });
    return a;
  };
  const old = names.map((n) => pts(m.nodeRefFromName[n]));
  window.__pcFirstNew = null;
  window.__pcFirstName = null;
  if (!window.__pcKeyHooked) {
    window.__pcKeyHooked = true;
    window.addEventListener("keydown", () => { window.__pcKeyDown = performance.now(); }, true);
  }
  window.__pcKeyDown = performance.now();
  const poll = () => {
    for (let i = 0; i < names.length; i++) {
      const o = m.nodeRefFromName[names[i]];
      const a = pts(o);
      if (o && a && a !== old[i] && o.visible) {
        window.__pcFirstNew = performance.now();
        window.__pcFirstName = names[i];
        return;
      }
    }
    requestAnimationFrame(poll);
  };
  requestAnimationFrame(poll);
}"""

#: figures measured by the test (printed; kept here for a caller that wants them)
TIMINGS: dict[str, float] = {}


def blur(page) -> None:
    """Move the keyboard focus out of any input, so that hotkeys reach the app."""
    page.evaluate(
        "() => document.activeElement && document.activeElement.blur && document.activeElement.blur()"
    )


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


#: seconds a wait that depends on machine load may take (each returns as soon as it is met)
WAIT = 60.0
#: seconds after which an input the server has not received is entered again
RETRY = 3.0


def wait_until(cond, timeout: float = WAIT, what: str = "condition", step: float = 0.1):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = cond()
        if v:
            return v
        time.sleep(step)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what() if callable(what) else what}")


def gui_row(page, label: str):
    lab = page.locator("label").filter(has_text=re.compile("^" + re.escape(label) + "$")).first
    return lab.locator("xpath=ancestor::div[contains(@class, 'Flex-root')][1]")


def enter(page, do, applied, what: str, redo=None, timeout: float = WAIT) -> None:
    """Run the UI input `do`, then wait until `applied()` (the server-side handle holds the
    value); if it does not within RETRY s (doubling each time), run `redo` (default `do`) again:
    viser's client can drop an input message (see the module docstring)."""
    do()
    end = time.monotonic() + timeout
    gap = RETRY
    nxt = time.monotonic() + gap
    redone = False
    while True:
        if applied():
            if not redone:
                return
            # a redo sends intermediate values ("" first); wait in the browser past its 50 ms
            # throttle, so the final message has left before the next input could displace it
            page.evaluate("() => new Promise((r) => setTimeout(r, 250))")
            if applied():
                return
        now = time.monotonic()
        if now > end:
            raise AssertionError(f"timed out after {timeout:.0f} s waiting for the server to get {what}")
        if now > nxt:
            (redo or do)()
            redone = True
            gap *= 2
            nxt = time.monotonic() + gap
        time.sleep(0.05)


def fill(page, label: str, text: str, applied) -> None:
    """Type `text` into the labelled text or number box and wait until `applied()`."""
    box = gui_row(page, label).locator("input:not([type='hidden'])").last

    def redo() -> None:  # the box may already show `text`: change it so the client sends again
        box.fill("")
        box.fill(text)

    enter(page, lambda: box.fill(text), applied, f"{label} = {text!r}", redo)


def choose(page, label: str, option: str, applied, other: str | None = None) -> None:
    """Pick `option` in the labelled dropdown and wait until `applied()`. A retry picks `other`
    first (re-picking the shown option sends nothing)."""
    box = gui_row(page, label).locator("input:not([type='hidden'])").first

    def pick(o: str) -> None:
        box.click()
        page.get_by_role("option", name=o, exact=True).first.click()

    def redo() -> None:
        if other is not None:
            pick(other)
        pick(option)

    enter(page, lambda: pick(option), applied, f"{label} = {option!r}", redo)


def job_finished(job) -> bool:
    """The job ended and its thread, which runs the app's end-of-job callback, has exited."""
    return job.state not in ("idle", "running") and job.thread is not None and not job.thread.is_alive()


def resim_done(app) -> bool:
    """The re-simulation ended and no edit is waiting to start another."""
    return job_finished(app.studio.sim_job) and not app._resim_pending


def shot(page, name: str, readme: bool = False) -> None:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.wait_for_timeout(400)
    page.screenshot(path=str(ARTIFACTS / f"{name}.png"))
    if readme and os.environ.get("PHYSCHOREO_README_SHOTS") == "1":
        SHOTS.mkdir(parents=True, exist_ok=True)
        shutil.copy(ARTIFACTS / f"{name}.png", SHOTS / f"{name}.png")


def connect(page, port: int) -> None:
    page.goto(f"http://127.0.0.1:{port}", timeout=WAIT * 1000)
    page.wait_for_function("() => !document.body.innerText.includes('Connecting')", timeout=WAIT * 1000)
    page.wait_for_function(f"(name) => ({JS_VISIBLE})(name) === true", arg="/particles", timeout=WAIT * 1000)
    # headless Chromium renders WebGL in software and viser says so in a notification over the
    # canvas; hide notifications so they cover neither the drag nor the screenshots
    page.add_style_tag(content="[class*='Notification'] { display: none !important; }")
    page.wait_for_timeout(300)


def test_viewer_end_to_end(tmp_path):
    from playwright.sync_api import sync_playwright

    from app.viewer import files
    from app.viewer.app import make_app
    from app.viewer.panel import PANEL_HEIGHT
    from app.viewer.selection import CameraView, project
    from app.viewer.studio import Studio

    scene_path = tiny_scene(tmp_path / "scene", duration=0.25, grid=36, two_objects=False)
    studio = Studio(scene_path)
    port = free_port()
    app = make_app(studio, host="127.0.0.1", port=port)
    assert app.server.get_host() == "127.0.0.1"
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=str(CHROMIUM), args=LAUNCH_ARGS)
            page = browser.new_page(viewport={"width": 1280, "height": 800}, accept_downloads=True)
            page.set_default_timeout(WAIT * 1000)  # locator actions wait for their element this long
            connect(page, port)
            n = studio.particles.n
            assert 300 < n < 5000
            shot(page, "parts", readme=True)

            # ---- paint: rectangle over the upper part of the jelly
            paint = gui_row(page, "Paint mode").locator("input").first

            def repaint() -> None:
                paint.uncheck()
                paint.check()

            enter(page, paint.check, lambda: app.paint_cb.value, "paint mode", repaint)
            # the drag must wait until the client has the pointer filters of paint mode (else it
            # orbits the camera); the app registers rect-select before click, so the click filter
            # arriving means both are there
            page.wait_for_function(
                "() => window.__viserPointer && window.__viserPointer.hasSceneClickFilter()",
                timeout=WAIT * 1000,
            )
            canvas = page.locator("canvas").first.bounding_box()
            x0, y0, x1, y1 = 560, 300, 720, 400
            page.mouse.move(x0, y0)
            page.mouse.down()
            page.mouse.move(x1, y1, steps=12)
            page.mouse.up()
            wait_until(
                lambda: studio.selection.size > 0 and app.msg.content.startswith("rectangle:"),
                WAIT,
                "a selection",
            )
            sel = studio.selection.copy()
            assert sel.size < n
            # the selected particles project into the dragged rectangle with the browser's camera
            client = next(iter(app.server.get_clients().values()))
            cam = CameraView.from_client(client.camera)
            uv, z = project(studio.particles.x, cam)
            lo = np.array([(x0 - canvas["x"]) / canvas["width"], (y0 - canvas["y"]) / canvas["height"]])
            hi = np.array([(x1 - canvas["x"]) / canvas["width"], (y1 - canvas["y"]) / canvas["height"]])
            assert np.all(uv[sel] >= lo - 0.01) and np.all(uv[sel] <= hi + 0.01)
            inside = np.flatnonzero(np.all((uv >= lo) & (uv <= hi), axis=1))
            assert z[sel].mean() < z[inside].mean()  # the visible (front) particles, not all behind
            wait_until(lambda: page.evaluate(JS_VISIBLE, "/selection") is True, WAIT, "the selection overlay")
            shot(page, "paint")

            fill(page, "New part name", "crust", lambda: app.new_name.value == "crust")
            fill(
                page,
                "New part prompt",
                "a crisp caramel crust",
                lambda: app.new_prompt.value == "a crisp caramel crust",
            )
            wait_until(lambda: app.new_prompt.value == "a crisp caramel crust", WAIT, "the prompt text")
            page.get_by_role("button", name="New part from selection").click()
            # the callback's last step is its message: by then the part is complete
            wait_until(
                lambda: (
                    "jelly/crust" in studio.part_names and app.msg.content.startswith("new part jelly/crust")
                ),
                WAIT,
                "the new part",
            )
            assert studio.part_counts()["jelly/crust"] == sel.size
            assert studio.painted == {"jelly/crust": "a crisp caramel crust"}
            assert studio.stale_objects() == ["jelly"]

            page.get_by_role("button", name="Predict changed parts").click()
            wait_until(
                lambda: studio.stale_objects() == [] and "predicted jelly" in app.msg.content,
                120,
                "prediction",
            )
            assert "jelly: a crisp caramel crust" in studio.assignment()[1]

            # ---- Fields: colour by E (log legend)
            page.get_by_role("tab", name="Fields").click()
            choose(page, "Colour by", "E", lambda: app.color_dd.value == "E", other="part")
            wait_until(lambda: app.legend_data.title == "E", WAIT, "the E legend")
            assert app.legend_data.log and app.legend_data.lo > 0
            assert "jelly/crust" in app.summary_md.content
            shot(page, "fields", readme=True)

            # ---- Keyframe form: soften the crust from t = 0
            page.get_by_role("tab", name="Keyframe").click()
            choose(page, "Target", "jelly/crust", lambda: app.kf_target.value == "jelly/crust", other="jelly")
            fill(page, "E [Pa]", "2e4", lambda: app.kf_E.value == "2e4")
            fill(page, "tau [s]", "0.02", lambda: abs(app.kf_tau.value - 0.02) < 1e-9)
            wait_until(
                lambda: (
                    app.kf_target.value == "jelly/crust"
                    and app.kf_E.value == "2e4"
                    and abs(app.kf_tau.value - 0.02) < 1e-9
                ),
                WAIT,
                "the form",
            )
            page.get_by_role("button", name="Add at current time").click()
            wait_until(
                lambda: len(studio.keyframes) == 1 and app.msg.content.startswith("keyframe added"),
                WAIT,
                "the keyframe",
            )
            assert studio.keyframes[0] == {
                "t": 0.0,
                "target": "jelly/crust",
                "set": {"E": 20000.0},
                "tau": 0.02,
            }
            # the schedule plot of the target follows: E(t) reaches the new value
            wait_until(lambda: abs(app.plot_data["E"][-1] - 2e4) < 20, WAIT, "the schedule plot")
            crust = studio.particles.part == studio.part_names.index("jelly/crust")
            assert app.plot_data["E"][0] == pytest.approx(float(studio.fields.E[crust].mean()), rel=1e-4)
            # its lane in the Timeline panel has a handle at t = 0
            wait_until(lambda: app.tl.lane_sliders["jelly/crust"].value == (0.0,), WAIT, "the crust lane")

            # ---- Simulate
            page.get_by_role("tab", name="Simulate").click()
            page.get_by_role("button", name="Simulate", exact=True).click()
            wait_until(lambda: job_finished(studio.sim_job), 400, "the simulation", step=0.2)
            assert studio.sim_job.state == "done", studio.sim_job.message
            nf = studio.base_scene.sim.n_frames
            assert len(studio.result.times) == nf and len(app.frame_nodes) == nf
            wait_until(
                lambda: page.evaluate(JS_VISIBLE, f"/frames/f{nf - 1:04d}") is not None, WAIT, "frame nodes"
            )
            first = studio.result.positions.copy()

            # ---- scrub to frame 3 (the Timeline panel's Frame box: the one frame control)
            fill(page, "Frame", "3", lambda: app.frame_slider.value == 3)
            wait_until(lambda: page.evaluate(JS_VISIBLE, "/frames/f0003") is True, WAIT, "frame 3 shown")
            wait_until(lambda: app.frame_shown == 3, WAIT, "the app's frame 3")
            assert page.evaluate(JS_VISIBLE, "/frames/f0000") is False
            assert app.frame_shown == 3 and app.current_time() == pytest.approx(3 / 24)
            shot(page, "simulate", readme=True)

            # ---- K at frame 3 adds the form's keyframe; the frames after the checkpoint of frame 3
            # stream in as they are computed: time from the key press to frame 4 on screen
            page.get_by_role("tab", name="Keyframe").click()
            choose(page, "Kind", "impulse", lambda: app.kf_kind.value == "impulse", other="set")
            choose(page, "Target", "jelly", lambda: app.kf_target.value == "jelly", other="jelly/crust")
            fill(page, "Vector x, y, z", "0, 0, 1", lambda: app.kf_vec.value == "0, 0, 1")
            wait_until(
                lambda: (
                    app.kf_vec.value == "0, 0, 1"
                    and app.kf_kind.value == "impulse"
                    and app.kf_target.value == "jelly"
                ),
                WAIT,
                "the form",
            )
            after_k = [f"/frames{s}/f{i:04d}" for i in range(4, nf) for s in ("", "_lod")]
            page.evaluate(JS_WATCH, after_k)
            blur(page)
            page.keyboard.press("k")
            wait_until(lambda: len(studio.keyframes) == 2, WAIT, "the keyframe of K")
            assert studio.keyframes[1] == {"t": 0.125, "target": "jelly", "impulse": [0.0, 0.0, 1.0]}
            wait_until(lambda: page.evaluate("() => window.__pcFirstNew !== null"), WAIT, "frame 4 streamed")
            edit_to_frame_ms = page.evaluate("() => window.__pcFirstNew - window.__pcKeyDown")
            first_name = page.evaluate("() => window.__pcFirstName")
            print(
                f"\nedit at frame 3 (K) -> first re-simulated frame on screen ({first_name}): "
                f"{edit_to_frame_ms:.0f} ms"
            )
            TIMINGS["edit_to_first_frame_ms"] = edit_to_frame_ms
            # the server's part: from the K command's arrival to the first frame streamed
            wait_until(lambda: bool(app.stream_shown), WAIT, "the server's first streamed frame")
            server_ms = 1000 * (app.stream_shown[0][1] - app.tl.action_at)
            TIMINGS["server_key_to_first_frame_ms"] = server_ms
            print(f"  of which on the server (K received -> frame 4 sent): {server_ms:.0f} ms")
            assert 0 < edit_to_frame_ms <= 2000
            wait_until(lambda: job_finished(studio.sim_job), 300, "the re-simulation", step=0.2)
            assert studio.sim_job.state == "done", studio.sim_job.message
            assert studio.last_resim_frame == 3
            pos = studio.result.positions
            assert np.array_equal(pos[:4], first[:4])
            assert pos[-1][:, 2].mean() > first[-1][:, 2].mean() + 0.02  # the impulse lifted it
            assert app.stream_shown and app.stream_shown[0][0] == 4

            # ---- an interval on jelly/body and a contact event on jelly (through the Studio, as the
            # form would make them): their lanes show the span and where the event fired
            studio.add_keyframe(
                {"t": [0.041667, 0.125], "target": "jelly/body", "acceleration": [0.0, 0.0, 2.0]}
            )
            studio.add_keyframe({"when": {"contact": "ground"}, "target": "jelly", "set": {"E": 50000.0}})
            app.refresh_keyframes()
            app._after_timeline_edit()
            wait_until(lambda: app.tl.lane_sliders["jelly/body"].value == (0.041667, 0.125), WAIT, "the span")
            wait_until(lambda: resim_done(app), 300, "the re-simulation")
            assert studio.sim_job.state == "done", studio.sim_job.message

            # ---- a click on the crust lane's handle selects its keyframe (the form shows it)
            crust_thumb = gui_row(page, "jelly/crust").locator(".multi-slider-thumb").first
            enter(page, crust_thumb.click, lambda: app.tl.selected == 0, "the click on a handle")
            wait_until(
                lambda: app.kf_dd.value.startswith("#0 ") and app.kf_E.value == "20000", WAIT, "the form"
            )

            # ---- drag the impulse's handle on the jelly lane from 0.125 s to 0.208 s (frame 5)
            lane = gui_row(page, "jelly").locator(".multi-slider-track-container").first
            box = lane.bounding_box()
            thumb = lane.locator(".multi-slider-thumb").first
            tb = thumb.bounding_box()
            dur = studio.base_scene.sim.duration
            x_to = box["x"] + box["width"] * (5 / 24) / dur
            tl_file = files.default_timeline_path(scene_path)
            states = [tl_file.read_bytes()]
            page.evaluate(JS_WATCH, after_k)
            page.mouse.move(tb["x"] + tb["width"] / 2, tb["y"] + tb["height"] / 2)
            page.mouse.down()
            page.mouse.move(x_to, tb["y"] + tb["height"] / 2, steps=10)
            page.mouse.up()
            wait_until(lambda: b"t: 0.208333" in tl_file.read_bytes(), WAIT, "the retimed file")
            assert "# PhysChoreo timeline" in tl_file.read_text() or tl_file.read_text().startswith("#")
            assert {"t": 0.208333, "target": "jelly", "impulse": [0.0, 0.0, 1.0]} in studio.keyframes
            assert app.tl.selected is not None and studio.keyframes[app.tl.selected]["t"] == 0.208333
            wait_until(
                lambda: page.evaluate("() => window.__pcFirstNew !== null"), WAIT, "a re-simulated frame"
            )
            wait_until(lambda: job_finished(studio.sim_job), 300, "the re-simulation", step=0.2)
            assert studio.sim_job.state == "done" and studio.last_resim_frame == 3  # min(old, new) time
            states.append(tl_file.read_bytes())
            fill(page, "Frame", "3", lambda: app.frame_slider.value == 3)  # the playhead mid-way
            page.mouse.move(5, 5)  # no tooltip over the lanes
            # the whole panel in the shot: a taller page, the panel pulled up as a user would
            page.set_viewport_size({"width": 1280, "height": 1000})
            app.tl.panel.set_height(600)
            page.wait_for_timeout(800)
            shot(page, "timeline", readme=True)
            app.tl.panel.set_height(PANEL_HEIGHT)
            page.set_viewport_size({"width": 1280, "height": 800})

            # ---- hotkeys: transport
            blur(page)
            for key, want in (("Home", 0), ("End", nf - 1), ("ArrowLeft", nf - 2), ("ArrowRight", nf - 1)):
                page.keyboard.press(key)
                wait_until(lambda w=want: app.frame_slider.value == w, WAIT, f"{key} -> frame {want}")
            page.keyboard.press("Home")
            wait_until(lambda: app.frame_slider.value == 0, WAIT, "Home")
            page.keyboard.press(" ")
            wait_until(lambda: app.frame_shown != 0 or app.frame_slider.value != 0, WAIT, "Space: playback")
            page.keyboard.press(" ")
            wait_until(lambda: not app.playing and not app._play_thread.is_alive(), WAIT, "Space: pause")

            # ---- four more edits with keys (K, paste, duplicate, Delete), then five undos and redos:
            # the timeline file returns byte for byte to each state it came from
            def key_edit(keys: list[str], what: str) -> None:
                n = len(studio.history.done)
                for k in keys:
                    page.keyboard.press(k)
                wait_until(lambda: len(studio.history.done) == n + 1, WAIT, what)
                states.append(tl_file.read_bytes())

            page.keyboard.press("Home")
            page.keyboard.press("ArrowRight")
            wait_until(lambda: app.frame_slider.value == 1, WAIT, "frame 1")
            key_edit(["k"], "K at frame 1")
            # the re-simulation K started from frame 1 ends first: one still running when the
            # paste comes is run again from frame 1, and following it would pull the playhead
            # back from the last frame before ArrowLeft below
            wait_until(lambda: resim_done(app), 300, "K's re-simulation")
            page.keyboard.press("Control+c")
            wait_until(lambda: app.tl.clipboard is not None, WAIT, "copy")
            page.keyboard.press("End")
            wait_until(lambda: app.frame_slider.value == nf - 1, WAIT, "End")
            key_edit(["Control+v"], "paste at the last frame")
            wait_until(lambda: resim_done(app), 300, "the paste's re-simulation")
            page.keyboard.press("ArrowLeft")
            wait_until(
                lambda: app.frame_slider.value == nf - 2,
                WAIT,
                lambda: (
                    f"frame nf-2 (at {app.frame_slider.value}; keys {app.tl.actions_run[-4:]}; "
                    f"follow from {app._follow_from:.3f}, last seek key {app.tl.user_seek_t:.3f})"
                ),
            )
            key_edit(["Control+d"], "duplicate")
            key_edit(["Delete"], "Delete")
            assert len(studio.keyframes) == 6 and len(set(states)) == 5
            for k in range(5, 0, -1):
                page.keyboard.press("Control+z")
                wait_until(
                    lambda k=k: tl_file.read_bytes() == states[k - 1],
                    WAIT,
                    lambda k=k: f"undo to state {k - 1} (history {studio.history.labels()})",
                )
            for k in range(1, 6):
                page.keyboard.press("Control+Shift+z")
                wait_until(
                    lambda k=k: tl_file.read_bytes() == states[k],
                    WAIT,
                    lambda k=k: f"redo to state {k} (history {studio.history.labels()})",
                )
            wait_until(lambda: resim_done(app), 300, "the last re-simulation")
            assert studio.sim_job.state == "done", studio.sim_job.message

            # ---- the shortcut list in the panel
            page.get_by_role("tab", name="Shortcuts").click()
            page.wait_for_function(
                "() => document.body.innerText.includes('Ctrl+Shift+Z')", timeout=WAIT * 1000
            )
            shot(page, "shortcuts")
            page.get_by_role("tab", name="Timeline").click()

            # ---- play a little with the transport buttons, then pause
            page.get_by_role("button", name="Play").click()
            wait_until(lambda: app.playing, WAIT, "playback")
            page.get_by_role("button", name="Pause").click()
            wait_until(lambda: not app._play_thread.is_alive(), WAIT, "pause")

            # ---- Export: a path outside the scene's folder is refused, then a real export
            page.get_by_role("tab", name="Export").click()
            fill(page, "Folder", "../outside", lambda: app.exp_folder.value == "../outside")
            wait_until(lambda: app.exp_folder.value == "../outside", WAIT, "the folder text")
            page.get_by_role("button", name="Export", exact=True).click()
            wait_until(lambda: "refused" in app.last_error, WAIT, "the refusal")
            assert not (tmp_path / "outside").exists()
            fill(page, "Folder", "exports", lambda: app.exp_folder.value == "exports")
            fill(page, "Video frames (4k+1)", "9", lambda: app.exp_frames.value == 9)
            fill(page, "Size WxH", "160x96", lambda: app.exp_size.value == "160x96")
            wait_until(
                lambda: (
                    app.exp_folder.value == "exports"
                    and app.exp_size.value == "160x96"
                    and app.exp_frames.value == 9
                ),
                WAIT,
                lambda: (
                    f"the export form (folder {app.exp_folder.value!r}, size {app.exp_size.value!r}, "
                    f"frames {app.exp_frames.value!r})"
                ),
            )
            page.get_by_role("button", name="Export", exact=True).click()
            wait_until(lambda: job_finished(studio.export_job), 240, "the export", step=0.2)
            assert studio.export_job.state == "done", studio.export_job.message
            out = scene_path.parent / "exports"
            for f in ("control.mp4", "control_depth.mp4", "rollout.rrd"):
                assert (out / f).stat().st_size > 0, f
            assert len(list((out / "ply").glob("*.ply"))) == nf
            btn = page.get_by_role("button", name="Download rrd")
            btn.wait_for(state="visible", timeout=WAIT * 1000)
            with page.expect_download(timeout=WAIT * 1000) as dl:
                btn.click()
            d = dl.value
            assert d.suggested_filename == "rollout.rrd"
            assert Path(d.path()).read_bytes() == (out / "rollout.rrd").read_bytes()
            shot(page, "export", readme=True)

            # ---- reload the page: the app shows the same state
            page.reload(timeout=WAIT * 1000)
            connect(page, port)
            # the panel's texts may render a little after the scene: wait for them, then assert
            page.wait_for_function(
                "(n) => document.body.innerText.includes('jelly/crust')"
                " && document.body.innerText.includes(n + ' keyframes')",
                arg=str(len(studio.keyframes)),
                timeout=WAIT * 1000,
            )
            assert "jelly/crust" in page.inner_text("body")
            assert f"{len(studio.keyframes)} keyframes" in page.inner_text("body")
            browser.close()
    finally:
        app.close()
        app.server.stop()

    # ---- reopen from the files: every part, prompt, label and keyframe is back
    assert files.paint_path(scene_path).is_file() and files.default_timeline_path(scene_path).is_file()
    again = Studio(scene_path)
    assert again.part_names == studio.part_names
    assert np.array_equal(again.particles.part, studio.particles.part)
    assert again.part_prompts == studio.part_prompts
    assert again.painted == {"jelly/crust": "a crisp caramel crust"}
    assert again.keyframes == studio.keyframes
