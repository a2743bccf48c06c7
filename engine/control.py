"""What the user drives each solver step (numpy only; no taichi).

A :class:`Controller` produces one :class:`Control` per step; the simulation consumes it.
:class:`StaticController` is the controller of a rollout without a timeline: constant fields,
only the wave-speed bound of INTERFACES.md applied.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from .materials import (
    E_SAFE_MIN,
    NU_SAFE_MAX,
    NU_SAFE_MIN,
    RHO_SAFE_MIN,
    RIGID,
    bound_scale,
    clamp_scales,
)

if TYPE_CHECKING:  # pragma: no cover
    from .fields import Fields, ParticleSet
    from .scene import Scene


@dataclass
class Control:
    """One step's user-driven values, struct of arrays over the N particles.

    E: (N,) float32 Pa, effective Young's modulus (already smoothed and multiplied by ``scale``).
    nu: (N,) float32 Poisson's ratio (the solver clamps to [NU_SAFE_MIN, NU_SAFE_MAX]).
    rho: (N,) float32 kg/m^3 density (mass = rho * rest volume).
    material: (N,) int8 index into engine.materials.MATERIALS.
    gravity: (3,) float m/s^2.
    accel: (N, 3) float32 m/s^2 extra body acceleration (wind, push), zero when none.
    impulse: (N, 3) float32 m/s velocity added at the start of this step, zero otherwise.
    pinned: (N,) bool, particles held fixed this step.
    scale: the wave-speed bound's s used for E (1.0 when unbounded).

    Once handed to a simulation, treat the float arrays (E, nu, rho, gravity, accel, impulse) as read-only:
    the MPM solver remembers them by identity (the same array object again costs no pass over the
    particles) and keeps them as the reference of what it uploaded; to change values, hand new
    arrays (``dataclasses.replace``). ``material`` and ``pinned`` are compared by value every
    step, so switching them in place also works.
    """

    E: np.ndarray
    nu: np.ndarray
    rho: np.ndarray
    material: np.ndarray
    gravity: np.ndarray
    accel: np.ndarray
    impulse: np.ndarray
    pinned: np.ndarray
    scale: float = 1.0


@dataclass
class ContactInfo:
    """Contacts at the end of the last step, per object index (into ParticleSet.object_names).

    ground: (O,) bool, the object touches the ground plane z = 0.
    touching: list of O sets, the other object indices each object touches.
    """

    ground: np.ndarray
    touching: list[set[int]] = field(default_factory=list)

    def touches(self, a: int, b: int) -> bool:
        """True when objects a and b touch."""
        return b in self.touching[a]


class Controller(Protocol):
    """Produces each step's Control (a timeline, or StaticController without one)."""

    def begin_step(self, t: float, sim: Any) -> None:
        """Called once per step before control(): fire events, impulses, material swaps."""

    def control(self, t: float, dt: float) -> Control:
        """The values for a step from t to t + dt (smoothed with gamma(dt), bounded). No side
        effects: it may be called twice per step when the CFL condition shortens dt."""

    def commit(self, t: float, dt: float) -> None:
        """The step from t to t + dt was taken with the last control(t, dt): accept its values."""

    # Optional: ``control_depends_on_dt() -> bool``, True while control(t, dt) differs with dt
    # (values being smoothed); the rollout then bounds its trial dt by the CFL dt of the last
    # step's control, so that control() is called once a step, not twice.
    # Optional: ``static_control() -> Control | None``, the Control every step from now on gets
    # while begin_step and commit do nothing (None: not so now); the rollout may then hand the
    # steps to a frame to the simulation in one call.

    def get_state(self) -> dict: ...

    def set_state(self, state: dict) -> None: ...


def safe_values(E, nu, rho) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """E, nu, rho as float32 clipped to the solver's safe ranges (engine.materials)."""
    E = np.maximum(np.asarray(E, dtype=np.float32), np.float32(E_SAFE_MIN))
    nu = np.clip(np.asarray(nu, dtype=np.float32), NU_SAFE_MIN, NU_SAFE_MAX).astype(np.float32)
    rho = np.maximum(np.asarray(rho, dtype=np.float32), np.float32(RHO_SAFE_MIN))
    return E, nu, rho


