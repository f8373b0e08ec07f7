"""Spatial tendons (sites, pulleys, sphere and cylinder wrapping) in the reduced solver, against
MuJoCo on the same model.

(a) Lengths and velocities against MuJoCo's ten_length / ten_velocity (after mj_forward) on
    random poses and velocities of CHAIN below (sites on a 3-link arm and on the world, two
    pulleys, a sphere and a cylinder wrap each with and without a side site, a side site inside
    the sphere: MuJoCo's inside wrap) and of dm_control's ball_in_cup.
(b) CHAIN stepped with every tendon feature on its spatial tendons (spring with a dead band,
    damping, friction loss, a limit, two tendon actuators) follows mj_step step by step.
(c) ball_in_cup from a perturbed start at its own timestep: the ball falls until the string (a
    limited spatial tendon) catches it; poses within MuJoCo's own Euler-vs-RK4 error.
(d) A tendon equality on a spatial tendon against mj_step.
(e) What is refused: spatial tendon armature, by name, in one line.
"""

from __future__ import annotations

import importlib.util
import os

import mujoco
import numpy as np
import pytest

import warpphys as wpp
from warpphys.oracle import mj_body_q, perturbed_start
from warpphys.tree import joint_q_to_qpos, qpos_to_joint_q

F32 = 2.0 ** -24

# A slide base and three links (hinges about z, y, y, and x on the last link). Tendon paths:
#   sites          world anchor -> s1 -> s2 -> s3 (one site on the world body)
#   pulley         s1b -> s2, then (divisor 2) s2 -> s3b, then (divisor 3) anchor -> s3
#   sphere         s1 -> elbow sphere -> s2b               (no side site: the shorter way round)
#   sphere_side    s1b -> elbow sphere (side "up") -> s2b  (the side site picks the way round)
#   sphere_inside  s1 -> elbow sphere (side "in", inside the sphere) -> s2   (inside wrap)
#   cylinder       s2b -> wrist cylinder -> s3
#   cylinder_side  s2 -> wrist cylinder (side "down") -> s3b
#   tether         world anchor -> post (a sphere on the world) -> eye on a free-floating buoy
# The wrist cylinder's axis is the link's y axis (euler 90 0 0); the random poses below make
# every wrap both wrap and not wrap (asserted).
CHAIN = """<mujoco><option timestep="0.002" integrator="{integ}"/><worldbody>
  <site name="anchor" pos="0.1 0.2 1.3"/>
  <body name="base" pos="0 0 1"><joint name="lift" type="slide" axis="0 0 1" stiffness="200" damping="5"/>
    <geom size=".05" contype="0" conaffinity="0"/>
  <body name="l1"><joint name="j1" axis="0 0 1" damping="0.1"/><joint name="j1b" axis="0 1 0" damping="0.1"/>
    <geom type="capsule" fromto="0 0 0 0.4 0 0" size=".03" contype="0" conaffinity="0"/>
    <site name="s1" pos="0.2 0 0.08"/><site name="s1b" pos="0.3 0.05 -0.06"/>
    <body name="l2" pos="0.4 0 0"><joint name="j2" axis="0 1 0" damping="0.05"/>
      <geom name="elbow" type="sphere" size=".06" contype="0" conaffinity="0"/>
      <geom type="capsule" fromto="0 0 0 0.4 0 0" size=".03" contype="0" conaffinity="0"/>
      <site name="s2" pos="0.2 0 0.08"/><site name="s2b" pos="0.25 0 0.07"/>
      <site name="up" pos="0 0 0.2"/><site name="in" pos="0 0.01 0.03"/>
      <body name="l3" pos="0.4 0 0"><joint name="j3" axis="0 1 0" damping="0.05"/>
        <joint name="j4" axis="1 0 0" damping="0.05"/>
        <geom name="wrist" type="cylinder" size=".05 .05" euler="90 0 0" contype="0" conaffinity="0"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size=".03" contype="0" conaffinity="0"/>
        <site name="s3" pos="0.15 0 0.07"/><site name="s3b" pos="0.25 0.04 -0.05"/>
        <site name="down" pos="0 0 -0.2"/>
      </body></body></body></body>
  <geom name="post" type="sphere" size=".15" pos="0.05 0.55 1.1" contype="0" conaffinity="0"/>
  <body name="buoy" pos="0 0.9 0.9"><freejoint name="float"/>
    <geom size=".05" contype="0" conaffinity="0"/><site name="eye" pos="0.05 0 0.03"/></body>
  </worldbody><tendon>
  <spatial name="sites" stiffness="40" springlength="0.95 1.0" damping="0.5">
    <site site="anchor"/><site site="s1"/><site site="s2"/><site site="s3"/></spatial>
  <spatial name="pulley" frictionloss="0.2" damping="1"><site site="s1b"/><site site="s2"/>
    <pulley divisor="2"/><site site="s2"/><site site="s3b"/>
    <pulley divisor="3"/><site site="anchor"/><site site="s3"/></spatial>
  <spatial name="sphere" limited="true" range="0.3 0.47">
    <site site="s1"/><geom geom="elbow"/><site site="s2b"/></spatial>
  <spatial name="sphere_side"><site site="s1b"/><geom geom="elbow" sidesite="up"/><site site="s2b"/></spatial>
  <spatial name="sphere_inside"><site site="s1"/><geom geom="elbow" sidesite="in"/><site site="s2"/></spatial>
  <spatial name="cylinder"><site site="s2b"/><geom geom="wrist"/><site site="s3"/></spatial>
  <spatial name="cylinder_side">
    <site site="s2"/><geom geom="wrist" sidesite="down"/><site site="s3b"/></spatial>
  <spatial name="tether" stiffness="30" springlength="0 0.5">
    <site site="anchor"/><geom geom="post"/><site site="eye"/></spatial>
  </tendon><actuator>
  <motor name="pull" tendon="cylinder" gear="2"/>
  <general name="spring" tendon="cylinder_side" gainprm="1" biastype="affine" biasprm="0.5 -3 -0.2"/>
  </actuator></mujoco>"""
