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

import warp as wp

from .arrays import ModelArrays, TreeArrays, TreeScratch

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
def read_quat(q: wp.array2d(dtype=float), world: int, a: int):
    """Unit quaternion stored (x, y, z, w) at q[world, a : a + 4]."""
    return wp.normalize(wp.quat(q[world, a], q[world, a + 1], q[world, a + 2], q[world, a + 3]))


@wp.func
def cross_motion(wa: wp.vec3, va: wp.vec3, wb: wp.vec3, vb: wp.vec3):
    """Spatial motion cross product (wa, va) x (wb, vb) = (wa x wb, wa x vb + va x wb)."""
    return wp.cross(wa, wb), wp.cross(wa, vb) + wp.cross(va, wb)


@wp.func
def cross_force(wa: wp.vec3, va: wp.vec3, nb: wp.vec3, fb: wp.vec3):
    """Spatial force cross product (wa, va) x* (nb, fb) = (wa x nb + va x fb, wa x fb)."""
    return wp.cross(wa, nb) + wp.cross(va, fb), wp.cross(wa, fb)


@wp.func
def forward_kinematics(t: TreeArrays, ts: TreeScratch, q: wp.array2d(dtype=float),
                       body_q: wp.array2d(dtype=wp.transform), world: int):
    """Body frames (W, B) from joint_q; also each dof's world axis (ts.cdof_ang; zero for a
    translation) and anchor or translation direction (ts.cdof_lin), for ``tree_motion``."""
    for b in range(body_q.shape[1]):
        pos = t.body_pos[b]
        rot = t.body_quat[b]
        p = t.body_parent[b]
        if p >= 0:
            xp = body_q[world, p]
            pos = wp.transform_point(xp, pos)
            rot = wp.transform_get_rotation(xp) * rot
        j0 = t.body_jnt_start[b]
        for j in range(j0, j0 + t.body_jnt_count[b]):
            jt = t.jnt_type[j]
            a = t.jnt_qadr[j]
            d = t.jnt_dadr[j]
            if jt == JNT_FREE:
                pos = wp.vec3(q[world, a], q[world, a + 1], q[world, a + 2])
                rot = read_quat(q, world, a + 3)
                anchor = pos + wp.quat_rotate(rot, t.jnt_pos[j])
                for k in range(3):
                    e = wp.vec3(0.0)
                    e[k] = 1.0
                    ts.cdof_ang[world, d + k] = wp.vec3(0.0)
                    ts.cdof_lin[world, d + k] = e
                    ts.cdof_ang[world, d + 3 + k] = wp.quat_rotate(rot, e)
                    ts.cdof_lin[world, d + 3 + k] = anchor
            elif jt == JNT_BALL:
                anchor = pos + wp.quat_rotate(rot, t.jnt_pos[j])
                rot = rot * read_quat(q, world, a)
                pos = anchor - wp.quat_rotate(rot, t.jnt_pos[j])
                for k in range(3):
                    e = wp.vec3(0.0)
                    e[k] = 1.0
                    ts.cdof_ang[world, d + k] = wp.quat_rotate(rot, e)
                    ts.cdof_lin[world, d + k] = anchor
            elif jt == JNT_HINGE:
                anchor = pos + wp.quat_rotate(rot, t.jnt_pos[j])
                ts.cdof_ang[world, d] = wp.quat_rotate(rot, t.jnt_axis[j])
                ts.cdof_lin[world, d] = anchor
                rot = rot * wp.quat_from_axis_angle(t.jnt_axis[j], q[world, a] - t.jnt_q0[j])
                pos = anchor - wp.quat_rotate(rot, t.jnt_pos[j])
            else:
                axis = wp.quat_rotate(rot, t.jnt_axis[j])
                ts.cdof_ang[world, d] = wp.vec3(0.0)
                ts.cdof_lin[world, d] = axis
                pos = pos + axis * (q[world, a] - t.jnt_q0[j])
        body_q[world, b] = wp.transform(pos, wp.normalize(rot))


@wp.func
def tree_motion(m: ModelArrays, t: TreeArrays, ts: TreeScratch, qd: wp.array2d(dtype=float),
                body_q: wp.array2d(dtype=wp.transform), body_qd: wp.array2d(dtype=wp.spatial_vector),
                world: int, gravity: wp.vec3):
    """After ``forward_kinematics``: per-tree origins, the dofs' motion vectors cdof and their
    rates cdofdot, body spatial velocities and bias accelerations (qacc = 0, the world
    accelerating at -g), the bodies' own spatial inertias about the origin (into ts.crb_*), and
    the bodies' COM and angular velocities (body_qd)."""
    for b in range(body_q.shape[1]):
        origin = wp.transform_get_translation(body_q[world, t.body_root[b]])
        ts.origin[world, b] = origin
        p = t.body_parent[b]
        w = wp.vec3(0.0)
        v = wp.vec3(0.0)
        aw = wp.vec3(0.0)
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
                    ts.cdof_lin[world, d] = wp.cross(a, origin - ts.cdof_lin[world, d])
            # A free joint's translations are constant world directions (rate 0); they move the
            # frame of its rotations. A ball's (or free rotation's) three axes turn with the body
            # itself, and sum_k qd_k (v x cdof_k) over them equals using the velocity before the
            # joint for all three (MuJoCo's rule); a hinge or slide axis turns with what is above it.
            for k in range(n):
                d = d0 + k
                if k < first_rot:
                    ts.cdofdot_ang[world, d] = wp.vec3(0.0)
                    ts.cdofdot_lin[world, d] = wp.vec3(0.0)
                    w = w + ts.cdof_ang[world, d] * qd[world, d]
                    v = v + ts.cdof_lin[world, d] * qd[world, d]
            wr = w
            vr = v
            for k in range(first_rot, n):
                d = d0 + k
                da, dl = cross_motion(wr, vr, ts.cdof_ang[world, d], ts.cdof_lin[world, d])
                ts.cdofdot_ang[world, d] = da
                ts.cdofdot_lin[world, d] = dl
                w = w + ts.cdof_ang[world, d] * qd[world, d]
                v = v + ts.cdof_lin[world, d] * qd[world, d]
                aw = aw + da * qd[world, d]
                av = av + dl * qd[world, d]
        ts.cvel_ang[world, b] = w
        ts.cvel_lin[world, b] = v
        ts.cacc_ang[world, b] = aw
        ts.cacc_lin[world, b] = av
        # The body's spatial inertia about the origin: mass, first moment h = m c and
        # I_O = I_com + m (|c|^2 1 - c c^T), c = COM - origin.
        x = body_q[world, b]
        com = wp.transform_point(x, m.body_com[world, b])
        inv_m = m.body_inv_mass[world, b]
        mass = wp.where(inv_m > 0.0, 1.0 / inv_m, 0.0)
        rot = wp.quat_to_matrix(wp.transform_get_rotation(x))
        c = com - origin
        ts.crb_m[world, b] = mass
        ts.crb_h[world, b] = c * mass
        ts.crb_i[world, b] = rot * m.body_inertia[world, b] * wp.transpose(rot) + mass * (
            wp.dot(c, c) * wp.identity(n=3, dtype=float) - wp.outer(c, c))
        body_qd[world, b] = wp.spatial_vector(v + wp.cross(w, c), w)


@wp.func
def inertia_mul(mass: float, h: wp.vec3, i_o: wp.mat33, w: wp.vec3, v: wp.vec3):
    """Spatial inertia (mass, h, I_O) times motion (w, v): (I_O w + h x v, m v - h x w)."""
    return i_o * w + wp.cross(h, v), mass * v - wp.cross(h, w)
