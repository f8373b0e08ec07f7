"""MJCF import through MuJoCo's own compiler (``mujoco.MjModel``), so masses, inertias, defaults,
units and frames equal the oracle's. Only the compiled model is read; MuJoCo never steps here.

Mapping: MuJoCo body i (i >= 1) becomes warpphys body i - 1 with the same name. A body with one
hinge / slide / ball / free joint gets that joint; a body without a joint is welded to its parent
(static if the parent is the world or static, else a fixed joint). Joint coordinates are measured
from MuJoCo's qpos0 (the reference pose): q_warpphys = qpos - ref. Quaternions are converted from
MuJoCo's (w, x, y, z) to (x, y, z, w) here and in ``oracle.py`` only.
"""

from __future__ import annotations

import contextlib
import os
import warnings

import numpy as np

from .builder import Builder
from .errors import SceneError
from .types import FrictionCombine, JointType, ShapeType


def _name(m, objtype, i: int, fallback: str) -> str:
    import mujoco

    n = mujoco.mj_id2name(m, objtype, i)
    return n if n else fallback


def compile_mjcf(source: str, is_xml: bool | None = None):
    """Compile an MJCF file path (or an XML string) with MuJoCo; SceneError on any failure."""
    return compile_mjcf_dropping_sensors(source, is_xml)[0]


def compile_mjcf_dropping_sensors(source: str, is_xml: bool | None = None):
    """(MjModel, dropped): compile with MuJoCo; where MuJoCo's compiler refuses the file only for
    its sensors, compile it again without them. ``dropped`` is then (the compiler's message,
    [(name, type name)] of the sensors removed), else None. SceneError on any other failure.

    Why: sensors are never fatal here (they are not computed, and the report lists them), but a
    sensor naming a missing object stops MuJoCo's whole compile: Newton's nv_humanoid.xml has a
    touch sensor on a site 'head' that the file never defines, so MuJoCo 4.1 refuses the model
    although its bodies, joints and actuators compile."""
    import mujoco

    if is_xml is None:
        is_xml = source.lstrip().startswith("<")
    if not is_xml:
        if not os.path.exists(source):
            raise SceneError(f"scene file not found: {source}")
        if os.path.isdir(source):
            raise SceneError(f"scene path is a directory, not an MJCF file: {source}")
    try:
        if is_xml:
            return mujoco.MjModel.from_xml_string(source), None
        return mujoco.MjModel.from_xml_path(source), None
    except Exception as e:  # mujoco raises ValueError with the compiler's message
        where = "<xml string>" if is_xml else source
        msg = " ".join(str(e).split())
        first = SceneError(f"{where}: MuJoCo could not compile the MJCF: {msg}")
    try:
        spec = mujoco.MjSpec.from_string(source) if is_xml else mujoco.MjSpec.from_file(source)
        sensors = list(spec.sensors)
        if not sensors:
            raise first
        dropped = [(x.name, mujoco.mjtSensor(int(x.type)).name.removeprefix("mjSENS_").lower()) for x in sensors]
        for x in sensors:
            spec.delete(x)
        m = spec.compile()
    except Exception:
        raise first from None
    return m, (msg, dropped)


_JOINT_MAP = {0: JointType.FREE, 1: JointType.BALL, 2: JointType.SLIDE, 3: JointType.HINGE}
# mjtGeom -> ShapeType (plane 0, sphere 2, capsule 3, ellipsoid 4, cylinder 5, box 6, mesh 7 as
# its hull).
_GEOM_MAP = {0: ShapeType.PLANE, 2: ShapeType.SPHERE, 3: ShapeType.CAPSULE, 4: ShapeType.ELLIPSOID,
             5: ShapeType.CYLINDER, 6: ShapeType.BOX, 7: ShapeType.HULL, 1: ShapeType.HFIELD}

