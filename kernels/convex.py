"""Contacts of any two convex shapes without an analytic routine (cylinders, hulls, ellipsoids,
capsule-box):
support mappings, Minkowski Portal Refinement for the normal and the separation, and a manifold
from clipping the shapes' support features.

1. MPR (Snethen, Game Programming Gems 7) on D = (B + ball(margin)) - A: the portal search
   from the interior point c_B - c_A toward the origin finds the boundary of D and its outward
   normal n_D. Growing one shape by a ball of radius ``margin`` turns a separation 0 < d <
   margin into a penetration margin - d of the grown pair, so one routine gives the signed
   separation for touching and for speculative (still apart) contacts: sep = margin - depth.
   The contact normal from A to B is -n_D.
   MPR's normal is D's at the point where the ray from c_B - c_A through the origin leaves D,
   not at the boundary point nearest the origin; the two agree on flat features but differ on a
   curved one (an ellipsoid). For pairs with an ellipsoid the normal is refined by re-running
   MPR from an interior point on the origin's far side along the last normal: on a patch of
   curvature radius rho at depth d this contracts the normal's error by d / rho per round,
   down to the portal's own accuracy (a portal triangle whose chord lies within the 1e-6 m
   tolerance of a surface of radius rho spans ~sqrt(8 rho 1e-6) and tilts by up to its size
   over rho: ~3e-3 rad at rho = 0.5 m). A pair of two smooth shapes (ellipsoid with sphere or
   ellipsoid) then takes Newton steps on the support function: the penetration normal u
   minimizes h_D(u) = max_D u.x over unit u, whose gradient on the sphere is the tangential
   part of the support point and whose Hessian (the curvature-radius tensor minus h) is
   positive definite there; a few steps reach float32 round-off. Against a shape with edges
   h_D has kinks; the pair is refined the same way where the other shape's support along the
   normal is a point (a box corner, a cylinder's rim point, a capsule's end), on the circle of
   normals perpendicular to the segment where it is a segment (a box edge, a capsule's or a
   cylinder's side line: h_D is smooth along that circle), and not at all where it is a face
   (the manifold below takes the face normal) or for hulls (MPR's normal is kept).
2. Manifold: each shape's support feature along the normal (a box or hull face, a cylinder's
   cap or side line, a capsule's side line, a sphere's point). The best-aligned face is the
   reference; the other feature is clipped to its side planes (Sutherland-Hodgman), and each
   clipped point within the margin is a contact (up to 4, the extremes along the reference
   face's diagonals, and the deepest point: the policy of ManifoldPick / manifold_take /
   manifold_write, which box-box uses too, fed one point at a time). Two near-parallel side
   lines give their overlap's two ends. Otherwise the pair has one contact, at the support
   points along the normal.
"""

from typing import Any

import warp as wp

from .lanes import (both, bc, clamp_, dot3, fdiv, flag_, gt, lane, lane3, lane4, lane12, len3, lt, mat43, min_, mk4,
                    not_, on_, pick, pick3, row43, smul3, with_row43, zero4)

from .arrays import ModelArrays, Scratch
from .constants import (SHAPE_BOX as BOX, SHAPE_CAPSULE as CAPSULE, SHAPE_CYLINDER as CYLINDER,
                        SHAPE_ELLIPSOID as ELLIPSOID, SHAPE_HULL as HULL, SHAPE_SPHERE as SPHERE)
from .broad_phase import shape_pose
from .contacts import write_contact
from .math import perp_basis

MPR_ITERATIONS = 40
MPR_TOLERANCE = wp.constant(1.0e-6)  # [m] portal progress below which MPR stops
# Normal refinement rounds for pairs with a curved (ellipsoid) shape; each contracts the
# normal's error by depth / curvature radius (~0.1 for a 1 cm margin on a 10 cm ellipsoid), and
# the loop stops once the normal moves less than NORMAL_TOLERANCE [rad].
REFINE_ROUNDS = 6
NORMAL_TOLERANCE = wp.constant(1.0e-7)
NEWTON_ROUNDS = 4
NEWTON_STEP = wp.constant(1.0e-3)  # [rad] finite-difference step of the Hessian
# A normal within this sine of a kink of h_D (a box edge or face, a cylinder's side or cap, a
# capsule's side) is taken as on it; MPR's refined normal is within ~3e-3 rad of the true one.
KINK = wp.constant(0.02)

vec16 = wp.types.vector(length=16, dtype=wp.float32)


@wp.func
def sign_of(x: float):
    return wp.where(x >= 0.0, 1.0, -1.0)


@wp.func
def unit_or(d: wp.vec3, fallback: wp.vec3):
    n = wp.length(d)
    if n > 1.0e-12:
        return d / n
    return fallback


