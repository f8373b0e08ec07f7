"""Broad phase: throughput of sweep and prune against all-pairs on piles of n spheres (a grid of
columns dropped onto a plane), the measurement behind ``warpphys.solver.SAP_MIN_SHAPES``.

    python bench/broad_phase.py [--spheres 8 16 24 32 64] [--worlds 256] [--steps 100]
"""

from __future__ import annotations

import argparse
import datetime
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from common import machine  # noqa: E402


def pile(n: int, worlds: int, seed: int = 0):
    import warpphys as wpp
    from warpphys.types import ShapeType

    rng = np.random.default_rng(seed)
    b = wpp.Builder()
    b.add_shape(ShapeType.PLANE, -1)
    side = int(np.ceil(np.sqrt(n)))
    for i in range(n):
        x, y = (i % side) * 0.25, (i // side) * 0.25
        body = b.add_body(mass=1.0, inertia=[0.004] * 3,
                          pos=(x + rng.uniform(-0.02, 0.02), y, 0.1 + 0.3 * rng.uniform()))
        b.add_shape(ShapeType.SPHERE, body, size=(0.1, 0, 0))
    return b.finalize(worlds, "cpu")


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--spheres", type=int, nargs="+", default=[8, 16, 24, 32, 64])
    p.add_argument("--worlds", type=int, default=256)
    p.add_argument("--steps", type=int, default=100)
    args = p.parse_args()

    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    import warpphys as wpp
    from warpphys.types import BroadPhase

    print(f"# sphere piles, {args.worlds} worlds, {args.steps} steps per call, {machine()}, {datetime.date.today()}")
    print("| spheres | all-pairs | sap | sap / all-pairs |")
    print("|---|---|---|---|")
    for n in args.spheres:
        model = pile(n, args.worlds)
        rates = {}
        for bp in (BroadPhase.ALL_PAIRS, BroadPhase.SAP):
            s = wpp.Solver(model, wpp.SolverConfig(broad_phase=bp))
            state, control = model.state(), model.control()
            s.step(state, state, control, 0.002, steps=args.steps)  # compile, capture, first drop
            best = 0.0
            for _ in range(3):
                t = time.perf_counter()
                s.step(state, state, control, 0.002, steps=args.steps)
                best = max(best, args.worlds * args.steps / (time.perf_counter() - t))
            s.check()
            rates[bp] = best
        a, b = rates[BroadPhase.ALL_PAIRS], rates[BroadPhase.SAP]
        print(f"| {n} | {a:,.0f} | {b:,.0f} | {b / a:.2f} |", flush=True)


if __name__ == "__main__":
    main()
