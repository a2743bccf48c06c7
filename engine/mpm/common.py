"""Small helpers shared by the material models (taichi functions, float32)."""

import os

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
import taichi as ti  # noqa: E402

from .elastic import mat_to_quat, quat_to_mat  # noqa: E402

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


#: Warm-started SVD (svd_warm): Jacobi sweeps at most, and the relative size of the
#: off-diagonal part of V^T F^T F V below which it counts as diagonal (float32 rounding level).
SVD_SWEEPS = 6
SVD_OFF_TOL = 1e-12
#: Below this (relative to the largest stretch) a stretch counts as collapsed: full SVD instead.
SVD_MIN_STRETCH = 1e-4


@ti.func
def _jacobi(S, V, p: ti.template(), q: ti.template(), r: ti.template()):  # type: ignore[valid-type]
    """One Jacobi rotation in the (p, q) plane that zeroes S[p, q] of the symmetric S; V's
    columns p, q turn with it (V <- V G, S <- G^T S G)."""
    apq = S[p, q]
    if ti.abs(apq) > 1e-7 * (ti.abs(S[p, p]) + ti.abs(S[q, q])):
        theta = (S[q, q] - S[p, p]) / (2.0 * apq)
        t = 1.0 / (ti.abs(theta) + ti.sqrt(theta * theta + 1.0))
        if theta < 0.0:
            t = -t
        c = 1.0 / ti.sqrt(t * t + 1.0)
        s = t * c
        app = S[p, p] - t * apq
        aqq = S[q, q] + t * apq
        arp = c * S[r, p] - s * S[r, q]
        arq = s * S[r, p] + c * S[r, q]
        S[p, p] = app
        S[q, q] = aqq
        S[p, q] = 0.0
        S[q, p] = 0.0
        S[r, p] = arp
        S[p, r] = arp
        S[r, q] = arq
        S[q, r] = arq
        for k in ti.static(range(3)):
            vp = V[k, p]
            vq = V[k, q]
            V[k, p] = c * vp - s * vq
            V[k, q] = s * vp + c * vq
    return S, V


@ti.func
def _swap_cols(d, V, a: ti.template(), b: ti.template()):  # type: ignore[valid-type]
    """Order d[a] >= d[b], swapping V's columns with them (one column negated: det V stays +1)."""
    if d[a] < d[b]:
        t = d[a]
        d[a] = d[b]
        d[b] = t
        for k in ti.static(range(3)):
            va = V[k, a]
            V[k, a] = V[k, b]
            V[k, b] = -va
    return d, V


@ti.func
def svd_warm(F, qv):
    """F = U diag(sig) V^T (U, V proper rotations, sig descending, the last negative when F is
    inverted), as ti.svd gives it, from the guess qv: a unit quaternion (w, x, y, z) of the V of
    the particle's previous step. V diagonalizes F^T F by Jacobi sweeps started from that guess
    (one sweep, or none, when F changed little), U by Gram-Schmidt on F V. Collapsed F (a
    stretch below SVD_MIN_STRETCH of the largest) takes the full ti.svd. Returns (U, sig as a
    diagonal matrix, V, the quaternion of V)."""
    V = quat_to_mat(qv / qv.norm())
    S = V.transpose() @ (F.transpose() @ F) @ V
    for _ in range(SVD_SWEEPS):
        off = S[0, 1] * S[0, 1] + S[0, 2] * S[0, 2] + S[1, 2] * S[1, 2]
        dia = S[0, 0] * S[0, 0] + S[1, 1] * S[1, 1] + S[2, 2] * S[2, 2]
        if off <= SVD_OFF_TOL * dia:
            break
        S, V = _jacobi(S, V, 0, 1, 2)
        S, V = _jacobi(S, V, 0, 2, 1)
        S, V = _jacobi(S, V, 1, 2, 0)
    d = ti.Vector([S[0, 0], S[1, 1], S[2, 2]])
    d, V = _swap_cols(d, V, 0, 1)
    d, V = _swap_cols(d, V, 0, 2)
    d, V = _swap_cols(d, V, 1, 2)
    A = F @ V
    a0 = ti.Vector([A[0, 0], A[1, 0], A[2, 0]])
    a1 = ti.Vector([A[0, 1], A[1, 1], A[2, 1]])
    a2 = ti.Vector([A[0, 2], A[1, 2], A[2, 2]])
    s0 = a0.norm()
    u0 = a0 / ti.max(s0, 1e-30)
    b1 = a1 - u0.dot(a1) * u0
    s1 = b1.norm()
    u1 = b1 / ti.max(s1, 1e-30)
    u2 = u0.cross(u1)
    s2 = u2.dot(a2)
    U = ti.Matrix.cols([u0, u1, u2])
    sig = ti.Matrix([[s0, 0.0, 0.0], [0.0, s1, 0.0], [0.0, 0.0, s2]])
    if not (s1 > SVD_MIN_STRETCH * s0 and s0 > 1e-20):
        U, sig, V = ti.svd(F)
    return U, sig, V, mat_to_quat(V)
