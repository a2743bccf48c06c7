"""The viewer's app logic without a browser: paths, selection math, colours, keyframe forms,
the Studio's edits, autosave and reopening, re-simulation from a checkpoint, cancel, export."""

from __future__ import annotations

import math
import os
import platform
import sys
import time

import numpy as np
import pytest

from app.viewer import files
from app.viewer.colors import colorize, colormap, part_summary, value_range
from app.viewer.keyframes import KINDS, describe, form_fields, make_keyframe, parse_vector, sort_keyframes
from app.viewer.selection import CameraView, brush_select, project, rect_select, visible_mask
from engine.yamlio import InputError
from tests.app.viewer_util import FakeSim, tiny_scene


# ---------------------------------------------------------------------------- paths
def test_safe_path_refuses_outside(tmp_path):
    root = tmp_path / "scene"
    root.mkdir()
    assert files.safe_path(root, "out/video.mp4") == (root / "out" / "video.mp4").resolve()
    assert files.safe_path(root, str(root / "x.rrd")) == (root / "x.rrd").resolve()
    for bad in ("../x", "/etc/passwd", "out/../../x", "", "~/x"):
        with pytest.raises(files.PathRefused):
            files.safe_path(root, bad)
    (tmp_path / "elsewhere").mkdir()
    os.symlink(tmp_path / "elsewhere", root / "link")
    with pytest.raises(files.PathRefused):
        files.safe_path(root, "link/file")


# ---------------------------------------------------------------------------- selection
def _grid_points():
    g = np.stack(np.meshgrid(*[np.linspace(-0.1, 0.1, 11)] * 3, indexing="ij"), -1).reshape(-1, 3)
    return g.astype(np.float32)


def test_projection_conventions():
    cam = CameraView.look_at((0, -1.0, 0), (0, 0, 0), up=(0, 0, 1), fov=np.radians(60), aspect=2.0)
    pts = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0, 0.1], [0, -2, 0]], np.float32)
    uv, z = project(pts, cam)
    assert np.allclose(uv[0], [0.5, 0.5]) and np.isclose(z[0], 1.0)
    assert uv[1, 0] > 0.5 and np.isclose(uv[1, 1], 0.5)  # +x is to the right
    assert uv[2, 1] < 0.5 and np.isclose(uv[2, 0], 0.5)  # +z (up) is towards the top (v = 0)
    assert z[3] < 0  # behind the camera
    # the horizontal scale is the vertical one divided by the aspect ratio
    assert np.isclose((uv[1, 0] - 0.5) * 2.0, 0.5 - uv[2, 1])


def test_rect_and_brush_select_front_points():
    pts = _grid_points()
    cam = CameraView.look_at((0, -1.0, 0), (0, 0, 0), fov=np.radians(50), aspect=1.0)
    all_in = rect_select(pts, cam, (0.0, 0.0), (1.0, 1.0), visible_only=False)
    assert len(all_in) == len(pts)
    front = rect_select(pts, cam, (0.0, 0.0), (1.0, 1.0), visible_only=True, spacing=0.02)
    assert 0 < len(front) < len(pts)
    assert np.all(pts[front, 1] < -0.07)  # the two layers nearest the camera
    assert np.sum(pts[front, 1] < -0.09) == 121  # the whole front face, no holes
    # corners given in any order; an empty corner of the screen selects nothing
    assert len(rect_select(pts, cam, (1.0, 1.0), (0.0, 0.0), visible_only=False)) == len(pts)
    assert len(rect_select(pts, cam, (0.0, 0.0), (0.05, 0.05))) == 0
    b = brush_select(pts, cam, (0.5, 0.5), 0.01, visible_only=False)
    assert len(b) > 0 and np.all(np.abs(pts[b, 0]) < 1e-6) and np.all(np.abs(pts[b, 2]) < 1e-6)
    assert visible_mask(np.full((3, 2), np.nan), np.ones(3), 0.1).sum() == 0


