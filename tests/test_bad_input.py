"""Bad input gives one clear error naming the problem, never a traceback from a kernel."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import warpphys as wpp

from .conftest import scene_path


def test_missing_file():
    with pytest.raises(wpp.SceneError, match="not found: .*nope.xml"):
        wpp.load_mjcf("nope.xml")


def test_malformed_xml(tmp_path):
    p = tmp_path / "bad.xml"
    p.write_text("<mujoco><worldbody><body></worldbody>")
    with pytest.raises(wpp.SceneError, match="bad.xml: MuJoCo could not compile"):
        wpp.load_mjcf(str(p))


def test_unsupported_mjcf_features_listed(tmp_path):
    p = tmp_path / "tendon.xml"
    p.write_text("""<mujoco><worldbody>
      <body name="a"><joint name="j1" type="hinge"/><joint name="j2" type="hinge" axis="1 0 0"/>
        <geom size=".1" contype="0" conaffinity="0"/><site name="s1"/></body>
      <body name="b" pos="1 0 0"><joint name="j3" type="ball" range="0 30"/>
        <geom size=".1" contype="0" conaffinity="0"/><site name="s2"/></body>
      </worldbody>
      <tendon><spatial name="rope" armature="0.1"><site site="s1"/><site site="s2"/></spatial></tendon>
      <actuator><motor name="m1" joint="j1"/></actuator></mujoco>""")
    with pytest.raises(wpp.SceneError) as e:
        wpp.load_mjcf(str(p))
    msg = str(e.value)
    assert "spatial tendon 'rope': armature 0.1" in msg, msg


def test_maximal_solver_refuses_what_only_the_reduced_solver_runs(tmp_path):
    # Actuators and bodies with several joints load (the reduced solver runs them); the
    # maximal sweeps refuse the model in one error naming each element.
    p = tmp_path / "multi.xml"
    p.write_text("""<mujoco><worldbody>
      <body name="a"><joint name="j1" type="hinge"/><joint name="j2" type="hinge" axis="1 0 0"/>
        <geom size=".1" contype="0" conaffinity="0"/></body>
      <body name="b" pos="1 0 0"><joint name="j3" type="ball" range="0 30"/>
        <geom size=".1" contype="0" conaffinity="0"/></body></worldbody>
      <actuator><motor name="m1" joint="j1"/></actuator></mujoco>""")
    model, _ = wpp.load_mjcf(str(p))
    with pytest.raises(wpp.SceneError) as e:
        wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.PGS))
    msg = str(e.value)
    for word in ("actuators: m1", "more than one joint: a", "cone limits): j3", "--solver reduced"):
        assert word in msg, msg
    assert wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED)).tree.nv == 2 + 3  # two hinges, a ball


def test_unsupported_joint_type():
    b = wpp.Builder()
    body = b.add_body()
    with pytest.raises(wpp.SceneError, match="joint type 99 is not supported; supported: free"):
        b.add_joint(99, -1, body)


@pytest.mark.parametrize("mass", [0.0, -1.0, float("nan")])
def test_bad_mass(mass):
    with pytest.raises(wpp.SceneError, match="mass must be finite and > 0"):
        wpp.Builder().add_body(mass=mass, name="link")


def test_zero_mass_mjcf(tmp_path):
    p = tmp_path / "massless.xml"
    p.write_text('<mujoco><worldbody><body name="b"><joint type="hinge"/>'
                 '<inertial pos="0 0 0" mass="0" diaginertia="1 1 1"/></body></worldbody></mujoco>')
    with pytest.raises(wpp.SceneError, match="massless.xml.*mass"):
        wpp.load_mjcf(str(p))


def test_nan_pose():
    with pytest.raises(wpp.SceneError, match="body 'b' pos: value is not finite"):
        wpp.Builder().add_body(pos=(0.0, float("nan"), 0.0), name="b")


def test_bad_inertia():
    with pytest.raises(wpp.SceneError, match="triangle inequality"):
        wpp.Builder().add_body(inertia=(1.0, 1.0, 5.0), name="b")


def test_nan_state_is_reported_by_world():
    b = wpp.Builder()
    b.add_body()
    model = b.finalize(4, "cpu")
    state, control = model.state(), model.control()
    q = state.body_q.numpy()
    q[2, 0, 0] = np.nan
    state.body_q.assign(q)
    s = wpp.Solver(model)
    s.step(state, state, control, 0.01)
    with pytest.raises(wpp.SimulationError, match=r"1 world\(s\): 2;"):
        s.check()


def cli(*args):
    env = dict(os.environ)
    return subprocess.run([sys.executable, "-m", "warpphys", *args], capture_output=True, text=True,
                          env=env, timeout=600)


def test_cli_errors_are_one_line():
    for args, needle in [
        (("run", "missing.xml"), "scene file not found: missing.xml"),
        (("run", "--worlds", "0"), "--worlds: expected a positive integer"),
        (("run", "--solver", "newton"), "invalid choice: 'newton'"),
        (("run", scene_path("pendulum.xml"), "--dt", "-1"), "--dt: expected a positive number"),
    ]:
        r = cli(*args)
        assert r.returncode != 0, args
        lines = [ln for ln in r.stderr.splitlines() if ln.startswith("warpphys")]
        assert len(lines) == 1 and needle in lines[0], r.stderr
        assert "Traceback" not in r.stderr


def test_cli_npz_contract(tmp_path):
    out = tmp_path / "traj.npz"
    r = cli("run", scene_path("double_pendulum.xml"), "--worlds", "3", "--steps", "20",
            "--record-every", "5", "--solver", "colored-gs", "--out", str(out), "--json")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    for k in ("worlds", "steps", "dt", "solver", "device", "wall_s", "compile_s", "world_steps_per_s"):
        assert k in summary
    assert summary["worlds"] == 3 and summary["steps"] == 20 and summary["solver"] == "colored-gs"
    d = np.load(out)
    assert sorted(d.files) == ["body_names", "body_q", "time"]
    assert d["body_q"].shape == (5, 3, 2, 7) and d["body_q"].dtype == np.float32
    np.testing.assert_allclose(d["time"], np.arange(5) * 5 * 0.002)
    assert list(d["body_names"]) == ["upper", "lower"]
    # Unit quaternions and the upper body's frame pinned at its hinge (0, 0, 2).
    np.testing.assert_allclose(np.linalg.norm(d["body_q"][..., 3:], axis=-1), 1.0, atol=1e-6)
    np.testing.assert_allclose(d["body_q"][:, :, 0, :3], np.broadcast_to([0, 0, 2.0], (5, 3, 3)), atol=1e-4)
    # Each frame is the state at its time: the same run through the Python API, frame by frame.
    model, _ = wpp.load_mjcf(scene_path("double_pendulum.xml"), 3, "cpu")
    solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.COLORED_GS))
    state, control = model.state(), model.control()
    expected = [state.body_q.numpy().copy()]
    for _ in range(4):
        solver.step(state, state, control, model.timestep, steps=5)
        expected.append(state.body_q.numpy().copy())
    np.testing.assert_array_equal(d["body_q"], np.stack(expected))
    assert np.abs(np.diff(d["body_q"][:, 0, 1, 0])).min() > 0  # the lower link moves every frame


def test_embedded_default_scene_is_scenes_chain5():
    # The CLI's embedded default must be the chain the benchmarks and oracle tests use.
    from warpphys.default_scene import CHAIN5_XML

    with open(scene_path("chain5.xml")) as f:
        body = [ln for ln in f.read().strip().splitlines() if not ln.lstrip().startswith(("<!--", "The benchmark"))]
    assert CHAIN5_XML.strip().splitlines() == body


def test_embedded_box_pile_is_scenes_box_pile():
    from warpphys.default_scene import BOX_PILE_XML

    with open(scene_path("box_pile.xml")) as f:
        assert BOX_PILE_XML.strip() == f.read().strip()


def test_cli_contact_summary_of_the_box_pile_demo():
    # `make run`'s scene, briefly: the boxes fall 0.4 s onto the plane. The JSON adds the contact
    # fields; the demand never exceeds the capacity (check() would have failed the run), and the
    # soft contacts' penetration at the end stays below the 1 mm of the resting test.
    r = cli("run", "box_pile", "--worlds", "2", "--steps", "400", "--json")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["scene"] == "<embedded box_pile>" and summary["broad_phase"] == "all-pairs"
    assert 4 <= summary["contacts_max"] <= summary["contact_capacity"]
    assert 0.0 <= summary["penetration_max_m"] < 1e-3
    r = cli("run", "box_pile", "--worlds", "1", "--steps", "400", "--contact-capacity", "3")
    assert r.returncode == 1 and "contacts overflowed the buffer of 3 per world" in r.stderr
