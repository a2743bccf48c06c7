"""Named slots of the MPM solver's packed per-particle arrays and of the reductions a step
returns (plain Python: the numpy side and the kernels share them; a kernel reads ``pr[PRM_E]``
as the same constant index as ``pr[0]``)."""

# prm slots (per particle, the control's effective values)
PRM_E = 0  # Young's modulus, Pa
PRM_NU = 1  # Poisson's ratio
PRM_RHO = 2  # density, kg/m^3
# extra slots (per particle, the model's fixed values)
EX_YIELD = 0  # yield stress, Pa (plastic, metal)
EX_HARDENING = 1  # hardening modulus, Pa (metal)
EX_DP_ALPHA = 2  # Drucker-Prager cone coefficient alpha (sand)
EX_VISCOSITY = 3  # dynamic viscosity, Pa s (fluid)
EXTRA_SIZE = 4
# the reductions a step returns (see _read_reductions)
RED_LO = 0  # 3 ints (as floats): lowest B-spline base cell over the particles
RED_HI = 3  # 3 ints: highest base cell
RED_V2 = 6  # largest squared CFL speed max(|v|, dx |C|)^2, m^2/s^2
RED_BAD = 7  # 1 when a position or velocity is not finite
