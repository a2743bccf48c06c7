"""The engine's simulation contract: the `Simulation` protocol both solvers implement, the typed
MPM state, and `make_simulation` (the MPM solver, or the XPBD rigid solver when every material
is rigid). Numpy only: taichi is imported when a solver is built.

A Simulation (engine.mpm.MPMSimulation, engine.rigid.RigidSimulation, a test fake) offers:

- ``max_dt(control) -> float``: CFL dt = cfl * dx / (c + |v|max) (scene.sim.cfl), c the largest
  wave speed of the control's effective values (engine.materials.max_wave_speed_sq);
- ``step(control, dt)``: advance, no I/O;
- ``get_state()`` (``MPMState`` for MPM, a dict of arrays for the rigid solver), ``set_state(s)``;
- ``positions()``, ``velocities()`` (N, 3) float32; ``finite() -> bool``;
- ``contacts() -> engine.control.ContactInfo``;
- ``built -> dict`` (solver, materials, mpm_grid or None, rigid_bodies, backend, ...); ``n``.

The rollout (engine.rollout) drives one through a Controller (engine.control); its own
bookkeeping (the last dt) travels in its Snapshot records, never in the simulation's state.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from .fields import Fields, ParticleSet
from .materials import MATERIAL_ID, RIGID
from .scene import Scene

if TYPE_CHECKING:  # pragma: no cover
    from .control import ContactInfo, Control


@runtime_checkable
class Simulation(Protocol):
    """What the rollout, the timeline and the viewer need from a solver (see the module text)."""

    @property
    def n(self) -> int: ...  # particles

    @property
    def built(self) -> dict: ...  # what was built (solver, materials, grid, backend, ...)

    def max_dt(self, control: Control) -> float: ...

    def step(self, control: Control, dt: float) -> None: ...

    def get_state(self) -> Any: ...

    def set_state(self, state: Any) -> None: ...

    def positions(self) -> np.ndarray: ...

    def velocities(self) -> np.ndarray: ...

    def finite(self) -> bool: ...

    def contacts(self) -> ContactInfo: ...


class _StateMapping:
    """A dataclass of arrays that also reads like a mapping of its field names (``state["x"]``,
    ``dict(state)``, ``**state``): the form older callers and the ``.npz`` writers use."""

    def keys(self) -> list[str]:
        return [f.name for f in dataclasses.fields(self)]  # type: ignore[arg-type]

    def items(self) -> list[tuple[str, Any]]:
        return [(k, getattr(self, k)) for k in self.keys()]

    def values(self) -> list[Any]:
        return [getattr(self, k) for k in self.keys()]

    def __getitem__(self, key: str) -> Any:
        if key not in self.keys():
            raise KeyError(key)
        return getattr(self, key)

    def __setitem__(self, key: str, value: Any) -> None:
        if key not in self.keys():
            raise KeyError(key)
        setattr(self, key, value)

    def get(self, key: str, default: Any = None) -> Any:
        return getattr(self, key) if key in self.keys() else default

    def __contains__(self, key: object) -> bool:
        return key in self.keys()

    def __iter__(self) -> Iterator[str]:
        return iter(self.keys())

    def __len__(self) -> int:
        return len(self.keys())

    @property
    def nbytes(self) -> int:
        return int(sum(np.asarray(v).nbytes for v in self.values()))

    def copy(self) -> Any:
        return type(self)(**{k: np.array(v, copy=True) for k, v in self.items()})


@dataclass(eq=False)
class MPMState(_StateMapping):
    """The evolving state of an MPM simulation (copies; N particles).

    x, v: (N, 3) float32 m, m/s. C: (N, 3, 3) float32 1/s, the APIC affine velocity. F: (N, 3, 3)
    float32 deformation gradient. q: (N,) float32 plastic state (sand volume correction, metal
    accumulated plastic strain). rot: (N, 4) float32 rotation quaternion (w, x, y, z): for elastic
    particles the rotation of F, the warm start of the next step's polar decomposition; for sand
    the right singular vectors V of F, the warm start of the next step's SVD. material: (N,) int8 the
    material each particle was last stepped with.

    It also reads like a mapping of those names (``state["x"]``, ``dict(state)``, ``**state``),
    the form older callers and the ``last_good_state.npz`` writer use.
    """

    x: np.ndarray
    v: np.ndarray
    C: np.ndarray
    F: np.ndarray
    q: np.ndarray
    rot: np.ndarray
    material: np.ndarray

    @classmethod
    def from_mapping(cls, state: Mapping[str, Any]) -> MPMState:
        """From a mapping with those keys (``rot`` may be missing: identity rotations)."""
        x = np.ascontiguousarray(state["x"], dtype=np.float32)
        rot = state.get("rot") if hasattr(state, "get") else None
        if rot is None:
            rot = np.zeros((len(x), 4), np.float32)
            rot[:, 0] = 1.0
        return cls(
            x=x,
            v=np.ascontiguousarray(state["v"], dtype=np.float32),
            C=np.ascontiguousarray(state["C"], dtype=np.float32),
            F=np.ascontiguousarray(state["F"], dtype=np.float32),
            q=np.ascontiguousarray(state["q"], dtype=np.float32),
            rot=np.ascontiguousarray(rot, dtype=np.float32),
            material=np.asarray(state["material"], dtype=np.int8),
        )


@dataclass(eq=False)
class RigidState(_StateMapping):
    """The evolving state of the XPBD rigid solver (engine.rigid; copies; B bodies).

    t: () float64 s, the solver's clock. steps: () int, steps taken. body_x: (B, 3) float64 m
    centre of mass. body_q: (B, 4) float64 orientation quaternion (w, x, y, z). body_v: (B, 3)
    m/s. body_omega: (B, 3) rad/s. body_pinned: (B,) bool. rho: (N,) float32 kg/m^3 of the
    particles (their masses follow it). contact_ground: (B,) bool, contact_pairs: (P, 2) int32,
    the contacts found by the last step.
    """

    t: np.ndarray
    steps: np.ndarray
    body_x: np.ndarray
    body_q: np.ndarray
    body_v: np.ndarray
    body_omega: np.ndarray
    body_pinned: np.ndarray
    rho: np.ndarray
    contact_ground: np.ndarray
    contact_pairs: np.ndarray


def materials_in_use(fields: Fields, materials_used=None) -> set[int]:
    """Material ids of the fields plus those a timeline may switch to (names or ids)."""
    mats = {int(m) for m in set(fields.material.tolist())}
    for m in materials_used or ():
        mats.add(MATERIAL_ID[m] if isinstance(m, str) else int(m))
    return mats


def make_simulation(
    particles: ParticleSet,
    fields: Fields,
    scene: Scene,
    materials_used=None,
    arch: str = "auto",
) -> Simulation:
    """Build what the scene needs: engine.rigid.RigidSimulation (no MPM grid) when every
    material used is rigid and that solver exists, otherwise engine.mpm.MPMSimulation."""
    mats = materials_in_use(fields, materials_used)
    if mats == {RIGID}:
        try:
            from .rigid import RigidSimulation
        except ImportError:  # the rigid solver is not there: the MPM path handles rigid too
            pass
        else:
            return RigidSimulation(particles, fields, scene)
    from .mpm import MPMSimulation

    return MPMSimulation(particles, fields, scene, materials_used=materials_used, arch=arch)
