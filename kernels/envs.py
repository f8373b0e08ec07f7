"""Device kernels of the batched environments (warpphys/envs.py): actions in, observations,
rewards, terminations and masked resets out, one thread per world, no host synchronization.

A task is one of Gymnasium's v5 MuJoCo tasks (TASK_* codes); ``make_env_kernels(task)``
specializes the observation, reward and termination code to it. Observations follow
Gymnasium's layout: MuJoCo's ``qpos`` order (quaternions w first), so every read of a
coordinate goes through ``EnvArrays.qpos_index`` (qpos slot -> joint_q slot).

Reset noise comes from a counter-based generator keyed by (seed, world, episode): a world's
noise does not depend on how many worlds run or on the order the threads run in.
"""

# ruff: noqa: UP018, RUF046, SIM102
# (Warp: float(0.0), bool(True), int(x) declare dynamic variables that loops may reassign, a bare
# literal is a constant; `a and b` evaluates both sides, so an empty mask is tested before indexing.)
import functools

import warp as wp

from .arrays import ControlArrays, ModelArrays, Scratch, TreeArrays, TreeScratch
from .contacts import active_contacts, contact_row0
from .dynamics import actuator_forces
from .kinematics import forward_kinematics, tree_motion

TASK_INVERTED_PENDULUM = 0
TASK_INVERTED_DOUBLE_PENDULUM = 1
TASK_HALF_CHEETAH = 2
TASK_HOPPER = 3
TASK_WALKER2D = 4
TASK_ANT = 5
TASK_HUMANOID = 6
TASK_SWIMMER = 7
TASK_REACHER = 8
TASK_HUMANOID_STANDUP = 9
TASK_PUSHER = 10

NOISE_UNIFORM = 0
NOISE_NORMAL = 1

# AutoresetMode codes (Gymnasium's AutoresetMode).
AUTORESET_NEXT_STEP = 0
AUTORESET_SAME_STEP = 1
AUTORESET_DISABLED = 2

# Columns of EnvArrays.info (W, INFO_COLUMNS): the per-step terms Gymnasium puts in `info`.
INFO_X_POSITION = 0
INFO_X_VELOCITY = 1
INFO_REWARD_FORWARD = 2
INFO_REWARD_CTRL = 3
INFO_REWARD_SURVIVE = 4
INFO_REWARD_CONTACT = 5
INFO_Y_VELOCITY = 6
INFO_DISTANCE_PENALTY = 7
INFO_VELOCITY_PENALTY = 8
INFO_Y_POSITION = 9
INFO_DISTANCE_FROM_ORIGIN = 10
INFO_REWARD_DIST = 11
INFO_Z_DISTANCE = 12
INFO_REWARD_NEAR = 13
INFO_COLUMNS = 14


@wp.struct
class TaskParams:
    """Task constants (the Gymnasium v5 keyword arguments and model facts)."""

    dt: float  # env step [s]: model timestep * frame_skip (Gymnasium's MujocoEnv.dt)
    substep_dt: float  # model timestep [s] (constraint impulses -> forces)
    skip_qpos: int  # leading qpos entries left out of the observation
    vel_clip: float  # |qvel| clip of the observation (Hopper, Walker2d: 10; else inf)
    forward_weight: float
    ctrl_weight: float
    contact_weight: float
    healthy_reward: float
    terminate_when_unhealthy: int
    z_lo: float  # healthy z range (qpos[1] for Hopper / Walker2d, qpos[2] for Ant)
    z_hi: float
    angle_lo: float  # healthy angle range (qpos[2])
    angle_hi: float
    state_lo: float  # Hopper: healthy range of state_vector()[2:]
    state_hi: float
    contact_lo: float  # Ant: contact_force_range
    contact_hi: float
    include_cfrc: int  # Ant, Humanoid: cfrc_ext[1:] in the observation
    include_cinert: int  # Humanoid: cinert[1:] in the observation
    include_cvel: int  # Humanoid: cvel[1:]
    include_qfrc_actuator: int  # Humanoid: qfrc_actuator[6:]
    cost_lo: float  # Humanoid: contact_cost_range (the clip of the contact cost)
    cost_hi: float
    mass_center: int  # the rewarded position is the xy of the mass center (Humanoid's mass_center)
    world_offset: int  # global index of world 0 (a shard of a larger batch: warpphys.distributed)
    site_body: int  # InvertedDoublePendulum: body of the tip site (warpphys index)
    site_pos: wp.vec3  # its position in the body frame [m]
    main_body: int  # Ant: the body whose xy velocity is rewarded (warpphys index)
    main_body_is_root: int  # its frame is the free joint's position qpos[0:3]
    planar_xy: int  # the rewarded position is qpos[0:2] (Swimmer's slide joints)
    max_steps: int  # TimeLimit's max_episode_steps (0: none)
    noise_scale: float  # reset_noise_scale
    qvel_noise: int  # NOISE_UNIFORM or NOISE_NORMAL (qpos noise is always uniform)
    qvel_scale: float  # the qvel noise's scale (reset_noise_scale; Reacher: 0.005)
    goal_radius: float  # Reacher: the target's last two qpos drawn in this disc (0: none)
    fingertip_body: int  # Reacher: the fingertip and target bodies (warpphys indices)
    target_body: int
    dist_weight: float  # Reacher, Pusher: reward_dist_weight
    near_weight: float  # Pusher: reward_near_weight
    goal_body: int  # Pusher: the goal body (fingertip_body: tips_arm, target_body: object)
    cylinder_reset: int  # Pusher: the object drawn at reset, the goal at the origin


