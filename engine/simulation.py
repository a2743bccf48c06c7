"""make_simulation: the MPM solver, or the XPBD rigid solver when every material is rigid.

Both solvers expose the same API:

- ``max_dt(control) -> float``: CFL dt = cfl * dx / (c + |v|max) (scene.sim.cfl), c the largest
  wave speed of the control's effective values;
- ``step(control, dt)``: advance, no I/O;
- ``get_state() -> dict`` of numpy arrays, ``set_state(dict)``;
- ``positions()``, ``velocities()`` (N, 3) float32; ``finite() -> bool``;
- ``contacts() -> engine.control.ContactInfo``;
- ``built -> dict`` (solver, materials, mpm_grid or None, rigid_bodies, backend, ...); ``n``.
"""

from __future__ import annotations

from typing import Any

from .fields import Fields, ParticleSet
from .materials import MATERIAL_ID, RIGID
from .scene import Scene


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
) -> Any:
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
