"""MJCF equality constraints as joint-space rows of the reduced solver's projected Gauss-Seidel.

MuJoCo's four rigid-body equality types (mjtEq), each a residual r(q) held at zero:

    connect  3 rows  r = p_a - p_b: the anchor point on body a (eq_anchor_a in a's frame) and on
                     body b (eq_anchor_b in b's frame), world coordinates [m]
    weld     6 rows  the connect rows, then r_rot = torquescale * imag(conj(Q_b) Q_a) with
                     Q_a = q_a * eq_quat_a, Q_b = q_b * eq_quat_b (body frames times MuJoCo's
                     relpose, or the two sites' frames) [-]
    joint    1 row   r = x_a - ref_a - poly(x_b - ref_b), poly(y) = c0 + c1 y + ... + c4 y^4,
                     x the hinge / slide coordinate (raw qpos), ref its qpos0 [rad or m]
    tendon   1 row   the same polynomial on fixed tendon lengths, ref = tendon_length0 [m]

(without a second object: r = x_a - ref_a - c0). Their Jacobians are MuJoCo's: the point rows
n . (v(p_a) - v(p_b)) through the tree's per-dof motion vectors (joint_space.body_jacobian_add:
a body's COM velocity is sum_d (cdof_lin_d + cdof_ang_d x (com - origin)) qd_d and
v(p) = v_com + w x (p - com)); the weld's rotation rows 0.5 torquescale imag(conj(Q_b) (0, w_a -
w_b) Q_a); joint and tendon rows e_a - poly'(y) e_b (or the tendon Jacobians).

The soft model is MuJoCo's for equalities (the limit rows' joint_space.soft_reference, with the
equality's solref / solimp): per row aref = -b (J qd) - k d r_i - (Jdot qd)_i and
R = (1 - d) / d diagApprox_i, where d is the impedance of |r| over the whole constraint (the
norm of the 3 or 6 residuals for connect and weld, as MuJoCo's getposdim does), Jdot qd is
taken for connect and weld only (MuJoCo 4: J qacc = aref - Jdot qd; point_bias, rotation_bias),
and diagApprox_i is the translational invweight0 of both bodies (connect, the weld's first 3
rows), the rotational one (the weld's last 3), the dof_invweight0 (joint) or tendon_invweight0
(tendon) of both objects. The row solves
(K + R) lambda = J qd + dt aref - J u without bounds, so the converged impulse is dt times
MuJoCo's equality force. An equality whose eq_active flag is 0 gives inert rows (lambda 0).
"""

# Warp needs float(0.0) / int(1) to declare a local that a branch or loop reassigns (a bare
# literal is a constant): ruff's literal rewrites would break the kernels.
# ruff: noqa: UP018, RUF046

import warp as wp

from .arrays import Scratch, TreeArrays, TreeScratch
from .joint_space import BIG, body_jacobian_add, clear_row, finish_row, inert_row, soft_reference, soft_row

# MuJoCo's mjtEq codes.
EQ_CONNECT = wp.constant(0)
EQ_WELD = wp.constant(1)
EQ_JOINT = wp.constant(2)
EQ_TENDON = wp.constant(3)


@wp.func
def body_pose(body_q: wp.array2d(dtype=wp.transform), world: int, b: int):
    """Body frame of body b (the world frame for b = -1)."""
    x = wp.transform_identity()
    if b >= 0:
        x = body_q[world, b]
    return x


@wp.func
def point_rows(t: TreeArrays, s: Scratch, ts: TreeScratch, world: int, r: int, nv: int, ba: int, pa: wp.vec3,
               bb: int, pb: wp.vec3):
    """Rows r .. r + 2: J = e_k . (v(pa on body ba) - v(pb on body bb)), k = x, y, z (world)."""
    for k in range(3):
        n = wp.vec3(0.0)
        n[k] = 1.0
        clear_row(ts, world, r + k, nv)
        # n . (w x (p - com)) = w . ((p - com) x n): the point's lever arm enters the angular part.
        if ba >= 0:
            body_jacobian_add(t, s, ts, world, r + k, ba, n, wp.cross(pa - s.com[world, ba], n))
        if bb >= 0:
            body_jacobian_add(t, s, ts, world, r + k, bb, -n, -wp.cross(pb - s.com[world, bb], n))


