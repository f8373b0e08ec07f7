"""MuJoCo's muscle actuators and affine gains in the reduced solver (kernels/muscle.py,
kernels/dynamics.py actuator_gain_bias), against MuJoCo.

(a) The curves point by point: the device's muscle gain, passive force and activation rate on
    20000 random arguments (lengths past both ends of [lmin, lmax], velocities past +-vmax,
    activations and controls outside [0, 1], with and without tausmooth, a negative ``force``
    taking scale / acc0) against mujoco.mju_muscleGain / mju_muscleBias / mju_muscleDynamics on
    the same float32-rounded arguments. Bound: 3e-5 x max(1, |value|). The curves are evaluated
    in float32: the normalized length subtracts nearby lengths (relative error up to ~10x the
    2^-24 of its inputs), and the smoothed time constant tau_deact + (tau_act - tau_deact) w
    cancels down to tau_act when w ~ 1 (up to tau_deact / tau_act = 40x here), so ~40 x 6e-8 x a
    few operations; measured: 1.1e-5 (gain), 7.6e-6 (bias), 2.1e-5 (rate).
(b) Stepped against mj_step: an arm of two hinges driven by a muscle on each joint (one through a
    fixed tendon, one with tausmooth), a ``<general>`` actuator with an affine gain (a damper
    ``<damper>``: gain -kv ldot times ctrl) and a muscle-biased general actuator, under a control
    that switches on and off, over 400 steps: qpos within (n + 1) 2e-7 rad and act within
    (n + 1) 2e-7 (float32 accumulation, as tests/test_activation.py), while the same model
    without actuation would be far away (> 0.1 rad).
"""

from __future__ import annotations

import mujoco
import numpy as np
import warp as wp

import warpphys as wpp
from warpphys.kernels.arrays import vec9
from warpphys.kernels.muscle import muscle_act_dot, muscle_bias, muscle_gain
from warpphys.oracle import write_mj_state
from warpphys.tree import joint_q_to_qpos


@wp.kernel
def _curves(lens: wp.array(dtype=float), vels: wp.array(dtype=float), lr: wp.array(dtype=wp.vec2),
            acc0: wp.array(dtype=float), prm: wp.array(dtype=vec9), dprm: wp.array(dtype=wp.vec3),
            ctrl: wp.array(dtype=float), act: wp.array(dtype=float), g: wp.array(dtype=float),
            b: wp.array(dtype=float), ad: wp.array(dtype=float)):
    i = wp.tid()
    g[i] = muscle_gain(lens[i], vels[i], lr[i], acc0[i], prm[i])
    b[i] = muscle_bias(lens[i], lr[i], acc0[i], prm[i])
    ad[i] = muscle_act_dot(ctrl[i], act[i], dprm[i])


def test_muscle_curves_match_mujocos_functions():
    rng = np.random.default_rng(0)
    n = 20000
    lr = np.sort(rng.uniform(-1, 1, (n, 2)), axis=1)
    lr[:, 1] += 0.05
    prm = np.zeros((n, 9))
    prm[:, 0] = rng.uniform(0.5, 0.9, n)
    prm[:, 1] = prm[:, 0] + rng.uniform(0.1, 0.5, n)
    prm[:, 2] = np.where(rng.random(n) < 0.5, -1.0, rng.uniform(10, 500, n))
    prm[:, 3] = rng.uniform(50, 300, n)
    prm[:, 4] = rng.uniform(0.3, 0.7, n)
    prm[:, 5] = rng.uniform(1.2, 2.0, n)
    prm[:, 6] = rng.uniform(0.5, 2.0, n)
    prm[:, 7] = rng.uniform(0.5, 2.0, n)
    prm[:, 8] = rng.uniform(1.05, 1.8, n)
    acc0 = rng.uniform(0.1, 20, n)
    l0 = (lr[:, 1] - lr[:, 0]) / (prm[:, 1] - prm[:, 0])
    lens = lr[:, 0] + l0 * rng.uniform(-0.2, 2.2, n)
    vels = l0 * prm[:, 6] * rng.uniform(-1.5, 1.5, n)
    dprm = np.stack([rng.uniform(0.005, 0.05, n), rng.uniform(0.02, 0.1, n),
                     np.where(rng.random(n) < 0.5, 0.0, rng.uniform(0.01, 0.5, n))], 1)
    ctrl = rng.uniform(-0.3, 1.3, n)
    act = rng.uniform(-0.2, 1.2, n)
    arr = lambda a, dt=float: wp.array(a.astype(np.float32), dtype=dt, device="cpu")  # noqa: E731
    out = [wp.zeros(n, float, device="cpu") for _ in range(3)]
    wp.launch(_curves, n, [arr(lens), arr(vels), arr(lr, wp.vec2), arr(acc0), arr(prm, vec9), arr(dprm, wp.vec3),
                           arr(ctrl), arr(act), *out], device="cpu")
    f = lambda a: a.astype(np.float32).astype(np.float64)  # noqa: E731
    lens, vels, lr, acc0, prm, dprm, ctrl, act = map(f, (lens, vels, lr, acc0, prm, dprm, ctrl, act))
    ref = [np.array([mujoco.mju_muscleGain(lens[i], vels[i], lr[i], acc0[i], prm[i]) for i in range(n)]),
           np.array([mujoco.mju_muscleBias(lens[i], lr[i], acc0[i], prm[i]) for i in range(n)]),
           np.array([mujoco.mju_muscleDynamics(ctrl[i], act[i], dprm[i]) for i in range(n)])]
    for name, ours, r in zip(("gain", "bias", "act_dot"), out, ref):
        err = np.abs(ours.numpy() - r) / np.maximum(1.0, np.abs(r))
        print(name, "max relative error", err.max())
        assert err.max() <= 3e-5, (name, err.max())
        # Every branch of the curves was visited: zeros (outside the curves) and nonzero values.
        assert 0 < np.count_nonzero(r) < n or name == "act_dot"


