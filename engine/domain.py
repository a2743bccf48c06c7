"""The simulation box: one home for fitting it, sizing its cells, and finding who reached its walls.

numpy only (no taichi, no trimesh): the fill (engine.particles), both solvers (engine.mpm.sim,
engine.rigid) and the report builder use these functions, so the rule lives once.

Fitting: each object's box is swept along where it can go within the duration (its initial
velocity, gravity and the fall to the ground, a timeline's impulses and accelerations), and the
union of the swept boxes is padded by PAD_SIDE of the objects' largest extent sideways and
PAD_TOP above, starting at the ground (z = min(0, lowest point)) when there is one. A scene whose
objects stay where they are gets the same box as before the sweep existed. An explicit
``sim.domain`` always wins.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Padding of the fitted box, fractions of the objects' largest extent.
PAD_SIDE = 0.35
PAD_TOP = 0.25
#: Smallest extent used for the padding, m (a point-like scene still gets a box).
MIN_SIZE = 1e-3
#: Steps of the point-mass sweep over the duration.
SWEEP_STEPS = 400
#: Share of the object's friction used to slow a sliding sweep on the ground: less than the full
#: coefficient, since rolling and bouncing objects travel further than sliding ones.
SWEEP_FRICTION_SHARE = 0.5
#: Particles closer than this many spacings to a wall count as touching it.
WALL_TOUCH_SPACINGS = 1.0
#: Cells along one side of the grid at most when the cell size comes from the objects.
MAX_AUTO_CELLS_SIDE = 512
#: Cells in the whole grid at most when the cell size comes from the objects.
MAX_AUTO_CELLS = 256**3


def padded_box(lo: np.ndarray, hi: np.ndarray, ground: bool, size: float | None = None) -> np.ndarray:
    """(2, 3) box around [lo, hi]: PAD_SIDE * size on every side, PAD_TOP * size above, and from
    z = min(0, lo_z) with a ground. size: the extent the padding is measured in (default: the
    largest side of [lo, hi])."""
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    if size is None:
        size = float(np.max(hi - lo))
    size = max(float(size), MIN_SIZE)
    out_lo = lo - PAD_SIDE * size
    out_hi = hi + PAD_SIDE * size
    out_hi[2] = hi[2] + PAD_TOP * size
    if ground:
        out_lo[2] = min(0.0, float(lo[2]))
    return np.stack([out_lo, out_hi])


@dataclass
class Motion:
    """What moves one object: initial velocity, kicks and pushes (from the timeline), friction."""

    velocity: np.ndarray  #: (3,) m/s
    friction: float = 0.5
    pinned: bool = False  #: held fixed the whole time
    impulses: tuple[tuple[float, np.ndarray], ...] = ()  #: (t, dv m/s)
    accelerations: tuple[tuple[float, float, np.ndarray], ...] = ()  #: (t0, t1, a m/s^2)


def _targets(target: str, name: str) -> bool:
    return target == "*" or target == name or target.startswith(name + "/")


def scene_motions(scene: Any, timeline: Any = None) -> tuple[list[Motion], list[tuple[float, np.ndarray]]]:
    """Per-object Motion from a Scene (and an optional timeline.schema.Timeline, read duck-typed so
    the engine never imports the timeline package), plus the gravity changes [(t, g)].

    Keyframes fired by an event (`when:`) are taken as firing at t = 0 (the earliest they can)."""
    kfs = list(getattr(timeline, "keyframes", ()) or ())
    duration = float(scene.sim.duration)
    gravity: list[tuple[float, np.ndarray]] = []
    for k in kfs:
        if getattr(k, "gravity", None) is not None:
            gravity.append((float(k.t) if k.t is not None else 0.0, np.asarray(k.gravity, np.float64)))
    gravity.sort(key=lambda p: p[0])
    out = []
    for obj in scene.objects:
        imp, acc = [], []
        released = False
        for k in kfs:
            if not _targets(str(getattr(k, "target", "*")), obj.name):
                continue
            t0 = float(k.t) if getattr(k, "t", None) is not None else 0.0
            if getattr(k, "impulse", None) is not None:
                imp.append((t0, np.asarray(k.impulse, np.float64)))
            if getattr(k, "acceleration", None) is not None:
                t1 = getattr(k, "t_end", None)
                if t1 is None and getattr(k, "duration", None) is not None:
                    t1 = t0 + float(k.duration)
                acc.append(
                    (t0, float(t1) if t1 is not None else duration, np.asarray(k.acceleration, np.float64))
                )
            if getattr(k, "pinned", None) is False:
                released = True
        pinned = obj.pinned is True and not released and not imp and not acc
        out.append(
            Motion(
                velocity=np.asarray(obj.velocity, np.float64),
                friction=float(obj.friction),
                pinned=pinned,
                impulses=tuple(imp),
                accelerations=tuple(acc),
            )
        )
    return out, gravity


def sweep_box(
    lo: np.ndarray,
    hi: np.ndarray,
    motion: Motion,
    gravity: Sequence[float],
    duration: float,
    ground: bool,
    gravity_changes: Sequence[tuple[float, np.ndarray]] = (),
    steps: int = SWEEP_STEPS,
) -> np.ndarray:
    """(2, 3) box that [lo, hi] covers moving as a point mass for `duration` s: gravity (and its
    changes), the motion's velocity, impulses and accelerations; with a ground, the box stops at
    z = min(0, lo_z), loses its downward speed and slides, slowed by SWEEP_FRICTION_SHARE of its
    friction coefficient."""
    lo = np.asarray(lo, np.float64)
    hi = np.asarray(hi, np.float64)
    if motion.pinned or duration <= 0:
        return np.stack([lo, hi])
    floor = min(0.0, float(lo[2]))
    dt = duration / steps
    d = np.zeros(3)
    v = motion.velocity.astype(np.float64).copy()
    dmin, dmax = d.copy(), d.copy()
    fired = [False] * len(motion.impulses)
    g_now = np.asarray(gravity, np.float64)
    for s in range(steps):
        t = s * dt
        for gt, g in gravity_changes:
            if gt <= t:
                g_now = g
        for i, (ti, dv) in enumerate(motion.impulses):
            if not fired[i] and ti <= t + 0.5 * dt:
                v = v + dv
                fired[i] = True
        a = g_now.copy()
        for t0, t1, ai in motion.accelerations:
            if t0 <= t < t1:
                a = a + ai
        v = v + a * dt
        on_ground = False
        if ground and lo[2] + d[2] + v[2] * dt <= floor and v[2] <= 0:
            d[2] = floor - lo[2]
            v[2] = 0.0
            on_ground = True
        d = d + v * dt
        if on_ground and a[2] < 0 and motion.friction > 0:
            vh = np.hypot(v[0], v[1])
            dec = SWEEP_FRICTION_SHARE * motion.friction * (-a[2]) * dt
            if vh > 0:
                v[:2] *= max(0.0, vh - dec) / vh
        dmin = np.minimum(dmin, d)
        dmax = np.maximum(dmax, d)
    return np.stack([lo + dmin, hi + dmax])


def fit_domain(
    bounds: np.ndarray,
    ground: bool,
    swept: np.ndarray | None = None,
) -> np.ndarray:
    """(2, 3) fitted box. bounds: (O, 2, 3) each object's [lo, hi] at t = 0 (or (2, 3) for all);
    swept: (O, 2, 3) where each can go (sweep_box), None: where they are. The padding is measured
    in the objects' largest extent at rest, so a thrown object widens the box by its path only."""
    b = np.asarray(bounds, np.float64).reshape(-1, 2, 3)
    lo, hi = b[:, 0].min(axis=0), b[:, 1].max(axis=0)
    size = float(np.max(hi - lo))
    if swept is not None:
        sw = np.asarray(swept, np.float64).reshape(-1, 2, 3)
        lo = np.minimum(lo, sw[:, 0].min(axis=0))
        hi = np.maximum(hi, sw[:, 1].max(axis=0))
    return padded_box(lo, hi, ground, size=size)


