"""warpphys.envs: Gymnasium VectorEnv conventions, Gymnasium's v5 tasks as the oracle, masked
resets and determinism.

Oracle tolerances: the engine is float32 and steps the same semi-implicit Euler MuJoCo does, so
on contact-free models the states agree to float32 rounding amplified over a few steps
(measured: <= 1.3e-6 on these observations over 10 steps); 1e-5 leaves margin. The pendulum
models ask for RK4, which the engine steps as Euler, so those comparisons switch the Gymnasium
env's MuJoCo model to Euler (the task definitions, not the integrator, are what is compared).
"""

import numpy as np
import pytest
import warp as wp

from warpphys.errors import WarpphysError
from warpphys.solver import SolverConfig
from warpphys.types import SolverType

gym = pytest.importorskip("gymnasium")
mujoco = pytest.importorskip("mujoco")
pytest.importorskip("imageio")  # gymnasium's MuJoCo envs import it (gymnasium[mujoco])

import warpphys.envs as E

TOL = 1e-5


def make(env_id, n, **kw):
    kw.setdefault("backend", E.ArrayBackend.NUMPY)
    return E.make_vec(env_id, n, **kw)


@pytest.fixture(scope="module")
def pendulum():
    return make("InvertedPendulum-v5", 4, seed=11)


def gym_env(env_id, seed, euler=False):
    g = gym.make(env_id)
    g.reset(seed=seed)
    if euler:
        g.unwrapped.model.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    return g


def start_from(env, g):
    """Put every world of ``env`` in the Gymnasium env's current state."""
    u = g.unwrapped
    n = env.num_envs
    env.set_state(np.tile(u.data.qpos, (n, 1)), np.tile(u.data.qvel, (n, 1)))


# -- API conformance ---------------------------------------------------------------------------

def test_spaces_shapes_dtypes(pendulum):
    env = pendulum
    g = gym.make("InvertedPendulum-v5")
    assert isinstance(env, gym.vector.VectorEnv)
    assert env.single_observation_space.shape == g.observation_space.shape == (4,)
    assert env.single_action_space.shape == g.action_space.shape == (1,)
    np.testing.assert_array_equal(env.single_action_space.low, g.action_space.low)  # ctrlrange -3..3
    np.testing.assert_array_equal(env.single_action_space.high, [3.0])
    assert env.observation_space.shape == (4, 4) and env.action_space.shape == (4, 1)
    assert env.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    assert env.dt == pytest.approx(g.unwrapped.dt) == pytest.approx(0.04)
    obs, infos = env.reset(seed=3)
    assert obs.dtype == np.float32 and obs.shape == (4, 4) and infos == {}
    assert env.observation_space.contains(obs)
    o, r, te, tr, info = env.step(env.action_space.sample() * 0.0)
    assert o.shape == (4, 4) and r.shape == (4,) and r.dtype == np.float32
    assert te.dtype == np.bool_ and tr.dtype == np.bool_ and te.shape == tr.shape == (4,)
    np.testing.assert_array_equal(r, 1.0)  # upright, alive: reward_survive 1
    np.testing.assert_array_equal(info["reward_survive"], 1.0)
    assert info["_reward_survive"].all()


def test_numpy_views_are_the_engine_buffers(pendulum):
    env = pendulum
    obs, _ = env.reset(seed=5)
    # Zero copy on CPU: the returned array is a view of the Warp buffer.
    view = env.arrays.obs.numpy()
    assert np.shares_memory(obs, view)
    w = make("InvertedPendulum-v5", 4, seed=5, backend=E.ArrayBackend.WARP)
    ow, _ = w.reset(seed=5)
    assert isinstance(ow, wp.array)
    np.testing.assert_array_equal(ow.numpy(), obs)


