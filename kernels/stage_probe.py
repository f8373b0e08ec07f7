"""Stage-truncated twin of the fused maximal step kernel (kernels/step.py), for the per-stage
timing of ``warpphys bench --suite stages``.

``make_probe_kernel(..., same arguments as make_step_kernel)`` compiles the step kernel's stage
list once, each stage guarded by a *runtime* ``stop`` argument: a launch with ``stop = k`` runs
the stages numbered <= k of every step and skips the rest. Timing the launches with stop = each
stage's number in turn gives the cost of each stage as the difference of consecutive prefixes.

Why runtime truncation rather than one compiled kernel per prefix or in-kernel counters: one
compile per scene and sweep (a contact step kernel takes 10-20 s to build on this 2-core CPU, a
kernel per prefix would be ~10 of them), no clock intrinsic is available to a Warp kernel on the
CPU, and the branch is one integer compare per stage per step. With ``stop = STAGE_ALL`` the
probe computes exactly what the production kernel computes (tests/test_bench_suite.py checks
bitwise equality), and the bench reports the probe's full rate next to the production kernel's
so the cost of the guards is measured, not assumed.

A prefix without ``integrate positions`` leaves the poses unchanged, so every step of such a
launch repeats the same work on the same state; the suite therefore times from a state the real
solver has already stepped into (contacts present), and keeps launches short.

The stage numbers follow the step order; the narrow phase includes ``finish_contacts`` (and with
it colored GS's contact coloring, which the production kernel runs inside that call).
"""

# ruff: noqa: SIM102  (wp.static(...) is resolved at compile time, the stop test at run time: they stay nested)
import functools

import warp as wp

from .arrays import ControlArrays, ModelArrays, Scratch
from .broad_phase import broad_all_pairs, broad_planes, broad_sap, compute_aabbs
from .constants import (
    BROAD_SAP,
    JOINT_BASE_ROWS,
    JOINT_HINGE,
    JOINT_SLIDE,
    SCALAR_JOINTS,
    SOLVER_COLORED_GS,
    SOLVER_JACOBI,
)
from .contacts import begin_contacts, finish_contacts, store_contacts
from .integrate import integrate_position, integrate_velocity, load_body, store_velocity
from .joint_rows import apply_joint_force, prepare_joint
from .narrow_phase import PAIR_FUNCS
from .solve import sweep_jacobi, sweep_sequential, warm_start

STAGE_LOAD = wp.constant(1)
STAGE_JOINT_ROWS = wp.constant(2)
STAGE_AABBS = wp.constant(3)
STAGE_PLANE_PAIRS = wp.constant(4)
STAGE_BROAD = wp.constant(5)
STAGE_NARROW = wp.constant(6)
STAGE_INTEGRATE_VELOCITY = wp.constant(7)
STAGE_JOINT_FORCES = wp.constant(8)
STAGE_WARM_START = wp.constant(9)
STAGE_SWEEPS = wp.constant(10)
STAGE_INTEGRATE_POSITION = wp.constant(11)
STAGE_KEEP_CONTACTS = wp.constant(12)
STAGE_STORE = wp.constant(13)
STAGE_ALL = wp.constant(13)

# The five groups (broad phase, narrow phase, row preparation, sweeps, integration) and
# the stages in each; "load" (copying poses in and the per-step body set-up) goes with the rows.
STAGE_GROUP = {
    STAGE_LOAD: "row preparation", STAGE_JOINT_ROWS: "row preparation", STAGE_AABBS: "broad phase",
    STAGE_PLANE_PAIRS: "broad phase", STAGE_BROAD: "broad phase", STAGE_NARROW: "narrow phase",
    STAGE_INTEGRATE_VELOCITY: "integration", STAGE_JOINT_FORCES: "integration", STAGE_WARM_START: "sweeps",
    STAGE_SWEEPS: "sweeps", STAGE_INTEGRATE_POSITION: "integration", STAGE_KEEP_CONTACTS: "integration",
    STAGE_STORE: "integration",
}


