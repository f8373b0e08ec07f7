"""The MuJoCo oracle: the same MJCF stepped by MuJoCo (Euler, the same dt) and by warpphys from a
perturbed start, contact-free.

Tolerance: both are first-order integrators, so neither tracks the true motion better than its
own O(dt) error. That error is measured per scene as e_mj = max |x_mj - x_ref|, where x_ref is
MuJoCo's RK4 at dt / 10 (a fine reference). The test asserts
    max |x_ours - x_mj|  <= 2 e_mj + 1e-4 m   (agreement within the oracle's own error; the
                                               1e-4 m floor is float32 round-off over 500 steps)
    max |x_ours - x_ref| <= 1.5 e_mj + 1e-4 m (no less accurate than MuJoCo's Euler)
on body COM positions over 1 s. The Gauss-Seidel sweeps run their default 20 iterations (at 8,
chain5 from this perturbed start leaves 0.04 m of unconverged error after 1 s). Jacobi needs 500
(200 fails on chain5 with 1 m of error):
its averaged sweep moves each row by 1 / (rows on the busier body) of its correction.
"""

import mujoco
import numpy as np
import pytest

import warpphys as wpp
from warpphys.diagnostics import body_com, joint_errors
from warpphys.oracle import mj_body_q, mj_body_qd, perturbed_start, reference_model, write_state

from .conftest import scene_path

SCENES = ["pendulum.xml", "double_pendulum.xml", "chain5.xml", "cartpole.xml", "ball_pendulum.xml",
          "free_spin.xml"]
ITERATIONS = {wpp.SolverType.JACOBI: 500, wpp.SolverType.COLORED_GS: 20, wpp.SolverType.PGS: 20}


@pytest.mark.parametrize("solver", list(wpp.SolverType), ids=lambda s: s.cli_name)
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
    solver_obj = wpp.Solver(model, wpp.SolverConfig(solver=solver, iterations=ITERATIONS[solver]))
    e_mj = e_ours_mj = e_ours_ref = 0.0
    max_sep = max_ang = 0.0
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
        if k % 50 == 49:
            sep, ang = joint_errors(model, state)
            max_sep, max_ang = max(max_sep, sep.max(initial=0)), max(max_ang, ang.max(initial=0))
    solver_obj.check()
    msg = f"{scene} {solver.name}: ours-mj {e_ours_mj:.2e}, ours-ref {e_ours_ref:.2e}, mj-ref {e_mj:.2e}"
    assert e_ours_mj <= 2.0 * e_mj + 1e-4, msg
    assert e_ours_ref <= 1.5 * e_mj + 1e-4, msg
    # Joint drift: the Baumgarte bias removes 20% of the error per step, so the residual stays
    # at the per-step O(dt^2 |w|^2 L) drift divided by 0.2: well under 1 mm and 1 mrad here.
    assert max_sep < 1e-3 and max_ang < 1e-3, (msg, max_sep, max_ang)
