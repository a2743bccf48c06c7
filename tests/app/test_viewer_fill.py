"""The viewer's fill (a job with progress and Cancel), the wall warning, and the quiet fill bar.

Browser-free: Studios on tiny scenes, viser servers without a page, the fake simulation."""

from __future__ import annotations

import functools
import re
import shutil
import socket

import numpy as np
import pytest

from tests.app.viewer_util import ASSETS, FakeSim, tiny_scene

#: One explicit elastic cube (nothing to predict) in a small explicit domain.
WALL_SCENE = """\
objects:
  - name: jelly
    mesh: jelly.glb
    parts:
      body: {{material: elastic, E: 2.0e4, nu: 0.3, rho: 1000}}
    position: [0.0, 0.0, 0.08]
sim:
  duration: 0.25
  fps: 24
  grid: {grid}
  domain: [[-0.25, -0.25, 0.0], [0.25, 0.25, 0.3]]
"""


def _wall_scene(folder, grid: int = 20):
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(ASSETS / "meshes" / "jelly.glb", folder / "jelly.glb")
    p = folder / "wall.yaml"
    p.write_text(WALL_SCENE.format(grid=grid))
    return p


def _no_predict(x, part_index, prompts, global_prompt, **_):
    raise AssertionError("nothing to predict in this scene")


@pytest.fixture
def fake_sim(monkeypatch):
    import engine.simulation

    monkeypatch.setattr(engine.simulation, "make_simulation", lambda ps, f, s, **kw: FakeSim(ps, f, s))


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_cancelled_fill_keeps_the_previous_state_and_a_complete_one_replaces_it(tmp_path):
    from app.viewer.jobs import FILL_CANCELLED
    from app.viewer.studio import Studio

    path = _wall_scene(tmp_path / "s", grid=16)
    st = Studio(path, predictor=_no_predict)
    ps0, x0, version0 = st.particles, st.particles.x.copy(), st.version
    st.add_keyframe(kind="pin", t=0.0, target="jelly")
    path.write_text(WALL_SCENE.format(grid=28))  # a finer fill on reload

    seen: list[tuple[float, str]] = []

    def press_cancel(frac: float, what: str) -> None:  # the user presses Cancel during the fill
        seen.append((frac, what))
        st.cancel(st.fill_job)

    job = st.reload(wait=True, on_progress=press_cancel)
    assert job.state == "cancelled" and job.message == FILL_CANCELLED
    assert len(seen) == 1 and 0.0 <= seen[0][0] < 1.0 and "jelly" in seen[0][1]  # stopped at once
    assert st.particles is ps0 and np.array_equal(st.particles.x, x0)
    assert st.base_scene.sim.grid == 16 and st.version == version0
    assert len(st.keyframes) == 1 and st.history.labels()[0] == ["add keyframe"]

    fracs: list[float] = []
    job = st.reload(wait=True, on_progress=lambda f, w: fracs.append(f))
    assert job.state == "done", job.message
    assert st.base_scene.sim.grid == 28 and st.particles.n > 2 * ps0.n
    assert fracs == sorted(fracs) and fracs[-1] == pytest.approx(1.0)
    assert len(st.keyframes) == 1  # read back from the timeline file
    assert st.result is None and st.history.labels() == ([], [])


def test_viewer_reload_cancel_notifies_and_keeps_the_nodes(tmp_path, monkeypatch):
    import app.viewer.app as viewer_app
    from app.viewer.studio import Studio

    path = _wall_scene(tmp_path / "s", grid=16)
    st = Studio(path, predictor=_no_predict)
    app = viewer_app.make_app(st, port=_port())
    try:
        rest, n0 = app.rest_node, st.particles.n
        path.write_text(WALL_SCENE.format(grid=24))
        cancel = functools.partial(Studio.reload, st, on_progress=lambda f, w: st.cancel(st.fill_job))
        monkeypatch.setattr(st, "reload", cancel)
        job = app.start_reload()
        job.thread.join(30)
        assert job.state == "cancelled"
        assert [t for t, _ in app.notices] == ["Fill cancelled"]
        assert "previous particles are kept" in app.msg.content
        assert app.rest_node is rest and st.particles.n == n0
        assert not app.sim_btn.disabled and not app.reload_btn.disabled and not app.fill_bar.visible

        monkeypatch.undo()
        job = app.start_reload()
        job.thread.join(30)
        assert job.state == "done", job.message
        assert app.rest_node is not rest and st.particles.n > n0
        assert f"{st.particles.n} particles" in app.sim_info_md.content
    finally:
        app.close()
        app.server.stop()