DT, STEPS = 0.002, 400
ARM = f"""<mujoco><compiler angle="radian"/><option timestep="{DT}"/>
<worldbody>
  <body name="upper" pos="0 0 1"><joint name="shoulder" type="hinge" axis="0 1 0" range="-1.5 1.5" damping="0.05"/>
    <geom type="capsule" fromto="0 0 0 .3 0 0" size=".03" mass="1" contype="0" conaffinity="0"/>
    <body name="lower" pos=".3 0 0"><joint name="elbow" type="hinge" axis="0 1 0" range="-2 2" damping="0.05"/>
      <geom type="capsule" fromto="0 0 0 .25 0 0" size=".025" mass="0.6" contype="0" conaffinity="0"/></body>
  </body>
</worldbody>
<tendon><fixed name="flexor"><joint joint="elbow" coef="-0.04"/><joint joint="shoulder" coef="0.02"/></fixed></tendon>
<actuator>
  <muscle name="shoulder_m" joint="shoulder" lengthrange="-1.5 1.5" force="40"/>
  <muscle name="elbow_m" tendon="flexor" lengthrange="-0.11 0.11" force="60" tausmooth="0.2"/>
  <damper name="brake" joint="elbow" kv="0.4" ctrlrange="0 1"/>
  <general name="passive" joint="shoulder" biastype="muscle" biasprm="0.75 1.05 20 200 0.5 1.6 1.5 1.3 1.2"
           lengthrange="-1.5 1.5" gainprm="0"/>
</actuator></mujoco>"""


def _ctrl(k):
    on = (k // 100) % 2 == 0
    return np.array([0.8 if on else 0.0, 0.3 if on else 1.0, 0.5, 0.0])


def _arm(xml):
    """The arm loaded and started 0.3 / -0.6 rad in both engines: (model, m, d, state, control,
    solver)."""
    model, m = wpp.load_mjcf(xml, 1, "cpu", is_xml=True)
    d = mujoco.MjData(m)
    d.qpos[:] = [0.3, -0.6]
    state, control = model.state(), model.control()
    write_mj_state(state, m, d)
    solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED))
    solver.forward(state)
    return model, m, d, state, control, solver


def test_muscle_arm_follows_mujoco():
    model, m, d, state, control, solver = _arm(ARM)
    assert list(m.actuator_gaintype) == [2, 2, 1, 0] and list(m.actuator_biastype) == [2, 2, 0, 2]
    q_err, act_err, start = 0.0, 0.0, d.qpos.copy()
    for k in range(STEPS):
        d.ctrl[:] = _ctrl(k)
        control.ctrl.assign(_ctrl(k)[None].astype(np.float32))
        mujoco.mj_step(m, d)
        solver.step(state, state, control, DT)
        q = joint_q_to_qpos(m, state.joint_q.numpy())[0]
        q_err = max(q_err, float(np.abs(q - d.qpos).max()))
        act_err = max(act_err, float(np.abs(state.act.numpy()[0] - d.act).max()))
        bound = (k + 2) * 2e-7
        assert q_err <= bound and act_err <= bound, (k + 1, q_err, act_err)
    solver.check()
    print("muscle arm: max |qpos - MuJoCo|", q_err, "max |act - MuJoCo|", act_err)
    # The muscles mattered: MuJoCo's arm without actuation ends far from it.
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
    d2 = mujoco.MjData(m)
    d2.qpos[:] = start
    for _ in range(STEPS):
        mujoco.mj_step(m, d2)
    assert np.abs(d2.qpos - d.qpos).max() > 0.1
    entry = model.report.get("actuator 'shoulder_m'", "actuator")
    assert "muscle gain" in entry.detail and "muscle activation" in entry.detail, entry.detail


def test_implicitfast_differentiates_the_muscle_like_mujoco():
    """Under implicitfast MuJoCo puts the muscle's force-velocity slope (gear^2 act dgain/dvel,
    its qDeriv) into the implicit step: the arm's joint muscles, the damper and the passive muscle
    (the tendon muscle removed: refused under implicitfast, one line naming it) follow mj_step
    within (n + 1) 2e-7 rad over 400 steps; without the muscle's slope they were 0.027 rad apart."""
    xml = ARM.replace(f'<option timestep="{DT}"/>', f'<option timestep="{DT}" integrator="implicitfast"/>')
    import pytest

    with pytest.raises(wpp.SceneError) as e:
        wpp.load_mjcf(xml, 1, "cpu", is_xml=True)
    assert "\n" not in str(e.value) and "actuator 'elbow_m': a muscle gain on a tendon under implicitfast" in str(e.value)
    start = xml.index('  <muscle name="elbow_m"')
    xml = xml[:start] + xml[xml.index("\n", start) + 1:]
    model, m, d, state, control, solver = _arm(xml)
    err = 0.0
    for k in range(STEPS):
        u = _ctrl(k)[[0, 2, 3]]
        d.ctrl[:] = u
        control.ctrl.assign(u[None].astype(np.float32))
        mujoco.mj_step(m, d)
        solver.step(state, state, control, DT)
        err = max(err, float(np.abs(joint_q_to_qpos(m, state.joint_q.numpy())[0] - d.qpos).max()))
        assert err <= (k + 2) * 2e-7, (k + 1, err)
    print("implicitfast muscle arm: max |qpos - MuJoCo|", err)
