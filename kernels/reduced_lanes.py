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

Not in lanes yet (the solver falls back to the scalar kernel and says so): contacts, tendons,
and whatever a model needs beyond joints, limits, friction loss, actuators, damping and
springs (warpphys/reduced.py ``lane_blockers``).
"""

import functools
import os

import warp as wp

from .arrays import ControlArrays, ModelArrays, TreeArrays, TreeScratch
from .constants import FLAG_NONFINITE
from .dynamics import (actuator_forces, copy_mass, factor_mass, implicit_damping, implicit_solve, implicit_stiffness,
                       free_motion, mass_and_bias, passive_forces)
from .joint_space import integrate_joints, prepare_tree_rows, tree_row_count, tree_sweep, tree_warm_start
from .kinematics import forward_kinematics, tree_motion
from .lanes import L, lane, lane3, lane6, lane33, lanex
from .rows import RowLanes

# TreeArrays fields that hold per-world parameters (W, ...): lanes in TreeArraysLanes. The rest
# (topology and shared parameters) are the same arrays in both structs.
TREE_PER_WORLD = ("jnt_stiffness", "dof_armature", "dof_damping", "dof_frictionloss", "act_gain", "act_bias",
                  "ten_stiffness", "ten_damping", "ten_armature", "ten_frictionloss")

# Warp unrolls constant loops up to max_unroll (16) iterations at code generation; every
# per-lane loop of kernels/lanes.py is 16 long, so the default unrolls each of them into the
# C++ source (WARPPHYS_LANE_UNROLL overrides; measured in bench/RESULTS.md).
MAX_UNROLL = int(os.environ.get("WARPPHYS_LANE_UNROLL", "1"))
wp.set_module_options({"max_unroll": MAX_UNROLL})

_LANE_OF = {wp.float32: lane, wp.vec3: lane3, wp.mat33: lane33}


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


@wp.struct
class ControlLanes:
    ctrl: wp.array2d(dtype=lane)  # (G, NU)
    dof_f: wp.array2d(dtype=lane)  # (G, NV)
    body_f: wp.array2d(dtype=lane6)  # (G, B)


@wp.struct
class ScratchLanes:
    """The rows of the lane kernel: limit rows, then friction-loss rows (no contacts yet)."""

    rows: wp.array2d(dtype=RowLanes)  # (G, R)
    lam: wp.array2d(dtype=lane)  # (G, R) accumulated impulses (warm start)
    com: wp.array2d(dtype=lane3)  # (G, B) body COMs of the step [m]
    contact_key: wp.array2d(dtype=int)  # (G, 0): no contact rows
    contact_count: wp.array(dtype=int)  # (G,) zeros


@wp.struct
class StateLanes:
    q: wp.array2d(dtype=lane)  # (G, NQ)
    qd: wp.array2d(dtype=lane)  # (G, NV)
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
                qd: wp.array2d(dtype=float), lam: wp.array2d(dtype=float), bl: BodiesLanes, tl: TreeArraysLanes,
                cl: ControlLanes, sl: StateLanes, sc: ScratchLanes, count: int, group_offset: int):
    """Copy the per-world inputs of a call into lanes (lane group per thread; padding lanes
    repeat world count - 1): state, control, per-world parameters and the warm-start impulses
    (Scratch.lam stays the impulses' home between calls, so reset() and a switch between the
    layouts see one copy)."""
    g = wp.tid() + group_offset
    pack2(lam, sc.lam, g, count)
    pack2(q, sl.q, g, count)
    pack2(qd, sl.qd, g, count)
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
    pack2(t.jnt_stiffness, tl.jnt_stiffness, g, count)
    pack2(t.dof_armature, tl.dof_armature, g, count)
    pack2(t.dof_damping, tl.dof_damping, g, count)
    pack2(t.dof_frictionloss, tl.dof_frictionloss, g, count)
    pack2(t.act_gain, tl.act_gain, g, count)
    pack2(t.act_bias, tl.act_bias, g, count)


@wp.kernel(enable_backward=False)
def unpack_state(sl: StateLanes, sc: ScratchLanes, q: wp.array2d(dtype=float), qd: wp.array2d(dtype=float),
                 body_q: wp.array2d(dtype=wp.transform), body_qd: wp.array2d(dtype=wp.spatial_vector),
                 lam: wp.array2d(dtype=float), count: int, group_offset: int):
    """Copy the real worlds of a lane group back into the (W, ...) state and Scratch.lam."""
    g = wp.tid() + group_offset
    for i in range(L):
        w = g * L + i
        if w < count:
            for k in range(lam.shape[1]):
                lam[w, k] = sc.lam[g, k][i]
            for k in range(q.shape[1]):
                q[w, k] = sl.q[g, k][i]
            for k in range(qd.shape[1]):
                qd[w, k] = sl.qd[g, k][i]
            for b in range(body_q.shape[1]):
                x = sl.body_q[g, b]
                body_q[w, b] = wp.transform(wp.vec3(x[0, i], x[1, i], x[2, i]),
                                            wp.quat(x[3, i], x[4, i], x[5, i], x[6, i]))
                v = sl.body_qd[g, b]
                body_qd[w, b] = wp.spatial_vector(v[0, i], v[1, i], v[2, i], v[3, i], v[4, i], v[5, i])


@functools.cache
def make_reduced_lane_kernel(has_limits: bool = False, has_friction: bool = False, has_actuators: bool = False,
                             actuator_damping_implicit: bool = False, has_damping: bool = False):
    """Lane-group step kernel of a contact-free, tendon-free tree: the stages of
    kernels/reduced_step.py's kernel without contacts and tendons, same functions, same order."""
    has_rows = has_limits or has_friction

    @wp.kernel(enable_backward=False, module="unique", module_options={"max_unroll": MAX_UNROLL})
    def step_lanes(
        bl: BodiesLanes,
        t: TreeArraysLanes,
        c: ControlLanes,
        s: ScratchLanes,
        ts: TreeScratchLanes,
        st: StateLanes,
        world_flags: wp.array(dtype=int),
        dt: float,
        iterations: int,
        relaxation: float,
        warm_start_factor: float,
        stiff_ratio: float,
        step_count: int,
        group_offset: int,
    ):
        g = wp.tid() + group_offset
        body_count = st.body_q.shape[1]
        nv = st.qd.shape[1]
        gravity = bl.gravity[g]
        for _k in range(step_count):
            forward_kinematics(t, ts, st.q, st.body_q, g)
            tree_motion(bl, t, ts, st.qd, st.body_q, st.body_qd, g, gravity, s.com)
            for d in range(nv):
                ts.u[g, d] = st.qd[g, d]
            mass_and_bias(t, ts, g, body_count, nv)
            passive_forces(t, c, ts, st.q, g, nv, dt)
            if wp.static(has_actuators):
                actuator_forces(t, c, ts, st.q, g, dt, wp.static(actuator_damping_implicit), False)
            implicit_stiffness(c, ts, s.com, t, g, body_count, nv, dt, stiff_ratio)
            if wp.static(has_damping):
                copy_mass(ts, t.dof_parent, g, nv)
            factor_mass(t, ts, g, nv)
            free_motion(t, ts, g, nv, dt)
            if wp.static(has_rows):
                prepare_tree_rows(t, s, ts, st.q, st.qd, g, nv, dt, wp.static(has_limits), wp.static(has_friction))
                tree_warm_start(s, ts, g, nv, warm_start_factor)
                for _it in range(iterations):
                    tree_sweep(s, ts, g, nv, relaxation)
            if wp.static(has_damping):
                implicit_damping(ts, g, nv)
                rc = int(0)
                if wp.static(has_rows):
                    rc = tree_row_count(s, g)
                implicit_solve(t, ts, s.lam, st.qd, g, nv, rc)
            total = integrate_joints(t, ts, st.q, st.qd, g, dt)
            for i in range(L):
                if not (total[i] < 1.0e30):
                    w = g * L + i
                    if w < world_flags.shape[0]:
                        world_flags[w] = world_flags[w] | FLAG_NONFINITE
        forward_kinematics(t, ts, st.q, st.body_q, g)
        tree_motion(bl, t, ts, st.qd, st.body_q, st.body_qd, g, gravity, s.com)

    stages = ["pack inputs (W -> lanes)", "forward kinematics", "tree motion", "mass matrix and bias",
              "applied forces" + (" and actuators" if has_actuators else ""), "factor", "free motion"]
    if has_rows:
        stages += ["limit and friction rows", "warm start", "gauss-seidel sweeps"]
    if has_damping:
        stages.append("implicit damping (M + D)")
    stages += ["integrate joints", "forward kinematics (final)", "unpack state (lanes -> W)"]
    step_lanes.stages = tuple(stages)
    step_lanes.pair_routines = ()
    return step_lanes
