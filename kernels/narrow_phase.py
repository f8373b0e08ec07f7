"""Narrow phase: one routine per shape-pair type, compiled only when the scene has that type.

Each routine writes the manifold of the contact region through ``contacts.write_contact``, one
call per feature (a box corner, a capsule end, a clipped face point); the feature number is the
contact's identity from step to step, which the warm start matches. Features farther apart than
the pair's margin are not written. The normal points from shape a (lower ShapeType) to shape b.

plane-sphere (1 feature), plane-capsule (2 ends), plane-box (8 corners), sphere-sphere (1),
sphere-capsule (1), sphere-box (1), capsule-capsule (2: closest points, and the far end of a
near-parallel pair), box-box (the 15 separating axes from the relative rotation; a face contact
clips the incident face to the reference face in its basis and keeps, through convex.py's
manifold policy, 4 diagonal extremes and the deepest point; an edge contact: 1), plane-ellipsoid
(1: the deepest point); every other convex pair (cylinders, hulls, ellipsoids, capsule-box)
through convex.py.
"""

import functools
from typing import Any

import warp as wp

from .arrays import ModelArrays, Scratch
from .constants import (SHAPE_BOX as BOX, SHAPE_CAPSULE as CAPSULE, SHAPE_CYLINDER as CYLINDER,
                        SHAPE_ELLIPSOID as ELLIPSOID, SHAPE_HULL as HULL, SHAPE_PLANE as PLANE,
                        SHAPE_SPHERE as SPHERE)
from .broad_phase import shape_pose
from .constants import SOURCE_DIGEST
from .contacts import write_contact
from .convex import (closest_on_segment, collide_convex, collide_convex_curved, collide_plane_convex,
                     ellipsoid_support_local, manifold_start, manifold_take, manifold_write)
from .heightfield import HFIELD_PAIR_FUNCS, HFIELD_PAIR_SLOTS
from .lanes import (abs_, any_, bc, bc3, both, col3, col3_at, comp_at, cross3, div3, dot3, e33, eq, fdiv, fmul, gt, le,
                    len3, lt, mk3, mk33, mm33, mv33, ne, next3, norm3, pick, pick3, rt, smul3, tr33, xpoint, xpos, xvec,
                    zero4)

# (ShapeType a, ShapeType b) -> the most contacts one pair writes in a step.
PAIR_SLOTS = {(PLANE, SPHERE): 1, (PLANE, CAPSULE): 2, (PLANE, BOX): 8, (SPHERE, SPHERE): 1,
              (SPHERE, CAPSULE): 1, (SPHERE, BOX): 1, (CAPSULE, CAPSULE): 2, (BOX, BOX): 5}
# Pairs through the generic convex routine (convex.py): MPR and feature clipping, up to 4.
CONVEX_PAIRS = ((SPHERE, CYLINDER), (SPHERE, HULL), (CAPSULE, CYLINDER), (CAPSULE, BOX), (CAPSULE, HULL),
                (CYLINDER, CYLINDER), (CYLINDER, BOX), (CYLINDER, HULL), (BOX, HULL), (HULL, HULL))
# Ellipsoids (the last type code) pair with every type; all but the plane through convex.py's
# routine with the curved-normal refinement.
CURVED_PAIRS = ((SPHERE, ELLIPSOID), (CAPSULE, ELLIPSOID), (CYLINDER, ELLIPSOID), (BOX, ELLIPSOID),
                (HULL, ELLIPSOID), (ELLIPSOID, ELLIPSOID))
PAIR_SLOTS.update({(PLANE, CYLINDER): 5, (PLANE, HULL): 5, (PLANE, ELLIPSOID): 1})
PAIR_SLOTS.update({t: 5 for t in CONVEX_PAIRS + CURVED_PAIRS})


@wp.func
def plane_frame(m: ModelArrays, body_q: wp.array2d(dtype=wp.transform), world: int, k: int):
    """World normal (the local z axis) and a point of plane shape ``k``."""
    x = shape_pose(m, body_q, world, k)
    return wp.transform_vector(x, wp.vec3(0.0, 0.0, 1.0)), wp.transform_get_translation(x)


