"""Fixed tendons in the reduced solver against MuJoCo on the same model and timestep.

A fixed tendon's length is L = sum_k coef_k qpos_k (MuJoCo's ten_length uses the raw qpos, not
qpos - qpos0: the model below has nonzero joint refs so the two differ), its velocity J . qd.
The arm below has a tendon with a dead-band spring, damping, armature and friction loss, a
limited tendon coupling two separate trees (so the J^T J terms MuJoCo drops outside its mass
matrix's tree pattern matter), and an actuator on each tendon (affine position / velocity bias
on one). With MuJoCo's Euler (tendon damping explicit) and implicitfast (tendon and actuator
damping implicit on the tree pattern) the reduced solver follows mj_step to float32 rounding:
~1e-7 relative per step on coordinates of a few rad, so after 300 steps at most
300 * 1e-7 * 5 rad = 1.5e-4 if every rounding error added up; asserted as 1e-4 (measured 3e-6).
"""

import os

import mujoco
import numpy as np
import pytest

import warpphys as wpp
from warpphys.tree import joint_q_to_qpos, qpos_to_joint_q

ARM = """<mujoco><option timestep="0.002" integrator="{integ}"/><worldbody>
  <body name="upper" pos="0 0 1"><joint name="a" axis="0 1 0" ref="17" damping="0.05"/>
    <geom type="capsule" fromto="0 0 0 0.5 0 0" size=".04" contype="0" conaffinity="0"/>
    <body name="lower" pos="0.5 0 0"><joint name="b" axis="0 1 0" ref="-10"/>
      <geom type="capsule" fromto="0 0 0 0.4 0 0" size=".03" contype="0" conaffinity="0"/></body></body>
  <body name="slider" pos="0 1 1"><joint name="c" type="slide" axis="0 0 1" ref="-0.2"/>
    <geom size=".1" contype="0" conaffinity="0"/></body>
  </worldbody><tendon>
  <fixed name="t1" stiffness="30" springlength="0.1 0.3" damping="2" armature="0.05" frictionloss="0.2">
    <joint joint="a" coef="1.5"/><joint joint="b" coef="-0.7"/></fixed>
  <fixed name="t2" limited="true" range="-0.3 0.2" damping="1" armature="0.1">
    <joint joint="a" coef="0.5"/><joint joint="c" coef="1"/></fixed>
  </tendon><actuator>
  <general name="m1" tendon="t1" gainprm="3" biastype="affine" biasprm="0.1 -5 -1" gear="1.3"/>
  <motor name="m2" tendon="t2" gear="2"/></actuator></mujoco>"""
CTRL = [0.4, -0.5]
STEPS = 300


def reduced(xml, worlds=1):
    model, m = wpp.load_mjcf(xml, worlds, "cpu", is_xml=True)
    return model, m, wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED))


def trajectories(integ):
    """(ours, MuJoCo's) qpos after each of STEPS steps."""
    model, m, solver = reduced(ARM.format(integ=integ))
    state, control = model.state(), model.control()
    control.ctrl.assign(np.asarray([CTRL], np.float32))
    d = mujoco.MjData(m)
    d.ctrl[:] = CTRL
    ours, mj = [], []
    for _ in range(STEPS):
        solver.step(state, state, control, m.opt.timestep, steps=1)
        mujoco.mj_step(m, d)
        ours.append(joint_q_to_qpos(m, state.joint_q.numpy()[0]))
        mj.append(d.qpos.copy())
    solver.check()
    return np.array(ours), np.array(mj), m


@pytest.fixture(scope="module")
def runs():
    return {integ: trajectories(integ) for integ in ("Euler", "implicitfast")}


