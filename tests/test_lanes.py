"""SIMD world lanes (kernels/lanes.py, kernels/reduced_lanes.py): the reduced solver steps L
worlds per CPU thread in vector lanes with the same physics functions as its one-world-per-
thread kernel. A layout change, not new physics: these tests check that the lane kernel gives
each world exactly what the scalar kernel gives it (bitwise), that a world's result does
not depend on its lane, its group or the world count (bitwise), and that what lanes cannot run
yet is refused or falls back in the open.
"""

import numpy as np
import pytest

import warpphys as wpp
from warpphys.errors import SceneError, SimulationError
from warpphys.kernels.lanes import LANES
from warpphys.solver import Solver, SolverConfig
from warpphys.types import SolverType

# Every lane feature in one contact-free model: hinge chain, slide, ball and free joints, limits
# (one starting past its bound), friction loss, damping, armature, a joint spring, position and
# motor actuators (one force-clamped), gravity.
LANE_XML = """
<mujoco model="lane_features">
  <option timestep="0.005"/>
  <default><geom contype="0" conaffinity="0" density="800"/></default>
  <worldbody>
    <body name="a" pos="0 0 1">
      <joint name="j0" type="hinge" axis="0 1 0" damping="0.05" armature="0.01" range="-1 1" limited="true"
             frictionloss="0.02"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03"/>
      <body name="b" pos="0.3 0 0">
        <joint name="j1" type="hinge" axis="0 0 1" stiffness="3" springref="0.2" range="-0.3 0.3" limited="true"/>
        <geom type="capsule" fromto="0 0 0 0.25 0 0" size="0.025"/>
        <body name="c" pos="0.25 0 0">
          <joint name="s2" type="slide" axis="1 0 0" range="-0.05 0.1" limited="true" damping="1"/>
          <geom type="box" size="0.04 0.03 0.02"/>
          <body name="d" pos="0.05 0 0">
            <joint name="ball" type="ball" damping="0.01"/>
            <geom type="box" pos="0 0 -0.1" size="0.06 0.05 0.1"/>
          </body>
        </body>
      </body>
    </body>
    <body name="free" pos="1 0 2">
      <freejoint/>
      <geom type="box" size="0.1 0.05 0.03"/>
    </body>
  </worldbody>
  <actuator>
    <position name="p0" joint="j0" kp="20" kv="0.5"/>
    <motor name="m1" joint="j1" gear="2" ctrlrange="-1 1" forcerange="-0.5 0.5" ctrllimited="true" forcelimited="true"/>
    <motor name="m2" joint="s2" gear="1"/>
  </actuator>
</mujoco>
"""

STEPS = 200


def prepared(worlds, lanes, seed=0):
    model, mjm = wpp.load_mjcf(LANE_XML, world_count=worlds, is_xml=True)
    solver = Solver(model, SolverConfig(solver=SolverType.REDUCED, lanes=lanes))
    state, control = model.state(), model.control()
    rng = np.random.default_rng(seed)
    q = state.joint_q.numpy() + 0.05 * rng.standard_normal(state.joint_q.shape).astype(np.float32)
    for j in range(mjm.njnt):
        a = mjm.jnt_qposadr[j] + (3 if mjm.jnt_type[j] == 0 else 0)
        if mjm.jnt_type[j] in (0, 1):
            q[:, a:a + 4] /= np.linalg.norm(q[:, a:a + 4], axis=1, keepdims=True)
    state.joint_q.assign(q)
    state.joint_qd.assign((0.5 * rng.standard_normal(state.joint_qd.shape)).astype(np.float32))
    control.ctrl.assign(rng.uniform(-1.5, 1.5, control.ctrl.shape).astype(np.float32))
    return model, mjm, solver, state, control


def run(worlds, lanes, steps=STEPS, seed=0):
    model, mjm, solver, state, control = prepared(worlds, lanes, seed)
    solver.compile()  # in lanes: wait for the lane kernel, so every step runs in lanes
    solver.step(state, state, control, mjm.opt.timestep, steps=steps)
    solver.check()
    return solver, state.joint_q.numpy(), state.joint_qd.numpy(), state.body_q.numpy()


@pytest.fixture(scope="module")
def lane_and_scalar():
    """The same 37 worlds (two full lane groups of 16 and a padded one), lanes and scalar."""
    return run(37, None), run(37, 1)


def test_lane_kernel_is_used(lane_and_scalar):
    (lane_solver, *_), (scalar_solver, *_) = lane_and_scalar
    assert lane_solver.lanes == LANES and LANES in (8, 16) and lane_solver.lanes_active
    assert scalar_solver.lanes == 1
    assert lane_solver.lane_blockers == []


def test_lanes_equal_scalar_bitwise(lane_and_scalar):
    """The lane kernel runs the scalar kernel's functions on lane groups, and every lane-wise
    operation (kernels/lanes.py) performs the scalar operation's arithmetic in the same order
    (Warp's quaternion product and rotation; the inertia about the origin written out in both,
    since Warp's mat33 product fuses multiply-adds). So each world gets exactly what the scalar
    kernel gives it: joint_q, joint_qd and body_q bitwise equal after 200 steps of 5 ms with
    limits hit, a clamped actuator, friction loss, ball and free joints."""
    (_, ql, qdl, bl), (_, qs, qds, bs) = lane_and_scalar
    assert np.isfinite(ql).all()
    assert np.array_equal(ql, qs), np.abs(ql - qs).max()
    assert np.array_equal(qdl, qds), np.abs(qdl - qds).max()
    assert np.array_equal(bl, bs), np.abs(bl - bs).max()


def test_motion_is_not_trivial(lane_and_scalar):
    """The comparison above is between moving, distinct worlds: the start moved by > 0.05 and
    worlds differ from each other."""
    model, mjm, solver, state, control = prepared(37, None)
    q0 = state.joint_q.numpy()
    (_, ql, _, _), _ = lane_and_scalar
    assert np.abs(ql - q0).max() > 0.05
    assert np.abs(ql[1] - ql[0]).max() > 1e-3


