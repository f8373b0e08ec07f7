"""Passive forces of the reduced solver against MuJoCo's on the same model: springs on ball and
free joints (MJCF ``stiffness`` on a ``ball`` or ``free`` joint) and gravity compensation (body
``gravcomp``).

MuJoCo (engine_passive): a free joint's translational dofs get f = -k (p - p_spring) and its
rotational dofs, like a ball joint's, tau = -k subQuat(q, q_spring), the rotation vector from the
rest orientation to the current one (angle wrapped into (-pi, pi]), in the body frame. Both are
explicit forces in MuJoCo's Euler step, as here.

The model (gravity off, no contacts): a free box (k = 3 N/m and N m/rad) started 0.2 / -0.1 /
0.3 m and 2.5 rad (about an oblique axis) from its rest pose, with a spin; a ball-jointed box (k =
2, damping 0.05) started 1.5 rad from rest. Over 600 steps of 2 ms (1.2 s) the rotations swing
through more than a period (2 pi sqrt(I / k): 0.66-1.06 s for the free box, about 1.5 s for the
ball-jointed one) and the translation through a quarter of its 2 pi sqrt(m / k) = 5.1 s.
Tolerance: float32 rounding of ~1e-7 relative per step accumulates over n steps on coordinates
of order 1 (a few rad, 0.3 m), so (n + 1) 2e-7 [rad or m], as tests/test_activation.py bounds its
positions; MuJoCo steps in float64.
"""

from __future__ import annotations

import mujoco
import numpy as np

import warpphys as wpp
from warpphys.oracle import write_mj_state
from warpphys.tree import joint_q_to_qpos

DT, STEPS = 0.002, 600
XML = f"""<mujoco><option timestep="{DT}" gravity="0 0 0"/><worldbody>
<body name="free" pos="0 0 1"><joint name="root" type="free" stiffness="3"/>
  <geom type="box" size=".1 .2 .3" mass="2" contype="0" conaffinity="0"/></body>
<body name="ball" pos="2 0 1"><joint name="shoulder" type="ball" stiffness="2" damping="0.05"/>
  <geom type="box" size=".05 .15 .25" pos="0 0 -.3" mass="1" contype="0" conaffinity="0"/></body>
</worldbody></mujoco>"""


def _quat(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])


def test_ball_and_free_springs_follow_mujoco():
    model, m = wpp.load_mjcf(XML, 2, "cpu", is_xml=True)
    assert model.tree.ball_free_springs == 2
    d = mujoco.MjData(m)
    d.qpos[:3] = [0.2, -0.1, 1.3]
    d.qpos[3:7] = _quat([1, 2, 3], 2.5)
    d.qpos[7:11] = _quat([-1, 0.5, 0.2], 1.5)
    d.qvel[3:6] = [0.3, -0.2, 0.5]
    state = model.state()
    write_mj_state(state, m, d)
    solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED))
    solver.forward(state)
    control = model.control()
    err, travel = 0.0, 0.0
    q_start = d.qpos.copy()
    for k in range(STEPS):
        mujoco.mj_step(m, d)
        solver.step(state, state, control, DT)
        if (k + 1) % 50 == 0:
            q = joint_q_to_qpos(m, state.joint_q.numpy())
            np.testing.assert_array_equal(q[0], q[1])  # both worlds the same start
            # A quaternion and its negative are one orientation: compare on the nearer sign.
            diff = q[0] - d.qpos
            for a in (3, 7):
                alt = q[0, a:a + 4] + d.qpos[a:a + 4]
                if np.abs(alt).max() < np.abs(diff[a:a + 4]).max():
                    diff[a:a + 4] = alt
            err = max(err, float(np.abs(diff).max()))
            travel = max(travel, float(np.abs(d.qpos - q_start).max()))
            assert np.abs(diff).max() <= (k + 2) * 2e-7, (k + 1, np.abs(diff).max())
    solver.check()
    print("max |qpos - MuJoCo|", err, "travel", travel)
    # The springs did act: MuJoCo's bodies moved back through their rest poses (not a free drift).
    assert travel > 0.3