@pytest.mark.parametrize("lib", ["torch", "jax"])
def test_dlpack_views_share_memory(lib):
    pytest.importorskip(lib)
    env = make("InvertedPendulum-v5", 2, seed=1, backend=E.ArrayBackend[lib.upper()])
    obs, _ = env.reset()
    if lib == "torch":
        obs[0, 0] = 123.0  # write through torch, read through the engine's array
        assert env.arrays.obs.numpy()[0, 0] == 123.0
    else:
        import jax.dlpack  # noqa: F401

        np.testing.assert_array_equal(np.asarray(obs), env.arrays.obs.numpy())


def test_next_step_autoreset():
    env = make("InvertedPendulum-v5", 3, seed=2)
    env.reset()
    push = np.array([[3.0], [0.0], [0.0]], np.float32)  # full force tips world 0's pole over
    for k in range(30):
        o, r, te, tr, _ = env.step(push)
        if te[0]:
            break
    assert te[0] and not te[1:].any(), "world 0 should terminate (|pole angle| > 0.2) within 30 steps"
    assert abs(o[0, 1]) > 0.2 and r[0] == 0.0  # Gymnasium: reward = int(not terminated)
    kept = env.state.joint_q.numpy()[1:].copy()
    o, r, te, tr, _ = env.step(push)
    # The step after termination resets world 0: reward 0, not done, reset observation
    # (init_qpos + U(-0.01, 0.01), init_qvel + U(-0.01, 0.01)), its action ignored.
    assert r[0] == 0.0 and not te[0] and not tr[0]
    assert np.abs(o[0]).max() <= 0.01
    assert env.arrays.elapsed.numpy()[0] == 0
    # The same reset state as a masked reset of episode 1 of world 0 from the same seed.
    ref = make("InvertedPendulum-v5", 3, seed=2)
    ref.reset()
    ro, _ = ref.reset(options={"reset_mask": np.array([True, False, False])})
    np.testing.assert_array_equal(o[0], ro[0])
    assert not np.array_equal(env.state.joint_q.numpy()[1:], kept)  # the others stepped


def test_truncation_at_max_episode_steps():
    env = make("InvertedPendulum-v5", 2, seed=4, max_episode_steps=3)
    env.reset()
    a = np.zeros((2, 1), np.float32)
    flags = [env.step(a)[3].copy() for _ in range(4)]
    np.testing.assert_array_equal([f.all() for f in flags], [False, False, True, False])
    assert env.arrays.elapsed.numpy().tolist() == [0, 0]  # step 4 was the autoreset


def test_same_step_autoreset_keeps_final_obs():
    env = make("InvertedPendulum-v5", 2, seed=4, max_episode_steps=2, autoreset_mode=E.AutoresetMode.SAME_STEP)
    env.reset()
    a = np.zeros((2, 1), np.float32)
    env.step(a)
    before = env.state.joint_q.numpy().copy()
    o, r, _te, tr, info = env.step(a)
    assert tr.all() and info["_final_obs"].all()
    # final_obs continues the trajectory (qpos moved from the previous state), obs is the reset.
    assert np.abs(info["final_obs"][:, :2] - before).max() < 0.05
    assert np.abs(o).max() <= 0.01 and np.array_equal(r, [1.0, 1.0])


# -- masked resets -------------------------------------------------------------------------------

def test_masked_reset_touches_only_masked_worlds(pendulum):
    env = pendulum
    env.reset(seed=9)
    rng = np.random.default_rng(0)
    for _ in range(5):
        env.step(rng.uniform(-1, 1, (4, 1)).astype(np.float32))
    s = env.solver.scratch
    before = {name: a.numpy().copy() for name, a in (("q", env.state.joint_q), ("qd", env.state.joint_qd),
                                                      ("obs", env.arrays.obs), ("body_q", env.state.body_q),
                                                      ("lam", s.lam))}
    mask = np.array([False, True, False, True])
    mask_dev = wp.array(mask, dtype=wp.bool, device=env.device)  # a device mask: no host sync
    obs, _ = env.reset(options={"reset_mask": mask_dev})
    after = {"q": env.state.joint_q.numpy(), "qd": env.state.joint_qd.numpy(), "obs": obs,
             "body_q": env.state.body_q.numpy(), "lam": s.lam.numpy()}
    for name in before:
        np.testing.assert_array_equal(after[name][~mask], before[name][~mask], err_msg=name)
    q0 = env.mjmodel.qpos0
    assert np.abs(after["q"][mask] - q0).max() <= 0.01 and np.abs(after["qd"][mask]).max() <= 0.01
    assert not np.array_equal(after["q"][mask], before["q"][mask])
    np.testing.assert_array_equal(after["obs"][mask], np.concatenate([after["q"], after["qd"]], 1)[mask])
    np.testing.assert_array_equal(after["lam"][mask], 0.0)


