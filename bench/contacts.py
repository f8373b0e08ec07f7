"""Contact benchmarks: throughput of each warpphys solver next to MuJoCo C (Python loop and
2-thread ``mujoco.rollout``) on the same MJCF, measured in the same run and printed as ratios to
the rollout, plus the quality of each: the deepest penetration once settled and the drift.

Scenes (issue 3): ``box_pile`` (8 boxes dropped in a column, the drop and settling phase),
``mixed_pile`` (every shape type), ``box_stack10`` (10 stacked boxes at rest).

Quality, from one world stepped ``--quality-seconds`` (MuJoCo: one MjData, mj_step):
* penetration: the deepest contact over the second half of the run (sampled every 10 steps) [mm];
* drift: the top body's displacement from where it settled after the first quarter of the run
  (the stack, which starts 2 mm apart per gap and sinks 2 cm onto itself) or, for the piles, the fastest
  speed at the end among the bodies that cannot roll (boxes, meshes), which should have come to
  rest [mm or mm/s] (spheres, capsules and cylinders may roll on without rolling friction).

    python bench/contacts.py [--scenes box_pile mixed_pile box_stack10] [--worlds 1 64 1024 4096]
        [--steps 500] [--repeat 1]
"""

from __future__ import annotations

import argparse
import datetime
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from common import machine, time_mujoco_loop, time_mujoco_rollout, time_warpphys  # noqa: E402

SCENES = ("box_pile", "mixed_pile", "box_stack10")


def path_of(scene: str) -> str:
    return os.path.join(HERE, "..", "scenes", scene + ".xml")


def non_rolling(scene: str) -> np.ndarray:
    """(B,) bool: bodies whose geoms are all boxes or meshes (MJCF body order, world excluded)."""
    import mujoco

    m = mujoco.MjModel.from_xml_path(path_of(scene))
    keep = np.ones(m.nbody - 1, dtype=bool)
    for g in range(m.ngeom):
        b = int(m.geom_bodyid[g])
        if b > 0 and int(m.geom_type[g]) not in (int(mujoco.mjtGeom.mjGEOM_BOX), int(mujoco.mjtGeom.mjGEOM_MESH)):
            keep[b - 1] = False
    return keep


def drift(scene: str, q0: np.ndarray, q: np.ndarray, qd: np.ndarray) -> float:
    """Stack: top body displacement from q0 (the settled pose) [m]; piles: the fastest
    non-rolling body's speed [m/s]."""
    if "stack" in scene:
        top = int(np.argmax(q0[:, 2]))
        return float(np.linalg.norm(q[top, :3] - q0[top, :3]))
    return float(np.linalg.norm(qd[non_rolling(scene), :3], axis=1).max())


def quality_warpphys(scene: str, solver_type, seconds: float, worlds: int = 1, lanes=None, solver_out=None):
    """Deepest contact [m] over the second half and drift of world 0 (``worlds`` copies of the
    same drop, SolverConfig.lanes ``lanes``; the solver goes into ``solver_out`` (a list) when
    given, e.g. for its ``lanes_active``)."""
    import warpphys as wpp

    model, _ = wpp.load_mjcf(path_of(scene), worlds, "cpu")
    s = wpp.Solver(model, wpp.SolverConfig(solver=solver_type, lanes=lanes))
    s.compile()
    if solver_out is not None:
        solver_out.append(s)
    state, control = model.state(), model.control()
    n = int(round(seconds / model.timestep))
    deepest = 0.0
    for k in range(n // 10):
        if k == n // 40:
            q0 = state.body_q.numpy()[0].copy()
        s.step(state, state, control, model.timestep, steps=10)
        if k >= n // 20:
            c = s.contacts(0)
            if len(c["depth"]):
                deepest = max(deepest, float(c["depth"].max()))
    s.check()
    return deepest, drift(scene, q0, state.body_q.numpy()[0], state.body_qd.numpy()[0])


def quality_mujoco(scene: str, seconds: float):
    import mujoco

    m = mujoco.MjModel.from_xml_path(path_of(scene))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    n = int(round(seconds / m.opt.timestep))
    deepest = 0.0
    for k in range(n):
        if k == n // 4:
            q0 = np.concatenate([d.xpos[1:], d.xquat[1:]], axis=1)
        mujoco.mj_step(m, d)
        if k >= n // 2 and k % 10 == 0 and d.ncon:
            deepest = max(deepest, float(-min(c.dist for c in d.contact[:d.ncon])))
    q = np.concatenate([d.xpos[1:], d.xquat[1:]], axis=1)
    # Free bodies' COM velocity: qvel's linear part of each free joint (world frame).
    qd = np.zeros((m.nbody - 1, 6))
    for b in range(1, m.nbody):
        j = m.body_jntadr[b]
        if j >= 0 and m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
            qd[b - 1, :3] = d.qvel[m.jnt_dofadr[j]:m.jnt_dofadr[j] + 3]
    return deepest, drift(scene, q0, q, qd)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenes", nargs="+", default=list(SCENES), choices=SCENES)
    p.add_argument("--worlds", type=int, nargs="+", default=[1, 64, 1024, 4096])
    p.add_argument("--steps", type=int, default=500)
    p.add_argument("--repeat", type=int, default=1, help="interleaved repeats; the best rate is kept")
    p.add_argument("--quality-seconds", type=float, default=4.0)
    p.add_argument("--quality-only", action="store_true", help="skip the throughput tables")
    args = p.parse_args()

    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    import warpphys as wpp

    print(f"# contact benchmarks, {args.steps} steps per rollout, {machine()}, {datetime.date.today()}")
    for scene in args.scenes:
        path = path_of(scene)
        unit = "mm" if "stack" in scene else "mm/s"
        print(f"\n## {scene}\n")
        print(f"Quality over {args.quality_seconds:g} s: deepest penetration in the second half [mm];"
              f" {'top box displacement' if 'stack' in scene else 'fastest body at the end'} [{unit}]\n")
        print("| engine | penetration | drift |")
        print("|---|---|---|")
        pen, dr = quality_mujoco(scene, args.quality_seconds)
        print(f"| MuJoCo (mj_step) | {pen * 1e3:.3f} | {dr * 1e3:.2f} |")
        for s in wpp.SolverType.maximal():
            pen, dr = quality_warpphys(scene, s, args.quality_seconds)
            print(f"| warpphys {s.cli_name} | {pen * 1e3:.3f} | {dr * 1e3:.2f} |", flush=True)
        if args.quality_only:
            continue
        print("\n| worlds | MuJoCo loop | MuJoCo rollout x2 | " + " | ".join(
            f"{s.cli_name} (x rollout)" for s in wpp.SolverType.maximal()) + " |")
        print("|---|---|---|" + "---|" * len(wpp.SolverType.maximal()))
        for n in args.worlds:
            # The loop's rate does not depend on N (one world after another); up to 64 worlds over
            # the same steps keep the run short and its phase (drop, settling) the same.
            loop = time_mujoco_loop(path, min(n, 64), args.steps)
            roll = 0.0
            ours = {s: 0.0 for s in wpp.SolverType.maximal()}
            for _ in range(args.repeat):
                roll = max(roll, time_mujoco_rollout(path, n, args.steps))
                for s in wpp.SolverType.maximal():
                    ours[s] = max(ours[s], time_warpphys(path, n, args.steps, s, steps_per_call=args.steps))
            cells = " | ".join(f"{v:,.0f} ({v / roll:.2f})" for v in ours.values())
            print(f"| {n} | {loop:,.0f} | {roll:,.0f} | {cells} |", flush=True)


if __name__ == "__main__":
    main()
