"""Checkpoints and re-simulation from the last checkpoint before an edit."""

from __future__ import annotations

import numpy as np
import pytest

from engine.scene import SimConfig
from timeline import load_timeline
from timeline.checkpoints import change_time, resimulate_from, run_with_checkpoints
from timeline.schedule import TimelineController

from .tl_util import FakeSim, make_boxes, run, two_blocks, write

BASE = """
keyframes:
  - t: 0.05
    target: block
    set: {E: 3.0e5}
    tau: 0.02
  - t: 0.15
    target: block
    impulse: [0, 0, 1.0]
  - when: {contact: ground}
    target: jelly
    set: {material: fluid}
"""


def tl_of(tmp_path, text, scene, particles, name):
    return load_timeline(write(tmp_path, text, name), scene, particles)


def test_change_time_of_timed_edits(tmp_path):
    p, f, s = two_blocks()
    a = tl_of(tmp_path, BASE, s, p, "a.yaml")
    same = tl_of(tmp_path, BASE.replace("keyframes:\n", "keyframes:\n"), s, p, "b.yaml")
    assert change_time(a, same, {}, p.object_names) == float("inf")
    moved = tl_of(tmp_path, BASE.replace("impulse: [0, 0, 1.0]", "impulse: [0, 0, 2.0]"), s, p, "c.yaml")
    assert change_time(a, moved, {}, p.object_names) == pytest.approx(0.15)
    added = tl_of(tmp_path, BASE + "  - t: 0.11\n    gravity: [0, 0, -2]\n", s, p, "d.yaml")
    assert change_time(a, added, {}, p.object_names) == pytest.approx(0.11)


def test_change_time_of_event_edits_uses_recorded_contacts(tmp_path):
    p, f, s = two_blocks()
    a = tl_of(tmp_path, BASE, s, p, "a.yaml")
    b = tl_of(tmp_path, BASE.replace("material: fluid", "material: sand"), s, p, "b.yaml")
    fc = {(0, -1): 0.07, (1, -1): 0.0}
    assert change_time(a, b, fc, p.object_names) == pytest.approx(0.07)
    assert change_time(a, b, None, None) == 0.0  # unknown contact history: from the start
    # an event that never happened in the old run changes nothing before the other edits
    extra = "  - when: {contact: block}\n    target: jelly\n    impulse: [0, 0, 1]\n"
    c = tl_of(tmp_path, BASE + extra, s, p, "c.yaml")
    assert change_time(a, c, fc, p.object_names) == float("inf")


def test_replay_rebuilds_controller_state(tmp_path):
    """The replayed state at a checkpoint equals the state of a controller that ran every step."""
    from timeline.checkpoints import replay_controller

    p, f, s = two_blocks(c_max=30.0)
    text = BASE + "  - t: [0.02, 0.09]\n    target: jelly/top\n    pinned: true\n"
    tl = tl_of(tmp_path, text, s, p, "a.yaml")

    def script(t):
        return np.array([t >= 0.0625, True]), [set(), set()]

    full = TimelineController(tl, p, f, s, track_contacts=True)
    sim = FakeSim(2, script)
    run(full, 0.2, 0.0025, sim=sim)
    ref = TimelineController(tl, p, f, s, track_contacts=True)
    run(ref, 0.1, 0.0025, sim=FakeSim(2, script))
    fresh = TimelineController(tl, p, f, s, track_contacts=True)
    replay_controller(fresh, 0.1, full.step_t, full.first_contact)
    a, b = ref.get_state(), fresh.get_state()
    for q in ("E", "nu", "rho"):
        np.testing.assert_allclose(a["theta"][q], b["theta"][q], rtol=1e-9)
        np.testing.assert_array_equal(a["target"][q], b["target"][q])
    for key in ("material", "pinned", "fired", "ended"):
        np.testing.assert_array_equal(a[key], b[key])
    np.testing.assert_allclose(a["fire_t"], b["fire_t"])


@pytest.fixture(scope="module")
def scene_sim():
    from engine.simulation import make_simulation

    p, f, s = make_boxes(
        [
            {"name": "jelly", "lo": (-0.09, -0.03, 0.05), "hi": (-0.03, 0.03, 0.11), "E": 2e4},
            {"name": "block", "lo": (0.0, -0.03, 0.0), "hi": (0.06, 0.03, 0.06), "E": 1e5},
        ],
        h=0.01,
        sim=SimConfig(duration=0.25, fps=40, grid=32, c_max=30.0),
    )
    sim = make_simulation(p, f, s, materials_used={"fluid", "sand"}, arch="cpu")
    return p, f, s, sim, sim.get_state()


