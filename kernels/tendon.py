"""Spatial tendons of the reduced solver: length and Jacobian from the current body frames.

A spatial tendon (MJCF ``<spatial>``) is a path through sites, optionally wrapping over sphere
and cylinder geoms, split into branches by pulleys. warpphys/spatial.py flattens each tendon
into segments (the order MuJoCo's mj_tendon walks them): a segment runs from site 0 to site 1,
maybe over one wrap geom (with an optional side site), and carries the divisor of the pulley
branch it is in. Per segment, with p0, p1 the sites' world points:

    straight:  L += |p1 - p0| / div
               J += e^T (J_p(p1) - J_p(p0)) / div,           e = (p1 - p0) / |p1 - p0|
    wrapped:   the geom gives tangent points w0, w1 and the arc length a between them,
               L += (|w0 - p0| + a + |p1 - w1|) / div
               J += the two straight pieces p0 -> w0 and w1 -> p1, with w0, w1 moving with
               the geom's body (the arc lies on that body and adds nothing; MuJoCo's rule)

where J_p(x) is the (3, NV) point Jacobian of x on its body: column d is cdof_lin_d +
cdof_ang_d x (x - origin) for the dofs moving the body (kernels/kinematics.py's convention). A
piece whose two ends are on the same body adds nothing (its length cannot change). Velocity =
J . qd. Everything is float32: on O(1 m) paths lengths are good to ~1e-6 m.

The wrap itself is MuJoCo's: the two sites are mapped into the geom's frame and projected
onto a plane (a sphere: the plane through its center and both sites; a cylinder: the plane
normal to its axis), and the 2D problem is a circle of the geom's radius:

* no wrap when a site is inside the circle, or the straight segment clears the circle and no
  side site asks for the other way round (with a side site: the path winds around the center
  like the polyline site 0 -> side -> site 1; the straight segment is kept when it winds the
  same way);
* otherwise the two tangent lines from the sites give two candidate paths: with a side site
  the one of its orientation, else the shorter (a candidate whose tangent lines cross each
  other is penalized);
* a side site inside the geom wraps from the inside (the path bends around the side site's
  side: the Newton solve of the inside tangency, ``_wrap_inside``);
* a cylinder lifts the two tangent points along its axis in proportion to the path length
  (a helix), the arc length becomes sqrt(a^2 + h^2).
"""

import warp as wp

from .arrays import TreeArrays, TreeScratch

WRAP_SPHERE = wp.constant(4)  # MuJoCo mjtWrap codes, as warpphys/spatial.py stores them
WRAP_CYLINDER = wp.constant(5)
MINVAL = wp.constant(1.0e-15)  # MuJoCo's mjMINVAL: the "too small to divide by" threshold
PI = wp.constant(3.14159265358979)


@wp.func
def _winding(p: wp.vec2, q: wp.vec2):
    """Signed angle [rad] swept from p to q around the origin, in (-pi, pi]."""
    return wp.atan2(p[0] * q[1] - p[1] * q[0], p[0] * q[0] + p[1] * q[1])


@wp.func
def _segments_cross(p1: wp.vec2, p2: wp.vec2, p3: wp.vec2, p4: wp.vec2):
    """Whether 2D segments p1-p2 and p3-p4 intersect (parallel ones never do)."""
    u = p2 - p1
    v = p4 - p3
    det = v[1] * u[0] - v[0] * u[1]
    out = False
    if wp.abs(det) >= MINVAL:
        s = wp.where(det > 0.0, 1.0, -1.0)
        w = p1 - p3
        d = p2 - p4
        a0 = (v[0] * w[1] - v[1] * w[0]) * s
        a1 = (v[0] * d[1] - v[1] * d[0]) * s
        b0 = (u[0] * w[1] - u[1] * w[0]) * s
        b1 = (u[0] * d[1] - u[1] * d[0]) * s
        out = a0 >= 0.0 and a1 < 0.0 and b0 >= 0.0 and b1 < 0.0
    return out


@wp.func
def _arc_length(p0: wp.vec2, p1: wp.vec2, ccw: int, radius: float):
    """Length of the arc from p0 to p1 on the circle, the long way round when the short arc
    turns against the chosen orientation."""
    cross = p0[1] * p1[0] - p0[0] * p1[1]
    angle = wp.atan2(wp.abs(cross), wp.dot(p0, p1))
    if angle > 1.0e-6 and ((cross > 0.0 and ccw == 1) or (cross < 0.0 and ccw == 0)):
        angle = 2.0 * PI - angle
    return radius * angle