@wp.func
def ellipsoid_support_local(r: wp.vec3, d: wp.vec3):
    """Point of the ellipsoid of semi-axes ``r`` (its own frame) farthest along ``d``:
    diag(r^2) d / |diag(r) d|, where the outward normal diag(r^-2) p is parallel to d."""
    rd = wp.vec3(r[0] * d[0], r[1] * d[1], r[2] * d[2])
    ln = wp.length(rd)
    if ln < 1.0e-12:
        return wp.vec3(0.0, 0.0, r[2])
    return wp.vec3(r[0] * rd[0], r[1] * rd[1], r[2] * rd[2]) / ln


@wp.func
def support_local(m: ModelArrays, k: int, d: wp.vec3):
    """Point of shape ``k`` (shape frame) farthest along ``d``."""
    t = m.shape_type[k]
    size = m.shape_size[k]
    if t == SPHERE:
        return unit_or(d, wp.vec3(0.0, 0.0, 1.0)) * size[0]
    if t == CAPSULE:
        return wp.vec3(0.0, 0.0, sign_of(d[2]) * size[1]) + unit_or(d, wp.vec3(0.0, 0.0, 1.0)) * size[0]
    if t == CYLINDER:
        out = wp.vec3(0.0, 0.0, sign_of(d[2]) * size[1])
        radial = wp.sqrt(d[0] * d[0] + d[1] * d[1])
        if radial > 1.0e-12:
            out = out + wp.vec3(d[0], d[1], 0.0) * (size[0] / radial)
        return out
    if t == BOX:
        return wp.vec3(sign_of(d[0]) * size[0], sign_of(d[1]) * size[1], sign_of(d[2]) * size[2])
    if t == ELLIPSOID:
        return ellipsoid_support_local(size, d)
    # Hull: the vertex with the largest projection.
    start = m.shape_vert_start[k]
    best = m.hull_vert[start]
    best_d = wp.dot(best, d)
    for i in range(start + 1, start + m.shape_vert_count[k]):
        v = m.hull_vert[i]
        dv = wp.dot(v, d)
        if dv > best_d:
            best_d = dv
            best = v
    return best


@wp.func
def support(m: ModelArrays, x: wp.transform, k: int, d: wp.vec3):
    """World point of shape ``k`` at pose ``x`` farthest along world direction ``d``."""
    q = wp.transform_get_rotation(x)
    return wp.transform_point(x, support_local(m, k, wp.quat_rotate_inv(q, d)))


@wp.func
def support_d(m: ModelArrays, xa: wp.transform, sa: int, xb: wp.transform, sb: int, d: wp.vec3,
              grow: float):
    """Support of (B + ball(grow)) - A along d."""
    u = unit_or(d, wp.vec3(0.0, 0.0, 1.0))
    return support(m, xb, sb, u) + u * grow - support(m, xa, sa, -u)


@wp.func
def mpr(m: ModelArrays, xa: wp.transform, sa: int, xb: wp.transform, sb: int, grow: float):
    """(hit, outward normal n_D, depth) of the origin in D = (B + ball(grow)) - A."""
    v0 = wp.transform_point(xb, m.shape_center[sb]) - wp.transform_point(xa, m.shape_center[sa])
    return mpr_from(m, xa, sa, xb, sb, grow, v0)


