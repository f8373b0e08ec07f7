"""Env-steps/s of warpphys.envs sharded over Ray actors (warpphys.distributed) against one process.

In one run, on a local Ray cluster of this machine's cores, random actions (pre-drawn numpy
arrays, as a learner would pass them), N worlds in total:

* one process: ``warpphys.envs.make_vec(task, N, backend=NUMPY)``, the solver on all cores;
* Ray, 1 shard: one actor owning all N worlds (its solver on all cores): Ray's cost alone;
* Ray, K shards: K actors of N / K worlds, one core each.

Each ``step`` sends every actor its rows of the actions and gathers its observations, rewards,
terminations, truncations and infos as numpy arrays (copies: the env buffers are overwritten by
the next step). Run: ``python bench/envs_ray.py [--task HalfCheetah-v5] [--worlds 4096]
[--shards 2] [--steps 50]``.
"""

from __future__ import annotations

import argparse
import datetime
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import machine


def timed(env, acts, repeats: int) -> float:
    env.reset(seed=0)
    env.step(acts[0])  # graph capture
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        for a in acts:
            env.step(a)
        best = min(best, time.perf_counter() - t)
    return acts.shape[0] * acts.shape[1] / best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="HalfCheetah-v5")
    ap.add_argument("--worlds", type=int, default=4096)
    ap.add_argument("--shards", type=int, default=2)
    ap.add_argument("--steps", type=int, default=50, help="env steps per timed round")
    ap.add_argument("--repeats", type=int, default=3, help="timed rounds (best kept)")
    args = ap.parse_args(argv)
    import ray
    import warp as wp

    import warpphys.envs as E
    from warpphys.distributed import ray_vec

    wp.config.quiet = True
    cores = os.cpu_count() or 1
    one = E.make_vec(args.task, args.worlds, seed=0, backend=E.ArrayBackend.NUMPY)
    space = one.single_action_space
    acts = np.random.default_rng(0).uniform(space.low, space.high,
                                            (args.steps, args.worlds) + space.shape).astype(np.float32)
    rows = [("one process", cores, timed(one, acts, args.repeats))]
    del one
    ray.init(num_cpus=cores, include_dashboard=False, log_to_driver=False)
    for shards, cpus in ((1, cores), (args.shards, max(1, cores // args.shards))):
        env = ray_vec(args.task, args.worlds, shards, seed=0, num_cpus_per_shard=cpus)
        rows.append((f"Ray, {shards} shard{'s' if shards > 1 else ''} x {cpus} core{'s' if cpus > 1 else ''}",
                     cpus, timed(env, acts, args.repeats)))
        env.close()
    ray.shutdown()
    base = rows[0][2]
    print(f"\n{machine()}, {datetime.date.today()}, ray {ray.__version__}; `python bench/envs_ray.py"
          f" --task {args.task} --worlds {args.worlds} --shards {args.shards} --steps {args.steps}`\n")
    print(f"| {args.task}, {args.worlds} worlds in total | env-steps/s | / one process |")
    print("|---|---|---|")
    for name, _, rate in rows:
        print(f"| {name} | {rate:,.0f} | {rate / base:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
