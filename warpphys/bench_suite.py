"""``warpphys bench``: the benchmark suite, run from an install or the repo, against MuJoCo in the
same process.

Parts (``Part``), each a list of rows written as JSON lines to ``OUT/results.jsonl`` as they are
measured (so an interrupted ``--full`` resumes with ``--resume``), then a Markdown report
``OUT/report.md`` and PNG plots (matplotlib, the ``bench`` extra; without it the report says the
plots were skipped):

* ``throughput``: world-steps/s of every warpphys solver on each scene at each world count, next
  to MuJoCo C (a plain loop over MjData and ``mujoco.rollout`` over all cores) and, in the full
  suite when installed, Newton; ratios to the rollout measured in the same invocation.
* ``trade``: the accuracy sweep (``warpphys.trade``): solver x iterations x dt x substeps, each
  setting's error and speed, the Pareto front per scene, MuJoCo's own integrator as a row.
* ``envelope``: the stability envelope (``warpphys.envelope.run_envelope``, when present).
* ``stages``: where the time of a maximal step goes (``kernels/stage_probe.py``: stage-truncated
  launches of one kernel, the cost of a stage is the difference of consecutive prefixes).
* ``first_step``: time to the first step in a fresh process, with an empty kernel cache (cold:
  compile) and with the cache it left (warm: load only).

Every row carries: suite, scene, engine, solver, iterations, dt, substeps, worlds, device,
device_name (CPU model or GPU name), world_steps_per_s, mem_per_world_bytes (device arrays of the
model, state, control and solver scratch, divided by the worlds; MuJoCo: one MjData's buffer and
arena), first_step_s (in this process, kernel cache warm), and where measured the error metrics.
"""

from __future__ import annotations

import datetime
import enum
import importlib.util
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np

from .errors import SimulationError, WarpphysError


class Preset(enum.Enum):
    """Sizes of a run: QUICK (under 5 minutes on a 2-core CPU) or FULL."""

    QUICK = "quick"
    FULL = "full"


class Part(enum.Enum):
    """A suite of ``warpphys bench`` (``--suite``)."""

    THROUGHPUT = "throughput"
    TRADE = "trade"
    ENVELOPE = "envelope"
    STAGES = "stages"
    FIRST_STEP = "first_step"

    @classmethod
    def from_cli(cls, name: str) -> Part:
        for p in cls:
            if p.value == name.replace("-", "_"):
                return p
        raise WarpphysError(f"--suite {name}: unknown suite; supported: {', '.join(p.value for p in cls)}")


# Scenes of the suite: the files in scenes/ (shipped as package data warpphys.scenes) and the
# Gymnasium ant (an ant-like robot: free torso, 8 hinges, 8 actuators, floor contacts), used from
# the installed gymnasium package and skipped when it is absent.
SCENE_FILES = {"chain5": "chain5.xml", "pendulum": "pendulum.xml", "double_pendulum": "double_pendulum.xml",
               "free_spin": "free_spin.xml", "box_pile": "box_pile.xml", "box_stack10": "box_stack10.xml",
               "mixed_pile": "mixed_pile.xml", "sphere_pile": "sphere_pile.xml"}
EXTERNAL_SCENES = {"ant": ("gymnasium", ("envs", "mujoco", "assets", "ant.xml"))}
# Analytic contact scenes of the trade, written where the suite needs a file (suite_scene_dir()).
# slide: a 0.1 m box on a plane, friction 0.5, started at 2 m/s: it stops after
# v0^2 / (2 mu g) = 0.4077 m, at t = v0 / (mu g) = 0.41 s, well inside the measured second.
EMBEDDED_SCENES = {"slide": """<mujoco model="slide">
  <option timestep="0.002" gravity="0 0 -9.81"/>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1" friction="0.5 0.005 0.0001"/>
    <body name="box" pos="0 0 0.05"><freejoint/>
      <geom type="box" size="0.05 0.05 0.05" density="1000" friction="0.5 0.005 0.0001"/></body>
  </worldbody>
  <keyframe><key qpos="0 0 0.05 1 0 0 0" qvel="2 0 0 0 0 0"/></keyframe>
</mujoco>
"""}

# What each preset runs. Throughput world counts: the 1, 64, 1024, 4096 (16384 in full,
# where memory allows); quick keeps 64 and 1024 and 100 steps.
SIZES = {
    Preset.QUICK: {
        "throughput_scenes": ["chain5", "box_pile"], "worlds": [64, 1024], "steps": 100, "repeat": 1,
        "trade": {"chain5": {"iterations": [2, 4, 16], "dts": [1 / 60, 1 / 120, 1 / 250, 1 / 500, 1 / 2000],
                             "substeps": [1]},
                  "box_stack10": {"iterations": [4, 16], "dts": [1 / 60, 1 / 500], "substeps": [1],
                                  "solvers": ["pgs", "colored-gs"]},
                  "slide": {"iterations": [4], "dts": [1 / 60, 1 / 500], "substeps": [1], "solvers": ["pgs"]}},
        "trade_worlds": 256, "stage_scenes": ["chain5", "box_pile"], "stage_worlds": 256,
        "first_step": [("chain5", "pgs")], "newton": False,
    },
    Preset.FULL: {
        "throughput_scenes": ["chain5", "box_pile", "box_stack10", "mixed_pile", "ant"],
        "worlds": [1, 64, 1024, 4096, 16384], "steps": 200, "repeat": 2,
        "trade": {name: {"iterations": [1, 2, 4, 8, 16, 32, 64],
                         "dts": [1 / 60, 1 / 120, 1 / 250, 1 / 500, 1 / 1000, 1 / 2000], "substeps": [1, 2, 4]}
                  for name in ("chain5", "pendulum", "double_pendulum", "free_spin", "box_stack10", "box_pile",
                               "slide")},
        "trade_worlds": 1024, "stage_scenes": ["chain5", "box_pile", "box_stack10", "mixed_pile"],
        "stage_worlds": 1024,
        "first_step": [(s, v) for s in ("chain5", "box_pile") for v in ("pgs", "colored-gs", "jacobi", "reduced")],
        "newton": True,
    },
}
# The --budget sweep (one scene): every solver, iterations 1-16, dt 1/60-1/2000, 1 and 2 substeps.
BUDGET_GRID = {"iterations": [1, 2, 4, 8, 16], "dts": [1 / 60, 1 / 120, 1 / 250, 1 / 500, 1 / 1000, 1 / 2000],
               "substeps": [1, 2]}
# "At MuJoCo's own accuracy": an error at most MuJoCo's times (1 + this). The reduced solver steps
# MuJoCo's Euler in float32: on chain5 its error is 2.06260e-2 m against MuJoCo's 2.06247e-2 m
# (6e-5 relative, float32 rounding), which is the same accuracy.
MUJOCO_ACCURACY_RTOL = 1e-3
# Timed stepping per measured rate [s]: calls are repeated until this much has passed and the
# fastest call is kept (noise on a shared machine only ever slows a call down).
MIN_TIME_S = 0.2
# Bytes per world above which a world count is skipped ("where memory allows"): a quarter of the
# machine's memory for the whole batch.
MEMORY_FRACTION = 0.25


# -- machine and scenes ----------------------------------------------------------------------

def cpu_model() -> str:
    name = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return name


