"""Robot models from dm_control and Gymnasium: the reduced solver against MuJoCo in one run.

For each model and world count N: zero control and a fixed random control sequence (uniform in
the actuators' ctrlrange, a new value every ``--hold`` steps, the same sequence for both
engines), every world from its own perturbed start (warpphys.oracle.perturbed_start, seed =
world index mod 16). Timed, in this process: warpphys's reduced solver (CPU threads; compile
and graph capture excluded), MuJoCo's plain Python loop of mj_step (N = 1 only) and
``mujoco.rollout`` over 2 threads. The maximal solvers are tried too and listed when they refuse
(these models have actuators). Next to each figure: the trajectory error (max over the first 16
worlds and the bodies of |x_warpphys - x_mujoco| at the end of the run [m]: MuJoCo at the model's
own integrator; with contacts the two contact models part while landing, so it is a distance
between two simulations, not an error of one) and the deepest contact [mm] over the run (max
and median over the first 16 worlds for both engines, from an untimed pass; warpphys's max over
all N worlds too). Any contact pair counts (floor and self-contacts).

Also: time to the first step with an empty Warp kernel cache (a subprocess with WARP_CACHE_PATH
at a fresh temporary folder) for the dm_control humanoid.

    python bench/robots.py                       # N = 1, 64, 1024
    python bench/robots.py --worlds 1,64,1024,4096 --steps 200 --markdown
"""

from __future__ import annotations

import argparse
import datetime
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time
import warnings

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import machine  # noqa: E402

MODELS = [("dm_control", "cheetah.xml"), ("dm_control", "hopper.xml"), ("dm_control", "walker.xml"),
          ("dm_control", "humanoid.xml"), ("gymnasium", "ant.xml"), ("gymnasium", "humanoid.xml"),
          ("dm_control", "manipulator.xml"), ("dm_control", "quadruped.xml")]
ERR_WORLDS = 16
# The machine is shared and a short run is noisy: each rate is the median of repeated runs of
# the same --steps from the same start, repeated until MIN_TIME_S have passed (at least 3 runs).
MIN_TIME_S = 1.0
MIN_REPEATS = 3


def timed(run) -> float:
    """Median seconds of ``run()`` (which resets and runs once) over the repeats."""
    times, total = [], 0.0
    while len(times) < MIN_REPEATS or total < MIN_TIME_S:
        t = run()
        times.append(t)
        total += t
    return float(np.median(times))


def model_path(package: str, name: str) -> str | None:
    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        return None
    root = spec.submodule_search_locations[0]
    sub = ("suite",) if package == "dm_control" else ("envs", "mujoco", "assets")
    return os.path.join(root, *sub, name)


def starts(mjm, worlds: int):
    """(N, nq) qpos and (N, nv) qvel of the perturbed starts, seeds world % 16."""
    from warpphys.oracle import perturbed_start

    ds = [perturbed_start(mjm, seed=s, qpos_noise=0.05, qvel_noise=0.1) for s in range(min(worlds, 16))]
    idx = np.arange(worlds) % len(ds)
    return np.stack([ds[i].qpos for i in idx]), np.stack([ds[i].qvel for i in idx])


def control_sequence(mjm, worlds: int, chunks: int, random: bool, seed: int = 7) -> np.ndarray:
    """(chunks, N, nu) controls, each held for one chunk of steps."""
    if not random:
        return np.zeros((chunks, worlds, mjm.nu))
    lo, hi = mjm.actuator_ctrlrange[:, 0], mjm.actuator_ctrlrange[:, 1]
    lim = mjm.actuator_ctrllimited.astype(bool)
    lo, hi = np.where(lim, lo, -1.0), np.where(lim, hi, 1.0)
    rng = np.random.default_rng(seed)
    return lo + (hi - lo) * rng.random((chunks, worlds, mjm.nu))