def scene_domain(
    scene: Any,
    bounds: np.ndarray,
    timeline: Any = None,
) -> np.ndarray:
    """(2, 3) simulation box of a scene: `sim.domain` when given, else fit_domain around each
    object's bounds ((O, 2, 3), in scene.objects order) swept by its motion."""
    if scene.sim.domain is not None:
        return np.array(scene.sim.domain, dtype=np.float64)
    b = np.asarray(bounds, np.float64).reshape(-1, 2, 3)
    motions, gchanges = scene_motions(scene, timeline)
    swept = None
    if len(motions) == len(b):
        swept = np.stack(
            [
                sweep_box(
                    bb[0],
                    bb[1],
                    m,
                    scene.sim.gravity,
                    float(scene.sim.duration),
                    bool(scene.sim.ground),
                    gchanges,
                )
                for bb, m in zip(b, motions, strict=True)
            ]
        )
    return fit_domain(b, bool(scene.sim.ground), swept)


def particle_bounds(x: np.ndarray, obj: np.ndarray | None, n_obj: int, spacing: float) -> np.ndarray:
    """(O, 2, 3) each object's particle bounds widened by spacing / 2 (objects with no particles
    take the bounds of all)."""
    x = np.asarray(x, np.float64)
    allb = np.stack([x.min(axis=0) - 0.5 * spacing, x.max(axis=0) + 0.5 * spacing])
    if obj is None or n_obj <= 1:
        return allb[None]
    out = np.repeat(allb[None], n_obj, axis=0)
    obj = np.asarray(obj)
    for i in range(n_obj):
        sel = obj == i
        if sel.any():
            out[i, 0] = x[sel].min(axis=0) - 0.5 * spacing
            out[i, 1] = x[sel].max(axis=0) + 0.5 * spacing
    return out


