"""Forward kinematics and velocities of a joint-space tree (the reduced solver's first stage).

Poses follow MuJoCo's composition exactly: a body's frame is its parent's frame times the body
offset (body_pos, body_quat at qpos0), then its joints in order - a hinge rotates by
qpos - qpos0 about its axis through its anchor, a slide moves along its axis, a ball rotates by
its quaternion about its anchor, a free joint sets the pose.

Spatial quantities are (angular, linear) pairs in world axes; the linear part is the velocity
of the point ``origin`` (the root body's frame origin of the body's tree at the step start).
A per-tree point keeps the lever arms short in float32 wherever the robot walks to (MuJoCo uses
its subtree COM for the same reason). For dof d:

    cdof_d = (a, a x (origin - anchor))    rotational (hinge, ball, free rotation)
    cdof_d = (0, a)                        translational (slide, free translation)

and the body's spatial velocity is the sum of cdof_d qd_d over the dofs above and at it.
"""

from typing import Any

import warp as wp

from .lanes import (bc, bc3, bcq, cross3, gt, mk3, mkq, mv33, qaxis_angle, qmat, qmul, qnormalize, qrot, recip,
                    rot_inertia, pick, smul3, svmake, xmake, xpoint, xpos, xrot, zero3)

JNT_FREE = wp.constant(0)
JNT_BALL = wp.constant(1)
JNT_SLIDE = wp.constant(2)
JNT_HINGE = wp.constant(3)


@wp.func
def joint_dofs(jt: int):
    """Number of dofs of a MuJoCo joint type."""
    n = int(1)
    if jt == JNT_FREE:
        n = 6
    elif jt == JNT_BALL:
        n = 3
    return n


@wp.func
def read_quat(q: Any, world: int, a: int):
    """Unit quaternion stored (x, y, z, w) at q[world, a : a + 4]."""
    return qnormalize(mkq(q[world, a], q[world, a + 1], q[world, a + 2], q[world, a + 3]))


@wp.func
def cross_motion(wa: Any, va: Any, wb: Any, vb: Any):
    """Spatial motion cross product (wa, va) x (wb, vb) = (wa x wb, wa x vb + va x wb)."""
    return cross3(wa, wb), cross3(wa, vb) + cross3(va, wb)


@wp.func
def cross_force(wa: Any, va: Any, nb: Any, fb: Any):
    """Spatial force cross product (wa, va) x* (nb, fb) = (wa x nb + va x fb, wa x fb)."""
    return cross3(wa, nb) + cross3(va, fb), cross3(wa, fb)


@wp.func
def forward_kinematics(t: Any, ts: Any, q: Any, body_q: Any, world: int):
    """Body frames (W, B) from joint_q; also each dof's world axis (ts.cdof_ang; zero for a
    translation) and anchor or translation direction (ts.cdof_lin), for ``tree_motion``.
    Generic over a scalar world and a lane group (kernels/lanes.py): ``world`` indexes the
    world or the lane group."""
    like = q[world, 0]
    for b in range(body_q.shape[1]):
        pos = bc3(t.body_pos[b], like)
        rot = bcq(t.body_quat[b], like)
        p = t.body_parent[b]
        if p >= 0:
            xp = body_q[world, p]
            pos = xpoint(xp, t.body_pos[b])
            rot = qmul(xrot(xp), rot)
        j0 = t.body_jnt_start[b]
        for j in range(j0, j0 + t.body_jnt_count[b]):
            jt = t.jnt_type[j]
            a = t.jnt_qadr[j]
            d = t.jnt_dadr[j]
            if jt == JNT_FREE:
                pos = mk3(q[world, a], q[world, a + 1], q[world, a + 2])
                rot = read_quat(q, world, a + 3)
                anchor = pos + qrot(rot, bc3(t.jnt_pos[j], like))
                for k in range(3):
                    e = wp.vec3(0.0)
                    e[k] = 1.0
                    ts.cdof_ang[world, d + k] = zero3(like)
                    ts.cdof_lin[world, d + k] = bc3(e, like)
                    ts.cdof_ang[world, d + 3 + k] = qrot(rot, bc3(e, like))
                    ts.cdof_lin[world, d + 3 + k] = anchor
            elif jt == JNT_BALL:
                anchor = pos + qrot(rot, bc3(t.jnt_pos[j], like))
                rot = qmul(rot, read_quat(q, world, a))
                pos = anchor - qrot(rot, bc3(t.jnt_pos[j], like))
                for k in range(3):
                    e = wp.vec3(0.0)
                    e[k] = 1.0
                    ts.cdof_ang[world, d + k] = qrot(rot, bc3(e, like))
                    ts.cdof_lin[world, d + k] = anchor
            elif jt == JNT_HINGE:
                anchor = pos + qrot(rot, bc3(t.jnt_pos[j], like))
                ts.cdof_ang[world, d] = qrot(rot, bc3(t.jnt_axis[j], like))
                ts.cdof_lin[world, d] = anchor
                rot = qmul(rot, qaxis_angle(t.jnt_axis[j], q[world, a] - bc(t.jnt_q0[j], like)))
                pos = anchor - qrot(rot, bc3(t.jnt_pos[j], like))
            else:
                axis = qrot(rot, bc3(t.jnt_axis[j], like))
                ts.cdof_ang[world, d] = zero3(like)
                ts.cdof_lin[world, d] = axis
                pos = pos + smul3(q[world, a] - bc(t.jnt_q0[j], like), axis)
        body_q[world, b] = xmake(pos, qnormalize(rot))


