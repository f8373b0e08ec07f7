"""Joint-space dynamics of a tree: mass matrix (composite rigid bodies), bias forces (recursive
Newton-Euler), passive and actuator forces, and the tree-sparse L^T D L factorization.

With the spatial quantities of kinematics.py (about each tree's origin, world axes):

    M_ij  = cdof_i . (I^c_body(i) cdof_j)      j an ancestor dof of i (or i), I^c the subtree's
                                               composite inertia
    bias  = cdof_i . f_subtree(body(i)),  f_b = I_b a_b + v_b x* (I_b v_b),  a_b with qacc = 0
                                               and the world accelerating at -g (gravity enters
                                               the bias like MuJoCo's qfrc_bias)

M is stored densely (W, NV, NV) but only entries (i, j) with j an ancestor of i are touched: a
tree's mass matrix has no other nonzeros and its L^T D L factor has no fill-in (Featherstone,
"Rigid Body Dynamics Algorithms", ch. 6; MuJoCo's mj_factorM), so the factorization and each
solve cost O(NV depth) instead of O(NV^3).
"""

from typing import Any

import warp as wp

from .activation import actuator_input
from .muscle import muscle_bias, muscle_gain, muscle_gain_vel
from .arrays import ControlArrays, ModelArrays, TreeArrays, TreeScratch
from .kinematics import cross_force, inertia_mul
from .math import rotation_vector
from .contacts import active_contacts, contact_row0
from .lanes import any_, bc, both, clamp_, contact_slot, cross3, fdiv, dot3, eq, ge, gt, fmul, lt, nonzero, pick, recip, svbottom, svtop


@wp.func
def mass_and_bias(t: Any, ts: Any, world: int, body_count: int, nv: int):
    """Composite inertias and subtree forces (leaves to root), then M (lower triangle of the
    tree's ancestors) into ts.mass and -bias into ts.qfrc."""
    for b in range(body_count):
        mass = ts.crb_m[world, b]
        h = ts.crb_h[world, b]
        i_o = ts.crb_i[world, b]
        w = ts.cvel_ang[world, b]
        v = ts.cvel_lin[world, b]
        fa, fl = inertia_mul(mass, h, i_o, ts.cacc_ang[world, b], ts.cacc_lin[world, b])
        pa, pl = inertia_mul(mass, h, i_o, w, v)
        ca, cl = cross_force(w, v, pa, pl)
        ts.frc_ang[world, b] = fa + ca
        ts.frc_lin[world, b] = fl + cl
    for k in range(body_count):
        b = body_count - 1 - k
        p = t.body_parent[b]
        if p >= 0:
            ts.crb_m[world, p] = ts.crb_m[world, p] + ts.crb_m[world, b]
            ts.crb_h[world, p] = ts.crb_h[world, p] + ts.crb_h[world, b]
            ts.crb_i[world, p] = ts.crb_i[world, p] + ts.crb_i[world, b]
            ts.frc_ang[world, p] = ts.frc_ang[world, p] + ts.frc_ang[world, b]
            ts.frc_lin[world, p] = ts.frc_lin[world, p] + ts.frc_lin[world, b]
    for i in range(nv):
        b = t.dof_body[i]
        sa = ts.cdof_ang[world, i]
        sl = ts.cdof_lin[world, i]
        ts.qfrc[world, i] = -(dot3(sa, ts.frc_ang[world, b]) + dot3(sl, ts.frc_lin[world, b]))
        fa, fl = inertia_mul(ts.crb_m[world, b], ts.crb_h[world, b], ts.crb_i[world, b], sa, sl)
        j = i
        while j >= 0:
            ts.mass[world, i, j] = dot3(ts.cdof_ang[world, j], fa) + dot3(ts.cdof_lin[world, j], fl)
            j = t.dof_parent[j]


@wp.func
def body_force_to_dofs(t: Any, ts: Any, world: int, b: int, com: Any, f: Any, tau: Any):
    """Add J^T (f, tau) of a world force f [N] at point ``com`` and torque tau [N m] on body b
    to ts.qfrc."""
    n_o = tau + cross3(com - ts.origin[world, b], f)
    d = t.body_last_dof[b]
    while d >= 0:
        ts.qfrc[world, d] = ts.qfrc[world, d] + dot3(ts.cdof_ang[world, d], n_o) + dot3(ts.cdof_lin[world, d], f)
        d = t.dof_parent[d]


