"""Memory plan: the bytes a run needs, known before anything is allocated.

Every per-world array the engine allocates has a size fixed by the scene's dimensions (bodies
B, joints J, shapes S, candidate pairs P, rows R, contact capacity C, broad-phase capacity Q,
and the joint-space tree's nq, nv, nu, NT and rows). This module computes those sizes from the
dimensions alone, so that

* ``Builder.finalize`` refuses a world count that cannot fit, in one line, before it allocates
  (``MemoryPlanError``), and the solvers do the same before their scratch;
* ``warpphys inspect`` prints the bytes a world needs and ``warpphys run --json`` reports
  ``bytes_per_world``, ``memory_estimate_bytes`` and ``memory_available_bytes``.

A plan is a list of entries (array name, part, bytes per world); the parts are:

    model         per-world model parameters (masses, inertias, joint and tree parameters)
    state         body_q, body_qd (and joint_q, joint_qd for a tree)
    control       body_f, joint_f, drive targets, ctrl, dof_f
    scratch       the step's work arrays sized by bodies, joints, shapes and joint rows
    contacts      the buffers sized by the contact and pair capacities (contact rows included)
    tree_scratch  the reduced solver's joint-space work arrays (warpphys/reduced.py)
    lanes         the reduced solver's lane-group copies in SIMD lanes (reduced_lane_entries)
    recording     the trajectory ``warpphys run --out`` keeps in memory until it writes the npz

Arrays shared by all worlds (topology, shapes, hull vertices) are ``shared_bytes``. The plan
counts arrays, not the process: Python, Warp and the kernel compiler take a few hundred MB
beside it (measured with ``python -m warpphys.memory``, bench/RESULTS.md).

Where an allocation changes (a new scratch array, a new shape), the table here changes with it:
tests/test_memory.py compares every entry with the arrays a solver really holds.
"""

from __future__ import annotations

import ctypes
import os
from dataclasses import dataclass

from .errors import WarpphysError

PARTS = ("model", "state", "control", "scratch", "contacts", "tree_scratch", "lanes", "recording")

# Element sizes [bytes] of the device types (float32 and int32 everywhere).
F = 4
I = 4
VEC2, VEC3, MAT33, TRANSFORM, SPATIAL = 8, 12, 36, 28, 24
VEC5 = 20


def _struct_size(struct) -> int:
    """Bytes of one element of a Warp struct array (its C layout)."""
    return int(ctypes.sizeof(struct.ctype))


def row_bytes() -> int:
    from .kernels.rows import Row

    return _struct_size(Row)


def block_bytes() -> int:
    from .kernels.blocks import Block

    return _struct_size(Block)


class MemoryPlanError(WarpphysError, MemoryError):
    """A world count whose arrays cannot fit in the memory available (raised before allocating)."""


@dataclass(frozen=True)
class TreeDims:
    """Dimensions of a joint-space tree (warpphys.tree.Tree) that size its arrays.

    ``rows`` are the joint-space rows before the contact rows (joint limits, dof friction loss,
    tendon limits and friction loss); ``damped``: the tree keeps the damped mass matrix M + D."""

    nq: int
    nv: int
    nu: int
    njnt: int
    nt: int
    rows: int
    damped: bool
    ne: int = 0  # equality constraints (their per-world active flags)
    na: int = 0  # actuator activation states (State.act)
    spatial: int = 0  # spatial tendons among the nt (the others are fixed; only fixed ones run in lanes)

    @classmethod
    def of_tree(cls, tree) -> TreeDims:
        return cls(nq=int(tree.nq), nv=int(tree.nv), nu=int(tree.nu), njnt=len(tree.joint_names),
                   nt=int(tree.nt), rows=int(tree.row_count), damped=bool(tree.has_implicit_damping),
                   ne=int(getattr(tree, "eq_count", 0)), na=int(getattr(tree, "na", 0)),
                   spatial=int(getattr(tree, "spatial_tendons", 0)))

    @classmethod
    def of_mjmodel(cls, m) -> TreeDims:
        """An upper bound from a compiled ``mujoco.MjModel`` before the tree is built: every limited
        joint, dof with friction loss, limited or frictional tendon and equality makes its rows
        (connect 3, weld 6, joint and tendon 1; the disable flags can only remove rows), and the
        damped matrix is kept where any damping exists."""
        import numpy as np

        eq_rows = sum({0: 3, 1: 6, 2: 1, 3: 1}.get(int(t), 6) for t in m.eq_type)
        rows = int(np.count_nonzero(m.jnt_limited) + np.count_nonzero(m.dof_frictionloss > 0)
                   + np.count_nonzero(m.tendon_limited) + np.count_nonzero(m.tendon_frictionloss > 0) + eq_rows)
        damped = bool(np.any(m.dof_damping > 0) or np.any(m.tendon_damping > 0)
                      or (m.nu and np.any(m.actuator_biasprm[:, 2] != 0)))
        # A fixed tendon's wraps are all joints (mjWRAP_JOINT = 1); any other wrap makes it spatial.
        spatial = sum(bool(np.any(m.wrap_type[m.tendon_adr[i]:m.tendon_adr[i] + m.tendon_num[i]] != 1))
                      for i in range(m.ntendon))
        return cls(nq=int(m.nq), nv=int(m.nv), nu=int(m.nu), njnt=int(m.njnt), nt=int(m.ntendon), rows=rows,
                   damped=damped, ne=int(m.neq), na=int(m.na), spatial=int(spatial))


