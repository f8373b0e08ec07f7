"""The maximal step (kernels/step.py) for a lane group of L worlds per CPU thread: the per-body
stages (load, integrate velocities and positions, the non-finite check), the AABBs and the
broad phase, the plane pairs' narrow phase, every contact row, the warm start and the sweeps in
SIMD lanes over fixed contact slots; the other pairs' narrow phase one world after another in
the thread with the scalar stage functions.

**Fixed slots**: one per feature of each candidate pair (narrow_phase.PAIR_SLOTS), in the order
of the scalar contact buffer (plane pairs, then the all-pairs broad phase's bounded pairs,
features ascending). A slot's bodies are its pair's, the same in every lane, so a slot's rows
read and write the group's body data as whole lane vectors (no gather); a lane without that
contact holds an inert row (all zero: its update is exactly 0), and a slot no lane holds is
skipped. Sweeping the slots in order visits each world's contacts in its buffer order, so PGS
and Jacobi give every world bitwise the update sequence one world per thread gives it
(tests/test_lanes.py). Colored Gauss-Seidel orders each world's contacts by its own coloring,
which lanes cannot share: it stays one world per thread (warpphys.solver.maximal_lane_blockers).

**Narrow phase.** Each candidate pair runs once for the group, in the scalar narrow phase's
order (the plane pairs, then the all-pairs broad phase's bounded pairs), over the lanes whose
world lists it (sl.pair_lanes). The plane pairs with a sphere, a capsule or a box
(PLANE_LANE_TYPES) and the box-box pairs run in lanes with the scalar routines' own functions
(narrow_phase.plane_*_feature; box_sat, box_face_pick, box_edge_point and convex.manifold_kept,
written once for a world and a lane group), every per-world choice a mask: a box-box pair
computes the face manifold where some lane has a face axis and the edge-edge point where some
lane has an edge axis, each lane keeping its own (measured on the box pile with each world's
bodies displaced by up to 1 cm, bench/lane_divergence.py: 99% of the touching box-box
group-pair-steps hold different feature sets in their 16 lanes and 18.5% mix a face manifold
with an edge-edge point; the masks make that cost the union of the two paths, not a branch per
lane). The other pairs (convex, heightfield) run their scalar routine for each lane's world in
the same place of the order, so every world's contact buffer keeps the scalar order. Box pile
stage probe (256 worlds, one thread, two rounds against the scalar box-box routine per world):
the narrow phase 2.47 / 2.76 -> 2.04 / 2.15 us per world-step, the step 4.79 / 5.09 -> 4.28 /
4.41; it needed lanes' native comparisons and selects (lanes.pick_lanes): with Warp-language
ones the routine stayed mostly scalar and took longer than the scalar routine.

A contact found in lanes goes to its lanes' buffers and to its slot as whole lane vectors
(append_contacts_lanes); a scalar routine's write_contact records the contact only
(Scratch.rows_in_slots), in the world's buffer and in its lane of the contact's slot
(contacts.slot_record through Scratch.slots, float views of the slot arrays). Each contact
sets its lane's bit of the slot, so the slots a lane holds are exactly its world's contacts.
(Until 2026-12-16 each world claimed its slots from its buffer's keys after the narrow
phase and every held slot gathered its lanes' contacts back from the buffers: box pile stage
probe, 256 worlds, one thread, three rounds, the narrow phase 2.81 / 2.80 / 2.74 -> 2.72 /
2.69 / 2.63 us per world-step.)

**Rows in lanes.** slot_rows builds each held slot's three rows in lanes
straight into the slot arrays with write_contact's own functions (contacts.contact_jacobian,
contact_target, soft_normal; rows.row_mass; math.perp_basis), from the group's step-start body
data (load_bodies_lanes). Nothing is packed from scalar rows.

**Bodies in lanes.** The per-body stages are kernels/integrate.py's generic functions
(body_frame, velocity_prepare / velocity_finish, position_update, state_nonfinite: the ones the
scalar stage functions call) on a body's L worlds at once. Each launch gathers the group's
poses, velocities, per-world body parameters and controls into lanes once (load_group: they
are constant during a call); then the pose and velocities stay in lanes from step to step
(sl.x, sl.v, sl.w), and only what the per-world stages or the caller read is scattered: the
new poses to body_q_out (the narrow phase, the output), the velocities to body_qd_out after the
launch's last step (Scratch.v / w are not written: the AABBs read the lanes). The contact rows
and impulses stay in the slots; the readouts (Solver.contact_forces, Solver.contacts) copy them into Scratch.rows / lam on demand (rows_from_slots). Scratch.com / inv_inertia are not written in this kernel: nothing on its path (write_contact
records the contact only here) or on the host reads them.

Per step, in one thread for group g (worlds g L + i):

    lanes:          load bodies (step-start COM and inverse inertia)
    lanes:          AABBs (margins to Scratch), broad phase: each pair's test as a lane mask, the
                    pair pushed to the lists of its lanes' worlds (Scratch.broad_pairs), the
                    candidate pairs as lane bits
    each pair:      the plane pairs', then the bounded pairs' contacts (in lanes, or each
                    lane's scalar routine), to each lane's buffer and slot
    lanes:          every held slot's rows built and impulses matched; integrate velocities;
                    warm start, sweeps (kernels/rows.py: jacobian_velocity, row_delta_in,
                    apply_impulse, the functions the scalar sweep calls); integrate positions
                    (poses to body_q_out), relax sweeps
    for each world: keep the contact count (the keys and impulses stay in the slots: the next
                    step's warm start, slot_rows)
    lanes:          the non-finite check (flags per world); velocities to body_qd_out (last
                    step)

Measured (box pile, 256 worlds settled, one thread, stage probe, us per world-step,
bench/RESULTS.md "Narrow phase and contact rows in lanes"): one world per thread 16.1; lanes
with the scalar narrow phase and the pack 11.75 (narrow phase 5.73, pack and warm start 2.57,
sweeps 1.98); now 8.7-8.9 (narrow phase 4.86: box-box scalar routines 1.94, slot rows 1.96,
gathers 0.6; warm start 0.2; sweeps 2.25); now 7.3-7.6 (narrow phase 4.2-4.4, sweeps 1.3-1.4:
bench/RESULTS.md "Maximal lane kernel: sweep calls, contact slot layout, inert rows"). With the
body stages in lanes, the whole step 6.75-6.93 -> 6.08-6.13 (main's box-box narrow phase of
8c19e2d in both), and at optimization level 3 5.56 -> 5.41 on average (body stages 1.03-1.11 ->
0.55; bench/RESULTS.md "Maximal lane kernel: the body stages in lanes"). With the AABBs and the
broad phase in lanes, those three stages 0.59 / 0.60 -> 0.15 / 0.17 and the whole step 5.35 /
5.66 -> 4.94 / 4.98 (two rounds against fa4bb14; mixed pile 0.54 -> 0.15, box stack 0.77 -> 0.20).
integrate_velocity_lanes runs velocity_update's two halves in two loops over the bodies: in one
loop LLVM left the Jacobian inverse and the Newton step scalar (1104 vmulss against 138
vmulps; at O3 the residual's cross product feeding the Newton step did too: it is computed in
the first loop); apart, all packed. Warp's mat33 product fuses its multiply-adds (fmaf), which
Warp's language cannot say: lanes.fused_dot3 is native code on explicit vectors (a per-lane
loop over Warp's own 1x3 by 3x1 product stayed scalar, body_frame 1936 vmulss; a scalar fmaf
loop was packed at O2 but not at O3).
slot_rows runs its three rows in a run-time loop: unrolled, the rows made one basic block too
large for LLVM's vectorizer, which left the whole function scalar (1482 scalar multiplies
against 248 vector ones with the loop). The sweeps' row update likewise runs in a run-time
loop, so it has one call site and is inlined: out of line it took SlotLanes by value, a
2,184-byte copy before every row (sweeps 2.0 -> 1.35 us per world-step). The vectorizer is
fragile here: check `objdump -d` of the module's .o (vmulss against vmulps) after a change.

The public State and the scalar Scratch keep their (W, ...) layout: the lane arrays are the
narrow phase's and the solve's working copies. The solver switches from the scalar kernel to
this one between two calls, once (Solver._entering_lanes sets Scratch.rows_in_slots); the
scalar rows of the last step's contacts are rebuilt from the slots on demand (rows_from_slots,
for Solver.contact_forces).
"""

