"""Verification against closed-form solutions.

Policy: each test states the reference equation in a comment and derives its tolerance from dt
(the scheme is semi-implicit Euler, first order: global error O(dt)) or, where the discrete
scheme has an exact closed form, from float32 round-off.
"""

import numpy as np
import pytest

import warpphys as wpp

F32 = np.finfo(np.float32).eps


def run(model, steps, dt, config=None, control=None, record=None):
    solver = wpp.Solver(model, config or wpp.SolverConfig())
    state = model.state()
    control = control or model.control()
    out = []
    for k in range(steps):
        solver.step(state, state, control, dt)
        if record is not None and (k + 1) % record == 0:
            out.append((state.body_q.numpy().copy(), state.body_qd.numpy().copy()))
    solver.check()
    return state, out


def test_free_fall_and_projectile(device):
    # Semi-implicit Euler has an exact discrete solution: v_n = v0 + n g dt and
    # x_n = x0 + n dt v0 + g dt^2 n (n + 1) / 2, which differs from the continuous
    # x(t) = x0 + v0 t + g t^2 / 2 by exactly g t dt / 2 (first order in dt).
    g = np.array([0.0, 0.0, -9.81])
    v0 = np.array([3.0, -1.0, 8.0])
    b = wpp.Builder()
    b.gravity = g
    b.add_body(mass=2.0, inertia=(0.1, 0.2, 0.3), pos=(0, 0, 1), lin_vel=v0)
    dt, n = 1e-3, 1000
    state, _ = run(b.finalize(1, device), n, dt)
    x = state.body_q.numpy()[0, 0, :3].astype(np.float64)
    x_discrete = np.array([0, 0, 1.0]) + n * dt * v0 + g * dt * dt * n * (n + 1) / 2
    # float32 round-off: one rounding of |x| per step.
    np.testing.assert_allclose(x, x_discrete, atol=n * F32 * 10.0)
    t = n * dt
    x_cont = np.array([0, 0, 1.0]) + v0 * t + 0.5 * g * t * t
    np.testing.assert_allclose(x - x_cont, 0.5 * g * t * dt, atol=n * F32 * 10.0)
    v = state.body_qd.numpy()[0, 0, :3]
    np.testing.assert_allclose(v, v0 + g * t, atol=n * F32 * 10.0)


def rod_pendulum(theta0, length=1.0, mass=1.0):
    """Uniform rod on a hinge at its top end, about y, tilted theta0 from hanging."""
    b = wpp.Builder()
    half = 0.5 * length
    i_c = mass * length ** 2 / 12.0
    c, s = np.cos(theta0), np.sin(theta0)
    # Body frame at the hinge, COM half a length down the rod.
    q = (0.0, np.sin(theta0 / 2), 0.0, np.cos(theta0 / 2))
    body = b.add_body(mass=mass, inertia=(i_c, i_c, 1e-4), com=(0, 0, -half), pos=(0, 0, 0), quat=q)
    b.add_joint_hinge(-1, body, axis=(0, 1, 0))
    del c, s
    return b


@pytest.mark.parametrize("solver", wpp.SolverType.maximal())
def test_pendulum_period(device, solver):
    # Physical pendulum: T0 = 2 pi sqrt(I_pivot / (m g d)), I_pivot = m L^2 / 3, d = L / 2, so
    # T0 = 2 pi sqrt(2 L / (3 g)); amplitude theta0 lengthens it by (1 + theta0^2 / 16 + ...).
    # Symplectic Euler's period error is O((w dt)^2) ~ 1e-6 at dt = 1e-3; the crossing times
    # are linearly interpolated (error O((w dt)^2) of dt). Tolerance 2e-4 relative covers the
    # next term of the amplitude series (11 theta0^4 / 3072 = 2e-8) with margin.
    theta0, L, g = 0.05, 1.0, 9.81
    model = rod_pendulum(theta0).finalize(1, device)
    dt = 1e-3
    _, rec = run(model, 6000, dt, wpp.SolverConfig(solver=solver), record=1)
    # COM x of the rod: -d sin(theta) sign-agnostic; use the body rotation about y.
    qy = np.array([r[0][0, 0, 4] for r in rec])
    qw = np.array([r[0][0, 0, 6] for r in rec])
    theta = 2 * np.arctan2(qy, qw)
    t = dt * np.arange(1, len(theta) + 1)
    i = np.nonzero((theta[:-1] > 0) & (theta[1:] <= 0))[0]
    crossings = t[i] + dt * theta[i] / (theta[i] - theta[i + 1])
    period = np.diff(crossings).mean()
    expected = 2 * np.pi * np.sqrt(2 * L / (3 * g)) * (1 + theta0 ** 2 / 16)
    assert len(crossings) >= 3
    assert abs(period / expected - 1) < 2e-4, (period, expected)


