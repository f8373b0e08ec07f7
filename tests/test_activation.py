"""Actuator activation dynamics (MJCF dyntype integrator, filter, filterexact; actlimited /
actrange, actearly) in the reduced solver: closed forms and MuJoCo on the same model.

The model: six slide bodies, one actuator each (filter, filterexact with an affine servo bias,
integrator with actrange; each with and without actearly), keyframe 0 setting the initial act,
two worlds with different controls (world 1 drives the integrators past ctrlrange).

Closed forms, from a0 (the keyframe act) under a constant clamped control u, after n steps of dt:
    filter (Euler)   a_n = u + (a0 - u) (1 - dt / tau)^n
    filterexact      a_n = u + (a0 - u) exp(-n dt / tau)
    integrator       a_n = clip(a0 + n dt u, actrange)   (monotone, so clipping each step is once)
Tolerance: every step rounds a few float32 operations (<= 3 half-ulps of max(|u|, |a|)); the
filters damp earlier errors, the integrator adds them, so after n steps the error is below
4 (n + 1) 2^-24 max(|u|, |a0|, |a_n|) (the + 1: a0 itself is rounded to float32; the bound asserted; measured errors are below a tenth of it).

Against MuJoCo (its own Euler step in float64): act as above, and the slide positions, which
the actuator forces drive, to (n + 1) 2e-7 m (float32 accumulation over n steps, as
tests/test_actuators.py's 2e-4 rad over 300 steps; the bodies move 0.04-0.74 m; measured
2.6e-7 m after 100 steps, act 2.0e-7). That the forces take the step-start act, or the next act
under actearly, is checked by each actearly body ending apart from its twin by more than 10x the
final tolerance in MuJoCo (2.2 mm to 0.54 m) and by the same gap in warpphys.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import warpphys as wpp
from warpphys.errors import SceneError
from warpphys.tree import joint_q_to_qpos

DT, STEPS = 0.01, 100  # 1 s
TAU_F, TAU_X = 0.1, 0.05
ACT_LO, ACT_HI = -0.3, 0.3


def _body(i):
    return (f'<body name="b{i}" pos="0 {i} 0"><joint name="j{i}" type="slide" axis="1 0 0" damping="0.5"'
            f' stiffness="{2.0 if i % 2 else 0.0}"/><geom type="sphere" size=".1" mass="1" contype="0"'
            ' conaffinity="0"/></body>')


XML = f"""<mujoco><option timestep="{DT}" gravity="0 0 0"/><worldbody>{''.join(_body(i) for i in range(6))}
</worldbody><actuator>
  <general name="filter" joint="j0" dyntype="filter" dynprm="{TAU_F}" gainprm="2"/>
  <general name="filter_early" joint="j1" dyntype="filter" dynprm="{TAU_F}" gainprm="2" actearly="true"/>
  <general name="exact" joint="j2" dyntype="filterexact" dynprm="{TAU_X}" gainprm="3" biastype="affine"
           biasprm="0 -3 -0.5"/>
  <general name="exact_early" joint="j3" dyntype="filterexact" dynprm="{TAU_X}" gainprm="3" biastype="affine"
           biasprm="0 -3 -0.5" actearly="true"/>
  <general name="integrator" joint="j4" dyntype="integrator" gainprm="1" ctrllimited="true" ctrlrange="-1 1"
           actlimited="true" actrange="{ACT_LO} {ACT_HI}"/>
  <general name="integrator_early" joint="j5" dyntype="integrator" gainprm="1" ctrllimited="true"
           ctrlrange="-1 1" actlimited="true" actrange="{ACT_LO} {ACT_HI}" actearly="true"/>