def solver_domain(
    x: np.ndarray,
    spacing: float,
    scene: Any,
    domain: np.ndarray | None = None,
) -> np.ndarray:
    """(2, 3) box a solver uses: `sim.domain`, else the one the particles were filled for
    (ParticleSet.domain), else fitted around the particles (+- spacing/2) as they lie."""
    if scene.sim.domain is not None:
        return np.array(scene.sim.domain, dtype=np.float64)
    if domain is not None:
        return np.asarray(domain, dtype=np.float64).reshape(2, 3).copy()
    return fit_domain(particle_bounds(x, None, 1, spacing), bool(scene.sim.ground))


def grid_spacing(domain: np.ndarray, grid: int) -> float:
    """Cell size dx: the longest side of the domain over `grid` cells."""
    d = np.asarray(domain, np.float64)
    return float(np.max(d[1] - d[0]) / grid)


def spacing_from_objects(sim: Any) -> bool:
    """True when the particle spacing (and the cell size) follow the objects, not sim.grid."""
    return bool(getattr(sim, "spacing", None)) or bool(getattr(sim, "fit_spacing", False))


def cell_size(domain: np.ndarray, spacing: float, sim: Any, x: np.ndarray | None = None) -> float:
    """The MPM cell size dx: spacing * particles_per_cell when the spacing comes from the objects or
    from `sim.spacing`; else the longest side over `sim.grid` of `sim.domain`, or, when the box is
    fitted and the particles x are given, of the box fitted around them at rest (so a domain that
    grows along the objects' motion gets more cells, not coarser ones); else of `domain`."""
    if spacing_from_objects(sim):
        return float(spacing) * int(sim.particles_per_cell)
    if getattr(sim, "domain", None) is None and x is not None and len(x):
        rest = fit_domain(particle_bounds(x, None, 1, spacing), bool(sim.ground))
        return grid_spacing(rest, int(sim.grid))
    return grid_spacing(domain, int(sim.grid))


def snap_to_cells(box: np.ndarray, core: np.ndarray, dx: float) -> np.ndarray:
    """`box` (which contains `core`) grown to whole cells of dx beyond `core`, so a grid on it
    has nodes where a grid on `core` has them (a domain widened for the motion changes nothing
    where the objects were)."""
    box = np.asarray(box, np.float64)
    core = np.asarray(core, np.float64)
    k_lo = np.ceil(np.maximum(core[0] - box[0], 0.0) / dx - 1e-9)
    k_hi = np.ceil(np.maximum(box[1] - core[1], 0.0) / dx - 1e-9)
    return np.stack([core[0] - k_lo * dx, core[1] + k_hi * dx])


