"""SIMD world lanes against the one-world-per-thread layout and MuJoCo, same run.

    python bench/lanes.py [--worlds 1,64,1024,4096,16384] [--steps 200] [--scenes chain5,...] [--cold]

For each scene the reduced solver steps in lanes (contact-free trees: chain5, the double
pendulum, cart-pole, the ball pendulum, Gymnasium's inverted double pendulum; robots whose
contacts are plane-sphere / capsule / box: dm_control's walker, Gymnasium's ant, half cheetah and
walker2d) and world count:
world-steps/s of the reduced solver in lanes (SolverConfig.lanes=None: this CPU's width) and in
the scalar layout (lanes=1), MuJoCo's Python loop over MjData and ``mujoco.rollout`` on 2
threads, all in this process one after another; ratios lanes / scalar and lanes / rollout.
Steps run 100 per call (``Solver.step(steps=100)``, what ``warpphys run`` does) and, with
--per-call, also 1 per call (the pack / unpack at the call boundary every step).
``--cold`` adds the time to the first step from a fresh interpreter with an empty kernel cache,
lanes and scalar. Results go to stdout as a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time


sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import machine, time_mujoco_loop, time_mujoco_rollout  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def scene_path(name: str) -> str | None:
    """scenes/NAME.xml, gym_NAME (Gymnasium's MuJoCo assets) or dm_NAME (dm_control's suite)."""
    try:
        if name.startswith("gym_"):
            import gymnasium

            p = os.path.join(os.path.dirname(gymnasium.__file__), "envs", "mujoco", "assets", name[4:] + ".xml")
        elif name.startswith("dm_"):
            import dm_control

            p = os.path.join(os.path.dirname(dm_control.__file__), "suite", name[3:] + ".xml")
        else:
            p = os.path.join(ROOT, "scenes", f"{name}.xml")
    except ImportError:
        return None
    return p if os.path.exists(p) else None


def time_lanes(path: str, worlds: int, steps: int, lanes, per_call: int) -> tuple[float, int]:
    import warp as wp

    import warpphys as wpp

    model, _ = wpp.load_mjcf(path, worlds, "cpu")
    solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED, lanes=lanes))
    state, control = model.state(), model.control()
    solver.compile()  # both kernels, so the timed steps run in the layout asked for
    solver.step(state, state, control, model.timestep, steps=per_call)  # capture
    wp.synchronize_device("cpu")
    t = time.perf_counter()
    for _ in range(steps // per_call):
        solver.step(state, state, control, model.timestep, steps=per_call)
    wp.synchronize_device("cpu")
    el = time.perf_counter() - t
    solver.check()
    return worlds * (steps // per_call) * per_call / el, solver.lanes


def cold_first_step(path: str, lanes) -> float:
    """Seconds from a fresh interpreter to the end of the first step, empty kernel cache."""
    code = (
        "import time; t0 = time.perf_counter()\n"
        "import warp as wp; wp.config.quiet = True; import warpphys as wpp\n"
        f"model, _ = wpp.load_mjcf({path!r}, world_count=64, device='cpu')\n"
        f"solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED, lanes={lanes!r}))\n"
        "state, control = model.state(), model.control()\n"
        "solver.step(state, state, control, model.timestep); wp.synchronize_device('cpu')\n"
        "print(time.perf_counter() - t0)\n"
    )
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, WARP_CACHE_PATH=cache)
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--worlds", default="1,64,1024,4096,16384")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--scenes", default="chain5,double_pendulum,cartpole,ball_pendulum,gym_inverted_double_pendulum,"
                                        "dm_walker,gym_ant,gym_half_cheetah,gym_walker2d")
    ap.add_argument("--per-call", action="store_true", help="also time 1 step per Solver.step call")
    ap.add_argument("--cold", action="store_true", help="time to first step with an empty kernel cache")
    ap.add_argument("--json", action="store_true", help="also print one JSON line per row")
    args = ap.parse_args()
    worlds = [int(w) for w in args.worlds.split(",")]
    print(f"machine: {machine()}; date {time.strftime('%Y-%m-%d')}; steps {args.steps}, 100 per call")
    print()
    print("| scene | worlds | lanes ws/s | scalar ws/s | MuJoCo loop | MuJoCo rollout (2 thr) | lanes / scalar |"
          " lanes / rollout |" + (" lanes 1/call / scalar 1/call |" if args.per_call else ""))
    print("|---|---|---|---|---|---|---|---|" + ("---|" if args.per_call else ""))
    for name in args.scenes.split(","):
        path = scene_path(name)
        if path is None:
            print(f"| {name} | skipped: not installed |")
            continue
        for w in worlds:
            steps = args.steps if w >= 64 else max(args.steps, 1000)
            steps -= steps % 100
            lane_rate, width = time_lanes(path, w, steps, None, 100)
            scalar_rate, _ = time_lanes(path, w, steps, 1, 100)
            loop = time_mujoco_loop(path, w, max(20, steps // max(1, w // 64)))
            roll = time_mujoco_rollout(path, w, steps)
            row = (f"| {name} | {w} | {lane_rate:,.0f} | {scalar_rate:,.0f} | {loop:,.0f} | {roll:,.0f} |"
                   f" {lane_rate / scalar_rate:.2f} | {lane_rate / roll:.2f} |")
            extra = {}
            if args.per_call:
                l1, _ = time_lanes(path, w, 100, None, 1)
                s1, _ = time_lanes(path, w, 100, 1, 1)
                row += f" {l1 / s1:.2f} |"
                extra = {"lanes_1_per_call": l1, "scalar_1_per_call": s1}
            print(row, flush=True)
            if args.json:
                print(json.dumps({"scene": name, "worlds": w, "lanes": width, "lanes_ws": lane_rate,
                                  "scalar_ws": scalar_rate, "mujoco_loop_ws": loop, "mujoco_rollout_ws": roll,
                                  **extra}))
    if args.cold:
        print()
        print("| scene | first step, cold, lanes [s] | first step, cold, scalar [s] | ratio |")
        print("|---|---|---|---|")
        for name in args.scenes.split(","):
            path = scene_path(name)
            if path is None:
                continue
            cl, cs = cold_first_step(path, None), cold_first_step(path, 1)
            print(f"| {name} | {cl:.1f} | {cs:.1f} | {cl / cs:.2f} |", flush=True)


if __name__ == "__main__":
    main()
