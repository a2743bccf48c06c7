"""Rigid inside MPM: rigid particles carry no stress (F = I); after G2P each rigid body's
particles get one rigid motion, the projection of their linear and angular momentum:
V = sum(m v) / sum(m), omega = I^-1 sum(m r x v), v_p = V + omega x r_p, C_p = [omega]x.
The kernels live in solver.py (they reduce over bodies); this module has the per-particle math.
"""

import os

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
import taichi as ti  # noqa: E402


@ti.func
def skew(w):
    """[w]x, the matrix of the cross product w x ."""
    return ti.Matrix([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


@ti.func
def point_inertia(m, r, a2):
    """Inertia about the centre of mass of a particle of mass m at offset r, spread as a small cube
    with side^2 = a2 (its own share m a2/6 I keeps the body's inertia invertible)."""
    return m * (r.dot(r) + a2 / 6.0) * ti.Matrix.identity(ti.f32, 3) - m * r.outer_product(r)