# -- determinism --------------------------------------------------------------------------------

def rollout(env, actions, seed):
    env.reset(seed=seed)
    out = []
    for a in actions:
        o, r, te, tr, _ = env.step(a[:env.num_envs])
        out.append((o.copy(), r.copy(), te.copy(), tr.copy()))
    return out


def test_determinism_runs_and_world_counts():
    rng = np.random.default_rng(1)
    actions = rng.uniform(-3, 3, (40, 32, 1)).astype(np.float32)  # terminations and autoresets
    small = make("InvertedPendulum-v5", 3)
    big = make("InvertedPendulum-v5", 32)  # 32 worlds x 2 steps: the solver splits over threads
    a1, a2 = rollout(small, actions, 21), rollout(small, actions, 21)
    b = rollout(big, actions, 21)
    assert sum(int(x[2].sum()) for x in a1) > 0, "the rollout should include terminations"
    for x, y, z in zip(a1, a2, b):
        for k in range(4):
            np.testing.assert_array_equal(x[k], y[k])  # two runs
            np.testing.assert_array_equal(x[k], z[k][:3])  # 3 worlds vs the first 3 of 32


_DIGEST_SCRIPT = """
import hashlib, numpy as np, warpphys.envs as E
env = E.make_vec("InvertedPendulum-v5", 4, seed=21, backend=E.ArrayBackend.NUMPY)
env.reset()
h = hashlib.sha256()
rng = np.random.default_rng(5)
for _ in range(30):
    o, r, te, tr, _ = env.step(rng.uniform(-3, 3, (4, 1)).astype(np.float32))
    for x in (o, r, te, tr):
        h.update(np.ascontiguousarray(x).tobytes())
print(h.hexdigest())
"""


def test_determinism_across_processes():
    import subprocess
    import sys

    runs = [subprocess.run([sys.executable, "-c", _DIGEST_SCRIPT], capture_output=True, text=True, check=True,
                           timeout=300).stdout.split()[-1] for _ in range(2)]
    assert runs[0] == runs[1] and len(runs[0]) == 64


def test_trajectory_does_not_depend_on_world_index():
    env = make("InvertedPendulum-v5", 6, seed=3)
    env.reset()
    q = env.state.joint_q.numpy()
    qd = env.state.joint_qd.numpy()
    env.set_state(np.repeat(q[:1], 6, 0), np.repeat(qd[:1], 6, 0))
    rng = np.random.default_rng(2)
    for k in range(12):  # the unstable pole falls at step 13
        o, _r, te, *_ = env.step(np.repeat(rng.uniform(-0.2, 0.2, (1, 1)), 6, 0).astype(np.float32))
        assert not te.any(), k  # (an autoreset would draw each world's own noise)
        for w in range(1, 6):
            np.testing.assert_array_equal(o[w], o[0])


# -- Gymnasium as the oracle --------------------------------------------------------------------

@pytest.mark.parametrize("env_id,steps,scale", [("InvertedPendulum-v5", 10, 0.3), ("InvertedDoublePendulum-v5", 10, 0.3)])
def test_contact_free_tasks_match_gymnasium(env_id, steps, scale):
    g = gym_env(env_id, seed=3, euler=True)
    env = make(env_id, 2, seed=0)
    env.reset()
    start_from(env, g)
    rng = np.random.default_rng(0)
    for k in range(steps):
        a = (scale * rng.uniform(g.action_space.low, g.action_space.high)).astype(np.float32)
        og, rg, teg, _, ig = g.step(a)
        o, r, te, _, info = env.step(np.tile(a, (2, 1)))
        np.testing.assert_allclose(o[0], og, atol=TOL, rtol=0, err_msg=f"step {k}")
        assert abs(r[0] - rg) <= TOL * max(1.0, abs(rg)), (k, r[0], rg)
        assert te[0] == teg
        for name in ("reward_survive", "distance_penalty", "velocity_penalty"):
            if name in ig:
                assert abs(info[name][0] - ig[name]) <= TOL * max(1.0, abs(ig[name])), name