def run_warpphys(path, qpos, qvel, ctrl, hold):
    """(world-steps/s, final (N, B, 3) body positions, deepest contact [m], solver status)."""
    import warp as wp

    import warpphys as wpp
    from warpphys.tree import qpos_to_joint_q

    worlds = qpos.shape[0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        model, mjm = wpp.load_mjcf(path, world_count=worlds, device="cpu")
    maximal = []
    for st in wpp.SolverType.maximal():
        try:
            wpp.Solver(model, wpp.SolverConfig(solver=st))
            maximal.append(f"{st.cli_name}: runs (not timed)")
        except wpp.errors.SceneError as e:
            maximal.append(f"{st.cli_name}: refused ({str(e).split('cannot simulate: ')[-1].split(':')[0]})")
    solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED))
    state, control = model.state(), model.control()
    q0 = wp.array(qpos_to_joint_q(mjm, qpos).astype(np.float32), dtype=float, device="cpu")
    qd0 = wp.array(qvel.astype(np.float32), dtype=float, device="cpu")
    seq = [wp.array(c.astype(np.float32), dtype=float, device="cpu") for c in ctrl]
    dt = float(mjm.opt.timestep)

    def reset():
        wp.copy(state.joint_q, q0)
        wp.copy(state.joint_qd, qd0)
        if state.act is not None:
            state.act.zero_()  # MuJoCo's rollout starts from a fresh MjData's act: zeros
        solver.reset()

    reset()
    wp.copy(control.ctrl, seq[0])
    solver.step(state, state, control, dt, steps=hold)  # compile + graph capture
    wp.synchronize_device("cpu")

    def once():
        reset()
        wp.synchronize_device("cpu")
        t = time.perf_counter()
        for c in seq:
            wp.copy(control.ctrl, c)
            solver.step(state, state, control, dt, steps=hold)
        wp.synchronize_device("cpu")
        return time.perf_counter() - t

    el = timed(once)
    status = "ok"
    try:
        solver.check()
    except wpp.errors.SimulationError as e:
        status = str(e).split(":")[0]
    # Untimed pass: the same run one step per call, the deepest contact of every world over it.
    reset()
    depth = np.zeros(worlds)
    s = solver.scratch
    for c in seq:
        wp.copy(control.ctrl, c)
        for _ in range(hold):
            solver.step(state, state, control, dt)
            if solver.contact_capacity:
                count = np.minimum(s.contact_count.numpy(), solver.contact_capacity)
                sep = s.contact_sep.numpy()
                mask = np.arange(sep.shape[1])[None, :] < count[:, None]
                depth = np.maximum(depth, -np.where(mask, sep, np.inf).min(axis=1))
    return worlds * len(seq) * hold / el, state.body_q.numpy()[:, :, :3].astype(np.float64), depth, status, maximal


def run_mujoco_loop(mjm, qpos, qvel, ctrl, hold) -> float:
    import mujoco

    d = mujoco.MjData(mjm)

    def once():
        mujoco.mj_resetData(mjm, d)
        d.qpos[:], d.qvel[:] = qpos[0], qvel[0]
        t = time.perf_counter()
        for c in ctrl:
            d.ctrl[:] = c[0]
            for _ in range(hold):
                mujoco.mj_step(mjm, d)
        return time.perf_counter() - t

    return len(ctrl) * hold / timed(once)


def mujoco_quality(mjm, qpos, qvel, ctrl, hold):
    """Final body positions and the deepest contact over the run of the first ERR_WORLDS worlds
    (a plain loop: rollout returns states only)."""
    import mujoco

    n = min(qpos.shape[0], ERR_WORLDS)
    x = np.zeros((n, mjm.nbody - 1, 3))
    depth = np.zeros(n)
    for w in range(n):
        d = mujoco.MjData(mjm)
        d.qpos[:], d.qvel[:] = qpos[w], qvel[w]
        for c in ctrl:
            d.ctrl[:] = c[w]
            for _ in range(hold):
                mujoco.mj_step(mjm, d)
                if d.ncon:
                    depth[w] = max(depth[w], float(-d.contact.dist[:d.ncon].min()))
        mujoco.mj_forward(mjm, d)
        x[w] = d.xpos[1:]
    return x, depth


