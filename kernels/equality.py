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

Written with kernels/lanes.py's operations (``typing.Any`` arguments), so the one-world-per-thread
kernel and the lane kernel (kernels/reduced_lanes.py, eq_active as a 0 / 1 lane) call the same
functions; ``equality_residuals`` (host reads) stays scalar.
"""

# Warp needs float(0.0) / int(1) to declare a local that a branch or loop reassigns (a bare
# literal is a constant): ruff's literal rewrites would break the kernels.
# ruff: noqa: UP018, RUF046

from typing import Any

import warp as wp

from .arrays import TreeArrays, TreeScratch
from .joint_space import BIG, blank_row, body_jacobian_add, clear_row, finish_row, keep_row, soft_reference, soft_row
from .lanes import (any_, bc, bc3, bcq, both, cross3, dot3, fdiv, fmul, gt, max_, mk3, mkq, on_, pick, qinv, qmul,
                    sqrt_, xident, xpoint, xrot, zero3)

# MuJoCo's mjtEq codes.
EQ_CONNECT = wp.constant(0)
EQ_WELD = wp.constant(1)
EQ_JOINT = wp.constant(2)
EQ_TENDON = wp.constant(3)


@wp.func
def body_pose(body_q: Any, world: int, b: int, like: Any):
    """Body frame of body b (the world frame for b = -1)."""
    x = xident(like)
    if b >= 0:
        x = body_q[world, b]
    return x


@wp.func
def point_rows(t: Any, s: Any, ts: Any, world: int, r: int, nv: int, ba: int, pa: Any, bb: int, pb: Any):
    """Rows r .. r + 2: J = e_k . (v(pa on body ba) - v(pb on body bb)), k = x, y, z (world)."""
    for k in range(3):
        e = wp.vec3(0.0)
        e[k] = 1.0
        n = bc3(e, pa[0])
        clear_row(ts, world, r + k, nv)
        # n . (w x (p - com)) = w . ((p - com) x n): the point's lever arm enters the angular part.
        if ba >= 0:
            body_jacobian_add(t, s, ts, world, r + k, ba, n, cross3(pa - s.com[world, ba], n))
        if bb >= 0:
            body_jacobian_add(t, s, ts, world, r + k, bb, -n, -cross3(pb - s.com[world, bb], n))


@wp.func
def point_bias(ts: Any, world: int, b: int, p: Any, gravity: Any):
    """Jdot qd of the world point p fixed on body b: its acceleration at qacc = 0, a_o + alpha x
    (p - o) + w x v_p from the body's bias acceleration (ts.cacc, about the tree origin o, less
    the -g the tree's base is given) and velocity (ts.cvel). Zero on the world (b = -1)."""
    out = zero3(p[0])
    if b >= 0:
        r = p - ts.origin[world, b]
        w = ts.cvel_ang[world, b]
        v_p = ts.cvel_lin[world, b] + cross3(w, r)
        out = ts.cacc_lin[world, b] + gravity + cross3(ts.cacc_ang[world, b], r) + cross3(w, v_p)
    return out


@wp.func
def body_rates(ts: Any, world: int, b: int, like: Any):
    """(angular velocity, bias angular acceleration) of body b, world axes (zeros for the world)."""
    w = zero3(like)
    a = zero3(like)
    if b >= 0:
        w = ts.cvel_ang[world, b]
        a = ts.cacc_ang[world, b]
    return w, a


@wp.func
def rotation_bias(ts: Any, world: int, ba: int, qa: Any, bb: int, qb: Any, scale: float):
    """Jdot qd of the weld's rotation rows: d/dt of 0.5 s imag(conj(Qb) (0, dw) Qa) at qacc = 0,
    with dw = w_a - w_b, Qa' = 0.5 (0, w_a) Qa and conj(Qb)' = -0.5 conj(Qb) (0, w_b):
    0.5 s imag(conj(Qb) X Qa), X = (0, dalpha) + 0.5 ((0, dw)(0, w_a) - (0, w_b)(0, dw)) =
    (dalpha + 0.5 dw x (w_a + w_b), -0.5 |dw|^2) (vector, scalar part)."""
    wa, aa = body_rates(ts, world, ba, qa[0])
    wb, ab = body_rates(ts, world, bb, qa[0])
    dw = wa - wb
    xv = aa - ab + cross3(dw, wa + wb) * 0.5
    x = mkq(xv[0], xv[1], xv[2], dot3(dw, dw) * -0.5)
    e = qmul(qmul(qinv(qb), x), qa)
    return mk3(e[0], e[1], e[2]) * (0.5 * scale)


