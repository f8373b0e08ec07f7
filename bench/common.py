"""Shared timing helpers of the benchmarks: warpphys and MuJoCo measured in the same process."""

from __future__ import annotations

import os
import platform
import time

import numpy as np


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores"


def time_warpphys(path: str, worlds: int, steps: int, solver_type, iterations=None, device="cpu",
                  threads=None, steps_per_call: int = 1) -> float:
    """World-steps per second of warpphys on ``path`` (compile and capture excluded), calling
    ``Solver.step`` with ``steps_per_call`` steps each time (``steps`` a multiple of it)."""
    import warp as wp

    import warpphys as wpp

    model, _ = wpp.load_mjcf(path, worlds, device)
    kw = {"solver": solver_type, "threads": threads}
    if iterations is not None:
        kw["iterations"] = iterations
    solver = wpp.Solver(model, wpp.SolverConfig(**kw))
    state, control = model.state(), model.control()
    solver.compile()  # the reduced solver in lanes: wait for the lane kernel (else the first
    # timed calls may run in the scalar layout while it builds)
    solver.step(state, state, control, model.timestep, steps=steps_per_call)  # compile + capture
    wp.synchronize_device(device)
    t = time.perf_counter()
    for _ in range(steps // steps_per_call):
        solver.step(state, state, control, model.timestep, steps=steps_per_call)
    wp.synchronize_device(device)
    el = time.perf_counter() - t
    solver.check()
    return worlds * (steps // steps_per_call) * steps_per_call / el


def time_mujoco_loop(path: str, worlds: int, steps: int) -> float:
    """World-steps per second of a Python loop over ``worlds`` MjData, one mj_step each."""
    import mujoco

    m = mujoco.MjModel.from_xml_path(path)
    datas = [mujoco.MjData(m) for _ in range(worlds)]
    t = time.perf_counter()
    for _ in range(steps):
        for d in datas:
            mujoco.mj_step(m, d)
    return worlds * steps / (time.perf_counter() - t)


def time_mujoco_rollout(path: str, worlds: int, steps: int, nthread: int = 2) -> float:
    """World-steps per second of ``mujoco.rollout`` over ``nthread`` threads (pool made first)."""
    import mujoco
    from mujoco import rollout

    m = mujoco.MjModel.from_xml_path(path)
    d = mujoco.MjData(m)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    st = np.zeros(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, st, spec)
    init = np.tile(st, (worlds, 1))
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    with rollout.Rollout(nthread=nthread) as r:
        r.rollout(m, datas, init[:1], nstep=2)  # warm the pool
        t = time.perf_counter()
        r.rollout(m, datas, init, nstep=steps)
        return worlds * steps / (time.perf_counter() - t)