@wp.func
def tendon_state(t: Any, ts: Any, q: Any, v: Any, world: int):
    """Fixed tendon lengths L = sum_k coef_k q_k (raw coordinates, as MuJoCo's ten_length) and
    velocities J . v into ts.ten_length / ts.ten_velocity (a lane group: each lane's own)."""
    like = v[world, 0]
    for i in range(t.ten_dof_start.shape[0]):
        length = bc(0.0, like)
        vel = bc(0.0, like)
        start = t.ten_dof_start[i]
        for k in range(start, start + t.ten_dof_count[i]):
            d = t.ten_dof[k]
            coef = t.ten_dof_coef[k]
            length = length + q[world, t.jnt_qadr[t.dof_jnt[d]]] * coef
            vel = vel + v[world, d] * coef
        ts.ten_length[world, i] = length
        ts.ten_velocity[world, i] = vel


@wp.func
def tendon_force_to_dofs(t: Any, ts: Any, world: int, i: int, f: Any):
    """ts.qfrc += J_i^T f for a force f [N] along tendon i (J: ts.ten_jacobian)."""
    start = t.ten_dof_start[i]
    for k in range(start, start + t.ten_dof_count[i]):
        d = t.ten_dof[k]
        ts.qfrc[world, d] = ts.qfrc[world, d] + fmul(f, ts.ten_jacobian[world, i, d])


@wp.func
def tendon_mass_add(t: Any, jac: Any, mass: Any, i: int, scale: Any):
    """ts.mass += scale J_i^T J_i on the tree's ancestor pattern only (entries (a, b), b an
    ancestor of a or a itself): the tree-sparse factor stays exact, and entries coupling dofs
    of different branches are dropped, which is what MuJoCo does with a tendon's armature and
    implicit damping (its M keeps the same pattern; checked against mj_step in
    tests/test_tendons.py). jac: this world's (NT, NV) tendon Jacobians (ts.ten_jacobian[world]);
    scale: per world (a float, or a lane). A lane group adds where some lane's Jacobian entry is
    nonzero (a fixed tendon's is the same in every lane)."""
    start = t.ten_dof_start[i]
    for k in range(start, start + t.ten_dof_count[i]):
        a = t.ten_dof[k]
        ca = fmul(scale, jac[i, a])
        b = a
        while b >= 0:
            jb = jac[i, b]
            if nonzero(jb):
                mass[a, b] = mass[a, b] + fmul(ca, jb)
            b = t.dof_parent[b]


@wp.func
def passive_forces(t: Any, c: Any, ts: Any, q: Any, world: int, nv: int, dt: float):
    """The first part of the step's applied forces (see ``applied_forces``): dof damping,
    Control.dof_f and hinge / slide springs into ts.qfrc, their stiffness into ts.stiff,
    armature into ts.mass and dt damping into ts.damp."""
    for d in range(nv):
        j = t.dof_jnt[d]
        jt = t.jnt_type[j]
        u = ts.u[world, d]
        f = ts.qfrc[world, d] + c.dof_f[world, d] - fmul(t.dof_damping[world, d], u)
        k = bc(0.0, u)
        if jt >= 2:  # hinge or slide: a scalar spring on the coordinate
            k = t.jnt_stiffness[world, j]
            f = f - fmul(k, q[world, t.jnt_qadr[j]] - bc(t.jnt_spring_ref[j], u))
        ts.qfrc[world, d] = f
        ts.stiff[world, d] = k
        ts.mass[world, d, d] = ts.mass[world, d, d] + t.dof_armature[world, d]
        ts.damp[world, d] = t.dof_damping[world, d] * dt


@wp.func
def quat_difference(qa: wp.quat, qb: wp.quat):
    """The rotation vector [rad] (3,) that turns qb into qa in unit time, in qb's frame: that of
    qb^-1 qa (MuJoCo's mju_subQuat)."""
    return rotation_vector(wp.mul(wp.quat_inverse(qb), qa))