# ---------------------------------------------------------------------------- colours
def test_colors_log_legend_and_categories():
    n = 6
    E = np.array([1e3, 1e4, 1e5, 1e6, 1e7, 1e8], np.float32)
    kw = dict(
        part=np.array([0, 0, 1, 1, 2, 2]),
        part_names=["a/x", "a/y", "b/z"],
        material=np.array([0, 0, 5, 5, 4, 4], np.int8),
        E=E,
        nu=np.full(n, 0.3),
        rho=np.linspace(500, 8000, n),
    )
    c, leg = colorize("E", **kw)
    assert leg.log and leg.lo == pytest.approx(1e3) and leg.hi == pytest.approx(1e8)
    assert leg.ticks(6) == pytest.approx([1e3, 1e4, 1e5, 1e6, 1e7, 1e8], rel=1e-6)
    # log scale: equal ratios give equal colour steps
    assert np.array_equal(c, colormap(np.linspace(0.0, 1.0, 6)))
    assert "log scale" in leg.to_html()
    c, leg = colorize("nu", **kw)
    assert not leg.log
    c, leg = colorize("material", **kw)
    assert [e[0] for e in leg.entries] == ["elastic", "fluid", "rigid"]
    c, leg = colorize("part", **kw)
    assert len(leg.entries) == 3 and np.array_equal(c[0], c[1]) and not np.array_equal(c[0], c[2])
    A = np.eye(3, dtype=np.float32)[[0, 0, 1, 1, 2, 2]]
    c, leg = colorize("assignment", assignment=A, prompts=["p", "q", "r"], **kw)
    assert [e[0] for e in leg.entries] == ["p", "q", "r"]
    with pytest.raises(ValueError):
        colorize("colour", **kw)
    assert value_range(np.array([5.0, 5.0]), True) == (2.5, 10.0)
    rows = part_summary(kw["part_names"], kw["part"], kw["material"], E, kw["nu"], kw["rho"])
    assert rows[2]["material"] == "fluid" and rows[0]["E"] == pytest.approx(5.5e3)


# ---------------------------------------------------------------------------- keyframe forms
def test_every_kind_makes_a_valid_keyframe():
    from timeline.loader import parse_timeline

    targets = {"jelly": ["body"], "block": ["body"]}
    kfs = [
        make_keyframe("set", 0.5, "jelly/body", E="1e4", nu="0.3", tau=0.05),
        make_keyframe("material", 0.6, "jelly", material="fluid"),
        make_keyframe("impulse", 0.7, "jelly", vector="0, 0, 3"),
        make_keyframe("acceleration", 0.2, "*", vector=[2, 0, 0], t_end="0.9"),
        make_keyframe("gravity", 0.8, vector="0 0 -1"),
        make_keyframe("pin", 0.1, "block"),
        make_keyframe("unpin", 0.9, "block"),
        make_keyframe("contact", 0.0, "jelly", contact="ground", material="fluid"),
    ]
    assert [form_fields(k)["kind"] for k in kfs] == list(KINDS)
    tl, problems, _ = parse_timeline({"keyframes": kfs}, None, "t.yaml", targets, 2.0)
    assert problems == [] and len(tl.keyframes) == len(KINDS)
    for k in kfs:  # the form's fields give the keyframe back
        f = form_fields(k)
        kind = f.pop("kind")
        assert make_keyframe(kind, **f) == k
        assert describe(k)
    assert [k.get("t") for k in sort_keyframes(kfs)][0] == 0.1
    assert sort_keyframes(kfs)[-1]["when"] == {"contact": "ground"}
    with pytest.raises(ValueError):
        make_keyframe("set", 0.1, "jelly")  # nothing to set
    with pytest.raises(ValueError):
        make_keyframe("acceleration", 0.5, "jelly", vector="1,0,0", t_end=0.2)
    with pytest.raises(ValueError):
        parse_vector("1, 2")


