"""Substeps of the maximal solver against the reduced solver at equal error (issue 8, item 6).

At a model's own large timestep the maximal-coordinate solver is far from the exact motion; K
substeps of dt / K bring it closer at K times the work. This script measures, on contact-free
chains at a frame step dt, the largest body-position error over T seconds against MuJoCo RK4 at
dt / 100, for the reduced solver at dt and for pgs at K = 1, 2, 5, 10, 20 substeps, with the
throughput of each in frames per second at N worlds (the same run), and names the smallest K
whose error reaches the reduced solver's.

    python bench/substeps.py [--scene scenes/chain5.xml] [--dt 0.02] [--worlds 1024] [--seconds 2]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import mujoco
import numpy as np
import warp as wp

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
import warpphys as wpp  # noqa: E402
from bench.common import machine  # noqa: E402
from warpphys.oracle import mj_body_q  # noqa: E402

wp.config.quiet = True


def reference(path: str, dt: float, frames: int) -> np.ndarray:
    """(frames + 1, B, 3) body positions of MuJoCo RK4 at dt / 100, sampled every dt."""
    m = mujoco.MjModel.from_xml_path(path)
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    m.opt.timestep = dt / 100
    d = mujoco.MjData(m)
    if m.nkey:
        mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    out = [mj_body_q(m, d)[:, :3].copy()]
    for _ in range(frames):
        for _ in range(100):
            mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        out.append(mj_body_q(m, d)[:, :3].copy())
    return np.stack(out)


def run(path: str, solver: wpp.SolverType, dt: float, sub: int, frames: int, worlds: int, ref: np.ndarray):
    """(error [m], frames per second) of ``solver`` with ``sub`` substeps per frame."""
    model, _ = wpp.load_mjcf(path, worlds, "cpu")
    s = wpp.Solver(model, wpp.SolverConfig(solver=solver))
    state, control = model.state(), model.control()
    err = 0.0
    for f in range(frames):
        s.step(state, state, control, dt / sub, steps=sub)
        err = max(err, float(np.abs(state.body_q.numpy()[0, :, :3] - ref[f + 1]).max()))
    s.check()
    state = model.state()
    chunk = max(1, min(frames, 50))
    s.step(state, state, control, dt / sub, steps=chunk * sub)  # compile and capture this call
    wp.synchronize()
    t0 = time.perf_counter()
    for _ in range(frames // chunk):
        s.step(state, state, control, dt / sub, steps=chunk * sub)
    wp.synchronize()
    return err, worlds * (frames // chunk) * chunk / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--scene", default="scenes/chain5.xml")
    p.add_argument("--dt", type=float, default=0.02)
    p.add_argument("--worlds", type=int, default=1024)
    p.add_argument("--seconds", type=float, default=2.0)
    p.add_argument("--substeps", default="1,2,5,10,20")
    a = p.parse_args()
    frames = int(round(a.seconds / a.dt))
    ref = reference(a.scene, a.dt, frames)
    print(f"{a.scene}, frame dt {a.dt} s, {a.seconds} s, {a.worlds} worlds; {machine()}")
    print("| solver | substeps | max body error vs RK4 [m] | frames/s | vs reduced |")
    print("|---|---:|---:|---:|---:|")
    e_red, r_red = run(a.scene, wpp.SolverType.REDUCED, a.dt, 1, frames, a.worlds, ref)
    print(f"| reduced | 1 | {e_red:.2e} | {r_red:,.0f} | 1.00 |")
    match = None
    for k in (int(x) for x in a.substeps.split(",")):
        e, r = run(a.scene, wpp.SolverType.PGS, a.dt, k, frames, a.worlds, ref)
        print(f"| pgs | {k} | {e:.2e} | {r:,.0f} | {r / r_red:.2f} |")
        if match is None and e <= e_red:
            match = (k, r / r_red)
    if match is None:
        print(f"no substep count tried reaches the reduced solver's error {e_red:.2e} m")
    else:
        print(f"pgs reaches the reduced solver's error at {match[0]} substeps, at {match[1]:.2f}x its frame rate")


if __name__ == "__main__":
    main()
