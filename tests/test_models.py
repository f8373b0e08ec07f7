"""Every model of dm_control's suite folder and every Gymnasium MuJoCo asset, with its expected
outcome: it loads and runs ``STEPS`` steps with the default solver (warpphys.solver.default_solver)
and stays finite, or it fails with one SceneError line naming what warpphys does not simulate
yet (tendons, equality constraints, ...: the next issue).

The expectations are the table below: a model that starts failing, fails for another reason or
silently starts loading fails the test, so the table has to be updated with the change.

Numbers asserted on a model that loads:
  * forward kinematics of the initial state equals MuJoCo's (mj_kinematics at keyframe 0 or
    qpos0): body positions within 1e-5 m and orientations within 1e-5 (1 - |q . q_mj|, which is
    ~angle^2 / 8): float32 keeps 7 digits of coordinates of O(1 m) composed over <= 10 levels
    of the tree, ~1e-6 m, and 1e-5 leaves a margin of 10;
  * after STEPS steps every body pose is finite, the solver flags no world, and every free or
    ball joint quaternion in joint_q has unit norm within 1e-5 (the step renormalizes it).

Newton's MJCF example assets too (its examples/assets/*.xml; the USD ones are tests/test_usd.py's).
The packages are optional (``pip install -e ".[models]"``; newton apart); without them the test skips.
Cost: one world, STEPS steps, one kernel compile per model (kernel compiles dominate; Warp
caches them across runs). Marked ``slow`` (``--runslow``): humanoid_CMU (62 dofs), dog (its mesh
hulls), humanoidstandup (humanoid's model again).
"""

from __future__ import annotations

import importlib.util
import os
import warnings

import mujoco
import numpy as np
import pytest

import warpphys as wpp
from warpphys.errors import SceneError
from warpphys.oracle import mj_body_q
from warpphys.solver import default_solver

STEPS = 50
OK = "ok"  # loads, runs STEPS steps with the default solver (REDUCED for all of these), finite

# (package, file under the package's model folder) -> OK or the substring the SceneError names.
EXPECTED = {
    ("dm_control", "acrobot.xml"): OK,
    ("dm_control", "ball_in_cup.xml"): OK,  # its string: a limited spatial tendon (test_spatial_tendons.py)
    ("dm_control", "cartpole.xml"): OK,
    ("dm_control", "cheetah.xml"): OK,
    # dog.xml's meshes ship in the package (dog_assets/); its fixed spine tendons and filter
    # actuators run. Slow: loading takes 23 s (quickhull of its 162 meshes, up to 35k vertices)
    # and the kernel compile 62 s (measured on a shared 2-core machine).
    ("dm_control", "dog.xml"): OK,
    ("dm_control", "finger.xml"): OK,
    # fish.xml's fixed tendons and its fluid forces (inertia-box model) run.
    ("dm_control", "fish.xml"): OK,
    ("dm_control", "hopper.xml"): OK,
    ("dm_control", "humanoid.xml"): OK,
    ("dm_control", "humanoid_CMU.xml"): OK,
    ("dm_control", "manipulator.xml"): OK,  # its tendon equality runs (tests/test_equality.py)
    ("dm_control", "pendulum.xml"): OK,
    ("dm_control", "point_mass.xml"): OK,
    # quadruped.xml: heightfield terrain (zero in the file), tendon equalities, filter actuators.
    ("dm_control", "quadruped.xml"): OK,
    ("dm_control", "reacher.xml"): OK,
    ("dm_control", "stacker.xml"): OK,  # its tendon equality runs (tests/test_equality.py)
    # Fluid forces (option density / viscosity): MuJoCo's inertia-box model, reduced solver.
    ("dm_control", "swimmer.xml"): OK,
    ("dm_control", "walker.xml"): OK,
    ("gymnasium", "ant.xml"): OK,
    ("gymnasium", "half_cheetah.xml"): OK,
    ("gymnasium", "hopper.xml"): OK,
    ("gymnasium", "humanoid.xml"): OK,
    ("gymnasium", "humanoidstandup.xml"): OK,
    ("gymnasium", "inverted_double_pendulum.xml"): OK,
    ("gymnasium", "inverted_pendulum.xml"): OK,
    ("gymnasium", "point.xml"): OK,
    ("gymnasium", "pusher.xml"): OK,
    ("gymnasium", "pusher_v5.xml"): OK,
    ("gymnasium", "reacher.xml"): OK,
    ("gymnasium", "swimmer.xml"): OK,
    ("gymnasium", "walker2d.xml"): OK,
    ("gymnasium", "walker2d_v5.xml"): OK,
    # Newton's MJCF example assets. nv_humanoid.xml names a site 'head' in a touch sensor that it
    # never defines, so MuJoCo's compiler refuses the file; the loader compiles it without its
    # sensors (reported ignored). Its free root has stiffness 5 from the default class: MuJoCo's
    # free-joint spring (tests/test_ball_springs.py).
    ("newton", "nv_ant.xml"): OK,
    ("newton", "nv_humanoid.xml"): OK,
    ("newton", "tabletop.xml"): OK,
}
# lqr.xml is a template (no bodies: the suite adds them in code); not a model.
NOT_MODELS = {("dm_control", "lqr.xml")}
# Known engine bugs, kept as strict xfails so the fix shows up as XPASS (then drop the entry).
KNOWN_BUGS: dict = {}
SLOW = {("dm_control", "humanoid_CMU.xml"), ("dm_control", "dog.xml"), ("gymnasium", "humanoidstandup.xml")}


