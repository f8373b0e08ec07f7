"""Broad phase, per world: which candidate shape pairs may touch this step (seed lecture
section 5).

Every shape gets a world-space AABB grown by its speculative reach

    e = margin / 2 + dt (|v| + |w| reach) + dt^2 |g|      (step-start velocities; reach: the
                                                          shape's radius about the body's COM)

so a pair whose AABBs do not overlap cannot close the gap within the step, and the pair's
contact margin (e_a + e_b) lets a fast body make a speculative contact before it would tunnel.
Planes are unbounded: their pairs test the other shape's bounding sphere against the plane.

Two schedules find the overlapping pairs of the bounded shapes (the choice is the host's,
compiled in):

* all-pairs: test every static candidate pair (a list filtered at finalize), O(P);
* sweep and prune: keep the shapes sorted by the AABB's lower bound along one axis; the order
  of the previous step is nearly right, so insertion sort costs O(N + swaps), and the sweep
  tests only pairs whose intervals overlap on that axis, O(N + overlaps).

Found pairs go to ``s.broad_pairs`` (capacity Q); a step wanting more sets FLAG_PAIR_OVERFLOW
and records its demand, it never writes past the buffer.
"""

import warp as wp

from .arrays import ModelArrays, Scratch
from .constants import (SHAPE_BOX as BOX, SHAPE_CAPSULE as CAPSULE, SHAPE_CYLINDER as CYLINDER,
                        SHAPE_PLANE as PLANE, SHAPE_SPHERE as SPHERE)
from .constants import FLAG_PAIR_OVERFLOW
from .joint_rows import body_pose



@wp.func
def shape_pose(m: ModelArrays, body_q: wp.array2d(dtype=wp.transform), world: int, k: int):
    return body_pose(body_q, world, m.shape_body[k]) * m.shape_X[k]


@wp.func
def shape_half_extent(m: ModelArrays, x: wp.transform, k: int):
    """Half extents [m] of the world AABB of shape ``k`` (not a plane) at pose ``x``, about its origin."""
    t = m.shape_type[k]
    size = m.shape_size[k]
    rot = wp.quat_to_matrix(wp.transform_get_rotation(x))
    if t == SPHERE:
        return wp.vec3(size[0])
    if t == BOX:
        return wp.vec3(
            wp.abs(rot[0, 0]) * size[0] + wp.abs(rot[0, 1]) * size[1] + wp.abs(rot[0, 2]) * size[2],
            wp.abs(rot[1, 0]) * size[0] + wp.abs(rot[1, 1]) * size[1] + wp.abs(rot[1, 2]) * size[2],
            wp.abs(rot[2, 0]) * size[0] + wp.abs(rot[2, 1]) * size[1] + wp.abs(rot[2, 2]) * size[2],
        )
    if t == CAPSULE or t == CYLINDER:
        out = wp.vec3(0.0)
        for i in range(3):
            a = rot[i, 2]  # world component i of the shape's axis
            # A capsule is its segment grown by r; a cylinder's rim disc of radius r spans
            # r sqrt(1 - a_i^2) along axis i.
            side = size[0]
            if t == CYLINDER:
                side = size[0] * wp.sqrt(wp.max(1.0 - a * a, 0.0))
            out[i] = wp.abs(a) * size[1] + side
        return out
    return wp.vec3(m.shape_radius[k])  # hull: its bounding sphere about the shape origin


@wp.func
def compute_aabbs(
    m: ModelArrays, s: Scratch, body_q: wp.array2d(dtype=wp.transform), world: int, margin: float,
    dt: float,
):
    """AABBs and speculative reach of every shape of ``world`` from the step-start state."""
    g = wp.length(m.gravity[world]) * dt * dt
    for k in range(m.shape_type.shape[0]):
        b = m.shape_body[k]
        e = 0.5 * margin + m.shape_inflate[k]
        if b >= 0:
            if m.body_inv_mass[world, b] > 0.0:
                e += dt * (wp.length(s.v[world, b]) + wp.length(s.w[world, b]) * m.shape_reach[world, k]) + g
        s.shape_margin[world, k] = e
        if m.shape_type[k] != PLANE:
            x = shape_pose(m, body_q, world, k)
            c = wp.transform_get_translation(x)
            h = shape_half_extent(m, x, k) + wp.vec3(e)
            s.aabb_lo[world, k] = c - h
            s.aabb_hi[world, k] = c + h