@wp.func
def plane_point_contact(n: Any, p0: Any, q: Any, r: float):
    """Contact of a point q [m] inflated by radius r (a sphere's center, a capsule's end: r; a
    box corner: 0) with the plane through p0 with unit normal n: the point midway in the overlap
    and the separation [m] (< 0: penetration). One world or a lane group (kernels/lanes.py)."""
    sep = dot3(n, q - p0) - bc(r, q[0])
    return q - smul3(bc(r, q[0]) + sep * 0.5, n), sep


@wp.func
def box_corner(half: wp.vec3, k: int):
    """Corner k (0..7) of a box of half extents ``half``, in its frame."""
    return wp.vec3(half[0] * (2.0 * float(k & 1) - 1.0), half[1] * (2.0 * float((k >> 1) & 1) - 1.0),
                   half[2] * (2.0 * float((k >> 2) & 1) - 1.0))


@wp.func
def plane_sphere_feature(n: Any, p0: Any, xb: Any, size: wp.vec3, f: int):
    """A sphere at pose xb against the plane through p0 with unit normal n: its center inflated
    by its radius (plane_point_contact's point and separation [m]). One world (xb a transform, n
    and p0 vec3) or a lane group (lanex, lane3: kernels/step_lanes.py)."""
    return plane_point_contact(n, p0, xpos(xb), size[0])


@wp.func
def plane_capsule_feature(n: Any, p0: Any, xb: Any, size: wp.vec3, f: int):
    """End f (0, 1) of a capsule's segment, inflated by its radius, against the plane."""
    q = xpos(xb) + xvec(xb, wp.vec3(0.0, 0.0, size[1])) * (2.0 * float(f) - 1.0)
    return plane_point_contact(n, p0, q, size[0])


@wp.func
def plane_box_feature(n: Any, p0: Any, xb: Any, size: wp.vec3, f: int):
    """Corner f (0..7) of a box against the plane."""
    return plane_point_contact(n, p0, xpoint(xb, box_corner(size, f)), 0.0)


@wp.func
def collide_plane_sphere(
    m: ModelArrays, s: Scratch, body_q: wp.array2d(dtype=wp.transform), world: int, p: int, sa: int,
    sb: int, margin: float, dt: float, contact_soft: wp.vec3,
):
    n, p0 = plane_frame(m, body_q, world, sa)
    point, sep = plane_sphere_feature(n, p0, shape_pose(m, body_q, world, sb), m.shape_size[sb], 0)
    write_contact(m, s, world, p, 0, sa, sb, point, n, sep, margin, dt, contact_soft)


@wp.func
def collide_plane_capsule(
    m: ModelArrays, s: Scratch, body_q: wp.array2d(dtype=wp.transform), world: int, p: int, sa: int,
    sb: int, margin: float, dt: float, contact_soft: wp.vec3,
):
    n, p0 = plane_frame(m, body_q, world, sa)
    xb = shape_pose(m, body_q, world, sb)
    for k in range(2):
        point, sep = plane_capsule_feature(n, p0, xb, m.shape_size[sb], k)
        write_contact(m, s, world, p, k, sa, sb, point, n, sep, margin, dt, contact_soft)


@wp.func
def collide_plane_box(
    m: ModelArrays, s: Scratch, body_q: wp.array2d(dtype=wp.transform), world: int, p: int, sa: int,
    sb: int, margin: float, dt: float, contact_soft: wp.vec3,
):
    n, p0 = plane_frame(m, body_q, world, sa)
    xb = shape_pose(m, body_q, world, sb)
    # The manifold is every corner within the margin: a resting box stands on its four corners.
    for k in range(8):
        point, sep = plane_box_feature(n, p0, xb, m.shape_size[sb], k)
        write_contact(m, s, world, p, k, sa, sb, point, n, sep, margin, dt, contact_soft)


@wp.func
def collide_plane_ellipsoid(
    m: ModelArrays, s: Scratch, body_q: wp.array2d(dtype=wp.transform), world: int, p: int, sa: int,
    sb: int, margin: float, dt: float, contact_soft: wp.vec3,
):
    # The deepest point is the support along -n: p = c - R diag(r^2) R^T n / |diag(r) R^T n|.
    n, p0 = plane_frame(m, body_q, world, sa)
    xb = shape_pose(m, body_q, world, sb)
    nl = wp.quat_rotate_inv(wp.transform_get_rotation(xb), -n)
    q = wp.transform_point(xb, ellipsoid_support_local(m.shape_size[sb], nl))
    sep = wp.dot(n, q - p0)
    write_contact(m, s, world, p, 0, sa, sb, q - n * (0.5 * sep), n, sep, margin, dt, contact_soft)


