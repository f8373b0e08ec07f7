"""Joint constraint rows (seed lecture section 4): each joint between a parent body a (or the
world) and a child body b becomes rows in the constraint frame.

* point rows keep the two anchors together: C = n . (p_b - p_a) for n along world x, y, z
  (or the two directions normal to a slide axis);
* angular rows keep the frames aligned: C = n . theta_err (fixed, slide) or n . (a_a x a_b) for
  the two directions normal to a hinge axis;
* a limit row (inequality, lambda >= 0) acts on the scalar coordinate q of a hinge or slide;
* a drive row puts the spring, damper, armature and PD drive of that coordinate inside the solve:
  the impulse lambda = -B qd' + b0 with B = k dt^2 + c dt + armature is implicit in the new joint
  velocity qd', which is what keeps stiff drives and large dt stable (seed lecture section 8).

Position drift is corrected with a Baumgarte bias (target = -erp C / dt) that the relax pass then
removes from the velocity, so the correction moves positions without injecting kinetic energy.
"""

import warp as wp

from .arrays import ModelArrays, Scratch
from .constants import JOINT_BALL, JOINT_FIXED, JOINT_HINGE, JOINT_SLIDE
from .math import perp_basis, rotation_error, twist_angle
from .rows import make_row


@wp.func
def body_pose(body_q: wp.array2d(dtype=wp.transform), world: int, b: int):
    if b < 0:
        return wp.transform_identity()
    return body_q[world, b]


@wp.func
def body_com(s: Scratch, world: int, b: int):
    if b < 0:
        return wp.vec3(0.0)
    return s.com[world, b]


@wp.func
def body_inv_mass(m: ModelArrays, world: int, b: int):
    if b < 0:
        return 0.0
    return m.body_inv_mass[world, b]


@wp.func
def body_inv_inertia(s: Scratch, world: int, b: int):
    if b < 0:
        return wp.mat33(0.0)
    return s.inv_inertia[world, b]


@wp.func
def joint_frames(m: ModelArrays, body_q: wp.array2d(dtype=wp.transform), world: int, j: int):
    """World frames of the joint on the parent side and on the child side."""
    xa = body_pose(body_q, world, m.joint_parent[j]) * m.joint_X_p[j]
    xb = body_pose(body_q, world, m.joint_child[j]) * m.joint_X_c[j]
    return xa, xb


@wp.func
def joint_scalar_jacobian(
    m: ModelArrays, s: Scratch, body_q: wp.array2d(dtype=wp.transform), world: int, j: int
):
    """Jacobian (ja_lin, ja_ang, jb_lin, jb_ang) and position q of a hinge or slide coordinate."""
    xa, xb = joint_frames(m, body_q, world, j)
    axis = wp.transform_vector(xa, m.joint_axis[j])
    ja_lin = wp.vec3(0.0)
    jb_lin = wp.vec3(0.0)
    ja_ang = -axis
    jb_ang = axis
    q = float(0.0)
    if m.joint_type[j] == JOINT_SLIDE:
        pb = wp.transform_get_translation(xb)
        d = pb - wp.transform_get_translation(xa)
        # Arms to the child anchor on both sides: the parent term then also carries the rotation
        # of the axis with the parent (d/dt n = w_a x n).
        ra = pb - body_com(s, world, m.joint_parent[j])
        rb = pb - body_com(s, world, m.joint_child[j])
        ja_lin = -axis
        ja_ang = -wp.cross(ra, axis)
        jb_lin = axis
        jb_ang = wp.cross(rb, axis)
        q = wp.dot(axis, d)
    else:
        q_rel = wp.quat_inverse(wp.transform_get_rotation(xa)) * wp.transform_get_rotation(xb)
        q = twist_angle(q_rel, m.joint_axis[j])
    return ja_lin, ja_ang, jb_lin, jb_ang, q