def device_name(device: str) -> str:
    """The CPU model (with its core count) or the GPU's name."""
    import warp as wp

    d = wp.get_device(device)
    if d.is_cpu:
        return f"{cpu_model()}, {os.cpu_count()} cores"
    return str(getattr(d, "name", d))


def total_memory_bytes() -> int:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 16 << 30


def scenes_dir() -> str:
    """The shipped scenes: package data ``warpphys.scenes`` in an install, ``scenes/`` in the repo."""
    try:
        import importlib

        # A namespace package (data only): its __path__ names the folder.
        for path in importlib.import_module("warpphys.scenes").__path__:
            if os.path.isfile(os.path.join(path, "chain5.xml")):
                return path
    except ModuleNotFoundError:
        pass
    return os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "scenes")


def scene_path(name: str) -> str | None:
    """The MJCF path of a suite scene name or of a user's file; None for an external scene whose
    package is not installed. Raises WarpphysError for an unknown name or a missing file."""
    if name in SCENE_FILES:
        return os.path.join(scenes_dir(), SCENE_FILES[name])
    if name in EMBEDDED_SCENES:
        folder = os.path.join(tempfile.gettempdir(), f"warpphys_bench_scenes_{os.getuid() if hasattr(os, 'getuid') else 0}")
        os.makedirs(folder, exist_ok=True)
        path = os.path.join(folder, name + ".xml")
        written = None
        if os.path.exists(path):
            with open(path) as f:
                written = f.read()
        if written != EMBEDDED_SCENES[name]:
            with open(path, "w") as f:
                f.write(EMBEDDED_SCENES[name])
        return path
    if name in EXTERNAL_SCENES:
        pkg, rel = EXTERNAL_SCENES[name]
        spec = importlib.util.find_spec(pkg)
        if spec is None or not spec.submodule_search_locations:
            return None
        return os.path.join(spec.submodule_search_locations[0], *rel)
    if name.lower().endswith(".xml"):
        if not os.path.isfile(name):
            raise WarpphysError(f"--scene {name}: no such file")
        return name
    raise WarpphysError(f"--scene {name}: unknown scene; supported: an MJCF file (.xml) or one of "
                        + ", ".join(list(SCENE_FILES) + list(EMBEDDED_SCENES) + list(EXTERNAL_SCENES)))


def scene_label(name: str) -> str:
    return os.path.splitext(os.path.basename(name))[0] if name.lower().endswith(".xml") else name


# -- measuring -------------------------------------------------------------------------------

def array_bytes(*objs) -> int:
    """Bytes of the distinct Warp arrays held by ``objs`` (Warp structs, States, Controls and
    plain objects, one level of nesting)."""
    import warp as wp

    seen, total = set(), 0

    def visit(v, depth):
        nonlocal total
        if isinstance(v, wp.array):
            if id(v) not in seen and v.ptr is not None:
                seen.add(id(v))
                total += int(v.capacity)
        elif depth < 2 and hasattr(v, "__dict__") and not isinstance(v, type):
            for x in vars(v).values():
                visit(x, depth + 1)

    for o in objs:
        visit(o, 0)
    return total


def time_warpphys(path: str, worlds: int, steps: int, solver_type, iterations=None, dt=None, substeps: int = 1,
                  device: str = "cpu", repeat: int = 1) -> dict:
    """One warpphys measurement: ``steps`` outer steps (``substeps`` engine steps each) in one
    ``Solver.step`` call, the best of ``repeat`` timed calls after a first untimed call (compile,
    load, lane kernel, graph capture: ``first_step_s``). Returns world_steps_per_s, first_step_s,
    mem_per_world_bytes, iterations, dt, or ``refused`` / ``diverged`` with the error line."""
    import warp as wp

    from .mjcf import load_mjcf
    from .solver import Solver, SolverConfig

    t0 = time.perf_counter()
    model = load_mjcf(path, worlds, device)[0]
    dt = float(model.timestep if dt is None else dt)
    kw = {"solver": solver_type}
    if iterations is not None:
        kw["iterations"] = int(iterations)
    try:
        solver = Solver(model, SolverConfig(**kw))
    except WarpphysError as e:
        return {"refused": str(e), "dt": dt}
    state, control = model.state(), model.control()
    n = int(steps) * int(substeps)
    h = dt / substeps
    t1 = time.perf_counter()
    # The reduced solver in SIMD lanes builds its lane kernel in a background thread and steps
    # the scalar kernel meanwhile: compile() waits for it, so the timed calls run in lanes and no
    # build competes with them for the cores. first_step_s therefore includes that build.
    solver.compile()
    solver.step(state, state, control, h, steps=n)
    wp.synchronize_device(device)
    first = time.perf_counter() - t1
    best, total, count = math.inf, 0.0, 0
    # The machine may be shared: the best of several calls, at least ``repeat`` and at least
    # MIN_TIME_S of timed stepping (a 256-world, 50-step call of chain5 is ~15 ms, where one
    # load burst swung single-call rates by 2x).
    while count < max(1, repeat) or total < MIN_TIME_S:
        state.assign(model.state())
        solver.reset()
        t = time.perf_counter()
        solver.step(state, state, control, h, steps=n)
        wp.synchronize_device(device)
        el = time.perf_counter() - t
        best, total, count = min(best, el), total + el, count + 1
    out = {"world_steps_per_s": worlds * steps / best, "first_step_s": first, "load_s": t1 - t0,
           "iterations": int(solver.config.iterations), "dt": dt,
           # Every Warp array the solver holds (scratch, lanes, graphs' arrays), the model's and
           # the state's, each counted once.
           "mem_per_world_bytes": array_bytes(solver, model.arrays, getattr(model.tree, "arrays", None), state,
                                              control) / worlds}
    try:
        solver.check()
    except SimulationError as e:
        out["diverged"] = str(e)
    return out


def mujoco_memory(m, steps: int = 20) -> int:
    """Peak bytes one MjData uses: its buffer plus the arena and stack high-water marks after
    ``steps`` steps from the initial state (MuJoCo allocates a fixed arena, 13 MB by default,
    of which a small model uses a fraction)."""
    import mujoco

    d = mujoco.MjData(m)
    if m.nkey:
        mujoco.mj_resetDataKeyframe(m, d, 0)
    for _ in range(steps):
        mujoco.mj_step(m, d)
    return int(d.nbuffer + d.maxuse_arena + d.maxuse_stack)