@wp.func
def capsule_ends(m: ModelArrays, x: wp.transform, k: int):
    h = wp.transform_vector(x, wp.vec3(0.0, 0.0, m.shape_size[k][1]))
    c = wp.transform_get_translation(x)
    return c - h, c + h


@wp.func
def write_sphere_contact(
    m: ModelArrays, s: Scratch, world: int, p: int, feature: int, sa: int, sb: int, ca: wp.vec3, ra: float,
    cb: wp.vec3, rb: float, margin: float, dt: float, contact_soft: wp.vec3,
):
    """Contact between two spheres (or swept-sphere closest points) centered ca and cb."""
    point, n, sep = sphere_pair_contact(ca, ra, cb, rb)
    write_contact(m, s, world, p, feature, sa, sb, point, n, sep, margin, dt, contact_soft)


@wp.func
def sphere_pair_contact(ca: Any, ra: float, cb: Any, rb: float):
    """Point midway in the overlap, unit normal from a to b (+z when the centers coincide) and
    separation [m] of spheres (ca, ra) and (cb, rb); one world or a lane group."""
    d = cb - ca
    dist = len3(d)
    n = pick3(gt(dist, bc(1.0e-9, dist)), div3(d, dist), bc3(wp.vec3(0.0, 0.0, 1.0), dist))
    sep = dist - bc(ra, dist) - bc(rb, dist)
    return ca + smul3(bc(ra, dist) + sep * 0.5, n), n, sep


@wp.func
def capsule_capsule_points(a0: Any, a1: Any, b0: Any, b1: Any):
    """The closest points (pa, pb) of segments [a0, a1] and [b0, b1] (alternate projections:
    three rounds are exact for crossing segments and within round-off otherwise), the end of
    segment a farthest from pa, and whether the segments are near-parallel (|cos| > 0.99: then
    the contact is a line and the far end makes a second contact)."""
    pa = closest_on_segment((b0 + b1) * 0.5, a0, a1)
    pb = closest_on_segment(pa, b0, b1)
    for _it in range(3):
        pa = closest_on_segment(pb, a0, a1)
        pb = closest_on_segment(pa, b0, b1)
    da = norm3(a1 - a0)
    db = norm3(b1 - b0)
    far = pick3(gt(len3(a1 - pa), len3(a0 - pa)), a1, a0)
    parallel = gt(abs_(dot3(da, db)), bc(0.99, pa[0]))
    return pa, pb, far, parallel


@wp.func
def collide_sphere_capsule(
    m: ModelArrays, s: Scratch, body_q: wp.array2d(dtype=wp.transform), world: int, p: int, sa: int,
    sb: int, margin: float, dt: float, contact_soft: wp.vec3,
):
    ca = wp.transform_get_translation(shape_pose(m, body_q, world, sa))
    e0, e1 = capsule_ends(m, shape_pose(m, body_q, world, sb), sb)
    q = closest_on_segment(ca, e0, e1)
    write_sphere_contact(m, s, world, p, 0, sa, sb, ca, m.shape_size[sa][0], q, m.shape_size[sb][0], margin,
                         dt, contact_soft)


@wp.func
def collide_capsule_capsule(
    m: ModelArrays, s: Scratch, body_q: wp.array2d(dtype=wp.transform), world: int, p: int, sa: int,
    sb: int, margin: float, dt: float, contact_soft: wp.vec3,
):
    a0, a1 = capsule_ends(m, shape_pose(m, body_q, world, sa), sa)
    b0, b1 = capsule_ends(m, shape_pose(m, body_q, world, sb), sb)
    ra = m.shape_size[sa][0]
    rb = m.shape_size[sb][0]
    # Slot 0: the closest points of the two segments. Slot 1: for near-parallel capsules the
    # contact is a line; its other end comes from the end of segment a farthest from pa, so a
    # capsule lying on another does not pivot on one point.
    pa, pb, far, parallel = capsule_capsule_points(a0, a1, b0, b1)
    write_sphere_contact(m, s, world, p, 0, sa, sb, pa, ra, pb, rb, margin, dt, contact_soft)
    if parallel:
        write_sphere_contact(m, s, world, p, 1, sa, sb, far, ra, closest_on_segment(far, b0, b1), rb,
                             margin, dt, contact_soft)