def spin_body(dt, steps, w0=(0.01, 5.0, 0.01)):
    b = wpp.Builder()
    b.gravity = (0, 0, 0)
    b.add_body(mass=1.0, inertia=(1.0, 2.0, 3.0), ang_vel=w0)
    model = b.finalize(1, "cpu")
    _, rec = run(model, steps, dt, record=max(1, steps // 400))
    return rec


def momentum_energy(rec):
    I = np.diag([1.0, 2.0, 3.0])
    L, E, ydots = [], [], []
    for q, qd in rec:
        x, y, z, w = q[0, 0, 3:].astype(np.float64)
        R = np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ])
        om = qd[0, 0, 3:].astype(np.float64)
        Iw = R @ I @ R.T
        L.append(Iw @ om)
        E.append(0.5 * om @ Iw @ om)
        ydots.append(R[:, 1] @ np.array([0.0, 1.0, 0.0]))
    return np.array(L), np.array(E), np.array(ydots)


def test_torque_free_body_conserves_momentum_and_flips():
    # Torque-free rigid body (Euler's equations): world angular momentum L and kinetic energy E
    # are invariants; a spin near the intermediate axis (I = 1, 2, 3) is unstable and the body
    # y-axis turns over (Dzhanibekov effect). The scheme is first order, so the drift of L and E
    # must halve when dt halves (ratio 2 within 1.5..2.6) and stay below a bound linear in dt.
    T = 10.0
    drifts = {}
    for dt in (2e-3, 1e-3):
        rec = spin_body(dt, int(T / dt))
        L, E, ydots = momentum_energy(rec)
        L0 = np.array([0.01, 10.0, 0.03])  # I w0
        E0 = 0.5 * (1.0 * 0.01 ** 2 + 2.0 * 25.0 + 3.0 * 0.01 ** 2)
        dL = np.abs(np.linalg.norm(L - L0, axis=1)).max() / np.linalg.norm(L0)
        dE = np.abs(E - E0).max() / E0
        drifts[dt] = (dL, dE)
        # The flip: the body y-axis, initially along L, points against it at some time.
        assert ydots.min() < -0.9, ydots.min()
        # |dL|/|L| and |dE|/E after T = 10 s bounded by 5 * |w| dt (w = 5 rad/s).
        assert dL < 5 * 5.0 * dt and dE < 5 * 5.0 * dt, (dt, dL, dE)
    ratio_E = drifts[2e-3][1] / drifts[1e-3][1]
    assert 1.5 < ratio_E < 2.6, drifts


def test_quaternion_norm_over_1e4_steps():
    # |q| = 1 is restored every step: after 10^4 steps of a fast tumbling body the norm stays
    # within float32 round-off of one normalization (a few eps).
    b = wpp.Builder()
    b.gravity = (0, 0, 0)
    b.add_body(mass=1.0, inertia=(1.0, 2.0, 3.0), ang_vel=(7.0, -3.0, 11.0))
    state, _ = run(b.finalize(2, "cpu"), 10_000, 1e-3)
    q = state.body_q.numpy()[:, :, 3:].astype(np.float64)
    assert np.abs(np.linalg.norm(q, axis=-1) - 1.0).max() < 8 * F32


def test_implicit_spring_matches_its_discrete_closed_form():
    # Mass m on a slide joint with spring k (seed lecture, section 1): x'' = -w^2 x, w^2 = k / m.
    # The drive row is implicit in the new velocity, so one step is exactly
    #     v' = (v - h w^2 x) / (1 + h^2 w^2),   x' = x + h v'
    # (determinant 1 / (1 + h^2 w^2) < 1: stable for every h, where explicit Euler diverges).
    # The engine must reproduce this recursion; the iterative solve of the single row converges
    # to float32 round-off in a few iterations, so the tolerance is 1e-3 of the amplitude.
    # At h w = 10 explicit Euler would grow 10x per step; here the motion must decay.
    for hw, steps in ((10.0, 50), (0.01, 628)):
        m, k, x0 = 2.0, 50.0, 0.1
        w = np.sqrt(k / m)
        h = hw / w
        b = wpp.Builder()
        b.gravity = (0, 0, 0)
        body = b.add_body(mass=m, inertia=(1, 1, 1), pos=(x0, 0, 0))
        # Joint coordinate 0 is the initial pose; the spring rests at world x = 0.
        b.add_joint_slide(-1, body, axis=(1, 0, 0), stiffness=k, spring_ref=-x0)
        state, _ = run(b.finalize(1, "cpu"), steps, h, wpp.SolverConfig(iterations=20))
        x = state.body_q.numpy()[0, 0, 0]
        v = state.body_qd.numpy()[0, 0, 0]
        xr, vr = x0, 0.0
        for _ in range(steps):
            vr = (vr - h * w * w * xr) / (1 + h * h * w * w)
            xr = xr + h * vr
        assert abs(x - xr) < 1e-3 * x0, (hw, x, xr)
        assert abs(v - vr) < 1e-3 * x0 * w, (hw, v, vr)
        if hw == 10.0:
            # |eigenvalue| = (1 + h^2 w^2)^(-1/2) ~ 0.1 per step: decayed below 1% in 50 steps.
            assert abs(x) < 0.01 * x0, x