def test_loading_screen_cancel_then_load(tmp_path):
    import viser

    from app.viewer.loading import LoadingScreen

    path = tiny_scene(tmp_path / "s", grid=16, two_objects=False)
    server = viser.ViserServer(host="127.0.0.1", port=_port(), verbose=False)
    try:
        screen = LoadingScreen(server, path, predictor=_no_predict)
        job = screen.start(on_progress=lambda f, w: screen.cancel())
        job.thread.join(30)
        assert job.state == "cancelled" and screen.studio is None
        assert screen.load_btn.visible and not screen.cancel_btn.visible
        assert screen.wait(timeout=0.3) is None  # still waiting for Load
        from app.viewer.studio import keyword_predict

        screen.studio_kw = {"predictor": keyword_predict}
        screen.start()
        st = screen.wait(timeout=60)
        assert st is not None and st.particles.n > 100
        screen.remove()
    finally:
        server.stop()


def test_wall_warning_in_the_report_the_panel_and_a_notification(tmp_path, fake_sim):
    import app.viewer.app as viewer_app
    from app.viewer.studio import Studio

    st = Studio(_wall_scene(tmp_path / "s"), predictor=_no_predict)
    app = viewer_app.make_app(st, port=_port())
    try:
        st.add_keyframe(kind="pin", t=0.0, target="jelly")  # held in place: no wall
        app._start_sim()
        st.sim_job.thread.join(60)
        assert st.sim_job.state == "done", st.sim_job.message
        assert st.last_report["walls"] is None and st.wall_warning is None
        assert "Warning" not in app.sim_md.content and app.notices == []

        st.delete_keyframe(0)
        st.add_keyframe(kind="impulse", t=0.0, target="jelly", vector="3, 0, 0")  # into the x+ wall
        app._start_sim()
        st.sim_job.thread.join(60)
        assert st.sim_job.state == "done", st.sim_job.message
        walls = st.last_report["walls"]
        assert walls is not None and walls["objects"] == ["jelly"] and "x+" in walls["walls"]
        assert 0.0 < walls["t"] < 0.25 and walls["share"] > 0.5
        line = st.wall_warning
        assert (
            f"t = {walls['t']:.3g} s" in line and f"{100 * walls['share']:.1f}%" in line and "jelly" in line
        )
        assert "widen sim.domain" in line  # the scene gives sim.domain
        assert f"**Warning:** {line}" in app.sim_md.content
        assert app.notices == [("Particles reached the domain walls", line)]
    finally:
        app.close()
        app.server.stop()


def test_report_grid_is_the_grid_used(tmp_path, fake_sim):
    from app.run import grid_cells, simulate

    path = _wall_scene(tmp_path / "s", grid=20)
    rep = simulate(path, tmp_path / "out")
    assert rep["grid"] == 20  # sim.grid on its own sim.domain
    # the spacing from the objects (no grid, no spacing): the cells along the domain's longest side
    auto = tmp_path / "s" / "auto.yaml"
    auto.write_text(
        path.read_text()
        .replace("  grid: 20\n", "")
        .replace("  domain: [[-0.25, -0.25, 0.0], [0.25, 0.25, 0.3]]\n", "")
    )
    rep = simulate(auto, tmp_path / "out2")
    dom = np.array(rep["domain"])
    dx = rep["spacing"] * 2  # particles_per_cell
    assert rep["grid"] == round(float(np.max(dom[1] - dom[0])) / dx) and rep["grid"] != 64
    # an MPM grid: its domain over its cell size (mpm_grid holds the padded node counts)
    built = {"dx": 0.01, "domain": [[0, 0, 0], [0.5, 0.2, 0.3]], "mpm_grid": [57, 27, 37]}
    assert grid_cells(None, None, built) == 50


def test_max_particles_refusal_names_what_to_change(tmp_path):
    from app.pipeline import prepare
    from engine.yamlio import InputError

    path = _wall_scene(tmp_path / "s", grid=40)
    path.write_text(path.read_text() + "  max_particles: 500\n")
    with pytest.raises(InputError) as e:
        prepare(path, progress=False)
    (p,) = e.value.problems
    assert p.field == "sim.grid" and "lower sim.grid" in p.message
    assert "leave sim.spacing and sim.grid out" in p.message
    path.write_text(path.read_text().replace("  grid: 40\n", "  spacing: 0.004\n"))
    with pytest.raises(InputError) as e:
        prepare(path, progress=False)
    (p,) = e.value.problems
    assert p.field == "sim.spacing" and "raise sim.spacing" in p.message


@pytest.mark.parametrize("quiet", [False, True])
def test_quiet_hides_the_fill_bar(tmp_path, capsys, monkeypatch, fake_sim, quiet):
    import engine.particles
    from app.cli import main

    monkeypatch.setattr(engine.particles, "PROGRESS_DELAY_S", 0.0)  # every fill "runs long"
    path = _wall_scene(tmp_path / "s")
    argv = ["simulate", str(path), "--out", str(tmp_path / "out")] + (["--quiet"] if quiet else [])
    assert main(argv) == 0
    err = capsys.readouterr().err
    bar = re.search(r"fill [^\n\r]*%\|", err)
    assert (bar is None) == quiet, err