def test_resimulate_from_checkpoint_matches_full_run(scene_sim, tmp_path):
    p, f, s, sim, s0 = scene_sim
    a = tl_of(tmp_path, BASE, s, p, "a.yaml")
    sim.set_state(s0)
    res_a, store = run_with_checkpoints(sim, a, p, f, s)
    assert res_a.diverged is None and len(store.checkpoints) == len(res_a.times)
    assert (0, -1) in store.first_contact  # the jelly's landing was recorded

    edited = BASE.replace("impulse: [0, 0, 1.0]", "impulse: [0, 0, 2.0]")
    b = tl_of(tmp_path, edited, s, p, "b.yaml")
    merged, store_b, frame = resimulate_from(store, sim, b, p, f, s)
    assert frame == 6  # 0.15 s at 40 fps: restarted from frame 6, not from 0
    assert merged.stats["steps"] < res_a.stats["steps"]

    sim.set_state(s0)
    full_b, _ = run_with_checkpoints(sim, b, p, f, s)
    assert merged.positions.shape == full_b.positions.shape
    np.testing.assert_allclose(merged.positions, full_b.positions, atol=2e-4)
    np.testing.assert_allclose(merged.E, full_b.E, rtol=1e-5)
    np.testing.assert_array_equal(merged.material, full_b.material)
    # frames before the edit are the old ones
    np.testing.assert_array_equal(merged.positions[:6], res_a.positions[:6])
    # the block really moved differently after the edit
    blk = p.object == 1
    assert merged.positions[8, blk, 2].mean() > res_a.positions[8, blk, 2].mean() + 0.02  # at 0.2 s
    # and a second edit from the new store works too
    c = tl_of(tmp_path, edited.replace("E: 3.0e5", "E: 2.0e5"), s, p, "c.yaml")
    merged_c, _, frame_c = resimulate_from(store_b, sim, c, p, f, s)
    assert frame_c == 2  # the edit at 0.05 s: last checkpoint at or before it is frame 2
    assert merged_c.positions.shape == full_b.positions.shape


def test_event_edit_restarts_at_recorded_contact_and_zero_edit_restarts_clean(scene_sim, tmp_path):
    p, f, s, sim, s0 = scene_sim
    a = tl_of(tmp_path, BASE, s, p, "a.yaml")
    sim.set_state(s0)
    res_a, store = run_with_checkpoints(sim, a, p, f, s)
    t_land = store.first_contact[(0, -1)]
    b = tl_of(tmp_path, BASE.replace("material: fluid", "material: sand"), s, p, "b.yaml")
    merged, _, frame = resimulate_from(store, sim, b, p, f, s)
    assert frame == int(np.floor(t_land * 40 + 1e-9)) and frame > 0
    jelly = p.object == 0
    assert np.all(merged.material[-1, jelly] == 3)  # sand now
    # an edit at t = 0 re-runs everything, from the initial state (the sim is at its end now)
    c = tl_of(tmp_path, BASE + "  - t: 0.0\n    target: jelly\n    set: {rho: 900}\n", s, p, "c.yaml")
    merged_c, _, frame_c = resimulate_from(store, sim, c, p, f, s)
    assert frame_c == 0
    np.testing.assert_array_equal(merged_c.positions[0], res_a.positions[0])
    assert np.allclose(merged_c.rho[:, jelly], 900.0)


def test_checkpoint_stride_fits_the_budget():
    from timeline.checkpoints import checkpoint_stride, state_nbytes

    assert checkpoint_stride(100, 121, 1e9) == 1
    assert checkpoint_stride(1000, 121, 30_000) == 5  # 30 checkpoints fit: 25 at every 5th frame
    assert checkpoint_stride(1000, 121, 500) == 121  # none fits: frame 0 alone
    assert checkpoint_stride(0, 121, 1.0) == 1
    st = {"x": np.zeros((10, 3), np.float32), "n": {"v": np.zeros(4, np.float64)}, "k": 3}
    assert state_nbytes(st) == 120 + 32


def test_sparse_checkpoints_resimulate_from_the_one_before_the_edit(scene_sim, tmp_path):
    p, f, s, sim, s0 = scene_sim
    a = tl_of(tmp_path, BASE, s, p, "a.yaml")
    sim.set_state(s0)
    res_a, store = run_with_checkpoints(sim, a, p, f, s, every=4)
    assert store.frames == [0, 4, 8] and store.every == 4  # 11 frames at 40 fps
    b = tl_of(tmp_path, BASE.replace("impulse: [0, 0, 1.0]", "impulse: [0, 0, 2.0]"), s, p, "b.yaml")
    merged, store_b, frame = resimulate_from(store, sim, b, p, f, s)
    assert frame == 4  # the edit acts at 0.15 s = frame 6; the checkpoint before it is frame 4
    assert store_b.every == 4 and store_b.frames == [0, 4, 8]
    sim.set_state(s0)
    full_b, _ = run_with_checkpoints(sim, b, p, f, s)
    np.testing.assert_allclose(merged.positions, full_b.positions, atol=2e-4)
    np.testing.assert_array_equal(merged.positions[:5], res_a.positions[:5])


def test_resume_mid_smoothing_repeats_the_full_run_bit_for_bit(scene_sim, tmp_path):
    """A rollout resumed at a frame boundary while a timeline is smoothing takes the steps the
    whole run took from there: the snapshot carries the rollout's trial bound (0.99 x the CFL dt
    of the last step's control) besides its last dt."""
    from engine.rollout import rollout

    p, f, s, sim, s0 = scene_sim
    text = "keyframes:\n  - t: 0.0\n    target: block\n    set: {E: 6.0e5}\n    tau: 0.2\n"
    tl = tl_of(tmp_path, text, s, p, "smooth.yaml")
    sim.set_state(s0)
    full = rollout(sim, TimelineController(tl, p, f, s), 0.15, 40, checkpoint_every_frame=True)
    assert full.diverged is None
    snap = full.checkpoints[3]
    assert snap.trial_cap is not None  # smoothing was under way at frame 3
    res = rollout(sim, TimelineController(tl, p, f, s), 0.15, 40, start_state=snap)
    assert res.start_frame == 3 and res.stats["steps"] > 0
    np.testing.assert_array_equal(res.positions, full.positions[3:])
    # (a result's frame 0 records its first step's values, the full run's frame 3 its last)
    np.testing.assert_array_equal(res.E[1:], full.E[4:])