def time_mujoco_loop(path: str, worlds: int, steps: int) -> dict:
    """A Python loop of mj_step over ``worlds`` MjData (steps scaled down at large N, the per-step
    rate does not depend on it)."""
    import mujoco

    m = mujoco.MjModel.from_xml_path(path)
    steps = max(2, steps * 64 // max(worlds, 64))
    datas = [mujoco.MjData(m) for _ in range(worlds)]
    t = time.perf_counter()
    for _ in range(steps):
        for d in datas:
            mujoco.mj_step(m, d)
    return {"world_steps_per_s": worlds * steps / (time.perf_counter() - t), "dt": float(m.opt.timestep),
            "mem_per_world_bytes": mujoco_memory(m), "steps": steps, "integrator": integrator_name(m)}


def time_mujoco_rollout(path: str, worlds: int, steps: int, nthread: int | None = None, repeat: int = 1) -> dict:
    """``mujoco.rollout`` over ``nthread`` threads (all cores by default), thread pool and MjData
    made before timing; best of ``repeat``."""
    import mujoco
    from mujoco import rollout

    nthread = nthread or os.cpu_count() or 1
    m = mujoco.MjModel.from_xml_path(path)
    d = mujoco.MjData(m)
    if m.nkey:
        mujoco.mj_resetDataKeyframe(m, d, 0)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    st = np.zeros(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, st, spec)
    init = np.tile(st, (worlds, 1))
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    best = math.inf
    with rollout.Rollout(nthread=nthread) as r:
        r.rollout(m, datas, init[:1], nstep=2)
        total, count = 0.0, 0
        while count < max(1, repeat) or total < MIN_TIME_S:
            t = time.perf_counter()
            r.rollout(m, datas, init, nstep=steps)
            el = time.perf_counter() - t
            best, total, count = min(best, el), total + el, count + 1
    return {"world_steps_per_s": worlds * steps / best, "dt": float(m.opt.timestep), "nthread": nthread,
            "mem_per_world_bytes": mujoco_memory(m), "integrator": integrator_name(m)}


def integrator_name(m) -> str:
    """MuJoCo's integrator of the model (``opt.integrator``) in lower case: euler, rk4, implicit,
    implicitfast. The reduced solver steps RK4 models as Euler (README), so a MuJoCo row of an
    RK4 model does up to 4x the work of an Euler step."""
    import mujoco

    return mujoco.mjtIntegrator(int(m.opt.integrator)).name.removeprefix("mjINT_").lower()


def time_newton(path: str, worlds: int, steps: int, solver_name: str, device: str = "cpu") -> dict:
    """Newton (when installed) on the same MJCF: ``SolverXPBD`` or ``SolverFeatherstone``, its
    collision pipeline every step, Python loop of ``solver.step`` (no graph on the CPU)."""
    import newton
    import warp as wp

    b = newton.ModelBuilder()
    one = newton.ModelBuilder()
    one.add_mjcf(path)
    b.replicate(one, worlds)
    model = b.finalize(device=device)
    solver = getattr(newton.solvers, solver_name)(model)
    s0, s1 = model.state(), model.state()
    control = model.control()
    dt = _scene_dt(path)
    pipe = newton.CollisionPipeline(model) if hasattr(newton, "CollisionPipeline") else None
    if pipe is not None:  # Newton 1.8: Model.collide is deprecated for the pipeline
        contacts = pipe.contacts()

        def collide(state, contacts):
            pipe.collide(state, contacts)
            return contacts
    else:
        contacts = None

        def collide(state, contacts):
            return model.collide(state, contacts)
    contacts = collide(s0, contacts)
    t1 = time.perf_counter()
    solver.step(s0, s1, control, contacts, dt)
    wp.synchronize_device(device)
    first = time.perf_counter() - t1
    t = time.perf_counter()
    for _ in range(steps):
        contacts = collide(s0, contacts)
        solver.step(s0, s1, control, contacts, dt)
        s0, s1 = s1, s0
    wp.synchronize_device(device)
    return {"world_steps_per_s": worlds * steps / (time.perf_counter() - t), "first_step_s": first, "dt": dt}


# -- output ----------------------------------------------------------------------------------

KEY_FIELDS = ("suite", "scene", "engine", "solver", "iterations", "dt", "substeps", "worlds", "case", "parameter",
              "value", "stage")


def row_key(row: dict) -> str:
    return json.dumps([row.get(k) if not isinstance(row.get(k), float) else round(row[k], 12) for k in KEY_FIELDS])


class Progress:
    """A one-line progress bar on stderr (rewritten in place on a terminal, a line per item
    otherwise)."""

    def __init__(self, total: int, title: str, stream=None):
        self.total, self.done, self.title = max(1, total), 0, title
        self.stream = stream or sys.stderr
        self.t0 = time.perf_counter()
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()

    def __call__(self, *args, **kwargs):
        """advance(label) or, from the envelope, (done, total[, label])."""
        if len(args) >= 2 and all(isinstance(a, (int, np.integer)) for a in args[:2]):
            self.done, self.total = int(args[0]), max(1, int(args[1]))
            label = str(args[2]) if len(args) > 2 else kwargs.get("label", "")
        else:
            self.done += 1
            label = str(args[0]) if args else kwargs.get("label", "")
        self.show(label)

    def show(self, label: str = ""):
        frac = min(1.0, self.done / self.total)
        bar = "#" * int(24 * frac) + "." * (24 - int(24 * frac))
        line = (f"{self.title} [{bar}] {self.done}/{self.total} {time.perf_counter() - self.t0:5.0f} s"
                f" {label}")[:118]
        if self.tty:
            self.stream.write("\r" + line.ljust(118))
            if self.done >= self.total:
                self.stream.write("\n")
        else:
            self.stream.write(line + "\n")
        self.stream.flush()


class Recorder:
    """Appends rows to ``results.jsonl`` under ``out_dir`` (flushed per row); with ``resume`` the
    rows already there are kept and ``have(key)`` tells which measurements to skip."""

    def __init__(self, out_dir: str | None, resume: bool, common: dict):
        self.rows: list = []
        self.common = common
        # Fields added to every warpphys row of a (scene, solver): the first-step figures.
        self.common_by: dict = {}
        self.path = None
        self._done: dict = {}
        if out_dir is not None:
            os.makedirs(out_dir, exist_ok=True)
            self.path = os.path.join(out_dir, "results.jsonl")
            if resume and os.path.exists(self.path):
                with open(self.path) as f:
                    for line in f:
                        if line.strip():
                            r = json.loads(line)
                            self._done[row_key(r)] = r
                            self.rows.append(r)
            else:
                open(self.path, "w").close()

    def have(self, **key) -> dict | None:
        return self._done.get(row_key(key))

    def add(self, row: dict) -> dict:
        extra = self.common_by.get((row.get("scene"), row.get("solver")), {}) if row.get("engine") == "warpphys" else {}
        row = {**self.common, **extra, **row}
        self.rows.append(row)
        self._done[row_key(row)] = row
        if self.path is not None:
            with open(self.path, "a") as f:
                f.write(json.dumps(row, default=_json_default) + "\n")
        return row


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, enum.Enum):
        return o.value
    return str(o)


# -- suites ----------------------------------------------------------------------------------

def _solvers():
    from .types import SolverType

    return [SolverType.REDUCED, SolverType.PGS, SolverType.COLORED_GS, SolverType.JACOBI]


