"""The reduced-coordinate step in SIMD world lanes (CPU): one Warp thread steps a lane group of
L worlds (kernels/lanes.py), with the same physics functions the one-world-per-thread kernel
(kernels/reduced_step.py) calls.

Storage: the lane kernel works on lane-major copies of the per-world arrays, (G, ...) with
G = ceil(W / L) groups and element type lane / lane3 / lane33 / lanex / lane6 (the L worlds'
values of one quantity contiguous: one 64-byte load on AVX-512). The public State / Model /
Control arrays keep their (W, ...) shapes: every call packs the per-world inputs (state,
control, the per-world model parameters, so randomization between calls is seen) into the lane
copies and unpacks the state after the steps, inside the captured graph, per thread over its
own lane groups. The last group's padding lanes step a copy of the last world and are never
written back: a lane never reads another lane, so padding cannot change a real world.

Per-world quantities become lanes; the model's topology (joint types, the tree, row layout)
is shared by all worlds, so its branches are the same in every lane and stay branches. Where
worlds differ (a limit near in one world and not another, a clamped actuator) the functions
compute the lanes together and mask (kernels/lanes.py ``pick``, ``any_``).

In lanes: joints, limits, friction loss, actuators (joint and fixed-tendon transmissions,
activations: StateLanes.act), damping, springs, fixed tendons (lengths, springs, dampers,
armature, limit and friction-loss rows masked per lane; their constant Jacobians set once in
every lane of TreeScratchLanes.ten_jacobian), the inertia-box fluid forces, equality-constraint
rows (eq_active per lane) and the contact slots below. Not in lanes yet (the solver falls back
to the scalar kernel and says so: warpphys/reduced.py ``lane_blockers``): spatial tendons
(per-world paths and wrapping), ball and free joint springs, gravity compensation, site
actuators.

Contact pairs: a plane on the world against spheres, capsules and boxes, and sphere / capsule
pairs, run in lanes (lane_contacts). Every other pair type (box-box, cylinders, ellipsoids, hulls,
capsule-box, heightfields, a plane on a moving body) runs its scalar narrow-phase routine (the
one the scalar kernel calls) for each world of the group in turn (scalar_slots): the world's lane
of the body frames goes to the scalar (W, B) frames, its AABBs are computed, each such pair
passing the broad-phase test runs its routine into the world's scalar contact buffer
(Scratch.rows_in_slots: contacts recorded, no rows), and the contacts go to their slots in that
lane: by feature (the routines write features in ascending order), or for a heightfield pair by
position (its features repeat and come in depth order; the warm start then matches features as
contacts.previous_impulses does: position_slots). So slot order is each world's buffer order and
the sweep visits every world's contacts as one world per thread does (tests/test_lanes.py:
bitwise).
"""

import functools
import os

import warp as wp

from .arrays import ControlArrays, ModelArrays, TreeArrays, TreeScratch
from .arrays import Scratch
from .broad_phase import aabbs_overlap, compute_aabbs, plane_pair_near
from .contacts import active_contacts, begin_contacts
from .constants import (FLAG_CONTACT_OVERFLOW, FLAG_NONFINITE, KEY_SLOTS, RSTAGE_CONTACTS, RSTAGE_DYNAMICS,
                        RSTAGE_INTEGRATE, RSTAGE_ROWS, RSTAGE_SWEEPS, RSTAGE_WARM_START, SHAPE_CAPSULE, SHAPE_PLANE,
                        SHAPE_SPHERE)
from .dynamics import solve_mass3
from .joint_space import blank_row, body_jacobian_add, clear_row, contact_diag, keep_row, map_contact
from .convex import closest_on_segment, vec16
from .lanes import any_, bc, bc3, bcq, both, cross3, dot3, fmul, ge, gt, len3, pick, qmul, qrot, svbottom, svtop, xpoint, xrot
from .math import contact_frame
from .narrow_phase import PAIR_FUNCS, box_corner, capsule_capsule_points, make_pair_routine, plane_point_contact, sphere_pair_contact
from .rows import Row
from .activation import advance_activations
from .dynamics import applied_forces, copy_mass, factor_mass, free_motion, implicit_step, mass_and_bias, tendon_state
from .equality import prepare_equality_rows
from .fluid import fluid_forces
from .joint_space import (integrate_joints, prepare_tendon_rows, prepare_tree_rows, tree_sweep,
                          tree_warm_start)
from .kinematics import forward_kinematics, tree_motion
from .lanes import L, lane, lane3, lane6, lane33, lane_v3, lane_x, laneq, lanex, with_lane, with_v3
from .rows import RowLanes

# TreeArrays fields that hold per-world parameters (W, ...): lanes in TreeArraysLanes. The rest
# (topology and shared parameters) are the same arrays in both structs.
TREE_PER_WORLD = ("jnt_stiffness", "dof_armature", "dof_damping", "dof_frictionloss", "act_gain", "act_bias",
                  "ten_stiffness", "ten_damping", "ten_armature", "ten_frictionloss", "eq_active")

# Warp unrolls constant loops up to max_unroll (16) iterations at code generation; every
# per-lane loop of kernels/lanes.py is 16 long, so the default unrolls each of them into the
# C++ source (WARPPHYS_LANE_UNROLL overrides; measured in bench/RESULTS.md).
MAX_UNROLL = int(os.environ.get("WARPPHYS_LANE_UNROLL", "1"))
wp.set_module_options({"max_unroll": MAX_UNROLL})

# An int per-world flag (eq_active) becomes a lane of 0.0 / 1.0 (kernels/lanes.py on_).
_LANE_OF = {wp.float32: lane, wp.vec3: lane3, wp.mat33: lane33, wp.int32: lane}


def _lane_struct(name: str, base, per_world, doc: str):
    """A Warp struct with ``base``'s fields, the ``per_world`` ones as lane arrays of the same
    rank (their leading W becomes G)."""
    ann = {}
    for key, ty in base.cls.__annotations__.items():
        if key in per_world:
            ann[key] = wp.array(dtype=_LANE_OF[ty.dtype], ndim=ty.ndim)
        else:
            ann[key] = ty
    return wp.struct(type(name, (), {"__annotations__": ann, "__module__": __name__, "__doc__": doc}))


