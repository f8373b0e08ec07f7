"""The fused world-per-thread step kernel and its factory.

One thread runs one whole world, ``step_count`` times, through the stage list

    load bodies -> prepare joint blocks and scalar rows (step-start poses and velocities)
    -> broad phase (AABBs, all-pairs or sweep and prune) -> narrow phase (contact rows, warm
    start matched by key) -> integrate velocities -> joint forces -> warm start -> solve (soft
    step) -> integrate positions -> relax (rigid, optional) -> store (keep the contacts, flag
    non-finite worlds)

so a step is one launch, a world never reads another world's memory (its result cannot depend on
its index or on how many worlds run beside it), and a world's bodies and constraints stay in
cache for the whole step. The sweep is chosen at compile time (solve.py): Jacobi (averaged by
``constraint_weight * relaxation``), or a sequential sweep in ``sweep_order`` that is colored
Gauss-Seidel (constraints of one color share no dynamic body, so one after another equals all at
once) or PGS / SOR (blocks root to leaf, then scalar rows).

``make_step_kernel`` compiles only the joint types, limit and drive code, pair routines and broad
phase the scene contains; a scene without contact pairs compiles no collision stage at all.
"""

# ruff: noqa: SIM102  (wp.static(...) is resolved at compile time, the stop test at run time: they stay nested)
import functools

import warp as wp

from .arrays import ControlArrays, ModelArrays, Scratch
from .broad_phase import broad_all_pairs, broad_planes, broad_sap, compute_aabbs
from .constants import (BROAD_SAP, JOINT_BASE_ROWS, JOINT_HINGE, JOINT_SLIDE, SCALAR_JOINTS, SOLVER_COLORED_GS,
                        SOLVER_JACOBI)
from .contacts import begin_contacts, finish_contacts, store_contacts
from .narrow_phase import PAIR_FUNCS, make_narrow_phase
from .integrate import integrate_position, integrate_velocity, load_body, store_velocity
from .joint_rows import apply_joint_force, prepare_joint
from .solve import sweep_jacobi, sweep_sequential, warm_start


# Stages of a step in order, the values of the step kernel's ``stop`` argument.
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


@functools.cache
def make_step_kernel(joint_types: tuple, has_limit: bool, has_drive: bool, solver: int,
                     contact_types: tuple = (), broad_phase: int = 0, has_planes: bool = False,
                     has_bounded: bool = False):
    """Step kernel specialized to the present joint types (a sorted tuple of JOINT_* ints), to
    whether any limit or drive row exists, to the sweep (SOLVER_* int), to the contact pair
    types with a routine (sorted (a, b) ShapeType ints; pair_kind indexes this tuple), to the
    broad phase of the bounded pairs (BROAD_* int) and to whether plane pairs and bounded pairs
    exist."""
    contact_funcs = [PAIR_FUNCS[t] for t in contact_types]
    narrow_phase = make_narrow_phase(contact_types)
    has_contacts = len(contact_funcs) > 0
    colored = solver == SOLVER_COLORED_GS
    use_sap = broad_phase == BROAD_SAP
    row_types = tuple(t for t in joint_types if JOINT_BASE_ROWS[t] > 0)
    scalar_types = tuple(t for t in joint_types if t in SCALAR_JOINTS)
    has_scalar = len(scalar_types) > 0

    sweep = sweep_jacobi if solver == SOLVER_JACOBI else sweep_sequential

    @wp.kernel(enable_backward=False, module="unique")
    def step(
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
        # ``stop``: the last stage (STAGE_*) each step runs; the solver passes STAGE_ALL, the
        # per-stage timing of ``warpphys bench --suite stages`` (kernels/stage_probe.py) smaller
        # values. One integer compare per stage per step, so one kernel serves both.
        world = wp.tid() + world_offset
        bias_rate = soft[0]
        body_count = body_q_in.shape[1]
        joint_count = m.joint_type.shape[0]

        # The world's state is copied to the output once; every step then works in place, so
        # state_in may alias state_out and step_count steps cost one launch.
        for b in range(body_count):
            body_q_out[world, b] = body_q_in[world, b]
            body_qd_out[world, b] = body_qd_in[world, b]

        for _k in range(step_count):
            if stop >= STAGE_LOAD:
                for b in range(body_count):
                    load_body(m, s, body_q_out, body_qd_out, world, b)

            # Blocks and rows are prepared from the step-start poses and velocities.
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
                    wp.static(narrow_phase)(m, s, body_q_out, world, dt, contact_soft, 0)
                    finish_contacts(m, s, world, body_count, wp.static(colored))

            if stop >= STAGE_INTEGRATE_VELOCITY:
                for b in range(body_count):
                    integrate_velocity(m, c, s, body_q_out, world, b, dt)

            # Joint forces act through the coordinate's own Jacobian: u += M^-1 J^T (tau dt).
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

    # What this kernel contains, for introspection and tests: the stages in order and the pair
    # routines compiled into the narrow phase.
    stages = ["load bodies"]
    if row_types:
        stages.append("joint rows")
    if has_contacts:
        stages.append("aabbs")
        if has_planes:
            stages.append("plane pairs")
        if has_bounded:
            stages.append("sweep and prune" if use_sap else "all pairs")
        stages.append("narrow phase")
        if colored:
            stages.append("contact coloring")
    stages.append("integrate velocities")
    if has_scalar:
        stages.append("joint forces")
    if row_types or has_contacts:
        stages += ["warm start", "jacobi sweeps" if solver == SOLVER_JACOBI else "sequential sweeps"]
    stages.append("integrate positions")
    if has_contacts:
        stages.append("keep contacts")
    stages.append("store")
    step.stages = tuple(stages)
    # The same stages as the ``stop`` values that end after each (colored GS colors its contacts
    # inside the narrow phase's finish_contacts, so the two share a number).
    numbered = [(STAGE_LOAD, "load bodies")] + ([(STAGE_JOINT_ROWS, "joint rows")] if row_types else [])
    if has_contacts:
        numbered.append((STAGE_AABBS, "aabbs"))
        if has_planes:
            numbered.append((STAGE_PLANE_PAIRS, "plane pairs"))
        if has_bounded:
            numbered.append((STAGE_BROAD, "sweep and prune" if use_sap else "all pairs"))
        numbered.append((STAGE_NARROW, "narrow phase + contact coloring" if colored else "narrow phase"))
    numbered.append((STAGE_INTEGRATE_VELOCITY, "integrate velocities"))
    if has_scalar:
        numbered.append((STAGE_JOINT_FORCES, "joint forces"))
    if row_types or has_contacts:
        numbered += [(STAGE_WARM_START, "warm start"),
                     (STAGE_SWEEPS, "jacobi sweeps" if solver == SOLVER_JACOBI else "sequential sweeps")]
    numbered.append((STAGE_INTEGRATE_POSITION, "integrate positions"))
    if has_contacts:
        numbered.append((STAGE_KEEP_CONTACTS, "keep contacts"))
    numbered.append((STAGE_STORE, "store"))
    step.numbered_stages = tuple(numbered)
    step.pair_routines = tuple(f.key for f in contact_funcs)
    return step
