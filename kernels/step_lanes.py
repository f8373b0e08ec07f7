"""The maximal step (kernels/step.py) for a lane group of L worlds per CPU thread: the sweeps,
warm start and their impulses in SIMD lanes over fixed contact slots, everything else one world
after another in the thread with the scalar stage functions.

Layout (measured on the box pile, 4096 worlds, PGS, bench/RESULTS.md "SIMD world lanes"): the
sweeps were 60% of the step and the narrow phase 40%. The narrow phase's box-box routine
(separating axes, face clipping with a per-world point count, a face or edge manifold) branches
on per-world data at every level, so it stays the scalar routine, run for each of the group's
worlds in turn (the same cost as one world per thread, and no second copy of that math). The
contacts it writes go, after the narrow phase, into **fixed slots**: one per feature of each
candidate pair (narrow_phase.PAIR_SLOTS), in the order of the scalar contact buffer (plane pairs,
then the all-pairs broad phase's bounded pairs, features ascending). A slot's bodies are its
pair's, the same in every lane, so a slot's rows read and write the group's body velocities as
whole lane vectors (no gather); a lane without that contact holds an inert row (all zero: its
update is exactly 0), and a slot no lane holds is skipped. Sweeping the slots in order then
visits each world's contacts in its buffer order, so PGS and Jacobi give every world bitwise the
update sequence one world per thread gives it (tests/test_lanes.py). Colored Gauss-Seidel orders
each world's contacts by its own coloring, which lanes cannot share: it stays one world per
thread (warpphys.solver.maximal_lane_blockers).

Per step, in one thread for group g (worlds g L + i):

    for each world: load bodies, AABBs, broad phase, narrow phase (scalar rows), integrate
                    velocities, claim slots (lane i holds exactly the slots of its contacts)
    lanes:          pack (each held slot's rows built whole from the scalar rows of the lanes
                    holding it, zeros elsewhere; the body velocities), warm start, sweeps
                    (kernels/rows.py: jacobian_velocity, row_delta_in, apply_impulse, the same
                    functions the scalar sweep calls)
    for each world: unpack velocities and impulses, integrate positions, (relax sweeps in
                    lanes, unpack again), keep contacts, store

Measured (box pile, 256 worlds settled, one thread, bench/lanes.py --maximal --stages): the
sweeps 7.7 -> 1.9 us per world-step, the pack and warm start 0.5 -> 2.6, the narrow phase
unchanged at 7.6; the whole step 17.0 -> 13.7.

The public State and the scalar Scratch keep their (W, ...) layout: the lane arrays are only the
solve's working copies, so this kernel and the scalar one can take turns between calls.
"""

# ruff: noqa: SIM102  (wp.static(...) is resolved at compile time, the stop test at run time: they stay nested)
import functools
from typing import Any

import warp as wp

from .arrays import ControlArrays, ModelArrays, Scratch
from .broad_phase import broad_all_pairs, broad_planes, compute_aabbs, shape_pose
from .constants import (FLAG_CONTACT_OVERFLOW, KEY_SLOTS, SHAPE_BOX, SHAPE_CAPSULE, SHAPE_PLANE, SHAPE_SPHERE,
                        SOLVER_JACOBI)
from .contacts import (active_contacts, add_contact_load, begin_contacts, contact_jacobian, contact_row0,
                       contact_target, previous_impulses, record_demand, soft_normal, store_contacts)
from .integrate import integrate_position, integrate_velocity, load_body, store_velocity
from .lanes import (L, any_, bc, bc3, both, fmul, gt, lane, lane3, lane33, lanex, max_, not_, pick, pick3, recip,
                    zero3)
from .math import perp_basis
from .narrow_phase import (make_narrow_phase, make_pair_routine, plane_box_feature, plane_capsule_feature, plane_frame,
                           plane_sphere_feature)
from .rows import Row, apply_impulse, jacobian_velocity, row_delta_in, row_mass
from .step import (
    STAGE_AABBS,
    STAGE_BROAD,
    STAGE_INTEGRATE_POSITION,
    STAGE_INTEGRATE_VELOCITY,
    STAGE_KEEP_CONTACTS,
    STAGE_LOAD,
    STAGE_NARROW,
    STAGE_PLANE_PAIRS,
    STAGE_STORE,
    STAGE_SWEEPS,
    STAGE_WARM_START,
)


