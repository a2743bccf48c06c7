"""Sand: Drucker–Prager plasticity on the Hencky strain (Klár et al. 2016), with the volume
correction of Tampubolon et al. 2017.

alpha = sqrt(2/3) * 2 sin(phi) / (3 - sin(phi)) from the friction angle phi (default 30 deg).
The per-particle state q (log of the volume gained while separated) is added to the trial
strain's trace. In expansion (tr > 0) the grains separate: F -> U V^T and q = tr. Otherwise the
shear is projected onto the cone: dgamma = |eps_hat| + (3 lambda + 2 mu) / (2 mu) tr alpha.
"""

import os

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
import taichi as ti  # noqa: E402

from .common import from_strain, hencky_kirchhoff, log_strain, svd_warm  # noqa: E402


@ti.func
def drucker_prager(F, mu, la, alpha, q):
    """F: trial 3x3; mu, la (Pa); alpha: cone coefficient; q: volume-correction state.
    Returns (F projected, Kirchhoff tau, new q)."""
    U, sig, V = ti.svd(F)
    return _project(F, U, sig, V, mu, la, alpha, q)


@ti.func
def drucker_prager_warm(F, mu, la, alpha, q, qv):
    """The same with the SVD warm-started from the particle's previous V (common.svd_warm;
    qv its quaternion): returns (F projected, tau, new q, the quaternion of this step's V)."""
    U, sig, V, qv_out = svd_warm(F, qv)
    F_out, tau, q_out = _project(F, U, sig, V, mu, la, alpha, q)
    return F_out, tau, q_out, qv_out


@ti.func
def _project(F, U, sig, V, mu, la, alpha, q):
    eps = log_strain(sig) + q / 3.0
    tr = eps.sum()
    q_out = 0.0
    if tr >= 0.0:
        q_out = tr
        eps = ti.Vector([0.0, 0.0, 0.0])
    else:
        eps_hat = eps - tr / 3.0
        n = eps_hat.norm() + 1e-20
        dgamma = n + (3.0 * la + 2.0 * mu) / (2.0 * mu) * tr * alpha
        if dgamma > 0.0:
            eps -= (dgamma / n) * eps_hat
    return from_strain(U, eps, V), hencky_kirchhoff(U, eps, mu, la), q_out
