"""The speed / accuracy trade: error metrics, the sweep over settings, the Pareto front and the
error-budget query of ``warpphys bench``.

A *setting* is (solver, iterations, dt, substeps): ``warpphys run SCENE --solver S --iterations K
--dt DT --substeps N`` steps it. Its accuracy on a scene is measured from the scene's own initial
state (MJCF keyframe 0, else qpos0, as ``load_mjcf`` starts), on one world:

* contact-free scenes: the position error, the largest distance [m] between a body frame's
  position (``body_q[..., :3]``, MuJoCo's ``xpos``) and MuJoCo's at the same time, over every
  step of the first second and every body, against MuJoCo RK4 at a step of at most
  ``REFERENCE_STEP`` (and at least ``REFERENCE_REFINE`` times finer than dt);
* maximal solvers: the joint anchor separation [m] (constraint violation) over the run;
* contact scenes: the deepest penetration [m] over the last half of the run, and for a column of
  boxes resting on a plane (``box_stack10``) the rest-height error [m] against the exact rest
  heights (each box's centre at the sum of the heights below plus its half height); for a box
  sliding to rest (the suite's ``slide``) the error of its slide distance against
  v0^2 / (2 mu g);
* conservative scenes (no damping, no contacts, no actuators): the energy drift [J] over 10 s;
* free bodies in zero gravity: the drift of linear [kg m/s] and angular momentum [kg m^2/s].

Speed is measured elsewhere (``warpphys.bench_suite``) in world-steps/s at a given world count;
across settings with different dt the comparable figure is simulated seconds per wall second,
``sim_s_per_s = world_steps_per_s * dt`` (a world-step is one outer step of dt, its substeps
included), which is what "fastest" means here.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .errors import SimulationError, WarpphysError
from .types import JointType, SolverType

# The reference integrates at most this step [s] and at least REFERENCE_REFINE times finer than
# the setting's dt. RK4's error is O(h^4): on chain5 the 1e-4 s reference and one at 2.5e-5 s
# agree to 1e-13 m over the first second (measured), far below any engine's error at
# dt >= 0.5 ms (~1e-5 m or more), so the reference's own error does not enter the ranking.
REFERENCE_STEP = 1e-4
REFERENCE_REFINE = 10


@dataclass(frozen=True)
class Setting:
    """One point of the sweep: ``solver``, ``iterations`` (sweeps per step), ``dt`` [s] (the
    outer step) and ``substeps`` (engine steps of dt / substeps per outer step)."""

    solver: SolverType
    iterations: int
    dt: float
    substeps: int = 1

    def as_dict(self) -> dict:
        return {"solver": self.solver.cli_name, "iterations": int(self.iterations), "dt": float(self.dt),
                "substeps": int(self.substeps)}


def steps_for(seconds: float, dt: float) -> int:
    """Outer steps that cover ``seconds`` at ``dt`` (rounded to the nearest, at least 1)."""
    return max(1, round(seconds / dt))


# -- metrics ---------------------------------------------------------------------------------

def max_position_error(positions: np.ndarray, reference: np.ndarray) -> float:
    """Largest Euclidean distance [m] between ``positions`` and ``reference``, both (T, B, 3)
    [m] sampled at the same times, over all times and bodies (inf if a position is not finite)."""
    positions = np.asarray(positions, np.float64)
    reference = np.asarray(reference, np.float64)
    if positions.shape != reference.shape:
        raise ValueError(f"positions {positions.shape} and reference {reference.shape} differ in shape")
    if not np.isfinite(positions).all():
        return math.inf
    return float(np.linalg.norm(positions - reference, axis=-1).max(initial=0.0))


def _quat_matrix(q: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices of (..., 4) x, y, z, w quaternions."""
    x, y, z, w = (q[..., i] for i in range(4))
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], -2)


def rigid_body_terms(body_q: np.ndarray, body_qd: np.ndarray, mass: np.ndarray, inertia: np.ndarray,
                     com: np.ndarray):
    """World COM (B, 3) [m], linear velocity (B, 3) and the world inertia (B, 3, 3) [kg m^2] of
    bodies with pose ``body_q`` (B, 7), twist ``body_qd`` (B, 6: COM velocity, angular
    velocity), ``mass`` (B,), body-frame ``inertia`` (B, 3, 3) about the COM and ``com`` (B, 3)."""
    q = np.asarray(body_q, np.float64)
    R = _quat_matrix(q[:, 3:])
    x = q[:, :3] + np.einsum("bij,bj->bi", R, np.asarray(com, np.float64))
    Iw = R @ np.asarray(inertia, np.float64) @ np.transpose(R, (0, 2, 1))
    return x, np.asarray(body_qd, np.float64)[:, :3], Iw