def wave_bound_scale(E, nu, rho, material, c_max: float | None) -> float:
    """The shared stiffness scale s over the particles that carry stress in MPM.

    Rigid particles are left out: they move as rigid bodies and propagate no waves on the grid
    (counting a rigid 1e10 Pa handle would soften every deformable object of the scene).
    Fluid particles count: their bulk modulus sets their wave speed.
    """
    keep = np.asarray(material) != RIGID
    if not np.any(keep):
        return 1.0
    return bound_scale(np.asarray(E)[keep], np.asarray(nu)[keep], np.asarray(rho)[keep], c_max)


def bounded_E(
    E, nu, rho, material, c_max: float | None, mode: str = "shared", factor=None
) -> tuple[np.ndarray, float]:
    """E' (float32) under the wave-speed bound, and the scale to report (the shared s; for
    "clamp", the smallest per-particle s_p). Rigid particles are never scaled (see
    `wave_bound_scale`). `factor` ("clamp" only): stiffness_factor(nu) for every particle,
    precomputed by a caller whose nu does not change (the same values, without recomputing)."""
    E = np.asarray(E, dtype=np.float32)
    if c_max is None:
        return E.copy(), 1.0
    if mode == "clamp":
        rigid = np.asarray(material) == RIGID
        if not np.any(rigid):
            sp = clamp_scales(E, nu, rho, c_max, factor)
        else:
            # every particle's scale, elementwise as over the others alone (the same bits), then
            # the rigid ones' back to 1: cheaper than gathering the others (this runs every step
            # of a smoothing timeline); a rigid particle's own values may be anything
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                sp = clamp_scales(E, nu, rho, c_max, factor)
            sp[rigid] = 1.0
        return (E * sp).astype(np.float32), float(sp.min(initial=1.0))
    s = wave_bound_scale(E, nu, rho, material, c_max)
    return (E * np.float32(s)).astype(np.float32), s


def pinned_mask(particles: ParticleSet, scene: Scene) -> np.ndarray:
    """(N,) bool from ObjectSpec.pinned: True (whole object) or a tuple of part names."""
    pinned = np.zeros(particles.n, dtype=bool)
    obj_index = {n: i for i, n in enumerate(particles.object_names)}
    part_index = {n: i for i, n in enumerate(particles.part_names)}
    for spec in scene.objects:
        oi = obj_index.get(spec.name)
        if oi is None or spec.pinned is False:
            continue
        if spec.pinned is True:
            pinned |= particles.object == oi
            continue
        for pname in spec.pinned:
            full = pname if "/" in pname else f"{spec.name}/{pname}"
            pi = part_index.get(full)
            if pi is not None:
                pinned |= particles.part == pi
    return pinned


class StaticController:
    """No edits: constant fields with the wave-speed bound (`bounded_E`: E' = s E with the shared
    s = bound_scale(E, nu, rho, c_max), or each particle clamped with sim.bound: clamp), the
    scene's gravity and pinned parts. Initial velocities are not a control: the simulation sets
    them when it is built."""

    def __init__(self, particles: ParticleSet, fields: Fields, scene: Scene):
        E, nu, rho = safe_values(fields.E, fields.nu, fields.rho)
        material = np.asarray(fields.material, dtype=np.int8).copy()
        Eb, s = bounded_E(E, nu, rho, material, scene.sim.c_max, scene.sim.bound)
        n = particles.n
        self._control = Control(
            E=Eb,
            nu=nu,
            rho=rho,
            material=material,
            gravity=np.asarray(scene.sim.gravity, dtype=np.float64).reshape(3),
            accel=np.zeros((n, 3), dtype=np.float32),
            impulse=np.zeros((n, 3), dtype=np.float32),
            pinned=pinned_mask(particles, scene),
            scale=float(s),
        )

    def begin_step(self, t: float, sim: Any) -> None:
        return None

    def control(self, t: float, dt: float) -> Control:
        return self._control

    def static_control(self) -> Control:
        """The control of every step from now on (begin_step and commit do nothing): a rollout
        may take the steps to a frame in one call (engine/rollout.py)."""
        return self._control

    def commit(self, t: float, dt: float) -> None:
        return None

    def get_state(self) -> dict:
        return {}

    def set_state(self, state: dict) -> None:
        return None