@wp.struct
class EnvArrays:
    """Per-world buffers of a vector env (W worlds, NQ coordinates, NV dofs, NU actuators, O
    observation entries, B bodies)."""

    qpos_index: wp.array(dtype=int)  # (NQ,) joint_q slot of each MuJoCo qpos slot
    quat_start: wp.array(dtype=int)  # (NQUAT,) first joint_q slot of each quaternion (x, y, z, w)
    q0: wp.array(dtype=float)  # (NQ,) initial joint_q (Gymnasium's init_qpos, x, y, z, w)
    qd0: wp.array(dtype=float)  # (NV,) initial joint_qd (init_qvel)
    actions: wp.array2d(dtype=float)  # (W, NU) last actions (the control cost reads them)
    obs: wp.array2d(dtype=float)  # (W, O)
    final_obs: wp.array2d(dtype=float)  # (W, O) SAME_STEP autoreset: observation before the reset
    reward: wp.array(dtype=float)  # (W,)
    terminated: wp.array(dtype=wp.bool)  # (W,)
    truncated: wp.array(dtype=wp.bool)  # (W,)
    needs_reset: wp.array(dtype=wp.bool)  # (W,) NEXT_STEP: reset at the next step
    elapsed: wp.array(dtype=int)  # (W,) env steps since the world's last reset
    episode: wp.array(dtype=int)  # (W,) resets since the last seeding (the noise counter)
    xy_before: wp.array(dtype=wp.vec2)  # (W,) rewarded position before the step [m]
    info: wp.array2d(dtype=float)  # (W, INFO_COLUMNS)
    cfrc: wp.array3d(dtype=float)  # (W, B, 6) Ant: MuJoCo's cfrc_ext of bodies 1..
    qfrc_constraint0: wp.array(dtype=float)  # (W,) constraint force on dof 0 [N or N m]
    q_prev: wp.array2d(dtype=float)  # (W, NQ) InvertedDoublePendulum, Humanoid: joint_q at the last substep's start
    body_prev: wp.array2d(dtype=wp.transform)  # (W, B) its body frames
    act: wp.array2d(dtype=float)  # (W, NA) the env State's actuator activations (State.act itself)
    act0: wp.array(dtype=float)  # (NA,) their reset value (MuJoCo's mj_resetData: zeros)
    qd_prev: wp.array2d(dtype=float)  # (W, NV) Humanoid: joint_qd at the last substep's start
    body_qd_prev: wp.array2d(dtype=wp.spatial_vector)  # (W, B) its body (COM, angular) velocities
    qfrc_actuator: wp.array2d(dtype=float)  # (W, NV) Humanoid: MuJoCo's qfrc_actuator [N or N m]
    body_mass: wp.array2d(dtype=float)  # (W, B) the model's body masses (Model.body_mass, not a copy) [kg]


@wp.func
def qpos(e: EnvArrays, q: wp.array2d(dtype=float), world: int, i: int):
    """MuJoCo qpos[i] of ``world``."""
    return q[world, e.qpos_index[i]]


@wp.func
def world_rng(seed: int, world: int, episode: int):
    """Generator state of (seed, world, episode): independent of the world count."""
    key = wp.rand_init(seed, world)
    return wp.rand_init(wp.randi(key), episode)


@wp.func
def reset_world(m: ModelArrays, t: TreeArrays, s: Scratch, ts: TreeScratch, c: ControlArrays, e: EnvArrays,
                p: TaskParams, q: wp.array2d(dtype=float), qd: wp.array2d(dtype=float),
                body_q: wp.array2d(dtype=wp.transform), body_qd: wp.array2d(dtype=wp.spatial_vector), world: int,
                seed: int):
    """Gymnasium's reset_model for ``world``: init_qpos + U(-scale, scale) on every qpos entry
    (drawn in qpos order), init_qvel + U(-s, s) or s * N(0, 1) on every qvel entry (s: the
    qvel scale), Reacher's goal in its disc; the solver's warm start, flags and sweep order of the world back to a fresh
    world's; body frames by forward kinematics."""
    rng = world_rng(seed, world + p.world_offset, e.episode[world])
    e.episode[world] = e.episode[world] + 1
    scale = p.noise_scale
    nq = q.shape[1]
    for i in range(nq):
        k = e.qpos_index[i]
        q[world, k] = e.q0[k] + wp.randf(rng, -scale, scale)
    vscale = p.qvel_scale
    for d in range(qd.shape[1]):
        if p.qvel_noise == 1:
            qd[world, d] = e.qd0[d] + vscale * wp.randn(rng)
        else:
            qd[world, d] = e.qd0[d] + wp.randf(rng, -vscale, vscale)
    if p.goal_radius > 0.0:
        # Reacher: the goal uniform in the disc (Gymnasium's rejection sampling from the
        # square), at rest, in the target's two slide coordinates (the last qpos and qvel).
        r = p.goal_radius
        gx = wp.randf(rng, -r, r)
        gy = wp.randf(rng, -r, r)
        while gx * gx + gy * gy >= r * r:
            gx = wp.randf(rng, -r, r)
            gy = wp.randf(rng, -r, r)
        q[world, e.qpos_index[nq - 2]] = gx
        q[world, e.qpos_index[nq - 1]] = gy
        nv = qd.shape[1]
        qd[world, nv - 2] = 0.0
        qd[world, nv - 1] = 0.0
    if p.cylinder_reset != 0:
        # Pusher: the object's two slides uniform in x [-0.3, 0], y [-0.2, 0.2] farther than
        # 0.17 m from the goal at the origin (Gymnasium's rejection loop), both at rest.
        cx = wp.randf(rng, -0.3, 0.0)
        cy = wp.randf(rng, -0.2, 0.2)
        while cx * cx + cy * cy <= 0.17 * 0.17:
            cx = wp.randf(rng, -0.3, 0.0)
            cy = wp.randf(rng, -0.2, 0.2)
        q[world, e.qpos_index[nq - 4]] = cx
        q[world, e.qpos_index[nq - 3]] = cy
        q[world, e.qpos_index[nq - 2]] = 0.0
        q[world, e.qpos_index[nq - 1]] = 0.0
        nv4 = qd.shape[1]
        for d in range(nv4 - 4, nv4):
            qd[world, d] = 0.0
    # MuJoCo keeps the noisy quaternion in qpos and normalizes it where it uses it; the engine
    # stores unit quaternions, so the observation after a reset holds the normalized one.
    for j in range(e.quat_start.shape[0]):
        a = e.quat_start[j]
        n = wp.sqrt(q[world, a] * q[world, a] + q[world, a + 1] * q[world, a + 1]
                    + q[world, a + 2] * q[world, a + 2] + q[world, a + 3] * q[world, a + 3])
        for k in range(4):
            q[world, a + k] = q[world, a + k] / n
    # Actuator activations back to their initial value (a model with filter / integrator
    # actuators; Gymnasium's reset_model leaves mj_resetData's zeros).
    for i in range(e.act.shape[1]):
        e.act[world, i] = e.act0[i]
    # A fresh world: zero impulses (warm start), no flags, the model's sweep order.
    for i in range(s.lam.shape[1]):
        s.lam[world, i] = 0.0
    for i in range(s.block_lam_lin.shape[1]):
        s.block_lam_lin[world, i] = wp.vec3(0.0)
        s.block_lam_ang[world, i] = wp.vec3(0.0)
    for i in range(s.prev_lam.shape[1]):
        s.prev_lam[world, i] = 0.0
    for i in range(s.pair_prev.shape[1]):
        s.pair_prev[world, i] = -1
    for i in range(s.sap_order.shape[1]):
        s.sap_order[world, i] = m.sap_shapes[i]
    s.prev_count[world] = 0
    s.world_flags[world] = 0
    s.contact_demand[world] = 0
    s.pair_demand[world] = 0
    s.contact_count[world] = 0
    # Rows a step leaves unprepared keep their old Jacobian (times a zero impulse): clear them
    # so a diverged world's non-finite values cannot survive its reset.
    for r in range(ts.jac.shape[1]):
        for d in range(ts.jac.shape[2]):
            ts.jac[world, r, d] = 0.0
    for r in range(ts.minv_jt.shape[1]):
        for d in range(ts.minv_jt.shape[2]):
            ts.minv_jt[world, r, d] = 0.0
    forward_kinematics(t, ts, q, body_q, world)
    tree_motion(m, t, ts, qd, body_q, body_qd, world, m.gravity[world], s.com, False)
    e.xy_before[world] = rewarded_xy(m, e, p, q, qd, body_q, world, 0.0)
    e.elapsed[world] = 0
    e.reward[world] = 0.0
    e.terminated[world] = False
    e.truncated[world] = False
    e.needs_reset[world] = False
    for k in range(e.info.shape[1]):
        e.info[world, k] = 0.0
    for b in range(e.cfrc.shape[1]):
        for k in range(6):
            e.cfrc[world, b, k] = 0.0
    e.qfrc_constraint0[world] = 0.0
    if e.qfrc_actuator.shape[1] > 0:
        # MuJoCo's reset (mj_resetData) zeroes ctrl; the next step's actions replace it.
        for a in range(c.ctrl.shape[1]):
            c.ctrl[world, a] = 0.0
        actuator_qfrc(t, c, ts, e, q, qd, world, p.substep_dt)