@wp.func
def mpr_from(m: ModelArrays, xa: wp.transform, sa: int, xb: wp.transform, sb: int, grow: float,
             v0_in: wp.vec3):
    """MPR with interior point ``v0_in`` of D: the boundary where the ray from v0 through the
    origin leaves D, as (hit, outward normal n_D there, depth of the origin along n_D)."""
    v0 = v0_in
    if wp.length(v0) < 1.0e-9:
        v0 = wp.vec3(1.0e-6, 0.0, 0.0)
    n = -v0
    v1 = support_d(m, xa, sa, xb, sb, n, grow)
    if wp.dot(v1, n) <= 0.0:
        return False, wp.vec3(0.0), 0.0
    n = wp.cross(v1, v0)
    if wp.length(n) < 1.0e-12:
        # Origin on the segment v0 v1: the boundary lies along -v0.
        u = wp.normalize(-v0)
        return True, u, wp.dot(v1, u)
    v2 = support_d(m, xa, sa, xb, sb, n, grow)
    if wp.dot(v2, n) <= 0.0:
        return False, wp.vec3(0.0), 0.0
    n = wp.cross(v1 - v0, v2 - v0)
    if wp.dot(n, v0) > 0.0:
        tmp = v1
        v1 = v2
        v2 = tmp
        n = -n
    v3 = wp.vec3(0.0)
    found = int(0)
    for _it in range(MPR_ITERATIONS):
        v3 = support_d(m, xa, sa, xb, sb, n, grow)
        if wp.dot(v3, n) <= 0.0:
            return False, wp.vec3(0.0), 0.0
        if wp.dot(wp.cross(v1, v3), v0) < 0.0:
            v2 = v3
            n = wp.cross(v1 - v0, v3 - v0)
        elif wp.dot(wp.cross(v3, v2), v0) < 0.0:
            v1 = v3
            n = wp.cross(v3 - v0, v2 - v0)
        else:
            found = 1
            break
    if found == 0:
        return False, wp.vec3(0.0), 0.0
    # Refine the portal (v1, v2, v3) toward the boundary of D.
    for it in range(MPR_ITERATIONS):
        n = unit_or(wp.cross(v2 - v1, v3 - v1), -wp.normalize(v0))
        v4 = support_d(m, xa, sa, xb, sb, n, grow)
        inside = wp.dot(n, v1) >= 0.0
        if not inside and wp.dot(v4, n) <= 0.0:
            return False, wp.vec3(0.0), 0.0
        if wp.dot(v4 - v3, n) <= MPR_TOLERANCE or wp.dot(v4 - v1, n) <= MPR_TOLERANCE \
                or wp.dot(v4 - v2, n) <= MPR_TOLERANCE or it == MPR_ITERATIONS - 1:
            if not inside:
                return False, wp.vec3(0.0), 0.0
            return True, n, wp.dot(n, v1)
        c = wp.cross(v4, v0)
        if wp.dot(v1, c) > 0.0:
            if wp.dot(v2, c) > 0.0:
                v1 = v4
            else:
                v3 = v4
        else:
            if wp.dot(v3, c) > 0.0:
                v2 = v4
            else:
                v1 = v4
    return False, wp.vec3(0.0), 0.0


@wp.func
def support_gradient(m: ModelArrays, xa: wp.transform, sa: int, xb: wp.transform, sb: int, grow: float,
                     u0: wp.vec3, t1: wp.vec3, t2: wp.vec3, e1: float, e2: float):
    """Gradient over (e1, e2) of h_D(u) at u = normalize(u0 + e1 t1 + e2 t2): the support
    point's component along d u / d e_i (h_D is positively homogeneous, so its gradient is the
    support point)."""
    u = u0 + t1 * e1 + t2 * e2
    ln = wp.length(u)
    uh = u / ln
    p = support_d(m, xa, sa, xb, sb, uh, grow)
    pu = wp.dot(p, uh)
    return wp.vec2((wp.dot(p, t1) - wp.dot(uh, t1) * pu) / ln, (wp.dot(p, t2) - wp.dot(uh, t2) * pu) / ln)


@wp.func
def refine_normal(m: ModelArrays, xa: wp.transform, sa: int, xb: wp.transform, sb: int, grow: float,
                  n_d: wp.vec3, on_line: bool, line: wp.vec3):
    """Newton steps on the support function of D from the outward normal ``n_d`` (``on_line``:
    restricted to the normals perpendicular to unit ``line``); returns the normal and the depth
    h_D there. A step whose Hessian is not positive definite stops."""
    u = n_d
    if on_line:
        u = unit_or(u - line * wp.dot(u, line), n_d)
    for _it in range(NEWTON_ROUNDS):
        t1, t2 = perp_basis(u)
        if on_line:
            t1 = unit_or(wp.cross(line, u), t1)
            t2 = line
        g = support_gradient(m, xa, sa, xb, sb, grow, u, t1, t2, 0.0, 0.0)
        g1 = support_gradient(m, xa, sa, xb, sb, grow, u, t1, t2, NEWTON_STEP, 0.0)
        h00 = (g1[0] - g[0]) / NEWTON_STEP
        e1 = float(0.0)
        e2 = float(0.0)
        if on_line:
            if h00 <= 0.0:
                break
            e1 = -g[0] / h00
        else:
            g2 = support_gradient(m, xa, sa, xb, sb, grow, u, t1, t2, 0.0, NEWTON_STEP)
            h11 = (g2[1] - g[1]) / NEWTON_STEP
            h01 = 0.5 * ((g1[1] - g[1]) + (g2[0] - g[0])) / NEWTON_STEP
            det = h00 * h11 - h01 * h01
            if h00 <= 0.0 or det <= 0.0:
                break
            e1 = -(h11 * g[0] - h01 * g[1]) / det
            e2 = -(h00 * g[1] - h01 * g[0]) / det
        step = wp.sqrt(e1 * e1 + e2 * e2)
        if step > 0.2:  # stay in the basin of the Newton model
            e1 = e1 * 0.2 / step
            e2 = e2 * 0.2 / step
        u = wp.normalize(u + t1 * e1 + t2 * e2)
        if step < NORMAL_TOLERANCE:
            break
    return u, wp.dot(u, support_d(m, xa, sa, xb, sb, u, grow))