@wp.func
def write_row(
    m: ModelArrays,
    s: Scratch,
    world: int,
    j: int,
    r: int,
    ja_lin: wp.vec3,
    ja_ang: wp.vec3,
    jb_lin: wp.vec3,
    jb_ang: wp.vec3,
    gamma: float,
    target: float,
    target_relax: float,
    lo: float,
    hi: float,
):
    a = m.joint_parent[j]
    b = m.joint_child[j]
    s.rows[world, r] = make_row(
        a,
        b,
        ja_lin,
        ja_ang,
        jb_lin,
        jb_ang,
        body_inv_mass(m, world, a),
        body_inv_inertia(s, world, a),
        body_inv_mass(m, world, b),
        body_inv_inertia(s, world, b),
        gamma,
        target,
        target_relax,
        lo,
        hi,
    )


@wp.func
def write_equality_row(
    m: ModelArrays,
    s: Scratch,
    world: int,
    j: int,
    r: int,
    ja_lin: wp.vec3,
    ja_ang: wp.vec3,
    jb_lin: wp.vec3,
    jb_ang: wp.vec3,
    c: float,
    bias_rate: float,
):
    big = 1.0e30
    write_row(m, s, world, j, r, ja_lin, ja_ang, jb_lin, jb_ang, 0.0, -bias_rate * c, 0.0, -big, big)


@wp.func
def write_point_row(
    m: ModelArrays, s: Scratch, world: int, j: int, r: int, n: wp.vec3, ra: wp.vec3, rb: wp.vec3,
    d: wp.vec3, bias_rate: float,
):
    write_equality_row(
        m, s, world, j, r, -n, -wp.cross(ra, n), n, wp.cross(rb, n), wp.dot(n, d), bias_rate
    )


@wp.func
def write_angular_row(
    m: ModelArrays, s: Scratch, world: int, j: int, r: int, n: wp.vec3, err: wp.vec3, bias_rate: float
):
    z = wp.vec3(0.0)
    write_equality_row(m, s, world, j, r, z, -n, z, n, wp.dot(n, err), bias_rate)


@wp.func
def prepare_joint(
    m: ModelArrays,
    s: Scratch,
    body_q: wp.array2d(dtype=wp.transform),
    world: int,
    j: int,
    jtype: int,
    bias_rate: float,
):
    """Write the equality rows of joint ``j`` (type ``jtype``) starting at its row_start."""
    xa, xb = joint_frames(m, body_q, world, j)
    pa = wp.transform_get_translation(xa)
    pb = wp.transform_get_translation(xb)
    d = pb - pa
    ra = pb - body_com(s, world, m.joint_parent[j])
    rb = pb - body_com(s, world, m.joint_child[j])
    r = m.joint_row_start[j]
    ex = wp.vec3(1.0, 0.0, 0.0)
    ey = wp.vec3(0.0, 1.0, 0.0)
    ez = wp.vec3(0.0, 0.0, 1.0)
    # Directions normal to a hinge or slide axis are fixed in the parent's joint frame, so they
    # turn continuously with the body and the warm-start impulses stay meaningful.
    t1l, t2l = perp_basis(m.joint_axis[j])
    t1 = wp.transform_vector(xa, t1l)
    t2 = wp.transform_vector(xa, t2l)
    if jtype == JOINT_SLIDE:
        write_point_row(m, s, world, j, r, t1, ra, rb, d, bias_rate)
        write_point_row(m, s, world, j, r + 1, t2, ra, rb, d, bias_rate)
        r += 2
    else:
        write_point_row(m, s, world, j, r, ex, ra, rb, d, bias_rate)
        write_point_row(m, s, world, j, r + 1, ey, ra, rb, d, bias_rate)
        write_point_row(m, s, world, j, r + 2, ez, ra, rb, d, bias_rate)
        r += 3
    if jtype == JOINT_HINGE:
        axis_a = wp.transform_vector(xa, m.joint_axis[j])
        axis_b = wp.transform_vector(xb, m.joint_axis[j])
        err = wp.cross(axis_a, axis_b)
        write_angular_row(m, s, world, j, r, t1, err, bias_rate)
        write_angular_row(m, s, world, j, r + 1, t2, err, bias_rate)
    if jtype == JOINT_SLIDE or jtype == JOINT_FIXED:
        q_err = wp.transform_get_rotation(xb) * wp.quat_inverse(wp.transform_get_rotation(xa))
        err = rotation_error(q_err)
        write_angular_row(m, s, world, j, r, ex, err, bias_rate)
        write_angular_row(m, s, world, j, r + 1, ey, err, bias_rate)
        write_angular_row(m, s, world, j, r + 2, ez, err, bias_rate)


