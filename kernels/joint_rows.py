"""Joint constraint rows (seed lecture section 4): each joint between a parent body a (or the
world) and a child body b becomes rows in the constraint frame.

* equality rows, solved together as one block (blocks.py), in the joint frame R = (t1, t2, a)
  of the parent side: point rows keep the anchors together, C_lin = R^T (p_b - p_a) (all three
  for ball, hinge and fixed, t1 and t2 for slide); angular rows keep the frames aligned,
  C_ang = R^T theta_err (rotation vector; fixed and slide) or R^T (a_a x a_b) (t1, t2; hinge);
* a limit row (inequality, lambda >= 0) acts on the scalar coordinate q of a hinge or slide;
* a drive row puts the spring, damper, armature and PD drive of that coordinate inside the solve:
  the impulse lambda = -B qd' + b0 with B = k dt^2 + c dt + armature is implicit in the new joint
  velocity qd', which is what keeps stiff drives and large dt stable (seed lecture section 8).

Position error of the equality rows is corrected by the block's soft step (blocks.py); limit
rows push out of a violated bound at the same bias rate.
"""

import warp as wp

from .arrays import ModelArrays, Scratch
from .constants import JOINT_BALL, JOINT_FIXED, JOINT_HINGE, JOINT_SLIDE
from .math import nearer_bound, perp_basis, rotation_error, twist_angle
from .blocks import make_block
from .rows import jacobian_velocity, make_row, row_apply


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
def scalar_jacobian(m: ModelArrays, j: int, xa: wp.transform, xb: wp.transform, ra: wp.vec3, rb: wp.vec3):
    """Jacobian (ja_lin, ja_ang, jb_lin, jb_ang) and position q of hinge or slide coordinate
    ``j``, from the joint's world frames and the arms ra, rb from the COMs to the child anchor."""
    axis = wp.transform_vector(xa, m.joint_axis[j])
    ja_lin = wp.vec3(0.0)
    jb_lin = wp.vec3(0.0)
    ja_ang = -axis
    jb_ang = axis
    q = float(0.0)
    if m.joint_type[j] == JOINT_SLIDE:
        # Arms to the child anchor on both sides: the parent term then also carries the rotation
        # of the axis with the parent (d/dt n = w_a x n).
        ja_lin = -axis
        ja_ang = -wp.cross(ra, axis)
        jb_lin = axis
        jb_ang = wp.cross(rb, axis)
        q = wp.dot(axis, wp.transform_get_translation(xb) - wp.transform_get_translation(xa))
    else:
        q_rel = wp.quat_inverse(wp.transform_get_rotation(xa)) * wp.transform_get_rotation(xb)
        q = twist_angle(q_rel, m.joint_axis[j])
    return ja_lin, ja_ang, jb_lin, jb_ang, q


@wp.func
def joint_arms(m: ModelArrays, s: Scratch, world: int, j: int, xb: wp.transform):
    pb = wp.transform_get_translation(xb)
    return pb - body_com(s, world, m.joint_parent[j]), pb - body_com(s, world, m.joint_child[j])