def run_mujoco_rollout(mjm, qpos, qvel, ctrl, hold, nthread=2):
    """(world-steps/s, final body positions of the first ERR_WORLDS worlds)."""
    import mujoco
    from mujoco import rollout

    worlds = qpos.shape[0]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    d = mujoco.MjData(mjm)
    init = np.zeros((worlds, mujoco.mj_stateSize(mjm, spec)))
    for w in range(worlds):
        d.qpos[:], d.qvel[:] = qpos[w], qvel[w]
        mujoco.mj_getState(mjm, d, init[w], spec)
    control = np.repeat(np.transpose(ctrl, (1, 0, 2)), hold, axis=1)  # (N, T, nu)
    nstep = control.shape[1]
    datas = [mujoco.MjData(mjm) for _ in range(nthread)]
    with rollout.Rollout(nthread=nthread) as r:
        r.rollout(mjm, datas, init[:1], control[:1, :2], nstep=2)  # warm the pool
        out = {}

        def once():
            t = time.perf_counter()
            out["state"], _ = r.rollout(mjm, datas, init, control, nstep=nstep)
            return time.perf_counter() - t

        rate = worlds * nstep / timed(once)
        state = out["state"]
    n = min(worlds, ERR_WORLDS)
    x = np.zeros((n, mjm.nbody - 1, 3))
    for w in range(n):
        mujoco.mj_setState(mjm, d, state[w, -1], spec)
        mujoco.mj_forward(mjm, d)
        x[w] = d.xpos[1:]
    return rate, x