# ---------------------------------------------------------------------------- studio
@pytest.fixture()
def scene_path(tmp_path):
    return tiny_scene(tmp_path / "scene")


def _counting_predictor(calls):
    from app.viewer.studio import keyword_predict

    def pred(x, part_index, prompts, global_prompt, **kw):
        calls.append(list(prompts))
        return keyword_predict(x, part_index, prompts, global_prompt)

    return pred


def _front_camera(st):
    c = st.particles.x[st.particles.object == 0].mean(axis=0)
    return CameraView.look_at(c + np.array([0, -0.6, 0.0]), c, fov=np.radians(40), aspect=1.0)


def test_paint_prompt_predict_and_reopen(scene_path):
    from app.viewer.studio import Studio

    calls: list = []
    st = Studio(scene_path, predictor=_counting_predictor(calls))
    assert len(calls) == 1  # only the jelly needs a prediction: the block is explicit
    assert st.part_names == ["jelly/body", "block/body"]
    rigid = st.fields.material[st.particles.object == 1]
    assert np.all(rigid == 5)
    cam = _front_camera(st)
    n = st.select_rect(cam, (0.3, 0.0), (0.7, 0.5))  # upper middle of the jelly
    assert n > 0
    sel = st.selection.copy()
    full = st.new_part("crust", "a crisp caramel crust")
    assert full == "jelly/crust" and st.part_counts()[full] == n
    assert np.all(st.particles.x[sel, 2] > st.particles.x[st.particles.object == 0, 2].mean() - 1e-6)
    with pytest.raises(InputError):
        st.new_part("bad name!", "x")
    with pytest.raises(InputError):
        st.new_part("other", "x")  # nothing selected any more
    assert st.stale_objects() == ["jelly"]
    assert st.predict() == ["jelly"]
    assert calls[-1] == ["a soft rubber block", "a crisp caramel crust"]
    assert st.predict() == []  # nothing changed: nothing predicted
    # brush adds some more points to the painted part
    st.select_brush(cam, (0.5, 0.6), 0.05)
    moved = st.add_to_part(full)
    assert moved > 0 and st.part_counts()[full] == n + moved
    st.set_prompt("jelly/body", "a soft gelatin jelly")
    st.set_object_prompt("jelly", "a jelly with a crust")
    st.set_prompt(full, "a hard caramel crust")
    assert "a soft gelatin jelly" in scene_path.read_text()
    assert files.paint_path(scene_path).is_file()
    # the edited scene still loads and validates
    from engine.loader import load_scene

    assert load_scene(scene_path).object("jelly").prompt == "a jelly with a crust"

    st2 = Studio(scene_path, predictor=_counting_predictor([]))
    assert st2.part_names == st.part_names
    assert np.array_equal(st2.particles.part, st.particles.part)
    assert st2.part_prompts == st.part_prompts
    assert st2.painted == {full: "a hard caramel crust"}
    assert st2.object_prompts["jelly"] == "a jelly with a crust"
    A, prompts = st2.assignment()
    assert A.shape == (st2.particles.n, 3) and "jelly: a hard caramel crust" in prompts


def test_bound_mode_is_saved_in_place_and_restored(scene_path):
    """The Simulate panel's bound: set_bound writes sim.bound into the user's scene file (the
    other lines kept), bumps the version so no old checkpoint is reused, and a reopen has it;
    an unknown mode is refused."""
    from app.viewer.studio import Studio
    from engine.loader import load_scene

    before = scene_path.read_text()
    st = Studio(scene_path, predictor=_counting_predictor([]))
    assert st.base_scene.sim.bound == "shared"
    v = st.version
    st.set_bound("clamp")
    after = scene_path.read_text()
    assert "  bound: clamp\n" in after and after.replace("  bound: clamp\n", "") == before
    assert st.version == v + 1 and st.scene.sim.bound == "clamp" and st.saves["scene"] == 1
    st.set_bound("clamp")  # unchanged: nothing written
    assert st.saves["scene"] == 1 and st.version == v + 1
    with pytest.raises(InputError, match="shared, clamp"):
        st.set_bound("per-particle")
    assert load_scene(scene_path).sim.bound == "clamp"
    assert Studio(scene_path, predictor=_counting_predictor([])).base_scene.sim.bound == "clamp"
    st.set_bound("shared")
    assert "bound: shared" in scene_path.read_text()