# <option><flag>: what warpphys does with each MuJoCo disable bit (mjtDisableBit) and enable bit
# (mjtEnableBit) that is set. "honoured": applied when the model is built (and by the solvers,
# which read Model.mj_disable_flags); "no effect": the flag changes nothing warpphys computes,
# for the reason given; a refused flag raises SceneError naming it. Bits MuJoCo adds later are
# refused until they are classified here.
DISABLE_POLICY = {
    "constraint": ("honoured", "no contact, limit, frictionloss or equality rows; joints still hold"
                   " (in maximal coordinates a joint is a constraint, in MuJoCo a coordinate)"),
    "equality": ("honoured", "equality constraints dropped"),
    "frictionloss": ("honoured", "joint frictionloss dropped"),
    "limit": ("honoured", "no joint limit rows"),
    "contact": ("honoured", "no contacts"),
    "spring": ("honoured", "joint stiffness 0"),
    "damper": ("honoured", "joint damping 0"),
    "gravity": ("honoured", "gravity 0"),
    "clampctrl": ("honoured", "actuator controls not clamped to ctrlrange (actuators run in the reduced"
                  " solver)"),
    "warmstart": ("honoured", "the solve starts from zero impulses (SolverConfig.warm_start 0 unless"
                  " set explicitly)"),
    "filterparent": ("honoured", "parent-child shape pairs collide"),
    "actuation": ("honoured", "no actuator forces (actuators run in the reduced solver)"),
    "refsafe": ("honoured", "the reduced solver's limit rows take solref's timeconst as given (no 2 dt"
                " floor); the maximal solvers' soft rows do not read solref (joint_hertz, contact_hertz)"),
    "sensor": ("no effect", "sensors are not computed"),
    "midphase": ("no effect", "MuJoCo's BVH mid phase only skips work; the contacts are the same"),
    "eulerdamp": ("damping", "warpphys integrates joint damping implicitly, as MuJoCo's Euler does by"
                  " default; with eulerdamp disabled MuJoCo's damping is explicit"),
    "autoreset": ("no effect", "warpphys never resets a world; Solver.check reports non-finite worlds"),
    "nativeccd": ("no effect", "selects MuJoCo's convex collider implementation; warpphys uses its own"),
    "island": ("no effect", "island discovery splits MuJoCo's solve without changing its solution"),
    "multiccd": ("flat convex", "MuJoCo then makes one contact per general-convex pair (meshes,"
                 " cylinders); warpphys's convex routine always builds a multi-point manifold"),
}
ENABLE_POLICY = {
    "override": ("refused", "MuJoCo's global contact override (o_margin, o_solref, o_solimp,"
                 " o_friction) is not supported"),
    "energy": ("no effect", "energy is a diagnostic output"),
    "fwdinv": ("no effect", "the forward / inverse comparison is a diagnostic output"),
    "invdiscrete": ("no effect", "applies to mj_inverse only"),
    "sleep": ("refused", "sleeping bodies (frozen below sleep_tolerance) are not supported"),
    "diagexact": ("no effect", "each warpphys row's effective mass J M^-1 J^T is exact already"),
    "ipc": ("no effect", "applies to flex contacts, which warpphys refuses"),
    "speculative": ("no effect", "warpphys makes speculative contacts always (its broad phase reach)"),
}


def option_flag_outcomes(m) -> list:
    """(flag, "disable" | "enable", action, why) for every set bit of ``m.opt.disableflags`` /
    ``enableflags``: action "honoured", "no effect" or "refused" on this model (DISABLE_POLICY,
    ENABLE_POLICY, with the model-dependent cases resolved)."""
    import mujoco

    out = []
    for enum, policy, word, value in ((mujoco.mjtDisableBit, DISABLE_POLICY, "disable", m.opt.disableflags),
                                      (mujoco.mjtEnableBit, ENABLE_POLICY, "enable", m.opt.enableflags)):
        for name, member in enum.__members__.items():
            bit = int(member)
            if name.startswith("mjN") or not value & bit:
                continue  # mjNDISABLE / mjNENABLE are counts, not bits
            flag = name.split("_", 1)[1].lower()
            action, why = policy.get(flag, ("refused", "not classified by warpphys"))
            if action == "actuators" and m.nu:
                action = "refused"  # the actuator mapping does not read this flag yet
            elif action == "damping":
                damped = bool(np.any(m.dof_damping > 0))
                damper_off = m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_DAMPER
                euler = m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
                action = "refused" if (damped and euler and not damper_off) else "no effect"
            elif action == "flat convex":
                flat = {int(mujoco.mjtGeom.mjGEOM_MESH), int(mujoco.mjtGeom.mjGEOM_CYLINDER)}
                action = "refused" if any(int(t) in flat for t in m.geom_type) else "no effect"
            elif action == "actuators":
                action = "no effect"
                why = "the model has no actuators"
            out.append((flag, word, action, why))
    return out