@wp.func
def ball_free_springs(t: TreeArrays, ts: TreeScratch, q: wp.array2d(dtype=float), world: int):
    """Springs of ball and free joints into ts.qfrc, as MuJoCo's passive springs: a free joint
    pulls its position toward the rest position (f = -k (p - p_spring) on its three translational
    dofs) and, like a ball joint, turns toward the rest orientation (tau = -k subQuat(q, q_spring)
    on its rotational dofs, the joint's body frame). Explicit, as in MuJoCo (hinge and slide
    springs go implicit above the stability limit: passive_forces / implicit_stiffness); a
    compile-time option of the scalar reduced kernel (not in SIMD lanes)."""
    for j in range(t.jnt_type.shape[0]):
        jt = t.jnt_type[j]
        k = t.jnt_stiffness[world, j]
        if jt < 2 and k != 0.0:
            a = t.jnt_qadr[j]
            d = t.jnt_dadr[j]
            if jt == 0:
                p0 = t.jnt_spring_pos[j]
                for i in range(3):
                    ts.qfrc[world, d + i] = ts.qfrc[world, d + i] - k * (q[world, a + i] - p0[i])
                a += 3
                d += 3
            quat = wp.normalize(wp.quat(q[world, a], q[world, a + 1], q[world, a + 2], q[world, a + 3]))
            dif = quat_difference(quat, t.jnt_spring_quat[j])
            for i in range(3):
                ts.qfrc[world, d + i] = ts.qfrc[world, d + i] - k * dif[i]


@wp.func
def gravity_compensation(m: ModelArrays, t: TreeArrays, ts: TreeScratch, com: wp.array2d(dtype=wp.vec3), world: int,
                         gravity: wp.vec3):
    """MuJoCo's gravcomp into ts.qfrc: on each body with gravcomp g, the force -g m gravity at
    its COM, mapped to the dofs by J^T (MuJoCo's qfrc_gravcomp), each dof's share scaled by
    t.dof_gravcomp (1: a passive force; a joint with actuatorgravcomp routes it through the
    actuators instead, so MuJoCo drops it where the model has no actuators or actuation is
    disabled: 0). Zero gravity (disabled or unset) gives zero, as MuJoCo skips it then. A
    compile-time option of the scalar reduced kernel (not in SIMD lanes)."""
    for b in range(t.body_gravcomp.shape[0]):
        g = t.body_gravcomp[b]
        inv_m = m.body_inv_mass[world, b]
        if g != 0.0 and inv_m > 0.0:
            f = gravity * (-g / inv_m)
            n_o = wp.cross(com[world, b] - ts.origin[world, b], f)
            d = t.body_last_dof[b]
            while d >= 0:
                share = wp.dot(ts.cdof_ang[world, d], n_o) + wp.dot(ts.cdof_lin[world, d], f)
                ts.qfrc[world, d] = ts.qfrc[world, d] + t.dof_gravcomp[d] * share
                d = t.dof_parent[d]


@wp.func
def tendon_forces(t: Any, ts: Any, world: int):
    """Fixed tendon springs (outside the dead band), dampers and armature (``applied_forces``);
    per-lane masks where a lane group's tendons sit on different sides of the dead band."""
    for i in range(t.ten_dof_start.shape[0]):
        length = ts.ten_length[world, i]
        spring = t.ten_lengthspring[i]
        lo = bc(spring[0], length)
        hi = bc(spring[1], length)
        x = pick(gt(length, hi), length - hi, pick(lt(length, lo), length - lo, bc(0.0, length)))
        b = t.ten_damping[world, i]
        f = -fmul(t.ten_stiffness[world, i], x) - fmul(b, ts.ten_velocity[world, i])
        if nonzero(f):
            tendon_force_to_dofs(t, ts, world, i, f)
        arm = t.ten_armature[world, i]
        if nonzero(arm):
            tendon_mass_add(t, ts.ten_jacobian[world], ts.mass[world], i, arm)


@wp.func
def actuator_gain_bias(t: Any, world: int, a: int, length: Any, vel: Any):
    """(gain, bias) of actuator ``a`` at actuator length and velocity (gear x the joint's or
    tendon's): MuJoCo's gain fixed (gainprm[0]), affine (+ gainprm[1] length + gainprm[2] vel)
    or muscle (kernels/muscle.py), and its bias affine (biasprm . (1, length, vel)) or muscle."""
    bias = t.act_bias[world, a]
    gain = bc(0.0, vel) + t.act_gain[world, a]
    gt_ = t.act_gaintype[a]
    if gt_ == 1:
        lv = t.act_gain_lv[a]
        gain = gain + length * lv[0] + vel * lv[1]
    elif gt_ == 2:
        gain = muscle_gain(length, vel, t.act_lrange[a], t.act_acc0[a], t.act_mgain[a])
    b = bias[0] + fmul(bias[1], length) + fmul(bias[2], vel)
    if t.act_biastype[a] == 2:
        b = b + muscle_bias(length, t.act_lrange[a], t.act_acc0[a], t.act_mbias[a])
    return gain, b


