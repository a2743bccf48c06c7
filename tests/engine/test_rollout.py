"""The rollout loop: frames, recorded fields, CFL-bounded steps, checkpoints and resume, and a
divergence that stops the rollout without raising."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from engine.control import Control, StaticController
from engine.materials import wave_speed_sq
from engine.mpm import MPMSimulation
from engine.mpm.boxes import make_scene
from engine.rollout import rollout
from engine.scene import SimConfig
from engine.simulation import make_simulation


def _small(E=1e9, material="elastic", **cfg):
    boxes = [dict(name="b", lo=(0.4, 0.4, 0.3), hi=(0.6, 0.6, 0.5), material=material, E=E, nu=0.3, rho=1000)]
    sim_cfg = SimConfig(**{"grid": 16, "domain": ((0, 0, 0), (1, 1, 1)), **cfg})
    p, f, sc = make_scene(boxes, 1 / 32, sim_cfg)
    return p, f, sc


class Recording:
    """Wraps a controller; records every (t, dt) of control() and commit()."""

    def __init__(self, inner, poison_after=None, poison="E"):
        self.inner = inner
        self.calls = []
        self.commits = []
        self.poison_after = poison_after
        self.poison = poison

    def begin_step(self, t, sim):
        self.inner.begin_step(t, sim)

    def control(self, t, dt):
        c = self.inner.control(t, dt)
        self.calls.append((t, dt))
        if self.poison_after is not None and t > self.poison_after:
            if self.poison == "E":
                c = dataclasses.replace(c, E=np.full_like(c.E, np.nan))
            else:
                imp = np.zeros_like(c.impulse)
                imp[0] = np.inf
                c = dataclasses.replace(c, impulse=imp)
        return c

    def commit(self, t, dt):
        self.commits.append((t, dt))

    def get_state(self):
        return {"n": len(self.commits)}

    def set_state(self, s):
        pass


def test_frames_fields_and_stats():
    p, f, sc = _small(E=1e9)
    sim = MPMSimulation(p, f, sc, arch="cpu")
    ctl = Recording(StaticController(p, f, sc))
    seen = []
    r = rollout(sim, ctl, 0.2, 20, progress=lambda i, n: seen.append((i, n)))
    assert r.diverged is None
    assert r.positions.shape == (5, p.n, 3) and r.positions.dtype == np.float32
    np.testing.assert_allclose(r.times, np.arange(5) / 20)
    assert seen[-1] == (4, 5) and len(seen) == 5
    s = r.stats
    assert set(s) >= {"steps", "dt_min", "dt_max", "scale_min", "wall_s", "compile_s"}
    # the bound: c_max^2 / c^2 with c^2 = (lam + 2 mu) / rho
    s_exact = 30.0**2 / float(wave_speed_sq(1e9, 0.3, 1000))
    assert s["scale_min"] == pytest.approx(s_exact, rel=1e-4)
    np.testing.assert_allclose(r.E, np.float32(1e9 * s_exact), rtol=1e-4)
    assert r.material.shape == (5, p.n) and r.material.dtype == np.int8
    # every step respected the CFL dt of its control (c = c_max after the bound)
    dx = 1 / 16
    assert s["dt_max"] <= 0.4 * dx / 30.0 * (1 + 1e-6)
    assert s["steps"] == len(ctl.commits)
    # the steps tile the frames exactly
    assert sum(dt for _, dt in ctl.commits) == pytest.approx(0.2, rel=1e-9)


@pytest.mark.parametrize("poison", ["E", "impulse"])
def test_divergence_stops_without_raising(poison):
    p, f, sc = _small(E=1e5)
    sim = MPMSimulation(p, f, sc, arch="cpu")
    ctl = Recording(StaticController(p, f, sc), poison_after=0.12, poison=poison)
    r = rollout(sim, ctl, 0.3, 20)
    assert r.diverged is not None
    assert set(r.diverged) == {"step", "time", "frame", "reason"}
    assert r.diverged["frame"] == 3
    assert len(r.times) == 3 and r.positions.shape[0] == 3  # frames 0..2 kept
    assert np.all(np.isfinite(r.positions))
    assert r.last_good_state[0] == 2
    if poison == "E":
        assert "control" in r.diverged["reason"]
    else:
        assert "non-finite" in r.diverged["reason"]


def test_checkpoints_and_resume():
    p, f, sc = _small(E=1e5, material="plastic")
    sim = MPMSimulation(p, f, sc, arch="cpu")
    ctl = StaticController(p, f, sc)
    full = rollout(sim, ctl, 0.4, 10, checkpoint_every_frame=True)
    assert [c[0] for c in full.checkpoints] == list(range(5))
    again = rollout(sim, ctl, 0.4, 10, start_state=full.checkpoints[2])
    assert again.start_frame == 2
    np.testing.assert_allclose(again.times, full.times[2:])
    np.testing.assert_array_equal(again.positions, full.positions[2:])
    # a plain (frame, sim state, controller state) tuple resumes too, with the first dt unknown
    frame, state, cstate = full.checkpoints[2]
    plain = rollout(sim, ctl, 0.4, 10, start_state=(frame, state, cstate))
    assert plain.diverged is None and np.abs(plain.positions - full.positions[2:]).max() < 1e-3


def test_snapshot_keeps_the_rollout_bookkeeping_out_of_the_sim_state():
    """Checkpoints are Snapshots: (frame, sim state, controller state) with the last dt beside
    them; the sim state is the solver's MPMState alone, and a rollout resumed from a Snapshot
    takes the same steps as the uninterrupted one (same positions, bit for bit)."""
    from engine.rollout import PREV_DT_KEY, Snapshot
    from engine.simulation import MPMState

    p, f, sc = _small(E=1e5, material="plastic")
    sim = MPMSimulation(p, f, sc, arch="cpu")
    ctl = StaticController(p, f, sc)
    full = rollout(sim, ctl, 0.3, 10, checkpoint_every_frame=True)
    ck = full.checkpoints[1]
    assert isinstance(ck, Snapshot) and isinstance(ck.sim_state, MPMState)
    assert ck.frame == 1 and ck.prev_dt is not None and ck.prev_dt > 0
    assert full.checkpoints[0].prev_dt is None  # before the first step
    assert PREV_DT_KEY not in ck.sim_state
    assert set(ck.sim_state) == {"x", "v", "C", "F", "q", "rot", "material"}
    frame, state, cstate = ck  # still unpacks as the 3-tuple
    assert frame == 1 and state is ck.sim_state
    again = rollout(sim, ctl, 0.3, 10, start_state=ck)
    np.testing.assert_array_equal(again.positions, full.positions[1:])
    assert again.stats["steps"] < full.stats["steps"]


def test_solvers_implement_the_simulation_protocol():
    from engine.simulation import RigidState, Simulation
    from tests.conftest import FakeSim

    p, f, sc = _small(E=1e5)
    sim = make_simulation(p, f, sc, arch="cpu")
    assert isinstance(sim, Simulation)
    pr, fr, scr = _small(E=1e9, material="rigid")
    rs = make_simulation(pr, fr, scr, arch="cpu")
    assert isinstance(rs, Simulation)
    st = rs.get_state()
    assert isinstance(st, RigidState) and st["body_x"].shape[1] == 3
    rs.set_state(dict(st))  # a plain mapping restores too
    assert isinstance(FakeSim(p, f, sc), Simulation)


def test_make_simulation_picks_solver():
    p, f, sc = _small(E=1e5)
    sim = make_simulation(p, f, sc, arch="cpu")
    assert type(sim).__name__ == "MPMSimulation"
    assert sim.built["mpm_grid"] is not None and sim.built["materials"] == ["elastic"]
    pr, fr, scr = _small(E=1e9, material="rigid")
    rs = make_simulation(pr, fr, scr, arch="cpu")
    assert type(rs).__name__ == "RigidSimulation"
    # a timeline that may turn the rigid object elastic needs the MPM grid
    rm = make_simulation(pr, fr, scr, materials_used=["elastic"], arch="cpu")
    assert type(rm).__name__ == "MPMSimulation"
    assert rm.built["materials"] == ["elastic", "rigid"]


def test_control_is_numpy_only():
    import subprocess
    import sys

    code = (
        "import sys, engine.control, engine.rollout, engine.simulation, engine.mpm; "
        "print('taichi' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=".")
    assert out.stdout.strip() == "False"
    assert Control  # the dataclass is importable without taichi


class Stiffening:
    """A timeline-like controller: E rises from 1e4 to 1e9 Pa over the rollout (smoothed each step
    with gamma = 1 - exp(-dt / tau)), bounded by c_max with the shared scale s."""

    def __init__(self, particles, fields, scene, tau=0.02):
        from engine.control import wave_bound_scale

        self.base = StaticController(particles, fields, scene).control(0.0, 0.0)
        self.E = np.full(particles.n, 1e4, np.float64)
        self.tau = tau
        self.c_max = scene.sim.c_max
        self.bound = wave_bound_scale
        self._pending = None

    def target(self, t):
        return 1e4 * (1e5 ** min(t / 0.2, 1.0))

    def begin_step(self, t, sim):
        pass

    def control(self, t, dt):
        g = 1.0 - np.exp(-dt / self.tau)
        E = (1 - g) * self.E + g * self.target(t + dt)
        s = self.bound(E, self.base.nu, self.base.rho, self.base.material, self.c_max)
        self._pending = E
        return dataclasses.replace(self.base, E=(s * E).astype(np.float32), scale=s)

    def commit(self, t, dt):
        self.E = self._pending

    def get_state(self):
        return {"E": self.E.copy()}

    def set_state(self, s):
        self.E = s["E"].copy()


def test_changing_stiffness_every_step_stays_within_cfl():
    """E edited every step (1e4 -> 1e9 Pa): uploads each step, dt follows the bounded wave speed,
    recorded E per frame rises until the bound caps c at c_max."""
    p, f, sc = _small(E=1e4)
    sim = MPMSimulation(p, f, sc, arch="cpu")
    ctl = Stiffening(p, f, sc)
    r = rollout(sim, ctl, 0.3, 20)
    assert r.diverged is None
    assert np.all(np.diff(r.E[:, 0]) >= -1e-3 * r.E[1:, 0])  # non-decreasing
    c_last = float(np.sqrt(wave_speed_sq(r.E[-1, 0], r.nu[-1, 0], r.rho[-1, 0])))
    assert c_last == pytest.approx(30.0, rel=1e-3)  # capped by the bound
    assert r.stats["scale_min"] < 1e-2
    assert r.stats["dt_min"] < 0.6 * r.stats["dt_max"]


def test_a_non_finite_state_is_never_stepped():
    """A state made non-finite outside a step (set_state) is not stepped, which would write
    outside the grid: step() and advance() refuse it, contacts() finds nothing, and a rollout
    from it stops at once with the frame it starts from kept."""
    p, f, sc = _small(E=1e5)
    sim = MPMSimulation(p, f, sc, arch="cpu")
    ctl = StaticController(p, f, sc)
    st = sim.get_state()
    st.x[0] = np.nan
    sim.set_state(st)
    assert not sim.finite()
    c = ctl.control(0.0, 0.0)
    with pytest.raises(FloatingPointError, match="non-finite"):
        sim.step(c, 1e-4)
    with pytest.raises(FloatingPointError, match="non-finite"):
        sim.advance(c, 0.0, 0.05, None, growth=1.5, dt_floor=1e-9, split_eps=1e-9, end_tol=1e-12)
    assert not any(sim.contacts().touching[0]) and not sim.contacts().ground.any()
    r = rollout(sim, ctl, 0.1, 20, start_state=(0, st, {}))
    assert r.diverged is not None and r.diverged["step"] == 0 and "non-finite" in r.diverged["reason"]
    assert r.positions.shape[0] == 1
