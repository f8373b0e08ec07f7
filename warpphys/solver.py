"""Solver: owns the step scratch and launches the fused step kernel.

``step`` is one kernel launch per CPU thread (or one on CUDA), allocates nothing and never waits
for the device, so it can be captured in a graph; ``SolverConfig.graph`` does that for you.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import os
import threading
from dataclasses import dataclass

import numpy as np
import warp as wp

from .errors import SceneError, SimulationError
from .kernels import constants as kc
from .kernels.arrays import ModelArrays, Scratch
from .kernels.blocks import Block
from .maximal_lanes import empty_slot_write
from .kernels.rows import Row
from .kernels import step as kstep
from .kernels.step import make_step_kernel
from .types import BroadPhase, Control, Model, SolverType, State
from . import maximal_lanes as _maximal_lanes  # noqa: F401 (registers its memory plan entries)


# Gauss-Seidel: 4 sweeps reach the accuracy of 8, 16 and 50 on every scene of the oracle test
# and on 10- and 20-link chains (bench/RESULTS.md); 2 do not converge on chain5.
# Jacobi's averaged sweep moves each constraint by 1 / (constraints on the busier body) of its
# correction, so it needs more sweeps than Gauss-Seidel for the same accuracy. Its warm start
# is damped: applying every previous impulse at once and in full overshoots, and on chain5 the
# motion diverged below 12 iterations with warm_start = 1 (0.9 still diverged at 4; 0.8 held at
# 4 and passes the oracle test at 20 iterations instead of 50).
DEFAULT_ITERATIONS = {SolverType.JACOBI: 20, SolverType.COLORED_GS: 4, SolverType.PGS: 4, SolverType.REDUCED: 4}
DEFAULT_WARM_START = {SolverType.JACOBI: 0.8, SolverType.COLORED_GS: 1.0, SolverType.PGS: 1.0,
                      SolverType.REDUCED: 1.0}


@dataclass(frozen=True)
class SolverConfig:
    """Numerical parameters of the constraint solve.

    Attributes:
        solver: sweep schedule (SolverType).
        iterations: sweeps per step; None picks the solver's default (DEFAULT_ITERATIONS: the
            count at which tests/test_oracle_mujoco.py passes on every scene).
        relax_iterations: rigid sweeps without bias after the position update (Box2D's relax).
            Off by default: with the step-start Jacobians they bias the velocity (the cart-pole
            oracle error doubles), and the soft step already keeps the correction from adding
            energy.
        relaxation: over-relaxation of every constraint update (SOR for PGS); None = 1.0 (Jacobi
            is already averaged per body by the constraints acting on it).
        warm_start: fraction of the previous step's impulses used as the starting guess; None
            picks the solver's default (DEFAULT_WARM_START).
        joint_hertz, joint_damping_ratio: stiffness of the joint position correction, as the
            natural frequency [Hz] and damping ratio of the soft step that pulls joint errors
            back to zero (Catto's soft step; limits use its bias rate). None: half the step
            rate, 0.5 / dt. Measured on chain5 at dt = 2 ms (bench/RESULTS.md): 60 Hz left the
            COM error 2x MuJoCo's, 480 Hz (~1 / dt) diverged at 4 iterations like a rigid bias.
        contact_hertz, contact_damping_ratio: soft step of the penetration recovery. None: a
            quarter of the step rate, 0.25 / dt (125 Hz at 2 ms; a resting body sinks
            g / (2 pi f)^2 = 16 um). Measured: at 30 Hz a 10-box stack sways and falls within
            10 s, at 125 Hz its top moves 1.6 mm.
        contact_margin: [m] distance below which a shape pair makes contact rows at rest; the
            broad phase adds each body's travel within the step (|v| dt + |w| dt reach), and the
            normal row is speculative until the gap closes, so a fast body makes its contact
            before it would tunnel through a thin shape.
        broad_phase: BroadPhase of the bounded shapes; AUTO: SAP from SAP_MIN_SHAPES shapes.
        contact_capacity, pair_capacity: contacts and broad-phase pairs a world's buffers hold;
            None: the scene's defaults (Model.contact_capacity, Model.pair_capacity). A step
            wanting more drops the extra ones and flags the world; ``Solver.check`` raises.
        threads: CPU threads the worlds are split over; None = all cores when it pays.
        graph: capture the step in a graph and replay it (CPU and CUDA).
        implicit_stiffness_ratio: REDUCED only: a dof's spring and actuator position gain K go
            into the implicit step where dt^2 K >= ratio * M_dd (its explicit step is near the
            stability limit omega dt = 2; 1.0 is omega dt >= 1 about the dof's own inertia).
            Below that the step is MuJoCo's semi-implicit Euler with explicit springs. 0: always
            implicit; inf: never (MuJoCo's Euler even where it diverges).
        lanes: CPU: worlds per thread in SIMD lanes (kernels/lanes.py), for REDUCED, and for PGS
            and JACOBI on free bodies with contacts (kernels/step_lanes.py). None: this CPU's lane
            width (16 with AVX-512, else 8; WARPPHYS_LANES overrides at import) when the model can
            step in lanes (``solver.lane_blockers``) and has enough worlds (reduced: 8, maximal: 16,
            one full group), else 1; 1: one world per thread.
    """

    solver: SolverType = SolverType.PGS
    iterations: int | None = None
    relax_iterations: int = 0
    relaxation: float | None = None
    warm_start: float | None = None
    joint_hertz: float | None = None
    joint_damping_ratio: float = 2.0
    contact_hertz: float | None = None
    contact_damping_ratio: float = 10.0
    contact_margin: float = 0.01
    broad_phase: BroadPhase = BroadPhase.AUTO
    contact_capacity: int | None = None
    pair_capacity: int | None = None
    threads: int | None = None
    graph: bool = True
    implicit_stiffness_ratio: float = 1.0
    lanes: int | None = None

    def validated(self) -> "SolverConfig":
        if not isinstance(self.solver, SolverType):
            raise ValueError(f"solver must be a SolverType, got {self.solver!r}")
        if self.iterations is None:
            return dataclasses.replace(self, iterations=DEFAULT_ITERATIONS[self.solver]).validated()
        if self.warm_start is None:
            return dataclasses.replace(self, warm_start=DEFAULT_WARM_START[self.solver]).validated()
        if self.iterations < 0 or self.relax_iterations < 0:
            raise ValueError(f"iterations must be >= 0, got {self.iterations}, {self.relax_iterations}")
        r = self.relaxation
        if r is not None and not (0.0 < r < 2.0):
            raise ValueError(f"relaxation must lie in (0, 2), got {r}")
        if not isinstance(self.broad_phase, BroadPhase):
            raise ValueError(f"broad_phase must be a BroadPhase, got {self.broad_phase!r}")
        for name in ("contact_capacity", "pair_capacity"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, np.integer)) and v >= 0):
                raise ValueError(f"{name} must be an int >= 0 or None, got {v!r}")
        if not (np.isfinite(self.contact_margin) and self.contact_margin >= 0.0):
            raise ValueError(f"contact_margin must be finite and >= 0, got {self.contact_margin}")
        if not (self.implicit_stiffness_ratio >= 0.0):
            raise ValueError(f"implicit_stiffness_ratio must be >= 0, got {self.implicit_stiffness_ratio}")
        if not (0.0 <= self.warm_start <= 1.0):
            raise ValueError(f"warm_start must lie in [0, 1], got {self.warm_start}")
        if not ((self.joint_hertz is None or self.joint_hertz >= 0.0) and self.joint_damping_ratio >= 0.0):
            raise ValueError(f"joint_hertz and joint_damping_ratio must be >= 0, got"
                             f" {self.joint_hertz}, {self.joint_damping_ratio}")
        return self


def soft_step(hertz: float, zeta: float, dt: float) -> wp.vec3:
    """(bias_rate [1/s], mass_scale, impulse_scale) of a soft constraint of natural frequency
    ``hertz`` and damping ratio ``zeta`` stepped at ``dt`` (implicit spring-damper on the error)."""
    if hertz == 0.0:
        return wp.vec3(0.0, 1.0, 0.0)
    omega = 2.0 * np.pi * hertz
    a1 = 2.0 * zeta + dt * omega
    a2 = dt * omega * a1
    a3 = 1.0 / (1.0 + a2)
    return wp.vec3(omega / a1, a2 * a3, a3)


MAX_GRAPHS = 16

# AUTO broad phase: sweep and prune from this many bounded shapes per world, all-pairs below.
# Measured on piles of n spheres at 256 worlds (SAP / all-pairs throughput): 0.92 at 16, 0.94
# at 24, 1.05 at 32, 1.64 at 64 (bench/RESULTS.md).
SAP_MIN_SHAPES = 32

# The CPU threads are used when a call has at least this many world-steps (worlds x steps).
# Measured on chain5 (2 cores): one step per call, 2 threads tie 1 at 32 worlds and gain 1.4x at
# 64; 100 steps per call, they gain 1.9x already at 16 worlds.
MIN_WORLD_STEPS_TO_SPLIT = 48


def configure(model: Model, config: SolverConfig | None) -> SolverConfig:
    """The validated config a solver of ``model`` runs with (the model's MJCF flags applied)."""
    config = config or SolverConfig()
    if config.warm_start is None and model.mj_disable_flags & kc.MJ_DSBL_WARMSTART:
        # MJCF <flag warmstart="disable">: every solve starts from zero impulses.
        config = dataclasses.replace(config, warm_start=0.0)
    return config.validated()


def default_solver(model: Model) -> SolverType:
    """The solver a scene gets when none is named (CLI ``--solver auto``): REDUCED for an MJCF
    model, or a USD stage whose articulation MuJoCo compiled (``warpphys.usd.Coordinates.AUTO``
    does so for a stage with a revolute, prismatic, spherical or D6 joint; a maximal USD model has
    no tree), with an articulated tree (a hinge, slide or ball joint, or anything the maximal
    solvers cannot run, such as actuators or bodies with several joints), PGS otherwise (free
    bodies and piles). Why: at the models' own timesteps (5-20 ms) the reduced solver matches
    MuJoCo's trajectories to float32 rounding on contact-free chains (tests/test_reduced.py),
    where the maximal solver is cm off at 10-20 ms (bench/RESULTS.md); for free bodies the two
    are the same equations and the maximal sweeps are faster."""
    tree = model.tree
    if tree is None:
        return SolverType.PGS
    articulated = bool(model.maximal_unsupported) or any(
        int(t) in (int(kc.JOINT_BALL), int(kc.JOINT_SLIDE), int(kc.JOINT_HINGE)) for t in model.joint_type_np)
    return SolverType.REDUCED if articulated else SolverType.PGS


def resolve_broad_phase(model: Model, requested: BroadPhase) -> BroadPhase:
    """The broad phase a solver uses: AUTO is SAP from SAP_MIN_SHAPES bounded shapes per world."""
    if requested != BroadPhase.AUTO:
        return requested
    return BroadPhase.SAP if int(model.arrays.sap_shapes.shape[0]) >= SAP_MIN_SHAPES else BroadPhase.ALL_PAIRS



def maximal_lane_min_worlds(model: Model, config: SolverConfig | None, width: int) -> int:
    """The world count from which the maximal solvers' auto lanes are used: one full group. A
    group steps only ~1.2x the worlds per second of one world per thread on the same thread
    (the narrow phase stays scalar; bench/RESULTS.md), so half a group (the reduced solver's
    threshold) would lose to two threads; at 16 worlds one group on one thread ran 48-58k
    world-steps/s against 28-42k for 2 threads one world per thread (box pile, shared machine)."""
    return width


def choose_lanes(model: Model, requested, blockers: list, width: int, min_worlds: int | None = None) -> int:
    """Worlds per CPU thread in SIMD lanes for SolverConfig.lanes = ``requested``: None (auto)
    gives ``width`` where nothing blocks and from ``min_worlds`` worlds on (default width / 2, the
    reduced solver's: see ReducedSolver), else 1."""
    if requested is None:
        m = width // 2 if min_worlds is None else min_worlds
        return width if not blockers and model.world_count >= m else 1
    if requested == 1:
        return 1
    if requested == width:
        if blockers:
            raise SceneError(f"{model.source}: SolverConfig.lanes={requested}: this model cannot step in lanes yet ("
                             + "; ".join(blockers) + "); use lanes=None (auto) or 1")
        return width
    raise ValueError(f"SolverConfig.lanes={requested!r}: supported are None (auto), 1 (one world per thread)"
                     f" and {width} (this CPU's lane width; WARPPHYS_LANES=8|16 at import changes it)")


def allocate_scratch(model: Model, C: int, Q: int, R: int, colored: bool,
                     solver: SolverType | None = None) -> Scratch:
    """The per-world work arrays of a step: ``C`` contacts and ``Q`` broad-phase pairs per
    world, ``R`` scalar rows before the contact rows, colored-GS contact order if ``colored``.
    ``solver``: the arrays its kernel never reads are allocated empty (``memory.scratch_layout``:
    the Jacobi accumulators dv / dw outside Jacobi, the joint blocks in the reduced solver);
    None allocates all of them. ``memory.scratch_entries`` plans the same sizes."""
    from .memory import scratch_layout

    jacobi, joint_blocks = scratch_layout(solver)
    has_contacts = C > 0
    W, B, J = model.world_count, model.body_count, model.joint_count
    S, P = len(model.shapes), len(model.shape_pairs)
    dev = model.device
    z = lambda shape, dtype: wp.zeros(shape, dtype=dtype, device=dev)  # noqa: E731
    s = Scratch()
    Jb = J if joint_blocks else 0
    s.blocks = z((W, Jb), Block)
    s.block_lam_lin = z((W, Jb), wp.vec3)
    s.block_lam_ang = z((W, Jb), wp.vec3)
    s.rows = z((W, R + 3 * C), Row)
    s.lam = z((W, R + 3 * C), float)
    for name in ("v", "w", "com"):
        setattr(s, name, z((W, B), wp.vec3))
    for name in ("dv", "dw"):  # only the Jacobi sweep accumulates (kernels/solve.py)
        setattr(s, name, z((W, B if jacobi else 0), wp.vec3))
    s.inv_inertia = z((W, B), wp.mat33)
    s.world_flags = z(W, int)
    load = model.arrays.body_joint_load.numpy()
    s.body_load = wp.array(np.ascontiguousarray(np.broadcast_to(load, (W, B))), dtype=int, device=dev)
    s.aabb_lo = z((W, S if has_contacts else 0), wp.vec3)
    s.aabb_hi = z((W, S if has_contacts else 0), wp.vec3)
    s.shape_margin = z((W, S if has_contacts else 0), float)
    sap = model.arrays.sap_shapes.numpy()
    s.sap_order = wp.array(np.ascontiguousarray(np.broadcast_to(sap, (W, len(sap)))), dtype=int, device=dev)
    s.broad_pairs = z((W, Q), int)
    s.broad_count = z(W, int)
    s.contact_key = z((W, C), int)
    s.rows_in_slots = z(1, int)
    s.contact_point = z((W, C), wp.vec3)
    s.contact_normal = z((W, C), wp.vec3)
    s.contact_sep = z((W, C), float)
    s.contact_order = z((W, C if colored else 0), int)  # only colored GS orders its contacts
    s.contact_color = z((W, C if colored else 0), int)
    s.contact_count = z(W, int)
    s.prev_key = z((W, C), int)
    s.prev_lam = z((W, 3 * C), float)
    s.prev_count = z(W, int)
    s.pair_prev = wp.full((W, P if has_contacts else 0), -1, dtype=int, device=dev)
    s.contact_demand = z(W, int)
    s.pair_demand = z(W, int)
    s.body_color = z((W, B if colored else 0), int)
    s.slots = empty_slot_write(dev)  # the maximal lane kernel's (Solver._setup_maximal_lanes)
    return s

class Solver:
    """Steps every world of ``model``: ``step(state_in, state_out, control, dt)``.

    ``SolverConfig.solver`` picks the method: the maximal-coordinate sweeps (JACOBI, COLORED_GS,
    PGS) step body poses with joints as constraints; REDUCED returns a
    ``warpphys.reduced.ReducedSolver`` (same interface) that steps joint coordinates."""

    def __new__(cls, model: Model, config: SolverConfig | None = None):
        # Memory is planned: refuse, in one line, scratch that cannot fit before any of it exists.
        from .memory import check_solver

        check_solver(model, configure(model, config))
        if cls is Solver and config is not None and config.solver == SolverType.REDUCED:
            from .reduced import ReducedSolver

            return super().__new__(ReducedSolver)
        return super().__new__(cls)

    def __init__(self, model: Model, config: SolverConfig | None = None):
        self.model = model
        self.config = configure(model, config)
        if model.maximal_unsupported:
            raise SceneError(f"{model.source}: the {self.config.solver.cli_name} solver (maximal coordinates)"
                             " cannot simulate: " + "; ".join(model.maximal_unsupported)
                             + "; use the reduced solver (SolverType.REDUCED, --solver reduced)")
        f = model.features
        c = self.config
        self.row_count = model.row_count
        self.broad_phase = resolve_broad_phase(model, c.broad_phase)
        self.kernel = make_step_kernel(f.joint_types, f.has_limit, f.has_drive, int(c.solver),
                                       f.contact_types, int(self.broad_phase), f.has_plane_pairs,
                                       f.has_bounded_pairs)
        has_contacts = len(f.contact_types) > 0
        C = (model.contact_capacity if c.contact_capacity is None else int(c.contact_capacity)) if has_contacts else 0
        Q = (model.pair_capacity if c.pair_capacity is None else int(c.pair_capacity)) if has_contacts else 0
        self.contact_capacity, self.pair_capacity = C, Q
        # The model's arrays with this solver's sweep order (the fields are shared, not copied).
        self.arrays = ModelArrays()
        for name in ModelArrays.vars:
            setattr(self.arrays, name, getattr(model.arrays, name))
        if c.solver == SolverType.COLORED_GS:
            self.arrays.sweep_order = wp.array(model.constraint_order_colored, dtype=int, device=model.device)
        self.scratch = allocate_scratch(model, C, Q, model.row_count, c.solver == SolverType.COLORED_GS,
                                        solver=c.solver)
        self.relaxation = 1.0 if self.config.relaxation is None else float(self.config.relaxation)
        self._setup_threads()
        self._setup_maximal_lanes()

    # -- SIMD world lanes (PGS, Jacobi on free bodies with contacts; warpphys/maximal_lanes.py) ----
    def _setup_maximal_lanes(self) -> None:
        from .kernels.lanes import LANES
        from .kernels.step_lanes import make_step_lane_kernel
        from .maximal_lanes import allocate_slot_lanes, maximal_lane_blockers, slot_write

        model, c = self.model, self.config
        self.lane_blockers = maximal_lane_blockers(model, c.solver, self.broad_phase)
        self.lanes = choose_lanes(model, c.lanes, self.lane_blockers, LANES, maximal_lane_min_worlds(model, c, LANES))
        self._lanes_on = False
        if self.lanes == 1:
            return
        f = model.features
        self.slot_lanes, self.slot_count, self.group_count = allocate_slot_lanes(
            model, self.contact_capacity, c.solver == SolverType.JACOBI, self.lanes)
        self.scratch.slots = slot_write(self.slot_lanes, self.lanes)
        self.scalar_kernel = self.kernel
        self.lane_kernel = make_step_lane_kernel(int(c.solver), f.contact_types, f.has_plane_pairs,
                                                 f.has_bounded_pairs)
        G = self.group_count
        threads = max(1, min(len(self._split), G))
        bounds = np.linspace(0, G, threads + 1).round().astype(int)
        self._group_split = [(int(a), int(b - a)) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
        # As the reduced solver: the scalar kernel steps while a background thread builds the
        # lane kernel; the switch (_entering_lanes) moves the last contacts' impulses into the
        # slots, where the lane kernel keeps them (both kernels read and write the same scalar
        # Scratch otherwise), and sets Scratch.rows_in_slots.
        self._init_lane_build()

    def _init_lane_build(self) -> None:
        """The background build of the lane kernel (both solvers): started after the first step
        (Warp builds one module at a time, and the first step needs the scalar kernel), switched
        to between two calls once loaded. Not a daemon thread: a run that ends first waits for
        the build at exit, so the kernel cache holds it for the next run (a killed build left a
        partial module folder and every short run started over: measured with `warpphys run
        chain5 --steps 200` four times on an empty cache)."""
        self._lanes_ready = threading.Event()
        self._lane_error = None
        self._lane_thread = threading.Thread(target=self._load_lanes, name="warpphys-lanes-compile", daemon=False)

    def _lane_modules(self) -> list:
        """The Warp modules a lane-group step launches (built by the background thread)."""
        return [self.lane_kernel.module]

    def _load_lanes(self) -> None:
        try:
            wp.force_load(device=self.model.device, modules=self._lane_modules())
        except Exception as e:  # reported by the next step / compile, which then stays scalar
            self._lane_error = e
        self._lanes_ready.set()

    def _entering_lanes(self) -> None:
        """What the switch to the lane kernel must carry over: the last step's contacts and their
        impulses into the slots (the lane kernel's warm start reads them there: step_lanes
        .slots_from_previous); from here on write_contact leaves the contact rows to the lane
        kernel (Scratch.rows_in_slots)."""
        from .kernels.step_lanes import slots_from_previous

        self.scratch.rows_in_slots.fill_(1)
        wp.launch(slots_from_previous, dim=self.group_count, inputs=[self.scratch, self.slot_lanes],
                  device=self.model.device)

    def _maybe_switch(self) -> None:
        """Between calls: switch to the lane kernel once it is loaded."""
        if self.lanes > 1 and not self._lanes_on and self._lanes_ready.is_set():
            if self._lane_error is not None:
                raise RuntimeError(f"{self.model.source}: building the lane kernel failed: {self._lane_error}")
            self._lanes_on = True
            self.kernel = self.lane_kernel
            self._entering_lanes()
            self._split, self._whole = self._group_split, [(0, self.group_count)]
            self._graphs.clear()

    def _start_lane_build(self) -> None:
        if self.lanes > 1 and self._lane_thread.ident is None:
            self._lane_thread.start()

    @property
    def lanes_active(self) -> bool:
        """True once steps run in lanes (the lane kernel is loaded; see ``compile``)."""
        return self._lanes_on

    def _setup_threads(self) -> None:
        W, dev = self.model.world_count, self.model.device
        threads = 1 if not dev.is_cpu else min(W, self.config.threads or os.cpu_count() or 1)
        bounds = np.linspace(0, W, threads + 1).round().astype(int)
        self._split = [(int(a), int(b - a)) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
        self._whole = [(0, W)]
        self._pool = concurrent.futures.ThreadPoolExecutor(len(self._split)) if len(self._split) > 1 else None
        self._graphs: dict = {}
        self._last_dt = None

    def _chunks_for(self, steps: int) -> list:
        """World ranges of one call: split over the CPU threads when the call is big enough
        (always when ``SolverConfig.threads`` is given)."""
        if self._pool is None:
            return self._whole
        if self.config.threads is None and self.model.world_count * steps < MIN_WORLD_STEPS_TO_SPLIT:
            return self._whole
        return self._split

    # -- stepping --------------------------------------------------------------------------
    def _launch(self, chunk, state_in: State, state_out: State, control: Control, dt: float, steps: int,
                stop: int = int(kstep.STAGE_ALL)):
        """One launch of the step kernel over ``chunk`` (offset, count) worlds; ``stop`` < STAGE_ALL
        truncates each step after that stage (the per-stage timing of warpphys bench)."""
        offset, count = chunk
        c = self.config
        if self._lanes_on:
            # ``chunk`` counts lane groups here (the thread split over groups).
            wp.launch(
                self.kernel, dim=count, device=self.model.device,
                inputs=[self.arrays, control.arrays(), self.scratch, self.slot_lanes, state_in.body_q,
                        state_in.body_qd, state_out.body_q, state_out.body_qd, float(dt), int(c.iterations),
                        int(c.relax_iterations), self.relaxation, float(c.warm_start),
                        soft_step(0.25 / dt if c.contact_hertz is None else c.contact_hertz,
                                  c.contact_damping_ratio, dt), float(c.contact_margin), int(steps), int(offset),
                        int(stop)])
            return
        wp.launch(
            self.kernel, dim=count, device=self.model.device,
            inputs=[self.arrays, control.arrays(), self.scratch, state_in.body_q, state_in.body_qd,
                    state_out.body_q, state_out.body_qd, float(dt), int(c.iterations),
                    int(c.relax_iterations), self.relaxation, float(c.warm_start),
                    soft_step(0.5 / dt if c.joint_hertz is None else c.joint_hertz,
                              c.joint_damping_ratio, dt),
                    soft_step(0.25 / dt if c.contact_hertz is None else c.contact_hertz,
                              c.contact_damping_ratio, dt), float(c.contact_margin),
                    int(self.model.sap_axis), int(steps), int(offset), int(stop)],
        )

    def _capture_modules(self) -> list:
        """The Warp modules ``_launch`` launches from (loaded before a graph capture)."""
        return [self.kernel.module]

    def _run(self, fn, count: int):
        if count == 1:
            fn(0)
        else:
            list(self._pool.map(fn, range(count)))

    def step(self, state_in: State, state_out: State, control: Control, dt: float, steps: int = 1) -> None:
        """Advance every world by ``steps`` steps of ``dt`` [s] with ``control`` held: reads
        ``state_in``, writes ``state_out`` (they may be the same State). No allocation and no
        host synchronization. ``steps > 1`` runs the steps inside one launch per thread: the
        same result as calling ``step`` that many times, without the per-call launch and the
        per-call join of the CPU threads (bench/RESULTS.md: about 1.4x on 2 cores)."""
        if not (dt > 0.0 and np.isfinite(dt)):
            raise ValueError(f"dt must be finite and > 0, got {dt}")
        if int(steps) < 1:
            raise ValueError(f"steps must be >= 1, got {steps}")
        self._last_dt = float(dt)
        self._maybe_switch()
        try:
            self._step_chunks(state_in, state_out, control, dt, steps)
        finally:
            self._start_lane_build()

    def _step_chunks(self, state_in: State, state_out: State, control: Control, dt: float, steps: int) -> None:
        chunks = self._chunks_for(int(steps))
        if not self.config.graph:
            self._run(lambda i: self._launch(chunks[i], state_in, state_out, control, dt, steps), len(chunks))
            return
        key = (id(state_in), id(state_out), id(control), float(dt), int(steps))
        graphs = self._graphs.get(key)
        if graphs is None:
            graphs = []
            for chunk in chunks:
                # Load what the launches use, then capture without Warp's force_module_load
                # (which builds every module defined so far, e.g. a lane kernel another
                # thread is building: measured 36 s instead of 6 s to chain5's first step).
                wp.force_load(device=self.model.device, modules=self._capture_modules())
                with wp.ScopedCapture(device=self.model.device, force_module_load=False) as cap:
                    self._launch(chunk, state_in, state_out, control, dt, steps)
                graphs.append(cap.graph)
            # Keep the captured arrays alive with the graph: the key holds ids only. A handful of
            # (state, control, dt, steps) combinations is the normal case; bound the cache.
            if len(self._graphs) >= MAX_GRAPHS:
                self._graphs.pop(next(iter(self._graphs)))
            self._graphs[key] = graphs = (graphs, state_in, state_out, control)
        self._run(lambda i: wp.capture_launch(graphs[0][i]), len(graphs[0]))

    def _rows_from_slots(self) -> None:
        """The maximal lane kernel keeps the contact rows and impulses in its slots: copy the last
        step's into Scratch.rows / lam for the readouts (contact_forces, contacts)."""
        if self._lanes_on and getattr(self, "slot_lanes", None) is not None:
            from .kernels.step_lanes import rows_from_slots

            wp.launch(rows_from_slots, dim=self.model.world_count, inputs=[self.scratch, self.slot_lanes],
                      device=self.model.device)

    def _contact_rows(self):
        """(count (W,), rows (W, 3 C), lam (W, 3 C)) of the contacts of the last step."""
        R, C = self.row_count, self.contact_capacity
        self._rows_from_slots()
        count = np.minimum(self.scratch.contact_count.numpy(), C)
        return count, self.scratch.rows.numpy()[:, R:R + 3 * C], self.scratch.lam.numpy()[:, R:R + 3 * C]

    def contact_forces(self) -> np.ndarray:
        """(W, B, 6) total contact force [N] then torque [N m] about the COM (world frame) on each
        body over the last step: J^T lambda / dt of every contact row (synchronizes)."""
        W, B = self.model.world_count, self.model.body_count
        out = np.zeros((W, B, 6))
        if self._last_dt is None or self.contact_capacity == 0:
            return out
        count, rows, lam = self._contact_rows()
        lam = lam.astype(np.float64) / self._last_dt
        for w in range(W):
            n = 3 * count[w]
            for side in ("a", "b"):
                body = rows[f"body_{side}"][w, :n]
                ok = body >= 0
                np.add.at(out[w, :, :3], body[ok], rows[f"j{side}_lin"][w, :n][ok] * lam[w, :n, None][ok])
                np.add.at(out[w, :, 3:], body[ok], rows[f"j{side}_ang"][w, :n][ok] * lam[w, :n, None][ok])
        return out

    def contacts(self, world: int = 0) -> dict:
        """Contacts of ``world`` at the last step (synchronizes), in buffer order: ``pair``
        (K, 2) shape indices, ``feature`` (K,) the routine's feature number, ``point`` (K, 3)
        [m], ``normal`` (K, 3) from the first shape to the second, ``depth`` (K,) [m] (> 0:
        penetration; < 0: a speculative contact still apart), ``force`` (K,) normal force [N] and
        ``friction`` (K, 3) friction force [N] on the second shape, world frame (the two tangent
        rows' impulses along their directions, over dt)."""
        s = self.scratch
        self._rows_from_slots()
        if self.contact_capacity == 0:
            count = 0
        else:
            count = int(min(s.contact_count.numpy()[world], self.contact_capacity))
        key = s.contact_key.numpy()[world, :count]
        R = self.row_count
        lam_all = s.lam.numpy()[world, R:R + 3 * count].astype(np.float64).reshape(count, 3)
        lam = lam_all[:, 0]
        tangents = s.rows.numpy()[world, R:R + 3 * count]["jb_lin"].astype(np.float64).reshape(count, 3, 3)[:, 1:]
        friction = np.einsum("kt,ktj->kj", lam_all[:, 1:], tangents)
        scale = 1.0 / self._last_dt if self._last_dt else 0.0
        return {
            "pair": self.model.shape_pairs[key // int(kc.KEY_SLOTS)].reshape(-1, 2),
            "feature": key % int(kc.KEY_SLOTS),
            "point": s.contact_point.numpy()[world, :count].astype(np.float64),
            "normal": s.contact_normal.numpy()[world, :count].astype(np.float64),
            "depth": -s.contact_sep.numpy()[world, :count].astype(np.float64),
            "force": lam * scale,
            "friction": friction * scale,
        }

    def broad_pairs(self, world: int = 0) -> np.ndarray:
        """(K, 2) shape pairs the broad phase of ``world`` passed to the narrow phase at the last
        step (synchronizes)."""
        if self.pair_capacity == 0:
            return np.zeros((0, 2), np.int32)
        n = int(min(self.scratch.broad_count.numpy()[world], self.pair_capacity))
        return self.model.shape_pairs[self.scratch.broad_pairs.numpy()[world, :n]].reshape(-1, 2)

    def compile(self, wait_for_lanes: bool = True) -> None:
        """Build and load the step kernel now (otherwise the first step does it). In lanes, the
        lane kernel builds in a background thread and steps run with the scalar kernel until it is
        loaded (bitwise the same results); ``wait_for_lanes`` waits for it, so every following
        step runs in lanes."""
        # force_load picks the block size a launch on this device uses (a plain Module.load
        # on the CPU builds a second, unused variant).
        kernel = self.scalar_kernel if self.lanes > 1 else self.kernel
        wp.force_load(device=self.model.device, modules=[kernel.module])
        if self.lanes > 1 and wait_for_lanes:
            self._start_lane_build()
            self._lanes_ready.wait()
            self._maybe_switch()

    def reset(self, worlds=None) -> None:
        """Forget warm-start impulses and error flags of ``worlds`` (all if None), e.g. after the
        user wrote a new State into them."""
        s = self.scratch
        for arr, value in ((s.lam, 0), (s.block_lam_lin, 0), (s.block_lam_ang, 0), (s.world_flags, 0),
                           (s.prev_count, 0), (s.prev_lam, 0), (s.pair_prev, -1), (s.contact_demand, 0),
                           (s.pair_demand, 0)):
            if worlds is None:
                arr.fill_(value)
            else:
                a = arr.numpy()
                a[worlds] = value
                arr.assign(a)

    def nonfinite_worlds(self) -> np.ndarray:
        """Indices (int64, ascending) of the worlds flagged non-finite or diverging since the last
        ``reset``: every step reduces the world's state to one sum (maximal solvers: |x|^2 + |v|^2 +
        |w|^2 + the quaternion of each body, kernels/integrate.py; reduced: |qpos|^2 + |qvel|^2,
        kernels/joint_space.py) and flags the world when it is NaN, inf or above 1e30.
        Does not raise, so a caller can keep stepping the other worlds, which never read a
        flagged world's memory (synchronizes)."""
        return np.nonzero(self.scratch.world_flags.numpy() & int(kc.FLAG_NONFINITE))[0]

    def check(self) -> None:
        """Raise SimulationError naming the worlds whose state became non-finite, or whose
        contacts or broad-phase pairs overflowed their buffers since the last reset
        (synchronizes)."""
        flags = self.scratch.world_flags.numpy()
        # Non-finite first: a NaN pose also makes garbage contacts, and the overflow it may cause
        # is the symptom, not the cause.
        bad = np.nonzero(flags & int(kc.FLAG_NONFINITE))[0]
        if bad.size:
            shown = ", ".join(map(str, bad[:10])) + (" ..." if bad.size > 10 else "")
            raise SimulationError(
                f"non-finite or diverging body state (NaN, inf, or |x|^2 > 1e30) in {bad.size} world(s):"
                f" {shown}; reduce dt, raise"
                " iterations, or check masses, inertias and forces")
        for flag, demand, capacity, what, option in (
                (kc.FLAG_CONTACT_OVERFLOW, self.scratch.contact_demand, self.contact_capacity, "contacts",
                 "contact_capacity"),
                (kc.FLAG_PAIR_OVERFLOW, self.scratch.pair_demand, self.pair_capacity, "broad-phase pairs",
                 "pair_capacity")):
            over = np.nonzero(flags & int(flag))[0]
            if over.size:
                need = demand.numpy()
                shown = ", ".join(f"{w} ({need[w]})" for w in over[:10]) + (" ..." if over.size > 10 else "")
                raise SimulationError(
                    f"{what} overflowed the buffer of {capacity} per world in {over.size} world(s), the"
                    f" extra ones were dropped: world (most wanted in a step): {shown}; raise"
                    f" SolverConfig.{option} to at least {int(need[over].max())}")
