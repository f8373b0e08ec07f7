"""Per-world friction, center of mass and inertia: Model.set_pair_friction, the batched
environments' randomize(friction_scale=, com_offset=, inertia_scale=).

Each randomized parameter is checked three ways: it changes exactly the worlds it targets (the
others bitwise unchanged), the randomized world steps as a fresh build whose model has that
value (bitwise where the value is exact in float32, else MuJoCo as the oracle within float32
rounding), and MuJoCo on the same model where the physics is checked (a box sliding on a plane
at each world's friction).
"""

import numpy as np
import pytest

import warpphys as wpp
from warpphys.errors import SceneError, WarpphysError

G = 9.81
DT = 0.002
BOX_XML = """
<mujoco>
  <option timestep="{dt}" gravity="0 0 -{g}"/>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1" friction="{mu} 0.005 0.0001"/>
    <body name="box" pos="0 0 0.1">
      <freejoint/>
      <geom name="box" type="box" size="0.1 0.1 0.1" mass="1" friction="{mu} 0.005 0.0001"/>
    </body>
  </worldbody>
</mujoco>
"""


def box_model(worlds, mu=0.5):
    return wpp.load_mjcf(BOX_XML.format(dt=DT, g=G, mu=mu), world_count=worlds, is_xml=True)[0]


def slide(model, v0, settle=250, steps=150, lanes=None, iterations=None):
    """Settle the box on the plane, give it v0 along x, step; returns the (steps, W) x velocity
    (joint_qd[0]) after each step and the final joint_q."""
    s = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED, lanes=lanes, iterations=iterations))
    st, c = model.state(), model.control()
    s.step(st, st, c, DT, steps=settle)
    qd = st.joint_qd.numpy()
    qd[:, 0] = v0
    st.joint_qd.assign(qd)
    out = []
    for _ in range(steps):
        s.step(st, st, c, DT)
        out.append(st.joint_qd.numpy()[:, 0].copy())
    return np.array(out), st.joint_q.numpy().copy()


@pytest.fixture(scope="module")
def box3():
    """Three worlds of the box, world 1 at mu 0.2, worlds 0 and 2 at the file's 0.5."""
    model = box_model(3)
    model.set_pair_friction("floor", "box", 0.2, worlds=[1])
    return model, slide(model, 2.0)


def test_pair_friction_is_per_world(box3):
    model, _ = box3
    mu = model.arrays.pair_mu.numpy()
    assert mu.shape == (3, 1)
    np.testing.assert_array_equal(mu[:, 0], np.float32([0.5, 0.2, 0.5]))


def mujoco_slide(mu, v0, settle=250, steps=150):
    """The same slide in MuJoCo: (steps,) x velocity after each step."""
    import mujoco

    m = mujoco.MjModel.from_xml_string(BOX_XML.format(dt=DT, g=G, mu=mu))
    d = mujoco.MjData(m)
    for _ in range(settle):
        mujoco.mj_step(m, d)
    d.qvel[0] = v0
    out = []
    for _ in range(steps):
        mujoco.mj_step(m, d)
        out.append(d.qvel[0])
    return np.array(out)


def test_sliding_box_decelerates_as_mujocos_pyramid():
    """A per-world friction acts as that friction: the box slides on the plane at mu 0.5 in world
    0 and, set per world, mu 0.2 in world 1, and each world's x velocity follows MuJoCo's at that
    friction (the file edited) step by step. Not exactly the Coulomb closed form v0 - mu g t:
    MuJoCo's pyramidal cone decelerates this box at 5.240 m/s^2 where mu g = 4.905 (mu 0.5) and
    1.922 where mu g = 1.962 (mu 0.2). With a converged solve (100 sweeps: the default 4 left
    0.15 m/s at mu 0.5, 20 sweeps 7.8e-5) the velocities agree within 1e-4 m/s over 150 steps
    (measured 6e-6 at mu 0.5; float32 velocities of 2 m/s) and the slopes within 1e-4 relative."""
    model = box_model(2)
    model.set_pair_friction("floor", "box", 0.2, worlds=[1])
    v, _ = slide(model, 2.0, iterations=100)
    for w, mu in ((0, 0.5), (1, 0.2)):
        ref = mujoco_slide(mu, 2.0)
        err = float(np.abs(v[:, w] - ref).max())
        a, a_ref = (v[10, w] - v[110, w]) / (100 * DT), (ref[10] - ref[110]) / (100 * DT)
        print("mu", mu, "max |v - MuJoCo|", err, "decel", a, "MuJoCo", a_ref, "mu g", mu * G)
        assert err <= 1e-4, (w, err)
        assert a == pytest.approx(a_ref, rel=1e-4), (w, a, a_ref)
        assert abs(a_ref - mu * G) > 0.02  # the pyramid is not the Coulomb box: the oracle, not the closed form
    # After 0.3 s the mu 0.2 world keeps 2 - 1.922 x 0.3 = 1.42 m/s, the mu 0.5 one 0.43.
    assert v[-1, 1] > 1.4 and v[-1, 0] < 0.6


