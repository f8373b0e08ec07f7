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

from typing import Any

import warp as wp

from .arrays import ModelArrays, Scratch
from .constants import (SHAPE_BOX as BOX, SHAPE_CAPSULE as CAPSULE, SHAPE_CYLINDER as CYLINDER,
                        SHAPE_PLANE as PLANE, SHAPE_SPHERE as SPHERE)
from .constants import FLAG_PAIR_OVERFLOW
from .lanes import (abs_, any_, bc, bc3, both, dot3, e33, fmul, ge, gt, len3, max_, mk3, pick, qmat, sqrt_, xident,
                    xmul, xpos, xrot, xvec, zero3)

# The math below is written once for one world and for a lane group of L worlds (typing.Any
# arguments, kernels/lanes.py): the per-world arrays are indexed [r, ...] with r the world
# (Scratch, ModelArrays, body_q: wp.vec3, float, wp.transform elements) or the lane group
# (step_lanes.SlotLanes: lane3, lane, lanex elements), so the scalar stage functions and the
# maximal lane kernel (kernels/step_lanes.py) run the same operations and round alike.


@wp.func
def shape_pose_in(m: ModelArrays, body_x: Any, r: int, k: int, like: Any):
    """Pose of shape ``k``: its body's pose body_x[r, b] times the shape frame (the shape frame
    on the world); ``like`` a float (one world) or a lane (a group)."""
    b = m.shape_body[k]
    x = xident(like)
    if b >= 0:
        x = body_x[r, b]
    return xmul(x, m.shape_X[k])


@wp.func
def shape_pose(m: ModelArrays, body_q: wp.array2d(dtype=wp.transform), world: int, k: int):
    return shape_pose_in(m, body_q, world, k, 0.0)


@wp.func
def shape_half_extent(m: ModelArrays, x: Any, k: int):
    """Half extents [m] of the world AABB of shape ``k`` (not a plane) at pose ``x``, about its origin."""
    t = m.shape_type[k]
    size = m.shape_size[k]
    rot = qmat(xrot(x))
    like = e33(rot, 0, 0)
    if t == SPHERE:
        return bc3(wp.vec3(size[0]), like)
    if t == BOX:
        return mk3(
            abs_(e33(rot, 0, 0)) * size[0] + abs_(e33(rot, 0, 1)) * size[1] + abs_(e33(rot, 0, 2)) * size[2],
            abs_(e33(rot, 1, 0)) * size[0] + abs_(e33(rot, 1, 1)) * size[1] + abs_(e33(rot, 1, 2)) * size[2],
            abs_(e33(rot, 2, 0)) * size[0] + abs_(e33(rot, 2, 1)) * size[1] + abs_(e33(rot, 2, 2)) * size[2],
        )
    if t == CAPSULE or t == CYLINDER:
        out = zero3(like)
        for i in range(3):
            a = e33(rot, i, 2)  # world component i of the shape's axis
            # A capsule is its segment grown by r; a cylinder's rim disc of radius r spans
            # r sqrt(1 - a_i^2) along axis i.
            side = bc(size[0], like)
            if t == CYLINDER:
                side = size[0] * sqrt_(max_(bc(1.0, like) - fmul(a, a), bc(0.0, like)))
            out[i] = abs_(a) * size[1] + side
        return out
    return bc3(wp.vec3(m.shape_radius[k]), like)  # hull: its bounding sphere about the shape origin


@wp.func
def speculative_margin(e: Any, inv_mass: Any, v: Any, w: Any, reach: Any, g: Any, dt: float):
    """The margin e [m] grown by dt (|v| + |w| reach) + g where the body is dynamic (inverse mass
    > 0): v [m/s], w [rad/s] its step-start velocities, reach [m] the shape's radius about its
    COM, g = dt^2 |gravity| [m]."""
    dynamic = gt(inv_mass, bc(0.0, inv_mass))
    out = e
    if any_(dynamic):
        out = pick(dynamic, e + (dt * (len3(v) + fmul(len3(w), reach)) + g), e)
    return out