def test_painted_part_removed_when_emptied(scene_path):
    from app.viewer.studio import Studio

    st = Studio(scene_path, predictor=_counting_predictor([]))
    cam = _front_camera(st)
    st.select_rect(cam, (0.0, 0.0), (1.0, 1.0), visible_only=False)
    st.select(np.flatnonzero(st.particles.object == 0), "replace")
    full = st.new_part("all", "everything")
    assert st.part_counts()["jelly/body"] == 0
    st.select(np.flatnonzero(st.particles.object == 0), "replace")
    st.add_to_part("jelly/body")
    assert full not in st.part_names and st.painted == {}


def test_keyframes_saved_in_time_order_and_bad_edit_rejected(scene_path):
    from app.viewer.studio import Studio

    st = Studio(scene_path, predictor=_counting_predictor([]))
    st.add_keyframe(kind="impulse", t=0.2, target="jelly", vector="0,0,1")
    i = st.add_keyframe(kind="set", t=0.1, target="jelly/body", E="2e4", tau="0.02")
    assert i == 0 and [k["t"] for k in st.keyframes] == [0.1, 0.2]
    with pytest.raises(InputError):
        st.add_keyframe(kind="set", t=0.2, target="nobody", E=1)
    with pytest.raises(InputError):  # after the scene's duration
        st.add_keyframe(kind="impulse", t=5.0, target="jelly", vector="0,0,1")
    assert len(st.keyframes) == 2
    j = st.update_keyframe(1, kind="pin", t=0.05, target="block")
    assert j == 0 and st.keyframes[0] == {"t": 0.05, "target": "block", "pinned": True}
    st.add_keyframe(kind="gravity", t=0.2, vector="0, 0, -1")
    assert len(st.keyframes) == 3
    st.delete_keyframe(2)
    path = files.default_timeline_path(scene_path)
    from timeline.loader import load_timeline

    tl = load_timeline(path, st.base_scene)
    assert [k.t for k in tl.keyframes] == [0.05, 0.1]
    assert Studio(scene_path, predictor=_counting_predictor([])).keyframes == st.keyframes
    # schedule plot data: E(t) goes from the initial value to the target, s stays in (0, 1]
    d = st.schedule("jelly/body")
    e0 = float(st.fields.E[st.particles.part == 0].mean())
    assert d["E"][0] == pytest.approx(e0, rel=1e-5)
    # the exponential law from t = 0.1 with tau = 0.02, read at the end (0.25 s)
    assert d["E"][-1] == pytest.approx(2e4 + (e0 - 2e4) * np.exp(-(0.25 - 0.1) / 0.02), rel=1e-4)
    assert np.all(d["E"][d["t"] < 0.1 - 1e-9] == pytest.approx(e0, rel=1e-6))
    assert np.all((d["s"] > 0) & (d["s"] <= 1))
    assert np.all(d["E_eff"] <= d["E"] * (1 + 1e-5))


