"""Heightfield contacts: MJCF ``hfield`` geoms against spheres, capsules, boxes, hulls,
ellipsoids and cylinders (one routine per pair type, the narrow phase's signature).

The grid (MuJoCo's layout): shape ``k`` of type HFIELD spans x in [-sx, sx], y in [-sy, sy] of
its frame (shape_size = (sx, sy, sz)); vertex (r, c) of its nrow x ncol grid lies at
x = -sx + c dx, y = -sy + r dy (dx = 2 sx / (ncol - 1), dy = 2 sy / (nrow - 1)) and
z = sz * data[r ncol + c], data being MuJoCo's normalized ``hfield_data`` (row-major). Cell
(r, c) is split along the diagonal from (r + 1, c) to (r, c + 1) into two triangles, MuJoCo's
split (mjc_ConvexHField walks the vertices (r, c), (r + 1, c), (r, c + 1), (r + 1, c + 1) and
makes a prism of each consecutive three). The solid lies below the surface (MuJoCo's prisms go
down to -base; a shape is never expected under the terrain).

Per pair, the cells under the other shape's bounding sphere (grown by the pair margin) are
visited; each yields candidate contacts:

* sphere: the closest point of each triangle to the center (exact: faces, edges and vertices);
* capsule: the closest points of each triangle to the segment's two ends and, where they lie
  inside the segment, to the segment (alternating projections);
* box, hull: every vertex of the shape against the terrain (its distance to the nearest
  triangle about it, negative below the surface), and every grid vertex under a downward-facing face of the shape (the
  largest face-plane distance, accepted when that face's outward normal points within 60
  degrees of straight down the terrain: a bump pushing into the bottom of a box);
* ellipsoid, cylinder: the shape's support point along each triangle's inward normal, where it
  lies over that triangle; a cylinder also tests 8 points of each cap rim as vertices.

Of the candidates the 16 deepest (KEY_SLOTS, the key's feature range) are written; the feature
number comes from the triangle's or vertex's grid parity, so a contact keeps its key (and warm
start) while the shape rests. The normal points from the shape (pair's first, lower type) into
the terrain.
"""

import warp as wp

from .arrays import ModelArrays, Scratch
from .broad_phase import shape_pose
from .constants import (SHAPE_BOX as BOX, SHAPE_CAPSULE as CAPSULE, SHAPE_CYLINDER as CYLINDER,
                        SHAPE_ELLIPSOID as ELLIPSOID, SHAPE_HULL as HULL, SHAPE_SPHERE as SPHERE)
from .contacts import write_contact
from .convex import closest_on_segment, support_local, vec16

# ShapeType.HFIELD: appended after the ellipsoid (existing codes and pair orders never change).
SHAPE_HFIELD = 7
HFIELD = wp.constant(SHAPE_HFIELD)
HF_SLOTS = 16  # contacts a pair keeps (the deepest): the key's feature range (KEY_SLOTS)
# A grid vertex pushes on a face whose outward normal is within 60 degrees of straight down.
DOWN_COS = wp.constant(0.5)

vec16i = wp.types.vector(length=16, dtype=int)


@wp.struct
class Candidates:
    """The deepest contacts found so far (hfield frame): points, normals (shape to terrain),
    separations [m], features and count (<= 16)."""

    px: vec16
    py: vec16
    pz: vec16
    nx: vec16
    ny: vec16
    nz: vec16
    sep: vec16
    feat: vec16i
    count: int