def run_throughput(rec: Recorder, scenes: list, worlds: list, steps: int, repeat: int, device: str,
                   newton: bool, log) -> None:
    jobs = []
    for name in scenes:
        path = scene_path(name)
        if path is None:
            log(f"throughput: {name} skipped ({EXTERNAL_SCENES[name][0]} is not installed)")
            continue
        jobs.append((name, path))
    bar = Progress(len(jobs) * len(worlds), "throughput")
    mem_cap = MEMORY_FRACTION * total_memory_bytes()
    for name, path in jobs:
        label = scene_label(name)
        per_world = None
        for n in worlds:
            bar(f"{label} N={n}")
            if per_world is not None and per_world * n > mem_cap:
                log(f"throughput: {label} at {n} worlds skipped: ~{per_world * n / 2**30:.1f} GiB is over"
                    f" {MEMORY_FRACTION:.0%} of this machine's memory")
                continue
            base = {"suite": "throughput", "scene": label, "worlds": n, "substeps": 1, "steps": steps}
            roll = rec.have(**base, engine="mujoco-rollout", solver=None, iterations=None,
                            dt=_scene_dt(path))
            if roll is None:
                r = time_mujoco_rollout(path, n, steps, repeat=repeat)
                roll = rec.add({**base, "engine": "mujoco-rollout", "solver": None, "iterations": None,
                                "device": "cpu", **r, "ratio_to_rollout": 1.0})
            if n <= 1024 and rec.have(**base, engine="mujoco-loop", solver=None, iterations=None,
                                      dt=roll["dt"]) is None:
                r = time_mujoco_loop(path, n, steps)
                rec.add({**base, "engine": "mujoco-loop", "solver": None, "iterations": None, "device": "cpu",
                         **{k: v for k, v in r.items() if k != "steps"},
                         "ratio_to_rollout": r["world_steps_per_s"] / roll["world_steps_per_s"]})
            for st in _solvers():
                from .solver import DEFAULT_ITERATIONS

                key = dict(base, engine="warpphys", solver=st.cli_name, iterations=DEFAULT_ITERATIONS[st],
                           dt=roll["dt"])
                if rec.have(**key) is not None:
                    continue
                r = time_warpphys(path, n, steps, st, device=device, repeat=repeat)
                if "mem_per_world_bytes" in r:
                    per_world = max(per_world or 0.0, r["mem_per_world_bytes"])
                ratio = r["world_steps_per_s"] / roll["world_steps_per_s"] if "world_steps_per_s" in r else None
                rec.add({**key, **r, "iterations": DEFAULT_ITERATIONS[st], "device": device,
                         "ratio_to_rollout": ratio})
            if newton:
                for ns in ("SolverXPBD", "SolverFeatherstone"):
                    key = dict(base, engine="newton", solver=ns, iterations=None, dt=roll["dt"])
                    if rec.have(**key) is not None:
                        continue
                    try:
                        r = time_newton(path, n, steps, ns, device)
                        r["ratio_to_rollout"] = r["world_steps_per_s"] / roll["world_steps_per_s"]
                    except Exception as e:  # noqa: BLE001  (a third-party engine: any failure is a skip line)
                        r = {"refused": f"newton {ns}: {type(e).__name__}: {str(e).splitlines()[0][:160]}"}
                    rec.add({**key, **r, "device": device})


def _scene_dt(path: str) -> float:
    import mujoco

    return float(mujoco.MjModel.from_xml_path(path).opt.timestep)


def _iterations_matter(scene):
    """Reduced on a model without limit, friction-loss or tendon rows and without contacts: the
    sweeps have nothing to solve, every iteration count steps the same."""
    from .types import SolverType

    tree = scene.model.tree
    free_of_rows = tree is not None and tree.row_count == 0 and not scene.kind["contacts"]
    return lambda s: not (s == SolverType.REDUCED and free_of_rows)


def trade_rows(rec: Recorder, name: str, grid: dict, worlds: int, device: str, log, bar=None,
               rate_steps: int = 50) -> list:
    """The trade sweep of one scene (rows of suite ``trade``), MuJoCo's own integrator first."""
    from . import trade as T
    from .types import SolverType

    path = scene_path(name)
    label = scene_label(name)
    if path is None:
        log(f"trade: {name} skipped ({EXTERNAL_SCENES[name][0]} is not installed)")
        return []
    scene = T.Scene(label, path)
    solvers = [SolverType.from_cli(s) for s in grid.get("solvers", [s.cli_name for s in _solvers()])]
    settings = T.grid(solvers, grid["iterations"], grid["dts"], grid["substeps"], _iterations_matter(scene))
    rows = []
    base = {"suite": "trade", "scene": label, "worlds": worlds}
    mj_dt = float(scene.mjm.opt.timestep)
    key = dict(base, engine="mujoco-rollout", solver=None, iterations=None, dt=mj_dt, substeps=1)
    row = rec.have(**key)
    if row is None:
        acc = T.mujoco_euler_error(scene)
        r = time_mujoco_rollout(path, worlds, rate_steps)
        row = rec.add({**key, **{k: v for k, v in acc.items() if k != "dt"}, "device": "cpu",
                       "integrator": integrator_name(scene.mjm), **T.with_speed({"dt": mj_dt}, r["world_steps_per_s"])})
    rows.append(row)
    rates: dict = {}
    if bar is None:
        bar = Progress(len(settings), f"trade {label}")
    else:  # run_trade counted the whole grid; settings that step the same were dropped
        naive = len(solvers) * len(grid["iterations"]) * len(grid["dts"]) * len(grid["substeps"])
        bar.total = max(1, bar.total - (naive - len(settings)))
    for st in settings:
        bar(f"{label} {st.solver.cli_name} it={st.iterations} dt={st.dt:.3g} x{st.substeps}")
        key = dict(base, engine="warpphys", **st.as_dict())
        row = rec.have(**key)
        if row is None:
            acc = T.measure(scene, st)
            # Contact-free: a step's arithmetic does not depend on dt, and a substep is one more
            # engine step in the same launch, so the rate is measured once per (solver, iterations)
            # and divided by the substeps (measured separately, the substep rows swung 2x against
            # the others on this shared machine, which reordered the budget's pick by noise alone).
            # With contacts the work depends on the motion: measured per setting.
            contacts = scene.kind["contacts"]
            rkey = (st.solver, st.iterations) + ((st.dt, st.substeps) if contacts else ())
            if "refused" in acc:
                r = {"refused": acc["refused"]}
            else:
                if rkey not in rates:
                    rates[rkey] = time_warpphys(path, worlds, rate_steps, st.solver, st.iterations, st.dt,
                                                st.substeps if contacts else 1, device)
                r = dict(rates[rkey])
                if not contacts and "world_steps_per_s" in r:
                    r["world_steps_per_s"] /= st.substeps
            speed = T.with_speed(st.as_dict(), r["world_steps_per_s"]) if "world_steps_per_s" in r else {}
            row = rec.add({**key, "device": device, **acc,
                           **{k: v for k, v in r.items() if k in ("mem_per_world_bytes", "refused")}, **speed})
        rows.append(row)
    return rows


def run_trade(rec: Recorder, grids: dict, worlds: int, device: str, log) -> None:
    total = 0
    for name, g in grids.items():
        solvers = g.get("solvers", [s.cli_name for s in _solvers()])
        total += len(solvers) * len(g["iterations"]) * len(g["dts"]) * len(g["substeps"])
    bar = Progress(total, "trade")
    for name, g in grids.items():
        trade_rows(rec, name, g, worlds, device, log, bar=bar)


def run_envelope(rec: Recorder, quick: bool, log) -> None:
    try:
        from .envelope import run_envelope as envelope
    except ImportError as e:
        log(f"envelope: skipped (warpphys.envelope is not there yet: {e})")
        return
    if any(r.get("suite") == "envelope" for r in rec.rows):
        log("envelope: rows already in results.jsonl (--resume), not rerun")
        return
    bar = Progress(1, "envelope")
    for r in envelope(quick, progress=bar):
        engine = "mujoco" if str(r.get("solver", "")).startswith("mujoco") else "warpphys"
        rec.add({"suite": "envelope", "engine": engine, **r})


