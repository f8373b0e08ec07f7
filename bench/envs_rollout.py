"""Random-action env-steps/s of warpphys.envs against MuJoCo C and Gymnasium's own vector env.

For each task and world count N, in the same process:

* warpphys: ``warpphys.envs.make_vec(task, N)``, ``step`` with uniform random actions in the
  action space (pre-drawn on the device), observations, rewards, terminations and autoresets
  included;
* MuJoCo C: ``mujoco.rollout`` over 2 threads from the same initial states, each random action
  held for the task's frame skip: physics only (no observation, reward or reset);
* Gymnasium: ``gymnasium.make_vec(task, n, vectorization_mode="sync")`` at a small n (it steps one
  MjData per env in Python).

An env-step is one world advancing frame_skip physics steps. Run: ``python bench/envs_rollout.py``
(``--tasks``, ``--worlds``, ``--steps``, ``--gym-envs``, ``--json``).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import machine


def best(fn, repeats: int) -> float:
    return min(fn() for _ in range(repeats))


def time_warpphys(task: str, n: int, steps: int, repeats: int) -> float:
    import warp as wp

    import warpphys.envs as E

    env = E.make_vec(task, n, seed=0)
    env.solver.compile()  # wait for the lane kernel (built in the background), so the timed steps run in lanes
    space = env.single_action_space
    rng = np.random.default_rng(0)
    acts = rng.uniform(space.low, space.high, (steps, n) + space.shape).astype(np.float32)
    acts = wp.array(acts, dtype=float, device=env.device)
    env.reset()
    env.step(acts[0])  # graph capture
    wp.synchronize_device(env.device)

    def once():
        t = time.perf_counter()
        for k in range(steps):
            env.step(acts[k])
        wp.synchronize_device(env.device)
        return time.perf_counter() - t

    rate = n * steps / best(once, repeats)
    env.solver.check()  # no world overflowed its contact buffer or went non-finite
    return rate


def time_rollout(task: str, n: int, steps: int, repeats: int, nthread: int = 2, euler: bool = False) -> float:
    """MuJoCo's env-steps/s on the model as written, or (``euler``) with its integrator set
    to Euler, the step the engine takes for RK4 models."""
    import mujoco
    from mujoco import rollout

    import warpphys.envs as E

    spec_t = E.TASKS[task]
    m = mujoco.MjModel.from_xml_path(os.path.join(E.gymnasium_assets(), spec_t.xml_file))
    if euler:
        m.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    d = mujoco.MjData(m)
    init = np.zeros((n, mujoco.mj_stateSize(m, spec)))
    rng = np.random.default_rng(0)
    # The start states' spread (Reacher-v5 and Pusher-v5 reset otherwise and name no scale; the
    # rate of the rollout does not hinge on it).
    s = spec_t.kwargs.get("reset_noise_scale", 0.005)
    for w in range(n):
        d.qpos[:] = m.qpos0 + rng.uniform(-s, s, m.nq)
        d.qvel[:] = rng.uniform(-s, s, m.nv)
        mujoco.mj_getState(m, d, init[w], spec)
    lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
    ctrl = np.repeat(rng.uniform(lo, hi, (n, steps, m.nu)), spec_t.frame_skip, axis=1)
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    with rollout.Rollout(nthread=nthread) as r:
        r.rollout(m, datas, init[:1], ctrl[:1, :2], nstep=2)  # warm the pool

        def once():
            t = time.perf_counter()
            r.rollout(m, datas, init, ctrl, nstep=ctrl.shape[1])
            return time.perf_counter() - t

        return n * steps / best(once, repeats)


def time_gymnasium(task: str, n: int, steps: int) -> float:
    import gymnasium as gym

    envs = gym.make_vec(task, num_envs=n, vectorization_mode="sync")
    envs.reset(seed=0)
    envs.action_space.seed(0)
    acts = [envs.action_space.sample() for _ in range(steps)]
    t = time.perf_counter()
    for a in acts:
        envs.step(a)
    el = time.perf_counter() - t
    envs.close()
    return n * steps / el


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default="InvertedPendulum-v5,HalfCheetah-v5,Ant-v5")
    ap.add_argument("--worlds", default="1024,4096")
    ap.add_argument("--steps", type=int, default=20, help="env steps per timed round")
    ap.add_argument("--repeats", type=int, default=3, help="timed rounds (best kept)")
    ap.add_argument("--gym-envs", type=int, default=16)
    ap.add_argument("--gym-steps", type=int, default=200)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    import warp as wp

    wp.config.quiet = True
    rows = []
    for task in args.tasks.split(","):
        gym_rate = time_gymnasium(task, args.gym_envs, args.gym_steps)
        for n in (int(v) for v in args.worlds.split(",")):
            ours = time_warpphys(task, n, args.steps, args.repeats)
            roll = time_rollout(task, n, args.steps, args.repeats)
            import mujoco

            import warpphys.envs as E

            rk4 = mujoco.MjModel.from_xml_path(os.path.join(E.gymnasium_assets(), E.TASKS[task].xml_file)
                                               ).opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
            roll_euler = time_rollout(task, n, args.steps, args.repeats, euler=True) if rk4 else roll
            rows.append(dict(task=task, worlds=n, warpphys=ours, rollout2=roll, rollout2_euler=roll_euler,
                             model_rk4=bool(rk4), gymnasium=gym_rate,
                             gym_envs=args.gym_envs, ratio_rollout=ours / roll, ratio_gym=ours / gym_rate))
            print(f"{task} N={n}: warpphys {ours:,.0f}  rollout(2 thr) {roll:,.0f}  gymnasium sync"
                  f"({args.gym_envs}) {gym_rate:,.0f} env-steps/s", file=sys.stderr, flush=True)
    print(f"\n{machine()}, {datetime.date.today()}; `python bench/envs_rollout.py"
          f" --tasks {args.tasks} --worlds {args.worlds} --steps {args.steps}`\n")
    print("| task | N | warpphys.envs [env-steps/s] | mujoco.rollout 2 thr, physics only | ours / rollout |"
          " rollout with Euler (RK4 models) | ours / that |"
          f" Gymnasium sync vector env ({args.gym_envs} envs) | ours / Gymnasium |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        eu = (f"{r['rollout2_euler']:,.0f} | {r['warpphys'] / r['rollout2_euler']:.2f}" if r["model_rk4"]
              else "(Euler model) | -")
        print(f"| {r['task']} | {r['worlds']} | {r['warpphys']:,.0f} | {r['rollout2']:,.0f} | {r['ratio_rollout']:.2f}"
              f" | {eu} | {r['gymnasium']:,.0f} | {r['ratio_gym']:.0f} |")
    if args.json:
        print(json.dumps(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
