"""XPBD rigid-body solver for all-rigid scenes (Mueller et al. 2020); plain numpy, no MPM grid.

Public surface: `RigidSimulation` (same driving interface as `engine.simulation.Simulation`)
and `ContactInfo` (what touched what during the last step).
"""

from .simulation import DEFAULT_SUBSTEPS, DT_CAP, ContactInfo, RigidSimulation

__all__ = ["DEFAULT_SUBSTEPS", "DT_CAP", "ContactInfo", "RigidSimulation"]
