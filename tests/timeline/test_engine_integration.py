"""Every edit kind through the real engine: make_simulation + rollout on small numpy boxes,
reading the per-frame effective E, nu, rho and material of the rollout."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine.materials import MATERIAL_ID, wave_speed_sq
from engine.scene import SimConfig
from timeline import load_timeline
from timeline.schedule import TimelineController

from .tl_util import make_boxes, write

H = 0.01
C_MAX = 30.0
TL = """
keyframes:
  - t: 0.04                      # smoothing law (bound inactive for these values)
    target: block
    set: {E: 2.0e5}
    tau: 0.03
  - t: 0.2                       # hollowing: interior density (and stiffness, same c) down
    target: block
    region: interior
    set: {rho: 10, E: 2000}
  - when: {contact: ground}      # liquefy upon landing
    target: jelly
    set: {material: fluid}
  - t: 0.1                       # impulse
    target: block
    impulse: [0, 0, 1.5]
  - t: [0.05, 0.15]              # bullet time: frozen mid-air, then released
    target: ball
    pinned: true
  - t: [0.0, 0.1]                # acceleration over an interval: lift-off
    target: puck
    acceleration: [0, 0, 20]
  - t: 0.2
    gravity: [0, 0, -1.0]
"""


@pytest.fixture(scope="module")
def run_all(tmp_path_factory):
    from engine.rollout import rollout
    from engine.simulation import make_simulation

    tmp = tmp_path_factory.mktemp("tl")
    p, f, s = make_boxes(
        [
            {"name": "jelly", "lo": (-0.12, -0.03, 0.06), "hi": (-0.06, 0.03, 0.12), "E": 2e4},
            {"name": "block", "lo": (-0.03, -0.03, 0.0), "hi": (0.03, 0.03, 0.06), "E": 1e5},
            {"name": "ball", "lo": (0.06, -0.03, 0.12), "hi": (0.1, 0.01, 0.16), "E": 5e4},
            {"name": "puck", "lo": (0.12, -0.03, 0.0), "hi": (0.16, 0.01, 0.03), "E": 5e4},
        ],
        h=H,
        sim=SimConfig(duration=0.3, fps=40, grid=40, c_max=C_MAX),
    )
    tl = load_timeline(write(tmp, TL), s, p)
    sim = make_simulation(p, f, s, materials_used=tl.materials_used(), arch="cpu")
    ctrl = TimelineController(tl, p, f, s)
    res = rollout(sim, ctrl, s.sim.duration, s.sim.fps)
    assert res.diverged is None
    return p, f, s, ctrl, res


def obj(p, name):
    return p.object == p.object_names.index(name)


def test_smoothing_law_per_frame(run_all):
    p, f, s, ctrl, res = run_all
    sel = obj(p, "block") & p.surface
    for t, E in zip(res.times, res.E[:, sel][:, 0], strict=True):
        if t < 0.04:
            want = 1e5
        else:
            want = 2e5 + (1e5 - 2e5) * math.exp(-(t - 0.04) / 0.03)
        assert E == pytest.approx(want, rel=1e-4), t


def test_bound_holds_every_frame(run_all):
    p, f, s, ctrl, res = run_all
    keep = res.material != MATERIAL_ID["rigid"]
    c2 = wave_speed_sq(res.E.astype(np.float64), res.nu, res.rho)
    assert np.all(c2[keep] <= C_MAX**2 * (1 + 1e-6))
    assert res.stats["scale_min"] <= 1.0


def test_liquefy_on_landing(run_all):
    p, f, s, ctrl, res = run_all
    sel = obj(p, "jelly")
    fired = {e["index"]: e["t"] for e in ctrl.events}
    t_fire = fired[2]
    assert 0.03 < t_fire < 0.2  # it fell ~2 cm before touching
    mats = res.material[:, sel]
    before = res.times < t_fire - 1e-9
    assert np.all(mats[before] == MATERIAL_ID["elastic"])
    after = res.times >= t_fire + 1e-9
    assert after.any() and np.all(mats[after] == MATERIAL_ID["fluid"])


def test_impulse_kicks_block_up(run_all):
    p, f, s, ctrl, res = run_all
    z = res.positions[:, obj(p, "block"), 2].mean(axis=1)
    i = int(np.searchsorted(res.times, 0.1))
    assert abs(z[i] - z[0]) < 0.005  # resting until the kick
    assert z[i + 2] > z[i] + 0.02  # 1.5 m/s up: ~3 cm in 0.05 s


def test_bullet_time_freezes_ball(run_all):
    p, f, s, ctrl, res = run_all
    x = res.positions[:, obj(p, "ball")]
    frozen = (res.times > 0.05 + 1e-9) & (res.times < 0.15 - 1e-9)
    ref = x[np.nonzero(frozen)[0][0]]
    for i in np.nonzero(frozen)[0]:
        np.testing.assert_allclose(x[i], ref, atol=1e-6)
    j = int(np.searchsorted(res.times, 0.2))
    assert x[j, :, 2].mean() < ref[:, 2].mean() - 0.005  # falls again once released


def test_acceleration_interval_lifts_puck(run_all):
    p, f, s, ctrl, res = run_all
    z = res.positions[:, obj(p, "puck"), 2].mean(axis=1)
    i = int(np.searchsorted(res.times, 0.1))
    assert z[i] > z[0] + 0.01  # net +10 m/s^2 for 0.1 s: ~5 cm
    dt = res.times[1] - res.times[0]
    a_in = (z[3] - 2 * z[2] + z[1]) / dt**2  # inside the interval: 20 - 9.81
    a_out = (z[i + 3] - 2 * z[i + 2] + z[i + 1]) / dt**2  # after it: gravity only
    assert 6.0 < a_in < 14.0
    assert -13.0 < a_out < -7.0


def test_hollowing_interior_density(run_all):
    p, f, s, ctrl, res = run_all
    inner = obj(p, "block") & ~p.surface
    outer = obj(p, "block") & p.surface
    last = res.rho[-1]
    assert np.all(last[inner] == pytest.approx(10.0))
    assert np.all(last[outer] == pytest.approx(1000.0))
    i = int(np.searchsorted(res.times, 0.2))
    assert np.all(res.rho[i - 1][inner] == pytest.approx(1000.0))


def test_gravity_change_slows_fall(run_all):
    p, f, s, ctrl, res = run_all
    # the ball falls freely after its release at 0.15; gravity drops to -1 at 0.2
    z = res.positions[:, obj(p, "ball"), 2].mean(axis=1)
    dt = res.times[1] - res.times[0]
    i = int(np.searchsorted(res.times, 0.2))
    acc_after = (z[i + 3] - 2 * z[i + 2] + z[i + 1]) / dt**2
    assert -3.0 < acc_after < 0.5
    assert ctrl.current().gravity[2] == pytest.approx(-1.0)


ADVANCE_TL = """
keyframes:
  - t: 0.03                      # smoothed: the host's steps until it settles
    target: block
    set: {E: 2.0e5}
    tau: 0.002
  - t: 0.06
    target: block
    impulse: [0, 0, 0.2]
  - t: [0.02, 0.06]              # a pin over an interval
    target: ball
    pinned: true
  - t: [0.0, 0.05]               # an acceleration over an interval
    target: puck
    acceleration: [0, 0, 15]
  - t: 0.2
    gravity: [0, 0, -4.0]
  - when: {contact: block}       # contact events, found on the device between keyframes
    target: jelly
    set: {material: sand}
  - when: {contact: ground}
    target: ball
    impulse: [0, 0, 0.3]
