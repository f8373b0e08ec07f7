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
                    velocities, then pack: clear the slots it held last step, write its contact
                    rows and impulses into lane i of their slots, its body velocities into lane i
    lanes:          warm start, sweeps (kernels/rows.py: jacobian_velocity, row_delta_in,
                    apply_impulse, the same functions the scalar sweep calls)
    for each world: unpack velocities and impulses, integrate positions, (relax sweeps in
                    lanes, unpack again), keep contacts, store

The public State and the scalar Scratch keep their (W, ...) layout: the lane arrays are only the
solve's working copies, so this kernel and the scalar one can take turns between calls.
"""

# ruff: noqa: SIM102  (wp.static(...) is resolved at compile time, the stop test at run time: they stay nested)
import functools
from typing import Any

import warp as wp

from .arrays import ControlArrays, ModelArrays, Scratch
from .broad_phase import broad_all_pairs, broad_planes, compute_aabbs
from .constants import KEY_SLOTS, SOLVER_JACOBI
from .contacts import active_contacts, begin_contacts, contact_row0, finish_contacts, store_contacts
from .integrate import integrate_position, integrate_velocity, load_body, store_velocity
from .lanes import L, bc, fmul, lane, lane3, max_, recip
from .narrow_phase import PAIR_FUNCS
from .rows import RowSlot, apply_impulse, jacobian_velocity, row_delta_in
from .step import (STAGE_AABBS, STAGE_BROAD, STAGE_INTEGRATE_POSITION, STAGE_INTEGRATE_VELOCITY,
                   STAGE_KEEP_CONTACTS, STAGE_LOAD, STAGE_NARROW, STAGE_PLANE_PAIRS, STAGE_STORE, STAGE_SWEEPS,
                   STAGE_WARM_START)

# RowSlot is 8 lane3 then 8 lane fields, all float32: lane i of a field is one float at these
# offsets (in floats) from the row's start.
ROW_SLOT_FLOATS = wp.constant(32 * L)
OFF_JA_LIN = wp.constant(0)
OFF_JA_ANG = wp.constant(3 * L)
OFF_JB_LIN = wp.constant(6 * L)
OFF_JB_ANG = wp.constant(9 * L)
OFF_MA_LIN = wp.constant(12 * L)
OFF_MA_ANG = wp.constant(15 * L)
OFF_MB_LIN = wp.constant(18 * L)
OFF_MB_ANG = wp.constant(21 * L)
OFF_INV_K = wp.constant(24 * L)
OFF_IMP_SCALE = wp.constant(25 * L)
OFF_TARGET = wp.constant(26 * L)
OFF_TARGET_RELAX = wp.constant(27 * L)
OFF_LO = wp.constant(28 * L)
OFF_HI = wp.constant(29 * L)
OFF_MU = wp.constant(30 * L)
OFF_FLOOR_K = wp.constant(31 * L)


@wp.struct
class SlotLanes:
    """Lane-group working arrays of the maximal solve. G groups, NS contact slots, B bodies, W
    worlds, C the contact capacity per world."""

    rows: wp.array2d(dtype=RowSlot)  # (G, 3 NS) slot j's normal row 3 j, friction rows 3 j + 1, + 2
    rows_f: wp.array(dtype=float)  # the same memory as floats, (G * 3 NS * ROW_SLOT_FLOATS,)
    lam: wp.array2d(dtype=lane)  # (G, 3 NS) accumulated impulses [N s]
    lam_f: wp.array(dtype=float)  # the same memory as floats
    held: wp.array2d(dtype=int)  # (G, NS) lanes whose world has a contact in the slot this step
    v: wp.array2d(dtype=lane3)  # (G, B) COM velocity being solved [m/s]
    w: wp.array2d(dtype=lane3)  # (G, B) angular velocity [rad/s]
    dv: wp.array2d(dtype=lane3)  # (G, B) Jacobi accumulators (empty otherwise)
    dw: wp.array2d(dtype=lane3)
    load: wp.array2d(dtype=lane)  # (G, B) constraints on each body (Jacobi weight; empty otherwise)
    world_slot: wp.array2d(dtype=int)  # (W, C) the slots world w filled at its last pack, in order
    world_slot_count: wp.array(dtype=int)  # (W,)
    slot_body_a: wp.array(dtype=int)  # (NS,) bodies of the slot's pair (-1: the world)
    slot_body_b: wp.array(dtype=int)
    pair_slot0: wp.array(dtype=int)  # (P,) first slot of each candidate pair (-1: none)


@wp.func
def put_row_lane(f: wp.array(dtype=float), base: int, off: int, i: int, v: wp.vec3):
    f[base + off + i] = v[0]
    f[base + off + L + i] = v[1]
    f[base + off + 2 * L + i] = v[2]


@wp.func
def clear_row_lane(f: wp.array(dtype=float), base: int, i: int):
    """Lane i of a slot row all zero: inv_k = imp_scale = floor_k = 0 and M^-1 J^T = 0 make its
    update exactly 0, and zero Jacobians keep a stale NaN out of the lane's J u."""
    for k in range(32):
        f[base + k * L + i] = 0.0


