"""Error against throughput: for each solver and iteration count, the COM position error after
1 s against a fine reference (MuJoCo RK4 at dt / 10) from a perturbed start, the joint drift,
and the throughput at 4096 worlds; MuJoCo's own Euler at the same dt is the first row.

    python bench/accuracy.py [--scene scenes/chain5.xml] [--worlds 4096]
"""

from __future__ import annotations

import argparse
import datetime
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from common import machine, time_mujoco_rollout, time_warpphys  # noqa: E402

SWEEP = {"jacobi": [10, 20, 50], "colored-gs": [4, 8, 20], "pgs": [2, 4, 8, 20, 50]}


def errors(path, solver_type, iterations, seconds=1.0):
    import mujoco

    import warpphys as wpp
    from warpphys.diagnostics import body_com, joint_errors
    from warpphys.oracle import mj_body_q, mj_body_qd, perturbed_start, reference_model, write_state

    model, mjm = wpp.load_mjcf(path, 1, "cpu")
    dt = mjm.opt.timestep
    d = perturbed_start(mjm, seed=1)
    ref_m = reference_model(path, dt)
    ref = mujoco.MjData(ref_m)
    ref.qpos[:], ref.qvel[:] = d.qpos, d.qvel
    state, control = model.state(), model.control()
    write_state(state, 0, mj_body_q(mjm, d), mj_body_qd(mjm, d))
    s = wpp.Solver(model, wpp.SolverConfig(solver=solver_type, iterations=iterations)) if solver_type is not None else None
    e = drift = 0.0
    for k in range(int(round(seconds / dt))):
        for _ in range(10):
            mujoco.mj_step(ref_m, ref)
        mujoco.mj_kinematics(ref_m, ref)
        if s is None:
            mujoco.mj_step(mjm, d)
            mujoco.mj_kinematics(mjm, d)
            x = d.xipos[1:]
        else:
            s.step(state, state, control, dt)
            x = body_com(model, state)[0]
            if k % 25 == 24:
                drift = max(drift, joint_errors(model, state)[0].max(initial=0.0))
        e = max(e, np.abs(x - ref.xipos[1:]).max())
    return e, drift


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default=os.path.join(HERE, "..", "scenes", "chain5.xml"))
    p.add_argument("--worlds", type=int, default=4096)
    p.add_argument("--steps", type=int, default=100)
    args = p.parse_args()

    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    import warpphys as wpp

    print(f"# {os.path.basename(args.scene)}, {args.worlds} worlds, {machine()}, {datetime.date.today()}")
    print("| solver | iterations | max COM error vs RK4 ref, 1 s [m] | max anchor drift [m] |"
          " world-steps/s | x MuJoCo rollout x2 |")
    print("|---|---|---|---|---|---|")
    roll = max(time_mujoco_rollout(args.scene, args.worlds, args.steps) for _ in range(3))
    e, _ = errors(args.scene, None, None)
    print(f"| MuJoCo Euler | - | {e:.2e} | 0 (generalized coordinates) | {roll:,.0f} | 1.00 |", flush=True)
    for name, its in SWEEP.items():
        st = wpp.SolverType.from_cli(name)
        for it in its:
            e, drift = errors(args.scene, st, it)
            rate = max(time_warpphys(args.scene, args.worlds, args.steps, st, it, steps_per_call=args.steps)
                       for _ in range(2))  # best of 2: the machine is shared
            print(f"| {name} | {it} | {e:.2e} | {drift:.1e} | {rate:,.0f} | {rate / roll:.2f} |", flush=True)


if __name__ == "__main__":
    main()
