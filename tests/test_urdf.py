"""URDF files load through MuJoCo's URDF compiler, the path MJCF takes (mujoco.MjModel accepts
.urdf): the same bodies, joints and shapes as MuJoCo's compiled model, the same steps as the
MJCF MuJoCo writes for it, and MuJoCo's motion within the oracle tolerance of
test_oracle_mujoco.py (2 e_mj + 1e-4 m, e_mj: MuJoCo's Euler against its RK4 at dt / 10)."""

import json
import subprocess
import sys

import mujoco
import numpy as np
import pytest

import warpphys as wpp
from warpphys.diagnostics import body_com
from warpphys.oracle import mj_body_q, mj_body_qd, write_state
from warpphys.types import JointType, ShapeType

from .conftest import scene_path

URDF = scene_path("two_link.urdf")


@pytest.fixture(scope="module")
def loaded():
    return wpp.load_mjcf(URDF, 1, "cpu")


def test_loads_to_mujocos_bodies_joints_and_shapes(loaded):
    model, m = loaded
    name = lambda t, i: mujoco.mj_id2name(m, t, i)  # noqa: E731
    # MuJoCo fuses the fixed base link into the world; the two revolute links remain.
    bodies = [name(mujoco.mjtObj.mjOBJ_BODY, i) for i in range(1, m.nbody)]
    joints = [name(mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(m.njnt)]
    assert model.body_names == bodies == ["upper", "lower"]
    assert model.joint_names == joints == ["shoulder", "elbow"]
    assert list(model.joint_type_np) == [JointType.HINGE, JointType.HINGE]
    a = model.arrays
    np.testing.assert_allclose(a.joint_lower.numpy(), m.jnt_range[:, 0], atol=1e-7)  # qpos0 = 0
    np.testing.assert_allclose(a.joint_upper.numpy(), m.jnt_range[:, 1], atol=1e-7)
    np.testing.assert_allclose(a.joint_damping.numpy()[0], [0.0, 0.05], atol=1e-7)
    np.testing.assert_allclose(model.body_mass.numpy()[0], m.body_mass[1:], rtol=1e-6)
    assert [s.type for s in model.shapes] == [ShapeType.BOX, ShapeType.CYLINDER, ShapeType.BOX]
    np.testing.assert_allclose(model.shapes[1].size[:2], [0.04, 0.25], atol=1e-7)


def test_steps_like_mujoco_and_like_its_mjcf(loaded, tmp_path):
    model, m = loaded
    # The MJCF MuJoCo writes for the URDF (6 significant digits) loads to the same model.
    mjcf = tmp_path / "two_link.xml"
    mujoco.mj_saveLastXML(str(mjcf), m)
    twin, _ = wpp.load_mjcf(str(mjcf), 1, "cpu")
    d = mujoco.MjData(m)
    d.qvel[:] = [1.0, -2.0]
    mujoco.mj_forward(m, d)
    ref_m = mujoco.MjModel.from_xml_path(URDF)
    ref_m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    ref_m.opt.timestep = m.opt.timestep / 10
    ref = mujoco.MjData(ref_m)
    ref.qpos[:], ref.qvel[:] = d.qpos, d.qvel
    runs = []
    for mdl in (model, twin):
        s = wpp.Solver(mdl)
        state, control = mdl.state(), mdl.control()
        write_state(state, 0, mj_body_q(m, d), mj_body_qd(m, d))
        runs.append((s, state, control))
    e_mj = e_ours = e_twin = 0.0
    for _ in range(500):  # 1 s
        mujoco.mj_step(m, d)
        mujoco.mj_step(ref_m, ref, 10)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_kinematics(ref_m, ref)
        coms = []
        for (s, state, control), mdl in zip(runs, (model, twin)):
            s.step(state, state, control, m.opt.timestep)
            coms.append(body_com(mdl, state)[0])
        e_mj = max(e_mj, np.abs(d.xipos[1:] - ref.xipos[1:]).max())
        e_ours = max(e_ours, np.abs(coms[0] - d.xipos[1:]).max())
        e_twin = max(e_twin, np.abs(coms[0] - coms[1]).max())
    runs[0][0].check()
    assert e_ours <= 2 * e_mj + 1e-4, (e_ours, e_mj)
    # The twin differs only by the printed digits of its frames (5e-7 relative): 1e-5 m.
    assert e_twin < 1e-5, e_twin


def test_cli_runs_a_urdf(tmp_path):
    out = tmp_path / "arm.npz"
    r = subprocess.run([sys.executable, "-m", "warpphys", "run", URDF, "--worlds", "2", "--steps", "20",
                        "--solver", "pgs", "--out", str(out), "--json"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["bodies"] == 2 and summary["steps"] == 20
    npz = np.load(out)
    assert npz["body_q"].shape == (21, 2, 2, 7)
    assert list(npz["body_names"]) == ["upper", "lower"]