def test_double_pendulum_limit_force_matches_gymnasium():
    """The last observation entry is qfrc_constraint[0] clipped to +-10: drive the cart into its
    slider limit (range 1, margin 0.01) and compare the raw constraint force with MuJoCo's.
    Tolerance: the engine runs 4 Gauss-Seidel sweeps on the soft limit row where MuJoCo solves
    it exactly; measured 1.0% at the impact step, 2e-5 relative once the cart rests on it."""
    g = gym_env("InvertedDoublePendulum-v5", seed=3, euler=True)
    u = g.unwrapped
    qpos = u.data.qpos.copy()
    qpos[0] = 0.9
    u.set_state(qpos, np.array([3.0, 0.0, 0.0]))
    env = make("InvertedDoublePendulum-v5", 2, seed=0)
    env.reset()
    start_from(env, g)
    a = np.ones(1, np.float32)
    for k in range(4):  # the poles fall (tip below 1 m) at step 3
        og, rg, teg, *_ = g.step(a)
        o, r, te, *_ = env.step(np.tile(a, (2, 1)))
        f, fg = env.arrays.qfrc_constraint0.numpy()[0], u.data.qfrc_constraint[0]
        assert fg < -300.0 and o[0, -1] == og[-1] == -10.0
        assert abs(f - fg) <= (0.015 if k == 0 else 1e-3) * abs(fg), (k, f, fg)
        assert te[0] == teg and abs(r[0] - rg) <= 1e-3 * abs(rg)
        np.testing.assert_allclose(o[0], og, atol=2e-3 if k == 0 else 5e-4, rtol=0)
    assert teg


def test_half_cheetah_matches_gymnasium():
    """Airborne (the cheetah lifted 0.3 m: no contact in either engine for 3 steps), the
    actuated chain steps as MuJoCo's Euler to float32. On the ground MuJoCo's soft contacts
    differ from the engine's rigid ones (README: contacts keep the engine's model; measured:
    joint velocities up to ~1 rad/s apart within 2 steps of touchdown), so there the
    observation layout and the reward formula are checked on the engine's own state."""
    g = gym_env("HalfCheetah-v5", seed=3)
    env = make("HalfCheetah-v5", 2, seed=0)
    env.reset()
    u = g.unwrapped
    qpos = u.data.qpos.copy()
    qpos[1] += 0.3
    u.set_state(qpos, u.data.qvel.copy())
    start_from(env, g)
    rng = np.random.default_rng(0)
    for k in range(10):
        a = (0.3 * rng.uniform(-1, 1, 6)).astype(np.float32)
        x_before = float(env.state.joint_q.numpy()[0, 0])
        og, rg, *_ = g.step(a)
        o, r, te, _tr, info = env.step(np.tile(a, (2, 1)))
        q = env.state.joint_q.numpy()[0]
        qd = env.state.joint_qd.numpy()[0]
        # Layout: qpos[1:] then qvel; reward = (x after - x before) / dt - 0.1 |a|^2.
        np.testing.assert_array_equal(o[0], np.concatenate([q[1:], qd]).astype(np.float32))
        expect = (q[0] - x_before) / env.dt - 0.1 * float(np.sum(a.astype(np.float64) ** 2))
        assert abs(r[0] - expect) <= 1e-4, (k, r[0], expect)
        assert abs(info["x_velocity"][0] - (q[0] - x_before) / env.dt) <= 1e-4
        assert not te.any()
        if k < 3:
            assert u.data.ncon == 0 and env.solver.scratch.contact_count.numpy()[0] == 0, k
            np.testing.assert_allclose(o[0], og, atol=TOL, rtol=0, err_msg=f"step {k}")
            assert abs(r[0] - rg) <= TOL * max(1.0, abs(rg)), (k, r[0], rg)


