"""Host side of the maximal solvers (PGS, Jacobi) in SIMD world lanes (kernels/step_lanes.py):
which models can step in lanes, the contact slot table, the lane arrays and their memory plan.

The Solver (warpphys/solver.py) builds the lane kernel in a background thread while the scalar
kernel steps, and switches between two calls (both give every world bitwise the same result, and
both read and write the same scalar Scratch, but for the warm-start impulses, which the lane
kernel keeps in its slots: the switch moves the last contacts' impulses there,
step_lanes.slots_from_previous, and tells write_contact to leave the contact rows to the lane
kernel, Scratch.rows_in_slots).
"""

from __future__ import annotations

import numpy as np

from .types import BroadPhase, Model, ShapeType, SolverType


def maximal_lane_blockers(model: Model, solver: SolverType, broad_phase: BroadPhase) -> list[str]:
    """Why ``model`` cannot step in lanes with the maximal ``solver``; empty when it can."""
    from .kernels.narrow_phase import PAIR_SLOTS

    out = []
    if not model.device.is_cpu:
        out.append("the device is CUDA (GPU threads are the lanes: one world per thread)")
    if solver == SolverType.COLORED_GS:
        out.append("colored Gauss-Seidel sweeps each world's contacts in its own color order (one world per"
                   " thread; pgs and jacobi run in lanes)")
    if int(model.arrays.sweep_order.shape[0]) > 0 or model.row_count > 0:
        out.append("joint constraints (hinge, slide, ball, fixed joints, limits, drives) of the maximal solvers"
                   " are not in lanes yet (free bodies are)")
    if len(model.features.contact_types) == 0:
        out.append("no contacts: the maximal lane kernel is a contact solve (free bodies without contact"
                   " need no sweep)")
    a = model.arrays
    if len(a.bounded_pairs.numpy()) and broad_phase == BroadPhase.SAP:
        out.append("the sweep-and-prune broad phase orders contacts per world; lanes need the all-pairs order")
    stype = a.shape_type.numpy()
    bad = sorted({(ShapeType(int(stype[x])).name.lower() + "-" + ShapeType(int(stype[y])).name.lower())
                  for x, y, k in zip(a.pair_a.numpy(), a.pair_b.numpy(), a.pair_kind.numpy())
                  if k >= 0 and (int(stype[x]), int(stype[y])) not in _LANE_PAIR_SLOTS(PAIR_SLOTS)})
    if bad:
        out.append("heightfield contacts are not in lanes yet: " + ", ".join(bad))
    return out


def _LANE_PAIR_SLOTS(pair_slots: dict) -> dict:
    """Pair types with fixed slots: every routine of kernels/narrow_phase.py and convex.py, whose
    feature numbers are < PAIR_SLOTS (heightfield features index grid cells: not slotted)."""
    from .kernels.heightfield import HFIELD_PAIR_SLOTS

    return {k: v for k, v in pair_slots.items() if k not in HFIELD_PAIR_SLOTS}


def slot_table(model: Model):
    """(slot_body_a, slot_body_b, pair_slot0, slot_pair, slot_feature) of the contact slots, in
    the scalar contact buffer's order: the candidate plane pairs in order, then the bounded pairs
    (all-pairs order), each pair's features 0 .. PAIR_SLOTS - 1 (a routine writes its features
    in ascending order)."""
    from .kernels.narrow_phase import PAIR_SLOTS

    a = model.arrays
    pa, pb, kind = a.pair_a.numpy(), a.pair_b.numpy(), a.pair_kind.numpy()
    stype, sbody = a.shape_type.numpy(), a.shape_body.numpy()
    slot0 = np.full(max(1, len(pa)), -1, np.int32)
    body_a, body_b, pair, feature = [], [], [], []
    for p in list(a.plane_pairs.numpy()) + list(a.bounded_pairs.numpy()):
        p = int(p)
        if kind[p] < 0:
            continue
        t = (int(stype[pa[p]]), int(stype[pb[p]]))
        n = PAIR_SLOTS[t]
        slot0[p] = len(body_a)
        body_a += [int(sbody[pa[p]])] * n
        body_b += [int(sbody[pb[p]])] * n
        pair += [p] * n
        feature += list(range(n))
    return (np.asarray(body_a, np.int32), np.asarray(body_b, np.int32), slot0, np.asarray(pair, np.int32),
            np.asarray(feature, np.int32))