NAMES = ["sites", "pulley", "sphere", "sphere_side", "sphere_inside", "cylinder", "cylinder_side", "tether"]
CTRL = [0.6, -0.4]


def reduced(xml, worlds=1, path=False):
    model, m = wpp.load_mjcf(xml, worlds, "cpu", is_xml=not path)
    return model, m, wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED))


def ball_in_cup_path():
    spec = importlib.util.find_spec("dm_control")
    if spec is None or not spec.submodule_search_locations:
        pytest.skip("dm_control is not installed")
    return os.path.join(spec.submodule_search_locations[0], "suite", "ball_in_cup.xml")


def against_mujoco(model, m, solver, qpos, qvel):
    """(ours, MuJoCo's) tendon lengths and velocities (W, NT) and Jacobians (W, NT, NV; ours:
    the solver's TreeScratch.ten_jacobian, MuJoCo's sparse ten_J made dense), and MuJoCo's
    ten_wrapnum (W, NT), at the given poses and velocities."""
    state = model.state()
    state.joint_q.assign(qpos_to_joint_q(m, qpos).astype(np.float32))
    state.joint_qd.assign(qvel.astype(np.float32))
    length, velocity = solver.tendons(state)
    jac = solver.tree_scratch.ten_jacobian.numpy()
    d = mujoco.MjData(m)
    mj = {"length": [], "velocity": [], "wrapnum": [], "jac": []}
    for w in range(qpos.shape[0]):
        d.qpos[:], d.qvel[:] = qpos[w], qvel[w]
        mujoco.mj_forward(m, d)
        mj["length"].append(d.ten_length.copy())
        mj["velocity"].append(d.ten_velocity.copy())
        mj["wrapnum"].append(d.ten_wrapnum.copy())
        dense = np.zeros((m.ntendon, m.nv))
        for i in range(m.ntendon):
            a, n = int(m.ten_J_rowadr[i]), int(m.ten_J_rownnz[i])
            dense[i, m.ten_J_colind[a:a + n]] = d.ten_J[a:a + n]
        mj["jac"].append(dense)
    return length, velocity, jac, {k: np.array(v) for k, v in mj.items()}


