"""PhysChoreo engine: scene model, particles, MPM and rigid solvers.

Importing this package is cheap: taichi is imported only by the solver modules.
"""
