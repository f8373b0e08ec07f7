"""Batched learning environments: Gymnasium's v5 MuJoCo tasks on the reduced-coordinate solver.

``make_vec(env_id, num_envs, device="cpu", seed=None, **kwargs)`` returns a ``VecEnv`` with
Gymnasium's ``VectorEnv`` interface (``reset(seed=, options=)``, ``step(actions)``, the
``single_*`` and batched spaces, next-step autoreset by default). Everything a step does runs
on the device in three launches (actions in; the solver's graph of ``frame_skip`` steps;
observations, rewards, terminations, truncations and the resets of the worlds that finished),
with no host synchronization and no allocation; the returned arrays are the env's own
buffers, overwritten by the next ``step`` / ``reset`` (copy what you keep).

Gymnasium is optional: without it the spaces are ``warpphys.envs.Box`` (shape, dtype, low,
high) and ``VecEnv`` is a plain class with the same methods.
"""

from __future__ import annotations

import enum
import os
from dataclasses import dataclass

import numpy as np
import warp as wp

from .errors import WarpphysError
from .kernels import envs as ke
from .solver import Solver, SolverConfig
from .tree import MJ_BALL, MJ_FREE
from .types import SolverType

try:  # optional extra
    import gymnasium as _gym
    from gymnasium.vector import VectorEnv as _VectorBase
    from gymnasium.vector.utils import batch_space as _batch_space
except ImportError:  # pragma: no cover - exercised where gymnasium is absent
    _gym = None
    _VectorBase = object
    _batch_space = None


class ArrayBackend(enum.Enum):
    """What ``reset`` / ``step`` return: the Warp arrays themselves (WARP), numpy arrays
    (NUMPY: zero-copy views on CPU, copies from a CUDA device), or DLPack views for PyTorch
    (TORCH, ``wp.to_torch``) and JAX (JAX, ``wp.to_jax``), zero-copy on either device."""

    WARP = "warp"
    NUMPY = "numpy"
    TORCH = "torch"
    JAX = "jax"


class AutoresetMode(enum.Enum):
    """Gymnasium's autoreset modes (gymnasium.vector.AutoresetMode). NEXT_STEP (Gymnasium's
    default): the step after a world terminates or truncates resets it and returns its reset
    observation with reward 0, terminated and truncated False (the action is ignored).
    SAME_STEP: the finishing step resets the world at once and returns the reset observation;
    the last observation is in ``infos["final_obs"]``. DISABLED: no autoreset; reset finished
    worlds with ``reset(options={"reset_mask": mask})``."""

    NEXT_STEP = ke.AUTORESET_NEXT_STEP
    SAME_STEP = ke.AUTORESET_SAME_STEP
    DISABLED = ke.AUTORESET_DISABLED


@dataclass
class Box:
    """A box space (used when gymnasium is not installed): ``low`` <= x <= ``high``."""

    low: np.ndarray
    high: np.ndarray
    shape: tuple
    dtype: np.dtype

    def contains(self, x) -> bool:
        x = np.asarray(x)
        return x.shape == self.shape and bool(np.all(x >= self.low) and np.all(x <= self.high))

    def sample(self, rng: np.random.Generator | None = None) -> np.ndarray:
        """Uniform in the box (bounded dimensions; unbounded ones normal)."""
        rng = rng or np.random.default_rng()
        lo, hi = np.broadcast_to(self.low, self.shape), np.broadcast_to(self.high, self.shape)
        bounded = np.isfinite(lo) & np.isfinite(hi)
        x = np.where(bounded, rng.uniform(np.where(bounded, lo, 0.0), np.where(bounded, hi, 1.0)),
                     rng.standard_normal(self.shape))
        return x.astype(self.dtype)


def _box(low, high, shape, dtype=np.float32):
    low = np.broadcast_to(np.asarray(low, dtype), shape).copy()
    high = np.broadcast_to(np.asarray(high, dtype), shape).copy()
    if _gym is not None:
        return _gym.spaces.Box(low=low, high=high, shape=shape, dtype=dtype)
    return Box(low, high, tuple(shape), np.dtype(dtype))


def _batched(space, n: int):
    if _batch_space is not None:
        return _batch_space(space, n)
    return Box(np.broadcast_to(space.low, (n,) + space.shape).copy(),
               np.broadcast_to(space.high, (n,) + space.shape).copy(), (n,) + space.shape, space.dtype)


@dataclass(frozen=True)
class TaskSpec:
    """One Gymnasium v5 task: its kernel code, model file, frame skip and keyword arguments
    with Gymnasium's defaults (gymnasium/envs/mujoco/*_v5.py), and its ``info`` terms."""

    task: int
    xml_file: str
    frame_skip: int
    kwargs: dict
    info: tuple  # (name, EnvArrays.info column)
    max_episode_steps: int = 1000  # gymnasium/envs/__init__.py registers 1000 (Reacher: 50, Pusher: 100)


_I = ke
_LOCOMOTION_INFO = (("x_position", _I.INFO_X_POSITION), ("x_velocity", _I.INFO_X_VELOCITY),
                    ("reward_forward", _I.INFO_REWARD_FORWARD), ("reward_ctrl", _I.INFO_REWARD_CTRL),
                    ("reward_survive", _I.INFO_REWARD_SURVIVE))

