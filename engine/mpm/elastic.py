"""Elastic: fixed-corotated hyperelasticity (Stomakhin et al. 2012).

Kirchhoff stress tau = 2 mu (F - R) F^T + lambda J (J - 1) I, with R the rotation closest to F
(the polar rotation; for an inverted F the proper rotation that maximizes tr(R^T F), as the
sign-corrected SVD gives) and J = det F. Robust to inversion; no plasticity.

R is found by the iterative rotation extraction of Müller et al. 2016 ("A Robust Method to
Extract the Rotational Part of Deformations"), warm-started from each particle's rotation of the
previous step (a quaternion kept in the state), with Newton's step near the solution (see
``extract_rotation``): usually one step and no second evaluation, instead of a full 3x3 SVD.
Inverted or nearly flat elements (J < J_FAST_MIN) still take the SVD.

The fixed-corotated energy stays finite as F collapses (stress -> 0 as J -> 0), so an impact
far above the wave speed can crush an element flat or past flat. ``update`` (the solver's
model) therefore keeps F's singular values at least SIG_FLOOR: on the SVD branch a flattened or
inverted F is projected back to U max(Sigma, SIG_FLOOR) V^T (a small loss of stored energy,
never a gain), so an element keeps a restoring stress and never stays inverted.
"""

import os

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
import taichi as ti  # noqa: E402

#: Iteration limit of the rotation extraction (it stops when the correction is below ROT_TOL;
#: warm-started, usually one Newton step; from the identity, up to about 20 near a half turn).
ROT_ITERS = 24
ROT_TOL = 1e-6
#: Newton's step is taken once Müller's step is below this (radians) ...
NEWTON_RADIUS = 0.1
#: ... and a Newton step below this ends the iteration (what it leaves, of order its square
#: times the stretch's anisotropy, is below ROT_TOL).
NEWTON_LAST = 1e-4
#: Below this J (inverted or nearly flat elements, where the iteration converges slowly) R comes
#: from the full SVD, whose sign convention puts the reflection on the smallest stretch.
J_FAST_MIN = 0.05
#: Smallest singular value ``update`` keeps in F (see above).
SIG_FLOOR = 0.05