def mechanical_energy(body_q, body_qd, mass, inertia, com, gravity) -> float:
    """Kinetic plus gravitational potential energy [J]:
    sum_b 1/2 m v^2 + 1/2 w^T (R I R^T) w - m g . x_com."""
    x, v, Iw = rigid_body_terms(body_q, body_qd, mass, inertia, com)
    w = np.asarray(body_qd, np.float64)[:, 3:]
    m = np.asarray(mass, np.float64)
    ke = 0.5 * (m * (v * v).sum(1)).sum() + 0.5 * np.einsum("bi,bij,bj->", w, Iw, w)
    return float(ke - (m[:, None] * x * np.asarray(gravity, np.float64)).sum())


def momentum(body_q, body_qd, mass, inertia, com):
    """(linear (3,) [kg m/s], angular (3,) [kg m^2/s] about the world origin) of the bodies:
    p = sum m v, L = sum (R I R^T) w + x_com x m v."""
    x, v, Iw = rigid_body_terms(body_q, body_qd, mass, inertia, com)
    w = np.asarray(body_qd, np.float64)[:, 3:]
    m = np.asarray(mass, np.float64)[:, None]
    p = (m * v).sum(0)
    L = np.einsum("bij,bj->i", Iw, w) + np.cross(x, m * v).sum(0)
    return p, L


def box_column_rest_heights(mjm) -> np.ndarray | None:
    """(B,) exact rest heights [m] of the body frames of a column of boxes on a z = 0 plane (one
    box geom per free body, centred on the body, axis-aligned, no rotation): box k from the
    bottom rests at sum of the full heights below it plus its half height. None if the scene
    is not such a column."""
    import mujoco

    if mjm.nbody < 2 or np.linalg.norm(mjm.opt.gravity[:2]) > 0 or mjm.opt.gravity[2] >= 0:
        return None
    half = np.zeros(mjm.nbody - 1)
    plane = False
    for g in range(mjm.ngeom):
        b = int(mjm.geom_bodyid[g])
        t = int(mjm.geom_type[g])
        if b == 0:
            if t != int(mujoco.mjtGeom.mjGEOM_PLANE) or abs(mjm.geom_pos[g, 2]) > 0:
                return None
            plane = True
            continue
        if t != int(mujoco.mjtGeom.mjGEOM_BOX) or half[b - 1] or np.abs(mjm.geom_pos[g]).max() > 0:
            return None
        half[b - 1] = mjm.geom_size[g, 2]
    if not plane or not half.all() or mjm.njnt != mjm.nbody - 1:
        return None
    z0 = mjm.body_pos[1:, 2]
    xy = mjm.body_pos[1:, :2]
    if np.abs(xy - xy[0]).max() > 1e-9 or np.abs(mjm.body_quat[1:] - [1, 0, 0, 0]).max() > 0:
        return None
    order = np.argsort(z0)
    rest = np.zeros_like(half)
    top = 0.0
    for b in order:
        rest[b] = top + half[b]
        top += 2.0 * half[b]
    return rest


def slide_distance(mjm):
    """(distance [m], unit direction (3,), body index) of a box sliding to rest on a z = 0 plane:
    one free body with one centred box geom resting on the plane (its centre at the half height,
    unrotated), started by keyframe 0 with a horizontal velocity v0 and no spin. Coulomb friction
    mu (the larger of the two geoms' coefficients, MuJoCo's rule) decelerates it by mu g, so it
    stops after d = v0^2 / (2 mu g). None if the scene is not such a slide."""
    import mujoco

    if mjm.nbody != 2 or mjm.njnt != 1 or int(mjm.jnt_type[0]) != int(mujoco.mjtJoint.mjJNT_FREE) or not mjm.nkey:
        return None
    g = -float(mjm.opt.gravity[2])
    if g <= 0 or np.linalg.norm(mjm.opt.gravity[:2]) > 0:
        return None
    box = [i for i in range(mjm.ngeom) if mjm.geom_bodyid[i] == 1]
    plane = [i for i in range(mjm.ngeom) if mjm.geom_bodyid[i] == 0]
    if len(box) != 1 or len(plane) != 1 or int(mjm.geom_type[box[0]]) != int(mujoco.mjtGeom.mjGEOM_BOX) \
            or int(mjm.geom_type[plane[0]]) != int(mujoco.mjtGeom.mjGEOM_PLANE):
        return None
    qpos, qvel = mjm.key_qpos[0], mjm.key_qvel[0]
    if abs(qpos[2] - mjm.geom_size[box[0], 2]) > 1e-9 or np.abs(qpos[3:7] - [1, 0, 0, 0]).max() > 0 \
            or np.abs(qvel[2:]).max() > 0 or np.abs(mjm.geom_pos[box[0]]).max() > 0:
        return None
    v0 = float(np.linalg.norm(qvel[:2]))
    if v0 == 0:
        return None
    mu = float(max(mjm.geom_friction[box[0], 0], mjm.geom_friction[plane[0], 0]))
    return v0 * v0 / (2.0 * mu * g), np.array([qvel[0], qvel[1], 0.0]) / v0, 0


