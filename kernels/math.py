"""Small spatial-math helpers shared by every stage. Quaternions are Warp's (x, y, z, w)."""

from typing import Any

import warp as wp

from .lanes import L, bc, e33, eq, fdiv, fmul, ge, lane, lane3, laneq, mk3, mk33, not_, pick, pick33, qmul, qnormalize, zero33


@wp.func
def perp_basis(n: wp.vec3):
    """Two unit vectors that complete unit vector ``n`` to a right-handed orthonormal basis."""
    # Branch on the sign of n.z (Duff et al. 2017) so the basis is continuous away from -z.
    s = wp.where(n[2] >= 0.0, 1.0, -1.0)
    a = -1.0 / (s + n[2])
    b = n[0] * n[1] * a
    t1 = wp.vec3(1.0 + s * n[0] * n[0] * a, s * b, -s * n[0])
    t2 = wp.vec3(b, s + n[1] * n[1] * a, -n[1])
    return t1, t2


@wp.func
def perp_basis(n: lane3):
    """``perp_basis`` of each world of a lane group (kernels/lanes.py): the scalar formula's
    operations in its order, lane-wise (bitwise the scalar result; a per-lane loop over the
    scalar function kept the contact rows' math scalar)."""
    one = lane(1.0)
    s = pick(ge(n[2], lane(0.0)), one, -one)
    a = wp.cw_div(-one, s + n[2])
    b = wp.cw_mul(wp.cw_mul(n[0], n[1]), a)
    t1 = mk3(one + wp.cw_mul(wp.cw_mul(wp.cw_mul(s, n[0]), n[0]), a), wp.cw_mul(s, b), wp.cw_mul(-s, n[0]))
    t2 = mk3(b, s + wp.cw_mul(wp.cw_mul(n[1], n[1]), a), -n[1])
    return t1, t2


@wp.func
def contact_frame(n: wp.vec3):
    """MuJoCo's contact tangents for unit normal ``n`` (mju_makeFrame): t1 is the world y axis
    (the z axis when |n_y| >= 0.5) made orthogonal to n, t2 = n x t1. The reduced solver's
    friction pyramid lies along them (its edges J_n +- mu J_t depend on the tangent frame)."""
    a = wp.vec3(0.0, 1.0, 0.0)
    if wp.abs(n[1]) >= 0.5:
        a = wp.vec3(0.0, 0.0, 1.0)
    t1 = wp.normalize(a - n * wp.dot(n, a))
    return t1, wp.cross(n, t1)


@wp.func
def contact_frame(n: lane3):
    """``contact_frame`` of each world of a lane group (kernels/lanes.py)."""
    t1 = lane3()
    t2 = lane3()
    for i in range(L):
        a, b = contact_frame(wp.vec3(n[0, i], n[1, i], n[2, i]))
        for k in range(3):
            t1[k, i] = a[k]
            t2[k, i] = b[k]
    return t1, t2


@wp.func
def quat_integrate(q: Any, omega: Any, dt: float):
    """Rotate ``q`` by the world-frame angular velocity ``omega`` [rad/s] held for ``dt`` [s]
    (a wp.quat and wp.vec3, or a laneq and lane3 of a lane group).

    Uses the exact exponential map q' = exp(omega dt / 2) q, then renormalizes so the unit norm
    cannot drift over long runs.
    """
    return qnormalize(qmul(quat_exp(omega, dt), q))


@wp.func
def quat_exp(omega: wp.vec3, dt: float):
    """exp(omega dt / 2): the rotation by the angular velocity ``omega`` [rad/s] held for ``dt``."""
    angle = wp.length(omega) * dt
    dq = wp.quat_identity()
    if angle > 1.0e-12:
        dq = wp.quat_from_axis_angle(omega / wp.length(omega), angle)
    return dq


@wp.func
def quat_exp(omega: lane3, dt: float):
    """``quat_exp`` of each world of a lane group."""
    r = laneq()
    for i in range(L):
        q = quat_exp(wp.vec3(omega[0, i], omega[1, i], omega[2, i]), dt)
        for k in range(4):
            r[k, i] = q[k]
    return r


