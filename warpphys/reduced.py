"""ReducedSolver: steps the joint coordinates of an MJCF tree (kernels/reduced_step.py).

Same interface as ``Solver`` (``Solver(model, SolverConfig(solver=SolverType.REDUCED))``
returns one): ``step`` is one launch per CPU thread, allocates nothing and is captured in a
graph. The state it steps is ``State.joint_q`` / ``joint_qd``; ``body_q`` / ``body_qd`` are
derived (forward kinematics) after every call, so reads and the npz contract are unchanged.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .activation import has_activations
from .errors import SceneError
from .kernels import reduced_lanes as kl
from .kernels.arrays import TreeScratch
from .kernels.lanes import LANES
from .kernels.joint_space import CONE_FIELDS
from .kernels.reduced_step import make_reduced_kernel
from .solver import Solver, SolverConfig, allocate_scratch, configure, resolve_broad_phase, soft_step
from .kernels.constants import RSTAGE_ALL
from .kernels.narrow_phase import PAIR_SLOTS
from .types import BroadPhase, Control, Model, ShapeType, SolverType, State


class ReducedSolver(Solver):
    """Reduced-coordinate (joint-space) solver of a Model loaded from MJCF."""

    def __init__(self, model: Model, config: SolverConfig | None = None):
        self.model = model
        self.config = configure(model, config)
        tree = model.tree
        if tree is None:
            raise SceneError(f"{model.source}: the reduced solver needs the model's joint tree, which the MJCF"
                             " loader builds (warpphys.load_mjcf); Builder scenes run the maximal solvers")
        self.tree = tree
        # The last stage each step runs (kernels/constants.py RSTAGE_*): every one; bench/lanes.py's
        # per-stage timing truncates (a launch with fewer stages does not advance the state).
        self.stage_stop = RSTAGE_ALL
        f = model.features
        c = self.config
        self.broad_phase = resolve_broad_phase(model, c.broad_phase)
        self.kernel = reduced_kernel(model, self.broad_phase)
        has_contacts = len(f.contact_types) > 0
        C = (model.contact_capacity if c.contact_capacity is None else int(c.contact_capacity)) if has_contacts else 0
        Q = (model.pair_capacity if c.pair_capacity is None else int(c.pair_capacity)) if has_contacts else 0
        self.contact_capacity, self.pair_capacity = C, Q
        self.row_count = tree.row_count
        self.arrays = model.arrays
        # Only the arrays the reduced step reads (no joint blocks, block impulses or Jacobi
        # accumulators; warpphys/memory.py plans the same).
        self.scratch = allocate_scratch(model, C, Q, self.row_count, False, solver=SolverType.REDUCED)
        W, B, NV = model.world_count, model.body_count, tree.nv
        NR = self.row_count + 3 * C
        dev = model.device
        z = lambda shape, dtype: wp.zeros(shape, dtype=dtype, device=dev)  # noqa: E731
        ts = TreeScratch()
        for name in ("origin", "cvel_ang", "cvel_lin", "cacc_ang", "cacc_lin", "frc_ang", "frc_lin", "crb_h"):
            setattr(ts, name, z((W, B), wp.vec3))
        for name in ("cdof_ang", "cdof_lin", "cdofdot_ang", "cdofdot_lin"):
            setattr(ts, name, z((W, NV), wp.vec3))
        ts.crb_m = z((W, B), float)
        ts.crb_i = z((W, B), wp.mat33)
        ts.mass = z((W, NV, NV), float)
        damped = tree.has_implicit_damping
        ts.mass_hat = z((W, NV, NV) if damped else (0, 0, 0), float)
        ts.damp = z((W, NV), float)
        ts.rhs = z((W, NV), float)
        ts.qfrc = z((W, NV), float)
        ts.u = z((W, NV), float)
        ts.stiff = z((W, NV), float)
        ts.jac = z((W, NR, NV), float)
        ts.minv_jt = z((W, NR + 1, NV), float)
        ts.cone = z((W, C, CONE_FIELDS), float)
        ts.ten_length = z((W, tree.nt), float)
        ts.ten_velocity = z((W, tree.nt), float)
        # Fixed tendons' Jacobians are constant (set here once); the step rewrites the spatial rows.
        jac0 = np.broadcast_to(tree.tendon_jac.astype(np.float32).reshape(1, tree.nt, NV), (W, tree.nt, NV))
        ts.ten_jacobian = wp.array(np.ascontiguousarray(jac0), dtype=float, device=dev)
        self.tree_scratch = ts
        self.relaxation = 1.0 if c.relaxation is None else float(c.relaxation)
        self.lane_blockers = lane_blockers(model, tree, self.broad_phase)
        requested = getattr(c, "lanes", None)
        if requested is None:
            # At 16 worlds (one group on one thread) lanes ran 3.6x (chain5) and 14x (dm walker)
            # the scalar kernel on two threads (bench/lanes.py --worlds 1,16, shared machine), so
            # half a group still wins; below it one world per thread. Bitwise the same either way.
            self.lanes = LANES if not self.lane_blockers and model.world_count >= LANES // 2 else 1
        elif requested == 1:
            self.lanes = 1
        elif requested == LANES:
            if self.lane_blockers:
                raise SceneError(f"{model.source}: SolverConfig.lanes={requested}: this model cannot step in lanes yet ("
                                 + "; ".join(self.lane_blockers) + "); use lanes=None (auto) or 1")
            self.lanes = LANES
        else:
            raise ValueError(f"SolverConfig.lanes={requested!r}: supported are None (auto), 1 (one world per thread)"
                             f" and {LANES} (this CPU's lane width; WARPPHYS_LANES=8|16 at import changes it)")
        self._setup_threads()
        self._lanes_on = False
        if self.lanes > 1:
            self._setup_lanes()

    def _setup_lanes(self) -> None:
        """Lane-group copies of the per-world arrays (kernels/reduced_lanes.py) and the thread
        split over lane groups (G = ceil(W / L))."""
        model, tree = self.model, self.tree
        W, B, NV, NQ, L = model.world_count, model.body_count, tree.nv, tree.nq, self.lanes
        G = (W + L - 1) // L
        dev = model.device
        z = lambda shape, dtype: wp.zeros(shape, dtype=dtype, device=dev)  # noqa: E731
        f = self.tree.arrays
        tl = kl.TreeArraysLanes()
        for key in kl.TreeArraysLanes.cls.__annotations__:
            v = getattr(f, key)
            if key in kl.TREE_PER_WORLD:
                lt = kl.TreeArraysLanes.cls.__annotations__[key].dtype
                v = z((G,) + tuple(v.shape[1:]), lt)
            setattr(tl, key, v)
        bl = kl.BodiesLanes()
        bl.body_inv_mass = z((G, B), kl.lane)
        bl.body_inertia = z((G, B), kl.lane33)
        bl.body_com = z((G, B), kl.lane3)
        bl.gravity = z(G, kl.lane3)
        bl.pair_mu = z((G, self.model.arrays.pair_mu.shape[1]), kl.lane)
        bl.shape_reach = z((G, self.model.arrays.shape_reach.shape[1]), kl.lane)
        cl = kl.ControlLanes()
        cl.ctrl = z((G, tree.nu), kl.lane)
        cl.dof_f = z((G, NV), kl.lane)
        cl.body_f = z((G, B), kl.lane6)
        sl = kl.StateLanes()
        sl.q = z((G, NQ), kl.lane)
        sl.qd = z((G, NV), kl.lane)
        sl.act = z((G, tree.na), kl.lane)
        sl.body_q = z((G, B), kl.lanex)
        sl.body_qd = z((G, B), kl.lane6)
        R = self.row_count
        pairs, features, slot0, scalar, scalar_pairs, position_pairs = contact_slots(model)
        J = len(pairs)
        tab = kl.SlotTable()
        tab.slot_pair = wp.array(np.asarray(pairs, np.int32), dtype=int, device=dev)
        tab.slot_feature = wp.array(np.asarray(features, np.int32), dtype=int, device=dev)
        tab.pair_slot0 = wp.array(slot0, dtype=int, device=dev)
        tab.slot_scalar = wp.array(np.asarray(scalar, np.int32), dtype=int, device=dev)
        tab.scalar_pairs = wp.array(np.asarray(scalar_pairs, np.int32), dtype=int, device=dev)
        tab.position_pairs = wp.array(np.asarray(position_pairs, np.int32), dtype=int, device=dev)
        self._scalar_pairs = len(scalar_pairs)
        self.slot_table = tab
        self.slot_count = J
        sc = kl.ScratchLanes()
        sc.rows = z((G, R + 3 * J), kl.RowLanes)
        sc.lam = z((G, R + 3 * J), kl.lane)
        sc.com = z((G, B), kl.lane3)
        sc.contact_key = z((G, J), int)
        sc.contact_count = z(G, int)
        sc.slot_live = z((G, J), int)
        sc.slot_feat = z((G, J), kl.lane)
        sc.shape_margin = z((G, model.arrays.shape_type.shape[0] if J else 0), kl.lane)
        sc.slot_point = z((G, J), kl.lane3)
        sc.slot_sep = z((G, J), kl.lane)
        sc.slot_on = z((G, J), kl.lane)
        # A slot's lanes without a contact hold normal +z (kernels/reduced_lanes.py scalar_slots).
        up = np.zeros((G, J, 3, L), np.float32)
        up[:, :, 2, :] = 1.0
        sc.slot_normal = wp.array(up, dtype=kl.lane3, device=dev)
        sc.com0 = z((G, B if J else 0), kl.lane3)
        ts = kl.TreeScratchLanes()
        NR = R + 3 * J
        for key, ty in kl.TreeScratchLanes.cls.__annotations__.items():
            shape = tuple(getattr(self.tree_scratch, key).shape)
            if key == "jac":
                shape = (W, NR, NV)
            elif key == "minv_jt":
                shape = (W, NR + 1, NV)
            elif key == "cone":
                shape = (W, J, CONE_FIELDS)
            setattr(ts, key, z((G,) + shape[1:] if shape[0] else shape, ty.dtype))
        # Fixed tendons' Jacobians are constant and the same in every world: set once, in every lane.
        jac0 = tree.tendon_jac.astype(np.float32).reshape(1, tree.nt, NV, 1)
        ts.ten_jacobian = wp.array(np.ascontiguousarray(np.broadcast_to(jac0, (G, tree.nt, NV, L))), dtype=kl.lane,
                                   device=dev)
        self._lanes = (bl, tl, cl, sl, sc, ts)
        self.tree_scratch_lanes = ts
        self.scalar_kernel = self.kernel
        self.lane_kernel = reduced_lane_kernel(model)
        self.group_count = G
        threads = max(1, min(len(self._split), G))
        bounds = np.linspace(0, G, threads + 1).round().astype(int)
        self._group_split = [(int(a), int(b - a)) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
        self._world_split, self._world_whole = self._split, self._whole
        # Time to the first step: the lane kernel compiles several times slower than the scalar
        # one (bench/RESULTS.md), and both give every world bitwise the same result
        # (tests/test_lanes.py), so the solver steps with the scalar kernel while a background
        # thread builds the lane kernel (Solver._init_lane_build), and switches between two
        # calls once it is loaded.
        self._init_lane_build()

    def _lane_modules(self) -> list:
        return [kl.pack_inputs.module, self.lane_kernel.module]

    def _entering_lanes(self) -> None:
        if self._scalar_pairs:
            # The lane kernel's scalar routines record contacts only (its slots build the rows).
            self.scratch.rows_in_slots.fill_(1)
        if self.slot_count:
            # The scalar steps' contact impulses (by feature key) into the lane slots.
            wp.launch(kl.contacts_to_lanes, dim=self.group_count, device=self.model.device,
                      inputs=[self.scratch, self.slot_table, self._lanes[4], self.row_count,
                              self.model.world_count, 0])

    def _capture_modules(self) -> list:
        if self._lanes_on:
            return [kl.pack_inputs.module, self.lane_kernel.module]
        return [self.kernel.module]

    def step(self, state_in: State, state_out: State, control: Control, dt: float, steps: int = 1) -> None:
        self._maybe_switch()
        super().step(state_in, state_out, control, dt, steps)
        self._start_lane_build()

    def _launch_lanes(self, chunk, state_in: State, state_out: State, control: Control, dt: float, steps: int):
        offset, count = chunk
        c = self.config
        bl, tl, cl, sl, sc, ts = self._lanes
        W, dev = self.model.world_count, self.model.device
        R = self.row_count
        wp.launch(kl.pack_inputs, dim=count, device=dev,
                  inputs=[self.arrays, self.tree.arrays, control.arrays(), state_in.joint_q, state_in.joint_qd,
                          self._act(state_in), self.scratch.lam, self.scratch.prev_count, bl, tl, cl, sl, sc, R, W, offset])
        head = [self.arrays, self.slot_table, float(c.contact_margin), bl, tl, cl, sc, ts, sl, self.scratch.world_flags,
                self.scratch, state_out.body_q]
        if steps > 0:
            wp.launch(self.kernel, dim=count, device=dev,
                      inputs=head + [float(dt), int(c.iterations), self.relaxation, float(c.warm_start),
                                     float(c.implicit_stiffness_ratio), int(steps), offset, self.stage_stop])
        else:
            wp.launch(self.kernel, dim=count, device=dev, inputs=head + [1.0, 0, 1.0, 1.0, 1.0, 0, offset, RSTAGE_ALL])
        wp.launch(kl.unpack_state, dim=count, device=dev,
                  inputs=[sl, sc, ts, state_out.joint_q, state_out.joint_qd, self._act(state_out), state_out.body_q,
                          state_out.body_qd, self.scratch.lam, self.tree_scratch.jac, self.tree_scratch.ten_length,
                          self.tree_scratch.ten_velocity, R, W, offset])
        if self.slot_count and steps > 0:
            wp.launch(kl.unpack_contacts, dim=count, device=dev,
                      inputs=[self.arrays, self.slot_table, sc, self.scratch, ts, self.tree_scratch.jac, R, W, offset])

    def _launch(self, chunk, state_in: State, state_out: State, control: Control, dt: float, steps: int):
        if self._lanes_on:
            self._launch_lanes(chunk, state_in, state_out, control, dt, steps)
            return
        offset, count = chunk
        c = self.config
        if state_in.joint_q is None or state_out.joint_q is None:
            raise ValueError("the reduced solver steps State.joint_q / joint_qd: use model.state()")
        wp.launch(
            self.kernel, dim=count, device=self.model.device,
            inputs=[self.arrays, self.tree.arrays, control.arrays(), self.scratch, self.tree_scratch,
                    state_in.joint_q, state_in.joint_qd, state_out.joint_q, state_out.joint_qd,
                    self._act(state_in), self._act(state_out), state_out.body_q, state_out.body_qd, float(dt),
                    int(c.iterations), self.relaxation, float(c.warm_start),
                    soft_step(0.5 / dt if c.joint_hertz is None else c.joint_hertz, c.joint_damping_ratio, dt),
                    soft_step(0.25 / dt if c.contact_hertz is None else c.contact_hertz,
                              c.contact_damping_ratio, dt), float(c.contact_margin),
                    int(self.model.sap_axis), float(c.implicit_stiffness_ratio), int(steps), int(offset),
                    self.stage_stop],
        )

    def forward(self, state: State) -> None:
        """Recompute ``state.body_q`` / ``body_qd`` from its joint coordinates (a zero-length step:
        use after writing joint_q / joint_qd by hand)."""
        # A launch with step_count 0 runs only the final forward kinematics.
        self._maybe_switch()
        if self._lanes_on:
            for chunk in self._whole:
                self._launch_lanes(chunk, state, state, self._zero_control(), 1.0, 0)
            return
        for chunk in self._whole:
            offset, count = chunk
            c = self.config
            wp.launch(self.kernel, dim=count, device=self.model.device,
                      inputs=[self.arrays, self.tree.arrays, self._zero_control().arrays(),
                              self.scratch, self.tree_scratch, state.joint_q, state.joint_qd, state.joint_q,
                              state.joint_qd, self._act(state), self._act(state), state.body_q, state.body_qd,
                              1.0, 0, 1.0, 1.0, wp.vec3(0.0), wp.vec3(0.0), float(c.contact_margin),
                              int(self.model.sap_axis), 1.0, 0, int(offset), RSTAGE_ALL])

    def tendons(self, state: State) -> tuple[np.ndarray, np.ndarray]:
        """Tendon lengths [m] and velocities [m/s] (fixed and spatial) of ``state``, each (W, NT) in MuJoCo's
        tendon order (``model.tree.tendon_names``): computed on the device from
        ``state.joint_q`` / ``joint_qd`` (runs ``forward``, so body_q / body_qd are refreshed)."""
        self.forward(state)
        ts = self.tree_scratch
        return ts.ten_length.numpy(), ts.ten_velocity.numpy()

    def _act(self, state: State) -> wp.array:
        """``state.act`` (W, NA) for the kernel: required when the model has activation states,
        an empty (W, 0) array when it has none (the kernel then never reads it)."""
        act = getattr(state, "act", None)
        if act is not None:
            return act
        if self.tree.na > 0:
            raise ValueError(f"{self.model.source}: the model's actuators have {self.tree.na} activation states"
                             " (State.act (W, na)); this State has none: use model.state()")
        empty = self.__dict__.get("_no_act")
        if empty is None:
            empty = self.__dict__["_no_act"] = wp.zeros((self.model.world_count, 0), dtype=float,
                                                        device=self.model.device)
        return empty

    def _zero_control(self) -> Control:
        ctrl = self.__dict__.get("_zero_ctrl")
        if ctrl is None:
            ctrl = self.__dict__["_zero_ctrl"] = self.model.control()
        return ctrl


def reduced_kernel(model: Model, broad_phase):
    """The scalar (one world per thread) reduced step kernel specialized to what ``model``
    contains (kernels/reduced_step.py): contact pair types, broad phase, limits, friction loss,
    actuators, tendons, damping, fluid forces, equality rows, spatial tendons."""
    tree, f = model.tree, model.features
    eq = getattr(tree.arrays, "eq_type", None)
    return make_reduced_kernel(f.contact_types, int(broad_phase), f.has_plane_pairs, f.has_bounded_pairs,
                               tree.limit_rows > 0, tree.friction_rows > 0, tree.nu > 0,
                               tree.implicit_actuator_damping, tree.nt > 0, tree.tendon_rows > 0,
                               tree.has_implicit_damping, has_fluid=_has_fluid(model),
                               has_equality=eq is not None and eq.shape[0] > 0,
                               has_spatial=getattr(tree, "spatial_tendons", 0) > 0, has_act=has_activations(tree),
                               has_ball_springs=getattr(tree, "ball_free_springs", 0) > 0,
                               has_gravcomp=getattr(tree, "gravcomp_bodies", 0) > 0,
                               has_site_actuators=getattr(tree, "site_actuators", 0) > 0)


def reduced_lane_kernel(model: Model):
    """The lane-group reduced step kernel specialized to what ``model`` contains
    (kernels/reduced_lanes.py), for a model without lane blockers."""
    tree = model.tree
    return kl.make_reduced_lane_kernel(tree.limit_rows > 0, tree.friction_rows > 0, tree.nu > 0,
                                       tree.implicit_actuator_damping, tree.has_implicit_damping,
                                       len(contact_slots(model)[0]) > 0, tree.nt > 0, tree.tendon_rows > 0,
                                       _has_fluid(model), has_activations(tree), _has_equality(tree),
                                       tuple(model.features.contact_types), scalar_pair_types(model))


def _has_equality(tree) -> bool:
    eq = getattr(tree.arrays, "eq_type", None)
    return eq is not None and eq.shape[0] > 0


def _has_fluid(model: Model) -> bool:
    fluid = getattr(model.arrays, "fluid_box", None)
    return fluid is not None and fluid.shape[0] > 0


def lane_blockers(model: Model, tree, broad_phase=None) -> list[str]:
    """Why ``model`` cannot step in SIMD lanes (kernels/reduced_lanes.py) yet; empty when it
    can. The solver then runs the one-world-per-thread kernel (same physics functions)."""
    out = []
    if not model.device.is_cpu:
        out.append("the device is CUDA (GPU threads are the lanes: one world per thread)")
    out.extend(contact_lane_blockers(model, broad_phase))
    if getattr(tree, "spatial_tendons", 0) > 0:
        out.append("spatial tendons are not in lanes yet (fixed tendons are)")
    if getattr(tree, "ball_free_springs", 0):
        out.append("ball and free joint springs are not in lanes yet")
    if getattr(tree, "gravcomp_bodies", 0):
        out.append("gravity compensation (gravcomp) is not in lanes yet")
    if getattr(tree, "site_actuators", 0):
        out.append("actuators with a site transmission are not in lanes yet")
    return out


# Pairs the lane kernel computes in lanes, with their contact slots (narrow_phase.PAIR_SLOTS): a
# plane on the world against spheres, capsules and boxes; spheres and capsules against each other.
# Every other pair type runs its scalar routine per world in the lane kernel (scalar_slots) with
# PAIR_SLOTS slots: by feature, except heightfield pairs, whose routine writes its 16 deepest
# contacts in depth order with feature numbers (grid parities) that repeat: their slots hold the
# pair's contacts by position (kernels/reduced_lanes.py position_slots).
LANE_PLANE_SLOTS = {int(ShapeType.SPHERE): 1, int(ShapeType.CAPSULE): 2, int(ShapeType.BOX): 8}
LANE_PAIR_SLOTS = {(int(ShapeType.SPHERE), int(ShapeType.SPHERE)): 1, (int(ShapeType.SPHERE), int(ShapeType.CAPSULE)): 1,
                   (int(ShapeType.CAPSULE), int(ShapeType.CAPSULE)): 2}


def _pair_arrays(model: Model):
    a = model.arrays
    return (a.pair_a.numpy(), a.pair_b.numpy(), a.pair_kind.numpy(), a.shape_type.numpy(), a.shape_body.numpy(),
            a.plane_pairs.numpy(), a.bounded_pairs.numpy(), a.shape_restitution.numpy())


def _lane_pair(p: int, plane_set, stype, sbody, pa, pb) -> bool:
    """Whether candidate pair p is computed in lanes (else its scalar routine runs per world)."""
    ta, tb = int(stype[pa[p]]), int(stype[pb[p]])
    if p in plane_set:
        return tb in LANE_PLANE_SLOTS and sbody[pa[p]] < 0
    return (ta, tb) in LANE_PAIR_SLOTS


def contact_lane_blockers(model: Model, broad_phase=None) -> list[str]:
    """Why the contacts of ``model`` cannot step in lanes: the lane kernel computes a plane on
    the world against spheres, capsules and boxes and sphere / capsule pairs in lanes, and runs
    every other pair type's scalar routine per world into fixed slots, in the all-pairs broad
    phase's order; restitution and the sweep-and-prune order need the scalar kernel (the
    sweep-and-prune models, dm_control's dog and humanoid_CMU, have 5677 and 1069 candidate
    pairs: 22,698 and 2,164 slots of 3 rows, whose J and M^-1 J^T rows (85 and 62 dofs) alone
    would take 46 and 3.2 MB per world)."""
    if len(model.features.contact_types) == 0:
        return []
    pa, pb, kind, stype, sbody, plane_pairs, bounded, rest = _pair_arrays(model)
    out = []
    if (rest > 0).any():
        out.append("restitution is not in lanes yet")
    bp = resolve_broad_phase(model, BroadPhase.AUTO) if broad_phase is None else broad_phase
    if len(bounded) and bp == BroadPhase.SAP:
        out.append("the sweep-and-prune broad phase orders contacts per world; lanes need the all-pairs order")
    return out


def contact_slots(model: Model):
    """(slot_pair, slot_feature, pair_slot0 (P,), slot_scalar, scalar_pairs, position_pairs) of the lane kernel's
    contact slots, in the scalar narrow phase's order (candidate plane pairs in order, then the
    all-pairs broad phase's bounded pairs in order; each pair's features in order): slot_scalar
    1 for the slots of pairs that run their scalar routine per world (narrow_phase.PAIR_SLOTS
    slots each: by feature), 2 for a heightfield pair's (by position), scalar_pairs those pairs
    in order, position_pairs the heightfield ones."""
    npair = max(1, len(model.arrays.pair_a.numpy()))
    if len(model.features.contact_types) == 0:
        return [], [], np.full(npair, -1, np.int32), [], [], []
    pa, pb, kind, stype, sbody, plane_pairs, bounded, rest = _pair_arrays(model)
    plane_set = set(int(p) for p in plane_pairs)
    pairs, features, scalar, scalar_pairs, position_pairs = [], [], [], [], []
    slot0 = np.full(npair, -1, np.int32)
    for p in list(plane_pairs) + list(bounded):
        p = int(p)
        if kind[p] < 0:
            continue
        ta, tb = int(stype[pa[p]]), int(stype[pb[p]])
        in_lanes = _lane_pair(p, plane_set, stype, sbody, pa, pb)
        if in_lanes:
            n = LANE_PLANE_SLOTS[tb] if p in plane_set else LANE_PAIR_SLOTS[(ta, tb)]
        else:
            n = PAIR_SLOTS[(ta, tb)]
            scalar_pairs.append(p)
        by_position = not in_lanes and int(ShapeType.HFIELD) in (ta, tb)
        if by_position:
            position_pairs.append(p)
        slot0[p] = len(pairs)
        for f in range(n):
            pairs.append(p)
            features.append(f)
            scalar.append(0 if in_lanes else (2 if by_position else 1))
    return pairs, features, slot0, scalar, scalar_pairs, position_pairs


def scalar_pair_types(model: Model) -> frozenset:
    """The (a, b) ShapeType ints of the pairs the lane kernel runs through their scalar routines."""
    if len(model.features.contact_types) == 0:
        return frozenset()
    pa, pb, kind, stype, sbody, plane_pairs, bounded, rest = _pair_arrays(model)
    scalar_pairs = contact_slots(model)[4]
    return frozenset((int(stype[pa[p]]), int(stype[pb[p]])) for p in scalar_pairs)