TreeArraysLanes = _lane_struct("TreeArraysLanes", TreeArrays, TREE_PER_WORLD,
                               "TreeArrays with its per-world parameters in lanes (G, ...).")
TreeScratchLanes = _lane_struct("TreeScratchLanes", TreeScratch, tuple(TreeScratch.cls.__annotations__),
                                "TreeScratch in lanes: every array (G, ...).")


@wp.struct
class BodiesLanes:
    """The per-world body parameters of ModelArrays that the tree uses, in lanes (G, B)."""

    body_inv_mass: wp.array2d(dtype=lane)
    body_inertia: wp.array2d(dtype=lane33)
    body_com: wp.array2d(dtype=lane3)
    gravity: wp.array(dtype=lane3)  # (G,)
    pair_mu: wp.array2d(dtype=lane)  # (G, P) Coulomb coefficient of each candidate pair (ModelArrays.pair_mu)
    shape_reach: wp.array2d(dtype=lane)  # (G, S) bounding radius about the body's COM (ModelArrays.shape_reach)


@wp.struct
class ControlLanes:
    ctrl: wp.array2d(dtype=lane)  # (G, NU)
    dof_f: wp.array2d(dtype=lane)  # (G, NV)
    body_f: wp.array2d(dtype=lane6)  # (G, B)


@wp.struct
class ScratchLanes:
    """The rows of the lane kernel: limit rows, friction-loss rows, then three rows for each
    contact slot (a fixed feature of a plane pair: a sphere, a capsule end, a box corner), inert
    in the lanes whose feature is farther than the pair's margin."""

    rows: wp.array2d(dtype=RowLanes)  # (G, R + 3 J)
    lam: wp.array2d(dtype=lane)  # (G, R + 3 J) accumulated impulses (warm start)
    com: wp.array2d(dtype=lane3)  # (G, B) body COMs of the step [m]
    contact_key: wp.array2d(dtype=int)  # (G, J) the slots some lane holds this step, ascending (lanes.contact_slot)
    contact_count: wp.array(dtype=int)  # (G,) how many: the sweeps, warm start and J^T lambda visit only those
    slot_live: wp.array2d(dtype=int)  # (G, J) 1 where some lane held the slot last step (its impulses to clear)
    slot_feat: wp.array2d(dtype=lane)  # (G, J) feature number of a SLOT_BY_POSITION slot's contact (else unread)
    shape_margin: wp.array2d(dtype=lane)  # (G, S) speculative reach of each shape [m]
    slot_point: wp.array2d(dtype=lane3)  # (G, J) contact point of the step [m]
    slot_sep: wp.array2d(dtype=lane)  # (G, J) separation [m] (< 0: penetration)
    slot_on: wp.array2d(dtype=lane)  # (G, J) 1 where the feature is within the pair's margin
    slot_normal: wp.array2d(dtype=lane3)  # (G, J) unit normal from the pair's first shape to its second
    com0: wp.array2d(dtype=lane3)  # (G, B) body COMs at the start of the last step (the rows' arms)


@wp.struct
class SlotTable:
    """Contact slots of the lane kernel, shared by all worlds: slot j is feature slot_feature[j]
    of candidate pair slot_pair[j]; pair_slot0 (P,) is a pair's first slot, -1 for pairs without
    slots. slot_scalar (J,) is 0 where lane_slot_contacts computes the slot (a plane on the
    world and a sphere, capsule or box; two of spheres and capsules), SLOT_BY_FEATURE where the
    slot's pair runs its scalar routine per world (scalar_slots) and slot f holds its feature f,
    SLOT_BY_POSITION for a heightfield pair (its routine's feature numbers repeat and come in
    depth order): slot k holds its k-th contact, the feature in ScratchLanes.slot_feat;
    scalar_pairs lists the scalar pairs in slot order, position_pairs the heightfield ones."""

    slot_pair: wp.array(dtype=int)
    slot_feature: wp.array(dtype=int)
    pair_slot0: wp.array(dtype=int)
    slot_scalar: wp.array(dtype=int)
    scalar_pairs: wp.array(dtype=int)
    position_pairs: wp.array(dtype=int)


SLOT_BY_FEATURE = wp.constant(1)
SLOT_BY_POSITION = wp.constant(2)


@wp.struct
class StateLanes:
    q: wp.array2d(dtype=lane)  # (G, NQ)
    qd: wp.array2d(dtype=lane)  # (G, NV)
    act: wp.array2d(dtype=lane)  # (G, NA) actuator activations (State.act; NA = 0 without)
    body_q: wp.array2d(dtype=lanex)  # (G, B)
    body_qd: wp.array2d(dtype=lane6)  # (G, B)


# ---------------------------------------------------------------- packing (W, ...) <-> (G, ...)

@wp.func
def pack2(src: wp.array2d(dtype=float), dst: wp.array2d(dtype=lane), g: int, count: int):
    for k in range(src.shape[1]):
        v = lane()
        for i in range(L):
            v[i] = src[wp.min(g * L + i, count - 1), k]
        dst[g, k] = v


@wp.func
def pack2(src: wp.array2d(dtype=int), dst: wp.array2d(dtype=lane), g: int, count: int):
    for k in range(src.shape[1]):
        v = lane()
        for i in range(L):
            v[i] = float(src[wp.min(g * L + i, count - 1), k])
        dst[g, k] = v


@wp.func
def pack2(src: wp.array2d(dtype=wp.vec3), dst: wp.array2d(dtype=lane3), g: int, count: int):
    for k in range(src.shape[1]):
        v = lane3()
        for i in range(L):
            x = src[wp.min(g * L + i, count - 1), k]
            for c in range(3):
                v[c, i] = x[c]
        dst[g, k] = v


@wp.func
def pack2(src: wp.array2d(dtype=wp.mat33), dst: wp.array2d(dtype=lane33), g: int, count: int):
    for k in range(src.shape[1]):
        v = lane33()
        for i in range(L):
            x = src[wp.min(g * L + i, count - 1), k]
            for a in range(3):
                for b in range(3):
                    v[3 * a + b, i] = x[a, b]
        dst[g, k] = v