@wp.func
def support_kind(m: ModelArrays, x: wp.transform, k: int, u: wp.vec3):
    """What the support of shape ``k`` along +-u is: (0, -, -) a point where h is smooth, (1,
    axis, half length) a segment along a world axis through the shape origin's line, (2, -, -)
    a face, or a hull (not refined)."""
    t = m.shape_type[k]
    size = m.shape_size[k]
    rot = wp.quat_to_matrix(wp.transform_get_rotation(x))
    if t == SPHERE or t == ELLIPSOID:
        return 0, wp.vec3(0.0), 0.0
    if t == CAPSULE or t == CYLINDER:
        a = wp.vec3(rot[0, 2], rot[1, 2], rot[2, 2])
        al = wp.abs(wp.dot(a, u))
        if al < KINK:
            return 1, a, size[1]
        if t == CYLINDER and al > 1.0 - 0.5 * KINK * KINK:
            return 2, wp.vec3(0.0), 0.0
        return 0, wp.vec3(0.0), 0.0
    if t == BOX:
        small = int(0)
        axis = int(0)
        for i in range(3):
            if wp.abs(rot[0, i] * u[0] + rot[1, i] * u[1] + rot[2, i] * u[2]) < KINK:
                small += 1
                axis = i
        if small == 0:
            return 0, wp.vec3(0.0), 0.0
        if small == 1:
            return 1, wp.vec3(rot[0, axis], rot[1, axis], rot[2, axis]), size[axis]
    return 2, wp.vec3(0.0), 0.0


@wp.func
def refine_curved(m: ModelArrays, xa: wp.transform, sa: int, xb: wp.transform, sb: int, grow: float,
                  n_d: wp.vec3, depth: float):
    """The normal and depth of a pair with an ellipsoid, refined per the module docstring."""
    # The other shape (A when both are ellipsoids) decides where h_D has kinks.
    other_is_a = m.shape_type[sb] == ELLIPSOID
    xo = wp.where(other_is_a, xa, xb)
    so = wp.where(other_is_a, sa, sb)
    kind, line, half = support_kind(m, xo, so, n_d)
    if kind == 1:
        u, d = refine_normal(m, xa, sa, xb, sb, grow, n_d, True, line)
        # On the segment only if the ellipsoid's deepest point projects inside it; else the
        # support is the segment's end, a point.
        q = wp.where(other_is_a, support(m, xb, sb, u), support(m, xa, sa, -u))
        if wp.abs(wp.dot(q - wp.transform_get_translation(xo), line)) <= half:
            return u, d
        kind = 0
    if kind == 0:
        return refine_normal(m, xa, sa, xb, sb, grow, n_d, False, wp.vec3(0.0))
    return n_d, depth


@wp.func
def closest_on_segment(p: Any, a: Any, b: Any):
    """Point of segment [a, b] closest to p (one world or a lane group, kernels/lanes.py)."""
    ab = b - a
    denom = dot3(ab, ab)
    zero = bc(0.0, denom)
    t = pick(gt(denom, bc(1.0e-12, denom)), clamp_(fdiv(dot3(p - a, ab), denom), zero, bc(1.0, denom)), zero)
    return a + smul3(t, ab)


@wp.func
def is_polytope(m: ModelArrays, k: int):
    t = m.shape_type[k]
    return t == BOX or t == HULL


@wp.func
def put(px: vec16, py: vec16, pz: vec16, i: int, p: wp.vec3):
    px[i] = p[0]
    py[i] = p[1]
    pz[i] = p[2]
    return px, py, pz