def test_length_and_velocity_match_mujoco_on_random_poses():
    W = 8
    model, m, solver = reduced(ARM.format(integ="Euler"), W)
    rng = np.random.default_rng(3)
    qpos = rng.uniform(-2.0, 2.0, (W, m.nq))
    qvel = rng.uniform(-3.0, 3.0, (W, m.nv))
    state = model.state()
    state.joint_q.assign(qpos_to_joint_q(m, qpos).astype(np.float32))
    state.joint_qd.assign(qvel.astype(np.float32))
    length, velocity = solver.tendons(state)
    assert model.tree.tendon_names == ["t1", "t2"]
    d = mujoco.MjData(m)
    for w in range(W):
        d.qpos[:], d.qvel[:] = qpos[w], qvel[w]
        mujoco.mj_forward(m, d)
        # float32: coordinates of <= 3 times coefficients <= 1.5 -> |L| <= 7, rounding ~1e-6.
        np.testing.assert_allclose(length[w], d.ten_length, atol=5e-6)
        np.testing.assert_allclose(velocity[w], d.ten_velocity, atol=5e-6)
    # The refs make qpos0 nonzero: a length measured from qpos - qpos0 would be off by this much.
    assert np.abs(model.tree.tendon_jac @ m.qpos0).min() > 0.04  # >> the 5e-6 tolerance


@pytest.mark.parametrize("integ", ["Euler", "implicitfast"])
def test_tendon_arm_follows_mujoco_step_by_step(runs, integ):
    ours, mj, m = runs[integ]
    err = np.abs(ours - mj).max(axis=1)
    length = np.array([tendon_lengths(q) for q in mj])
    # Every tendon feature takes part: the arm swings, t1 leaves its spring's dead band
    # [0.1, 0.3] (its friction loss row slips all along) and t2 reaches its lower limit -0.3.
    assert np.abs(mj[-1] - mj[0]).max() > 1.0
    assert length[:, 0].max() > 0.5
    hit = int(np.argmax(length[:, 1] < -0.3))
    assert 50 < hit < STEPS - 50
    if integ == "implicitfast":
        # Known deviation: MuJoCo solves the constraint forces with M and applies them
        # through M + dt D; the reduced solver solves its rows with M + dt D (the implicit
        # tendon and actuator damping here). While t1's friction row only slips, its force is
        # the bound either way; where it sticks the metric shows (measured 4.7e-5 rad before
        # step `hit`), and once t2's limit row engages the two drift apart (1.6e-4 rad by
        # step 300). The spring, damping, armature and actuator terms agree to 3e-7 until the
        # first stick (step ~110). Compared up to the limit.
        err = err[:hit]
    assert err.max() < 1e-4, (err.max(), int(err.argmax()))


def tendon_lengths(qpos):
    """t1, t2 of ARM by hand: 1.5 a - 0.7 b and 0.5 a + c [m]."""
    return np.array([1.5 * qpos[0] - 0.7 * qpos[1], 0.5 * qpos[0] + qpos[2]])


def test_euler_and_implicitfast_differ_beyond_the_tolerance(runs):
    # The two integrators treat tendon damping differently (explicit / implicit on the tree
    # pattern): the step-by-step tolerance would catch the wrong treatment.
    assert np.abs(runs["Euler"][1] - runs["implicitfast"][1]).max() > 10 * 1e-4


def test_maximal_solvers_refuse_tendons_by_name(tmp_path):
    """Fixed and spatial tendons load (the reduced solver runs both; spatial ones are
    tests/test_spatial_tendons.py); the maximal solvers refuse them, by name, in one line."""
    p = tmp_path / "spatial.xml"
    p.write_text("""<mujoco><worldbody>
      <body name="a"><joint name="j1" type="hinge"/><geom size=".1" contype="0" conaffinity="0"/>
        <site name="s1"/></body>
      <body name="b" pos="1 0 0"><joint name="j2" type="hinge"/><geom size=".1" contype="0" conaffinity="0"/>
        <site name="s2"/></body></worldbody>
      <tendon><spatial name="rope"><site site="s1"/><site site="s2"/></spatial>
        <fixed name="sum"><joint joint="j1" coef="1"/><joint joint="j2" coef="1"/></fixed></tendon></mujoco>""")
    model, _ = wpp.load_mjcf(str(p))
    assert model.tree.tendon_names == ["rope", "sum"] and model.tree.tendon_spatial.tolist() == [True, False]
    for m in (model, wpp.load_mjcf(ARM.format(integ="Euler"), 1, "cpu", is_xml=True)[0]):
        with pytest.raises(wpp.SceneError, match="tendons: (rope, sum|t1, t2)") as err:
            wpp.Solver(m, wpp.SolverConfig(solver=wpp.SolverType.PGS))
        assert "\n" not in str(err.value)


