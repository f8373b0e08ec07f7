"""Builder: collect bodies and joints on the host, then ``finalize`` into a Model replicated over
``world_count`` worlds. Every input is checked here, so kernels never see a bad value."""

from __future__ import annotations

from dataclasses import dataclass

import warnings

import numpy as np
import warp as wp

from .errors import SceneError
from .kernels import constants as kc
from .kernels.arrays import ModelArrays, vec5
from .kernels.narrow_phase import PAIR_SLOTS
from .hull import convex_hull
from .shapes import Shape, candidate_pairs, check_shape, pair_types, rigid_groups, shape_radius
from .types import Features, FrictionCombine, JointType, Model, ShapeType, check_inertia


def _vec(value, n: int, what: str) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64).reshape(-1)
    if a.shape != (n,):
        raise SceneError(f"{what}: expected {n} numbers, got {np.asarray(value).tolist()}")
    if not np.all(np.isfinite(a)):
        raise SceneError(f"{what}: value is not finite: {a.tolist()}")
    return a


def _quat(value, what: str) -> np.ndarray:
    q = _vec(value, 4, what)
    n = np.linalg.norm(q)
    if n < 1e-9:
        raise SceneError(f"{what}: quaternion (x, y, z, w) has zero norm")
    return q / n


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (x, y, z, w) quaternions (host-side, float64)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ])


def quat_conj(q: np.ndarray) -> np.ndarray:
    return np.array([-q[0], -q[1], -q[2], q[3]])


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    return quat_mul(quat_mul(q, np.array([v[0], v[1], v[2], 0.0])), quat_conj(q))[:3]


def xform_mul(a, b):
    """Compose transforms given as (p, q): a * b."""
    return a[0] + quat_rotate(a[1], b[0]), quat_mul(a[1], b[1])


def xform_inv(a):
    qi = quat_conj(a[1])
    return -quat_rotate(qi, a[0]), qi


@dataclass
class _Body:
    name: str
    mass: float
    inertia: np.ndarray
    com: np.ndarray
    pos: np.ndarray
    quat: np.ndarray
    lin_vel: np.ndarray
    ang_vel: np.ndarray
    static: bool


@dataclass
class _Joint:
    name: str
    type: JointType
    parent: int
    child: int
    X_p: tuple
    X_c: tuple
    axis: np.ndarray
    limited: bool
    lower: float
    upper: float
    damping: float
    armature: float
    stiffness: float
    spring_ref: float
    target_ke: float
    target_kd: float
    drive: bool


