"""Cost of recording a run for viewing: the same `warpphys run` with and without --rerun (and
--usd-out), measured in alternating rounds in one process; medians and ranges of the ratios.

    python bench/record_cost.py [--scene box_pile] [--worlds 1024] [--steps 500]
                                [--record-every 10] [--view-worlds 0] [--rounds 9]

Variants (same scene, worlds, steps, solver):
  plain   no recording (100 steps per launch)
  npz     --out x.npz --record-every K: the launch size a recording forces, no viewer output
  rerun   --rerun x.rrd --record-every K --view-worlds ...
  usd     --usd-out x.usda --record-every K
Reported per recording variant: its stepping time wall_s, record_s (logging, writing, closing;
timed apart from the stepping by the CLI) and the overhead (wall_s + record_s) / plain wall_s - 1,
which also holds what the smaller launches and rerun's background writer thread cost the
stepping. Then the same comparison in process CPU time (all threads), which other processes'
load on a shared machine disturbs less than wall time (``cpu_rounds``). The one-time import of rerun (~0.4 s) and pxr is not in record_s (the CLI imports
them while checking the options) and is printed on its own.
"""

from __future__ import annotations

import argparse
import datetime
import os
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from common import machine  # noqa: E402


def cpu_rounds(args, path: str) -> None:
    """Process CPU time (all threads: warp's and rerun's encoder and writer) of the same stepping
    loop without and with RerunRecorder logging, in alternating rounds: less sensitive than wall
    time to other processes' load on a shared machine.

    A: steps in launches of 100; B: launches of --record-every; C: B plus a log after every launch
    (recorder creation and close included)."""
    import warp as wp

    import warpphys as wpp
    from warpphys import cli
    from warpphys.record import RerunRecorder

    _, model = cli._load(args.scene, args.worlds, args.device)
    solver = wpp.Solver(model, wpp.SolverConfig())
    control = model.control()
    k = args.record_every
    worlds = [int(w) for w in args.view_worlds.split(",")]
    dt = model.timestep

    def loop(chunk, record):
        state = model.state()
        solver.reset()
        c0 = time.process_time()
        rec = RerunRecorder(model, path, worlds) if record else None
        done = 0
        while done < args.steps:
            n = min(chunk, args.steps - done)
            solver.step(state, state, control, dt, steps=n)
            wp.synchronize_device(model.device)
            done += n
            if rec is not None:
                rec.log(state, solver, done * dt, done)
        if rec is not None:
            rec.close()
        return time.process_time() - c0

    for chunk in {100, k}:
        loop(chunk, False)  # compile and capture
    cpu = {"A": [], "B": [], "C": []}
    for r in range(args.rounds):
        for name in ("A", "B", "C")[r % 3:] + ("A", "B", "C")[:r % 3]:
            cpu[name].append(loop(100 if name == "A" else k, name == "C"))
    a, b, c = (np.array(cpu[x]) for x in "ABC")
    print(f"\nprocess CPU time, {args.rounds} rounds: A (launches of 100) median {np.median(a):.3f} s,"
          f" B (launches of {k}) {np.median(b):.3f} s, C (B + rerun log every {k} steps) {np.median(c):.3f} s")
    for label, x, y in (("rerun logging, C / B - 1", c, b), ("recording in all, C / A - 1", c, a),
                        ("launch size, B / A - 1", b, a)):
        ratio = x / y - 1.0
        print(f"  {label}: median {np.median(ratio) * 100:+.1f}% ({ratio.min() * 100:+.1f} .. {ratio.max() * 100:+.1f})")


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default="box_pile")
    p.add_argument("--worlds", type=int, default=1024)
    p.add_argument("--steps", type=int, default=500)
    p.add_argument("--record-every", type=int, default=10)
    p.add_argument("--view-worlds", default="0")
    p.add_argument("--rounds", type=int, default=9)
    p.add_argument("--device", default="cpu")
    args = p.parse_args()

    t = time.perf_counter()
    import rerun  # noqa: F401

    import_rerun = time.perf_counter() - t
    t = time.perf_counter()
    import pxr.Usd  # noqa: F401

    import_pxr = time.perf_counter() - t
    from warpphys import cli

    tmp = tempfile.mkdtemp(prefix="record_cost")
    base = ["run", args.scene, "--worlds", str(args.worlds), "--steps", str(args.steps), "--device", args.device]
    rec = ["--record-every", str(args.record_every)]
    variants = {
        "plain": base,
        "npz": base + rec + ["--out", os.path.join(tmp, "x.npz")],
        "rerun": base + rec + ["--rerun", os.path.join(tmp, "x.rrd"), "--view-worlds", args.view_worlds],
        "usd": base + rec + ["--usd-out", os.path.join(tmp, "x.usda"), "--view-worlds", args.view_worlds],
    }
    parser = cli.build_parser()
    runs = {k: [] for k in variants}
    # One untimed run first: kernel compile and capture for both launch sizes.
    cli.run(parser.parse_args(variants["npz"]))
    keys = list(variants)
    for r in range(args.rounds):
        # The order rotates round to round so that a load burst does not always hit one variant.
        for k in keys[r % len(keys):] + keys[:r % len(keys)]:
            runs[k].append(cli.run(parser.parse_args(variants[k])))
        print(f"round {r + 1}: " + ", ".join(
            f"{k} {s[-1]['wall_s']:.3f}+{s[-1].get('record_s', 0.0):.3f} s" for k, s in runs.items()), flush=True)

    plain = np.array([s["wall_s"] for s in runs["plain"]])
    print(f"\n{args.scene}, {args.worlds} worlds x {args.steps} steps, record every {args.record_every},"
          f" view worlds {args.view_worlds}, {args.rounds} rounds; {machine()};"
          f" {datetime.date.today().isoformat()}")
    print(f"plain stepping: median {np.median(plain):.3f} s"
          f" ({args.worlds * args.steps / np.median(plain):,.0f} world-steps/s)")
    print("| variant | wall_s median | record_s median | record_s / its wall_s | overhead vs plain:"
          " median (min .. max) |")
    print("|---|---|---|---|---|")
    for k in ("npz", "rerun", "usd"):
        wall = np.array([s["wall_s"] for s in runs[k]])
        recs = np.array([s.get("record_s", 0.0) for s in runs[k]])
        over = (wall + recs) / plain - 1.0
        print(f"| {k} | {np.median(wall):.3f} | {np.median(recs):.4f} | {np.median(recs / wall) * 100:.1f}% |"
              f" {np.median(over) * 100:+.1f}% ({over.min() * 100:+.1f} .. {over.max() * 100:+.1f}) |")
    cpu_rounds(args, os.path.join(tmp, "cpu.rrd"))
    print(f"one-time imports (not in record_s): rerun {import_rerun:.2f} s, pxr {import_pxr:.2f} s")
    print(f"rrd size {os.path.getsize(variants['rerun'][-3]) / 1e6:.2f} MB,"
          f" usda size {os.path.getsize(variants['usd'][-3]) / 1e6:.2f} MB")


if __name__ == "__main__":
    main()