@wp.func
def aabbs_overlap(s: Scratch, world: int, a: int, b: int):
    la = s.aabb_lo[world, a]
    ha = s.aabb_hi[world, a]
    lb = s.aabb_lo[world, b]
    hb = s.aabb_hi[world, b]
    return (la[0] <= hb[0] and lb[0] <= ha[0] and la[1] <= hb[1] and lb[1] <= ha[1]
            and la[2] <= hb[2] and lb[2] <= ha[2])


@wp.func
def push_pair(s: Scratch, world: int, p: int):
    n = s.broad_count[world]
    if n < s.broad_pairs.shape[1]:
        s.broad_pairs[world, n] = p
    else:
        s.world_flags[world] = s.world_flags[world] | FLAG_PAIR_OVERFLOW
    s.broad_count[world] = n + 1


@wp.func
def plane_pair_near(m: ModelArrays, s: Scratch, body_q: wp.array2d(dtype=wp.transform), world: int, p: int):
    """Whether plane pair ``p``'s other shape's bounding sphere comes within the pair's margin."""
    sa = m.pair_a[p]
    sb = m.pair_b[p]
    xa = shape_pose(m, body_q, world, sa)
    n = wp.transform_vector(xa, wp.vec3(0.0, 0.0, 1.0))
    # The AABB is symmetric about the shape origin: its center is that origin.
    c = 0.5 * (s.aabb_lo[world, sb] + s.aabb_hi[world, sb])
    gap = wp.dot(n, c - wp.transform_get_translation(xa)) - m.shape_radius[sb]
    return gap <= s.shape_margin[world, sa] + s.shape_margin[world, sb]


@wp.func
def broad_planes(m: ModelArrays, s: Scratch, body_q: wp.array2d(dtype=wp.transform), world: int):
    """Plane pairs whose other shape's bounding sphere comes within the pair's margin."""
    for i in range(m.plane_pairs.shape[0]):
        p = m.plane_pairs[i]
        if plane_pair_near(m, s, body_q, world, p):
            push_pair(s, world, p)


@wp.func
def broad_all_pairs(m: ModelArrays, s: Scratch, world: int):
    for i in range(m.bounded_pairs.shape[0]):
        p = m.bounded_pairs[i]
        if aabbs_overlap(s, world, m.pair_a[p], m.pair_b[p]):
            push_pair(s, world, p)


@wp.func
def broad_sap(m: ModelArrays, s: Scratch, world: int, axis: int):
    n = m.sap_shapes.shape[0]
    # Insertion sort by the lower bound along ``axis``, from last step's order.
    for i in range(1, n):
        k = s.sap_order[world, i]
        key = s.aabb_lo[world, k][axis]
        j = i - 1
        while j >= 0 and s.aabb_lo[world, s.sap_order[world, j]][axis] > key:
            s.sap_order[world, j + 1] = s.sap_order[world, j]
            j -= 1
        s.sap_order[world, j + 1] = k
    shape_count = m.shape_type.shape[0]
    for i in range(n):
        a = s.sap_order[world, i]
        hi = s.aabb_hi[world, a][axis]
        j = i + 1
        while j < n:
            b = s.sap_order[world, j]
            if s.aabb_lo[world, b][axis] > hi:
                break
            p = m.pair_lookup[a * shape_count + b]
            if p >= 0:
                if m.pair_kind[p] >= 0 and aabbs_overlap(s, world, a, b):
                    push_pair(s, world, p)
            j += 1
