"""``warpphys run``: load a scene, step it over many worlds, report throughput, write an npz.

npz contract (``--out``): ``time`` (T,) [s]; ``body_q`` (T, N, B, 7) float32, body-frame world
position xyz then quaternion x, y, z, w (MuJoCo xpos / xquat); ``body_names`` (B,). T counts the
initial state and every ``--record-every``-th step. With ``--json`` the last line printed is one
JSON object (fields in ``_summary``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings

import numpy as np

from .errors import WarpphysError


def _number(cast, minimum, inclusive: bool, what: str):
    """argparse type: ``cast(text)`` that is finite and >= (or >) ``minimum``."""

    def parse(text: str):
        try:
            v = cast(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if not np.isfinite(v) or (v < minimum if inclusive else v <= minimum):
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        return v

    return parse


_positive_int = _number(int, 1, True, "a positive integer")
_nonneg_int = _number(int, 0, True, "an integer >= 0")
_positive_float = _number(float, 0.0, False, "a positive number")


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        # One line and exit status 2, no usage dump.
        self.exit(2, f"warpphys: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="warpphys", description="Batched rigid-body physics in NVIDIA Warp.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    r = sub.add_parser("run", help="step a scene over many worlds and report throughput")
    r.add_argument("scene", nargs="?", default=None,
                   help="MJCF file (.xml); omitted: the embedded 5-link chain")
    r.add_argument("--worlds", type=_positive_int, default=1024, help="number of worlds N (1024)")
    r.add_argument("--steps", type=_positive_int, default=1000, help="steps S (1000)")
    r.add_argument("--dt", type=_positive_float, default=None, help="time step [s] (the scene's)")
    r.add_argument("--solver", choices=["jacobi", "colored-gs", "pgs"], default="pgs")
    r.add_argument("--iterations", type=_nonneg_int, default=None,
                   help="solver iterations per step (solver default)")
    r.add_argument("--device", choices=["cpu", "cuda"], default="cpu")
    r.add_argument("--out", default=None, help="write the trajectory to this .npz")
    r.add_argument("--record-every", type=_positive_int, default=1, help="record every K-th step")
    r.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    return p


def _device(name: str):
    import warp as wp

    if name == "cuda" and not wp.is_cuda_available():
        raise WarpphysError("--device cuda: no CUDA device is available on this machine; use --device cpu")
    return wp.get_device(name)


def chunk_size(args) -> int:
    """Steps per Solver.step call: one recording interval, or up to 100 steps, run inside one
    launch per thread."""
    return args.record_every if args.out is not None else min(args.steps, 100)


def run(args) -> dict:
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    from .mjcf import load_mjcf
    from .default_scene import CHAIN5_XML
    from .solver import Solver, SolverConfig
    from .types import SolverType

    device = _device(args.device)
    if args.scene is None:
        scene_name = "<embedded chain5>"
        model, _ = load_mjcf(CHAIN5_XML, args.worlds, device, is_xml=True)
    else:
        scene_name = args.scene
        if not args.scene.lower().endswith(".xml"):
            raise WarpphysError(f"{args.scene}: unsupported scene format; supported: MJCF (.xml)")
        model, _ = load_mjcf(args.scene, args.worlds, device, is_xml=False)
    if args.out is not None:
        out_dir = os.path.dirname(os.path.abspath(args.out))
        if not os.path.isdir(out_dir):
            raise WarpphysError(f"--out {args.out}: directory {out_dir} does not exist")
    dt = float(args.dt) if args.dt is not None else model.timestep
    solver_type = SolverType.from_cli(args.solver)
    cfg = {"solver": solver_type}
    if args.iterations is not None:
        cfg["iterations"] = args.iterations
    solver = Solver(model, SolverConfig(**cfg))
    state, control = model.state(), model.control()

    t0 = time.perf_counter()
    # Warm-up: compile, load and capture the launches the run will use, then restore the
    # initial state, so wall_s measures stepping only.
    for n in {chunk_size(args), args.steps % chunk_size(args)} - {0}:
        solver.step(state, state, control, dt, steps=n)
    wp.synchronize_device(device)
    state.assign(model.state())
    solver.reset()
    compile_s = time.perf_counter() - t0

    record = args.out is not None
    chunk = chunk_size(args)
    frames = [state.body_q.numpy()] if record else []
    times = [0.0] if record else []
    wall = 0.0
    done = 0
    while done < args.steps:
        n = min(chunk, args.steps - done)
        t1 = time.perf_counter()
        solver.step(state, state, control, dt, steps=n)
        wp.synchronize_device(device)
        wall += time.perf_counter() - t1
        done += n
        if record and n == chunk:
            frames.append(state.body_q.numpy())
            times.append(done * dt)
    solver.check()
    summary = {
        "scene": scene_name, "worlds": model.world_count, "steps": args.steps, "dt": dt,
        "solver": solver_type.cli_name, "iterations": solver.config.iterations,
        "device": str(device), "bodies": model.body_count, "rows": model.row_count,
        "steps_per_call": chunk, "wall_s": wall, "compile_s": compile_s,
        "world_steps_per_s": model.world_count * args.steps / wall if wall > 0 else float("inf"),
    }
    if record:
        np.savez(args.out, time=np.asarray(times, dtype=np.float64),
                 body_q=np.stack(frames).astype(np.float32),
                 body_names=np.asarray(model.body_names))
        summary["out"] = args.out
    return summary


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            warnings.showwarning = lambda msg, *a, **k: print(f"warpphys: warning: {msg}", file=sys.stderr)
            summary = run(args)
    except WarpphysError as e:
        print(f"warpphys: error: {e}", file=sys.stderr)
        return 1
    except (OSError, ValueError) as e:
        print(f"warpphys: error: {e}", file=sys.stderr)
        return 1
    print(f"{summary['scene']}: {summary['worlds']} worlds x {summary['steps']} steps, dt {summary['dt']:g} s,"
          f" solver {summary['solver']} ({summary['iterations']} iterations), {summary['device']}")
    print(f"compile {summary['compile_s']:.2f} s, stepping {summary['wall_s']:.3f} s:"
          f" {summary['world_steps_per_s']:,.0f} world-steps/s")
    if "out" in summary:
        print(f"wrote {summary['out']}")
    if args.json:
        print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