@pytest.mark.parametrize("worlds", [1, 15, 17, 64])
def test_world_result_independent_of_lane_and_count(worlds):
    """World k of a W-world lane run equals the same start run alone (W = 1: a padded group of
    one real world) bitwise: lane position, group and padding never reach a world's result.
    Worlds of run W hold the starts of run 37 (seed 0) cycled; compare the first world, the
    last, and for W > 16 the first world of the last (padded) group."""
    _, q37, qd37, b37 = run(37, None)
    model, mjm, solver, state, control = prepared(37, None)
    q0, qd0, c0 = state.joint_q.numpy(), state.joint_qd.numpy(), control.ctrl.numpy()
    idx = np.arange(worlds) % 37
    model, mjm = wpp.load_mjcf(LANE_XML, world_count=worlds, is_xml=True)
    solver = Solver(model, SolverConfig(solver=SolverType.REDUCED))
    solver.compile()
    state, control = model.state(), model.control()
    state.joint_q.assign(q0[idx])
    state.joint_qd.assign(qd0[idx])
    control.ctrl.assign(c0[idx])
    solver.step(state, state, control, mjm.opt.timestep, steps=STEPS)
    q, qd, b = state.joint_q.numpy(), state.joint_qd.numpy(), state.body_q.numpy()
    check = {0, worlds - 1} | ({(worlds - 1) // LANES * LANES} if worlds > LANES else set())
    for w in check:
        assert np.array_equal(q[w], q37[idx[w]]), (worlds, w)
        assert np.array_equal(qd[w], qd37[idx[w]]), (worlds, w)
        assert np.array_equal(b[w], b37[idx[w]]), (worlds, w)


def test_per_world_parameters_changed_between_calls():
    """Per-world parameters written after the solver was built (joint damping of world 3,
    gravity of world 5) reach the lane kernel (it packs them every call) as they reach the
    scalar one: lanes and scalar agree bitwise, and world 3 and 5 differ from world 0 while
    having the same start."""
    out = {}
    for lanes in (None, 1):
        model, mjm = wpp.load_mjcf(LANE_XML, world_count=8, is_xml=True)
        solver = Solver(model, SolverConfig(solver=SolverType.REDUCED, lanes=lanes))
        state, control = model.state(), model.control()
        solver.step(state, state, control, mjm.opt.timestep, steps=1)
        damping = model.tree.arrays.dof_damping.numpy()
        damping[3, :] = 5.0
        model.tree.arrays.dof_damping.assign(damping)
        gravity = model.arrays.gravity.numpy()
        gravity[5] = (0.0, 3.0, -9.81)
        model.arrays.gravity.assign(gravity)
        solver.step(state, state, control, mjm.opt.timestep, steps=100)
        out[lanes] = state.joint_q.numpy()
    ql, qs = out[None], out[1]
    assert np.array_equal(ql, qs)
    assert np.abs(ql[3] - ql[0]).max() > 1e-2 and np.abs(ql[5] - ql[0]).max() > 1e-2
    assert np.array_equal(ql[1], ql[0])


def test_nonfinite_world_flagged_alone():
    """A NaN in world 6's state is flagged for world 6 only; the 15 other worlds of its lane
    group step exactly as without it."""
    base = run(16, None, steps=20)
    model, mjm, solver, state, control = prepared(16, None)
    q = state.joint_q.numpy()
    q[6, 0] = np.nan
    state.joint_q.assign(q)
    solver.step(state, state, control, mjm.opt.timestep, steps=20)
    assert list(solver.nonfinite_worlds()) == [6]
    qn = state.joint_q.numpy()
    others = [w for w in range(16) if w != 6]
    assert np.array_equal(qn[others], base[1][others])


def test_lane_requests_refused_clearly():
    """lanes=L on a model lanes cannot run names why (here gravity compensation); an
    unsupported width names what is."""
    xml = CONTACT_XML.replace('<body name="arm" pos="0.1 0 0">', '<body name="arm" pos="0.1 0 0" gravcomp="1">')
    model, _ = wpp.load_mjcf(xml, world_count=2, is_xml=True)
    with pytest.raises(SceneError, match="gravity compensation"):
        Solver(model, SolverConfig(solver=SolverType.REDUCED, lanes=LANES))
    auto = Solver(model, SolverConfig(solver=SolverType.REDUCED))
    assert auto.lanes == 1 and any("gravcomp" in b for b in auto.lane_blockers)
    with pytest.raises(ValueError, match="supported are None"):
        Solver(model, SolverConfig(solver=SolverType.REDUCED, lanes=3))


# Plane contacts in lanes: a hinged capsule arm and a box on a slide fall onto the floor (sphere,
# capsule and box slots; the geoms collide with the floor only).
CONTACT_XML = """
<mujoco model="lane_contacts">
  <option timestep="0.005"/>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1" contype="0" conaffinity="1" friction="0.8"/>
    <body name="base" pos="0 0 0.5">
      <joint name="lift" type="slide" axis="0 0 1" damping="0.5"/>
      <joint name="yaw" type="hinge" axis="0 0 1"/>
      <geom name="block" type="box" size="0.1 0.08 0.05" contype="1" conaffinity="0"/>
      <body name="arm" pos="0.1 0 0">
        <joint name="shoulder" type="hinge" axis="0 1 0" range="-1.5 1.5" limited="true"/>
        <geom name="arm" type="capsule" fromto="0 0 0 0.4 0 0" size="0.04" contype="1" conaffinity="0"/>
        <body name="tip" pos="0.4 0 0">
          <joint name="elbow" type="hinge" axis="0 1 0" damping="0.05"/>
          <geom name="tip" type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" contype="1" conaffinity="0"/>
          <geom name="ball" type="sphere" pos="0.3 0 0" size="0.05" contype="1" conaffinity="0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator><motor joint="shoulder" gear="5" ctrlrange="-1 1" ctrllimited="true"/></actuator>
</mujoco>
"""


def contact_run(worlds, lanes, steps, hold=False):
    model, mjm = wpp.load_mjcf(CONTACT_XML, world_count=worlds, is_xml=True)
    solver = Solver(model, SolverConfig(solver=SolverType.REDUCED, lanes=lanes))
    state, control = model.state(), model.control()
    rng = np.random.default_rng(4)
    q = state.joint_q.numpy() + 0.3 * rng.standard_normal(state.joint_q.shape).astype(np.float32)
    state.joint_q.assign(q)
    control.ctrl.assign(rng.uniform(-1, 1, control.ctrl.shape).astype(np.float32))
    if hold:
        solver._start_lane_build = lambda: None
        solver.step(state, state, control, mjm.opt.timestep, steps=steps // 2)
        assert not solver.lanes_active
        del solver._start_lane_build
        solver.compile()
        solver.step(state, state, control, mjm.opt.timestep, steps=steps - steps // 2)
    else:
        solver.compile()
        solver.step(state, state, control, mjm.opt.timestep, steps=steps)
    solver.check()
    return solver, state


def test_plane_contacts_in_lanes_bitwise():
    """Contacts of a plane on the world with spheres, capsules and boxes step in lanes (fixed
    slots per feature, masked where a world's feature is beyond the margin) with the scalar
    path's geometry and rows: 37 worlds, 300 steps of falling, landing and sliding are bitwise
    the scalar kernel's, contact buffers included (Solver.contacts of world 5); a run that
    switches from the scalar kernel to lanes at step 150 (contact impulses carried over) too."""
    lane_solver, lane_state = contact_run(37, None, 300)
    scalar_solver, scalar_state = contact_run(37, 1, 300)
    assert lane_solver.lanes_active and lane_solver.slot_count == 8 + 2 + 2 + 1  # box, 2 capsules, sphere
    for name in ("joint_q", "joint_qd", "body_q"):
        a, b = getattr(lane_state, name).numpy(), getattr(scalar_state, name).numpy()
        assert np.array_equal(a, b), (name, np.abs(a - b).max())
    counts = scalar_solver.scratch.contact_count.numpy()
    assert counts.max() >= 3  # worlds resting on several features
    assert np.array_equal(lane_solver.scratch.contact_count.numpy(), counts)
    cl, cs = lane_solver.contacts(5), scalar_solver.contacts(5)
    for key in ("pair", "feature", "point", "normal", "depth", "force"):
        assert np.array_equal(cl[key], cs[key]), key
    assert np.array_equal(lane_solver.contact_forces(), scalar_solver.contact_forces())
    _, switched = contact_run(37, None, 300, hold=True)
    assert np.array_equal(switched.joint_q.numpy(), scalar_state.joint_q.numpy())
    assert np.array_equal(switched.joint_qd.numpy(), scalar_state.joint_qd.numpy())


def test_scalar_first_steps_then_lanes_bitwise():
    """Time to the first step: the solver steps with the scalar kernel while the lane kernel
    builds in the background, and switches between two calls (ReducedSolver.compile waits for
    it). A run that switches after 100 of 200 steps equals the all-scalar run bitwise (the
    warm-start impulses live in Scratch.lam across the switch)."""
    model, mjm, solver, state, control = prepared(37, None)
    solver._start_lane_build = lambda: None  # hold the build: the first 100 steps run scalar
    solver.step(state, state, control, mjm.opt.timestep, steps=100)
    assert not solver.lanes_active
    del solver._start_lane_build
    solver.compile()
    assert solver.lanes_active
    solver.step(state, state, control, mjm.opt.timestep, steps=100)
    _, q_scalar, qd_scalar, _ = run(37, 1, steps=200)
    assert np.array_equal(state.joint_q.numpy(), q_scalar)
    assert np.array_equal(state.joint_qd.numpy(), qd_scalar)


@pytest.mark.parametrize("env_id", ["InvertedDoublePendulum-v5", "Ant-v5", "Hopper-v5", "Humanoid-v5", "Swimmer-v5"])
def test_batched_environments_in_lanes_bitwise(env_id):
    """The batched Gymnasium tasks in lanes (16 worlds, the default) give bitwise the
    observations, rewards and terminations of one world per thread over 60 steps with random
    actions and autoresets: the lane solver leaves in Scratch / TreeScratch what the task kernels
    read (constraint impulses and Jacobians: InvertedDoublePendulum's qfrc_constraint; contact
    rows and COMs: the ant's cfrc_ext), and a reset world's contact impulses start from zero;
    Humanoid-v5 with its fixed tendons (its cinert / cvel / qfrc_actuator / cfrc_ext
    observation) and Swimmer-v5 with its fluid forces."""
    pytest.importorskip("gymnasium")
    from warpphys import envs

    out = {}
    for lanes in (None, 1):
        env = envs.make_vec(env_id, 16, seed=3, solver_config=SolverConfig(solver=SolverType.REDUCED, lanes=lanes))
        env.solver.compile()
        assert env.solver.lanes_active == (lanes is None)
        rng = np.random.default_rng(0)
        obs, _ = env.reset(seed=3)
        rows = [np.array(obs)]
        resets = 0
        for _ in range(60):
            a = rng.uniform(-1, 1, (16, env.single_action_space.shape[0])).astype(np.float32)
            obs, rew, term, trunc, _ = env.step(a)
            resets += int(np.asarray(term).sum())
            rows += [np.array(obs), np.array(rew), np.array(term)]
        out[lanes] = (rows, resets)
    for a, b in zip(out[None][0], out[1][0]):
        assert np.array_equal(a, b)
    if env_id not in ("Ant-v5", "Humanoid-v5", "Swimmer-v5"):  # Swimmer-v5 never terminates
        assert out[1][1] > 0  # some worlds terminated and were reset within the run


# ---------------------------------------------------------------- maximal solvers (kernels/step_lanes.py)
# PGS and Jacobi on free bodies with contacts: the contact rows and solve in lanes over fixed contact
# slots, the broad phase and the plane and box-box pairs' narrow phase in lanes, the other pairs'
# scalar routine for each world. Each
# world starts from its own perturbed drop (its own index's random offsets and velocities) with its
# own pair friction, so the worlds of a lane group hold different contacts and coefficients and the
# masking of absent slots is exercised.

def maximal_run(scene, worlds, lanes, steps, solver=SolverType.PGS, first=0, hold_until=None, relax=0,
                capacity=None, check=True, poison=None, pairs=None):
    """Worlds first .. first + worlds - 1 of the perturbed drop of ``scene`` (a scenes/ file, or
    an absolute path), stepped ``steps``: (solver, state). ``hold_until``: step that many with the
    scalar kernel, then in lanes; ``relax``: SolverConfig.relax_iterations; ``capacity``:
    SolverConfig.contact_capacity; ``pairs``: SolverConfig.pair_capacity; ``check``:
    Solver.check() at the end; ``poison``: a world whose first body starts with a NaN velocity."""
    from .conftest import scene_path

    model, _ = wpp.load_mjcf(scene_path(scene), worlds, "cpu")
    s = Solver(model, SolverConfig(solver=solver, lanes=lanes, relax_iterations=relax, contact_capacity=capacity,
                                   pair_capacity=pairs))
    state, control = model.state(), model.control()
    q, qd = state.body_q.numpy(), state.body_qd.numpy()
    mu = model.arrays.pair_mu.numpy()  # (W, P): per-world friction (Model.set_pair_friction)
    for w in range(worlds):
        rng = np.random.default_rng(1000 + first + w)
        B = q.shape[1]
        q[w, :, :2] += rng.uniform(-0.03, 0.03, (B, 2)).astype(np.float32)
        qd[w] = rng.uniform(-0.4, 0.4, (B, 6)).astype(np.float32)
        mu[w] = rng.uniform(0.3, 1.0, mu.shape[1]).astype(np.float32)
    if poison is not None:
        qd[poison, 0, 0] = np.nan
    state.body_q.assign(q)
    state.body_qd.assign(qd)
    model.arrays.pair_mu.assign(mu)
    dt = model.timestep
    if hold_until is not None:
        s._start_lane_build = lambda: None
        s.step(state, state, control, dt, steps=hold_until)
        assert not s.lanes_active
        del s._start_lane_build
        steps -= hold_until
    s.compile()  # in lanes: wait for the lane kernel, so the remaining steps run in lanes
    s.step(state, state, control, dt, steps=steps)
    if check:
        s.check()
    return s, state


def assert_same_run(a, sa, b, sb, worlds=None):
    for name in ("body_q", "body_qd"):
        x, y = getattr(sa, name).numpy(), getattr(sb, name).numpy()
        if worlds is not None:
            x, y = x[worlds[0]], y[worlds[1]]
        assert x.tobytes() == y.tobytes(), (name, np.abs(x - y).max())


@pytest.mark.parametrize("scene,worlds,steps", [("box_pile.xml", 20, 400), ("box_stack10.xml", 15, 300),
                                                ("mixed_pile.xml", 17, 400)])
def test_maximal_pgs_lanes_equal_scalar_bitwise(scene, worlds, steps):
    """PGS in lanes gives every world bitwise the poses, velocities, contacts and contact forces
    of one world per thread (box-box SAT and clipping, plane-box corners, the mixed pile's
    sphere, capsule, cylinder and hull routines through convex.py), with the worlds' contacts
    differing within a lane group (asserted: several distinct contact sets) and a padded last
    group (20, 15 and 17 are not multiples of 16)."""
    lane, ls = maximal_run(scene, worlds, LANES, steps)
    scalar, ss = maximal_run(scene, worlds, 1, steps)
    assert lane.lanes == LANES and lane.lanes_active and scalar.lanes == 1
    assert_same_run(lane, ls, scalar, ss)
    counts = scalar.scratch.contact_count.numpy()
    assert counts.min() >= 4  # every world rests on its contacts
    keys = {tuple(scalar.scratch.contact_key.numpy()[w, :min(c, scalar.contact_capacity)]) for w, c in
            enumerate(counts)}
    assert len(keys) >= 2, "the worlds' contact sets should differ"
    assert np.array_equal(lane.scratch.contact_count.numpy(), counts)
    for w in (0, worlds - 1):
        cl, cs = lane.contacts(w), scalar.contacts(w)
        for key in ("pair", "feature", "point", "normal", "depth", "force", "friction"):
            assert np.array_equal(cl[key], cs[key]), (w, key)
    assert np.array_equal(lane.contact_forces(), scalar.contact_forces())


# A static box turned 45 degrees about x (its top an edge along x) and a free box, no gravity:
# the free box's pose per world (test_maximal_box_box_face_and_edge_in_one_group_bitwise). The
# floor, far below, gives the scene the box pile's pair types, so the test reuses its lane kernel
# (built once per run: about 2 minutes from an empty cache).
BOX_EDGE_XML = """
<mujoco model="box_edge">
  <option timestep="0.002" gravity="0 0 0"/>
  <worldbody>
    <geom name="floor" type="plane" pos="0 0 -5" size="5 5 0.1"/>
    <geom name="base" type="box" size="0.1 0.1 0.1" euler="45 0 0"/>
    <body name="top" pos="0 0 1"><freejoint/><geom type="box" size="0.1 0.1 0.1" density="500"/></body>
  </worldbody>
</mujoco>
"""


def test_maximal_box_box_face_and_edge_in_one_group_bitwise():
    """The box-box routine in lanes (step_lanes.box_box_lanes) keeps each lane's own separating
    axis: in one group of 16 worlds the even worlds press the free box face on against the static
    box's tilted face, the odd worlds cross it edge on edge (the free box turned 45 degrees about
    y over the static box's top edge), both 2 mm deep and moving apart at 0.05 m/s; lanes and one
    world per thread agree bitwise over 30 steps (poses, velocities, contacts, forces), and both
    kinds happen (from the first step's contacts: an edge world holds the pair's feature 4 alone,
    a face world a manifold of features 0..3)."""
    s22 = np.sin(np.pi / 8)
    c22 = np.cos(np.pi / 8)
    n = np.array([0.0, -np.sin(np.pi / 4), np.cos(np.pi / 4)])  # the static box's tilted face normal
    runs = []
    for lanes in (LANES, 1):
        model, _ = wpp.load_mjcf(BOX_EDGE_XML, 16, "cpu")
        s = Solver(model, SolverConfig(solver=SolverType.PGS, lanes=lanes))
        state, control = model.state(), model.control()
        q, qd = state.body_q.numpy(), state.body_qd.numpy()
        for w in range(16):
            if w % 2 == 0:  # face on face: the free box turned as the static one, along its face normal
                q[w, 0, :3] = (0.198 + 0.0001 * w) * n
                q[w, 0, 3:] = (s22, 0.0, 0.0, c22)
                qd[w, 0, :3] = 0.05 * n
            else:  # its bottom edge (along y) across the static box's top edge (along x)
                q[w, 0, :3] = (0.0005 * w, 0.0, 2 * np.sqrt(2) * 0.1 - 0.002)
                q[w, 0, 3:] = (0.0, s22, 0.0, c22)
                qd[w, 0, :3] = (0.0, 0.0, 0.05)
        state.body_q.assign(q)
        state.body_qd.assign(qd)
        s.compile()
        s.step(state, state, control, model.timestep, steps=1)
        first = [s.contacts(w)["feature"].copy() for w in range(16)]
        s.step(state, state, control, model.timestep, steps=29)
        s.check()
        runs.append((s, state, first))
    (lane, ls, lane_first), (scalar, ss, scalar_first) = runs
    assert lane.lanes_active and scalar.lanes == 1
    for w in range(16):
        assert np.array_equal(lane_first[w], scalar_first[w]), w
        if w % 2:
            assert list(scalar_first[w]) == [4], (w, scalar_first[w])
        else:
            assert len(scalar_first[w]) >= 3 and max(scalar_first[w]) <= 4 and min(scalar_first[w]) == 0, \
                (w, scalar_first[w])
    assert_same_run(lane, ls, scalar, ss)
    for w in (0, 1, 15):
        cl, cs = lane.contacts(w), scalar.contacts(w)
        for key in ("pair", "feature", "point", "normal", "depth", "force", "friction"):
            assert np.array_equal(cl[key], cs[key]), (w, key)


@pytest.mark.slow  # its own lane kernel (the Jacobi sweep): about 2 minutes to build on a cold cache
def test_maximal_jacobi_lanes_equal_scalar_bitwise():
    """The Jacobi sweep in lanes (per-lane weights 1 / max(load_a, load_b), accumulated in slot
    order) is bitwise one world per thread's on the box pile, 20 worlds, 300 steps."""
    lane, ls = maximal_run("box_pile.xml", 20, LANES, 300, SolverType.JACOBI)
    scalar, ss = maximal_run("box_pile.xml", 20, 1, 300, SolverType.JACOBI)
    assert lane.lanes_active
    assert_same_run(lane, ls, scalar, ss)
    assert scalar.scratch.contact_count.numpy().min() >= 4


def test_maximal_relax_sweeps_in_lanes_bitwise():
    """SolverConfig.relax_iterations (rigid sweeps after the position update, unpacked again) in
    lanes equal one world per thread, bitwise (box pile, 20 worlds, 300 steps, 2 relax sweeps)."""
    lane, ls = maximal_run("box_pile.xml", 20, LANES, 300, relax=2)
    scalar, ss = maximal_run("box_pile.xml", 20, 1, 300, relax=2)
    plain, ps = maximal_run("box_pile.xml", 20, 1, 300)
    assert lane.lanes_active
    assert_same_run(lane, ls, scalar, ss)
    assert not np.array_equal(ss.body_qd.numpy(), ps.body_qd.numpy())  # the relax sweeps did act


@pytest.mark.parametrize("worlds", [1, 15, 17, 64, 1000])
def test_maximal_world_result_independent_of_lane_and_count(worlds):
    """World k of W in lanes (W = 1: one group of 15 padding lanes; 15, 17, 64, 1000) equals the
    same start run alone with one world per thread, bitwise (box pile, PGS, 200 steps): its lane,
    its group, the padding and the other worlds' contacts do not leak into it."""
    lane, ls = maximal_run("box_pile.xml", worlds, LANES, 200)
    assert lane.lanes_active
    for k in sorted({0, worlds // 2, worlds - 1}):
        alone, sa = maximal_run("box_pile.xml", 1, 1, 200, first=k)
        assert_same_run(lane, ls, alone, sa, worlds=(k, 0))


def test_maximal_contact_overflow_in_lanes_bitwise():
    """A contact buffer too small for the pile (6 contacts per world; a settled world of the box
    pile holds 20 and more) drops the same contacts in lanes as one world per thread: the plane
    pairs' lane append and the scalar routines count the demand and flag the overflow alike, so
    the trajectories are bitwise the same, the demand is, and both solvers refuse in check()."""
    lane, ls = maximal_run("box_pile.xml", 20, LANES, 200, capacity=6, check=False)
    scalar, ss = maximal_run("box_pile.xml", 20, 1, 200, capacity=6, check=False)
    assert lane.lanes_active
    assert_same_run(lane, ls, scalar, ss)
    demand = scalar.scratch.contact_demand.numpy()
    assert demand.min() > 6
    assert np.array_equal(lane.scratch.contact_demand.numpy(), demand)
    for s in (lane, scalar):
        with pytest.raises(SimulationError, match="contacts"):
            s.check()


def test_maximal_pair_overflow_in_lanes_bitwise():
    """A broad-phase list too small for the pile (4 pairs per world; after 200 steps of the drop
    the worlds ask for 5 to 13, the plane pairs first) keeps the same pairs in lanes as one world per thread: the lane broad
    phase pushes each pair to its lanes' lists in the scalar order and flags the overflow alike,
    and the lane narrow phase sees only the stored plane pairs, so the trajectories, the pair
    demand and the lists are bitwise the same, and both solvers refuse in check()."""
    lane, ls = maximal_run("box_pile.xml", 20, LANES, 200, pairs=4, check=False)
    scalar, ss = maximal_run("box_pile.xml", 20, 1, 200, pairs=4, check=False)
    assert lane.lanes_active
    assert_same_run(lane, ls, scalar, ss)
    demand = scalar.scratch.pair_demand.numpy()
    assert demand.min() > 4
    assert np.array_equal(lane.scratch.pair_demand.numpy(), demand)
    for w in (0, 19):
        assert np.array_equal(lane.broad_pairs(w), scalar.broad_pairs(w))
    for s in (lane, scalar):
        with pytest.raises(SimulationError, match="broad-phase pairs"):
            s.check()


TWO_PLANES = """<mujoco model="two_planes">
  <option timestep="0.002"/>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <geom name="wall" type="plane" pos="0.25 0 0" zaxis="-1 0 0.3" size="5 5 0.1"/>
    <body pos="0.1 0 0.3"><freejoint/><geom type="box" size="0.1 0.08 0.06"/></body>
    <body pos="0.05 0.1 0.6"><freejoint/><geom type="sphere" size="0.08"/></body>
    <body pos="0.1 -0.1 0.9" euler="0 60 0"><freejoint/><geom type="capsule" size="0.05 0.1"/></body>
    <body pos="-0.1 0 1.2" euler="30 0 0"><freejoint/><geom type="box" size="0.06 0.06 0.06"/></body>
  </worldbody>
</mujoco>
"""


@pytest.mark.slow  # its own lane kernel (its pair types): about 2 minutes to build on a cold cache
def test_maximal_two_planes_in_lanes_bitwise(tmp_path):
    """A floor and a tilted wall (each plane's frame in lanes once for its run of plane pairs,
    broad_planes_lanes): boxes, a sphere and a capsule against both, PGS in lanes bitwise one
    world per thread's (17 worlds: a padded group), with plane pairs of both planes near."""
    path = tmp_path / "two_planes.xml"
    path.write_text(TWO_PLANES)
    lane, ls = maximal_run(str(path), 17, LANES, 300)
    scalar, ss = maximal_run(str(path), 17, 1, 300)
    assert lane.lanes_active
    assert_same_run(lane, ls, scalar, ss)
    near = {tuple(p) for w in range(17) for p in scalar.broad_pairs(w)}
    assert {0, 1} <= {a for a, _ in near}  # pairs of both planes were candidates
    for w in (0, 16):
        assert np.array_equal(lane.broad_pairs(w), scalar.broad_pairs(w))


def test_maximal_nonfinite_world_flagged_alone():
    """A NaN velocity in world 6 of 17 (box pile, PGS, 20 steps) is flagged by the lanes' body
    stages (integrate.state_nonfinite in lanes) for world 6 only, as one world per thread flags
    it; the 16 other worlds, of its lane group and of the padded second group, step bitwise as
    without it, and the padding lanes raise no flag."""
    base, sb = maximal_run("box_pile.xml", 17, LANES, 20)
    lane, ls = maximal_run("box_pile.xml", 17, LANES, 20, check=False, poison=6)
    scalar, ss = maximal_run("box_pile.xml", 17, 1, 20, check=False, poison=6)
    assert lane.lanes_active
    assert list(lane.nonfinite_worlds()) == [6] and list(scalar.nonfinite_worlds()) == [6]
    assert list(base.nonfinite_worlds()) == []
    others = [w for w in range(17) if w != 6]
    for name in ("body_q", "body_qd"):
        x, y = getattr(ls, name).numpy(), getattr(sb, name).numpy()
        assert x[others].tobytes() == y[others].tobytes(), name
    assert np.isnan(ls.body_qd.numpy()[6]).any()


def test_maximal_scalar_first_steps_then_lanes_bitwise():
    """The maximal solver steps with the scalar kernel while the lane kernel builds; the switch
    moves the last contacts' impulses into the slots (step_lanes.slots_from_previous: the lane
    kernel's warm start reads them there) and write_contact then leaves the rows to the lane
    kernel: 150 scalar steps then 250 in lanes equal 400 scalar steps bitwise (box pile, 20
    worlds)."""
    switched, s1 = maximal_run("box_pile.xml", 20, LANES, 400, hold_until=150)
    scalar, s2 = maximal_run("box_pile.xml", 20, 1, 400)
    assert switched.lanes_active
    assert_same_run(switched, s1, scalar, s2)


def test_maximal_reset_in_lanes_bitwise():
    """Solver.reset(worlds) forgets those worlds' warm-start impulses in lanes as one world per
    thread does (the lane kernel keeps them in its slots and drops a world's when its
    Scratch.prev_count is 0): box pile, 20 worlds, 200 steps, then worlds 3 and 17 reset (their
    state kept) and 150 more steps, bitwise the scalar run's; and the reset changed those worlds'
    motion (against the same run without it), so a lane kernel that ignored it would fail."""
    finals = []
    for lanes, reset in ((LANES, True), (1, True), (1, False)):
        s, state = maximal_run("box_pile.xml", 20, lanes, 200)
        if reset:
            s.reset([3, 17])
        s.step(state, state, s.model.control(), s.model.timestep, steps=150)
        finals.append((s, state))
    (lane, ls), (scalar, ss), (kept, ks) = finals
    assert lane.lanes_active
    assert_same_run(lane, ls, scalar, ss)
    qd, qd_kept = ss.body_qd.numpy(), ks.body_qd.numpy()
    assert not np.array_equal(qd[[3, 17]], qd_kept[[3, 17]])
    assert np.array_equal(np.delete(qd, [3, 17], 0), np.delete(qd_kept, [3, 17], 0))


def test_maximal_lane_requests_refused_clearly():
    """What the maximal lanes cannot run is refused in one line naming why (colored-gs's per-world
    color order; joint constraints of chain5) or, with lanes=None, runs one world per thread and
    says why in lane_blockers; the memory plan counts the lane arrays."""
    from warpphys.memory import solver_plan

    from .conftest import scene_path

    pile, _ = wpp.load_mjcf(scene_path("box_pile.xml"), 2 * LANES, "cpu")
    with pytest.raises(SceneError, match="colored Gauss-Seidel"):
        Solver(pile, SolverConfig(solver=SolverType.COLORED_GS, lanes=LANES))
    auto = Solver(pile, SolverConfig(solver=SolverType.COLORED_GS))
    assert auto.lanes == 1 and any("color order" in b for b in auto.lane_blockers)
    chain, _ = wpp.load_mjcf(scene_path("chain5.xml"), 16, "cpu")
    with pytest.raises(SceneError, match="joint constraints"):
        Solver(chain, SolverConfig(solver=SolverType.PGS, lanes=LANES))
    # auto: lanes from one full group (16 worlds), one world per thread below.
    pgs = Solver(pile, SolverConfig(solver=SolverType.PGS))
    assert pgs.lanes == LANES and pgs.lane_blockers == [] and pgs.slot_count == 8 * 8 + 28 * 5
    few, _ = wpp.load_mjcf(scene_path("box_pile.xml"), LANES - 1, "cpu")
    assert Solver(few, SolverConfig(solver=SolverType.PGS)).lanes == 1
    plan = solver_plan(pile, pgs.config)
    slot_bytes = sum(b for n, _, b in plan.entries if n.startswith("slot_lanes."))
    # 204 slots x 3 rows x (8 lane3 fields + inv_k, lambda) = 612 x 104 B, per slot the normal
    # row's imp_scale, target, floor_k (each with one all-zero column, the friction rows') and
    # mu: 204 x 16 + 3 x 4 B, each slot's staged contact (point, normal: lane3, separation:
    # lane) 204 x 28 B, the 8 bodies' step data (v, w, COM: lane3, inverse inertia:
    # lane33, inverse mass: lane; the body stages' pose: lanex, body-frame COM, force, torque,
    # body-frame angular velocity, gyroscopic residual: lane3, body-frame inverse inertia,
    # inertia and gyroscopic Jacobian inverse: lane33) 8 x (76 + 28 + 5 x 12 + 3 x 36) B and
    # gravity (lane3) 12 B, the broad phase's 9 shapes (reach, margin: lane; AABB: 2 lane3) 9 x 32 B and
    # its near tests of the 36 pairs (lane) 36 x 4 B,
    # plus the lists (world slots, slot contacts, two counts) and the bits (held per slot this
    # step and last, plane candidates of the 36 pairs) over L lanes.
    rows_and_data = 612 * 104 + 204 * 16 + 3 * 4 + 204 * 28 + 8 * (76 + 28 + 5 * 12 + 3 * 36) + 12 + 9 * 32 + 36 * 4
    assert rows_and_data <= slot_bytes <= rows_and_data + 4 * (204 + 204 + 1 + 1) + (2 * 204 + 36) * 4 / LANES + 1


# ---------------------------------------------------------------- fixed tendons, fluid forces, activations
# Small authored models for each feature the lane kernel took over from the one-world-per-thread
# kernel. Each world gets its own start (coordinates, velocities, controls, activations) and its
# own per-world parameters (the tendons' stiffness, damping, armature and friction loss: the
# TREE_PER_WORLD arrays packed into lanes every call), so the worlds of a lane group differ.

def _tendon_arm(integ):
    from .test_tendons import ARM

    return ARM.format(integ=integ)


# A free body of two geoms tumbling through a dense, viscous fluid with wind, and a hinged chain
# of capsules swinging in it (the inertia-box forces of every body, the tree's J^T mapping).
FLUID_XML = """<mujoco><option timestep="0.002" density="1000" viscosity="0.5" wind="0.3 -0.2 0"/>
<worldbody><body name="b" pos="0 0 1" euler="20 30 40"><joint type="free"/>
<geom type="box" size="0.1 0.05 0.02" density="2000" contype="0" conaffinity="0"/>
<geom type="sphere" size="0.04" pos="0.1 0 0" density="500" contype="0" conaffinity="0"/></body>
<body name="c0" pos="1 0 1"><joint name="h0" axis="0 1 0" damping="0.01"/>
<geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" contype="0" conaffinity="0"/>
<body name="c1" pos="0.3 0 0"><joint name="h1" axis="0 0 1"/>
<geom type="capsule" fromto="0 0 0 0.25 0 0" size="0.04" contype="0" conaffinity="0"/></body></body>
</worldbody><actuator><motor joint="h0" gear="0.3"/></actuator></mujoco>"""


def _activation_xml():
    from .test_activation import XML

    return XML


def _muscle_xml():
    from .test_muscle import ARM

    return ARM


def _equality_xml(key):
    from .test_equality import MODELS

    return MODELS[key]


# Contact pairs without a lane routine, through their scalar routines per world inside the lane
# kernel (kernels/reduced_lanes.py scalar_slots), beside lane pairs: a box on a platform box
# (box-box: slots by feature; plane-box in lanes), a sphere (plane-sphere in lanes, sphere-box by
# feature), and a bumpy heightfield under a box and a sphere (heightfield pairs: slots by
# position, position_slots). Few pair types, so both kernels compile fast (CI's budget);
# ALL_PAIRS_XML below has 21 touching pair types (slow).
SCALAR_PAIRS_XML = """<mujoco model="scalar_pairs"><option timestep="0.005"/>
<asset><hfield name="bumps" nrow="5" ncol="5" size="0.35 0.35 0.08 0.05"
 elevation="0 .3 .1 .6 0  .2 .9 .4 .1 .3  .5 .1 1 .2 .6  .1 .4 .3 .8 .2  0 .2 .6 .1 .4"/></asset>
<worldbody><geom name="floor" type="plane" size="3 3 0.1" friction="0.7"/>
<geom name="terrain" type="hfield" hfield="bumps" pos="0.7 0 0"/>
<body name="hball" pos="0.65 0.1 0.2"><freejoint/><geom type="sphere" size="0.05"/></body>
<body name="hbox" pos="0.7 -0.05 0.3"><freejoint/><geom type="box" size="0.06 0.05 0.04"/></body>
<body name="box1" pos="0 0 0.06"><freejoint/><geom type="box" size="0.3 0.3 0.05"/></body>
<body name="box2" pos="0.02 0 0.22"><freejoint/><geom type="box" size="0.07 0.06 0.1"/></body>
<body name="ball" pos="0 0.2 0.18"><freejoint/><geom type="sphere" size="0.05"/></body>
</worldbody></mujoco>"""

# Every pair type at once (slow: its kernels compile for ~60 s): SCALAR_PAIRS_XML's bodies and a
# cylinder (plane-cylinder, cylinder-box), an ellipsoid (plane-ellipsoid, box-ellipsoid), a
# hinged capsule arm over them (capsule-box, capsule-cylinder, capsule-ellipsoid) and a capsule on
# the heightfield.
ALL_PAIRS_XML = """<mujoco model="all_pairs"><option timestep="0.005"/>
<asset><hfield name="bumps" nrow="5" ncol="5" size="0.35 0.35 0.08 0.05"
 elevation="0 .3 .1 .6 0  .2 .9 .4 .1 .3  .5 .1 1 .2 .6  .1 .4 .3 .8 .2  0 .2 .6 .1 .4"/></asset>
<worldbody><geom name="floor" type="plane" size="3 3 0.1" friction="0.7"/>
<geom name="terrain" type="hfield" hfield="bumps" pos="0.9 0 0"/>
<body name="hball" pos="0.85 0.1 0.2"><freejoint/><geom type="sphere" size="0.05"/></body>
<body name="hcap" pos="0.95 -0.1 0.22"><freejoint/><geom type="capsule" fromto="-0.08 0 0 0.08 0 0" size="0.03"/></body>
<body name="hbox" pos="0.9 0.05 0.3"><freejoint/><geom type="box" size="0.06 0.05 0.04"/></body>
<body name="box1" pos="0 0 0.06"><freejoint/><geom type="box" size="0.3 0.3 0.05"/></body>
<body name="box2" pos="0.02 0 0.22"><freejoint/><geom type="box" size="0.07 0.06 0.1"/></body>
<body name="cyl" pos="0.22 0 0.1"><freejoint/><geom type="cylinder" size="0.06 0.08"/></body>
<body name="ell" pos="-0.2 0.05 0.08"><freejoint/><geom type="ellipsoid" size="0.08 0.05 0.06"/></body>
<body name="ball" pos="0 0.2 0.06"><freejoint/><geom type="sphere" size="0.05"/></body>
<body name="arm" pos="0 -0.25 0.35"><joint name="hinge" type="hinge" axis="1 0 0" damping="0.1"/>
<geom type="capsule" fromto="0 0 0 0 0.3 -0.15" size="0.03"/></body>
</worldbody><actuator><motor joint="hinge" gear="2"/></actuator></mujoco>"""

FEATURES = {"tendons-euler": lambda: _tendon_arm("Euler"), "tendons-implicitfast": lambda: _tendon_arm("implicitfast"),
            "fluid": lambda: FLUID_XML, "activations": _activation_xml, "muscles": _muscle_xml,
            "equality-sites": lambda: _equality_xml("sites"), "equality-joint": lambda: _equality_xml("joint"),
            "equality-tendon": lambda: _equality_xml("tendon"), "scalar-pairs": lambda: SCALAR_PAIRS_XML}
FEATURE_STEPS = 150
PER_WORLD = ("ten_stiffness", "ten_damping", "ten_armature", "ten_frictionloss")


SLOW_FEATURES = {"all-pairs": lambda: ALL_PAIRS_XML}


def feature_xml(name):
    return {**FEATURES, **SLOW_FEATURES}[name]()


def feature_inputs(name, worlds=37, seed=0):
    """Per-world starts and parameters of ``worlds`` worlds of feature model ``name``."""
    model, mjm = wpp.load_mjcf(feature_xml(name), world_count=worlds, is_xml=True)
    state = model.state()
    rng = np.random.default_rng(seed)
    q = state.joint_q.numpy() + 0.2 * rng.standard_normal(state.joint_q.shape).astype(np.float32)
    for j in range(mjm.njnt):
        a = mjm.jnt_qposadr[j] + (3 if mjm.jnt_type[j] == 0 else 0)
        if mjm.jnt_type[j] in (0, 1):
            q[:, a:a + 4] /= np.linalg.norm(q[:, a:a + 4], axis=1, keepdims=True)
    out = {"joint_q": q, "joint_qd": (1.0 * rng.standard_normal(state.joint_qd.shape)).astype(np.float32),
           "ctrl": rng.uniform(-1.5, 1.5, (worlds, mjm.nu)).astype(np.float32)}
    if model.tree.na:
        out["act"] = rng.uniform(-0.3, 0.3, (worlds, model.tree.na)).astype(np.float32)
    for key in PER_WORLD:
        v = getattr(model.tree.arrays, key).numpy()
        out[key] = (v * rng.uniform(0.5, 1.5, v.shape)).astype(np.float32)
    # Equalities switched off in some worlds (MuJoCo's eq_active, per world: inert rows there).
    v = model.tree.arrays.eq_active.numpy()
    out["eq_active"] = (v * (rng.uniform(0.0, 1.0, v.shape) > 0.3)).astype(np.int32)
    return out


def feature_run(name, inputs, idx, lanes, steps=FEATURE_STEPS, hold=0):
    """Worlds idx of ``inputs`` (feature_inputs) stepped ``steps``: (solver, state arrays).
    ``hold``: the first that many steps with the scalar kernel, the rest in lanes."""
    model, mjm = wpp.load_mjcf(feature_xml(name), world_count=len(idx), is_xml=True)
    solver = Solver(model, SolverConfig(solver=SolverType.REDUCED, lanes=lanes))
    state, control = model.state(), model.control()
    state.joint_q.assign(inputs["joint_q"][idx])
    state.joint_qd.assign(inputs["joint_qd"][idx])
    control.ctrl.assign(inputs["ctrl"][idx])
    if "act" in inputs:
        state.act.assign(inputs["act"][idx])
    for key in PER_WORLD + ("eq_active",):
        getattr(model.tree.arrays, key).assign(inputs[key][idx])
    if hold:
        solver._start_lane_build = lambda: None
        solver.step(state, state, control, mjm.opt.timestep, steps=hold)
        assert not solver.lanes_active
        del solver._start_lane_build
    solver.compile()  # in lanes: wait for the lane kernel, so every step runs in lanes
    solver.step(state, state, control, mjm.opt.timestep, steps=steps - hold)
    solver.check()
    out = {"joint_q": state.joint_q.numpy(), "joint_qd": state.joint_qd.numpy(), "body_q": state.body_q.numpy()}
    if model.tree.na:
        out["act"] = state.act.numpy()
    if model.tree.nt:
        out["ten_length"], out["ten_velocity"] = (a.copy() for a in (solver.tree_scratch.ten_length.numpy(),
                                                                    solver.tree_scratch.ten_velocity.numpy()))
    return solver, out


@pytest.fixture(scope="module")
def feature_runs():
    """Each feature model: 37 worlds (two full lane groups and a padded one) in lanes and with one
    world per thread, from the same starts."""
    out = {}
    for name in FEATURES:
        inputs = feature_inputs(name)
        idx = np.arange(37)
        out[name] = (inputs, feature_run(name, inputs, idx, None), feature_run(name, inputs, idx, 1))
    return out


@pytest.mark.parametrize("name", list(FEATURES))
def test_feature_models_in_lanes_equal_scalar_bitwise(feature_runs, name):
    """Fixed tendons (dead-band spring, damping, armature and friction loss; a limited tendon
    across two trees; tendon actuators with affine bias; Euler's explicit and implicitfast's
    implicit tendon damping), fluid forces (inertia boxes of a free body and a hinged chain,
    viscous, quadratic and wind terms) and actuator activations (filter, filterexact and
    integrator, with and without actearly; MuJoCo's muscles on a joint and on a fixed tendon, their
    activation and force-length-velocity curves per lane) and equality constraints (site connect
    and weld, a joint polynomial, a tendon polynomial; each world's eq_active drawn, 30% off)
    step in lanes with the scalar kernel's functions:
    37 worlds of 150 steps give bitwise the scalar kernel's joint_q, joint_qd, body_q, act and
    final tendon lengths and velocities (Solver.tendons' arrays), with per-world tendon
    parameters and the worlds' motion distinct."""
    inputs, (lane, lo), (scalar, so) = feature_runs[name]
    assert lane.lanes == LANES and lane.lanes_active and lane.lane_blockers == []
    assert scalar.lanes == 1
    for key, a in so.items():
        assert np.isfinite(a).all(), key
        assert np.array_equal(lo[key], a), (key, np.abs(lo[key] - a).max())
    moved = np.abs(so["joint_q"] - inputs["joint_q"]).max()
    assert moved > 0.05, moved
    assert np.abs(so["joint_q"][1] - so["joint_q"][0]).max() > 1e-3


@pytest.mark.slow  # its two kernels compile for ~60 s on a cold cache
def test_all_pair_types_in_lanes_bitwise():
    """ALL_PAIRS_XML (21 touching pair types: box-box, cylinders, ellipsoids, capsule-box and five
    heightfield pairs beside the lane pairs): 37 worlds, 150 steps in lanes give bitwise the
    scalar kernel's joint_q, joint_qd and body_q, and every world's contact buffer."""
    inputs = feature_inputs("all-pairs")
    idx = np.arange(37)
    (lane, lo), (scalar, so) = feature_run("all-pairs", inputs, idx, None), feature_run("all-pairs", inputs, idx, 1)
    assert lane.lanes_active and lane.lane_blockers == []
    for key in ("joint_q", "joint_qd", "body_q"):
        assert np.array_equal(lo[key], so[key]), (key, np.abs(lo[key] - so[key]).max())
    types = scalar.model.arrays.shape_type.numpy()
    touching = set()
    for w in range(37):
        cl, cs = lane.contacts(w), scalar.contacts(w)
        for key in ("pair", "feature", "point", "normal", "depth", "force"):
            assert np.array_equal(cl[key], cs[key]), (w, key)
        touching |= {(int(types[a]), int(types[b])) for a, b in cs["pair"]}
    assert len(touching) >= 15, touching


def test_scalar_pairs_contacts_and_switch_bitwise(feature_runs):
    """The scalar routines' contacts in the lane kernel (box-box, cylinders, ellipsoids, capsule-
    box and the heightfield pairs, whose slots hold contacts by position): every world's contact
    buffer after the run (Solver.contacts: pair, feature, point, normal, depth, force) is the
    scalar kernel's, heightfield contacts among them, and a run that switches from the scalar
    kernel to lanes at step 75 of 150 (the contacts' warm-start impulses carried into the slots,
    a heightfield contact by its place among its pair's) equals the all-scalar run."""
    inputs, (lane, lo), (scalar, so) = feature_runs["scalar-pairs"]
    types = scalar.model.arrays.shape_type.numpy()
    hfield = 0
    for w in range(37):
        cl, cs = lane.contacts(w), scalar.contacts(w)
        for key in ("pair", "feature", "point", "normal", "depth", "force"):
            assert np.array_equal(cl[key], cs[key]), (w, key)
        hfield += int((types[cs["pair"][:, 1]] == int(wpp.ShapeType.HFIELD)).sum()) if len(cs["pair"]) else 0
    assert hfield > 0
    _, switched = feature_run("scalar-pairs", inputs, np.arange(37), None, hold=FEATURE_STEPS // 2)
    for key in ("joint_q", "joint_qd"):
        assert np.array_equal(switched[key], so[key]), (key, np.abs(switched[key] - so[key]).max())


@pytest.mark.parametrize("name", list(FEATURES))
@pytest.mark.parametrize("worlds", [1, 15, 17, 64])
def test_feature_world_result_independent_of_lane_and_count(feature_runs, name, worlds):
    """World k of W in lanes (W = 1: one real world and 15 padding lanes; 15, 17, 64) equals the
    same start and parameters in the 37-world scalar run bitwise (the starts cycled): its lane,
    group, the padding and the other worlds do not reach it."""
    inputs, _, (_, ref) = feature_runs[name]
    idx = np.arange(worlds) % 37
    solver, out = feature_run(name, inputs, idx, LANES)
    assert solver.lanes_active
    check = {0, worlds - 1} | ({(worlds - 1) // LANES * LANES} if worlds > LANES else set())
    for w in sorted(check):
        for key, a in out.items():
            assert np.array_equal(a[w], ref[key][idx[w]]), (name, worlds, w, key)


def _real_model(name):
    import os

    if name.startswith("gym:"):
        gym = pytest.importorskip("gymnasium")
        path = os.path.join(os.path.dirname(gym.__file__), "envs", "mujoco", "assets", name[4:])
    else:
        suite = pytest.importorskip("dm_control.suite")
        path = os.path.join(os.path.dirname(suite.__file__), name[3:])
    if not os.path.exists(path):
        pytest.skip(f"no {path}")
    return path


@pytest.mark.slow  # each lane kernel compiles for 30-60 s on a cold cache
@pytest.mark.parametrize("name,speed", [("gym:humanoid.xml", 0.3), ("dm:point_mass.xml", 0.3), ("dm:swimmer.xml", 0.3),
                                        ("dm:fish.xml", 0.1), ("dm:quadruped.xml", 0.3), ("dm:stacker.xml", 0.3),
                                        ("dm:manipulator.xml", 0.3), ("dm:finger.xml", 0.3),
                                        ("gym:pusher_v5.xml", 0.3)])
def test_real_models_in_lanes_equal_scalar_bitwise(name, speed):
    """Models that lanes now run: Gymnasium's Humanoid-v5 (fixed tendons, plane-capsule / sphere
    contacts, RK4 stepped as Euler), dm_control's point_mass (two slide joints driven through
    fixed tendons, limits), swimmer (fluid forces, plane contacts) and fish (fixed tendons and
    fluid forces; from joint velocities of std 0.3 some of its worlds diverge in both kernels
    alike, so 0.1), and the models whose contacts run their scalar routines inside the lane
    kernel: dm_control's quadruped (heightfield, ellipsoids, cylinders), stacker (box-box),
    manipulator (capsule-box), finger (cylinders) and Gymnasium's Pusher-v5. 37 worlds, 200 steps from per-world random velocities (std ``speed``) and
    controls, in lanes and with one world per thread: bitwise the same joint_q / joint_qd."""
    import warnings

    out = {}
    for lanes in (None, 1):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the Gymnasium models' RK4 integrator, stepped as Euler
            model, mjm = wpp.load_mjcf(_real_model(name), 37, "cpu")
        solver = Solver(model, SolverConfig(solver=SolverType.REDUCED, lanes=lanes))
        state, control = model.state(), model.control()
        rng = np.random.default_rng(1)
        state.joint_qd.assign((speed * rng.standard_normal(state.joint_qd.shape)).astype(np.float32))
        control.ctrl.assign(rng.uniform(-0.5, 0.5, control.ctrl.shape).astype(np.float32))
        solver.compile()
        solver.step(state, state, control, mjm.opt.timestep, steps=200)
        solver.check()
        out[lanes] = (solver, state.joint_q.numpy(), state.joint_qd.numpy())
    (lane, ql, qdl), (_, qs, qds) = out[None], out[1]
    assert lane.lane_blockers == [] and lane.lanes_active
    assert np.isfinite(qs).all()
    assert np.array_equal(ql, qs), np.abs(ql - qs).max()
    assert np.array_equal(qdl, qds), np.abs(qdl - qds).max()
