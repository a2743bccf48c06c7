"""Metal: von Mises on the Hencky strain with a high yield stress and linear hardening.

sigma_y(alpha) = sigma_y0 + h E alpha, alpha the accumulated plastic strain (kept per particle),
h the dimensionless hardening (default 0.1, engine.materials.derived_defaults).
"""

import os

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
import taichi as ti  # noqa: E402

from .plastic import von_mises  # noqa: E402


@ti.func
def hardening_von_mises(F, mu, la, E, sigma_y0, hardening, alpha):
    """F: trial 3x3; mu, la, E (Pa); sigma_y0 (Pa); hardening (dimensionless); alpha: accumulated
    plastic strain. Returns (F projected, Kirchhoff tau, new alpha)."""
    sigma_y = sigma_y0 + hardening * E * alpha
    F_out, tau, dgamma = von_mises(F, mu, la, sigma_y)
    return F_out, tau, alpha + dgamma