@pytest.mark.parametrize("env_id,bad_angle,bad_z", [("Hopper-v5", 0.3, -0.6), ("Walker2d-v5", 1.2, -0.5)])
def test_termination_rules_match_gymnasium(env_id, bad_angle, bad_z):
    """Healthy, torso angle qpos[2] past its range (Hopper 0.2, Walker2d 1.0 rad), height
    qpos[1] below its range (from the initial 1.25 m: Hopper 0.7, Walker2d 0.8): terminated and
    reward_survive as Gymnasium's step gives them."""
    g = gym_env(env_id, seed=0)
    env = make(env_id, 3, seed=0)
    env.reset()
    u = g.unwrapped
    base = u.data.qpos.copy()
    da, dz = np.zeros_like(base), np.zeros_like(base)
    da[2], dz[1] = bad_angle, bad_z
    cases = [base, base + da, base + dz]
    env.set_state(np.stack(cases), np.zeros((3, u.model.nv)))
    a = np.zeros(u.model.nu, np.float32)
    _o, _r, te, _tr, info = env.step(np.tile(a, (3, 1)))
    for w, qpos in enumerate(cases):
        u.set_state(qpos, np.zeros(u.model.nv))
        _, _rg, teg, _, ig = g.step(a)
        assert te[w] == teg, w
        assert info["reward_survive"][w] == ig["reward_survive"], w
    assert te.tolist() == [False, True, True]


def test_ant_observation_layout():
    g = gym.make("Ant-v5")
    og, _ = g.reset(seed=0)
    env = make("Ant-v5", 2, seed=0)
    obs, _ = env.reset()
    assert obs.shape == (2,) + og.shape == (2, 105)  # 13 qpos + 14 qvel + 13 bodies x 6 cfrc_ext
    np.testing.assert_array_equal(obs[:, 27:], 0.0)  # cfrc_ext is zero after a reset in Gymnasium too
    o, _r, _te, _tr, _info = env.step(np.zeros((2, 8), np.float32))
    assert np.isfinite(o).all() and np.abs(o[:, 27:]).max() <= 1.0  # contact_force_range clip
    assert E.make_vec("Ant-v5", 1, include_cfrc_ext_in_observation=False).single_observation_space.shape == (27,)


def test_ant_contact_forces_carry_its_weight():
    """cfrc_ext semantics ([torque, force] on each body, about the subtree COM): standing (60
    zero-action steps from the noiseless start, then 40 more), the contact forces sum to the
    weight M g upward and their torques about the COM cancel (static equilibrium), as MuJoCo's
    do. The legs still creep as MuJoCo's do (|qvel| 0.01-0.02 rad/s, MuJoCo's 0.016-0.019), and
    one step's sum carries the Gauss-Seidel sweep's impulse chatter (measured up to 0.023 N m at
    step 60), so equilibrium is asserted on the mean over the 40 steps (0.4 s; measured 0.0016 N
    m, MuJoCo's 1e-6). Tolerance: 1% of the weight, and 0.02 N m (the weight times a 2 mm
    lever)."""
    env = make("Ant-v5", 2, seed=0, reset_noise_scale=0.0)
    env.reset()
    g = gym.make("Ant-v5", reset_noise_scale=0.0)
    g.reset(seed=0)
    ours, theirs = [], []
    for k in range(100):
        _o, _r, _te, _tr, info = env.step(np.zeros((2, 8), np.float32))
        *_, _ig = g.step(np.zeros(8))
        if k >= 60:
            ours.append(env.arrays.cfrc.numpy()[0].copy())
            theirs.append(g.unwrapped.data.cfrc_ext[1:].copy())
    weight = float(env.mjmodel.body_mass.sum()) * 9.81
    for c in (np.mean(ours, axis=0), np.mean(theirs, axis=0)):
        np.testing.assert_allclose(c[:, 3:].sum(0), [0.0, 0.0, weight], atol=0.01 * weight)
        np.testing.assert_allclose(c[:, :3].sum(0), 0.0, atol=0.02)
    # The contact cost is 5e-4 sum(clip(cfrc_ext, -1, 1)^2) of the last step's forces.
    expect = 5e-4 * float(np.sum(np.clip(env.arrays.cfrc.numpy()[0], -1.0, 1.0) ** 2))
    assert abs(-info["reward_contact"][0] - expect) <= 1e-7 and expect > 0.0


