"""The MuJoCo oracle: read MuJoCo's state in warpphys conventions and write it into a State.

Body i of warpphys is MuJoCo body i + 1; poses are xpos / xquat (converted to x, y, z, w); twists
are the COM linear velocity and the angular velocity in world coordinates.
"""

from __future__ import annotations

import numpy as np


def mj_body_q(mjm, mjd) -> np.ndarray:
    """(B, 7) body-frame position and (x, y, z, w) quaternion of every non-world body."""
    q = mjd.xquat[1:]
    return np.concatenate([mjd.xpos[1:], q[:, 1:4], q[:, 0:1]], axis=1)


def mj_body_qd(mjm, mjd) -> np.ndarray:
    """(B, 6) COM linear velocity and angular velocity (world frame) of every non-world body."""
    import mujoco

    out = np.zeros((mjm.nbody - 1, 6))
    res = np.zeros(6)
    for i in range(1, mjm.nbody):
        # mjOBJ_BODY is centered at the COM (xipos); the result is (angular, linear).
        mujoco.mj_objectVelocity(mjm, mjd, mujoco.mjtObj.mjOBJ_BODY, i, res, 0)
        out[i - 1, :3] = res[3:]
        out[i - 1, 3:] = res[:3]
    return out


def write_state(state, world: int, body_q: np.ndarray, body_qd: np.ndarray) -> None:
    """Overwrite world ``world`` of ``state`` with (B, 7) poses and (B, 6) twists (host copy)."""
    q = state.body_q.numpy()
    qd = state.body_qd.numpy()
    q[world] = body_q
    qd[world] = body_qd
    state.body_q.assign(q)
    state.body_qd.assign(qd)


def perturbed_start(mjm, seed: int, qpos_noise: float = 0.1, qvel_noise: float = 0.3):
    """A MuJoCo MjData at keyframe 0 (or qpos0) with seeded Gaussian noise on every DOF
    (qpos_noise [rad or m], integrated on the manifold so quaternions stay unit; qvel_noise
    [rad/s or m/s]), forwarded so poses and velocities are current."""
    import mujoco

    d = mujoco.MjData(mjm)
    if mjm.nkey:
        mujoco.mj_resetDataKeyframe(mjm, d, 0)
    rng = np.random.default_rng(seed)
    mujoco.mj_integratePos(mjm, d.qpos, qpos_noise * rng.standard_normal(mjm.nv), 1.0)
    d.qvel[:] += qvel_noise * rng.standard_normal(mjm.nv)
    mujoco.mj_forward(mjm, d)
    return d


def reference_model(path: str, dt: float, refine: int = 10):
    """MuJoCo RK4 at dt / refine: the fine reference trajectory for accuracy checks."""
    import mujoco

    m = mujoco.MjModel.from_xml_path(path)
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    m.opt.timestep = dt / refine
    return m


def write_mj_state(state, mjm, mjd, worlds=None) -> None:
    """Overwrite ``worlds`` (indices; all if None) of a reduced-solver ``state`` with MuJoCo's
    ``mjd.qpos`` (quaternions reordered to x, y, z, w), ``qvel`` and ``act`` (the actuator
    activations) (host copy; run ``solver.forward(state)`` after it for body_q / body_qd)."""
    from .tree import qpos_to_joint_q

    W = state.joint_q.shape[0]
    idx = np.arange(W) if worlds is None else np.atleast_1d(np.asarray(worlds, np.int64))
    for arr, value in ((state.joint_q, qpos_to_joint_q(mjm, np.asarray(mjd.qpos)[None])[0]),
                       (state.joint_qd, np.asarray(mjd.qvel)), (state.act, np.asarray(mjd.act))):
        if arr is None or arr.shape[1] == 0:
            continue
        a = arr.numpy().copy()
        a[idx] = value
        arr.assign(a.astype(np.float32))