def check_option_flags(m, source: str) -> list:
    """Classify every set bit of ``m.opt.disableflags`` / ``enableflags`` (DISABLE_POLICY,
    ENABLE_POLICY); raise SceneError (one line, naming the flag) for a flag warpphys cannot honour
    on this model. Returns the "name: what happens" notes of the flags that are set."""
    notes = []
    for flag, word, action, why in option_flag_outcomes(m):
        if action == "refused":
            raise SceneError(f"{source}: <option><flag {flag}=\"{word}\"/> is not supported: {why}")
        notes.append(f"{flag}={word}: {why}")
    return notes


def _flag_off(m, *names: str) -> bool:
    """Whether any of MuJoCo's named disable flags (mjDSBL_<NAME>) is set on ``m``."""
    import mujoco

    return any(m.opt.disableflags & getattr(mujoco.mjtDisableBit, f"mjDSBL_{n}") for n in names)


def _apply_option_flags(m, b: Builder) -> None:
    """Build-time part of the honoured disable flags (check_option_flags has run): the joint
    rows and shapes the flags switch off, and the mask the solvers read (Model.mj_disable_flags)."""
    import mujoco

    D = mujoco.mjtDisableBit
    off = int(m.opt.disableflags)
    b.mj_disable_flags, b.mj_enable_flags = off, int(m.opt.enableflags)
    constraint = off & D.mjDSBL_CONSTRAINT
    for j in b.joints:
        if constraint or off & D.mjDSBL_LIMIT:
            j.limited, j.lower, j.upper = False, -np.inf, np.inf
        if off & D.mjDSBL_DAMPER:
            j.damping = 0.0
        if off & D.mjDSBL_SPRING:
            j.stiffness = 0.0
        j.drive = any(v > 0.0 for v in (j.damping, j.armature, j.stiffness, j.target_ke, j.target_kd))
    if constraint or off & D.mjDSBL_CONTACT:
        b.contact_pairs.clear()
        for shape in b.shapes:
            shape.collision_type = shape.collision_affinity = 0