@wp.func
def keep(c: Candidates, point: wp.vec3, n: wp.vec3, sep: float, feat: int, margin: float):
    """Add a candidate within the margin; when full, it replaces the shallowest if deeper."""
    if sep > margin:
        return c
    slot = c.count
    if slot >= 16:
        slot = int(0)
        hi = c.sep[0]
        for i in range(1, 16):
            if c.sep[i] > hi:
                hi = c.sep[i]
                slot = i
        if sep >= hi:
            return c
    else:
        c.count = slot + 1
    px = c.px
    py = c.py
    pz = c.pz
    nx = c.nx
    ny = c.ny
    nz = c.nz
    sp = c.sep
    ft = c.feat
    px[slot] = point[0]
    py[slot] = point[1]
    pz[slot] = point[2]
    nx[slot] = n[0]
    ny[slot] = n[1]
    nz[slot] = n[2]
    sp[slot] = sep
    ft[slot] = feat
    c.px = px
    c.py = py
    c.pz = pz
    c.nx = nx
    c.ny = ny
    c.nz = nz
    c.sep = sp
    c.feat = ft
    return c


@wp.func
def flush(m: ModelArrays, s: Scratch, world: int, p: int, sa: int, sb: int, xh: wp.transform, c: Candidates,
          margin: float, dt: float, contact_soft: wp.vec3):
    """Write the kept candidates (hfield frame) as contacts in world coordinates."""
    for i in range(c.count):
        point = wp.transform_point(xh, wp.vec3(c.px[i], c.py[i], c.pz[i]))
        n = wp.transform_vector(xh, wp.vec3(c.nx[i], c.ny[i], c.nz[i]))
        write_contact(m, s, world, p, c.feat[i], sa, sb, point, n, c.sep[i], margin, dt, contact_soft)


@wp.func
def hf_vertex(m: ModelArrays, k: int, r: int, c: int):
    """Grid vertex (r, c) of heightfield ``k`` in its frame [m]."""
    size = m.shape_size[k]
    nrow = m.hfield_rows[k]
    ncol = m.hfield_cols[k]
    x = -size[0] + 2.0 * size[0] * float(c) / float(ncol - 1)
    y = -size[1] + 2.0 * size[1] * float(r) / float(nrow - 1)
    return wp.vec3(x, y, size[2] * m.hfield_data[m.hfield_start[k] + r * ncol + c])


@wp.func
def hf_triangle(m: ModelArrays, k: int, r: int, c: int, t: int):
    """Triangle t (0, 1) of cell (r, c), counter-clockwise seen from above (+z)."""
    if t == 0:
        return hf_vertex(m, k, r, c), hf_vertex(m, k, r, c + 1), hf_vertex(m, k, r + 1, c)
    return hf_vertex(m, k, r, c + 1), hf_vertex(m, k, r + 1, c + 1), hf_vertex(m, k, r + 1, c)


@wp.func
def tri_normal(a: wp.vec3, b: wp.vec3, c: wp.vec3):
    return wp.normalize(wp.cross(b - a, c - a))


@wp.func
def hf_cells(m: ModelArrays, k: int, center: wp.vec3, reach: float):
    """Cell range (r0, r1, c0, c1), inclusive, under the disc of radius ``reach`` about
    ``center`` (hfield frame); empty (r0 > r1) off the grid."""
    size = m.shape_size[k]
    nrow = m.hfield_rows[k]
    ncol = m.hfield_cols[k]
    dx = 2.0 * size[0] / float(ncol - 1)
    dy = 2.0 * size[1] / float(nrow - 1)
    c0 = wp.max(int(wp.floor((center[0] - reach + size[0]) / dx)), 0)
    c1 = wp.min(int(wp.floor((center[0] + reach + size[0]) / dx)), ncol - 2)
    r0 = wp.max(int(wp.floor((center[1] - reach + size[1]) / dy)), 0)
    r1 = wp.min(int(wp.floor((center[1] + reach + size[1]) / dy)), nrow - 2)
    if center[2] - reach > size[2]:
        r1 = r0 - 1  # above the highest possible elevation
    return r0, r1, c0, c1


