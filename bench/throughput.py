"""Throughput: world-steps/s of each warpphys solver next to MuJoCo C on the same MJCF, measured
in the same run, printed as ratios to MuJoCo's 2-thread rollout.

Each rate is the best of ``--repeat`` interleaved runs. Each warpphys solver runs the whole rollout in one ``Solver.step(..., steps=S)`` call (as
``mujoco.rollout`` does); the last column is PGS called once per step (the RL-style loop).

    python bench/throughput.py [--scene scenes/chain5.xml] [--worlds 1 64 1024 4096] [--steps 200]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from common import machine, time_mujoco_loop, time_mujoco_rollout, time_warpphys  # noqa: E402


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default=os.path.join(HERE, "..", "scenes", "chain5.xml"))
    p.add_argument("--worlds", type=int, nargs="+", default=[1, 64, 1024, 4096])
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--iterations", type=int, default=None, help="override every solver's iterations")
    p.add_argument("--repeat", type=int, default=2,
                   help="interleaved repeats per world count; the best rate of each is kept (noise)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--json", default=None, help="append one JSON line per measurement to this file")
    args = p.parse_args()

    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    import warpphys as wpp

    print(f"# {os.path.basename(args.scene)}, {args.steps} steps, {machine()}, {datetime.date.today()}")
    print("| worlds | MuJoCo loop | MuJoCo rollout x2 | " + " | ".join(
        f"{s.cli_name} (x rollout)" for s in wpp.SolverType.maximal()) + " | pgs, 1 step per call (x rollout) |")
    print("|---|---|---|" + "---|" * (len(wpp.SolverType.maximal()) + 1))
    rows = []
    for n in args.worlds:
        # MuJoCo's loop is slow; fewer steps keep the run short without changing a per-step rate.
        loop = time_mujoco_loop(args.scene, n, max(2, args.steps * 64 // max(n, 64)))
        roll = time_mujoco_rollout(args.scene, n, args.steps)
        def measure(solver_type, per_call):
            try:
                return time_warpphys(args.scene, n, args.steps, solver_type, args.iterations,
                                     args.device, steps_per_call=per_call)
            except wpp.SimulationError:
                return float("nan")  # the run went non-finite: reported, not timed

        def best(a, b):
            return float("nan") if a != a or b != b else max(a, b)

        roll, single = 0.0, 0.0
        ours = {s: 0.0 for s in wpp.SolverType.maximal()}
        # Interleave the repeats so a burst of load on the shared machine hits both sides.
        for _ in range(args.repeat):
            roll = max(roll, time_mujoco_rollout(args.scene, n, args.steps))
            for s in wpp.SolverType.maximal():
                ours[s] = best(ours[s], measure(s, args.steps))
            single = best(single, measure(wpp.SolverType.PGS, 1))
        cells = " | ".join("diverged" if v != v else f"{v:,.0f} ({v / roll:.2f})"
                           for v in list(ours.values()) + [single])
        print(f"| {n} | {loop:,.0f} | {roll:,.0f} | {cells} |", flush=True)
        rows.append({"scene": os.path.basename(args.scene), "worlds": n, "steps": args.steps,
                     "mujoco_loop": loop, "mujoco_rollout2": roll, "device": args.device,
                     "warpphys_pgs_single_step_calls": single,
                     **{f"warpphys_{s.cli_name}": v for s, v in ours.items()}})
    if args.json:
        with open(args.json, "a") as f:
            for r in rows:
                f.write(json.dumps(r) + "\n")


if __name__ == "__main__":
    main()