def limit_domain(box: np.ndarray, core: np.ndarray, dx: float) -> np.ndarray:
    """`box` cut (towards `core`, the box at rest, which it contains) so that a grid of cell size dx
    on it has at most MAX_AUTO_CELLS_SIDE cells a side and about MAX_AUTO_CELLS in all."""
    box = np.asarray(box, np.float64).copy()
    core = np.asarray(core, np.float64)
    dx = float(dx)
    for _ in range(60):
        ext = box[1] - box[0]
        side_ok = np.all(ext <= MAX_AUTO_CELLS_SIDE * dx * (1 + 1e-9))
        total_ok = float(np.prod(np.maximum(ext / dx, 1.0))) <= MAX_AUTO_CELLS
        if side_ok and total_ok:
            break
        # shrink the part outside the core by 10 % (the longest sides first when one is too long)
        grow_lo, grow_hi = core[0] - box[0], box[1] - core[1]
        too_long = ext > MAX_AUTO_CELLS_SIDE * dx
        axes = too_long if too_long.any() else np.ones(3, bool)
        if not np.any((grow_lo + grow_hi)[axes] > 1e-12):
            break
        box[0, axes] = core[0, axes] - 0.9 * grow_lo[axes]
        box[1, axes] = core[1, axes] + 0.9 * grow_hi[axes]
    return box


def min_cell_size(domain: np.ndarray) -> float:
    """The smallest cell size that keeps a grid on `domain` within MAX_AUTO_CELLS_SIDE per side and
    MAX_AUTO_CELLS in all."""
    ext = np.maximum(np.asarray(domain[1], np.float64) - np.asarray(domain[0], np.float64), 1e-9)
    return float(max(np.max(ext) / MAX_AUTO_CELLS_SIDE, (np.prod(ext) / MAX_AUTO_CELLS) ** (1.0 / 3.0)))


def wall_contacts(
    positions: np.ndarray,
    times: Sequence[float],
    domain: np.ndarray | None,
    obj: np.ndarray,
    object_names: Iterable[str],
    spacing: float,
    ground: bool = True,
) -> dict | None:
    """Who reached a wall of the box: None when no particle came within WALL_TOUCH_SPACINGS * spacing
    of a side, top or (without a ground at z = 0) bottom face; else {"t": first time in s,
    "frame": its frame, "share": fraction of particles that touched a wall in any frame,
    "objects": their object names, "walls": which faces ("x-", "x+", ... "z+")}.

    positions: (F, N, 3) frames; domain: (2, 3) box (None: no walls, None returned)."""
    if domain is None:
        return None
    pos = np.asarray(positions)
    if pos.ndim != 3 or pos.shape[0] == 0 or pos.shape[1] == 0:
        return None
    dom = np.asarray(domain, np.float64)
    tol = WALL_TOUCH_SPACINGS * float(spacing)
    lo = (dom[0] + tol).astype(np.float32)
    hi = (dom[1] - tol).astype(np.float32)
    touched = np.zeros(pos.shape[1], dtype=bool)
    faces: set[str] = set()
    first: int | None = None
    ground_floor = ground and float(dom[0, 2]) <= 1e-9  # the ground at z = 0 is the floor
    for f in range(pos.shape[0]):
        p = pos[f]
        hit = np.zeros(pos.shape[1], dtype=bool)
        for ax, axn in enumerate("xyz"):
            low = p[:, ax] <= lo[ax]
            if ax == 2 and ground_floor:
                low[:] = False  # the ground is a floor, not a wall
            high = p[:, ax] >= hi[ax]
            if low.any():
                faces.add(axn + "-")
            if high.any():
                faces.add(axn + "+")
            hit |= low | high
        hit &= np.isfinite(p).all(axis=1)
        if hit.any():
            touched |= hit
            if first is None:
                first = f
    if first is None:
        return None
    names = list(object_names)
    objs = sorted({int(o) for o in np.asarray(obj)[touched]})
    t = list(times)
    return {
        "t": float(t[first]) if first < len(t) else None,
        "frame": int(first),
        "share": float(touched.mean()),
        "objects": [names[o] if o < len(names) else str(o) for o in objs],
        "walls": sorted(faces),
    }


def wall_warning(walls: dict | None, fitted: bool = True) -> str | None:
    """One line for stderr about wall contacts (None when there were none). fitted: the domain was
    fitted (no sim.domain in the scene)."""
    if not walls:
        return None
    hint = (
        "give sim.domain a larger box (the fitted one covers sliding, falling and the timeline's "
        "pushes, not tumbling or rolling far)"
        if fitted
        else "widen sim.domain, or leave it out to fit it to the motion"
    )
    return (
        f"particles reached the domain walls ({', '.join(walls['walls'])}) at t = {walls['t']:.3g} s: "
        f"{100 * walls['share']:.1f}% of particles, objects {', '.join(walls['objects'])}; "
        f"the walls stop them; {hint}"
    )