def test_other_worlds_bitwise_and_fresh_build(box3):
    """World 1's friction changes world 1 only (worlds 0 and 2 bitwise the same as each other
    and as a fresh one-world build at 0.5); world 1 is bitwise a fresh build at mu 0.2."""
    _, (v, q) = box3
    np.testing.assert_array_equal(v[:, 0], v[:, 2])
    np.testing.assert_array_equal(q[0], q[2])
    v05, _ = slide(box_model(1, 0.5), 2.0)
    v02, q02 = slide(box_model(1, 0.2), 2.0)
    np.testing.assert_array_equal(v[:, 0], v05[:, 0])
    np.testing.assert_array_equal(v[:, 1], v02[:, 0])
    np.testing.assert_array_equal(q[1], q02[0])
    assert not np.array_equal(v[:, 0], v[:, 1])


def test_per_world_friction_in_lanes_is_bitwise_scalar():
    """16 worlds with 16 frictions: the lane kernel (one group) reads each lane's own pair
    coefficient, bitwise the one-world-per-thread result."""
    model = box_model(16)
    mus = np.linspace(0.1, 0.8, 16)
    model.set_pair_friction(0, 1, mus)
    lane_v, lane_q = slide(model, 2.0, settle=50, steps=60, lanes=16)
    model2 = box_model(16)
    model2.set_pair_friction(0, 1, mus)
    one_v, one_q = slide(model2, 2.0, settle=50, steps=60, lanes=1)
    np.testing.assert_array_equal(lane_v, one_v)
    np.testing.assert_array_equal(lane_q, one_q)
    assert len(np.unique(lane_v[-1])) == 16  # every world its own friction


def test_set_pair_friction_refuses_bad_input():
    model = box_model(1)
    with pytest.raises(SceneError, match="friction must be finite and >= 0"):
        model.set_pair_friction("floor", "box", -0.1)
    with pytest.raises(SceneError, match="no shape named 'wall'"):
        model.set_pair_friction("floor", "wall", 0.1)


# -- the batched environments' randomize ---------------------------------------------------------

gym = pytest.importorskip("gymnasium")
mujoco = pytest.importorskip("mujoco")
pytest.importorskip("imageio")

import warpphys.envs as E


def _cheetah_xml_half_friction(tmp_path):
    """Gymnasium's half_cheetah.xml with its one friction attribute (the geom default, .4)
    halved, as text: the rest of the file, and so of the compiled model, unchanged."""
    with open(E._model_path("HalfCheetah-v5", "half_cheetah.xml")) as f:
        text = f.read()
    assert text.count('friction=".4 .1 .1"') == 1
    path = tmp_path / "half_cheetah_half_friction.xml"
    path.write_text(text.replace('friction=".4 .1 .1"', 'friction=".2 .1 .1"'))
    return str(path)


def _run(env, qpos, qvel, actions):
    env.reset(seed=0)
    env.set_state(np.tile(qpos, (env.num_envs, 1)), np.tile(qvel, (env.num_envs, 1)))
    out = []
    for a in actions:
        o, *_ = env.step(np.tile(a, (env.num_envs, 1)))
        out.append(o.copy())
    return np.array(out)