@wp.func
def hf_surface(m: ModelArrays, k: int, q: wp.vec3):
    """(over the grid, height [m], unit up normal, feature) of the triangle under point ``q``
    (hfield frame)."""
    size = m.shape_size[k]
    nrow = m.hfield_rows[k]
    ncol = m.hfield_cols[k]
    dx = 2.0 * size[0] / float(ncol - 1)
    dy = 2.0 * size[1] / float(nrow - 1)
    fu = (q[0] + size[0]) / dx
    fv = (q[1] + size[1]) / dy
    inside = fu >= 0.0 and fv >= 0.0 and fu <= float(ncol - 1) and fv <= float(nrow - 1)
    c = wp.clamp(int(wp.floor(fu)), 0, ncol - 2)
    r = wp.clamp(int(wp.floor(fv)), 0, nrow - 2)
    u = fu - float(c)
    v = fv - float(r)
    t = wp.where(u + v <= 1.0, 0, 1)
    a, b, e = hf_triangle(m, k, r, c, t)
    n = tri_normal(a, b, e)
    # Height of the triangle's plane at (q.x, q.y): n . (p - a) = 0.
    z = a[2] - (n[0] * (q[0] - a[0]) + n[1] * (q[1] - a[1])) / n[2]
    return inside, z, n, tri_feature(r, c, t)


@wp.func
def tri_feature(r: int, c: int, t: int):
    """Feature number 0..7 of triangle t of cell (r, c): parity of the cell and the triangle."""
    return ((r & 1) * 2 + (c & 1)) * 2 + t


@wp.func
def closest_on_triangle(p: wp.vec3, a: wp.vec3, b: wp.vec3, c: wp.vec3):
    """Point of triangle (a, b, c) closest to p (Voronoi regions of vertices, edges, face)."""
    ab = b - a
    ac = c - a
    ap = p - a
    d1 = wp.dot(ab, ap)
    d2 = wp.dot(ac, ap)
    if d1 <= 0.0 and d2 <= 0.0:
        return a
    bp = p - b
    d3 = wp.dot(ab, bp)
    d4 = wp.dot(ac, bp)
    if d3 >= 0.0 and d4 <= d3:
        return b
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        return a + ab * (d1 / (d1 - d3))
    cp = p - c
    d5 = wp.dot(ab, cp)
    d6 = wp.dot(ac, cp)
    if d6 >= 0.0 and d5 <= d6:
        return c
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        return a + ac * (d2 / (d2 - d6))
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)))
    denom = 1.0 / (va + vb + vc)
    return a + ab * (vb * denom) + ac * (vc * denom)


@wp.func
def ball_triangle(cands: Candidates, center: wp.vec3, radius: float, a: wp.vec3, b: wp.vec3, e: wp.vec3,
                  feat: int, margin: float):
    """Candidate of a ball (center, radius; hfield frame) against triangle (a, b, e)."""
    n_up = tri_normal(a, b, e)
    q = closest_on_triangle(center, a, b, e)
    d = center - q
    dist = wp.length(d)
    height = wp.dot(center - a, n_up)
    sep = dist - radius
    up = n_up
    if height < 0.0:
        # Center under the triangle's plane: push out along the face normal.
        sep = height - radius
    elif dist > 1.0e-9:
        up = d / dist
    return keep(cands, center - up * (radius + 0.5 * sep), -up, sep, feat, margin)


@wp.func
def local_pose(m: ModelArrays, body_q: wp.array2d(dtype=wp.transform), world: int, sa: int, sb: int):
    """(hfield pose, pose of shape sa in the hfield frame)."""
    xh = shape_pose(m, body_q, world, sb)
    return xh, wp.transform_inverse(xh) * shape_pose(m, body_q, world, sa)


@wp.func
def collide_sphere_hfield(
    m: ModelArrays, s: Scratch, body_q: wp.array2d(dtype=wp.transform), world: int, p: int, sa: int,
    sb: int, margin: float, dt: float, contact_soft: wp.vec3,
):
    xh, xl = local_pose(m, body_q, world, sa, sb)
    center = wp.transform_get_translation(xl)
    radius = m.shape_size[sa][0]
    cands = Candidates()
    r0, r1, c0, c1 = hf_cells(m, sb, center, radius + margin)
    for r in range(r0, r1 + 1):
        for c in range(c0, c1 + 1):
            for t in range(2):
                a, b, e = hf_triangle(m, sb, r, c, t)
                cands = ball_triangle(cands, center, radius, a, b, e, tri_feature(r, c, t), margin)
    flush(m, s, world, p, sa, sb, xh, cands, margin, dt, contact_soft)