# --------------------------------------------------------------------------------------------
# (a) lengths and velocities
# --------------------------------------------------------------------------------------------
def test_chain_lengths_and_velocities_match_mujoco_on_random_poses():
    """64 random poses (hinges uniform in +-1.5 rad, the slide +-1.5 m, the buoy +-0.6 m around
    its start with a random orientation) and velocities (+-3).
    Tolerance: float32 world points of O(1 m) carry ~1e-7 m rounding per operation and a path
    sums a few segments, so lengths within 2e-6 m (measured 4.0e-7). Jacobian entries are lever
    arms (<= 1.5 m) times unit piece directions; a direction to a wrap's tangent point is off by
    the point's rounding (~1e-7 m) over the piece's length, down to ~2 cm for a site near the
    5 cm cylinder: 5e-6, so entries within 1e-5 (measured 5.0e-7; 2.3e-6, the cylinder with a
    side site, on another draw of poses). Velocities J . qd (|qd| <= 3, the worst entries on one
    or two dofs) within 2e-5 m/s (measured 1.3e-6)."""
    W = 64
    model, m, solver = reduced(CHAIN.format(integ="Euler"), W)
    assert model.tree.tendon_names == NAMES and model.tree.spatial_tendons == len(NAMES)
    rng = np.random.default_rng(1)
    qpos = rng.uniform(-1.5, 1.5, (W, m.nq))
    # The buoy's free joint: a position around its start, a random unit quaternion.
    a = int(m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "float")])
    qpos[:, a:a + 3] = m.qpos0[a:a + 3] + rng.uniform(-0.6, 0.6, (W, 3))
    quat = rng.standard_normal((W, 4))
    qpos[:, a + 3:a + 7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    qvel = rng.uniform(-3.0, 3.0, (W, m.nv))
    length, velocity, jac, mj = against_mujoco(model, m, solver, qpos, qvel)
    np.testing.assert_allclose(length, mj["length"], rtol=0, atol=2e-6)
    np.testing.assert_allclose(velocity, mj["velocity"], rtol=0, atol=2e-5)
    np.testing.assert_allclose(jac, mj["jac"], rtol=0, atol=1e-5)
    # Every branch ran: the site path has 4 points, the pulley tendon 8 (6 sites, 2 pulleys);
    # each wrap tendon has 2 points (straight) in some poses and 4 (wrapped) in others.
    wn = mj["wrapnum"]
    assert (wn[:, 0] == 4).all() and (wn[:, 1] == 8).all()
    for i in range(2, len(NAMES)):
        assert (wn[:, i] == 2).sum() >= 8 and (wn[:, i] == 4).sum() >= 8, (NAMES[i], np.bincount(wn[:, i]))


def test_ball_in_cup_lengths_and_velocities_match_mujoco():
    """dm_control's string (ball site -> cup site) on 16 random poses (+-0.3 m) and velocities
    (+-2 m/s): within the float32 tolerances of the chain test (measured 8.5e-8 m, 4.0e-7 m/s,
    Jacobian 1.0e-7)."""
    model, m, solver = reduced(ball_in_cup_path(), 16, path=True)
    rng = np.random.default_rng(0)
    qpos = rng.uniform(-0.3, 0.3, (16, m.nq))
    qvel = rng.uniform(-2.0, 2.0, (16, m.nv))
    length, velocity, jac, mj = against_mujoco(model, m, solver, qpos, qvel)
    np.testing.assert_allclose(length, mj["length"], rtol=0, atol=2e-6)
    np.testing.assert_allclose(velocity, mj["velocity"], rtol=0, atol=2e-5)
    np.testing.assert_allclose(jac, mj["jac"], rtol=0, atol=2e-6)
    assert np.ptp(mj["length"]) > 0.1  # the poses move the string (>> the tolerance)


# --------------------------------------------------------------------------------------------
# (b) the tendon features on spatial tendons, step by step
# --------------------------------------------------------------------------------------------
STEPS = 400


@pytest.fixture(scope="module", params=["Euler", "implicitfast"])
def chain_run(request):
    """(ours, MuJoCo's) qpos and MuJoCo's tendon lengths after each of STEPS steps under CTRL,
    with MuJoCo's Euler (tendon damping explicit) or implicitfast (tendon damping and the
    actuator's velocity bias implicit through J^T b J on the tree pattern)."""
    model, m, solver = reduced(CHAIN.format(integ=request.param))
    state, control = model.state(), model.control()
    control.ctrl.assign(np.asarray([CTRL], np.float32))
    d = mujoco.MjData(m)
    d.ctrl[:] = CTRL
    ours, mj, length = [], [], []
    for _ in range(STEPS):
        solver.step(state, state, control, m.opt.timestep, steps=1)
        mujoco.mj_step(m, d)
        ours.append(joint_q_to_qpos(m, state.joint_q.numpy()[0]))
        mj.append(d.qpos.copy())
        length.append(d.ten_length.copy())
    solver.check()
    return np.array(ours), np.array(mj), np.array(length)


def test_chain_follows_mujoco_step_by_step(chain_run):
    """The arm falls under gravity from qpos0 with the two tendon actuators pulling. Every
    tendon feature acts (asserted): "sites" leaves its spring's dead band [0.95, 1.0], "pulley"
    slides through its friction loss, "sphere" reaches its upper limit 0.47 and the limit row
    holds it. Tolerance as tests/test_tendons.py's arm: ~1e-7 relative rounding per step on
    coordinates of a few rad, 400 steps: 400 x 1e-7 x 3 rad = 1.2e-4 if every rounding added up;
    asserted 1.2e-4 (measured 4.0e-6 under both integrators, the undamped buoy swinging on its
    tether; the limit engages at step 275)."""
    ours, mj, length = chain_run
    assert np.abs(mj[-1] - mj[0]).max() > 0.5  # the arm moves
    assert length[:, 0].max() > 1.0 or length[:, 0].min() < 0.95
    assert np.ptp(length[:, 1]) > 0.05  # the pulley tendon slides (its friction row at its bound)
    hit = int(np.argmax(length[:, 2] > 0.47 - 1e-3))
    assert 20 < hit < STEPS - 50, hit
    # The limit holds: MuJoCo's soft limit lets it past by at most a few mm.
    assert length[hit:, 2].max() < 0.47 + 5e-3
    err = np.abs(ours - mj).max(axis=1)
    print(f"\nchain: max |qpos - MuJoCo| {err.max():.3e}, sphere limit hit at step {hit}")
    assert err.max() < 1.2e-4, (err.max(), int(err.argmax()))


# --------------------------------------------------------------------------------------------
# (c) ball_in_cup: the ball falls until the string catches it
# --------------------------------------------------------------------------------------------
def test_ball_in_cup_string_catches_the_ball():
    """1.5 s at the model's own dt = 2 ms (Euler) from oracle.perturbed_start (seed 3) with the
    ball raised 5 cm, so the string starts slack (length 0.24 of its 0.3 range) and the ball
    falls freely until the limit row takes it (asserted: slack start, > 2 cm of fall, the
    length then at the limit). Accuracy: body frame positions within 3 x MuJoCo's own Euler
    error against RK4 at dt / 10 plus the float32 tolerance 8 max(e32, n 2^-24) of
    tests/test_reduced.py (e32: MuJoCo against its twin rounded to float32 every step).
    Measured (m): MuJoCo Euler vs RK4 1.64e-3, ours vs RK4 1.64e-3, ours vs MuJoCo Euler 8.3e-8
    (tolerance 3.6e-4). The string catches the ball at step 67 (MuJoCo: 68; the 1e-3 threshold)
    and stretches 13.2 mm past its range (soft limit, default solref), as MuJoCo's: within 1e-5."""
    path = ball_in_cup_path()
    model, m, solver = reduced(path, 1, path=True)
    dt = float(m.opt.timestep)
    steps = round(1.5 / dt)
    d0 = perturbed_start(m, seed=3)
    bz = int(m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "ball_z")])
    d0.qpos[bz] += 0.05
    mujoco.mj_forward(m, d0)
    ref_m = mujoco.MjModel.from_xml_path(path)
    ref_m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    ref_m.opt.timestep = dt / 10
    d_e, d_32, d_ref = mujoco.MjData(m), mujoco.MjData(m), mujoco.MjData(ref_m)
    for d in (d_e, d_ref):
        d.qpos[:], d.qvel[:] = d0.qpos, d0.qvel
    d_32.qpos[:], d_32.qvel[:] = d0.qpos.astype(np.float32), d0.qvel.astype(np.float32)
    state, control = model.state(), model.control()
    state.joint_q.assign(qpos_to_joint_q(m, d0.qpos[None]).astype(np.float32))
    state.joint_qd.assign(d0.qvel[None].astype(np.float32))
    ball = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "ball") - 1
    out = {k: np.zeros((steps, m.nbody - 1, 7)) for k in ("ours", "mj", "mj32", "ref")}
    length, mj_length = np.zeros(steps), np.zeros(steps)
    for k in range(steps):
        solver.step(state, state, control, dt)
        mujoco.mj_step(m, d_e)
        mujoco.mj_step(m, d_32)
        d_32.qpos[:], d_32.qvel[:] = d_32.qpos.astype(np.float32), d_32.qvel.astype(np.float32)
        mujoco.mj_step(ref_m, d_ref, 10)
        for d, mm in ((d_e, m), (d_32, m), (d_ref, ref_m)):
            mujoco.mj_kinematics(mm, d)
        out["ours"][k] = state.body_q.numpy()[0]
        out["mj"][k], out["mj32"][k] = mj_body_q(m, d_e), mj_body_q(m, d_32)
        out["ref"][k] = mj_body_q(ref_m, d_ref)
        length[k] = solver.tendons(state)[0][0, 0]
        mj_length[k] = d_e.ten_length[0]
    solver.check()
    # Slack at the start, free fall, then caught: the string at its 0.3 m limit.
    assert d0.ten_length[0] < 0.3 - 0.05
    caught = int(np.argmax(length > 0.3 - 1e-3))
    assert caught > 0 and out["ours"][0, ball, 2] - out["ours"][caught, ball, 2] > 0.02
    # The soft limit lets the string stretch past 0.3 m while it stops the ball, as MuJoCo's.
    over, mj_over = length.max() - 0.3, mj_length.max() - 0.3
    assert over > 5e-3 and abs(over - mj_over) < 1e-5, (over, mj_over)
    n = steps

    def err(a, b):
        return float(np.abs(a[..., :3] - b[..., :3]).max())

    e_mj, e_ours = err(out["mj"], out["ref"]), err(out["ours"], out["ref"])
    e_step = err(out["ours"], out["mj"])
    tol = 8.0 * max(err(out["mj32"], out["mj"]), n * F32)
    print(f"\nball_in_cup: mj-ref {e_mj:.3e} ours-ref {e_ours:.3e} ours-mj {e_step:.3e} tol {tol:.3e}")
    assert e_ours <= 3.0 * e_mj + tol, (e_mj, e_ours, e_step, tol)
    # Step by step: the same contact-free Euler step as MuJoCo's (the ball never touches the
    # cup or the floor here), so within the float32 tolerance too.
    assert e_step <= tol, (e_step, tol)