def test_simulate_resimulates_from_checkpoint_and_cancels(scene_path, monkeypatch):
    import engine.simulation
    from app.viewer.studio import Studio

    built = []

    def fake_make(ps, fields, scene, **kw):
        built.append(1)
        return FakeSim(ps, fields, scene)

    monkeypatch.setattr(engine.simulation, "make_simulation", fake_make)
    st = Studio(scene_path, predictor=_counting_predictor([]))
    st.add_keyframe(kind="pin", t=0.0, target="block")
    job = st.simulate(wait=True)
    assert job.state == "done", job.message
    n_frames = st.base_scene.sim.n_frames
    assert len(st.result.times) == n_frames and st.last_resim_frame == 0
    z_before = st.result.positions.copy()
    st.add_keyframe(kind="impulse", t=0.125, target="jelly", vector="0,0,2")  # frame 3 at 24 fps
    job = st.simulate(wait=True)
    assert job.state == "done", job.message
    assert len(built) == 1  # the solver was reused
    assert st.last_resim_frame == 3
    assert np.array_equal(st.result.positions[:4], z_before[:4])
    jelly = st.particles.object == 0
    assert st.result.positions[-1][jelly, 2].mean() > z_before[-1][jelly, 2].mean() + 0.1
    assert (st.out_dir / "trajectory.npz").is_file() and (st.out_dir / "report.json").is_file()
    # a paint edit changes the labels: the next run starts from frame 0 with a new solver
    st.select(np.flatnonzero(jelly)[:10], "replace")
    st.new_part("bit", "a bit")
    assert st.simulate(wait=True).state == "done" and st.last_resim_frame == 0 and len(built) == 2

    class Slow(FakeSim):
        def step(self, c, dt):
            time.sleep(0.02)
            super().step(c, dt)

    monkeypatch.setattr(engine.simulation, "make_simulation", lambda ps, f, s, **kw: Slow(ps, f, s))
    st.select(np.flatnonzero(jelly)[:10], "replace")
    st.new_part("bit2", "another bit")
    job = st.simulate()
    time.sleep(0.2)
    st.cancel()
    job.thread.join(10)
    assert job.state == "cancelled"


def test_checkpoint_budget_thins_checkpoints_and_resimulates_from_the_one_before(scene_path, monkeypatch):
    import json

    import engine.simulation
    from app.viewer.studio import Studio

    monkeypatch.setattr(engine.simulation, "make_simulation", lambda ps, f, s, **kw: FakeSim(ps, f, s))
    st = Studio(scene_path, predictor=_counting_predictor([]))
    n_frames = st.base_scene.sim.n_frames  # 7 at 24 fps for 0.25 s
    from timeline.checkpoints import state_nbytes
    from timeline.schedule import TimelineController

    ctrl = TimelineController(st.timeline(), st.particles, st.fields, st.scene, track_contacts=True)
    per = state_nbytes(FakeSim(st.particles, st.fields, st.base_scene).get_state()) + state_nbytes(
        ctrl.get_state()
    )
    budget_mb = 3.5 * per / 2**20  # room for three and a half checkpoints
    monkeypatch.setenv("PHYSCHOREO_CHECKPOINT_MB", str(budget_mb))
    assert st.simulate(wait=True).state == "done"
    every = st.store.every
    assert every == math.ceil(n_frames / 3) == 3  # frames 0, 3, 6
    assert st.store.frames == list(range(0, n_frames, every))
    rep = json.loads((st.out_dir / "report.json").read_text())
    assert rep["checkpoint_every"] == every and rep["checkpoint_mb"] <= budget_mb
    z_before = st.result.positions.copy()
    st.add_keyframe(kind="impulse", t=0.125, target="jelly", vector="0,0,2")  # frame 3
    assert st.simulate(wait=True).state == "done"
    assert st.last_resim_frame == 3  # frame 3 is a checkpoint (every 3rd)
    st.add_keyframe(kind="impulse", t=0.2, target="block", vector="0,0,1")  # frame 4.8 -> from 3
    assert st.simulate(wait=True).state == "done"
    assert st.last_resim_frame == 3
    assert np.array_equal(st.result.positions[:4], z_before[:4])