def test_randomized_friction_equals_a_fresh_build(tmp_path):
    """HalfCheetah on the ground: friction_scale 0.5 on world 1 only. World 1 steps bitwise as
    an env built from the model file with every geom friction halved (0.5 x is exact in
    float32, and MuJoCo's pair rule, the max, commutes with it); worlds 0 and 2 bitwise as the
    nominal ones, and the friction changes the trajectory."""
    env = E.make_vec("HalfCheetah-v5", 3, seed=0, backend=E.ArrayBackend.NUMPY)
    mu0 = env.model.arrays.pair_mu.numpy().copy()
    env.randomize(seed=3, friction_scale=(0.5, 0.5), mask=np.array([False, True, False]))
    mu = env.model.arrays.pair_mu.numpy()
    np.testing.assert_array_equal(mu[[0, 2]], mu0[[0, 2]])
    np.testing.assert_array_equal(mu[1], mu0[1] * np.float32(0.5))
    assert env.randomization["friction"].tolist() == [1.0, 0.5, 1.0]
    fresh = E.make_vec("HalfCheetah-v5", 1, seed=0, backend=E.ArrayBackend.NUMPY,
                       xml_file=_cheetah_xml_half_friction(tmp_path))
    np.testing.assert_array_equal(fresh.model.arrays.pair_mu.numpy()[0], mu[1])
    qpos = env.mjmodel.qpos0.copy()
    qvel = np.zeros(env.mjmodel.nv)
    qvel[0] = 1.5  # sliding forward on its feet
    actions = np.random.default_rng(2).uniform(-1, 1, (25, 6)).astype(np.float32)
    o = _run(env, qpos, qvel, actions)
    of = _run(fresh, qpos, qvel, actions)
    np.testing.assert_array_equal(o[:, 1], of[:, 0])
    np.testing.assert_array_equal(o[:, 0], o[:, 2])
    assert np.abs(o[:, 0] - o[:, 1]).max() > 1e-3


def test_randomized_com_and_inertia_match_mujoco():
    """InvertedDoublePendulum (contact-free; MuJoCo switched to Euler): com_offset and
    inertia_scale (with mass_scale) on world 0 only. World 0 steps as MuJoCo's model with
    body_ipos + offset, body_mass x f_m and body_inertia x f_m f_i (float32 rounding over 6 steps:
    measured <= 1.4e-6; tolerance 1e-5 as tests/test_envs.py); world 1 keeps its parameters and
    its derived reach bitwise; the inverse inertia follows."""
    g = gym.make("InvertedDoublePendulum-v5")
    g.reset(seed=4)
    u = g.unwrapped
    u.model.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    env = E.make_vec("InvertedDoublePendulum-v5", 2, seed=0, backend=E.ArrayBackend.NUMPY)
    env.reset()
    ma = env.model.arrays
    before = [a.numpy().copy() for a in (ma.body_com, ma.body_inertia, ma.body_inv_inertia, ma.shape_reach)]
    env.randomize(seed=9, mass_scale=(0.8, 1.2), inertia_scale=(0.5, 2.0), com_offset=(-0.05, 0.05),
                  mask=np.array([True, False]))
    after = [a.numpy().copy() for a in (ma.body_com, ma.body_inertia, ma.body_inv_inertia, ma.shape_reach)]
    for x, y in zip(before, after):
        np.testing.assert_array_equal(x[1], y[1])
    f = env.randomization
    assert not np.array_equal(after[0][0], before[0][0]) and np.abs(f["com"][0]).max() <= 0.05
    assert 0.5 <= f["inertia"][0].min() and f["inertia"][0].max() <= 2.0
    np.testing.assert_allclose(np.einsum("bij,bjk->bik", after[1][0], after[2][0]),
                               np.tile(np.eye(3), (after[1].shape[1], 1, 1)), atol=1e-5)
    # The shapes' reach about the moved COM: radius + |shape origin - COM| (broad phase margin).
    rad, sb = ma.shape_radius.numpy(), ma.shape_body.numpy()
    pos = ma.shape_X.numpy()[:, :3]
    for k in np.flatnonzero(sb >= 0):
        assert after[3][0, k] == pytest.approx(rad[k] + np.linalg.norm(pos[k] - after[0][0, sb[k]]), rel=1e-6)
    fm, fi, off = (f[k][0].astype(np.float64) for k in ("mass", "inertia", "com"))
    u.model.body_mass[1:] *= fm
    u.model.body_inertia[1:] *= (fm * fi)[:, None]
    u.model.body_ipos[1:] += off
    env.set_state(np.tile(u.data.qpos, (2, 1)), np.tile(u.data.qvel, (2, 1)))
    rng = np.random.default_rng(5)
    for k in range(6):  # (world 0's pendulum falls, y <= 1, at step 7)
        a = rng.uniform(-0.5, 0.5, 1).astype(np.float32)
        og, _, teg, *_ = g.step(a)
        o, _, te, *_ = env.step(np.tile(a, (2, 1)))
        assert not teg and not te[0]
        np.testing.assert_allclose(o[0], og, atol=1e-5, rtol=0, err_msg=f"step {k}")
        assert np.abs(o[1] - og).max() > 1e-4  # the nominal world is a different pendulum