def allocate_slot_lanes(model: Model, C: int, jacobi: bool, L: int):
    """The lane arrays of kernels/step_lanes.SlotLanes (G = ceil(W / L) groups); returns
    (arrays, slot count NS, G)."""
    import warp as wp

    from .kernels import step_lanes as ksl
    from .kernels.lanes import lane, lane3, lane33, lanex

    W, B, dev = model.world_count, model.body_count, model.device
    G = (W + L - 1) // L
    body_a, body_b, slot0, slot_pair, slot_feature = slot_table(model)
    NS = len(body_a)
    z = lambda shape, dtype: wp.zeros(shape, dtype=dtype, device=dev)
    sl = ksl.SlotLanes()
    for name in SLOT_ROW_LANE3:
        setattr(sl, name, z((G, 3 * NS), lane3))
    for name in SLOT_ROW_LANE:
        setattr(sl, name, z((G, 3 * NS), lane))
    for name in SLOT_LANE:
        setattr(sl, name, z((G, NS + 1), lane))  # column NS stays 0: the friction rows' (sweeps read it)
    sl.mu = z((G, NS), lane)
    sl.held = z((G, NS), int)
    sl.held_prev = z((G, NS), int)
    sl.v = z((G, B), lane3)
    sl.w = z((G, B), lane3)
    sl.dv = z((G, B if jacobi else 0), lane3)
    sl.dw = z((G, B if jacobi else 0), lane3)
    sl.load = z((G, B if jacobi else 0), lane)
    sl.world_slot = z((W, C), int)
    sl.world_slot_count = z(W, int)
    sl.slot_contact = z((W, NS), int)
    sl.slot_body_a = wp.array(body_a, dtype=int, device=dev)
    sl.slot_body_b = wp.array(body_b, dtype=int, device=dev)
    sl.pair_slot0 = wp.array(slot0, dtype=int, device=dev)
    sl.pair_lanes = z((G, len(slot0)), int)
    sl.world_planes = z(W, int)
    sl.slot_pair = wp.array(slot_pair, dtype=int, device=dev)
    sl.slot_feature = wp.array(slot_feature, dtype=int, device=dev)
    sl.com = z((G, B), lane3)
    sl.inv_inertia = z((G, B), lane33)
    sl.inv_mass = z((G, B), lane)
    sl.x = z((G, B), lanex)
    sl.body_com = z((G, B), lane3)
    sl.body_inv_inertia = z((G, B), lane33)
    sl.body_inertia = z((G, B), lane33)
    sl.gravity = z(G, lane3)
    sl.f_lin = z((G, B), lane3)
    sl.f_ang = z((G, B), lane3)
    sl.w_body = z((G, B), lane3)
    sl.jac_inv = z((G, B), lane33)
    sl.gyro_residual = z((G, B), lane3)
    sl.slot_point = z((G, NS), lane3)
    sl.slot_normal = z((G, NS), lane3)
    sl.slot_sep = z((G, NS), lane)
    S = int(model.arrays.shape_type.shape[0])
    sl.shape_reach = z((G, S), lane)
    sl.shape_margin = z((G, S), lane)
    sl.aabb_lo = z((G, S), lane3)
    sl.aabb_hi = z((G, S), lane3)
    sl.pair_near = z((G, len(slot0)), lane)
    return sl, NS, G


def slot_write(sl, L: int):
    """kernels/arrays.SlotWrite over the lane arrays ``sl`` (SlotLanes) of lane width L: float
    views of the slots' contact arrays (no copy; ``sl`` owns the memory) and its slot lists."""
    import warp as wp

    from .kernels.arrays import SlotWrite

    G, NS = sl.slot_point.shape
    dev = sl.slot_point.device

    def view(a, shape, dtype=float):
        # No deleter: the memory plan counts the owner only (memory.held_arrays).
        if not a.ptr:
            return wp.zeros(shape, dtype=dtype, device=dev)  # empty
        return wp.array(ptr=a.ptr, dtype=dtype, shape=shape, device=dev, copy=False)

    w = SlotWrite()
    w.point = view(sl.slot_point, (G, NS, 3, L))
    w.normal = view(sl.slot_normal, (G, NS, 3, L))
    w.sep = view(sl.slot_sep, (G, NS, L))
    w.mu = view(sl.mu, (G, NS, L))
    w.held = view(sl.held, sl.held.shape, int)
    w.slot_contact = view(sl.slot_contact, sl.slot_contact.shape, int)
    w.world_slot = view(sl.world_slot, sl.world_slot.shape, int)
    w.pair_slot0 = view(sl.pair_slot0, sl.pair_slot0.shape, int)
    return w


def empty_slot_write(device):
    """An empty SlotWrite (the scalar and reduced kernels write no slot)."""
    import warp as wp

    from .kernels.arrays import SlotWrite

    w = SlotWrite()
    w.point = wp.zeros((0, 0, 3, 1), dtype=float, device=device)
    w.normal = wp.zeros((0, 0, 3, 1), dtype=float, device=device)
    w.sep = wp.zeros((0, 0, 1), dtype=float, device=device)
    w.mu = wp.zeros((0, 0, 1), dtype=float, device=device)
    w.held = wp.zeros((0, 0), dtype=int, device=device)
    w.slot_contact = wp.zeros((0, 0), dtype=int, device=device)
    w.world_slot = wp.zeros((0, 0), dtype=int, device=device)
    w.pair_slot0 = wp.zeros(0, dtype=int, device=device)
    return w