# -- per-world randomization ----------------------------------------------------------------------

def test_randomization_matches_mujoco_with_those_parameters():
    """Randomized world 0 steps as MuJoCo's pendulum with the drawn factors applied to its
    masses, inertias, damping, gain and gravity (Euler, float32 tolerance); world 1 (masked
    out) keeps its parameters bitwise."""
    g = gym_env("InvertedPendulum-v5", seed=1, euler=True)
    env = make("InvertedPendulum-v5", 3, seed=0)
    env.reset()
    start_from(env, g)
    ma = env.model.arrays
    before = [a.numpy().copy() for a in (ma.body_inv_mass, ma.body_inertia, ma.body_inv_inertia, ma.gravity,
                                         env.model.tree.arrays.dof_damping, env.model.tree.arrays.act_gain)]
    kw = {"mass_scale": (0.5, 1.5), "damping_scale": (0.5, 2.0), "actuator_gain_scale": (0.5, 1.5),
              "gravity_scale": (0.5, 1.5), "mask": np.array([True, False, True])}
    env.randomize(seed=5, **kw)
    after = [a.numpy().copy() for a in (ma.body_inv_mass, ma.body_inertia, ma.body_inv_inertia, ma.gravity,
                                        env.model.tree.arrays.dof_damping, env.model.tree.arrays.act_gain)]
    for x, y in zip(before, after):
        np.testing.assert_array_equal(x[1], y[1])
        assert not np.array_equal(x[0], y[0])
    f = env.randomization
    assert f["gravity"][1] == 1.0 and 0.5 <= f["gravity"][0] <= 1.5 and f["gravity"][0] != f["gravity"][2]
    # Derived quantities follow (float32): 1 / mass and the inverse inertia.
    mass = env.model.body_mass.numpy()[0]
    np.testing.assert_allclose(after[0][0], 1.0 / mass, rtol=1e-6)
    np.testing.assert_allclose(np.einsum("bij,bjk->bik", after[1][0], after[2][0]), np.tile(np.eye(3), (2, 1, 1)),
                               atol=1e-5)
    env.randomize(seed=5, **kw)  # factors scale the nominal values: no compounding
    np.testing.assert_array_equal(ma.body_inv_mass.numpy(), after[0])
    # MuJoCo with world 0's factors.
    u = g.unwrapped
    fm = f["mass"][0].astype(np.float64)
    u.model.body_mass[1:] *= fm
    u.model.body_inertia[1:] *= fm[:, None]
    u.model.dof_damping[:] *= f["damping"][0]
    u.model.actuator_gainprm[:, 0] *= f["actuator_gain"][0]
    u.model.opt.gravity[:] *= f["gravity"][0]
    rng = np.random.default_rng(3)
    for k in range(6):  # (the pole passes 0.2 rad at step 7)
        a = (0.2 * rng.uniform(-3, 3, 1)).astype(np.float32)
        og, _, teg, *_ = g.step(a)
        o, _, te, *_ = env.step(np.tile(a, (3, 1)))
        assert not teg and not te[0]
        np.testing.assert_allclose(o[0], og, atol=TOL, rtol=0, err_msg=f"step {k}")


# -- bad input ------------------------------------------------------------------------------------