@wp.func
def collide_capsule_hfield(
    m: ModelArrays, s: Scratch, body_q: wp.array2d(dtype=wp.transform), world: int, p: int, sa: int,
    sb: int, margin: float, dt: float, contact_soft: wp.vec3,
):
    xh, xl = local_pose(m, body_q, world, sa, sb)
    radius = m.shape_size[sa][0]
    half = wp.transform_vector(xl, wp.vec3(0.0, 0.0, m.shape_size[sa][1]))
    mid = wp.transform_get_translation(xl)
    e0 = mid - half
    e1 = mid + half
    cands = Candidates()
    r0, r1, c0, c1 = hf_cells(m, sb, mid, m.shape_radius[sa] + margin)
    for r in range(r0, r1 + 1):
        for c in range(c0, c1 + 1):
            for t in range(2):
                a, b, e = hf_triangle(m, sb, r, c, t)
                f = tri_feature(r, c, t)
                # The two ends (features 0..7 and 8..15 by triangle parity).
                cands = ball_triangle(cands, e0, radius, a, b, e, f, margin)
                cands = ball_triangle(cands, e1, radius, a, b, e, f + 8, margin)
                # The segment's closest point, where it is not an end (a capsule across a ridge):
                # alternating projections between the two convex sets, 4 rounds.
                q = closest_on_triangle(mid, a, b, e)
                x = closest_on_segment(q, e0, e1)
                for _it in range(4):
                    q = closest_on_triangle(x, a, b, e)
                    x = closest_on_segment(q, e0, e1)
                lim = 1.0e-3 * wp.length(e1 - e0)
                if wp.length(x - e0) > lim and wp.length(x - e1) > lim:
                    cands = ball_triangle(cands, x, radius, a, b, e, (f + 4) & 15, margin)
    flush(m, s, world, p, sa, sb, xh, cands, margin, dt, contact_soft)


@wp.func
def vertex_candidate(m: ModelArrays, k: int, cands: Candidates, q: wp.vec3, feat: int, margin: float):
    """A vertex of the shape (hfield frame) against the terrain: its distance to the nearest
    triangle of the 3 x 3 cells about it (negative below the surface), the normal from that
    closest point. The plane of the triangle right under the vertex alone overstates the depth
    next to a ridge (measured 6.9 mm against a true 5.0 mm)."""
    inside, z, n, _f = hf_surface(m, k, q)
    if inside:
        below = q[2] < z
        best = float(1.0e30)
        up = n
        size = m.shape_size[k]
        dx = 2.0 * size[0] / float(m.hfield_cols[k] - 1)
        dy = 2.0 * size[1] / float(m.hfield_rows[k] - 1)
        c0 = wp.clamp(int(wp.floor((q[0] + size[0]) / dx)), 0, m.hfield_cols[k] - 2)
        r0 = wp.clamp(int(wp.floor((q[1] + size[1]) / dy)), 0, m.hfield_rows[k] - 2)
        for r in range(wp.max(r0 - 1, 0), wp.min(r0 + 1, m.hfield_rows[k] - 2) + 1):
            for c in range(wp.max(c0 - 1, 0), wp.min(c0 + 1, m.hfield_cols[k] - 2) + 1):
                for t in range(2):
                    a, b, e = hf_triangle(m, k, r, c, t)
                    p = closest_on_triangle(q, a, b, e)
                    dist = wp.length(q - p)
                    if dist < best:
                        best = dist
                        if dist > 1.0e-9:
                            up = wp.where(below, p - q, q - p) / dist
                        else:
                            up = tri_normal(a, b, e)
        sep = wp.where(below, -best, best)
        cands = keep(cands, q - up * (0.5 * sep), -up, sep, feat, margin)
    return cands