@wp.func
def rotation_rows(t: Any, ts: Any, s: Any, world: int, r: int, nv: int, ba: int, qa: Any, bb: int, qb: Any,
                  scale: float):
    """Rows r .. r + 2 of a weld: J_k = 0.5 scale imag(conj(qb) (0, w_a - w_b) qa)_k, linear in
    the world angular velocities, so row k's angular Jacobian is row k of the 3x3 map G with
    columns G e_j = imag(conj(qb) (e_j, 0) qa)."""
    like = qa[0]
    qbi = qinv(qb)
    c0 = qmul(qmul(qbi, bcq(wp.quat(1.0, 0.0, 0.0, 0.0), like)), qa)
    c1 = qmul(qmul(qbi, bcq(wp.quat(0.0, 1.0, 0.0, 0.0), like)), qa)
    c2 = qmul(qmul(qbi, bcq(wp.quat(0.0, 0.0, 1.0, 0.0), like)), qa)
    zero = zero3(like)
    for k in range(3):
        g = mk3(c0[k], c1[k], c2[k]) * (0.5 * scale)
        clear_row(ts, world, r + k, nv)
        if ba >= 0:
            body_jacobian_add(t, s, ts, world, r + k, ba, zero, g)
        if bb >= 0:
            body_jacobian_add(t, s, ts, world, r + k, bb, zero, -g)


@wp.func
def scalar_value(t: Any, ts: Any, q: Any, world: int, kind: int, obj: int):
    """Coordinate of joint obj (EQ_JOINT) or length of fixed tendon obj (EQ_TENDON)."""
    x = q[world, 0]
    if kind == EQ_JOINT:
        x = q[world, t.jnt_qadr[obj]]
    else:
        x = ts.ten_length[world, obj]
    return x


@wp.func
def scalar_jacobian_add(t: Any, ts: Any, world: int, r: int, nv: int, kind: int, obj: int, scale: Any):
    """J_r += scale * d(value of obj)/dq: e_dof for a joint, the tendon's Jacobian row
    (ts.ten_jacobian: constant for a fixed tendon, the step start's for a spatial one)."""
    if kind == EQ_JOINT:
        d = t.jnt_dadr[obj]
        ts.jac[world, r, d] = ts.jac[world, r, d] + scale
    else:
        for d in range(nv):
            ts.jac[world, r, d] = ts.jac[world, r, d] + fmul(scale, ts.ten_jacobian[world, obj, d])