@wp.func
def point_bias(ts: TreeScratch, world: int, b: int, p: wp.vec3, gravity: wp.vec3):
    """Jdot qd of the world point p fixed on body b: its acceleration at qacc = 0, a_o + alpha x
    (p - o) + w x v_p from the body's bias acceleration (ts.cacc, about the tree origin o, less
    the -g the tree's base is given) and velocity (ts.cvel). Zero on the world (b = -1)."""
    out = wp.vec3(0.0)
    if b >= 0:
        r = p - ts.origin[world, b]
        w = ts.cvel_ang[world, b]
        v_p = ts.cvel_lin[world, b] + wp.cross(w, r)
        out = ts.cacc_lin[world, b] + gravity + wp.cross(ts.cacc_ang[world, b], r) + wp.cross(w, v_p)
    return out


@wp.func
def body_rates(ts: TreeScratch, world: int, b: int):
    """(angular velocity, bias angular acceleration) of body b, world axes (zeros for the world)."""
    w = wp.vec3(0.0)
    a = wp.vec3(0.0)
    if b >= 0:
        w = ts.cvel_ang[world, b]
        a = ts.cacc_ang[world, b]
    return w, a


@wp.func
def rotation_bias(ts: TreeScratch, world: int, ba: int, qa: wp.quat, bb: int, qb: wp.quat, scale: float):
    """Jdot qd of the weld's rotation rows: d/dt of 0.5 s imag(conj(Qb) (0, dw) Qa) at qacc = 0,
    with dw = w_a - w_b, Qa' = 0.5 (0, w_a) Qa and conj(Qb)' = -0.5 conj(Qb) (0, w_b):
    0.5 s imag(conj(Qb) X Qa), X = (0, dalpha) + 0.5 ((0, dw)(0, w_a) - (0, w_b)(0, dw)) =
    (dalpha + 0.5 dw x (w_a + w_b), -0.5 |dw|^2) (vector, scalar part)."""
    wa, aa = body_rates(ts, world, ba)
    wb, ab = body_rates(ts, world, bb)
    dw = wa - wb
    xv = aa - ab + 0.5 * wp.cross(dw, wa + wb)
    x = wp.quat(xv[0], xv[1], xv[2], -0.5 * wp.dot(dw, dw))
    e = wp.quat_inverse(qb) * x * qa
    return 0.5 * scale * wp.vec3(e[0], e[1], e[2])


@wp.func
def rotation_rows(t: TreeArrays, ts: TreeScratch, s: Scratch, world: int, r: int, nv: int, ba: int, qa: wp.quat,
                  bb: int, qb: wp.quat, scale: float):
    """Rows r .. r + 2 of a weld: J_k = 0.5 scale imag(conj(qb) (0, w_a - w_b) qa)_k, linear in
    the world angular velocities, so row k's angular Jacobian is row k of the 3x3 map G with
    columns G e_j = imag(conj(qb) (e_j, 0) qa)."""
    qbi = wp.quat_inverse(qb)
    c0 = qbi * wp.quat(1.0, 0.0, 0.0, 0.0) * qa
    c1 = qbi * wp.quat(0.0, 1.0, 0.0, 0.0) * qa
    c2 = qbi * wp.quat(0.0, 0.0, 1.0, 0.0) * qa
    zero = wp.vec3(0.0)
    for k in range(3):
        g = 0.5 * scale * wp.vec3(c0[k], c1[k], c2[k])
        clear_row(ts, world, r + k, nv)
        if ba >= 0:
            body_jacobian_add(t, s, ts, world, r + k, ba, zero, g)
        if bb >= 0:
            body_jacobian_add(t, s, ts, world, r + k, bb, zero, -g)


@wp.func
def scalar_value(t: TreeArrays, ts: TreeScratch, q: wp.array2d(dtype=float), world: int, kind: int, obj: int):
    """Coordinate of joint obj (EQ_JOINT) or length of fixed tendon obj (EQ_TENDON)."""
    x = float(0.0)
    if kind == EQ_JOINT:
        x = q[world, t.jnt_qadr[obj]]
    else:
        x = ts.ten_length[world, obj]
    return x