@wp.func
def shape_aabbs(m: ModelArrays, body_x: Any, inv_mass: Any, v: Any, w: Any, reach: Any, gravity: Any,
                margin_out: Any, lo_out: Any, hi_out: Any, r: int, margin: float, dt: float):
    """The speculative margin [m] of every shape (margin_out[r, k]) and the AABB of every shape
    but the planes (lo_out, hi_out [m]) of world or lane group ``r``, from its step-start poses
    body_x, inverse masses, velocities v, w (r, B), the shapes' reach (r, S) and gravity (r,)."""
    grav = gravity[r]
    like = grav[0]
    g = len3(grav) * dt * dt
    for k in range(m.shape_type.shape[0]):
        b = m.shape_body[k]
        e = bc(0.5 * margin + m.shape_inflate[k], like)
        if b >= 0:
            e = speculative_margin(e, inv_mass[r, b], v[r, b], w[r, b], reach[r, k], g, dt)
        margin_out[r, k] = e
        if m.shape_type[k] != PLANE:
            x = shape_pose_in(m, body_x, r, k, like)
            c = xpos(x)
            h = shape_half_extent(m, x, k) + mk3(e, e, e)
            lo_out[r, k] = c - h
            hi_out[r, k] = c + h


@wp.func
def compute_aabbs(
    m: ModelArrays, s: Scratch, body_q: wp.array2d(dtype=wp.transform), world: int, margin: float,
    dt: float,
):
    """AABBs and speculative reach of every shape of ``world`` from the step-start state."""
    shape_aabbs(m, body_q, m.body_inv_mass, s.v, s.w, m.shape_reach, m.gravity, s.shape_margin, s.aabb_lo,
                s.aabb_hi, world, margin, dt)


@wp.func
def aabb_overlap(la: Any, ha: Any, lb: Any, hb: Any):
    """Whether AABBs (la, ha) and (lb, hb) overlap (touching counts): a bool, or a lane mask."""
    return both(both(both(ge(hb[0], la[0]), ge(ha[0], lb[0])), both(ge(hb[1], la[1]), ge(ha[1], lb[1]))),
                both(ge(hb[2], la[2]), ge(ha[2], lb[2])))


@wp.func
def aabbs_overlap(s: Scratch, world: int, a: int, b: int):
    return aabb_overlap(s.aabb_lo[world, a], s.aabb_hi[world, a], s.aabb_lo[world, b], s.aabb_hi[world, b])


@wp.func
def push_pair(s: Scratch, world: int, p: int):
    n = s.broad_count[world]
    if n < s.broad_pairs.shape[1]:
        s.broad_pairs[world, n] = p
    else:
        s.world_flags[world] = s.world_flags[world] | FLAG_PAIR_OVERFLOW
    s.broad_count[world] = n + 1


@wp.func
def plane_frame_in(m: ModelArrays, body_x: Any, r: int, k: int, like: Any):
    """(unit normal, origin [m]) of plane shape ``k`` in world or lane group ``r``: its local z
    axis and origin (shape_pose_in)."""
    x = shape_pose_in(m, body_x, r, k, like)
    return xvec(x, wp.vec3(0.0, 0.0, 1.0)), xpos(x)


@wp.func
def plane_pair_near_in(m: ModelArrays, n: Any, origin: Any, margins: Any, lo: Any, hi: Any, r: int, p: int):
    """Whether plane pair ``p``'s other shape's bounding sphere comes within the pair's margin, in
    world or lane group ``r`` (shape_aabbs' margins and AABBs; the plane's frame n, origin from
    plane_frame_in): a bool, or a lane mask."""
    sa = m.pair_a[p]
    sb = m.pair_b[p]
    reach = margins[r, sa] + margins[r, sb]
    # The AABB is symmetric about the shape origin: its center is that origin.
    c = 0.5 * (lo[r, sb] + hi[r, sb])
    gap = dot3(n, c - origin) - bc(m.shape_radius[sb], reach)
    return ge(reach, gap)


@wp.func
def plane_pair_near(m: ModelArrays, s: Scratch, body_q: wp.array2d(dtype=wp.transform), world: int, p: int):
    """Whether plane pair ``p``'s other shape's bounding sphere comes within the pair's margin."""
    n, origin = plane_frame_in(m, body_q, world, m.pair_a[p], 0.0)
    return plane_pair_near_in(m, n, origin, s.shape_margin, s.aabb_lo, s.aabb_hi, world, p)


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