@wp.func
def mass_center(m: ModelArrays, e: EnvArrays, body_x: wp.array2d(dtype=wp.transform), world: int):
    """Mass center [m] of all bodies at frames ``body_x``: sum m_b xipos_b / sum m_b
    (Gymnasium's humanoid ``mass_center``)."""
    msum = float(0.0)
    c = wp.vec3(0.0)
    for b in range(body_x.shape[1]):
        mb = e.body_mass[world, b]
        c += mb * wp.transform_point(body_x[world, b], m.body_com[world, b])
        msum += mb
    if msum > 0.0:
        c = c / msum
    return c


@wp.func
def rewarded_xy(m: ModelArrays, e: EnvArrays, p: TaskParams, q: wp.array2d(dtype=float),
                qd: wp.array2d(dtype=float), body_q: wp.array2d(dtype=wp.transform), world: int, stale: float):
    """The position whose change is the forward reward: qpos[0] (rootx), qpos[0:2] (Swimmer's
    slide joints, ``planar_xy``), the xy of the main body's frame (Ant: data.body(main_body).xpos[:2]) or of the mass center (Humanoid:
    ``body_q`` the frames to read it at). Gymnasium reads xpos after mj_step, where it is the
    kinematics of the last substep's start (mj_step integrates after its forward pass):
    ``stale`` = that substep's dt moves a free root body back to it (x - dt v, exact for
    Euler's position update); 0 after a reset (set_state runs mj_forward)."""
    if p.mass_center != 0:
        c = mass_center(m, e, body_q, world)
        return wp.vec2(c[0], c[1])
    if p.main_body >= 0:
        if p.main_body_is_root != 0:
            return wp.vec2(qpos(e, q, world, 0) - stale * qd[world, 0], qpos(e, q, world, 1) - stale * qd[world, 1])
        x = wp.transform_get_translation(body_q[world, p.main_body])
        return wp.vec2(x[0], x[1])
    if p.planar_xy != 0:
        return wp.vec2(qpos(e, q, world, 0), qpos(e, q, world, 1))
    return wp.vec2(qpos(e, q, world, 0), 0.0)


@wp.func
def constraint_force_dof0(s: Scratch, ts: TreeScratch, p: TaskParams, world: int):
    """MuJoCo's qfrc_constraint[0] of the last substep: J^T lambda / dt over the joint rows and
    the active contact rows (the converged impulse is dt times MuJoCo's constraint force)."""
    row0 = contact_row0(s)
    f = float(0.0)
    if ts.jac.shape[2] > 0:
        for r in range(row0):
            f += ts.jac[world, r, 0] * s.lam[world, r]
        if s.contact_key.shape[1] > 0:
            for r in range(row0, row0 + 3 * active_contacts(s, world)):
                f += ts.jac[world, r, 0] * s.lam[world, r]
    return f / p.substep_dt


@wp.func
def external_contact_forces(m: ModelArrays, t: TreeArrays, s: Scratch, e: EnvArrays, p: TaskParams, world: int):
    """MuJoCo's cfrc_ext of bodies 1.. (e.cfrc, (B, 6): torque [N m] then force [N], about the
    subtree COM of the body's tree root): the contact impulses of the last substep over dt,
    each row's J^T lambda on its bodies, at the substep-start poses the rows were built at."""
    nb = e.cfrc.shape[1]
    for b in range(nb):
        for k in range(6):
            e.cfrc[world, b, k] = 0.0
    if s.contact_key.shape[1] == 0:
        return
    row0 = contact_row0(s)
    inv_dt = 1.0 / p.substep_dt
    for r in range(row0, row0 + 3 * active_contacts(s, world)):
        row = s.rows[world, r]
        lam = s.lam[world, r] * inv_dt
        for side in range(2):
            b = int(row.body_a)
            lin = wp.vec3(row.ja_lin)
            ang = wp.vec3(row.ja_ang)
            if side == 1:
                b = row.body_b
                lin = row.jb_lin
                ang = row.jb_ang
            if b >= 0:
                f = lin * lam
                # Torque about the body's COM -> about its tree root's subtree COM.
                root = t.body_root[b]
                msum = float(0.0)
                c = wp.vec3(0.0)
                for k in range(nb):
                    inv_mass = m.body_inv_mass[world, k]
                    if t.body_root[k] == root and inv_mass > 0.0:
                        mk = 1.0 / inv_mass
                        msum += mk
                        c += mk * s.com[world, k]
                if msum > 0.0:
                    c = c / msum
                tau = ang * lam + wp.cross(s.com[world, b] - c, f)
                for k in range(3):
                    e.cfrc[world, b, k] = e.cfrc[world, b, k] + tau[k]
                    e.cfrc[world, b, 3 + k] = e.cfrc[world, b, 3 + k] + f[k]


