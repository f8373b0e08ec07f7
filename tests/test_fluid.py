"""Fluid forces (MuJoCo's inertia-box model, kernels/fluid.py) against MuJoCo on the same model
and timestep: a tumbling two-geom body in a dense, viscous fluid with wind, and dm_control's
6-link swimmer under a constant control; MuJoCo's ellipsoid fluid model is refused by name.
The engines compute the same explicit forces from the same step-start velocities, so the
trajectories differ only by float32 round-off (measured below)."""

from __future__ import annotations

import os

import mujoco
import numpy as np
import pytest

import warpphys as wpp
from warpphys.errors import SceneError
from warpphys.tree import joint_q_to_qpos

TUMBLE = """<mujoco><option timestep="0.002" density="1000" viscosity="0.5" wind="0.3 -0.2 0"/>
<worldbody><body name="b" pos="0 0 1" euler="20 30 40"><joint type="free"/>
<geom type="box" size="0.1 0.05 0.02" density="2000"/><geom type="sphere" size="0.04" pos="0.1 0 0" density="500"/></body>
</worldbody></mujoco>"""


def run_both(source, mjm, seconds, qvel=None, ctrl=None):
    model, _ = wpp.load_mjcf(source)
    solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED))
    st, c = model.state(), model.control()
    d = mujoco.MjData(mjm)
    if qvel is not None:
        d.qvel[:] = qvel
        qd = st.joint_qd.numpy()
        qd[0] = qvel
        st.joint_qd.assign(qd)
        solver.forward(st)
    if ctrl is not None:
        d.ctrl[:] = ctrl
        cc = c.ctrl.numpy()
        cc[0] = ctrl
        c.ctrl.assign(cc)
    n = int(round(seconds / mjm.opt.timestep))
    for _ in range(n):
        mujoco.mj_step(mjm, d)
    solver.step(st, st, c, mjm.opt.timestep, steps=n)
    solver.check()
    return joint_q_to_qpos(mjm, st.joint_q.numpy()[0].astype(np.float64)), st.joint_qd.numpy()[0], d, solver


def test_tumbling_body_in_fluid_matches_mujoco():
    """A box-and-sphere body thrown spinning (v = (1, -0.5, 2) m/s, w = (3, -2, 1) rad/s) through
    water-like density 1000, viscosity 0.5 and wind (0.3, -0.2, 0) for 1 s (500 steps of 2 ms):
    qpos within 1e-4 and qvel within 1e-3 of MuJoCo's (measured: equal to 5 decimals; float32
    round-off over 500 steps). The drag matters: MuJoCo sinks at 2.8 m/s after 1 s where free
    fall from 2 m/s upward would reach 7.8 m/s, so a dropped or wrong term shows."""
    mjm = mujoco.MjModel.from_xml_string(TUMBLE)
    qpos, qvel, d, solver = run_both(TUMBLE, mjm, 1.0, qvel=[1.0, -0.5, 2.0, 3.0, -2.0, 1.0])
    assert "fluid forces" in solver.kernel.stages
    assert np.abs(qpos - d.qpos).max() < 1e-4, (qpos, d.qpos)
    assert np.abs(qvel - d.qvel).max() < 1e-3, (qvel, d.qvel)
    assert abs(d.qvel[2]) < 4.0  # the fluid holds the fall far below free fall's 9.8 m/s


def test_swimmer_swims_as_mujoco(tmp_path):
    """dm_control's 6-link swimmer (density 3000, Euler, dt 2 ms) under the constant control
    u = linspace(-0.8, 0.8, 5) for 2 s: every qpos within 1e-4 of MuJoCo's (measured 1.4e-6),
    while the head has moved 0.11 m, so the fluid forces carry it as MuJoCo's do."""
    swimmer = pytest.importorskip("dm_control.suite.swimmer")
    xml, assets = swimmer.get_model_and_assets(6)
    xml = xml.decode() if isinstance(xml, bytes) else xml
    for name, data in assets.items():
        path = tmp_path / name
        os.makedirs(path.parent, exist_ok=True)
        path.write_bytes(data)
    (tmp_path / "swimmer6.xml").write_text(xml)
    mjm = mujoco.MjModel.from_xml_string(xml, assets)
    u = np.linspace(-1.0, 1.0, mjm.nu) * 0.8
    qpos, _, d, _ = run_both(str(tmp_path / "swimmer6.xml"), mjm, 2.0, ctrl=u)
    assert np.linalg.norm(d.qpos[:2]) > 0.1
    assert np.abs(qpos - d.qpos).max() < 1e-4, np.abs(qpos - d.qpos).max()


def test_ellipsoid_fluid_model_refused_by_name():
    xml = TUMBLE.replace('<geom type="box"', '<geom name="hull" fluidshape="ellipsoid" type="box"')
    with pytest.raises(SceneError, match=r"fluidshape=\"ellipsoid\".*geoms: hull; supported: the inertia-box"):
        wpp.load_mjcf(xml)


def test_maximal_solvers_refuse_fluid():
    model, _ = wpp.load_mjcf(TUMBLE)
    with pytest.raises(SceneError, match="fluid forces"):
        wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.PGS))