@wp.func
def collide_sphere_box(
    m: ModelArrays, s: Scratch, body_q: wp.array2d(dtype=wp.transform), world: int, p: int, sa: int,
    sb: int, margin: float, dt: float, contact_soft: wp.vec3,
):
    ca = wp.transform_get_translation(shape_pose(m, body_q, world, sa))
    xb = shape_pose(m, body_q, world, sb)
    r = m.shape_size[sa][0]
    half = m.shape_size[sb]
    c = wp.transform_point(wp.transform_inverse(xb), ca)  # sphere center in the box frame
    q = wp.vec3(wp.clamp(c[0], -half[0], half[0]), wp.clamp(c[1], -half[1], half[1]),
                wp.clamp(c[2], -half[2], half[2]))
    d = q - c
    dist = wp.length(d)
    n = wp.vec3(0.0)
    sep = float(0.0)
    if dist > 1.0e-9:
        # Center outside: the normal runs from the center to the box's closest point.
        n = wp.transform_vector(xb, d / dist)
        sep = dist - r
    else:
        # Center inside: leave through the nearest face.
        axis = int(0)
        depth = half[0] - wp.abs(c[0])
        for i in range(1, 3):
            di = half[i] - wp.abs(c[i])
            if di < depth:
                depth = di
                axis = i
        local = wp.vec3(0.0)
        local[axis] = wp.where(c[axis] >= 0.0, -1.0, 1.0)  # the sphere exits along -n
        n = wp.transform_vector(xb, local)
        sep = -depth - r
    write_contact(m, s, world, p, 0, sa, sb, ca + n * (r + 0.5 * sep), n, sep, margin, dt, contact_soft)


@wp.func
def collide_sphere_sphere(
    m: ModelArrays, s: Scratch, body_q: wp.array2d(dtype=wp.transform), world: int, p: int, sa: int,
    sb: int, margin: float, dt: float, contact_soft: wp.vec3,
):
    ca = wp.transform_get_translation(shape_pose(m, body_q, world, sa))
    cb = wp.transform_get_translation(shape_pose(m, body_q, world, sb))
    write_sphere_contact(m, s, world, p, 0, sa, sb, ca, m.shape_size[sa][0], cb, m.shape_size[sb][0], margin,
                         dt, contact_soft)


@wp.func
def box_face_vertex(c: int, cu: Any, cv: Any, cs: Any, hu: Any, hv: Any, g0: Any, g1: Any, g2: Any, det: Any):
    """Candidate c (0..23) for a vertex of the incident face (corners (cu, cv, cs) in loop order;
    center g0, half edges g1, g2) clipped to the rectangle |u| <= hu, |v| <= hv, all in the
    reference face's basis: (is a vertex, u, v, separation). 0..3: the incident corners on the
    rectangle; 4..19: edge (c - 4) // 4's crossing of side (c - 4) % 4 (u = hu, -hu, v = hv,
    -hv) where it lies on the rectangle; 20..23: the rectangle's corners inside the incident
    face, lifted onto it (g1, g2's determinant ``det`` != 0). One world (floats, wp.vec4 corners)
    or a lane group (lanes, lane4): c is the same in every lane, the tests on the geometry are
    masks (u, v and the separation are whatever where the candidate is not a vertex)."""
    zero = bc(0.0, hu)
    one = bc(1.0, hu)
    found = gt(zero, zero)
    u = zero
    v = zero
    sep = zero
    if c < 4:
        u = cu[c]
        v = cv[c]
        sep = cs[c]
        found = both(le(abs_(u), hu), le(abs_(v), hv))
    elif c < 20:
        e = (c - 4) // 4
        side = (c - 4) % 4
        f = (e + 1) % 4
        sign = wp.where(side % 2 == 0, 1.0, -1.0)
        h = hv * sign
        a0 = cv[e]
        a1 = cv[f]
        if side < 2:
            h = hu * sign
            a0 = cu[e]
            a1 = cu[f]
        # Sutherland-Hodgman's crossing test (convex.clip16): one end inside, the other out.
        cross = ne(le(a0 - h, zero), le(a1 - h, zero))
        t = fdiv(h - a0, a1 - a0)
        sep = cs[e] + fmul(cs[f] - cs[e], t)
        if side < 2:
            u = h
            v = cv[e] + fmul(cv[f] - cv[e], t)
            found = both(cross, le(abs_(v), hv))
        else:
            u = cu[e] + fmul(cu[f] - cu[e], t)
            v = h
            found = both(cross, le(abs_(u), hu))
    else:
        r = c - 20
        u = hu * wp.where(r == 0 or r == 3, -1.0, 1.0)
        v = hv * wp.where(r < 2, -1.0, 1.0)
        du = u - g0[0]
        dv = v - g0[1]
        x = fdiv(fmul(du, g2[1]) - fmul(g2[0], dv), det)
        y = fdiv(fmul(g1[0], dv) - fmul(du, g1[1]), det)
        sep = g0[2] + fmul(g1[2], x) + fmul(g2[2], y)
        found = both(ne(det, zero), both(le(abs_(x), one), le(abs_(y), one)))
    return found, u, v, sep