@wp.func
def feature(m: ModelArrays, x: wp.transform, k: int, d: wp.vec3):
    """Support feature of shape ``k`` along unit ``d`` (toward the other shape): points (up to
    16, a face's loop in order), their count, and the face's outward normal (count >= 3)."""
    px = vec16()
    py = vec16()
    pz = vec16()
    count = int(1)
    nf = d
    t = m.shape_type[k]
    size = m.shape_size[k]
    rot = wp.quat_to_matrix(wp.transform_get_rotation(x))
    c = wp.transform_get_translation(x)
    if t == BOX:
        best = float(-2.0)
        axis = int(0)
        for i in range(3):
            ai = wp.vec3(rot[0, i], rot[1, i], rot[2, i])
            di = wp.abs(wp.dot(ai, d))
            if di > best:
                best = di
                axis = i
        k1 = (axis + 1) % 3
        k2 = (axis + 2) % 3
        nf = wp.vec3(rot[0, axis], rot[1, axis], rot[2, axis])
        nf = nf * sign_of(wp.dot(nf, d))
        e1 = wp.vec3(rot[0, k1], rot[1, k1], rot[2, k1]) * size[k1]
        e2 = wp.vec3(rot[0, k2], rot[1, k2], rot[2, k2]) * size[k2]
        fc = c + nf * size[axis]
        px, py, pz = put(px, py, pz, 0, fc - e1 - e2)
        px, py, pz = put(px, py, pz, 1, fc + e1 - e2)
        px, py, pz = put(px, py, pz, 2, fc + e1 + e2)
        px, py, pz = put(px, py, pz, 3, fc - e1 + e2)
        count = 4
    elif t == HULL:
        dl = wp.transpose(rot) * d
        best = float(-2.0)
        face = int(0)
        f0 = m.shape_face_start[k]
        for f in range(f0, f0 + m.shape_face_count[k]):
            pl = m.face_plane[f]
            df = wp.dot(wp.vec3(pl[0], pl[1], pl[2]), dl)
            if df > best:
                best = df
                face = f
        pl = m.face_plane[face]
        nf = rot * wp.vec3(pl[0], pl[1], pl[2])
        count = m.face_vert_count[face]
        for i in range(count):
            px, py, pz = put(px, py, pz, i, wp.transform_point(x, m.hull_vert[m.face_vert[m.face_vert_start[face] + i]]))
    elif t == CYLINDER:
        a = wp.vec3(rot[0, 2], rot[1, 2], rot[2, 2])
        al = wp.dot(a, d)
        side = d - a * al
        if wp.abs(al) > 0.7:
            # Cap: an octagon on the rim with one corner at the deepest rim point.
            nf = a * sign_of(al)
            u = unit_or(side, wp.vec3(0.0))
            if wp.length(u) == 0.0:
                u, _w = perp_basis(nf)
            w = wp.cross(nf, u)
            cc = c + nf * size[1]
            for i in range(8):
                ang = float(i) * 0.7853981633974483
                px, py, pz = put(px, py, pz, i, cc + (u * wp.cos(ang) + w * wp.sin(ang)) * size[0])
            count = 8
        elif wp.abs(al) < 0.3:
            # Side line: the rim's generator nearest the other shape.
            radial = unit_or(side, wp.vec3(0.0)) * size[0]
            px, py, pz = put(px, py, pz, 0, c - a * size[1] + radial)
            px, py, pz = put(px, py, pz, 1, c + a * size[1] + radial)
            count = 2
        else:
            px, py, pz = put(px, py, pz, 0, support(m, x, k, d))
    elif t == CAPSULE:
        a = wp.vec3(rot[0, 2], rot[1, 2], rot[2, 2])
        px, py, pz = put(px, py, pz, 0, c - a * size[1] + d * size[0])
        px, py, pz = put(px, py, pz, 1, c + a * size[1] + d * size[0])
        count = 2
    else:
        px, py, pz = put(px, py, pz, 0, support(m, x, k, d))
    return px, py, pz, count, nf


@wp.func
def clip16(px: vec16, py: vec16, pz: vec16, count: int, axis: wp.vec3, offset: float):
    """Sutherland-Hodgman: the part of a convex polygon (count <= 16) with dot(p, axis) <= offset;
    a 2-point polygon is a segment, clipped to its part on that side."""
    ox = vec16()
    oy = vec16()
    oz = vec16()
    n = int(0)
    if count == 2:
        p = wp.vec3(px[0], py[0], pz[0])
        q = wp.vec3(px[1], py[1], pz[1])
        dp = wp.dot(p, axis) - offset
        dq = wp.dot(q, axis) - offset
        if dp <= 0.0 and dq <= 0.0:
            return px, py, pz, 2
        if dp > 0.0 and dq > 0.0:
            return ox, oy, oz, 0
        x = p + (q - p) * (dp / (dp - dq))
        if dp <= 0.0:
            ox, oy, oz = put(ox, oy, oz, 0, p)
        else:
            ox, oy, oz = put(ox, oy, oz, 0, q)
        ox, oy, oz = put(ox, oy, oz, 1, x)
        return ox, oy, oz, 2
    for i in range(count):
        j = (i + 1) % count
        p = wp.vec3(px[i], py[i], pz[i])
        q = wp.vec3(px[j], py[j], pz[j])
        dp = wp.dot(p, axis) - offset
        dq = wp.dot(q, axis) - offset
        if dp <= 0.0 and n < 16:
            ox, oy, oz = put(ox, oy, oz, n, p)
            n += 1
        if (dp <= 0.0) != (dq <= 0.0) and n < 16:
            ox, oy, oz = put(ox, oy, oz, n, p + (q - p) * (dp / (dp - dq)))
            n += 1
    return ox, oy, oz, n


@wp.struct
class ManifoldPick:
    """The manifold policy's running choice over a contact polygon's points (manifold_take):
    for each diagonal slot 0..3 (directions -fu-fv, fu-fv, fu+fv, -fu+fv of the reference face's
    basis) the point of greatest projection so far, its projection and separation; and the
    deepest point. Points are fed one at a time, so a routine that knows its polygon's vertices
    (box_face_contacts) never stores the polygon. ManifoldPickLanes: the same of a lane group
    (the box-box pairs of kernels/step_lanes.py)."""

    value: wp.vec4  # each slot's greatest projection [m] (-1e30: no point yet)
    sep: wp.vec4  # its point's separation [m]
    q: mat43  # row k: slot k's point [m]
    deep_q: wp.vec3  # the deepest point [m] and its separation
    deep_sep: float


