"""The step's fast path keeps the physics: a short mixed rollout (elastic, sand, plastic and a
rigid brick thrown onto the jelly; per-particle friction; clamp bound) against a committed
reference written by the engine before the step was fused into one launch
(tests/engine/data/mpm_reference.npz: every 4th particle's positions at 6 frames, the step
count and dt range), and the cached launch against Taichi's plain kernel call."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from engine.control import StaticController
from engine.mpm.boxes import make_scene
from engine.rollout import rollout
from engine.scene import SimConfig
from engine.simulation import make_simulation

REFERENCE = Path(__file__).parent / "data" / "mpm_reference.npz"
#: Positions tolerance against the reference, m (the cells are 1/32 m; the fused step was
#: bit-identical to the reference when it was written, this leaves room for float reordering).
POSITION_ATOL = 1e-5


def _box(name, lo, hi, material, E, rho, **kw):
    return dict(name=name, lo=lo, hi=hi, material=material, E=E, nu=0.3, rho=rho, **kw)


BOXES = [
    _box("jelly", (0.30, 0.30, 0.05), (0.45, 0.45, 0.20), "elastic", 2e4, 1000, friction=0.6),
    _box("sand", (0.55, 0.30, 0.0), (0.75, 0.50, 0.12), "sand", 1e5, 1600),
    _box("clay", (0.30, 0.55, 0.02), (0.45, 0.70, 0.14), "plastic", 5e4, 1200),
    _box("brick", (0.33, 0.33, 0.30), (0.42, 0.42, 0.36), "rigid", 1e6, 800, velocity=(0.5, 0.0, -1.0)),
]


def _scene():
    cfg = SimConfig(grid=32, domain=((0, 0, 0), (1, 1, 0.5)), c_max=30.0, bound="clamp")
    return make_scene(BOXES, 1 / 64, cfg)


def test_mixed_rollout_matches_committed_reference():
    ref = np.load(REFERENCE)
    p, f, sc = _scene()
    assert p.n == int(ref["n"])
    sim = make_simulation(p, f, sc)
    assert sim.solver._launcher().fast, "the cached launch fell back to the plain kernel call"
    res = rollout(sim, StaticController(p, f, sc), 0.1, 50.0)
    assert res.diverged is None
    assert res.stats["steps"] == int(ref["steps"])
    assert abs(res.stats["dt_min"] - float(ref["dt_min"])) <= 1e-9 * float(ref["dt_min"]) + 1e-12
    x = res.positions[:, ref["index"]]
    err = float(np.abs(x - ref["positions"]).max())
    moved = float(np.abs(ref["positions"][-1] - ref["positions"][0]).max())
    print(f"max |x - x_ref| = {err:.3g} m over {len(x)} frames (largest motion {moved:.3f} m)")
    assert moved > 0.02  # the reference moves: the comparison means something
    assert err <= POSITION_ATOL


def test_cached_launch_matches_plain_call(monkeypatch):
    """The same steps through the cached launch (its kept launch context on the CPU, and a fresh
    context per launch) and through Taichi's own kernel call (the fallback) give bit-identical
    states, impulses and pins included; so do the one-step kernel and a step of the many-step
    kernel (`steps`, the one-thread CPU path)."""
    p, f, sc = _scene()
    sim = make_simulation(p, f, sc)
    from engine.mpm.solver import MPMSolver  # once Taichi has started

    assert sim.solver.can_advance(), "this scene should step through the many-step kernel"
    c = StaticController(p, f, sc).control(0.0, 0.0)
    imp = np.zeros((p.n, 3), np.float32)
    imp[p.object == 0] = (0.0, 0.0, 1.0)
    kick = type(c)(**{**c.__dict__, "impulse": imp})
    s0 = sim.get_state()
    out = []
    for kernel in ("steps", "step"):
        if kernel == "step":
            monkeypatch.setattr(MPMSolver, "can_advance", lambda self: False)
        la = sim.solver._steps_launcher() if kernel == "steps" else sim.solver._launcher()
        assert la.reuse, "the CPU launch should keep its launch context"
        for fast, reuse in ((True, True), (True, False), (False, False)):
            sim.set_state(s0)
            la.fast, la.reuse = fast, reuse
            for i in range(12):
                sim.step(kick if i == 3 else c, sim.max_dt(c))
            out.append(sim.get_state())
            la.fast, la.reuse = True, True
    for other in out[1:]:
        for k in ("x", "v", "C", "F", "q"):
            np.testing.assert_array_equal(out[0][k], other[k], err_msg=k)
    assert np.abs(out[0]["x"] - s0["x"]).max() > 1e-4


def test_one_kernel_launch_per_step_and_no_reupload():
    """Without a timeline a step is one launch (no uploads: the controller hands the same arrays
    again); a new E array with new values costs one more launch (its upload)."""
    from app.bench.speed import _LaunchCounter

    p, f, sc = _scene()
    sim = make_simulation(p, f, sc)
    ctl = StaticController(p, f, sc)
    c = ctl.control(0.0, 0.0)
    sim.step(c, sim.max_dt(c))
    counter = _LaunchCounter()
    try:
        for _ in range(10):
            sim.step(ctl.control(0.0, 0.0), sim.max_dt(c))
        assert counter.n == 10
        counter.n = 0
        c2 = type(c)(**{**c.__dict__, "E": c.E * np.float32(0.5)})
        sim.step(c2, sim.max_dt(c2))
        sim.step(c2, sim.max_dt(c2))
        assert counter.n == 3  # one upload, two steps
    finally:
        counter.close()


class _HostLoop:
    """A controller as it is, without static_control: the rollout then steps on the host."""

    def __init__(self, inner):
        self.inner = inner

    def __getattr__(self, name):
        if name == "static_control":
            raise AttributeError(name)
        return getattr(self.inner, name)


def _poison(kind):
    """An on_frame callback that, at frame 2, gives one particle a NaN velocity ("nan") or one so
    fast that the CFL dt falls below the floor ("fast")."""

    def on_frame(frame, t, sim):
        if frame == 2:
            st = sim.get_state()
            st.v[0] = (np.nan, 0.0, 0.0) if kind == "nan" else (1e8, 0.0, 0.0)
            sim.set_state(st)

    return on_frame


@pytest.mark.parametrize("poison", [None, "nan", "fast"])
def test_advance_takes_the_host_loops_steps(poison):
    """A rollout whose controller keeps one control (StaticController) takes the steps to a frame
    in one launch (MPMSimulation.advance, dt chosen on the device); the host's loop over the same
    controller takes the same steps: positions, step count and dt range equal bit for bit, the
    checkpoints too, and a state made non-finite or too fast mid-rollout ends both at the same
    step with the same report."""
    p, f, sc = _scene()
    runs = {}
    for mode in ("advance", "host"):
        sim = make_simulation(p, f, sc)
        calls = []
        inner = sim.advance

        def counted(*a, _inner=inner, _calls=calls, **k):
            _calls.append(1)
            return _inner(*a, **k)

        sim.advance = counted
        ctl = StaticController(p, f, sc)
        res = rollout(
            sim,
            ctl if mode == "advance" else _HostLoop(ctl),
            0.1,
            50.0,
            checkpoint_every_frame=True,
            on_frame=_poison(poison) if poison else None,
        )
        runs[mode] = (res, len(calls))
        sim.close()
    (a, n_adv), (h, n_host) = runs["advance"], runs["host"]
    assert n_adv >= 3 and n_host == 0
    np.testing.assert_array_equal(a.positions, h.positions)
    for k in ("steps", "dt_min", "dt_max", "scale_min"):
        assert a.stats[k] == h.stats[k], k
    assert a.diverged == h.diverged
    if poison is None:
        assert a.diverged is None and a.stats["steps"] > 20
        for ca, ch in zip(a.checkpoints, h.checkpoints, strict=True):
            assert ca.frame == ch.frame and ca.prev_dt == ch.prev_dt
            np.testing.assert_array_equal(ca.sim_state.x, ch.sim_state.x)
    else:
        reason = "non-finite particle state" if poison == "nan" else "time step collapsed"
        assert a.diverged["frame"] == 3 and reason in a.diverged["reason"], a.diverged