@wp.func
def joint_scalar_jacobian(
    m: ModelArrays, s: Scratch, body_q: wp.array2d(dtype=wp.transform), world: int, j: int
):
    """Jacobian and position of hinge/slide coordinate ``j`` at the current poses."""
    xa, xb = joint_frames(m, body_q, world, j)
    ra, rb = joint_arms(m, s, world, j, xb)
    return scalar_jacobian(m, j, xa, xb, ra, rb)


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
def prepare_joint(
    m: ModelArrays,
    s: Scratch,
    body_q: wp.array2d(dtype=wp.transform),
    target_q: wp.array2d(dtype=float),
    target_qd: wp.array2d(dtype=float),
    world: int,
    j: int,
    jtype: int,
    dt: float,
    bias_rate: float,
    with_scalar_rows: bool,
):
    """Write the equality block of joint ``j`` (type ``jtype``) into s.blocks[world, j] and, if
    ``with_scalar_rows``, its limit and drive rows; the joint frames are computed once."""
    xa, xb = joint_frames(m, body_q, world, j)
    pa = wp.transform_get_translation(xa)
    pb = wp.transform_get_translation(xb)
    a = m.joint_parent[j]
    b = m.joint_child[j]
    ra, rb = joint_arms(m, s, world, j, xb)
    # The frame is fixed in the parent's joint frame, so it turns continuously with the body and
    # the warm-start impulses (kept in joint coordinates) stay meaningful.
    axis_l = m.joint_axis[j]
    t1l, t2l = perp_basis(axis_l)
    rot = wp.quat_to_matrix(wp.transform_get_rotation(xa)) * wp.matrix_from_cols(t1l, t2l, axis_l)
    rt = wp.transpose(rot)
    c_lin = rt * (pb - pa)
    c_ang = wp.vec3(0.0)
    free_lin = int(-1)
    free_ang = int(-1)
    if jtype == JOINT_HINGE:
        free_ang = 2
        c_ang = rt * wp.cross(wp.transform_vector(xa, axis_l), wp.transform_vector(xb, axis_l))
        c_ang[2] = 0.0
    if jtype == JOINT_SLIDE:
        free_lin = 2
        c_lin[2] = 0.0
    if jtype == JOINT_SLIDE or jtype == JOINT_FIXED:
        q_err = wp.transform_get_rotation(xb) * wp.quat_inverse(wp.transform_get_rotation(xa))
        c_ang = rt * rotation_error(q_err)
    s.blocks[world, j] = make_block(
        a, b, rot, ra, rb,
        body_inv_mass(m, world, a), body_inv_inertia(s, world, a),
        body_inv_mass(m, world, b), body_inv_inertia(s, world, b),
        free_lin, free_ang, jtype == JOINT_BALL,
        -bias_rate * c_lin, -bias_rate * c_ang,
    )
    if with_scalar_rows:
        # Only hinge and slide joints carry limits and drives (the builder checks this).
        lim = m.joint_limited[j] != 0
        drv = m.joint_drive[j] != 0
        if lim or drv:
            ja_lin, ja_ang, jb_lin, jb_ang, q = scalar_jacobian(m, j, xa, xb, ra, rb)
            prepare_scalar_rows(m, s, target_q, target_qd, world, j, m.joint_row_start[j], dt,
                                bias_rate, lim, drv, ja_lin, ja_ang, jb_lin, jb_ang, q)


@wp.func
def prepare_scalar_rows(
    m: ModelArrays,
    s: Scratch,
    target_q: wp.array2d(dtype=float),
    target_qd: wp.array2d(dtype=float),
    world: int,
    j: int,
    r: int,
    dt: float,
    bias_rate: float,
    with_limit: bool,
    with_drive: bool,
    ja_lin: wp.vec3,
    ja_ang: wp.vec3,
    jb_lin: wp.vec3,
    jb_ang: wp.vec3,
    q: float,
):
    """Limit row then drive row of hinge/slide joint ``j`` (coordinate q, Jacobian J), starting
    at row ``r``.

    Reads the joint velocity from s.v / s.w, which must still hold the step-start velocity (the
    armature term resists the change of the joint velocity over the step).
    """
    big = 1.0e30
    if with_limit:
        # Push on the nearer bound only. While q is inside the range the row is speculative: it
        # lets q reach the bound in this step but not cross it (target = -gap / dt, lambda >= 0).
        sign, gap = nearer_bound(q, m.joint_lower[j], m.joint_upper[j])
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
        qd_old = jacobian_velocity(m.joint_parent[j], m.joint_child[j], ja_lin, ja_ang, jb_lin, jb_ang,
                                   world, s.v, s.w)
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


@wp.func
def apply_joint_force(
    m: ModelArrays, s: Scratch, body_q: wp.array2d(dtype=wp.transform), world: int, j: int,
    impulse: float,
):
    """Apply a generalized impulse [N m s or N s] along hinge/slide coordinate ``j``:
    u += M^-1 J^T impulse, through the coordinate's own row."""
    ja_lin, ja_ang, jb_lin, jb_ang, q = joint_scalar_jacobian(m, s, body_q, world, j)
    a = m.joint_parent[j]
    b = m.joint_child[j]
    row = make_row(a, b, ja_lin, ja_ang, jb_lin, jb_ang, body_inv_mass(m, world, a),
                   body_inv_inertia(s, world, a), body_inv_mass(m, world, b),
                   body_inv_inertia(s, world, b), 0.0, 0.0, 0.0, 0.0, 0.0)
    row_apply(row, impulse, world, s.v, s.w)
