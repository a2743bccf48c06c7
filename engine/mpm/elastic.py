"""Elastic: fixed-corotated hyperelasticity (Stomakhin et al. 2012).

Kirchhoff stress tau = 2 mu (F - R) F^T + lambda J (J - 1) I, with R the rotation of the polar
decomposition F = R S and J = det F. Robust to inversion; no plasticity.
"""

import os

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
import taichi as ti  # noqa: E402


@ti.func
def kirchhoff(F, mu, la):
    """F: 3x3 deformation gradient; mu, lambda: Lamé parameters (Pa). Returns tau (3x3, Pa)."""
    U, sig, V = ti.svd(F)
    R = U @ V.transpose()
    J = sig[0, 0] * sig[1, 1] * sig[2, 2]
    return 2.0 * mu * (F - R) @ F.transpose() + ti.Matrix.identity(ti.f32, 3) * (la * J * (J - 1.0))