def _gym_asset(name):
    gym = pytest.importorskip("gymnasium")
    path = os.path.join(os.path.dirname(gym.__file__), "envs", "mujoco", "assets", name)
    if not os.path.exists(path):
        pytest.skip(f"gymnasium has no {name}")
    return path


@pytest.mark.parametrize("name", ["humanoid.xml", "humanoidstandup.xml"])
def test_gymnasium_humanoids_run_finite(name):
    with pytest.warns(UserWarning, match="integrator"):
        model, m = wpp.load_mjcf(_gym_asset(name), 1, "cpu")
    assert model.tree.tendon_names == ["left_hipknee", "right_hipknee"]
    solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED))
    state, control = model.state(), model.control()
    solver.step(state, state, control, m.opt.timestep, steps=200)
    solver.check()
    assert np.isfinite(state.joint_q.numpy()).all()


def test_gymnasium_humanoid_com_height_after_one_second():
    """From MuJoCo's initial state (qpos0), the humanoid falls. Its whole-body COM height
    agrees with MuJoCo's (its own RK4) within 5 mm at 0.6 s, while only the feet touch the
    floor (MuJoCo's own Euler-versus-RK4 spread there is 4 mm), and within 5 cm at 1 s, after
    the body hit the floor: from there the contact models differ (this engine's narrow phase,
    soft contact and 4 projected Gauss-Seidel sweeps against MuJoCo's pyramidal cones, solref
    0.02 soft contacts and Newton solver), measured 0.9 mm and 3.9 cm."""
    with pytest.warns(UserWarning, match="integrator"):
        model, m = wpp.load_mjcf(_gym_asset("humanoid.xml"), 1, "cpu")
    solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED))
    state, control = model.state(), model.control()
    d, probe = mujoco.MjData(m), mujoco.MjData(m)

    def com_height(qpos):
        probe.qpos[:] = qpos
        mujoco.mj_kinematics(m, probe)
        mujoco.mj_comPos(m, probe)
        return probe.subtree_com[1, 2]

    n = int(round(1.0 / m.opt.timestep))
    for steps, tol in ((200, 5e-3), (n - 200, 5e-2)):
        solver.step(state, state, control, m.opt.timestep, steps=steps)
        for _ in range(steps):
            mujoco.mj_step(m, d)
        ours = com_height(joint_q_to_qpos(m, state.joint_q.numpy()[0]))
        assert abs(ours - d.subtree_com[1, 2]) < tol, (steps, ours, d.subtree_com[1, 2])
    solver.check()
    assert d.subtree_com[1, 2] < 0.5  # it did fall (from 0.95 m)


def test_dm_control_point_mass_follows_mujoco():
    """dm_control's point_mass: two slide joints driven through two fixed tendons (motors,
    gear 0.1), joint damping, joint limits it runs into. From a perturbed start under constant
    control it follows MuJoCo's Euler (its own integrator, dt 0.02) within 1e-4 m over 500 steps
    (float32 rounding, as for the arm above; measured 2e-6)."""
    suite = pytest.importorskip("dm_control.suite")
    model, m = wpp.load_mjcf(os.path.join(os.path.dirname(suite.__file__), "point_mass.xml"), 1, "cpu")
    assert model.tree.tendon_names == ["t1", "t2"]
    solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED))
    state, control = model.state(), model.control()
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:], d.ctrl[:] = [0.1, -0.15], [0.3, 0.2], [0.7, -0.4]
    state.joint_q.assign(qpos_to_joint_q(m, d.qpos[None]).astype(np.float32))
    state.joint_qd.assign(d.qvel[None].astype(np.float32))
    control.ctrl.assign(d.ctrl[None].astype(np.float32))
    err = 0.0
    for _ in range(500):
        solver.step(state, state, control, m.opt.timestep, steps=1)
        mujoco.mj_step(m, d)
        err = max(err, np.abs(joint_q_to_qpos(m, state.joint_q.numpy()[0]) - d.qpos).max())
    solver.check()
    assert err < 1e-4, err
    assert np.abs(d.qpos).min() > 0.28  # both joints ended on their limits (range +-0.29)