@wp.func
def tree_motion(m: Any, t: Any, ts: Any, qd: Any, body_q: Any, body_qd: Any, world: int, gravity: Any,
                com_out: Any, store_com: bool):
    """After ``forward_kinematics``: per-tree origins, the dofs' motion vectors cdof and their
    rates cdofdot, body spatial velocities and bias accelerations (qacc = 0, the world
    accelerating at -g), the bodies' own spatial inertias about the origin (into ts.crb_*), the
    bodies' COM and angular velocities (body_qd) and, with store_com, world COMs (com_out,
    (W, B) [m]; the final kinematics of a call keeps the last step's COMs there: the contact
    rows and the batched environments' contact forces were built at them)."""
    like = gravity[0]
    for b in range(body_q.shape[1]):
        origin = xpos(body_q[world, t.body_root[b]])
        ts.origin[world, b] = origin
        p = t.body_parent[b]
        w = zero3(like)
        v = zero3(like)
        aw = zero3(like)
        av = -gravity
        if p >= 0:
            w = ts.cvel_ang[world, p]
            v = ts.cvel_lin[world, p]
            aw = ts.cacc_ang[world, p]
            av = ts.cacc_lin[world, p]
        j0 = t.body_jnt_start[b]
        for j in range(j0, j0 + t.body_jnt_count[b]):
            jt = t.jnt_type[j]
            d0 = t.jnt_dadr[j]
            n = joint_dofs(jt)
            first_rot = int(0)
            if jt == JNT_FREE:
                first_rot = 3
            # Finish the motion vectors: rotational dofs got (axis, anchor) from FK.
            for k in range(n):
                d = d0 + k
                a = ts.cdof_ang[world, d]
                if jt != JNT_SLIDE and k >= first_rot:
                    ts.cdof_lin[world, d] = cross3(a, origin - ts.cdof_lin[world, d])
            # A free joint's translations are constant world directions (rate 0); they move the
            # frame of its rotations. A ball's (or free rotation's) three axes turn with the body
            # itself, and sum_k qd_k (v x cdof_k) over them equals using the velocity before the
            # joint for all three (MuJoCo's rule); a hinge or slide axis turns with what is above it.
            for k in range(n):
                d = d0 + k
                if k < first_rot:
                    ts.cdofdot_ang[world, d] = zero3(like)
                    ts.cdofdot_lin[world, d] = zero3(like)
                    w = w + smul3(qd[world, d], ts.cdof_ang[world, d])
                    v = v + smul3(qd[world, d], ts.cdof_lin[world, d])
            wr = w
            vr = v
            for k in range(first_rot, n):
                d = d0 + k
                da, dl = cross_motion(wr, vr, ts.cdof_ang[world, d], ts.cdof_lin[world, d])
                ts.cdofdot_ang[world, d] = da
                ts.cdofdot_lin[world, d] = dl
                w = w + smul3(qd[world, d], ts.cdof_ang[world, d])
                v = v + smul3(qd[world, d], ts.cdof_lin[world, d])
                aw = aw + smul3(qd[world, d], da)
                av = av + smul3(qd[world, d], dl)
        ts.cvel_ang[world, b] = w
        ts.cvel_lin[world, b] = v
        ts.cacc_ang[world, b] = aw
        ts.cacc_lin[world, b] = av
        # The body's spatial inertia about the origin: mass, first moment h = m c and
        # I_O = I_com + m (|c|^2 1 - c c^T), c = COM - origin.
        x = body_q[world, b]
        com = xpoint(x, m.body_com[world, b])
        if store_com:
            com_out[world, b] = com
        inv_m = m.body_inv_mass[world, b]
        mass = pick(gt(inv_m, bc(0.0, like)), recip(inv_m), bc(0.0, like))
        rot = qmat(xrot(x))
        c = com - origin
        ts.crb_m[world, b] = mass
        ts.crb_h[world, b] = smul3(mass, c)
        ts.crb_i[world, b] = rot_inertia(rot, m.body_inertia[world, b], mass, c)
        body_qd[world, b] = svmake(v + cross3(w, c), w)


@wp.func
def inertia_mul(mass: Any, h: Any, i_o: Any, w: Any, v: Any):
    """Spatial inertia (mass, h, I_O) times motion (w, v): (I_O w + h x v, m v - h x w)."""
    return mv33(i_o, w) + cross3(h, v), smul3(mass, v) - cross3(h, w)