@wp.func
def actuator_qfrc(t: TreeArrays, c: ControlArrays, ts: TreeScratch, e: EnvArrays, q: wp.array2d(dtype=float),
                  qd: wp.array2d(dtype=float), world: int, dt: float):
    """MuJoCo's qfrc_actuator into e.qfrc_actuator[world] (NV,) at state (q, qd) and controls
    c.ctrl: the solver's own actuator law (dynamics.actuator_forces: gain clamp(ctrl) + bias .
    (1, length, velocity), clamped, times the gear) on the step scratch (ts.u, ts.qfrc and the
    implicit terms, which every step sets afresh before use). Joint transmissions only (make_vec
    refuses tendon-driven actuators for the tasks that observe this)."""
    nv = e.qfrc_actuator.shape[1]
    for d in range(nv):
        ts.u[world, d] = qd[world, d]
        ts.qfrc[world, d] = 0.0
    # No activations here (q stands in for State.act): the tasks' actuators have dyntype none.
    actuator_forces(t, c, ts, q, world, dt, False, False, False, q)
    for d in range(nv):
        e.qfrc_actuator[world, d] = ts.qfrc[world, d]


@wp.func
def root_com(m: ModelArrays, t: TreeArrays, e: EnvArrays, body_x: wp.array2d(dtype=wp.transform), world: int,
             root: int):
    """MuJoCo's subtree_com of tree root ``root``: the mass center of the bodies of its tree."""
    msum = float(0.0)
    c = wp.vec3(0.0)
    for b in range(body_x.shape[1]):
        if t.body_root[b] == root:
            mb = e.body_mass[world, b]
            c += mb * wp.transform_point(body_x[world, b], m.body_com[world, b])
            msum += mb
    if msum > 0.0:
        c = c / msum
    return c


@wp.func
def com_based_obs(m: ModelArrays, t: TreeArrays, e: EnvArrays, p: TaskParams,
                  body_x: wp.array2d(dtype=wp.transform), body_v: wp.array2d(dtype=wp.spatial_vector),
                  world: int, o: int):
    """MuJoCo's cinert[1:] (10 per body: the inertia about the tree root's subtree COM c in
    world axes, xx yy zz xy xz yz, then m (COM - c), m) and cvel[1:] (6 per body: angular
    velocity, then the velocity of the body's point at c) from frames ``body_x`` and (COM
    linear, angular) velocities ``body_v``, into e.obs[world, o:]; returns the next column."""
    nb = body_x.shape[1]
    if p.include_cinert != 0:
        for b in range(nb):
            c = root_com(m, t, e, body_x, world, t.body_root[b])
            x = body_x[world, b]
            r = wp.quat_to_matrix(wp.transform_get_rotation(x))
            inertia = r * m.body_inertia[world, b] * wp.transpose(r)
            mb = e.body_mass[world, b]
            dif = wp.transform_point(x, m.body_com[world, b]) - c
            e.obs[world, o + 0] = inertia[0, 0] + mb * (dif[1] * dif[1] + dif[2] * dif[2])
            e.obs[world, o + 1] = inertia[1, 1] + mb * (dif[0] * dif[0] + dif[2] * dif[2])
            e.obs[world, o + 2] = inertia[2, 2] + mb * (dif[0] * dif[0] + dif[1] * dif[1])
            e.obs[world, o + 3] = inertia[0, 1] - mb * dif[0] * dif[1]
            e.obs[world, o + 4] = inertia[0, 2] - mb * dif[0] * dif[2]
            e.obs[world, o + 5] = inertia[1, 2] - mb * dif[1] * dif[2]
            for k in range(3):
                e.obs[world, o + 6 + k] = mb * dif[k]
            e.obs[world, o + 9] = mb
            o += 10
    if p.include_cvel != 0:
        for b in range(nb):
            c = root_com(m, t, e, body_x, world, t.body_root[b])
            com = wp.transform_point(body_x[world, b], m.body_com[world, b])
            v = wp.spatial_top(body_v[world, b])
            w = wp.spatial_bottom(body_v[world, b])
            lin = v + wp.cross(w, c - com)
            for k in range(3):
                e.obs[world, o + k] = w[k]
                e.obs[world, o + 3 + k] = lin[k]
            o += 6
    return o


@wp.kernel(enable_backward=False)
def snapshot_state(q: wp.array2d(dtype=float), qd: wp.array2d(dtype=float), q_prev: wp.array2d(dtype=float),
                   qd_prev: wp.array2d(dtype=float)):
    """The state before the last substep of an env step (Humanoid: MuJoCo's com-based
    quantities after mj_step are those of the last substep's start)."""
    world = wp.tid()
    for k in range(q.shape[1]):
        q_prev[world, k] = q[world, k]
    for d in range(qd.shape[1]):
        qd_prev[world, d] = qd[world, d]


@wp.kernel(enable_backward=False)
def refresh_rewarded_xy(m: ModelArrays, e: EnvArrays, p: TaskParams, q: wp.array2d(dtype=float),
                        qd: wp.array2d(dtype=float), body_q: wp.array2d(dtype=wp.transform),
                        worlds: wp.array(dtype=int)):
    """``xy_before`` of ``worlds`` from their current state (VecEnv.set_state: a new state is
    stepped from, as after a reset; forwarded, so ``stale`` is 0)."""
    world = worlds[wp.tid()]
    e.xy_before[world] = rewarded_xy(m, e, p, q, qd, body_q, world, 0.0)