</actuator><keyframe><key act="0.2 0.2 -0.1 -0.1 0 0.05"/></keyframe></mujoco>"""
CTRL = np.array([[1.0, 1.0, -0.7, -0.7, 0.5, -0.4],
                 [-0.5, 0.3, 0.8, 0.8, 1.5, 2.0]])
KIND = ["filter", "filter", "exact", "exact", "integrator", "integrator"]


@pytest.fixture(scope="module")
def runs():
    """warpphys and MuJoCo over STEPS steps: act (STEPS + 1, W, 6) and qpos (STEPS + 1, W, 6)."""
    model, m = wpp.load_mjcf(XML, 2, "cpu", is_xml=True)
    solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED))
    state, control = model.state(), model.control()
    control.ctrl.assign(CTRL.astype(np.float32))
    acts, qs = [state.act.numpy().astype(np.float64)], [joint_q_to_qpos(m, state.joint_q.numpy())]
    for _ in range(STEPS):
        solver.step(state, state, control, DT)
        acts.append(state.act.numpy().astype(np.float64))
        qs.append(joint_q_to_qpos(m, state.joint_q.numpy()))
    solver.check()
    mj_act, mj_q = np.zeros((STEPS + 1, 2, 6)), np.zeros((STEPS + 1, 2, 6))
    for w in range(2):
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, 0)
        d.ctrl[:] = CTRL[w]
        mj_act[0, w], mj_q[0, w] = d.act, d.qpos
        for k in range(STEPS):
            mujoco.mj_step(m, d)
            mj_act[k + 1, w], mj_q[k + 1, w] = d.act, d.qpos
    return {"model": model, "m": m, "solver": solver, "act": np.array(acts), "q": np.array(qs), "mj_act": mj_act,
            "mj_q": mj_q}


def closed_form(kind, a0, u, n):
    if kind == "filter":
        return u + (a0 - u) * (1.0 - DT / TAU_F) ** n
    if kind == "exact":
        return u + (a0 - u) * np.exp(-n * DT / TAU_X)
    return np.clip(a0 + n * DT * np.clip(u, -1.0, 1.0), ACT_LO, ACT_HI)


def test_initial_act_is_the_keyframe(runs):
    np.testing.assert_array_equal(runs["act"][0], np.tile(runs["m"].key_act[0], (2, 1)).astype(np.float32))
    assert runs["model"].tree.na == 6


def test_act_follows_the_closed_forms(runs):
    a0 = runs["m"].key_act[0]
    n = np.arange(STEPS + 1)
    for w in range(2):
        for a in range(6):
            expect = closed_form(KIND[a], a0[a], CTRL[w, a], n)
            got = runs["act"][:, w, a]
            scale = np.maximum(np.maximum(abs(CTRL[w, a]), abs(a0[a])), np.abs(expect))
            bound = 4 * (n + 1) * 2.0 ** -24 * scale
            err = np.abs(got - expect)
            assert (err <= bound).all(), (KIND[a], w, float(err.max()), int(np.argmax(err - bound)))
    # The filters got close to their controls (1 s = 10 and 20 time constants) and the
    # integrators hit their actrange: world 0's +0.5 ctrl at 0.3, world 1's (clamped to 1) too.
    assert abs(runs["act"][-1, 0, 0] - 1.0) < 1e-3 and abs(runs["act"][-1, 0, 2] + 0.7) < 1e-6
    assert runs["act"][-1, 0, 4] == np.float32(ACT_HI) and runs["act"][-1, 1, 4] == np.float32(ACT_HI)


def test_act_and_motion_follow_mujoco(runs):
    act, mj_act, q, mj_q = runs["act"], runs["mj_act"], runs["q"], runs["mj_q"]
    n = np.arange(STEPS + 1)[:, None, None]
    scale = np.maximum(np.abs(mj_act), np.abs(CTRL).max())
    assert (np.abs(act - mj_act) <= 4 * (n + 1) * 2.0 ** -24 * scale).all(), float(np.abs(act - mj_act).max())
    tol = (n + 1) * 2e-7
    err = np.abs(q - mj_q)
    assert (err <= tol).all(), float(err.max())
    assert np.abs(mj_q[-1]).min() > 0.03  # every body moved (0.04 - 0.74 m)
    # actearly changes the motion (the force leads by one step): each early body ends far from
    # its twin compared with the tolerance, in both engines alike.
    for a in (0, 2, 4):
        gap = np.abs(mj_q[-1, :, a + 1] - mj_q[-1, :, a])
        gap_ours = np.abs(q[-1, :, a + 1] - q[-1, :, a])
        assert (gap > 10 * STEPS * 2e-7).all(), (a, gap)
        np.testing.assert_allclose(gap_ours, gap, atol=2 * STEPS * 2e-7)


def test_state_from_mujoco_carries_act(runs):
    """warpphys.oracle.write_mj_state copies MuJoCo's act with qpos and qvel (world 1 only)."""
    from warpphys.oracle import write_mj_state

    m = runs["m"]
    d = mujoco.MjData(m)
    d.qpos[:] = np.arange(6) * 0.1
    d.qvel[:] = -np.arange(6) * 0.2
    d.act[:] = [0.5, -0.25, 0.125, 1.0, -0.3, 0.3]
    st = runs["model"].state()
    write_mj_state(st, m, d, worlds=[1])
    np.testing.assert_array_equal(st.act.numpy()[1], d.act.astype(np.float32))
    np.testing.assert_array_equal(st.act.numpy()[0], m.key_act[0].astype(np.float32))
    np.testing.assert_array_equal(st.joint_q.numpy()[1], d.qpos.astype(np.float32))
    np.testing.assert_array_equal(st.joint_qd.numpy()[1], d.qvel.astype(np.float32))


def test_activation_memory_and_lanes(runs):
    from warpphys.memory import model_plan

    plan = model_plan(runs["model"], wpp.SolverType.REDUCED)
    assert plan.by_array()["act"] == 6 * 4  # (W, 6) float32 per world
    # Activations run one world per thread (kernels/reduced_lanes.py does not step them).
    model16, _ = wpp.load_mjcf(XML, 16, "cpu", is_xml=True)
    s16 = wpp.Solver(model16, wpp.SolverConfig(solver=wpp.SolverType.REDUCED))
    assert s16.lanes == 1 and any("actuator activations" in b for b in s16.lane_blockers), s16.lane_blockers


