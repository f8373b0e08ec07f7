"""The MuJoCo oracle: the same MJCF stepped by MuJoCo (Euler, the same dt) and by warpphys from a
perturbed start, contact-free.

Tolerance: both are first-order integrators, so neither tracks the true motion better than its
own O(dt) error. That error is measured per scene as e_mj = max |x_mj - x_ref|, where x_ref is
MuJoCo's RK4 at dt / 10 (a fine reference). The test asserts
    max |x_ours - x_mj|  <= 2 e_mj + 1e-4 m   (agreement within the oracle's own error; the
                                               1e-4 m floor is float32 round-off over 500 steps)
    max |x_ours - x_ref| <= 1.5 e_mj + 1e-4 m (no less accurate than MuJoCo's Euler)
on body COM positions over 1 s, each solver at its default iteration count
(warpphys.solver.DEFAULT_ITERATIONS). Gauss-Seidel: 4 (2 do not pass on chain5).
Jacobi: 20 with its damped warm start of 0.8 (10 leave double_pendulum 4x off MuJoCo): its
averaged sweep moves each constraint by 1 / (constraints on the busier body) of its correction.
"""

import mujoco
import numpy as np
import pytest

import warpphys as wpp
from warpphys.diagnostics import body_com, joint_errors
from warpphys.solver import soft_step
from warpphys.oracle import mj_body_q, mj_body_qd, perturbed_start, reference_model, write_state

from .conftest import scene_path

SCENES = ["pendulum.xml", "double_pendulum.xml", "chain5.xml", "cartpole.xml", "ball_pendulum.xml",
          "free_spin.xml", "floating_base.xml"]



@pytest.mark.parametrize("solver", wpp.SolverType.maximal(), ids=lambda s: s.cli_name)
@pytest.mark.parametrize("scene", SCENES)
def test_matches_mujoco(scene, solver):
    path = scene_path(scene)
    model, mjm = wpp.load_mjcf(path, 1, "cpu")
    dt = mjm.opt.timestep
    steps = int(round(1.0 / dt))
    d = perturbed_start(mjm, seed=1)
    ref_m = reference_model(path, dt, refine=10)
    ref = mujoco.MjData(ref_m)
    ref.qpos[:], ref.qvel[:] = d.qpos, d.qvel

    state, control = model.state(), model.control()
    write_state(state, 0, mj_body_q(mjm, d), mj_body_qd(mjm, d))
    solver_obj = wpp.Solver(model, wpp.SolverConfig(solver=solver))  # default iterations
    e_mj = e_ours_mj = e_ours_ref = 0.0
    max_sep = max_ang = w_max = 0.0
    for k in range(steps):
        mujoco.mj_step(mjm, d)
        for _ in range(10):
            mujoco.mj_step(ref_m, ref)
        mujoco.mj_kinematics(mjm, d)
        mujoco.mj_kinematics(ref_m, ref)
        solver_obj.step(state, state, control, dt)
        x_mj, x_ref = d.xipos[1:], ref.xipos[1:]
        x = body_com(model, state)[0]
        e_mj = max(e_mj, np.abs(x_mj - x_ref).max())
        e_ours_mj = max(e_ours_mj, np.abs(x - x_mj).max())
        e_ours_ref = max(e_ours_ref, np.abs(x - x_ref).max())
        w_max = max(w_max, np.linalg.norm(state.body_qd.numpy()[0, :, 3:], axis=-1).max())
        if k % 50 == 49:
            sep, ang = joint_errors(model, state)
            max_sep, max_ang = max(max_sep, sep.max(initial=0)), max(max_ang, ang.max(initial=0))
    solver_obj.check()
    msg = f"{scene} {solver.name}: ours-mj {e_ours_mj:.2e}, ours-ref {e_ours_ref:.2e}, mj-ref {e_mj:.2e}"
    assert e_ours_mj <= 2.0 * e_mj + 1e-4, msg
    assert e_ours_ref <= 1.5 * e_mj + 1e-4, msg
    # Joint drift: a velocity-level step lets a joint open by at most (w dt)^2 in angle and
    # L (w dt)^2 at an anchor (w: angular speed, L <= 1 m: lever arm in these scenes); the soft
    # step removes the fraction dt * bias_rate of the error each step, so the error settles
    # below drift / (dt * bias_rate). Bound: twice that, with w the largest speed of the run.
    bias_rate = soft_step(0.5 / dt, solver_obj.config.joint_damping_ratio, dt)[0]
    bound = 2.0 * (w_max * dt) ** 2 / (dt * bias_rate)
    assert max_ang <= bound and max_sep <= 1.0 * bound, (msg, max_sep, max_ang, bound)