def scene_kind(mjm) -> dict:
    """Which metrics apply to a MuJoCo model: ``contacts`` (any colliding geom pair),
    ``conservative`` (no contacts, damping, friction loss, actuators or springs), ``free_zero_g``
    (only free joints and zero gravity) and ``column`` (the exact rest heights of a box column,
    or None)."""
    import mujoco

    d = mujoco.MjData(mjm)
    mujoco.mj_forward(mjm, d)
    collide = any((mjm.geom_contype[i] & mjm.geom_conaffinity[j]) or (mjm.geom_contype[j] & mjm.geom_conaffinity[i])
                  for i in range(mjm.ngeom) for j in range(i + 1, mjm.ngeom)
                  if mjm.geom_bodyid[i] != mjm.geom_bodyid[j])
    passive = (np.abs(mjm.dof_damping).max(initial=0) > 0 or np.abs(mjm.dof_frictionloss).max(initial=0) > 0
               or np.abs(mjm.jnt_stiffness).max(initial=0) > 0)
    free = mjm.njnt > 0 and all(int(t) == int(mujoco.mjtJoint.mjJNT_FREE) for t in mjm.jnt_type)
    return {"contacts": bool(collide), "conservative": not collide and not passive and mjm.nu == 0,
            "free_zero_g": bool(free and not collide and np.linalg.norm(mjm.opt.gravity) == 0),
            "column": box_column_rest_heights(mjm) if collide else None,
            "slide": slide_distance(mjm) if collide else None}


# -- trajectories ----------------------------------------------------------------------------

def mujoco_initial(mjm):
    """MjData at the scene's own initial state: keyframe 0 if the model has one, else qpos0
    (what ``load_mjcf`` starts from), forwarded."""
    import mujoco

    d = mujoco.MjData(mjm)
    if mjm.nkey:
        mujoco.mj_resetDataKeyframe(mjm, d, 0)
    mujoco.mj_forward(mjm, d)
    return d


def reference_positions(mjm, dt: float, steps: int, max_step: float = REFERENCE_STEP,
                        refine: int = REFERENCE_REFINE) -> np.ndarray:
    """(steps + 1, B, 3) body-frame positions [m] (``xpos``, world body excluded) of MuJoCo RK4 at
    a step h = dt / n (n the smallest integer >= ``refine`` with h <= ``max_step``), sampled at
    t = k dt, k = 0 .. steps, from the scene's initial state. ``mjm`` is not modified."""
    return reference_poses(mjm, dt, steps, max_step, refine)[..., :3]


def reference_poses(mjm, dt: float, steps: int, max_step: float = REFERENCE_STEP,
                    refine: int = REFERENCE_REFINE) -> np.ndarray:
    """(steps + 1, B, 7) body-frame poses of the reference (as ``reference_positions``): ``xpos``
    then ``xquat`` as x, y, z, w (the engine's ``body_q`` layout)."""
    import copy

    import mujoco

    m = copy.copy(mjm)
    n = max(int(refine), math.ceil(dt / max_step - 1e-9))
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    m.opt.timestep = dt / n
    d = mujoco_initial(m)
    out = np.empty((steps + 1, m.nbody - 1, 7))

    def pose():
        return np.concatenate([d.xpos[1:], d.xquat[1:, 1:4], d.xquat[1:, 0:1]], axis=1)

    out[0] = pose()
    for k in range(steps):
        for _ in range(n):
            mujoco.mj_step(m, d)
        mujoco.mj_kinematics(m, d)
        out[k + 1] = pose()
    return out