class Builder:
    """Collects one template world; ``finalize`` replicates it.

    Bodies are free unless a joint attaches them to a parent (or they are ``static``, welded to
    the world). Each body is the child of at most one joint.
    """

    def __init__(self):
        self.bodies: list[_Body] = []
        self.joints: list[_Joint] = []
        self.shapes: list[Shape] = []
        self.exclusions: set = set()  # frozensets of two body indices (-1: world)
        self.contact_pairs: list = []  # explicit (shape, shape) pairs
        self.filter_parent = True
        self.gravity = np.array([0.0, 0.0, -9.81])
        self.timestep = 0.002
        self.source = "<builder>"
        # MuJoCo's opt.disableflags / enableflags (mjtDisableBit / mjtEnableBit masks) of an
        # imported model, passed to Model for the solvers (see Model.mj_disable_flags).
        self.mj_disable_flags = 0
        self.mj_enable_flags = 0
        # (parent, child) body links the maximal joints do not represent (MJCF bodies with
        # several joints): used for parent-child contact filtering only.
        self.tree_links: list = []
        # A pair's Coulomb coefficient from its shapes' (FrictionCombine), and explicit ones.
        self.friction_combine = FrictionCombine.GEOMETRIC_MEAN
        self.pair_friction: dict = {}
        # MuJoCo soft-contact parameters (the reduced solver's contact rows): per shape
        # (solref, solimp, solmix) and per explicit pair; MuJoCo's defaults otherwise.
        self.shape_solref: dict = {}
        self.shape_solimp: dict = {}
        self.shape_solmix: dict = {}
        self.pair_soft: dict = {}  # frozenset(shape a, shape b) -> (solref, solimp)
        # MuJoCo's contact dimensionality: a pair's contacts take the larger condim of its two
        # geoms (or its <pair>'s); the reduced solver's normal compliance follows it.
        self.shape_condim: dict = {}  # shape -> condim (default 3)
        self.pair_condim: dict = {}  # frozenset(shape a, shape b) -> condim
        self.body_invweight = None  # (B,) MuJoCo body_invweight0[:, 0]; None: 1 / mass
        self.maximal_unsupported: list = []
        # Joint-space tree dimensions of an imported MJCF model (warpphys.memory.TreeDims, set by
        # the loader before finalize) so the memory plan counts the tree's arrays too.
        self.tree_dims = None

    # -- bodies ----------------------------------------------------------------------------
    def add_body(self, mass: float = 1.0, inertia=(1.0, 1.0, 1.0), com=(0.0, 0.0, 0.0),
                 pos=(0.0, 0.0, 0.0), quat=(0.0, 0.0, 0.0, 1.0), lin_vel=(0.0, 0.0, 0.0),
                 ang_vel=(0.0, 0.0, 0.0), name: str | None = None, static: bool = False) -> int:
        """Add a rigid body; returns its index.

        Args:
            mass: [kg], finite and > 0 (ignored for static bodies).
            inertia: about the COM in the body frame [kg m^2]: 3 principal moments or a 3x3.
            com: COM in the body frame [m].
            pos, quat: initial world pose of the body frame; quaternion (x, y, z, w).
            lin_vel: initial COM velocity [m/s]; ang_vel: angular velocity [rad/s], world frame.
            static: weld the body to the world (infinite mass, never moves).
        """
        name = name or f"body{len(self.bodies)}"
        what = f"body {name!r}"
        mass = float(mass)
        inertia = np.asarray(inertia, dtype=np.float64)
        if inertia.shape == (3,):
            inertia = np.diag(inertia)
        if inertia.shape != (3, 3):
            raise SceneError(f"{what}: inertia must be 3 principal moments or 3x3, got shape {inertia.shape}")
        if not static:
            if not np.isfinite(mass) or mass <= 0.0:
                raise SceneError(f"{what}: mass must be finite and > 0, got {mass}")
            check_inertia(inertia[None], what)
        self.bodies.append(_Body(
            name=name, mass=mass, inertia=inertia, com=_vec(com, 3, f"{what} com"),
            pos=_vec(pos, 3, f"{what} pos"), quat=_quat(quat, f"{what} quat"),
            lin_vel=_vec(lin_vel, 3, f"{what} lin_vel"), ang_vel=_vec(ang_vel, 3, f"{what} ang_vel"),
            static=bool(static),
        ))
        return len(self.bodies) - 1

    # -- joints ----------------------------------------------------------------------------
    def add_joint(self, type: JointType, parent: int, child: int, child_xform=None, parent_xform=None,
                  axis=(0.0, 0.0, 1.0), limit=None, damping: float = 0.0, armature: float = 0.0,
                  stiffness: float = 0.0, spring_ref: float = 0.0, target_ke: float = 0.0,
                  target_kd: float = 0.0, drive: bool = False, name: str | None = None) -> int:
        """Join ``child`` to ``parent`` (-1 = world); returns the joint index.

        Args:
            child_xform: joint frame in the child body frame, (pos, quat xyzw); identity if None.
            parent_xform: joint frame in the parent frame; if None it is taken from the initial
                poses so that both frames coincide (joint coordinate 0 at the initial pose).
            axis: hinge / slide axis in the joint frame (normalized here).
            limit: (lower, upper) of the hinge angle [rad] or slide offset [m]; None = unlimited.
                Hinge limits must lie within (-pi, pi].
            damping [N m s/rad or N s/m], armature [kg m^2 or kg], stiffness [N m/rad or N/m]
                with rest position ``spring_ref``, and the PD gains ``target_ke`` / ``target_kd``
                toward Control.joint_target_q / joint_target_qd are solved implicitly in one
                drive row (hinge and slide). ``drive=True`` keeps the row even when all are 0, so
                they can be set per world after finalize.
        """
        name = name or f"joint{len(self.joints)}"
        try:
            type = JointType(type)
        except ValueError:
            raise SceneError(f"joint {name!r}: joint type {type!r} is not supported; supported: "
                             + ", ".join(t.name.lower() for t in JointType)) from None
        what = f"joint {name!r}"
        nb = len(self.bodies)
        if not (0 <= child < nb):
            raise SceneError(f"{what}: child body index {child} out of range [0, {nb})")
        if not (-1 <= parent < nb) or parent == child:
            raise SceneError(f"{what}: parent body index {parent} invalid for child {child}")
        if self.bodies[child].static:
            raise SceneError(f"{what}: child body {self.bodies[child].name!r} is static")
        for other in self.joints:
            if other.child == child:
                raise SceneError(
                    f"{what}: body {self.bodies[child].name!r} already has joint {other.name!r};"
                    " one joint per body is supported")
        if child_xform is None:
            child_xform = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
        X_c = (_vec(child_xform[0], 3, f"{what} child pos"), _quat(child_xform[1], f"{what} child quat"))
        if parent_xform is None:
            cb = self.bodies[child]
            world_joint = xform_mul((cb.pos, cb.quat), X_c)
            if parent >= 0:
                pb = self.bodies[parent]
                X_p = xform_mul(xform_inv((pb.pos, pb.quat)), world_joint)
            else:
                X_p = world_joint
        else:
            X_p = (_vec(parent_xform[0], 3, f"{what} parent pos"), _quat(parent_xform[1], f"{what} parent quat"))
        axis = _vec(axis, 3, f"{what} axis")
        if np.linalg.norm(axis) < 1e-9:
            raise SceneError(f"{what}: axis has zero length")
        axis = axis / np.linalg.norm(axis)
        scalar = type in (JointType.HINGE, JointType.SLIDE)
        gains = dict(damping=damping, armature=armature, stiffness=stiffness, target_ke=target_ke,
                     target_kd=target_kd)
        for k, v in gains.items():
            if not np.isfinite(v) or v < 0.0:
                raise SceneError(f"{what}: {k} must be finite and >= 0, got {v}")
        has_gain = any(v > 0.0 for v in gains.values())
        if (has_gain or drive) and not scalar:
            raise SceneError(f"{what}: damping, armature, stiffness and drives are supported on hinge and"
                             f" slide joints, not {type.name.lower()}")
        lower, upper = -np.inf, np.inf
        if limit is not None:
            if not scalar:
                raise SceneError(f"{what}: limits are supported on hinge and slide joints, not {type.name.lower()}")
            lower, upper = float(limit[0]), float(limit[1])
            if not (np.isfinite(lower) and np.isfinite(upper) and lower < upper):
                raise SceneError(f"{what}: limit must be finite with lower < upper, got {limit}")
            if type == JointType.HINGE and (lower < -np.pi or upper > np.pi):
                raise SceneError(f"{what}: hinge limit {limit} outside [-pi, pi] (relative to the"
                                 " reference pose) is not supported")
        self.joints.append(_Joint(
            name=name, type=type, parent=int(parent), child=int(child), X_p=X_p, X_c=X_c, axis=axis,
            limited=limit is not None, lower=lower, upper=upper, damping=float(damping),
            armature=float(armature), stiffness=float(stiffness), spring_ref=float(spring_ref),
            target_ke=float(target_ke), target_kd=float(target_kd), drive=bool(drive or has_gain),
        ))
        return len(self.joints) - 1

    def add_joint_hinge(self, parent, child, axis=(0.0, 0.0, 1.0), **kw) -> int:
        return self.add_joint(JointType.HINGE, parent, child, axis=axis, **kw)

    def add_joint_slide(self, parent, child, axis=(1.0, 0.0, 0.0), **kw) -> int:
        return self.add_joint(JointType.SLIDE, parent, child, axis=axis, **kw)

    def add_joint_ball(self, parent, child, **kw) -> int:
        return self.add_joint(JointType.BALL, parent, child, **kw)

    def add_joint_fixed(self, parent, child, **kw) -> int:
        return self.add_joint(JointType.FIXED, parent, child, **kw)

    def add_joint_free(self, child, name=None) -> int:
        """Mark ``child`` as a floating base (no rows; kept so joint lists match MJCF)."""
        return self.add_joint(JointType.FREE, -1, child, name=name)

    # -- shapes ----------------------------------------------------------------------------
    def add_shape(self, type: ShapeType, body: int = -1, pos=(0.0, 0.0, 0.0), quat=(0.0, 0.0, 0.0, 1.0),
                  size=(0.0, 0.0, 0.0), friction: float = 1.0, restitution: float = 0.0,
                  collision_type: int = 1, collision_affinity: int = 1, vertices=None,
                  name: str | None = None, margin: float = 0.0) -> int:
        """Attach a collision shape to ``body`` (-1: the world); returns the shape index.

        Args:
            type: ShapeType. size [m]: sphere (radius,), capsule / cylinder (radius, half length
                along local z), box (half extents x, y, z); planes (normal = local z) and hulls
                (``vertices`` (N, 3) in the shape frame) take none.
            pos, quat: shape frame in the body frame; quaternion (x, y, z, w).
            friction: Coulomb coefficient; restitution: normal restitution in [0, 1].
            collision_type, collision_affinity: bit sets; two shapes may touch when
                (type_a & affinity_b) or (type_b & affinity_a) (MuJoCo contype/conaffinity).
            margin: [m] >= 0, the contact surface lies this far outside the shape: a pair rests
                with its shapes margin_a + margin_b apart (MuJoCo's geom margin).
        """
        name = name or f"shape{len(self.shapes)}"
        what = f"shape {name!r}"
        try:
            type = ShapeType(type)
        except ValueError:
            raise SceneError(f"{what}: shape type {type!r} is not supported; supported: "
                             + ", ".join(t.name.lower() for t in ShapeType)) from None
        if not (-1 <= int(body) < len(self.bodies)):
            raise SceneError(f"{what}: body index {body} out of range [-1, {len(self.bodies)})")
        size = np.asarray(size, dtype=np.float64).reshape(-1)
        size = np.concatenate([size, np.zeros(max(0, 3 - size.size))])[:3]
        verts = None if vertices is None else np.asarray(vertices, dtype=np.float64)
        if not (np.isfinite(margin) and margin >= 0.0):
            raise SceneError(f"{what}: margin must be finite and >= 0, got {margin}")
        shape = Shape(name=name, type=type, body=int(body), pos=_vec(pos, 3, f"{what} pos"),
                      quat=_quat(quat, f"{what} quat"), size=size, friction=float(friction),
                      restitution=float(restitution), collision_type=int(collision_type),
                      collision_affinity=int(collision_affinity), vertices=verts, margin=float(margin))
        check_shape(shape, body < 0 or self.bodies[body].static)
        self.shapes.append(shape)
        return len(self.shapes) - 1

    def add_exclusion(self, body_a: int, body_b: int) -> None:
        """Never collide the shapes of these two bodies (-1: the world)."""
        self.exclusions.add(frozenset((int(body_a), int(body_b))))

    def add_contact_pair(self, shape_a: int, shape_b: int, friction: float | None = None) -> None:
        """Always test these two shapes, whatever the filters say (MuJoCo <pair>); ``friction``
        overrides the pair's Coulomb coefficient (else ``friction_combine`` of the two)."""
        self.contact_pairs.append((int(shape_a), int(shape_b)))
        if friction is not None:
            if not (np.isfinite(friction) and friction >= 0.0):
                raise SceneError(f"contact pair ({shape_a}, {shape_b}): friction must be finite and >= 0,"
                                 f" got {friction}")
            self.pair_friction[frozenset((int(shape_a), int(shape_b)))] = float(friction)

    # -- finalize --------------------------------------------------------------------------
    def finalize(self, world_count: int = 1, device=None) -> Model:
        """Replicate the template into ``world_count`` worlds on ``device`` (default: Warp's)."""
        if int(world_count) < 1:
            raise SceneError(f"world_count must be >= 1, got {world_count}")
        if not self.bodies:
            raise SceneError(f"{self.source}: the scene has no bodies")
        g = _vec(self.gravity, 3, "gravity")
        device = wp.get_device(device)
        W, B, J = int(world_count), len(self.bodies), len(self.joints)

        static = np.array([b.static for b in self.bodies])
        mass = np.array([0.0 if b.static else b.mass for b in self.bodies])
        inertia = np.stack([b.inertia for b in self.bodies])
        inv_mass = np.where(static, 0.0, 1.0 / np.where(static, 1.0, mass))
        inv_inertia = np.stack([np.zeros((3, 3)) if b.static else np.linalg.inv(b.inertia) for b in self.bodies])
        com = np.stack([b.com for b in self.bodies])

        # Constraints: joint j's equality block has id j; its scalar rows (limit, then drive)
        # have ids J + r.
        row_start, order, bodies_of = [], [], {}
        R = 0
        for j, jt in enumerate(self.joints):
            row_start.append(R)
            dyn = tuple(x for x in (jt.parent, jt.child) if x >= 0 and not static[x])
            if kc.JOINT_BASE_ROWS[int(jt.type)] > 0:
                order.append(j)
                bodies_of[j] = dyn
            for _ in range(int(jt.limited) + int(jt.drive)):
                order.append(J + R)
                bodies_of[J + R] = dyn
                R += 1
        parent_of = np.full(B, -1, dtype=np.int64)
        for jt in self.joints:
            parent_of[jt.child] = jt.parent
        for parent, child in self.tree_links:
            parent_of[child] = parent
        groups = rigid_groups(B, static, [(jt.parent, jt.child) for jt in self.joints
                                          if jt.type == JointType.FIXED])
        pairs = candidate_pairs(self.shapes, parent_of, groups, self.exclusions, self.contact_pairs,
                                self.filter_parent)
        # Contacts are found each step (broad phase) among the candidate pairs of a type with a
        # routine; each pair writes up to PAIR_SLOTS contacts into the world's contact buffer.
        present = pair_types(self.shapes, pairs)
        contact_types = tuple(sorted((int(a), int(b)) for a, b in present if (int(a), int(b)) in PAIR_SLOTS))
        missing = sorted(f"{a.name.lower()}-{b.name.lower()}" for a, b in present
                         if (int(a), int(b)) not in PAIR_SLOTS)
        if missing:
            warnings.warn(f"{self.source}: no contact routine yet for shape pairs " + ", ".join(missing)
                          + "; those pairs are ignored", stacklevel=2)
        S, P = len(self.shapes), len(pairs)
        # Per-pair tables from (type a, type b) lookups: the routine index and slot count of each
        # pair type, -1 / 0 where no routine exists.
        stype = np.array([int(x.type) for x in self.shapes], dtype=np.int64).reshape(S)
        nt = max(int(t) for t in ShapeType) + 1
        kind_of, slots_of = np.full(nt * nt, -1, dtype=np.int32), np.zeros(nt * nt, dtype=np.int64)
        for c, (a, b) in enumerate(contact_types):
            kind_of[a * nt + b], slots_of[a * nt + b] = c, PAIR_SLOTS[(a, b)]
        pa, pb = pairs[:, 0].astype(np.int64), pairs[:, 1].astype(np.int64)
        code = stype[pa] * nt + stype[pb]
        pair_kind, pair_slots = kind_of[code], slots_of[code]
        pair_lookup = np.full(S * S, -1, dtype=np.int32)
        pair_lookup[pa * S + pb] = pair_lookup[pb * S + pa] = np.arange(P, dtype=np.int32)
        is_plane = stype[pa] == int(ShapeType.PLANE)
        routed = pair_kind >= 0
        plane_pairs = np.nonzero(routed & is_plane)[0].astype(np.int32)
        bounded_pairs = np.nonzero(routed & ~is_plane)[0].astype(np.int32)
        sap_shapes = np.flatnonzero(np.bincount(pairs[bounded_pairs].reshape(-1), minlength=S)).astype(np.int32)
        # Default buffers: at most pair_capacity pairs overlap in a step (every candidate pair,
        # capped at 12 per shape: a dense pack of equal spheres has 12 neighbors, so about 6
        # pairs per shape touch and the rest of the 12 only overlap by AABB), and those write at
        # most the contacts of the pair_capacity pairs with the most slots.
        pair_capacity = int(min(routed.sum(), 12 * max(len(sap_shapes), 1) + len(plane_pairs)))
        contact_capacity = int(np.sort(pair_slots[routed])[::-1][:pair_capacity].sum())
        # Memory is planned, not discovered: refuse a world count whose arrays (model, one State
        # and Control, the default solver's scratch and contact buffers) cannot fit, before any
        # per-world array exists (warpphys/memory.py).
        from .memory import check_builder

        check_builder(self, W, device, B, J, S, P, len(sap_shapes), R, contact_capacity, pair_capacity)

        color, color_count = _color([bodies_of[c] for c in order], B)
        colored = [order[i] for i in np.argsort(color, kind="stable")]
        # Joint constraints on each dynamic body (the Jacobi weight adds the contacts each step).
        on_body = np.zeros(B, dtype=np.int64)
        for c in order:
            for x in bodies_of[c]:
                on_body[x] += 1

        def per_world(a, dtype):
            a = np.ascontiguousarray(np.broadcast_to(a, (W,) + a.shape), dtype=np.float32)
            return wp.array(a, dtype=dtype, device=device)

        def shared(a, dtype):
            return wp.array(np.asarray(a), dtype=dtype, device=device)

        def xf(t):
            return np.concatenate([t[0], t[1]])

        jattr = lambda name: np.array([getattr(j, name) for j in self.joints], dtype=np.float32).reshape(J)  # noqa: E731
        m = ModelArrays()
        m.body_inv_mass = per_world(inv_mass, float)
        m.body_inertia = per_world(inertia, wp.mat33)
        m.body_inv_inertia = per_world(inv_inertia, wp.mat33)
        m.body_com = per_world(com, wp.vec3)
        m.gravity = per_world(g, wp.vec3)
        m.joint_type = shared(np.array([int(j.type) for j in self.joints], np.int32).reshape(J), int)
        m.joint_parent = shared(np.array([j.parent for j in self.joints], np.int32).reshape(J), int)
        m.joint_child = shared(np.array([j.child for j in self.joints], np.int32).reshape(J), int)
        m.joint_X_p = shared(np.array([xf(j.X_p) for j in self.joints], np.float32).reshape(J, 7), wp.transform)
        m.joint_X_c = shared(np.array([xf(j.X_c) for j in self.joints], np.float32).reshape(J, 7), wp.transform)
        m.joint_axis = shared(np.array([j.axis for j in self.joints], np.float32).reshape(J, 3), wp.vec3)
        m.joint_limited = shared(np.array([int(j.limited) for j in self.joints], np.int32).reshape(J), int)
        m.joint_lower = shared(np.where(np.isfinite(jattr("lower")), jattr("lower"), 0.0).astype(np.float32), float)
        m.joint_upper = shared(np.where(np.isfinite(jattr("upper")), jattr("upper"), 0.0).astype(np.float32), float)
        m.joint_drive = shared(np.array([int(j.drive) for j in self.joints], np.int32).reshape(J), int)
        m.joint_row_start = shared(np.array(row_start, np.int32).reshape(J), int)
        for name in ("stiffness", "spring_ref", "damping", "armature", "target_ke", "target_kd"):
            setattr(m, f"joint_{name}", per_world(jattr(name), float))
        # PGS order: the joint blocks root to leaf, then the scalar rows in joint order (grouping
        # the two kinds measured 6% faster than interleaving them: the sweep's branch on the
        # kind becomes predictable). The colored-GS solver swaps in its own order.
        m.sweep_order = shared(np.array(sorted(order, key=lambda c: c >= J), np.int32), int)
        sh = self.shapes
        m.shape_body = shared(np.array([x.body for x in sh], np.int32), int)
        m.shape_X = shared(np.array([np.concatenate([x.pos, x.quat]) for x in sh], np.float32).reshape(-1, 7), wp.transform)
        m.shape_size = shared(np.array([x.size for x in sh], np.float32).reshape(-1, 3), wp.vec3)
        m.shape_friction = shared(np.array([x.friction for x in sh], np.float32), float)
        m.shape_inflate = shared(np.array([x.margin for x in sh], np.float32), float)
        m.shape_restitution = shared(np.array([x.restitution for x in sh], np.float32), float)
        m.shape_type = shared(np.array([int(x.type) for x in sh], np.int32), int)
        m.shape_radius = shared(np.array([shape_radius(x) for x in sh], np.float32), float)
        m.shape_reach = per_world(np.array([shape_radius(x) + (0.0 if x.body < 0 else float(
            np.linalg.norm(x.pos - self.bodies[x.body].com))) for x in sh], np.float32), float)
        hv, vs, vc, fp, fs, fc, fvs, fvc, fv = [], [], [], [], [], [], [], [], []
        hulls: dict = {}  # one hull per distinct vertex set (a scene repeats its meshes)
        for x in sh:
            vs.append(len(hv))
            fs.append(len(fp))
            if x.type == ShapeType.HULL:
                v = np.ascontiguousarray(x.vertices, dtype=np.float64)
                hkey = (v.shape, v.tobytes())
                if hkey not in hulls:
                    hulls[hkey] = convex_hull(v, f"{self.source}: shape {x.name!r}")
                h = hulls[hkey]
                base = len(hv)
                hv.extend(h.vertices)
                for loop, plane in zip(h.faces, h.planes):
                    fp.append(plane)
                    fvs.append(len(fv))
                    fvc.append(len(loop))
                    fv.extend(base + i for i in loop)
            vc.append(len(hv) - vs[-1])
            fc.append(len(fp) - fs[-1])
        m.shape_center = shared(np.array([x.vertices.mean(axis=0) if x.type == ShapeType.HULL else np.zeros(3)
                                          for x in sh], np.float32).reshape(-1, 3), wp.vec3)
        m.shape_vert_start = shared(np.array(vs, np.int32), int)
        m.shape_vert_count = shared(np.array(vc, np.int32), int)
        m.hull_vert = shared(np.array(hv, np.float32).reshape(-1, 3), wp.vec3)
        m.shape_face_start = shared(np.array(fs, np.int32), int)
        m.shape_face_count = shared(np.array(fc, np.int32), int)
        m.face_plane = shared(np.array(fp, np.float32).reshape(-1, 4), wp.vec4)
        m.face_vert_start = shared(np.array(fvs, np.int32), int)
        m.face_vert_count = shared(np.array(fvc, np.int32), int)
        m.face_vert = shared(np.array(fv, np.int32), int)
        m.pair_a = shared(pairs[:, 0].astype(np.int32), int)
        m.pair_b = shared(pairs[:, 1].astype(np.int32), int)
        m.pair_kind = shared(pair_kind, int)
        mu_s = np.array([x.friction for x in sh], np.float64).reshape(-1)
        mu_a, mu_b = mu_s[pairs[:, 0]] if len(pairs) else mu_s[:0], mu_s[pairs[:, 1]] if len(pairs) else mu_s[:0]
        pair_mu = np.maximum(mu_a, mu_b) if self.friction_combine == FrictionCombine.MAX else np.sqrt(mu_a * mu_b)
        for key, mu in self.pair_friction.items():
            i, j = sorted(key)
            if pair_lookup[i * S + j] >= 0:
                pair_mu[pair_lookup[i * S + j]] = mu
        m.pair_mu = per_world(pair_mu.astype(np.float32), float)  # (W, P): randomizable per world
        ref0, imp0 = (0.02, 1.0), (0.9, 0.95, 0.001, 0.5, 2.0)  # MuJoCo's defaults
        sref = np.array([self.shape_solref.get(k, ref0) for k in range(S)], np.float64).reshape(S, 2)
        simp = np.array([self.shape_solimp.get(k, imp0) for k in range(S)], np.float64).reshape(S, 5)
        smix = np.array([self.shape_solmix.get(k, 1.0) for k in range(S)], np.float64).reshape(S)
        # MuJoCo mixes by solmix weight (equal weights: the mean).
        tot = smix[pa] + smix[pb]
        wa = np.where(tot > 0, smix[pa] / np.where(tot > 0, tot, 1.0), 0.5)[:, None]
        pair_ref = wa * sref[pa] + (1.0 - wa) * sref[pb]
        pair_imp = wa * simp[pa] + (1.0 - wa) * simp[pb]
        for key, (ref, imp) in self.pair_soft.items():
            i, j = sorted(key)
            if pair_lookup[i * S + j] >= 0:
                pair_ref[pair_lookup[i * S + j]], pair_imp[pair_lookup[i * S + j]] = ref, imp
        cd = np.array([self.shape_condim.get(k, 3) for k in range(S)], np.int64)
        pair_cd = np.maximum(cd[pa], cd[pb]) if len(pa) else np.zeros(0, np.int64)
        for key, c in self.pair_condim.items():
            i, j = sorted(key)
            if pair_lookup[i * S + j] >= 0:
                pair_cd[pair_lookup[i * S + j]] = c
        m.pair_edges = shared((2 * (pair_cd - 1)).astype(np.float32), float)
        m.pair_solref = shared(pair_ref.astype(np.float32).reshape(-1, 2), wp.vec2)
        m.pair_solimp = shared(pair_imp.astype(np.float32).reshape(-1, 5), vec5)
        invw = (np.asarray(self.body_invweight, np.float64) if self.body_invweight is not None
                else np.where(static, 0.0, 1.0 / np.where(static, 1.0, mass)))
        m.body_invweight = shared(invw.astype(np.float32).reshape(B), float)
        m.plane_pairs = shared(plane_pairs, int)
        m.bounded_pairs = shared(bounded_pairs, int)
        m.pair_lookup = shared(pair_lookup, int)
        m.sap_shapes = shared(sap_shapes, int)
        m.body_joint_load = shared(on_body.astype(np.int32), int)

        features = Features(
            joint_types=tuple(sorted({int(j.type) for j in self.joints})),
            has_limit=any(j.limited for j in self.joints),
            has_drive=any(j.drive for j in self.joints),
            pair_types=tuple(sorted(present)),
            contact_types=contact_types,
            has_plane_pairs=len(plane_pairs) > 0,
            has_bounded_pairs=len(bounded_pairs) > 0,
        )
        body_q0 = np.stack([np.concatenate([b.pos, b.quat]) for b in self.bodies])
        body_qd0 = np.stack([np.concatenate([b.lin_vel, b.ang_vel]) for b in self.bodies])
        body_qd0[static] = 0.0
        # Sweep axis: the widest spread of the bounded shapes' initial centers (a stack sorts
        # along its height, where only neighbors overlap).
        sap_body = np.array([sh[i].body for i in sap_shapes], dtype=np.int64).reshape(-1)
        centers = np.array([sh[i].pos for i in sap_shapes], dtype=np.float64).reshape(-1, 3)
        on = sap_body >= 0
        centers[on] = _apply(body_q0[sap_body[on]], centers[on])
        sap_axis = int(np.argmax(centers.var(axis=0))) if len(centers) > 1 else 0
        return Model(
            device=device, world_count=W, body_count=B, joint_count=J, row_count=R,
            contact_row_start=R, contact_capacity=contact_capacity, pair_capacity=pair_capacity,
            pair_slots=pair_slots, sap_axis=sap_axis,
            constraint_count=len(order),
            body_names=[b.name for b in self.bodies], joint_names=[j.name for j in self.joints],
            features=features, body_static=static,
            joint_type_np=np.array([int(j.type) for j in self.joints], np.int32),
            joint_parent_np=np.array([j.parent for j in self.joints], np.int32),
            joint_child_np=np.array([j.child for j in self.joints], np.int32),
            constraint_order_colored=np.array(colored, np.int32), color_count=color_count,
            body_q0=body_q0, body_qd0=body_qd0, arrays=m, gravity=m.gravity,
            body_mass=per_world(mass, float), body_inertia=m.body_inertia, body_com=m.body_com,
            body_inv_mass=m.body_inv_mass, body_inv_inertia=m.body_inv_inertia,
            timestep=float(self.timestep), source=self.source,
            mj_disable_flags=int(self.mj_disable_flags), mj_enable_flags=int(self.mj_enable_flags),
            maximal_unsupported=list(self.maximal_unsupported),
            shapes=list(self.shapes), shape_pairs=pairs,
        )


def _apply(pose: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Points of body frames in world coordinates: pose (..., 7) position [m], quaternion xyzw;
    point (..., 3) in the body frame [m]."""
    u, w = pose[..., 3:6], pose[..., 6:7]
    return pose[..., :3] + point + 2.0 * np.cross(u, np.cross(u, point) + w * point)


def _color(constraint_bodies: list, body_count: int):
    """Greedy coloring: a constraint takes the lowest color none of its dynamic bodies has yet."""
    used = [set() for _ in range(body_count)]
    color = np.zeros(len(constraint_bodies), dtype=np.int32)
    for r, bodies in enumerate(constraint_bodies):
        c = 0
        while any(c in used[b] for b in bodies):
            c += 1
        color[r] = c
        for b in bodies:
            used[b].add(c)
    return color, int(color.max()) + 1 if len(color) else 0