def first_step_cold(path: str) -> dict:
    """Seconds from a fresh interpreter to the end of the first step with an empty kernel cache."""
    code = (
        "import time, warnings; t0 = time.perf_counter()\n"
        "import warp as wp; wp.config.quiet = True; import warpphys as wpp; t1 = time.perf_counter()\n"
        "warnings.simplefilter('ignore')\n"
        f"model, mjm = wpp.load_mjcf({path!r}, world_count=1, device='cpu'); t2 = time.perf_counter()\n"
        "solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED))\n"
        "state, control = model.state(), model.control()\n"
        "solver.step(state, state, control, model.timestep); wp.synchronize_device('cpu')\n"
        "t3 = time.perf_counter(); import json\n"
        "print(json.dumps({'import_s': t1 - t0, 'load_s': t2 - t1, 'first_step_s': t3 - t2, 'total_s': t3 - t0}))\n"
    )
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, WARP_CACHE_PATH=cache)
        t = time.perf_counter()
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        wall = time.perf_counter() - t
    res = json.loads(out.stdout.strip().splitlines()[-1])
    res["process_wall_s"] = wall
    return res


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--worlds", default="1,64,1024", help="comma-separated world counts (default 1,64,1024)")
    ap.add_argument("--steps", type=int, default=200, help="steps per run (a multiple of --hold)")
    ap.add_argument("--hold", type=int, default=10, help="steps each random control is held")
    ap.add_argument("--models", default="", help="comma-separated file names to restrict to (e.g. cheetah.xml)")
    ap.add_argument("--no-cold", action="store_true", help="skip the empty-cache first-step timing")
    ap.add_argument("--markdown", action="store_true", help="print the table as markdown")
    args = ap.parse_args()
    import mujoco

    worlds_list = [int(w) for w in args.worlds.split(",")]
    chunks = args.steps // args.hold
    rows = []
    for package, name in MODELS:
        if args.models and name not in args.models.split(","):
            continue
        label = f"{'dm' if package == 'dm_control' else 'gym'} {name[:-4]}"
        path = model_path(package, name)
        if path is None:
            rows.append((label, "-", "-", f"{package} not installed"))
            continue
        try:
            import warpphys as wpp

            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                wpp.load_mjcf(path, world_count=1, device="cpu")
        except Exception as e:  # SceneError: what it needs is the message
            rows.append((label, "-", "-", f"cannot load: {str(e).split(': ', 1)[-1]}"))
            print(rows[-1], flush=True)
            continue
        mjm = mujoco.MjModel.from_xml_path(path)
        for worlds in worlds_list:
            qpos, qvel = starts(mjm, worlds)
            for random in (False, True):
                ctrl = control_sequence(mjm, worlds, chunks, random)
                rate, x, depth, status, maximal = run_warpphys(path, qpos, qvel, ctrl, args.hold)
                loop = run_mujoco_loop(mjm, qpos, qvel, ctrl, args.hold) if worlds == 1 else None
                roll, x_roll = run_mujoco_rollout(mjm, qpos, qvel, ctrl, args.hold)
                x_mj, depth_mj = mujoco_quality(mjm, qpos, qvel, ctrl, args.hold)
                n = x_mj.shape[0]
                # The loop and rollout are the same simulation (checked here, 1e-9 m).
                assert np.abs(x_roll - x_mj).max() < 1e-9, np.abs(x_roll - x_mj).max()
                err = float(np.abs(x[:n] - x_mj).max())
                row = dict(model=label, worlds=worlds, control="random" if random else "zero", reduced=rate,
                           mj_loop=loop, mj_rollout2=roll, ratio_rollout=rate / roll,
                           ratio_loop=(rate / loop if loop else None), traj_err_m=err,
                           pen_mm=float(depth[:n].max()) * 1e3, pen_mj_mm=float(depth_mj.max()) * 1e3,
                           pen_median_mm=float(np.median(depth[:n])) * 1e3,
                           pen_median_mj_mm=float(np.median(depth_mj)) * 1e3, pen_all_mm=float(depth.max()) * 1e3, status=status, maximal="; ".join(maximal))
                rows.append(row)
                print(json.dumps(row), flush=True)
    cold = None
    if not args.no_cold:
        path = model_path("dm_control", "humanoid.xml")
        if path is not None:
            cold = first_step_cold(path)
            print(json.dumps({"cold_first_step_dm_humanoid": cold}), flush=True)
    if args.markdown:
        print(f"\n`python bench/robots.py --worlds {args.worlds} --steps {args.steps} --hold {args.hold}`; "
              f"{machine()}; {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC\n")
        print("| model | N | control | reduced [ws/s] | MuJoCo loop [ws/s] | rollout 2 thr [ws/s] |"
              " reduced / rollout | reduced / loop | traj. dist. [m] | pen. max ours / MuJoCo [mm] |"
              " pen. median ours / MuJoCo [mm] | pen. max ours, all N [mm] |")
        print("|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for r in rows:
            if isinstance(r, tuple):
                print(f"| {r[0]} | - | - | {r[3]} | | | | | | | | |")
                continue
            loop = f"{r['mj_loop']:,.0f}" if r["mj_loop"] else ""
            rl = f"{r['ratio_loop']:.2f}" if r["ratio_loop"] else ""
            st = "" if r["status"] == "ok" else f" ({r['status']})"
            print(f"| {r['model']} | {r['worlds']} | {r['control']} | {r['reduced']:,.0f}{st} | {loop} |"
                  f" {r['mj_rollout2']:,.0f} | {r['ratio_rollout']:.2f} | {rl} | {r['traj_err_m']:.3f} |"
                  f" {r['pen_mm']:.2f} / {r['pen_mj_mm']:.2f} | {r['pen_median_mm']:.2f} /"
                  f" {r['pen_median_mj_mm']:.2f} | {r['pen_all_mm']:.2f} |")
        maximal = sorted({r["maximal"] for r in rows if isinstance(r, dict)})
        print("\nMaximal solvers: " + " | ".join(maximal))
        if cold:
            print(f"\nFirst step of dm humanoid with an empty kernel cache: {cold['total_s']:.1f} s from a fresh"
                  f" interpreter (import {cold['import_s']:.1f} s, load {cold['load_s']:.1f} s, compile and first"
                  f" step {cold['first_step_s']:.1f} s)")


if __name__ == "__main__":
    main()