# --------------------------------------------------------------------------------------------
# (d) a tendon equality on a spatial tendon
# --------------------------------------------------------------------------------------------
# A double pendulum whose tip is tied to a world site by a rope: the tendon equality holds the
# rope's length at its qpos0 value (MuJoCo's default polycoef 0 1 0 0 0 and tendon_length0).
ROPE = """<mujoco><option timestep="0.002"/><worldbody>
  <site name="peg" pos="0.3 0 1.2"/>
  <body name="a" pos="0 0 1"><joint name="h1" axis="0 1 0"/>
    <geom type="capsule" fromto="0 0 0 0.5 0 0" size=".03" mass="1" contype="0" conaffinity="0"/>
    <body name="b" pos="0.5 0 0"><joint name="h2" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0.4 0 0" size=".03" mass="0.5" contype="0" conaffinity="0"/>
      <site name="tip" pos="0.4 0 0"/></body></body></worldbody>
  <tendon><spatial name="rope"><site site="peg"/><site site="tip"/></spatial></tendon>
  <equality><tendon name="keep" tendon1="rope"/></equality></mujoco>"""


def test_spatial_tendon_equality_follows_mujoco():
    """1 s from rest at qpos0 plus 0.5 rad/s on both hinges; gravity swings the arm while the
    equality row keeps the rope at its length. Converged solve (50 sweeps, as
    tests/test_equality.py's step-by-step check): qpos follows mj_step within 1e-4 rad (float32
    rounding ~1e-7 per step on O(1) rad over 500 steps, 5e-5 if it all added up; measured
    3.6e-6), and the rope length stays within 1e-5 m of MuJoCo's (measured 3.2e-7; MuJoCo keeps
    it within a few mm of length0: the soft row). Without the equality MuJoCo's arm changes the
    rope length by > 0.1 m (asserted), so the row is what holds it."""
    model, m = wpp.load_mjcf(ROPE, 1, "cpu", is_xml=True)
    solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED, iterations=50))
    state, control = model.state(), model.control()
    qd0 = np.array([0.5, 0.5])
    state.joint_qd.assign(qd0[None].astype(np.float32))
    d = mujoco.MjData(m)
    d.qvel[:] = qd0
    free_m = mujoco.MjModel.from_xml_string(
        ROPE.replace('<equality><tendon name="keep" tendon1="rope"/></equality>', ""))
    d_free = mujoco.MjData(free_m)
    d_free.qvel[:] = qd0
    err, length, mj_length, free_length = [], [], [], []
    for _ in range(500):
        solver.step(state, state, control, m.opt.timestep)
        mujoco.mj_step(m, d)
        mujoco.mj_step(free_m, d_free)
        # mj_step leaves ten_length at the step's start: recompute it at the new qpos.
        mujoco.mj_fwdPosition(m, d)
        mujoco.mj_fwdPosition(free_m, d_free)
        err.append(np.abs(joint_q_to_qpos(m, state.joint_q.numpy()[0]) - d.qpos).max())
        length.append(solver.tendons(state)[0][0, 0])
        mj_length.append(d.ten_length[0])
        free_length.append(d_free.ten_length[0])
    solver.check()
    length, mj_length, free_length = map(np.array, (length, mj_length, free_length))
    print(f"\nrope: max |qpos - MuJoCo| {max(err):.3e}, |L - L_mj| {np.abs(length - mj_length).max():.3e},"
          f" |L_mj - L0| {np.abs(mj_length - m.tendon_length0[0]).max():.3e}")
    assert np.ptp(free_length) > 0.1
    assert np.abs(mj_length - m.tendon_length0[0]).max() < 5e-3
    assert np.abs(length - mj_length).max() < 1e-5
    assert max(err) < 1e-4


