"""Contact rows and the per-world contact buffer (seed lecture section 7).

The narrow phase appends each contact to the world's buffer (capacity C) as three rows after
the joints' scalar rows: the normal row (lambda_n >= 0; speculative while separated: the gap may
close within the step but not overshoot, so a fast body stops at the surface instead of
tunneling; soft push-out when penetrating, Catto's soft step of contact_hertz; restitution above
a speed threshold) and two friction rows clamped to |lambda_t| <= mu lambda_n (the projected
Coulomb box). A contact beyond the capacity is dropped and flagged (FLAG_CONTACT_OVERFLOW, with
the demand recorded), never written past the buffer.

Warm start matches contacts between steps by key (pair id, feature): ``s.pair_prev`` points at
the pair's first contact of the previous step, whose few features are scanned for the key.
"""

from typing import Any

import warp as wp

from .arrays import ModelArrays, Scratch
from .constants import FLAG_CONTACT_OVERFLOW, KEY_SLOTS, MAX_CONTACT_COLORS
from .joint_rows import body_com, body_inv_inertia, body_inv_mass
from .math import perp_basis
from .lanes import L, bc, both, cross3, lt, max_, min_, not_, pick
from .rows import jacobian_velocity, make_row

RESTITUTION_THRESHOLD = wp.constant(1.0)  # [m/s] approach speed below which e is not applied
MAX_PUSH = wp.constant(3.0)  # [m/s] cap of the penetration recovery velocity


@wp.func
def contact_row0(s: Any):
    """Row index of contact 0 (the joints' scalar rows come first)."""
    return s.rows.shape[1] - 3 * s.contact_key.shape[1]


@wp.func
def previous_impulses(s: Scratch, world: int, p: int, key: int):
    """Normal and friction impulses [N s] of contact ``key`` last step (zeros if it is new)."""
    out = wp.vec3(0.0)
    i = s.pair_prev[world, p]
    if i >= 0:
        while i < s.prev_count[world]:
            k = s.prev_key[world, i]
            if k // KEY_SLOTS != p:
                break
            if k == key:
                j = 3 * i
                out = wp.vec3(s.prev_lam[world, j], s.prev_lam[world, j + 1], s.prev_lam[world, j + 2])
                break
            i += 1
    return out


@wp.func
def contact_jacobian(ra: Any, rb: Any, d: Any):
    """Jacobian (ja_lin, ja_ang, jb_lin, jb_ang) of a contact row along unit ``d`` (the normal
    from a to b, or a friction direction) at lever arms ra, rb [m] from the bodies' COMs; one
    world (vec3) or a lane group (lane3)."""
    return -d, -cross3(ra, d), d, cross3(rb, d)


@wp.func
def contact_target(gap: Any, vn: Any, e: float, dt: float, contact_soft: wp.vec3):
    """The normal row's target velocity [m/s] and whether Catto's soft step shapes it (a mask:
    bool for one world, 0 / 1 lanes for a lane group), from the gap [m] to the inflated
    surfaces, the approach velocity vn = J u [m/s] and the pair's restitution e: speculative
    -gap / dt while apart, soft push-out min(hertz gap, MAX_PUSH) while penetrating, a bounce
    max(target, -e vn) (rigid) above the restitution threshold."""
    target = -gap / dt
    soft = lt(gap, bc(0.0, gap))
    target = pick(soft, min_((-contact_soft[0]) * gap, bc(MAX_PUSH, gap)), target)
    if e > 0.0:
        bounce = lt(vn, bc(-RESTITUTION_THRESHOLD, vn))
        target = pick(bounce, max_(target, (-e) * vn), target)
        soft = both(soft, not_(bounce))
    return target, soft


@wp.func
def soft_normal(inv_k: Any, imp_scale: Any, soft: Any, contact_soft: wp.vec3):
    """(inv_k, imp_scale, floor_k) of a normal row under the soft mask: Catto's soft step, d =
    mass_scale K^-1 (target - v) - impulse_scale lambda, for the push-out only: the floor stops
    the approach rigidly (a soft stop would let a fast body keep (1 - mass_scale) of its
    approach speed into the surface)."""
    zero = bc(0.0, inv_k)
    return (pick(soft, inv_k * contact_soft[1], inv_k), pick(soft, contact_soft[2], imp_scale),
            pick(soft, inv_k, zero))


