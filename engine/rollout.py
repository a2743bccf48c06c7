"""The rollout loop: adaptive steps between frames, one Control per step, divergence guard.

Per step: controller.begin_step(t, sim); trial dt = min(time to the next frame, 1.5 x the
previous dt, and for a controller whose control depends on dt (``control_depends_on_dt()``) 0.99
x the CFL dt of the previous step's control at the current velocities), split evenly over the
time left to the frame; c = controller.control(t, dt); if sim.max_dt(c) is smaller, dt is
shortened (to an even split of the time left to the frame) and c recomputed for it, so
stiffening never outruns the CFL condition; sim.step(c, dt); controller.commit(t, dt). (With the
previous control's CFL dt in the trial, a timeline smoothing its values is asked for one control
a step instead of two. A rollout resumed from a snapshot takes that bound from the snapshot.)
A non-finite state stops the rollout without raising: the frames so far are kept and
``diverged`` says where and why.

A controller whose control stays one and the same for a while (``static_control()`` returns it
while its begin_step and commit have nothing to do but log the step) lets a simulation that can
(``can_advance(c)``) take the steps up to each frame in one call, ``advance``, which chooses
each dt by the rule above in the same float64 operations: the same steps, without the host's
work per step. ``static_limits()`` (optional) says where that ends: (t_limit, time_tol, watch),
no step may start at or past t_limit (within time_tol), and, with watch = (allow_pair,
allow_ground), none whose start finds a contact those do not allow; the advance stops before
such a step and the host's loop takes it. ``commit_steps(step_t, step_dt)`` (optional) logs the
steps taken.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .control import Control, Controller

#: A step shorter than this (s) counts as a divergence (the CFL condition has collapsed).
DT_FLOOR = 1e-9
#: Growth limit of dt from one step to the next.
DT_GROWTH = 1.5
#: The split of the time left to a frame takes ceil(left / dt - SPLIT_EPS) steps: a dt that
#: divides it to rounding takes that many, not one more.
SPLIT_EPS = 1e-9
#: A frame's time counts as reached within END_TOL x max(1, t) s.
END_TOL = 1e-12
#: The trial dt of a control that depends on dt is at most this fraction of the last step's CFL
#: dt: room for the values' change over one step (the wave speed of values smoothed with tau a
#: few steps or more moves by less than 1 % a step), so that the CFL check after control()
#: rarely has to shorten dt and call it again.
TRIAL_MARGIN = 0.99
#: Key of the rollout's last dt in sim states written by older versions (read, never written:
#: the dt now travels in the snapshot's ``prev_dt``).
PREV_DT_KEY = "rollout_prev_dt"


#: The reason a rollout stopped when a particle's position or velocity became NaN or infinite.
NON_FINITE_STATE = "non-finite particle state (NaN/inf)"


def _diverged(step: int, t: float, frame: int, reason: str) -> dict:
    """RolloutResult.diverged: the steps taken, the time and frame reached, why it stopped."""
    return {"step": step, "time": t, "frame": frame, "reason": reason}


def _finite_or_none(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(float(x)) else float(x)


class Snapshot(tuple):
    """A frame-boundary record ``(frame, sim_state, controller_state)`` (unpacks as that
    3-tuple), with the rollout's own bookkeeping beside it: ``prev_dt``, the dt of the last step
    before the boundary (None before the first step), and ``trial_cap``, TRIAL_MARGIN x the CFL
    dt of the last step's control there (None before the first step), so that a rollout resumed
    from it takes the same steps. The simulation's state holds only the simulation's state."""

    prev_dt: float | None
    trial_cap: float | None

    def __new__(
        cls,
        frame: int,
        sim_state: Any,
        controller_state: Any,
        prev_dt: float | None = None,
        trial_cap: float | None = None,
    ):
        self = super().__new__(cls, (frame, sim_state, controller_state))
        self.prev_dt = _finite_or_none(prev_dt)
        self.trial_cap = _finite_or_none(trial_cap)
        return self

    @property
    def frame(self) -> int:
        return int(self[0])

    @property
    def sim_state(self) -> Any:
        return self[1]

    @property
    def controller_state(self) -> Any:
        return self[2]


@dataclass
class RolloutResult:
    """Per-frame output. F frames (frame 0 = the initial state, or start_frame when resumed).

    times: (F,) float64 s. positions: (F, N, 3) float32 m. material: (F, N) int8.
    E, nu, rho: (F, N) float32, the effective values of the Control used at the end of each
    frame (frame 0: the first step's Control). stats: steps, dt_min, dt_max, scale_min, wall_s,
    compile_s. diverged: None or {step, time, frame, reason}. checkpoints: Snapshot (frame, sim
    state, controller state; prev_dt) per frame when asked. last_good_state: the Snapshot at the
    last finite frame boundary. start_frame: index of the first frame here.
    """

    times: np.ndarray
    positions: np.ndarray
    material: np.ndarray
    E: np.ndarray
    nu: np.ndarray
    rho: np.ndarray
    stats: dict
    diverged: dict | None = None
    checkpoints: list = field(default_factory=list)
    last_good_state: tuple | None = None
    start_frame: int = 0


def _finite_control(c: Control) -> bool:
    return bool(
        np.all(np.isfinite(c.E))
        and np.all(np.isfinite(c.nu))
        and np.all(np.isfinite(c.rho))
        and np.all(np.isfinite(c.gravity))
    )


def rollout(
    sim: Any,
    controller: Controller,
    duration: float,
    fps: float,
    progress: Callable[[int, int], None] | None = None,
    checkpoint_every_frame: bool | int = False,
    on_frame: Callable[[int, float, Any], None] | None = None,
    start_state: tuple | None = None,
) -> RolloutResult:
    """Run sim from t = 0 (or from start_state: a Snapshot, or a plain (frame, sim state,
    controller state) tuple, which resumes with an unknown previous dt) to duration, recording
    frames at 1/fps. progress(frame, n_frames) and on_frame(frame, t, sim) are called after each
    recorded frame. checkpoint_every_frame: True (or 1) keeps a checkpoint at every frame
    boundary, an integer k > 1 at the start frame and every frame divisible by k."""
    t_wall = time.perf_counter()
    n_frames = int(round(duration * fps)) + 1
    start = 0
    prev_dt: float | None = None
    resume_cap: float | None = None
    c: Control | None = None
    if start_state is not None:
        start = int(start_state[0])
        st = start_state[1]
        pd = getattr(start_state, "prev_dt", None)
        if isinstance(st, dict) and PREV_DT_KEY in st:  # a state written by an older version
            st = dict(st)
            old_pd = st.pop(PREV_DT_KEY)
            pd = pd if pd is not None else old_pd
        sim.set_state(st)
        controller.set_state(start_state[2])
        if pd is not None and math.isfinite(float(pd)):
            prev_dt = float(pd)
        resume_cap = _finite_or_none(getattr(start_state, "trial_cap", None))
    frame_t = np.arange(n_frames, dtype=np.float64) / float(fps)
    n = sim.n
    F = n_frames - start
    positions = np.zeros((F, n, 3), np.float32)
    material = np.zeros((F, n), np.int8)
    E = np.zeros((F, n), np.float32)
    nu = np.zeros((F, n), np.float32)
    rho = np.zeros((F, n), np.float32)
    checkpoints: list = []
    stats = {
        "steps": 0,
        "dt_min": math.inf,
        "dt_max": 0.0,
        "scale_min": 1.0,
        "wall_s": 0.0,
        "compile_s": float(getattr(sim, "compile_s", 0.0)),
    }
    diverged: dict | None = None

    def record_fields(i: int, c: Control) -> None:
        material[i] = c.material
        E[i] = c.E
        nu[i] = c.nu
        rho[i] = c.rho

    takes_cap = getattr(controller, "control_depends_on_dt", None) is not None
    static_control = getattr(controller, "static_control", None)
    static_limits = getattr(controller, "static_limits", None)
    commit_steps = getattr(controller, "commit_steps", None)
    can_advance = getattr(sim, "can_advance", None)
    depends_on_dt = getattr(controller, "control_depends_on_dt", None) or (lambda: False)

    def snapshot(frame: int) -> Snapshot:
        # the bound the next step's trial takes when the control depends on dt (see below); a
        # controller without control_depends_on_dt never takes it
        cap = None
        if takes_cap:
            cap = TRIAL_MARGIN * sim.max_dt(c) if c is not None else (resume_cap if frame == start else None)
        return Snapshot(frame, sim.get_state(), controller.get_state(), prev_dt, cap)

    t = float(frame_t[start])
    positions[0] = sim.positions()
    last_good = snapshot(start)
    every = int(checkpoint_every_frame)
    if every > 0:
        checkpoints.append(last_good)
    if progress is not None:
        progress(start, n_frames)
    step = 0
    frames_done = 1
    first_control = True
    checked: Control | None = None
    for f in range(start + 1, n_frames):
        t_next = float(frame_t[f])
        end_tol = END_TOL * max(1.0, t_next)
        while t < t_next - end_tol:
            if not sim.finite():  # made so outside a step (a state set): never step it
                diverged = _diverged(step, t, f, NON_FINITE_STATE)
                break
            if c is not None and static_control is not None and can_advance is not None:
                # the same control to the end: the steps to the frame in one call (see above)
                if static_control() is c and can_advance(c):
                    t_limit, time_tol, watch = static_limits() if static_limits else (math.inf, 0.0, None)
                    a = sim.advance(
                        c, t, t_next, prev_dt, growth=DT_GROWTH, dt_floor=DT_FLOOR, split_eps=SPLIT_EPS,
                        end_tol=end_tol, t_limit=t_limit, time_tol=time_tol, watch=watch,
                    )  # fmt: skip
                    if a.steps:
                        step += a.steps
                        stats["dt_min"] = min(stats["dt_min"], a.dt_min)
                        stats["dt_max"] = max(stats["dt_max"], a.dt_max)
                        stats["scale_min"] = min(stats["scale_min"], float(c.scale))
                        t, prev_dt = a.t, a.prev_dt
                        if commit_steps is not None:
                            commit_steps(a.step_t, a.step_dt)
                    if a.status == "bad" or not sim.finite():
                        diverged = _diverged(step, t, f, NON_FINITE_STATE)
                        break
                    if a.status in ("done", "limit"):
                        continue
                    # a collapsed CFL dt (the step below finds it again and reports it), or the
                    # controller has something to do at this step's start: the host's step
            controller.begin_step(t, sim)
            remaining = t_next - t
            dt = remaining if prev_dt is None else min(remaining, prev_dt * DT_GROWTH)
            if (c is not None or resume_cap is not None) and depends_on_dt():
                # the last step's control at today's velocities (resumed: the snapshot's bound):
                # a smoothing controller is then asked once a step (its values at the trial dt
                # give the CFL dt again below)
                dt_last = TRIAL_MARGIN * sim.max_dt(c) if c is not None else resume_cap
                if dt_last is not None and DT_FLOOR < dt_last < dt:
                    dt = dt_last
            dt = remaining / math.ceil(remaining / dt - SPLIT_EPS)  # no sliver at the frame's end
            c = controller.control(t, dt)
            if c is not checked and not _finite_control(c):
                diverged = _diverged(step, t, f, "non-finite control values")
                break
            checked = c  # the same Control object handed again is not checked again
            dt_cfl = sim.max_dt(c)
            if not (dt_cfl > DT_FLOOR) or not math.isfinite(dt_cfl):
                diverged = _diverged(step, t, f, f"time step collapsed (CFL dt {dt_cfl:.3g} s)")
                break
            if dt_cfl < dt:
                # even split of the time left to the frame, no step above the CFL dt
                dt = remaining / math.ceil(remaining / dt_cfl - SPLIT_EPS)
                dt = min(dt, dt_cfl)
                c = controller.control(t, dt)
            if first_control:
                record_fields(0, c)
                first_control = False
            sim.step(c, dt)
            controller.commit(t, dt)
            step += 1
            stats["dt_min"] = min(stats["dt_min"], dt)
            stats["dt_max"] = max(stats["dt_max"], dt)
            stats["scale_min"] = min(stats["scale_min"], float(c.scale))
            t = t + dt if remaining - dt > end_tol else t_next
            prev_dt = dt
            if not sim.finite():
                diverged = _diverged(step, t, f, NON_FINITE_STATE)
                break
        if diverged is not None:
            break
        i = f - start
        positions[i] = sim.positions()
        if c is not None:
            record_fields(i, c)
        frames_done = i + 1
        last_good = snapshot(f)
        if every > 0 and f % every == 0:
            checkpoints.append(last_good)
        if progress is not None:
            progress(f, n_frames)
        if on_frame is not None:
            on_frame(f, t, sim)
    if first_control:
        # no step was taken (diverged at once): record the controller's values for t
        try:
            record_fields(0, controller.control(t, 0.0))
        except Exception:  # noqa: BLE001  (best effort for the report of a dead rollout)
            pass
    stats["steps"] = step
    if stats["dt_min"] == math.inf:
        stats["dt_min"] = 0.0
    stats["wall_s"] = time.perf_counter() - t_wall
    k = frames_done
    return RolloutResult(
        times=frame_t[start : start + k].copy(),
        positions=positions[:k],
        material=material[:k],
        E=E[:k],
        nu=nu[:k],
        rho=rho[:k],
        stats=stats,
        diverged=diverged,
        checkpoints=checkpoints,
        last_good_state=last_good,
        start_frame=start,
    )