@wp.func
def actuator_forces(t: Any, c: Any, ts: Any, q: Any, world: int, dt: float, actuator_damping_implicit: bool,
                    has_tendons: bool, has_act: bool, act: Any):
    """Actuator forces (``applied_forces``): force = gain x input + bias (actuator_gain_bias;
    input: the clamped ctrl, or the activation with has_act, kernels/activation.py
    actuator_input), clamped to forcerange, along the joint (or, with has_tendons, the tendon)
    times the gear. An unclamped force's affine position and velocity terms (bias, and an affine
    gain's times the input, and a muscle gain's velocity derivative times the input: MuJoCo's
    implicitfast qDeriv) go into ts.stiff / ts.damp for the implicit terms. (Tendon actuators'
    velocity terms: tendon_implicit_damping; muscles and affine gains on tendons under
    implicitfast are refused, warpphys/tree.py.)"""
    for a in range(t.act_dof.shape[0]):
        d = t.act_dof[a]
        gear = t.act_gear[a]
        if has_tendons:
            te = t.act_tendon[a]
            if te >= 0:
                like = ts.ten_length[world, te]
                ctrl = clamp_(c.ctrl[world, a], bc(t.act_ctrl_lo[a], like), bc(t.act_ctrl_hi[a], like))
                if has_act:
                    ctrl = actuator_input(t, act, world, a, ctrl, dt)
                gain, bias = actuator_gain_bias(t, world, a, ts.ten_length[world, te] * gear,
                                                ts.ten_velocity[world, te] * gear)
                force = fmul(gain, ctrl) + bias
                clamped = clamp_(force, bc(t.act_force_lo[a], like), bc(t.act_force_hi[a], like))
                tendon_force_to_dofs(t, ts, world, te, clamped * gear)
                continue
        if d < 0:
            continue  # a site transmission: site_actuator_forces
        like = ts.u[world, d]
        ctrl = clamp_(c.ctrl[world, a], bc(t.act_ctrl_lo[a], like), bc(t.act_ctrl_hi[a], like))
        if has_act:
            ctrl = actuator_input(t, act, world, a, ctrl, dt)
        length = q[world, t.jnt_qadr[t.dof_jnt[d]]] * gear
        vel = ts.u[world, d] * gear
        gain, bias = actuator_gain_bias(t, world, a, length, vel)
        force = fmul(gain, ctrl) + bias
        clamped = clamp_(force, bc(t.act_force_lo[a], like), bc(t.act_force_hi[a], like))
        ts.qfrc[world, d] = ts.qfrc[world, d] + clamped * gear
        # A clamped force does not change with the state: no implicit term for it.
        free = eq(clamped, force)
        affine = t.act_bias[world, a]
        kp = affine[1]
        kv = affine[2]
        if t.act_gaintype[a] == 1:
            lv = t.act_gain_lv[a]
            kp = kp + ctrl * lv[0]
            kv = kv + ctrl * lv[1]
        elif t.act_gaintype[a] == 2:
            # MuJoCo's implicitfast differentiates the muscle's force-velocity curve too.
            kv = kv + fmul(ctrl, muscle_gain_vel(length, vel, t.act_lrange[a], t.act_acc0[a], t.act_mgain[a]))
        ts.stiff[world, d] = pick(free, ts.stiff[world, d] - kp * (gear * gear), ts.stiff[world, d])
        if actuator_damping_implicit:
            ts.damp[world, d] = pick(free, ts.damp[world, d] - kv * (dt * gear * gear), ts.damp[world, d])