def test_export_refuses_outside_and_downloads(scene_path, monkeypatch):
    import engine.simulation
    from app.viewer.studio import Studio

    monkeypatch.setattr(engine.simulation, "make_simulation", lambda ps, f, s, **kw: FakeSim(ps, f, s))
    st = Studio(scene_path, predictor=_counting_predictor([]))
    with pytest.raises(InputError):
        st.export("out")  # nothing simulated yet
    assert st.simulate(wait=True).state == "done"
    with pytest.raises(files.PathRefused):
        st.export("../elsewhere")
    with pytest.raises(InputError):
        st.export("out", frames=10)  # not 4k+1
    job = st.export("exports", video=True, rrd=True, ply=True, frames=5, fps=24, size=(64, 48), wait=True)
    assert job.state == "done", job.message
    folder = scene_path.parent / "exports"
    assert (folder / "control.mp4").is_file() and (folder / "control_depth.mp4").is_file()
    assert (folder / "rollout.rrd").is_file() and len(
        list((folder / "ply").glob("*.ply"))
    ) == st.base_scene.sim.n_frames
    name, data = st.download("ply")
    assert name == "ply.zip" and data[:2] == b"PK"
    name, data = st.download("rrd")
    assert name == "rollout.rrd" and len(data) > 0
    with pytest.raises(InputError):
        st.download("secrets")
    st.exports["video"] = scene_path.parent.parent / "outside.mp4"  # a tampered entry is refused too
    with pytest.raises(files.PathRefused):
        st.download("video")


def test_paint_sidecar_transfers_to_a_new_sampling(tmp_path):
    x = np.random.default_rng(0).random((50, 3)).astype(np.float32)
    part = (x[:, 0] > 0.5).astype(np.int32)
    files.save_paint(tmp_path / "s.paint.npz", x, part, ["o/a", "o/new"], {"o/new": "p"})
    paint = files.load_paint(tmp_path / "s.paint.npz")
    assert paint.painted == {"o/new": "p"}
    lab = files.transfer_labels(paint, x + 1e-3, ["o/a", "o/new"], np.zeros(50, np.int32))
    assert np.array_equal(lab, part)
    lab = files.transfer_labels(paint, x, ["o/a"], np.zeros(50, np.int32))  # unknown name: kept
    assert np.all(lab == 0)
    (tmp_path / "bad.paint.npz").write_bytes(b"nonsense")
    with pytest.raises(InputError):
        files.load_paint(tmp_path / "bad.paint.npz")


def test_viewer_package_import_is_light():
    import subprocess
    import sys

    code = "import sys, app.viewer; print(any(m in sys.modules for m in ('viser', 'taichi', 'torch')))"
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=root)
    assert out.stdout.strip() == "False"