def test_default_ranges_leave_parameters_bitwise_nominal():
    env = E.make_vec("HalfCheetah-v5", 2, seed=0)
    ma = env.model.arrays
    names = ("body_com", "body_inertia", "body_inv_inertia", "pair_mu", "shape_reach", "body_inv_mass")
    before = {n: getattr(ma, n).numpy().copy() for n in names}
    env.randomize(seed=1)
    for n in names:
        np.testing.assert_array_equal(getattr(ma, n).numpy(), before[n], err_msg=n)


def test_randomize_refuses_restitution_and_bad_ranges():
    env = E.make_vec("InvertedPendulum-v5", 2, seed=0)
    with pytest.raises(WarpphysError, match="no restitution"):
        env.randomize(seed=1, restitution_scale=(0.0, 0.5))
    with pytest.raises(WarpphysError, match=r"friction_scale=\(-0.1, 1.0\): need finite lo <= hi and lo >= 0"):
        env.randomize(seed=1, friction_scale=(-0.1, 1.0))
    with pytest.raises(WarpphysError, match=r"inertia_scale=\(0.0, 1.0\): need finite lo <= hi and lo > 0"):
        env.randomize(seed=1, inertia_scale=(0.0, 1.0))


def test_randomize_under_graph_capture():
    """randomize with a device mask is one launch: captured in a graph it changes nothing until
    the graph runs, then gives bitwise what an eager call gives (masked worlds only)."""
    import warp as wp

    kw = {"seed": 7, "friction_scale": (0.5, 1.5), "com_offset": (-0.01, 0.01), "inertia_scale": (0.8, 1.2)}
    mask_np = np.array([True, False, True, False])
    eager = E.make_vec("HalfCheetah-v5", 4, seed=0)
    eager.randomize(**kw, mask=mask_np)
    env = E.make_vec("HalfCheetah-v5", 4, seed=0)
    env.randomize(seed=1)  # the first call allocates the nominal values and the factors
    ma = env.model.arrays
    names = ("pair_mu", "body_com", "body_inertia", "body_inv_inertia", "shape_reach")
    before = {n: getattr(ma, n).numpy().copy() for n in names}
    mask = wp.array(mask_np, dtype=wp.bool, device=env.device)
    with wp.ScopedCapture(device=env.device, force_module_load=False) as cap:
        env.randomize(**kw, mask=mask)
    for n in names:
        np.testing.assert_array_equal(getattr(ma, n).numpy(), before[n], err_msg=n)
    wp.capture_launch(cap.graph)
    for n in names:
        a = getattr(ma, n).numpy()
        np.testing.assert_array_equal(a, getattr(eager.model.arrays, n).numpy(), err_msg=n)
        np.testing.assert_array_equal(a[~mask_np], before[n][~mask_np], err_msg=n)
    assert not np.array_equal(ma.pair_mu.numpy()[0], before["pair_mu"][0])


def test_set_body_com_updates_the_reach_as_a_fresh_build():
    """Model.set_body_com moves one world's COM and its shapes' reach; bitwise a model built
    with that COM (the box's inertial pos) in that world, the other worlds untouched."""
    model = box_model(2)
    reach0 = model.arrays.shape_reach.numpy().copy()
    model.set_body_com("box", (0.03, -0.02, 0.01), worlds=[1])
    xml = BOX_XML.format(dt=DT, g=G, mu=0.5).replace(
        '<geom name="box" type="box" size="0.1 0.1 0.1" mass="1"',
        '<inertial pos="0.03 -0.02 0.01" mass="1" diaginertia="0.00666667 0.00666667 0.00666667"/>\n'
        '      <geom name="box" type="box" size="0.1 0.1 0.1" mass="1"')
    fresh = wpp.load_mjcf(xml, world_count=1, is_xml=True)[0]
    np.testing.assert_array_equal(model.body_com.numpy()[1], fresh.body_com.numpy()[0])
    np.testing.assert_array_equal(model.arrays.shape_reach.numpy()[1], fresh.arrays.shape_reach.numpy()[0])
    np.testing.assert_array_equal(model.arrays.shape_reach.numpy()[0], reach0[0])
    assert model.arrays.shape_reach.numpy()[1, 1] > reach0[1, 1]  # the box's corner is farther from it
