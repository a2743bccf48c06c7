"""PhysChoreo engine: scene model, particles, MPM and rigid solvers.

The public API, importable from here::

    from engine import load_scene, make_simulation, StaticController
    from engine.rollout import rollout

- scene: ``Scene``, ``SimConfig``, ``ObjectSpec``, ``PartSpec``, ``load_scene``,
  ``validate_scene``, ``InputError``, ``Problem``;
- particles and fields: ``ParticleSet``, ``Fields``;
- control: ``Control``, ``ContactInfo``, ``Controller``, ``StaticController``;
- simulation: ``Simulation`` (the protocol), ``MPMState``, ``make_simulation``;
- rollout: ``RolloutResult``, ``Snapshot`` (the loop itself is ``engine.rollout.rollout``: the
  submodule keeps that name);
- materials: ``MATERIALS``, ``MATERIAL_ID``, ``wave_speed_sq``, ``max_wave_speed_sq``.

Importing this package is cheap: the names load on first use, and taichi is imported only when a
solver is built.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "Scene": "scene",
    "SimConfig": "scene",
    "ObjectSpec": "scene",
    "PartSpec": "scene",
    "load_scene": "loader",
    "validate_scene": "loader",
    "InputError": "yamlio",
    "Problem": "yamlio",
    "ParticleSet": "fields",
    "Fields": "fields",
    "Control": "control",
    "ContactInfo": "control",
    "Controller": "control",
    "StaticController": "control",
    "Simulation": "simulation",
    "MPMState": "simulation",
    "make_simulation": "simulation",
    "RolloutResult": "rollout",
    "Snapshot": "rollout",
    "MATERIALS": "materials",
    "MATERIAL_ID": "materials",
    "wave_speed_sq": "materials",
    "max_wave_speed_sq": "materials",
}

__all__ = list(_EXPORTS)  # noqa: PLE0605


def __getattr__(name: str) -> Any:
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module 'engine' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{mod}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
