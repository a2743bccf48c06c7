"""Small helpers shared by the material models (taichi functions, float32)."""

import os

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
import taichi as ti  # noqa: E402

#: Singular values are clamped to at least this before taking logs (Hencky strain), as
#: PhysGaussian does "to prevent NaN" under extreme compression.
SIG_MIN = 0.01


@ti.func
def log_strain(sig):
    """Hencky strain: (3,) vector of log principal stretches from the diagonal matrix sig."""
    return ti.Vector(
        [
            ti.log(ti.max(sig[0, 0], SIG_MIN)),
            ti.log(ti.max(sig[1, 1], SIG_MIN)),
            ti.log(ti.max(sig[2, 2], SIG_MIN)),
        ]
    )


@ti.func
def from_strain(U, eps, V):
    """F = U exp(eps) V^T for a (3,) strain vector."""
    return (
        U
        @ ti.Matrix([[ti.exp(eps[0]), 0.0, 0.0], [0.0, ti.exp(eps[1]), 0.0], [0.0, 0.0, ti.exp(eps[2])]])
        @ V.transpose()
    )


@ti.func
def hencky_kirchhoff(U, eps, mu, la):
    """Kirchhoff stress of the Hencky (logarithmic) St. Venant–Kirchhoff model:
    tau = U diag(2 mu eps + lambda tr(eps)) U^T."""
    t = 2.0 * mu * eps + la * eps.sum()
    return U @ ti.Matrix([[t[0], 0.0, 0.0], [0.0, t[1], 0.0], [0.0, 0.0, t[2]]]) @ U.transpose()