@dataclass(frozen=True)
class MemoryPlan:
    """Bytes of the arrays of ``world_count`` worlds: ``entries`` (name, part, bytes per world)
    and ``shared_bytes`` (arrays without a world dimension)."""

    world_count: int
    entries: tuple
    shared_bytes: int = 0

    @property
    def bytes_per_world(self) -> int:
        return round(sum(b for _, _, b in self.entries))

    @property
    def total_bytes(self) -> int:
        return int(self.world_count * self.bytes_per_world + self.shared_bytes)

    def by_part(self) -> dict:
        """Bytes per world of each part (PARTS order; parts without arrays left out)."""
        out = {p: 0 for p in PARTS}
        for _, part, b in self.entries:
            out[part] += b
        return {p: _num(b) for p, b in out.items() if b}

    def by_array(self, part: str | None = None) -> dict:
        """Bytes per world of each array (an array split over two parts, e.g. ``rows``, summed)."""
        out: dict = {}
        for name, p, b in self.entries:
            if part is None or p == part:
                out[name] = out.get(name, 0) + b
        return {k: _num(v) for k, v in out.items()}

    def largest(self, n: int = 3) -> list:
        """The ``n`` arrays that take the most bytes per world, as (name, bytes)."""
        return sorted(self.by_array().items(), key=lambda kv: -kv[1])[:n]

    def with_worlds(self, world_count: int) -> MemoryPlan:
        return MemoryPlan(int(world_count), self.entries, self.shared_bytes)

    def describe(self) -> str:
        """``103.8 KB per world: model 1.5 KB, ..., contacts 98.2 KB; largest rows 85.7 KB, lam 2.4 KB``."""
        parts = ", ".join(f"{p} {fmt_bytes(b)}" for p, b in self.by_part().items())
        big = ", ".join(f"{n} {fmt_bytes(b)}" for n, b in self.largest(2))
        return f"{fmt_bytes(self.bytes_per_world)} per world: {parts}; largest {big}"

    def worlds_fitting(self, available: int) -> int:
        per = self.bytes_per_world
        return max(0, int((available - self.shared_bytes) // per)) if per else 0


def _num(b):
    """Bytes as an int where whole (lane entries can be a fraction of a byte per world)."""
    return int(b) if float(b).is_integer() else float(b)


def fmt_bytes(n: float) -> str:
    """Bytes with a decimal unit: 812 B, 101.7 KB, 1.63 GB."""
    n = float(n)
    for unit in ("B", "KB", "MB", "GB", "TB", "PB"):
        if abs(n) < 1000.0 or unit == "PB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000.0
    return f"{n:.1f} PB"


# -- the tables --------------------------------------------------------------------------------
def model_entries(B: int, J: int, tree: TreeDims | None = None, P: int = 0, S: int = 0) -> list:
    """Per-world arrays of ``Builder.finalize`` (ModelArrays, Model.body_mass; ``P`` candidate
    shape pairs, each with a per-world Coulomb coefficient; ``S`` shapes, each with a per-world
    reach about its body's COM) and of ``tree.build_tree`` (TreeArrays)."""
    e = [("body_inv_mass", "model", B * F), ("body_inertia", "model", B * MAT33),
         ("body_inv_inertia", "model", B * MAT33), ("body_com", "model", B * VEC3),
         ("gravity", "model", VEC3), ("body_mass", "model", B * F), ("pair_mu", "model", P * F),
         ("shape_reach", "model", S * F)]
    e += [(f"joint_{n}", "model", J * F) for n in ("stiffness", "spring_ref", "damping", "armature",
                                                    "target_ke", "target_kd")]
    if tree is not None:
        e += [("tree.jnt_stiffness", "model", tree.njnt * F)]
        e += [(f"tree.dof_{n}", "model", tree.nv * F) for n in ("armature", "damping", "frictionloss")]
        e += [(f"tree.ten_{n}", "model", tree.nt * F) for n in ("stiffness", "damping", "armature", "frictionloss")]
        e += [("tree.act_gain", "model", tree.nu * F), ("tree.act_bias", "model", tree.nu * VEC3)]
        e += [("tree.eq_active", "model", tree.ne * I)]
    return e


def state_entries(B: int, tree: TreeDims | None = None) -> list:
    """One ``Model.state()``."""
    e = [("body_q", "state", B * TRANSFORM), ("body_qd", "state", B * SPATIAL)]
    if tree is not None:
        e += [("joint_q", "state", tree.nq * F), ("joint_qd", "state", tree.nv * F)]
        e += [("act", "state", tree.na * F)]
    return e


def control_entries(B: int, J: int, tree: TreeDims | None = None) -> list:
    """One ``Model.control()``."""
    nu, nv = (tree.nu, tree.nv) if tree is not None else (0, 0)
    return [("body_f", "control", B * SPATIAL), ("joint_f", "control", J * F),
            ("joint_target_q", "control", J * F), ("joint_target_qd", "control", J * F),
            ("ctrl", "control", nu * F), ("dof_f", "control", nv * F)]


# Whether ReducedSolver.__init__ passes ``solver=SolverType.REDUCED`` to allocate_scratch (then
# the joint blocks and the Jacobi accumulators, which the reduced step never reads, are empty:
# 30% of a chain5 world). It does (tests/test_memory.py compares the plan with the arrays the
# solver holds).
REDUCED_SCRATCH_SLIM = True


def scratch_layout(solver) -> tuple:
    """(jacobi, joint_blocks) of ``allocate_scratch(..., solver=solver)``: whether the Jacobi
    accumulators dv / dw (read only by the Jacobi sweep, kernels/solve.py) and the joint
    equality blocks with their impulses (maximal solvers only; the reduced step has no joint
    rows, joints are its coordinates) are allocated. None: both (every kernel's layout)."""
    from .types import SolverType

    if solver is None:
        return True, True
    return solver == SolverType.JACOBI, solver != SolverType.REDUCED


def scratch_entries(B: int, J: int, S: int, P: int, n_sap: int, R: int, C: int, Q: int, colored: bool,
                    solver=None) -> list:
    """Per-world arrays of ``solver.allocate_scratch`` (kernels.arrays.Scratch): ``R`` joint rows
    before the contact rows, ``C`` contacts, ``Q`` broad-phase pairs, ``n_sap`` shapes in the
    sweep and prune list; ``colored``: colored GS's contact order; ``solver``: the layout
    (``scratch_layout``)."""
    has_contacts = C > 0
    Sc, Pc = (S, P) if has_contacts else (0, 0)
    row, blk = row_bytes(), block_bytes()
    jacobi, joint_blocks = scratch_layout(solver)
    Jb = J if joint_blocks else 0
    e = [("blocks", "scratch", Jb * blk), ("block_lam_lin", "scratch", Jb * VEC3),
         ("block_lam_ang", "scratch", Jb * VEC3),
         ("rows", "scratch", R * row), ("rows", "contacts", 3 * C * row),
         ("lam", "scratch", R * F), ("lam", "contacts", 3 * C * F)]
    e += [(n, "scratch", B * VEC3) for n in ("v", "w", "com")]
    e += [(n, "scratch", (B if jacobi else 0) * VEC3) for n in ("dv", "dw")]
    e += [("inv_inertia", "scratch", B * MAT33), ("world_flags", "scratch", I), ("body_load", "scratch", B * I),
          ("aabb_lo", "scratch", Sc * VEC3), ("aabb_hi", "scratch", Sc * VEC3), ("shape_margin", "scratch", Sc * F),
          ("sap_order", "scratch", n_sap * I),
          ("broad_pairs", "contacts", Q * I), ("broad_count", "scratch", I),
          ("contact_key", "contacts", C * I), ("contact_point", "contacts", C * VEC3),
          ("contact_normal", "contacts", C * VEC3), ("contact_sep", "contacts", C * F),
          ("contact_order", "contacts", (C if colored else 0) * I),
          ("contact_color", "contacts", (C if colored else 0) * I), ("contact_count", "scratch", I),
          ("prev_key", "contacts", C * I), ("prev_lam", "contacts", 3 * C * F), ("prev_count", "scratch", I),
          ("pair_prev", "contacts", Pc * I), ("contact_demand", "scratch", I), ("pair_demand", "scratch", I),
          ("body_color", "scratch", (B if colored else 0) * I)]
    return e


def tree_scratch_entries(B: int, tree: TreeDims, C: int) -> list:
    """Per-world arrays of the reduced solver's TreeScratch (``ReducedSolver.__init__``):
    NR = tree rows + 3 C joint-space rows, each with a Jacobian row and an M^-1 J^T row, and
    each contact's pyramid (joint_space.CONE_FIELDS floats)."""
    from .kernels.joint_space import CONE_FIELDS

    nv, nr = tree.nv, tree.rows + 3 * C
    e = [(f"tree_scratch.{n}", "tree_scratch", B * VEC3)
         for n in ("origin", "cvel_ang", "cvel_lin", "cacc_ang", "cacc_lin", "frc_ang", "frc_lin", "crb_h")]
    e += [(f"tree_scratch.{n}", "tree_scratch", nv * VEC3)
          for n in ("cdof_ang", "cdof_lin", "cdofdot_ang", "cdofdot_lin")]
    e += [("tree_scratch.crb_m", "tree_scratch", B * F), ("tree_scratch.crb_i", "tree_scratch", B * MAT33),
          ("tree_scratch.mass", "tree_scratch", nv * nv * F),
          ("tree_scratch.mass_hat", "tree_scratch", (nv * nv if tree.damped else 0) * F)]
    e += [(f"tree_scratch.{n}", "tree_scratch", nv * F) for n in ("damp", "rhs", "qfrc", "u", "stiff")]
    e += [("tree_scratch.jac", "tree_scratch", nr * nv * F),
          ("tree_scratch.minv_jt", "tree_scratch", (nr + 1) * nv * F),
          # each contact's friction pyramid: its 3x3 J M^-1 J^T block, regularizer, mu, targets
          ("tree_scratch.cone", "tree_scratch", C * CONE_FIELDS * F),
          ("tree_scratch.ten_length", "tree_scratch", tree.nt * F),
          ("tree_scratch.ten_velocity", "tree_scratch", tree.nt * F),
          ("tree_scratch.ten_jacobian", "tree_scratch", tree.nt * nv * F)]
    return e


def recording_entries(frames: int, B: int, nq: int = 0, na: int = 0) -> list:
    """``warpphys run --out``: ``frames`` (T) float32 body poses (B, 7), joint_q (nq) and actuator
    activations (na) per world, held until the npz is written."""
    return [("recording.body_q", "recording", frames * B * 7 * F),
            ("recording.joint_q", "recording", frames * nq * F),
            ("recording.act", "recording", frames * na * F)]


def recorded_frames(steps: int, record_every: int) -> int:
    """T of ``warpphys run --out``: the initial state and every ``record_every``-th step."""
    return 1 + int(steps) // int(record_every)


# -- plans of models and solvers --------------------------------------------------------------
def _is_reduced(solver) -> bool:
    from .types import SolverType

    return solver == SolverType.REDUCED


def plan(world_count: int, B: int, J: int, S: int, P: int, n_sap: int, R: int, C: int, Q: int, solver,
         tree: TreeDims | None = None, frames: int = 0, shared_bytes: int = 0,
         parts=("model", "state", "control", "scratch")) -> MemoryPlan:
    """The plan of a run from dimensions alone: ``solver`` a SolverType (its scratch: ``R`` is the
    maximal joint rows, the tree's rows for REDUCED), ``tree`` the joint-space tree's dimensions
    (MJCF models), ``frames`` recorded frames (``--out``). ``parts``: which of model, state,
    control and scratch (solver scratch, contact buffers and the reduced solver's tree scratch) to
    count."""
    from .types import SolverType

    reduced = _is_reduced(solver)
    e: list = []
    if "model" in parts:
        e += model_entries(B, J, tree, P, S)
    if "state" in parts:
        e += state_entries(B, tree)
    if "control" in parts:
        e += control_entries(B, J, tree)
    if "scratch" in parts:
        rows = tree.rows if (reduced and tree is not None) else R
        layout = (solver if REDUCED_SCRATCH_SLIM else None) if reduced else solver
        e += scratch_entries(B, J, S, P, n_sap, rows, C, Q, solver == SolverType.COLORED_GS, layout)
        if reduced and tree is not None:
            e += tree_scratch_entries(B, tree, C)
    if frames:
        e += recording_entries(frames, B, tree.nq if (tree is not None and reduced) else 0,
                               tree.na if (tree is not None and reduced) else 0)
    return MemoryPlan(int(world_count), tuple(e), int(shared_bytes))


def per_world_names(entries) -> set:
    """Attribute names (ModelArrays / TreeArrays fields) of the per-world arrays in ``entries``."""
    return {n.removeprefix("tree.") for n, _, _ in entries}


def shared_bytes_of(model) -> int:
    """Bytes of ``model``'s arrays shared by all worlds (ModelArrays and TreeArrays fields that the
    per-world tables do not list: topology, shapes, pairs, hull vertices)."""
    import warp as wp

    tree = TreeDims.of_tree(model.tree) if model.tree is not None else None
    per_world = per_world_names(model_entries(model.body_count, model.joint_count, tree))
    total = 0
    bundles = [model.arrays] + ([model.tree.arrays] if model.tree is not None else [])
    for bundle in bundles:
        for name in bundle._cls.vars:
            a = getattr(bundle, name)
            if isinstance(a, wp.array) and name not in per_world:
                total += int(a.capacity)
    return total


# Solver layouts planned elsewhere (e.g. lane-group copies of per-world arrays): callables
# ``fn(model, solver_type, C, Q, config) -> [(name, part, bytes per world), ...]`` whose entries
# join every plan of a built model (model_plan, solver_plan: the solvers' check and the CLI's).
# ``config`` is the SolverConfig when one is known, else None (the solver's defaults).
SOLVER_ENTRY_HOOKS: list = []


def register_solver_entries(fn):
    """Add ``fn`` to SOLVER_ENTRY_HOOKS (usable as a decorator); returns ``fn``."""
    SOLVER_ENTRY_HOOKS.append(fn)
    return fn


def lane_width(model=None, tree: TreeDims | None = None, contacts: bool = False, device=None,
               requested=None, world_count: int | None = None) -> int:
    """Worlds per lane group the reduced solver will use: ``requested`` (SolverConfig.lanes) or, for
    None, the CPU's width (kernels.lanes.LANES) where nothing blocks lanes (ReducedSolver's
    lane_blockers for a built model; without one, from the dimensions: CPU, no contacts or
    spatial tendons); 1 for an engine without lanes."""
    try:
        from .kernels.lanes import LANES
        from .reduced import lane_blockers
    except ImportError:
        return 1
    if requested is not None:
        return int(requested)
    if model is not None:
        return LANES if not lane_blockers(model, model.tree) and model.world_count >= LANES // 2 else 1
    import warp as wp

    ok = wp.get_device(device).is_cpu and not contacts and tree is not None and tree.spatial == 0
    ok = ok and (world_count is None or world_count >= LANES // 2)
    return LANES if ok else 1


def lane_entries(B: int, tree: TreeDims, C: int, L: int, S: int = 0, P: int = 0) -> list:
    """The lane-group copies of the reduced solver in SIMD lanes (``ReducedSolver._setup_lanes``,
    kernels/reduced_lanes.py): the per-world tree parameters, bodies, control, state, the row
    scratch and the whole tree scratch again, packed in groups of L worlds (G = ceil(W / L)).
    Bytes per world are a lane element's size over L; the last group's padding (at most L - 1
    worlds' worth) is left out. Empty for L = 1 (one world per thread). With contacts (C > 0:
    the plane pairs' contact slots, as many as the default contact capacity for the plane-only
    models lanes run) the slot rows and the per-slot points, separations and masks, the shapes'
    margins (S shapes) and the step-start COMs."""
    if L <= 1:
        return []
    import warp as wp

    from .kernels import reduced_lanes as kl

    def per_lane(dtype) -> float:
        size = _struct_size(dtype) if hasattr(dtype, "ctype") else wp.types.type_size_in_bytes(dtype)
        return size / L

    NV, NQ, NU, R = tree.nv, tree.nq, tree.nu, tree.rows
    inner = {"jnt_stiffness": tree.njnt, "dof_armature": NV, "dof_damping": NV, "dof_frictionloss": NV,
             "act_gain": NU, "act_bias": NU, "ten_stiffness": tree.nt, "ten_damping": tree.nt,
             "ten_armature": tree.nt, "ten_frictionloss": tree.nt, "eq_active": tree.ne}
    tl = kl.TreeArraysLanes.cls.__annotations__
    e = [(f"lanes.tree.{key}", "lanes", inner[key] * per_lane(tl[key].dtype)) for key in kl.TREE_PER_WORLD]
    e += [("lanes.bodies.body_inv_mass", "lanes", B * per_lane(kl.lane)),
          ("lanes.bodies.body_inertia", "lanes", B * per_lane(kl.lane33)),
          ("lanes.bodies.body_com", "lanes", B * per_lane(kl.lane3)),
          ("lanes.bodies.gravity", "lanes", per_lane(kl.lane3)),
          ("lanes.bodies.pair_mu", "lanes", P * per_lane(kl.lane)),
          ("lanes.bodies.shape_reach", "lanes", S * per_lane(kl.lane)),
          ("lanes.control.ctrl", "lanes", NU * per_lane(kl.lane)),
          ("lanes.control.dof_f", "lanes", NV * per_lane(kl.lane)),
          ("lanes.control.body_f", "lanes", B * per_lane(kl.lane6)),
          ("lanes.state.q", "lanes", NQ * per_lane(kl.lane)),
          ("lanes.state.qd", "lanes", NV * per_lane(kl.lane)),
          ("lanes.state.act", "lanes", tree.na * per_lane(kl.lane)),
          ("lanes.state.body_q", "lanes", B * per_lane(kl.lanex)),
          ("lanes.state.body_qd", "lanes", B * per_lane(kl.lane6)),
          ("lanes.scratch.rows", "lanes", (R + 3 * C) * per_lane(kl.RowLanes)),
          ("lanes.scratch.lam", "lanes", (R + 3 * C) * per_lane(kl.lane)),
          ("lanes.scratch.com", "lanes", B * per_lane(kl.lane3)),
          ("lanes.scratch.contact_count", "lanes", I / L)]
    if C > 0:
        e += [("lanes.scratch.contact_key", "lanes", C * I / L),
              ("lanes.scratch.slot_live", "lanes", C * I / L),
              ("lanes.scratch.slot_feat", "lanes", C * per_lane(kl.lane)),
              ("lanes.scratch.shape_margin", "lanes", S * per_lane(kl.lane)),
              ("lanes.scratch.slot_point", "lanes", C * per_lane(kl.lane3)),
              ("lanes.scratch.slot_sep", "lanes", C * per_lane(kl.lane)),
              ("lanes.scratch.slot_on", "lanes", C * per_lane(kl.lane)),
              ("lanes.scratch.slot_normal", "lanes", C * per_lane(kl.lane3)),
              ("lanes.scratch.com0", "lanes", B * per_lane(kl.lane3))]
    # The tree scratch in lanes: each array's per-world shape, a lane element per scalar one.
    from .kernels.arrays import TreeScratch

    scalar = {n.removeprefix("tree_scratch."): b for n, _, b in tree_scratch_entries(B, tree, C)}
    elem = {wp.float32: F, wp.vec3: VEC3, wp.mat33: MAT33}
    for key, ty in kl.TreeScratchLanes.cls.__annotations__.items():
        count = scalar[key] // elem[TreeScratch.cls.__annotations__[key].dtype]
        e.append((f"lanes.tree_scratch.{key}", "lanes", count * per_lane(ty.dtype)))
    return e


@register_solver_entries
def reduced_lane_entries(model, solver, C, Q, config) -> list:
    """SOLVER_ENTRY_HOOKS entry: ``lane_entries`` of a built model's reduced solver."""
    from .types import SolverType

    if solver != SolverType.REDUCED or model.tree is None:
        return []
    from .reduced import contact_slots

    L = lane_width(model, requested=getattr(config, "lanes", None) if config is not None else None)
    # The lane kernel's contact slots: one per feature of each candidate pair (not the buffer's C).
    J = len(contact_slots(model)[0]) if C > 0 else 0
    return lane_entries(model.body_count, TreeDims.of_tree(model.tree), J, L, int(model.arrays.shape_type.shape[0]),
                        int(model.arrays.pair_mu.shape[1]))


def model_plan(model, solver=None, contact_capacity: int | None = None, pair_capacity: int | None = None,
               frames: int = 0, parts=("model", "state", "control", "scratch"), config=None) -> MemoryPlan:
    """The plan of ``model`` (finalized) stepped by ``solver`` (a SolverType; None: the default
    solver, ``warpphys.solver.default_solver``) at the given capacities (None: the model's);
    ``config``: the SolverConfig, for the SOLVER_ENTRY_HOOKS."""
    from .solver import default_solver

    if solver is None:
        solver = default_solver(model)
    tree = TreeDims.of_tree(model.tree) if model.tree is not None else None
    has_contacts = len(model.features.contact_types) > 0
    C = (model.contact_capacity if contact_capacity is None else int(contact_capacity)) if has_contacts else 0
    Q = (model.pair_capacity if pair_capacity is None else int(pair_capacity)) if has_contacts else 0
    shared = shared_bytes_of(model)
    p = plan(model.world_count, model.body_count, model.joint_count, len(model.shapes),
             len(model.shape_pairs), int(model.arrays.sap_shapes.shape[0]), model.row_count, C, Q, solver,
             tree, frames, shared, parts)
    if "scratch" in parts and SOLVER_ENTRY_HOOKS:
        extra = tuple(e for fn in SOLVER_ENTRY_HOOKS for e in fn(model, solver, C, Q, config))
        p = MemoryPlan(p.world_count, p.entries + extra, p.shared_bytes)
    return p


def check_builder(builder, W: int, device, B: int, J: int, S: int, P: int, n_sap: int, R: int, C: int,
                  Q: int) -> None:
    """``Builder.finalize``'s check before it allocates: the model's arrays, one State and Control
    and the default solver's scratch (REDUCED where the loader gave the tree's dimensions and
    the scene is articulated, as ``solver.default_solver`` decides; PGS otherwise) at the
    default capacities must fit. Shared arrays: the (S * S,) pair lookup and the pair tables."""
    from .types import JointType, SolverType

    tree = builder.tree_dims
    articulated = bool(builder.maximal_unsupported) or any(
        j.type in (JointType.BALL, JointType.SLIDE, JointType.HINGE) for j in builder.joints)
    solver = SolverType.REDUCED if (tree is not None and articulated) else SolverType.PGS
    shared = S * S * I + P * (4 * I + VEC2 + VEC5 + F) + S * 160
    p = plan(W, B, J, S, P, n_sap, R, C, Q, solver, tree, shared_bytes=shared)
    if solver == SolverType.REDUCED:
        lanes = lane_entries(B, tree, C, lane_width(tree=tree, contacts=C > 0, device=device, world_count=W), S, P)
        p = MemoryPlan(p.world_count, p.entries + tuple(lanes), p.shared_bytes)
    check_fits(p, device, f"{builder.source}")


def solver_plan(model, config) -> MemoryPlan:
    """What a solver of ``model`` with the validated ``config`` allocates (scratch, contact buffers,
    tree scratch), before it allocates it."""
    return model_plan(model, config.solver, config.contact_capacity, config.pair_capacity, parts=("scratch",),
                      config=config)


def check_solver(model, config) -> None:
    """The solvers' check before they allocate (``Solver.__new__``, so the reduced solver too):
    the scratch, contact buffers and tree scratch of ``config`` (validated) must fit in what is
    available now (the model's arrays are already resident)."""
    p = solver_plan(model, config)
    check_fits(MemoryPlan(p.world_count, p.entries, 0), model.device,
               f"{model.source}: the {config.solver.cli_name} solver's scratch")


def held_arrays(obj, exclude=None) -> dict:
    """{name: bytes} of every Warp array ``obj`` holds: its attributes, the fields of the Warp
    structs among them, lists, tuples and dicts of arrays; an array reached twice counts once,
    and arrays that ``exclude`` (e.g. the model) holds are left out. The measured side of the plan
    (tests/test_memory.py): a solver's held bytes at two world counts differ by its per-world
    bytes."""
    import warp as wp

    out: dict = {}
    seen: set = set()

    def key(a):
        return (a.ptr, a.capacity) if a.ptr else ("id", id(a))

    def visit(name, v, depth, sink):
        if isinstance(v, wp.array):
            if v.ptr and v.deleter is None:
                return  # a view of memory an owner holds (Scratch.slots: maximal_lanes.slot_write)
            k = key(v)
            if k not in seen:
                seen.add(k)
                if sink is not None:
                    sink[name] = sink.get(name, 0) + int(v.capacity)
        elif depth < 3 and hasattr(v, "_cls") and hasattr(v._cls, "vars"):  # a Warp struct instance
            for f in v._cls.vars:
                visit(f"{name}.{f}", getattr(v, f), depth + 1, sink)
        elif depth < 3 and isinstance(v, (list, tuple)):
            for i, x in enumerate(v):
                visit(f"{name}[{i}]", x, depth + 1, sink)
        elif depth < 3 and isinstance(v, dict):
            for k, x in v.items():
                visit(f"{name}[{k!r}]", x, depth + 1, sink)

    if exclude is not None:
        others = [exclude] + [v for v in vars(exclude).values() if hasattr(v, "__dict__") and not isinstance(
            v, wp.array) and not hasattr(v, "_cls")]
        for o in others:  # the model and the objects it holds (its Tree)
            for k, v in vars(o).items():
                visit(k, v, 0, None)
    for k, v in vars(obj).items():
        if v is exclude:
            continue
        visit(k, v, 0, out)
    return out


# -- what is available ------------------------------------------------------------------------
def _meminfo_available() -> int | None:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def _cgroup_available() -> int | None:
    """Limit minus usage of this process's memory cgroup (v2, then v1), None without a limit."""
    for limit_path, usage_path in (("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
                                   ("/sys/fs/cgroup/memory/memory.limit_in_bytes",
                                    "/sys/fs/cgroup/memory/memory.usage_in_bytes")):
        try:
            with open(limit_path) as f:
                text = f.read().strip()
            if text == "max":
                return None
            limit = int(text)
            if limit >= 1 << 60:  # v1's "no limit"
                return None
            with open(usage_path) as f:
                usage = int(f.read().strip())
            return max(0, limit - usage)
        except (OSError, ValueError):
            continue
    return None


def available_bytes(device=None) -> tuple:
    """(bytes, what) of the memory a new allocation on ``device`` can take: for the CPU the system
    RAM available (/proc/meminfo MemAvailable, else os.sysconf's available pages), lowered to the
    memory cgroup's remaining limit when one is set; for CUDA the device's free memory (Warp).
    ``bytes`` is None where nothing can be read (then nothing is refused)."""
    import warp as wp

    dev = wp.get_device(device)
    if dev.is_cuda:
        return int(dev.free_memory), f"free memory on {dev.alias}"
    avail, what = _meminfo_available(), "system RAM available (/proc/meminfo MemAvailable)"
    if avail is None:
        try:
            avail = int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
            what = "system RAM available (os.sysconf SC_AVPHYS_PAGES)"
        except (ValueError, OSError, AttributeError):
            avail = None
    cg = _cgroup_available()
    if cg is not None and (avail is None or cg < avail):
        avail, what = cg, "memory left under this process's cgroup limit"
    return avail, what


def check_fits(p: MemoryPlan, device, what: str) -> None:
    """Raise MemoryPlanError, one line naming the estimate and the memory available, when the
    arrays of plan ``p`` cannot fit on ``device`` (reads the available memory now, so call it
    right before allocating)."""
    avail, where = available_bytes(device)
    if avail is None or p.total_bytes <= avail:
        return
    fit = p.worlds_fitting(avail)
    raise MemoryPlanError(
        f"{what}: {p.world_count} worlds need an estimated {fmt_bytes(p.total_bytes)} ({p.describe()})"
        f" but {fmt_bytes(avail)} of {where}; at most {fit} worlds fit" + _without_lanes(p, avail))


def _without_lanes(p: MemoryPlan, avail: int) -> str:
    """The refusal's hint when the plan holds SIMD lane copies (the ``lanes`` part: the maximal
    solvers' contact slots add ~80% to a box pile's world): how many worlds fit with lanes=1."""
    if p.by_part().get("lanes", 0) <= 0:
        return ""
    q = MemoryPlan(p.world_count, tuple(e for e in p.entries if e[1] != "lanes"), p.shared_bytes)
    return (f"; with SolverConfig.lanes=1 (--lanes 1: one world per thread, no lane copies,"
            f" {fmt_bytes(q.bytes_per_world)} per world) at most {q.worlds_fitting(avail)}")


def check_run(p: MemoryPlan, device, what: str) -> int | None:
    """``warpphys run``'s check once the model is loaded (its arrays, the ``model`` part and the
    shared bytes, are resident): the rest of plan ``p`` must fit in what is available now.
    Raises MemoryPlanError naming the whole estimate; returns the memory the run had, available
    now plus what the model holds (None where nothing can be read). On CUDA the ``recording``
    part (host numpy arrays) is checked against the system RAM instead."""
    import warp as wp

    dev = wp.get_device(device)
    parts = p.by_part()
    held = p.world_count * parts.get("model", 0) + p.shared_bytes
    host = p.world_count * parts.get("recording", 0) if dev.is_cuda else 0
    avail, where = available_bytes(dev)
    if host:
        host_avail, host_where = available_bytes("cpu")
        if host_avail is not None and host > host_avail:
            raise MemoryPlanError(
                f"{what}: the --out trajectory of {p.world_count} worlds needs an estimated {fmt_bytes(host)}"
                f" of host memory but {fmt_bytes(host_avail)} of {host_where}; record fewer frames"
                " (--record-every) or fewer worlds")
    if avail is None:
        return None
    if p.total_bytes - held - host <= avail:
        return int(avail + held)
    fit = MemoryPlan(p.world_count, p.entries, p.shared_bytes).worlds_fitting(avail + held + host)
    raise MemoryPlanError(
        f"{what}: {p.world_count} worlds need an estimated {fmt_bytes(p.total_bytes)} ({p.describe()}) but"
        f" {fmt_bytes(avail + held)} is available ({fmt_bytes(avail)} of {where}, plus {fmt_bytes(held)} the"
        f" loaded model holds); at most {fit} worlds fit" + _without_lanes(p, avail + held + host))


# -- measurement: python -m warpphys.memory ----------------------------------------------------
def _rss_bytes() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    return 0


def _hwm_bytes() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    return 0


def measure(scene: str, world_count: int, steps: int = 10, solver=None) -> dict:
    """Resident memory growth (VmRSS) of loading ``scene`` in ``world_count`` worlds, building the
    default solver, a State and a Control and stepping ``steps`` steps, against the plan; the
    kernel is compiled and run on one world before the first reading. Run each world count in a
    fresh process (the allocator keeps freed pages): ``python -m warpphys.memory``."""
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    wp.init()
    from .cli import _load
    from .solver import Solver, SolverConfig, default_solver

    # The kernel is built and loaded first, on one world: the compiler's and the loaded module's
    # memory are the process's, not the worlds' (the kernel does not depend on the world count).
    _, one = _load(scene, 1, "cpu")
    solver_type = default_solver(one) if solver is None else solver
    s1 = Solver(one, SolverConfig(solver=solver_type))
    st1, ctl1 = one.state(), one.control()
    s1.step(st1, st1, ctl1, one.timestep, steps=steps)
    wp.synchronize()
    rss0 = _rss_bytes()
    _, model = _load(scene, world_count, "cpu")
    rss1 = _rss_bytes()
    s = Solver(model, SolverConfig(solver=solver_type))
    state, control = model.state(), model.control()
    rss2 = _rss_bytes()
    s.step(state, state, control, model.timestep, steps=steps)
    wp.synchronize()
    rss3 = _rss_bytes()
    p = model_plan(model, solver_type)
    return {"scene": scene, "worlds": world_count, "solver": solver_type.cli_name,
            "bytes_per_world": p.bytes_per_world, "estimate_bytes": p.total_bytes,
            "rss_load_bytes": rss1 - rss0, "rss_alloc_bytes": rss2 - rss0, "rss_after_steps_bytes": rss3 - rss0,
            "peak_rss_bytes": _hwm_bytes(), "parts": p.by_part(), "largest": p.largest(4)}


def _main(argv=None) -> int:
    import argparse
    import json
    import subprocess
    import sys

    ap = argparse.ArgumentParser(prog="python -m warpphys.memory",
                                 description="estimated against measured resident memory per world")
    ap.add_argument("scenes", nargs="*", default=["chain5", "box_pile"])
    ap.add_argument("--worlds", default="1024,16384")
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--one", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.one:
        print(json.dumps(measure(a.scenes[0], int(a.worlds), a.steps)))
        return 0
    for scene in a.scenes:
        rows = []
        for w in [int(x) for x in a.worlds.split(",")]:
            out = subprocess.run([sys.executable, "-m", "warpphys.memory", scene, "--worlds", str(w), "--steps",
                                  str(a.steps), "--one"], capture_output=True, text=True, check=True)
            rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
        print(f"{scene} ({rows[0]['solver']}): estimate {fmt_bytes(rows[0]['bytes_per_world'])} per world;"
              f" parts {', '.join(f'{k} {fmt_bytes(v)}' for k, v in rows[0]['parts'].items())}")
        for r in rows:
            print(f"  {r['worlds']:7d} worlds: estimate {fmt_bytes(r['estimate_bytes'])}, resident growth"
                  f" after load {fmt_bytes(r['rss_load_bytes'])}, after solver + state + control"
                  f" {fmt_bytes(r['rss_alloc_bytes'])}, after {a.steps} steps {fmt_bytes(r['rss_after_steps_bytes'])}"
                  f" (process peak {fmt_bytes(r['peak_rss_bytes'])})")
        if len(rows) >= 2:
            r0, r1 = rows[0], rows[-1]
            dw = r1["worlds"] - r0["worlds"]
            for key in ("rss_alloc_bytes", "rss_after_steps_bytes"):
                per = (r1[key] - r0[key]) / dw
                print(f"  measured per world ({key.removeprefix('rss_').removesuffix('_bytes')}, slope"
                      f" {r0['worlds']}..{r1['worlds']}): {fmt_bytes(per)} = {per / r0['bytes_per_world']:.3f}"
                      " x the estimate")
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