@wp.func
def _wrap_circle(e0: wp.vec2, e1: wp.vec2, side: wp.vec2, has_side: bool, radius: float):
    """Outside wrap of the 2D segment e0 -> e1 over the circle at the origin: (arc length, or
    -1 for no wrap; tangent points t0, t1). ``side``: the side point scaled onto the circle."""
    none = wp.vec2(0.0)
    sq0 = wp.dot(e0, e0)
    sq1 = wp.dot(e1, e1)
    sqr = radius * radius
    if sq0 < sqr or sq1 < sqr or radius < MINVAL:
        return -1.0, none, none
    dif = e1 - e0
    dd = wp.dot(dif, dif)
    if dd < MINVAL:
        return -1.0, none, none
    a = wp.clamp(-wp.dot(dif, e0) / dd, 0.0, 1.0)
    near = e0 + a * dif
    clear = wp.dot(near, near) > sqr
    ccw = int(0)
    wside = float(0.0)
    if has_side:
        wside = _winding(e0, side) + _winding(side, e1)
        if clear and wp.abs(wside - _winding(e0, e1)) < PI:
            return -1.0, none, none
        if wside > 0.0:
            ccw = 1
    elif clear:
        return -1.0, none, none
    r0 = wp.sqrt(sq0 - sqr)
    r1 = wp.sqrt(sq1 - sqr)
    # The two tangent solutions (i = 0: sgn +1, i = 1: sgn -1; i = 1 is counterclockwise).
    a0 = wp.vec2((e0[0] * sqr + radius * e0[1] * r0) / sq0, (e0[1] * sqr - radius * e0[0] * r0) / sq0)
    a1 = wp.vec2((e1[0] * sqr - radius * e1[1] * r1) / sq1, (e1[1] * sqr + radius * e1[0] * r1) / sq1)
    b0 = wp.vec2((e0[0] * sqr - radius * e0[1] * r0) / sq0, (e0[1] * sqr + radius * e0[0] * r0) / sq0)
    b1 = wp.vec2((e1[0] * sqr + radius * e1[1] * r1) / sq1, (e1[1] * sqr - radius * e1[0] * r1) / sq1)
    pick = ccw
    if not has_side:
        good_a = -wp.dot(a0 - a1, a0 - a1)
        good_b = -wp.dot(b0 - b1, b0 - b1)
        if _segments_cross(e0, a0, e1, a1):
            good_a = -10000.0
        if _segments_cross(e0, b0, e1, b1):
            good_b = -10000.0
        pick = wp.where(good_a > good_b, 0, 1)
    t0 = wp.where(pick == 0, a0, b0)
    t1 = wp.where(pick == 0, a1, b1)
    if _segments_cross(e0, t0, e1, t1):
        return -1.0, none, none
    if has_side:
        # The path winds like the polyline: arc = its winding minus the tangent pieces'.
        arc = wside - _winding(e0, t0) - _winding(t1, e1)
        return radius * wp.abs(arc), t0, t1
    return _arc_length(t0, t1, pick, radius), t0, t1


@wp.func
def _wrap_inside(e0: wp.vec2, e1: wp.vec2, radius: float):
    """Inside wrap (the side site is within the geom): the single point t on the circle where
    the path e0 -> t -> e1 is tangent from inside, found by Newton's method on
    asin(A z) + asin(B z) - 2 phi + G = 0 (z = sin phi, A = r/|e0|, B = r/|e1|, G the angle at
    the center); (0, t, t), or -1 when the segment already crosses the circle."""
    len0 = wp.length(e0)
    len1 = wp.length(e1)
    dif = e1 - e0
    dd = wp.dot(dif, dif)
    if len0 <= radius or len1 <= radius or radius < MINVAL or len0 < MINVAL or len1 < MINVAL:
        return -1.0, wp.vec2(0.0), wp.vec2(0.0)
    a = -wp.dot(dif, e0) / wp.max(dd, MINVAL)
    if dd > MINVAL and a > 0.0 and a < 1.0 and wp.length(e0 + a * dif) <= radius:
        return -1.0, wp.vec2(0.0), wp.vec2(0.0)
    # Fallback when the iteration fails: the mean direction, on the circle.
    mid = 0.5 * (e0 + e1)
    fallback = mid * (radius / wp.max(wp.length(mid), MINVAL))
    A = radius / len0
    B = radius / len1
    cos_g = (len0 * len0 + len1 * len1 - dd) / (2.0 * len0 * len1)
    if cos_g < -1.0 + MINVAL:
        return -1.0, wp.vec2(0.0), wp.vec2(0.0)
    if cos_g > 1.0 - MINVAL:
        return 0.0, fallback, fallback
    g = wp.acos(cos_g)
    phi = float(0.5 * PI)
    z = float(wp.sin(phi))
    f = float(wp.asin(A * z) + wp.asin(B * z) - 2.0 * phi + g)
    if f > 0.0:
        return 0.0, fallback, fallback
    it = int(0)
    failed = bool(False)
    # MuJoCo's tolerance 1e-6 on f [rad]; 20 iterations at most.
    while it < 20 and wp.abs(f) > 1.0e-6 and not failed:
        df = wp.cos(phi) * (A / wp.max(MINVAL, wp.sqrt(1.0 - z * z * A * A))
                            + B / wp.max(MINVAL, wp.sqrt(1.0 - z * z * B * B))) - 2.0
        if df > -MINVAL:
            failed = True
        else:
            phi1 = phi - f / df
            if phi1 > phi:
                failed = True
            else:
                phi = phi1
                z = wp.sin(phi)
                f = wp.asin(A * z) + wp.asin(B * z) - 2.0 * phi + g
                if f > 1.0e-6:
                    failed = True
        it += 1
    if failed or it >= 20:
        return 0.0, fallback, fallback
    vec = e1
    ang = phi - wp.asin(B * z)
    if e0[0] * e1[1] - e0[1] * e1[0] > 0.0:
        vec = e0
        ang = phi - wp.asin(A * z)
    vec = wp.normalize(vec)
    c = wp.cos(ang)
    sn = wp.sin(ang)
    t = radius * wp.vec2(c * vec[0] - sn * vec[1], sn * vec[0] + c * vec[1])
    return 0.0, t, t


