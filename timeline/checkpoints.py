"""Frame-boundary checkpoints and re-simulation after an edit.

``run_with_checkpoints`` runs a rollout that keeps (simulation state, controller state) at every
frame boundary in a ``CheckpointStore``. After the user changes the timeline,
``resimulate_from(store, sim, new_timeline, ...)`` finds the earliest time at which the new
timeline can act differently from the old one (``change_time``), restores the last checkpoint at
or before it and simulates only from there; the frames before it are kept.

Why this is exact: the trajectory up to the first differing keyframe is the same under both
timelines, and the controller's state at a checkpoint depends only on which keyframes fired at
which step starts (the smoothing law is exact for any split of time). So the new controller's
state at the checkpoint is rebuilt by replaying the new timeline over the old run's step starts,
with contact events taken from the first contacts the old run recorded — no physics is re-run.

Numpy only; the simulation and the rollout are passed in (or imported lazily from engine).
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .schedule import TIME_TOL, TimelineController
from .schema import Keyframe, Timeline


@dataclass
class Checkpoint:
    """The state at a frame boundary (after the frame's last step, before the next one)."""

    frame: int
    t: float  #: s
    sim_state: Any  #: the simulation's get_state() (engine.mpm.MPMState, or a dict)
    controller_state: dict
    prev_dt: float | None = None  #: s, the rollout's last dt before the boundary (resume exactly)
    trial_cap: float | None = None  #: s, the rollout's trial bound for the next step (Snapshot)

    def start_state(self, controller_state: dict | None = None) -> Any:
        """The rollout's start_state for this checkpoint (engine.rollout.Snapshot), with another
        controller state when given."""
        from engine.rollout import Snapshot

        cs = self.controller_state if controller_state is None else controller_state
        return Snapshot(self.frame, self.sim_state, cs, self.prev_dt, self.trial_cap)


@dataclass
class CheckpointStore:
    """Checkpoints of one rollout, its per-frame result, and what the re-simulation needs."""

    timeline: Timeline
    result: Any  #: engine.rollout.RolloutResult of the whole run (frames merged after edits)
    checkpoints: list[Checkpoint] = field(default_factory=list)
    first_contact: dict = field(default_factory=dict)  #: (object, other or -1) -> first time, s
    step_t: list[float] = field(default_factory=list)  #: start time of every step taken
    object_names: list[str] = field(default_factory=list)
    last_start_frame: int = 0  #: the frame the last (re-)simulation started from
    every: int = 1  #: checkpoints at every k-th frame boundary (and at frame 0)

    def before(self, t: float) -> Checkpoint | None:
        """The last checkpoint at or before t (None when there is none)."""
        tol = TIME_TOL * max(1.0, abs(t))
        best = None
        for c in self.checkpoints:
            if c.t <= t + tol and (best is None or c.t > best.t):
                best = c
        return best

    @property
    def frames(self) -> list[int]:
        return [c.frame for c in self.checkpoints]

    def nbytes(self) -> int:
        """Memory held by the checkpoints' arrays (bytes)."""

        return sum(state_nbytes(c.sim_state) + state_nbytes(c.controller_state) for c in self.checkpoints)


def _trigger_time(k: Keyframe, first_contact: dict, object_names: list[str]) -> float:
    """When the old run first met the contact of an event keyframe (inf: never)."""
    assert k.when is not None
    if k.target == "*":
        objs = list(range(len(object_names)))
    else:
        name = k.target.split("/", 1)[0]
        objs = [object_names.index(name)] if name in object_names else []
    other = (
        -1
        if k.when.contact == "ground"
        else (object_names.index(k.when.contact) if k.when.contact in object_names else None)
    )
    if other is None:
        return float("inf")
    times = [first_contact[(o, other)] for o in objs if o != other and (o, other) in first_contact]
    return min(times) if times else float("inf")


def keyframe_start(k: Keyframe, first_contact: dict, object_names: list[str]) -> float:
    """The earliest time a keyframe acts in the old run's trajectory."""
    if k.t is not None:
        return float(k.t)
    return _trigger_time(k, first_contact, object_names)


def change_time(
    old: Timeline, new: Timeline, first_contact: dict | None = None, object_names: list[str] | None = None
) -> float:
    """The earliest time at which ``new`` can act differently from ``old`` (inf: same effect).

    Keyframes are compared by content (file order does not matter). An event keyframe that is
    new, removed or changed counts from the first time the old run met its contact (needs the
    first contacts recorded by a controller with ``track_contacts=True``; without them: 0)."""
    a = Counter(k.content_key() for k in old.keyframes)
    b = Counter(k.content_key() for k in new.keyframes)
    diff_keys = (a - b) + (b - a)
    if not diff_keys:
        return float("inf")
    out = float("inf")
    for k in (*old.keyframes, *new.keyframes):
        if k.content_key() not in diff_keys:
            continue
        if k.when is not None and (first_contact is None or object_names is None):
            return 0.0
        out = min(out, keyframe_start(k, first_contact or {}, object_names or []))
    return out


class _ReplayContacts:
    """Contacts as the old run saw them: touching from the first contact on."""

    def __init__(self, first_contact: dict, n_obj: int):
        self.first_contact = first_contact
        self.n_obj = n_obj
        self.t = 0.0

    def contacts(self):
        from engine.control import ContactInfo

        ground = np.zeros(self.n_obj, dtype=bool)
        touching: list[set[int]] = [set() for _ in range(self.n_obj)]
        tol = TIME_TOL * max(1.0, abs(self.t))
        for (o, other), t0 in self.first_contact.items():
            if t0 <= self.t + tol:
                if other < 0:
                    ground[o] = True
                else:
                    touching[o].add(other)
        return ContactInfo(ground=ground, touching=touching)


def replay_controller(
    ctrl: TimelineController, t_stop: float, step_t: list[float], first_contact: dict
) -> TimelineController:
    """Bring a fresh controller to time t_stop as if it had run the old run's steps.

    Steps between the step starts where a keyframe may fire or an interval end are merged into
    one (the smoothing law is exact for any split), so the replay costs O(keyframes), not
    O(steps)."""
    tol = TIME_TOL * max(1.0, abs(t_stop))
    starts = np.asarray([s for s in step_t if s < t_stop - tol], dtype=np.float64)
    if starts.size == 0:
        ctrl.first_contact = {k: v for k, v in first_contact.items() if v <= t_stop + tol}
        return ctrl
    cands = {0.0}
    for k in ctrl.timeline.keyframes:
        ts = []
        if k.t is not None:
            ts.append(k.t)
            if k.t_end is not None:
                ts.append(k.t_end)
        else:
            t0 = _trigger_time(k, first_contact, ctrl.particles.object_names)
            ts.append(t0)
            if k.duration is not None:
                ts.append(t0 + k.duration)
        for c in ts:
            j = int(np.searchsorted(starts, c - TIME_TOL * max(1.0, abs(c))))
            if j < starts.size:
                cands.add(float(starts[j]))
    bounds = sorted(c for c in cands if c < t_stop - tol) + [t_stop]
    fake = _ReplayContacts(first_contact, len(ctrl.particles.object_names))
    ctrl.reset()
    track = ctrl.track_contacts
    ctrl.track_contacts = False
    for b0, b1 in zip(bounds[:-1], bounds[1:], strict=True):
        fake.t = b0
        ctrl.begin_step(b0, fake)
        ctrl.control(b0, b1 - b0)
        ctrl.commit(b0, b1 - b0)
    ctrl.track_contacts = track
    ctrl._t = t_stop  # the last bound is t_stop exactly
    ctrl.first_contact = {k: v for k, v in first_contact.items() if v <= t_stop + tol}
    ctrl.step_t[:] = [float(s) for s in starts]
    ctrl.step_dt[:] = list(np.diff(np.append(starts, t_stop)))
    return ctrl


def checkpoint_stride(state_bytes: int, n_frames: int, budget_bytes: float) -> int:
    """The smallest k such that checkpoints at frames 0, k, 2k, ... (ceil(n_frames / k) of them)
    fit the memory budget; at least one (frame 0) is always kept."""
    if state_bytes <= 0 or n_frames <= 0:
        return 1
    fit = max(1, math.floor(float(budget_bytes) / state_bytes))
    return max(1, math.ceil(n_frames / fit))


def state_nbytes(state: Any) -> int:
    """Bytes held by the arrays of a state (a dict, a dataclass such as engine.MPMState; nested
    dicts, lists and tuples included)."""
    if isinstance(state, np.ndarray):
        return int(state.nbytes)
    if dataclasses.is_dataclass(state) and not isinstance(state, type):
        return sum(state_nbytes(getattr(state, f.name)) for f in dataclasses.fields(state))
    if isinstance(state, dict):
        return sum(state_nbytes(x) for x in state.values())
    if isinstance(state, tuple | list):
        return sum(state_nbytes(x) for x in state)
    return 0


def _store_from(
    result: Any, ctrl: TimelineController, timeline: Timeline, fps: float, every: int = 1
) -> CheckpointStore:
    cks = [
        Checkpoint(
            int(r[0]),
            float(r[0]) / float(fps),
            r[1],
            r[2],
            getattr(r, "prev_dt", None),
            getattr(r, "trial_cap", None),
        )
        for r in getattr(result, "checkpoints", [])
    ]
    return CheckpointStore(
        timeline=timeline,
        result=result,
        checkpoints=cks,
        first_contact=dict(ctrl.first_contact),
        step_t=list(ctrl.step_t),
        object_names=list(ctrl.particles.object_names),
        last_start_frame=int(getattr(result, "start_frame", 0)),
        every=max(1, int(every)),
    )


def _default_rollout() -> Callable:
    from engine.rollout import rollout

    return rollout


def run_with_checkpoints(
    sim: Any,
    timeline: Timeline,
    particles: Any,
    fields: Any,
    scene: Any,
    *,
    rollout_fn: Callable | None = None,
    progress: Callable[[int, int], None] | None = None,
    every: int = 1,
    budget_bytes: float | None = None,
) -> tuple[Any, CheckpointStore]:
    """A whole rollout that keeps a checkpoint at frame 0 and every ``every``-th frame (every frame
    by default). With ``budget_bytes`` the stride is the smallest that keeps all checkpoints
    (simulation and controller state) within it. Returns (result, store)."""
    run = rollout_fn if rollout_fn is not None else _default_rollout()
    ctrl = TimelineController(timeline, particles, fields, scene, track_contacts=True)
    every = max(1, int(every))
    if budget_bytes is not None:
        n_frames = int(round(scene.sim.duration * scene.sim.fps)) + 1
        per = state_nbytes(sim.get_state()) + state_nbytes(ctrl.get_state())
        every = max(every, checkpoint_stride(per, n_frames, budget_bytes))
    res = run(sim, ctrl, scene.sim.duration, scene.sim.fps, progress=progress, checkpoint_every_frame=every)
    return res, _store_from(res, ctrl, timeline, scene.sim.fps, every)


def _merge(old: Any, new: Any, frame: int) -> Any:
    """Frames 0..frame from the old result (frame itself included: its fields are those at the
    frame's time), frames after it from the new one (which starts at ``frame``)."""
    import dataclasses

    k = frame - int(getattr(old, "start_frame", 0)) + 1
    out = {}
    for name in ("times", "positions", "material", "E", "nu", "rho"):
        a, b = getattr(old, name), getattr(new, name)
        out[name] = np.concatenate([a[:k], b[1:]], axis=0)
    stats = dict(new.stats)
    stats["resimulated_from_frame"] = frame
    stats["scale_min"] = min(float(old.stats.get("scale_min", 1.0)), float(new.stats.get("scale_min", 1.0)))
    cks = [c for c in old.checkpoints if int(c[0]) <= frame] + [
        c for c in new.checkpoints if int(c[0]) > frame
    ]
    return dataclasses.replace(
        new, **out, stats=stats, checkpoints=cks, start_frame=int(getattr(old, "start_frame", 0))
    )


def resimulate_from(
    store: CheckpointStore,
    sim: Any,
    new_timeline: Timeline,
    particles: Any,
    fields: Any,
    scene: Any,
    *,
    rollout_fn: Callable | None = None,
    progress: Callable[[int, int], None] | None = None,
    every: int | None = None,
) -> tuple[Any, CheckpointStore, int]:
    """Re-simulate after an edit from the last checkpoint before the first change.

    Returns (merged result over all frames, the updated store, the frame simulation restarted
    from; -1 when nothing changed and the stored result is returned as it is)."""
    run = rollout_fn if rollout_fn is not None else _default_rollout()
    every = max(1, int(store.every if every is None else every))
    t_change = change_time(store.timeline, new_timeline, store.first_contact, store.object_names)
    if t_change == float("inf"):
        store.timeline = new_timeline
        return store.result, store, -1
    if not store.checkpoints:
        raise ValueError("the store has no checkpoints: run the rollout with run_with_checkpoints()")
    ck = store.before(t_change)
    ctrl = TimelineController(new_timeline, particles, fields, scene, track_contacts=True)
    if ck is None or ck.frame == 0:
        # from the start: restore the initial state when the store has it
        first = store.before(0.0)
        start = None if first is None else first.start_state(ctrl.get_state())
        res = run(
            sim,
            ctrl,
            scene.sim.duration,
            scene.sim.fps,
            progress=progress,
            checkpoint_every_frame=every,
            start_state=start,
        )
        new_store = _store_from(res, ctrl, new_timeline, scene.sim.fps, every)
        return res, new_store, 0
    replay_controller(ctrl, ck.t, store.step_t, store.first_contact)
    res = run(
        sim,
        ctrl,
        scene.sim.duration,
        scene.sim.fps,
        progress=progress,
        checkpoint_every_frame=every,
        start_state=ck.start_state(ctrl.get_state()),
    )
    merged = _merge(store.result, res, ck.frame)
    new_store = _store_from(merged, ctrl, new_timeline, scene.sim.fps, every)
    new_store.last_start_frame = ck.frame
    return merged, new_store, ck.frame