def max_rotation_error(quats: np.ndarray, reference: np.ndarray) -> float:
    """Largest rotation angle [rad] between ``quats`` and ``reference`` orientations, both
    (T, B, 4) x, y, z, w unit quaternions, over all times and bodies: 2 acos |<q, q_ref>|
    (inf if one is not finite)."""
    q = np.asarray(quats, np.float64)
    r = np.asarray(reference, np.float64)
    if not np.isfinite(q).all():
        return math.inf
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    dot = np.clip(np.abs((q * r).sum(-1)), 0.0, 1.0)
    return float((2.0 * np.arccos(dot)).max(initial=0.0))


@dataclass
class Run:
    """What one world recorded at every outer step: ``body_q`` (T, B, 7) float32 as ``warpphys run
    --out`` writes it, ``body_qd`` (T, B, 6), ``joint_sep`` the largest joint anchor separation
    [m] (maximal solvers, else 0), ``penetration`` the deepest contact over the last half [m],
    and ``diverged`` (a world went non-finite: ``error`` text)."""

    body_q: np.ndarray
    body_qd: np.ndarray
    joint_sep: float = 0.0
    penetration: float = 0.0
    diverged: str | None = None


def simulate(model, setting: Setting, steps: int, sample_joints_every: int = 10) -> Run:
    """Step world 0 of ``model`` (a fresh initial state) ``steps`` outer steps of ``setting``,
    one ``Solver.step(..., steps=substeps)`` call per outer step (the trajectory ``warpphys run
    --out --record-every 1`` writes, bitwise), recording every step."""
    from .diagnostics import joint_errors
    from .solver import Solver, SolverConfig

    solver = Solver(model, SolverConfig(solver=setting.solver, iterations=int(setting.iterations)))
    state, control = model.state(), model.control()
    h = setting.dt / setting.substeps
    qs = [state.body_q.numpy()[0].copy()]
    qds = [state.body_qd.numpy()[0].copy()]
    sep = pen = 0.0
    check_joints = setting.solver.is_maximal and any(int(t) != int(JointType.FREE) for t in model.joint_type_np)
    for k in range(steps):
        solver.step(state, state, control, h, steps=setting.substeps)
        qs.append(state.body_q.numpy()[0].copy())
        qds.append(state.body_qd.numpy()[0].copy())
        if check_joints and (k % sample_joints_every == sample_joints_every - 1 or k == steps - 1):
            sep = max(sep, float(joint_errors(model, state)[0][0].max(initial=0.0)))
        if solver.contact_capacity and 2 * k >= steps:
            depth = solver.contacts(0)["depth"]
            pen = max(pen, float(depth.max(initial=0.0)))
    run = Run(np.stack(qs), np.stack(qds), sep, pen)
    try:
        solver.check()
    except SimulationError as e:
        run.diverged = str(e)
    if not np.isfinite(run.body_q).all():
        run.diverged = run.diverged or "non-finite state"
    return run


class Scene:
    """A scene of the trade: its MJCF ``path``, MuJoCo model, which metrics apply (``kind``) and
    a cache of references per dt. ``model`` is the one-world warpphys Model (reused by every
    setting: ``model.state()`` is a fresh initial state)."""

    def __init__(self, name: str, path: str, device="cpu"):
        import mujoco

        from .mjcf import load_mjcf

        self.name, self.path = name, path
        self.mjm = mujoco.MjModel.from_xml_path(path)
        self.kind = scene_kind(self.mjm)
        self.model = load_mjcf(path, 1, device)[0]
        self._refs: dict = {}

    def reference(self, dt: float, steps: int) -> np.ndarray:
        """(steps + 1, B, 3) reference positions [m] at dt (cached)."""
        return self.reference_poses(dt, steps)[..., :3]

    def reference_poses(self, dt: float, steps: int) -> np.ndarray:
        """(steps + 1, B, 7) reference poses at dt (cached; ``reference_poses``)."""
        key = (float(dt), int(steps))
        if key not in self._refs:
            self._refs[key] = reference_poses(self.mjm, dt, steps)
        return self._refs[key]


