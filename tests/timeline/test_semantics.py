"""Schedule semantics without the engine: events, impulses, intervals, pins, gravity, order."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine.materials import MATERIAL_ID
from timeline import load_timeline
from timeline.schedule import TimelineController

from .tl_util import FakeSim, make_boxes, run, two_blocks, write


def ctrl_for(tmp_path, text, boxes=None, **kw):
    p, f, s = boxes or two_blocks(c_max=None)
    tl = load_timeline(write(tmp_path, text), s, p)
    return TimelineController(tl, p, f, s, **kw), p, f, s


def step(ctrl, t, dt, sim=None):
    ctrl.begin_step(t, sim)
    c = ctrl.control(t, dt)
    ctrl.commit(t, dt)
    return c


def test_impulse_only_in_the_step_that_fires(tmp_path):
    ctrl, p, *_ = ctrl_for(tmp_path, "keyframes:\n  - t: 0.01\n    target: block\n    impulse: [0, 0, 2]\n")
    out = run(ctrl, 0.03, 0.004)
    kicked = [i for i, (_, c) in enumerate(out) if np.any(c.impulse)]
    assert kicked == [3]  # the step starting at 0.012, the first at or after 0.01
    c = out[3][1]
    blk = p.object == 1
    assert np.all(c.impulse[blk] == [0, 0, 2]) and not np.any(c.impulse[~blk])


def test_impulse_survives_a_second_trial_control(tmp_path):
    ctrl, p, *_ = ctrl_for(tmp_path, "keyframes:\n  - t: 0.0\n    target: jelly\n    impulse: [1, 0, 0]\n")
    ctrl.begin_step(0.0, None)
    a = ctrl.control(0.0, 0.01)
    b = ctrl.control(0.0, 0.004)
    assert np.any(a.impulse) and np.any(b.impulse)
    ctrl.commit(0.0, 0.004)
    assert not np.any(ctrl.control(0.004, 0.004).impulse)


def test_acceleration_interval_and_duration_after_event(tmp_path):
    text = (
        "keyframes:\n  - t: [0.01, 0.02]\n    target: jelly/top\n    acceleration: [3, 0, 0]\n"
        "  - when: {contact: ground}\n    target: block\n    acceleration: [0, 0, 5]\n    duration: 0.01\n"
    )

    def script(t):
        return np.array([False, t >= 0.015]), [set(), set()]

    ctrl, p, *_ = ctrl_for(tmp_path, text)
    sim = FakeSim(2, script)
    top = p.part == p.part_names.index("jelly/top")
    blk = p.object == 1
    seen = []
    for t, c in run(ctrl, 0.04, 0.0025, sim=sim):
        t0 = t - 0.0025
        seen.append((t0, c.accel[top][:, 0].max(), c.accel[blk][:, 2].max()))
    for t0, ax, az in seen:
        assert ax == (3.0 if 0.01 - 1e-9 <= t0 < 0.02 - 1e-9 else 0.0), t0
        assert az == (5.0 if 0.015 - 1e-9 <= t0 < 0.025 - 1e-9 else 0.0), t0


def test_contact_events_fire_once_on_first_touch(tmp_path):
    text = (
        "keyframes:\n  - when: {contact: block}\n    target: jelly\n    set: {material: fluid}\n"
        "  - when: {contact: ground}\n    target: '*'\n    impulse: [0, 0, 1]\n"
    )

    def script(t):
        return np.array([False, t >= 0.02]), [{1} if t >= 0.01 else set(), {0} if t >= 0.01 else set()]

    ctrl, p, *_ = ctrl_for(tmp_path, text)
    out = run(ctrl, 0.05, 0.005, sim=FakeSim(2, script))
    jel = p.object == 0
    mats = [c.material[jel][0] for _, c in out]
    assert mats[:2] == [MATERIAL_ID["elastic"]] * 2 and all(m == MATERIAL_ID["fluid"] for m in mats[2:])
    kicks = [i for i, (_, c) in enumerate(out) if np.any(c.impulse)]
    assert kicks == [4]  # fires once, for every particle ("*"), when any object touches the ground
    assert np.all(out[4][1].impulse[:, 2] == 1.0)
    ev = {e["index"]: e["t"] for e in ctrl.events}
    assert ev[0] == pytest.approx(0.01) and ev[1] == pytest.approx(0.02)


def test_pin_interval_reverts_to_the_scene_pins(tmp_path):
    boxes = make_boxes(
        [
            {"name": "a", "lo": (0, 0, 0), "hi": (0.04, 0.04, 0.04), "pinned": True},
            {"name": "b", "lo": (0.1, 0, 0), "hi": (0.14, 0.04, 0.04)},
        ]
    )
    text = (
        "keyframes:\n  - t: [0.01, 0.02]\n    target: '*'\n    pinned: false\n"
        "  - t: 0.03\n    target: b\n    pinned: true\n"
    )
    ctrl, p, *_ = ctrl_for(tmp_path, text, boxes=boxes)
    a = p.object == 0
    for t, c in run(ctrl, 0.04, 0.005):
        t0 = t - 0.005
        if t0 < 0.01 - 1e-9:
            assert c.pinned[a].all() and not c.pinned[~a].any()
        elif t0 < 0.02 - 1e-9:
            assert not c.pinned.any()
        elif t0 < 0.03 - 1e-9:
            assert c.pinned[a].all() and not c.pinned[~a].any()
        else:
            assert c.pinned.all()


def test_gravity_at_once_smoothed_and_over_an_interval(tmp_path):
    text = (
        "keyframes:\n  - t: 0.01\n    gravity: [0, 0, -1]\n"
        "  - t: 0.02\n    gravity: [0, 0, -5]\n    tau: 0.01\n"
        "  - t: [0.06, 0.07]\n    gravity: [1, 0, 0]\n"
    )
    ctrl, *_ = ctrl_for(tmp_path, text)
    g = {round(t - 0.005, 4): c.gravity.copy() for t, c in run(ctrl, 0.09, 0.005)}
    assert g[0.0][2] == pytest.approx(-9.81)
    assert g[0.01][2] == pytest.approx(-1.0)
    # the Control of the step from t to t + dt carries the value at t + dt
    assert g[0.03][2] == pytest.approx(-5 + 4 * math.exp(-0.015 / 0.01), rel=1e-9)
    assert np.allclose(g[0.06], [1, 0, 0]) and np.allclose(g[0.065], [1, 0, 0])
    assert g[0.07][2] == pytest.approx(-5.0)  # back to the gravity's target, at once (tau 0)


def test_specific_targets_win_over_general_ones(tmp_path):
    text = (
        "keyframes:\n  - t: 0.0\n    target: jelly/top\n    set: {E: 300}\n"
        "  - t: 0.0\n    target: jelly\n    region: surface\n    set: {E: 200}\n"
        "  - t: 0.0\n    target: '*'\n    set: {E: 100}\n"
    )
    ctrl, p, *_ = ctrl_for(tmp_path, text)
    c = step(ctrl, 0.0, 0.001)
    top = p.part == p.part_names.index("jelly/top")
    jel_surf = (p.object == 0) & p.surface & ~top
    assert np.all(c.E[top] == 300) and np.all(c.E[jel_surf] == 200)
    assert np.all(c.E[p.object == 1] == 100)
    assert np.all(c.E[(p.object == 0) & ~p.surface & ~top] == 100)


def test_material_swap_is_at_once_and_keeps_values(tmp_path):
    ctrl, p, f, _ = ctrl_for(
        tmp_path, "keyframes:\n  - t: 0.01\n    target: block\n    set: {material: sand}\n    tau: 0.5\n"
    )
    out = run(ctrl, 0.02, 0.005)
    blk = p.object == 1
    assert np.all(out[1][1].material[blk] == MATERIAL_ID["elastic"])
    assert np.all(out[2][1].material[blk] == MATERIAL_ID["sand"])
    assert np.all(out[2][1].E[blk] == f.E[blk])


def test_scene_initial_values_are_limited_to_the_safe_range(tmp_path):
    p, f, s = two_blocks(c_max=None)
    f.nu[:] = 0.4999999
    tl = load_timeline(write(tmp_path, "keyframes: []\n"), s, p)
    c = TimelineController(tl, p, f, s).control(0.0, 0.001)
    assert c.nu.max() <= 0.499 + 1e-7


def test_particles_and_fields_in_either_order(tmp_path):
    p, f, s = two_blocks()
    tl = load_timeline(write(tmp_path, "keyframes: []\n"), s, p)
    a = TimelineController(tl, p, f, s).control(0.0, 1e-3)
    b = TimelineController(tl, f, p, s).control(0.0, 1e-3)  # type: ignore[arg-type]
    np.testing.assert_array_equal(a.E, b.E)


def test_unknown_part_caught_against_particles(tmp_path):
    from engine.yamlio import InputError

    p, f, s = two_blocks()
    tl = load_timeline(
        write(tmp_path, "keyframes:\n  - t: 0.1\n    target: jelly/wing\n    pinned: true\n"), s
    )
    with pytest.raises(InputError) as ei:
        TimelineController(tl, p, f, s)
    assert "jelly/wing" in str(ei.value) and "tl.yaml:2" in str(ei.value)