@wp.func
def pack2(src: wp.array2d(dtype=wp.spatial_vector), dst: wp.array2d(dtype=lane6), g: int, count: int):
    for k in range(src.shape[1]):
        v = lane6()
        for i in range(L):
            x = src[wp.min(g * L + i, count - 1), k]
            for c in range(6):
                v[c, i] = x[c]
        dst[g, k] = v


@wp.kernel(enable_backward=False)
def pack_inputs(m: ModelArrays, t: TreeArrays, c: ControlArrays, q: wp.array2d(dtype=float),
                qd: wp.array2d(dtype=float), act: wp.array2d(dtype=float), lam: wp.array2d(dtype=float),
                prev_count: wp.array(dtype=int),
                bl: BodiesLanes, tl: TreeArraysLanes, cl: ControlLanes, sl: StateLanes, sc: ScratchLanes,
                joint_rows: int, count: int, group_offset: int):
    """Copy the per-world inputs of a call into lanes (lane group per thread; padding lanes
    repeat world count - 1): state, control, per-world parameters and the warm-start impulses
    (Scratch.lam stays the joint rows' impulses' home between calls, so reset() and a switch
    between the layouts see one copy; contact slots keep theirs in lanes)."""
    g = wp.tid() + group_offset
    # A world whose Scratch.prev_count is 0 had no contact last step or was reset since (Solver
    # .reset, the batched environments' resets): its contact slots start without impulses, as
    # the scalar warm start (previous_impulses) would.
    for k in range(joint_rows, sc.lam.shape[1]):
        lv = sc.lam[g, k]
        for i in range(L):
            if prev_count[wp.min(g * L + i, count - 1)] == 0:
                lv[i] = 0.0
        sc.lam[g, k] = lv
    for k in range(joint_rows):
        lv = lane()
        for i in range(L):
            lv[i] = lam[wp.min(g * L + i, count - 1), k]
        sc.lam[g, k] = lv
    pack2(q, sl.q, g, count)
    pack2(qd, sl.qd, g, count)
    pack2(act, sl.act, g, count)
    pack2(c.ctrl, cl.ctrl, g, count)
    pack2(c.dof_f, cl.dof_f, g, count)
    pack2(c.body_f, cl.body_f, g, count)
    pack2(m.body_inv_mass, bl.body_inv_mass, g, count)
    pack2(m.body_inertia, bl.body_inertia, g, count)
    pack2(m.body_com, bl.body_com, g, count)
    v = lane3()
    for i in range(L):
        x = m.gravity[wp.min(g * L + i, count - 1)]
        for k in range(3):
            v[k, i] = x[k]
    bl.gravity[g] = v
    pack2(m.pair_mu, bl.pair_mu, g, count)
    pack2(m.shape_reach, bl.shape_reach, g, count)
    pack2(t.jnt_stiffness, tl.jnt_stiffness, g, count)
    pack2(t.dof_armature, tl.dof_armature, g, count)
    pack2(t.dof_damping, tl.dof_damping, g, count)
    pack2(t.dof_frictionloss, tl.dof_frictionloss, g, count)
    pack2(t.act_gain, tl.act_gain, g, count)
    pack2(t.act_bias, tl.act_bias, g, count)
    pack2(t.ten_stiffness, tl.ten_stiffness, g, count)
    pack2(t.ten_damping, tl.ten_damping, g, count)
    pack2(t.ten_armature, tl.ten_armature, g, count)
    pack2(t.ten_frictionloss, tl.ten_frictionloss, g, count)
    pack2(t.eq_active, tl.eq_active, g, count)


@wp.kernel(enable_backward=False)
def unpack_state(sl: StateLanes, sc: ScratchLanes, tsl: TreeScratchLanes, q: wp.array2d(dtype=float),
                 qd: wp.array2d(dtype=float), act: wp.array2d(dtype=float), body_q: wp.array2d(dtype=wp.transform),
                 body_qd: wp.array2d(dtype=wp.spatial_vector), lam: wp.array2d(dtype=float),
                 jac: wp.array3d(dtype=float), ten_length: wp.array2d(dtype=float),
                 ten_velocity: wp.array2d(dtype=float), joint_rows: int, count: int, group_offset: int):
    """Copy the real worlds of a lane group back into the (W, ...) state (activations included),
    Scratch.lam, the joint rows' Jacobians (TreeScratch.jac: what the batched environments'
    constraint-force observations read after a step) and the final tendon lengths and velocities
    (TreeScratch.ten_length / ten_velocity: ReducedSolver.tendons)."""
    g = wp.tid() + group_offset
    for i in range(L):
        w = g * L + i
        if w < count:
            for k in range(joint_rows):
                lam[w, k] = sc.lam[g, k][i]
                for d in range(jac.shape[2]):
                    jac[w, k, d] = tsl.jac[g, k, d][i]
            for k in range(q.shape[1]):
                q[w, k] = sl.q[g, k][i]
            for k in range(qd.shape[1]):
                qd[w, k] = sl.qd[g, k][i]
            for k in range(act.shape[1]):
                act[w, k] = sl.act[g, k][i]
            for k in range(ten_length.shape[1]):
                ten_length[w, k] = tsl.ten_length[g, k][i]
                ten_velocity[w, k] = tsl.ten_velocity[g, k][i]
            for b in range(body_q.shape[1]):
                body_q[w, b] = lane_x(sl.body_q[g, b], i)
                v = sl.body_qd[g, b]
                body_qd[w, b] = wp.spatial_vector(v[0, i], v[1, i], v[2, i], v[3, i], v[4, i], v[5, i])


BIG = wp.constant(1.0e30)


@wp.func
def lane_shape_pose(m: ModelArrays, st: StateLanes, g: int, k: int, like: lane):
    """(position, rotation) of shape k in each lane: broad_phase.shape_pose's body frame times
    shape frame (the shape frame itself on the world)."""
    xs = m.shape_X[k]
    b = m.shape_body[k]
    pos = bc3(wp.transform_get_translation(xs), like)
    rot = bcq(wp.transform_get_rotation(xs), like)
    if b >= 0:
        xbody = st.body_q[g, b]
        pos = xpoint(xbody, wp.transform_get_translation(xs))
        rot = qmul(xrot(xbody), rot)
    return pos, rot