def measure(scene: Scene, setting: Setting, seconds: float = 1.0, conservation_seconds: float = 10.0) -> dict:
    """The accuracy metrics of ``setting`` on ``scene`` (keys in the module docstring):
    ``error_m`` is the figure the trade ranks by (the position error for contact-free scenes,
    the rest-height error for a box column, the penetration for other contact scenes),
    ``error_metric`` names it; ``steps`` the outer steps of the first ``seconds``."""
    kind = scene.kind
    steps = steps_for(seconds, setting.dt)
    out = {"steps": steps, "seconds": steps * setting.dt}
    try:
        run = simulate(scene.model, setting, steps)
    except WarpphysError as e:  # a solver that cannot run this scene (e.g. maximal on actuators)
        return {**out, "refused": str(e), "error_m": math.nan, "error_metric": None}
    if run.diverged:
        out["diverged"] = run.diverged
    if setting.solver.is_maximal and any(int(t) != int(JointType.FREE) for t in scene.model.joint_type_np):
        out["joint_sep_m"] = run.joint_sep
    if kind["contacts"]:
        out["penetration_m"] = run.penetration
        if kind["slide"] is not None:
            d, u, b = kind["slide"]
            moved = float(np.dot(run.body_q[-1, b, :3].astype(np.float64) - run.body_q[0, b, :3], u))
            out["slide_error_m"] = abs(moved - d) if np.isfinite(moved) else math.inf
            out.update(error_m=out["slide_error_m"], error_metric="slide_error_m")
        elif kind["column"] is not None:
            rest = np.abs(run.body_q[-1, :, 2].astype(np.float64) - kind["column"]).max()
            out["rest_height_error_m"] = float(rest) if np.isfinite(rest) else math.inf
            out.update(error_m=out["rest_height_error_m"], error_metric="rest_height_error_m")
        else:
            out.update(error_m=run.penetration if not run.diverged else math.inf, error_metric="penetration_m")
    else:
        ref = scene.reference_poses(setting.dt, steps)
        out["pos_error_m"] = max_position_error(run.body_q[:, :, :3], ref[..., :3])
        out["rot_error_rad"] = max_rotation_error(run.body_q[:, :, 3:], ref[..., 3:])
        if _still(ref):
            # Bodies that stay where they are (a spinning free body): the orientation is the trade.
            out.update(error_m=out["rot_error_rad"], error_metric="rot_error_rad")
        else:
            out.update(error_m=out["pos_error_m"], error_metric="pos_error_m")
    if run.diverged:
        out["error_m"] = math.inf
    m = scene.model
    if (kind["conservative"] or kind["free_zero_g"]) and conservation_seconds > 0:
        long = simulate(m, setting, steps_for(conservation_seconds, setting.dt), sample_joints_every=10 ** 9)
        mass, inertia = m.body_mass.numpy()[0], m.body_inertia.numpy()[0]
        com, g = m.body_com.numpy()[0], m.gravity.numpy()[0]
        if kind["conservative"]:
            e = np.array([mechanical_energy(q, qd, mass, inertia, com, g) for q, qd in zip(long.body_q, long.body_qd)])
            out["energy_drift_J"] = float(np.abs(e - e[0]).max()) if np.isfinite(e).all() else math.inf
            out["conservation_seconds"] = conservation_seconds
        if kind["free_zero_g"]:
            pl = [momentum(q, qd, mass, inertia, com) for q, qd in zip(long.body_q, long.body_qd)]
            p = np.array([a for a, _ in pl])
            L = np.array([b for _, b in pl])
            out["momentum_drift"] = float(np.linalg.norm(p - p[0], axis=1).max())
            out["angular_momentum_drift"] = float(np.linalg.norm(L - L[0], axis=1).max())
            out["conservation_seconds"] = conservation_seconds
    return out


def _still(ref: np.ndarray) -> bool:
    """The reference's body frames do not move (below 1 um): rank by orientation instead."""
    return float(np.abs(ref[..., :3] - ref[:1, :, :3]).max(initial=0.0)) < 1e-6


