"""Stability at the extremes: large time steps and long runs stay finite, keep the joints
together and do not gain energy."""

import numpy as np
import pytest

import warpphys as wpp
from warpphys.diagnostics import body_com, joint_errors
from warpphys.solver import soft_step

from .conftest import scene_path


def mechanical_energy(model, state):
    """Kinetic plus gravitational potential energy [J] of every world, (W,)."""
    q = state.body_q.numpy().astype(np.float64)
    qd = state.body_qd.numpy().astype(np.float64)
    m = model.body_mass.numpy().astype(np.float64)
    inertia = model.body_inertia.numpy().astype(np.float64)
    g = model.gravity.numpy().astype(np.float64)
    com = body_com(model, state)
    e = np.zeros(model.world_count)
    for w in range(model.world_count):
        for b in range(model.body_count):
            x, y, z, qw = q[w, b, 3:]
            R = np.array([
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * qw), 2 * (x * z + y * qw)],
                [2 * (x * y + z * qw), 1 - 2 * (x * x + z * z), 2 * (y * z - x * qw)],
                [2 * (x * z - y * qw), 2 * (y * z + x * qw), 1 - 2 * (x * x + y * y)],
            ])
            v, om = qd[w, b, :3], qd[w, b, 3:]
            e[w] += 0.5 * m[w, b] * v @ v + 0.5 * om @ (R @ inertia[w, b] @ R.T) @ om - m[w, b] * g[w] @ com[w, b]
    return e


@pytest.mark.parametrize("solver", wpp.SolverType.maximal(), ids=lambda s: s.cli_name)
@pytest.mark.parametrize("dt", [0.002, 0.02])
def test_chain_long_run_is_stable_and_dissipative(solver, dt):
    # 60 s of the damped 5-link chain at MuJoCo's dt and at 10x it. Physics: joint damping only
    # removes energy, so E(t) <= E(0); the integrator and the soft joint correction may add
    # none beyond round-off (1e-4 of the energy scale m g L ~ 10 J).
    model, _ = wpp.load_mjcf(scene_path("chain5.xml"), 2, "cpu")
    state, control = model.state(), model.control()
    s = wpp.Solver(model, wpp.SolverConfig(solver=solver))
    e0 = mechanical_energy(model, state)
    steps = int(round(60.0 / dt))
    worst_gain = worst_sep = w_max = 0.0
    for _ in range(100):
        s.step(state, state, control, dt, steps=steps // 100)
        s.check()
        worst_gain = max(worst_gain, (mechanical_energy(model, state) - e0).max())
        worst_sep = max(worst_sep, joint_errors(model, state)[0].max())
        w_max = max(w_max, np.linalg.norm(state.body_qd.numpy()[..., 3:], axis=-1).max())
    assert worst_gain < 1e-3, worst_gain
    # Anchor drift bound of tests/test_oracle_mujoco.py: a step opens a joint by at most
    # L (w dt)^2 (L = 0.3 m link), the soft step closes dt * bias_rate of it per step; twice the
    # resulting steady state (at dt = 0.02 this allows a few cm; measured 8-12 mm).
    bias_rate = soft_step(0.5 / dt, s.config.joint_damping_ratio, dt)[0]
    assert worst_sep <= 2.0 * 0.3 * (w_max * dt) ** 2 / (dt * bias_rate), (worst_sep, w_max)


def two_rods(m1, m2, L=0.5):
    """Double pendulum of uniform rods (masses m1 over m2) hinged about y, released at 60 deg."""
    b = wpp.Builder()
    q = (0.0, np.sin(np.pi / 6), 0.0, np.cos(np.pi / 6))
    i1, i2 = m1 * L * L / 12, m2 * L * L / 12
    top = b.add_body(mass=m1, inertia=(i1, i1, 1e-3 * i1), com=(0, 0, -L / 2), quat=q)
    p2 = (-L * np.sin(np.pi / 3), 0.0, -L * np.cos(np.pi / 3))
    low = b.add_body(mass=m2, inertia=(i2, i2, 1e-3 * i2), com=(0, 0, -L / 2), pos=p2, quat=q)
    b.add_joint_hinge(-1, top, axis=(0, 1, 0))
    b.add_joint_hinge(top, low, axis=(0, 1, 0))
    return b.finalize(1, "cpu")


@pytest.mark.parametrize("solver", wpp.SolverType.maximal(), ids=lambda s: s.cli_name)
@pytest.mark.parametrize("ratio", [1e-3, 1e3])
def test_mass_ratio_1000(solver, ratio):
    # A 1 kg rod carrying a rod 1000x heavier (and 1000x lighter), axial inertia 1000x below the
    # transverse. No damping: E is conserved by the physics, and symplectic Euler keeps it within
    # an O(w dt) relative oscillation, so the gain must stay below w_max dt m g L.
    # Joint sag: the soft step is a spring of frequency f = 0.5 / dt on the constraint's effective
    # mass m_eff, which the light rod sets (1 / m_eff = 1 / m + (L / 2)^2 / I at its end); holding
    # the heavy rod's weight W it opens by W / (m_eff (2 pi f)^2). Bound: twice that plus the
    # velocity-level drift bound of the oracle test.
    L, m1 = 0.5, 1.0
    model = two_rods(m1, ratio, L)
    state, control = model.state(), model.control()
    s = wpp.Solver(model, wpp.SolverConfig(solver=solver))
    e0 = mechanical_energy(model, state)[0]
    dt = 0.002
    worst_gain = worst_sep = w_max = 0.0
    for _ in range(50):
        s.step(state, state, control, dt, steps=20)
        s.check()
        worst_gain = max(worst_gain, mechanical_energy(model, state)[0] - e0)
        worst_sep = max(worst_sep, joint_errors(model, state)[0].max())
        w_max = max(w_max, np.linalg.norm(state.body_qd.numpy()[..., 3:], axis=-1).max())
    m_light = min(m1, ratio)
    assert worst_gain <= w_max * dt * (m1 + ratio) * 9.81 * L, (worst_gain, w_max)
    i_light = m_light * L * L / 12
    m_eff = 1.0 / (1.0 / m_light + (L / 2) ** 2 / i_light)
    sag = max(m1, ratio) * 9.81 / (m_eff * (2 * np.pi * 0.5 / dt) ** 2)
    bias_rate = soft_step(0.5 / dt, s.config.joint_damping_ratio, dt)[0]
    drift = L * (w_max * dt) ** 2 / (dt * bias_rate)
    assert worst_sep <= 2.0 * (sag + drift), (worst_sep, sag, drift)