@wp.func
def polytope_face_distance(m: ModelArrays, k: int, q: wp.vec3):
    """(largest face-plane distance [m], that face's outward normal) of point ``q`` in the frame
    of box or hull ``k``: the signed distance inside, a lower bound of it outside."""
    best = float(-1.0e30)
    nb = wp.vec3(0.0, 0.0, -1.0)
    if m.shape_type[k] == BOX:
        half = m.shape_size[k]
        for i in range(3):
            for sgn in range(2):
                sg = 2.0 * float(sgn) - 1.0
                d = sg * q[i] - half[i]
                if d > best:
                    best = d
                    nb = wp.vec3(0.0)
                    nb[i] = sg
    else:
        f0 = m.shape_face_start[k]
        for f in range(f0, f0 + m.shape_face_count[k]):
            pl = m.face_plane[f]
            nf = wp.vec3(pl[0], pl[1], pl[2])
            d = wp.dot(nf, q) - pl[3]
            if d > best:
                best = d
                nb = nf
    return best, nb


@wp.func
def collide_polytope_hfield(
    m: ModelArrays, s: Scratch, body_q: wp.array2d(dtype=wp.transform), world: int, p: int, sa: int,
    sb: int, margin: float, dt: float, contact_soft: wp.vec3,
):
    """Box or hull: its vertices against the terrain, the terrain's vertices against its faces."""
    xh, xl = local_pose(m, body_q, world, sa, sb)
    cands = Candidates()
    if m.shape_type[sa] == BOX:
        half = m.shape_size[sa]
        for i in range(8):
            corner = wp.vec3(half[0] * (2.0 * float(i & 1) - 1.0), half[1] * (2.0 * float((i >> 1) & 1) - 1.0),
                             half[2] * (2.0 * float((i >> 2) & 1) - 1.0))
            cands = vertex_candidate(m, sb, cands, wp.transform_point(xl, corner), i, margin)
    else:
        v0 = m.shape_vert_start[sa]
        for i in range(v0, v0 + m.shape_vert_count[sa]):
            cands = vertex_candidate(m, sb, cands, wp.transform_point(xl, m.hull_vert[i]), (i - v0) & 7, margin)
    r0, r1, c0, c1 = hf_cells(m, sb, wp.transform_get_translation(xl), m.shape_radius[sa] + margin)
    xi = wp.transform_inverse(xl)
    rot = wp.transform_get_rotation(xl)
    for r in range(r0, r1 + 2):
        for c in range(c0, c1 + 2):
            if r <= r1 + 1 and c <= c1 + 1 and r0 <= r1:
                g = hf_vertex(m, sb, r, c)
                sep, nl = polytope_face_distance(m, sa, wp.transform_point(xi, g))
                n = wp.quat_rotate(rot, nl)  # outward face normal, hfield frame: shape to terrain
                if n[2] < -DOWN_COS:
                    cands = keep(cands, g - n * (0.5 * sep), n, sep, 8 + (r & 1) * 2 + (c & 1), margin)
    flush(m, s, world, p, sa, sb, xh, cands, margin, dt, contact_soft)


@wp.func
def ellipsoid_edge(m: ModelArrays, k: int, xl: wp.transform, cands: Candidates, a: wp.vec3, b: wp.vec3,
                   e: wp.vec3, feat: int, margin: float):
    """Candidate of ellipsoid ``k`` (pose xl in the hfield frame) against triangle (a, b, e)
    where its support point misses the triangle."""
    r = m.shape_size[k]
    inv = wp.transform_inverse(xl)
    sa = wp.transform_point(inv, a)
    sb = wp.transform_point(inv, b)
    se = wp.transform_point(inv, e)
    # Unit-ball frame: divide by the semi-axes (an affine map keeps the triangle a triangle).
    ua = wp.cw_div(sa, r)
    ub = wp.cw_div(sb, r)
    ue = wp.cw_div(se, r)
    u = closest_on_triangle(wp.vec3(0.0), ua, ub, ue)
    rho = wp.length(u)
    if rho < 1.0e-9:
        return cands
    p = wp.cw_mul(u, r)  # the deepest point, ellipsoid frame
    sep = wp.length(p) * (1.0 - 1.0 / rho)  # along the ray from the center
    surf = p / rho
    nl = wp.normalize(wp.cw_div(surf, wp.cw_mul(r, r)))  # outward normal at the surface point
    n = wp.transform_vector(xl, nl)
    q = wp.transform_point(xl, surf)
    return keep(cands, q + n * (0.5 * sep), n, sep, feat, margin)


