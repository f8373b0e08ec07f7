"""The fused reduced-coordinate step kernel (one thread per world) and its factory.

Stages per step, all in one launch:

    forward kinematics (joint_q -> body frames) -> tree motion (cdof, velocities, bias
    accelerations) -> contacts (the maximal solver's broad and narrow phase, unchanged, on the
    FK poses) -> mass matrix and bias forces -> fixed tendon lengths and velocities -> spatial tendon paths
    (sites, pulleys, sphere / cylinder wrapping: lengths, Jacobians, velocities) ->
    passive, tendon, actuator and applied forces with the implicit terms -> L^T D L factor ->
    free-motion velocity -> joint-space rows (limits, friction loss, fixed tendon limits and
    friction, equality constraints, contacts mapped through the tree) -> warm start -> projected Gauss-Seidel sweeps
    -> integrate joint_q on the joint manifolds -> (last step) forward kinematics of the result
    into body_q / body_qd (and the tendon state)

The velocity update is semi-implicit Euler in joint space with the implicit terms of
dynamics.applied_forces:  (M + A) (u' - u) = dt (f - K_dt u) + J^T lambda,  where A holds
armature, dt * damping and the implicit dt^2 K; joints cannot come apart (they are not rows).
"""

import functools

import warp as wp

from .activation import advance_activations
from .arrays import ControlArrays, ModelArrays, Scratch, TreeArrays, TreeScratch
from .broad_phase import broad_all_pairs, broad_planes, broad_sap, compute_aabbs
from .constants import (BROAD_SAP, FLAG_NONFINITE, RSTAGE_CONTACTS, RSTAGE_DYNAMICS, RSTAGE_INTEGRATE, RSTAGE_ROWS,
                        RSTAGE_SWEEPS, RSTAGE_WARM_START)
from .contacts import begin_contacts, finish_contacts, store_contacts
from .fluid import fluid_forces
from .dynamics import (applied_forces, ball_free_springs, copy_mass, factor_mass, free_motion, gravity_compensation,
                       implicit_step, mass_and_bias, site_actuator_forces, tendon_state)
from .equality import prepare_equality_rows
from .integrate import load_body
from .joint_space import (integrate_joints, map_contact_rows, prepare_tendon_rows, prepare_tree_rows,
                          tree_sweep, tree_warm_start)
from .kinematics import forward_kinematics, tree_motion
from .narrow_phase import PAIR_FUNCS, make_narrow_phase
from .tendon import spatial_tendon_state