def mujoco_euler_error(scene: Scene, seconds: float = 1.0) -> dict:
    """MuJoCo's own integrator at the scene's own dt, measured as ``measure`` measures warpphys:
    the accuracy row of the baseline. Contact-free: the position error against the same
    reference; contacts: the deepest penetration over the last half (MuJoCo's contact
    ``dist`` < 0) and, for a box column, the rest-height error at the end."""
    import mujoco

    m = scene.mjm
    dt = float(m.opt.timestep)
    steps = steps_for(seconds, dt)
    d = mujoco_initial(m)

    def pose():
        return np.concatenate([d.xpos[1:], d.xquat[1:, 1:4], d.xquat[1:, 0:1]], axis=1)

    xs = [pose()]
    pen = 0.0
    for k in range(steps):
        mujoco.mj_step(m, d)
        mujoco.mj_kinematics(m, d)
        xs.append(pose())
        if 2 * k >= steps and d.ncon:
            pen = max(pen, float(-d.contact.dist[:d.ncon].min()))
    out = {"dt": dt, "steps": steps}
    if scene.kind["contacts"]:
        out["penetration_m"] = pen
        if scene.kind["slide"] is not None:
            dist, u, b = scene.kind["slide"]
            e = abs(float(np.dot(xs[-1][b, :3] - xs[0][b, :3], u)) - dist)
            return {**out, "slide_error_m": e, "error_m": e, "error_metric": "slide_error_m"}
        if scene.kind["column"] is not None:
            e = float(np.abs(xs[-1][:, 2] - scene.kind["column"]).max())
            return {**out, "rest_height_error_m": e, "error_m": e, "error_metric": "rest_height_error_m"}
        return {**out, "error_m": pen, "error_metric": "penetration_m"}
    xs = np.stack(xs)
    ref = scene.reference_poses(dt, steps)
    e = max_position_error(xs[..., :3], ref[..., :3])
    rot = max_rotation_error(xs[..., 3:], ref[..., 3:])
    if _still(ref):
        return {**out, "pos_error_m": e, "rot_error_rad": rot, "error_m": rot, "error_metric": "rot_error_rad"}
    return {**out, "error_m": e, "pos_error_m": e, "rot_error_rad": rot, "error_metric": "pos_error_m"}


def error_of_npz(npz_path: str, scene_path: str) -> float:
    """The position error [m] of a ``warpphys run SCENE --out FILE.npz`` trajectory (recorded
    every step) against the RK4 reference at the run's dt: the figure ``--budget`` promises."""
    import mujoco

    f = np.load(npz_path)
    t, q = f["time"], f["body_q"]
    if len(t) < 2:
        raise WarpphysError(f"{npz_path}: the trajectory has {len(t)} frame(s); record every step (--record-every 1)")
    dt = float(t[1] - t[0])
    if not np.allclose(np.diff(t), dt, rtol=1e-6):
        raise WarpphysError(f"{npz_path}: frames are not evenly spaced; record every step (--record-every 1)")
    ref = reference_positions(mujoco.MjModel.from_xml_path(scene_path), dt, len(t) - 1)
    return max_position_error(q[:, 0, :, :3], ref)


# -- Pareto front and budget -----------------------------------------------------------------

def pareto_front(rows: list, error_key: str = "error_m", speed_key: str = "sim_s_per_s") -> list:
    """The rows no other row dominates: none has an error <= and a speed >= with one of them
    strict. Rows with a non-finite error or speed (diverged, refused) are left out. Returned
    fastest first (so errors increase along the list)."""
    ok = [r for r in rows if np.isfinite(r.get(error_key, math.nan)) and np.isfinite(r.get(speed_key, math.nan))]
    ok.sort(key=lambda r: (-r[speed_key], r[error_key]))
    front, best = [], math.inf
    for r in ok:
        if r[error_key] < best:
            front.append(r)
            best = r[error_key]
    return front


def fastest_within(rows: list, budget: float, error_key: str = "error_m", speed_key: str = "sim_s_per_s"):
    """The fastest row (largest ``speed_key``) whose ``error_key`` is at most ``budget``; on equal
    speed the smaller error. None if no row is within budget."""
    ok = [r for r in rows if np.isfinite(r.get(error_key, math.nan)) and r[error_key] <= budget
          and np.isfinite(r.get(speed_key, math.nan))]
    if not ok:
        return None
    return min(ok, key=lambda r: (-r[speed_key], r[error_key]))


def grid(solvers, iterations, dts, substeps, iterations_matter=None) -> list:
    """The settings of a sweep: every solver x iterations x dt x substeps. ``iterations_matter``
    (solver -> bool): where False (a reduced model without any constraint row: the sweeps have
    nothing to solve) only the first iteration count is kept, as the others step the same."""
    out = []
    for s in solvers:
        its = iterations if iterations_matter is None or iterations_matter(s) else iterations[:1]
        for k in its:
            for dt in dts:
                for n in substeps:
                    out.append(Setting(s, int(k), float(dt), int(n)))
    return out


def with_speed(row: dict, world_steps_per_s: float) -> dict:
    """``row`` with ``world_steps_per_s`` and ``sim_s_per_s`` (simulated seconds per wall second
    over all worlds) set."""
    return {**row, "world_steps_per_s": world_steps_per_s, "sim_s_per_s": world_steps_per_s * row["dt"]}


def replace(setting: Setting, **kw) -> Setting:
    return dataclasses.replace(setting, **kw)
