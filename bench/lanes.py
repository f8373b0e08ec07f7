"""SIMD world lanes against the one-world-per-thread layout and MuJoCo, same run.

    python bench/lanes.py [--worlds 1,64,1024,4096,16384] [--steps 200] [--scenes chain5,...] [--cold]

For each scene the reduced solver steps in lanes (contact-free trees: chain5, the double
pendulum, cart-pole, the ball pendulum, Gymnasium's inverted double pendulum; robots whose
contacts are plane-sphere / capsule / box: dm_control's walker, Gymnasium's ant, half cheetah and
walker2d; with fixed tendons, fluid forces or actuator activations: gym_humanoid,
gym_humanoidstandup, dm_point_mass, dm_swimmer, gym_swimmer, dm_fish) and world count:
world-steps/s of the reduced solver in lanes (SolverConfig.lanes=None: this CPU's width) and in
the scalar layout (lanes=1), MuJoCo's Python loop over MjData and ``mujoco.rollout`` on 2
threads, all in this process one after another; ratios lanes / scalar and lanes / rollout.
Steps run 100 per call (``Solver.step(steps=100)``, what ``warpphys run`` does) and, with
--per-call, also 1 per call (the pack / unpack at the call boundary every step).
``--cold`` adds the time to the first step from a fresh interpreter with an empty kernel cache,
lanes and scalar, and for lanes the time until the lane kernel (built in the background while the
first steps run on the scalar kernel) is loaded. Results go to stdout as a Markdown table.

``--maximal`` benchmarks the maximal solvers in lanes instead (kernels/step_lanes.py; PGS, or
``--solver jacobi``) on the contact scenes (box_pile, mixed_pile, box_stack10 by default, 500
steps from the drop, bench/contacts.py's protocol), with each scene's penetration and drift
(bench/contacts.py's measures; lanes give every world bitwise the scalar trajectory, so they are
one world's, stepped in a lane group) next to MuJoCo's, and ``--stages`` the per-stage time
[us per world-step] of a settled pile (1500 steps in), one thread, thread CPU time (robust to
a shared machine's other load), scalar and lanes.

    python bench/lanes.py --maximal [--worlds 1024,4096] [--stages] [--cold]

(``--cold`` with ``--maximal``: seconds to the first step and to the lane kernel loaded from a
fresh interpreter with an empty kernel cache, 1024 worlds.)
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


def time_lanes(path: str, worlds: int, steps: int, lanes, per_call: int, solver_type=None) -> tuple[float, int]:
    import warp as wp

    import warpphys as wpp

    model, _ = wpp.load_mjcf(path, worlds, "cpu")
    solver = wpp.Solver(model, wpp.SolverConfig(solver=solver_type or wpp.SolverType.REDUCED, lanes=lanes))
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


def cold_first_step(path: str, lanes) -> tuple[float, float]:
    """Seconds from a fresh interpreter to the end of the first step, empty kernel cache, and to
    the lane kernel loaded (``Solver.compile`` waits for its background build; the first step
    time for lanes=1)."""
    code = (
        "import time; t0 = time.perf_counter()\n"
        "import warp as wp; wp.config.quiet = True; import warpphys as wpp\n"
        f"model, _ = wpp.load_mjcf({path!r}, world_count=64, device='cpu')\n"
        f"solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED, lanes={lanes!r}))\n"
        "state, control = model.state(), model.control()\n"
        "solver.step(state, state, control, model.timestep); wp.synchronize_device('cpu')\n"
        "print(time.perf_counter() - t0)\n"
        "solver.compile(); print(time.perf_counter() - t0, getattr(solver, 'lanes_active', False))\n"
    )
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, WARP_CACHE_PATH=cache)
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    # Warp prints its module loads on stdout too: the timings are the lines that are numbers.
    nums = []
    for line in out.stdout.strip().splitlines():
        try:
            nums.append(float(line.split()[0]))
        except (ValueError, IndexError):
            pass
    return nums[0], nums[-1]


MAXIMAL_COLD_CODE = r'''
import time; t0 = time.perf_counter(); c0 = time.process_time()
import warp as wp; wp.config.quiet = True; import warpphys as wpp
model, _ = wpp.load_mjcf(SCENE, 1024, "cpu")
solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.from_cli(SOLVER)))
state, control = model.state(), model.control()
solver.step(state, state, control, model.timestep); wp.synchronize_device("cpu")
t1, c1 = time.perf_counter() - t0, time.process_time() - c0
solver.compile()
t2, c2 = time.perf_counter() - t0, time.process_time() - c0
print(t1, c1, t2, c2, solver.lanes_active)
'''


def maximal_cold(path: str, solver: str) -> list:
    """[wall, process CPU] seconds from a fresh interpreter with an empty kernel cache to the end
    of the first step (the scalar kernel; the lane kernel builds in the background after it),
    then [wall, CPU] to the lane kernel loaded (solver.compile()): 1024 worlds of ``path``."""
    code = MAXIMAL_COLD_CODE.replace("SCENE", repr(path)).replace("SOLVER", repr(solver))
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, WARP_CACHE_PATH=cache)
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return [float(x) for x in out.stdout.strip().splitlines()[-1].split()[:4]]


def maximal_quality(scene: str, solver_type, seconds: float, lanes) -> tuple:
    """bench/contacts.py's penetration [m] and drift of world 0 of a lane group (16 worlds of the
    same drop) stepped with ``lanes``, and whether the steps ran in lanes."""
    from contacts import quality_warpphys

    out: list = []
    deepest, drift = quality_warpphys(scene, solver_type, seconds, worlds=16, lanes=lanes, solver_out=out)
    return deepest, drift, out[0].lanes_active


def stage_times(path: str, solver_type, worlds: int, lanes, warm: int = 1500, steps: int = 20,
                repeat: int = 3) -> tuple[list, float]:
    """[(stage, us per world-step)], total: the solver's own launch truncated after each stage
    (warpphys.bench_suite.StageLauncher, kernels/stage_probe.py's method) from a settled state,
    one thread, best of ``repeat`` thread-CPU times, differences of consecutive prefixes."""
    import math

    import warp as wp

    import warpphys as wpp
    from warpphys.bench_suite import StageLauncher
    from warpphys.kernels.step import make_step_kernel

    model, _ = wpp.load_mjcf(path, worlds, "cpu")
    s = wpp.Solver(model, wpp.SolverConfig(solver=solver_type, lanes=lanes, graph=False, threads=1))
    s.compile()
    state, control = model.state(), model.control()
    s.step(state, state, control, model.timestep, steps=warm)
    wp.synchronize_device("cpu")
    start, work = model.state(), model.state()
    start.assign(state)
    f = model.features
    numbered = make_step_kernel(f.joint_types, f.has_limit, f.has_drive, int(s.config.solver), f.contact_types,
                                int(s.broad_phase), f.has_plane_pairs, f.has_bounded_pairs).numbered_stages
    launch = StageLauncher(s, None)
    best = {n: math.inf for n, _ in numbered}
    for _ in range(repeat):
        for n, _ in numbered:
            work.assign(start)
            wp.synchronize_device("cpu")
            t = time.thread_time()
            launch.run(work, control, model.timestep, steps, n)
            wp.synchronize_device("cpu")
            best[n] = min(best[n], time.thread_time() - t)
    out, prev = [], 0.0
    for n, name in numbered:
        t = best[n] / (worlds * steps) * 1e6
        out.append((name, t - prev))
        prev = t
    return out, prev


REDUCED_STAGES = ("pack, forward kinematics, tree motion, unpack", "contacts (broad / narrow phase; lanes: slots)",
                  "mass matrix, bias, tendons, applied forces, factor, free motion", "rows in joint space",
                  "warm start", "gauss-seidel sweeps", "implicit damping, integrate joints, checks")


def reduced_stage_times(path: str, worlds: int, lanes, warm: int = 200, steps: int = 20,
                        repeat: int = 3) -> tuple[list, float]:
    """[(stage, us per world-step)], total of the reduced solver: its own launch with
    ``ReducedSolver.stage_stop`` = each stage number in turn (kernels/constants.py RSTAGE_*: a
    launch runs every step's stages up to that one), from the state after ``warm`` steps, one
    thread, best of ``repeat`` thread-CPU times, differences of consecutive prefixes. Zero
    controls; the same stages in both kernels (lanes: the pack and unpack go with stage 0)."""
    import math

    import warp as wp

    import warpphys as wpp
    from warpphys.kernels.constants import RSTAGE_ALL

    model, mjm = wpp.load_mjcf(path, world_count=worlds)
    s = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED, lanes=lanes, graph=False, threads=1))
    s.compile()
    state, control = model.state(), model.control()
    dt = mjm.opt.timestep
    s.step(state, state, control, dt, steps=warm)
    wp.synchronize_device("cpu")
    start, work = model.state(), model.state()
    start.assign(state)
    best = [math.inf] * (RSTAGE_ALL + 1)
    for _ in range(repeat):
        for n in range(RSTAGE_ALL + 1):
            work.assign(start)
            s.stage_stop = n
            wp.synchronize_device("cpu")
            t = time.thread_time()
            s.step(work, work, control, dt, steps=steps)
            wp.synchronize_device("cpu")
            best[n] = min(best[n], time.thread_time() - t)
    s.stage_stop = RSTAGE_ALL
    out, prev = [], 0.0
    for n in range(RSTAGE_ALL + 1):
        t = best[n] / (worlds * steps) * 1e6
        out.append((REDUCED_STAGES[n], t - prev))
        prev = t
    return out, prev


def time_cpu(fn) -> tuple[float, float]:
    """(wall s, process CPU s over all threads) of ``fn()``."""
    t, c = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - t, time.process_time() - c


def maximal_rates(path: str, worlds: int, steps: int, lanes, solver_type) -> dict:
    """World-steps/s of the maximal solver: by wall clock, and per process CPU second times the
    cores (2): what the run gives with the cores to itself, read on a shared machine where the
    wall clock counts the other users' time slices too."""
    import warp as wp

    import warpphys as wpp

    model, _ = wpp.load_mjcf(path, worlds, "cpu")
    solver = wpp.Solver(model, wpp.SolverConfig(solver=solver_type, lanes=lanes))
    state, control = model.state(), model.control()
    solver.compile()
    solver.step(state, state, control, model.timestep, steps=100)  # capture
    wp.synchronize_device("cpu")

    def go():
        for _ in range(steps // 100):
            solver.step(state, state, control, model.timestep, steps=100)
        wp.synchronize_device("cpu")

    wall, cpu = time_cpu(go)
    solver.check()
    n = worlds * (steps // 100) * 100
    return {"wall": n / wall, "cpu": n / cpu * len(solver._split), "lanes": solver.lanes}


def rollout_rates(path: str, worlds: int, steps: int, nthread: int = 2) -> dict:
    """bench/common.time_mujoco_rollout's run (2 threads, pool made first), by wall clock and per
    process CPU second times the threads."""
    import mujoco
    import numpy as np
    from mujoco import rollout

    m = mujoco.MjModel.from_xml_path(path)
    d = mujoco.MjData(m)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    st = np.zeros(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, st, spec)
    init = np.tile(st, (worlds, 1))
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    with rollout.Rollout(nthread=nthread) as r:
        r.rollout(m, datas, init[:1], nstep=2)
        wall, cpu = time_cpu(lambda: r.rollout(m, datas, init, nstep=steps))
    return {"wall": worlds * steps / wall, "cpu": worlds * steps / cpu * nthread}


def main_maximal(args):
    import warp as wp

    wp.config.quiet = True
    import warpphys as wpp
    from contacts import quality_mujoco

    st = wpp.SolverType.from_cli(args.solver)
    worlds = [int(w) for w in args.worlds.split(",")]
    scenes = args.scenes.split(",")
    print(f"machine: {machine()}; date {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; {st.cli_name},"
          f" {args.steps} steps from the drop, 100 per call")
    print()
    print("World-steps/s per CPU: per process CPU second x 2 cores (the machine is shared; wall-clock"
          " rates in the JSON lines)")
    print()
    print("| scene | worlds | lanes ws/s | scalar ws/s | MuJoCo rollout (2 thr) | lanes / scalar | lanes / rollout |"
          " scalar / rollout |")
    print("|---|---|---|---|---|---|---|---|")
    for name in scenes:
        path = scene_path(name)
        for w in worlds:
            lr = maximal_rates(path, w, args.steps, None, st)
            sr = maximal_rates(path, w, args.steps, 1, st)
            rr = rollout_rates(path, w, args.steps)
            print(f"| {name} | {w} | {lr['cpu']:,.0f} | {sr['cpu']:,.0f} | {rr['cpu']:,.0f} |"
                  f" {lr['cpu'] / sr['cpu']:.2f} | {lr['cpu'] / rr['cpu']:.2f} | {sr['cpu'] / rr['cpu']:.2f} |",
                  flush=True)
            if args.json:
                print(json.dumps({"scene": name, "worlds": w, "solver": st.cli_name, "lanes": lr["lanes"],
                                  "lanes_ws": lr, "scalar_ws": sr, "mujoco_rollout_ws": rr}))
    print()
    print(f"Quality over {args.quality_seconds:g} s (bench/contacts.py): deepest penetration in the second half"
          " [mm]; drift: the stack's top box displacement [mm], the piles' fastest non-rolling body [mm/s]")
    print()
    print("| scene | MuJoCo penetration | MuJoCo drift | lanes penetration | lanes drift | scalar penetration |"
          " scalar drift |")
    print("|---|---|---|---|---|---|---|")
    for name in scenes:
        mp, md = quality_mujoco(name, args.quality_seconds)
        lp, ld, active = maximal_quality(name, st, args.quality_seconds, None)
        sp, sd, _ = maximal_quality(name, st, args.quality_seconds, 1)
        assert active
        print(f"| {name} | {mp * 1e3:.3f} | {md * 1e3:.2f} | {lp * 1e3:.3f} | {ld * 1e3:.2f} | {sp * 1e3:.3f} |"
              f" {sd * 1e3:.2f} |", flush=True)
    if args.cold:
        print()
        print("Cold start, 1024 worlds, empty kernel cache, fresh interpreter [s]: to the end of the first step (scalar"
              " kernel) and to the lane kernel loaded, wall clock and process CPU")
        print()
        print("| scene | first step wall | first step CPU | lane kernel loaded wall | lane kernel loaded CPU |")
        print("|---|---|---|---|---|")
        for name in scenes:
            w1, c1, w2, c2 = maximal_cold(scene_path(name), st.cli_name)
            print(f"| {name} | {w1:.1f} | {c1:.1f} | {w2:.1f} | {c2:.1f} |", flush=True)
    if args.stages:
        for name in scenes:
            path = scene_path(name)
            rows = {}
            for lanes in (1, None):
                rows[lanes] = stage_times(path, st, 256, lanes)
            print()
            print(f"Per-stage time, {name}, {st.cli_name}, 256 worlds settled 1500 steps, one thread [us per"
                  " world-step; a negative difference is noise]")
            print()
            print("| stage | one world per thread | lanes |")
            print("|---|---|---|")
            for (n, a), (_, b) in zip(rows[1][0], rows[None][0]):
                print(f"| {n} | {a:.2f} | {b:.2f} |")
            print(f"| (total) | {rows[1][1]:.2f} | {rows[None][1]:.2f} |", flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--worlds", default="1,64,1024,4096,16384")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--scenes", default="chain5,double_pendulum,cartpole,ball_pendulum,gym_inverted_double_pendulum,"
                                        "dm_walker,gym_ant,gym_half_cheetah,gym_walker2d")
    ap.add_argument("--per-call", action="store_true", help="also time 1 step per Solver.step call")
    ap.add_argument("--cold", action="store_true", help="time to first step with an empty kernel cache")
    ap.add_argument("--json", action="store_true", help="also print one JSON line per row")
    ap.add_argument("--maximal", action="store_true", help="the maximal solvers in lanes on the contact scenes")
    ap.add_argument("--solver", default="pgs", choices=("pgs", "jacobi"), help="with --maximal")
    ap.add_argument("--stages", action="store_true", help="per-stage time, scalar and lanes (256 worlds, one thread)")
    ap.add_argument("--quality-seconds", type=float, default=4.0, help="with --maximal")
    args = ap.parse_args()
    if args.maximal:
        if args.scenes == ap.get_default("scenes"):
            args.scenes = "box_pile,mixed_pile,box_stack10"
        if args.worlds == ap.get_default("worlds"):
            args.worlds = "1024,4096"
        if args.steps == ap.get_default("steps"):
            args.steps = 500
        main_maximal(args)
        return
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
    if args.stages:
        for name in args.scenes.split(","):
            path = scene_path(name)
            if path is None:
                continue
            rows = {lanes: reduced_stage_times(path, 256, lanes) for lanes in (1, None)}
            print()
            print(f"Per-stage time, {name}, reduced, 256 worlds after 200 steps, one thread [us per world-step;"
                  " a negative difference is noise]")
            print()
            print("| stage | one world per thread | lanes | scalar / lanes |")
            print("|---|---|---|---|")
            for (n, a), (_, b) in zip(rows[1][0], rows[None][0]):
                print(f"| {n} | {a:.3f} | {b:.3f} | {a / b if b > 0 else float('nan'):.2f} |")
            print(f"| (total) | {rows[1][1]:.3f} | {rows[None][1]:.3f} | {rows[1][1] / rows[None][1]:.2f} |",
                  flush=True)
    if args.cold:
        print()
        print("| scene | first step, cold, lanes [s] | first step, cold, scalar [s] | ratio |"
              " lane kernel loaded, cold [s] |")
        print("|---|---|---|---|---|")
        for name in args.scenes.split(","):
            path = scene_path(name)
            if path is None:
                continue
            (cl, ready), (cs, _) = cold_first_step(path, None), cold_first_step(path, 1)
            print(f"| {name} | {cl:.1f} | {cs:.1f} | {cl / cs:.2f} | {ready:.1f} |", flush=True)


if __name__ == "__main__":
    main()