# The contact rows' stored fields (kernels/step_lanes.SlotLanes: what write_contact makes
# constant is not stored): per row (G, 3 NS) and per slot (G, NS).
SLOT_ROW_LANE3 = ("ja_lin", "ja_ang", "jb_lin", "jb_ang", "ma_lin", "ma_ang", "mb_lin", "mb_ang")
SLOT_ROW_LANE = ("inv_k", "lam")
SLOT_LANE = ("imp_scale", "target", "floor_k")


def slot_lane_entries(model: Model, solver: SolverType, C: int, L: int) -> list:
    """Memory plan entries (name, part, bytes per world) of allocate_slot_lanes: a lane group's
    element over L per world (the last group's padding left out), and the per-world slot lists."""
    if L <= 1:
        return []
    from .memory import F, I

    NS = len(slot_table(model)[0])
    P = len(model.arrays.pair_a.numpy())
    B = model.body_count
    S = int(model.arrays.shape_type.shape[0])
    # Named as Solver.slot_lanes' fields (what memory.held_arrays measures).
    e = [(f"slot_lanes.{n}", "lanes", 3 * NS * 3 * F) for n in SLOT_ROW_LANE3]
    e += [(f"slot_lanes.{n}", "lanes", 3 * NS * F) for n in SLOT_ROW_LANE]
    e += [(f"slot_lanes.{n}", "lanes", (NS + 1) * F) for n in SLOT_LANE]
    e += [("slot_lanes.mu", "lanes", NS * F)]
    e += [("slot_lanes.held", "lanes", NS * I / L), ("slot_lanes.held_prev", "lanes", NS * I / L),
          ("slot_lanes.v", "lanes", B * 3 * F),
          ("slot_lanes.w", "lanes", B * 3 * F), ("slot_lanes.world_slot", "lanes", C * I),
          ("slot_lanes.world_slot_count", "lanes", I), ("slot_lanes.slot_contact", "lanes", NS * I),
          ("slot_lanes.pair_lanes", "lanes", max(1, P) * I / L), ("slot_lanes.world_planes", "lanes", I),
          ("slot_lanes.com", "lanes", B * 3 * F), ("slot_lanes.inv_inertia", "lanes", B * 9 * F),
          ("slot_lanes.inv_mass", "lanes", B * F), ("slot_lanes.x", "lanes", B * 7 * F),
          ("slot_lanes.body_com", "lanes", B * 3 * F), ("slot_lanes.body_inv_inertia", "lanes", B * 9 * F),
          ("slot_lanes.body_inertia", "lanes", B * 9 * F), ("slot_lanes.gravity", "lanes", 3 * F),
          ("slot_lanes.f_lin", "lanes", B * 3 * F), ("slot_lanes.f_ang", "lanes", B * 3 * F),
          ("slot_lanes.w_body", "lanes", B * 3 * F), ("slot_lanes.jac_inv", "lanes", B * 9 * F),
          ("slot_lanes.gyro_residual", "lanes", B * 3 * F),
          ("slot_lanes.slot_point", "lanes", NS * 3 * F), ("slot_lanes.slot_normal", "lanes", NS * 3 * F),
          ("slot_lanes.slot_sep", "lanes", NS * F),
          ("slot_lanes.shape_reach", "lanes", S * F), ("slot_lanes.shape_margin", "lanes", S * F),
          ("slot_lanes.aabb_lo", "lanes", S * 3 * F), ("slot_lanes.aabb_hi", "lanes", S * 3 * F),
          ("slot_lanes.pair_near", "lanes", max(1, P) * F)]
    if solver == SolverType.JACOBI:
        e += [("slot_lanes.dv", "lanes", B * 3 * F), ("slot_lanes.dw", "lanes", B * 3 * F),
              ("slot_lanes.load", "lanes", B * F)]
    return e


def _register_memory() -> None:
    from .memory import register_solver_entries

    @register_solver_entries
    def maximal_lane_entries(model, solver, C, Q, config) -> list:
        """SOLVER_ENTRY_HOOKS entry: the lane arrays of a maximal solver that steps in lanes."""
        from .kernels.lanes import LANES
        from .solver import choose_lanes, maximal_lane_min_worlds, resolve_broad_phase

        if solver not in (SolverType.PGS, SolverType.JACOBI) or C == 0:
            return []
        bp = resolve_broad_phase(model, getattr(config, "broad_phase", BroadPhase.AUTO) if config else BroadPhase.AUTO)
        blockers = maximal_lane_blockers(model, solver, bp)
        try:
            L = choose_lanes(model, getattr(config, "lanes", None) if config is not None else None, blockers, LANES,
                             maximal_lane_min_worlds(model, config, LANES))
        except ValueError:
            return []  # the solver refuses the request itself, in one line
        return slot_lane_entries(model, solver, C, L)


_register_memory()
