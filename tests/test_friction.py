"""Contact friction from MJCF: MuJoCo's rule for two geoms is the larger coefficient (equal
priority), and a <pair> sets its own; Builder scenes keep the geometric mean.

A box resting on a plane tilted by theta holds when mu >= tan(theta) and slides with
a = g (sin theta - mu cos theta) otherwise. At theta = 30 deg (tan = 0.577), box mu 0.3 on a
floor of mu 1.0: MuJoCo's max rule gives 1.0 (holds); the geometric mean 0.548 would slide.
"""

import mujoco
import numpy as np
import pytest

import warpphys as wpp

RAMP = """<mujoco><option timestep="0.002"/><worldbody>
  <geom name="floor" type="plane" size="5 5 .1" euler="0 30 0" friction="{floor} 0 0"/>
  <body name="box" pos="0.05 0 0.0866025" euler="0 30 0"><freejoint/>
    <geom name="b" type="box" size="0.1 0.1 0.1" friction="{box} 0 0"/></body>
  </worldbody>{pair}</mujoco>"""


def slide(xml, solver):
    model, m = wpp.load_mjcf(xml, 1, "cpu", is_xml=True)
    s = wpp.Solver(model, wpp.SolverConfig(solver=solver))
    state, control = model.state(), model.control()
    x0 = state.body_q.numpy()[0, 0, :3].copy()
    s.step(state, state, control, 0.002, steps=500)
    s.check()
    d = mujoco.MjData(m)
    for _ in range(500):
        mujoco.mj_step(m, d)
    return float(np.linalg.norm(state.body_q.numpy()[0, 0, :3] - x0)), float(np.linalg.norm(d.xpos[1] - x0))


@pytest.mark.parametrize("solver", [wpp.SolverType.PGS, wpp.SolverType.REDUCED], ids=lambda s: s.cli_name)
def test_mjcf_friction_is_the_larger_coefficient(solver):
    ours, mj = slide(RAMP.format(floor=1.0, box=0.3, pair=""), solver)
    # Both hold (mu = 1.0 > tan 30 deg); MuJoCo's soft contact creeps ~3 mm in the second. The
    # geometric mean 0.548 would slide g (sin 30 - 0.548 cos 30) / 2 = 0.12 m: 1 cm separates them.
    assert mj < 1e-2 and ours < 1e-2, (ours, mj)


@pytest.mark.parametrize("solver", [wpp.SolverType.PGS, wpp.SolverType.REDUCED], ids=lambda s: s.cli_name)
def test_mjcf_pair_friction_overrides(solver):
    # <pair friction="0.2">: slides with a = g (sin 30 - 0.2 cos 30) = 3.206 m/s^2 down the
    # ramp, d = a t^2 / 2 = 1.603 m after 1 s; MuJoCo's soft contact and pyramid make its figure
    # differ by a few per cent, so compare with the closed form at 3% like the sliding tests.
    pair = '<contact><pair geom1="floor" geom2="b" friction="0.2 0.2 0 0 0"/></contact>'
    ours, mj = slide(RAMP.format(floor=1.0, box=0.3, pair=pair), solver)
    a = 9.81 * (np.sin(np.pi / 6) - 0.2 * np.cos(np.pi / 6))
    assert abs(ours - 0.5 * a) < 0.03 * 0.5 * a, (ours, mj, 0.5 * a)
    assert abs(mj - 0.5 * a) < 0.05 * 0.5 * a  # the oracle agrees with the closed form too


def test_builder_keeps_the_geometric_mean():
    b = wpp.Builder()
    b.add_shape(wpp.ShapeType.PLANE, -1, friction=1.0)
    body = b.add_body(mass=1.0, inertia=(0.01, 0.01, 0.01), pos=(0, 0, 0.1))
    b.add_joint_free(body)
    b.add_shape(wpp.ShapeType.SPHERE, body, size=(0.1,), friction=0.25)
    model = b.finalize(1)
    assert np.allclose(model.arrays.pair_mu.numpy(), [0.5])  # sqrt(1.0 * 0.25)
    b.friction_combine = wpp.FrictionCombine.MAX
    assert np.allclose(b.finalize(1).arrays.pair_mu.numpy(), [1.0])


MARGIN = """<mujoco><option timestep="0.002"/><worldbody>
  <geom name="floor" type="plane" size="5 5 .1" margin="0.01"/>
  <body name="ball" pos="0 0 0.2"><freejoint/><geom type="sphere" size="0.1" margin="0.01"/></body>
  </worldbody></mujoco>"""


@pytest.mark.parametrize("solver", [wpp.SolverType.PGS, wpp.SolverType.REDUCED], ids=lambda s: s.cli_name)
def test_geom_margins_hold_the_pair_at_their_sum(solver):
    # MuJoCo activates a contact at the sum of the two geoms' margins (includemargin 0.02) and
    # holds it there: the 0.1 m ball rests at z = 0.1 + 0.02 less its soft-contact sink. The
    # reduced solver uses MuJoCo's soft contact (solref 0.02, solimp 0.9 .. 0.95): its rest
    # height agrees with MuJoCo's to 1e-4 m; the maximal solvers' rigid floor holds it at
    # 0.12 m within their 16 um soft push-out (g / (2 pi contact_hertz)^2).
    model, m = wpp.load_mjcf(MARGIN, 1, "cpu", is_xml=True)
    s = wpp.Solver(model, wpp.SolverConfig(solver=solver))
    state, control = model.state(), model.control()
    s.step(state, state, control, 0.002, steps=1000)
    s.check()
    d = mujoco.MjData(m)
    for _ in range(1000):
        mujoco.mj_step(m, d)
    z, z_mj = float(state.body_q.numpy()[0, 0, 2]), float(d.xpos[1, 2])
    assert abs(z_mj - 0.12) < 1e-3  # MuJoCo itself rests on the margin
    if solver == wpp.SolverType.REDUCED:
        assert abs(z - z_mj) < 1e-4, (z, z_mj)
    else:
        assert abs(z - 0.12) < 1e-4, (z, z_mj)