TASKS = {
    "InvertedPendulum-v5": TaskSpec(ke.TASK_INVERTED_PENDULUM, "inverted_pendulum.xml", 2,
                                    {"reset_noise_scale": 0.01}, (("reward_survive", _I.INFO_REWARD_SURVIVE),)),
    "InvertedDoublePendulum-v5": TaskSpec(
        ke.TASK_INVERTED_DOUBLE_PENDULUM, "inverted_double_pendulum.xml", 5,
        {"healthy_reward": 10.0, "reset_noise_scale": 0.1},
        (("reward_survive", _I.INFO_REWARD_SURVIVE), ("distance_penalty", _I.INFO_DISTANCE_PENALTY),
         ("velocity_penalty", _I.INFO_VELOCITY_PENALTY))),
    "HalfCheetah-v5": TaskSpec(
        ke.TASK_HALF_CHEETAH, "half_cheetah.xml", 5,
        {"forward_reward_weight": 1.0, "ctrl_cost_weight": 0.1, "reset_noise_scale": 0.1,
         "exclude_current_positions_from_observation": True}, _LOCOMOTION_INFO[:4]),
    "Hopper-v5": TaskSpec(
        ke.TASK_HOPPER, "hopper.xml", 4,
        {"forward_reward_weight": 1.0, "ctrl_cost_weight": 1e-3, "healthy_reward": 1.0,
         "terminate_when_unhealthy": True, "healthy_state_range": (-100.0, 100.0),
         "healthy_z_range": (0.7, float("inf")), "healthy_angle_range": (-0.2, 0.2), "reset_noise_scale": 5e-3,
         "exclude_current_positions_from_observation": True}, _LOCOMOTION_INFO),
    "Walker2d-v5": TaskSpec(
        ke.TASK_WALKER2D, "walker2d_v5.xml", 4,
        {"forward_reward_weight": 1.0, "ctrl_cost_weight": 1e-3, "healthy_reward": 1.0,
         "terminate_when_unhealthy": True, "healthy_z_range": (0.8, 2.0), "healthy_angle_range": (-1.0, 1.0),
         "reset_noise_scale": 5e-3, "exclude_current_positions_from_observation": True}, _LOCOMOTION_INFO),
    "Ant-v5": TaskSpec(
        ke.TASK_ANT, "ant.xml", 5,
        {"forward_reward_weight": 1.0, "ctrl_cost_weight": 0.5, "contact_cost_weight": 5e-4, "healthy_reward": 1.0,
         "main_body": 1, "terminate_when_unhealthy": True, "healthy_z_range": (0.2, 1.0),
         "contact_force_range": (-1.0, 1.0), "reset_noise_scale": 0.1,
         "exclude_current_positions_from_observation": True, "include_cfrc_ext_in_observation": True},
        _LOCOMOTION_INFO + (("y_velocity", _I.INFO_Y_VELOCITY), ("reward_contact", _I.INFO_REWARD_CONTACT))),
    "Swimmer-v5": TaskSpec(
        ke.TASK_SWIMMER, "swimmer.xml", 4,
        {"forward_reward_weight": 1.0, "ctrl_cost_weight": 1e-4, "reset_noise_scale": 0.1,
         "exclude_current_positions_from_observation": True},
        (("x_position", _I.INFO_X_POSITION), ("y_position", _I.INFO_Y_POSITION),
         ("distance_from_origin", _I.INFO_DISTANCE_FROM_ORIGIN), ("x_velocity", _I.INFO_X_VELOCITY),
         ("y_velocity", _I.INFO_Y_VELOCITY), ("reward_forward", _I.INFO_REWARD_FORWARD),
         ("reward_ctrl", _I.INFO_REWARD_CTRL))),
    "Reacher-v5": TaskSpec(
        ke.TASK_REACHER, "reacher.xml", 2, {"reward_dist_weight": 1.0, "reward_control_weight": 1.0},
        (("reward_dist", _I.INFO_REWARD_DIST), ("reward_ctrl", _I.INFO_REWARD_CTRL)), max_episode_steps=50),
    "Pusher-v5": TaskSpec(
        ke.TASK_PUSHER, "pusher_v5.xml", 5,
        {"reward_near_weight": 0.5, "reward_dist_weight": 1.0, "reward_control_weight": 0.1},
        (("reward_dist", _I.INFO_REWARD_DIST), ("reward_ctrl", _I.INFO_REWARD_CTRL),
         ("reward_near", _I.INFO_REWARD_NEAR)), max_episode_steps=100),
    "HumanoidStandup-v5": TaskSpec(
        ke.TASK_HUMANOID_STANDUP, "humanoidstandup.xml", 5,
        {"uph_cost_weight": 1.0, "ctrl_cost_weight": 0.1, "impact_cost_weight": 0.5e-6,
         "impact_cost_range": (-float("inf"), 10.0), "reset_noise_scale": 1e-2,
         "exclude_current_positions_from_observation": True, "include_cinert_in_observation": True,
         "include_cvel_in_observation": True, "include_qfrc_actuator_in_observation": True,
         "include_cfrc_ext_in_observation": True},
        (("x_position", _I.INFO_X_POSITION), ("y_position", _I.INFO_Y_POSITION),
         ("z_distance_from_origin", _I.INFO_Z_DISTANCE), ("reward_linup", _I.INFO_REWARD_FORWARD),
         ("reward_quadctrl", _I.INFO_REWARD_CTRL), ("reward_impact", _I.INFO_REWARD_CONTACT))),
    "Humanoid-v5": TaskSpec(
        ke.TASK_HUMANOID, "humanoid.xml", 5,
        {"forward_reward_weight": 1.25, "ctrl_cost_weight": 0.1, "contact_cost_weight": 5e-7,
         "contact_cost_range": (-float("inf"), 10.0), "healthy_reward": 5.0, "terminate_when_unhealthy": True,
         "healthy_z_range": (1.0, 2.0), "reset_noise_scale": 1e-2, "exclude_current_positions_from_observation": True,
         "include_cinert_in_observation": True, "include_cvel_in_observation": True,
         "include_qfrc_actuator_in_observation": True, "include_cfrc_ext_in_observation": True},
        (("x_position", _I.INFO_X_POSITION), ("y_position", _I.INFO_Y_POSITION),
         ("distance_from_origin", _I.INFO_DISTANCE_FROM_ORIGIN), ("x_velocity", _I.INFO_X_VELOCITY),
         ("y_velocity", _I.INFO_Y_VELOCITY), ("reward_survive", _I.INFO_REWARD_SURVIVE),
         ("reward_forward", _I.INFO_REWARD_FORWARD), ("reward_ctrl", _I.INFO_REWARD_CTRL),
         ("reward_contact", _I.INFO_REWARD_CONTACT))),
}