@wp.func
def lane_capsule_ends(m: ModelArrays, pos: lane3, rot: laneq, k: int):
    h = qrot(rot, bc3(wp.vec3(0.0, 0.0, m.shape_size[k][1]), pos[0]))
    return pos - h, pos + h


@wp.func
def lane_bounded_contact(m: ModelArrays, st: StateLanes, g: int, sa: int, sb: int, f: int, like: lane):
    """Feature f of a sphere-sphere, sphere-capsule or capsule-capsule pair in each lane: point,
    normal, separation and whether the feature exists (narrow_phase's routines: the same
    functions). The pair's shapes are ordered by type (a sphere before a capsule)."""
    pa, qa = lane_shape_pose(m, st, g, sa, like)
    pb, qb = lane_shape_pose(m, st, g, sb, like)
    ra = m.shape_size[sa][0]
    rb = m.shape_size[sb][0]
    ta = m.shape_type[sa]
    tb = m.shape_type[sb]
    exists = bc(1.0, like)
    ca = pa
    cb = pb
    if ta == SHAPE_SPHERE and tb == SHAPE_CAPSULE:
        e0, e1 = lane_capsule_ends(m, pb, qb, sb)
        cb = closest_on_segment(pa, e0, e1)
    elif ta == SHAPE_CAPSULE:
        a0, a1 = lane_capsule_ends(m, pa, qa, sa)
        b0, b1 = lane_capsule_ends(m, pb, qb, sb)
        x, y, far, parallel = capsule_capsule_points(a0, a1, b0, b1)
        ca = x
        cb = y
        if f == 1:
            ca = far
            cb = closest_on_segment(far, b0, b1)
            exists = parallel
    point, n, sep = sphere_pair_contact(ca, ra, cb, rb)
    return point, n, sep, exists


@wp.func
def lane_contacts(m: ModelArrays, bl: BodiesLanes, tab: SlotTable, s: ScratchLanes, st: StateLanes, g: int,
                  margin: float, dt: float, gravity: lane3):
    """The lane pairs' broad phase (after forward kinematics): the step-start COMs and each
    shape's speculative reach (broad_phase.compute_aabbs' formula). No pair test: every feature
    of a lane pair within the margin is a contact (lane_slot_contacts), which is what the scalar
    broad and narrow phase find (the bounding sphere never passes a plane a feature does not)."""
    like = gravity[0]
    zero = bc(0.0, like)
    g2 = len3(gravity) * dt * dt
    for b in range(s.com.shape[1]):
        s.com0[g, b] = s.com[g, b]
    for k in range(m.shape_type.shape[0]):
        b = m.shape_body[k]
        e = bc(0.5 * margin + m.shape_inflate[k], like)
        if b >= 0:
            qd = st.body_qd[g, b]
            v = svtop(qd)
            w = svbottom(qd)
            reach = (len3(v) + fmul(len3(w), bl.shape_reach[g, k])) * dt + g2
            e = pick(gt(bl.body_inv_mass[g, b], zero), e + reach, e)
        s.shape_margin[g, k] = e


@wp.func
def lane_pair_far(m: ModelArrays, st: StateLanes, s: ScratchLanes, g: int, p: int, like: lane):
    """Whether lane pair p is beyond its margin in every lane of group g by its bounding spheres
    (m.shape_radius about each shape's origin; the plane's distance for a plane pair), with a
    slack far above float32 rounding (1e-3 of the radii and margins, plus 10 um), so no lane
    whose feature would be within the margin is skipped: what the scalar broad phase's AABB and
    bounding-sphere tests do, in lanes. Measured on dm_control's manipulator (599 slots): its
    capsule pairs' closest points in every lane of every slot each step cost more than the
    scalar kernel's whole step."""
    sa = m.pair_a[p]
    sb = m.pair_b[p]
    reach = s.shape_margin[g, sa] + s.shape_margin[g, sb]
    pb, qb = lane_shape_pose(m, st, g, sb, like)
    gap = like
    radii = m.shape_radius[sb]
    if m.shape_type[sa] == SHAPE_PLANE:
        xa = m.shape_X[sa]
        n = bc3(wp.transform_vector(xa, wp.vec3(0.0, 0.0, 1.0)), like)
        gap = dot3(n, pb - bc3(wp.transform_get_translation(xa), like)) - bc(radii, like)
    else:
        pa, qa = lane_shape_pose(m, st, g, sa, like)
        radii = radii + m.shape_radius[sa]
        gap = len3(pb - pa) - bc(radii, like)
    slack = reach * 1.0e-3 + bc(radii * 1.0e-3 + 1.0e-5, like)
    return not any_(ge(reach + slack, gap))


