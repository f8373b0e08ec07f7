"""Humanoid-v5 in warpphys.envs against Gymnasium's own env in the same state.

Gymnasium's humanoid model asks for RK4 and MuJoCo's PGS with 50 iterations; the comparison
switches the Gymnasium env to Euler (what the engine steps) and gives the engine 50
Gauss-Seidel sweeps, so the joint limits the falling humanoid reaches (3 limit rows at step 5)
are solved as far as MuJoCo's. The start is airborne for 9 env steps (45 substeps: the feet
touch down at step 10, where the contact models differ: the engine's rigid Coulomb box against
MuJoCo's pyramid, the Ant's caveat), so every observation block and reward term is compared
over those 9 steps. Tolerances: float32 against float64 with coupled limit impulses over 45
substeps; measured max |diff| 2.8e-6 on qpos, 5.8e-5 on qvel, 1.6e-6 on cinert, 4.1e-5 on cvel,
3.6e-6 on qfrc_actuator (forces up to ~100 N m), 2.0e-6 on the reward and on the mass center's
velocity (its float32 position, ~1e-7 m, differenced over dt = 0.015 s), 8e-8 on the positions
in infos; the bounds are 3-6x those.
"""

import numpy as np
import pytest

import warpphys as wpp

gym = pytest.importorskip("gymnasium")
mujoco = pytest.importorskip("mujoco")
pytest.importorskip("imageio")

import warpphys.envs as E

# (name, size, tolerance) of Gymnasium v5's observation blocks, in order.
BLOCKS = (("qpos[2:]", 22, 1e-5), ("qvel", 23, 2.5e-4), ("cinert[1:]", 130, 1e-5), ("cvel[1:]", 78, 2e-4),
          ("qfrc_actuator[6:]", 17, 1.5e-5), ("cfrc_ext[1:]", 78, 0.0))


@pytest.fixture(scope="module")
def pair():
    env = E.make_vec("Humanoid-v5", 2, seed=0, backend=E.ArrayBackend.NUMPY,
                     solver_config=wpp.SolverConfig(solver=wpp.SolverType.REDUCED, iterations=50))
    g = gym.make("Humanoid-v5")
    g.reset(seed=1)
    g.unwrapped.model.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    return env, g


def test_layout_kwargs_and_spaces(pair):
    env, g = pair
    assert env.single_observation_space.shape == g.observation_space.shape == (348,)
    assert sum(n for _, n, _ in BLOCKS) == 348
    assert env.single_action_space.shape == (17,)
    np.testing.assert_array_equal(env.single_action_space.low, g.action_space.low)  # ctrlrange -0.4 .. 0.4
    assert env.dt == pytest.approx(g.unwrapped.dt) == pytest.approx(0.015)
    assert E.TASKS["Humanoid-v5"].kwargs["contact_cost_weight"] == 5e-7
    small = E.make_vec("Humanoid-v5", 1, seed=0, include_cinert_in_observation=False,
                       include_cvel_in_observation=False, include_qfrc_actuator_in_observation=False,
                       include_cfrc_ext_in_observation=False, exclude_current_positions_from_observation=False)
    assert small.single_observation_space.shape == (24 + 23,)


def test_reset_observation_matches_gymnasium(pair):
    """After a reset (mj_resetData, then set_state's mj_forward): cinert and cvel of the reset
    state, qfrc_actuator zero (ctrl zeroed) and cfrc_ext zero, as Gymnasium's."""
    env, g = pair
    obs, _ = env.reset(seed=4)
    u = g.unwrapped
    g.reset(seed=1)
    from warpphys.tree import joint_q_to_qpos

    qpos = joint_q_to_qpos(env.mjmodel, env.state.joint_q.numpy().astype(np.float64))
    u.set_state(qpos[0], env.state.joint_qd.numpy()[0].astype(np.float64))
    ref = u._get_obs()
    np.testing.assert_allclose(obs[0], ref, atol=2e-6, rtol=0)
    assert np.abs(obs[0, 22 + 23 + 130 + 78:]).max() == 0.0  # qfrc_actuator, cfrc_ext


def _airborne_steps(env, g, steps, seed):
    """Step the env and Gymnasium's with the same random actions; assert no contact and no
    termination in either and every observation block within its bound; yield (obs, reward,
    info, Gymnasium's reward, Gymnasium's info) of each step."""
    u = g.unwrapped
    rng = np.random.default_rng(seed)
    for k in range(steps):
        a = rng.uniform(-0.4, 0.4, 17).astype(np.float32)
        og, rg, teg, _, ig = g.step(a)
        o, r, te, _, info = env.step(np.tile(a, (2, 1)))
        assert u.data.ncon == 0 and not teg and not te.any()
        off = 0
        for name, n, tol in BLOCKS:
            np.testing.assert_allclose(o[0, off:off + n], og[off:off + n], atol=tol, rtol=0,
                                       err_msg=f"step {k} {name}")
            off += n
        yield o, r, info, rg, ig


