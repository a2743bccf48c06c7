"""Plastic (clay, plasticine, dough): von Mises return mapping on the Hencky strain.

Trial strain eps = log(sigma) (sigma clamped >= SIG_MIN); deviatoric part eps_hat, yield when
|eps_hat| > sigma_y / (2 mu); the excess is removed along eps_hat, so the deformation stays
(permanent). Low yield stress by default (engine.materials.derived_defaults: 1e-3 E).
"""

import os

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
import taichi as ti  # noqa: E402

from .common import from_strain, hencky_kirchhoff, log_strain  # noqa: E402


@ti.func
def von_mises(F, mu, la, sigma_y):
    """Return mapping and stress. F: 3x3 trial deformation gradient; mu, la: Lamé (Pa);
    sigma_y: yield stress (Pa). Returns (F projected, Kirchhoff tau, plastic strain increment)."""
    U, sig, V = ti.svd(F)
    eps = log_strain(sig)
    eps_hat = eps - eps.sum() / 3.0
    n = eps_hat.norm() + 1e-20
    dgamma = n - sigma_y / (2.0 * mu)
    F_out = F
    if dgamma > 0.0:
        eps -= (dgamma / n) * eps_hat
        F_out = from_strain(U, eps, V)
    return F_out, hencky_kirchhoff(U, eps, mu, la), ti.max(dgamma, 0.0)
