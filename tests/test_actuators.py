"""MJCF actuators in the reduced solver against MuJoCo on the same model and timestep.

The reduced solver's step with Euler integration is MuJoCo's semi-implicit Euler (joint damping
implicit), so a contact-free actuated arm follows MuJoCo's trajectory to float32 rounding:
after n steps the joint coordinates agree to ~n * 1e-7 relative (float32 accumulation), checked
here as 2e-4 rad over 300 steps (the arms swing ~1 rad).
"""

import mujoco
import numpy as np
import pytest

import warpphys as wpp
from warpphys.tree import joint_q_to_qpos

ARM = """<mujoco><option timestep="0.005" {opt}><flag {flags}/></option>
  <worldbody><body name="upper" pos="0 0 1"><joint name="shoulder" type="hinge" axis="0 1 0" damping="0.1"/>
      <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.04" contype="0" conaffinity="0"/>
      <body name="lower" pos="0.5 0 0"><joint name="elbow" type="hinge" axis="0 1 0" {elbow}/>
        <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.03" contype="0" conaffinity="0"/></body></body>
  </worldbody><actuator>{actuators}</actuator></mujoco>"""

CASES = {
    "motor gear ctrlrange": ('<motor joint="shoulder" gear="2" ctrlrange="-1 1" ctrllimited="true"/>'
                             '<motor joint="elbow" gear="0.5"/>', [3.0, -0.8]),
    "position": ('<position joint="shoulder" kp="50"/><position joint="elbow" kp="20" kv="1"/>', [0.7, -0.5]),
    "velocity": ('<velocity joint="shoulder" kv="5"/><motor joint="elbow"/>', [1.5, 0.2]),
    "general affine forcerange": ('<general joint="shoulder" gainprm="30" biasprm="0 -30 -2" biastype="affine"'
                                  ' forcerange="-5 5" forcelimited="true"/>'
                                  '<general joint="elbow" gainprm="4" biasprm="1 -4 0" biastype="affine"/>',
                                  [1.0, 0.3]),
}


def run_both(xml, ctrl, steps=300, **cfg):
    model, m = wpp.load_mjcf(xml, 1, "cpu", is_xml=True)
    solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED, **cfg))
    state, control = model.state(), model.control()
    control.ctrl.assign(np.asarray([ctrl], np.float32))
    solver.step(state, state, control, m.opt.timestep, steps=steps)
    solver.check()
    d = mujoco.MjData(m)
    d.ctrl[:] = ctrl
    for _ in range(steps):
        mujoco.mj_step(m, d)
    return joint_q_to_qpos(m, state.joint_q.numpy()[0]), d.qpos.copy()


@pytest.mark.parametrize("case", sorted(CASES))
def test_actuated_arm_follows_mujoco(case):
    actuators, ctrl = CASES[case]
    ours, mj = run_both(ARM.format(opt="", flags="", elbow="", actuators=actuators), ctrl)
    assert np.abs(mj).max() > 0.2  # the arm really moved
    np.testing.assert_allclose(ours, mj, atol=2e-4)


def test_implicitfast_actuator_damping_follows_mujoco():
    # implicitfast puts the actuators' velocity gain (kv) into the implicit step like MuJoCo.
    xml = ARM.format(opt='integrator="implicitfast"', flags="", elbow="",
                     actuators='<position joint="shoulder" kp="200" kv="20"/><position joint="elbow" kp="80" kv="8"/>')
    ours, mj = run_both(xml, [0.9, -0.6])
    assert abs(mj[0] - 0.9) < 0.2
    np.testing.assert_allclose(ours, mj, atol=2e-4)


@pytest.mark.parametrize("flag", ["actuation", "clampctrl"])
def test_actuator_flags_follow_mujoco(flag):
    # actuation disabled: no actuator force; clampctrl disabled: ctrl beyond ctrlrange acts.
    actuators = '<motor joint="shoulder" gear="2" ctrlrange="-1 1" ctrllimited="true"/><motor joint="elbow"/>'
    xml = ARM.format(opt="", flags=f'{flag}="disable"', elbow="", actuators=actuators)
    ours, mj = run_both(xml, [3.0, 0.5])
    plain, plain_mj = run_both(ARM.format(opt="", flags="", elbow="", actuators=actuators), [3.0, 0.5])
    assert np.abs(mj - plain_mj).max() > 0.05  # the flag changes MuJoCo's motion
    np.testing.assert_allclose(ours, mj, atol=2e-4)


def test_stiff_position_actuator_settles_where_explicit_diverges():
    # kp = 1e5 N m/rad on a 1 kg, 0.5 m rod (I = m l^2 / 3 = 0.083 kg m^2 about the hinge) at
    # dt = 10 ms: omega dt = sqrt(kp / I) dt = 11, far past the explicit limit omega dt = 2.
    xml = """<mujoco><option timestep="0.01" gravity="0 0 -9.81"/><worldbody>
      <body name="rod"><joint name="j" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.001" mass="1" contype="0" conaffinity="0"/></body>
      </worldbody><actuator><position joint="j" kp="100000"/></actuator></mujoco>"""
    model, m = wpp.load_mjcf(xml, 1, "cpu", is_xml=True)
    target = 0.5
    for ratio, settles in ((1.0, True), (float("inf"), False)):
        solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED, implicit_stiffness_ratio=ratio))
        state, control = model.state(), model.control()
        control.ctrl.assign(np.asarray([[target]], np.float32))
        solver.step(state, state, control, 0.01, steps=200)
        q = float(state.joint_q.numpy()[0, 0])
        if settles:
            solver.check()
            # At rest the spring holds gravity's torque m g (l/2) cos(q): the offset is
            # m g l / 2 / kp = 2.5e-5 rad; allow 1e-4.
            assert abs(q - target) < 1e-4, q
            assert abs(float(state.joint_qd.numpy()[0, 0])) < 1e-3
        else:
            assert not np.isfinite(q) or abs(q - target) > 1.0, q