def builder_from_mjmodel(m, source: str = "<mjcf>") -> Builder:
    """Translate a compiled ``mujoco.MjModel`` into a Builder (raises SceneError listing every
    unsupported element at once)."""
    import mujoco

    OBJ = mujoco.mjtObj
    check_option_flags(m, source)  # a flag warpphys cannot honour raises here, first
    unsupported: list[str] = []
    # Fixed and spatial tendons run in the reduced solver; what no solver does with a spatial
    # tendon (warpphys/spatial.py) is listed here; the maximal solvers refuse tendons (below).
    from .spatial import spatial_problems

    unsupported += spatial_problems(m, lambda i: _name(m, OBJ.mjOBJ_TENDON, i, f"#{i}"))
    # MuJoCo 4 counts controls (nu) apart from actuators (nactuator): a PID actuator takes two.
    # Every actuator here takes one control, so that ctrl (W, nu) is one entry per actuator.
    nact = int(getattr(m, "nactuator", m.nu))
    ctrlnum = np.asarray(getattr(m, "actuator_ctrlnum", np.ones(nact)), np.int64).reshape(nact)
    multi = [f"{_name(m, OBJ.mjOBJ_ACTUATOR, i, f'#{i}')} ({int(ctrlnum[i])})" for i in range(nact) if ctrlnum[i] != 1]
    if multi:
        unsupported.append("actuators with more than one control (ctrlnum; supported: one): " + ", ".join(multi))
    # MuJoCo's inertia-box fluid model runs in the reduced solver (warpphys/fluid.py); its
    # ellipsoid model is refused by name.
    from .fluid import check_fluid

    unsupported += check_fluid(m)
    if getattr(m, "nflex", 0):
        unsupported.append(f"flex objects: {m.nflex}")
    # Mocap bodies (children of the world without joints, MuJoCo requires) load as static bodies at
    # their model pose (MuJoCo's mocap_pos / mocap_quat after reset); the report says so.
    # What only the maximal-coordinate solvers cannot simulate: the model still loads (the
    # reduced solver runs it) and Solver raises these for the maximal sweeps.
    maximal: list[str] = []
    if m.nu:
        maximal.append("actuators: " + ", ".join(_name(m, OBJ.mjOBJ_ACTUATOR, i, f"#{i}") for i in range(m.nu)))
    from .fluid import maximal_reason

    maximal += maximal_reason(m)
    if m.ntendon:
        maximal.append("tendons: " + ", ".join(_name(m, OBJ.mjOBJ_TENDON, i, f"#{i}") for i in range(m.ntendon)))
    if m.neq and not _flag_off(m, "EQUALITY", "CONSTRAINT"):
        # Connect, weld, joint and tendon equalities are soft rows of the reduced solver
        # (warpphys/equality.py); the maximal sweeps have no row for them.
        maximal.append("equality constraints: " + ", ".join(_name(m, OBJ.mjOBJ_EQUALITY, i, f"#{i}") for i in range(m.neq)))
    multi = [_name(m, OBJ.mjOBJ_BODY, i, f"#{i}") for i in range(1, m.nbody) if m.body_jntnum[i] > 1]
    if multi:
        maximal.append("bodies with more than one joint: " + ", ".join(multi))
    friction = [_name(m, OBJ.mjOBJ_JOINT, j, f"#{j}") for j in range(m.njnt)
                if np.any(m.dof_frictionloss[m.jnt_dofadr[j]:m.jnt_dofadr[j] + (6 if m.jnt_type[j] == 0 else 3 if m.jnt_type[j] == 1 else 1)] > 0)]
    if friction and not _flag_off(m, "FRICTIONLOSS", "CONSTRAINT"):
        maximal.append("joint frictionloss: " + ", ".join(friction))
    passive_multi = []
    for j in range(m.njnt):
        if m.jnt_type[j] in (0, 1):
            n = 6 if m.jnt_type[j] == 0 else 3
            sl = slice(m.jnt_dofadr[j], m.jnt_dofadr[j] + n)
            if np.any(m.dof_damping[sl] > 0) or np.any(m.dof_armature[sl] > 0) or m.jnt_stiffness[j] > 0:
                passive_multi.append(_name(m, OBJ.mjOBJ_JOINT, j, f"#{j}"))
    if passive_multi:
        maximal.append("damping/armature/stiffness on ball or free joints: " + ", ".join(passive_multi))
    ball_lim = [_name(m, OBJ.mjOBJ_JOINT, j, f"#{j}") for j in range(m.njnt) if m.jnt_type[j] == 1 and m.jnt_limited[j]]
    if ball_lim:
        maximal.append("ball joint range (cone limits): " + ", ".join(ball_lim))
    hinge_wide = [_name(m, OBJ.mjOBJ_JOINT, j, f"#{j}") for j in range(m.njnt)
                  if m.jnt_type[j] == 3 and m.jnt_limited[j]
                  and (m.jnt_range[j, 0] - m.qpos0[m.jnt_qposadr[j]] < -np.pi or m.jnt_range[j, 1] - m.qpos0[m.jnt_qposadr[j]] > np.pi)]
    if hinge_wide:
        maximal.append("hinge ranges wider than +-180 degrees from ref: " + ", ".join(hinge_wide))
    if unsupported:
        raise SceneError(f"{source}: unsupported MJCF features: " + "; ".join(unsupported))

    notes = []
    if m.opt.integrator in (mujoco.mjtIntegrator.mjINT_RK4, mujoco.mjtIntegrator.mjINT_IMPLICIT):
        # Euler and implicitfast are what the reduced solver steps; these two are converted.
        notes.append(f"option integrator={mujoco.mjtIntegrator(m.opt.integrator).name} is run as"
                     f" {'semi-implicit Euler' if m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4 else 'implicitfast'}"
                     " (warpphys inspect says what each solver does)")
    if m.nsensor:
        notes.append(f"{m.nsensor} sensor(s) ignored")
    if notes:
        warnings.warn(f"{source}: " + "; ".join(notes), stacklevel=3)

    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    b = Builder()
    b.source = source
    b.timestep = float(m.opt.timestep)
    gravity_off = m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_GRAVITY
    b.gravity = np.zeros(3) if gravity_off else np.array(m.opt.gravity, dtype=np.float64)
    static = np.zeros(m.nbody, dtype=bool)
    static[0] = True
    for i in range(1, m.nbody):
        name = _name(m, OBJ.mjOBJ_BODY, i, f"body{i}")
        parent = int(m.body_parentid[i])
        njnt = int(m.body_jntnum[i])
        static[i] = njnt == 0 and static[parent]
        q_wxyz = d.xquat[i]
        iq = m.body_iquat[i]
        rot = _quat_wxyz_to_matrix(iq)
        inertia = rot @ np.diag(m.body_inertia[i]) @ rot.T
        if not static[i] and (m.body_mass[i] <= 0.0):
            raise SceneError(f"{source}: body {name!r}: mass must be > 0, got {m.body_mass[i]}")
        b.add_body(mass=float(m.body_mass[i]) if not static[i] else 0.0, inertia=inertia,
                   com=m.body_ipos[i], pos=d.xpos[i], quat=(q_wxyz[1], q_wxyz[2], q_wxyz[3], q_wxyz[0]),
                   name=name, static=bool(static[i]))
    for i in range(1, m.nbody):
        if static[i]:
            continue
        parent = int(m.body_parentid[i]) - 1
        parent_arg = -1 if parent < 0 or static[parent + 1] else parent
        if m.body_jntnum[i] == 0:
            b.add_joint_fixed(parent_arg, i - 1, name=f"{b.bodies[i - 1].name}_weld")
            continue
        j = int(m.body_jntadr[i])
        jt = _JOINT_MAP[int(m.jnt_type[j])]
        jname = _name(m, OBJ.mjOBJ_JOINT, j, f"joint{j}")
        if maximal:
            # The maximal joints are not built for a model they cannot simulate; the body's
            # parent still filters contacts as in MuJoCo.
            b.tree_links.append((parent_arg, i - 1))
            continue
        if jt == JointType.FREE:
            b.add_joint_free(i - 1, name=jname)
            continue
        kw = {}
        if jt in (JointType.HINGE, JointType.SLIDE):
            ref = float(m.qpos0[m.jnt_qposadr[j]])
            dof = int(m.jnt_dofadr[j])
            if m.jnt_limited[j]:
                kw["limit"] = (float(m.jnt_range[j, 0]) - ref, float(m.jnt_range[j, 1]) - ref)
            kw.update(damping=float(m.dof_damping[dof]), armature=float(m.dof_armature[dof]),
                      stiffness=float(m.jnt_stiffness[j]),
                      spring_ref=float(m.qpos_spring[m.jnt_qposadr[j]]) - ref)
        b.add_joint(jt, parent_arg, i - 1, child_xform=(m.jnt_pos[j], (0.0, 0.0, 0.0, 1.0)),
                    axis=m.jnt_axis[j], name=jname, **kw)
    if m.nkey:
        # Keyframe 0 sets the initial state; joint frames above stay defined at qpos0.
        from .oracle import mj_body_q, mj_body_qd

        mujoco.mj_resetDataKeyframe(m, d, 0)
        mujoco.mj_forward(m, d)
        q, qd = mj_body_q(m, d), mj_body_qd(m, d)
        for i, body in enumerate(b.bodies):
            if not body.static:
                body.pos, body.quat = q[i, :3].copy(), q[i, 3:].copy()
                body.lin_vel, body.ang_vel = qd[i, :3].copy(), qd[i, 3:].copy()
    # Geoms become collision shapes; finalize filters them into candidate pairs and warns about
    # pair types that have no contact routine yet.
    skipped = []
    shape_of_geom = {}
    for g in range(m.ngeom):
        gname = _name(m, OBJ.mjOBJ_GEOM, g, f"geom{g}")
        gt = int(m.geom_type[g])
        if gt not in _GEOM_MAP:
            skipped.append(f"{gname} ({mujoco.mjtGeom(gt).name.removeprefix('mjGEOM_').lower()})")
            continue
        verts = None
        size = m.geom_size[g]
        if gt == int(mujoco.mjtGeom.mjGEOM_HFIELD):
            size = m.hfield_size[int(m.geom_dataid[g])][:3]  # (sx, sy, elevation of data 1) [m]
        if gt == int(mujoco.mjtGeom.mjGEOM_MESH):
            mid = int(m.geom_dataid[g])
            verts = m.mesh_vert[m.mesh_vertadr[mid]:m.mesh_vertadr[mid] + m.mesh_vertnum[mid]]
        q = m.geom_quat[g]
        shape_of_geom[g] = b.add_shape(
            _GEOM_MAP[gt], int(m.geom_bodyid[g]) - 1, pos=m.geom_pos[g], quat=(q[1], q[2], q[3], q[0]),
            size=size, friction=float(m.geom_friction[g, 0]),
            collision_type=int(m.geom_contype[g]), collision_affinity=int(m.geom_conaffinity[g]),
            vertices=verts, name=gname,
            # MuJoCo holds a pair at the sum of its geoms' margins (less their gaps).
            margin=max(0.0, float(m.geom_margin[g]) - float(m.geom_gap[g])))
        if gt == int(mujoco.mjtGeom.mjGEOM_HFIELD):
            # The compiled grid, which MuJoCo steps (a file may leave it zero for the task to fill
            # at run time: Model.set_heightfield, warpphys.heightfield.sync_from_mjmodel).
            hid = int(m.geom_dataid[g])
            adr, nr, nc = int(m.hfield_adr[hid]), int(m.hfield_nrow[hid]), int(m.hfield_ncol[hid])
            b.shapes[shape_of_geom[g]].heights = np.array(m.hfield_data[adr:adr + nr * nc]).reshape(nr, nc)
            b.shapes[shape_of_geom[g]].hfield_id = hid
    if skipped:
        warnings.warn(f"{source}: geoms of unsupported type skipped: " + ", ".join(skipped), stacklevel=3)
    for sig in m.exclude_signature:
        b.add_exclusion(int(sig >> 16) - 1, int(sig & 0xFFFF) - 1)
    # MuJoCo's contact friction is the larger of the two geoms' (equal priorities), or the
    # <pair>'s own.
    b.friction_combine = FrictionCombine.MAX
    for p in range(m.npair):
        if m.pair_geom1[p] in shape_of_geom and m.pair_geom2[p] in shape_of_geom:
            sa, sb = shape_of_geom[m.pair_geom1[p]], shape_of_geom[m.pair_geom2[p]]
            b.add_contact_pair(sa, sb, friction=float(m.pair_friction[p, 0]))
            b.pair_soft[frozenset((sa, sb))] = (tuple(m.pair_solref[p]), tuple(m.pair_solimp[p]))
            b.pair_condim[frozenset((sa, sb))] = int(m.pair_dim[p])
    # MuJoCo's soft-contact parameters, for the reduced solver's contact rows.
    for g, k in shape_of_geom.items():
        b.shape_solref[k] = tuple(m.geom_solref[g])
        b.shape_condim[k] = int(m.geom_condim[g])
        b.shape_solimp[k] = tuple(m.geom_solimp[g])
        b.shape_solmix[k] = float(getattr(m, "geom_solmix", np.ones(m.ngeom))[g])  # gone in MuJoCo 4: equal weights
    b.body_invweight = np.array([m.body_invweight0[i, 0] for i in range(1, m.nbody)])
    b.maximal_unsupported = maximal
    b.filter_parent = not (m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_FILTERPARENT)
    _apply_option_flags(m, b)
    return b