def stage_times(path: str, solver_type, worlds: int, device: str, warm_steps: int | None = None, steps: int = 40,
                repeat: int = 5) -> dict:
    """Per-stage time of a maximal step [s per world-step] on ``path``: the real solver first steps
    ``warm_steps`` (default: 1000 with contacts, the pile at rest; 100 without), then the stage probe is launched from that state with each
    prefix of the stage list for ``steps`` steps, the best of ``repeat`` interleaved rounds; a
    stage's time is its prefix's time minus the previous one's (clamped at 0: noise). Also the
    production kernel's time over the same steps (``full_s``) and the probe's (``probe_full_s``)."""
    import warp as wp

    from .kernels import stage_probe as sp
    from .mjcf import load_mjcf
    from .solver import Solver, SolverConfig

    model = load_mjcf(path, worlds, device)[0]
    solver = Solver(model, SolverConfig(solver=solver_type, graph=False))
    # In SIMD lanes where the model can (PGS, Jacobi piles): wait for the lane kernel, so every
    # timed launch runs the same layout (its stages are the scalar kernel's, numbered alike).
    solver.compile()
    state, control = model.state(), model.control()
    dt = model.timestep
    if warm_steps is None:
        # From a settled pile: the prefixes before 'integrate positions' repeat a frozen state, so
        # that stage's difference also carries what a moving state costs more (new contacts,
        # warm-start misses). Measured on box_pile, pgs, 256 worlds: 2.5 us after 200 steps (still
        # falling), 0.9 us after 1500 (resting). Contact-free scenes need no settling.
        warm_steps = 1000 if len(model.features.contact_types) else 100
    solver.step(state, state, control, dt, steps=warm_steps)
    wp.synchronize_device(device)
    start = model.state()
    start.assign(state)
    f = model.features
    probe = sp.make_probe_kernel(f.joint_types, f.has_limit, f.has_drive, int(solver.config.solver), f.contact_types,
                                 int(solver.broad_phase), f.has_plane_pairs, f.has_bounded_pairs)
    work = model.state()
    launches = StageLauncher(solver, probe)

    def timed(fn):
        work.assign(start)
        wp.synchronize_device(device)
        t = time.perf_counter()
        fn()
        wp.synchronize_device(device)
        return time.perf_counter() - t

    stops = [n for n, _ in probe.numbered_stages]
    launches.run(work, control, dt, steps, stops[-1])  # compile and load
    wp.synchronize_device(device)
    best = {k: math.inf for k in stops}
    best_full = math.inf
    for _ in range(repeat):
        best_full = min(best_full, timed(lambda: solver.step(work, work, control, dt, steps=steps)))
        for k in stops:
            best[k] = min(best[k], timed(lambda k=k: launches.run(work, control, dt, steps, k)))
    ws = worlds * steps
    out, prev = [], 0.0
    for n, name in probe.numbered_stages:
        t = best[n] / ws
        out.append({"stage": name, "group": sp.STAGE_GROUP[n], "s_per_world_step": max(0.0, t - prev),
                    "prefix_s_per_world_step": t})
        prev = t
    return {"stages": out, "full_s_per_world_step": best_full / ws, "probe_full_s_per_world_step": best[stops[-1]] / ws}


class StageLauncher:
    """Runs a maximal Solver's own launch (``Solver._launch``) truncated at ``stop``, over the
    solver's CPU thread split."""

    def __init__(self, solver, probe):
        self.solver, self.probe = solver, probe

    def run(self, state, control, dt, steps, stop):
        s = self.solver
        chunks = s._chunks_for(int(steps))
        s._run(lambda i: s._launch(chunks[i], state, state, control, dt, steps, stop=int(stop)), len(chunks))


def run_stages(rec: Recorder, scenes: list, worlds: int, device: str, log) -> None:
    from .types import SolverType

    solvers = [SolverType.PGS, SolverType.COLORED_GS, SolverType.JACOBI]
    bar = Progress(len(scenes) * len(solvers), "stages")
    for name in scenes:
        path = scene_path(name)
        label = scene_label(name)
        for st in solvers:
            bar(f"{label} {st.cli_name}")
            base = {"suite": "stages", "scene": label, "engine": "warpphys", "solver": st.cli_name, "worlds": worlds}
            if rec.have(**base, stage="(total)", iterations=None, dt=None, substeps=None) is not None:
                continue
            r = stage_times(path, st, worlds, device)
            for s in r["stages"]:
                rec.add({**base, "device": device, **s})
            rec.add({**base, "device": device, "stage": "(total)", "iterations": None, "dt": None, "substeps": None,
                     "s_per_world_step": r["full_s_per_world_step"],
                     "probe_full_s_per_world_step": r["probe_full_s_per_world_step"]})
    log("stages: the reduced solver's stages are not probed (its kernel is being reworked into lanes; see the"
        " report)")


FIRST_STEP_CODE = """
import json, sys, time
t0 = time.perf_counter()
import warp as wp
wp.config.log_level = wp.LOG_WARNING
import warpphys as wpp
t1 = time.perf_counter()
model = wpp.load_mjcf(sys.argv[1], 1, sys.argv[3])[0]
solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.from_cli(sys.argv[2])))
state, control = model.state(), model.control()
solver.step(state, state, control, model.timestep)
wp.synchronize_device(sys.argv[3])
print(json.dumps({"import_s": t1 - t0, "first_step_s": time.perf_counter() - t1}))
"""


def first_step(path: str, solver: str, device: str) -> dict:
    """Seconds from load to the end of the first step in a fresh process (import excluded):
    with an empty kernel cache (``cold_s``: compile), then with the cache it filled (``warm_s``)."""
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, WARP_CACHE_PATH=cache)
        for which in ("cold_s", "warm_s"):
            p = subprocess.run([sys.executable, "-c", FIRST_STEP_CODE, path, solver, device], env=env,
                               capture_output=True, text=True, timeout=900, check=False)
            if p.returncode != 0:
                return {"refused": (p.stderr.strip().splitlines() or ["failed"])[-1][:200]}
            out[which] = json.loads(p.stdout.strip().splitlines()[-1])["first_step_s"]
    return out


def run_first_step(rec: Recorder, pairs: list, device: str, log) -> None:
    bar = Progress(len(pairs), "first step")
    for name, solver in pairs:
        label = scene_label(name)
        bar(f"{label} {solver} (fresh kernel cache: compiles)")
        key = {"suite": "first_step", "scene": label, "engine": "warpphys", "solver": solver, "worlds": 1}
        if rec.have(**key, iterations=None, dt=None, substeps=None) is None:
            rec.add({**key, "iterations": None, "dt": None, "substeps": None, "device": device,
                     **first_step(scene_path(name), solver, device)})


# -- report ----------------------------------------------------------------------------------

def _fmt_rate(v) -> str:
    return "-" if v is None or not np.isfinite(v) else f"{v:,.0f}"


def _fmt_err(v) -> str:
    if v is None or math.isnan(v):
        return "-"
    return "diverged" if not np.isfinite(v) else f"{v:.2e}"


