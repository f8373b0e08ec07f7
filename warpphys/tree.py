"""The joint-space (reduced-coordinate) description of an MJCF scene, for the reduced solver.

MuJoCo's own compiled tree is read as it is: bodies in topological order (parents first), the
joints of a body applied in order (a body may have several), generalized coordinates ``qpos``
(nq) and velocities ``qvel`` (nv) in MuJoCo's layout. One difference: quaternions in ``joint_q``
are (x, y, z, w) like everywhere in warpphys (MuJoCo stores w first); ``warpphys.oracle``
converts. Hinge and slide coordinates are MuJoCo's raw ``qpos`` (the joint rotates by
qpos - qpos0, as in MuJoCo).

Shapes: B bodies (MuJoCo bodies 1..nbody-1), NJ joints, NV dofs, NU actuators, NL limit rows,
NF friction-loss rows, NT tendons (NTL limit and NTF friction-loss rows); W worlds for the
per-world parameters. A fixed tendon's length is sum_k coef_k qpos_k over its joints (MuJoCo's
ten_length: the raw qpos, not qpos - qpos0); a spatial tendon's is its path through sites and
wrap geoms, computed on the device each step (warpphys/spatial.py, kernels/tendon.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import warp as wp

from .activation import activation_problems, build_activations, build_force_models, force_model_problems
from .equality import build_equalities
from .errors import SceneError
from .spatial import build_spatial, spatial_problems
from .kernels.arrays import TreeArrays, vec5

# MuJoCo joint type codes (mjtJoint) -> the device codes of kernels/constants.py.
MJ_FREE, MJ_BALL, MJ_SLIDE, MJ_HINGE = 0, 1, 2, 3
_QPOS_SIZE = {MJ_FREE: 7, MJ_BALL: 4, MJ_SLIDE: 1, MJ_HINGE: 1}
_DOF_SIZE = {MJ_FREE: 6, MJ_BALL: 3, MJ_SLIDE: 1, MJ_HINGE: 1}


def qpos_to_joint_q(mjm, qpos: np.ndarray) -> np.ndarray:
    """MuJoCo qpos (..., nq) -> warpphys joint_q (quaternions reordered to x, y, z, w)."""
    out = np.array(qpos, dtype=np.float64, copy=True)
    for j in range(mjm.njnt):
        t = int(mjm.jnt_type[j])
        if t in (MJ_FREE, MJ_BALL):
            a = int(mjm.jnt_qposadr[j]) + (3 if t == MJ_FREE else 0)
            out[..., a:a + 4] = np.concatenate([qpos[..., a + 1:a + 4], qpos[..., a:a + 1]], axis=-1)
    return out


def joint_q_to_qpos(mjm, joint_q: np.ndarray) -> np.ndarray:
    """warpphys joint_q (..., nq) -> MuJoCo qpos (quaternions back to w first)."""
    out = np.array(joint_q, dtype=np.float64, copy=True)
    for j in range(mjm.njnt):
        t = int(mjm.jnt_type[j])
        if t in (MJ_FREE, MJ_BALL):
            a = int(mjm.jnt_qposadr[j]) + (3 if t == MJ_FREE else 0)
            out[..., a:a + 4] = np.concatenate([joint_q[..., a + 3:a + 4], joint_q[..., a:a + 3]], axis=-1)
    return out


def _xyzw(q_wxyz) -> tuple:
    return (float(q_wxyz[1]), float(q_wxyz[2]), float(q_wxyz[3]), float(q_wxyz[0]))


@dataclass
class Tree:
    """Joint-space tree of one template world, replicated over W worlds on the device.

    Host copies (numpy) describe the structure; ``arrays`` is the kernel bundle (TreeArrays).
    """

    nq: int
    nv: int
    nu: int
    joint_names: list  # (NJ,) MuJoCo joint names
    actuator_names: list  # (NU,)
    dof_body: np.ndarray  # (NV,) warpphys body each dof moves
    dof_parent: np.ndarray  # (NV,) parent dof (-1: none), MuJoCo dof_parentid
    limit_joint: np.ndarray  # (NL,) joint index of each limit row
    friction_dof: np.ndarray  # (NF,) dof of each friction-loss row
    tendon_names: list  # (NT,) MuJoCo tendon names (fixed and spatial)
    tendon_jac: np.ndarray  # (NT, NV) fixed tendons' Jacobian (length = tendon_jac @ qpos; spatial rows 0)
    tendon_limit: np.ndarray  # (NTL,) tendon of each tendon limit row
    tendon_friction: np.ndarray  # (NTF,) tendon of each tendon friction-loss row
    q0: np.ndarray  # (nq,) initial joint_q (keyframe 0 or qpos0)
    qd0: np.ndarray  # (nv,) initial joint_qd
    integrator: str  # what the reduced solver does for the MJCF <option integrator>
    implicit_actuator_damping: bool  # actuator velocity gains in the implicit term (implicitfast)
    has_implicit_damping: bool  # some dof, tendon or actuator damping enters the implicit step
    ctrl_limited: np.ndarray  # (NU,) bool
    ctrl_range: np.ndarray  # (NU, 2)
    arrays: TreeArrays = field(repr=False, default=None)
    equality: object = field(repr=False, default=None)  # warpphys.equality.Equalities (names, rows)
    na: int = 0  # actuator activation states (MuJoCo's na; State.act is (W, na))
    act0: np.ndarray = field(repr=False, default=None)  # (na,) initial act (keyframe 0 or zeros)
    tendon_spatial: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))  # (NT,) spatial tendons
    ball_free_springs: int = 0  # ball and free joints with stiffness (their springs compiled in)
    gravcomp_bodies: int = 0  # bodies with gravcomp != 0 (gravity compensation compiled in)
    site_actuators: int = 0  # actuators with a site transmission (their wrenches compiled in)

    @property
    def spatial_tendons(self) -> int:
        return int(np.count_nonzero(self.tendon_spatial))

    @property
    def limit_rows(self) -> int:
        return int(self.limit_joint.shape[0])

    @property
    def friction_rows(self) -> int:
        return int(self.friction_dof.shape[0])

    @property
    def nt(self) -> int:
        return len(self.tendon_names)

    @property
    def tendon_rows(self) -> int:
        """Tendon limit plus tendon friction-loss rows."""
        return int(self.tendon_limit.shape[0] + self.tendon_friction.shape[0])

    @property
    def eq_count(self) -> int:
        """Equality constraints the reduced solver steps (active or not; 0 when disabled)."""
        return 0 if self.equality is None else len(self.equality.names)

    @property
    def equality_rows(self) -> int:
        """Equality-constraint rows (connect 3, weld 6, joint and tendon 1 each)."""
        return 0 if self.equality is None else int(self.equality.row_count)

    @property
    def row_count(self) -> int:
        """Joint-space rows before the contact rows: joint limits, dof friction, tendon limits,
        tendon friction, equalities."""
        return self.limit_rows + self.friction_rows + self.tendon_rows + self.equality_rows


def build_tree(m, world_count: int, device, source: str = "<mjcf>") -> Tree:
    """Read a compiled ``mujoco.MjModel`` into a Tree. Raises SceneError, naming the elements,
    for what the reduced solver does not support (ball-joint cone limits, spatial tendon
    wraps other than sites / pulleys / spheres / cylinders and spatial tendon armature,
    polynomial or plastic tendon springs, transmissions other than a joint or a fixed tendon,
    muscle, PID, DC-motor and user actuator dynamics, non-affine gains and biases,
    actuator-inherited damping / armature)."""
    import mujoco

    OBJ = mujoco.mjtObj

    def name(objtype, i, fallback):
        n = mujoco.mj_id2name(m, objtype, i)
        return n if n else fallback

    B, NJ, NV, NU = m.nbody - 1, m.njnt, m.nv, m.nu
    problems = []
    NT = int(m.ntendon)
    # Tendons: fixed ones (every wrap a joint) and spatial ones (sites, pulleys, sphere and
    # cylinder wrapping: warpphys/spatial.py) are simulated; what spatial.py cannot do is named.
    problems.extend(spatial_problems(m, lambda i: name(OBJ.mjOBJ_TENDON, i, f"#{i}")))
    for i in range(NT):
        tn = name(OBJ.mjOBJ_TENDON, i, f"#{i}")
        if np.any(m.tendon_stiffnesspoly[i] != 0) or np.any(m.tendon_dampingpoly[i] != 0):
            problems.append(f"tendon {tn!r}: polynomial stiffness or damping {m.tendon_stiffnesspoly[i].tolist()},"
                            f" {m.tendon_dampingpoly[i].tolist()} (supported: linear, the first coefficient)")
        if m.tendon_plasticadr[i] >= 0:
            problems.append(f"tendon {tn!r}: springyield {float(m.tendon_springyield[i])} (plastic springs are"
                            " not simulated)")
        if m.tendon_actfrclimited[i]:
            problems.append(f"tendon {tn!r}: actuatorfrcrange {m.tendon_actfrcrange[i].tolist()} (supported:"
                            " per-actuator forcerange)")
    act_dof = np.full(NU, -1, np.int32)
    act_tendon = np.full(NU, -1, np.int32)
    act_site = np.full(NU, -1, np.int32)
    for a in range(NU):
        an = name(OBJ.mjOBJ_ACTUATOR, a, f"#{a}")
        trn = int(m.actuator_trntype[a])
        j = int(m.actuator_trnid[a, 0])
        if m.actuator_damping[a] != 0 or m.actuator_armature[a] != 0 or np.any(m.actuator_dampingpoly[a] != 0):
            problems.append(f"actuator {an!r}: damping {float(m.actuator_damping[a])} / armature"
                            f" {float(m.actuator_armature[a])} (actuator-inherited damping and armature are not"
                            " simulated: put them on the joint or tendon)")
        if trn == int(mujoco.mjtTrn.mjTRN_TENDON):
            act_tendon[a] = j
        elif trn == int(mujoco.mjtTrn.mjTRN_SITE):
            # A wrench gear[0:3] force, gear[3:6] torque in the site's frame (kernels/dynamics.py
            # site_actuator_forces): its length is 0 without a refsite, so only forces that read
            # neither length nor velocity are exact here.
            act_site[a] = j
            why = []
            if int(m.actuator_trnid[a, 1]) >= 0:
                why.append("a refsite (the site's displacement as length)")
            if int(m.actuator_gaintype[a]) != 0 or int(m.actuator_dyntype[a]) == 4:
                why.append("a gain other than fixed")
            if int(m.actuator_biastype[a]) != 0 and np.any(m.actuator_biasprm[a, 1:3] != 0):
                why.append("a bias with length or velocity terms")
            if why:
                problems.append(f"actuator {an!r}: site transmission with " + ", ".join(why) + " (supported: a"
                                " wrench at a site with a fixed gain and a constant bias)")
        elif trn != int(mujoco.mjtTrn.mjTRN_JOINT) or m.jnt_type[j] not in (MJ_HINGE, MJ_SLIDE):
            problems.append(f"actuator {an!r}: transmission {mujoco.mjtTrn(trn).name} (supported: a hinge or"
                            " slide joint, a tendon, a site)")
            continue
        else:
            act_dof[a] = int(m.jnt_dofadr[j])
        problems.extend(activation_problems(m, a, an))
        problems.extend(f"actuator {an!r}: {p}" for p in force_model_problems(m, a))
        if (act_tendon[a] >= 0 and int(m.opt.integrator) in (int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST),
                                                             int(mujoco.mjtIntegrator.mjINT_IMPLICIT))
                and int(m.actuator_gaintype[a]) in (1, 2)):
            problems.append(f"actuator {an!r}: a {'muscle' if int(m.actuator_gaintype[a]) == 2 else 'affine'} gain"
                            " on a tendon under implicitfast (its velocity derivative is not in the implicit step"
                            " yet; supported: on a joint, or the Euler integrator)")
        if act_site[a] < 0 and np.any(m.actuator_gear[a, 1:] != 0):
            problems.append(f"actuator {an!r}: gear {m.actuator_gear[a].tolist()} (a joint or tendon"
                            " transmission uses gear[0] only)")
    if problems:
        raise SceneError(f"{source}: not supported by the reduced solver: " + "; ".join(problems))

    integ = int(m.opt.integrator)
    IT = mujoco.mjtIntegrator
    if integ == int(IT.mjINT_EULER):
        integrator, act_implicit = ("euler (semi-implicit, joint damping implicit as in MuJoCo; tendon and actuator damping"
                                    " explicit, as MuJoCo's Euler)"), False
    elif integ == int(IT.mjINT_IMPLICITFAST):
        integrator, act_implicit = ("implicitfast (joint, tendon and actuator damping implicit; a tendon's J^T b J kept on"
                                    " the mass matrix's tree pattern, as MuJoCo)"), True
    elif integ == int(IT.mjINT_IMPLICIT):
        integrator, act_implicit = ("implicit converted to implicitfast (joint and actuator damping implicit;"
                                    " the Coriolis derivatives are left out)"), True
    else:
        integrator, act_implicit = (f"{IT(integ).name.removeprefix('mjINT_').lower()} converted to euler"
                                    " (semi-implicit, joint damping implicit)"), False

    # Bodies: frames relative to the parent at qpos0 (MuJoCo body_pos / body_quat).
    parent = np.array([int(m.body_parentid[i]) - 1 for i in range(1, m.nbody)], np.int32)
    body_last_dof = np.full(B, -1, np.int32)
    body_root = np.zeros(B, np.int32)
    for b in range(B):
        i = b + 1
        n = int(m.body_dofnum[i])
        body_last_dof[b] = int(m.body_dofadr[i]) + n - 1 if n > 0 else (body_last_dof[parent[b]] if parent[b] >= 0 else -1)
        body_root[b] = b if parent[b] < 0 else body_root[parent[b]]

    jnt_type = np.array([int(t) for t in m.jnt_type], np.int32)
    # <option><flag>: the disable bits that change the tree's dynamics (warpphys/mjcf.py's
    # DISABLE_POLICY lists every flag; gravity, contact and filterparent act on the Builder).
    DB = mujoco.mjtDisableBit
    off = lambda bit: bool(m.opt.disableflags & int(bit))  # noqa: E731
    no_constraint = off(DB.mjDSBL_CONSTRAINT)
    # Limits: one row per limited hinge or slide joint (the nearer side is the active one) and per
    # limited ball joint (a cone: the rotation angle at most max(range), as MuJoCo).
    limit_joint = np.array([j for j in range(NJ) if m.jnt_limited[j] and jnt_type[j] in (MJ_HINGE, MJ_SLIDE, MJ_BALL)
                            and not (no_constraint or off(DB.mjDSBL_LIMIT))], np.int32)
    friction_dof = np.array([d for d in range(NV) if m.dof_frictionloss[d] > 0
                             and not (no_constraint or off(DB.mjDSBL_FRICTIONLOSS))], np.int32)
    tlimit_ten = np.array([i for i in range(NT) if m.tendon_limited[i]
                           and not (no_constraint or off(DB.mjDSBL_LIMIT))], np.int32)
    tfriction_ten = np.array([i for i in range(NT) if m.tendon_frictionloss[i] > 0
                              and not (no_constraint or off(DB.mjDSBL_FRICTIONLOSS))], np.int32)
    damping = np.zeros(NV) if off(DB.mjDSBL_DAMPER) else m.dof_damping
    stiffness = np.zeros(NJ) if off(DB.mjDSBL_SPRING) else m.jnt_stiffness
    actuation = not off(DB.mjDSBL_ACTUATION)

    dev = wp.get_device(device)
    W = int(world_count)

    def shared(a, dtype):
        return wp.array(np.ascontiguousarray(a), dtype=dtype, device=dev)

    def per_world(a, dtype):
        a = np.asarray(a)
        return wp.array(np.ascontiguousarray(np.broadcast_to(a, (W,) + a.shape)), dtype=dtype, device=dev)

    t = TreeArrays()
    t.body_parent = shared(parent, int)
    t.body_pos = shared(m.body_pos[1:].astype(np.float32), wp.vec3)
    t.body_quat = shared(np.array([_xyzw(q) for q in m.body_quat[1:]], np.float32).reshape(-1, 4), wp.quat)
    t.body_jnt_start = shared(m.body_jntadr[1:].clip(min=0).astype(np.int32), int)
    t.body_jnt_count = shared(m.body_jntnum[1:].astype(np.int32), int)
    t.body_last_dof = shared(body_last_dof, int)
    t.body_root = shared(body_root, int)
    t.jnt_type = shared(jnt_type, int)
    t.jnt_qadr = shared(m.jnt_qposadr.astype(np.int32), int)
    t.jnt_dadr = shared(m.jnt_dofadr.astype(np.int32), int)
    t.jnt_pos = shared(m.jnt_pos.astype(np.float32).reshape(-1, 3), wp.vec3)
    t.jnt_axis = shared(m.jnt_axis.astype(np.float32).reshape(-1, 3), wp.vec3)
    t.jnt_q0 = shared(np.array([m.qpos0[m.jnt_qposadr[j]] if jnt_type[j] in (MJ_HINGE, MJ_SLIDE) else 0.0
                                for j in range(NJ)], np.float32), float)
    t.jnt_spring_ref = shared(np.array([m.qpos_spring[m.jnt_qposadr[j]] if jnt_type[j] in (MJ_HINGE, MJ_SLIDE)
                                        else 0.0 for j in range(NJ)], np.float32), float)
    t.jnt_stiffness = per_world(stiffness.astype(np.float32), float)
    # Ball and free joint springs (kernels/dynamics.py ball_free_springs): the rest position and
    # orientation from qpos_spring (zeros / identity for the other joints).
    spring_pos = np.zeros((NJ, 3), np.float32)
    spring_quat = np.tile(np.array([0.0, 0.0, 0.0, 1.0], np.float32), (NJ, 1))
    for j in range(NJ):
        a = int(m.jnt_qposadr[j])
        if jnt_type[j] == MJ_FREE:
            spring_pos[j] = m.qpos_spring[a:a + 3]
            a += 3
        if jnt_type[j] in (MJ_FREE, MJ_BALL):
            spring_quat[j] = _xyzw(m.qpos_spring[a:a + 4] / np.linalg.norm(m.qpos_spring[a:a + 4]))
    t.jnt_spring_pos = shared(spring_pos, wp.vec3)
    # MuJoCo's gravcomp: the fraction of each body's weight cancelled by a force at its COM.
    t.body_gravcomp = shared(m.body_gravcomp[1:].astype(np.float32), float)
    # A joint with actuatorgravcomp takes its share as actuator force: MuJoCo adds none where the
    # model has no actuators or actuation is disabled (measured: qfrc_passive and qfrc_actuator
    # both leave it out then).
    no_actuation = NU == 0 or off(DB.mjDSBL_ACTUATION)
    t.dof_gravcomp = shared(np.array([0.0 if (no_actuation and m.jnt_actgravcomp[m.dof_jntid[d]]) else 1.0
                                      for d in range(NV)], np.float32), float)
    t.jnt_spring_quat = shared(spring_quat, wp.quat)
    t.dof_body = shared((m.dof_bodyid - 1).astype(np.int32), int)
    t.dof_parent = shared(m.dof_parentid.astype(np.int32), int)
    t.dof_jnt = shared(m.dof_jntid.astype(np.int32), int)
    t.dof_armature = per_world(m.dof_armature.astype(np.float32), float)
    t.dof_damping = per_world(damping.astype(np.float32), float)
    t.dof_frictionloss = per_world(m.dof_frictionloss.astype(np.float32), float)
    t.limit_jnt = shared(limit_joint, int)
    # A ball joint's row: upper the cone's angle max(range) [rad] (MuJoCo's), lower its negative
    # (unread: kernels/joint_space.py prepare_tree_rows takes the angle's gap to upper).
    cone = {j: float(max(m.jnt_range[j])) for j in limit_joint if jnt_type[j] == MJ_BALL}
    t.limit_lower = shared(np.array([-cone[j] if j in cone else m.jnt_range[j, 0] for j in limit_joint], np.float32),
                           float)
    t.limit_upper = shared(np.array([cone.get(j, m.jnt_range[j, 1]) for j in limit_joint], np.float32), float)
    t.limit_margin = shared(np.array([m.jnt_margin[j] for j in limit_joint], np.float32), float)
    t.limit_solref = shared(m.jnt_solref[limit_joint].astype(np.float32).reshape(-1, 2), wp.vec2)
    t.limit_solimp = shared(m.jnt_solimp[limit_joint].astype(np.float32).reshape(-1, 5), vec5)
    t.refsafe = 0.0 if off(DB.mjDSBL_REFSAFE) else 2.0
    t.cone_pyramidal = 1.0 if int(m.opt.cone) == int(mujoco.mjtCone.mjCONE_PYRAMIDAL) else 0.0
    t.impratio = float(max(m.opt.impratio, 1.0e-15))  # MuJoCo floors it at mjMINVAL
    t.limit_invweight = shared(m.dof_invweight0[m.jnt_dofadr[limit_joint]].astype(np.float32), float)
    t.friction_dof = shared(friction_dof, int)
    t.act_dof = shared(act_dof, int)
    t.act_tendon = shared(act_tendon, int)
    # Site transmissions: the site's body (warpphys index; -1 the world) and frame in it, and the
    # gear's force and torque parts in the site frame.
    on = act_site >= 0
    sid = act_site[on]
    site_body = np.full(NU, -1, np.int32)
    site_pos = np.zeros((NU, 3), np.float32)
    site_quat = np.tile(np.array([0.0, 0.0, 0.0, 1.0], np.float32), (NU, 1))
    site_body[on] = m.site_bodyid[sid] - 1
    site_pos[on] = m.site_pos[sid]
    site_quat[on] = np.asarray([_xyzw(m.site_quat[i]) for i in sid], np.float32).reshape(-1, 4)
    t.act_site = shared(act_site, int)
    t.act_site_body = shared(site_body, int)
    t.act_site_pos = shared(site_pos, wp.vec3)
    t.act_site_quat = shared(site_quat, wp.quat)
    t.act_gear_lin = shared(np.asarray(m.actuator_gear[:, 0:3], np.float32).reshape(-1, 3), wp.vec3)
    t.act_gear_rot = shared(np.asarray(m.actuator_gear[:, 3:6], np.float32).reshape(-1, 3), wp.vec3)
    # Fixed tendons: J[i, dof] = sum of the coefficients of the tendon's joints at that dof (a
    # hinge or slide joint has one dof; MuJoCo's compiler accepts only those in a fixed tendon).
    ten_jac = np.zeros((NT, NV))
    for i in range(NT):
        for w in range(int(m.tendon_adr[i]), int(m.tendon_adr[i] + m.tendon_num[i])):
            if int(m.wrap_type[w]) == int(mujoco.mjtWrap.mjWRAP_JOINT):
                ten_jac[i, int(m.jnt_dofadr[int(m.wrap_objid[w])])] += float(m.wrap_prm[w])
    # Spatial tendons: their dof lists are the dofs moving their sites and wrap geoms.
    ten_spatial, ten_pattern = build_spatial(m, t, shared)
    ten_dof_start, ten_dof_count, ten_dof, ten_dof_coef = [], [], [], []
    for i in range(NT):
        nz = np.flatnonzero((ten_jac[i] != 0) | ten_pattern[i])
        ten_dof_start.append(len(ten_dof))
        ten_dof_count.append(len(nz))
        ten_dof.extend(nz.tolist())
        ten_dof_coef.extend(ten_jac[i, nz].tolist())
    t.ten_dof_start = shared(np.array(ten_dof_start, np.int32), int)
    t.ten_dof_count = shared(np.array(ten_dof_count, np.int32), int)
    t.ten_dof = shared(np.array(ten_dof, np.int32), int)
    t.ten_dof_coef = shared(np.array(ten_dof_coef, np.float32), float)
    t.ten_stiffness = per_world((np.zeros(NT) if off(DB.mjDSBL_SPRING) else m.tendon_stiffness).astype(np.float32),
                                float)
    t.ten_lengthspring = shared(m.tendon_lengthspring.astype(np.float32).reshape(-1, 2), wp.vec2)
    t.ten_damping = per_world((np.zeros(NT) if off(DB.mjDSBL_DAMPER) else m.tendon_damping).astype(np.float32), float)
    t.ten_armature = per_world(m.tendon_armature.astype(np.float32), float)
    t.ten_frictionloss = per_world(m.tendon_frictionloss.astype(np.float32), float)
    t.tlimit_ten = shared(tlimit_ten, int)
    t.tlimit_lower = shared(m.tendon_range[tlimit_ten, 0].astype(np.float32), float)
    t.tlimit_upper = shared(m.tendon_range[tlimit_ten, 1].astype(np.float32), float)
    t.tlimit_margin = shared(m.tendon_margin[tlimit_ten].astype(np.float32), float)
    t.tlimit_solref = shared(m.tendon_solref_lim[tlimit_ten].astype(np.float32).reshape(-1, 2), wp.vec2)
    t.tlimit_solimp = shared(m.tendon_solimp_lim[tlimit_ten].astype(np.float32).reshape(-1, 5), vec5)
    t.tlimit_invweight = shared(m.tendon_invweight0[tlimit_ten].astype(np.float32), float)
    t.tfriction_ten = shared(tfriction_ten, int)
    t.tfriction_solref = shared(m.tendon_solref_fri[tfriction_ten].astype(np.float32).reshape(-1, 2), wp.vec2)
    t.tfriction_solimp = shared(m.tendon_solimp_fri[tfriction_ten].astype(np.float32).reshape(-1, 5), vec5)
    t.tfriction_invweight = shared(m.tendon_invweight0[tfriction_ten].astype(np.float32), float)
    t.act_gear = shared(m.actuator_gear[:, 0].astype(np.float32), float)
    t.act_gain = per_world(m.actuator_gainprm[:, 0].astype(np.float32) * actuation, float)
    bias = np.where((m.actuator_biastype == int(mujoco.mjtBias.mjBIAS_AFFINE))[:, None] & actuation,
                    m.actuator_biasprm[:, :3], 0.0).reshape(-1, 3)
    t.act_bias = per_world(bias.astype(np.float32), wp.vec3)
    # MuJoCo clamps ctrl to ctrlrange where ctrllimited (unless clampctrl is disabled) and the
    # force to forcerange where forcelimited.
    clamp_ctrl = not (m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CLAMPCTRL)
    ctrl_limited = m.actuator_ctrllimited.astype(bool) & clamp_ctrl
    big = np.float32(3.0e38)
    t.act_ctrl_lo = shared(np.where(ctrl_limited, m.actuator_ctrlrange[:, 0], -big).astype(np.float32), float)
    t.act_ctrl_hi = shared(np.where(ctrl_limited, m.actuator_ctrlrange[:, 1], big).astype(np.float32), float)
    force_limited = m.actuator_forcelimited.astype(bool)
    t.act_force_lo = shared(np.where(force_limited, m.actuator_forcerange[:, 0], -big).astype(np.float32), float)
    t.act_force_hi = shared(np.where(force_limited, m.actuator_forcerange[:, 1], big).astype(np.float32), float)

    # Actuator activations (MuJoCo's act): integrator, filter and exact-filter dynamics.
    build_activations(m, t, shared, actuation)
    build_force_models(m, t, shared, actuation)

    # Equality constraints (connect, weld, joint, tendon) as soft joint-space rows.
    equality = build_equalities(m, t, W, dev, source)

    d = mujoco.MjData(m)
    if m.nkey:
        mujoco.mj_resetDataKeyframe(m, d, 0)
    tree = Tree(
        nq=int(m.nq), nv=int(NV), nu=int(NU),
        joint_names=[name(OBJ.mjOBJ_JOINT, j, f"joint{j}") for j in range(NJ)],
        actuator_names=[name(OBJ.mjOBJ_ACTUATOR, a, f"actuator{a}") for a in range(NU)],
        dof_body=(m.dof_bodyid - 1).astype(np.int32), dof_parent=m.dof_parentid.astype(np.int32),
        limit_joint=limit_joint, friction_dof=friction_dof,
        tendon_names=[name(OBJ.mjOBJ_TENDON, i, f"tendon{i}") for i in range(NT)], tendon_jac=ten_jac,
        tendon_limit=tlimit_ten, tendon_friction=tfriction_ten,
        q0=qpos_to_joint_q(m, d.qpos.copy()), qd0=d.qvel.copy(), integrator=integrator,
        implicit_actuator_damping=act_implicit,
        has_implicit_damping=bool(np.any(damping > 0) or (act_implicit and (
            np.any(bias[:, 2] != 0) or (NT > 0 and np.any(t.ten_damping.numpy() > 0))))),
        ctrl_limited=ctrl_limited,
        ctrl_range=m.actuator_ctrlrange.copy().reshape(-1, 2), arrays=t, equality=equality,
        na=int(m.na), act0=d.act.copy(), tendon_spatial=ten_spatial,
        ball_free_springs=int(sum(1 for j in range(NJ) if jnt_type[j] in (MJ_FREE, MJ_BALL) and stiffness[j] != 0)),
        gravcomp_bodies=int(np.count_nonzero(m.body_gravcomp[1:])), site_actuators=int(np.count_nonzero(act_site >= 0)))
    return tree