@functools.cache
def make_env_kernels(task: int):
    """(pre_step, post_step, reset, observe) kernels specialized to ``task`` (TASK_*)."""
    # HumanoidStandup-v5 observes and steps as Humanoid-v5; only its reward differs.
    humanoid = task == TASK_HUMANOID or task == TASK_HUMANOID_STANDUP

    @wp.func
    def observe(m: ModelArrays, t: TreeArrays, s: Scratch, ts: TreeScratch, e: EnvArrays, p: TaskParams,
                q: wp.array2d(dtype=float), qd: wp.array2d(dtype=float), body_x: wp.array2d(dtype=wp.transform),
                body_v: wp.array2d(dtype=wp.spatial_vector), world: int):
        """Gymnasium's _get_obs into e.obs[world]; ``body_x`` / ``body_v``: the body frames
        and velocities MuJoCo's com-based quantities are at (Humanoid)."""
        nq = q.shape[1]
        nv = qd.shape[1]
        o = int(0)
        if wp.static(task == TASK_PUSHER):
            # qpos[:7], qvel[:7], then the xpos of tips_arm, object and goal (``body_x``).
            for i in range(7):
                e.obs[world, i] = qpos(e, q, world, i)
                e.obs[world, 7 + i] = qd[world, i]
            tip = wp.transform_get_translation(body_x[world, p.fingertip_body])
            obj = wp.transform_get_translation(body_x[world, p.target_body])
            goal = wp.transform_get_translation(body_x[world, p.goal_body])
            for k in range(3):
                e.obs[world, 14 + k] = tip[k]
                e.obs[world, 17 + k] = obj[k]
                e.obs[world, 20 + k] = goal[k]
        elif wp.static(task == TASK_REACHER):
            # cos, sin of the two arm angles, the target's qpos, the arm's qvel, and the
            # fingertip minus the target (body frames ``body_x``), x and y.
            for i in range(2):
                e.obs[world, i] = wp.cos(qpos(e, q, world, i))
                e.obs[world, 2 + i] = wp.sin(qpos(e, q, world, i))
                e.obs[world, 4 + i] = qpos(e, q, world, nq - 2 + i)
                e.obs[world, 6 + i] = qd[world, i]
            vec = wp.transform_get_translation(body_x[world, p.fingertip_body]) - wp.transform_get_translation(
                body_x[world, p.target_body])
            e.obs[world, 8] = vec[0]
            e.obs[world, 9] = vec[1]
        elif wp.static(task == TASK_INVERTED_DOUBLE_PENDULUM):
            e.obs[world, 0] = qpos(e, q, world, 0)
            for i in range(1, nq):
                e.obs[world, i] = wp.sin(qpos(e, q, world, i))
                e.obs[world, nq - 1 + i] = wp.cos(qpos(e, q, world, i))
            o = 2 * nq - 1
            for d in range(nv):
                e.obs[world, o + d] = wp.clamp(qd[world, d], -10.0, 10.0)
            e.obs[world, o + nv] = wp.clamp(e.qfrc_constraint0[world], -10.0, 10.0)
        else:
            for i in range(p.skip_qpos, nq):
                e.obs[world, o] = qpos(e, q, world, i)
                o += 1
            for d in range(nv):
                e.obs[world, o] = wp.clamp(qd[world, d], -p.vel_clip, p.vel_clip)
                o += 1
            if wp.static(task == TASK_ANT):
                if p.include_cfrc != 0:
                    for b in range(e.cfrc.shape[1]):
                        for k in range(6):
                            e.obs[world, o] = wp.clamp(e.cfrc[world, b, k], p.contact_lo, p.contact_hi)
                            o += 1
            if wp.static(humanoid):
                o = com_based_obs(m, t, e, p, body_x, body_v, world, o)
                if p.include_qfrc_actuator != 0:
                    for d in range(6, nv):
                        e.obs[world, o] = e.qfrc_actuator[world, d]
                        o += 1
                if p.include_cfrc != 0:
                    for b in range(e.cfrc.shape[1]):
                        for k in range(6):
                            e.obs[world, o] = e.cfrc[world, b, k]
                            o += 1

    @wp.func
    def finite_state(q: wp.array2d(dtype=float), qd: wp.array2d(dtype=float), world: int):
        ok = bool(True)
        for i in range(q.shape[1]):
            if not wp.isfinite(q[world, i]):
                ok = False
        for d in range(qd.shape[1]):
            if not wp.isfinite(qd[world, d]):
                ok = False
        return ok

    @wp.func
    def evaluate(m: ModelArrays, t: TreeArrays, s: Scratch, ts: TreeScratch, c: ControlArrays, e: EnvArrays,
                 p: TaskParams, q: wp.array2d(dtype=float), qd: wp.array2d(dtype=float),
                 body_q: wp.array2d(dtype=wp.transform), world: int):
        """Observation, reward, termination and info terms after a step (Gymnasium's step)."""
        nu = e.actions.shape[1]
        ctrl_sq = float(0.0)
        for a in range(nu):
            ctrl_sq += e.actions[world, a] * e.actions[world, a]
        ctrl_cost = p.ctrl_weight * ctrl_sq
        if wp.static(humanoid):
            # MuJoCo's kinematics, com-based quantities and actuator forces after mj_step are
            # those of the last substep's start (the env's snapshot of that state).
            forward_kinematics(t, ts, e.q_prev, e.body_prev, world)
            tree_motion(m, t, ts, e.qd_prev, e.body_prev, e.body_qd_prev, world, m.gravity[world], s.com, False)
            actuator_qfrc(t, c, ts, e, e.q_prev, e.qd_prev, world, p.substep_dt)
        xy = wp.vec2(0.0)
        if wp.static(humanoid):
            xy = rewarded_xy(m, e, p, q, qd, e.body_prev, world, 0.0)
        else:
            xy = rewarded_xy(m, e, p, q, qd, body_q, world, p.substep_dt)
        before = e.xy_before[world]
        e.xy_before[world] = xy
        vx = (xy[0] - before[0]) / p.dt
        vy = (xy[1] - before[1]) / p.dt
        reward = float(0.0)
        terminated = bool(False)
        if wp.static(task == TASK_INVERTED_DOUBLE_PENDULUM):
            e.qfrc_constraint0[world] = constraint_force_dof0(s, ts, p, world)
        if wp.static(task == TASK_ANT or humanoid):
            external_contact_forces(m, t, s, e, p, world)
        if wp.static(task == TASK_INVERTED_DOUBLE_PENDULUM or task == TASK_REACHER or task == TASK_PUSHER):
            # Gymnasium reads xpos / site_xpos after mj_step: the kinematics of the last
            # substep's start, q - dt qd for these hinge and slide joints (Euler's position
            # update), into e.body_prev for the observation and the reward.
            for i in range(q.shape[1]):
                e.q_prev[world, i] = q[world, i] - p.substep_dt * qd[world, i]
            forward_kinematics(t, ts, e.q_prev, e.body_prev, world)
        if wp.static(humanoid or task == TASK_REACHER or task == TASK_PUSHER):
            observe(m, t, s, ts, e, p, q, qd, e.body_prev, e.body_qd_prev, world)
        else:
            observe(m, t, s, ts, e, p, q, qd, body_q, e.body_qd_prev, world)
        if wp.static(task == TASK_REACHER):
            # Gymnasium v5's reward after the step: -|fingertip - target| (3D) weighted, minus
            # the control cost.
            vec = wp.transform_get_translation(e.body_prev[world, p.fingertip_body]) - wp.transform_get_translation(
                e.body_prev[world, p.target_body])
            dist = -wp.length(vec) * p.dist_weight
            reward = dist - ctrl_cost
            e.info[world, INFO_REWARD_DIST] = dist
            e.info[world, INFO_REWARD_CTRL] = -ctrl_cost
        if wp.static(task == TASK_PUSHER):
            # Gymnasium v5's reward after the step: -|object - tips_arm| weighted (near), -|object
            # - goal| weighted (dist), minus the control cost.
            obj = wp.transform_get_translation(e.body_prev[world, p.target_body])
            near = -wp.length(obj - wp.transform_get_translation(e.body_prev[world, p.fingertip_body])) * p.near_weight
            dist = -wp.length(obj - wp.transform_get_translation(e.body_prev[world, p.goal_body])) * p.dist_weight
            reward = dist - ctrl_cost + near
            e.info[world, INFO_REWARD_DIST] = dist
            e.info[world, INFO_REWARD_CTRL] = -ctrl_cost
            e.info[world, INFO_REWARD_NEAR] = near
        if wp.static(task == TASK_INVERTED_PENDULUM):
            ok = bool(True)
            for k in range(e.obs.shape[1]):
                if not wp.isfinite(e.obs[world, k]):
                    ok = False
            terminated = (not ok) or wp.abs(e.obs[world, 1]) > 0.2
            if not terminated:
                reward = 1.0
            e.info[world, INFO_REWARD_SURVIVE] = reward
        if wp.static(task == TASK_INVERTED_DOUBLE_PENDULUM):
            tip = wp.transform_point(e.body_prev[world, p.site_body], p.site_pos)
            x = tip[0]
            y = tip[2]
            terminated = y <= 1.0
            v1 = qd[world, 1]
            v2 = qd[world, 2]
            dist_penalty = 0.01 * x * x + (y - 2.0) * (y - 2.0)
            vel_penalty = 1.0e-3 * v1 * v1 + 5.0e-3 * v2 * v2
            alive = float(0.0)
            if not terminated:
                alive = p.healthy_reward
            reward = alive - dist_penalty - vel_penalty
            e.info[world, INFO_REWARD_SURVIVE] = alive
            e.info[world, INFO_DISTANCE_PENALTY] = -dist_penalty
            e.info[world, INFO_VELOCITY_PENALTY] = -vel_penalty
        if wp.static(task == TASK_HALF_CHEETAH or task == TASK_SWIMMER):
            forward = p.forward_weight * vx
            reward = forward - ctrl_cost
            e.info[world, INFO_X_POSITION] = xy[0]
            e.info[world, INFO_X_VELOCITY] = vx
            e.info[world, INFO_REWARD_FORWARD] = forward
            e.info[world, INFO_REWARD_CTRL] = -ctrl_cost
            if wp.static(task == TASK_SWIMMER):
                e.info[world, INFO_Y_POSITION] = xy[1]
                e.info[world, INFO_Y_VELOCITY] = vy
                e.info[world, INFO_DISTANCE_FROM_ORIGIN] = wp.length(xy)
        if wp.static(task == TASK_HOPPER or task == TASK_WALKER2D or task == TASK_ANT):
            healthy = bool(True)
            if wp.static(task == TASK_ANT):
                z = qpos(e, q, world, 2)
                healthy = finite_state(q, qd, world) and z >= p.z_lo and z <= p.z_hi
            else:
                z = qpos(e, q, world, 1)
                angle = qpos(e, q, world, 2)
                healthy = z > p.z_lo and z < p.z_hi and angle > p.angle_lo and angle < p.angle_hi
                if wp.static(task == TASK_HOPPER):
                    # state_vector()[2:]: qpos[2:] then qvel.
                    for i in range(2, q.shape[1]):
                        v = qpos(e, q, world, i)
                        if not (v > p.state_lo and v < p.state_hi):
                            healthy = False
                    for d in range(qd.shape[1]):
                        v = qd[world, d]
                        if not (v > p.state_lo and v < p.state_hi):
                            healthy = False
            survive = float(0.0)
            if healthy:
                survive = p.healthy_reward
            forward = p.forward_weight * vx
            contact_cost = float(0.0)
            if wp.static(task == TASK_ANT):
                sq = float(0.0)
                for b in range(e.cfrc.shape[1]):
                    for k in range(6):
                        f = wp.clamp(e.cfrc[world, b, k], p.contact_lo, p.contact_hi)
                        sq += f * f
                contact_cost = p.contact_weight * sq
                e.info[world, INFO_Y_VELOCITY] = vy
                e.info[world, INFO_REWARD_CONTACT] = -contact_cost
            reward = forward + survive - ctrl_cost - contact_cost
            terminated = (not healthy) and p.terminate_when_unhealthy != 0
            e.info[world, INFO_X_POSITION] = qpos(e, q, world, 0)
            e.info[world, INFO_X_VELOCITY] = vx
            e.info[world, INFO_REWARD_FORWARD] = forward
            e.info[world, INFO_REWARD_CTRL] = -ctrl_cost
            e.info[world, INFO_REWARD_SURVIVE] = survive
        if wp.static(task == TASK_HUMANOID_STANDUP):
            # Gymnasium's: (qpos[2] - 0) / the model timestep, minus the control cost and the
            # clipped impact cost of cfrc_ext, plus 1; never terminated.
            z = qpos(e, q, world, 2)
            linup = p.forward_weight * z / p.substep_dt
            sq = float(0.0)
            for b in range(e.cfrc.shape[1]):
                for k in range(6):
                    sq += e.cfrc[world, b, k] * e.cfrc[world, b, k]
            impact = wp.clamp(p.contact_weight * sq, p.cost_lo, p.cost_hi)
            reward = linup - ctrl_cost - impact + 1.0
            e.info[world, INFO_X_POSITION] = qpos(e, q, world, 0)
            e.info[world, INFO_Y_POSITION] = qpos(e, q, world, 1)
            e.info[world, INFO_Z_DISTANCE] = z - e.q0[e.qpos_index[2]]
            e.info[world, INFO_REWARD_FORWARD] = linup
            e.info[world, INFO_REWARD_CTRL] = -ctrl_cost
            e.info[world, INFO_REWARD_CONTACT] = -impact
        if wp.static(task == TASK_HUMANOID):
            z = qpos(e, q, world, 2)
            healthy = z > p.z_lo and z < p.z_hi
            survive = float(0.0)
            if healthy:
                survive = p.healthy_reward
            forward = p.forward_weight * vx
            sq = float(0.0)
            for b in range(e.cfrc.shape[1]):
                for k in range(6):
                    sq += e.cfrc[world, b, k] * e.cfrc[world, b, k]
            contact_cost = wp.clamp(p.contact_weight * sq, p.cost_lo, p.cost_hi)
            reward = forward + survive - (ctrl_cost + contact_cost)
            terminated = (not healthy) and p.terminate_when_unhealthy != 0
            x0 = qpos(e, q, world, 0)
            y0 = qpos(e, q, world, 1)
            e.info[world, INFO_X_POSITION] = x0
            e.info[world, INFO_Y_POSITION] = y0
            e.info[world, INFO_DISTANCE_FROM_ORIGIN] = wp.sqrt(x0 * x0 + y0 * y0)
            e.info[world, INFO_X_VELOCITY] = vx
            e.info[world, INFO_Y_VELOCITY] = vy
            e.info[world, INFO_REWARD_FORWARD] = forward
            e.info[world, INFO_REWARD_CTRL] = -ctrl_cost
            e.info[world, INFO_REWARD_SURVIVE] = survive
            e.info[world, INFO_REWARD_CONTACT] = -contact_cost
        e.reward[world] = reward
        e.terminated[world] = terminated
        e.elapsed[world] = e.elapsed[world] + 1
        e.truncated[world] = p.max_steps > 0 and e.elapsed[world] >= p.max_steps

    @wp.kernel(enable_backward=False, module="unique")
    def pre_step(e: EnvArrays, p: TaskParams, actions: wp.array2d(dtype=float), ctrl: wp.array2d(dtype=float),
                 q: wp.array2d(dtype=float), body_q: wp.array2d(dtype=wp.transform)):
        """Actions into the controls (MuJoCo's data.ctrl: the solver clamps them to ctrlrange,
        the control cost reads them unclamped, as Gymnasium's does)."""
        world = wp.tid()
        for a in range(actions.shape[1]):
            e.actions[world, a] = actions[world, a]
            ctrl[world, a] = actions[world, a]

    @wp.kernel(enable_backward=False, module="unique")
    def post_step(m: ModelArrays, t: TreeArrays, s: Scratch, ts: TreeScratch, c: ControlArrays, e: EnvArrays,
                  p: TaskParams, q: wp.array2d(dtype=float), qd: wp.array2d(dtype=float),
                  body_q: wp.array2d(dtype=wp.transform), body_qd: wp.array2d(dtype=wp.spatial_vector), mode: int,
                  seed: int):
        """After the physics: NEXT_STEP worlds flagged at the previous step are reset instead
        (their physics step is discarded, reward 0, not done), the others evaluated; SAME_STEP
        worlds that finish are reset at once, their last observation kept in e.final_obs."""
        world = wp.tid()
        if mode == 0 and e.needs_reset[world]:
            reset_world(m, t, s, ts, c, e, p, q, qd, body_q, body_qd, world, seed)
            observe(m, t, s, ts, e, p, q, qd, body_q, body_qd, world)
            return
        evaluate(m, t, s, ts, c, e, p, q, qd, body_q, world)
        done = e.terminated[world] or e.truncated[world]
        if mode == 0:
            e.needs_reset[world] = done
        if mode == 1 and done:
            for k in range(e.obs.shape[1]):
                e.final_obs[world, k] = e.obs[world, k]
            term = e.terminated[world]
            trunc = e.truncated[world]
            reward = e.reward[world]
            reset_world(m, t, s, ts, c, e, p, q, qd, body_q, body_qd, world, seed)
            observe(m, t, s, ts, e, p, q, qd, body_q, body_qd, world)
            e.terminated[world] = term
            e.truncated[world] = trunc
            e.reward[world] = reward

    @wp.kernel(enable_backward=False, module="unique")
    def reset(m: ModelArrays, t: TreeArrays, s: Scratch, ts: TreeScratch, c: ControlArrays, e: EnvArrays,
              p: TaskParams, q: wp.array2d(dtype=float), qd: wp.array2d(dtype=float),
              body_q: wp.array2d(dtype=wp.transform), body_qd: wp.array2d(dtype=wp.spatial_vector),
              mask: wp.array(dtype=wp.bool), restart: int, seed: int):
        """Reset the worlds where mask (every world where mask is empty); ``restart``: start the
        noise counter of those worlds over (a new seed)."""
        world = wp.tid()
        if mask.shape[0] > 0:
            if not mask[world]:
                return
        if restart != 0:
            e.episode[world] = 0
        reset_world(m, t, s, ts, c, e, p, q, qd, body_q, body_qd, world, seed)
        observe(m, t, s, ts, e, p, q, qd, body_q, body_qd, world)

    return pre_step, post_step, reset


