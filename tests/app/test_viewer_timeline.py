"""The Timeline panel without a browser: lanes, retime, the undo/redo stack and the Studio's
history (files byte for byte), hotkey dispatch, the transport, and the panel's wiring on a viser
server with a fake solver (drag commit, K, Delete, copy/paste, streaming of re-simulated frames)."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest

from app.viewer import files
from app.viewer.tracks import (
    HOTKEYS,
    Transport,
    UndoStack,
    build_lanes,
    dispatch,
    lane_of,
    moved_handle,
    retime,
    shifted,
    shortcut_markdown,
    snap,
)
from engine.yamlio import InputError
from tests.app.viewer_util import FakeSim, tiny_scene

KFS = [
    {"t": 0.0, "target": "jelly/body", "set": {"E": 2e4}, "tau": 0.02},
    {"t": [0.05, 0.15], "target": "jelly", "acceleration": [0.0, 0.0, 3.0]},
    {"t": 0.1, "gravity": [0.0, 0.0, -5.0]},
    {"when": {"contact": "ground"}, "target": "jelly", "set": {"material": "sand"}},
    {"t": 0.2, "target": "jelly", "impulse": [0.0, 0.0, 1.0]},
]
TARGETS = ["*", "jelly", "jelly/body", "block", "block/body"]


def test_lanes_one_per_target_with_handles_spans_and_events():
    lanes = build_lanes(KFS, TARGETS, fired=lambda i: 0.125 if i == 3 else None)
    assert [ln.target for ln in lanes] == TARGETS
    by = {ln.target: ln for ln in lanes}
    assert lane_of(KFS[2]) == "*" and by["*"].values() == (0.1,)  # global gravity on "*"
    jelly = by["jelly"]
    # the interval is two handles (start, end) with its span; the impulse one handle
    assert jelly.values() == (0.05, 0.15, 0.2)
    assert [(h.index, h.end) for h in jelly.handles] == [(1, False), (1, True), (4, False)]
    assert [(s.index, s.t0, s.t1) for s in jelly.spans] == [(1, 0.05, 0.15)]
    # the contact event: no handle, marked where it fired
    assert [(e.index, e.contact, e.fired) for e in jelly.events] == [(3, "ground", 0.125)]
    labels = dict(jelly.marks(KFS))
    assert labels[0.05] == "[ acc" and labels[0.15] == "acc ]" and labels[0.125] == "⚡ ground"
    assert jelly.indices() == [1, 4, 3]
    assert by["block"].values() == () and by["block/body"].handles == []
    # an unknown target still gets a lane (at the end)
    extra = build_lanes([{"t": 0.1, "target": "ghost", "pinned": True}], TARGETS)
    assert extra[-1].target == "ghost" and extra[-1].values() == (0.1,)


def test_moved_handle_and_retime():
    assert moved_handle((0.1, 0.2, 0.3), (0.1, 0.25, 0.3)) == 1
    assert moved_handle((0.1, 0.2), (0.1, 0.2)) is None
    assert moved_handle((0.1,), (0.1, 0.2)) is None
    assert snap(0.1301, 24) == pytest.approx(3 / 24, abs=1e-6)
    k = retime(KFS[4], 0.125, duration=0.25)
    assert k["t"] == 0.125 and k["impulse"] == [0.0, 0.0, 1.0] and KFS[4]["t"] == 0.2  # a copy
    assert retime(KFS[4], 9.0, duration=0.25)["t"] == 0.25  # clamped to the rollout
    assert retime(KFS[4], -1.0, duration=0.25)["t"] == 0.0
    # an interval: each handle moves its own edge; the start stays a gap before the end
    assert retime(KFS[1], 0.0)["t"] == [0.0, 0.15]
    assert retime(KFS[1], 0.2, end=True)["t"] == [0.05, 0.2]
    assert retime(KFS[1], 0.3, gap=0.04)["t"] == [0.11, 0.15]
    with pytest.raises(ValueError):
        retime(KFS[3], 0.1)  # an event keyframe has no time
    # paste / duplicate: an interval keeps its length, the target changes (gravity has none)
    moved = shifted(KFS[1], 0.1, "block")
    assert moved["t"] == [0.1, 0.2] and moved["target"] == "block"
    assert "target" not in shifted(KFS[2], 0.2, "block")
    assert shifted(KFS[3], 0.2) == KFS[3]


def test_undo_stack_is_linear_and_bounded():
    s = UndoStack(limit=3)
    assert s.undo() is None and s.redo() is None
    for i in range(5):
        s.push(f"e{i}", i, i + 1)
    assert s.labels() == (["e2", "e3", "e4"], [])
    assert s.undo().before == 4 and s.undo().before == 3
    assert s.labels() == (["e2"], ["e3", "e4"])
    assert s.redo().after == 4
    s.push("new", 9, 10)  # a new edit drops what was undone
    assert not s.can_redo and s.labels()[0] == ["e2", "e3", "new"]
    # quick repeats with one merge key are one step (a drag committed in pieces); later ones not
    m = UndoStack(merge_s=1.0)
    m.push("drag", 0, 1, merge="h", now=10.0)
    m.push("drag", 1, 2, merge="h", now=10.5)
    assert len(m.done) == 1 and (m.done[0].before, m.done[0].after) == (0, 2)
    m.push("drag", 2, 3, merge="h", now=12.0)
    m.push("other", 3, 4, merge="x", now=12.1)
    assert [(x.before, x.after) for x in m.done] == [(0, 2), (2, 3), (3, 4)]


def test_hotkey_table_and_dispatch():
    ran = []
    actions = {h.action: (lambda a=h.action: ran.append(a)) for h in HOTKEYS}
    assert dispatch("space", None, actions) == "play"
    assert dispatch("arrowleft", None, actions) == "prev"
    assert dispatch("ArrowRight", None, actions) == "next"
    assert dispatch("home", None, actions) == "home" and dispatch("end", None, actions) == "end"
    assert dispatch("K", None, actions) == "key"
    assert dispatch("delete", None, actions) == "delete"
    assert dispatch("Z", "cmd/ctrl", actions) == "undo"
    assert dispatch("Z", "cmd/ctrl+shift", actions) == "redo"
    assert dispatch("Z", None, actions) is None  # a plain Z does nothing
    assert dispatch("C", "cmd/ctrl", actions) == "copy" and dispatch("V", "cmd/ctrl", actions) == "paste"
    assert ran == ["play", "prev", "next", "home", "end", "key", "delete", "undo", "redo", "copy", "paste"]
    # every binding is unique and valid for viser, and the list in the panel names each one
    import typing

    from viser._messages import HotkeyKey, _normalize_key_modifier

    keys = set(typing.get_args(HotkeyKey))
    combos = [(h.key, h.modifier) for h in HOTKEYS]
    assert len(set(combos)) == len(combos)
    for h in HOTKEYS:
        assert h.key in keys and _normalize_key_modifier(h.modifier) == h.modifier
    md = shortcut_markdown()
    for text in ("`Space`", "`←`", "`→`", "`Home`", "`End`", "`K`", "`Delete`", "`Ctrl+Z`", "`Ctrl+Shift+Z`"):
        assert text in md, text


def test_transport_step_loop_speed():
    tr = Transport(n_frames=4)
    assert tr.step(-1) == 0 and tr.step(10) == 3 and tr.home() == 0 and tr.end() == 3
    assert tr.toggle() and tr.frame == 0  # play from the end starts over when looping
    assert [tr.advance() for _ in range(4)] == [1, 2, 3, 0]
    tr.loop = False
    tr.seek(3)
    assert tr.advance() is None and not tr.playing
    tr.speed = 2.0
    assert tr.interval(24) == pytest.approx(1 / 48)
    assert not Transport(n_frames=1).toggle()


# ---------------------------------------------------------------------------- Studio history
@pytest.fixture
def studio(tmp_path, monkeypatch):
    import engine.simulation
    from app.viewer.studio import Studio, keyword_predict

    monkeypatch.setattr(engine.simulation, "make_simulation", lambda ps, f, s, **kw: FakeSim(ps, f, s))
    return Studio(tiny_scene(tmp_path / "scene"), predictor=keyword_predict)


def _files(st):
    return {k: (p.read_bytes() if p.is_file() else None) for k, p in st._file_paths().items()}


def test_undo_redo_five_edits_restores_files_byte_for_byte(studio):
    st = studio
    tl = st.timeline_path
    tl.write_text("# my timeline\nkeyframes:\n  - t: 0.05   # keep me\n    target: jelly\n    pinned: true\n")
    st.keyframes = files.load_timeline_data(tl)
    states = [_files(st)]
    st.add_keyframe(kind="impulse", t=0.1, target="jelly", vector="0,0,1")
    states.append(_files(st))
    st.retime_keyframe(1, 0.2)
    states.append(_files(st))
    st.set_prompt("jelly/body", "a soft gummy bear")
    states.append(_files(st))
    st.select(np.flatnonzero(st.particles.object == 0)[:15], "replace")
    st.new_part("tip", "a hard candy tip")
    states.append(_files(st))
    st.set_bound("clamp")
    states.append(_files(st))
    assert len({repr(s) for s in states}) == 6  # every edit changed a file
    assert st.history.labels()[0] == [
        "add keyframe",
        "retime keyframe",
        "part prompt",
        "new part",
        "wave-speed bound",
    ]
    for k in range(5, 0, -1):
        assert st.undo() is not None
        assert _files(st) == states[k - 1], f"undo to state {k - 1}"
    assert st.undo() is None
    assert "# keep me" in tl.read_text()
    assert st.keyframes == [{"t": 0.05, "target": "jelly", "pinned": True}]
    assert "jelly/tip" not in st.part_names and st.base_scene.sim.bound == "shared"
    for k in range(1, 6):
        assert st.redo() is not None
        assert _files(st) == states[k], f"redo to state {k}"
    assert "jelly/tip" in st.part_names and st.part_prompts["jelly/body"] == "a soft gummy bear"
    assert st.base_scene.sim.bound == "clamp"
    # a no-op edit records nothing; a refused edit records nothing
    n = len(st.history.done)
    st.set_prompt("jelly/body", "a soft gummy bear")
    with pytest.raises(InputError):
        st.add_keyframe(kind="set", t=0.1, target="jelly")  # no E / nu / rho
    assert len(st.history.done) == n


def test_undo_of_a_keyframe_change_resimulates_from_its_checkpoint(studio):
    st = studio
    st.add_keyframe(kind="pin", t=0.0, target="block")
    assert st.simulate(wait=True).state == "done"
    st.add_keyframe(kind="impulse", t=0.125, target="jelly", vector="0,0,2")  # frame 3
    assert st.simulate(wait=True).state == "done" and st.last_resim_frame == 3
    lifted = st.result.positions.copy()
    st.retime_keyframe(1, 0.2)  # later: re-simulated from the old time's checkpoint (frame 3)
    assert st.simulate(wait=True).state == "done" and st.last_resim_frame == 3
    st.retime_keyframe(1, 0.1)  # earlier: from the checkpoint at or before 0.1 s (frame 2)
    assert st.simulate(wait=True).state == "done" and st.last_resim_frame == 2
    st.undo()  # back to 0.2 s: the change starts at 0.1 s (where the keyframe was), frame 2
    assert st.simulate(wait=True).state == "done" and st.last_resim_frame == 2
    st.undo()  # back to 0.125 s: the result is the one of that timeline again
    assert st.simulate(wait=True).state == "done" and st.last_resim_frame == 3
    assert np.allclose(st.result.positions, lifted)


# ---------------------------------------------------------------------------- the panel
def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _Event:
    client = object()  # a GUI event from a browser (the server's own sets have None)


def _wait(cond, timeout=20.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.02)
    raise AssertionError("timed out")


def test_panel_drag_key_delete_paste_and_streaming(studio):
    from app.viewer.app import make_app
    from app.viewer.jobs import Job

    st = studio
    app = make_app(st, port=_port())
    try:
        tl = app.tl
        assert set(tl.lane_sliders) == set(st.targets())
        app.kf_target.value = "jelly"
        app.kf_kind.value = "impulse"
        app.kf_vec.value = "0, 0, 1"
        tl.seek(3)
        tl.run_action("key")  # K: the form's keyframe at the playhead
        assert st.keyframes == [{"t": 0.125, "target": "jelly", "impulse": [0.0, 0.0, 1.0]}]
        assert tl.selected == 0 and tl.lane_sliders["jelly"].value == (0.125,)
        st.simulate(wait=True)
        _wait(lambda: len(app.frame_nodes) == st.base_scene.sim.n_frames)
        # a drag: values streaming in from the browser; committed once the handle rests
        streamed: list[int] = []
        st_on_frame = st.on_frame
        st.on_frame = lambda f, p: (streamed.append(f), st_on_frame(f, p))
        lane = tl.lane_sliders["jelly"]
        for v in (0.15, 0.18, 0.2):
            lane._impl.value = (v,)
            tl._on_lane("jelly", _Event())
        assert st.keyframes[0]["t"] == 0.125  # not yet: the drag is still moving
        _wait(lambda: st.keyframes[0]["t"] == pytest.approx(5 / 24, abs=1e-6))  # snapped to frame 5
        _wait(lambda: "t: 0.208333" in st.timeline_path.read_text())  # saved in place
        # re-simulated from the checkpoint at the earlier of the old and new times (frame 3)
        _wait(lambda: st.last_resim_frame == 3 and not st.sim_job.running and st.sim_job.state == "done")
        assert streamed and min(streamed) == 4  # frames after the checkpoint, as computed
        assert app.stream_shown and app.stream_shown[0][0] == 4
        # copy / paste at the playhead on the form's target; Delete removes the selected one
        tl.run_action("copy")
        tl.seek(5)
        app.kf_target.value = "jelly/body"
        tl.run_action("paste")
        assert {"t": 0.208333, "target": "jelly/body", "impulse": [0.0, 0.0, 1.0]} in st.keyframes
        assert st.keyframes[tl.selected]["target"] == "jelly/body"
        tl.run_action("delete")
        assert len(st.keyframes) == 1
        tl.run_action("undo")
        assert len(st.keyframes) == 2
        tl.run_action("redo")
        assert len(st.keyframes) == 1
        # K with a form that makes no keyframe keys the target's current E at the playhead
        app.kf_kind.value = "set"
        app.kf_E.value = ""
        tl.run_action("key")
        kf = st.keyframes[tl.selected]
        assert set(kf) == {"t", "target", "set"} and kf["set"]["E"] > 0
        # a press on a handle (reported by the page's script through the hidden box) selects it
        tl.select(None)
        slider = tl.lane_sliders["jelly"]
        tl.pick._impl.value = f"{slider._impl.uuid}|0|123"
        tl._on_pick(_Event())
        assert tl.selected is not None and st.keyframes[tl.selected]["target"] == "jelly"
        assert app.kf_target.value == "jelly" and app.kf_dd.value.startswith(f"#{tl.selected} ")
        tl.pick._impl.value = "nonsense"
        tl._on_pick(_Event())  # ignored
        # transport hotkeys
        tl.run_action("home")
        assert app.frame_slider.value == 0
        tl.run_action("end")
        assert app.frame_slider.value == st.base_scene.sim.n_frames - 1
        tl.run_action("prev")
        assert app.frame_slider.value == st.base_scene.sim.n_frames - 2
        assert isinstance(st.sim_job, Job)
    finally:
        app.close()
        app.server.stop()


def test_frames_streamed_by_a_cancelled_run_are_replaced(studio, monkeypatch):
    """An edit cancels a running re-simulation that has streamed some frames; when the edit is
    undone the next run finds nothing to redo, and the frames the cancelled run had streamed are
    sent again with the rollout's points."""
    import engine.simulation
    from app.viewer.app import make_app

    st = studio
    app = make_app(st, port=_port())
    try:
        st.add_keyframe(kind="impulse", t=0.0417, target="jelly", vector="0,0,1")
        st.simulate(wait=True)
        _wait(lambda: len(app.frame_nodes) == st.base_scene.sim.n_frames)
        ref = st.result.positions.copy()

        class Slow(FakeSim):
            def step(self, c, dt):
                time.sleep(0.03)
                super().step(c, dt)

        slow = Slow(st.particles, st.fields, st.base_scene)
        slow.set_state(st._sim.get_state())
        st._sim = slow
        monkeypatch.setattr(engine.simulation, "make_simulation", lambda *a, **k: slow)
        app.kf_target.value = "jelly"
        st.update_keyframe(0, kind="impulse", t=0.0417, target="jelly", vector="0,0,3")
        app._after_timeline_edit()
        _wait(lambda: len(app.stream_shown) >= 2)  # some frames of the new impulse are on screen
        moved = {f for f, _ in app.stream_shown}
        assert any(not np.allclose(app.frame_nodes[f].points, ref[f][app._node_idx]) for f in moved)
        st.undo()  # back to the rollout's timeline: the running run is cancelled, nothing to redo
        app._after_timeline_edit()
        _wait(lambda: not app._resim_pending and not st.sim_job.running and st.sim_job.state == "done")
        _wait(lambda: st.sim_job.thread is not None and not st.sim_job.thread.is_alive())
        assert st.last_resim_frame == len(st.result.times)  # nothing re-simulated
        for f in range(len(ref)):
            assert np.allclose(app.frame_nodes[f].points, ref[f][app._node_idx]), f
    finally:
        app.close()
        app.server.stop()