@wp.struct
class SlotLanes:
    """Lane-group working arrays of the maximal solve. G groups, NS contact slots (row 3 j: slot
    j's normal row, 3 j + 1 and 3 j + 2 its friction rows), B bodies, W worlds, C the contact
    capacity per world. The rows' fields are separate arrays (one lane3 or lane per load) rather
    than an array of a 2 KB row struct, which Warp copies whole at every read (measured: the
    sweeps and pack of the box pile 1.3 + 2.9 us per world-step with the struct)."""

    ja_lin: wp.array2d(dtype=lane3)  # (G, 3 NS) the fields of rows.Row, per lane
    ja_ang: wp.array2d(dtype=lane3)
    jb_lin: wp.array2d(dtype=lane3)
    jb_ang: wp.array2d(dtype=lane3)
    ma_lin: wp.array2d(dtype=lane3)
    ma_ang: wp.array2d(dtype=lane3)
    mb_lin: wp.array2d(dtype=lane3)
    mb_ang: wp.array2d(dtype=lane3)
    inv_k: wp.array2d(dtype=lane)
    imp_scale: wp.array2d(dtype=lane)
    target: wp.array2d(dtype=lane)
    target_relax: wp.array2d(dtype=lane)
    lo: wp.array2d(dtype=lane)
    hi: wp.array2d(dtype=lane)
    mu: wp.array2d(dtype=lane)
    floor_k: wp.array2d(dtype=lane)
    lam: wp.array2d(dtype=lane)  # (G, 3 NS) accumulated impulses [N s]
    held: wp.array2d(dtype=int)  # (G, NS) bit i: lane i's world has a contact in the slot this step
    v: wp.array2d(dtype=lane3)  # (G, B) COM velocity being solved [m/s]
    w: wp.array2d(dtype=lane3)  # (G, B) angular velocity [rad/s]
    dv: wp.array2d(dtype=lane3)  # (G, B) Jacobi accumulators (empty otherwise)
    dw: wp.array2d(dtype=lane3)
    load: wp.array2d(dtype=lane)  # (G, B) constraints on each body (Jacobi weight; empty otherwise)
    world_slot: wp.array2d(dtype=int)  # (W, C) the slots world w holds, in its contact order
    world_slot_count: wp.array(dtype=int)  # (W,)
    slot_contact: wp.array2d(dtype=int)  # (W, NS) world w's contact index in slot j (valid while held)
    slot_body_a: wp.array(dtype=int)  # (NS,) bodies of the slot's pair (-1: the world)
    slot_body_b: wp.array(dtype=int)
    pair_slot0: wp.array(dtype=int)  # (P,) first slot of each candidate pair (-1: none)
    pair_lanes: wp.array2d(dtype=int)  # (G, P) bit i: lane i's world has plane pair p as a broad-phase candidate
    world_planes: wp.array(dtype=int)  # (W,) the world's plane-pair entries at the head of its broad-phase list
    slot_lane_rows: wp.array(dtype=int)  # (NS,) 1: the slot's rows are written in lanes (plane pairs), 0: packed


@wp.struct
class SlotCoef:
    """The coefficients rows.row_delta_in reads, for a lane group (a scalar world passes its Row)."""

    inv_k: lane
    imp_scale: lane
    target: lane
    target_relax: lane
    floor_k: lane