@wp.func
def write_row_lane(f: wp.array(dtype=float), base: int, i: int, r: Any):
    put_row_lane(f, base, OFF_JA_LIN, i, r.ja_lin)
    put_row_lane(f, base, OFF_JA_ANG, i, r.ja_ang)
    put_row_lane(f, base, OFF_JB_LIN, i, r.jb_lin)
    put_row_lane(f, base, OFF_JB_ANG, i, r.jb_ang)
    put_row_lane(f, base, OFF_MA_LIN, i, r.ma_lin)
    put_row_lane(f, base, OFF_MA_ANG, i, r.ma_ang)
    put_row_lane(f, base, OFF_MB_LIN, i, r.mb_lin)
    put_row_lane(f, base, OFF_MB_ANG, i, r.mb_ang)
    f[base + OFF_INV_K + i] = r.inv_k
    f[base + OFF_IMP_SCALE + i] = r.imp_scale
    f[base + OFF_TARGET + i] = r.target
    f[base + OFF_TARGET_RELAX + i] = r.target_relax
    f[base + OFF_LO + i] = r.lo
    f[base + OFF_HI + i] = r.hi
    f[base + OFF_MU + i] = r.mu
    f[base + OFF_FLOOR_K + i] = r.floor_k


@wp.func
def pack_world(s: Scratch, sl: SlotLanes, g: int, i: int, world: int, body_count: int, jacobi: bool):
    """World ``world``'s contact rows and impulses into lane i of its slots (after clearing the
    slots it held last step) and its body velocities into lane i of the group's."""
    nr = sl.rows.shape[1]
    for k in range(sl.world_slot_count[world]):
        j = sl.world_slot[world, k]
        for r in range(3):
            clear_row_lane(sl.rows_f, (g * nr + 3 * j + r) * ROW_SLOT_FLOATS, i)
            sl.lam_f[(g * nr + 3 * j + r) * L + i] = 0.0
        sl.held[g, j] = sl.held[g, j] - 1
    n = active_contacts(s, world)
    row0 = contact_row0(s)
    for k in range(n):
        key = s.contact_key[world, k]
        j = sl.pair_slot0[key // KEY_SLOTS] + key % KEY_SLOTS
        for r in range(3):
            write_row_lane(sl.rows_f, (g * nr + 3 * j + r) * ROW_SLOT_FLOATS, i, s.rows[world, row0 + 3 * k + r])
            sl.lam_f[(g * nr + 3 * j + r) * L + i] = s.lam[world, row0 + 3 * k + r]
        sl.held[g, j] = sl.held[g, j] + 1
        sl.world_slot[world, k] = j
    sl.world_slot_count[world] = n


@wp.func
def pack_velocities(s: Scratch, sl: SlotLanes, g: int, world_count: int, body_count: int, jacobi: bool):
    """The group's body velocities (and Jacobi loads) into lanes; padding lanes hold zeros."""
    for b in range(body_count):
        v = lane3()
        w = lane3()
        ld = lane()
        for i in range(L):
            world = g * L + i
            if world < world_count:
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
def unpack_world(s: Scratch, sl: SlotLanes, g: int, i: int, world: int, body_count: int):
    """Lane i's body velocities and contact impulses back into world ``world``'s Scratch."""
    for b in range(body_count):
        v = sl.v[g, b]
        w = sl.w[g, b]
        s.v[world, b] = wp.vec3(v[0, i], v[1, i], v[2, i])
        s.w[world, b] = wp.vec3(w[0, i], w[1, i], w[2, i])
    nr = sl.rows.shape[1]
    row0 = contact_row0(s)
    for k in range(sl.world_slot_count[world]):
        j = sl.world_slot[world, k]
        for r in range(3):
            s.lam[world, row0 + 3 * k + r] = sl.lam_f[(g * nr + 3 * j + r) * L + i]


@wp.func
def update_slot_row(sl: SlotLanes, g: int, j: int, k: int, a: int, b: int, use_bias: bool, relaxation: Any,
                    write_v: wp.array2d(dtype=lane3), write_w: wp.array2d(dtype=lane3)):
    """solve.update_constraint's row update for row k of slot j, every lane at once."""
    r = 3 * j + k
    row = sl.rows[g, r]
    lam = sl.lam[g, r]
    lo = row.lo
    hi = row.hi
    if k > 0:
        # Coulomb: the friction bound follows the current normal impulse.
        bound = fmul(row.mu, sl.lam[g, 3 * j])
        lo = -bound
        hi = bound
    jv = jacobian_velocity(a, b, row.ja_lin, row.ja_ang, row.jb_lin, row.jb_ang, g, sl.v, sl.w)
    d = row_delta_in(row, lam, jv, lo, hi, use_bias, relaxation)
    sl.lam[g, r] = lam + d
    apply_impulse(a, b, row.ma_lin, row.ma_ang, row.mb_lin, row.mb_ang, d, g, write_v, write_w)


@wp.func
def sweep_slots_sequential(sl: SlotLanes, g: int, body_count: int, use_bias: bool, relaxation: float):
    for j in range(sl.held.shape[1]):
        if sl.held[g, j] > 0:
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
        if sl.held[g, j] > 0:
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
        if sl.held[g, j] > 0:
            a = sl.slot_body_a[j]
            b = sl.slot_body_b[j]
            for k in range(3):
                r = 3 * j + k
                lam = sl.lam[g, r] * factor
                sl.lam[g, r] = lam
                row = sl.rows[g, r]
                apply_impulse(a, b, row.ma_lin, row.ma_ang, row.mb_lin, row.mb_ang, lam, g, sl.v, sl.w)


@functools.cache
def make_step_lane_kernel(solver: int, contact_types: tuple, has_planes: bool, has_bounded: bool):
    """The lane-group step kernel of a model of free bodies (no joint constraint) with contacts:
    the sweep (SOLVER_PGS or SOLVER_JACOBI), the pair routines present (sorted (a, b) ShapeType
    ints, as make_step_kernel), whether plane pairs and bounded pairs (all-pairs) exist. Launch
    over lane groups; ``group_offset`` is the first group."""
    contact_funcs = [PAIR_FUNCS[t] for t in contact_types]
    jacobi = solver == SOLVER_JACOBI
    sweep = sweep_slots_jacobi if jacobi else sweep_slots_sequential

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
        for i in range(L):
            world = g * L + i
            if world < world_count:
                for b in range(body_count):
                    body_q_out[world, b] = body_q_in[world, b]
                    body_qd_out[world, b] = body_qd_in[world, b]

        for _k in range(step_count):
            # One world after another: the scalar stages of kernels/step.py, in its order.
            for i in range(L):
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
                    if wp.static(has_bounded):
                        if stop >= STAGE_BROAD:
                            broad_all_pairs(m, s, world)
                    if stop >= STAGE_NARROW:
                        for n in range(wp.min(s.broad_count[world], s.broad_pairs.shape[1])):
                            p = s.broad_pairs[world, n]
                            sa = m.pair_a[p]
                            sb = m.pair_b[p]
                            kind = m.pair_kind[p]
                            pair_margin = s.shape_margin[world, sa] + s.shape_margin[world, sb]
                            for t in range(wp.static(len(contact_funcs))):
                                if kind == t:
                                    wp.static(contact_funcs[t])(m, s, body_q_out, world, p, sa, sb, pair_margin,
                                                               dt, contact_soft)
                        finish_contacts(m, s, world, body_count, False)
                    if stop >= STAGE_INTEGRATE_VELOCITY:
                        for b in range(body_count):
                            integrate_velocity(m, c, s, body_q_out, world, b, dt)
                    if stop >= STAGE_WARM_START:
                        pack_world(s, sl, g, i, world, body_count, wp.static(jacobi))

            # The solve, every lane at once.
            if stop >= STAGE_WARM_START:
                pack_velocities(s, sl, g, world_count, body_count, wp.static(jacobi))
                warm_start_slots(sl, g, warm_start_factor)
            if stop >= STAGE_SWEEPS:
                for it in range(iterations):
                    sweep(sl, g, body_count, True, relaxation)

            for i in range(L):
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
                for i in range(L):
                    world = g * L + i
                    if world < world_count:
                        unpack_world(s, sl, g, i, world, body_count)

            for i in range(L):
                world = g * L + i
                if world < world_count:
                    if stop >= STAGE_KEEP_CONTACTS:
                        store_contacts(s, world)
                    if stop >= STAGE_STORE:
                        for b in range(body_count):
                            store_velocity(s, body_q_out, body_qd_out, world, b)

    return step_lanes