@ti.func
def quat_to_mat(q):
    """Rotation matrix of the unit quaternion q = (w, x, y, z)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ti.Matrix(
        [
            [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
            [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
            [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
        ]
    )


@ti.func
def rotation_of(A, q0):
    """(q, R): the unit quaternion of the rotation closest to A (the maximizer of tr(R^T A)) and
    its matrix R, iterated from the guess q0 by q <- rot(|omega|, omega / |omega|) q until
    |omega| < ROT_TOL.

    With B = A R(q)^T, g = sum_i r_i x a_i (r_i, a_i the columns of R(q) and A) is the gradient
    of tr(R^T A) in omega and H = tr(B) I - sym(B) its Hessian. Far from the solution (or where
    H is not positive definite) the step is Müller et al.'s omega = g / |tr B|, which always
    converges but only linearly (near the identity each step leaves a third of the error).
    Within NEWTON_RADIUS of the solution it is Newton's omega = H^-1 g, which converges
    quadratically: a step smaller than NEWTON_LAST leaves an error below ROT_TOL and ends it.

    The tests on |omega| are made on squares (no square root), small turns use the series of
    sin and cos in |omega|^2, and q is normalized once at the end (each turn is a unit
    quaternion to float32 rounding): the usual warm-started call, a Newton step and the check
    after it, takes the Newton step's 1 / det H and the final normalization's square root and
    division."""
    q = q0
    qq = q0.dot(q0)
    if ti.abs(qq - 1.0) > 1e-5:  # the quaternions kept in the state are unit already
        q = q0 / ti.sqrt(qq)
    R = quat_to_mat(q)
    for _ in range(ROT_ITERS):
        B = A @ R.transpose()
        g = ti.Vector([B[2, 1] - B[1, 2], B[0, 2] - B[2, 0], B[1, 0] - B[0, 1]])
        tr = B[0, 0] + B[1, 1] + B[2, 2]
        d = ti.abs(tr) + 1e-9
        gg = g.dot(g)  # |omega|^2 d^2 for Müller's step omega = g / d
        if gg < (ROT_TOL * ROT_TOL) * (d * d):
            break
        omega = ti.Vector([0.0, 0.0, 0.0])
        newton = False
        if gg < (NEWTON_RADIUS * NEWTON_RADIUS) * (d * d):
            h00 = tr - B[0, 0]
            h11 = tr - B[1, 1]
            h22 = tr - B[2, 2]
            h01 = -0.5 * (B[0, 1] + B[1, 0])
            h02 = -0.5 * (B[0, 2] + B[2, 0])
            h12 = -0.5 * (B[1, 2] + B[2, 1])
            c00 = h11 * h22 - h12 * h12
            c01 = h02 * h12 - h01 * h22
            c02 = h01 * h12 - h02 * h11
            c11 = h00 * h22 - h02 * h02
            c12 = h01 * h02 - h00 * h12
            c22 = h00 * h11 - h01 * h01
            det = h00 * c00 + h01 * c01 + h02 * c02
            if h00 > 0.0 and c22 > 0.0 and det > 0.0:  # H positive definite
                omega = ti.Vector(
                    [
                        c00 * g[0] + c01 * g[1] + c02 * g[2],
                        c01 * g[0] + c11 * g[1] + c12 * g[2],
                        c02 * g[0] + c12 * g[1] + c22 * g[2],
                    ]
                ) * (1.0 / det)
                newton = True
        if not newton:
            omega = g / d
        w2 = omega.dot(omega)
        last = newton and w2 < NEWTON_LAST * NEWTON_LAST
        # the turn by |omega| about omega: (cos h, sin h omega / |omega|) with h = |omega| / 2
        dv = ti.Vector([0.0, 0.0, 0.0])
        dw = 0.0
        if w2 < 4e-4:  # h < 1e-2, the usual warm-started case: the series are exact to float32
            h2 = 0.25 * w2
            dv = omega * (0.5 * (1.0 - h2 * (1.0 / 6.0)))
            dw = 1.0 - 0.5 * h2 * (1.0 - h2 * (1.0 / 12.0))
        else:
            w = ti.sqrt(w2)
            dv = omega * (ti.sin(0.5 * w) / w)
            dw = ti.cos(0.5 * w)
        qv = ti.Vector([q[1], q[2], q[3]])
        nw = dw * q[0] - dv.dot(qv)
        nv = dw * qv + q[0] * dv + dv.cross(qv)
        q = ti.Vector([nw, nv[0], nv[1], nv[2]])
        R = quat_to_mat(q)
        if last:
            break
    return q / q.norm(), R


@ti.func
def extract_rotation(A, q0):
    """The unit quaternion of ``rotation_of``."""
    q, _R = rotation_of(A, q0)
    return q


@ti.func
def mat_to_quat(R):
    """Unit quaternion (w, x, y, z) of the rotation matrix R (Shepperd's branches)."""
    q = ti.Vector([1.0, 0.0, 0.0, 0.0])
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        s = 2.0 * ti.sqrt(tr + 1.0)
        q = ti.Vector([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s])
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * ti.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = ti.Vector([(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s])
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * ti.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = ti.Vector([(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s])
    else:
        s = 2.0 * ti.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = ti.Vector([(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s])
    return q / q.norm()


@ti.func
def corotated_tau(F, R, J, mu, la):
    """Fixed-corotated Kirchhoff stress tau = 2 mu (F - R) F^T + lambda J (J - 1) I (Pa), given the
    rotation R of F and J = det F."""
    return 2.0 * mu * (F - R) @ F.transpose() + ti.Matrix.identity(ti.f32, 3) * (la * J * (J - 1.0))


@ti.func
def kirchhoff(F, mu, la, q0):
    """F: 3x3 deformation gradient; mu, lambda: Lamé parameters (Pa); q0: the particle's rotation
    quaternion of the previous step. Returns (tau 3x3 Pa, the rotation quaternion of F)."""
    J = F.determinant()
    q = q0
    R = ti.Matrix.identity(ti.f32, 3)
    if J > J_FAST_MIN:
        q, R = rotation_of(F, q0)
    else:
        U, _sig, V = ti.svd(F)
        R = U @ V.transpose()
        q = mat_to_quat(R)
    return corotated_tau(F, R, J, mu, la), q


@ti.func
def kirchhoff_svd(F, mu, la):
    """The same stress with R from a full SVD (F = U S V^T, R = U V^T); the reference."""
    U, sig, V = ti.svd(F)
    R = U @ V.transpose()
    J = sig[0, 0] * sig[1, 1] * sig[2, 2]
    return corotated_tau(F, R, J, mu, la)


@ti.func
def update(F, mu, la, q0):
    """The solver's elastic model: (F, tau, q) with F kept away from flat and inverted shapes
    (singular values at least SIG_FLOOR when J <= J_FAST_MIN), tau and q as ``kirchhoff`` of
    that F. For J > J_FAST_MIN, F is returned unchanged and tau, q are ``kirchhoff``'s."""
    J = F.determinant()
    Fo = F
    q = q0
    R = ti.Matrix.identity(ti.f32, 3)
    if J > J_FAST_MIN:
        q, R = rotation_of(F, q0)
    else:
        U, sig, V = ti.svd(F)
        for d in ti.static(range(3)):
            sig[d, d] = ti.max(sig[d, d], SIG_FLOOR)
        Fo = U @ sig @ V.transpose()
        J = sig[0, 0] * sig[1, 1] * sig[2, 2]
        R = U @ V.transpose()
        q = mat_to_quat(R)
    return Fo, corotated_tau(Fo, R, J, mu, la), q