def _start_view(scene_path, prefix: tuple[str, ...] = ()):
    """`physchoreo view scene_path` on a free loopback port (after the `prefix` command, which
    execs it): (process, port)."""
    import socket
    import subprocess

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    cmd = [*prefix, sys.executable, "-m", "app.cli", "view", str(scene_path), "--port", str(port)]
    proc = subprocess.Popen(cmd, cwd=root, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    return proc, port


def _read_until(proc, found, timeout: float = 90) -> list[str]:
    """The process's output lines up to the first for which found(line) holds (asserted)."""
    lines: list[str] = []
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if found(line):
            return lines
    raise AssertionError("".join(lines))


def test_view_command_prints_url_and_binds_localhost(scene_path):
    import signal
    import subprocess

    proc, port = _start_view(scene_path)
    try:
        # (viser's banner comes first)
        _read_until(proc, lambda ln: f"PhysChoreo Studio: http://127.0.0.1:{port}" in ln)
        import urllib.request

        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as r:
            assert r.status == 200
        listening = subprocess.run(["ss", "-ltn"], capture_output=True, text=True, check=False).stdout
        if listening:  # bound to the loopback address only, not 0.0.0.0
            assert f"127.0.0.1:{port}" in listening and f"0.0.0.0:{port}" not in listening
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            rest, _ = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            rest, _ = proc.communicate()
    assert proc.returncode == 0, rest


_TGKILL = {"x86_64": 234, "aarch64": 131}  #: the tgkill syscall's number (Linux)


@pytest.mark.parametrize("how", ["other_thread", "ignored_at_start", "sigterm"])
def test_view_command_stops_on_signal(scene_path, how):
    """Ctrl-C ends `physchoreo view` when the kernel runs the handler on one of its other threads
    (a long sleep of the main thread was not woken: the server ran on), when it was started with
    SIGINT ignored (a background job of a script; Python keeps SIG_IGN), and on SIGTERM."""
    import ctypes
    import signal

    if how == "other_thread" and (sys.platform != "linux" or platform.machine() not in _TGKILL):
        pytest.skip("tgkill: Linux x86_64 / aarch64")
    # SIG_IGN carries over exec
    prefix = ("sh", "-c", 'trap "" INT; exec "$@"', "sh") if how == "ignored_at_start" else ()
    proc, _port = _start_view(scene_path, prefix)
    try:
        _read_until(proc, lambda ln: ln.startswith("  timeline "))  # the Studio is up
        time.sleep(0.5)  # the main thread in its serve loop
        if how == "other_thread":
            tids = [int(t) for t in os.listdir(f"/proc/{proc.pid}/task") if int(t) != proc.pid]
            libc = ctypes.CDLL(None, use_errno=True)
            assert libc.syscall(_TGKILL[platform.machine()], proc.pid, tids[0], signal.SIGINT) == 0
        else:
            proc.send_signal(signal.SIGTERM if how == "sigterm" else signal.SIGINT)
        rest, _ = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, rest


def test_view_command_bad_scene_exits_2(tmp_path):
    import subprocess
    import sys

    bad = tmp_path / "bad.yaml"
    bad.write_text("objects:\n  - name: x\n    mesh: missing.glb\n")
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    out = subprocess.run(
        [sys.executable, "-m", "app.cli", "view", str(bad), "--port", "0"],
        check=False,
        cwd=root,
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2 and "missing.glb" in out.stderr and "Traceback" not in out.stderr


def test_scrub_shows_surface_preview_then_full_cloud(tmp_path):
    """A new frame shows its surface cloud at once and its full cloud once it stays SCRUB_REST_S;
    only one frame's nodes are visible at any time; the switch is flushed and the time text follows
    (a viser server, no browser)."""
    import socket

    import app.viewer.app as viewer_app
    from app.viewer.bench_scrub import synthetic_rollout
    from app.viewer.studio import Studio

    studio = Studio(tiny_scene(tmp_path / "scene", grid=24, two_objects=False))
    n, n_surf = studio.particles.n, int(studio.particles.surface.sum())
    assert 0 < n_surf <= viewer_app.SCRUB_LOD_MAX_SHARE * n  # the preview applies to this object
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    app = viewer_app.make_app(studio, port=port)
    try:
        studio.result = synthetic_rollout(studio.particles.x, studio.fields, 6)
        app._upload_frames()
        assert len(app.frame_nodes) == len(app.lod_nodes) == 6

        def shown():
            return [i for i, f in enumerate(app.frame_nodes) if f.visible], [
                i for i, f in enumerate(app.lod_nodes) if f.visible
            ]

        flushes = []
        flush = app.server.flush
        app.server.flush = lambda: (flushes.append(1), flush())[1]
        app.show_frame(3)
        assert shown() == ([], [3])  # the preview first
        assert flushes  # sent at once, not in viser's next message window
        app.show_frame(4)
        assert shown() == ([], [4])
        # the time text follows the frame, in its own later message
        time.sleep(viewer_app.SCRUB_TEXT_DELAY_S + 0.15)
        assert app.time_txt.value == f"{4 / studio.base_scene.sim.fps:.3f} s (frame 4)"
        time.sleep(viewer_app.SCRUB_REST_S + 0.4)
        assert shown() == ([4], [])  # the frame stayed: its full cloud replaced the preview
        app.show_frame(4)  # the same frame again: nothing changes
        assert shown() == ([4], [])
    finally:
        app.close()