@wp.func
def prepare_equality_rows(t: Any, s: Any, ts: Any, q: Any, qd: Any, body_q: Any, world: int, nv: int, dt: float,
                          row0: int, gravity: Any):
    """The equality rows (row0 + t.eq_row[e] ...) of the step: residuals and Jacobians at the
    step-start state (body_q from forward kinematics, s.com from load_body, ts.ten_length and
    the cdof vectors of tree_motion), jv0 = J qd of the step-start velocity qd, MuJoCo's soft
    reference and regularizer (module docstring), no bounds. A lane group computes an equality
    when some lane has it active and keeps inert rows (lambda 0) in the others."""
    like = gravity[0]
    zero = bc(0.0, like)
    for e in range(t.eq_type.shape[0]):
        kind = t.eq_type[e]
        r0 = row0 + t.eq_row[e]
        n = int(1)
        if kind == EQ_CONNECT:
            n = 3
        elif kind == EQ_WELD:
            n = 6
        act = on_(t.eq_active[world, e])
        if not any_(act):
            for i in range(n):
                s.rows[world, r0 + i] = blank_row(like)
                s.lam[world, r0 + i] = zero
            continue
        res = zero3(like)  # residual of rows 0..2 (the only ones of connect, joint, tendon)
        res_rot = zero3(like)  # residual of the weld's rotation rows
        bias = zero3(like)  # Jdot qd of rows 0..2 and of the rotation rows
        bias_rot = zero3(like)
        if kind == EQ_CONNECT or kind == EQ_WELD:
            ba = t.eq_body_a[e]
            bb = t.eq_body_b[e]
            xa = body_pose(body_q, world, ba, like)
            xb = body_pose(body_q, world, bb, like)
            pa = xpoint(xa, t.eq_anchor_a[e])
            pb = xpoint(xb, t.eq_anchor_b[e])
            res = pa - pb
            point_rows(t, s, ts, world, r0, nv, ba, pa, bb, pb)
            bias = point_bias(ts, world, ba, pa, gravity) - point_bias(ts, world, bb, pb, gravity)
            if kind == EQ_WELD:
                qa = qmul(xrot(xa), bcq(t.eq_quat_a[e], like))
                qb = qmul(xrot(xb), bcq(t.eq_quat_b[e], like))
                err = qmul(qinv(qb), qa)
                scale = t.eq_torquescale[e]
                res_rot = mk3(err[0], err[1], err[2]) * scale
                rotation_rows(t, ts, s, world, r0 + 3, nv, ba, qa, bb, qb, scale)
                bias_rot = rotation_bias(ts, world, ba, qa, bb, qb, scale)
        else:
            ref = t.eq_ref[e]
            c = t.eq_poly[e]
            clear_row(ts, world, r0, nv)
            res0 = scalar_value(t, ts, q, world, kind, t.eq_obj_a[e]) - bc(ref[0], like) - bc(c[0], like)
            scalar_jacobian_add(t, ts, world, r0, nv, kind, t.eq_obj_a[e], bc(1.0, like))
            ob = t.eq_obj_b[e]
            if ob >= 0:
                y = scalar_value(t, ts, q, world, kind, ob) - bc(ref[1], like)
                poly = bc(c[1], like) + fmul(y, bc(c[2], like) + fmul(y, bc(c[3], like) + y * c[4]))
                res0 = res0 - fmul(y, poly)
                deriv = bc(c[1], like) + fmul(y, bc(2.0 * c[2], like) + fmul(y, bc(3.0 * c[3], like)
                                                                           + y * 4.0 * c[4]))
                scalar_jacobian_add(t, ts, world, r0, nv, kind, ob, -deriv)
            res = mk3(res0, zero, zero)
        # MuJoCo's impedance of a connect or weld reads the norm of all its residuals; b does
        # not depend on it. soft_reference gives -b jv at zero violation and -k d(x) x (with
        # R / diagApprox = (1 - d) / d) at violation x and zero velocity, so per row
        # aref_i = -b jv0_i - k d(x) r_i without a second copy of MuJoCo's formulas.
        x = sqrt_(dot3(res, res) + dot3(res_rot, res_rot))
        solref = t.eq_solref[e]
        solimp = t.eq_solimp[e]
        a_x, rho = soft_reference(solref, solimp, x, zero, 1.0, dt, t.refsafe)
        minus_b, _unused = soft_reference(solref, solimp, 0.0, 1.0, 1.0, dt, t.refsafe)
        big = gt(x, bc(1.0e-30, like))
        kd = pick(big, fdiv(-a_x, pick(big, x, bc(1.0, like))), zero)
        diag = t.eq_invweight[e]
        for i in range(n):
            row = r0 + i
            ri = zero
            bi = zero
            di = diag[0]
            if i < 3:
                ri = res[i]
                bi = bias[i]
            else:
                ri = res_rot[i - 3]
                bi = bias_rot[i - 3]
                di = diag[1]
            k = finish_row(t, ts, world, row, nv)
            r = blank_row(like)
            on = both(act, gt(k, bc(1.0e-12, like)))
            if any_(on):
                jv0 = zero
                for d in range(nv):
                    jv0 = jv0 + fmul(ts.jac[world, row, d], qd[world, d])
                # MuJoCo (4.x) takes the Jacobian's rate into the reference of connect and weld
                # rows: J qacc = aref - Jdot qd (computation/index.rst, "omission ... introduces a
                # velocity-dependent bias"). Without it a welded box swinging on a hinge drifted
                # 1.2 cm from MuJoCo in 1 s at dt = 2 ms, with the solve converged.
                aref = jv0 * minus_b - fmul(kd, ri) - bi
                active = soft_row(blank_row(like), k, jv0, aref, max_(bc(1.0e-15, like), rho * di), dt)
                active.lo = bc(-BIG, like)
                active.hi = bc(BIG, like)
                r = keep_row(on, active, r)
            s.lam[world, row] = pick(on, s.lam[world, row], zero)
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
            xa = body_pose(body_q, world, t.eq_body_a[e], float(0.0))
            xb = body_pose(body_q, world, t.eq_body_b[e], float(0.0))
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
