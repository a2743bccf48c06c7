"""MLS-MPM solver: one module per material model (elastic, plastic, metal, sand, fluid, rigid),
the kernels in solver.py and the numpy-facing MPMSimulation in sim.py.

Importing this package does not import taichi; building an MPMSimulation does.
"""

from .sim import MPMSimulation, fit_domain

__all__ = ["MPMSimulation", "fit_domain"]