@functools.cache
def make_reduced_kernel(contact_types: tuple = (), broad_phase: int = 0, has_planes: bool = False,
                        has_bounded: bool = False, has_limits: bool = False, has_friction: bool = False,
                        has_actuators: bool = False, actuator_damping_implicit: bool = False,
                        has_tendons: bool = False, has_tendon_rows: bool = False, has_damping: bool = False, has_fluid: bool | None = None,
                        has_equality: bool | None = None, has_spatial: bool = False, has_act: bool = False,
                        has_ball_springs: bool = False, has_gravcomp: bool = False, has_site_actuators: bool = False):
    """Reduced step kernel specialized to the contact pair types (sorted (a, b) ShapeType ints),
    the broad phase (BROAD_* int), and whether limit rows, friction-loss rows and actuators
    exist and actuator damping is implicit (MJCF implicitfast), whether the model has fixed
    tendons (passive forces, armature, tendon actuators) and tendon limit / friction rows, and
    whether any implicit damping exists (then the constraints are solved on M and the final
    velocity on M + D, dynamics.implicit_step), and whether equality-constraint rows exist
    (kernels/equality.py; None, a caller that does not say: compiled in, the loop runs over the
    model's t.eq_type, empty without equalities), whether spatial tendons exist (their
    lengths and Jacobians from the body frames each step, kernels/tendon.py), and whether
    actuators have activation states (kernels/activation.py: State.act in act_in / act_out,
    (W, NA); without, both are unread), and whether ball or free joints have springs
    (dynamics.ball_free_springs), whether bodies have gravity compensation
    (dynamics.gravity_compensation), and whether actuators act at sites
    (dynamics.site_actuator_forces)."""
    contact_funcs = [PAIR_FUNCS[t] for t in contact_types]
    narrow_phase = make_narrow_phase(contact_types)
    has_contacts = len(contact_funcs) > 0
    use_sap = broad_phase == BROAD_SAP
    has_eq_rows = has_equality is not False
    has_rows = has_contacts or has_limits or has_friction or has_tendon_rows or has_eq_rows

    @wp.kernel(enable_backward=False, module="unique")
    def step(
        m: ModelArrays,
        t: TreeArrays,
        c: ControlArrays,
        s: Scratch,
        ts: TreeScratch,
        q_in: wp.array2d(dtype=float),
        qd_in: wp.array2d(dtype=float),
        q_out: wp.array2d(dtype=float),
        qd_out: wp.array2d(dtype=float),
        act_in: wp.array2d(dtype=float),
        act_out: wp.array2d(dtype=float),
        body_q_out: wp.array2d(dtype=wp.transform),
        body_qd_out: wp.array2d(dtype=wp.spatial_vector),
        dt: float,
        iterations: int,
        relaxation: float,
        warm_start_factor: float,
        soft: wp.vec3,
        contact_soft: wp.vec3,
        margin: float,
        sap_axis: int,
        stiff_ratio: float,
        step_count: int,
        world_offset: int,
        stop: int,
    ):
        world = wp.tid() + world_offset
        body_count = body_q_out.shape[1]
        nv = qd_in.shape[1]
        tendon_row0 = t.limit_jnt.shape[0] + t.friction_dof.shape[0]
        gravity = m.gravity[world]
        # Copy the state once, then work in place: state_in may alias state_out.
        for k in range(q_in.shape[1]):
            q_out[world, k] = q_in[world, k]
        for d in range(nv):
            qd_out[world, d] = qd_in[world, d]
        if wp.static(has_act):
            for k in range(act_in.shape[1]):
                act_out[world, k] = act_in[world, k]

        for _k in range(step_count):
            forward_kinematics(t, ts, q_out, body_q_out, world)
            # load_body stores the COMs (with the inverse inertias and velocities the contacts use).
            tree_motion(m, t, ts, qd_out, body_q_out, body_qd_out, world, gravity, s.com, False)
            for b in range(body_count):
                load_body(m, s, body_q_out, body_qd_out, world, b)
            for d in range(nv):
                ts.u[world, d] = qd_out[world, d]

            if wp.static(has_contacts):
                if stop >= RSTAGE_CONTACTS:
                    begin_contacts(s, world)
                    compute_aabbs(m, s, body_q_out, world, margin, dt)
                    if wp.static(has_planes):
                        broad_planes(m, s, body_q_out, world)
                    if wp.static(has_bounded):
                        if wp.static(use_sap):
                            broad_sap(m, s, world, sap_axis)
                        else:
                            broad_all_pairs(m, s, world)
                    wp.static(narrow_phase)(m, s, body_q_out, world, dt, contact_soft, 0)
                    finish_contacts(m, s, world, body_count, False)

            if stop >= RSTAGE_DYNAMICS:
                mass_and_bias(t, ts, world, body_count, nv)
                if wp.static(has_tendons):
                    tendon_state(t, ts, q_out, ts.u, world)
                    if wp.static(has_spatial):
                        spatial_tendon_state(t, ts, body_q_out, ts.u, world)
                applied_forces(t, c, ts, q_out, s.com, world, body_count, nv, dt, wp.static(has_actuators),
                               wp.static(actuator_damping_implicit), stiff_ratio, wp.static(has_tendons),
                               wp.static(has_act), act_out)
                if wp.static(has_ball_springs):
                    ball_free_springs(t, ts, q_out, world)
                if wp.static(has_gravcomp):
                    gravity_compensation(m, t, ts, s.com, world, gravity)
                if wp.static(has_site_actuators):
                    site_actuator_forces(t, c, ts, body_q_out, world, dt, wp.static(has_act), act_out)
                if wp.static(has_fluid is not False):
                    # MuJoCo's inertia-box fluid forces (kernels/fluid.py; has_fluid None: compiled in,
                    # a no-op for a model without fluid, whose m.fluid_box is empty).
                    fluid_forces(m, t, ts, body_q_out, body_qd_out, s.com, world)
                if wp.static(has_damping):
                    copy_mass(ts, t.dof_parent, world, nv)
                factor_mass(t, ts, world, nv)
                # Free motion on M: u += M^-1 (dt f - dt^2 K u), in the work slot after the rows.
                free_motion(t, ts, world, nv, dt)

            if wp.static(has_rows):
                if stop >= RSTAGE_ROWS:
                    if wp.static(has_limits or has_friction):
                        prepare_tree_rows(t, s, ts, q_out, qd_out, world, nv, dt, wp.static(has_limits),
                                          wp.static(has_friction))
                    if wp.static(has_tendon_rows):
                        prepare_tendon_rows(t, s, ts, world, nv, dt, tendon_row0)
                    if wp.static(has_eq_rows):
                        prepare_equality_rows(t, s, ts, q_out, qd_out, body_q_out, world, nv, dt,
                                              tendon_row0 + t.tlimit_ten.shape[0] + t.tfriction_ten.shape[0],
                                              gravity)
                    if wp.static(has_contacts):
                        map_contact_rows(m, t, s, ts, qd_out, world, nv, dt)
                if stop >= RSTAGE_WARM_START:
                    tree_warm_start(s, ts, world, nv, warm_start_factor)
                if stop >= RSTAGE_SWEEPS:
                    for _it in range(iterations):
                        tree_sweep(s, ts, world, nv, relaxation)
            if stop >= RSTAGE_INTEGRATE:
                if wp.static(has_damping):
                    implicit_step(t, ts, s, qd_out, world, nv, dt, wp.static(has_rows), wp.static(has_tendons),
                                  wp.static(actuator_damping_implicit))

                total = integrate_joints(t, ts, q_out, qd_out, world, dt)
                if wp.static(has_act):
                    advance_activations(t, c, act_out, world, dt)
                if not (total < 1.0e30):
                    s.world_flags[world] = s.world_flags[world] | FLAG_NONFINITE
                if wp.static(has_contacts):
                    store_contacts(s, world)

        # Body frames and velocities of the final state (the npz contract and user reads).
        forward_kinematics(t, ts, q_out, body_q_out, world)
        tree_motion(m, t, ts, qd_out, body_q_out, body_qd_out, world, gravity, s.com, False)
        if wp.static(has_tendons):
            tendon_state(t, ts, q_out, qd_out, world)
            if wp.static(has_spatial):
                spatial_tendon_state(t, ts, body_q_out, qd_out, world)

    stages = ["forward kinematics", "tree motion"]
    if has_contacts:
        stages += ["aabbs"] + (["plane pairs"] if has_planes else []) + (
            ["sweep and prune" if use_sap else "all pairs"] if has_bounded else []) + ["narrow phase"]
    stages += ["mass matrix and bias"] + (["tendon lengths and velocities"] if has_tendons else []) + (
        ["spatial tendon paths and Jacobians"] if has_spatial else []) + [
        "applied forces" + (" and tendons" if has_tendons else "") + (" and actuators" if has_actuators else "")
        + (" and ball / free joint springs" if has_ball_springs else "")
        + (" and gravity compensation" if has_gravcomp else "") + (" and site actuators" if has_site_actuators else ""),
        "factor", "free motion"]
    if has_rows:
        stages += (["limit and friction rows"] if (has_limits or has_friction) else []) + (
            ["tendon limit and friction rows"] if has_tendon_rows else []) + (
            ["equality rows"] if has_eq_rows else []) + (
            ["contact rows in joint space"] if has_contacts else []) + ["warm start", "gauss-seidel sweeps"]
    if has_damping:
        stages.append("implicit damping (M + D)")
    stages += ["integrate joints"] + (["actuator activations"] if has_act else []) + [
        "forward kinematics (final)"] + (["tendon state (final)"] if has_tendons else [])
    if has_fluid is not False:
        stages.insert(stages.index("factor"), "fluid forces")
    step.stages = tuple(stages)
    step.pair_routines = tuple(f.key for f in contact_funcs)
    return step
