"""Actuators with a site transmission (MJCF ``<motor site=...>``: quadrotor thrust and yaw
torques) in the reduced solver, against MuJoCo.

MuJoCo's site transmission without a refsite applies the wrench force x (gear[0:3], gear[3:6]),
expressed in the site's frame, at the site: qfrc = J_site^T (R gear_f, R gear_t) force, and its
length is 0. The model: a free "quadrotor" body with four rotor sites on its arms (each a thrust
along its own tilted z and a reaction torque about it; one through a filter, as a motor lag),
and a site on a hinged flap (a site on a child body of a joint). Constant, unequal controls spin
and tilt it for 300 steps of 2 ms: qpos within (n + 1) 2e-7 (float32 accumulation, as
tests/test_activation.py), while it moved more than 0.3 (it is not hovering still).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import warpphys as wpp
from warpphys.tree import joint_q_to_qpos

DT, STEPS = 0.002, 300
XML = f"""<mujoco><option timestep="{DT}"/><worldbody>
<body name="drone" pos="0 0 1"><freejoint/>
  <geom type="box" size=".08 .08 .02" mass="0.6" contype="0" conaffinity="0"/>
  <site name="r0" pos=".15 .15 0" euler="0.1 0 0"/><site name="r1" pos="-.15 .15 0"/>
  <site name="r2" pos="-.15 -.15 0" euler="0 -0.2 0"/><site name="r3" pos=".15 -.15 0"/>
  <body name="flap" pos="0 0 -.05"><joint name="hinge" type="hinge" axis="1 0 0" damping="0.01"/>
    <geom type="box" size=".05 .01 .03" pos="0 0 -.03" mass="0.05" contype="0" conaffinity="0"/>
    <site name="tip" pos="0 0 -.06"/></body>
</body></worldbody>
<actuator>
  <motor name="m0" site="r0" gear="0 0 1 0 0 0.02"/>
  <motor name="m1" site="r1" gear="0 0 1 0 0 -0.02"/>
  <general name="m2" site="r2" gear="0 0 1 0 0 0.02" dyntype="filter" dynprm="0.05"/>
  <motor name="m3" site="r3" gear="0 0 1 0 0 -0.02" ctrllimited="true" ctrlrange="0 1.2"/>
  <motor name="push" site="tip" gear="0 1 0 0.3 0 0"/>
</actuator></mujoco>"""
CTRL = np.array([1.9, 1.2, 1.6, 2.0, 0.05])


def test_site_wrenches_follow_mujoco():
    model, m = wpp.load_mjcf(XML, 2, "cpu", is_xml=True)
    assert model.tree.site_actuators == 5
    d = mujoco.MjData(m)
    d.ctrl[:] = CTRL
    state, control = model.state(), model.control()
    control.ctrl.assign(np.tile(CTRL, (2, 1)).astype(np.float32))
    solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED))
    assert any("site transmission" in b for b in solver.lane_blockers)
    err, start = 0.0, d.qpos.copy()
    for k in range(STEPS):
        mujoco.mj_step(m, d)
        solver.step(state, state, control, DT)
        q = joint_q_to_qpos(m, state.joint_q.numpy())
        np.testing.assert_array_equal(q[0], q[1])
        diff = q[0] - d.qpos
        alt = q[0, 3:7] + d.qpos[3:7]  # a quaternion and its negative are one orientation
        if np.abs(alt).max() < np.abs(diff[3:7]).max():
            diff[3:7] = alt
        err = max(err, float(np.abs(diff).max()))
        assert err <= (k + 2) * 2e-7, (k + 1, err)
    solver.check()
    print("site actuators: max |qpos - MuJoCo|", err, "moved", np.abs(d.qpos - start).max())
    assert np.abs(d.qpos - start).max() > 0.3


def test_site_transmission_with_length_dependence_is_refused():
    xml = XML.replace('<motor name="push" site="tip" gear="0 1 0 0.3 0 0"/>',
                      '<position name="push" site="tip" gear="0 1 0 0 0 0" kp="5"/>')
    with pytest.raises(wpp.SceneError) as e:
        wpp.load_mjcf(xml, 1, "cpu", is_xml=True)
    msg = str(e.value)
    assert "\n" not in msg and "actuator 'push': site transmission with a bias with length or velocity terms" in msg