@wp.struct
class ManifoldPickLanes:
    value: lane4
    sep: lane4
    q: lane12  # rows 3 k .. 3 k + 2: slot k's point [m]
    deep_q: lane3
    deep_sep: lane


@wp.func
def manifold_start(like: float):
    pk = ManifoldPick()
    pk.value = wp.vec4(-1.0e30)
    pk.deep_sep = 1.0e30
    return pk


@wp.func
def manifold_start(like: lane):
    pk = ManifoldPickLanes()
    v = lane4()
    for k in range(4):
        v[k] = lane(-1.0e30)
    pk.value = v
    pk.deep_sep = lane(1.0e30)
    return pk


@wp.func
def manifold_take(pk: Any, q: Any, sep: Any, a: Any, b: Any, found: Any):
    """``pk`` after point q [m] with separation ``sep`` [m] and coordinates (a, b) [m] along the
    face basis (fu, fv) (any common offset: only their order matters) where ``found`` holds
    (one world: ManifoldPick, bool; a lane group: ManifoldPickLanes, a lane mask). The first of
    equal projections is kept."""
    out = pk
    v = pk.value
    t = pk.sep
    pts = pk.q
    d = mk4(-a - b, a - b, a + b, b - a)
    for k in range(4):
        take = both(found, gt(d[k], v[k]))
        v[k] = pick(take, d[k], v[k])
        t[k] = pick(take, sep, t[k])
        pts = with_row43(pts, k, pick3(take, q, row43(pts, k)))
    out.value = v
    out.sep = t
    out.q = pts
    deep = both(found, lt(sep, pk.deep_sep))
    out.deep_sep = pick(deep, sep, pk.deep_sep)
    out.deep_q = pick3(deep, q, pk.deep_q)
    return out


@wp.func
def manifold_kept(pk: Any):
    """Which diagonal slots of a pick hold a contact (flag_ 0 / 1 per slot: a point, not the
    point of an earlier slot: a point that serves two diagonals counts once), and the least
    separation among them [m] (1e30: none). One world or a lane group (as manifold_take)."""
    like = pk.deep_sep
    kept = zero4(like)
    picked = bc(1.0e30, like)
    for slot in range(4):
        q = row43(pk.q, slot)
        ok = gt(pk.value[slot], bc(-1.0e30, like))
        for j in range(slot):
            ok = both(ok, not_(both(on_(kept[j]), lt(len3(row43(pk.q, j) - q), bc(1.0e-6, like)))))
        kept[slot] = flag_(ok)
        picked = pick(ok, min_(picked, pk.sep[slot]), picked)
    return kept, picked


@wp.func
def manifold_write(
    m: ModelArrays, s: Scratch, world: int, p: int, sa: int, sb: int, pk: ManifoldPick, nr: wp.vec3,
    n_ab: wp.vec3, margin: float, dt: float, contact_soft: wp.vec3,
):
    """The contacts of a polygon's pick (manifold_take over all its points, touching or not: a
    slot whose corner lifts off stays empty rather than taking another corner, and that corner's
    warm start the wrong impulse): each kept diagonal slot's point within the margin (features
    0..3, each holding the same corner step after step for the warm start; manifold_kept), and
    the deepest point (feature 4) when it is deeper than those by more than 0.1 mm (a tilted
    disc's lowest rim point lies between two diagonals). A contact sits halfway between the point
    and the reference plane (outward normal nr). Returns how many were written. The lane
    group's: step_lanes.box_box_lanes, with these tests."""
    kept, picked_sep = manifold_kept(pk)
    written = int(0)
    for slot in range(4):
        if kept[slot] != 0.0:
            sep = pk.sep[slot]
            if sep <= margin:
                write_contact(m, s, world, p, slot, sa, sb, pk.q[slot] - nr * (0.5 * sep), n_ab, sep, margin, dt,
                              contact_soft)
                written += 1
    if pk.deep_sep < picked_sep - 1.0e-4 and pk.deep_sep <= margin:
        write_contact(m, s, world, p, 4, sa, sb, pk.deep_q - nr * (0.5 * pk.deep_sep), n_ab, pk.deep_sep, margin,
                      dt, contact_soft)
        written += 1
    return written