@wp.func
def collide_smooth_hfield(
    m: ModelArrays, s: Scratch, body_q: wp.array2d(dtype=wp.transform), world: int, p: int, sa: int,
    sb: int, margin: float, dt: float, contact_soft: wp.vec3,
):
    """Ellipsoid or cylinder: the support point along each triangle's inward normal, where it
    lies over that triangle; a cylinder's cap rims also as vertices."""
    xh, xl = local_pose(m, body_q, world, sa, sb)
    rot = wp.transform_get_rotation(xl)
    cands = Candidates()
    r0, r1, c0, c1 = hf_cells(m, sb, wp.transform_get_translation(xl), m.shape_radius[sa] + margin)
    for r in range(r0, r1 + 1):
        for c in range(c0, c1 + 1):
            for t in range(2):
                a, b, e = hf_triangle(m, sb, r, c, t)
                n = tri_normal(a, b, e)
                q = wp.transform_point(xl, support_local(m, sa, wp.quat_rotate_inv(rot, -n)))
                # Over the triangle: the barycentric coordinates of q's projection are >= 0.
                w0 = wp.dot(wp.cross(b - a, q - a), n)
                w1 = wp.dot(wp.cross(e - b, q - b), n)
                w2 = wp.dot(wp.cross(a - e, q - e), n)
                if w0 >= 0.0 and w1 >= 0.0 and w2 >= 0.0:
                    sep = wp.dot(n, q - a)
                    cands = keep(cands, q - n * (0.5 * sep), -n, sep, tri_feature(r, c, t), margin)
                elif m.shape_type[sa] == ELLIPSOID:
                    # Over an edge or vertex of the triangle (a ridge): in the frame where the
                    # ellipsoid is the unit ball, the triangle's point nearest the center is its
                    # deepest; the gap is measured along the ray from the center to it.
                    cands = ellipsoid_edge(m, sa, xl, cands, a, b, e, tri_feature(r, c, t), margin)
    if m.shape_type[sa] == CYLINDER:
        size = m.shape_size[sa]
        for i in range(16):
            ang = 0.7853981633974483 * float(i & 7)
            rim = wp.vec3(size[0] * wp.cos(ang), size[0] * wp.sin(ang), size[1] * (2.0 * float(i >> 3) - 1.0))
            cands = vertex_candidate(m, sb, cands, wp.transform_point(xl, rim), 8 + (i & 7), margin)
    flush(m, s, world, p, sa, sb, xh, cands, margin, dt, contact_soft)


# (shape type, HFIELD) -> routine; the pair's first shape is the primitive (lower type code).
HFIELD_PAIR_FUNCS = {
    (SPHERE, SHAPE_HFIELD): collide_sphere_hfield,
    (CAPSULE, SHAPE_HFIELD): collide_capsule_hfield,
    (CYLINDER, SHAPE_HFIELD): collide_smooth_hfield,
    (BOX, SHAPE_HFIELD): collide_polytope_hfield,
    (HULL, SHAPE_HFIELD): collide_polytope_hfield,
    (ELLIPSOID, SHAPE_HFIELD): collide_smooth_hfield,
}
HFIELD_PAIR_SLOTS = {t: HF_SLOTS for t in HFIELD_PAIR_FUNCS}