def mujoco_accuracy_pick(rows: list) -> dict | None:
    """On one scene's trade rows: the fastest warpphys setting at MuJoCo's own accuracy (error at
    most MuJoCo's integrator's at the scene's dt), with its speed ratio to MuJoCo's rollout."""
    from . import trade as T

    mj = [r for r in rows if r.get("engine") == "mujoco-rollout"]
    ours = [r for r in rows if r.get("engine") == "warpphys"]
    if not mj or not np.isfinite(mj[0].get("error_m", math.nan)):
        return None
    best = T.fastest_within(ours, mj[0]["error_m"] * (1.0 + MUJOCO_ACCURACY_RTOL))
    if best is None:
        return {"mujoco": mj[0], "pick": None}
    return {"mujoco": mj[0], "pick": best, "ratio": best["sim_s_per_s"] / mj[0]["sim_s_per_s"]}


def headline(rows: list) -> list:
    """(scene, worlds, best solver, its rate, rollout rate, ratio) at each scene's largest world
    count in the throughput rows."""
    out = []
    th = [r for r in rows if r.get("suite") == "throughput"]
    for scene in dict.fromkeys(r["scene"] for r in th):
        rs = [r for r in th if r["scene"] == scene]
        n = max(r["worlds"] for r in rs)
        at = [r for r in rs if r["worlds"] == n]
        roll = next((r for r in at if r["engine"] == "mujoco-rollout"), None)
        ours = [r for r in at if r["engine"] == "warpphys" and np.isfinite(r.get("world_steps_per_s", math.nan))
                and "diverged" not in r]
        if roll is None or not ours:
            continue
        b = max(ours, key=lambda r: r["world_steps_per_s"])
        out.append((scene, n, b["solver"], b["world_steps_per_s"], roll["world_steps_per_s"],
                    b["world_steps_per_s"] / roll["world_steps_per_s"]))
    return out


def envelope_summary(rows: list) -> list:
    """Per (case, solver), in the sweep's order: ``last_stable`` (the last value whose row is
    stable before the first unstable one) and ``first_failing`` ('-' where none)."""
    out: dict = {}
    for r in rows:
        key = (r.get("case"), r.get("solver"))
        e = out.setdefault(key, {"case": key[0], "solver": key[1], "parameter": r.get("parameter"),
                                 "criterion": r.get("criterion"), "last_stable": "-", "first_failing": "-"})
        if e["first_failing"] != "-":
            continue
        if r.get("stable"):
            e["last_stable"] = r.get("value")
        else:
            e["first_failing"] = r.get("value")
    return list(out.values())


def markdown_report(rows: list, meta: dict) -> str:
    from . import trade as T

    L = ["# warpphys bench report", "",
         f"- command: `{meta['command']}`", f"- date: {meta['date']}", f"- machine: {meta['machine']}",
         f"- device: {meta['device']} ({meta['device_name']})",
         (f"- load average (1 min) at start / end: {meta['load_start']:.1f} / {meta.get('load_end', math.nan):.1f}"
         " (other processes share the cores when it exceeds the core count: read ratios, not rates)"),
         f"- wall time: {meta.get('wall_s', math.nan):.0f} s", ""]
    th = [r for r in rows if r.get("suite") == "throughput"]
    if th:
        L += ["## Headline: best warpphys solver vs MuJoCo rollout (all cores), largest world count", "",
              "| scene | worlds | best solver | world-steps/s | MuJoCo rollout | ratio |", "|---|---|---|---|---|---|"]
        for scene, n, s, v, roll, ratio in headline(rows):
            L.append(f"| {scene} | {n} | {s} | {v:,.0f} | {roll:,.0f} | {ratio:.2f}x |")
        L += ["", "## Throughput (world-steps/s; ratio to MuJoCo's rollout in the same run)", "",
              ("| scene | worlds | engine | solver | iterations | world-steps/s | x rollout | memory / world |"
              " first step (in process) |"), "|---|---|---|---|---|---|---|---|---|"]
        for r in th:
            if "refused" in r:
                msg = r["refused"].split(";")[0]
                # The loader's message starts with the scene's path: keep what follows it.
                msg = msg.split(": ", 1)[1] if ": " in msg and msg.split(": ", 1)[0].endswith(".xml") else msg
                cell = "refused: " + msg[:100]
                L.append(f"| {r['scene']} | {r['worlds']} | {r['engine']} | {r['solver']} | - | {cell} | | | |")
                continue
            rate = _fmt_rate(r.get("world_steps_per_s")) + (" (diverged)" if "diverged" in r else "")
            ratio = r.get("ratio_to_rollout")
            mem = r.get("mem_per_world_bytes")
            first = r.get("first_step_s")
            engine = r["engine"] + (f" ({r['integrator']})" if r.get("integrator", "euler") != "euler" else "")
            L.append(f"| {r['scene']} | {r['worlds']} | {engine} | {r.get('solver') or '-'} |"
                     f" {r.get('iterations') or '-'} | {rate} | {'-' if ratio is None else f'{ratio:.2f}'} |"
                     f" {'-' if mem is None else f'{mem / 1024:.1f} KiB'} |"
                     f" {'-' if first is None else f'{first:.2f} s'} |")
        L.append("")
    fs = [r for r in rows if r.get("suite") == "first_step"]
    if fs:
        L += ["## Time to first step (fresh process: load + first step, import excluded)", "",
              "| scene | solver | empty kernel cache (compile) | warm cache |", "|---|---|---|---|"]
        for r in fs:
            if "refused" in r:
                L.append(f"| {r['scene']} | {r['solver']} | failed: {r['refused']} | |")
            else:
                L.append(f"| {r['scene']} | {r['solver']} | {r['cold_s']:.1f} s | {r['warm_s']:.2f} s |")
        L.append("")
    tr = [r for r in rows if r.get("suite") == "trade"]
    if tr:
        L += ["## The trade: error against speed, Pareto front per scene", "",
              ("Speed is simulated seconds per wall second over all worlds (world-steps/s x dt), so settings"
              " with different dt compare; error as named per scene (`warpphys.trade`).")]
        for scene in dict.fromkeys(r["scene"] for r in tr):
            rs = [r for r in tr if r["scene"] == scene]
            ours = [r for r in rs if r["engine"] == "warpphys"]
            metric = next((r.get("error_metric") for r in rs if r.get("error_metric")), "error_m")
            front = T.pareto_front(ours)
            unit = "rad" if metric.endswith("_rad") else "m"
            L += ["", f"### {scene} ({rs[0]['worlds']} worlds; error: {metric})", "",
                  (f"| solver | iterations | dt [s] | substeps | error [{unit}] | sim s / s | world-steps/s |"
                   " joint sep. [m] | energy drift [J] | angular momentum drift [kg m^2/s] |"),
                  "|---|---|---|---|---|---|---|---|---|---|"]
            for r in [x for x in rs if x["engine"] != "warpphys"] + front:
                name = r["solver"] or f"MuJoCo {r.get('integrator', '')} (rollout)"
                L.append(f"| {name} | {r.get('iterations') or '-'} | {r['dt']:.3g} | {r.get('substeps', 1)} |"
                         f" {_fmt_err(r.get('error_m'))} | {_fmt_rate(r.get('sim_s_per_s'))} |"
                         f" {_fmt_rate(r.get('world_steps_per_s'))} | {_fmt_err(r.get('joint_sep_m'))} |"
                         f" {_fmt_err(r.get('energy_drift_J'))} | {_fmt_err(r.get('angular_momentum_drift'))} |")
            n_div = sum(1 for r in ours if not np.isfinite(r.get("error_m", math.nan)))
            L.append("")
            L.append(f"{len(front)} of {len(ours)} settings on the front; {n_div} diverged or refused.")
            pick = mujoco_accuracy_pick(rs)
            if pick is not None and pick["pick"] is not None:
                p = pick["pick"]
                L.append(f"At MuJoCo's own accuracy ({pick['mujoco']['error_m']:.2e} {unit}): {p['solver']}, {p['iterations']}"
                         f" iterations, dt {p['dt']:.3g} s, {p['substeps']} substep(s) at {pick['ratio']:.2f}x"
                         " MuJoCo's rollout in simulated seconds per second.")
            elif pick is not None:
                L.append(f"No setting of the sweep reaches MuJoCo's own accuracy ({pick['mujoco']['error_m']:.2e} {unit}).")
            if os.path.exists(os.path.join(meta.get("out_dir") or "", f"pareto_{scene}.png")):
                L.append(f"\n![{scene} Pareto front](pareto_{scene}.png)")
        L.append("")
    ev = [r for r in rows if r.get("suite") == "envelope"]
    if ev:
        L += ["## Stability envelope (warpphys.envelope)", "",
              ("Per case and solver: the last value that passed the criterion and the first that failed"
              " (- : none in the sweep)."), "",
              "| case | parameter | criterion | solver | last stable | first failing |", "|---|---|---|---|---|---|"]
        for row in envelope_summary(ev):
            L.append("| {case} | {parameter} | {criterion} | {solver} | {last_stable} | {first_failing} |".format(**row))
        L.append("")
    elif meta.get("envelope_skipped"):
        L += ["## Stability envelope", "", meta["envelope_skipped"], ""]
    sg = [r for r in rows if r.get("suite") == "stages"]
    if sg:
        L += ["## Where the time goes (maximal solvers; stage-truncated launches of one probe kernel)", "",
              ("A stage's time is the probe's time with the stages up to it minus the time up to the previous one"
              " (kernels/stage_probe.py), from a state the solver stepped into, per world-step; `(total)` is the"
              " production kernel over the same steps, next to the probe's full run (the guards' cost)."), "",
              "| scene | solver | worlds | stage | group | us / world-step | share |", "|---|---|---|---|---|---|---|"]
        for key in dict.fromkeys((r["scene"], r["solver"]) for r in sg):
            rs = [r for r in sg if (r["scene"], r["solver"]) == key]
            tot = next((r for r in rs if r["stage"] == "(total)"), None)
            parts = [r for r in rs if r["stage"] != "(total)"]
            ssum = sum(r["s_per_world_step"] for r in parts) or math.nan
            for r in parts:
                L.append(f"| {r['scene']} | {r['solver']} | {r['worlds']} | {r['stage']} | {r['group']} |"
                         f" {r['s_per_world_step'] * 1e6:.3f} | {r['s_per_world_step'] / ssum:.0%} |")
            if tot is not None:
                L.append(f"| {key[0]} | {key[1]} | {tot['worlds']} | (total: production kernel / probe) | |"
                         f" {tot['s_per_world_step'] * 1e6:.3f} / {tot['probe_full_s_per_world_step'] * 1e6:.3f} | |")
        L.append("")
    for line in meta.get("notes", []):
        L.append(f"- {line}")
    return "\n".join(L) + "\n"