@wp.func
def write_manifold(
    m: ModelArrays, s: Scratch, world: int, p: int, sa: int, sb: int, px: vec16, py: vec16, pz: vec16,
    count: int, nr: wp.vec3, ref_point: wp.vec3, fu: wp.vec3, fv: wp.vec3, n_ab: wp.vec3, margin: float,
    dt: float, contact_soft: wp.vec3,
):
    """Contacts of clipped points (count of px, py, pz) against the reference plane (outward
    normal nr through ref_point), (fu, fv) a basis of the plane: manifold_write's choice.
    Returns how many were written."""
    pk = manifold_start(0.0)
    for i in range(count):
        q = wp.vec3(px[i], py[i], pz[i])
        pk = manifold_take(pk, q, wp.dot(nr, q - ref_point), wp.dot(q, fu), wp.dot(q, fv), True)
    return manifold_write(m, s, world, p, sa, sb, pk, nr, n_ab, margin, dt, contact_soft)


@wp.func
def collide_convex(
    m: ModelArrays, s: Scratch, body_q: wp.array2d(dtype=wp.transform), world: int, p: int, sa: int,
    sb: int, margin: float, dt: float, contact_soft: wp.vec3,
):
    xa = shape_pose(m, body_q, world, sa)
    xb = shape_pose(m, body_q, world, sb)
    hit, n_d, depth = mpr(m, xa, sa, xb, sb, margin)
    if not hit:
        return
    convex_manifold(m, s, world, p, sa, sb, xa, xb, n_d, depth, margin, dt, contact_soft)


@wp.func
def collide_convex_curved(
    m: ModelArrays, s: Scratch, body_q: wp.array2d(dtype=wp.transform), world: int, p: int, sa: int,
    sb: int, margin: float, dt: float, contact_soft: wp.vec3,
):
    """collide_convex for pairs with an ellipsoid: MPR's normal refined (module docstring). A
    routine of its own so scenes without ellipsoids do not compile the refinement."""
    xa = shape_pose(m, body_q, world, sa)
    xb = shape_pose(m, body_q, world, sb)
    hit, n_d, depth = mpr(m, xa, sa, xb, sb, margin)
    if not hit:
        return
    # March the ray's direction onto the normal. The interior point -d/2 n_D lies inside D,
    # whose boundary is >= d from the origin.
    for _r in range(REFINE_ROUNDS):
        hit2, n2, depth2 = mpr_from(m, xa, sa, xb, sb, margin, n_d * (-0.5 * wp.max(depth, 2.0e-6)))
        if not hit2:
            break
        moved = wp.length(n2 - n_d)
        n_d = n2
        depth = depth2
        if moved < NORMAL_TOLERANCE:
            break
    n_d, depth = refine_curved(m, xa, sa, xb, sb, margin, n_d, depth)
    if depth <= 0.0:
        return
    convex_manifold(m, s, world, p, sa, sb, xa, xb, n_d, depth, margin, dt, contact_soft)