@wp.func
def box_face_pick(rr: Any, ri: Any, cr: Any, ci: Any, ref_half: Any, inc_half: Any, face: Any, nr: Any):
    """Face contact of two boxes: the incident face of box ``inc`` (rotation ri, center ci, half
    extents inc_half) clipped to the side planes of face ``face`` (an index 0..2) of box ``ref``
    (rr, cr, ref_half; outward normal nr), through the manifold policy (convex.manifold_take):
    the pick, and the reference face's center. One world (mat33, vec3, face a float) or a lane
    group (lane33, lane3, a lane of indices: convex.ManifoldPickLanes).

    The clipping is done in the reference face's basis (fu, fv, nr) about its center, where the
    side planes are |u| <= hu, |v| <= hv: the polygon's vertices are the incident corners inside
    the rectangle, the crossings of the incident edges with its sides that lie on the rectangle,
    and the rectangle's corners inside the incident face (lifted onto the incident plane), each
    fed to the policy as it is found. The same polygon as Sutherland-Hodgman's (convex.clip16)
    without storing it: clipping the stored polygon four times took 0.67 us of the box pile's
    1.9 us per world-step of box-box routines (two face manifolds a world, lane kernel)."""
    like = nr[0]
    zero = bc(0.0, like)
    fc = cr + smul3(comp_at(ref_half, face), nr)
    # Incident face: the face of inc whose normal is most opposed to nr.
    k = zero
    best = zero
    for i in range(rt(3)):
        dk = dot3(col3(ri, i), nr)
        take = gt(abs_(dk), abs_(best))
        best = pick(take, dk, best)
        k = pick(take, bc(float(i), like), k)
    nk = smul3(pick(gt(best, zero), bc(-1.0, like), bc(1.0, like)), col3_at(ri, k))
    k1 = next3(k)
    k2 = next3(k1)
    e1 = smul3(comp_at(inc_half, k1), col3_at(ri, k1))
    e2 = smul3(comp_at(inc_half, k2), col3_at(ri, k2))
    a1 = next3(face)
    a2 = next3(a1)
    fu = col3_at(rr, a1)
    fv = col3_at(rr, a2)
    hu = comp_at(ref_half, a1)
    hv = comp_at(ref_half, a2)
    # The incident face g0 + x g1 + y g2 (|x|, |y| <= 1) in the face basis.
    rel = ci + smul3(comp_at(inc_half, k), nk) - fc
    g0 = mk3(dot3(rel, fu), dot3(rel, fv), dot3(rel, nr))
    g1 = mk3(dot3(e1, fu), dot3(e1, fv), dot3(e1, nr))
    g2 = mk3(dot3(e2, fu), dot3(e2, fv), dot3(e2, nr))
    # Its corners in loop order (x, y) = (-1, -1), (1, -1), (1, 1), (-1, 1).
    cu = zero4(like)
    cv = zero4(like)
    cs = zero4(like)
    for j in range(rt(4)):
        sx = wp.where(j == 0 or j == 3, -1.0, 1.0)
        sy = wp.where(j < 2, -1.0, 1.0)
        q = g0 + g1 * sx + g2 * sy
        cu[j] = q[0]
        cv[j] = q[1]
        cs[j] = q[2]
    # det != 0: the incident face is the one most facing nr (|nk . nr| >= 1 / sqrt 3).
    det = fmul(g1[0], g2[1]) - fmul(g2[0], g1[1])
    # One loop over the 24 candidates with one call site of the policy: unrolled, every call
    # site's ManifoldPick was a separate local the function zeroed on entry (a perf profile of
    # the box pile's lane kernel: a fifth of box_face_contacts in that prologue).
    pk = manifold_start(like)
    for c in range(24):
        found, u, v, sep = box_face_vertex(c, cu, cv, cs, hu, hv, g0, g1, g2, det)
        # Skipped where no world has the vertex (the take is masked: the same pick).
        if any_(found):
            pk = manifold_take(pk, fc + smul3(u, fu) + smul3(v, fv) + smul3(sep, nr), sep, u, v, found)
    return pk