@wp.func
def scalar_velocity(
    ja_lin: wp.vec3, ja_ang: wp.vec3, jb_lin: wp.vec3, jb_ang: wp.vec3, a: int, b: int, world: int,
    v: wp.array2d(dtype=wp.vec3), w: wp.array2d(dtype=wp.vec3),
):
    qd = float(0.0)
    if a >= 0:
        qd += wp.dot(ja_lin, v[world, a]) + wp.dot(ja_ang, w[world, a])
    if b >= 0:
        qd += wp.dot(jb_lin, v[world, b]) + wp.dot(jb_ang, w[world, b])
    return qd


@wp.func
def prepare_scalar_rows(
    m: ModelArrays,
    s: Scratch,
    body_q: wp.array2d(dtype=wp.transform),
    target_q: wp.array2d(dtype=float),
    target_qd: wp.array2d(dtype=float),
    world: int,
    j: int,
    r: int,
    dt: float,
    bias_rate: float,
    with_limit: bool,
    with_drive: bool,
):
    """Limit row then drive row of hinge/slide joint ``j``, starting at row ``r``.

    Reads the joint velocity from s.v / s.w, which must still hold the step-start velocity (the
    armature term resists the change of the joint velocity over the step).
    """
    ja_lin, ja_ang, jb_lin, jb_ang, q = joint_scalar_jacobian(m, s, body_q, world, j)
    big = 1.0e30
    if with_limit:
        # Push on the nearer bound only. While q is inside the range the row is speculative: it
        # lets q reach the bound in this step but not cross it (target = -gap / dt, lambda >= 0).
        lower = m.joint_lower[j]
        upper = m.joint_upper[j]
        sign = 1.0
        gap = q - lower
        if upper - q < q - lower:
            sign = -1.0
            gap = upper - q
        target = -gap / dt
        target_relax = target
        if gap < 0.0:
            target = -bias_rate * gap
            target_relax = 0.0
        write_row(
            m, s, world, j, r, sign * ja_lin, sign * ja_ang, sign * jb_lin, sign * jb_ang, 0.0,
            target, target_relax, 0.0, big,
        )
        r += 1
    if with_drive:
        qd_old = scalar_velocity(
            ja_lin, ja_ang, jb_lin, jb_ang, m.joint_parent[j], m.joint_child[j], world, s.v, s.w
        )
        ks = m.joint_stiffness[world, j]
        ke = m.joint_target_ke[world, j]
        kd = m.joint_target_kd[world, j]
        arm = m.joint_armature[world, j]
        k_tot = ks + ke
        c_tot = m.joint_damping[world, j] + kd
        # lambda = -dt [k_tot (q + dt qd') - ks q_s - ke q_t] - dt [c_tot qd' - kd qd_t]
        #          - arm (qd' - qd_old) = -B qd' + b0
        bb = k_tot * dt * dt + c_tot * dt + arm
        b0 = (
            -dt * (k_tot * q - ks * m.joint_spring_ref[world, j] - ke * target_q[world, j])
            + dt * kd * target_qd[world, j]
            + arm * qd_old
        )
        gamma = 0.0
        target = 0.0
        if bb > 0.0:
            gamma = 1.0 / bb
            target = b0 / bb
            write_row(m, s, world, j, r, ja_lin, ja_ang, jb_lin, jb_ang, gamma, target, target, -big, big)
        else:
            # No spring, damper or armature in this world: an inert row (inv_k = 0).
            write_row(m, s, world, j, r, ja_lin, ja_ang, jb_lin, jb_ang, 0.0, 0.0, 0.0, 0.0, 0.0)