@wp.func
def slot_record(m: ModelArrays, s: Scratch, world: int, p: int, feature: int, k: int, point: wp.vec3, n: wp.vec3,
                sep: float):
    """Contact k of world ``world`` (feature ``feature`` of pair p) into its slot's lane of the
    maximal lane kernel (Scratch.slots): the point [m], normal, separation [m] and the pair's
    friction, the slot held by the world's lane, and the world's slot lists."""
    g = world // L
    i = world % L
    j = s.slots.pair_slot0[p] + feature
    for c in range(3):
        s.slots.point[g, j, c, i] = point[c]
        s.slots.normal[g, j, c, i] = n[c]
    s.slots.sep[g, j, i] = sep
    s.slots.mu[g, j, i] = m.pair_mu[world, p]
    s.slots.held[g, j] = s.slots.held[g, j] | (1 << i)
    s.slots.slot_contact[world, j] = k
    s.slots.world_slot[world, k] = j


@wp.func
def write_contact(
    m: ModelArrays,
    s: Scratch,
    world: int,
    p: int,
    feature: int,
    sa: int,
    sb: int,
    point: wp.vec3,
    n: wp.vec3,
    sep: float,
    margin: float,
    dt: float,
    contact_soft: wp.vec3,
):
    """Append feature ``feature`` of pair ``p`` (shapes sa, sb): contact ``point`` [m], unit
    normal ``n`` from sa to sb, separation ``sep`` [m] (< 0: penetration); nothing if the
    shapes are farther apart than the pair's ``margin`` [m]."""
    if sep > margin:
        return
    # The rows see the gap to the shapes' inflated surfaces (MJCF geom margins); the buffer
    # keeps the geometric separation (what the depth and penetration read-outs report).
    gap = sep - (m.shape_inflate[sa] + m.shape_inflate[sb])
    k = s.contact_count[world]
    s.contact_count[world] = k + 1
    if k >= s.contact_key.shape[1]:
        s.world_flags[world] = s.world_flags[world] | FLAG_CONTACT_OVERFLOW
        return
    key = p * KEY_SLOTS + feature
    s.contact_key[world, k] = key
    s.contact_point[world, k] = point
    s.contact_normal[world, k] = n
    s.contact_sep[world, k] = sep
    if s.rows_in_slots[0] != 0:
        # The lane kernels build this contact's rows in lanes; the maximal one reads it from
        # its world's lane of the slot (step_lanes.slot_rows).
        if s.slots.held.shape[0] != 0:
            slot_record(m, s, world, p, feature, k, point, n, sep)
        return
    row = contact_row0(s) + 3 * k
    a = m.shape_body[sa]
    b = m.shape_body[sb]
    ra = point - body_com(s, world, a)
    rb = point - body_com(s, world, b)
    ima = body_inv_mass(m, world, a)
    iia = body_inv_inertia(s, world, a)
    imb = body_inv_mass(m, world, b)
    iib = body_inv_inertia(s, world, b)
    big = 1.0e30
    ja_lin, ja_ang, jb_lin, jb_ang = contact_jacobian(ra, rb, n)
    vn = jacobian_velocity(a, b, ja_lin, ja_ang, jb_lin, jb_ang, world, s.v, s.w)
    e = wp.max(m.shape_restitution[sa], m.shape_restitution[sb])
    target, soft = contact_target(gap, vn, e, dt, contact_soft)
    rn = make_row(a, b, ja_lin, ja_ang, jb_lin, jb_ang, ima, iia, imb, iib, 0.0, target, 0.0, 0.0, big)
    inv_k, imp_scale, floor_k = soft_normal(rn.inv_k, rn.imp_scale, soft, contact_soft)
    rn.inv_k = inv_k
    rn.imp_scale = imp_scale
    rn.floor_k = floor_k
    s.rows[world, row] = rn
    mu = m.pair_mu[world, p]
    t1, t2 = perp_basis(n)
    ja_lin, ja_ang, jb_lin, jb_ang = contact_jacobian(ra, rb, t1)
    r1 = make_row(a, b, ja_lin, ja_ang, jb_lin, jb_ang, ima, iia, imb, iib, 0.0, 0.0, 0.0, 0.0, 0.0)
    r1.normal_row = row
    r1.mu = mu
    s.rows[world, row + 1] = r1
    ja_lin, ja_ang, jb_lin, jb_ang = contact_jacobian(ra, rb, t2)
    r2 = make_row(a, b, ja_lin, ja_ang, jb_lin, jb_ang, ima, iia, imb, iib, 0.0, 0.0, 0.0, 0.0, 0.0)
    r2.normal_row = row
    r2.mu = mu
    s.rows[world, row + 2] = r2
    lam = previous_impulses(s, world, p, key)
    for i in range(3):
        s.lam[world, row + i] = lam[i]