@wp.func
def box_sat(ra: Any, rb: Any, ha: wp.vec3, hb: wp.vec3, d: Any):
    """The separating axis test of boxes a and b (rotations ra, rb, half extents ha, hb [m],
    center offset d = cb - ca [m]): (best, kind, index, ie, je, edge_ln): the least overlap [m]
    (< 0: apart by -best), its axis kind (0: a face of a, 1: a face of b, 2: an edge pair),
    the face index, the edge pair's axes and cross product length. One world (floats: the
    kind and indices as exact small floats) or a lane group (lanes).

    3 + 3 face normals, 9 edge-edge cross products; keep the least overlap, preferring faces (an
    edge axis must beat the best face by 5% of its magnitude) for stable face manifolds. The
    margin is |best|, not 0.95 best: while the boxes are still apart (best < 0, a speculative
    contact) 0.95 best is the easier bound, and two aligned boxes, whose edge crosses repeat the
    face normals, got one edge-edge point at the middle of the longer edge instead of the face
    manifold (a 1 cm box at 10 m/s went through a 5 mm wall: `python -m warpphys.envelope
    --case tunnelling`).

    Every projection comes from the relative rotation c[i, j] = a_i . b_j (a_i, b_j: the boxes'
    axes) and the center offset in each box's frame, the classic OBB test: for the face axis
    a_i the overlap is ha_i + sum_j |c_ij| hb_j - |ta_i|; for the edge axis a_i x b_j (length
    ln) the radii are ha_i1 |c_i2j| + ha_i2 |c_i1j| and hb_j1 |c_ij2| + hb_j2 |c_ij1| and the
    offset ta_i2 c_i1j - ta_i1 c_i2j, all over ln (i1, i2 and j1, j2: the other two axes in
    cyclic order). Projecting both boxes on each of the 15 axes instead (two 3x3 products per
    axis) took 0.84 us per world-step of the box pile's lane kernel for its 3 candidate pairs."""
    c = mm33(tr33(ra), rb)
    ac = mk33(abs_(e33(c, 0, 0)), abs_(e33(c, 0, 1)), abs_(e33(c, 0, 2)), abs_(e33(c, 1, 0)), abs_(e33(c, 1, 1)),
              abs_(e33(c, 1, 2)), abs_(e33(c, 2, 0)), abs_(e33(c, 2, 1)), abs_(e33(c, 2, 2)))
    ta = mv33(tr33(ra), d)
    tb = mv33(tr33(rb), d)
    like = ta[0]
    best = bc(1.0e30, like)
    kind = bc(0.0, like)
    index = bc(0.0, like)
    for i in range(3):
        overlap = (bc(ha[i], like) + e33(ac, i, 0) * hb[0] + e33(ac, i, 1) * hb[1] + e33(ac, i, 2) * hb[2]
                   - abs_(ta[i]))
        take = lt(overlap, best)
        best = pick(take, overlap, best)
        index = pick(take, bc(float(i), like), index)
    for j in range(3):
        overlap = (e33(ac, 0, j) * ha[0] + e33(ac, 1, j) * ha[1] + e33(ac, 2, j) * ha[2] + bc(hb[j], like)
                   - abs_(tb[j]))
        take = lt(overlap, best)
        best = pick(take, overlap, best)
        kind = pick(take, bc(1.0, like), kind)
        index = pick(take, bc(float(j), like), index)
    edge_ln = bc(1.0, like)
    ie = bc(0.0, like)
    je = bc(0.0, like)
    for i in range(3):
        i1 = (i + 1) % 3
        i2 = (i + 2) % 3
        for j in range(3):
            j1 = (j + 1) % 3
            j2 = (j + 2) % 3
            ln = len3(cross3(col3(ra, i), col3(rb, j)))
            overlap = fdiv(e33(ac, i2, j) * ha[i1] + e33(ac, i1, j) * ha[i2] + e33(ac, i, j2) * hb[j1]
                           + e33(ac, i, j1) * hb[j2] - abs_(fmul(ta[i2], e33(c, i1, j)) - fmul(ta[i1], e33(c, i2, j))),
                           ln)
            take = both(gt(ln, bc(1.0e-6, like)), lt(overlap, best - abs_(best) * 0.05 - bc(1.0e-4, like)))
            best = pick(take, overlap, best)
            kind = pick(take, bc(2.0, like), kind)
            ie = pick(take, bc(float(i), like), ie)
            je = pick(take, bc(float(j), like), je)
            edge_ln = pick(take, ln, edge_ln)
    return best, kind, index, ie, je, edge_ln