@wp.func
def site_actuator_forces(t: TreeArrays, c: ControlArrays, ts: TreeScratch, body_q: wp.array2d(dtype=wp.transform),
                         world: int, dt: float, has_act: bool, act: wp.array2d(dtype=float)):
    """Actuators with a site transmission into ts.qfrc: the wrench force x (gear[0:3], gear[3:6])
    in the site's frame, applied at the site (J^T of it, MuJoCo's moment for a site without a
    refsite), force = gain x input + bias[0] clamped to forcerange (the loader refuses
    length- or velocity-dependent forces on a site). A compile-time option of the scalar
    reduced kernel (not in SIMD lanes)."""
    for a in range(t.act_site.shape[0]):
        b = t.act_site_body[a]
        if t.act_site[a] >= 0 and b >= 0:
            ctrl = wp.clamp(c.ctrl[world, a], t.act_ctrl_lo[a], t.act_ctrl_hi[a])
            if has_act:
                ctrl = actuator_input(t, act, world, a, ctrl, dt)
            bias = t.act_bias[world, a]
            force = wp.clamp(t.act_gain[world, a] * ctrl + bias[0], t.act_force_lo[a], t.act_force_hi[a])
            x = body_q[world, b]
            rot = wp.transform_get_rotation(x) * t.act_site_quat[a]
            point = wp.transform_point(x, t.act_site_pos[a])
            body_force_to_dofs(t, ts, world, b, point, wp.quat_rotate(rot, t.act_gear_lin[a]) * force,
                               wp.quat_rotate(rot, t.act_gear_rot[a]) * force)


@wp.func
def implicit_stiffness(c: Any, ts: Any, com: Any, t: Any, world: int, body_count: int, nv: int, dt: float,
                       stiff_ratio: float):
    """The last part of ``applied_forces``: the implicit stiffness into ts.mass and
    Control.body_f into ts.qfrc."""
    for d in range(nv):
        k = ts.stiff[world, d] * dt * dt
        mdd = ts.mass[world, d, d]
        on = both(gt(k, bc(0.0, k)), ge(k, mdd * stiff_ratio))
        ts.mass[world, d, d] = pick(on, mdd + k, mdd)
        ts.stiff[world, d] = pick(on, k, bc(0.0, k))
    for b in range(body_count):
        bf = c.body_f[world, b]
        ft = svtop(bf)
        fb = svbottom(bf)
        n2 = dot3(ft, ft) + dot3(fb, fb)
        if any_(gt(n2, bc(0.0, n2))):
            body_force_to_dofs(t, ts, world, b, com[world, b], ft, fb)


@wp.func
def applied_forces(t: Any, c: Any, ts: Any, q: Any, com: Any, world: int, body_count: int, nv: int, dt: float,
                   has_actuators: bool, actuator_damping_implicit: bool, stiff_ratio: float, has_tendons: bool,
                   has_act: bool, act: Any):
    """Passive springs and dampers, actuators, Control.dof_f and Control.body_f into ts.qfrc;
    armature into ts.mass (MuJoCo's M), the implicit damping dt (damping + actuator damping)
    into ts.damp, and the implicit stiffness into ts.mass too:

        M_dd += armature + dt^2 K_d

    where K_d (joint stiffness plus actuator position gain) is taken implicitly only on dofs
    whose explicit step would be near its stability limit, dt^2 K_d >= stiff_ratio * M_dd
    (omega dt >= 1 for stiff_ratio = 1); elsewhere the step is MuJoCo's (explicit springs).
    ts.stiff keeps dt^2 K_d for the -dt K u term of the velocity update.

    Fixed tendons (ts.ten_length / ten_velocity filled by tendon_state): the spring
    -k (L - clamp(L, lower, upper)) and damper -b v act along J; the armature adds a J^T J and,
    with actuator_damping_implicit (implicitfast), the damper dt b J^T J and a tendon
    actuator's velocity gain -dt gear^2 bias_2 J^T J, all on the tree pattern
    (tendon_mass_add). MuJoCo's Euler keeps tendon damping explicit, and neither integrator
    takes tendon springs or tendon actuator position gains implicitly: nor does this one.
    (The entry point of both the scalar and the lane kernel.)"""
    passive_forces(t, c, ts, q, world, nv, dt)
    if has_tendons:
        tendon_forces(t, ts, world)
    if has_actuators:
        actuator_forces(t, c, ts, q, world, dt, actuator_damping_implicit, has_tendons, has_act, act)
    implicit_stiffness(c, ts, com, t, world, body_count, nv, dt, stiff_ratio)