def test_airborne_steps_match_gymnasium(pair):
    env, g = pair
    g.reset(seed=1)
    u = g.unwrapped
    env.reset(seed=0)
    env.set_state(np.tile(u.data.qpos, (2, 1)), np.tile(u.data.qvel, (2, 1)))
    for k, (o, r, info, rg, ig) in enumerate(_airborne_steps(env, g, 9, seed=0)):
        np.testing.assert_array_equal(o[0], o[1])
        assert r[0] == pytest.approx(rg, abs=1e-5)
        for key in ("x_position", "y_position", "distance_from_origin", "reward_survive", "reward_ctrl",
                    "reward_contact"):
            assert info[key][0] == pytest.approx(ig[key], abs=5e-7), (k, key)
        for key in ("x_velocity", "y_velocity", "reward_forward"):
            assert info[key][0] == pytest.approx(ig[key], abs=1e-5), (k, key)
    assert 5.0 - r[0] < 0.2  # healthy (z in (1, 2)): 5 per step less small costs


def test_termination_below_healthy_z(pair):
    """Gymnasium's rule: terminated when not 1.0 < qpos[2] < 2.0 (terminate_when_unhealthy)."""
    env, _ = pair
    env.reset(seed=0)
    qpos = np.tile(env.mjmodel.qpos0, (2, 1))
    qpos[0, 2] = 2.5  # world 0 above the range (airborne), world 1 at the model's 1.4
    env.set_state(qpos, np.zeros((2, env.mjmodel.nv)))
    _, _, te, _, info = env.step(np.zeros((2, 17), np.float32))
    assert te.tolist() == [True, False]
    assert info["reward_survive"].tolist() == [0.0, 5.0]


def test_contact_forces_carry_the_weight_lying_down():
    """cfrc_ext on the ground: with zero actions (and no termination) the humanoid falls and
    lies still by 400 env steps (6 s); its contact forces then sum to the weight M g upward
    (static equilibrium: measured 413.18 N against 413.16 N; bound 0.5%, the residual creep's
    share) with a horizontal sum under 1% of it, and the contact cost is contact_cost_weight
    sum cfrc_ext^2 of those forces (5e-7; clip range (-inf, 10)). (The fall ends in slips:
    MuJoCo's vertical sum is 402-416 N up to step 175 and 413.17-413.31 N from 200 on; ours,
    with the soft pyramid, 406 and 482 N at steps 225 and 250, 413.09-413.22 N from 275 on but
    417 N at 325, 413.16-413.18 N from 350 on.)"""
    env = E.make_vec("Humanoid-v5", 2, seed=0, backend=E.ArrayBackend.NUMPY, reset_noise_scale=0.0,
                     terminate_when_unhealthy=False)
    env.reset()
    for _ in range(400):
        *_, info = env.step(np.zeros((2, 17), np.float32))
    weight = float(env.mjmodel.body_mass.sum()) * 9.81
    c = env.arrays.cfrc.numpy()[0]
    assert c[:, 5].sum() == pytest.approx(weight, rel=5e-3)
    assert np.abs(c[:, 3:5].sum(0)).max() < 0.01 * weight
    expect = 5e-7 * float(np.sum(c.astype(np.float64) ** 2))
    assert -info["reward_contact"][0] == pytest.approx(expect, rel=1e-5) and expect > 0.0


def test_humanoid_standup_airborne_matches_gymnasium():
    """HumanoidStandup-v5: Humanoid-v5's 348 observations and its own reward, (qpos[2] / the model
    timestep) - 0.1 |ctrl|^2 - clip(0.5e-6 |cfrc_ext|^2, 10) + 1, never terminated. Lifted 1.5 m
    off the floor and started once its hands have left its thighs (no contact, as the Humanoid
    test above), 5 env steps of
    random actions match Gymnasium's, same bounds as above; the reward's height term is 1 / 0.003
    x qpos[2] (MuJoCo's timestep), so its bound scales with it."""
    env = E.make_vec("HumanoidStandup-v5", 2, seed=0, backend=E.ArrayBackend.NUMPY,
                     solver_config=wpp.SolverConfig(solver=wpp.SolverType.REDUCED, iterations=50))
    g = gym.make("HumanoidStandup-v5")
    g.reset(seed=1)
    u = g.unwrapped
    u.model.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    assert env.single_observation_space.shape == g.observation_space.shape == (348,)
    qpos = u.data.qpos.copy()
    qpos[2] += 1.5
    u.set_state(qpos, u.data.qvel.copy())
    # Its lying pose rests the hands on the thighs (self-contacts, where the contact models
    # differ): let Gymnasium's fall run until they part, then start both from that state.
    while u.data.ncon:
        g.step(np.zeros(17))
    env.reset(seed=0)
    env.set_state(np.tile(u.data.qpos, (2, 1)), np.tile(u.data.qvel, (2, 1)))
    for k, (o, r, info, rg, ig) in enumerate(_airborne_steps(env, g, 5, seed=3)):
        assert r[0] == pytest.approx(rg, abs=1e-5 * abs(rg)), (k, r[0], rg)
        for key in ("x_position", "y_position", "z_distance_from_origin", "reward_quadctrl", "reward_impact"):
            assert info[key][0] == pytest.approx(ig[key], abs=5e-7), (k, key)
        assert info["reward_linup"][0] == pytest.approx(ig["reward_linup"], abs=1e-5 * abs(ig["reward_linup"]))