@wp.struct
class Nominal:
    """The model's parameters before randomization (world 0 at build time: all worlds equal)."""

    mass: wp.array(dtype=float)  # (B,) [kg]
    inertia: wp.array(dtype=wp.mat33)  # (B,) body frame about the COM [kg m^2]
    inv_mass: wp.array(dtype=float)  # (B,) the build's inverses (bitwise kept where a factor is 1)
    inv_inertia: wp.array(dtype=wp.mat33)  # (B,)
    com: wp.array(dtype=wp.vec3)  # (B,) COM in the body frame [m]
    damping: wp.array(dtype=float)  # (NV,) [N m s/rad or N s/m]
    gain: wp.array(dtype=float)  # (NU,) actuator gain (force per unit ctrl, before the gear)
    gravity: wp.vec3  # [m/s^2]
    pair_mu: wp.array(dtype=float)  # (P,) Coulomb coefficient of each candidate pair
    reach: wp.array(dtype=float)  # (S,) shape reach about its body's COM [m] (ModelArrays.shape_reach)


RAND_DAMPING = 0
RAND_GAIN = 1
RAND_GRAVITY = 2
RAND_FRICTION = 3
RAND_COLUMNS = 4


@wp.struct
class RandomRanges:
    """The U(lo, hi) range of each randomized factor (vec2: lo, hi)."""

    mass: wp.vec2  # factor on each body's mass (and its inertia: uniform density)
    damping: wp.vec2  # factor on every dof's damping
    gain: wp.vec2  # factor on every actuator's gain
    gravity: wp.vec2  # factor on the gravity vector
    inertia: wp.vec2  # factor on each body's inertia alone (after the mass factor)
    com: wp.vec2  # offset [m] of each body's COM, per body-frame axis
    friction: wp.vec2  # factor on every candidate pair's Coulomb coefficient