@wp.func
def convex_manifold(
    m: ModelArrays, s: Scratch, world: int, p: int, sa: int, sb: int, xa: wp.transform, xb: wp.transform,
    n_d: wp.vec3, depth: float, margin: float, dt: float, contact_soft: wp.vec3,
):
    """The contacts of a convex pair from D's outward normal n_D and depth (module docstring, 2)."""
    n = -n_d  # from A to B
    sep = margin - depth
    ax, ay, az, ac, an = feature(m, xa, sa, n)
    bx, by, bz, bc, bn = feature(m, xb, sb, -n)
    # Reference: the face better aligned with the normal (its own outward normal).
    use_a = ac >= 3 and (bc < 3 or wp.dot(an, n) >= wp.dot(bn, -n))
    use_b = bc >= 3 and not use_a
    written = int(0)
    if use_a or use_b:
        rx = ax
        ry = ay
        rz = az
        rc = ac
        nr = an
        ix = vec16()
        iy = vec16()
        iz = vec16()
        ic = int(0)
        if use_b:
            rx = bx
            ry = by
            rz = bz
            rc = bc
            nr = bn
            ix, iy, iz, ic, _na = feature(m, xa, sa, -nr)
        else:
            ix, iy, iz, ic, _nb = feature(m, xb, sb, -nr)
        if ic >= 1:
            centroid = wp.vec3(0.0)
            for i in range(rc):
                centroid += wp.vec3(rx[i], ry[i], rz[i])
            centroid = centroid / float(rc)
            for i in range(rc):
                j = (i + 1) % rc
                e0 = wp.vec3(rx[i], ry[i], rz[i])
                side = wp.cross(wp.vec3(rx[j], ry[j], rz[j]) - e0, nr)
                if wp.dot(side, centroid - e0) > 0.0:
                    side = -side
                ln = wp.length(side)
                if ln > 1.0e-12 and ic > 0:
                    side = side / ln
                    ix, iy, iz, ic = clip16(ix, iy, iz, ic, side, wp.dot(side, e0))
            # The rows take the reference face's normal, oriented from A to B.
            n_row = wp.where(use_a, nr, -nr)
            # Slots on a basis of the A-to-B normal: when two faces tie and the reference flips
            # from one shape to the other, each corner keeps its slot (and its warm start).
            fu, fv = perp_basis(n_row)
            written = write_manifold(m, s, world, p, sa, sb, ix, iy, iz, ic, nr, wp.vec3(rx[0], ry[0], rz[0]),
                                     fu, fv, n_row, margin, dt, contact_soft)
    elif ac == 2 and bc == 2:
        a0 = wp.vec3(ax[0], ay[0], az[0])
        da = wp.vec3(ax[1], ay[1], az[1]) - a0
        b0 = wp.vec3(bx[0], by[0], bz[0])
        b1 = wp.vec3(bx[1], by[1], bz[1])
        la = wp.length(da)
        lb = wp.length(b1 - b0)
        if la > 1.0e-9 and lb > 1.0e-9:
            da = da / la
            if wp.abs(wp.dot(da, (b1 - b0) / lb)) > 0.99:
                # Parallel side lines touch along their overlap: its two ends.
                t0 = wp.max(0.0, wp.min(wp.dot(b0 - a0, da), wp.dot(b1 - a0, da)))
                t1 = wp.min(la, wp.max(wp.dot(b0 - a0, da), wp.dot(b1 - a0, da)))
                if t1 > t0:
                    for e in range(2):
                        t = wp.where(e == 0, t0, t1)
                        on_a = a0 + da * t
                        # The matching point of B's line, which is parallel to da.
                        on_b = b0 + da * (t - wp.dot(b0 - a0, da))
                        sep_e = wp.dot(n, on_b - on_a)
                        write_contact(m, s, world, p, e, sa, sb, 0.5 * (on_a + on_b), n, sep_e, margin, dt,
                                      contact_soft)
                        written += 1
    if written == 0:
        # One contact at the support points along the normal; a polytope's support along a face
        # normal is any corner of that face, so the other shape's point is taken when one is.
        pa = support(m, xa, sa, n)
        pb = support(m, xb, sb, -n)
        # A side line is all support points: take its point nearest the other shape's.
        for _round in range(3):
            if ac == 2:
                pa = closest_on_segment(pb, wp.vec3(ax[0], ay[0], az[0]), wp.vec3(ax[1], ay[1], az[1]))
            if bc == 2:
                pb = closest_on_segment(pa, wp.vec3(bx[0], by[0], bz[0]), wp.vec3(bx[1], by[1], bz[1]))
        point = 0.5 * (pa + pb)
        if is_polytope(m, sa) and not is_polytope(m, sb):
            point = pb - n * (0.5 * sep)
        elif is_polytope(m, sb) and not is_polytope(m, sa):
            point = pa + n * (0.5 * sep)
        write_contact(m, s, world, p, 4, sa, sb, point, n, sep, margin, dt, contact_soft)


@wp.func
def collide_plane_convex(
    m: ModelArrays, s: Scratch, body_q: wp.array2d(dtype=wp.transform), world: int, p: int, sa: int,
    sb: int, margin: float, dt: float, contact_soft: wp.vec3,
):
    """Plane with a cylinder or a hull: the shape's support feature toward the plane (a hull's
    vertices all count: one resting on an edge touches at both its ends), reduced to 4."""
    xa = shape_pose(m, body_q, world, sa)
    xb = shape_pose(m, body_q, world, sb)
    n = wp.transform_vector(xa, wp.vec3(0.0, 0.0, 1.0))
    p0 = wp.transform_get_translation(xa)
    px = vec16()
    py = vec16()
    pz = vec16()
    count = int(0)
    if m.shape_type[sb] == HULL:
        # The 16 deepest vertices cover any face a hull rests on within the clipping buffer.
        v0 = m.shape_vert_start[sb]
        for i in range(v0, v0 + m.shape_vert_count[sb]):
            q = wp.transform_point(xb, m.hull_vert[i])
            h = wp.dot(n, q - p0)
            if h <= margin:
                if count < 16:
                    px, py, pz = put(px, py, pz, count, q)
                    count += 1
                else:
                    # Replace the highest kept vertex if this one is lower.
                    hi = int(0)
                    hh = float(-1.0e30)
                    for j in range(16):
                        hj = wp.dot(n, wp.vec3(px[j], py[j], pz[j]) - p0)
                        if hj > hh:
                            hh = hj
                            hi = j
                    if h < hh:
                        px, py, pz = put(px, py, pz, hi, q)
    else:
        px, py, pz, count, _nf = feature(m, xb, sb, -n)
    fu, fv = perp_basis(n)
    write_manifold(m, s, world, p, sa, sb, px, py, pz, count, n, p0, fu, fv, n, margin, dt, contact_soft)
