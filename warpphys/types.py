"""Public data types: option enums, Model, State and Control.

Conventions (see README.md): SI units; quaternions (x, y, z, w); a body pose ``body_q`` is the
world transform of the body frame (MuJoCo's xpos / xquat); a twist ``body_qd`` is
(linear velocity of the COM, angular velocity), both in world coordinates. Shapes use
W = world_count, B = body_count, J = joint_count.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np
import warp as wp

from .errors import SceneError
from .kernels import constants as kc
from .kernels.arrays import ControlArrays, ModelArrays
from .kernels.heightfield import SHAPE_HFIELD


class JointType(enum.IntEnum):
    """Joint between a body and its parent (or the world). Values are the device codes."""

    FREE = int(kc.JOINT_FREE)
    BALL = int(kc.JOINT_BALL)
    SLIDE = int(kc.JOINT_SLIDE)
    HINGE = int(kc.JOINT_HINGE)
    FIXED = int(kc.JOINT_FIXED)


class SolverType(enum.IntEnum):
    """Sweep used to solve the constraint rows."""

    JACOBI = kc.SOLVER_JACOBI
    COLORED_GS = kc.SOLVER_COLORED_GS
    PGS = kc.SOLVER_PGS
    # Reduced coordinates (joint space, MuJoCo's qpos / qvel): the tree's mass matrix and bias
    # forces (composite rigid bodies + recursive Newton-Euler), joints exact by construction;
    # limits, friction loss and contacts solved by projected Gauss-Seidel in joint space.
    REDUCED = kc.SOLVER_REDUCED

    @property
    def cli_name(self) -> str:
        return {0: "jacobi", 1: "colored-gs", 2: "pgs", 3: "reduced"}[int(self)]

    @property
    def is_maximal(self) -> bool:
        return self != SolverType.REDUCED

    @classmethod
    def maximal(cls) -> list:
        """The maximal-coordinate sweeps (joints as constraint rows between body poses)."""
        return [s for s in cls if s.is_maximal]

    @classmethod
    def from_cli(cls, name: str) -> "SolverType":
        for s in cls:
            if s.cli_name == name:
                return s
        raise ValueError(f"unknown solver {name!r}; supported: {', '.join(s.cli_name for s in cls)}")


class FrictionCombine(enum.IntEnum):
    """How a contact's Coulomb coefficient comes from its two shapes' frictions."""

    GEOMETRIC_MEAN = 0  # sqrt(mu_a mu_b): the Builder's default (symmetric, a frictionless side wins)
    MAX = 1  # max(mu_a, mu_b): MuJoCo's rule for geoms of equal priority (the MJCF importer's)


class BroadPhase(enum.IntEnum):
    """Broad phase of the bounded shapes (planes are always tested pair by pair).

    AUTO picks ALL_PAIRS below ``warpphys.solver.SAP_MIN_SHAPES`` bounded shapes, SAP from there."""

    AUTO = 0
    ALL_PAIRS = kc.BROAD_ALL_PAIRS
    SAP = kc.BROAD_SAP

    @property
    def cli_name(self) -> str:
        return {0: "auto", 1: "all-pairs", 2: "sap"}[int(self)]

    @classmethod
    def from_cli(cls, name: str) -> "BroadPhase":
        for b in cls:
            if b.cli_name == name:
                return b
        raise ValueError(f"unknown broad phase {name!r}; supported: auto, all-pairs, sap")


class ShapeType(enum.IntEnum):
    """Collision shape. The order is the canonical order of a pair (lower type first)."""

    PLANE = kc.SHAPE_PLANE
    SPHERE = kc.SHAPE_SPHERE
    CAPSULE = kc.SHAPE_CAPSULE
    CYLINDER = kc.SHAPE_CYLINDER
    BOX = kc.SHAPE_BOX
    HULL = kc.SHAPE_HULL
    ELLIPSOID = kc.SHAPE_ELLIPSOID
    HFIELD = SHAPE_HFIELD  # MJCF heightfield: a static grid of elevations (warpphys.heightfield)


@dataclass(frozen=True)
class Features:
    """What a finalized scene contains; the only input of the kernel factories."""

    joint_types: tuple  # sorted JointType values present
    has_limit: bool
    has_drive: bool
    pair_types: tuple = ()  # sorted (ShapeType, ShapeType) of the candidate contact pairs
    contact_types: tuple = ()  # the subset with a contact routine, as (int, int): compiled
    has_plane_pairs: bool = False  # some routed pair has a plane
    has_bounded_pairs: bool = False  # some routed pair has no plane (the broad phase's work)


@dataclass
class State:
    """Time-varying state of all worlds.

    Attributes:
        body_q: (W, B) wp.transform, world pose of each body frame: position [m], quaternion xyzw.
        body_qd: (W, B) wp.spatial_vector, COM linear velocity [m/s] then angular velocity
            [rad/s], world frame.
        joint_q: (W, nq) float, generalized coordinates in MuJoCo's qpos layout (quaternions
            x, y, z, w), for models with a joint-space tree (MJCF); None otherwise. The reduced
            solver steps these and derives body_q / body_qd from them.
        joint_qd: (W, nv) float, generalized velocities in MuJoCo's qvel layout (free joint:
            linear velocity of its anchor in world axes, then angular velocity in body axes).
        act: (W, na) float, actuator activations (MuJoCo's act: integrator, filter and exact
            filter dynamics, in MuJoCo's order), for models with a tree (na may be 0).
    """

    body_q: wp.array
    body_qd: wp.array
    joint_q: wp.array | None = None
    joint_qd: wp.array | None = None
    act: wp.array | None = None

    def assign(self, other: "State") -> None:
        """Copy ``other`` into this state (device to device)."""
        wp.copy(self.body_q, other.body_q)
        wp.copy(self.body_qd, other.body_qd)
        if self.joint_q is not None and other.joint_q is not None:
            wp.copy(self.joint_q, other.joint_q)
            wp.copy(self.joint_qd, other.joint_qd)
        if self.act is not None and other.act is not None and self.act.shape[1] > 0:
            wp.copy(self.act, other.act)


@dataclass
class Control:
    """Inputs held over a step.

    Attributes:
        body_f: (W, B) wp.spatial_vector, external force [N] then torque [N m] at the COM, world.
        joint_f: (W, J) float, generalized force on a hinge [N m] or slide [N] coordinate.
        joint_target_q: (W, J) float, drive position target [rad or m] (used where target_ke > 0).
        joint_target_qd: (W, J) float, drive velocity target [rad/s or m/s] (where target_kd > 0).
        ctrl: (W, NU) float, actuator controls in MuJoCo's actuator order (MJCF actuators; the
            reduced solver), clamped to ctrlrange where the model limits them.
        dof_f: (W, NV) float, generalized force on each dof (MuJoCo's qfrc_applied; reduced).
    """

    body_f: wp.array
    joint_f: wp.array
    joint_target_q: wp.array
    joint_target_qd: wp.array
    ctrl: wp.array | None = None
    dof_f: wp.array | None = None

    def arrays(self) -> ControlArrays:
        """The kernel-side bundle of these arrays (built once; reassigning a field rebuilds it)."""
        key = (id(self.body_f), id(self.joint_f), id(self.joint_target_q), id(self.joint_target_qd),
               id(self.ctrl), id(self.dof_f))
        cached = self.__dict__.get("_arrays")
        if cached is None or cached[0] != key:
            c = ControlArrays()
            c.body_f = self.body_f
            c.joint_f = self.joint_f
            c.joint_target_q = self.joint_target_q
            c.joint_target_qd = self.joint_target_qd
            dev = self.body_f.device
            c.ctrl = self.ctrl if self.ctrl is not None else wp.zeros((0, 0), dtype=float, device=dev)
            c.dof_f = self.dof_f if self.dof_f is not None else wp.zeros((0, 0), dtype=float, device=dev)
            self.__dict__["_arrays"] = cached = (key, c)
        return cached[1]


# Per-world joint parameters a user may override (set_joint_param).
_PER_WORLD_JOINT = ("joint_damping", "joint_armature", "joint_stiffness", "joint_spring_ref",
                    "joint_target_ke", "joint_target_kd")


@dataclass
class Model:
    """A finalized scene replicated over ``world_count`` identical worlds on one device.

    Topology (shared, shape (J,)): ``joint_type``, ``joint_parent`` (-1 = world), ``joint_child``,
    ``joint_X_p`` / ``joint_X_c`` (joint frame in the parent / child body frame), ``joint_axis``
    (unit, joint frame), ``joint_limited``, ``joint_lower`` / ``joint_upper`` [rad or m, from the
    reference pose], ``joint_drive``, ``joint_row_start``.

    Per-world parameters (leading dimension W), changed through the ``set_*`` methods so that
    derived quantities stay consistent:

    * ``body_mass`` (W, B) [kg]; derived ``body_inv_mass`` (0 for bodies welded to the world);
    * ``body_inertia`` (W, B) mat33, body frame about the COM [kg m^2]; derived
      ``body_inv_inertia``; the world inertia R I R^T is derived every step from the pose;
    * ``body_com`` (W, B) vec3, COM in the body frame [m] (``set_body_com``); derived
      ``arrays.shape_reach`` (W, S), each shape's bounding radius about its body's COM (the
      speculative contact margin's lever arm);
    * ``gravity`` (W,) vec3 [m/s^2];
    * ``joint_damping``, ``joint_armature``, ``joint_stiffness``, ``joint_spring_ref``,
      ``joint_target_ke``, ``joint_target_kd``: (W, J) float (see ``Builder.add_joint``);
    * ``arrays.pair_mu`` (W, P) float: the Coulomb coefficient of the contacts of candidate pair
      p (``shape_pairs[p]``) in each world, every solver's contact rows read it
      (``set_pair_friction``; built from the two shapes' frictions by ``Builder.friction_combine``
      or the pair's own).

    MJCF ``<option><flag>``: ``mj_disable_flags`` / ``mj_enable_flags`` hold MuJoCo's
    ``opt.disableflags`` / ``opt.enableflags`` bit masks (mjtDisableBit / mjtEnableBit values,
    also in ``kernels.constants``; 0 for a scene built in code). The importer refuses the flags
    warpphys cannot honour and has already applied the build-time ones to this Model (contact,
    constraint, limit, damper, spring, gravity, filterparent, equality, frictionloss: the rows,
    gains and shapes they switch off; ``warpphys.mjcf.DISABLE_POLICY`` lists every flag). A solver
    reads the rest from here (warmstart: the maximal solvers start from zero impulses) and any
    solver that builds its own rows from the MuJoCo model must honour these masks itself.
    """

    device: wp.context.Device
    world_count: int
    body_count: int
    joint_count: int
    row_count: int  # joint scalar rows per world (limits and drives); contacts' rows follow
    contact_row_start: int  # first contact row (== row_count)
    contact_capacity: int  # default contacts per world the buffer holds (SolverConfig overrides)
    pair_capacity: int  # default broad-phase pairs per world
    pair_slots: np.ndarray  # (P,) most contacts each candidate pair writes (0: no routine)
    sap_axis: int  # axis (0, 1, 2) of the sweep: the initial shapes' widest spread
    constraint_count: int  # joint blocks plus scalar rows per world
    body_names: list
    joint_names: list
    features: Features
    body_static: np.ndarray  # (B,) bool, welded to the world
    joint_type_np: np.ndarray
    joint_parent_np: np.ndarray
    joint_child_np: np.ndarray
    constraint_order_colored: np.ndarray  # (C,) constraint ids by color; a color shares no dynamic body
    color_count: int
    body_q0: np.ndarray  # (B, 7) initial pose
    body_qd0: np.ndarray  # (B, 6) initial twist
    arrays: ModelArrays = field(repr=False)
    gravity: wp.array = field(repr=False)
    body_mass: wp.array = field(repr=False)
    body_inertia: wp.array = field(repr=False)
    body_com: wp.array = field(repr=False)
    body_inv_mass: wp.array = field(repr=False)
    body_inv_inertia: wp.array = field(repr=False)
    timestep: float = 0.002  # suggested dt [s] (from the MJCF option when imported)
    source: str = "<builder>"
    mj_disable_flags: int = 0  # MuJoCo opt.disableflags (mjtDisableBit mask); see the class doc
    mj_enable_flags: int = 0  # MuJoCo opt.enableflags (mjtEnableBit mask)
    # Joint-space tree (warpphys.tree.Tree) for the reduced solver: MJCF models only.
    tree: object = None
    # Why the maximal-coordinate solvers cannot run this model (e.g. bodies with several
    # joints); empty when they can. Solver raises SceneError listing these.
    maximal_unsupported: list = field(default_factory=list)
    # Conformance report of the importer (warpphys.report.ConformanceReport): what each element
    # of an MJCF or USD file became; None for Builder scenes.
    report: object = None
    # Collision shapes (host side until the contact stage lands): see warpphys.shapes.
    shapes: list = field(default_factory=list)
    shape_pairs: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int32))

    # -- allocation ------------------------------------------------------------------------
    def state(self) -> State:
        """A State holding the initial pose and twist of every body in every world."""
        q = np.broadcast_to(self.body_q0, (self.world_count, self.body_count, 7))
        qd = np.broadcast_to(self.body_qd0, (self.world_count, self.body_count, 6))
        state = State(
            body_q=wp.array(np.ascontiguousarray(q), dtype=wp.transform, device=self.device),
            body_qd=wp.array(np.ascontiguousarray(qd), dtype=wp.spatial_vector, device=self.device),
        )
        if self.tree is not None:
            W = self.world_count
            state.joint_q = wp.array(np.ascontiguousarray(np.broadcast_to(self.tree.q0, (W, self.tree.nq))),
                                     dtype=float, device=self.device)
            state.joint_qd = wp.array(np.ascontiguousarray(np.broadcast_to(self.tree.qd0, (W, self.tree.nv))),
                                      dtype=float, device=self.device)
            na = int(getattr(self.tree, "na", 0))
            act0 = self.tree.act0 if na else np.zeros(0)
            state.act = wp.array(np.ascontiguousarray(np.broadcast_to(act0, (W, na)), dtype=np.float32),
                                 dtype=float, device=self.device)
        return state

    def control(self) -> Control:
        """A zeroed Control."""
        w, b, j = self.world_count, self.body_count, max(self.joint_count, 0)
        z = lambda shape, dt: wp.zeros(shape, dtype=dt, device=self.device)  # noqa: E731
        nu = self.tree.nu if self.tree is not None else 0
        nv = self.tree.nv if self.tree is not None else 0
        return Control(
            body_f=z((w, b), wp.spatial_vector),
            joint_f=z((w, j), float),
            joint_target_q=z((w, j), float),
            joint_target_qd=z((w, j), float),
            ctrl=z((w, nu), float),
            dof_f=z((w, nv), float),
        )

    # -- per-world overrides ---------------------------------------------------------------
    def _worlds(self, worlds):
        if worlds is None:
            return slice(None)
        idx = np.atleast_1d(np.asarray(worlds, dtype=np.int64))
        if idx.size and (idx.min() < 0 or idx.max() >= self.world_count):
            raise IndexError(f"world index out of range [0, {self.world_count}): {idx.tolist()}")
        return idx

    def body_index(self, body) -> int:
        if isinstance(body, str):
            if body not in self.body_names:
                raise KeyError(f"no body named {body!r}; bodies: {self.body_names}")
            return self.body_names.index(body)
        return int(body)

    def joint_index(self, joint) -> int:
        if isinstance(joint, str):
            if joint not in self.joint_names:
                raise KeyError(f"no joint named {joint!r}; joints: {self.joint_names}")
            return self.joint_names.index(joint)
        return int(joint)

    def set_gravity(self, gravity, worlds=None) -> None:
        """Set gravity [m/s^2], a 3-vector or (len(worlds), 3), in the given worlds (all if None)."""
        g = self.gravity.numpy()
        g[self._worlds(worlds)] = np.asarray(gravity, dtype=np.float32)
        self.gravity.assign(g)

    def set_body_mass(self, body, mass, worlds=None) -> None:
        """Set the mass [kg] of ``body`` (index or name) in the given worlds; updates the inverse.

        The inertia is left as it is: scale it too (``set_body_inertia``) for a uniform density
        change.
        """
        b = self.body_index(body)
        if self.body_static[b]:
            raise SceneError(f"body {self.body_names[b]!r} is welded to the world; its mass has no effect")
        mass = np.asarray(mass, dtype=np.float64)
        if not np.all(np.isfinite(mass)) or np.any(mass <= 0.0):
            raise SceneError(f"body {self.body_names[b]!r}: mass must be finite and > 0, got {mass}")
        m = self.body_mass.numpy()
        m[self._worlds(worlds), b] = mass
        self.body_mass.assign(m)
        inv = self.body_inv_mass.numpy()
        inv[self._worlds(worlds), b] = 1.0 / mass
        self.body_inv_mass.assign(inv)

    def set_body_inertia(self, body, inertia, worlds=None) -> None:
        """Set the body-frame inertia about the COM [kg m^2] (3x3 or principal 3-vector)."""
        b = self.body_index(body)
        if self.body_static[b]:
            raise SceneError(f"body {self.body_names[b]!r} is welded to the world; its inertia has no effect")
        i = np.asarray(inertia, dtype=np.float64)
        if i.shape[-1:] == (3,) and i.ndim <= 2 and i.shape[-2:] != (3, 3):
            i = np.einsum("...i,ij->...ij", i, np.eye(3))
        check_inertia(i.reshape(-1, 3, 3), f"body {self.body_names[b]!r}")
        arr = self.body_inertia.numpy()
        arr[self._worlds(worlds), b] = i
        self.body_inertia.assign(arr)
        inv = self.body_inv_inertia.numpy()
        inv[self._worlds(worlds), b] = np.linalg.inv(i)
        self.body_inv_inertia.assign(inv)

    def set_body_com(self, body, com, worlds=None) -> None:
        """Set the COM [m] of ``body`` (index or name) in its body frame, a 3-vector or
        (len(worlds), 3), in the given worlds; updates the reach of the body's shapes about it
        (as ``Builder.finalize`` computes it). The inertia about the COM is left as it is."""
        b = self.body_index(body)
        if self.body_static[b]:
            raise SceneError(f"body {self.body_names[b]!r} is welded to the world; its COM has no effect")
        com = np.asarray(com, dtype=np.float64)
        if com.shape[-1:] != (3,) or not np.all(np.isfinite(com)):
            raise SceneError(f"body {self.body_names[b]!r}: com must be finite 3-vector(s), got {com.tolist()}")
        sel = self._worlds(worlds)
        c = self.body_com.numpy().astype(np.float64)
        c[sel, b] = com  # float64 here, as the Builder's reach (so a fresh build agrees)
        self.body_com.assign(c.astype(np.float32))
        from .shapes import shape_radius

        reach = self.arrays.shape_reach.numpy()
        cw = c[sel, b].reshape(-1, 3)
        for k, x in enumerate(self.shapes):
            if x.body == b:
                reach[sel, k] = shape_radius(x) + np.linalg.norm(np.asarray(x.pos, np.float64) - cw, axis=-1)
        self.arrays.shape_reach.assign(reach)

    def set_joint_param(self, name: str, joint, value, worlds=None) -> None:
        """Set a per-world joint parameter (one of ``joint_damping``, ``joint_armature``,
        ``joint_stiffness``, ``joint_spring_ref``, ``joint_target_ke``, ``joint_target_kd``)."""
        if name not in _PER_WORLD_JOINT:
            raise KeyError(f"{name!r} is not a per-world joint parameter; choose from {_PER_WORLD_JOINT}")
        j = self.joint_index(joint)
        if name != "joint_spring_ref" and not self.joint_has_drive(j):
            raise SceneError(
                f"joint {self.joint_names[j]!r} was built without a drive row; pass drive=True (or a"
                f" nonzero damping/armature/stiffness/target gain) when adding it to set {name}"
            )
        value = np.asarray(value, dtype=np.float32)
        if not np.all(np.isfinite(value)) or (name != "joint_spring_ref" and np.any(value < 0.0)):
            raise SceneError(f"joint {self.joint_names[j]!r}: {name} must be finite and >= 0, got {value}")
        arr = getattr(self.arrays, name)
        a = arr.numpy()
        a[self._worlds(worlds), j] = value
        arr.assign(a)

    def pair_index(self, shape_a, shape_b) -> int:
        """Index p of the candidate pair of two shapes (index or name, either order) in
        ``shape_pairs`` / ``arrays.pair_mu``; SceneError if the two never collide."""
        names = [getattr(x, "name", None) for x in self.shapes]

        def index(x):
            if isinstance(x, str):
                if x not in names:
                    raise SceneError(f"{self.source}: no shape named {x!r}")
                return names.index(x)
            return int(x)

        a, b = index(shape_a), index(shape_b)
        hit = np.flatnonzero(((self.shape_pairs[:, 0] == a) & (self.shape_pairs[:, 1] == b))
                             | ((self.shape_pairs[:, 0] == b) & (self.shape_pairs[:, 1] == a)))
        if hit.size == 0:
            raise SceneError(f"{self.source}: shapes {shape_a!r} and {shape_b!r} are not a candidate contact pair"
                             " (filtered by contype / conaffinity, exclusions or the same body)")
        return int(hit[0])

    def set_pair_friction(self, shape_a, shape_b, mu, worlds=None) -> None:
        """Set the Coulomb coefficient of the contacts between two shapes (index or name) in the
        given worlds (all if None): ``arrays.pair_mu[worlds, p]``, read by every solver from the
        next step on (captured graphs included). ``mu`` a float or one per world, finite and >= 0."""
        p = self.pair_index(shape_a, shape_b)
        mu = np.asarray(mu, dtype=np.float64)
        if not np.all(np.isfinite(mu)) or np.any(mu < 0.0):
            raise SceneError(f"{self.source}: pair ({shape_a!r}, {shape_b!r}): friction must be finite and >= 0,"
                             f" got {mu}")
        a = self.arrays.pair_mu.numpy()
        a[self._worlds(worlds), p] = mu
        self.arrays.pair_mu.assign(a)

    def set_heightfield(self, shape, data) -> None:
        """Replace the (nrow, ncol) elevation grid, in [0, 1] (MuJoCo's hfield_data; height = size
        z times it), of heightfield shape ``shape`` (index or name) in every world, from the next
        step on (warpphys.heightfield.set_heightfield)."""
        from .heightfield import set_heightfield

        set_heightfield(self, shape, data)

    def joint_has_drive(self, j: int) -> bool:
        return bool(self.arrays.joint_drive.numpy()[j])


def check_inertia(inertia: np.ndarray, what: str) -> None:
    """Raise SceneError unless every 3x3 in ``inertia`` is symmetric positive definite and obeys
    the triangle inequality of principal moments."""
    for i in inertia:
        if not np.all(np.isfinite(i)):
            raise SceneError(f"{what}: inertia is not finite: {i.tolist()}")
        if not np.allclose(i, i.T, atol=1e-9 * max(1.0, np.abs(i).max())):
            raise SceneError(f"{what}: inertia is not symmetric: {i.tolist()}")
        ev = np.linalg.eigvalsh(i)
        if ev[0] <= 0.0:
            raise SceneError(f"{what}: inertia must be positive definite, principal moments {ev.tolist()}")
        if ev[0] + ev[1] < ev[2] * (1.0 - 1e-6):
            raise SceneError(f"{what}: principal moments {ev.tolist()} violate the triangle inequality")
