"""Fluid: weakly compressible, J-based pressure, F reset each step, optional viscosity.

Only the volume ratio J = det F is kept: F -> J^(1/3) I every step (no shear memory). Bulk
modulus K = E / (3 (1 - 2 nu)); Cauchy pressure p = K (1 - J) in compression. No tension: J is
kept <= 1, so a free surface splashes instead of sticking. Viscous Kirchhoff stress
J mu_v (C + C^T), C the APIC velocity gradient.

In the step of a scene with a liquid and another material (engine/mpm/liquid.py) the liquid has
its own grid velocity field, in contact with the other materials' field, and a viscous liquid's
pressure comes from the grid average of its particles' J (J-bar, against volumetric locking).
"""

import os

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
import taichi as ti  # noqa: E402

#: J is kept in [J_MIN, 1]: below J_MIN the pressure would be extreme.
J_MIN = 0.2


@ti.func
def weakly_compressible(F, C, E, nu, viscosity):
    """F: trial 3x3; C: APIC affine velocity (1/s); E, nu; viscosity (Pa s).
    Returns (F reset to J^(1/3) I, Kirchhoff tau)."""
    J = ti.min(ti.max(F.determinant(), J_MIN), 1.0)
    K = E / (3.0 * (1.0 - 2.0 * nu))
    I = ti.Matrix.identity(ti.f32, 3)
    tau = I * (K * J * (J - 1.0)) + (J * viscosity) * (C + C.transpose())
    return I * ti.pow(J, 1.0 / 3.0), tau