@wp.func
def active_contacts(s: Any, world: int):
    """Contacts in the buffer this step (the demand, capped at the capacity)."""
    return wp.min(s.contact_count[world], s.contact_key.shape[1])


@wp.func
def begin_contacts(s: Scratch, world: int):
    s.contact_count[world] = 0
    s.broad_count[world] = 0


@wp.func
def record_demand(s: Scratch, world: int):
    """The most contacts and broad-phase pairs the world has asked for (the capacity report)."""
    s.contact_demand[world] = wp.max(s.contact_demand[world], s.contact_count[world])
    s.pair_demand[world] = wp.max(s.pair_demand[world], s.broad_count[world])


@wp.func
def add_contact_load(m: ModelArrays, s: Scratch, world: int, b: int):
    """One more contact on body b (the Jacobi weight counts dynamic bodies only)."""
    if b >= 0:
        if m.body_inv_mass[world, b] > 0.0:
            s.body_load[world, b] = s.body_load[world, b] + 1


@wp.func
def finish_contacts(m: ModelArrays, s: Scratch, world: int, body_count: int, colored: bool):
    """After the narrow phase: record the demand, count the constraints on each body (the
    Jacobi weight; a contact counts once, see solve.jacobi_weight) and, for colored Gauss-Seidel, order the contacts by color (greedy: the
    lowest color neither dynamic body has yet; a color's contacts share no dynamic body)."""
    record_demand(s, world)
    count = active_contacts(s, world)
    row0 = contact_row0(s)
    for b in range(body_count):
        s.body_load[world, b] = m.body_joint_load[b]
    for k in range(count):
        r = s.rows[world, row0 + 3 * k]
        add_contact_load(m, s, world, r.body_a)
        add_contact_load(m, s, world, r.body_b)
    if colored:
        for b in range(body_count):
            s.body_color[world, b] = 0
        per_color = wp.vector(0, length=32, dtype=int)
        for k in range(count):
            r = s.rows[world, row0 + 3 * k]
            used = int(0)
            if r.body_a >= 0:
                if m.body_inv_mass[world, r.body_a] > 0.0:
                    used = used | s.body_color[world, r.body_a]
            if r.body_b >= 0:
                if m.body_inv_mass[world, r.body_b] > 0.0:
                    used = used | s.body_color[world, r.body_b]
            color = int(0)
            while color < MAX_CONTACT_COLORS and (used & (1 << color)) != 0:
                color += 1
            bit = 1 << color
            if r.body_a >= 0:
                s.body_color[world, r.body_a] = s.body_color[world, r.body_a] | bit
            if r.body_b >= 0:
                s.body_color[world, r.body_b] = s.body_color[world, r.body_b] | bit
            s.contact_color[world, k] = color
            per_color[color] = per_color[color] + 1
        start = wp.vector(0, length=32, dtype=int)
        total = int(0)
        for c in range(32):
            start[c] = total
            total += per_color[c]
        for k in range(count):
            c = s.contact_color[world, k]
            s.contact_order[world, start[c]] = k
            start[c] = start[c] + 1


@wp.func
def store_contacts(s: Scratch, world: int):
    """Keep this step's contact keys and impulses for the next step's warm start."""
    for i in range(s.prev_count[world]):
        s.pair_prev[world, s.prev_key[world, i] // KEY_SLOTS] = -1
    count = active_contacts(s, world)
    row0 = contact_row0(s)
    last = int(-1)
    for i in range(count):
        key = s.contact_key[world, i]
        s.prev_key[world, i] = key
        for r in range(3):
            s.prev_lam[world, 3 * i + r] = s.lam[world, row0 + 3 * i + r]
        p = key // KEY_SLOTS
        if p != last:
            s.pair_prev[world, p] = i
            last = p
    s.prev_count[world] = count