# Keyword arguments every task takes besides its own (Gymnasium's make / MujocoEnv ones that
# apply to a batched env without rendering).
_COMMON = ("xml_file", "frame_skip", "max_episode_steps", "autoreset_mode", "backend", "solver_config", "world_offset")
# Gymnasium's rendering arguments: refused by name (no renderer here).
_RENDER = ("render_mode", "width", "height", "camera_id", "camera_name", "default_camera_config",
           "max_geom", "visual_options")


def gymnasium_assets() -> str:
    """Directory of Gymnasium's MuJoCo model files (needs gymnasium installed)."""
    if _gym is None:
        raise WarpphysError("gymnasium is not installed: the tasks use its model files"
                            " (pip install gymnasium, or pass xml_file=PATH)")
    return os.path.join(os.path.dirname(_gym.__file__), "envs", "mujoco", "assets")


def _model_path(env_id: str, xml_file: str) -> str:
    # Gymnasium's rule (MujocoEnv's expand_model_path): ".", "/" and "~" paths as given,
    # bare names in its assets directory.
    if xml_file.startswith((".", "/", "~")):
        path = os.path.expanduser(xml_file)
    else:
        path = os.path.join(gymnasium_assets(), xml_file)
    if not os.path.isfile(path):
        raise WarpphysError(f"{env_id}: xml_file {xml_file!r}: no such file ({path})")
    return path


def make_vec(env_id: str, num_envs: int, device="cpu", seed: int | None = None, **kwargs) -> VecEnv:
    """A batched ``env_id`` (one of ``TASKS``) of ``num_envs`` worlds on ``device``.

    Keyword arguments: the task's Gymnasium v5 ones (``TASKS[env_id].kwargs``, same defaults),
    ``xml_file``, ``frame_skip``, ``max_episode_steps`` (TimeLimit, default the registered one: 1000, Reacher 50, Pusher 100; 0: none),
    ``autoreset_mode`` (AutoresetMode), ``backend`` (ArrayBackend, default WARP),
    ``solver_config`` (a SolverConfig; default the reduced solver's) and ``world_offset`` (the
    global index of world 0 when these worlds are a shard of a larger batch: resets and
    ``randomize`` draw from (seed, world_offset + w), so shards reproduce one big batch;
    ``warpphys.distributed``). ``seed`` seeds the first ``reset`` (as ``reset(seed=seed)``)."""
    spec = TASKS.get(env_id)
    if spec is None:
        raise WarpphysError(f"unknown env_id {env_id!r}: supported are {', '.join(TASKS)}")
    for k in kwargs:
        if k in _RENDER:
            raise WarpphysError(f"{env_id}: keyword {k!r} is not supported (no rendering in warpphys.envs)")
        if k not in spec.kwargs and k not in _COMMON:
            raise WarpphysError(f"{env_id}: unknown keyword {k!r}; supported: "
                                + ", ".join(list(spec.kwargs) + list(_COMMON)))
    if not (isinstance(num_envs, (int, np.integer)) and num_envs >= 1):
        raise WarpphysError(f"{env_id}: num_envs must be an int >= 1, got {num_envs!r}")
    return VecEnv(env_id, spec, int(num_envs), device, seed, kwargs)