@wp.func
def free_motion(t: Any, ts: Any, world: int, nv: int, dt: float):
    """The unconstrained velocity: u += M^-1 (dt f - dt^2 K u) (ts.rhs keeps the right-hand
    side for implicit_solve), with the factor of ``factor_mass``; the last minv_jt slot is the
    work vector."""
    slot = ts.minv_jt.shape[1] - 1
    for d in range(nv):
        ts.rhs[world, d] = ts.qfrc[world, d] * dt - fmul(ts.stiff[world, d], ts.u[world, d])
        ts.minv_jt[world, slot, d] = ts.rhs[world, d]
    solve_mass(t, ts, world, slot, nv)
    for d in range(nv):
        ts.u[world, d] = ts.u[world, d] + ts.minv_jt[world, slot, d]


@wp.func
def factor_mass(t: Any, ts: Any, world: int, nv: int):
    """ts.mass (the constraint solve's M) factored in place."""
    factor_tree(t.dof_parent, ts.mass[world], nv)


@wp.func
def factor_tree(parent: wp.array(dtype=int), mass: Any, nv: int):
    """In-place M = L^T D L (L unit lower triangular on the tree's ancestors): D on the diagonal,
    L below it. Leaves first, so no entry outside the ancestor pattern is ever written."""
    for kk in range(nv):
        k = nv - 1 - kk
        dk = mass[k, k]
        i = parent[k]
        while i >= 0:
            lki = fdiv(mass[k, i], dk)
            j = i
            while j >= 0:
                mass[i, j] = mass[i, j] - fmul(lki, mass[k, j])
                j = parent[j]
            mass[k, i] = lki
            i = parent[i]


@wp.func
def solve_tree(parent: wp.array(dtype=int), lt: Any, x: Any, nv: int):
    """x = M^-1 x in place with the factor of ``factor_tree``."""
    for ii in range(nv):
        i = nv - 1 - ii
        xi = x[i]
        # A constraint row's Jacobian is nonzero only on its bodies' chains: skip the zeros
        # (measured: the humanoid's contact rows cost 34 us of its step without this).
        if nonzero(xi):
            j = parent[i]
            while j >= 0:
                x[j] = x[j] - fmul(lt[i, j], xi)
                j = parent[j]
    for i in range(nv):
        x[i] = fdiv(x[i], lt[i, i])
    for i in range(nv):
        v = x[i]
        j = parent[i]
        while j >= 0:
            v = v - fmul(lt[i, j], x[j])
            j = parent[j]
        x[i] = v


@wp.func
def implicit_step(t: Any, ts: Any, s: Any, qd: Any, world: int, nv: int, dt: float, has_rows: bool,
                  has_tendons: bool, actuator_damping_implicit: bool):
    """MuJoCo's implicit-damping velocity update: with the constraint impulses lambda solved on
    M (what MuJoCo's constraint solver uses), u' = u + (M + D)^-1 (dt f - dt^2 K u + J^T lambda)
    where D = dt (damping + implicitfast's actuator and tendon damping) and u = qd the step-start
    velocity. Replaces ts.u (the constraint solve's result, exact when D = 0). Measured: solving
    the constraints on M + D instead put the Gymnasium ant's legs (damping 1, armature 1,
    limits violated at the start) 1.2e-3 rad off MuJoCo after one step, 0.11 rad after 50.
    (The entry point of both the scalar and the lane kernel.)"""
    implicit_damping(ts, world, nv)
    if has_tendons and actuator_damping_implicit:
        tendon_implicit_damping(t, ts, world, dt)
    implicit_solve(t, ts, s, qd, world, nv, has_rows)


@wp.func
def implicit_damping(ts: Any, world: int, nv: int):
    """M + D on the tree pattern into mass_hat, from the unfactored M kept there by copy_mass."""
    for d in range(nv):
        ts.mass_hat[world, d, d] = ts.mass_hat[world, d, d] + ts.damp[world, d]


@wp.func
def tendon_implicit_damping(t: Any, ts: Any, world: int, dt: float):
    """implicitfast's tendon damping and tendon actuator velocity gains in M + D."""
    mh = ts.mass_hat[world]
    for i in range(t.ten_dof_start.shape[0]):
        b = t.ten_damping[world, i]
        if nonzero(b):
            tendon_mass_add(t, ts.ten_jacobian[world], mh, i, b * dt)
    for a in range(t.act_dof.shape[0]):
        te = t.act_tendon[a]
        if te >= 0:
            bias = t.act_bias[world, a]
            gear = t.act_gear[a]
            if nonzero(bias[2]):
                tendon_mass_add(t, ts.ten_jacobian[world], mh, te, bias[2] * (-dt * gear * gear))