"""

ADVANCE_BOXES = [
    {"name": "jelly", "lo": (-0.03, -0.03, 0.12), "hi": (0.03, 0.03, 0.17), "E": 2e4},
    {"name": "block", "lo": (-0.03, -0.03, 0.0), "hi": (0.03, 0.03, 0.06), "E": 1e5},
    {"name": "ball", "lo": (0.06, -0.02, 0.06), "hi": (0.1, 0.02, 0.1), "E": 5e4},
    {"name": "puck", "lo": (0.13, -0.03, 0.0), "hi": (0.17, 0.01, 0.03), "E": 5e4},
]


@pytest.mark.parametrize("track", [False, True])
def test_device_steps_between_keyframes_match_the_host_loop(tmp_path, track, monkeypatch):
    """Between keyframes (nothing smoothed, no impulse due) the rollout takes the steps to each
    frame in one launch, stopping where a timed keyframe or an interval's end is due or where a
    contact event (or, when contacts are tracked, a contact not yet recorded) would fire: the
    same steps, positions, fired keyframes and recorded contacts as the host's loop over every
    step, bit for bit."""
    import engine.mpm.sim as mpm_sim
    from engine.rollout import rollout
    from engine.simulation import make_simulation

    p, f, s = make_boxes(ADVANCE_BOXES, h=H, sim=SimConfig(duration=0.25, fps=40, grid=32, c_max=C_MAX))
    tl = load_timeline(write(tmp_path, ADVANCE_TL), s, p)
    watched = []
    inner = mpm_sim.MPMSimulation.advance

    def counted(self, *a, **k):
        watched.append(k.get("watch") is not None)
        return inner(self, *a, **k)

    monkeypatch.setattr(mpm_sim.MPMSimulation, "advance", counted)
    runs = {}
    for mode in ("device", "host"):
        if mode == "host":
            monkeypatch.setattr(TimelineController, "static_control", lambda self: None)
        watched.clear()
        sim = make_simulation(p, f, s, materials_used=tl.materials_used(), arch="cpu")
        ctrl = TimelineController(tl, p, f, s, track_contacts=track)
        res = rollout(sim, ctrl, s.sim.duration, s.sim.fps)
        assert res.diverged is None
        runs[mode] = (res, ctrl, list(watched))
        sim.close()
    (rd, cd, wd), (rh, ch, wh) = runs["device"], runs["host"]
    # contacts watched on the device while an event is pending or contacts are tracked
    assert len(wd) >= 5 and any(wd) and not wh, wd
    assert all(wd) if track else not all(wd), wd
    np.testing.assert_array_equal(rd.positions, rh.positions)
    np.testing.assert_array_equal(rd.material, rh.material)
    assert rd.stats["steps"] == rh.stats["steps"] and rd.stats["dt_min"] == rh.stats["dt_min"]
    assert cd.step_t == ch.step_t and cd.step_dt == ch.step_dt
    assert cd.first_contact == ch.first_contact
    assert cd.fired() == ch.fired() and len(cd.fired()) == 7, cd.fired()
    # both contact events fire between the timed keyframes at 0.06 and 0.2
    hit = {e["index"]: e["t"] for e in cd.fired()}
    assert 0.06 < hit[5] < hit[6] < 0.2, cd.fired()
    assert cd.get_state()["t"] == ch.get_state()["t"]
    if track:  # contacts first met between keyframes, recorded
        assert (0, 1) in cd.first_contact and (0, 2) in cd.first_contact and len(cd.first_contact) >= 7
