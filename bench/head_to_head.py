"""Head-to-head at one world count: MuJoCo's 2-thread rollout and warpphys configurations
measured in alternation for several rounds; each round's ratio is taken against the rollout
measured just before it, and the median and range of the ratios are printed. Robust to the
load bursts of a shared machine that make one-shot ratios swing.

    python bench/head_to_head.py [--scene scenes/chain5.xml] [--worlds 4096] [--rounds 7]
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


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default=os.path.join(HERE, "..", "scenes", "chain5.xml"))
    p.add_argument("--worlds", type=int, default=4096)
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--rounds", type=int, default=7)
    args = p.parse_args()

    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    import warpphys as wpp

    configs = [(s, it) for s in (wpp.SolverType.PGS, wpp.SolverType.COLORED_GS) for it in (4, 8)]
    configs.append((wpp.SolverType.JACOBI, 20))
    ratios = {c: [] for c in configs}
    rates = {c: [] for c in configs}
    rolls = []
    for _ in range(args.rounds):
        for c in configs:
            roll = time_mujoco_rollout(args.scene, args.worlds, args.steps)
            ours = time_warpphys(args.scene, args.worlds, args.steps, c[0], c[1], steps_per_call=args.steps)
            rolls.append(roll)
            rates[c].append(ours)
            ratios[c].append(ours / roll)
    print(f"# {os.path.basename(args.scene)}, {args.worlds} worlds, {args.steps} steps per call,"
          f" {args.rounds} rounds, {machine()}, {datetime.date.today()}")
    print(f"MuJoCo rollout x2: median {np.median(rolls):,.0f} world-steps/s"
          f" (range {min(rolls):,.0f} .. {max(rolls):,.0f})")
    print("| solver | iterations | median world-steps/s | ratio to rollout: median (min .. max) |")
    print("|---|---|---|---|")
    for (s, it), r in ratios.items():
        print(f"| {s.cli_name} | {it} | {np.median(rates[(s, it)]):,.0f} | {np.median(r):.2f}"
              f" ({min(r):.2f} .. {max(r):.2f}) |")


if __name__ == "__main__":
    main()
