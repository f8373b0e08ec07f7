"""How far the reduced solver's trajectory is from MuJoCo's on the models users bring, measured
against how far MuJoCo is from itself at half the time step.

For each model (dm_control suite and Gymnasium assets, both optional) and each seed: a perturbed
start (warpphys.oracle.perturbed_start: qpos noise 0.02, qvel noise 0.05) and a constant random
control inside ctrlrange, stepped for ``--seconds`` at the model's own dt by

* warpphys's reduced solver (one world, one world per thread),
* MuJoCo's Euler twin (RK4 models as Euler, the loader's conversion), the oracle,
* the same twin at dt / 2 (twice the steps): MuJoCo's own discretization spread.

Printed per model: the largest body-position distance [m] to the oracle at the end, of
warpphys and of the dt / 2 twin, and their ratio (geometric mean over seeds). A ratio near or
below 1 means warpphys is as close to MuJoCo as MuJoCo's own half-step run; contact-free models
agree to float32 rounding (ratio << 1); impacts and loaded contacts part by the contact models'
differences (contact points, the Gauss-Seidel solve at its sweep count; both solve MuJoCo's soft pyramid).

    python bench/model_agreement.py [--seconds 0.15] [--seeds 1,2,3] [MODEL ...]

MODEL: dm/NAME.xml or gym/NAME.xml (default: the contact models of tests/test_reduced.py plus
the Gymnasium humanoid and walker2d_v5).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import warnings

import mujoco
import numpy as np

import warpphys as wpp
from warpphys.oracle import perturbed_start
from warpphys.tree import joint_q_to_qpos, qpos_to_joint_q

DEFAULT = ["dm/cheetah.xml", "dm/hopper.xml", "dm/walker.xml", "dm/humanoid.xml", "gym/ant.xml",
           "gym/half_cheetah.xml", "gym/hopper.xml", "gym/walker2d_v5.xml", "gym/humanoid.xml"]


def model_file(key: str) -> str | None:
    import importlib.util

    where, name = key.split("/", 1)
    pkg = "dm_control" if where == "dm" else "gymnasium"
    spec = importlib.util.find_spec(pkg)
    if spec is None:
        return None
    root = spec.submodule_search_locations[0]
    return os.path.join(root, "suite", name) if pkg == "dm_control" else os.path.join(root, "envs", "mujoco", "assets", name)


def euler_twin(path: str, dt_scale: float = 1.0) -> mujoco.MjModel:
    m = mujoco.MjModel.from_xml_path(path)
    if m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
        m.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    m.opt.timestep *= dt_scale
    return m


def one(path: str, seconds: float, seed: int, model, solver) -> tuple[float, float]:
    """(warpphys distance, MuJoCo dt / 2 distance) [m] to MuJoCo's Euler twin after ``seconds``."""
    m, mh = euler_twin(path), euler_twin(path, 0.5)
    dt = float(m.opt.timestep)
    n = max(1, round(seconds / dt))
    d0 = perturbed_start(m, seed=seed, qpos_noise=0.02, qvel_noise=0.05)
    rng = np.random.default_rng(seed)
    lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
    ctrl = np.where(m.actuator_ctrllimited.astype(bool), lo + (hi - lo) * rng.random(m.nu),
                    0.5 * rng.standard_normal(m.nu))
    runs = []
    for mm, steps in ((m, n), (mh, 2 * n)):
        d = mujoco.MjData(mm)
        d.qpos[:], d.qvel[:], d.act[:], d.ctrl[:] = d0.qpos, d0.qvel, d0.act, ctrl
        for _ in range(steps):
            mujoco.mj_step(mm, d)
        mujoco.mj_kinematics(mm, d)
        runs.append(d.xpos.copy())
    state, control = model.state(), model.control()
    state.joint_q.assign(qpos_to_joint_q(m, d0.qpos)[None].astype(np.float32))
    state.joint_qd.assign(d0.qvel[None].astype(np.float32))
    if m.na and getattr(state, "act", None) is not None:
        state.act.assign(d0.act[None].astype(np.float32))
    if m.nu:
        control.ctrl.assign(ctrl[None].astype(np.float32))
    solver.forward(state)
    solver.step(state, state, control, dt, steps=n)
    solver.check()
    dw = mujoco.MjData(m)
    dw.qpos[:] = joint_q_to_qpos(m, state.joint_q.numpy()[0])
    mujoco.mj_kinematics(m, dw)
    return float(np.abs(dw.xpos - runs[0]).max()), float(np.abs(runs[1] - runs[0]).max())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("models", nargs="*", default=DEFAULT)
    ap.add_argument("--seconds", type=float, default=0.15)
    ap.add_argument("--seeds", default="1,2,3")
    args = ap.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    print("| model | dt [s] | warpphys vs MuJoCo [m] (per seed) | MuJoCo dt/2 vs MuJoCo [m] | ratio (geo. mean) |")
    print("|---|---|---|---|---|")
    for key in args.models:
        path = model_file(key)
        if path is None:
            print(f"| {key} | - | package not installed | | |")
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            model, mjm = wpp.load_mjcf(path, world_count=1, device="cpu")
        solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED, lanes=1))
        ours, half = zip(*(one(path, args.seconds, s, model, solver) for s in seeds))
        ratio = math.exp(np.mean([math.log(max(a, 1e-9) / max(b, 1e-9)) for a, b in zip(ours, half)]))
        print(f"| {key} | {float(mjm.opt.timestep):g} | {' '.join(f'{x:.2e}' for x in ours)} |"
              f" {' '.join(f'{x:.2e}' for x in half)} | {ratio:.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