def model_dir(package: str) -> str | None:
    """The folder of the package's MJCF models, or None when the package is not installed."""
    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        return None
    root = spec.submodule_search_locations[0]
    if package == "newton":
        return os.path.join(root, "examples", "assets")
    return os.path.join(root, "suite") if package == "dm_control" else os.path.join(root, "envs", "mujoco", "assets")


def _params():
    out = []
    for key, expected in EXPECTED.items():
        marks = []
        if key in SLOW:
            marks.append(pytest.mark.slow)
        if key in KNOWN_BUGS:
            marks.append(pytest.mark.xfail(strict=True, reason=KNOWN_BUGS[key]))
        out.append(pytest.param(key[0], key[1], expected, marks=marks, id=f"{key[0]}/{key[1]}"))
    return out


@pytest.mark.parametrize("package", ["dm_control", "gymnasium", "newton"])
def test_table_lists_every_model(package):
    """No model of the installed package is missing from the table (a new asset file must get
    an expectation) and every table entry exists."""
    folder = model_dir(package)
    if folder is None:
        pytest.skip(f"{package} is not installed")
    found = {(package, f) for f in os.listdir(folder) if f.endswith(".xml")}
    listed = {k for k in EXPECTED if k[0] == package} | {k for k in NOT_MODELS if k[0] == package}
    assert found == listed, (sorted(found - listed), sorted(listed - found))


@pytest.mark.parametrize("package,name,expected", _params())
def test_model(package, name, expected):
    folder = model_dir(package)
    if folder is None:
        pytest.skip(f"{package} is not installed")
    path = os.path.join(folder, name)
    if expected != OK:
        with pytest.raises(SceneError) as err:
            model, mjm = wpp.load_mjcf(path, world_count=1, device="cpu")
            wpp.Solver(model, wpp.SolverConfig(solver=default_solver(model)))
        msg = str(err.value)
        assert "\n" not in msg and msg.startswith(path) and expected in msg, msg
        return

    with warnings.catch_warnings():
        # The loader's notes (integrator converted, sensors ignored) are expected here.
        warnings.simplefilter("ignore", UserWarning)
        model, mjm = wpp.load_mjcf(path, world_count=1, device="cpu")
    solver_type = default_solver(model)
    # The reduced solver for articulations; a scene of free bodies only (Newton's tabletop) runs
    # the maximal default, PGS. Here both are forced to the reduced solver, whose forward
    # kinematics and joint_q are compared (the maximal path has its own tests).
    only_free = all(int(t) == 0 for t in mjm.jnt_type)
    assert solver_type == (wpp.SolverType.PGS if only_free else wpp.SolverType.REDUCED), solver_type
    solver_type = wpp.SolverType.REDUCED
    solver = wpp.Solver(model, wpp.SolverConfig(solver=solver_type))
    state, control = model.state(), model.control()

    # Forward kinematics of the initial state against MuJoCo's.
    d = mujoco.MjData(mjm)
    if mjm.nkey:
        mujoco.mj_resetDataKeyframe(mjm, d, 0)
    mujoco.mj_kinematics(mjm, d)
    solver.forward(state)
    q, q_mj = state.body_q.numpy()[0].astype(np.float64), mj_body_q(mjm, d)
    pos_err = np.abs(q[:, :3] - q_mj[:, :3]).max()
    rot_err = (1.0 - np.abs(np.sum(q[:, 3:] * q_mj[:, 3:], axis=1))).max()
    assert pos_err <= 1e-5 and rot_err <= 1e-5, (pos_err, rot_err)

    solver.step(state, state, control, model.timestep, steps=STEPS)
    solver.check()
    q = state.body_q.numpy()
    assert np.isfinite(q).all()
    jq = state.joint_q.numpy()[0]
    for j in range(mjm.njnt):
        t = int(mjm.jnt_type[j])
        if t in (0, 1):  # free, ball: the quaternion after the free joint's position
            a = int(mjm.jnt_qposadr[j]) + (3 if t == 0 else 0)
            assert abs(np.linalg.norm(jq[a:a + 4]) - 1.0) <= 1e-5, (mujoco.mj_id2name(mjm, 3, j), jq[a:a + 4])