@wp.func
def inv33(m: Any):
    """The inverse of a 3x3 matrix (wp.mat33, or lane33: every world of a lane group), zero where
    the determinant is 0: Warp's wp.inverse for mat33 (native mat.h: the cofactors, det =
    row 0 . (row 1 x row 2), each cofactor times 1 / det), operation for operation, so a scalar
    world gets bitwise wp.inverse's result (checked on 10^5 random matrices) and a lane the same."""
    c00 = fmul(e33(m, 1, 1), e33(m, 2, 2)) - fmul(e33(m, 1, 2), e33(m, 2, 1))
    c10 = fmul(e33(m, 1, 2), e33(m, 2, 0)) - fmul(e33(m, 1, 0), e33(m, 2, 2))
    c20 = fmul(e33(m, 1, 0), e33(m, 2, 1)) - fmul(e33(m, 1, 1), e33(m, 2, 0))
    c01 = fmul(e33(m, 0, 2), e33(m, 2, 1)) - fmul(e33(m, 0, 1), e33(m, 2, 2))
    c11 = fmul(e33(m, 0, 0), e33(m, 2, 2)) - fmul(e33(m, 0, 2), e33(m, 2, 0))
    c21 = fmul(e33(m, 0, 1), e33(m, 2, 0)) - fmul(e33(m, 0, 0), e33(m, 2, 1))
    c02 = fmul(e33(m, 0, 1), e33(m, 1, 2)) - fmul(e33(m, 0, 2), e33(m, 1, 1))
    c12 = fmul(e33(m, 0, 2), e33(m, 1, 0)) - fmul(e33(m, 0, 0), e33(m, 1, 2))
    c22 = fmul(e33(m, 0, 0), e33(m, 1, 1)) - fmul(e33(m, 0, 1), e33(m, 1, 0))
    det = fmul(e33(m, 0, 0), c00) + fmul(e33(m, 0, 1), c10) + fmul(e33(m, 0, 2), c20)
    r = fdiv(bc(1.0, det), det)
    out = mk33(fmul(c00, r), fmul(c01, r), fmul(c02, r), fmul(c10, r), fmul(c11, r), fmul(c12, r), fmul(c20, r),
               fmul(c21, r), fmul(c22, r))
    return pick33(not_(eq(det, bc(0.0, det))), out, zero33(det))


@wp.func
def rotation_vector(q: wp.quat):
    """The rotation vector [rad] (3,) of the unit quaternion q: its axis times its angle, the
    angle wrapped into (-pi, pi] (MuJoCo's mju_quat2Vel over unit time)."""
    v = wp.vec3(q[0], q[1], q[2])
    s = wp.length(v)
    out = wp.vec3(0.0)
    if s > 0.0:
        angle = 2.0 * wp.atan2(s, q[3])
        if angle > wp.pi:
            angle = angle - 2.0 * wp.pi
        out = v * (angle / s)
    return out


@wp.func
def rotation_vector(q: laneq):
    """``rotation_vector`` of each world of a lane group."""
    r = lane3()
    for i in range(L):
        v = rotation_vector(wp.quat(q[0, i], q[1, i], q[2, i], q[3, i]))
        for k in range(3):
            r[k, i] = v[k]
    return r


@wp.func
def nearer_bound(x: float, lower: float, upper: float):
    """(sign, gap) of the bound of [lower, upper] nearer to x: sign +1 and gap x - lower for the
    lower bound, -1 and upper - x for the upper (a limit row pushes along sign, gap < 0 past it)."""
    sign = 1.0
    gap = x - lower
    if upper - x < x - lower:
        sign = -1.0
        gap = upper - x
    return sign, gap


@wp.func
def nearer_bound(x: lane, lower: float, upper: float):
    """``nearer_bound`` of each world of a lane group (kernels/lanes.py)."""
    sign = lane()
    gap = lane()
    for i in range(L):
        si, gi = nearer_bound(x[i], lower, upper)
        sign[i] = si
        gap[i] = gi
    return sign, gap


@wp.func
def rotation_error(q_err: wp.quat):
    """Rotation vector (axis * angle) [rad] of a small relative rotation, shortest way round."""
    v = wp.vec3(q_err[0], q_err[1], q_err[2])
    if q_err[3] < 0.0:
        v = -v
    return 2.0 * v


@wp.func
def twist_angle(q_rel: wp.quat, axis: wp.vec3):
    """Angle [rad] in (-pi, pi] of the rotation ``q_rel`` about unit ``axis`` (swing ignored)."""
    v = wp.vec3(q_rel[0], q_rel[1], q_rel[2])
    w = q_rel[3]
    s = wp.dot(v, axis)
    if w < 0.0:
        s = -s
        w = -w
    return 2.0 * wp.atan2(s, w)
