"""The schedule: a Timeline compiled into one engine Control per solver step.

Numpy only (no taichi, no torch). Per particle and per property (E, nu, rho) the controller keeps
the smoothed value θ, the user target θ̃ and the time constant τ of the last keyframe that set it.
A step from t to t + Δt (the actual, adaptive Δt) gives (paper Sec. 3.3, INTERFACES.md)

    θ ← (1 − γ) θ + γ θ̃,   γ = 1 − exp(−Δt/τ)          (τ = 0: θ = θ̃ at once)

which is the exact solution of dθ/dt = (θ̃ − θ)/τ: two half steps give the same value as one
step, so the result does not depend on how the rollout splits time. Then the wave-speed bound

    c_j² = (λ_j + 2μ_j)/ρ_j,   s = min(1, c_max²/(max_j c_j² + ε)),   E′_j = s E_j

with one s for every particle (relative stiffness kept; rigid particles, which carry no stress
on the grid, are left out of the max as in engine.control.wave_bound_scale). Only E′ goes to the
solver; θ itself is never scaled, so lifting the bound later restores the user's values.

Keyframes fire in ``begin_step(t, sim)``: a timed keyframe fires in the first step that starts at
or after its time (and its smoothing is advanced by the part of the step already elapsed, so the
law holds from the keyframe's own time); an event keyframe fires in the first step whose start
finds its target touching the ground or the named object. Keyframes that fire in the same step
apply general before specific ("*" < object < object/part; region all < surface/interior), then
in file order. ``control(t, dt)`` has no side effects (the rollout may call it twice per step);
``commit(t, dt)`` advances the state.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from engine.control import Control, bounded_E, pinned_mask, safe_values
from engine.fields import Fields, ParticleSet
from engine.materials import MATERIAL_ID, RIGID, max_wave_speed_sq, scale_for, stiffness_factor, wave_speed_sq
from engine.yamlio import InputError, Problem

from .schema import SMOOTHED, Keyframe, Timeline

#: Relative distance below which a transition counts as finished (θ snaps to θ̃).
SNAP_RTOL = 1e-12
#: Largest elapsed/tau undone when a keyframe fires inside a step (limits error growth: e^20).
REWIND_MAX = 20.0
#: Every this many commits, finished transitions are taken out of the active sets.
SNAP_EVERY = 16
#: Times within this (relative, at least absolute 1e-9 s) count as equal when firing keyframes.
TIME_TOL = 1e-9


def relax(theta, target, tau, dt: float):
    """One exact smoothing step θ ← (1 − γ)θ + γθ̃, γ = 1 − exp(−dt/τ); τ = 0 gives θ̃.

    Works on scalars and arrays (float64)."""
    theta = np.asarray(theta, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    tau = np.asarray(tau, dtype=np.float64)
    # (1 - gamma) = exp(-dt/tau) exactly; this form keeps full precision when gamma is near 1
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        keep = np.where(tau > 0, np.exp(-dt / np.where(tau > 0, tau, 1.0)), 0.0)
    return target + (theta - target) * keep


class TimelineController:
    """Implements engine.control.Controller for a Timeline.

    ``TimelineController(timeline, particles, fields, scene)``; the order of particles and fields
    may also be swapped (they are told apart by type). ``c_max`` overrides the scene's bound
    (``None``: no bound). ``track_contacts`` records the first time each object touches the
    ground and each other object (timeline.checkpoints uses it to place new event keyframes)."""

    def __init__(
        self,
        timeline: Timeline,
        particles: ParticleSet,
        fields: Fields,
        scene: Any,
        *,
        c_max: Any = "scene",
        track_contacts: bool = False,
    ):
        if isinstance(particles, Fields) and isinstance(fields, ParticleSet):
            particles, fields = fields, particles
        self.timeline = timeline
        self.particles = particles
        self.scene = scene
        self.c_max = scene.sim.c_max if c_max == "scene" else c_max
        self.bound = scene.sim.bound  #: shared | clamp (engine.materials.BOUND_MODES)
        self.track_contacts = track_contacts
        n = particles.n
        self.n = n
        self._file = str(timeline.path) if timeline.path is not None else "timeline"
        self._kfs: tuple[Keyframe, ...] = timeline.keyframes
        self.warnings: list[str] = list(timeline.warnings)
        self._masks = [self._mask(k) for k in self._kfs]
        self._triggers = [self._trigger(k) for k in self._kfs]
        big = float("inf")
        self._order = sorted(
            range(len(self._kfs)),
            key=lambda i: (big if self._kfs[i].t is None else self._kfs[i].t, self._kfs[i].specificity, i),
        )
        E, nu, rho = safe_values(fields.E, fields.nu, fields.rho)
        theta = {"E": E.astype(np.float64), "nu": nu.astype(np.float64), "rho": rho.astype(np.float64)}
        self._init: dict[str, Any] = {
            "theta": theta,
            "material": np.asarray(fields.material, dtype=np.int8).copy(),
            "pinned": pinned_mask(particles, scene),
            "gravity": np.asarray(scene.sim.gravity, dtype=np.float64).reshape(3),
        }
        self._zero3 = np.zeros((n, 3), dtype=np.float32)
        self._zero3.setflags(write=False)
        self.step_t: list[float] = []  # start time of every committed step (a log, not state)
        self.step_dt: list[float] = []
        self.reset()

    # ------------------------------------------------------------------ setup
    def _problem(self, k: Keyframe, field: str, msg: str) -> InputError:
        return InputError([Problem(self._file, k.line, f"keyframes[{k.index}].{field}", msg)])

    def _mask(self, k: Keyframe) -> np.ndarray:
        p = self.particles
        if k.target == "*":
            sel = np.ones(p.n, dtype=bool)
        elif "/" in k.target:
            if k.target not in p.part_names:
                raise self._problem(
                    k, "target", f"unknown target '{k.target}'; known parts: {', '.join(p.part_names)}"
                )
            sel = p.part == p.part_names.index(k.target)
        else:
            if k.target not in p.object_names:
                raise self._problem(
                    k, "target", f"unknown target '{k.target}'; known objects: {', '.join(p.object_names)}"
                )
            sel = p.object == p.object_names.index(k.target)
        if k.region == "surface":
            sel = sel & p.surface
        elif k.region == "interior":
            sel = sel & ~p.surface
        idx = np.nonzero(sel)[0]
        if idx.size == 0:
            msg = f"'{k.target}' region {k.region} has no particles"
            self.warnings.append(str(Problem(self._file, k.line, f"keyframes[{k.index}]", msg)))
        return idx

    def _trigger(self, k: Keyframe) -> tuple[np.ndarray, int] | None:
        if k.when is None:
            return None
        p = self.particles
        if k.target == "*":
            objs = np.arange(len(p.object_names))
        else:
            objs = np.array([p.object_names.index(k.target.split("/", 1)[0])])
        if k.when.contact == "ground":
            return objs, -1
        if k.when.contact not in p.object_names:
            raise self._problem(k, "when.contact", f"unknown object '{k.when.contact}'")
        other = p.object_names.index(k.when.contact)
        return objs[objs != other], other

    def reset(self) -> None:
        """Back to the initial state (time 0, nothing fired)."""
        K = len(self._kfs)
        th = self._init["theta"]
        self._theta = {q: th[q].copy() for q in SMOOTHED}
        self._target = {q: th[q].copy() for q in SMOOTHED}
        self._tau = {q: np.zeros(self.n) for q in SMOOTHED}
        self._material = self._init["material"].copy()
        self._pinned = self._init["pinned"].copy()
        self._g = self._init["gravity"].copy()
        self._g_target = self._g.copy()
        self._g_tau = 0.0
        self._fired = np.zeros(K, dtype=bool)
        self._ended = np.zeros(K, dtype=bool)
        self._fire_t = np.full(K, np.nan)
        self._saved_pins: dict[int, np.ndarray] = {}
        self._saved_g: dict[int, tuple[np.ndarray, float]] = {}
        self._impulse = self._zero3
        self._t = 0.0
        self._step_start: float | None = None
        self.first_contact: dict[tuple[int, int], float] = {}
        self.scale_min = 1.0
        self.step_t.clear()
        self.step_dt.clear()
        self._after_change()

    def _after_change(self) -> None:
        """Recompute what depends on the discrete state (relaxing particles, caches)."""
        self._active = {}
        for q in SMOOTHED:
            a = np.nonzero((self._tau[q] > 0) & (self._theta[q] != self._target[q]))[0]
            self._active[q] = a
        self._nonrigid = self._material != RIGID
        self._mat_out = self._material.copy()
        self._pin_out = self._pinned.copy()
        self._accel_key: tuple[int, ...] | None = None
        self._accel = self._zero3
        self._refresh_static()

    def _refresh_static(self) -> None:
        """Caches of what does not move while the active sets stay as they are."""
        n = self.n
        self._full = {q: self._active[q].size > n // 8 for q in SMOOTHED}
        self._inv_tau: dict[str, Any] = {}
        for q in SMOOTHED:
            a = self._active[q]
            if a.size:
                taus = np.unique(self._tau[q][a])
                if taus.size == 1:  # one time constant (the usual case): a scalar factor
                    self._inv_tau[q] = 1.0 / max(float(taus[0]), 1e-300)
                else:
                    tau = self._tau[q] if self._full[q] else self._tau[q][a]
                    self._inv_tau[q] = np.where(tau > 0, 1.0 / np.maximum(tau, 1e-300), 0.0)
        self._out32 = {q: self._theta[q].astype(np.float32) for q in SMOOTHED if not self._active[q].size}
        self._fnu = None
        if "nu" in self._out32:
            self._fnu = stiffness_factor(self._out32["nu"])
        self._rho64 = self._out32["rho"].astype(np.float64) if "rho" in self._out32 else None
        parts = [self._active[q] for q in SMOOTHED if self._active[q].size]
        self._union = np.unique(np.concatenate(parts)) if parts else np.zeros(0, dtype=np.int64)
        self._union_full = self._union.size > n // 8
        still = self._nonrigid.copy()
        still[self._union] = False
        if np.any(still):
            nu32 = self._theta["nu"].astype(np.float32)
            c2 = self._c2(self._theta["E"], nu32, self._theta["rho"].astype(np.float32), still)
            self._c2_static = c2
        else:
            self._c2_static = 0.0
        self._cache: tuple[Any, Control] | None = None
        self._trial: tuple[tuple[float, float], dict] | None = None
        self._commits = 0

    def _c2(self, E, nu32, rho32, where=None, fnu=None) -> float:
        """max c^2 over `where` (engine.materials.wave_speed_sq, float64 math on the float32 nu and
        rho the solver gets)."""
        rho64 = self._rho64 if rho32 is self._out32.get("rho") else None
        if where is not None:
            E, nu32, rho32 = E[where], nu32[where], rho32[where]
            fnu = None if fnu is None else fnu[where]
            rho64 = None if rho64 is None else rho64[where]
        if E.size == 0:
            return 0.0
        return float(np.max(wave_speed_sq(E, nu32, rho32 if rho64 is None else rho64, fnu)))

    # ------------------------------------------------------------------ events
    def _touching(self, trig: tuple[np.ndarray, int], contacts: Any) -> bool:
        objs, other = trig
        if other < 0:
            g = np.asarray(contacts.ground, dtype=bool)
            return bool(np.any(g[objs])) if objs.size else False
        return any(other in contacts.touching[int(o)] for o in objs)

    def _record_contacts(self, t: float, contacts: Any) -> None:
        g = np.asarray(contacts.ground, dtype=bool)
        for og in np.nonzero(g)[0]:
            self.first_contact.setdefault((int(og), -1), t)
        for o, others in enumerate(contacts.touching):
            for j in others:
                self.first_contact.setdefault((o, int(j)), t)

    def _end_time(self, i: int) -> float:
        k = self._kfs[i]
        if k.t_end is not None:
            return k.t_end
        if k.duration is not None:
            return float(self._fire_t[i]) + k.duration
        return float("inf")

    def begin_step(self, t: float, sim: Any = None) -> None:
        """Fire the keyframes due in the step starting at t (timed ones and contact events)."""
        self._step_start = t
        tol = TIME_TOL * max(1.0, abs(t))
        pending = [i for i in self._order if not self._fired[i]]
        contacts = None
        need = self.track_contacts or any(self._kfs[i].when is not None for i in pending)
        if need and sim is not None and hasattr(sim, "contacts"):
            contacts = sim.contacts()
            if self.track_contacts:
                self._record_contacts(t, contacts)
        changed = self._end_intervals(t, tol)
        for i in pending:
            k = self._kfs[i]
            if k.when is None:
                due = k.t <= t + tol  # type: ignore[operator]
            else:
                due = contacts is not None and self._touching(self._triggers[i], contacts)  # type: ignore[arg-type]
            if due:
                self._fire(i, t)
                changed = True
        changed |= self._end_intervals(t, tol)
        if changed:
            impulse = self._impulse
            self._after_change()
            self._impulse = impulse

    def _end_intervals(self, t: float, tol: float) -> bool:
        changed = False
        for i in map(int, np.nonzero(self._fired & ~self._ended)[0]):
            k = self._kfs[i]
            if not k.is_interval or self._end_time(i) > t + tol:
                continue
            self._ended[i] = True
            changed = True
            if i in self._saved_pins:
                self._pinned[self._masks[i]] = self._saved_pins.pop(i)
            if i in self._saved_g:  # back to the gravity before the interval, with this tau
                g, _ = self._saved_g.pop(i)
                self._g_target, self._g_tau = g.copy(), k.tau
                if k.tau == 0:
                    self._g = g.copy()
        return changed

    def _fire(self, i: int, t: float) -> None:
        k = self._kfs[i]
        idx = self._masks[i]
        t0 = k.t if k.t is not None else t
        elapsed = max(0.0, t - t0)
        for q, v in k.sets.items():
            if k.tau > 0 and elapsed > 0:
                # The step that just ended ran the old law past t0: take the value back to t0
                # (inverse of the old exponential), then run the new law from t0 to t.
                th, tg, tau_old = self._theta[q][idx], self._target[q][idx], self._tau[q][idx]
                x = np.where(
                    tau_old > 0, np.minimum(elapsed / np.where(tau_old > 0, tau_old, 1.0), REWIND_MAX), 0.0
                )
                th0 = tg + (th - tg) * np.exp(x)
                self._theta[q][idx] = relax(th0, v, k.tau, elapsed)
            elif k.tau == 0:
                self._theta[q][idx] = v
            self._target[q][idx] = v
            self._tau[q][idx] = k.tau
        if k.material is not None:
            self._material[idx] = MATERIAL_ID[k.material]
        if k.impulse is not None and idx.size:
            imp = np.array(self._impulse, dtype=np.float32)  # a fresh, writable copy
            imp[idx] += np.asarray(k.impulse, dtype=np.float32)
            self._impulse = imp
        if k.gravity is not None:
            if k.is_interval:
                self._saved_g[i] = (self._g_target.copy(), self._g_tau)
            if k.tau > 0 and elapsed > 0 and self._g_tau > 0:
                xg = min(float(elapsed / self._g_tau), REWIND_MAX)
                self._g = self._g_target + (self._g - self._g_target) * math.exp(xg)
            self._g_target = np.asarray(k.gravity, dtype=np.float64)
            self._g_tau = k.tau
            if k.tau == 0:
                self._g = self._g_target.copy()
            elif elapsed > 0:
                self._g = relax(self._g, self._g_target, k.tau, elapsed)
        if k.pinned is not None:
            if k.is_interval:
                self._saved_pins[i] = self._pinned[idx].copy()
            self._pinned[idx] = k.pinned
        self._fired[i] = True
        self._fire_t[i] = t0

    # ------------------------------------------------------------------ per step
    def _advance(self, dt: float) -> dict:
        """The smoothed state after a step of dt (no side effects).

        θ' = θ̃ + (θ − θ̃)·exp(−dt/τ) (the paper's (1 − γ)θ + γθ̃ with γ = 1 − exp(−dt/τ),
        written so that γ near 1 keeps full precision)."""
        out: dict[str, Any] = {}
        for q in SMOOTHED:
            a = self._active[q]
            if a.size == 0 or dt <= 0:
                out[q] = self._theta[q]
                continue
            th, tg = self._theta[q], self._target[q]
            inv = self._inv_tau[q]
            with np.errstate(over="ignore", invalid="ignore"):
                keep = (
                    math.exp(-min(dt * inv, 800.0))
                    if isinstance(inv, float)
                    else np.exp(-np.minimum(dt * inv, 800.0))
                )
            if self._full[q]:  # particles at rest have θ = θ̃, so the formula leaves them alone
                d = th - tg
                d *= keep
                d += tg
                out[q] = d
            else:
                new = th.copy()
                new[a] = tg[a] + (th[a] - tg[a]) * keep
                out[q] = new
        if self._g_tau > 0 and not np.array_equal(self._g, self._g_target):
            out["g"] = relax(self._g, self._g_target, self._g_tau, dt)
        else:
            out["g"] = self._g
        return out

    def static_control(self) -> Control | None:
        """The control of the steps from now on while nothing is smoothed and no impulse is due
        (None otherwise): begin_step then has nothing to do until static_limits() says, and
        commit only logs the step (engine/rollout.py)."""
        if self._moving() or self._impulse is not self._zero3:
            return None
        return self.control(self._t, 0.0)

    def static_limits(self) -> tuple[float, float, tuple[np.ndarray, np.ndarray] | None]:
        """(t_limit, TIME_TOL, watch) of static_control(): the first time a timed keyframe is due
        or a fired interval ends, and, while a contact keyframe is pending or contacts are
        tracked, the contacts a step may start with and leave begin_step nothing to do:
        (allow_pair (O, O), allow_ground (O,)) bool, False for a pending keyframe's trigger and,
        when tracking, for a contact not recorded yet."""
        t_limit = math.inf
        pending_contact = []
        for i, k in enumerate(self._kfs):
            if not self._fired[i]:
                if k.when is not None:
                    pending_contact.append(i)
                elif k.t is not None:
                    t_limit = min(t_limit, float(k.t))
            elif not self._ended[i] and k.is_interval:
                t_limit = min(t_limit, self._end_time(i))
        watch = None
        if self.track_contacts or pending_contact:
            n_obj = len(self.particles.object_names)
            pair = np.ones((n_obj, n_obj), dtype=bool)
            ground = np.ones(n_obj, dtype=bool)
            if self.track_contacts:
                pair[:] = False
                ground[:] = False
                for o, j in self.first_contact:
                    if j < 0:
                        ground[o] = True
                    else:
                        pair[o, j] = True
            for i in pending_contact:
                objs, other = self._triggers[i]  # type: ignore[misc]
                if other < 0:
                    ground[objs] = False
                else:
                    pair[objs, other] = False
                    pair[other, objs] = False
            watch = (pair, ground)
        return t_limit, TIME_TOL, watch

    def commit_steps(self, step_t, step_dt) -> None:
        """commit() of each of these steps, taken with static_control()'s control."""
        if not len(step_t):
            return
        t, dt = float(step_t[-1]), float(step_dt[-1])
        c = self._cache[1] if self._cache is not None and self._cache[0] is None else self.control(t, dt)
        self.scale_min = min(self.scale_min, c.scale)
        self._trial = None
        self._impulse = self._zero3
        self._t = t + dt
        self.step_t.extend(float(x) for x in step_t)
        self.step_dt.extend(float(x) for x in step_dt)

    def control_depends_on_dt(self) -> bool:
        """Whether control(t, dt) depends on dt now (values are being smoothed)."""
        return self._moving()

    def _moving(self) -> bool:
        return any(self._active[q].size for q in SMOOTHED) or not np.array_equal(self._g, self._g_target)

    def _accel_now(self, t: float) -> np.ndarray:
        tol = TIME_TOL * max(1.0, abs(t))
        key = tuple(
            int(i)
            for i in np.nonzero(self._fired & ~self._ended)[0]
            if self._kfs[int(i)].acceleration is not None and self._end_time(int(i)) > t + tol
        )
        if key != self._accel_key:
            acc = np.zeros((self.n, 3), dtype=np.float32)
            for i in key:
                acc[self._masks[i]] += np.asarray(self._kfs[i].acceleration, dtype=np.float32)
            acc.setflags(write=False)
            self._accel_key, self._accel = key, acc
        return self._accel

    def control(self, t: float, dt: float) -> Control:
        """The bounded values for the step from t to t + dt (pure w.r.t. dt)."""
        moving = self._moving()
        key = (t, dt) if moving else None
        accel = self._accel_now(t)
        if self._cache is not None and self._cache[0] == key:
            c = self._cache[1]
            if c.impulse is not self._impulse or c.accel is not accel:
                c = dataclasses.replace(c, impulse=self._impulse, accel=accel)
                self._cache = (key, c)
            return c
        st = self._advance(dt)
        if moving:
            self._trial = ((t, dt), st)
        c = self._make_control(st, accel)
        self._cache = (key, c)
        return c

    def _make_control(self, st: dict, accel: np.ndarray) -> Control:
        E = st["E"]
        nu = self._out32["nu"] if "nu" in self._out32 else st["nu"].astype(np.float32)
        rho = self._out32["rho"] if "rho" in self._out32 else st["rho"].astype(np.float32)
        if self.c_max is None:
            Eout, s = E.astype(np.float32), 1.0
        elif self.bound == "clamp":  # each particle scaled only as far as its own wave speed needs
            Eout, s = bounded_E(E, nu, rho, self._mat_out, self.c_max, "clamp", self._fnu)
        else:
            if self._union.size == 0:
                c2 = self._c2_static
            elif self._union_full:
                c2 = self._c2(E, nu, rho, self._nonrigid, self._fnu)
            else:
                u = self._union[self._nonrigid[self._union]]
                c2 = max(self._c2_static, self._c2(E, nu, rho, u, self._fnu))
            s = float(scale_for(c2, self.c_max))
            Eout = (E * s).astype(np.float32) if s != 1.0 else E.astype(np.float32)
        return Control(
            E=Eout,
            nu=nu,
            rho=rho,
            material=self._mat_out,
            gravity=np.array(st["g"], dtype=np.float64),
            accel=accel,
            impulse=self._impulse,
            pinned=self._pin_out,
            scale=s,
        )

    def commit(self, t: float, dt: float) -> None:
        """Accept the step from t to t + dt: the smoothed state advances by dt."""
        if self._cache is not None and self._cache[0] in (None, (t, dt)):
            self.scale_min = min(self.scale_min, self._cache[1].scale)
        else:
            self.scale_min = min(self.scale_min, self.control(t, dt).scale)
        if self._moving():
            if self._trial is not None and self._trial[0] == (t, dt):
                st = self._trial[1]
            else:
                st = self._advance(dt)
            self._commits += 1
            check = self._commits % SNAP_EVERY == 0
            shrunk = False
            for q in SMOOTHED:
                self._theta[q] = st[q]
                a = self._active[q]
                if a.size and check:
                    th, tg = self._theta[q][a], self._target[q][a]
                    done = np.abs(th - tg) <= SNAP_RTOL * np.abs(tg) + (1e-15 if q == "nu" else 0.0)
                    if np.any(done):
                        self._theta[q][a[done]] = tg[done]
                        self._active[q] = a[~done]
                        shrunk = True
            self._g = np.array(st["g"], dtype=np.float64)
            if self._g_tau > 0 and np.allclose(self._g, self._g_target, rtol=SNAP_RTOL, atol=1e-15):
                self._g = self._g_target.copy()
            self._cache = None
            self._trial = None
            if shrunk:
                self._refresh_static()
        self._trial = None
        self._impulse = self._zero3
        self._t = t + dt
        self.step_t.append(float(t))
        self.step_dt.append(float(dt))

    # ------------------------------------------------------------------ inspection
    @property
    def t(self) -> float:
        """Time of the committed state, s."""
        return self._t

    def current(self) -> Control:
        """The bounded values of the committed state (what the last step used), without
        advancing; before the first step: the initial fields, bounded."""
        st = {q: self._theta[q] for q in SMOOTHED}
        st["g"] = self._g
        return self._make_control(st, self._accel_now(self._t))

    def smoothed(self) -> dict[str, np.ndarray]:
        """The smoothed, unbounded E, nu, rho (N,) float64 of the committed state (copies)."""
        return {q: self._theta[q].copy() for q in SMOOTHED}

    def targets(self) -> dict[str, np.ndarray]:
        return {q: self._target[q].copy() for q in SMOOTHED}

    def next_time(self, t: float) -> float:
        """The next time after t at which a timed keyframe fires or an interval ends (inf: none).
        A rollout may shorten a step to land on it."""
        tol = TIME_TOL * max(1.0, abs(t))
        out = float("inf")
        for i, k in enumerate(self._kfs):
            if not self._fired[i] and k.t is not None and k.t > t + tol:
                out = min(out, k.t)
            if self._fired[i] and not self._ended[i] and k.is_interval:
                e = self._end_time(i)
                if e > t + tol:
                    out = min(out, e)
        return out

    @property
    def events(self) -> list[dict]:
        """Keyframes fired so far (report.json "events"): see fired()."""
        return self.fired()

    def fired(self) -> list[dict]:
        """Keyframes fired so far: [{"index", "line", "t"}] in firing order (for report.json)."""
        idx = [i for i in range(len(self._kfs)) if self._fired[i]]
        idx.sort(key=lambda i: (self._fire_t[i], i))
        return [{"index": i, "line": self._kfs[i].line, "t": float(self._fire_t[i])} for i in idx]

    # ------------------------------------------------------------------ state
    def get_state(self) -> dict:
        """Everything that evolves (copies), for checkpoints and scrubbing."""
        return {
            "t": self._t,
            "theta": {q: self._theta[q].copy() for q in SMOOTHED},
            "target": {q: self._target[q].copy() for q in SMOOTHED},
            "tau": {q: self._tau[q].copy() for q in SMOOTHED},
            "material": self._material.copy(),
            "pinned": self._pinned.copy(),
            "g": self._g.copy(),
            "g_target": self._g_target.copy(),
            "g_tau": self._g_tau,
            "fired": self._fired.copy(),
            "ended": self._ended.copy(),
            "fire_t": self._fire_t.copy(),
            "saved_pins": {i: v.copy() for i, v in self._saved_pins.items()},
            "saved_g": {i: (g.copy(), tau) for i, (g, tau) in self._saved_g.items()},
            "first_contact": dict(self.first_contact),
            "scale_min": self.scale_min,
            "n_keyframes": len(self._kfs),
        }

    def set_state(self, state: dict) -> None:
        if state.get("n_keyframes", len(self._kfs)) != len(self._kfs):
            raise ValueError("state belongs to a timeline with a different number of keyframes")
        self._t = float(state["t"])
        self._theta = {q: np.array(state["theta"][q], dtype=np.float64) for q in SMOOTHED}
        self._target = {q: np.array(state["target"][q], dtype=np.float64) for q in SMOOTHED}
        self._tau = {q: np.array(state["tau"][q], dtype=np.float64) for q in SMOOTHED}
        self._material = np.array(state["material"], dtype=np.int8)
        self._pinned = np.array(state["pinned"], dtype=bool)
        self._g = np.array(state["g"], dtype=np.float64)
        self._g_target = np.array(state["g_target"], dtype=np.float64)
        self._g_tau = float(state["g_tau"])
        self._fired = np.array(state["fired"], dtype=bool)
        self._ended = np.array(state["ended"], dtype=bool)
        self._fire_t = np.array(state["fire_t"], dtype=np.float64)
        self._saved_pins = {int(i): np.array(v) for i, v in state["saved_pins"].items()}
        self._saved_g = {int(i): (np.array(g), float(tau)) for i, (g, tau) in state["saved_g"].items()}
        self.first_contact = dict(state["first_contact"])
        self.scale_min = float(state["scale_min"])
        self._impulse = self._zero3
        keep = [j for j, ts in enumerate(self.step_t) if ts < self._t - TIME_TOL * max(1.0, self._t)]
        self.step_t[:] = [self.step_t[j] for j in keep]
        self.step_dt[:] = [self.step_dt[j] for j in keep]
        self._after_change()


def make_controller(timeline: Timeline | None, particles: ParticleSet, fields: Fields, scene: Any, **kw: Any):
    """A TimelineController, or engine.control.StaticController without a timeline."""
    if timeline is None:
        from engine.control import StaticController

        return StaticController(particles, fields, scene)
    return TimelineController(timeline, particles, fields, scene, **kw)


def wave_speed_sq_max(control: Control) -> float:
    """max_j c_j² of a Control's effective values over the non-rigid particles (m²/s²)."""
    return max_wave_speed_sq(control.E, control.nu, control.rho, control.material)


__all__ = ["TimelineController", "make_controller", "relax", "wave_speed_sq_max"]