@pytest.mark.parametrize("actuator,dyn", [('<general name="usr" joint="j" dyntype="user"/>', "dyntype mjDYN_USER"),
                                          ('<general name="pid" joint="j" dyntype="pid" gaintype="pid"'
                                           ' biastype="affine"/>', "more than one control (ctrlnum; supported: one)")])
def test_unsupported_dynamics_are_refused_by_name(actuator, dyn):
    xml = ('<mujoco><worldbody><body><joint name="j" type="hinge" range="-1 1" limited="true"/>'
           f'<geom size=".1"/></body></worldbody><actuator>{actuator}</actuator></mujoco>')
    with pytest.raises(SceneError) as e:
        wpp.load_mjcf(xml, 1, "cpu", is_xml=True)
    msg = str(e.value)
    name = actuator.split('name="')[1].split('"')[0]
    assert "\n" not in msg and (f"actuator {name!r}: {dyn}" in msg or (dyn in msg and name in msg)), msg


def test_report_lists_the_dynamics(runs):
    """The conformance report lists each actuator's dynamics as honoured (actearly included)
    and the keyframe's act as the initial State.act; nothing is ignored."""
    from warpphys.report import Status

    rep = runs["model"].report
    line = rep.get("actuator 'exact_early'", "actuator").line()
    assert rep.get("actuator 'exact_early'", "actuator").status == Status.HONOURED
    assert "exact filter" in line and "actearly" in line and "gain 3 act" in line, line
    assert "step-start act" in rep.get("actuator 'filter'", "actuator").line()
    assert rep.get("key #0", "act").status == Status.HONOURED
    assert not rep.of(Status.IGNORED), [e.line() for e in rep.of(Status.IGNORED)]


@pytest.mark.filterwarnings("ignore:.*run as semi-implicit Euler")
def test_env_reset_restores_act(tmp_path):
    """warpphys.envs: a reset world's activations go back to MuJoCo's mj_resetData value (zero);
    the other worlds keep theirs. InvertedPendulum-v5 on its own model file with the motor made
    a filter actuator (tau 0.1 s): after 5 env steps of action 1 (frame skip 2, dt 0.02 s) the
    act is the Euler filter's closed form 1 - (1 - dt / tau)^10, to the float32 bound above."""
    import os

    E = pytest.importorskip("warpphys.envs")
    from warpphys.errors import WarpphysError

    try:
        assets = E.gymnasium_assets()
    except WarpphysError as e:  # gymnasium missing: the error names it
        pytest.skip(str(e))
    with open(os.path.join(assets, "inverted_pendulum.xml")) as f:
        src = f.read()
    motor = '<motor ctrllimited="true" ctrlrange="-3 3" gear="100" joint="slider" name="slide"/>'
    assert motor in src
    path = tmp_path / "filtered_pendulum.xml"
    path.write_text(src.replace(motor, '<general ctrllimited="true" ctrlrange="-3 3" gear="100" joint="slider"'
                                       ' name="slide" dyntype="filter" dynprm="0.1"/>'))
    env = E.make_vec("InvertedPendulum-v5", 3, device="cpu", seed=0, xml_file=str(path),
                     backend=E.ArrayBackend.NUMPY)
    env.reset()
    for _ in range(5):
        env.step(np.ones((3, 1), np.float32))
    dt = env.timestep
    n = 5 * env.frame_skip
    expect = 1.0 - (1.0 - dt / 0.1) ** n
    act = env.state.act.numpy()[:, 0].copy()
    assert np.all(np.abs(act - expect) <= 4 * (n + 1) * 2.0 ** -24), (act, expect)
    env.reset(options={"reset_mask": np.array([False, True, False])})
    after = env.state.act.numpy()[:, 0]
    assert after[1] == 0.0 and after[0] == act[0] and after[2] == act[2], (act, after)


def test_cli_out_records_act(runs, tmp_path, capsys):
    """`warpphys run --out` of a model with actuator dynamics adds `act` (T, N, na) float32: the
    activations at the recorded steps. Under world 0's constant controls they are bitwise the
    activations the solver computes step by step (runs, world 0: itself within the closed forms
    above; the same kernel arithmetic), and both worlds hold the same values (the same controls)."""
    import json

    from warpphys.cli import main

    path = tmp_path / "act.xml"
    path.write_text(XML)
    out = str(tmp_path / "act.npz")
    ctrl = ",".join(f"{u:g}" for u in CTRL[0])
    assert main(["run", str(path), "--worlds", "2", "--steps", str(STEPS), "--record-every", "10",
                 "--ctrl", ctrl, "--out", out, "--json"]) == 0
    json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    z = np.load(out)
    assert z["act"].shape == (STEPS // 10 + 1, 2, 6) and z["act"].dtype == np.float32
    np.testing.assert_array_equal(z["act"][:, 0], z["act"][:, 1])
    print("max |act npz - stepped|", np.abs(z["act"][:, 0] - runs["act"][::10, 0]).max())
    np.testing.assert_array_equal(z["act"][:, 0], runs["act"][::10, 0].astype(np.float32))
    assert abs(z["act"][-1, 0, 0] - 1.0) < 1e-3 and z["act"][-1, 0, 4] == np.float32(ACT_HI)