def plots(rows: list, out_dir: str) -> list:
    """Pareto plots per trade scene and a throughput plot per scene (PNG); [] without matplotlib."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return []
    from . import trade as T

    made = []
    tr = [r for r in rows if r.get("suite") == "trade"]
    for scene in dict.fromkeys(r["scene"] for r in tr):
        rs = [r for r in tr if r["scene"] == scene]
        ours = [r for r in rs if r["engine"] == "warpphys" and np.isfinite(r.get("error_m", math.nan))
                and np.isfinite(r.get("sim_s_per_s", math.nan)) and r["error_m"] > 0]
        if not ours:
            continue
        fig, ax = plt.subplots(figsize=(6.4, 4.4))
        for s in dict.fromkeys(r["solver"] for r in ours):
            pts = [r for r in ours if r["solver"] == s]
            ax.scatter([r["sim_s_per_s"] for r in pts], [r["error_m"] for r in pts], s=14, alpha=0.6, label=s)
        front = [r for r in T.pareto_front(ours)]
        ax.plot([r["sim_s_per_s"] for r in front], [r["error_m"] for r in front], "k-", lw=1, label="Pareto front")
        for r in rs:
            if r["engine"] != "warpphys" and np.isfinite(r.get("error_m", math.nan)):
                ax.scatter([r["sim_s_per_s"]], [r["error_m"]], marker="*", s=120, c="red", label="MuJoCo (rollout)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("simulated seconds per wall second (all worlds)")
        metric = rs[-1].get("error_metric") or "error_m"
        ax.set_ylabel(f"error [{'rad' if metric.endswith('_rad') else 'm'}] ({metric})")
        ax.set_title(f"{scene}: speed / accuracy trade, {rs[0]['worlds']} worlds")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        p = os.path.join(out_dir, f"pareto_{scene}.png")
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        made.append(p)
    th = [r for r in rows if r.get("suite") == "throughput" and np.isfinite(r.get("world_steps_per_s", math.nan))]
    for scene in dict.fromkeys(r["scene"] for r in th):
        rs = [r for r in th if r["scene"] == scene]
        fig, ax = plt.subplots(figsize=(6.4, 4.4))
        for eng in dict.fromkeys((r["engine"], r.get("solver")) for r in rs):
            pts = sorted([r for r in rs if (r["engine"], r.get("solver")) == eng], key=lambda r: r["worlds"])
            ax.plot([r["worlds"] for r in pts], [r["world_steps_per_s"] for r in pts], "o-",
                    label=eng[0] if eng[1] is None else f"{eng[0]} {eng[1]}")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("worlds")
        ax.set_ylabel("world-steps/s")
        ax.set_title(f"{scene}: throughput")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        p = os.path.join(out_dir, f"throughput_{scene}.png")
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        made.append(p)
    return made


# -- entry points ----------------------------------------------------------------------------

def budget_query(scene: str, budget: float, worlds: int = 256, device: str = "cpu", grid: dict | None = None,
                 rec: Recorder | None = None, log=print) -> dict:
    """The fastest setting of the budget sweep on ``scene`` whose position error over the first
    second (``warpphys.trade``) is at most ``budget`` [m]. Returns the JSON object ``warpphys
    bench --budget`` prints last; raises WarpphysError if no setting is within budget."""
    from . import trade as T

    if not (budget > 0 and np.isfinite(budget)):
        raise WarpphysError(f"--budget {budget}: expected an error budget in metres > 0")
    path = scene_path(scene)
    if path is None:
        raise WarpphysError(f"--scene {scene}: needs {EXTERNAL_SCENES[scene][0]}, which is not installed")
    rec = rec or Recorder(None, False, {})
    from .mjcf import compile_mjcf

    if T.scene_kind(compile_mjcf(path, False))["contacts"]:
        raise WarpphysError(f"--budget: {scene_label(scene)} has contacts; the budget is a body position error"
                            " against a MuJoCo RK4 reference, defined for contact-free scenes")
    rows = trade_rows(rec, scene, grid or BUDGET_GRID, worlds, device, log)
    # The budget is the position error whatever the scene's trade ranks by (a spinning body: its
    # orientation): the rows are re-keyed on it.
    ours = [{**r, "error_m": r.get("pos_error_m", math.nan) if "diverged" not in r else math.inf}
            for r in rows if r.get("engine") == "warpphys"]
    pick = T.fastest_within(ours, budget)
    if pick is None:
        finite = [r for r in ours if np.isfinite(r.get("error_m", math.nan))]
        best = min(finite, key=lambda r: r["error_m"]) if finite else None
        raise WarpphysError(f"--budget {budget:g} m: no setting of the sweep on {scene_label(scene)} is within it; the"
                            " smallest error was " + (f"{best['error_m']:.3g} m ({best['solver']}, {best['iterations']}"
                                                      f" iterations, dt {best['dt']:.4g} s, {best['substeps']} substeps)"
                                                      if best else "none (all diverged)"))
    front = T.pareto_front(ours)
    log(f"Pareto front on {scene_label(scene)} ({worlds} worlds; error = largest body position error over the first"
        " second vs MuJoCo RK4):")
    log("| solver | iterations | dt [s] | substeps | error [m] | sim s / s | world-steps/s |")
    log("|---|---|---|---|---|---|---|")
    for r in front:
        log(f"| {r['solver']} | {r['iterations']} | {r['dt']:.4g} | {r['substeps']} | {r['error_m']:.3e} |"
            f" {r['sim_s_per_s']:,.0f} | {r['world_steps_per_s']:,.0f} |")
    # The scene as the user can type it from here: relative when it lies under the current folder.
    rel = os.path.relpath(os.path.abspath(path))
    scene_arg = path if rel.startswith("..") else rel
    cmd = (f"warpphys run {scene_arg} --solver {pick['solver']} --iterations {pick['iterations']} --dt {pick['dt']!r}"
           f" --substeps {pick['substeps']} --steps {pick['steps']} --worlds 1 --out traj.npz")
    return {"scene": scene_label(scene), "budget_m": budget, "solver": pick["solver"], "iterations": pick["iterations"],
            "dt": pick["dt"], "substeps": pick["substeps"], "steps": pick["steps"], "error_m": pick["error_m"],
            "world_steps_per_s": pick["world_steps_per_s"], "sim_s_per_s": pick["sim_s_per_s"], "worlds": worlds,
            "device": device, "command": cmd}


def run_bench(args) -> int:
    """``warpphys bench`` (arguments from ``warpphys.cli``). Returns the exit status."""
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    t0 = time.perf_counter()
    preset = Preset.FULL if args.full else Preset.QUICK
    sizes = SIZES[preset]
    device = args.device
    if device == "cuda" and not wp.is_cuda_available():
        raise WarpphysError("--device cuda: no CUDA device is available on this machine; use --device cpu")

    def log(msg):
        print(msg, flush=True)

    if args.budget is not None:
        if args.scene is None:
            raise WarpphysError("--budget needs --scene SCENE (a contact-free MJCF scene, e.g. chain5)")
        rec = Recorder(args.out, False, {"device_name": device_name(device)}) if args.out else None
        result = budget_query(args.scene, args.budget, worlds=args.worlds[0] if args.worlds else 256,
                              device=device, rec=rec, log=log)
        print(json.dumps(result))
        return 0
    parts = [Part.from_cli(p) for p in args.suite] if args.suite else list(Part)
    out_dir = args.out or "bench_out"
    meta = {"command": "warpphys " + " ".join(getattr(args, "argv", None) or ["bench"]),
            "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "machine": f"{cpu_model()}, {os.cpu_count()} cores, {total_memory_bytes() / 2**30:.0f} GiB",
            "device": device, "device_name": device_name(device), "load_start": os.getloadavg()[0],
            "out_dir": out_dir, "notes": []}
    common = {"device_name": meta["device_name"], "date": meta["date"]}
    rec = Recorder(out_dir, args.resume, common)
    scenes = [args.scene] if args.scene else None
    worlds = args.worlds or sizes["worlds"]
    if Part.FIRST_STEP in parts:
        # First, so that the throughput rows of the same (scene, solver) carry its figures.
        pairs = list(sizes["first_step"]) if not scenes else [(scenes[0], "pgs")]
        run_first_step(rec, pairs, device, log)
        for r in rec.rows:
            if r.get("suite") == "first_step" and "cold_s" in r:
                rec.common_by[(r["scene"], r["solver"])] = {"first_step_cold_s": r["cold_s"],
                                                            "first_step_warm_s": r["warm_s"]}
    if Part.THROUGHPUT in parts:
        run_throughput(rec, scenes or sizes["throughput_scenes"], worlds, sizes["steps"], sizes["repeat"], device,
                       sizes["newton"] and importlib.util.find_spec("newton") is not None, log)
        if sizes["newton"] and importlib.util.find_spec("newton") is None:
            log("throughput: Newton is not installed; skipped")
        if not sizes["newton"]:
            meta["notes"].append("Newton (installed or not) runs in --full only: its kernels compile for minutes"
                                 " on a cold cache.")
        # MuJoCo Warp has no timing path here yet: it was not installed where the suite was built,
        # so nothing could check one. Said in the report rather than skipped silently.
        meta["notes"].append("MuJoCo Warp is not measured by this suite yet (mujoco_warp "
                             + ("installed" if importlib.util.find_spec("mujoco_warp") else "not installed") + ").")
    if Part.TRADE in parts:
        grids = sizes["trade"]
        if scenes:
            grids = {scenes[0]: grids.get(scenes[0], SIZES[Preset.QUICK]["trade"]["chain5"])}
        run_trade(rec, grids, args.worlds[0] if args.worlds else sizes["trade_worlds"], device, log)
    if Part.ENVELOPE in parts:
        n_before = len(rec.rows)
        run_envelope(rec, preset == Preset.QUICK, log)
        if len(rec.rows) == n_before and not any(r.get("suite") == "envelope" for r in rec.rows):
            meta["envelope_skipped"] = "Skipped: warpphys.envelope is not available in this build."
    if Part.STAGES in parts:
        if device != "cpu":
            log("stages: timed on the CPU thread split only; skipped on --device cuda")
        else:
            run_stages(rec, scenes or sizes["stage_scenes"], sizes["stage_worlds"], device, log)
    meta["load_end"] = os.getloadavg()[0]
    meta["wall_s"] = time.perf_counter() - t0
    made = [] if args.no_plots else plots(rec.rows, out_dir)
    if not args.no_plots and not made and any(r.get("suite") in ("trade", "throughput") for r in rec.rows):
        meta["notes"].append("plots skipped: matplotlib is not installed (pip install warpphys[bench])")
    report = markdown_report(rec.rows, meta)
    with open(os.path.join(out_dir, "report.md"), "w") as f:
        f.write(report)
    print(report)
    log(f"wrote {os.path.join(out_dir, 'results.jsonl')} ({len(rec.rows)} rows), {os.path.join(out_dir, 'report.md')}"
        + (f" and {len(made)} plots" if made else "") + f" in {meta['wall_s']:.0f} s")
    return 0