@wp.func
def lane_slot_contacts(m: ModelArrays, bl: BodiesLanes, tab: SlotTable, s: ScratchLanes, st: StateLanes, g: int,
                       dt: float, gravity: lane3, row0: int):
    """Every slot's point, normal and separation (computed here in lanes, or read where
    scalar_slots filled it), whether it is within the pair's margin, and for the slots some lane
    holds (listed in s.contact_key, ascending: what the sweeps visit) their rows' step-start
    targets (contacts.write_contact's: -gap / dt for the normal row, mu on the tangent rows,
    from which joint_space.map_contact builds the pyramid); the lanes not holding such a slot get
    inert rows and no impulse. A slot no lane holds is not visited after this: its impulses are
    cleared when it stops being held (slot_live), so a contact that returns starts from zero, as
    the scalar warm start's key match does. Measured on dm_control's manipulator (599 slots, at
    most 7 contacts): writing every slot's rows each step made lanes 0.57-0.66x one world per
    thread."""
    like = gravity[0]
    zero = bc(0.0, like)
    held = int(0)
    far = bool(False)
    for j in range(tab.slot_pair.shape[0]):
        p = tab.slot_pair[j]
        f = tab.slot_feature[j]
        sa = m.pair_a[p]
        sb = m.pair_b[p]
        point = bc3(wp.vec3(0.0), like)
        nl = bc3(wp.vec3(0.0, 0.0, 1.0), like)
        sep = zero
        exists = bc(1.0, like)
        on = zero
        if f == 0 and tab.slot_scalar[j] == 0:
            far = lane_pair_far(m, st, s, g, p, like)  # for all the pair's slots (consecutive)
        if tab.slot_scalar[j] != 0:
            # Filled by scalar_slots: lanes without the contact hold zero point and separation,
            # normal +z, on 0 (inert rows). The geometry is read only where some lane holds it.
            on = s.slot_on[g, j]
            if any_(gt(on, zero)):
                point = s.slot_point[g, j]
                nl = s.slot_normal[g, j]
                sep = s.slot_sep[g, j]
        elif m.shape_type[sa] == SHAPE_PLANE and not far:  # far: beyond the margin in every lane, on stays 0
            xa = m.shape_X[sa]  # the plane is on the world: its frame is the shape frame
            n = wp.transform_vector(xa, wp.vec3(0.0, 0.0, 1.0))
            p0 = wp.transform_get_translation(xa)
            pos, rot = lane_shape_pose(m, st, g, sb, like)
            size = m.shape_size[sb]
            q = pos
            r = float(0.0)
            tb = m.shape_type[sb]
            if tb == SHAPE_SPHERE:
                r = size[0]
            elif tb == SHAPE_CAPSULE:
                r = size[0]
                q = pos + qrot(rot, bc3(wp.vec3(0.0, 0.0, size[1]), like)) * (2.0 * float(f) - 1.0)
            else:
                q = qrot(rot, bc3(box_corner(size, f), like)) + pos
            nl = bc3(n, like)
            point, sep = plane_point_contact(nl, bc3(p0, like), q, r)
            on = ge(s.shape_margin[g, sa] + s.shape_margin[g, sb], sep)
        elif m.shape_type[sa] != SHAPE_PLANE and not far:
            point, nl, sep, exists = lane_bounded_contact(m, st, g, sa, sb, f, like)
            on = both(ge(s.shape_margin[g, sa] + s.shape_margin[g, sb], sep), gt(exists, zero))
        i0 = row0 + 3 * j
        if any_(gt(on, zero)):
            if tab.slot_scalar[j] == 0:
                s.slot_point[g, j] = point
                s.slot_normal[g, j] = nl
                s.slot_sep[g, j] = sep
                s.slot_on[g, j] = on
            gap = sep - bc(m.shape_inflate[sa] + m.shape_inflate[sb], like)
            rn = blank_row(like)
            rn.target = -gap / dt
            rn.hi = bc(BIG, like)
            s.rows[g, i0] = rn
            mu = bl.pair_mu[g, p]
            for k in range(1, 3):
                rt = blank_row(like)
                rt.normal_row = i0
                rt.mu = mu
                s.rows[g, i0 + k] = rt
            for k in range(3):
                s.lam[g, i0 + k] = pick(on, s.lam[g, i0 + k], zero)
            s.contact_key[g, held] = j
            held += 1
            s.slot_live[g, j] = 1
        elif s.slot_live[g, j] != 0:
            for k in range(3):
                s.lam[g, i0 + k] = zero
            s.slot_live[g, j] = 0
    s.contact_count[g] = held


@wp.func
def position_slots(s1: Scratch, tab: SlotTable, s: ScratchLanes, g: int, i: int, w: int, n: int, p: int, row0: int):
    """Lane i's slots of heightfield pair p (SLOT_BY_POSITION): the k-th of the pair's contacts in
    world w's buffer (n contacts) into slot k, its feature into slot_feat, and its warm start as
    contacts.previous_impulses finds it: the impulses of the first of last step's contacts of the
    pair (slots held by lane i, in order) with the same feature, else zero."""
    j0 = tab.pair_slot0[p]
    prev_on = vec16()
    prev_feat = vec16()
    l0 = vec16()
    l1 = vec16()
    l2 = vec16()
    up = wp.vec3(0.0, 0.0, 1.0)
    # A slot lane i did not hold is already as cleared (zeros, normal +z, impulses 0: position_slots
    # and lane_slot_contacts keep it so), so only the held ones are read and cleared. Clearing all
    # 16 of every pair in every lane made the quadruped's contacts 1.7x slower in lanes than one
    # world per thread (bench/lanes.py --stages).
    for k in range(16):
        j = j0 + k
        on = s.slot_on[g, j][i]
        prev_on[k] = on
        if on > 0.0:
            i0 = row0 + 3 * j
            prev_feat[k] = s.slot_feat[g, j][i]
            l0[k] = s.lam[g, i0][i]
            l1[k] = s.lam[g, i0 + 1][i]
            l2[k] = s.lam[g, i0 + 2][i]
            s.slot_on[g, j] = with_lane(s.slot_on[g, j], i, 0.0)
            s.slot_point[g, j] = with_v3(s.slot_point[g, j], i, wp.vec3(0.0))
            s.slot_normal[g, j] = with_v3(s.slot_normal[g, j], i, up)
            s.slot_sep[g, j] = with_lane(s.slot_sep[g, j], i, 0.0)
            for r in range(3):
                s.lam[g, i0 + r] = with_lane(s.lam[g, i0 + r], i, 0.0)
    pos = int(0)
    for k in range(n):
        key = s1.contact_key[w, k]
        if key // KEY_SLOTS == p and pos < 16:
            feat = float(key % KEY_SLOTS)
            j = j0 + pos
            i0 = row0 + 3 * j
            s.slot_point[g, j] = with_v3(s.slot_point[g, j], i, s1.contact_point[w, k])
            s.slot_normal[g, j] = with_v3(s.slot_normal[g, j], i, s1.contact_normal[w, k])
            s.slot_sep[g, j] = with_lane(s.slot_sep[g, j], i, s1.contact_sep[w, k])
            s.slot_on[g, j] = with_lane(s.slot_on[g, j], i, 1.0)
            s.slot_feat[g, j] = with_lane(s.slot_feat[g, j], i, feat)
            for kk in range(16):
                if prev_on[kk] > 0.0 and prev_feat[kk] == feat:
                    s.lam[g, i0] = with_lane(s.lam[g, i0], i, l0[kk])
                    s.lam[g, i0 + 1] = with_lane(s.lam[g, i0 + 1], i, l1[kk])
                    s.lam[g, i0 + 2] = with_lane(s.lam[g, i0 + 2], i, l2[kk])
                    break
            pos += 1