@wp.struct
class RandomFactors:
    """The drawn factors of each world: per body (W, B) mass, inertia and COM offset, per world
    (W, RAND_COLUMNS) damping, gain, gravity and friction."""

    mass: wp.array2d(dtype=float)
    inertia: wp.array2d(dtype=float)
    com: wp.array2d(dtype=wp.vec3)
    world: wp.array2d(dtype=float)


@wp.kernel(enable_backward=False)
def randomize_worlds(m: ModelArrays, t: TreeArrays, body_mass: wp.array2d(dtype=float), n: Nominal,
                     mask: wp.array(dtype=wp.bool), seed: int, r: RandomRanges, f: RandomFactors, world_offset: int):
    """Draw per-world factors U(lo, hi) (from (seed, world): independent of the world count)
    and set each masked world's parameters from the nominal ones, with the derived ones:

    * body b: mass = f_m m0, inertia = (f_m f_i) I0 (f_m alone: uniform density), COM = c0 +
      offset (body frame); inverse mass and inverse inertia follow, and the reach of the body's
      shapes about the moved COM (the speculative contact margin: radius + |shape origin - COM|);
    * every dof's damping, every actuator's gain, the gravity vector and every candidate pair's
      Coulomb coefficient by one factor each.

    The draws are in a fixed order (masses, damping, gain, gravity, inertias, COM offsets,
    friction), so a range of (1, 1) (offsets (0, 0)) leaves its parameter bitwise nominal and
    the other factors what they were before that parameter could be randomized."""
    world = wp.tid()
    if mask.shape[0] > 0:
        if not mask[world]:
            return
    rng = wp.rand_init(seed, world + world_offset)  # the global index (a shard's worlds draw as in one batch)
    nb = n.mass.shape[0]
    for b in range(nb):
        f.mass[world, b] = wp.randf(rng, r.mass[0], r.mass[1])
    fd = wp.randf(rng, r.damping[0], r.damping[1])
    fg = wp.randf(rng, r.gain[0], r.gain[1])
    fgrav = wp.randf(rng, r.gravity[0], r.gravity[1])
    for b in range(nb):
        f.inertia[world, b] = wp.randf(rng, r.inertia[0], r.inertia[1])
    for b in range(nb):
        ox = wp.randf(rng, r.com[0], r.com[1])
        oy = wp.randf(rng, r.com[0], r.com[1])
        oz = wp.randf(rng, r.com[0], r.com[1])
        f.com[world, b] = wp.vec3(ox, oy, oz)
    ff = wp.randf(rng, r.friction[0], r.friction[1])
    for b in range(nb):
        if m.body_inv_mass[world, b] > 0.0:  # bodies welded to the world stay static
            fm = f.mass[world, b]
            fi = fm * f.inertia[world, b]
            mass = fm * n.mass[b]
            inertia = fi * n.inertia[b]
            body_mass[world, b] = mass
            m.body_inertia[world, b] = inertia
            # A factor of 1 keeps the build's inverse (computed in float64 there), so an
            # unrandomized body is bitwise a fresh build's.
            if fm == 1.0:
                m.body_inv_mass[world, b] = n.inv_mass[b]
            else:
                m.body_inv_mass[world, b] = 1.0 / mass
            if fi == 1.0:
                m.body_inv_inertia[world, b] = n.inv_inertia[b]
            else:
                m.body_inv_inertia[world, b] = wp.inverse(inertia)
            m.body_com[world, b] = n.com[b] + f.com[world, b]
    moved = r.com[0] != 0.0 or r.com[1] != 0.0
    for k in range(n.reach.shape[0]):
        b = m.shape_body[k]
        reach = n.reach[k]
        if moved and b >= 0:
            reach = m.shape_radius[k] + wp.length(wp.transform_get_translation(m.shape_X[k]) - m.body_com[world, b])
        m.shape_reach[world, k] = reach
    f.world[world, RAND_DAMPING] = fd
    f.world[world, RAND_GAIN] = fg
    f.world[world, RAND_GRAVITY] = fgrav
    f.world[world, RAND_FRICTION] = ff
    for d in range(n.damping.shape[0]):
        t.dof_damping[world, d] = fd * n.damping[d]
    for a in range(n.gain.shape[0]):
        t.act_gain[world, a] = fg * n.gain[a]
    m.gravity[world] = fgrav * n.gravity
    for p in range(n.pair_mu.shape[0]):
        m.pair_mu[world, p] = ff * n.pair_mu[p]