@wp.func
def claim_slots(s: Scratch, sl: SlotLanes, g: int, i: int, world: int):
    """After world ``world``'s narrow phase: lane i holds exactly the slots of its contacts."""
    bit = 1 << i
    for k in range(sl.world_slot_count[world]):
        j = sl.world_slot[world, k]
        sl.held[g, j] = sl.held[g, j] & ~bit
    n = active_contacts(s, world)
    for k in range(n):
        key = s.contact_key[world, k]
        j = sl.pair_slot0[key // KEY_SLOTS] + key % KEY_SLOTS
        sl.held[g, j] = sl.held[g, j] | bit
        sl.slot_contact[world, j] = k
        sl.world_slot[world, k] = j
    sl.world_slot_count[world] = n


@wp.func
def pack_slot_row(s: Scratch, sl: SlotLanes, g: int, j: int, r: int, held: int, lanes: int):
    """Row r (0 normal, 1 and 2 friction) of slot j for the whole group, from the scalar rows of
    the lanes that hold the slot; the other lanes get an all-zero row (inv_k = imp_scale =
    floor_k = 0 and M^-1 J^T = 0: its update is exactly 0; zero Jacobians keep a stale NaN out)."""
    ja_lin = lane3()
    ja_ang = lane3()
    jb_lin = lane3()
    jb_ang = lane3()
    ma_lin = lane3()
    ma_ang = lane3()
    mb_lin = lane3()
    mb_ang = lane3()
    inv_k = lane()
    imp_scale = lane()
    target = lane()
    target_relax = lane()
    lo = lane()
    hi = lane()
    mu = lane()
    floor_k = lane()
    lam = lane()
    row0 = contact_row0(s)
    for i in range(lanes):
        if ((held >> i) & 1) != 0:
            world = g * L + i
            q = row0 + 3 * sl.slot_contact[world, j] + r
            x = s.rows[world, q]
            # Component stores in place (a helper returning the lane3 copied it at every call:
            # measured 8.7 us per world-step for the pack).
            for c in range(3):
                ja_lin[c, i] = x.ja_lin[c]
                ja_ang[c, i] = x.ja_ang[c]
                jb_lin[c, i] = x.jb_lin[c]
                jb_ang[c, i] = x.jb_ang[c]
                ma_lin[c, i] = x.ma_lin[c]
                ma_ang[c, i] = x.ma_ang[c]
                mb_lin[c, i] = x.mb_lin[c]
                mb_ang[c, i] = x.mb_ang[c]
            inv_k[i] = x.inv_k
            imp_scale[i] = x.imp_scale
            target[i] = x.target
            target_relax[i] = x.target_relax
            lo[i] = x.lo
            hi[i] = x.hi
            mu[i] = x.mu
            floor_k[i] = x.floor_k
            lam[i] = s.lam[world, q]
    t = 3 * j + r
    sl.ja_lin[g, t] = ja_lin
    sl.ja_ang[g, t] = ja_ang
    sl.jb_lin[g, t] = jb_lin
    sl.jb_ang[g, t] = jb_ang
    sl.ma_lin[g, t] = ma_lin
    sl.ma_ang[g, t] = ma_ang
    sl.mb_lin[g, t] = mb_lin
    sl.mb_ang[g, t] = mb_ang
    sl.inv_k[g, t] = inv_k
    sl.imp_scale[g, t] = imp_scale
    sl.target[g, t] = target
    sl.target_relax[g, t] = target_relax
    sl.lo[g, t] = lo
    sl.hi[g, t] = hi
    sl.mu[g, t] = mu
    sl.floor_k[g, t] = floor_k
    sl.lam[g, t] = lam


@wp.func
def pack_velocities(s: Scratch, sl: SlotLanes, g: int, lanes: int, body_count: int, jacobi: bool):
    """The group's body velocities (and Jacobi loads) into lanes; padding lanes hold zeros."""
    for b in range(body_count):
        v = lane3()
        w = lane3()
        ld = lane()
        for i in range(lanes):
            world = g * L + i
            vi = s.v[world, b]
            wi = s.w[world, b]
            for c in range(3):
                v[c, i] = vi[c]
                w[c, i] = wi[c]
            if jacobi:
                ld[i] = float(s.body_load[world, b])
        sl.v[g, b] = v
        sl.w[g, b] = w
        if jacobi:
            sl.load[g, b] = ld


@wp.func
def pack_group(s: Scratch, sl: SlotLanes, g: int, lanes: int, body_count: int, jacobi: bool):
    """The held slots' rows and impulses that the scalar narrow phase wrote (the lane-written
    slots are in place already), and the group's body velocities (and Jacobi loads), into
    lanes; padding lanes hold zeros."""
    for j in range(sl.held.shape[1]):
        h = sl.held[g, j]
        if h != 0 and sl.slot_lane_rows[j] == 0:
            for r in range(3):
                pack_slot_row(s, sl, g, j, r, h, lanes)
    pack_velocities(s, sl, g, lanes, body_count, jacobi)


@wp.func
def unpack_world(s: Scratch, sl: SlotLanes, g: int, i: int, world: int, body_count: int):
    """Lane i's body velocities and contact impulses back into world ``world``'s Scratch."""
    for b in range(body_count):
        v = sl.v[g, b]
        w = sl.w[g, b]
        s.v[world, b] = wp.vec3(v[0, i], v[1, i], v[2, i])
        s.w[world, b] = wp.vec3(w[0, i], w[1, i], w[2, i])
    row0 = contact_row0(s)
    for k in range(sl.world_slot_count[world]):
        j = sl.world_slot[world, k]
        for r in range(3):
            s.lam[world, row0 + 3 * k + r] = sl.lam[g, 3 * j + r][i]


@wp.func
def update_slot_row(sl: SlotLanes, g: int, j: int, k: int, a: int, b: int, use_bias: bool, relaxation: Any,
                    write_v: wp.array2d(dtype=lane3), write_w: wp.array2d(dtype=lane3)):
    """solve.update_constraint's row update for row k of slot j, every lane at once."""
    r = 3 * j + k
    lam = sl.lam[g, r]
    lo = sl.lo[g, r]
    hi = sl.hi[g, r]
    if k > 0:
        # Coulomb: the friction bound follows the current normal impulse.
        bound = fmul(sl.mu[g, r], sl.lam[g, 3 * j])
        lo = -bound
        hi = bound
    jv = jacobian_velocity(a, b, sl.ja_lin[g, r], sl.ja_ang[g, r], sl.jb_lin[g, r], sl.jb_ang[g, r], g, sl.v, sl.w)
    coef = SlotCoef()
    coef.inv_k = sl.inv_k[g, r]
    coef.imp_scale = sl.imp_scale[g, r]
    coef.target = sl.target[g, r]
    coef.target_relax = sl.target_relax[g, r]
    coef.floor_k = sl.floor_k[g, r]
    d = row_delta_in(coef, lam, jv, lo, hi, use_bias, relaxation)
    sl.lam[g, r] = lam + d
    apply_impulse(a, b, sl.ma_lin[g, r], sl.ma_ang[g, r], sl.mb_lin[g, r], sl.mb_ang[g, r], d, g, write_v,
                  write_w)


@wp.func
def sweep_slots_sequential(sl: SlotLanes, g: int, body_count: int, use_bias: bool, relaxation: float):
    for j in range(sl.held.shape[1]):
        if sl.held[g, j] != 0:
            a = sl.slot_body_a[j]
            b = sl.slot_body_b[j]
            for k in range(3):
                update_slot_row(sl, g, j, k, a, b, use_bias, relaxation, sl.v, sl.w)


@wp.func
def sweep_slots_jacobi(sl: SlotLanes, g: int, body_count: int, use_bias: bool, relaxation: float):
    for b in range(body_count):
        sl.dv[g, b] = lane3()
        sl.dw[g, b] = lane3()
    for j in range(sl.held.shape[1]):
        if sl.held[g, j] != 0:
            a = sl.slot_body_a[j]
            b = sl.slot_body_b[j]
            # solve.jacobi_weight per lane: 1 / max(1, load_a, load_b).
            n = bc(1.0, lane())
            if a >= 0:
                n = max_(n, sl.load[g, a])
            if b >= 0:
                n = max_(n, sl.load[g, b])
            weight = recip(n) * relaxation
            for k in range(3):
                update_slot_row(sl, g, j, k, a, b, use_bias, weight, sl.dv, sl.dw)
    for b in range(body_count):
        sl.v[g, b] = sl.v[g, b] + sl.dv[g, b]
        sl.w[g, b] = sl.w[g, b] + sl.dw[g, b]


@wp.func
def warm_start_slots(sl: SlotLanes, g: int, factor: float):
    """solve.warm_start's contact part: the matched impulses, scaled, applied in slot order."""
    for j in range(sl.held.shape[1]):
        if sl.held[g, j] != 0:
            a = sl.slot_body_a[j]
            b = sl.slot_body_b[j]
            for k in range(3):
                r = 3 * j + k
                lam = sl.lam[g, r] * factor
                sl.lam[g, r] = lam
                apply_impulse(a, b, sl.ma_lin[g, r], sl.ma_ang[g, r], sl.mb_lin[g, r], sl.mb_ang[g, r], lam, g,
                              sl.v, sl.w)


@wp.func
def store_slot_row(sl: SlotLanes, g: int, t: int, on: lane, ja_lin: lane3, ja_ang: lane3, jb_lin: lane3,
                   jb_ang: lane3, ma_lin: lane3, ma_ang: lane3, mb_lin: lane3, mb_ang: lane3, inv_k: lane,
                   imp_scale: lane, target: lane, hi: lane, mu: lane, floor_k: lane, lam: lane):
    """Row t of the group's slot arrays: the lanes in ``on`` get the row, the others the inert
    all-zero row pack_slot_row gives them (exactly 0 update; a stale NaN stays out). lo and
    target_relax are 0 for every contact row."""
    z3 = zero3(on)
    z = bc(0.0, on)
    sl.ja_lin[g, t] = pick3(on, ja_lin, z3)
    sl.ja_ang[g, t] = pick3(on, ja_ang, z3)
    sl.jb_lin[g, t] = pick3(on, jb_lin, z3)
    sl.jb_ang[g, t] = pick3(on, jb_ang, z3)
    sl.ma_lin[g, t] = pick3(on, ma_lin, z3)
    sl.ma_ang[g, t] = pick3(on, ma_ang, z3)
    sl.mb_lin[g, t] = pick3(on, mb_lin, z3)
    sl.mb_ang[g, t] = pick3(on, mb_ang, z3)
    sl.inv_k[g, t] = pick(on, inv_k, z)
    sl.imp_scale[g, t] = pick(on, imp_scale, z)
    sl.target[g, t] = pick(on, target, z)
    sl.target_relax[g, t] = z
    sl.lo[g, t] = z
    sl.hi[g, t] = pick(on, hi, z)
    sl.mu[g, t] = pick(on, mu, z)
    sl.floor_k[g, t] = pick(on, floor_k, z)
    sl.lam[g, t] = pick(on, lam, z)


@wp.func
def write_contact_lanes(m: ModelArrays, s: Scratch, sl: SlotLanes, g: int, lanes: int, p: int, feature: int,
                        sa: int, sb: int, point: lane3, n: lane3, sep: lane, near: lane, dt: float,
                        contact_soft: wp.vec3):
    """contacts.write_contact for the lanes ``near`` of a lane group (their worlds' feature is
    within the pair's margin): each lane's world appends the contact to its buffer (key, point,
    normal, separation; overflow flagged, as the scalar routine), and the slot's three rows are
    built in lanes by the scalar routine's functions (contact_jacobian, contact_target,
    row_mass, soft_normal, perp_basis) straight into the slot arrays, with each lane's
    warm-start impulses. The velocities are the group's step-start ones (sl.v, sl.w)."""
    a = m.shape_body[sa]
    b = m.shape_body[sb]
    key = p * KEY_SLOTS + feature
    on = lane()
    com_a = lane3()
    com_b = lane3()
    ima = lane()
    imb = lane()
    iia = lane33()
    iib = lane33()
    mu = lane()
    lam_n = lane()
    lam_1 = lane()
    lam_2 = lane()
    for i in range(lanes):
        if near[i] != 0.0:
            world = g * L + i
            k = s.contact_count[world]
            s.contact_count[world] = k + 1
            if k >= s.contact_key.shape[1]:
                s.world_flags[world] = s.world_flags[world] | FLAG_CONTACT_OVERFLOW
            else:
                on[i] = 1.0
                s.contact_key[world, k] = key
                s.contact_point[world, k] = wp.vec3(point[0, i], point[1, i], point[2, i])
                s.contact_normal[world, k] = wp.vec3(n[0, i], n[1, i], n[2, i])
                s.contact_sep[world, k] = sep[i]
                if a >= 0:
                    ca = s.com[world, a]
                    ia = s.inv_inertia[world, a]
                    for c in range(3):
                        com_a[c, i] = ca[c]
                        for e in range(3):
                            iia[3 * c + e, i] = ia[c, e]
                    ima[i] = m.body_inv_mass[world, a]
                if b >= 0:
                    cb = s.com[world, b]
                    ib = s.inv_inertia[world, b]
                    for c in range(3):
                        com_b[c, i] = cb[c]
                        for e in range(3):
                            iib[3 * c + e, i] = ib[c, e]
                    imb[i] = m.body_inv_mass[world, b]
                mu[i] = m.pair_mu[world, p]
                prev = previous_impulses(s, world, p, key)
                lam_n[i] = prev[0]
                lam_1[i] = prev[1]
                lam_2[i] = prev[2]
    if any_(on):
        gap = sep - bc(m.shape_inflate[sa] + m.shape_inflate[sb], sep)
        ra = point - com_a
        rb = point - com_b
        t = 3 * (sl.pair_slot0[p] + feature)
        ja_lin, ja_ang, jb_lin, jb_ang = contact_jacobian(ra, rb, n)
        vn = jacobian_velocity(a, b, ja_lin, ja_ang, jb_lin, jb_ang, g, sl.v, sl.w)
        target, soft = contact_target(gap, vn, wp.max(m.shape_restitution[sa], m.shape_restitution[sb]), dt,
                                      contact_soft)
        ma_lin, ma_ang, mb_lin, mb_ang, inv_k, imp_scale = row_mass(ja_lin, ja_ang, jb_lin, jb_ang, ima, iia, imb,
                                                                     iib, 0.0)
        inv_k, imp_scale, floor_k = soft_normal(inv_k, imp_scale, soft, contact_soft)
        z = bc(0.0, sep)
        store_slot_row(sl, g, t, on, ja_lin, ja_ang, jb_lin, jb_ang, ma_lin, ma_ang, mb_lin, mb_ang, inv_k,
                       imp_scale, target, bc(1.0e30, sep), z, floor_k, lam_n)
        t1, t2 = perp_basis(n)
        for r in range(1, 3):
            d = t1
            lam = lam_1
            if r == 2:
                d = t2
                lam = lam_2
            ja_lin, ja_ang, jb_lin, jb_ang = contact_jacobian(ra, rb, d)
            ma_lin, ma_ang, mb_lin, mb_ang, inv_k, imp_scale = row_mass(ja_lin, ja_ang, jb_lin, jb_ang, ima, iia, imb,
                                                                         iib, 0.0)
            store_slot_row(sl, g, t + r, on, ja_lin, ja_ang, jb_lin, jb_ang, ma_lin, ma_ang, mb_lin, mb_ang, inv_k,
                           imp_scale, z, z, mu, z, lam)


# Plane pairs whose features run in lanes (plane_pairs_lanes); the scene's other plane pairs
# (plane-cylinder, -hull, -ellipsoid) run their scalar routine for each candidate lane's world, in
# the same place of the pair order (so every world's contact buffer keeps the scalar order).
PLANE_LANE_TYPES = frozenset({(SHAPE_PLANE, SHAPE_SPHERE), (SHAPE_PLANE, SHAPE_CAPSULE), (SHAPE_PLANE, SHAPE_BOX)})


@functools.cache
def make_plane_pairs_lanes(contact_types: tuple):
    """plane_pairs_lanes for a scene's pair types (its scalar routines for the plane pairs not
    in PLANE_LANE_TYPES)."""
    routine = make_pair_routine(contact_types, frozenset(t for t in contact_types
                                                         if t[0] == SHAPE_PLANE and t not in PLANE_LANE_TYPES))

    def plane_pairs_lanes(m: ModelArrays, s: Scratch, sl: SlotLanes, body_q: wp.array2d(dtype=wp.transform), g: int,
                          lanes: int, dt: float, contact_soft: wp.vec3):
        """The narrow phase of the plane pairs (a plane with a sphere, a capsule or a box) for the
        whole group, in the scalar narrow phase's order (pairs as broad_planes lists them, features
        ascending): each candidate pair's features in lanes (narrow_phase's plane_*_feature, the
        scalar routines' functions), written by write_contact_lanes to the lanes within the margin.
        Lanes whose world does not list the pair compute on zeros and are masked off."""
        for e in range(m.plane_pairs.shape[0]):
            p = m.plane_pairs[e]
            bits = sl.pair_lanes[g, p]
            if bits != 0:
                sl.pair_lanes[g, p] = 0
                sa = m.pair_a[p]
                sb = m.pair_b[p]
                cand = lane()
                margin = lane()
                xb = lanex()
                n = lane3()
                p0 = lane3()
                shared_plane = m.shape_body[sa] < 0
                if shared_plane:
                    # A plane on the world is the same in every world: its frame once, for every lane.
                    n0, q0 = plane_frame(m, body_q, g * L, sa)
                    n = bc3(n0, margin)
                    p0 = bc3(q0, margin)
                for i in range(lanes):
                    if ((bits >> i) & 1) != 0:
                        world = g * L + i
                        cand[i] = 1.0
                        margin[i] = s.shape_margin[world, sa] + s.shape_margin[world, sb]
                        x = shape_pose(m, body_q, world, sb)
                        for c in range(7):
                            xb[c, i] = x[c]
                        if not shared_plane:
                            ni, pi = plane_frame(m, body_q, world, sa)
                            for c in range(3):
                                n[c, i] = ni[c]
                                p0[c, i] = pi[c]
                tb = m.shape_type[sb]
                size = m.shape_size[sb]
                # A run-time feature count: one copy of write_contact_lanes, not one per unrolled corner.
                nf = int(0)
                if tb == SHAPE_SPHERE:
                    nf = 1
                elif tb == SHAPE_CAPSULE:
                    nf = 2
                elif tb == SHAPE_BOX:
                    nf = 8
                for f in range(nf):
                    point = lane3()
                    sep = lane()
                    if tb == SHAPE_SPHERE:
                        point, sep = plane_sphere_feature(n, p0, xb, size, f)
                    elif tb == SHAPE_CAPSULE:
                        point, sep = plane_capsule_feature(n, p0, xb, size, f)
                    else:
                        point, sep = plane_box_feature(n, p0, xb, size, f)
                    # write_contact's test: nothing where sep > margin.
                    near = both(cand, not_(gt(sep, margin)))
                    write_contact_lanes(m, s, sl, g, lanes, p, f, sa, sb, point, n, sep, near, dt, contact_soft)
                if nf == 0:
                    # Not a lane routine: the scalar one for each candidate lane's world.
                    for i in range(lanes):
                        if ((bits >> i) & 1) != 0:
                            wp.static(routine)(m, s, body_q, g * L + i, p, dt, contact_soft)

    return wp.func(plane_pairs_lanes, name="plane_pairs_lanes_" + "_".join(f"{a}{b}" for a, b in contact_types),
                   module="unique")


@wp.func
def mark_plane_candidates(sl: SlotLanes, s: Scratch, g: int, i: int, world: int):
    """After world ``world``'s broad_planes: its plane pairs (the head of its broad-phase list)
    as lane i's bits of sl.pair_lanes, and how many there are."""
    n = wp.min(s.broad_count[world], s.broad_pairs.shape[1])
    bit = 1 << i
    for e in range(n):
        p = s.broad_pairs[world, e]
        sl.pair_lanes[g, p] = sl.pair_lanes[g, p] | bit
    sl.world_planes[world] = n


@wp.func
def slot_loads(m: ModelArrays, s: Scratch, sl: SlotLanes, world: int, body_count: int):
    """finish_contacts' body loads (the Jacobi weight) from the world's slots' bodies (its
    lane-written rows are not in s.rows): the same count."""
    for b in range(body_count):
        s.body_load[world, b] = m.body_joint_load[b]
    for k in range(sl.world_slot_count[world]):
        j = sl.world_slot[world, k]
        add_contact_load(m, s, world, sl.slot_body_a[j])
        add_contact_load(m, s, world, sl.slot_body_b[j])


@functools.cache
def make_step_lane_kernel(solver: int, contact_types: tuple, has_planes: bool, has_bounded: bool):
    """The lane-group step kernel of a model of free bodies (no joint constraint) with contacts:
    the sweep (SOLVER_PGS or SOLVER_JACOBI), the pair routines present (sorted (a, b) ShapeType
    ints, as make_step_kernel), whether plane pairs and bounded pairs (all-pairs) exist. Launch
    over lane groups; ``group_offset`` is the first group."""
    narrow_phase = make_narrow_phase(contact_types)
    jacobi = solver == SOLVER_JACOBI
    sweep = sweep_slots_jacobi if jacobi else sweep_slots_sequential
    # The plane pairs in lanes when some of the scene's plane pair types have a lane routine.
    has_plane_lanes = bool(has_planes and {t for t in contact_types if t[0] == SHAPE_PLANE} & PLANE_LANE_TYPES)
    plane_pairs_lanes = make_plane_pairs_lanes(contact_types)

    @wp.kernel(enable_backward=False, module="unique")
    def step_lanes(
        m: ModelArrays,
        c: ControlArrays,
        s: Scratch,
        sl: SlotLanes,
        body_q_in: wp.array2d(dtype=wp.transform),
        body_qd_in: wp.array2d(dtype=wp.spatial_vector),
        body_q_out: wp.array2d(dtype=wp.transform),
        body_qd_out: wp.array2d(dtype=wp.spatial_vector),
        dt: float,
        iterations: int,
        relax_iterations: int,
        relaxation: float,
        warm_start_factor: float,
        contact_soft: wp.vec3,
        margin: float,
        step_count: int,
        group_offset: int,
        stop: int,
    ):
        g = wp.tid() + group_offset
        world_count = body_q_in.shape[0]
        body_count = body_q_in.shape[1]
        # The group's real worlds, a run-time bound: Warp unrolls a loop over a constant range
        # of up to 16, which copied the whole scalar narrow phase 16 times (measured on the box
        # pile: narrow phase 7.4 -> 18.8 us per world-step and a 54 s compile).
        nl = wp.min(L, world_count - g * L)
        for i in range(nl):
            world = g * L + i
            if world < world_count:
                for b in range(body_count):
                    body_q_out[world, b] = body_q_in[world, b]
                    body_qd_out[world, b] = body_qd_in[world, b]

        for _k in range(step_count):
            # One world after another: the scalar stages of kernels/step.py, in its order, up to
            # the broad phase.
            for i in range(nl):
                world = g * L + i
                if world < world_count:
                    if stop >= STAGE_LOAD:
                        for b in range(body_count):
                            load_body(m, s, body_q_out, body_qd_out, world, b)
                    if stop >= STAGE_AABBS:
                        begin_contacts(s, world)
                        compute_aabbs(m, s, body_q_out, world, margin, dt)
                    if wp.static(has_planes):
                        if stop >= STAGE_PLANE_PAIRS:
                            broad_planes(m, s, body_q_out, world)
                            mark_plane_candidates(sl, s, g, i, world)
                    if wp.static(has_bounded):
                        if stop >= STAGE_BROAD:
                            broad_all_pairs(m, s, world)
            # The plane pairs in lanes (their rows straight into the slots), then each world's
            # other pairs with the scalar routines.
            if wp.static(has_plane_lanes):
                if stop >= STAGE_NARROW:
                    pack_velocities(s, sl, g, nl, body_count, False)
                    wp.static(plane_pairs_lanes)(m, s, sl, body_q_out, g, nl, dt, contact_soft)
            for i in range(nl):
                world = g * L + i
                if world < world_count:
                    if stop >= STAGE_NARROW:
                        first = int(0)
                        if wp.static(has_plane_lanes):
                            first = sl.world_planes[world]
                        wp.static(narrow_phase)(m, s, body_q_out, world, dt, contact_soft, first)
                        record_demand(s, world)
                    if stop >= STAGE_INTEGRATE_VELOCITY:
                        for b in range(body_count):
                            integrate_velocity(m, c, s, body_q_out, world, b, dt)
                    if stop >= STAGE_WARM_START:
                        claim_slots(s, sl, g, i, world)
                        if wp.static(jacobi):
                            slot_loads(m, s, sl, world, body_count)

            # The solve, every lane at once.
            if stop >= STAGE_WARM_START:
                pack_group(s, sl, g, nl, body_count, wp.static(jacobi))
                warm_start_slots(sl, g, warm_start_factor)
            if stop >= STAGE_SWEEPS:
                for it in range(iterations):
                    sweep(sl, g, body_count, True, relaxation)

            for i in range(nl):
                world = g * L + i
                if world < world_count:
                    if stop >= STAGE_INTEGRATE_POSITION:
                        if stop >= STAGE_WARM_START:
                            unpack_world(s, sl, g, i, world, body_count)
                        for b in range(body_count):
                            integrate_position(m, s, body_q_out, body_q_out, world, b, dt)
            if relax_iterations > 0 and stop >= STAGE_INTEGRATE_POSITION:
                for it in range(relax_iterations):
                    sweep(sl, g, body_count, False, relaxation)
                for i in range(nl):
                    world = g * L + i
                    if world < world_count:
                        unpack_world(s, sl, g, i, world, body_count)

            for i in range(nl):
                world = g * L + i
                if world < world_count:
                    if stop >= STAGE_KEEP_CONTACTS:
                        store_contacts(s, world)
                    if stop >= STAGE_STORE:
                        for b in range(body_count):
                            store_velocity(s, body_q_out, body_qd_out, world, b)

    return step_lanes


@wp.kernel(enable_backward=False)
def rows_from_slots(s: Scratch, sl: SlotLanes):
    """The scalar rows (s.rows) of world tid's contacts whose rows the lane kernel wrote straight
    into the slots (sl.slot_lane_rows), for the readouts that take rows (Solver.contact_forces):
    the Row write_contact would have stored, field by field, from the lane of the world."""
    world = wp.tid()
    g = world // L
    i = world % L
    row0 = contact_row0(s)
    for k in range(sl.world_slot_count[world]):
        j = sl.world_slot[world, k]
        if sl.slot_lane_rows[j] != 0:
            for r in range(3):
                t = 3 * j + r
                x = Row()
                x.body_a = sl.slot_body_a[j]
                x.body_b = sl.slot_body_b[j]
                ja_lin = sl.ja_lin[g, t]
                ja_ang = sl.ja_ang[g, t]
                jb_lin = sl.jb_lin[g, t]
                jb_ang = sl.jb_ang[g, t]
                ma_lin = sl.ma_lin[g, t]
                ma_ang = sl.ma_ang[g, t]
                mb_lin = sl.mb_lin[g, t]
                mb_ang = sl.mb_ang[g, t]
                x.ja_lin = wp.vec3(ja_lin[0, i], ja_lin[1, i], ja_lin[2, i])
                x.ja_ang = wp.vec3(ja_ang[0, i], ja_ang[1, i], ja_ang[2, i])
                x.jb_lin = wp.vec3(jb_lin[0, i], jb_lin[1, i], jb_lin[2, i])
                x.jb_ang = wp.vec3(jb_ang[0, i], jb_ang[1, i], jb_ang[2, i])
                x.ma_lin = wp.vec3(ma_lin[0, i], ma_lin[1, i], ma_lin[2, i])
                x.ma_ang = wp.vec3(ma_ang[0, i], ma_ang[1, i], ma_ang[2, i])
                x.mb_lin = wp.vec3(mb_lin[0, i], mb_lin[1, i], mb_lin[2, i])
                x.mb_ang = wp.vec3(mb_ang[0, i], mb_ang[1, i], mb_ang[2, i])
                x.inv_k = sl.inv_k[g, t][i]
                x.imp_scale = sl.imp_scale[g, t][i]
                x.target = sl.target[g, t][i]
                x.target_relax = sl.target_relax[g, t][i]
                x.lo = sl.lo[g, t][i]
                x.hi = sl.hi[g, t][i]
                x.mu = sl.mu[g, t][i]
                x.floor_k = sl.floor_k[g, t][i]
                x.normal_row = -1
                if r > 0:
                    x.normal_row = row0 + 3 * k
                s.rows[world, row0 + 3 * k + r] = x