class VecEnv(_VectorBase):
    """``num_envs`` worlds of one Gymnasium v5 task stepped together (see the module doc).

    Attributes: ``num_envs``; ``single_observation_space`` Box(-inf, inf, (O,), float32),
    ``single_action_space`` Box(ctrlrange, (NU,), float32), ``observation_space`` /
    ``action_space`` batched (W, ...); ``dt`` [s] = timestep * frame_skip; ``model``,
    ``mjmodel``, ``solver``, ``state`` (joint_q (W, NQ), joint_qd (W, NV), body_q (W, B)),
    ``control``; ``metadata["autoreset_mode"]``.
    """

    def __init__(self, env_id: str, spec: TaskSpec, num_envs: int, device, seed, kwargs: dict):
        from .mjcf import load_mjcf

        opts = dict(spec.kwargs)
        opts.update({k: v for k, v in kwargs.items() if k in spec.kwargs})
        self.env_id = env_id
        self.task = spec
        self.options = opts
        self.num_envs = W = num_envs
        self.frame_skip = int(kwargs.get("frame_skip", spec.frame_skip))
        if self.frame_skip < 1:
            raise WarpphysError(f"{env_id}: frame_skip must be >= 1, got {self.frame_skip}")
        self.max_episode_steps = int(kwargs.get("max_episode_steps", spec.max_episode_steps) or 0)
        mode = kwargs.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        if _gym is not None and isinstance(mode, _gym.vector.AutoresetMode):
            mode = AutoresetMode[mode.name]
        if not isinstance(mode, AutoresetMode):
            raise WarpphysError(f"{env_id}: autoreset_mode must be an AutoresetMode, got {mode!r}")
        self.autoreset_mode = mode
        backend = kwargs.get("backend", ArrayBackend.WARP)
        if not isinstance(backend, ArrayBackend):
            raise WarpphysError(f"{env_id}: backend must be an ArrayBackend, got {backend!r}")
        self.backend = backend
        config = kwargs.get("solver_config") or SolverConfig(solver=SolverType.REDUCED)
        if config.solver != SolverType.REDUCED:
            raise WarpphysError(f"{env_id}: solver_config.solver must be SolverType.REDUCED, got {config.solver!r}")
        # In SIMD lanes where the model allows (ReducedSolver: bitwise the same results); after
        # every call the lane solver leaves in Scratch / TreeScratch what the observation,
        # reward and reset kernels read (impulses, contact rows, joint-row Jacobians, COMs), and a
        # reset world's Scratch.prev_count = 0 clears its lane contact impulses.

        path = _model_path(env_id, kwargs.get("xml_file", spec.xml_file))
        self.model, self.mjmodel = load_mjcf(path, world_count=W, device=device)
        m = self.mjmodel
        self.device = self.model.device
        self.solver = Solver(self.model, config)
        self.state = self.model.state()
        self.control = self.model.control()
        self.timestep = float(m.opt.timestep)
        self.dt = self.timestep * self.frame_skip
        tree = self.model.tree
        nq, nv, nu = tree.nq, tree.nv, tree.nu

        # Gymnasium's init_qpos / init_qvel: MjData's qpos after creation (qpos0), zero qvel.
        from .tree import qpos_to_joint_q

        q0 = qpos_to_joint_q(m, np.asarray(m.qpos0, np.float64)[None])[0]
        qpos_index = np.arange(nq)
        quat_start = []
        for j in range(m.njnt):
            t = int(m.jnt_type[j])
            if t in (MJ_FREE, MJ_BALL):
                a = int(m.jnt_qposadr[j]) + (3 if t == MJ_FREE else 0)
                qpos_index[a:a + 4] = [a + 3, a, a + 1, a + 2]  # qpos w, x, y, z <- joint_q x, y, z, w
                quat_start.append(a)

        p = ke.TaskParams()
        p.dt = self.dt
        p.substep_dt = self.timestep
        excl = bool(opts.get("exclude_current_positions_from_observation", False))
        p.skip_qpos = (2 if spec.task in (ke.TASK_ANT, ke.TASK_HUMANOID, ke.TASK_HUMANOID_STANDUP, ke.TASK_SWIMMER)
                       else 1) if excl else 0
        p.vel_clip = 10.0 if spec.task in (ke.TASK_HOPPER, ke.TASK_WALKER2D) else float("inf")
        p.forward_weight = float(opts.get("forward_reward_weight", 0.0))
        p.ctrl_weight = float(opts.get("ctrl_cost_weight", 0.0))
        p.contact_weight = float(opts.get("contact_cost_weight", 0.0))
        p.healthy_reward = float(opts.get("healthy_reward", 0.0))
        p.terminate_when_unhealthy = int(bool(opts.get("terminate_when_unhealthy", False)))
        p.z_lo, p.z_hi = (float(v) for v in opts.get("healthy_z_range", (0.0, 0.0)))
        p.angle_lo, p.angle_hi = (float(v) for v in opts.get("healthy_angle_range", (0.0, 0.0)))
        p.state_lo, p.state_hi = (float(v) for v in opts.get("healthy_state_range", (0.0, 0.0)))
        p.contact_lo, p.contact_hi = (float(v) for v in opts.get("contact_force_range", (0.0, 0.0)))
        p.include_cfrc = int(bool(opts.get("include_cfrc_ext_in_observation", False)))
        p.include_cinert = int(bool(opts.get("include_cinert_in_observation", False)))
        p.include_cvel = int(bool(opts.get("include_cvel_in_observation", False)))
        p.include_qfrc_actuator = int(bool(opts.get("include_qfrc_actuator_in_observation", False)))
        p.cost_lo, p.cost_hi = (float(v) for v in opts.get("contact_cost_range", (0.0, 0.0)))
        humanoid = spec.task in (ke.TASK_HUMANOID, ke.TASK_HUMANOID_STANDUP)
        p.mass_center = int(spec.task == ke.TASK_HUMANOID)
        if spec.task == ke.TASK_HUMANOID_STANDUP:
            # Its reward terms in the Humanoid's parameters: the height rate's weight, the impact
            # cost's weight and range.
            p.forward_weight = float(opts["uph_cost_weight"])
            p.contact_weight = float(opts["impact_cost_weight"])
            p.cost_lo, p.cost_hi = (float(v) for v in opts["impact_cost_range"])
        p.planar_xy = int(spec.task == ke.TASK_SWIMMER)
        self.world_offset = int(kwargs.get("world_offset", 0))
        if self.world_offset < 0:
            raise WarpphysError(f"{env_id}: world_offset must be >= 0, got {self.world_offset}")
        p.world_offset = self.world_offset
        p.site_body, p.site_pos, p.main_body, p.main_body_is_root = -1, wp.vec3(0.0), -1, 0
        if spec.task == ke.TASK_INVERTED_DOUBLE_PENDULUM:
            if m.nsite < 1:
                raise WarpphysError(f"{env_id}: {path}: the task reads site 0 (the pole tip); the model has none")
            p.site_body = int(m.site_bodyid[0]) - 1
            p.site_pos = wp.vec3(*(float(v) for v in m.site_pos[0]))
        if spec.task == ke.TASK_ANT:
            mb = opts["main_body"]
            import mujoco

            b = mb if isinstance(mb, (int, np.integer)) else mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, mb)
            if not (1 <= int(b) < m.nbody):
                raise WarpphysError(f"{env_id}: main_body {mb!r} is not a body of {path} (1 .. {m.nbody - 1})")
            p.main_body = int(b) - 1
            j = int(m.body_jntadr[b])
            # A free joint at the body origin: the body frame's position is qpos[adr:adr + 3].
            p.main_body_is_root = int(j >= 0 and int(m.jnt_type[j]) == MJ_FREE and int(m.jnt_qposadr[j]) == 0
                                      and np.allclose(m.jnt_pos[j], 0.0))
        p.max_steps = self.max_episode_steps
        # Reacher-v5 has no reset_noise_scale: U(-0.1, 0.1) on qpos, U(-0.005, 0.005) on qvel.
        reacher = spec.task == ke.TASK_REACHER
        pusher = spec.task == ke.TASK_PUSHER
        # Pusher-v5: init_qpos exactly (its object drawn), U(-0.005, 0.005) on qvel.
        p.noise_scale = 0.1 if reacher else 0.0 if pusher else float(opts["reset_noise_scale"])
        p.qvel_scale = 0.005 if (reacher or pusher) else p.noise_scale
        p.goal_radius, p.fingertip_body, p.target_body, p.dist_weight = 0.0, -1, -1, 0.0
        p.near_weight, p.goal_body, p.cylinder_reset = 0.0, -1, int(pusher)
        if pusher:
            import mujoco

            ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in ("tips_arm", "object", "goal")]
            if min(ids) < 1 or m.nq < 11 or m.nv < 11:
                raise WarpphysError(f"{env_id}: {path}: the task reads bodies 'tips_arm', 'object', 'goal', the"
                                    " arm's 7 joints first and the object's and goal's slides last")
            p.fingertip_body, p.target_body, p.goal_body = ids[0] - 1, ids[1] - 1, ids[2] - 1
            p.near_weight = float(opts["reward_near_weight"])
            p.dist_weight = float(opts["reward_dist_weight"])
            p.ctrl_weight = float(opts["reward_control_weight"])
        if reacher:
            import mujoco

            ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in ("fingertip", "target")]
            if min(ids) < 1 or m.nq < 4:
                raise WarpphysError(f"{env_id}: {path}: the task reads bodies 'fingertip' and 'target' and the"
                                    " target's two slide coordinates last in qpos")
            p.goal_radius = 0.2
            p.fingertip_body, p.target_body = ids[0] - 1, ids[1] - 1
            p.dist_weight = float(opts["reward_dist_weight"])
            p.ctrl_weight = float(opts["reward_control_weight"])
        # reset_model: qpos noise uniform in every task; qvel noise normal in
        # InvertedDoublePendulum, HalfCheetah and Ant, uniform in the others.
        p.qvel_noise = ke.NOISE_NORMAL if spec.task in (ke.TASK_INVERTED_DOUBLE_PENDULUM, ke.TASK_HALF_CHEETAH,
                                                       ke.TASK_ANT) else ke.NOISE_UNIFORM
        self.params = p

        B = self.model.body_count
        if spec.task == ke.TASK_INVERTED_DOUBLE_PENDULUM:
            obs_dim = 2 * nq - 1 + nv + 1
        elif reacher:
            obs_dim = 10
        elif pusher:
            obs_dim = 23
        else:
            obs_dim = nq - p.skip_qpos + nv + (6 * B if (spec.task == ke.TASK_ANT and p.include_cfrc) else 0)
        if humanoid:
            # Gymnasium's humanoid obs_size: cinert[1:] 10 B, cvel[1:] 6 B, qfrc_actuator[6:]
            # (qvel.size - 6), cfrc_ext[1:] 6 B, each where included.
            obs_dim += (10 * B * p.include_cinert + 6 * B * p.include_cvel + (nv - 6) * p.include_qfrc_actuator
                        + 6 * B * p.include_cfrc)
        self.obs_dim = obs_dim
        dev = self.device
        z = lambda shape, dtype=float: wp.zeros(shape, dtype=dtype, device=dev)
        e = ke.EnvArrays()
        e.qpos_index = wp.array(qpos_index.astype(np.int32), dtype=int, device=dev)
        e.quat_start = wp.array(np.asarray(quat_start, np.int32), dtype=int, device=dev)
        e.q0 = wp.array(q0.astype(np.float32), dtype=float, device=dev)
        e.qd0 = wp.array(np.zeros(nv, np.float32), dtype=float, device=dev)
        e.actions = z((W, nu))
        e.obs = z((W, obs_dim))
        e.final_obs = z((W, obs_dim if mode == AutoresetMode.SAME_STEP else 0))
        e.reward = z(W)
        e.terminated = z(W, wp.bool)
        e.truncated = z(W, wp.bool)
        e.needs_reset = z(W, wp.bool)
        e.elapsed = z(W, int)
        e.episode = z(W, int)
        e.xy_before = z(W, wp.vec2)
        e.info = z((W, ke.INFO_COLUMNS))
        e.cfrc = z((W, B if (spec.task == ke.TASK_ANT or humanoid) else 0, 6))
        e.qfrc_constraint0 = z(W)
        idp = spec.task == ke.TASK_INVERTED_DOUBLE_PENDULUM
        e.q_prev = z((W, nq if (idp or humanoid or reacher or pusher) else 0))
        e.body_prev = z((W, B if (idp or humanoid or reacher or pusher) else 0), wp.transform)
        e.qd_prev = z((W, nv if humanoid else 0))
        e.body_qd_prev = z((W, B if humanoid else 0), wp.spatial_vector)
        e.qfrc_actuator = z((W, nv if humanoid else 0))
        e.body_mass = self.model.body_mass
        e.act = self.state.act  # reset_world writes e.act0 into the reset worlds' activations
        e.act0 = z(tree.na)
        # Humanoid reads MuJoCo's com-based quantities of the last substep's start: the step
        # runs frame_skip - 1 substeps, keeps the state, then the last one (the same steps: a
        # solver call's steps are the steps of separate calls, bitwise).
        self._snapshot_last = humanoid
        if humanoid and (tree.arrays.act_tendon.numpy() >= 0).any():
            raise WarpphysError(f"{env_id}: {path}: an actuator with a tendon transmission: the observed"
                                " qfrc_actuator supports joint transmissions only")
        self.arrays = e
        self._actions_in = z((W, nu))
        self._no_mask = wp.zeros(0, dtype=wp.bool, device=dev)
        self._mask = z(W, wp.bool)
        self._pre, self._post, self._reset_kernel = ke.make_env_kernels(spec.task)
        self._seed = None if seed is None else self._check_seed(seed)
        self._pending_seed = self._seed is not None

        lo = np.asarray(m.actuator_ctrlrange[:, 0], np.float32)
        hi = np.asarray(m.actuator_ctrlrange[:, 1], np.float32)
        limited = np.asarray(m.actuator_ctrllimited, bool) if hasattr(m, "actuator_ctrllimited") else np.ones(nu, bool)
        lo = np.where(limited, lo, -np.inf).astype(np.float32)
        hi = np.where(limited, hi, np.inf).astype(np.float32)
        self.single_action_space = _box(lo, hi, (nu,))
        self.single_observation_space = _box(-np.inf, np.inf, (obs_dim,))
        self.action_space = _batched(self.single_action_space, W)
        self.observation_space = _batched(self.single_observation_space, W)
        self.metadata = {"autoreset_mode": (_gym.vector.AutoresetMode[mode.name] if _gym is not None else mode),
                         "render_fps": int(np.round(1.0 / self.dt))}
        self.render_mode = None
        self.closed = False
        self.solver.compile()

    # -- helpers ---------------------------------------------------------------------------
    def _check_seed(self, seed) -> int:
        if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool):
            raise WarpphysError(f"{self.env_id}: seed must be an int (one seed for all worlds: world w of"
                                f" episode e draws from (seed, w, e)), got {seed!r}")
        return int(seed) & 0x7FFFFFFF

    def _inputs(self):
        st, sv = self.state, self.solver
        return [self.model.arrays, self.model.tree.arrays, sv.scratch, sv.tree_scratch, self.control.arrays(),
                self.arrays, self.params,
                st.joint_q, st.joint_qd, st.body_q, st.body_qd]

    def _out(self, a):
        b = self.backend
        if b == ArrayBackend.WARP:
            return a
        if b == ArrayBackend.NUMPY:
            return a.numpy()
        if b == ArrayBackend.TORCH:
            return wp.to_torch(a)
        return wp.to_jax(a)

    def _actions(self, actions) -> wp.array:
        W, nu = self.num_envs, self.model.tree.nu
        if isinstance(actions, wp.array):
            if actions.shape != (W, nu) or actions.dtype != wp.float32:
                raise WarpphysError(f"{self.env_id}: actions must be ({W}, {nu}) float32, got a"
                                    f" {actions.shape} {wp.types.type_repr(actions.dtype)} warp array")
            if actions.device == self.device:
                return actions
            wp.copy(self._actions_in, actions)
            return self._actions_in
        mod = type(actions).__module__.split(".")[0]
        if mod == "torch":
            return self._actions(wp.from_torch(actions.detach().contiguous().float()))
        if mod in ("jax", "jaxlib"):
            return self._actions(wp.from_jax(actions))
        a = np.asarray(actions)
        if a.shape != (W, nu):
            raise WarpphysError(f"{self.env_id}: actions must have shape ({W}, {nu}), got {a.shape}")
        if self.device.is_cpu:
            np.copyto(self._actions_in.numpy(), a, casting="unsafe")  # the numpy view is the buffer
        else:
            self._actions_in.assign(a.astype(np.float32))
        return self._actions_in

    # -- the VectorEnv interface -----------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Reset every world (or those of ``options["reset_mask"]``: a (W,) bool numpy or Warp
        array; a Warp array on the device costs no host synchronization) to Gymnasium's
        reset_model state: initial qpos plus U(-s, s), initial qvel plus U(-s, s) or s N(0, 1)
        (s = reset_noise_scale), drawn from (seed, world, episode). ``seed`` restarts the
        episode counters of the worlds it resets. Returns (observations (W, O), infos {})."""
        if seed is not None:
            self._seed = self._check_seed(seed)
            restart = True
        else:
            restart = self._pending_seed
            if self._seed is None:
                self._seed = int(np.random.SeedSequence().entropy % 0x7FFFFFFF)
                restart = True
        self._pending_seed = False
        mask = self._no_mask
        options = dict(options or {})
        if "reset_mask" in options:
            m = options.pop("reset_mask")
            if isinstance(m, wp.array):
                if m.shape != (self.num_envs,) or m.dtype != wp.bool:
                    raise WarpphysError(f"{self.env_id}: options['reset_mask'] must be a ({self.num_envs},) bool"
                                        f" array, got {m.shape} {wp.types.type_repr(m.dtype)}")
                mask = m if m.device == self.device else wp.clone(m, device=self.device)
            else:
                m = np.asarray(m)
                if m.shape != (self.num_envs,) or m.dtype != np.bool_:
                    raise WarpphysError(f"{self.env_id}: options['reset_mask'] must be a ({self.num_envs},) bool"
                                        f" array, got shape {m.shape} dtype {m.dtype}")
                self._mask.assign(m)
                mask = self._mask
        if options:
            raise WarpphysError(f"{self.env_id}: unknown reset option(s) {', '.join(map(repr, options))};"
                                " supported: 'reset_mask'")
        wp.launch(self._reset_kernel, dim=self.num_envs, device=self.device,
                  inputs=self._inputs() + [mask, int(restart), int(self._seed)])
        return self._out(self.arrays.obs), {}

    def step(self, actions):
        """Apply ``actions`` (W, NU) (numpy, Warp, torch or JAX; Gymnasium's ``data.ctrl``) for
        ``frame_skip`` solver steps. Returns (observations (W, O) float32, rewards (W,)
        float32, terminated (W,) bool, truncated (W,) bool, infos): infos hold Gymnasium's
        per-step terms of the task (e.g. ``x_velocity``, ``reward_ctrl``) as (W,) arrays with
        their ``_name`` masks; SAME_STEP adds ``final_obs`` (rows of the finished worlds)."""
        e = self.arrays
        if self._seed is None:
            raise WarpphysError(f"{self.env_id}: call reset() before step()")
        a = self._actions(actions)
        st = self.state
        wp.launch(self._pre, dim=self.num_envs, device=self.device,
                  inputs=[e, self.params, a, self.control.ctrl, st.joint_q, st.body_q])
        if self._snapshot_last:
            if self.frame_skip > 1:
                self.solver.step(st, st, self.control, self.timestep, steps=self.frame_skip - 1)
            wp.launch(ke.snapshot_state, dim=self.num_envs, device=self.device,
                      inputs=[st.joint_q, st.joint_qd, e.q_prev, e.qd_prev])
            self.solver.step(st, st, self.control, self.timestep, steps=1)
        else:
            self.solver.step(st, st, self.control, self.timestep, steps=self.frame_skip)
        wp.launch(self._post, dim=self.num_envs, device=self.device,
                  inputs=self._inputs() + [int(self.autoreset_mode.value), int(self._seed)])
        infos = {}
        for name, col in self.task.info:
            infos[name] = self._out(self._info_column(col))
            infos["_" + name] = self._all_true()
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            done = e.terminated.numpy() | e.truncated.numpy()
            infos["final_obs"] = self._out(e.final_obs)
            infos["_final_obs"] = done
        return self._out(e.obs), self._out(e.reward), self._out(e.terminated), self._out(e.truncated), infos

    def _info_column(self, col: int) -> wp.array:
        cache = self.__dict__.setdefault("_info_views", {})
        v = cache.get(col)
        if v is None:
            # A strided view of the (W, INFO_COLUMNS) buffer: no copy.
            v = cache[col] = self.arrays.info[:, col]
        return v

    def _all_true(self) -> np.ndarray:
        t = self.__dict__.get("_true")
        if t is None:
            t = self.__dict__["_true"] = np.ones(self.num_envs, bool)
        return t

    def close(self, **kwargs) -> None:
        self.closed = True

    def __repr__(self) -> str:
        return f"warpphys.envs.VecEnv({self.env_id}, num_envs={self.num_envs}, device={self.device})"

    def set_state(self, qpos, qvel, worlds=None) -> None:
        """Write MuJoCo ``qpos`` (K, NQ) / ``qvel`` (K, NV) (quaternions w first) into
        ``worlds`` (K indices; all if None) and forget their warm starts, e.g. to start from a
        Gymnasium env's state (host-side: synchronizes). The observation buffer is not
        recomputed; ``step`` continues from the new state."""
        from .tree import qpos_to_joint_q

        idx = np.arange(self.num_envs) if worlds is None else np.atleast_1d(np.asarray(worlds, np.int64))
        q = self.state.joint_q.numpy().copy()
        qd = self.state.joint_qd.numpy().copy()
        q[idx] = qpos_to_joint_q(self.mjmodel, np.asarray(qpos, np.float64).reshape(len(idx), -1))
        qd[idx] = np.asarray(qvel, np.float64).reshape(len(idx), -1)
        self.state.joint_q.assign(q.astype(np.float32))
        self.state.joint_qd.assign(qd.astype(np.float32))
        self.solver.reset(idx)
        self.solver.forward(self.state)
        needs = self.arrays.needs_reset.numpy().copy()
        needs[idx] = False
        self.arrays.needs_reset.assign(needs)
        # The rewarded position the next step differences against (as after set_state's
        # mj_forward): the reset's own function (kernels/envs.py rewarded_xy).
        st = self.state
        wp.launch(ke.refresh_rewarded_xy, dim=len(idx), device=self.device,
                  inputs=[self.model.arrays, self.arrays, self.params, st.joint_q, st.joint_qd, st.body_q,
                          wp.array(idx.astype(np.int32), dtype=int, device=self.device)])

    def randomize(self, *, seed: int, mass_scale=(1.0, 1.0), damping_scale=(1.0, 1.0), actuator_gain_scale=(1.0, 1.0),
                  gravity_scale=(1.0, 1.0), inertia_scale=(1.0, 1.0), com_offset=(0.0, 0.0), friction_scale=(1.0, 1.0),
                  restitution_scale=None, mask=None) -> None:
        """Per-world physical parameters: each world where ``mask`` ((W,) bool numpy or Warp
        array; all if None) draws factors U(lo, hi) from (seed, world) and gets, from the
        nominal (build-time) values:

        * each body (one draw per body): mass x ``mass_scale`` and inertia x ``mass_scale`` x
          ``inertia_scale`` (mass_scale alone scales the density; inertia_scale changes the
          inertia alone), COM + U(``com_offset``) [m] on each body-frame axis; inverse mass,
          inverse inertia and the shapes' reach about the moved COM (the contact margin) are
          recomputed;
        * one draw per world each: all dof damping x ``damping_scale``, all actuator gains
          (MuJoCo's gainprm[0]; bias terms unchanged) x ``actuator_gain_scale``, the gravity
          vector x ``gravity_scale``, every contact pair's Coulomb coefficient
          (``model.arrays.pair_mu``) x ``friction_scale``.

        One launch on the device, no host synchronization (a Warp mask on the device): safe
        between steps, and the solver's captured graph reads the new values. A range (1, 1)
        (offset (0, 0)) leaves its parameter bitwise nominal and the other draws unchanged. As
        MuJoCo's model edited without ``mj_setConst``, the constraint rows' diagApprox
        (invweight0) keeps its nominal value. ``restitution_scale`` is refused: the reduced
        solver's contacts follow MuJoCo's soft normal law (solref), which has no restitution
        coefficient. The drawn factors are in ``randomization``."""
        if restitution_scale is not None:
            raise WarpphysError(f"{self.env_id}: randomize restitution_scale={restitution_scale!r}: the reduced"
                                " solver has no restitution (its contacts follow MuJoCo's soft normal law, solref);"
                                " randomizable: mass, inertia, com, damping, actuator gain, gravity, friction")
        dev = self.device
        nom = self.__dict__.get("_nominal")
        if nom is None:
            # The build-time values (every world equal then); later calls scale from these.
            ma = self.model.arrays
            n = ke.Nominal()
            n.mass = wp.array(self.model.body_mass.numpy()[0], dtype=float, device=dev)
            n.inertia = wp.array(self.model.body_inertia.numpy()[0], dtype=wp.mat33, device=dev)
            n.inv_mass = wp.array(ma.body_inv_mass.numpy()[0], dtype=float, device=dev)
            n.inv_inertia = wp.array(ma.body_inv_inertia.numpy()[0], dtype=wp.mat33, device=dev)
            n.com = wp.array(ma.body_com.numpy()[0], dtype=wp.vec3, device=dev)
            ta = self.model.tree.arrays
            n.damping = wp.array(ta.dof_damping.numpy()[0], dtype=float, device=dev)
            n.gain = wp.array(ta.act_gain.numpy()[0], dtype=float, device=dev)
            n.gravity = wp.vec3(*(float(v) for v in self.model.gravity.numpy()[0]))
            n.pair_mu = wp.array(ma.pair_mu.numpy()[0], dtype=float, device=dev)
            n.reach = wp.array(ma.shape_reach.numpy()[0], dtype=float, device=dev)
            W, B = self.num_envs, self.model.body_count
            f = ke.RandomFactors()
            f.mass = wp.ones((W, B), dtype=float, device=dev)
            f.inertia = wp.ones((W, B), dtype=float, device=dev)
            f.com = wp.zeros((W, B), dtype=wp.vec3, device=dev)
            f.world = wp.ones((W, ke.RAND_COLUMNS), dtype=float, device=dev)
            self._factors = f
            nom = self.__dict__["_nominal"] = n
        r = ke.RandomRanges()
        # (name, RandomRanges field, range, bound on lo: "> 0" for the factors that must keep a
        # body's mass / inertia positive, ">= 0" for friction, "" otherwise).
        for name, field, rng, bound in (
                ("mass_scale", "mass", mass_scale, "> 0"), ("damping_scale", "damping", damping_scale, ""),
                ("actuator_gain_scale", "gain", actuator_gain_scale, ""),
                ("gravity_scale", "gravity", gravity_scale, ""), ("inertia_scale", "inertia", inertia_scale, "> 0"),
                ("com_offset", "com", com_offset, ""), ("friction_scale", "friction", friction_scale, ">= 0")):
            try:
                lo, hi = (float(v) for v in rng)
            except (TypeError, ValueError):
                raise WarpphysError(f"{self.env_id}: randomize {name}={rng!r}: need a (lo, hi) pair") from None
            ok = np.isfinite(lo) and np.isfinite(hi) and lo <= hi
            ok = ok and (lo > 0.0 if bound == "> 0" else lo >= 0.0 if bound == ">= 0" else True)
            if not ok:
                raise WarpphysError(f"{self.env_id}: randomize {name}={rng!r}: need finite lo <= hi"
                                    + (f" and lo {bound}" if bound else ""))
            setattr(r, field, wp.vec2(lo, hi))
        m = self._no_mask
        if mask is not None:
            if isinstance(mask, wp.array):
                m = mask
            else:
                mk = np.asarray(mask)
                if mk.shape != (self.num_envs,) or mk.dtype != np.bool_:
                    raise WarpphysError(f"{self.env_id}: randomize mask must be a ({self.num_envs},) bool array,"
                                        f" got shape {mk.shape} dtype {mk.dtype}")
                m = wp.array(mk, dtype=wp.bool, device=dev)
        wp.launch(ke.randomize_worlds, dim=self.num_envs, device=dev,
                  inputs=[self.model.arrays, self.model.tree.arrays, self.model.body_mass, nom, m,
                          self._check_seed(seed), r, self._factors, self.world_offset])

    @property
    def randomization(self) -> dict:
        """The factors of the last ``randomize`` (ones / zeros before any): mass, inertia (W, B),
        com (W, B, 3) offsets [m], damping, actuator_gain, gravity, friction (W,)."""
        W, B = self.num_envs, self.model.body_count
        if "_nominal" not in self.__dict__:
            one = np.ones(W, np.float32)
            return {"mass": np.ones((W, B), np.float32), "inertia": np.ones((W, B), np.float32),
                    "com": np.zeros((W, B, 3), np.float32), "damping": one, "actuator_gain": one.copy(),
                    "gravity": one.copy(), "friction": one.copy()}
        fa = self._factors
        f = fa.world.numpy()
        return {"mass": fa.mass.numpy(), "inertia": fa.inertia.numpy(), "com": fa.com.numpy(),
                "damping": f[:, ke.RAND_DAMPING], "actuator_gain": f[:, ke.RAND_GAIN],
                "gravity": f[:, ke.RAND_GRAVITY], "friction": f[:, ke.RAND_FRICTION]}