@wp.func
def scalar_jacobian_add(t: TreeArrays, ts: TreeScratch, world: int, r: int, nv: int, kind: int, obj: int,
                        scale: float):
    """J_r += scale * d(value of obj)/dq: e_dof for a joint, the tendon's Jacobian row
    (ts.ten_jacobian: constant for a fixed tendon, the step start's for a spatial one)."""
    if kind == EQ_JOINT:
        d = t.jnt_dadr[obj]
        ts.jac[world, r, d] = ts.jac[world, r, d] + scale
    else:
        for d in range(nv):
            ts.jac[world, r, d] = ts.jac[world, r, d] + scale * ts.ten_jacobian[world, obj, d]


@wp.func
def prepare_equality_rows(t: TreeArrays, s: Scratch, ts: TreeScratch, q: wp.array2d(dtype=float),
                          qd: wp.array2d(dtype=float), body_q: wp.array2d(dtype=wp.transform), world: int,
                          nv: int, dt: float, row0: int, gravity: wp.vec3):
    """The equality rows (row0 + t.eq_row[e] ...) of the step: residuals and Jacobians at the
    step-start state (body_q from forward kinematics, s.com from load_body, ts.ten_length and
    the cdof vectors of tree_motion), jv0 = J qd of the step-start velocity qd, MuJoCo's soft
    reference and regularizer (module docstring), no bounds."""
    for e in range(t.eq_type.shape[0]):
        kind = t.eq_type[e]
        r0 = row0 + t.eq_row[e]
        n = int(1)
        if kind == EQ_CONNECT:
            n = 3
        elif kind == EQ_WELD:
            n = 6
        if t.eq_active[world, e] == 0:
            for i in range(n):
                s.rows[world, r0 + i] = inert_row()
                s.lam[world, r0 + i] = 0.0
            continue
        res = wp.vec3(0.0)  # residual of rows 0..2 (the only ones of connect, joint, tendon)
        res_rot = wp.vec3(0.0)  # residual of the weld's rotation rows
        bias = wp.vec3(0.0)  # Jdot qd of rows 0..2 and of the rotation rows
        bias_rot = wp.vec3(0.0)
        if kind == EQ_CONNECT or kind == EQ_WELD:
            ba = t.eq_body_a[e]
            bb = t.eq_body_b[e]
            xa = body_pose(body_q, world, ba)
            xb = body_pose(body_q, world, bb)
            pa = wp.transform_point(xa, t.eq_anchor_a[e])
            pb = wp.transform_point(xb, t.eq_anchor_b[e])
            res = pa - pb
            point_rows(t, s, ts, world, r0, nv, ba, pa, bb, pb)
            bias = point_bias(ts, world, ba, pa, gravity) - point_bias(ts, world, bb, pb, gravity)
            if kind == EQ_WELD:
                qa = wp.transform_get_rotation(xa) * t.eq_quat_a[e]
                qb = wp.transform_get_rotation(xb) * t.eq_quat_b[e]
                err = wp.quat_inverse(qb) * qa
                scale = t.eq_torquescale[e]
                res_rot = scale * wp.vec3(err[0], err[1], err[2])
                rotation_rows(t, ts, s, world, r0 + 3, nv, ba, qa, bb, qb, scale)
                bias_rot = rotation_bias(ts, world, ba, qa, bb, qb, scale)
        else:
            ref = t.eq_ref[e]
            c = t.eq_poly[e]
            clear_row(ts, world, r0, nv)
            res0 = scalar_value(t, ts, q, world, kind, t.eq_obj_a[e]) - ref[0] - c[0]
            scalar_jacobian_add(t, ts, world, r0, nv, kind, t.eq_obj_a[e], 1.0)
            ob = t.eq_obj_b[e]
            if ob >= 0:
                y = scalar_value(t, ts, q, world, kind, ob) - ref[1]
                res0 = res0 - y * (c[1] + y * (c[2] + y * (c[3] + y * c[4])))
                deriv = c[1] + y * (2.0 * c[2] + y * (3.0 * c[3] + y * 4.0 * c[4]))
                scalar_jacobian_add(t, ts, world, r0, nv, kind, ob, -deriv)
            res = wp.vec3(res0, 0.0, 0.0)
        # MuJoCo's impedance of a connect or weld reads the norm of all its residuals; b does
        # not depend on it. soft_reference gives -b jv at zero violation and -k d(x) x (with
        # R / diagApprox = (1 - d) / d) at violation x and zero velocity, so per row
        # aref_i = -b jv0_i - k d(x) r_i without a second copy of MuJoCo's formulas.
        x = wp.sqrt(wp.dot(res, res) + wp.dot(res_rot, res_rot))
        solref = t.eq_solref[e]
        solimp = t.eq_solimp[e]
        a_x, rho = soft_reference(solref, solimp, x, 0.0, 1.0, dt, t.refsafe)
        minus_b, _unused = soft_reference(solref, solimp, 0.0, 1.0, 1.0, dt, t.refsafe)
        kd = float(0.0)
        if x > 1.0e-30:
            kd = -a_x / x
        diag = t.eq_invweight[e]
        for i in range(n):
            row = r0 + i
            ri = float(0.0)
            bi = float(0.0)
            di = diag[0]
            if i < 3:
                ri = res[i]
                bi = bias[i]
            else:
                ri = res_rot[i - 3]
                bi = bias_rot[i - 3]
                di = diag[1]
            k = finish_row(t, ts, world, row, nv)
            r = inert_row()
            if k > 1.0e-12:
                jv0 = float(0.0)
                for d in range(nv):
                    jv0 += ts.jac[world, row, d] * qd[world, d]
                # MuJoCo (4.x) takes the Jacobian's rate into the reference of connect and weld
                # rows: J qacc = aref - Jdot qd (computation/index.rst, "omission ... introduces a
                # velocity-dependent bias"). Without it a welded box swinging on a hinge drifted
                # 1.2 cm from MuJoCo in 1 s at dt = 2 ms, with the solve converged.
                aref = minus_b * jv0 - kd * ri - bi
                r = soft_row(r, k, jv0, aref, wp.max(1.0e-15, rho * di), dt)
                r.lo = -BIG
                r.hi = BIG
            else:
                s.lam[world, row] = 0.0
            s.rows[world, row] = r