@wp.func
def wrap_geom(x0: wp.vec3, x1: wp.vec3, gpos: wp.vec3, grot: wp.quat, radius: float, kind: int,
              side: wp.vec3, has_side: bool):
    """The path x0 -> x1 (world points [m]) over a sphere or cylinder (WRAP_SPHERE /
    WRAP_CYLINDER) of ``radius`` at (gpos, grot): (wrap length [m], or -1 for the straight
    segment; world tangent points w0, w1)."""
    p0 = wp.quat_rotate_inv(grot, x0 - gpos)
    p1 = wp.quat_rotate_inv(grot, x1 - gpos)
    none = wp.vec3(0.0)
    if wp.length(p0) < MINVAL or wp.length(p1) < MINVAL:
        return -1.0, none, none
    ax0 = wp.vec3(1.0, 0.0, 0.0)
    ax1 = wp.vec3(0.0, 1.0, 0.0)
    if kind == WRAP_SPHERE:
        ax0 = wp.normalize(p0)
        normal = wp.cross(p0, p1)
        nrm = wp.length(normal)
        if nrm < MINVAL:
            # Sites on a line through the center: any plane through it; MuJoCo's choice.
            i = int(0)
            if wp.abs(ax0[1]) > wp.abs(ax0[0]) and wp.abs(ax0[1]) > wp.abs(ax0[2]):
                i = 1
            if wp.abs(ax0[2]) > wp.abs(ax0[0]) and wp.abs(ax0[2]) > wp.abs(ax0[1]):
                i = 2
            other = wp.vec3(1.0, 1.0, 1.0)
            other[i] = 0.0
            normal = wp.normalize(wp.cross(ax0, other))
        else:
            normal = normal / nrm
        ax1 = wp.normalize(wp.cross(normal, ax0))
    e0 = wp.vec2(wp.dot(p0, ax0), wp.dot(p0, ax1))
    e1 = wp.vec2(wp.dot(p1, ax0), wp.dot(p1, ax1))
    wlen = float(-1.0)
    t0 = wp.vec2(0.0)
    t1 = wp.vec2(0.0)
    s = wp.vec3(0.0)
    sd = wp.vec2(0.0)
    if has_side:
        s = wp.quat_rotate_inv(grot, side - gpos)
        sd = wp.vec2(wp.dot(s, ax0), wp.dot(s, ax1))
        sd = sd * (radius / wp.max(wp.length(sd), MINVAL))
    if has_side and wp.length(s) < radius:
        wlen, t0, t1 = _wrap_inside(e0, e1, radius)
    else:
        wlen, t0, t1 = _wrap_circle(e0, e1, sd, has_side, radius)
    if wlen < 0.0:
        return -1.0, none, none
    r0 = t0[0] * ax0 + t0[1] * ax1
    r1 = t1[0] * ax0 + t1[1] * ax1
    if kind == WRAP_CYLINDER:
        # A helix: the tangent points rise along the axis in proportion to the path length.
        l0 = wp.sqrt((p0[0] - r0[0]) * (p0[0] - r0[0]) + (p0[1] - r0[1]) * (p0[1] - r0[1]))
        l1 = wp.sqrt((p1[0] - r1[0]) * (p1[0] - r1[0]) + (p1[1] - r1[1]) * (p1[1] - r1[1]))
        total = l0 + wlen + l1
        r0[2] = p0[2] + (p1[2] - p0[2]) * l0 / total
        r1[2] = p0[2] + (p1[2] - p0[2]) * (l0 + wlen) / total
        h = r1[2] - r0[2]
        wlen = wp.sqrt(wlen * wlen + h * h)
    return wlen, gpos + wp.quat_rotate(grot, r0), gpos + wp.quat_rotate(grot, r1)


