"""Ball-joint cone limits (MJCF ``range`` on a ``ball`` joint) in the reduced solver, against
MuJoCo on the same model, one world per thread and in SIMD lanes.

MuJoCo's limit on a ball joint bounds the rotation angle theta of its quaternion (the norm of the
rotation vector) by max(range): a one-sided soft row with gap = max(range) - theta and Jacobian
-axis on the joint's three rotational dofs, with the joint's solref / solimp / margin.

The model: a rod hanging on a ball joint under gravity, limited to a 0.5 rad cone, started 0.3
rad from vertical with a 5 rad/s swing outward (the rod hits the cone within 0.1 s), beside an
unlimited twin that swings to 1.02 rad. Tolerance: float32 accumulation over n steps
on coordinates of order 1, (n + 1) 2e-7, as tests/test_activation.py; while the limit row is
active the solve (4 sweeps, one row: exact after one sweep) adds nothing beyond rounding.
"""

from __future__ import annotations

import mujoco
import numpy as np

import warpphys as wpp
from warpphys.oracle import write_mj_state
from warpphys.tree import joint_q_to_qpos

DT, STEPS = 0.002, 400
XML = f"""<mujoco><compiler angle="radian"/><option timestep="{DT}"/><worldbody>
<body name="rod" pos="0 0 1"><joint name="cone" type="ball" range="0 0.5" damping="0.01"/>
  <geom type="capsule" fromto="0 0 0 0 0 -.5" size=".03" mass="1" contype="0" conaffinity="0"/></body>
<body name="free_rod" pos="1 0 1"><joint name="loose" type="ball" damping="0.01"/>
  <geom type="capsule" fromto="0 0 0 0 0 -.5" size=".03" mass="1" contype="0" conaffinity="0"/></body>
</worldbody></mujoco>"""


def _angle(qwxyz):
    return 2.0 * np.arctan2(np.linalg.norm(qwxyz[1:]), abs(qwxyz[0]))


def _start(m):
    d = mujoco.MjData(m)
    axis = np.array([1.0, 0.3, 0.0]) / np.linalg.norm([1.0, 0.3, 0.0])
    for a in (0, 4):
        d.qpos[a:a + 4] = np.concatenate([[np.cos(0.15)], np.sin(0.15) * axis])
    d.qvel[:] = np.tile(5.0 * axis, 2)
    return d


def _run(worlds, lanes):
    model, m = wpp.load_mjcf(XML, worlds, "cpu", is_xml=True)
    d = _start(m)
    state = model.state()
    write_mj_state(state, m, d)
    solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED, lanes=lanes))
    solver.forward(state)
    return model, m, d, state, solver


def test_ball_cone_limit_follows_mujoco():
    model, m, d, state, solver = _run(1, 1)
    assert model.tree.limit_rows == 1
    err, peak, peak_free = 0.0, 0.0, 0.0
    for k in range(STEPS):
        mujoco.mj_step(m, d)
        solver.step(state, state, model.control(), DT)
        q = joint_q_to_qpos(m, state.joint_q.numpy())[0]
        e = float(np.abs(q - d.qpos).max())
        err = max(err, e)
        assert e <= (k + 2) * 2e-7, (k + 1, e)
        peak, peak_free = max(peak, _angle(d.qpos[0:4])), max(peak_free, _angle(d.qpos[4:8]))
    solver.check()
    print("max |qpos - MuJoCo|", err, "peak angle", peak, "unlimited twin", peak_free)
    # The cone held in MuJoCo (soft: measured 0.59 rad at the 5 rad/s impact) while the twin
    # swung to 1.02 rad.
    assert peak < 0.65 and peak_free > 0.9, (peak, peak_free)


def test_ball_cone_limit_in_lanes_is_one_world_per_thread():
    """17 worlds (one full lane group and one padded), in lanes and one world per thread, with
    per-world starts: bitwise the same trajectories."""
    runs = []
    for lanes in (16, 1):
        model, m, d, state, solver = _run(17, lanes)
        qd = state.joint_qd.numpy()  # the same start in every world, each swinging at its own speed
        qd[:, :3] *= (1.0 + 0.05 * np.arange(17))[:, None]
        state.joint_qd.assign(qd)
        solver.forward(state)
        solver.compile()  # in lanes: wait for the lane kernel, so every step runs in lanes
        assert solver.lanes == lanes and solver.lanes_active == (lanes > 1)
        solver.step(state, state, model.control(), DT, steps=200)
        solver.check()
        runs.append(state.joint_q.numpy().copy())
    np.testing.assert_array_equal(runs[0], runs[1])