@wp.func
def box_sat_normal(ra: Any, rb: Any, kind: Any, index: Any, ie: Any, je: Any, edge_ln: Any, d: Any):
    """The unit contact normal from a to b of box_sat's axis (d = cb - ca)."""
    edge = div3(cross3(col3_at(ra, ie), col3_at(rb, je)), edge_ln)
    axis = pick3(eq(kind, bc(0.0, kind)), col3_at(ra, index), pick3(eq(kind, bc(1.0, kind)), col3_at(rb, index),
                                                                    edge))
    return pick3(lt(dot3(d, axis), bc(0.0, kind)), -axis, axis)


@wp.func
def box_edge_point(ra: Any, rb: Any, ca: Any, cb: Any, ha: wp.vec3, hb: wp.vec3, ie: Any, je: Any, n: Any):
    """Edge-edge contact point of boxes a and b (centers ca, cb) on box_sat's edge axes ie of a
    and je of b (normal n from a to b): the supporting edges of a (along n) and b (along -n),
    their closest points' midpoint."""
    like = ie
    zero = bc(0.0, like)
    ea = smul3(comp_at(bc3(ha, like), ie), col3_at(ra, ie))
    eb = smul3(comp_at(bc3(hb, like), je), col3_at(rb, je))
    pa = ca
    pb = cb
    for k in range(rt(3)):
        ak = col3(ra, k)
        bk = col3(rb, k)
        sa = pick(gt(dot3(ak, n), zero), bc(1.0, like), bc(-1.0, like))
        sb = pick(gt(dot3(bk, n), zero), bc(1.0, like), bc(-1.0, like))
        pa = pick3(ne(ie, bc(float(k), like)), pa + smul3(sa * ha[k], ak), pa)
        pb = pick3(ne(je, bc(float(k), like)), pb - smul3(sb * hb[k], bk), pb)
    qa = closest_on_segment(pb, pa - ea, pa + ea)
    qb = closest_on_segment(qa, pb - eb, pb + eb)
    for _it in range(rt(3)):
        qa = closest_on_segment(qb, pa - ea, pa + ea)
        qb = closest_on_segment(qa, pb - eb, pb + eb)
    return (qa + qb) * 0.5


@wp.func
def collide_box_box(
    m: ModelArrays, s: Scratch, body_q: wp.array2d(dtype=wp.transform), world: int, p: int, sa: int,
    sb: int, margin: float, dt: float, contact_soft: wp.vec3,
):
    """Box-box of one world: box_sat, then the face manifold (box_face_pick, convex.
    manifold_write) or the edge-edge point (feature 4: not one of the face slots, so a face
    manifold never inherits its impulse). The lane group's, with the same functions:
    step_lanes.box_box_lanes."""
    xa = shape_pose(m, body_q, world, sa)
    xb = shape_pose(m, body_q, world, sb)
    ra = wp.quat_to_matrix(wp.transform_get_rotation(xa))
    rb = wp.quat_to_matrix(wp.transform_get_rotation(xb))
    ha = m.shape_size[sa]
    hb = m.shape_size[sb]
    pa = wp.transform_get_translation(xa)
    pb = wp.transform_get_translation(xb)
    d = pb - pa
    best, kind, index, ie, je, edge_ln = box_sat(ra, rb, ha, hb, d)
    n = box_sat_normal(ra, rb, kind, index, ie, je, edge_ln, d)
    if -best > margin:
        return
    if kind == 0.0:
        pk = box_face_pick(ra, rb, pa, pb, ha, hb, index, n)
        manifold_write(m, s, world, p, sa, sb, pk, n, n, margin, dt, contact_soft)
    elif kind == 1.0:
        pk = box_face_pick(rb, ra, pb, pa, hb, ha, index, -n)
        manifold_write(m, s, world, p, sa, sb, pk, -n, n, margin, dt, contact_soft)
    else:
        write_contact(m, s, world, p, 4, sa, sb, box_edge_point(ra, rb, pa, pb, ha, hb, ie, je, n), n, -best, margin,
                      dt, contact_soft)