def test_report_and_inspect_list_spatial_tendons():
    """The conformance report lists each spatial tendon as honoured with its path (sites, pulleys
    with their divisors, wrap geoms with their side sites) and the sites on a path as honoured;
    `warpphys inspect` names the spatial tendons."""
    from warpphys.cli import main
    from warpphys.report import Status

    model, _ = wpp.load_mjcf(CHAIN.format(integ="Euler"), 1, "cpu", is_xml=True)
    pulley = model.report.get("tendon 'pulley'", "tendon")
    assert pulley.status == Status.HONOURED
    expected = ("spatial: site 's1b' -> site 's2' -> pulley (divisor 2) -> site 's2' -> site 's3b' -> pulley"
                " (divisor 3) -> site 'anchor' -> site 's3'")
    assert pulley.detail.startswith(expected), pulley.detail
    side = model.report.get("tendon 'cylinder_side'", "tendon").detail
    assert "wrap over cylinder geom 'wrist' (side site site 'down')" in side, side
    assert model.report.get("site 'down'", "site").status == Status.HONOURED
    path = ball_in_cup_path()
    bic, _ = wpp.load_mjcf(path, 1, "cpu")
    string = bic.report.get("tendon 'string'", "tendon").detail
    assert string.startswith("spatial: site 'ball' -> site 'cup';"), string
    assert bic.report.get("site 'target'", "site").status == Status.IGNORED  # on no tendon's path
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        main(["inspect", path])
    assert "  spatial tendons: string (paths through sites" in out.getvalue()


# --------------------------------------------------------------------------------------------
# (e) refusals
# --------------------------------------------------------------------------------------------
def test_spatial_tendon_armature_refused_by_name():
    # (MuJoCo itself refuses armature on a tendon with geom wrapping; this one is sites only.)
    xml = CHAIN.format(integ="Euler").replace('<spatial name="sites" ',
                                              '<spatial name="sites" armature="0.1" ')
    with pytest.raises(wpp.SceneError) as err:
        wpp.load_mjcf(xml, 1, "cpu", is_xml=True)
    msg = str(err.value)
    assert "\n" not in msg and "spatial tendon 'sites': armature 0.1" in msg, msg
