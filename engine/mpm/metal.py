"""Metal: von Mises on the Hencky strain with a high yield stress and linear hardening.

sigma_y(alpha) = sigma_y0 + H alpha, alpha the accumulated plastic strain (kept per particle),
H = h E the hardening modulus from the part's dimensionless hardening h (default 0.1,
engine.materials.derived_defaults) and its E.
"""

import os

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
import taichi as ti  # noqa: E402

from .plastic import von_mises  # noqa: E402


@ti.func
def hardening_von_mises(F, mu, la, sigma_y0, H, alpha):
    """F: trial 3x3; mu, la (Pa); sigma_y0: initial yield stress (Pa); H: hardening modulus (Pa);
    alpha: accumulated plastic strain. Returns (F projected, Kirchhoff tau, new alpha)."""
    sigma_y = sigma_y0 + H * alpha
    F_out, tau, dgamma = von_mises(F, mu, la, sigma_y)
    return F_out, tau, alpha + dgamma