def test_bad_input_is_one_line(pendulum):
    with pytest.raises(WarpphysError, match="unknown env_id 'Pendulum-v9'"):
        E.make_vec("Pendulum-v9", 2)
    with pytest.raises(WarpphysError, match="unknown keyword 'ctrl_weight'.*reset_noise_scale"):
        E.make_vec("InvertedPendulum-v5", 2, ctrl_weight=1.0)
    with pytest.raises(WarpphysError, match="'render_mode' is not supported"):
        E.make_vec("InvertedPendulum-v5", 2, render_mode="human")
    pendulum.reset(seed=0)
    with pytest.raises(WarpphysError, match=r"actions must have shape \(4, 1\), got \(4, 2\)"):
        pendulum.step(np.zeros((4, 2)))
    with pytest.raises(WarpphysError, match="seed must be an int"):
        pendulum.reset(seed=[1, 2, 3, 4])


def test_fallback_box_sampling():
    box = E.Box(np.full(3, -2.0, np.float32), np.full(3, 1.0, np.float32), (3,), np.dtype(np.float32))
    x = np.stack([box.sample(np.random.default_rng(i)) for i in range(200)])
    assert x.dtype == np.float32 and x.min() >= -2.0 and x.max() <= 1.0 and box.contains(x[0])
    assert abs(x.mean() + 0.5) < 0.15  # uniform on [-2, 1]: mean -0.5, sd of the mean 0.87 / sqrt(600)


def test_swimmer_matches_gymnasium():
    """Swimmer-v5 (fluid forces, no contacts, no termination): from Gymnasium's own reset, 20
    steps of random actions give Gymnasium's observations (qpos[2:], qvel), rewards
    ((x after - x before) / dt - 1e-4 |a|^2) and info terms (positions, velocities, distance from
    the origin, reward parts) to float32 rounding (TOL); the swimmer moved more than 1 cm."""
    g = gym_env("Swimmer-v5", seed=4, euler=True)  # its model asks for RK4: module doc
    env = make("Swimmer-v5", 2, seed=0)
    env.reset()
    start_from(env, g)
    assert env.single_observation_space.shape == g.observation_space.shape == (8,)
    u = g.unwrapped
    x0 = u.data.qpos[:2].copy()
    rng = np.random.default_rng(1)
    for k in range(20):
        a = rng.uniform(-1, 1, 2).astype(np.float32)
        og, rg, teg, _, ig = g.step(a)
        o, r, te, _tr, info = env.step(np.tile(a, (2, 1)))
        np.testing.assert_allclose(o[0], og, atol=TOL, rtol=0, err_msg=f"step {k}")
        np.testing.assert_array_equal(o[0], o[1])
        assert abs(r[0] - rg) <= TOL * max(1.0, abs(rg)), (k, r[0], rg)
        for key in ("x_position", "y_position", "distance_from_origin", "x_velocity", "y_velocity",
                    "reward_forward", "reward_ctrl"):
            assert abs(info[key][0] - ig[key]) <= TOL * max(1.0, abs(ig[key])), (k, key, info[key][0], ig[key])
        assert not te.any() and not teg
    assert np.abs(u.data.qpos[:2] - x0).max() > 0.01


def assert_truncates_at(env, steps):
    """Every world of a fresh reset truncates at exactly ``steps`` (TimeLimit), not before."""
    zero = np.zeros((env.num_envs, env.single_action_space.shape[0]), np.float32)
    for k in range(steps):
        *_, tr, _ = env.step(zero)
        assert tr.all() if k == steps - 1 else not tr.any(), k


