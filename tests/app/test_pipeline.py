"""`simulate` end to end on small explicit scenes: file formats, report, divergence handling."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
JELLY = ROOT / "assets" / "meshes" / "jelly.glb"


def small_scene(tmp_path: Path, extra: str = "", duration: float = 0.25) -> Path:
    p = tmp_path / "scene.yaml"
    p.write_text(
        f"""objects:
  - name: cube
    mesh: {JELLY}
    parts:
      body: {{material: elastic, E: 2e4, nu: 0.3, rho: 1000}}
    position: [0, 0, 0.15]
    scale: 0.5
{extra}sim: {{duration: {duration}, fps: 24, grid: 24}}
"""
    )
    return p


def test_simulate_writes_trajectory_and_report(tmp_path):
    scene = small_scene(tmp_path)
    out = tmp_path / "out"
    r = subprocess.run(
        [sys.executable, "-m", "app.cli", "simulate", str(scene), "--out", str(out), "--quiet"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    z = np.load(out / "trajectory.npz")
    F, N = z["positions"].shape[:2]
    assert F == 7 and z["positions"].dtype == np.float32 and z["positions"].shape[2] == 3
    assert z["times"].dtype == np.float64 and z["times"][0] == 0.0
    assert np.allclose(np.diff(z["times"]), 1 / 24)
    assert z["object"].shape == (N,) and z["object"].dtype == np.int32
    assert list(z["object_names"]) == ["cube"] and list(z["part_names"]) == ["cube/body"]
    assert z["part"].dtype == np.int32 and z["surface"].dtype == bool
    assert z["material"].shape == (F, N) and z["material"].dtype == np.int8
    assert list(z["material_names"]) == ["elastic", "plastic", "metal", "sand", "fluid", "rigid"]
    for k in ("E", "nu", "rho"):
        assert z[k].shape == (F, N) and z[k].dtype == np.float32
    assert np.allclose(z["E"], 2e4) and np.allclose(z["rho"], 1000)
    # it fell under gravity
    assert z["positions"][-1, :, 2].mean() < z["positions"][0, :, 2].mean() - 0.05
    rep = json.loads((out / "report.json").read_text())
    for k in (
        "wall_s",
        "compile_s",
        "steps",
        "dt_min",
        "dt_max",
        "particles",
        "grid",
        "c_max",
        "scale_min",
        "diverged",
        "backend",
    ):
        assert k in rep, k
    assert rep["diverged"] is False and rep["particles"] == N and rep["steps"] > 0
    assert 0 < rep["dt_min"] <= rep["dt_max"]


def test_parts_without_properties_need_the_predictor_or_values(tmp_path, monkeypatch):
    from app import pipeline
    from engine.yamlio import InputError

    p = tmp_path / "s.yaml"
    p.write_text(
        f"objects:\n  - name: c\n    mesh: {JELLY}\n    parts: {{body: a soft jelly}}\nsim: {{grid: 16}}\n"
    )
    prep = pipeline.prepare(p)
    from engine.assemble import assemble_fields

    with pytest.raises(InputError) as ei:
        assemble_fields(prep.scene, prep.particles, None)
    assert "objects.c.parts.body" in str(ei.value)


def test_diverged_rollout_keeps_frames_and_exits_3(tmp_path, monkeypatch):
    """A rollout whose state turns non-finite stops, writes the frames so far, says why (exit 3)."""
    from app import cli
    from engine import simulation as simmod

    real = simmod.make_simulation

    class Poisoned:
        """The simulation, with one particle made NaN once 40 steps are taken (checked after a
        step and after the steps to a frame taken in one call)."""

        def __init__(self, sim):
            self._sim, self._done = sim, False

        def __getattr__(self, k):
            return getattr(self._sim, k)

        def _poison(self):
            if self._done or self._sim.steps < 40:
                return
            self._done = True
            st = self._sim.get_state()
            st["x"] = st["x"].copy()
            st["x"][0] = np.nan
            st["v"] = st["v"].copy()
            st["v"][0] = np.nan
            self._sim.set_state(st)

        def step(self, control, dt):
            self._sim.step(control, dt)
            self._poison()

        def advance(self, *a, **k):
            out = self._sim.advance(*a, **k)
            self._poison()
            return out

    monkeypatch.setattr(simmod, "make_simulation", lambda *a, **k: Poisoned(real(*a, **k)))
    scene = small_scene(tmp_path, duration=0.5)
    out = tmp_path / "out"
    rc = cli.main(["simulate", str(scene), "--out", str(out), "--quiet"])
    assert rc == 3
    rep = json.loads((out / "report.json").read_text())
    assert rep["diverged"] and rep["diverged"]["step"] >= 40 and rep["diverged"]["reason"]
    z = np.load(out / "trajectory.npz")
    assert 1 <= z["positions"].shape[0] < 13
    assert np.isfinite(z["positions"]).all()
    assert (out / "last_good_state.npz").exists()


def test_painted_parts_from_the_viewer_sidecar_are_parts_everywhere(tmp_path):
    from app import pipeline
    from app.cli import main
    from app.viewer.files import paint_path, save_paint

    scene = small_scene(tmp_path)
    prep = pipeline.prepare(scene)
    ps = prep.particles
    top = ps.x[:, 2] > np.median(ps.x[:, 2])
    part = ps.part.copy()
    part[top] = len(ps.part_names)
    save_paint(
        paint_path(scene), ps.x, part, [*ps.part_names, "cube/top"], {"cube/top": "a crust of hard candy"}
    )
    prep2 = pipeline.prepare(scene)
    assert prep2.particles.part_names == ["cube/body", "cube/top"]
    assert np.array_equal(prep2.particles.part == 1, top)
    assert prep2.scene.object("cube").part("top").prompt == "a crust of hard candy"
    tl = tmp_path / "tl.yaml"
    tl.write_text("keyframes:\n  - {t: 0.1, target: cube/top, set: {E: 1e5}}\n")
    assert main(["validate", str(scene), "--timeline", str(tl)]) == 0


def test_simulate_timeline_may_target_a_painted_part(tmp_path):
    """The paint sidecar is read before the timeline: a keyframe on a painted part runs."""
    from app import pipeline
    from app.viewer.files import paint_path, save_paint

    scene = small_scene(tmp_path, duration=0.1)
    ps = pipeline.prepare(scene).particles
    top = ps.x[:, 2] > np.median(ps.x[:, 2])
    part = np.where(top, len(ps.part_names), ps.part)
    save_paint(paint_path(scene), ps.x, part, [*ps.part_names, "cube/top"], {"cube/top": "hard candy"})
    tl = tmp_path / "tl.yaml"
    tl.write_text("keyframes:\n  - {t: 0.0, target: cube/top, set: {E: 1e5}, tau: 0}\n")
    rep = pipeline.simulate(scene, tmp_path / "out", timeline_path=tl)
    z = np.load(tmp_path / "out" / "trajectory.npz")
    assert list(z["part_names"]) == ["cube/body", "cube/top"]
    sel = z["part"] == 1
    assert np.allclose(z["E"][-1, sel], 1e5) and np.allclose(z["E"][-1, ~sel], 2e4)
    assert [e["index"] for e in rep["events"]] == [0]


def test_run_service_checkpoints_resimulation_and_one_report(tmp_path):
    """The viewer's path through the run service: a checkpointed rollout, then an edit that
    re-simulates from the checkpoint before it; the report has every key of both callers."""
    from app import pipeline
    from app.run import build_report, run_rollout, write_run
    from timeline.loader import load_timeline

    scene_path = small_scene(tmp_path, duration=0.25)
    prep = pipeline.prepare(scene_path)
    fields, _ = pipeline.fields_for(prep)
    tl1, tl2 = tmp_path / "a.yaml", tmp_path / "b.yaml"
    tl1.write_text("keyframes:\n  - {t: 0.2, target: cube, impulse: [0, 0, 1]}\n")
    tl2.write_text("keyframes:\n  - {t: 0.125, target: cube, impulse: [0, 0, 1]}\n")
    a = run_rollout(prep.scene, prep.particles, fields, load_timeline(tl1, prep.scene), checkpoints=True)
    assert a.store is not None and a.start_frame == 0 and len(a.result.times) == 7
    first = a.result.positions.copy()
    seen = []
    b = run_rollout(
        prep.scene,
        prep.particles,
        fields,
        load_timeline(tl2, prep.scene),
        sim=a.sim,
        store=a.store,
        on_sim=seen.append,
    )
    assert seen == [a.sim] and b.build_s == 0.0
    assert b.start_frame == 3  # the last checkpoint at or before t = 0.125 s (frame 3)
    assert np.array_equal(b.result.positions[:4], first[:4])
    assert not np.allclose(b.result.positions[-1], first[-1])
    rep = build_report(prep.scene, prep.particles, b, timeline_path=tl2, source="physchoreo view")
    for k in (
        "wall_s", "compile_s", "steps", "dt_min", "dt_max", "particles", "grid", "c_max",
        "scale_min", "diverged", "backend", "walls", "built", "cfl", "events", "warnings",
        "resimulated_from_frame", "checkpoint_every", "checkpoint_mb", "source", "spacing",
        "bound", "timeline", "scene", "frames", "last_good_state",
    ):  # fmt: skip
        assert k in rep, k
    assert rep["resimulated_from_frame"] == 3 and rep["checkpoint_every"] == 1
    assert rep["events"] and rep["events"][0]["index"] == 0
    out = write_run(tmp_path / "run", prep.particles, b, rep)
    assert np.load(out / "trajectory.npz")["positions"].shape[0] == 7
    assert json.loads((out / "report.json").read_text())["source"] == "physchoreo view"