@functools.cache
def make_scalar_slots(contact_types: tuple, scalar_types: frozenset):
    """scalar_slots for a scene's pair types (sorted (a, b) ShapeType ints, m.pair_kind's
    index) with the routines of ``scalar_types`` compiled in (narrow_phase.make_pair_routine)."""
    routine = make_pair_routine(contact_types, scalar_types)

    def scalar_slots(m: ModelArrays, tab: SlotTable, s: ScratchLanes, st: StateLanes, s1: Scratch,
                     body_q1: wp.array2d(dtype=wp.transform), g: int, margin: float, dt: float, row0: int):
        """The slots of the pairs without a lane routine (tab.scalar_pairs), for each real world
        of group g in turn: its lane of the body frames and velocities into the scalar (W, B)
        frames and Scratch.v / w, its AABBs (broad_phase.compute_aabbs), each pair passing the
        scalar broad phase's test (plane_pair_near, aabbs_overlap) through its routine into the
        world's contact buffer, and each contact into lane i of slot pair_slot0[pair] + feature.
        Lanes without a contact in a slot hold zeros (normal +z) and on 0."""
        zero = lane()
        up = bc3(wp.vec3(0.0, 0.0, 1.0), zero)
        # Only a slot held last step holds a contact to clear: the others are still as allocated
        # (ReducedSolver._setup_lanes: zeros, normal +z).
        for j in range(tab.slot_pair.shape[0]):
            if tab.slot_scalar[j] == SLOT_BY_FEATURE and s.slot_live[g, j] != 0:
                s.slot_point[g, j] = lane3()
                s.slot_normal[g, j] = up
                s.slot_sep[g, j] = zero
                s.slot_on[g, j] = zero
        world_count = s1.contact_count.shape[0]
        body_count = st.body_q.shape[1]
        # A run-time bound: Warp unrolls a constant range of up to 16, which would copy every
        # routine L times (kernels/step_lanes.py measured 54 s compiles that way).
        nl = wp.min(L, world_count - g * L)
        for i in range(nl):
            w = g * L + i
            for b in range(body_count):
                body_q1[w, b] = lane_x(st.body_q[g, b], i)
                qd = st.body_qd[g, b]
                s1.v[w, b] = lane_v3(svtop(qd), i)
                s1.w[w, b] = lane_v3(svbottom(qd), i)
            begin_contacts(s1, w)
            compute_aabbs(m, s1, body_q1, w, margin, dt)
            for q in range(tab.scalar_pairs.shape[0]):
                p = tab.scalar_pairs[q]
                sa = m.pair_a[p]
                near = bool(False)
                if m.shape_type[sa] == SHAPE_PLANE:
                    near = plane_pair_near(m, s1, body_q1, w, p)
                else:
                    near = aabbs_overlap(s1, w, sa, m.pair_b[p])
                if near:
                    wp.static(routine)(m, s1, body_q1, w, p, dt, wp.vec3(0.0))
            n = active_contacts(s1, w)
            for k in range(n):
                key = s1.contact_key[w, k]
                j = tab.pair_slot0[key // KEY_SLOTS] + key % KEY_SLOTS
                if tab.slot_scalar[j] == SLOT_BY_POSITION:
                    continue  # position_slots below
                s.slot_point[g, j] = with_v3(s.slot_point[g, j], i, s1.contact_point[w, k])
                s.slot_normal[g, j] = with_v3(s.slot_normal[g, j], i, s1.contact_normal[w, k])
                s.slot_sep[g, j] = with_lane(s.slot_sep[g, j], i, s1.contact_sep[w, k])
                s.slot_on[g, j] = with_lane(s.slot_on[g, j], i, 1.0)
            for q in range(tab.position_pairs.shape[0]):
                position_slots(s1, tab, s, g, i, w, n, tab.position_pairs[q], row0)

    return wp.func(scalar_slots, name="scalar_slots_" + routine.key.removeprefix("pair_routine_"), module="unique")


@wp.func
def lane_contact_rows(m: ModelArrays, t: TreeArraysLanes, tab: SlotTable, s: ScratchLanes, ts: TreeScratchLanes,
                      st: StateLanes, g: int, nv: int, dt: float, row0: int):
    """Joint-space rows of every slot some lane of the group touches, along MuJoCo's contact
    frame (math.contact_frame), and their pyramids (joint_space.map_contact, the scalar path's
    function), masked to the lanes within the margin."""
    for c in range(s.contact_count[g]):
        j = s.contact_key[g, c]
        on = s.slot_on[g, j]
        i0 = row0 + 3 * j
        if any_(gt(on, bc(0.0, on))):
            p = tab.slot_pair[j]
            sa = m.pair_a[p]
            sb = m.pair_b[p]
            n = s.slot_normal[g, j]
            t1, t2 = contact_frame(n)
            point = s.slot_point[g, j]
            a = m.shape_body[sa]
            b = m.shape_body[sb]
            for k in range(3):
                d = n
                if k == 1:
                    d = t1
                elif k == 2:
                    d = t2
                i = i0 + k
                clear_row(ts, g, i, nv)
                # contacts.write_contact's Jacobian: -d at body a's side, +d at body b's.
                if a >= 0:
                    body_jacobian_add(t, s, ts, g, i, a, -d, -cross3(point - s.com[g, a], d))
                body_jacobian_add(t, s, ts, g, i, b, d, cross3(point - s.com[g, b], d))
                for dd in range(nv):
                    ts.minv_jt[g, i, dd] = ts.jac[g, i, dd]
            solve_mass3(t, ts, g, i0, nv)
            gap = s.slot_sep[g, j] - bc(m.shape_inflate[sa] + m.shape_inflate[sb], on)
            map_contact(m, t, s, ts, st.qd, g, j, i0, nv, dt, gap, contact_diag(m, a, b), p, gt(on, bc(0.0, on)))
            for k in range(3):
                s.rows[g, i0 + k] = keep_row(on, s.rows[g, i0 + k], blank_row(on))


@functools.cache
def make_reduced_lane_kernel(has_limits: bool = False, has_friction: bool = False, has_actuators: bool = False,
                             actuator_damping_implicit: bool = False, has_damping: bool = False,
                             has_contacts: bool = False, has_tendons: bool = False, has_tendon_rows: bool = False,
                             has_fluid: bool = False, has_act: bool = False, has_equality: bool = False,
                             contact_types: tuple = (), scalar_types: frozenset = frozenset()):
    """Lane-group step kernel of a tree: the stages of kernels/reduced_step.py's kernel, same
    functions, same order, with the lane kernel's contact slots in place of the scalar broad and
    narrow phase (the pair types ``scalar_types`` of the scene's ``contact_types`` through their
    scalar routines per world: scalar_slots), and without spatial tendons, ball / free joint
    springs, gravity compensation and site actuators (warpphys/reduced.py lane_blockers). has_tendons:
    fixed tendons (lengths, springs, dampers, armature, tendon actuators; their constant
    Jacobians in TreeScratchLanes.ten_jacobian),
    has_tendon_rows: their limit and friction-loss rows, has_fluid: the inertia-box fluid forces,
    has_act: actuator activations (StateLanes.act), has_equality: equality-constraint rows
    (kernels/equality.py; eq_active per lane)."""
    has_rows = has_limits or has_friction or has_contacts or has_tendon_rows or has_equality
    has_scalar = bool(scalar_types)
    # Always a Warp function: Warp resolves every wp.static() of the kernel, also in a branch it
    # drops (None made it parse the factory itself); without scalar pairs it is never called.
    scalar_slots = make_scalar_slots(contact_types, frozenset(scalar_types))

    @wp.kernel(enable_backward=False, module="unique", module_options={"max_unroll": MAX_UNROLL})
    def step_lanes(
        m: ModelArrays,
        tab: SlotTable,
        margin: float,
        bl: BodiesLanes,
        t: TreeArraysLanes,
        c: ControlLanes,
        s: ScratchLanes,
        ts: TreeScratchLanes,
        st: StateLanes,
        world_flags: wp.array(dtype=int),
        s1: Scratch,
        body_q1: wp.array2d(dtype=wp.transform),
        dt: float,
        iterations: int,
        relaxation: float,
        warm_start_factor: float,
        stiff_ratio: float,
        step_count: int,
        group_offset: int,
        stop: int,
    ):
        g = wp.tid() + group_offset
        body_count = st.body_q.shape[1]
        nv = st.qd.shape[1]
        gravity = bl.gravity[g]
        row0 = s.rows.shape[1] - 3 * tab.slot_pair.shape[0]
        tendon_row0 = t.limit_jnt.shape[0] + t.friction_dof.shape[0]
        for _k in range(step_count):
            forward_kinematics(t, ts, st.q, st.body_q, g)
            tree_motion(bl, t, ts, st.qd, st.body_q, st.body_qd, g, gravity, s.com, True)
            if wp.static(has_contacts):
                if stop >= RSTAGE_CONTACTS:
                    lane_contacts(m, bl, tab, s, st, g, margin, dt, gravity)
                    if wp.static(has_scalar):
                        wp.static(scalar_slots)(m, tab, s, st, s1, body_q1, g, margin, dt, row0)
                    lane_slot_contacts(m, bl, tab, s, st, g, dt, gravity, row0)
            for d in range(nv):
                ts.u[g, d] = st.qd[g, d]
            if stop >= RSTAGE_DYNAMICS:
                mass_and_bias(t, ts, g, body_count, nv)
                if wp.static(has_tendons):
                    tendon_state(t, ts, st.q, ts.u, g)
                applied_forces(t, c, ts, st.q, s.com, g, body_count, nv, dt, wp.static(has_actuators),
                               wp.static(actuator_damping_implicit), stiff_ratio, wp.static(has_tendons),
                               wp.static(has_act), st.act)
                if wp.static(has_fluid):
                    fluid_forces(m, t, ts, st.body_q, st.body_qd, s.com, g)
                if wp.static(has_damping):
                    copy_mass(ts, t.dof_parent, g, nv)
                factor_mass(t, ts, g, nv)
                free_motion(t, ts, g, nv, dt)
            if wp.static(has_rows):
                if stop >= RSTAGE_ROWS:
                    if wp.static(has_limits or has_friction):
                        prepare_tree_rows(t, s, ts, st.q, st.qd, g, nv, dt, wp.static(has_limits),
                                          wp.static(has_friction))
                    if wp.static(has_tendon_rows):
                        prepare_tendon_rows(t, s, ts, g, nv, dt, tendon_row0)
                    if wp.static(has_equality):
                        prepare_equality_rows(t, s, ts, st.q, st.qd, st.body_q, g, nv, dt,
                                              tendon_row0 + t.tlimit_ten.shape[0] + t.tfriction_ten.shape[0],
                                              gravity)
                    if wp.static(has_contacts):
                        lane_contact_rows(m, t, tab, s, ts, st, g, nv, dt, row0)
                if stop >= RSTAGE_WARM_START:
                    tree_warm_start(s, ts, g, nv, warm_start_factor)
                if stop >= RSTAGE_SWEEPS:
                    for _it in range(iterations):
                        tree_sweep(s, ts, g, nv, relaxation)
            if stop >= RSTAGE_INTEGRATE:
                if wp.static(has_damping):
                    implicit_step(t, ts, s, st.qd, g, nv, dt, wp.static(has_rows), wp.static(has_tendons),
                                  wp.static(actuator_damping_implicit))
                total = integrate_joints(t, ts, st.q, st.qd, g, dt)
                if wp.static(has_act):
                    advance_activations(t, c, st.act, g, dt)
                for i in range(L):
                    if not (total[i] < 1.0e30):
                        w = g * L + i
                        if w < world_flags.shape[0]:
                            world_flags[w] = world_flags[w] | FLAG_NONFINITE
        forward_kinematics(t, ts, st.q, st.body_q, g)
        tree_motion(bl, t, ts, st.qd, st.body_q, st.body_qd, g, gravity, s.com, False)
        if wp.static(has_tendons):
            tendon_state(t, ts, st.q, st.qd, g)

    stages = ["pack inputs (W -> lanes)", "forward kinematics", "tree motion"] + (
        ["contact slots (margins" + (", scalar routines per world" if has_scalar else "") + ", points, separations)"]
        if has_contacts else []) + ["mass matrix and bias"] + (
        ["tendon lengths and velocities"] if has_tendons else []) + [
        "applied forces" + (" and tendons" if has_tendons else "") + (" and actuators" if has_actuators else "")] + (
        ["fluid forces"] if has_fluid else []) + ["factor", "free motion"]
    if has_rows:
        stages += (["limit and friction rows"] if (has_limits or has_friction) else []) + (
            ["tendon limit and friction rows"] if has_tendon_rows else []) + (
            ["equality rows"] if has_equality else []) + (
            ["contact rows in joint space (active slots)"] if has_contacts else []) + ["warm start",
                                                                                       "gauss-seidel sweeps"]
    if has_damping:
        stages.append("implicit damping (M + D)")
    stages += ["integrate joints"] + (["actuator activations"] if has_act else []) + [
        "forward kinematics (final)"] + (["tendon state (final)"] if has_tendons else []) + [
        "unpack state (lanes -> W)"]
    step_lanes.stages = tuple(stages)
    step_lanes.pair_routines = tuple(PAIR_FUNCS[t].key for t in contact_types if t in scalar_types)
    return step_lanes


@wp.kernel(enable_backward=False)
def unpack_contacts(m: ModelArrays, tab: SlotTable, sc: ScratchLanes, s: Scratch, tsl: TreeScratchLanes,
                    jac: wp.array3d(dtype=float), joint_rows: int, count: int, group_offset: int):
    """The contacts of the last step into the scalar buffers, in the order the scalar narrow phase
    writes them (pair, then feature), for Solver.contacts / contact_forces and the run summary:
    key, point, normal, separation, the three rows' bodies, Jacobians and impulses, the count and
    the demand (FLAG_CONTACT_OVERFLOW past the buffer, as the scalar path)."""
    g = wp.tid() + group_offset
    row0 = s.rows.shape[1] - 3 * s.contact_key.shape[1]
    for i in range(L):
        w = g * L + i
        if w < count:
            n = int(0)
            for c in range(sc.contact_count[g]):
                j = sc.contact_key[g, c]
                if sc.slot_on[g, j][i] > 0.0:
                    if n < s.contact_key.shape[1]:
                        p = tab.slot_pair[j]
                        sa = m.pair_a[p]
                        sb = m.pair_b[p]
                        nx = sc.slot_normal[g, j]
                        nrm = wp.vec3(nx[0, i], nx[1, i], nx[2, i])
                        x = sc.slot_point[g, j]
                        point = wp.vec3(x[0, i], x[1, i], x[2, i])
                        f = tab.slot_feature[j]
                        if tab.slot_scalar[j] == SLOT_BY_POSITION:
                            f = int(sc.slot_feat[g, j][i])
                        s.contact_key[w, n] = p * KEY_SLOTS + f
                        s.contact_point[w, n] = point
                        s.contact_normal[w, n] = nrm
                        s.contact_sep[w, n] = sc.slot_sep[g, j][i]
                        t1, t2 = contact_frame(nrm)
                        a = m.shape_body[sa]
                        b = m.shape_body[sb]
                        for k in range(3):
                            d = nrm
                            if k == 1:
                                d = t1
                            elif k == 2:
                                d = t2
                            r = Row()
                            r.body_a = a
                            r.body_b = b
                            r.ja_lin = -d
                            r.ja_ang = -wp.cross(point - x_com(sc, g, i, a), d)
                            r.jb_lin = d
                            r.jb_ang = wp.cross(point - x_com(sc, g, i, b), d)
                            r.normal_row = -1
                            if k > 0:
                                r.normal_row = row0 + 3 * n
                            s.rows[w, row0 + 3 * n + k] = r
                            s.lam[w, row0 + 3 * n + k] = sc.lam[g, joint_rows + 3 * j + k][i]
                            for d in range(jac.shape[2]):
                                jac[w, row0 + 3 * n + k, d] = tsl.jac[g, joint_rows + 3 * j + k, d][i]
                    n += 1
            s.contact_count[w] = n
            s.prev_count[w] = n
            for b in range(s.com.shape[1]):
                x = sc.com0[g, b]
                s.com[w, b] = wp.vec3(x[0, i], x[1, i], x[2, i])
            s.contact_demand[w] = wp.max(s.contact_demand[w], n)
            if n > s.contact_key.shape[1]:
                s.world_flags[w] = s.world_flags[w] | FLAG_CONTACT_OVERFLOW


@wp.func
def x_com(sc: ScratchLanes, g: int, i: int, b: int):
    """World COM of body b in lane i of group g (the origin for the world, b = -1)."""
    c = wp.vec3(0.0)
    if b >= 0:
        x = sc.com0[g, b]
        c = wp.vec3(x[0, i], x[1, i], x[2, i])
    return c


@wp.kernel(enable_backward=False)
def contacts_to_lanes(s: Scratch, tab: SlotTable, sc: ScratchLanes, joint_rows: int, count: int,
                      group_offset: int):
    """At the switch from the scalar kernel: the previous step's contact impulses (Scratch.prev_*,
    what the scalar narrow phase would warm-start from, by key) into the lane slots."""
    g = wp.tid() + group_offset
    for j in range(tab.slot_pair.shape[0]):
        for k in range(3):
            sc.lam[g, joint_rows + 3 * j + k] = lane()
    for i in range(L):
        w = g * L + i
        if w < count:
            for c in range(s.prev_count[w]):
                key = s.prev_key[w, c]
                j0 = tab.pair_slot0[key // KEY_SLOTS]
                if j0 >= 0:
                    j = j0 + key % KEY_SLOTS
                    if tab.slot_scalar[j0] == SLOT_BY_POSITION:
                        # The contact's place among its pair's (the list keeps a pair's contacts together).
                        j = j0 + c - s.pair_prev[w, key // KEY_SLOTS]
                        sc.slot_on[g, j] = with_lane(sc.slot_on[g, j], i, 1.0)
                        sc.slot_feat[g, j] = with_lane(sc.slot_feat[g, j], i, float(key % KEY_SLOTS))
                    for k in range(3):
                        r = joint_rows + 3 * j + k
                        sc.lam[g, r] = with_lane(sc.lam[g, r], i, s.prev_lam[w, 3 * c + k])
                    sc.slot_live[g, j] = 1  # cleared by the first lane step if no lane holds it
