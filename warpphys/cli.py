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


def _float_list(text: str) -> list:
    try:
        out = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not out or not all(np.isfinite(out)):
        raise argparse.ArgumentTypeError(f"expected comma-separated finite numbers, got {text!r}")
    return out


def _world_list(text: str) -> list:
    """argparse type: comma-separated world indices >= 0 (range checked once the run is built)."""
    try:
        out = [int(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated world indices, got {text!r}") from None
    if any(i < 0 for i in out):
        raise argparse.ArgumentTypeError(f"expected world indices >= 0, got {text!r}")
    return out


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        # One line and exit status 2, no usage dump.
        self.exit(2, f"warpphys: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="warpphys", description="Batched rigid-body physics in NVIDIA Warp.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    r = sub.add_parser("run", help="step a scene over many worlds and report throughput")
    r.add_argument("scene", nargs="?", default=None,
                   help="MJCF file (.xml), URDF (.urdf), USD stage (.usd, .usda, .usdc) or an embedded scene (chain5,"
                        " box_pile); omitted: chain5")
    r.add_argument("--strict", action="store_true",
                   help="MJCF and USD scenes: fail if the conformance report lists anything as ignored")
    r.add_argument("--worlds", type=_positive_int, default=1024, help="number of worlds N (1024)")
    r.add_argument("--steps", type=_positive_int, default=1000, help="steps S (1000)")
    r.add_argument("--dt", type=_positive_float, default=None, help="time step [s] (the scene's)")
    r.add_argument("--solver", choices=["auto", "jacobi", "colored-gs", "pgs", "reduced"], default="auto",
                   help="auto: reduced for MJCF and USD articulations, pgs for free bodies (see README)")
    r.add_argument("--lanes", default="auto", metavar="auto|1|L",
                   help="reduced, pgs and jacobi solvers on the CPU: worlds per thread in SIMD lanes (auto:"
                        " this CPU's width when the model can step in lanes, else 1)")
    r.add_argument("--substeps", type=_positive_int, default=1,
                   help="engine steps per step S, each of dt / K (1)")
    r.add_argument("--ctrl", type=_float_list, default=None, metavar="U1,U2,...",
                   help="constant actuator controls, one per MJCF actuator (zeros)")
    r.add_argument("--iterations", type=_nonneg_int, default=None,
                   help="solver iterations per step (solver default)")
    r.add_argument("--device", choices=["cpu", "cuda"], default="cpu")
    r.add_argument("--out", default=None, help="write the trajectory to this .npz")
    r.add_argument("--record-every", type=_positive_int, default=1, help="record every K-th step")
    r.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    r.add_argument("--broad-phase", choices=["auto", "all-pairs", "sap"], default="auto",
                   help="broad phase of the bounded shapes (auto: by shape count)")
    r.add_argument("--contact-capacity", type=_nonneg_int, default=None,
                   help="contacts per world the buffer holds (the scene's default)")
    r.add_argument("--rerun", default=None, metavar="FILE.rrd",
                   help="record the --view-worlds to a rerun file (shapes, poses, contacts, plots)")
    r.add_argument("--rerun-spawn", action="store_true", help="stream the recording to a spawned rerun viewer")
    r.add_argument("--view-worlds", type=_world_list, default=None, metavar="I,J,...",
                   help="worlds to record with --rerun / --usd-out (0; --usd-out writes the first)")
    r.add_argument("--usd-out", default=None, metavar="FILE.usda",
                   help="write the trajectory of the first --view-worlds world as a USD stage")
    i = sub.add_parser("inspect", help="print a scene's bodies, joints, shapes, pair types and the"
                                       " stages a step compiles")
    i.add_argument("scene", nargs="?", default=None,
                   help="MJCF file, USD stage or embedded scene; omitted: chain5")
    i.add_argument("--strict", action="store_true",
                   help="MJCF and USD scenes: fail if the conformance report lists anything as ignored")
    _add_bench_parser(sub)
    return p


def _add_bench_parser(sub) -> None:
    """``warpphys bench``: the benchmark suite (warpphys/bench_suite.py)."""
    b = sub.add_parser("bench", help="benchmark suite: throughput, speed/accuracy trade, stability envelope,"
                                     " per-stage time; or --budget E --scene S")
    size = b.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true", help="small sizes, under 5 minutes on 2 cores (the default)")
    size.add_argument("--full", action="store_true", help="the whole suite (long; resumable with --resume)")
    b.add_argument("--suite", action="append", default=None,
                   choices=["throughput", "trade", "envelope", "stages", "first_step"],
                   help="run only this suite (repeatable; default all)")
    b.add_argument("--scene", default=None, help="one scene: a suite name (chain5, box_pile, ...) or an MJCF file")
    b.add_argument("--budget", type=_positive_float, default=None, metavar="E",
                   help="with --scene: the fastest setting whose position error over the first second is <= E [m]")
    b.add_argument("--worlds", type=lambda t: [_positive_int(x) for x in t.split(",")], default=None,
                   metavar="N1,N2,...", help="world counts (throughput) / the one world count of trade and budget")
    b.add_argument("--device", choices=["cpu", "cuda"], default="cpu")
    b.add_argument("--out", default=None, metavar="DIR",
                   help="results.jsonl, report.md and PNG plots go here (bench_out; --budget: none unless given)")
    b.add_argument("--resume", action="store_true", help="keep the rows in DIR/results.jsonl and measure the rest")
    b.add_argument("--no-plots", action="store_true", help="skip the PNG plots")


def _device(name: str):
    import warp as wp

    if name == "cuda" and not wp.is_cuda_available():
        raise WarpphysError("--device cuda: no CUDA device is available on this machine; use --device cpu")
    return wp.get_device(name)


def chunk_size(args) -> int:
    """Steps per Solver.step call: one recording interval, or up to 100 steps, run inside one
    launch per thread."""
    return args.record_every if args.out is not None or _viewing(args) else min(args.steps, 100)


def _viewing(args) -> bool:
    """A --rerun, --rerun-spawn or --usd-out recording is asked for."""
    return bool(getattr(args, "rerun", None) or getattr(args, "rerun_spawn", False)
                or getattr(args, "usd_out", None))


def _load(scene, world_count: int, device, strict: bool = False, solver: str = "auto"):
    return _load_with_report(scene, world_count, device, strict, solver)[:2]


def _load_with_report(scene, world_count: int, device, strict: bool = False, solver: str = "auto"):
    """(name, model, report): report is the importer's ConformanceReport (``model.report``).
    ``solver`` (the --solver choice) picks how a USD stage's joints are built: auto and reduced
    compile its articulation for the reduced solver (warpphys.usd.Coordinates), the others not."""
    from .default_scene import EMBEDDED
    from .mjcf import load_mjcf
    from .usd import USD_SUFFIXES

    if scene is None:
        scene = "chain5"
    if scene in EMBEDDED and not os.path.exists(scene):
        from .memory import MemoryPlanError

        try:
            model = load_mjcf(EMBEDDED[scene], world_count, device, is_xml=True, strict=strict)[0]
        except MemoryPlanError as e:  # name the scene the user gave, not the XML string
            raise MemoryPlanError(str(e).replace("<xml string>", f"embedded scene {scene}", 1)) from None
        return f"<embedded {scene}>", model, model.report
    if scene.lower().endswith(USD_SUFFIXES):
        from .usd import Coordinates, load_usd

        coords = {"auto": Coordinates.AUTO, "reduced": Coordinates.REDUCED}.get(solver, Coordinates.MAXIMAL)
        model, report = load_usd(scene, world_count, device, strict=strict, coordinates=coords)
        return scene, model, report
    if not scene.lower().endswith((".xml", ".urdf")):  # URDF: through MuJoCo's URDF compiler
        raise WarpphysError(f"{scene}: unsupported scene format; supported: MJCF (.xml), URDF (.urdf), USD"
                            f" ({', '.join(USD_SUFFIXES)}) or an embedded scene ({', '.join(EMBEDDED)})")
    model = load_mjcf(scene, world_count, device, is_xml=False, strict=strict)[0]
    return scene, model, model.report


def inspect(args) -> str:
    """The scene as text: what it contains and what a step will compile and launch."""
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    from .kernels.constants import JOINT_BASE_ROWS
    from .types import JointType, SolverType

    from .errors import SceneError

    try:
        name, model, report = _load_with_report(args.scene, 1, "cpu", getattr(args, "strict", False))
    except SceneError as e:
        if getattr(e, "report", None) is not None:
            # A refused MJCF model: what the loader made of each element, then the error line.
            print("\n".join(e.report.lines()))
        raise
    f = model.features
    lines = [f"scene {name}: {model.body_count} bodies, {model.joint_count} joints,"
             f" {len(model.shapes)} shapes, dt {model.timestep:g} s"]
    lines.append("bodies:")
    mass = model.body_mass.numpy()[0]
    for b, bn in enumerate(model.body_names):
        lines.append(f"  {b:3d} {bn:20s} " + ("static" if model.body_static[b] else f"mass {mass[b]:.4g} kg"))
    lines.append("joints:")
    lim = model.arrays.joint_limited.numpy()
    drv = model.arrays.joint_drive.numpy()
    for j, jn in enumerate(model.joint_names):
        parent = model.joint_parent_np[j]
        pn = "world" if parent < 0 else model.body_names[parent]
        extra = (" limit" if lim[j] else "") + (" drive" if drv[j] else "")
        lines.append(f"  {j:3d} {jn:20s} {JointType(int(model.joint_type_np[j])).name.lower():6s}"
                     f" {pn} -> {model.body_names[model.joint_child_np[j]]}{extra}")
    lines.append("shapes:")
    for k, sh in enumerate(model.shapes):
        body = "world" if sh.body < 0 else model.body_names[sh.body]
        lines.append(f"  {k:3d} {sh.name:20s} {sh.type.name.lower():8s} on {body}")
    counts: dict = {}
    for i, j in model.shape_pairs:
        key = (model.shapes[i].type.name.lower(), model.shapes[j].type.name.lower())
        counts[key] = counts.get(key, 0) + 1
    lines.append("shape-pair types: " + (", ".join(f"{a}-{b} x{n}" for (a, b), n in sorted(counts.items()))
                                         or "none"))
    blocks = sum(JOINT_BASE_ROWS[t] > 0 for t in model.joint_type_np)
    lines.append("step (one fused kernel per launch, world per thread):")
    lines.append("  joint types compiled: " + (", ".join(JointType(t).name.lower() for t in f.joint_types) or "none"))
    lines.append(f"  constraints per world: {blocks} joint blocks, {model.row_count} scalar rows"
                 f" (limit rows {'compiled' if f.has_limit else 'not compiled'}, drive rows"
                 f" {'compiled' if f.has_drive else 'not compiled'}), {model.color_count} colors")
    lines.append("  sweeps: " + ", ".join(s.cli_name for s in SolverType) + " (one kernel each, built on first use)")
    from .types import ShapeType

    def pair_name(t):
        return f"{ShapeType(t[0]).name.lower()}-{ShapeType(t[1]).name.lower()}"

    done = [pair_name(t) for t in f.contact_types]
    todo = [pair_name((int(a), int(b))) for a, b in f.pair_types if (int(a), int(b)) not in f.contact_types]
    lines.append("  collision: " + (f"compiled for {', '.join(done)}" if done else "not compiled (no pairs)")
                 + (f"; no routine (ignored): {', '.join(todo)}" if todo else ""))
    from .solver import SAP_MIN_SHAPES, resolve_broad_phase
    from .types import BroadPhase

    if done:
        bounded = int(model.arrays.sap_shapes.shape[0])
        lines.append(f"  broad phase: {resolve_broad_phase(model, BroadPhase.AUTO).cli_name} by default"
                     f" ({bounded} bounded shapes; sap from {SAP_MIN_SHAPES}), planes pair by pair")
        lines.append(f"  contact buffers per world: {model.contact_capacity} contacts,"
                     f" {model.pair_capacity} broad-phase pairs")
    from .kernels.step import make_step_kernel

    from .solver import default_solver

    chosen = default_solver(model)
    lines.append(f"  default solver: {chosen.cli_name} (reduced for MJCF and USD articulations, pgs for free"
                 " bodies)")
    from .memory import available_bytes, fmt_bytes, model_plan

    # The memory plan (warpphys/memory.py): what each world allocates, known before it does.
    mplan = model_plan(model, chosen)
    avail, where = available_bytes("cpu")
    lines.append(f"  memory: {mplan.describe()} ({chosen.cli_name}, default buffers; shared"
                 f" {fmt_bytes(mplan.shared_bytes)})" + (f"; {mplan.worlds_fitting(avail):,} worlds fit in the"
                                                        f" {fmt_bytes(avail)} of {where}" if avail else ""))
    if model.maximal_unsupported:
        lines.append("  maximal solvers (jacobi, colored-gs, pgs) cannot run it: " + "; ".join(model.maximal_unsupported))
    else:
        kernel = make_step_kernel(f.joint_types, f.has_limit, f.has_drive, int(SolverType.PGS), f.contact_types,
                                  int(resolve_broad_phase(model, BroadPhase.AUTO)), f.has_plane_pairs,
                                  f.has_bounded_pairs)
        lines.append("  stages (pgs): " + " -> ".join(kernel.stages))
        if kernel.pair_routines:
            lines.append("  pair routines: " + ", ".join(dict.fromkeys(kernel.pair_routines)))
        from .kernels.lanes import LANES
        from .maximal_lanes import maximal_lane_blockers, slot_table

        mblock = maximal_lane_blockers(model, SolverType.PGS, resolve_broad_phase(model, BroadPhase.AUTO))
        if mblock:
            lines.append("  lanes (pgs, jacobi): 1 world per thread (" + "; ".join(mblock) + ")")
        else:
            lines.append(f"  lanes (pgs, jacobi): {LANES} worlds per CPU thread in SIMD lanes from {LANES} worlds on:"
                         f" the contact rows and solve over {len(slot_table(model)[0])} fixed contact slots, the"
                         " AABBs, broad phase and plane-sphere / capsule / box and box-box narrow phase in lanes,"
                         " the other pairs' scalar routine for each world (kernels/step_lanes.py; bitwise the same"
                         " as one world per thread; colored-gs stays one world per thread)")
    tree = model.tree
    if tree is not None:
        from .kernels.lanes import LANES
        from .reduced import lane_blockers, reduced_kernel, reduced_lane_kernel

        lines.append(f"reduced solver (joint space): nq {tree.nq}, nv {tree.nv}, {tree.nu} actuators,"
                     f" {tree.limit_rows} limit rows, {tree.friction_rows} friction-loss rows")
        lines.append(f"  integrator: {tree.integrator}; springs and actuator position gains implicit where"
                     " dt^2 K >= M_dd (SolverConfig.implicit_stiffness_ratio)")
        lines.append("  limits: MuJoCo's soft limit (solref, solimp, margin) as a joint-space row; contacts:"
                     " the engine's contact rows mapped through the tree")
        if tree.nu:
            lines.append("  actuators: " + ", ".join(tree.actuator_names))
        if tree.nt:
            spatial = getattr(tree, "tendon_spatial", np.zeros(tree.nt, bool))
            for word, names in (("fixed", [n for n, sp in zip(tree.tendon_names, spatial) if not sp]),
                                ("spatial", [n for n, sp in zip(tree.tendon_names, spatial) if sp])):
                if names:
                    lines.append(f"  {word} tendons: {', '.join(names)}"
                                 + (" (paths through sites, pulleys, sphere / cylinder wraps: length and"
                                    " Jacobian each step)" if word == "spatial" else ""))
            lines.append(f"  tendon rows: {len(tree.tendon_limit)} limit rows, {len(tree.tendon_friction)}"
                         " friction-loss rows")
        if tree.eq_count:
            eqs = tree.equality
            lines.append("  equality constraints: " + ", ".join(
                f"{n} ({t.name.lower()})" for n, t in zip(eqs.names, eqs.types))
                + f": {tree.equality_rows} soft row{'s' if tree.equality_rows > 1 else ''} (MuJoCo's solref / solimp)"
                " in the Gauss-Seidel sweep")
        rk = reduced_kernel(model, resolve_broad_phase(model, BroadPhase.AUTO))
        lines.append("  stages (reduced): " + " -> ".join(rk.stages))
        blockers = lane_blockers(model, tree)
        if blockers:
            lines.append("  lanes: 1 world per thread (" + "; ".join(blockers) + ")")
        else:
            lk = reduced_lane_kernel(model)
            lines.append(f"  lanes: {LANES} worlds per CPU thread in SIMD lanes from {LANES // 2} worlds on"
                         " (kernels/reduced_lanes.py; bitwise the same as one world per thread,"
                         " SolverConfig.lanes / --lanes choose)")
            lines.append("  stages (reduced, lanes): " + " -> ".join(lk.stages))
    if report is not None:
        lines.extend(report.lines())
    return "\n".join(lines)


def run(args) -> dict:
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    from .solver import Solver, SolverConfig
    from .types import BroadPhase, SolverType

    device = _device(args.device)
    scene_name, model = _load(args.scene, args.worlds, device, getattr(args, "strict", False),
                              getattr(args, "solver", "auto"))
    if args.out is not None:
        out_dir = os.path.dirname(os.path.abspath(args.out))
        if not os.path.isdir(out_dir):
            raise WarpphysError(f"--out {args.out}: directory {out_dir} does not exist")
    if _viewing(args) or getattr(args, "view_worlds", None) is not None:
        from .record import RunRecording, check_view_options

        view_worlds = check_view_options(args, model.world_count)
    dt = float(args.dt) if args.dt is not None else model.timestep
    from .solver import default_solver

    solver_type = default_solver(model) if args.solver == "auto" else SolverType.from_cli(args.solver)
    cfg = {"solver": solver_type}
    if args.iterations is not None:
        cfg["iterations"] = args.iterations
    cfg["broad_phase"] = BroadPhase.from_cli(args.broad_phase)
    if args.lanes != "auto":
        try:
            cfg["lanes"] = int(args.lanes)
        except ValueError:
            raise WarpphysError(f"--lanes {args.lanes!r}: expected auto or an integer (1, or this CPU's lane width)")
        if cfg["lanes"] != 1 and solver_type is SolverType.COLORED_GS:
            raise WarpphysError(f"--lanes {args.lanes}: lanes apply to --solver reduced, pgs and jacobi (colored-gs"
                                " sweeps each world's contacts in its own color order)")
    cfg["contact_capacity"] = args.contact_capacity
    # The run's memory plan: the model is resident; the solver's scratch, the state, control and
    # the --out trajectory must fit before any of them is allocated (warpphys/memory.py).
    from .memory import check_run, model_plan, recorded_frames

    frames_count = recorded_frames(args.steps, chunk_size(args)) if args.out is not None else 0
    run_plan = model_plan(model, solver_type, args.contact_capacity, None, frames=frames_count,
                          config=SolverConfig(**cfg))
    memory_available = check_run(run_plan, device, scene_name)
    solver = Solver(model, SolverConfig(**cfg))
    state, control = model.state(), model.control()
    if args.ctrl is not None:
        nu = control.ctrl.shape[1]
        if len(args.ctrl) != nu:
            names = ", ".join(model.tree.actuator_names) if model.tree is not None and nu else "none"
            raise WarpphysError(f"--ctrl: {len(args.ctrl)} values given, the scene has {nu} actuators ({names})")
        control.ctrl.assign(np.tile(np.asarray(args.ctrl, np.float32), (model.world_count, 1)))
    # --substeps K: each of the S steps is K engine steps of dt / K.
    sub = int(args.substeps)
    dt_engine = dt / sub

    t0 = time.perf_counter()
    # Warm-up: compile, load and capture the launches the run will use, then restore the
    # initial state, so wall_s measures stepping only.
    for n in {chunk_size(args), args.steps % chunk_size(args)} - {0}:
        solver.step(state, state, control, dt_engine, steps=n * sub)
    wp.synchronize_device(device)
    state.assign(model.state())
    solver.reset()
    compile_s = time.perf_counter() - t0

    record = args.out is not None
    chunk = chunk_size(args)
    # The trajectory goes into arrays sized up front (memory.recording_entries): one copy, where a
    # list of frames stacked at the end held three at the peak (the list, np.stack, astype).
    W, B = model.world_count, model.body_count
    frames = np.empty((frames_count, W, B, 7), np.float32) if record else None
    # joint_q (T, N, nq): the coordinates the reduced solver steps (MuJoCo's qpos layout).
    joint_frames = (np.empty((frames_count, W, state.joint_q.shape[1]), np.float32)
                    if record and not solver_type.is_maximal else None)
    # act (T, N, na): the actuator activations of a model with actuator dynamics (MuJoCo's act).
    na = state.act.shape[1] if (not solver_type.is_maximal and getattr(state, "act", None) is not None) else 0
    act_frames = np.empty((frames_count, W, na), np.float32) if record and na > 0 else None
    frame = 0
    if record:
        frames[0] = state.body_q.numpy()
        if joint_frames is not None:
            joint_frames[0] = state.joint_q.numpy()
        if act_frames is not None:
            act_frames[0] = state.act.numpy()
        frame = 1
    times = [0.0] if record else []
    # Recording for viewing (rerun, USD) is timed apart from the stepping: record_s.
    viewer = RunRecording(model, args, view_worlds, dt * chunk) if _viewing(args) else None
    if viewer is not None:
        viewer.log(state, None, 0.0, 0)
    wall = 0.0
    done = 0
    # In lanes the run starts with the scalar kernel while the lane kernel builds in the
    # background (same results bitwise); lanes_from_step says where the switch happened.
    lanes_from = 0 if getattr(solver, "lanes_active", False) else None
    while done < args.steps:
        n = min(chunk, args.steps - done)
        t1 = time.perf_counter()
        solver.step(state, state, control, dt_engine, steps=n * sub)
        wp.synchronize_device(device)
        wall += time.perf_counter() - t1
        if lanes_from is None and getattr(solver, "lanes_active", False):
            lanes_from = done
        done += n
        if record and n == chunk:
            frames[frame] = state.body_q.numpy()
            if joint_frames is not None:
                joint_frames[frame] = state.joint_q.numpy()
            if act_frames is not None:
                act_frames[frame] = state.act.numpy()
            frame += 1
            times.append(done * dt)
        if viewer is not None and n == chunk:
            viewer.log(state, solver, done * dt, done)
    if viewer is not None:
        viewer_fields = viewer.close()
    solver.check()
    contacts = {}
    if solver.contact_capacity:
        # Deepest penetration of the final state over all worlds, and the most contacts a world
        # held in one step (the buffer's demand).
        count = np.minimum(solver.scratch.contact_count.numpy(), solver.contact_capacity)
        sep = solver.scratch.contact_sep.numpy()
        live = np.arange(sep.shape[1])[None, :] < count[:, None]
        contacts = {"broad_phase": solver.broad_phase.cli_name, "contact_capacity": solver.contact_capacity,
                    "contacts_max": int(solver.scratch.contact_demand.numpy().max()),
                    "penetration_max_m": float(max(0.0, -sep[live].min())) if live.any() else 0.0}
    summary = {
        "scene": scene_name, "worlds": model.world_count, "steps": args.steps, "dt": dt,
        "solver": solver_type.cli_name, "iterations": solver.config.iterations,
        "lanes": int(getattr(solver, "lanes", 1)), "lanes_from_step": lanes_from,
        "device": str(device), "bodies": model.body_count, "rows": solver.row_count,
        "steps_per_call": chunk, "substeps": sub, "wall_s": wall, "compile_s": compile_s,
        "world_steps_per_s": model.world_count * args.steps / wall if wall > 0 else float("inf"),
        **contacts,
        # The memory plan of this run (model, state, control, scratch, contact buffers, tree
        # scratch, --out trajectory) and the memory it was checked against.
        "bytes_per_world": run_plan.bytes_per_world, "memory_estimate_bytes": run_plan.total_bytes,
        "memory_available_bytes": memory_available,
    }
    if record:
        np.savez(args.out, time=np.asarray(times, dtype=np.float64),
                 body_q=frames[:frame], body_names=np.asarray(model.body_names),
                 **({"joint_q": joint_frames[:frame]} if joint_frames is not None else {}),
                 **({"act": act_frames[:frame]} if act_frames is not None else {}))
        summary["out"] = args.out
    if viewer is not None:
        summary.update(viewer_fields)
    return summary


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always")
            warnings.showwarning = lambda msg, *a, **k: print(f"warpphys: warning: {msg}", file=sys.stderr)
            if args.command == "inspect":
                print(inspect(args))
                return 0
            if args.command == "bench":
                from .bench_suite import run_bench

                args.argv = list(sys.argv[1:] if argv is None else argv)
                return run_bench(args)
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
    if "contacts_max" in summary:
        print(f"contacts: broad phase {summary['broad_phase']}, at most {summary['contacts_max']} per world"
              f" (capacity {summary['contact_capacity']}), deepest penetration at the end"
              f" {summary['penetration_max_m'] * 1e3:.3f} mm")
    if "out" in summary:
        print(f"wrote {summary['out']}")
    if "record_s" in summary:
        what = [f"{summary['rerun']} (worlds {','.join(map(str, summary['view_worlds']))})"] if "rerun" in summary else []
        what += [f"{summary['usd_out']} (world {summary['view_worlds'][0]})"] if "usd_out" in summary else []
        print(f"recorded {', '.join(what) or 'to the viewer'} in {summary['record_s']:.3f} s, apart from stepping")
    if args.json:
        print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
