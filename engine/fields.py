"""Per-particle physics fields and the particle set they belong to (plain numpy data)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .materials import MATERIALS


@dataclass
class ParticleSet:
    """Simulation particles of a scene, struct of arrays.

    x: (N, 3) float32, m, world frame. volume: (N,) float32, m^3 rest volume.
    object: (N,) int32 index into object_names. part: (N,) int32 index into part_names
    ("object/part"). surface: (N,) bool, surface sample (True) or interior fill (False).
    normal: (N, 3) float32 outward normal of surface samples, zero for the interior.
    spacing: particle spacing in m.
    """

    x: np.ndarray
    volume: np.ndarray
    object: np.ndarray
    object_names: list[str]
    part: np.ndarray
    part_names: list[str]
    surface: np.ndarray
    normal: np.ndarray
    spacing: float
    warnings: list[str] = field(default_factory=list)
    #: (2, 3) float64 simulation box [lo, hi] in m the particles were filled for (None: fit one).
    domain: np.ndarray | None = None

    @property
    def n(self) -> int:
        return int(self.x.shape[0])

    def part_object(self) -> np.ndarray:
        """(P,) int32: the object index of each part."""
        names = {n: i for i, n in enumerate(self.object_names)}
        return np.array([names[p.split("/", 1)[0]] for p in self.part_names], dtype=np.int32)


@dataclass
class Fields:
    """Per-particle physics: material (N,) int8 index into MATERIALS; E (Pa), nu, rho (kg/m^3)
    (N,) float32; per-part extras broadcast to particles: yield_stress (Pa), friction_angle
    (degrees), viscosity (Pa·s), hardening (N,) float32."""

    material: np.ndarray
    E: np.ndarray
    nu: np.ndarray
    rho: np.ndarray
    yield_stress: np.ndarray
    friction_angle: np.ndarray
    viscosity: np.ndarray
    hardening: np.ndarray

    @property
    def n(self) -> int:
        return int(self.material.shape[0])

    def used_materials(self) -> set[str]:
        return {MATERIALS[int(m)] for m in np.unique(self.material)}

    def copy(self) -> Fields:
        return Fields(**{k: np.array(v, copy=True) for k, v in self.__dict__.items()})
