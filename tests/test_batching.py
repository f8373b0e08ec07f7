"""Batching: a world's result does not depend on its index or on the worlds beside it (bitwise),
and per-world parameter overrides act in their own world only."""

import mujoco
import numpy as np
import pytest

import warpphys as wpp
from warpphys.oracle import mj_body_q, mj_body_qd, perturbed_start, write_state

from .conftest import scene_path


def perturbed_states(mjm, n):
    ds = [perturbed_start(mjm, seed, qpos_noise=0.3, qvel_noise=1.0) for seed in range(n)]
    return [(mj_body_q(mjm, d), mj_body_qd(mjm, d)) for d in ds]


def simulate(path, starts, solver, steps=100, threads=None, place=None, world_count=None):
    W = world_count or len(starts)
    model, _ = wpp.load_mjcf(path, W, "cpu")
    state, control = model.state(), model.control()
    place = place or list(range(len(starts)))
    for (q, qd), w in zip(starts, place):
        write_state(state, w, q, qd)
    s = wpp.Solver(model, wpp.SolverConfig(solver=solver, threads=threads))
    for _ in range(steps):
        s.step(state, state, control, model.timestep)
    s.check()
    return state.body_q.numpy(), state.body_qd.numpy()


@pytest.mark.parametrize("solver", wpp.SolverType.maximal(), ids=lambda s: s.cli_name)
def test_worlds_are_bitwise_independent(solver):
    path = scene_path("cartpole.xml")
    mjm = mujoco.MjModel.from_xml_path(path)
    starts = perturbed_states(mjm, 6)
    q_all, qd_all = simulate(path, starts, solver)
    # Two CPU threads over halves of the worlds: the same bits.
    q_thr, qd_thr = simulate(path, starts, solver, threads=2)
    assert np.array_equal(q_all, q_thr) and np.array_equal(qd_all, qd_thr)
    assert not np.array_equal(q_all[0], q_all[1])  # the worlds really differ
    for w, start in enumerate(starts):
        q1, qd1 = simulate(path, [start], solver)
        assert np.array_equal(q1[0], q_all[w]), f"world {w} differs when run alone"
        assert np.array_equal(qd1[0], qd_all[w])
    # Same start placed at index 5 of 9 worlds.
    q9, _ = simulate(path, [starts[2]], solver, place=[5], world_count=9)
    assert np.array_equal(q9[5], q_all[2])


def test_gravity_and_mass_overrides_stay_in_their_world():
    # Free body: a = g + f / m. World 1 has no gravity, world 2 has twice the mass, world 0 is
    # the default; after n steps of semi-implicit Euler v = n dt a exactly (to round-off).
    b = wpp.Builder()
    b.add_body(mass=1.0, inertia=(0.1, 0.1, 0.1))
    model = b.finalize(3, "cpu")
    model.set_gravity((0.0, 0.0, 0.0), worlds=[1])
    model.set_body_mass(0, 2.0, worlds=[2])
    control = model.control()
    f = np.zeros((3, 1, 6), dtype=np.float32)
    f[:, 0, 0] = 4.0  # 4 N along x in every world
    control.body_f.assign(f)
    state = model.state()
    s = wpp.Solver(model)
    n, dt = 100, 0.01
    for _ in range(n):
        s.step(state, state, control, dt)
    v = state.body_qd.numpy()[:, 0, :3]
    t = n * dt
    np.testing.assert_allclose(v[0], [4.0 * t, 0, -9.81 * t], rtol=1e-5)
    np.testing.assert_allclose(v[1], [4.0 * t, 0, 0.0], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(v[2], [2.0 * t, 0, -9.81 * t], rtol=1e-5)


def test_joint_damping_override_per_world():
    # A hinge with viscous damping c and armature 0 on a body of axial inertia I in zero gravity:
    # I w' = -c w, so the implicit row gives w_n = w0 / (1 + h c / I)^n. World 1 has c = 0 and
    # keeps w0.
    b = wpp.Builder()
    b.gravity = (0, 0, 0)
    body = b.add_body(mass=1.0, inertia=(0.5, 0.5, 0.5), ang_vel=(0, 0, 2.0))
    b.add_joint_hinge(-1, body, axis=(0, 0, 1), damping=0.25)
    model = b.finalize(2, "cpu")
    model.set_joint_param("joint_damping", 0, 0.0, worlds=[1])
    state, control = model.state(), model.control()
    s = wpp.Solver(model, wpp.SolverConfig(iterations=20))
    n, h = 200, 0.01
    for _ in range(n):
        s.step(state, state, control, h)
    wz = state.body_qd.numpy()[:, 0, 5]
    # float32: the body-frame round trip of w (gyroscopic step) rounds ~2 eps per step.
    rtol = n * 4 * np.finfo(np.float32).eps
    np.testing.assert_allclose(wz[0], 2.0 / (1 + h * 0.25 / 0.5) ** n, rtol=rtol)
    np.testing.assert_allclose(wz[1], 2.0, rtol=rtol)


@pytest.mark.parametrize("solver", wpp.SolverType.maximal(), ids=lambda s: s.cli_name)
def test_multi_step_call_equals_single_steps(solver):
    # step(..., steps=K) runs the K steps inside one launch: bitwise the same as K calls.
    path = scene_path("chain5.xml")
    mjm = mujoco.MjModel.from_xml_path(path)
    starts = perturbed_states(mjm, 3)
    model, _ = wpp.load_mjcf(path, 3, "cpu")
    a, b, control = model.state(), model.state(), model.control()
    for w, (q, qd) in enumerate(starts):
        write_state(a, w, q, qd)
        write_state(b, w, q, qd)
    s1 = wpp.Solver(model, wpp.SolverConfig(solver=solver))
    s2 = wpp.Solver(model, wpp.SolverConfig(solver=solver))
    for _ in range(30):
        s1.step(a, a, control, model.timestep)
    s2.step(b, b, control, model.timestep, steps=30)
    assert np.array_equal(a.body_q.numpy(), b.body_q.numpy())
    assert np.array_equal(a.body_qd.numpy(), b.body_qd.numpy())