@wp.func
def equality_residuals(t: TreeArrays, ts: TreeScratch, q: wp.array2d(dtype=float),
                       body_q: wp.array2d(dtype=wp.transform), out: wp.array2d(dtype=float), world: int):
    """Residuals of every equality (active or not) at the state (q, body_q), MuJoCo's efc_pos
    layout: out[world, t.eq_row[e] + i] [m, -, rad or m]."""
    for e in range(t.eq_type.shape[0]):
        kind = t.eq_type[e]
        r0 = t.eq_row[e]
        if kind == EQ_CONNECT or kind == EQ_WELD:
            xa = body_pose(body_q, world, t.eq_body_a[e])
            xb = body_pose(body_q, world, t.eq_body_b[e])
            res = wp.transform_point(xa, t.eq_anchor_a[e]) - wp.transform_point(xb, t.eq_anchor_b[e])
            for i in range(3):
                out[world, r0 + i] = res[i]
            if kind == EQ_WELD:
                qa = wp.transform_get_rotation(xa) * t.eq_quat_a[e]
                qb = wp.transform_get_rotation(xb) * t.eq_quat_b[e]
                err = wp.quat_inverse(qb) * qa
                for i in range(3):
                    out[world, r0 + 3 + i] = t.eq_torquescale[e] * err[i]
        else:
            ref = t.eq_ref[e]
            c = t.eq_poly[e]
            v = scalar_value(t, ts, q, world, kind, t.eq_obj_a[e]) - ref[0] - c[0]
            ob = t.eq_obj_b[e]
            if ob >= 0:
                y = scalar_value(t, ts, q, world, kind, ob) - ref[1]
                v = v - y * (c[1] + y * (c[2] + y * (c[3] + y * c[4])))
            out[world, r0] = v


@wp.kernel(enable_backward=False)
def equality_residual_kernel(t: TreeArrays, ts: TreeScratch, q: wp.array2d(dtype=float),
                             body_q: wp.array2d(dtype=wp.transform), out: wp.array2d(dtype=float)):
    """out (W, NER): equality_residuals of each world (body_q and ts.ten_length must be those of
    q: run the solver's forward first)."""
    world = wp.tid()
    equality_residuals(t, ts, q, body_q, out, world)