@functools.cache
def make_probe_kernel(joint_types: tuple, has_limit: bool, has_drive: bool, solver: int,
                      contact_types: tuple = (), broad_phase: int = 0, has_planes: bool = False,
                      has_bounded: bool = False):
    """The step kernel of ``make_step_kernel`` with the same specialization arguments, plus a
    trailing runtime ``stop`` argument (STAGE_* int). Its ``stages`` attribute lists the
    (number, name) of the stages this specialization contains, in order."""
    contact_funcs = [PAIR_FUNCS[t] for t in contact_types]
    has_contacts = len(contact_funcs) > 0
    colored = solver == SOLVER_COLORED_GS
    use_sap = broad_phase == BROAD_SAP
    row_types = tuple(t for t in joint_types if JOINT_BASE_ROWS[t] > 0)
    scalar_types = tuple(t for t in joint_types if t in SCALAR_JOINTS)
    has_scalar = len(scalar_types) > 0

    sweep = sweep_jacobi if solver == SOLVER_JACOBI else sweep_sequential

    @wp.kernel(enable_backward=False, module="unique")
    def probe(
        m: ModelArrays,
        c: ControlArrays,
        s: Scratch,
        body_q_in: wp.array2d(dtype=wp.transform),
        body_qd_in: wp.array2d(dtype=wp.spatial_vector),
        body_q_out: wp.array2d(dtype=wp.transform),
        body_qd_out: wp.array2d(dtype=wp.spatial_vector),
        dt: float,
        iterations: int,
        relax_iterations: int,
        relaxation: float,
        warm_start_factor: float,
        soft: wp.vec3,
        contact_soft: wp.vec3,
        margin: float,
        sap_axis: int,
        step_count: int,
        world_offset: int,
        stop: int,
    ):
        world = wp.tid() + world_offset
        bias_rate = soft[0]
        body_count = body_q_in.shape[1]
        joint_count = m.joint_type.shape[0]

        for b in range(body_count):
            body_q_out[world, b] = body_q_in[world, b]
            body_qd_out[world, b] = body_qd_in[world, b]

        for _k in range(step_count):
            if stop >= STAGE_LOAD:
                for b in range(body_count):
                    load_body(m, s, body_q_out, body_qd_out, world, b)

            if stop >= STAGE_JOINT_ROWS:
                for j in range(joint_count):
                    jt = m.joint_type[j]
                    for t in range(wp.static(len(row_types))):
                        if jt == wp.static(row_types[t]):
                            prepare_joint(m, s, body_q_out, c.joint_target_q, c.joint_target_qd, world, j,
                                          jt, dt, bias_rate, wp.static(has_limit or has_drive))

            if wp.static(has_contacts):
                if stop >= STAGE_AABBS:
                    begin_contacts(s, world)
                    compute_aabbs(m, s, body_q_out, world, margin, dt)
                if wp.static(has_planes):
                    if stop >= STAGE_PLANE_PAIRS:
                        broad_planes(m, s, body_q_out, world)
                if wp.static(has_bounded):
                    if stop >= STAGE_BROAD:
                        if wp.static(use_sap):
                            broad_sap(m, s, world, sap_axis)
                        else:
                            broad_all_pairs(m, s, world)
                if stop >= STAGE_NARROW:
                    for i in range(wp.min(s.broad_count[world], s.broad_pairs.shape[1])):
                        p = s.broad_pairs[world, i]
                        sa = m.pair_a[p]
                        sb = m.pair_b[p]
                        kind = m.pair_kind[p]
                        pair_margin = s.shape_margin[world, sa] + s.shape_margin[world, sb]
                        for t in range(wp.static(len(contact_funcs))):
                            if kind == t:
                                wp.static(contact_funcs[t])(m, s, body_q_out, world, p, sa, sb, pair_margin,
                                                           dt, contact_soft)
                    finish_contacts(m, s, world, body_count, wp.static(colored))

            if stop >= STAGE_INTEGRATE_VELOCITY:
                for b in range(body_count):
                    integrate_velocity(m, c, s, body_q_out, world, b, dt)

            if wp.static(has_scalar):
                if stop >= STAGE_JOINT_FORCES:
                    for j in range(joint_count):
                        tau = c.joint_f[world, j]
                        jt = m.joint_type[j]
                        if tau != 0.0 and (jt == JOINT_HINGE or jt == JOINT_SLIDE):
                            apply_joint_force(m, s, body_q_out, world, j, tau * dt)

            if wp.static(len(row_types) > 0 or has_contacts):
                if stop >= STAGE_WARM_START:
                    warm_start(m, s, world, warm_start_factor)
                if stop >= STAGE_SWEEPS:
                    for it in range(iterations):
                        sweep(m, s, world, body_count, True, relaxation, soft, wp.static(colored))

            if stop >= STAGE_INTEGRATE_POSITION:
                for b in range(body_count):
                    integrate_position(m, s, body_q_out, body_q_out, world, b, dt)

                if wp.static(len(row_types) > 0 or has_contacts):
                    for it in range(relax_iterations):
                        sweep(m, s, world, body_count, False, relaxation, soft, wp.static(colored))

            if wp.static(has_contacts):
                if stop >= STAGE_KEEP_CONTACTS:
                    store_contacts(s, world)

            if stop >= STAGE_STORE:
                for b in range(body_count):
                    store_velocity(s, body_q_out, body_qd_out, world, b)

    stages = [(STAGE_LOAD, "load bodies")]
    if row_types:
        stages.append((STAGE_JOINT_ROWS, "joint rows"))
    if has_contacts:
        stages.append((STAGE_AABBS, "aabbs"))
        if has_planes:
            stages.append((STAGE_PLANE_PAIRS, "plane pairs"))
        if has_bounded:
            stages.append((STAGE_BROAD, "sweep and prune" if use_sap else "all pairs"))
        stages.append((STAGE_NARROW, "narrow phase + contact coloring" if colored else "narrow phase"))
    stages.append((STAGE_INTEGRATE_VELOCITY, "integrate velocities"))
    if has_scalar:
        stages.append((STAGE_JOINT_FORCES, "joint forces"))
    if row_types or has_contacts:
        stages += [(STAGE_WARM_START, "warm start"),
                   (STAGE_SWEEPS, "jacobi sweeps" if solver == SOLVER_JACOBI else "sequential sweeps")]
    stages.append((STAGE_INTEGRATE_POSITION, "integrate positions"))
    if has_contacts:
        stages.append((STAGE_KEEP_CONTACTS, "keep contacts"))
    stages.append((STAGE_STORE, "store"))
    probe.stages = tuple(stages)
    return probe