def test_reacher_matches_gymnasium():
    """Reacher-v5: from Gymnasium's own reset (its goal), 20 steps of random actions give its
    observations (cos / sin of the arm, the target, the arm's velocities, fingertip - target from
    MuJoCo's post-step xpos), rewards (-|fingertip - target| - |a|^2, after the step as in v5)
    and info terms to float32 rounding (TOL; its RK4 switched to Euler). Our own resets put the
    goal in the 0.2 m disc at rest (200 worlds) and truncate at Gymnasium's 50 steps."""
    g = gym_env("Reacher-v5", seed=2, euler=True)
    env = make("Reacher-v5", 2, seed=0)
    env.reset()
    start_from(env, g)
    assert env.single_observation_space.shape == g.observation_space.shape == (10,)
    rng = np.random.default_rng(2)
    for k in range(20):
        a = rng.uniform(-1, 1, 2).astype(np.float32)
        og, rg, _, _, ig = g.step(a)
        o, r, te, tr, info = env.step(np.tile(a, (2, 1)))
        np.testing.assert_allclose(o[0], og, atol=TOL, rtol=0, err_msg=f"step {k}")
        assert abs(r[0] - rg) <= TOL * max(1.0, abs(rg)), (k, r[0], rg)
        for key in ("reward_dist", "reward_ctrl"):
            assert abs(info[key][0] - ig[key]) <= TOL * max(1.0, abs(ig[key])), (k, key)
        assert not te.any() and not tr.any()
    many = make("Reacher-v5", 200, seed=5)
    obs, _ = many.reset()
    q, qd = many.state.joint_q.numpy(), many.state.joint_qd.numpy()
    goal = q[:, 2:4]
    assert (np.linalg.norm(goal, axis=1) < 0.2).all() and np.abs(goal).max() > 0.1
    np.testing.assert_array_equal(qd[:, 2:], 0.0)
    assert np.abs(qd[:, :2]).max() <= 0.005 and np.abs(q[:, :2]).max() <= 0.1
    np.testing.assert_array_equal(obs[:, 4:6], goal)
    assert_truncates_at(many, 50)


def test_pusher_matches_gymnasium():
    """Pusher-v5: from Gymnasium's own reset, 10 steps of random actions (its model is Euler).
    The arm swings in free space while the object rests on the table (a soft contact in both
    engines), so the 23 observations (qpos[:7], qvel[:7], the xpos of tips_arm, object and goal)
    and the rewards (-0.5 |object - tips_arm| - |object - goal| - 0.1 |a|^2, after the step) equal
    Gymnasium's to float32 rounding (TOL; measured 5.3e-7, the object 1.5e-8, rewards 1.3e-7).
    Our resets: the goal at the origin, the object in its box farther than 0.17 m from it, at
    rest; episodes truncate at Gymnasium's 100 steps."""
    g = gym_env("Pusher-v5", seed=6)
    env = make("Pusher-v5", 2, seed=0)
    env.reset()
    start_from(env, g)
    assert env.single_observation_space.shape == g.observation_space.shape == (23,)
    rng = np.random.default_rng(4)
    for k in range(10):
        a = (0.5 * rng.uniform(-2, 2, 7)).astype(np.float32)
        og, rg, _, _, ig = g.step(a)
        o, r, te, tr, info = env.step(np.tile(a, (2, 1)))
        np.testing.assert_allclose(o[0], og, atol=TOL, rtol=0, err_msg=f"step {k}")
        assert abs(r[0] - rg) <= TOL * max(1.0, abs(rg)), (k, r[0], rg)
        for key in ("reward_dist", "reward_ctrl", "reward_near"):
            assert abs(info[key][0] - ig[key]) <= TOL * max(1.0, abs(ig[key])), (k, key)
        assert not te.any() and not tr.any()
    # One world per thread: the reset distribution is the subject, and 200 worlds would otherwise
    # build the Pusher's lane kernel (its cylinder routines in it) in the background, ~45 s of the
    # suite's CI budget for nothing this test reads (lanes are bitwise the same: test_lanes).
    many = make("Pusher-v5", 200, seed=5, solver_config=SolverConfig(solver=SolverType.REDUCED, lanes=1))
    obs, _ = many.reset()
    q, qd = many.state.joint_q.numpy(), many.state.joint_qd.numpy()
    cyl = q[:, -4:-2]
    assert (np.linalg.norm(cyl, axis=1) > 0.17).all() and (cyl[:, 0] <= 0).all() and (np.abs(cyl[:, 1]) <= 0.2).all()
    np.testing.assert_array_equal(q[:, -2:], 0.0)
    np.testing.assert_array_equal(qd[:, -4:], 0.0)
    assert np.abs(qd[:, :7]).max() <= 0.005
    assert_truncates_at(many, 100)