# ruff: noqa: SIM102  (wp.static(...) is resolved at compile time, the stop test at run time: they stay nested)
import functools
from typing import Any

import warp as wp

from .arrays import ControlArrays, ModelArrays, Scratch
from .broad_phase import aabb_overlap, plane_frame_in, plane_pair_near_in, push_pair, shape_aabbs, shape_pose
from .constants import (FLAG_CONTACT_OVERFLOW, FLAG_NONFINITE, KEY_SLOTS, SHAPE_BOX, SHAPE_CAPSULE, SHAPE_PLANE,
                        SHAPE_SPHERE, SOLVER_JACOBI)
from .contacts import (active_contacts, add_contact_load, begin_contacts, contact_jacobian, contact_row0,
                       contact_target, record_demand, soft_normal)
from .integrate import body_frame, position_update, state_nonfinite, velocity_finish, velocity_prepare
from .lanes import (L, any_, bc, bc3, both, either, eq, fmul, gt, lane, lane3, lane33, lane_bits, lane_v3, lane_x, lanex, le, lt,
                    max_, not_, on_, pick, pick3, pick33, qmat, recip, row43, rt, smul3, with_lane, with_v3, xident, xpos,
                    xrot)
from .math import perp_basis
from .convex import manifold_kept
from .narrow_phase import (box_edge_point, box_face_pick, box_sat, box_sat_normal, make_pair_routine, plane_box_feature,
                           plane_capsule_feature, plane_frame, plane_sphere_feature)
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
    sweeps and pack of the box pile 1.3 + 2.9 us per world-step with the struct).

    Only what a contact row needs is stored (the fields of rows.Row that write_contact makes
    constant are not): lo = 0 and hi = 1e30 on the normal row, +-mu lambda_n on the friction
    rows, target_relax = 0; the normal row's imp_scale, target and floor_k and the friction
    coefficient once per slot (the friction rows' are 0 and mu, the normal row's mu 0). Per row
    8 lane3 + 2 lane instead of 8 lane3 + 9 lane: 3 x 104 + 16 B per slot and world instead of
    3 x 132. (ja_lin = -jb_lin, contact_jacobian's -d and d, is stored all the same: negating
    jb_lin in the sweep made LLVM's vectorizer leave the sweep scalar, 272 vmulss.)"""

    ja_lin: wp.array2d(dtype=lane3)  # (G, 3 NS) the fields of rows.Row, per lane
    ja_ang: wp.array2d(dtype=lane3)
    jb_lin: wp.array2d(dtype=lane3)
    jb_ang: wp.array2d(dtype=lane3)
    ma_lin: wp.array2d(dtype=lane3)
    ma_ang: wp.array2d(dtype=lane3)
    mb_lin: wp.array2d(dtype=lane3)
    mb_ang: wp.array2d(dtype=lane3)
    inv_k: wp.array2d(dtype=lane)
    lam: wp.array2d(dtype=lane)  # (G, 3 NS) accumulated impulses [N s]
    imp_scale: wp.array2d(dtype=lane)  # (G, NS + 1) the normal row's; column NS: 0, the friction rows'
    target: wp.array2d(dtype=lane)  # (G, NS + 1) the normal row's [m/s]; column NS: 0
    floor_k: wp.array2d(dtype=lane)  # (G, NS + 1) the normal row's; column NS: 0
    mu: wp.array2d(dtype=lane)  # (G, NS) the friction rows' coefficient (the normal row's: 0)
    held: wp.array2d(dtype=int)  # (G, NS) bit i: lane i's world has a contact in the slot this step
    held_prev: wp.array2d(dtype=int)  # (G, NS) the same at the end of the previous step (the warm start's match)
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
    slot_pair: wp.array(dtype=int)  # (NS,) the slot's pair and feature
    slot_feature: wp.array(dtype=int)
    com: wp.array2d(dtype=lane3)  # (G, B) step-start world COM [m], world inverse inertia, inverse mass
    inv_inertia: wp.array2d(dtype=lane33)
    inv_mass: wp.array2d(dtype=lane)
    # The bodies in lanes (load_group, once per launch; padding lanes: a static body at the
    # origin, identity pose, zero inertias and velocities): pose (the step-start pose until the
    # position update), body-frame COM [m], inverse inertia and inertia, gravity (G,) [m/s^2],
    # applied force [N] and torque [N m].
    x: wp.array2d(dtype=lanex)
    body_com: wp.array2d(dtype=lane3)
    body_inv_inertia: wp.array2d(dtype=lane33)
    body_inertia: wp.array2d(dtype=lane33)
    gravity: wp.array(dtype=lane3)
    f_lin: wp.array2d(dtype=lane3)
    f_ang: wp.array2d(dtype=lane3)
    w_body: wp.array2d(dtype=lane3)  # (G, B) integrate_velocity_lanes' intermediates (see there)
    jac_inv: wp.array2d(dtype=lane33)
    gyro_residual: wp.array2d(dtype=lane3)
    slot_point: wp.array2d(dtype=lane3)  # (G, NS) the held lanes' contact point [m], normal, separation [m]
    slot_normal: wp.array2d(dtype=lane3)
    slot_sep: wp.array2d(dtype=lane)
    # The broad phase in lanes (aabbs_lanes; S shapes): each shape's reach about its body's COM
    # [m] (load_shape_reach, once per launch), speculative margin [m] and AABB [m].
    shape_reach: wp.array2d(dtype=lane)  # (G, S)
    shape_margin: wp.array2d(dtype=lane)  # (G, S)
    aabb_lo: wp.array2d(dtype=lane3)  # (G, S)
    aabb_hi: wp.array2d(dtype=lane3)
    pair_near: wp.array2d(dtype=lane)  # (G, P) the pair's broad-phase test in each lane (1: a candidate)


@wp.struct
class SlotCoef:
    """The coefficients rows.row_delta_in reads, for a lane group (a scalar world passes its Row)."""

    inv_k: lane
    imp_scale: lane
    target: lane
    target_relax: lane
    floor_k: lane


@wp.func
def load_group(m: ModelArrays, c: ControlArrays, sl: SlotLanes, body_q_in: wp.array2d(dtype=wp.transform),
               body_qd_in: wp.array2d(dtype=wp.spatial_vector), body_q_out: wp.array2d(dtype=wp.transform),
               body_qd_out: wp.array2d(dtype=wp.spatial_vector), g: int, lanes: int, body_count: int):
    """Once per launch: the group's state copied to the output (every step then works in place,
    as kernels/step.py), and its poses, velocities and the per-world body parameters and
    controls (constant during a call) into lanes. Padding lanes hold a static body at the
    origin (identity pose, inverse mass 0, zero inertias and velocities): finite, and inert in
    velocity_update."""
    grav = lane3()
    for i in range(lanes):
        grav = with_v3(grav, i, m.gravity[g * L + i])
    sl.gravity[g] = grav
    for b in range(body_count):
        x = xident(lane())
        v = lane3()
        w = lane3()
        com = lane3()
        inv_i = lane33()
        inertia = lane33()
        inv_m = lane()
        f_lin = lane3()
        f_ang = lane3()
        for i in range(lanes):
            world = g * L + i
            xi = body_q_in[world, b]
            qd = body_qd_in[world, b]
            body_q_out[world, b] = xi
            body_qd_out[world, b] = qd
            f = c.body_f[world, b]
            y = m.body_inv_inertia[world, b]
            z = m.body_inertia[world, b]
            for k in range(7):
                x[k, i] = xi[k]
            for k in range(3):
                v[k, i] = qd[k]
                w[k, i] = qd[3 + k]
                f_lin[k, i] = f[k]
                f_ang[k, i] = f[3 + k]
                for e in range(3):
                    inv_i[3 * k + e, i] = y[k, e]
                    inertia[3 * k + e, i] = z[k, e]
            com = with_v3(com, i, m.body_com[world, b])
            inv_m[i] = m.body_inv_mass[world, b]
        sl.x[g, b] = x
        sl.v[g, b] = v
        sl.w[g, b] = w
        sl.body_com[g, b] = com
        sl.body_inv_inertia[g, b] = inv_i
        sl.body_inertia[g, b] = inertia
        sl.inv_mass[g, b] = inv_m
        sl.f_lin[g, b] = f_lin
        sl.f_ang[g, b] = f_ang


@wp.func
def load_shape_reach(m: ModelArrays, sl: SlotLanes, g: int, lanes: int):
    """Once per launch: the shapes' reach about their body's COM (per world, constant) into lanes
    (padding lanes: 0)."""
    for k in range(m.shape_type.shape[0]):
        r = lane()
        for i in range(lanes):
            r[i] = m.shape_reach[g * L + i, k]
        sl.shape_reach[g, k] = r


@wp.func
def load_bodies_lanes(sl: SlotLanes, body_qd: wp.array2d(dtype=wp.spatial_vector), g: int, lanes: int,
                      body_count: int, reload_velocity: bool):
    """integrate.load_body for the group's worlds at once (body_frame in lanes): the step-start
    world COM and inverse inertia into the lanes the contact rows read; the step-start
    velocities are the lanes' (the last step's result, what body_qd holds; ``reload_velocity``
    reads them from body_qd: a stage-truncated launch that stores none). Scratch.v / w are not
    written: in this kernel only the AABBs read the step-start velocities, from the lanes
    (aabbs_lanes)."""
    for b in range(body_count):
        com, inv_i = body_frame(sl.x[g, b], sl.body_com[g, b], sl.body_inv_inertia[g, b])
        sl.com[g, b] = com
        sl.inv_inertia[g, b] = inv_i
        v = sl.v[g, b]
        w = sl.w[g, b]
        if reload_velocity:
            for i in range(lanes):
                qd = body_qd[g * L + i, b]
                v = with_v3(v, i, wp.spatial_top(qd))
                w = with_v3(w, i, wp.spatial_bottom(qd))
            sl.v[g, b] = v
            sl.w[g, b] = w


@wp.func
def integrate_velocity_lanes(sl: SlotLanes, g: int, body_count: int, dt: float):
    """integrate.integrate_velocity for the group's worlds at once: velocity_update in lanes, its
    two halves in two loops over the bodies (velocity_prepare's body-frame angular velocity,
    gyroscopic Jacobian inverse and residual through sl.w_body / jac_inv / gyro_residual): in
    one loop LLVM left the inverse and the Newton step scalar (see velocity_prepare)."""
    for b in range(body_count):
        w_body, jac_inv, residual = velocity_prepare(sl.w[g, b], xrot(sl.x[g, b]), sl.body_inertia[g, b], dt)
        sl.w_body[g, b] = w_body
        sl.jac_inv[g, b] = jac_inv
        sl.gyro_residual[g, b] = residual
    gravity = sl.gravity[g]
    for b in range(body_count):
        v, w = velocity_finish(sl.v[g, b], sl.w_body[g, b], sl.jac_inv[g, b], sl.gyro_residual[g, b],
                               xrot(sl.x[g, b]), sl.inv_inertia[g, b], sl.inv_mass[g, b], gravity, sl.f_lin[g, b],
                               sl.f_ang[g, b], dt)
        sl.v[g, b] = v
        sl.w[g, b] = w


@wp.func
def integrate_position_lanes(sl: SlotLanes, body_q_out: wp.array2d(dtype=wp.transform), g: int, lanes: int,
                             body_count: int, dt: float):
    """integrate.integrate_position for the group's worlds at once (position_update in lanes),
    scattered to body_q_out: the output, and what the next step's per-world stages read."""
    for b in range(body_count):
        x = position_update(sl.x[g, b], sl.com[g, b], sl.v[g, b], sl.w[g, b], sl.body_com[g, b], dt)
        sl.x[g, b] = x
        for i in range(lanes):
            body_q_out[g * L + i, b] = lane_x(x, i)


@wp.func
def store_lanes(s: Scratch, sl: SlotLanes, body_qd_out: wp.array2d(dtype=wp.spatial_vector), g: int, lanes: int,
                body_count: int, write_velocity: bool):
    """integrate.store_velocity for the group's worlds at once: the non-finite check in lanes
    (state_nonfinite), flagged per world; the velocities into body_qd_out where
    ``write_velocity`` (the launch's last step: the next step reads the lanes)."""
    for b in range(body_count):
        v = sl.v[g, b]
        w = sl.w[g, b]
        bad = state_nonfinite(v, w, sl.x[g, b])
        if any_(bad):
            for i in range(lanes):
                if bad[i] != 0.0:
                    world = g * L + i
                    s.world_flags[world] = s.world_flags[world] | FLAG_NONFINITE
        if write_velocity:
            for i in range(lanes):
                body_qd_out[g * L + i, b] = wp.spatial_vector(lane_v3(v, i), lane_v3(w, i))


@wp.func
def pack_loads(s: Scratch, sl: SlotLanes, g: int, lanes: int, body_count: int):
    """The group's Jacobi body loads (slot_loads) into lanes; padding lanes hold zeros."""
    for b in range(body_count):
        ld = lane()
        for i in range(lanes):
            ld[i] = float(s.body_load[g * L + i, b])
        sl.load[g, b] = ld


@wp.func
def update_slot_row(sl: SlotLanes, g: int, j: int, k: int, a: int, b: int, use_bias: bool, relaxation: Any,
                    write_v: wp.array2d(dtype=lane3), write_w: wp.array2d(dtype=lane3)):
    """solve.update_constraint's row update for row k of slot j, every lane at once, with the
    contact row's constant fields given (SlotLanes). The lanes not holding the slot have
    inv_k = imp_scale = target = floor_k = mu = 0 and lambda = 0: their update is exactly +0
    whatever their bounds (the normal row's hi 1e30 here, 0 in their Row) and the signs of their
    zero Jacobians (target - J u = +0 - (+-0) = +0)."""
    r = 3 * j + k
    lam = sl.lam[g, r]
    zero = lane()
    lo = zero
    hi = lane(1.0e30)
    if k > 0:
        # Coulomb: the friction bound follows the current normal impulse.
        bound = fmul(sl.mu[g, j], sl.lam[g, 3 * j])
        lo = -bound
        hi = bound
    # The normal row's per-slot coefficients; a friction row reads the all-zero last column.
    # An index, not a select or a branch on k: either left the sweep scalar (LLVM's SLP
    # vectorizer; objdump of the sweep: 272 vmulss against 60 vmulps).
    c = wp.where(k == 0, j, sl.imp_scale.shape[1] - 1)
    coef = SlotCoef()
    coef.inv_k = sl.inv_k[g, r]
    coef.imp_scale = sl.imp_scale[g, c]
    coef.target = sl.target[g, c]
    coef.target_relax = zero
    coef.floor_k = sl.floor_k[g, c]
    jv = jacobian_velocity(a, b, sl.ja_lin[g, r], sl.ja_ang[g, r], sl.jb_lin[g, r], sl.jb_ang[g, r], g, sl.v, sl.w)
    d = row_delta_in(coef, lam, jv, lo, hi, use_bias, relaxation)
    sl.lam[g, r] = lam + d
    apply_impulse(a, b, sl.ma_lin[g, r], sl.ma_ang[g, r], sl.mb_lin[g, r], sl.mb_ang[g, r], d, g, write_v,
                  write_w)


@wp.func
def sweep_slots_sequential(sl: SlotLanes, g: int, body_count: int, use_bias: bool, relaxation: float,
                           rows_per_contact: int):
    for j in range(sl.held.shape[1]):
        if sl.held[g, j] != 0:
            a = sl.slot_body_a[j]
            b = sl.slot_body_b[j]
            for k in range(rows_per_contact):
                update_slot_row(sl, g, j, k, a, b, use_bias, relaxation, sl.v, sl.w)


@wp.func
def sweep_slots_jacobi(sl: SlotLanes, g: int, body_count: int, use_bias: bool, relaxation: float,
                       rows_per_contact: int):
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
            for k in range(rows_per_contact):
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
def store_slot_row(sl: SlotLanes, g: int, t: int, ja_lin: lane3, ja_ang: lane3, jb_lin: lane3, jb_ang: lane3,
                   ma_lin: lane3, ma_ang: lane3, mb_lin: lane3, mb_ang: lane3, inv_k: lane):
    """Row t of the group's slot arrays, as built: the lanes not holding the slot hold the inert
    row, zero because its direction is (slot_rows: J = 0, M^-1 J^T = 0 and inv_k = 0 in a world
    with finite COMs and inertias; the Jacobians' zeros may be -0, which leaves their update
    +0: update_slot_row). The fields write_contact makes constant are not stored
    (SlotLanes); the normal row's per-slot ones, mu and the impulses are stored by
    slot_rows."""
    sl.ja_lin[g, t] = ja_lin
    sl.ja_ang[g, t] = ja_ang
    sl.jb_lin[g, t] = jb_lin
    sl.jb_ang[g, t] = jb_ang
    sl.ma_lin[g, t] = ma_lin
    sl.ma_ang[g, t] = ma_ang
    sl.mb_lin[g, t] = mb_lin
    sl.mb_ang[g, t] = mb_ang
    sl.inv_k[g, t] = inv_k


@wp.func
def append_contacts_lanes(m: ModelArrays, s: Scratch, sl: SlotLanes, g: int, lanes: int, p: int, f: int, point: lane3,
                          n: lane3, sep: lane, near: lane):
    """contacts.write_contact's buffer part for the lanes ``near`` (their worlds' feature is
    within the pair's margin): each lane's world appends the contact (key, point, normal,
    separation; past the capacity it is dropped and flagged, as the scalar routine does), and
    holds the slot of the feature (contacts.slot_record's lists and friction; the geometry goes
    to the slot for every lane at once, slot_rows masks the lanes not holding it). The rows
    follow in slot_rows."""
    j = sl.pair_slot0[p] + f
    sl.slot_point[g, j] = point
    sl.slot_normal[g, j] = n
    sl.slot_sep[g, j] = sep
    key = p * KEY_SLOTS + f
    held = sl.held[g, j]
    for i in range(lanes):
        if near[i] != 0.0:
            world = g * L + i
            k = s.contact_count[world]
            s.contact_count[world] = k + 1
            if k >= s.contact_key.shape[1]:
                s.world_flags[world] = s.world_flags[world] | FLAG_CONTACT_OVERFLOW
            else:
                s.contact_key[world, k] = key
                s.contact_point[world, k] = wp.vec3(point[0, i], point[1, i], point[2, i])
                s.contact_normal[world, k] = wp.vec3(n[0, i], n[1, i], n[2, i])
                s.contact_sep[world, k] = sep[i]
                s.slots.mu[g, j, i] = m.pair_mu[world, p]
                held = held | (1 << i)
                sl.slot_contact[world, j] = k
                sl.world_slot[world, k] = j
    sl.held[g, j] = held


@wp.func
def keep_held(sl: SlotLanes, g: int):
    """Before the group's narrow phase: the slots each lane holds at the end of the last step
    (held_prev), and none held yet this step (the contacts' records set their lanes' bits:
    append_contacts_lanes, contacts.slot_record)."""
    for j in range(sl.held.shape[1]):
        sl.held_prev[g, j] = sl.held[g, j]
        sl.held[g, j] = 0


@wp.func
def slot_rows(m: ModelArrays, s: Scratch, sl: SlotLanes, g: int, lanes: int, dt: float, contact_soft: wp.vec3,
              rows_per_contact: int):
    """contacts.write_contact's rows for every held slot, in lanes, straight into the slot
    arrays, by the scalar routine's own functions (contact_jacobian, contact_target, row_mass,
    soft_normal, perp_basis), from the slot's contacts (recorded in the slot by the narrow
    phase; zeros taken in the lanes not holding it) and the group's step-start body data; the
    lanes not holding the slot get the inert all-zero row. ``rows_per_contact`` is 3, passed at
    run time (see the loop below).

    And the slot's warm-start impulses. A slot is one contact key (pair and feature), so the
    scalar warm start's match (contacts.previous_impulses: last step's contact with the same
    key) is the slot's own impulses in the lanes that held it at the end of the last step
    (held_prev) and hold it now; the other lanes start from +0, as do the worlds whose
    Scratch.prev_count is 0 (no contact last step, or reset since: Solver.reset, the
    environments' resets). The slots keep the final impulses of their step (the sweeps leave an
    inert row's +0 as it is). Searching each lane's previous contacts instead took 0.2 us per
    world-step of the box pile (36 contacts a world)."""
    alive = int(0)
    for i in range(lanes):
        if s.prev_count[g * L + i] != 0:
            alive = alive | (1 << i)
    for j in range(sl.held.shape[1]):
        h = sl.held[g, j]
        if h != 0:
            p = sl.slot_pair[j]
            sa = m.pair_a[p]
            sb = m.pair_b[p]
            a = m.shape_body[sa]
            b = m.shape_body[sb]
            on = lane()
            keep = lane()
            warm = h & sl.held_prev[g, j] & alive
            for i in range(L):
                on[i] = float((h >> i) & 1)
                keep[i] = float((warm >> i) & 1)
            z = lane()
            z3 = lane3()
            point = pick3(on, sl.slot_point[g, j], z3)
            n = pick3(on, sl.slot_normal[g, j], z3)
            sep = pick(on, sl.slot_sep[g, j], z)
            sl.mu[g, j] = pick(on, sl.mu[g, j], z)
            for r in range(3):
                sl.lam[g, 3 * j + r] = pick(keep, sl.lam[g, 3 * j + r], z)
            com_a = lane3()
            com_b = lane3()
            ima = lane()
            imb = lane()
            iia = lane33()
            iib = lane33()
            if a >= 0:
                com_a = sl.com[g, a]
                ima = sl.inv_mass[g, a]
                iia = sl.inv_inertia[g, a]
            if b >= 0:
                com_b = sl.com[g, b]
                imb = sl.inv_mass[g, b]
                iib = sl.inv_inertia[g, b]
            gap = sep - bc(m.shape_inflate[sa] + m.shape_inflate[sb], sep)
            e_ab = wp.max(m.shape_restitution[sa], m.shape_restitution[sb])
            ra = point - com_a
            rb = point - com_b
            t1, t2 = perp_basis(n)
            # The three rows (normal, two friction) in a run-time loop: one basic block per row.
            # Unrolled, the three rows' math made one block too large for the compiler's
            # vectorizer, which left it scalar (measured: 1482 scalar against 176 vector
            # multiplies in slot_rows; the loop gives vector code).
            imp_n = z
            target_n = z
            floor_n = z
            for r in range(rows_per_contact):
                d = n
                if r == 1:
                    d = t1
                elif r == 2:
                    d = t2
                # The lanes not holding the slot get the inert row: a zero direction makes its
                # Jacobians, M^-1 J^T and inv_k zero (one select per row, not one per stored
                # field: box pile narrow phase 4.33-4.68 -> 4.16-4.21 us per world-step).
                d = pick3(on, d, z3)
                ja_lin, ja_ang, jb_lin, jb_ang = contact_jacobian(ra, rb, d)
                ma_lin, ma_ang, mb_lin, mb_ang, inv_k, imp_scale = row_mass(ja_lin, ja_ang, jb_lin, jb_ang, ima,
                                                                             iia, imb, iib, 0.0)
                if r == 0:
                    vn = jacobian_velocity(a, b, ja_lin, ja_ang, jb_lin, jb_ang, g, sl.v, sl.w)
                    target, soft = contact_target(gap, vn, e_ab, dt, contact_soft)
                    inv_k, imp_scale, floor_k = soft_normal(inv_k, imp_scale, soft, contact_soft)
                    # The normal row's fields the friction rows hold as 0 (SlotLanes), per slot.
                    imp_n = imp_scale
                    target_n = target
                    floor_n = floor_k
                store_slot_row(sl, g, 3 * j + r, ja_lin, ja_ang, jb_lin, jb_ang, ma_lin, ma_ang, mb_lin, mb_ang,
                               inv_k)
            sl.imp_scale[g, j] = pick(on, imp_n, z)
            sl.target[g, j] = pick(on, target_n, z)
            sl.floor_k[g, j] = pick(on, floor_n, z)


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
        scalar routines' functions), appended to the buffers of the lanes within the margin.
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
                # A run-time feature count: one copy of the feature code, not one per unrolled corner.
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
                    if any_(near):
                        append_contacts_lanes(m, s, sl, g, lanes, p, f, point, n, sep, near)
                if nf == 0:
                    # Not a lane routine: the scalar one for each candidate lane's world.
                    for i in range(lanes):
                        if ((bits >> i) & 1) != 0:
                            wp.static(routine)(m, s, body_q, g * L + i, p, dt, contact_soft)

    return wp.func(plane_pairs_lanes, name="plane_pairs_lanes_" + "_".join(f"{a}{b}" for a, b in contact_types),
                   module="unique")


@wp.func
def box_box_lanes(m: ModelArrays, s: Scratch, sl: SlotLanes, body_q: wp.array2d(dtype=wp.transform), g: int,
                  lanes: int, p: int, bits: int):
    """narrow_phase.collide_box_box for the lanes ``bits`` of box-box pair p at once: the same
    functions (box_sat, box_sat_normal, box_face_pick, convex.manifold_kept, box_edge_point) on
    the group's lanes, the per-world choices as masks: each lane's face manifold (box a's face
    or box b's, by its own axis) and edge-edge point are computed where some lane needs them and
    each lane keeps its own; its contacts go to its buffer and the pair's slots in the scalar
    routine's order (features 0..3, then 4). Lanes not listing the pair hold the identity pose
    and are masked off."""
    sa = m.pair_a[p]
    sb = m.pair_b[p]
    cand = lane()
    margin = lane()
    xa = xident(margin)
    xb = xident(margin)
    for i in range(lanes):
        if ((bits >> i) & 1) != 0:
            world = g * L + i
            cand[i] = 1.0
            margin[i] = s.shape_margin[world, sa] + s.shape_margin[world, sb]
            x = shape_pose(m, body_q, world, sa)
            y = shape_pose(m, body_q, world, sb)
            for c in range(7):
                xa[c, i] = x[c]
                xb[c, i] = y[c]
    ha = m.shape_size[sa]
    hb = m.shape_size[sb]
    ra = qmat(xrot(xa))
    rb = qmat(xrot(xb))
    pa = xpos(xa)
    pb = xpos(xb)
    d = pb - pa
    best, kind, index, ie, je, edge_ln = box_sat(ra, rb, ha, hb, d)
    n = box_sat_normal(ra, rb, kind, index, ie, je, edge_ln, d)
    act = both(cand, not_(gt(-best, margin)))
    if any_(act):
        zero = lane()
        two = lane(2.0)
        face = both(act, lt(kind, two))
        deep_near = zero
        deep_point = lane3()
        deep_sep = zero
        if any_(face):
            isb = eq(kind, lane(1.0))
            nr = pick3(isb, -n, n)
            hal = bc3(ha, zero)
            hbl = bc3(hb, zero)
            pk = box_face_pick(pick33(isb, rb, ra), pick33(isb, ra, rb), pick3(isb, pb, pa), pick3(isb, pa, pb),
                               pick3(isb, hbl, hal), pick3(isb, hal, hbl), index, nr)
            kept, picked = manifold_kept(pk)
            # A run-time bound (a constant range is unrolled): one copy of the contact append.
            for f in range(rt(4)):
                sep = pk.sep[f]
                near = both(face, both(on_(kept[f]), le(sep, margin)))
                if any_(near):
                    append_contacts_lanes(m, s, sl, g, lanes, p, f, row43(pk.q, f) - smul3(sep * 0.5, nr), n, sep,
                                          near)
            deep_near = both(face, both(lt(pk.deep_sep, picked - lane(1.0e-4)), le(pk.deep_sep, margin)))
            deep_point = pk.deep_q - smul3(pk.deep_sep * 0.5, nr)
            deep_sep = pk.deep_sep
        edge = both(act, eq(kind, two))
        if any_(edge):
            deep_point = pick3(edge, box_edge_point(ra, rb, pa, pb, ha, hb, ie, je, n), deep_point)
            deep_sep = pick(edge, -best, deep_sep)
            deep_near = either(deep_near, edge)
        # Feature 4: the face manifold's deepest point, or the edge-edge point.
        if any_(deep_near):
            append_contacts_lanes(m, s, sl, g, lanes, p, 4, deep_point, n, deep_sep, deep_near)


@functools.cache
def make_bounded_pairs_lanes(contact_types: tuple):
    """bounded_pairs_lanes for a scene's pair types (box-box in lanes, the scalar routines of
    the other bounded pairs)."""
    has_box_box = (SHAPE_BOX, SHAPE_BOX) in contact_types
    routine = make_pair_routine(contact_types, frozenset(t for t in contact_types
                                                         if t[0] != SHAPE_PLANE and t != (SHAPE_BOX, SHAPE_BOX)))

    def bounded_pairs_lanes(m: ModelArrays, s: Scratch, sl: SlotLanes, body_q: wp.array2d(dtype=wp.transform),
                            g: int, lanes: int, dt: float, contact_soft: wp.vec3):
        """The narrow phase of the bounded pairs (all-pairs broad phase) for the whole group, in
        the scalar narrow phase's order (m.bounded_pairs' order, the broad phase's list): a
        box-box pair in lanes (box_box_lanes), any other pair through its scalar routine for
        each lane listing it (sl.pair_lanes), so every world's contact buffer keeps its order."""
        for e in range(m.bounded_pairs.shape[0]):
            p = m.bounded_pairs[e]
            bits = sl.pair_lanes[g, p]
            if bits != 0:
                sl.pair_lanes[g, p] = 0
                lane_pair = False
                if wp.static(has_box_box):
                    if m.shape_type[m.pair_a[p]] == SHAPE_BOX and m.shape_type[m.pair_b[p]] == SHAPE_BOX:
                        lane_pair = True
                        box_box_lanes(m, s, sl, body_q, g, lanes, p, bits)
                if not lane_pair:
                    for i in range(lanes):
                        if ((bits >> i) & 1) != 0:
                            wp.static(routine)(m, s, body_q, g * L + i, p, dt, contact_soft)

    return wp.func(bounded_pairs_lanes, name="bounded_pairs_lanes_" + "_".join(f"{a}{b}" for a, b in contact_types),
                   module="unique")


@wp.func
def aabbs_lanes(m: ModelArrays, s: Scratch, sl: SlotLanes, g: int, lanes: int, margin: float, dt: float):
    """compute_aabbs for the group's worlds at once (broad_phase.shape_aabbs in lanes, from the
    step-start poses and velocities in lanes) into sl.shape_margin / aabb_lo / aabb_hi; the
    margins also to Scratch.shape_margin, which the per-world narrow phase reads."""
    shape_aabbs(m, sl.x, sl.inv_mass, sl.v, sl.w, sl.shape_reach, sl.gravity, sl.shape_margin, sl.aabb_lo,
                sl.aabb_hi, g, margin, dt)
    for k in range(m.shape_type.shape[0]):
        e = sl.shape_margin[g, k]
        for i in range(lanes):
            s.shape_margin[g * L + i, k] = e[i]


@wp.func
def push_pair_lanes(s: Scratch, g: int, lanes: int, bits: int, p: int):
    """push_pair of pair ``p`` for each lane of ``bits``; returns the bits of the lanes whose list
    had room (the others overflow)."""
    stored = int(0)
    for i in range(lanes):
        if ((bits >> i) & 1) != 0:
            world = g * L + i
            if s.broad_count[world] < s.broad_pairs.shape[1]:
                stored = stored | (1 << i)
            push_pair(s, world, p)
    return stored


@wp.func
def broad_planes_lanes(m: ModelArrays, s: Scratch, sl: SlotLanes, g: int, lanes: int):
    """broad_planes for the group's worlds at once (broad_phase.plane_pair_near_in in lanes): the
    near plane pairs to each world's broad-phase list in m.plane_pairs order, the stored ones as
    lane bits of sl.pair_lanes (the lane narrow phase's candidates) and their count per world
    (sl.world_planes: where the world's other pairs start)."""
    plane = int(-1)
    n = lane3()
    origin = lane3()
    for e in range(m.plane_pairs.shape[0]):
        p = m.plane_pairs[e]
        # The plane's frame once for the pairs of one plane in a row (every plane pair of the box
        # pile's: the stage 0.072 -> 0.058 us per world-step).
        if m.pair_a[p] != plane:
            plane = m.pair_a[p]
            n, origin = plane_frame_in(m, sl.x, g, plane, lane())
        # Through memory: taken straight into lane_bits, the test was left partly scalar by LLVM's
        # SLP vectorizer (objdump of this function: 308 scalar multiplies against 152 packed;
        # stored first, 0 against 282).
        sl.pair_near[g, p] = plane_pair_near_in(m, n, origin, sl.shape_margin, sl.aabb_lo, sl.aabb_hi, g, p)
        bits = lane_bits(sl.pair_near[g, p], lanes)
        if bits != 0:
            sl.pair_lanes[g, p] = sl.pair_lanes[g, p] | push_pair_lanes(s, g, lanes, bits, p)
    for i in range(lanes):
        world = g * L + i
        sl.world_planes[world] = wp.min(s.broad_count[world], s.broad_pairs.shape[1])


@wp.func
def broad_all_pairs_lanes(m: ModelArrays, s: Scratch, sl: SlotLanes, g: int, lanes: int):
    """broad_all_pairs for the group's worlds at once (broad_phase.aabb_overlap in lanes): the
    overlapping pairs to each world's list in m.bounded_pairs order, the stored ones as lane bits
    of sl.pair_lanes (bounded_pairs_lanes' candidates)."""
    for e in range(m.bounded_pairs.shape[0]):
        p = m.bounded_pairs[e]
        a = m.pair_a[p]
        b = m.pair_b[p]
        # Through memory too: straight into lane_bits, LLVM combined the six compares lane by lane
        # in mask registers (objdump: 70 kshiftrq, 42 kandb; the stage 0.079 -> 0.024-0.032 us
        # per world-step through the store).
        sl.pair_near[g, p] = aabb_overlap(sl.aabb_lo[g, a], sl.aabb_hi[g, a], sl.aabb_lo[g, b], sl.aabb_hi[g, b])
        bits = lane_bits(sl.pair_near[g, p], lanes)
        if bits != 0:
            sl.pair_lanes[g, p] = sl.pair_lanes[g, p] | push_pair_lanes(s, g, lanes, bits, p)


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
    jacobi = solver == SOLVER_JACOBI
    sweep = sweep_slots_jacobi if jacobi else sweep_slots_sequential
    # The plane pairs in lanes when some of the scene's plane pair types have a lane routine.
    plane_pairs_lanes = make_plane_pairs_lanes(contact_types)
    bounded_pairs_lanes = make_bounded_pairs_lanes(contact_types)

    # optimization_level 3 (Warp's CPU default is 2): box pile stage probe, 256 worlds, one thread,
    # two rounds against O2: 5.71 / 5.77 against 6.35 / 6.13 us per world-step (the narrow phase
    # 2.7 against 3.3); its cold build 18.6 s against 17.2 (background, after the first step).
    # LLVM's 512-bit vectors instead (-mprefer-vector-width=512): 7.7-9.1, slower.
    @wp.kernel(enable_backward=False, module="unique", module_options={"optimization_level": 3})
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
        # The group's state to the output and into lanes, with its per-world body parameters
        # and controls (constant during the call): the body stages run in lanes from here on.
        load_group(m, c, sl, body_q_in, body_qd_in, body_q_out, body_qd_out, g, nl, body_count)
        load_shape_reach(m, sl, g, nl)

        for _k in range(step_count):
            # The step-start body data in lanes (the contact rows read it), then the broad phase
            # in lanes: kernels/step.py's stages, in its order, each world's pair list as there.
            if stop >= STAGE_LOAD:
                load_bodies_lanes(sl, body_qd_out, g, nl, body_count, stop < STAGE_STORE)
            if stop >= STAGE_AABBS:
                for i in range(nl):
                    begin_contacts(s, g * L + i)
                aabbs_lanes(m, s, sl, g, nl, margin, dt)
            if wp.static(has_planes):
                if stop >= STAGE_PLANE_PAIRS:
                    broad_planes_lanes(m, s, sl, g, nl)
            if wp.static(has_bounded):
                if stop >= STAGE_BROAD:
                    broad_all_pairs_lanes(m, s, sl, g, nl)
            # The plane pairs in lanes, then each world's other pairs with the scalar routines
            # (write_contact records the contacts only: Scratch.rows_in_slots), each world's
            # slots claimed, and every held slot's rows built in lanes from the step-start
            # velocities.
            if stop >= STAGE_NARROW:
                keep_held(sl, g)
                if wp.static(has_planes):
                    wp.static(plane_pairs_lanes)(m, s, sl, body_q_out, g, nl, dt, contact_soft)
                if wp.static(has_bounded):
                    wp.static(bounded_pairs_lanes)(m, s, sl, body_q_out, g, nl, dt, contact_soft)
            for i in range(nl):
                world = g * L + i
                if world < world_count:
                    if stop >= STAGE_NARROW:
                        record_demand(s, world)
                        sl.world_slot_count[world] = active_contacts(s, world)
            if stop >= STAGE_NARROW:
                slot_rows(m, s, sl, g, nl, dt, contact_soft, 3)
            if stop >= STAGE_INTEGRATE_VELOCITY:
                integrate_velocity_lanes(sl, g, body_count, dt)
            if wp.static(jacobi):
                if stop >= STAGE_WARM_START:
                    for i in range(nl):
                        slot_loads(m, s, sl, g * L + i, body_count)
                    pack_loads(s, sl, g, nl, body_count)

            # The solve, every lane at once.
            if stop >= STAGE_WARM_START:
                warm_start_slots(sl, g, warm_start_factor)
            if stop >= STAGE_SWEEPS:
                for it in range(iterations):
                    sweep(sl, g, body_count, True, relaxation, 3)

            if stop >= STAGE_INTEGRATE_POSITION:
                integrate_position_lanes(sl, body_q_out, g, nl, body_count, dt)
                for it in range(relax_iterations):
                    sweep(sl, g, body_count, False, relaxation, 3)

            for i in range(nl):
                world = g * L + i
                if world < world_count:
                    if stop >= STAGE_KEEP_CONTACTS:
                        # The keys and impulses stay in the slots (slot_rows' warm start; the
                        # readouts get them from rows_from_slots); the count is what a reset
                        # zeroes.
                        s.prev_count[world] = active_contacts(s, world)
            if stop >= STAGE_STORE:
                store_lanes(s, sl, body_qd_out, g, nl, body_count, _k == step_count - 1)

    return step_lanes


@wp.kernel(enable_backward=False)
def slots_from_previous(s: Scratch, sl: SlotLanes):
    """At the switch from the scalar kernel (Solver._entering_lanes), group tid: the slots of each
    lane's last contacts (Scratch.prev_key, written by the scalar kernel's store_contacts) held,
    with their impulses, as the lane kernel leaves them at the end of a step."""
    g = wp.tid()
    world_count = s.prev_count.shape[0]
    for i in range(L):
        world = g * L + i
        if world < world_count:
            n = s.prev_count[world]
            for k in range(n):
                key = s.prev_key[world, k]
                j = sl.pair_slot0[key // KEY_SLOTS] + key % KEY_SLOTS
                sl.held[g, j] = sl.held[g, j] | (1 << i)
                sl.slot_contact[world, j] = k
                sl.world_slot[world, k] = j
                for r in range(3):
                    sl.lam[g, 3 * j + r] = with_lane(sl.lam[g, 3 * j + r], i, s.prev_lam[world, 3 * k + r])
            sl.world_slot_count[world] = n


@wp.kernel(enable_backward=False)
def rows_from_slots(s: Scratch, sl: SlotLanes):
    """The scalar rows (s.rows) and impulses (s.lam) of world tid's contacts, which the lane
    kernel keeps in the slots, for the readouts (Solver.contact_forces, Solver.contacts, on
    demand: Solver._rows_from_slots): the Row write_contact would have stored, field by field,
    and the row's impulse, from the lane of the world."""
    world = wp.tid()
    g = world // L
    i = world % L
    row0 = contact_row0(s)
    for k in range(sl.world_slot_count[world]):
        j = sl.world_slot[world, k]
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
            # The fields SlotLanes does not store: write_contact's constants (lo = target_relax = 0).
            x.imp_scale = 0.0
            x.target = 0.0
            x.target_relax = 0.0
            x.lo = 0.0
            x.hi = 0.0
            x.mu = 0.0
            x.floor_k = 0.0
            x.normal_row = -1
            if r == 0:
                x.imp_scale = sl.imp_scale[g, j][i]
                x.target = sl.target[g, j][i]
                x.hi = 1.0e30
                x.floor_k = sl.floor_k[g, j][i]
            else:
                x.mu = sl.mu[g, j][i]
                x.normal_row = row0 + 3 * k
            s.rows[world, row0 + 3 * k + r] = x
            s.lam[world, row0 + 3 * k + r] = sl.lam[g, t][i]