PAIR_FUNCS = {
    (PLANE, SPHERE): collide_plane_sphere,
    (PLANE, CAPSULE): collide_plane_capsule,
    (PLANE, BOX): collide_plane_box,
    (SPHERE, SPHERE): collide_sphere_sphere,
    (SPHERE, CAPSULE): collide_sphere_capsule,
    (SPHERE, BOX): collide_sphere_box,
    (CAPSULE, CAPSULE): collide_capsule_capsule,
    (BOX, BOX): collide_box_box,
    (PLANE, CYLINDER): collide_plane_convex,
    (PLANE, HULL): collide_plane_convex,
    (PLANE, ELLIPSOID): collide_plane_ellipsoid,
}
PAIR_FUNCS.update({t: collide_convex for t in CONVEX_PAIRS})
PAIR_FUNCS.update({t: collide_convex_curved for t in CURVED_PAIRS})
# Heightfields (kernels/heightfield.py): each primitive and hulls against the terrain grid.
PAIR_FUNCS.update(HFIELD_PAIR_FUNCS)
PAIR_SLOTS.update(HFIELD_PAIR_SLOTS)


@functools.cache
def make_pair_routine(contact_types: tuple, only: frozenset | None = None):
    """One broad-phase pair ``p`` of one world through its routine (``m.pair_kind`` indexes
    ``contact_types``, sorted (a, b) ShapeType ints), with the pair's speculative margin;
    ``only``: just those types' routines are compiled in (a pair of another type does nothing)."""
    funcs = [PAIR_FUNCS[t] if only is None or t in only else None for t in contact_types]
    name = "pair_routine_" + "_".join(f"{a}{b}" for (a, b), f in zip(contact_types, funcs) if f is not None)

    def pair_routine(m: ModelArrays, s: Scratch, body_q: wp.array2d(dtype=wp.transform), world: int, p: int,
                     dt: float, contact_soft: wp.vec3):
        sa = m.pair_a[p]
        sb = m.pair_b[p]
        kind = m.pair_kind[p]
        pair_margin = s.shape_margin[world, sa] + s.shape_margin[world, sb]
        # Warp hashes the wp.static(funcs[t]) below under its expression text, once for every t,
        # so an edit to any routine but the last left the module hash unchanged and a stale
        # kernel in the cache (found when an edit to collide_box_box did not reach the reduced
        # kernels). The kernels' source digest makes every edit rebuild the module.
        _digest = wp.static(SOURCE_DIGEST)
        for t in range(wp.static(len(funcs))):
            if wp.static(funcs[t] is not None):
                if kind == t:
                    wp.static(funcs[t])(m, s, body_q, world, p, sa, sb, pair_margin, dt, contact_soft)

    return wp.func(pair_routine, name=name, module="unique")


@functools.cache
def make_narrow_phase(contact_types: tuple, only: frozenset | None = None):
    """The narrow phase of one world for the pair types ``contact_types`` (sorted (a, b)
    ShapeType ints; ``m.pair_kind`` indexes this tuple): every broad-phase pair of the world
    from entry ``first`` on through its routine (make_pair_routine). One function for the three
    step kernels (maximal, maximal lanes, reduced), compiled per scene's pair types; the
    maximal lane kernel passes the world's plane pairs as ``first`` (it runs those in lanes) and
    compiles only the other pairs' routines (``only``), the others 0 and None."""
    routine = make_pair_routine(contact_types, only)
    name = "narrow_phase_" + routine.key.removeprefix("pair_routine_")

    def narrow_phase(m: ModelArrays, s: Scratch, body_q: wp.array2d(dtype=wp.transform), world: int, dt: float,
                     contact_soft: wp.vec3, first: int):
        for i in range(first, wp.min(s.broad_count[world], s.broad_pairs.shape[1])):
            wp.static(routine)(m, s, body_q, world, s.broad_pairs[world, i], dt, contact_soft)

    return wp.func(narrow_phase, name=name, module="unique")
