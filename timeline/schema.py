"""The timeline model: frozen, typed keyframes read from a timeline YAML file.

A timeline is a list of keyframes. Each keyframe fires once, at a time ``t`` (seconds from the
start) or on an event (``when: {contact: ground}`` / ``{contact: OBJECT}``: the first solver step
its target touches the ground or that object), and then applies one or more actions to the
particles of its target (``"*"``, an object, or ``object/part``) restricted to a region
(``all``, ``surface``, ``interior``; interior means the fill particles):

- ``set``: new targets for E (Pa), nu, rho (kg/m^3), smoothed with time constant ``tau``
  (s; 0 = at once), and/or a new ``material`` (always at once);
- ``impulse``: a velocity (m/s) added to the target's particles in the step that fires;
- ``acceleration``: an extra body acceleration (m/s^2) over an interval ``t: [a, b]`` (or from
  ``t`` / the event on, for ``duration`` seconds, or to the end of the rollout);
- ``gravity``: a new global gravity vector (m/s^2), at once or smoothed with ``tau``;
  over an interval it reverts at the interval's end;
- ``pinned``: true/false, hold the target fixed or release it; over an interval it reverts
  at the interval's end.

All defaults live here (README "Timeline defaults" mirrors them).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from engine.materials import check_values

#: Keys allowed in a timeline file and in each keyframe.
TIMELINE_KEYS = ("keyframes",)
KEYFRAME_KEYS = (
    "t",
    "when",
    "target",
    "region",
    "set",
    "tau",
    "impulse",
    "acceleration",
    "gravity",
    "pinned",
    "duration",
)
SET_KEYS = ("E", "nu", "rho", "material")
WHEN_KEYS = ("contact",)
REGIONS = ("all", "surface", "interior")
ACTIONS = ("set", "impulse", "acceleration", "gravity", "pinned")
#: Actions that may last over an interval (and revert or stop at its end).
INTERVAL_ACTIONS = ("acceleration", "gravity", "pinned")
#: Properties smoothed by the exponential law.
SMOOTHED = ("E", "nu", "rho")

#: Defaults of a keyframe.
DEFAULT_TARGET = "*"  #: every particle of the scene
DEFAULT_REGION = "all"
DEFAULT_TAU = 0.0  #: s; 0 = at once


@dataclass(frozen=True)
class Trigger:
    """The event of a ``when`` keyframe: the first step its target touches ``contact``."""

    contact: str  #: "ground" or an object name


@dataclass(frozen=True)
class Keyframe:
    """One keyframe. Exactly one of ``t`` and ``when`` is set."""

    index: int  #: position in the file's keyframes list
    line: int | None  #: line of the keyframe in the file
    t: float | None = None  #: s, fire time (start of the interval for an interval)
    t_end: float | None = None  #: s, end of an interval ``t: [a, b]`` or ``t + duration``
    when: Trigger | None = None
    duration: float | None = None  #: s, length of an interval action started by an event
    target: str = DEFAULT_TARGET  #: "*", object, or object/part
    region: str = DEFAULT_REGION  #: all | surface | interior
    E: float | None = None  #: Pa, target Young's modulus (already limited to the safe range)
    nu: float | None = None  #: target Poisson's ratio (safe range)
    rho: float | None = None  #: kg/m^3, target density (safe range)
    material: str | None = None  #: one of MATERIALS
    tau: float = DEFAULT_TAU  #: s, transition time constant of E, nu, rho and gravity
    impulse: tuple[float, float, float] | None = None  #: m/s velocity added when it fires
    acceleration: tuple[float, float, float] | None = None  #: m/s^2 over the interval
    gravity: tuple[float, float, float] | None = None  #: m/s^2
    pinned: bool | None = None

    def __post_init__(self) -> None:
        if (self.t is None) == (self.when is None):
            raise ValueError("a keyframe needs exactly one of t and when")
        if self.t is not None and self.t < 0:
            raise ValueError("t must be >= 0")
        if self.t_end is not None and (self.t is None or self.t_end <= self.t):
            raise ValueError("an interval must end after it starts")
        if self.region not in REGIONS:
            raise ValueError(f"region must be one of {', '.join(REGIONS)}")
        check_values(self.material, self.E, self.nu, self.rho)
        if not self.tau >= 0:
            raise ValueError("tau must be >= 0")

    @property
    def sets(self) -> dict[str, float]:
        """The smoothed properties this keyframe sets: {"E": ..., "nu": ..., "rho": ...}."""
        return {k: getattr(self, k) for k in SMOOTHED if getattr(self, k) is not None}

    @property
    def actions(self) -> tuple[str, ...]:
        out = []
        if self.sets or self.material is not None:
            out.append("set")
        for a in ("impulse", "acceleration", "gravity", "pinned"):
            if getattr(self, a) is not None:
                out.append(a)
        return tuple(out)

    @property
    def is_interval(self) -> bool:
        """True when the interval actions of this keyframe stop (or revert) at some end time."""
        return self.t_end is not None or self.duration is not None

    @property
    def specificity(self) -> int:
        """Order of application within one step: general before specific ("*" < object <
        object/part; region all < surface/interior), so the specific keyframe wins."""
        level = 0 if self.target == "*" else (2 if "/" in self.target else 1)
        return 2 * level + (0 if self.region == "all" else 1)

    def content_key(self) -> tuple:
        """Everything but position in the file: two keyframes with equal keys act identically."""
        return (
            self.t,
            self.t_end,
            self.when,
            self.duration,
            self.target,
            self.region,
            self.E,
            self.nu,
            self.rho,
            self.material,
            self.tau,
            self.impulse,
            self.acceleration,
            self.gravity,
            self.pinned,
        )


@dataclass(frozen=True)
class Timeline:
    """A whole timeline file, checked against its scene."""

    keyframes: tuple[Keyframe, ...] = ()
    path: Path | None = None
    duration: float | None = None  #: the scene's duration, s (None: unknown)
    warnings: tuple[str, ...] = ()  #: non-fatal notes (values limited to the safe range, ...)

    def materials_used(self) -> set[str]:
        """Materials the timeline swaps to (the simulation must compile their models)."""
        return {k.material for k in self.keyframes if k.material is not None}

    @property
    def uses_events(self) -> bool:
        return any(k.when is not None for k in self.keyframes)

    def __len__(self) -> int:
        return len(self.keyframes)