@wp.func
def implicit_solve(t: Any, ts: Any, s: Any, qd: Any, world: int, nv: int, has_rows: bool):
    """Factor M + D and set u = qd + (M + D)^-1 (rhs + J^T lambda) (``implicit_step``; lambda:
    the joint rows' and the active contacts' impulses in s.lam, none without rows)."""
    slot = ts.minv_jt.shape[1] - 1
    mh = ts.mass_hat[world]
    factor_tree(t.dof_parent, mh, nv)
    x = ts.minv_jt[world, slot]
    for d in range(nv):
        x[d] = ts.rhs[world, d]
    if has_rows:
        row0 = contact_row0(s)
        for r in range(row0):
            add_row_impulse(ts, s.lam, x, world, r, nv)
        like = ts.u[world, 0]
        for c in range(active_contacts(s, world)):
            i0 = row0 + 3 * contact_slot(s.contact_key, world, c, like)
            for k in range(3):
                add_row_impulse(ts, s.lam, x, world, i0 + k, nv)
    solve_tree(t.dof_parent, mh, x, nv)
    for d in range(nv):
        ts.u[world, d] = qd[world, d] + x[d]


@wp.func
def add_row_impulse(ts: Any, lam: Any, x: Any, world: int, r: int, nv: int):
    """x += J_r^T lambda_r (row r's generalized impulse), skipped where lambda_r is 0."""
    lr = lam[world, r]
    if nonzero(lr):
        for d in range(nv):
            x[d] = x[d] + fmul(ts.jac[world, r, d], lr)


@wp.func
def copy_mass(ts: Any, parent: wp.array(dtype=int), world: int, nv: int):
    """mass_hat = mass on the tree pattern (before either is factored)."""
    for i in range(nv):
        j = i
        while j >= 0:
            ts.mass_hat[world, i, j] = ts.mass[world, i, j]
            j = parent[j]


@wp.func
def solve_mass(t: Any, ts: Any, world: int, slot: int, nv: int):
    """x = M^-1 x in place for the vector ts.minv_jt[world, slot, :], with the factor of
    ``factor_mass`` (solve_tree on the world's own views)."""
    solve_tree(t.dof_parent, ts.mass[world], ts.minv_jt[world, slot], nv)


@wp.func
def solve_mass3(t: Any, ts: Any, world: int, slot: int, nv: int):
    """``solve_mass`` for the three vectors in slots slot .. slot + 2 at once (a contact's
    normal and friction rows share their bodies' chains): one walk of the factor serves all
    three."""
    solve_lower3(t.dof_parent, ts.mass[world], ts.minv_jt[world], slot, nv)


@wp.func
def solve_lower3(parent: wp.array(dtype=int), lt: Any, x: Any, slot: int, nv: int):
    # Works on the world's own 2D views: their strides are locals the compiler keeps in
    # registers, where indexing the (W, ., .) arrays reloads them around every store.
    for ii in range(nv):
        i = nv - 1 - ii
        x0 = x[slot, i]
        x1 = x[slot + 1, i]
        x2 = x[slot + 2, i]
        if nonzero(fmul(x0, x0) + fmul(x1, x1) + fmul(x2, x2)):
            j = parent[i]
            while j >= 0:
                l = lt[i, j]
                x[slot, j] = x[slot, j] - fmul(l, x0)
                x[slot + 1, j] = x[slot + 1, j] - fmul(l, x1)
                x[slot + 2, j] = x[slot + 2, j] - fmul(l, x2)
                j = parent[j]
    for i in range(nv):
        inv = recip(lt[i, i])
        x[slot, i] = fmul(x[slot, i], inv)
        x[slot + 1, i] = fmul(x[slot + 1, i], inv)
        x[slot + 2, i] = fmul(x[slot + 2, i], inv)
    for i in range(nv):
        a = x[slot, i]
        b = x[slot + 1, i]
        c = x[slot + 2, i]
        j = parent[i]
        while j >= 0:
            l = lt[i, j]
            a = a - fmul(l, x[slot, j])
            b = b - fmul(l, x[slot + 1, j])
            c = c - fmul(l, x[slot + 2, j])
            j = parent[j]
        x[slot, i] = a
        x[slot + 1, i] = b
        x[slot + 2, i] = c