def _quat_wxyz_to_matrix(q) -> np.ndarray:
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def load_mjcf(source: str, world_count: int = 1, device=None, is_xml: bool | None = None,
              strict: bool = False):
    """Load an MJCF file (or XML string) into a Model of ``world_count`` worlds.

    Returns:
        (model, mjmodel): the warpphys Model and the compiled ``mujoco.MjModel`` (the oracle).
        ``model.report`` is the conformance report (``warpphys.mjcf_report``): every element,
        option and flag as honoured, converted, ignored or refused.

    Raises:
        SceneError naming the element for what warpphys refuses (the exception's ``report``
        attribute holds the report); with ``strict`` also, in one line, when anything is ignored.
    """
    from .fluid import attach as attach_fluid
    from .heightfield import attach as attach_heightfields
    from .memory import TreeDims
    from .mjcf_report import mjcf_report
    from .tree import build_tree

    m, dropped = compile_mjcf_dropping_sensors(source, is_xml)
    where = "<xml string>" if (is_xml or source.lstrip().startswith("<")) else source
    if dropped is not None:
        warnings.warn(f"{where}: MuJoCo's compiler refused the model's sensors ({dropped[0]}); compiled without"
                      f" its {len(dropped[1])} sensor(s), which are not computed anyway (listed in the report)",
                      stacklevel=2)
    # With strict, the import warnings wait until the report passes, so that a strict failure
    # is one line; a refusal (SceneError) still follows its warnings.
    held: list = []
    ctx = warnings.catch_warnings(record=True) if strict else contextlib.nullcontext(None)
    with ctx as caught:
        if strict:
            warnings.simplefilter("always")
        try:
            builder = builder_from_mjmodel(m, where)
            # The tree's dimensions, so that finalize's memory plan counts its arrays too.
            builder.tree_dims = TreeDims.of_mjmodel(m)
            model = builder.finalize(world_count, device)
            attach_heightfields(model)
            attach_fluid(model, m)
            model.tree = build_tree(m, world_count, model.device, where)
        except SceneError as e:
            e.report = mjcf_report(m, where, error=str(e), dropped_sensors=dropped)
            held = list(caught or [])
            error = e
        else:
            error = None
            held = list(caught or [])
    if error is None:
        model.report = mjcf_report(m, where, builder, model.tree, dropped_sensors=dropped)
        if strict:
            model.report.check_strict()
    for w in held:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if error is not None:
        raise error
    return model, m