def test_springs_pull_toward_rest():
    """A box released 0.2 m off its rest position returns through it after a quarter
    period pi / 2 sqrt(m / k) = 1.283 s (k 3 N/m, m 2 kg): step 641.3; the crossing must come
    within 2 steps of it (symplectic Euler's period differs by O((omega dt)^2) = 6e-6
    relative here: a hundredth of a step)."""
    model, m = wpp.load_mjcf(XML, 1, "cpu", is_xml=True)
    d = mujoco.MjData(m)
    d.qpos[0] = 0.2
    state = model.state()
    write_mj_state(state, m, d)
    solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED))
    solver.forward(state)
    xs = []
    for _ in range(700):
        solver.step(state, state, model.control(), DT)
        xs.append(float(state.joint_q.numpy()[0, 0]))
    cross = next(i for i, x in enumerate(xs) if x <= 0.0) + 1
    t_cross = np.pi / 2 * np.sqrt(2.0 / 3.0)
    assert abs(cross * DT - t_cross) <= 2 * DT, (cross, t_cross / DT)


GC_XML = """<mujoco><option timestep="0.002"/><worldbody>
<body name="upper" pos="0 0 1"><joint name="shoulder" type="hinge" axis="0 1 0" damping="0.02"/>
  <geom type="capsule" fromto="0 0 0 .4 0 0" size=".04" mass="1.5" contype="0" conaffinity="0"/>
  <body name="lower" pos=".4 0 0" gravcomp="{g_lower}"><joint name="elbow" type="hinge" axis="0 1 0"/>
    <geom type="capsule" fromto="0 0 0 .3 0 .1" size=".03" mass="0.7" contype="0" conaffinity="0"/>
    <body name="tool" pos=".3 0 .1" gravcomp="{g_tool}"><joint name="wrist" type="ball" actuatorgravcomp="true"/>
      <geom type="box" size=".05 .02 .08" pos="0 0 -.08" mass="0.4" contype="0" conaffinity="0"/></body>
  </body></body></worldbody></mujoco>"""


def test_gravity_compensation_follows_mujoco():
    """MuJoCo's gravcomp: a force -gravcomp m g at each body's COM. Full compensation of every
    body holds the arm where it starts (qvel stays 0 to float32 rounding: the compensated
    forces cancel gravity's up to ~1e-7 relative, so |qvel| <= 1e-5 rad/s after 1 s), and a
    partial one (0.5 on the forearm, 1 on the wrist's tool) swings as MuJoCo's over 500 steps
    within (n + 1) 2e-7 rad, while without the compensation it would be > 0.1 rad away. The
    wrist's actuatorgravcomp routes its share through the actuators: MuJoCo drops it in a model
    without actuators and adds it in one with a (zero-control) motor; both cases are checked."""
    full = GC_XML.format(g_lower=1, g_tool=1).replace('<body name="upper" pos="0 0 1">',
                                                       '<body name="upper" pos="0 0 1" gravcomp="1">')
    model, m = wpp.load_mjcf(full, 1, "cpu", is_xml=True)
    assert model.tree.gravcomp_bodies == 3
    state = model.state()
    solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED))
    solver.step(state, state, model.control(), 0.002, steps=500)
    solver.check()
    assert np.abs(state.joint_qd.numpy()).max() <= 1e-5, state.joint_qd.numpy()

    motor = '</worldbody><actuator><motor joint="elbow"/></actuator>'
    cases = [(0.5, 1.0, False), (0.5, 1.0, True), (0.0, 0.0, False)]
    mj_end = []
    for g_lower, g_tool, actuated in cases:
        xml = GC_XML.format(g_lower=g_lower, g_tool=g_tool)
        model, m = wpp.load_mjcf(xml.replace("</worldbody>", motor) if actuated else xml, 1, "cpu", is_xml=True)
        d = mujoco.MjData(m)
        d.qpos[0], d.qpos[1] = 0.3, -0.4
        d.qpos[2:6] = _quat([1, 1, 0], 0.6)
        state = model.state()
        write_mj_state(state, m, d)
        solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED))
        solver.forward(state)
        for _ in range(500):
            mujoco.mj_step(m, d)
        solver.step(state, state, model.control(), 0.002, steps=500)
        q = joint_q_to_qpos(m, state.joint_q.numpy())[0]
        mj_end.append(d.qpos.copy())
        if g_lower == 0.5:
            ours = q
            err = float(np.abs(q - d.qpos).max())
            print("gravcomp: actuated", actuated, "max |qpos - MuJoCo|", err)
            assert err <= 501 * 2e-7, err
        else:
            assert np.abs(ours - d.qpos).max() > 0.1  # the compensation mattered
    assert np.abs(mj_end[0] - mj_end[1]).max() > 0.01  # the routing through the actuators mattered