@wp.func
def site_point(body_q: wp.array2d(dtype=wp.transform), world: int, b: int, local: wp.vec3):
    """World point [m] of ``local`` on body b (-1: the world frame)."""
    p = local
    if b >= 0:
        p = wp.transform_point(body_q[world, b], local)
    return p


@wp.func
def point_jacobian_add(t: TreeArrays, ts: TreeScratch, world: int, i: int, b: int, x: wp.vec3, e: wp.vec3):
    """ts.ten_jacobian[world, i] += e^T J_p(x) for the point x [m] on body b (nothing for the
    world)."""
    if b >= 0:
        arm = x - ts.origin[world, b]
        d = t.body_last_dof[b]
        while d >= 0:
            col = ts.cdof_lin[world, d] + wp.cross(ts.cdof_ang[world, d], arm)
            ts.ten_jacobian[world, i, d] = ts.ten_jacobian[world, i, d] + wp.dot(e, col)
            d = t.dof_parent[d]


@wp.func
def piece_add(t: TreeArrays, ts: TreeScratch, world: int, i: int, b0: int, x0: wp.vec3, b1: int, x1: wp.vec3,
              div: float):
    """A straight piece x0 (on b0) -> x1 (on b1): its Jacobian into tendon i's row (only when the
    ends are on different bodies, as MuJoCo); returns its length / div [m]."""
    dx = x1 - x0
    n = wp.length(dx)
    if b0 != b1 and n > MINVAL:
        e = dx / (n * div)
        point_jacobian_add(t, ts, world, i, b1, x1, e)
        point_jacobian_add(t, ts, world, i, b0, x0, -e)
    return n / div


@wp.func
def spatial_tendon_state(t: TreeArrays, ts: TreeScratch, body_q: wp.array2d(dtype=wp.transform),
                         v: wp.array2d(dtype=float), world: int):
    """Lengths [m], Jacobian rows (ts.ten_jacobian) and velocities J . v [m/s] of the spatial
    tendons from body_q (after forward_kinematics) and ts.origin / cdof (after tree_motion);
    overwrites what kernels/dynamics.tendon_state left for them (zero coefficients)."""
    for k in range(t.spt_ten.shape[0]):
        i = t.spt_ten[k]
        d0 = t.ten_dof_start[i]
        for n in range(d0, d0 + t.ten_dof_count[i]):
            ts.ten_jacobian[world, i, t.ten_dof[n]] = 0.0
        length = float(0.0)
        s0 = t.spt_seg_start[k]
        for g in range(s0, s0 + t.spt_seg_count[k]):
            div = t.seg_divisor[g]
            b0 = t.seg_body0[g]
            b1 = t.seg_body1[g]
            x0 = site_point(body_q, world, b0, t.seg_pos0[g])
            x1 = site_point(body_q, world, b1, t.seg_pos1[g])
            wlen = float(-1.0)
            w0 = x0
            w1 = x1
            gb = t.seg_geom_body[g]
            kind = t.seg_geom_type[g]
            if kind != 0:
                gpos = t.seg_geom_pos[g]
                grot = t.seg_geom_quat[g]
                if gb >= 0:
                    xb = body_q[world, gb]
                    gpos = wp.transform_point(xb, gpos)
                    grot = wp.transform_get_rotation(xb) * grot
                has_side = t.seg_side_body[g] > -2
                side = wp.vec3(0.0)
                if has_side:
                    side = site_point(body_q, world, t.seg_side_body[g], t.seg_side_pos[g])
                wlen, w0, w1 = wrap_geom(x0, x1, gpos, grot, t.seg_geom_radius[g], kind, side, has_side)
            if wlen < 0.0:
                length += piece_add(t, ts, world, i, b0, x0, b1, x1, div)
            else:
                length += piece_add(t, ts, world, i, b0, x0, gb, w0, div) + wlen / div
                length += piece_add(t, ts, world, i, gb, w1, b1, x1, div)
        vel = float(0.0)
        for n in range(d0, d0 + t.ten_dof_count[i]):
            d = t.ten_dof[n]
            vel += ts.ten_jacobian[world, i, d] * v[world, d]
        ts.ten_length[world, i] = length
        ts.ten_velocity[world, i] = vel
