"""Joint limits and drives against closed forms.

The drive row is implicit in the new joint velocity qd' (joint_rows.py):
    lambda = -dt [ke (q + dt qd' - q_t)] - dt kd (qd' - qd_t) - c dt qd' - a (qd' - qd)
so for a body spinning about its own COM on a hinge (joint inertia I, no coupling) one step is
exactly   qd' = ((I + a) qd - dt ke (q - q_t) + dt kd qd_t) / (I + a + ke dt^2 + (kd + c) dt),
q' = q + dt qd'. The tests compare the engine with that recursion.
"""

import numpy as np
import pytest

import warpphys as wpp


def spinner(world_count=1, **joint):
    b = wpp.Builder()
    b.gravity = (0, 0, 0)
    body = b.add_body(mass=1.0, inertia=(0.3, 0.4, 0.5))
    b.add_joint_hinge(-1, body, axis=(0, 0, 1), **joint)
    return b.finalize(world_count, "cpu")


def hinge_angle(state):
    q = state.body_q.numpy()[:, 0, 3:].astype(np.float64)
    return 2 * np.arctan2(q[:, 2], q[:, 3])


@pytest.mark.parametrize("solver", wpp.SolverType.maximal(), ids=lambda s: s.cli_name)
def test_pd_drive_matches_implicit_recursion(solver):
    I, ke, kd, c, a, qt, dt, n = 0.5, 40.0, 2.0, 0.3, 0.1, 0.8, 0.01, 300
    model = spinner(target_ke=ke, target_kd=kd, damping=c, armature=a)
    state, control = model.state(), model.control()
    control.joint_target_q.fill_(qt)
    s = wpp.Solver(model, wpp.SolverConfig(solver=solver))
    q = qd = 0.0
    worst = 0.0
    for _ in range(n):
        s.step(state, state, control, dt)
        qd = ((I + a) * qd - dt * ke * (q - qt)) / (I + a + ke * dt * dt + (kd + c) * dt)
        q = q + dt * qd
        worst = max(worst, abs(hinge_angle(state)[0] - q))
    # float32 round-off of the angle, accumulated over n steps.
    assert worst < n * 8 * np.finfo(np.float32).eps, worst
    assert abs(q - qt) < 1e-3  # the recursion itself settled at the target


def test_joint_force_accelerates_the_coordinate():
    # tau on a free-spinning hinge: I qdd = tau, so qd_n = n dt tau / I (semi-implicit Euler).
    model = spinner()
    state, control = model.state(), model.control()
    control.joint_f.fill_(0.25)
    s = wpp.Solver(model)
    n, dt = 100, 0.01
    for _ in range(n):
        s.step(state, state, control, dt)
    # float32: the body-frame round trip of w (gyroscopic step) rounds ~2 eps per step.
    np.testing.assert_allclose(state.body_qd.numpy()[0, 0, 5], n * dt * 0.25 / 0.5,
                               rtol=n * 4 * np.finfo(np.float32).eps)


@pytest.mark.parametrize("solver", wpp.SolverType.maximal(), ids=lambda s: s.cli_name)
def test_hinge_limit_stops_and_holds(solver):
    # A rod pendulum (hinge about y at its top end) swung up from hanging with w0; unlimited it
    # would pass theta = 1.0 rad (energy: 0.5 I w0^2 > m g d (1 - cos 1)). With upper = 0.6 the
    # speculative limit row lets it reach the bound but not cross: the angle stays below
    # 0.6 + the soft-step residual (~ (w dt)^2, 1e-4 rad), and gravity then swings it back.
    b = wpp.Builder()
    L, m = 1.0, 1.0
    body = b.add_body(mass=m, inertia=(m * L * L / 12, m * L * L / 12, 1e-3), com=(0, 0, -L / 2),
                      ang_vel=(0, 6.0, 0), lin_vel=(-3.0, 0, 0))  # v_com = w x r
    b.add_joint_hinge(-1, body, axis=(0, 1, 0), limit=(-0.6, 0.6))
    model = b.finalize(1, "cpu")
    state, control = model.state(), model.control()
    s = wpp.Solver(model, wpp.SolverConfig(solver=solver))
    angles = []
    for _ in range(1000):
        s.step(state, state, control, 0.002)
        q = state.body_q.numpy()[0, 0, 3:].astype(np.float64)
        angles.append(2 * np.arctan2(q[1], q[3]))
    angles = np.array(angles)
    assert angles.max() > 0.6 - 1e-3 and angles.max() < 0.6 + 1e-3, angles.max()
    assert angles.min() > -0.6 - 1e-3
    # Unlimited, the same start passes 1.0 rad: the limit did the stopping.
    b2 = wpp.Builder()
    body = b2.add_body(mass=m, inertia=(m * L * L / 12, m * L * L / 12, 1e-3), com=(0, 0, -L / 2),
                       ang_vel=(0, 6.0, 0), lin_vel=(-3.0, 0, 0))
    b2.add_joint_hinge(-1, body, axis=(0, 1, 0))
    model2 = b2.finalize(1, "cpu")
    st2, c2 = model2.state(), model2.control()
    s2 = wpp.Solver(model2, wpp.SolverConfig(solver=solver))
    peak = 0.0
    for _ in range(300):
        s2.step(st2, st2, c2, 0.002)
        q = st2.body_q.numpy()[0, 0, 3:].astype(np.float64)
        peak = max(peak, 2 * np.arctan2(q[1], q[3]))
    assert peak > 1.0, peak


def test_slide_limit_holds_under_gravity():
    # A block on a vertical slide (axis z) with range [-0.2, 0.5] falls onto the lower bound and
    # rests there: final offset = -0.2 (world z = 0.8).
    b = wpp.Builder()
    body = b.add_body(mass=2.0, inertia=(0.1, 0.1, 0.1), pos=(0, 0, 1))
    b.add_joint_slide(-1, body, axis=(0, 0, 1), limit=(-0.2, 0.5))
    model = b.finalize(1, "cpu")
    state, control = model.state(), model.control()
    s = wpp.Solver(model)
    for _ in range(1000):
        s.step(state, state, control, 0.002)
    z = state.body_q.numpy()[0, 0, 2]
    # Static sag of a soft limit: each step gravity adds g dt^2 of penetration, the bias removes
    # the fraction dt * bias_rate; equilibrium g dt / bias_rate (~1e-4 m here).
    bias_rate = wpp.solver.soft_step(0.5 / 0.002, 2.0, 0.002)[0]
    assert abs(z - 0.8) < 2 * 9.81 * 0.002 / bias_rate + 1e-5, z
    assert abs(state.body_qd.numpy()[0, 0, 2]) < 1e-3
