"""USD import through usd-core's ``pxr.UsdPhysics``, with a conformance report.

``load_usd(path)`` reads a stage's physics into a Builder and returns the Model and a
``ConformanceReport`` listing every physics-schema attribute and applied API schema on the stage
(UsdPhysics, PhysxSchema, Newton's, MuJoCo's ``mjc:``) as honoured, converted (how) or ignored
(why).

Mapping (the engine's convention is MuJoCo's: Z up, SI units, quaternions x, y, z, w):

* Stage: lengths are scaled by ``metersPerUnit`` (USD's fallback when unauthored is 0.01, as
  UsdGeom defines it), masses by ``kilogramsPerUnit``; a Y-up stage is rotated +90 degrees about
  x into Z up. Gravity: the first PhysicsScene's direction and magnitude; 9.81 m/s^2 along -up
  when unauthored or when there is no scene prim.
* Bodies: every prim with RigidBodyAPI is one body named by its prim path; its frame is the
  prim's world transform with the scale removed (polar decomposition). ``rigidBodyEnabled =
  false`` makes it static; so does ``kinematicEnabled`` (the engine has no kinematic bodies: the
  body stays at its initial pose; reported as converted). Initial ``velocity`` (COM, world) and
  ``angularVelocity`` (degrees/s, world) as PhysX reads them. Mass, COM and inertia follow the
  UsdPhysics rules as usd-core implements them (``RigidBodyAPI.ComputeMassProperties``: body mass
  over collider masses over densities, collider density over body density over the bound
  material's, 1000 kg/m^3 by default) from each collider's exact volume and inertia.
* Colliders: CollisionAPI on Cube, Sphere, Capsule, Cylinder (any ``axis``), Plane and Mesh (the
  convex hull of its points; approximations other than convexHull are converted to it). The full
  transform stack comes from ``UsdGeom.XformCache``; scale is baked into sizes (a scale a shape
  cannot take, like a non-uniform one on a sphere, is an error naming the prim). Instance proxies
  are traversed; ``over`` prims compose as USD composes them (an ``over`` with no ``def`` is not
  part of the scene and is reported).
* Joints (``Coordinates.MAXIMAL``; ``REDUCED`` compiles them with MuJoCo instead, see
  ``warpphys.usd_articulation``): Revolute -> hinge, Prismatic -> slide, Spherical -> ball,
  Fixed -> fixed (a body fixed to the world becomes static), a generic PhysicsJoint (D6) by its
  LimitAPI axes (locked when low > high): all locked -> fixed, one rotation or translation free ->
  hinge or slide, three rotations free -> ball, nothing locked -> no constraint; other
  combinations are an error (the reduced path runs them). Joint frames from
  ``localPos0/1`` (in the body's scaled local space) and ``localRot0/1``. The joints form a tree
  rooted at the world (or at a floating base: the ArticulationRootAPI body of a component, else
  its first body); a joint whose body1 is the tree parent is flipped (its coordinate changes
  sign) and a joint that closes a loop is ignored (reported). DriveAPI stiffness / damping ->
  target_ke / target_kd; targets are returned in ``report.joint_targets`` (the engine reads them
  from ``Control``).
* Materials bound with ``material:binding:physics``: the engine has one Coulomb coefficient and
  uses ``dynamicFriction``; restitution as authored; density in the mass rules. Colliders without a
  physics material get friction 1.0 (MuJoCo's and the engine's default), restitution 0.
* Filtering: FilteredPairsAPI -> body exclusions; CollisionGroup (``colliders`` collection,
  ``filteredGroups``, ``invertFilteredGroups``, ``mergeGroup``) -> body exclusions plus explicit
  shape pairs where a body pair is only partly filtered; joints filter their two bodies unless
  ``collisionEnabled``.
"""

from __future__ import annotations

import enum
import math
import os
from collections import deque

import numpy as np

from .builder import Builder
from .errors import SceneError
from .report import ConformanceReport, Status
from .types import JointType, ShapeType

USD_SUFFIXES = (".usd", ".usda", ".usdc", ".usdz")
DEFAULT_GRAVITY = 9.81  # [m/s^2] along -up when the stage authors none
DEFAULT_FRICTION = 1.0
# Namespaces of physics schemas other than UsdPhysics: listed in the report even though ignored.
_FOREIGN = {
    "physx": "PhysxSchema (PhysX-specific)",
    "newton": "Newton's schema",
    "mjc": "MuJoCo's USD schema",
    "warp": "Warp schema",
}
_AXES = {"X": 0, "Y": 1, "Z": 2}
_D6_AXES = ("transX", "transY", "transZ", "rotX", "rotY", "rotZ")
_DEG = math.pi / 180.0


def _pxr():
    try:
        from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdPhysics, UsdShade
    except ImportError as e:  # pragma: no cover - usd-core is a dependency
        raise SceneError(f"USD import needs the usd-core package (pip install usd-core): {e}") from None
    return Gf, Sdf, Tf, Usd, UsdGeom, UsdPhysics, UsdShade


def _schema_family(name: str) -> str | None:
    """'UsdPhysics' or a foreign schema's description for an attribute / schema name, else None."""
    low = name.lower()
    head = low.split(":", 1)[0]
    if head == "state" and ":physics:" in low:
        return "PhysxSchema joint state (PhysxJointStateAPI)"
    if head == "physics" or ":physics:" in low or low.endswith(":physics") or low.startswith("physics"):
        return "UsdPhysics"
    for prefix, what in _FOREIGN.items():
        if head.startswith(prefix):
            return what
    return None


def _apis(prim) -> list:
    """Applied API schemas as authored, unregistered ones (PhysxSchema without its plugin) too."""
    return list(prim.GetPrimTypeInfo().GetAppliedAPISchemas())


def _quat_to_matrix(q) -> np.ndarray:
    """(x, y, z, w) -> 3x3 rotation."""
    x, y, z, w = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """3x3 rotation -> (x, y, z, w), w >= 0 (Shepperd's method: the largest diagonal term first)."""
    t = np.trace(R)
    if t > 0.0:
        s = 2.0 * math.sqrt(1.0 + t)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + R[i, i] - R[j, j] - R[k, k], 1e-300))
        q = [0.0, 0.0, 0.0, (R[k, j] - R[j, k]) / s]
        q[i] = 0.25 * s
        q[j] = (R[j, i] + R[i, j]) / s
        q[k] = (R[k, i] + R[i, k]) / s
    q = np.array(q)
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def _gf_quat(q) -> np.ndarray:
    """Gf.Quat (real first) -> (x, y, z, w)."""
    im = q.GetImaginary()
    return np.array([im[0], im[1], im[2], q.GetReal()], dtype=np.float64)


def _polar(A: np.ndarray) -> np.ndarray:
    """The rotation of A = R S (S symmetric positive), a proper rotation even if A mirrors."""
    Q = A / np.linalg.norm(A, axis=0)
    if np.abs(Q.T @ Q - np.eye(3)).max() < 1e-12 and np.linalg.det(Q) > 0:
        return Q  # the common case: a rotation times a scale along its own axes
    U, _, Vt = np.linalg.svd(A)
    if np.linalg.det(U @ Vt) < 0:
        U[:, -1] *= -1.0
    return U @ Vt


# Rotation taking the local z axis to axis a (capsules, cylinders and planes run along local z).
_AXIS_ROT = {
    2: np.eye(3),
    0: np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]),  # +90 deg about y
    1: np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]),
}  # -90 deg about x


def _unit_inertia(t: ShapeType, size: np.ndarray):
    """(volume [m^3], inertia (3,) about the shape origin in its frame at unit density [m^5])."""
    if t == ShapeType.SPHERE:
        r = size[0]
        v = 4.0 / 3.0 * math.pi * r**3
        return v, np.full(3, 0.4 * v * r * r)
    if t == ShapeType.BOX:
        a, b, c = size
        v = 8.0 * a * b * c
        return v, v / 3.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])
    if t == ShapeType.CYLINDER:
        r, h = size[0], size[1]
        v = math.pi * r * r * 2.0 * h
        perp = v * (3.0 * r * r + 4.0 * h * h) / 12.0
        return v, np.array([perp, perp, 0.5 * v * r * r])
    if t == ShapeType.CAPSULE:
        # Cylinder of half length h plus two hemispheres; a hemisphere's COM sits 3r/8 from its
        # flat face, so the pair adds m_s (2r^2/5 + h^2 + 3hr/4) about a perpendicular axis.
        r, h = size[0], size[1]
        vc = math.pi * r * r * 2.0 * h
        vs = 4.0 / 3.0 * math.pi * r**3
        perp = vc * (3.0 * r * r + 4.0 * h * h) / 12.0 + vs * (0.4 * r * r + h * h + 0.75 * h * r)
        return vc + vs, np.array([perp, perp, 0.5 * vc * r * r + 0.4 * vs * r * r])
    raise AssertionError(t)


def hull_mass_properties(vertices: np.ndarray, what: str):
    """Volume [m^3], centroid (3,) and inertia (3, 3) about the centroid at unit density of the
    convex hull of ``vertices`` (N, 3): the faces fanned into tetrahedra from an interior point."""
    from .hull import convex_hull

    h = convex_hull(vertices, what)
    p = h.vertices
    o = p.mean(axis=0)
    vol = 0.0
    first = np.zeros(3)
    second = np.zeros((3, 3))
    # Canonical covariance of the unit tetrahedron: integral of x x^T over it, scaled by det.
    c0 = np.full((3, 3), 1.0 / 120.0) + np.eye(3) / 120.0
    for loop in h.faces:
        for i in range(1, len(loop) - 1):
            a, b, c = p[loop[0]] - o, p[loop[i]] - o, p[loop[i + 1]] - o
            A = np.column_stack([a, b, c])
            d = float(np.linalg.det(A))  # 6 x signed volume (faces wind outward)
            vol += d / 6.0
            first += d / 24.0 * (a + b + c)
            second += d * (A @ c0 @ A.T)
    com_o = first / vol
    cov = second - vol * np.outer(com_o, com_o)  # about the centroid
    inertia = np.trace(cov) * np.eye(3) - cov
    return vol, o + com_o, inertia


class _Importer:
    def __init__(self, path: str):
        self.Gf, self.Sdf, self.Tf, self.Usd, self.UsdGeom, self.UsdPhysics, self.UsdShade = _pxr()
        self.path = path
        self.report = ConformanceReport(path)
        self.b = Builder()
        self.b.source = path
        # USD scenes filter joined bodies explicitly (joint collisionEnabled), not by parenthood.
        self.b.filter_parent = False
        self._authored: dict = {}

    # -- helpers ----------------------------------------------------------------------------
    def error(self, prim, attr: str, msg: str) -> SceneError:
        where = f"prim {prim.GetPath()}" if hasattr(prim, "GetPath") else str(prim)
        return SceneError(f"{self.path}: {where}" + (f" {attr}" if attr else "") + f": {msg}")

    def mark(self, prim, name: str, status: Status, detail: str) -> None:
        """Record a verdict for an authored attribute / relationship / applied schema / type."""
        if name[:1].isupper():  # a schema or prim type name; properties are namespaced lower case
            if name == prim.GetTypeName() or name in _apis(prim):
                self.report.add(prim.GetPath(), name, status, detail)
            return
        if name in self._authored_names(prim):
            self.report.add(prim.GetPath(), name, status, detail)

    def _authored_names(self, prim) -> set:
        key = prim.GetPath()
        names = self._authored.get(key)
        if names is None:
            names = self._authored[key] = {q.GetName() for q in prim.GetAuthoredProperties()}
        return names

    def value(self, prim, name: str, default=None):
        """The attribute's value, or ``default`` when it has none. Physics attributes that are not
        authored take ``default`` directly (callers pass the schema's fallback)."""
        if ("physics:" in name) and name not in self._authored_names(prim):
            return default
        a = prim.GetAttribute(name)
        if not a or not a.HasValue():
            return default
        v = a.Get(self.time)
        return default if v is None else v

    def authored(self, prim, name: str) -> bool:
        a = prim.GetAttribute(name)
        return bool(a) and a.HasAuthoredValue()

    def targets(self, prim, name: str) -> list:
        r = prim.GetRelationship(name)
        return list(r.GetTargets()) if r else []

    def xf(self, prim):
        """World transform of ``prim`` in meters, Z up: (A (3, 3) linear incl. scale, t (3,))."""
        M = np.array(self.xcache.GetLocalToWorldTransform(prim), dtype=np.float64)
        A = self.C @ M[:3, :3].T
        t = self.C @ M[3, :3]
        # Singular when the volume |det A| is a vanishing fraction of the column lengths' product.
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(t))) or abs(np.linalg.det(A)) <= 1e-12 * max(
            float(np.prod(np.linalg.norm(A, axis=0))), 1e-300
        ):
            raise self._singular(prim)
        return A, t

    def _singular(self, prim) -> SceneError:
        p = prim
        while p and p.GetPath() != self.Sdf.Path.absoluteRootPath:
            xf = self.UsdGeom.Xformable(p)
            if xf:
                L = np.array(xf.GetLocalTransformation(self.time), dtype=np.float64)
                if (
                    not np.all(np.isfinite(L))
                    or abs(np.linalg.det(L[:3, :3])) < 1e-300
                    or np.linalg.svd(L[:3, :3], compute_uv=False).min() <= 1e-12
                ):
                    ops = ", ".join(f"{op.GetOpName()} = {op.Get()}" for op in xf.GetOrderedXformOps())
                    return self.error(
                        p,
                        "xformOpOrder",
                        f"the transform is not invertible ({ops or 'no ops'});"
                        " a transform needs a nonzero scale on every axis",
                    )
            p = p.GetParent()
        return self.error(prim, "xformOpOrder", "the world transform is not invertible")

    # -- stage --------------------------------------------------------------------------------
    def open(self):
        Usd, Tf = self.Usd, self.Tf
        if not os.path.exists(self.path):
            raise SceneError(f"scene file not found: {self.path}")
        if os.path.isdir(self.path):
            raise SceneError(f"scene path is a directory, not a USD file: {self.path}")
        try:
            stage = Usd.Stage.Open(self.path, Usd.Stage.LoadAll)
        except Tf.ErrorException as e:
            # usd-core's message leads with C++ locations; keep its quoted reason.
            import re

            text = " ".join(str(e).split())
            m = re.search(r" : '([^']+)'", text)
            first = m.group(1) if m else text[:200]
            raise SceneError(f"{self.path}: not a USD file usd-core can open ({first})") from None
        if stage is None:
            raise SceneError(f"{self.path}: not a USD file usd-core can open")
        self.stage = stage
        UsdGeom, UsdPhysics = self.UsdGeom, self.UsdPhysics
        self.mpu = float(UsdGeom.GetStageMetersPerUnit(stage))
        self.kpu = float(UsdPhysics.GetStageKilogramsPerUnit(stage))
        up = UsdGeom.GetStageUpAxis(stage)
        root = "/"
        if stage.HasAuthoredMetadata("metersPerUnit"):
            self.report.honoured(
                root, "metersPerUnit", f"{self.mpu:g} m per stage unit: lengths scaled to meters"
            )
        else:
            self.report.converted(
                root, "metersPerUnit", f"not authored: UsdGeom's fallback {self.mpu:g} m per unit"
            )
        if stage.HasAuthoredMetadata("kilogramsPerUnit"):
            self.report.honoured(
                root, "kilogramsPerUnit", f"{self.kpu:g} kg per stage unit: masses scaled to kg"
            )
        if up == UsdGeom.Tokens.y:
            self.R_up = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # +90 deg about x
            self.report.converted(
                root,
                "upAxis",
                ("Y up" if stage.HasAuthoredMetadata("upAxis") else "not authored: UsdGeom's fallback Y up")
                + ": the stage is rotated +90 degrees about x into Z up",
            )
        else:
            self.R_up = np.eye(3)
            if stage.HasAuthoredMetadata("upAxis"):
                self.report.honoured(root, "upAxis", "Z up, the engine's convention")
        self.up = (
            self.R_up @ np.array([0.0, 1.0, 0.0]) if up == UsdGeom.Tokens.y else np.array([0.0, 0.0, 1.0])
        )
        self.C = self.mpu * self.R_up
        # The initial state is the stage's first time sample where attributes are animated
        # (EarliestTime is the default value where they are not).
        self.time = Usd.TimeCode.EarliestTime()
        self.xcache = UsdGeom.XformCache(self.time)
        pred = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
        self.prims = [p for p in Usd.PrimRange(stage.GetPseudoRoot(), pred) if not p.IsPseudoRoot()]

    # -- scene --------------------------------------------------------------------------------
    def scene(self):
        UsdPhysics = self.UsdPhysics
        scenes = [p for p in self.prims if p.IsA(UsdPhysics.Scene)]
        g = -DEFAULT_GRAVITY * self.up
        for k, p in enumerate(scenes):
            if k > 0:
                self.mark(
                    p,
                    p.GetTypeName(),
                    Status.IGNORED,
                    f"only the first PhysicsScene ({scenes[0].GetPath()}) is simulated",
                )
                continue
            self.scene_path = p.GetPath()
            self.mark(p, p.GetTypeName(), Status.HONOURED, "gravity of the simulation")
            d = np.array(self.value(p, "physics:gravityDirection", (0.0, 0.0, 0.0)), dtype=np.float64)
            mag = float(self.value(p, "physics:gravityMagnitude", float("-inf")))
            if np.linalg.norm(d) > 0:
                d = self.R_up @ (d / np.linalg.norm(d))
                self.mark(
                    p,
                    "physics:gravityDirection",
                    Status.HONOURED,
                    f"direction {np.round(d, 6).tolist()} (Z up)",
                )
            else:
                d = -self.up
            if np.isfinite(mag) and mag >= 0:
                mag_si = mag * self.mpu
                self.mark(p, "physics:gravityMagnitude", Status.HONOURED, f"{mag_si:g} m/s^2")
            else:
                mag_si = DEFAULT_GRAVITY
            g = d * mag_si
        if not scenes:
            self.scene_path = None
        self.b.gravity = g

    # -- bodies -------------------------------------------------------------------------------
    def bodies(self):
        UsdPhysics = self.UsdPhysics
        self.body_prims = [p for p in self.prims if p.HasAPI(UsdPhysics.RigidBodyAPI)]
        if not self.body_prims:
            n = sum(p.HasAPI(UsdPhysics.CollisionAPI) for p in self.prims)
            raise SceneError(
                f"{self.path}: no prim has PhysicsRigidBodyAPI ({n} collider(s) found): nothing to"
                " simulate; apply PhysicsRigidBodyAPI to the prims that move"
            )
        self.body_index = {p.GetPath(): i for i, p in enumerate(self.body_prims)}
        self.body_static = []
        self.body_frame = []  # (R (3, 3), t (3,)) world pose of the body frame [m]
        for p in self.body_prims:
            A, t = self.xf(p)
            self.body_frame.append((_polar(A), t))
            enabled = bool(self.value(p, "physics:rigidBodyEnabled", True))
            kinematic = bool(self.value(p, "physics:kinematicEnabled", False))
            self.body_static.append(not enabled or kinematic)
            self.mark(p, "PhysicsRigidBodyAPI", Status.HONOURED, "a body named by this prim path")
            self.mark(
                p,
                "physics:rigidBodyEnabled",
                Status.HONOURED,
                "dynamic" if enabled else "disabled: a static body (collides, never moves)",
            )
            if kinematic:
                self.mark(
                    p,
                    "physics:kinematicEnabled",
                    Status.CONVERTED,
                    "the engine has no kinematic bodies: static at its initial pose (authored velocities"
                    " and animation not followed)",
                )
            else:
                self.mark(p, "physics:kinematicEnabled", Status.HONOURED, "false: dynamic")
            asleep = bool(self.value(p, "physics:startsAsleep", False))
            self.mark(
                p,
                "physics:startsAsleep",
                Status.IGNORED if asleep else Status.HONOURED,
                "the engine has no sleeping: the body starts awake" if asleep else "false: awake",
            )
            self._owner(p)

    def _owner(self, p):
        owners = self.targets(p, "physics:simulationOwner")
        if owners:
            ok = self.scene_path is not None and owners[0] == self.scene_path
            self.mark(
                p,
                "physics:simulationOwner",
                Status.HONOURED if ok else Status.IGNORED,
                "the simulated PhysicsScene"
                if ok
                else f"owner {owners[0]} is not the simulated scene; simulated with it anyway",
            )

    def body_of(self, prim) -> int:
        """Index of the nearest rigid body at or above ``prim``; -1: the world."""
        p = prim
        while p and not p.IsPseudoRoot():
            i = self.body_index.get(p.GetPath())
            if i is not None:
                return i
            p = p.GetParent()
        return -1

    def frame(self, b: int):
        return (np.eye(3), np.zeros(3)) if b < 0 else self.body_frame[b]

    # -- colliders ----------------------------------------------------------------------------
    def colliders(self):
        UsdPhysics = self.UsdPhysics
        self.shapes = []  # dicts: prim, body, type, pos, quat, size, verts, friction, restitution, enabled
        self.shape_of_prim = {}
        for p in self.prims:
            if not p.HasAPI(UsdPhysics.CollisionAPI):
                continue
            body = self.body_of(p)
            geo = self._geometry(p, body)
            enabled = bool(self.value(p, "physics:collisionEnabled", True))
            self.mark(
                p,
                "physics:collisionEnabled",
                Status.HONOURED,
                "collides" if enabled else "never collides, and (UsdPhysics mass rules) adds no mass",
            )
            self._owner(p)
            if geo is None:
                continue
            geo.update(prim=p, body=body, enabled=enabled)
            geo["friction"], geo["restitution"] = self._material(p)
            self.shape_of_prim[p.GetPath()] = len(self.shapes)
            self.shapes.append(geo)

    def _geometry(self, p, body: int):
        """Shape type, frame in the body frame and size [m] of a collider prim; None if it has no
        engine shape (reported)."""
        UsdGeom = self.UsdGeom
        R_b, t_b = self.frame(body)
        A, t = self.xf(p)
        A_rel = R_b.T @ A
        pos = R_b.T @ (t - t_b)
        kind = p.GetTypeName()
        if p.IsA(UsdGeom.Mesh):
            pts = self.value(p, "points")
            if pts is None or len(pts) < 4:
                raise self.error(
                    p,
                    "points",
                    f"a mesh collider needs at least 4 points, got {0 if pts is None else len(pts)}",
                )
            verts = (A_rel @ np.asarray(pts, dtype=np.float64).T).T + pos
            approx = str(self.value(p, "physics:approximation", "none"))
            if approx == "convexHull":
                self.mark(p, "physics:approximation", Status.HONOURED, "convexHull: the hull of the points")
                self.mark(p, "PhysicsCollisionAPI", Status.HONOURED, "mesh collider as its convex hull")
            else:
                how = f"approximation {approx!r} is simulated as the convex hull of the mesh points"
                self.mark(p, "physics:approximation", Status.CONVERTED, how)
                self.mark(p, "PhysicsCollisionAPI", Status.CONVERTED, how)
            self.mark(p, "PhysicsMeshCollisionAPI", Status.HONOURED, "read for its approximation")
            return dict(
                type=ShapeType.HULL,
                pos=np.zeros(3),
                quat=np.array([0.0, 0.0, 0.0, 1.0]),
                size=np.zeros(3),
                verts=verts,
            )
        supported = {
            "Cube": ShapeType.BOX,
            "Sphere": ShapeType.SPHERE,
            "Capsule": ShapeType.CAPSULE,
            "Cylinder": ShapeType.CYLINDER,
            "Plane": ShapeType.PLANE,
        }
        for a in ("PhysicsMeshCollisionAPI", "physics:approximation"):
            self.mark(p, a, Status.HONOURED, f"applies to meshes only: the {kind} is simulated as authored")
        if kind not in supported:
            self.mark(
                p,
                "PhysicsCollisionAPI",
                Status.IGNORED,
                f"a {kind or 'typeless'} prim has no engine shape (supported: Cube, Sphere, Capsule,"
                " Cylinder, Plane, Mesh): not simulated and not counted in the mass",
            )
            return None
        t_shape = supported[kind]
        s = np.linalg.norm(A_rel, axis=0)
        Q = A_rel / s
        if np.abs(Q.T @ Q - np.eye(3)).max() > 1e-6:
            raise self.error(
                p,
                "xformOp:scale",
                f"{kind} collider under a sheared or rotated non-uniform"
                f" scale ({self._scale_source(p)}); only a scale along the shape's own axes can be"
                " baked into its size",
            )
        if np.linalg.det(Q) < 0:
            Q[:, 0] *= -1.0  # a mirrored primitive is the same primitive
        axis = _AXES.get(str(self.value(p, "axis", "Z")), 2)
        if t_shape == ShapeType.BOX:
            size = 0.5 * float(self.value(p, "size", 2.0)) * s
        elif t_shape == ShapeType.SPHERE:
            if s.max() - s.min() > 1e-6 * s.max():
                raise self.error(
                    p,
                    "xformOp:scale",
                    f"sphere collider under a non-uniform scale"
                    f" {np.round(s, 9).tolist()} ({self._scale_source(p)}); a sphere can only be scaled"
                    " uniformly (use a Mesh for an ellipsoid)",
                )
            size = np.array([float(self.value(p, "radius", 1.0)) * s[0], 0.0, 0.0])
        elif t_shape in (ShapeType.CAPSULE, ShapeType.CYLINDER):
            o = [i for i in range(3) if i != axis]
            if abs(s[o[0]] - s[o[1]]) > 1e-6 * max(s[o[0]], s[o[1]]):
                raise self.error(
                    p,
                    "xformOp:scale",
                    f"{kind.lower()} collider with axis {'XYZ'[axis]} under the"
                    f" scale {np.round(s, 9).tolist()} ({self._scale_source(p)}): its two cross-section"
                    " axes must scale alike",
                )
            size = np.array(
                [
                    float(self.value(p, "radius", 1.0)) * s[o[0]],
                    0.5 * float(self.value(p, "height", 2.0)) * s[axis],
                    0.0,
                ]
            )
            Q = Q @ _AXIS_ROT[axis]
        else:  # plane: infinite, normal along its axis
            size = np.zeros(3)
            Q = Q @ _AXIS_ROT[axis]
        detail = {
            ShapeType.BOX: "box",
            ShapeType.SPHERE: "sphere",
            ShapeType.CAPSULE: "capsule",
            ShapeType.CYLINDER: "cylinder",
            ShapeType.PLANE: "infinite plane (width and length not used)",
        }
        self.mark(
            p,
            "PhysicsCollisionAPI",
            Status.HONOURED,
            detail[t_shape] + (" with the transform's scale baked in" if np.abs(s - 1).max() > 1e-9 else ""),
        )
        return dict(type=t_shape, pos=pos, quat=_matrix_to_quat(Q), size=size, verts=None)

    def _scale_source(self, p) -> str:
        """Which xformOps of the prim or its ancestors carry a non-uniform or rotated scale."""
        found = []
        q = p
        while q and not q.IsPseudoRoot():
            xf = self.UsdGeom.Xformable(q)
            if xf:
                for op in xf.GetOrderedXformOps():
                    if op.GetOpType() in (self.UsdGeom.XformOp.TypeScale, self.UsdGeom.XformOp.TypeTransform):
                        found.append(f"{q.GetPath()}.{op.GetOpName()} = {op.Get()}")
            q = q.GetParent()
        return "; ".join(found) if found else "from the transform stack"

    def _material(self, p):
        UsdShade, UsdPhysics = self.UsdShade, self.UsdPhysics
        mat, rel = UsdShade.MaterialBindingAPI(p).ComputeBoundMaterial("physics")
        if not mat or not mat.GetPrim().HasAPI(UsdPhysics.MaterialAPI):
            if rel:
                self.mark(
                    rel.GetPrim(),
                    rel.GetName(),
                    Status.CONVERTED,
                    "bound material has no PhysicsMaterialAPI: friction 1.0, restitution 0",
                )
            return DEFAULT_FRICTION, 0.0
        m = mat.GetPrim()
        self.mark(rel.GetPrim(), rel.GetName(), Status.HONOURED, f"physics material {m.GetPath()}")
        self.mark(m, "PhysicsMaterialAPI", Status.HONOURED, "friction, restitution, density of its colliders")
        dyn = float(self.value(m, "physics:dynamicFriction", 0.0))
        stat = float(self.value(m, "physics:staticFriction", 0.0))
        rest = float(self.value(m, "physics:restitution", 0.0))
        self.mark(
            m, "physics:dynamicFriction", Status.HONOURED, f"{dyn:g}: the engine's one Coulomb coefficient"
        )
        if abs(stat - dyn) <= 1e-12 * max(1.0, abs(dyn)):
            self.mark(m, "physics:staticFriction", Status.HONOURED, f"{stat:g}, equal to dynamicFriction")
        else:
            self.mark(
                m,
                "physics:staticFriction",
                Status.IGNORED,
                f"{stat:g}: the engine has one Coulomb coefficient and uses dynamicFriction ({dyn:g})",
            )
        self.mark(m, "physics:restitution", Status.HONOURED, f"{rest:g}")
        self.mark(m, "physics:density", Status.HONOURED, "in the mass rules of the colliders it is bound to")
        if not (np.isfinite(dyn) and dyn >= 0):
            raise self.error(m, "physics:dynamicFriction", f"must be finite and >= 0, got {dyn}")
        if not (0.0 <= rest <= 1.0):
            raise self.error(m, "physics:restitution", f"must lie in [0, 1], got {rest}")
        return dyn, rest

    # -- mass -------------------------------------------------------------------------------
    def masses(self):
        UsdPhysics, Gf = self.UsdPhysics, self.Gf
        L, L3, L5 = self.mpu, self.mpu**3, self.mpu**5
        by_path = {str(g["prim"].GetPath()): g for g in self.shapes}
        hull_cache = {}  # by vertex bytes: instanced meshes share one hull computation

        def mass_info(prim):
            # Per collider, in stage units in the body frame (ComputeMassProperties applies the
            # densities, which are in stage units): volume, unit-density inertia about the
            # collider's COM, COM in the collider frame, collider frame in the body.
            info = UsdPhysics.RigidBodyAPI.MassInformation()
            g = by_path.get(str(prim.GetPath()))
            if g is None or g["type"] == ShapeType.PLANE:
                info.volume = 0.0
                return info
            if g["type"] == ShapeType.HULL:
                key = np.ascontiguousarray(g["verts"]).tobytes()
                if key not in hull_cache:
                    hull_cache[key] = hull_mass_properties(g["verts"], f"{self.path}: prim {prim.GetPath()}")
                vol, com, inertia = hull_cache[key]
                info.volume = vol / L3
                info.inertia = Gf.Matrix3f(*(inertia / L5).reshape(-1).tolist())
                info.centerOfMass = Gf.Vec3f(*(com / L).tolist())
                info.localPos = Gf.Vec3f(0.0, 0.0, 0.0)
                info.localRot = Gf.Quatf(1.0, 0.0, 0.0, 0.0)
                return info
            vol, diag = _unit_inertia(g["type"], g["size"])
            info.volume = vol / L3
            info.inertia = Gf.Matrix3f(*(np.diag(diag) / L5).reshape(-1).tolist())
            info.centerOfMass = Gf.Vec3f(0.0, 0.0, 0.0)
            info.localPos = Gf.Vec3f(*(g["pos"] / L).tolist())
            q = g["quat"]
            info.localRot = Gf.Quatf(float(q[3]), float(q[0]), float(q[1]), float(q[2]))
            return info

        has_collider = {g["body"] for g in self.shapes if g["type"] != ShapeType.PLANE and g["enabled"]}
        self.body_mass = []
        for i, p in enumerate(self.body_prims):
            mass_attrs = (
                "physics:mass",
                "physics:density",
                "physics:centerOfMass",
                "physics:diagonalInertia",
                "physics:principalAxes",
            )
            if self.body_static[i]:
                for a in ("PhysicsMassAPI",) + mass_attrs:
                    self.mark(p, a, Status.HONOURED, "static body: its mass has no effect")
                self.body_mass.append((0.0, np.eye(3), np.zeros(3)))
                continue
            if i in has_collider:
                m, diag, com, axes = UsdPhysics.RigidBodyAPI(p).ComputeMassProperties(mass_info)
                m = float(m) * self.kpu
                diag = np.array(diag, dtype=np.float64) * self.kpu * L * L
                com = np.array(com, dtype=np.float64) * L
                R = _quat_to_matrix(_gf_quat(axes)) if np.linalg.norm(_gf_quat(axes)) > 0 else np.eye(3)
                if not m > 0:
                    raise self.error(
                        p,
                        "physics:mass",
                        f"the body's mass computed from its colliders is {m:g};"
                        " author physics:mass or a positive physics:density",
                    )
                how = "by the UsdPhysics mass rules (RigidBodyAPI.ComputeMassProperties) from the colliders"
            else:
                m = float(self.value(p, "physics:mass", 0.0)) * self.kpu
                diag = (
                    np.array(self.value(p, "physics:diagonalInertia", (0.0, 0.0, 0.0)), np.float64)
                    * self.kpu
                    * L
                    * L
                )
                if m <= 0:
                    raise self.error(
                        p,
                        "physics:mass",
                        f"the body has zero mass (physics:mass = {m / self.kpu:g}) and"
                        " no enabled collider to derive it from; author physics:mass and"
                        " physics:diagonalInertia,"
                        " or a collider",
                    )
                if np.any(diag <= 0):
                    raise self.error(
                        p,
                        "physics:diagonalInertia",
                        f"the body has no collider, so its inertia must be"
                        f" authored (> 0 on each axis), got {np.round(diag, 9).tolist()}",
                    )
                # centerOfMass is in the body prim's local (scaled) space; A_b maps it to meters.
                A_b = self.xf(p)[0]
                c_local = np.array(self.value(p, "physics:centerOfMass", (0.0, 0.0, 0.0)), np.float64)
                com = (
                    self.body_frame[i][0].T @ (A_b @ c_local)
                    if self.authored(p, "physics:centerOfMass")
                    else np.zeros(3)
                )
                R = _quat_to_matrix(_gf_quat(self.value(p, "physics:principalAxes", Gf.Quatf(1, 0, 0, 0))))
                how = "authored (the body has no collider)"
            for a in ("PhysicsMassAPI",) + mass_attrs:
                self.mark(p, a, Status.HONOURED, how)
            self.body_mass.append((m, R @ np.diag(diag) @ R.T, com))
        for g in self.shapes:
            q = g["prim"]
            for a in (
                "PhysicsMassAPI",
                "physics:mass",
                "physics:density",
                "physics:centerOfMass",
                "physics:diagonalInertia",
                "physics:principalAxes",
            ):
                self.mark(
                    q, a, Status.HONOURED, "collider mass properties, in the body's UsdPhysics mass rules"
                )

    def add_bodies(self):
        for i, p in enumerate(self.body_prims):
            R, t = self.body_frame[i]
            static = self.body_static[i]
            m, inertia, com = self.body_mass[i]
            v = self.C @ np.array(self.value(p, "physics:velocity", (0.0, 0.0, 0.0)), np.float64)
            w = (
                self.R_up
                @ np.array(self.value(p, "physics:angularVelocity", (0.0, 0.0, 0.0)), np.float64)
                * _DEG
            )
            for a, what in (
                ("physics:velocity", "initial COM velocity, world frame [m/s]"),
                ("physics:angularVelocity", "initial angular velocity, world frame (deg/s -> rad/s)"),
            ):
                if static and self.authored(p, a) and np.any(np.array(self.value(p, a)) != 0):
                    self.mark(p, a, Status.IGNORED, "the body is static: it does not move")
                else:
                    self.mark(p, a, Status.HONOURED, what)
            self.b.add_body(
                mass=m if not static else 0.0,
                inertia=inertia if not static else np.eye(3),
                com=com,
                pos=t,
                quat=_matrix_to_quat(R),
                lin_vel=v,
                ang_vel=w,
                name=str(p.GetPath()),
                static=static,
            )

    def add_shapes(self):
        for k, g in enumerate(self.shapes):
            on = g["enabled"]
            body = g["body"]
            g["index"] = self.b.add_shape(
                g["type"],
                body,
                pos=g["pos"],
                quat=g["quat"],
                size=g["size"],
                friction=g["friction"],
                restitution=g["restitution"],
                collision_type=1 if on else 0,
                collision_affinity=1 if on else 0,
                vertices=g["verts"],
                name=str(g["prim"].GetPath()),
            )

    # -- joints -------------------------------------------------------------------------------
    def joints(self):
        UsdPhysics = self.UsdPhysics
        specs = []
        for p in self.prims:
            if p.IsA(UsdPhysics.Joint):
                spec = self._joint(p)
                if spec is not None:
                    specs.append(spec)
        # A body fixed to the world (or to a static body) is welded exactly: static.
        changed = True
        while changed:
            changed = False
            for s in specs:
                if s["type"] != JointType.FIXED or s.get("done"):
                    continue
                e = [self._end(x) for x in (s["b0"], s["b1"])]
                if (e[0] < 0) != (e[1] < 0):
                    b = s["b1"] if e[0] < 0 else s["b0"]
                    self.body_static[b] = True
                    s["done"] = True
                    changed = True
                    self.mark(
                        s["prim"],
                        s["prim"].GetTypeName(),
                        Status.CONVERTED,
                        f"fixes {self.body_prims[b].GetPath()} to the world: that body is made static"
                        " (exact weld)",
                    )
                elif e[0] < 0 and e[1] < 0:
                    s["done"] = True
                    self.mark(
                        s["prim"],
                        s["prim"].GetTypeName(),
                        Status.HONOURED,
                        "joins two static ends: nothing to simulate",
                    )
        self.joint_specs = [s for s in specs if not s.get("done")]

    def _end(self, b: int) -> int:
        return -1 if b < 0 or self.body_static[b] else b

    def _joint(self, p):
        kind = p.GetTypeName()
        name = str(p.GetPath())
        if not bool(self.value(p, "physics:jointEnabled", True)):
            self.mark(p, "physics:jointEnabled", Status.HONOURED, "disabled: not simulated")
            self.mark(p, kind, Status.HONOURED, "disabled joint")
            return None
        self.mark(p, "physics:jointEnabled", Status.HONOURED, "enabled")
        ends = []
        for k in (0, 1):
            rel = f"physics:body{k}"
            tg = self.targets(p, rel)
            if len(tg) > 1:
                raise self.error(
                    p, rel, f"targets {len(tg)} prims; a joint end is one body or none (the world)"
                )
            if tg:
                q = self.stage.GetPrimAtPath(tg[0])
                if not q or not q.IsValid() or not q.IsDefined():
                    raise self.error(p, rel, f"targets {tg[0]}, which does not exist on the stage")
                b = self.body_of(q)
                A, t = self.xf(q)
            else:
                q, b = None, -1
                A, t = self.C, np.zeros(3)
            lp = np.array(self.value(p, f"physics:localPos{k}", (0.0, 0.0, 0.0)), np.float64)
            lr = self.value(p, f"physics:localRot{k}")
            R_l = np.eye(3) if lr is None else _quat_to_matrix(_gf_quat(lr))
            p_w = A @ lp + t
            R_w = _polar(A) @ R_l
            R_b, t_b = self.frame(b)
            ends.append((b, R_b.T @ (p_w - t_b), _matrix_to_quat(R_b.T @ R_w)))
            self.mark(
                p,
                rel,
                Status.HONOURED,
                "the world"
                if b < 0 and q is None
                else (
                    f"body {self.body_prims[b].GetPath()}"
                    if b >= 0
                    else f"{q.GetPath()} (static geometry: the world)"
                ),
            )
            self.mark(
                p,
                f"physics:localPos{k}",
                Status.HONOURED,
                "joint frame position in the body's scaled local space",
            )
            self.mark(p, f"physics:localRot{k}", Status.HONOURED, "joint frame orientation")
        if ends[0][0] == ends[1][0] and ends[0][0] >= 0:
            raise self.error(
                p, "physics:body1", f"both ends are the same body {self.body_prims[ends[0][0]].GetPath()}"
            )
        coll = bool(self.value(p, "physics:collisionEnabled", False))
        self.mark(
            p,
            "physics:collisionEnabled",
            Status.HONOURED,
            "the joined bodies collide" if coll else "the joined bodies do not collide",
        )
        for a in ("physics:breakForce", "physics:breakTorque"):
            v = float(self.value(p, a, float("inf")))
            breaks = v < 1e30  # FLT_MAX (3.4e38) is how tools write "unbreakable"
            self.mark(
                p,
                a,
                Status.IGNORED if breaks else Status.HONOURED,
                f"{v:g}: joints never break in the engine" if breaks else "unbreakable",
            )
        self.mark(
            p,
            "physics:excludeFromArticulation",
            Status.HONOURED,
            "a loop-closure candidate: the joint tree takes it last",
        )
        spec = dict(
            prim=p,
            name=name,
            b0=ends[0][0],
            b1=ends[1][0],
            X0=ends[0][1:],
            X1=ends[1][1:],
            collide=coll,
            exclude=bool(self.value(p, "physics:excludeFromArticulation", False)),
            axis=np.array([0.0, 0.0, 1.0]),
            limit=None,
            drive=None,
            dof=None,
        )
        return self._joint_kind(p, spec, kind)

    def _joint_kind(self, p, spec, kind):
        """The joint's engine type, limits and drive on ``spec`` (maximal coordinates: one engine
        joint per USD joint); None when the joint is not simulated (reported). The reduced-
        coordinate importer (warpphys.usd_articulation) overrides it."""
        if kind == "PhysicsRevoluteJoint" or kind == "PhysicsPrismaticJoint":
            ang = kind == "PhysicsRevoluteJoint"
            ax = _AXES[str(self.value(p, "physics:axis", "X"))]
            self.mark(p, "physics:axis", Status.HONOURED, f"{'XYZ'[ax]} of the joint frame")
            lo = float(self.value(p, "physics:lowerLimit", float("-inf")))
            hi = float(self.value(p, "physics:upperLimit", float("inf")))
            spec.update(
                type=JointType.HINGE if ang else JointType.SLIDE,
                axis=np.eye(3)[ax],
                dof=ax + (3 if ang else 0),
            )
            locked = self._limit(p, spec, lo, hi, ang, "physics:lowerLimit", "physics:upperLimit")
            self.mark(p, kind, Status.HONOURED, "hinge" if ang else "slide")
            if locked:
                spec["type"] = JointType.FIXED
                self.mark(p, kind, Status.CONVERTED, "lowerLimit > upperLimit locks it: a fixed joint")
            self._drive(p, spec, "angular" if ang else "linear", ang)
        elif kind == "PhysicsSphericalJoint":
            spec["type"] = JointType.BALL
            self.mark(p, kind, Status.HONOURED, "ball joint")
            self._mark_cone_limits(p)
        elif kind == "PhysicsFixedJoint":
            spec["type"] = JointType.FIXED
            self.mark(p, kind, Status.HONOURED, "fixed joint")
        elif kind == "PhysicsJoint":
            if not self._d6(p, spec):
                return None
        else:
            self.mark(p, kind, Status.IGNORED, f"joint type {kind} has no engine equivalent: not simulated")
            return None
        return spec

    def _limit(self, p, spec, lo, hi, ang, lo_name, hi_name) -> bool:
        """Set spec['limit'] from USD limits (degrees for angles); True if the axis is locked."""
        if not np.isfinite(lo) and not np.isfinite(hi):
            self.mark(p, lo_name, Status.HONOURED, "unlimited")
            self.mark(p, hi_name, Status.HONOURED, "unlimited")
            return False
        if lo > hi:
            self.mark(p, lo_name, Status.CONVERTED, "lower > upper: the axis is locked")
            self.mark(p, hi_name, Status.CONVERTED, "lower > upper: the axis is locked")
            return True
        f = _DEG if ang else self.mpu
        lo_e, hi_e = lo * f, hi * f
        cap = math.pi if ang else 1e6
        unit = "rad" if ang else "m"
        for v, nm, side in ((lo_e, lo_name, -1), (hi_e, hi_name, 1)):
            if not np.isfinite(v) or abs(v) > cap:
                self.mark(
                    p,
                    nm,
                    Status.CONVERTED,
                    f"{'unlimited' if not np.isfinite(v) else f'{v:g} {unit}'}: the"
                    f" engine needs both sides finite{' within +-180 deg' if ang else ''};"
                    f" set to {side * cap:g} {unit}",
                )
            else:
                self.mark(p, nm, Status.HONOURED, f"{v:g} {unit} from the reference pose (frames aligned)")
        lo_e = max(lo_e, -cap)
        hi_e = min(hi_e, cap)
        if hi_e - lo_e <= 0:
            return True
        spec["limit"] = (lo_e, hi_e)
        return False

    def _mark_cone_limits(self, p) -> None:
        """Report a spherical joint's cone axis and cone limits (ball-joint cone limits are not
        simulated: an authored limit is ignored, in the report)."""
        self.mark(p, "physics:axis", Status.HONOURED, "cone axis (used by cone limits only)")
        for a in ("physics:coneAngle0Limit", "physics:coneAngle1Limit"):
            v = float(self.value(p, a, -1.0))
            self.mark(
                p,
                a,
                Status.IGNORED if v >= 0 else Status.HONOURED,
                f"{v:g} deg: ball-joint cone limits are not supported (the joint is unlimited)"
                if v >= 0
                else "no cone limit",
            )

    def _drive(self, p, spec, inst: str, ang: bool):
        pre = f"drive:{inst}:physics:"
        api = f"PhysicsDriveAPI:{inst}"
        if api not in _apis(p) and not any(
            self.authored(p, pre + a) for a in ("stiffness", "damping", "targetPosition", "targetVelocity")
        ):
            return
        ke = float(self.value(p, pre + "stiffness", 0.0))
        kd = float(self.value(p, pre + "damping", 0.0))
        tq = float(self.value(p, pre + "targetPosition", 0.0))
        tv = float(self.value(p, pre + "targetVelocity", 0.0))
        fmax = float(self.value(p, pre + "maxForce", float("inf")))
        dtype = str(self.value(p, pre + "type", "force"))
        # Angular gains are per degree in USD; linear ones are in mass / time^2 and mass / time.
        f_k = (self.kpu * self.mpu**2 / _DEG) if ang else self.kpu
        f_x = _DEG if ang else self.mpu
        spec["drive"] = dict(ke=ke * f_k, kd=kd * f_k, q=tq * f_x, qd=tv * f_x)
        self.mark(p, api, Status.HONOURED, "a PD drive row (implicit)")
        self.mark(
            p, pre + "stiffness", Status.HONOURED, f"target_ke = {ke * f_k:g} {'N m/rad' if ang else 'N/m'}"
        )
        self.mark(
            p, pre + "damping", Status.HONOURED, f"target_kd = {kd * f_k:g} {'N m s/rad' if ang else 'N s/m'}"
        )
        for nm, v, ctl in (
            ("targetPosition", tq * f_x, "joint_target_q"),
            ("targetVelocity", tv * f_x, "joint_target_qd"),
        ):
            if v == 0.0:
                self.mark(p, pre + nm, Status.HONOURED, f"0: Control.{ctl}'s default")
                continue
            self.mark(
                p,
                pre + nm,
                Status.CONVERTED,
                f"{v:g} {'rad' if ang else 'm'}{'/s' if 'Vel' in nm else ''}: the"
                f" engine reads it from Control.{ctl}; returned in report.joint_targets",
            )
        if np.isfinite(fmax):
            self.mark(p, pre + "maxForce", Status.IGNORED, f"{fmax:g}: drive forces are not clamped")
        else:
            self.mark(p, pre + "maxForce", Status.HONOURED, "unlimited")
        if dtype == "acceleration":
            self.mark(
                p,
                pre + "type",
                Status.IGNORED,
                "acceleration drives (gains scaled by the joint's"
                " inertia) are not supported: the gains act as force gains",
            )
        else:
            self.mark(p, pre + "type", Status.HONOURED, "force drive")

    def _d6_state(self, p) -> dict:
        """Per D6 axis (0..5: transX..Z, rotX..Z): "free", "locked" or ("limited", low, high) in
        USD units (degrees for rotations); marks the locked and free axes' LimitAPI items and the
        distance limit (ignored)."""
        state = {}
        for i, ax in enumerate(_D6_AXES):
            api = f"PhysicsLimitAPI:{ax}"
            lo_n, hi_n = f"limit:{ax}:physics:low", f"limit:{ax}:physics:high"
            if api not in _apis(p) and not self.authored(p, lo_n) and not self.authored(p, hi_n):
                state[i] = "free"
                continue
            lo = float(self.value(p, lo_n, float("-inf")))
            hi = float(self.value(p, hi_n, float("inf")))
            if lo > hi:
                state[i] = "locked"
                for n in (api, lo_n, hi_n):
                    self.mark(p, n, Status.HONOURED, f"{ax} locked (low > high)")
            elif not np.isfinite(lo) and not np.isfinite(hi):
                state[i] = "free"
                for n in (api, lo_n, hi_n):
                    self.mark(p, n, Status.HONOURED, f"{ax} free")
            else:
                state[i] = ("limited", lo, hi)
        for n in ("PhysicsLimitAPI:distance", "limit:distance:physics:low", "limit:distance:physics:high"):
            self.mark(p, n, Status.IGNORED, "distance limits are not supported")
        return state

    def _d6(self, p, spec) -> bool:
        kind = p.GetTypeName()
        state = self._d6_state(p)
        trans_locked = all(state[i] == "locked" for i in range(3))
        rot_locked = all(state[i] == "locked" for i in range(3, 6))
        open_rot = [i for i in range(3, 6) if state[i] != "locked"]
        open_trans = [i for i in range(3) if state[i] != "locked"]
        desc = ", ".join(
            f"{_D6_AXES[i]} {'limited' if isinstance(state[i], tuple) else state[i]}" for i in range(6)
        )
        if trans_locked and rot_locked:
            spec["type"] = JointType.FIXED
            self.mark(p, kind, Status.CONVERTED, "D6 joint with every axis locked: a fixed joint")
        elif (trans_locked and len(open_rot) == 1) or (rot_locked and len(open_trans) == 1):
            i = open_rot[0] if trans_locked else open_trans[0]
            ang = i >= 3
            spec.update(type=JointType.HINGE if ang else JointType.SLIDE, axis=np.eye(3)[i % 3], dof=i)
            if isinstance(state[i], tuple):
                api = f"PhysicsLimitAPI:{_D6_AXES[i]}"
                self.mark(p, api, Status.HONOURED, f"{_D6_AXES[i]} limited")
                self._limit(
                    p,
                    spec,
                    state[i][1],
                    state[i][2],
                    ang,
                    f"limit:{_D6_AXES[i]}:physics:low",
                    f"limit:{_D6_AXES[i]}:physics:high",
                )
            self.mark(
                p,
                kind,
                Status.CONVERTED,
                f"D6 joint ({desc}): a {'hinge' if ang else 'slide'} about {_D6_AXES[i]}",
            )
        elif trans_locked and len(open_rot) == 3:
            spec["type"] = JointType.BALL
            for i in open_rot:
                if isinstance(state[i], tuple):
                    for n in (
                        f"PhysicsLimitAPI:{_D6_AXES[i]}",
                        f"limit:{_D6_AXES[i]}:physics:low",
                        f"limit:{_D6_AXES[i]}:physics:high",
                    ):
                        self.mark(p, n, Status.IGNORED, "rotation limits on a ball joint are not supported")
            self.mark(p, kind, Status.CONVERTED, f"D6 joint ({desc}): a ball joint")
        elif all(state[i] == "free" for i in range(6)):
            self.mark(p, kind, Status.CONVERTED, "D6 joint with no axis locked or limited: no constraint")
            return False
        else:
            raise self.error(
                p,
                "PhysicsLimitAPI",
                f"D6 joint ({desc}) has no maximal-coordinate engine joint; supported: all"
                " axes locked (fixed), one rotation or one translation open (hinge / slide), three"
                " rotations open with translations locked (ball), or nothing locked; the reduced"
                " solver runs any combination (--solver reduced or auto, load_usd(...,"
                " coordinates=Coordinates.REDUCED))",
            )
        for i, ax in enumerate(_D6_AXES):
            api = f"PhysicsDriveAPI:{ax}"
            if api in _apis(p):
                if spec.get("dof") == i:
                    self._drive(p, spec, ax, i >= 3)
                else:
                    for a in [api] + [
                        f"drive:{ax}:physics:{n}"
                        for n in (
                            "stiffness",
                            "damping",
                            "targetPosition",
                            "targetVelocity",
                            "maxForce",
                            "type",
                        )
                    ]:
                        self.mark(p, a, Status.IGNORED, f"drive on {ax}, which is not the joint's open axis")
        return True

    def add_joints(self):
        """Tree from the world (BFS), then each free component from its articulation root or its
        first body (a FREE joint), joints added root to leaf."""
        UsdPhysics = self.UsdPhysics
        B = len(self.body_prims)
        adj = {b: [] for b in range(-1, B)}
        for k, s in enumerate(self.joint_specs):
            e0, e1 = self._end(s["b0"]), self._end(s["b1"])
            s["e"] = (e0, e1)
            if e0 == e1:
                self.mark(
                    s["prim"],
                    s["prim"].GetTypeName(),
                    Status.IGNORED,
                    "both ends are static: nothing to simulate",
                )
                continue
            adj[e0].append(k)
            adj[e1].append(k)
        roots = [-1]
        art = set()
        for p in self.prims:
            if p.HasAPI(UsdPhysics.ArticulationRootAPI):
                b = self.body_of(p)
                self.mark(
                    p,
                    "PhysicsArticulationRootAPI",
                    Status.HONOURED,
                    "the joint tree: rooted at the world where a joint reaches it, else at this body"
                    " (floating base)"
                    if b >= 0
                    else "the joint tree of the bodies below, rooted at the world or a floating base",
                )
                if b >= 0:
                    art.add(b)
                else:
                    pre = str(p.GetPath()) + "/"
                    art.update(i for i, q in enumerate(self.body_prims) if str(q.GetPath()).startswith(pre))
        dynamic = [b for b in range(B) if not self.body_static[b]]
        roots += sorted(b for b in dynamic if b in art) + dynamic
        visited = set()
        used = set()

        def take(u, k):
            # Joint k seen from the tree node u: a new child, or a loop closure.
            used.add(k)
            s = self.joint_specs[k]
            e0, e1 = s["e"]
            v = e1 if e0 == u else e0
            if v in visited:
                self.mark(
                    s["prim"],
                    s["prim"].GetTypeName(),
                    Status.IGNORED,
                    "closes a kinematic loop; the engine simulates joint trees only",
                )
                return None
            visited.add(v)
            self._add_joint(s, flip=(e0 != u))
            return v

        for r in roots:
            if r in visited:
                continue
            visited.add(r)
            if r >= 0:
                self._add_free(r)
            # Breadth first over the joints; those marked excludeFromArticulation (how PhysX
            # scenes name their loop closures) are taken only when no other joint grows the tree.
            queue, later = deque([r]), deque()
            while queue or later:
                while queue:
                    u = queue.popleft()
                    for k in adj[u]:
                        if k in used:
                            continue
                        if self.joint_specs[k]["exclude"]:
                            later.append((u, k))
                            continue
                        v = take(u, k)
                        if v is not None:
                            queue.append(v)
                while later and not queue:
                    u, k = later.popleft()
                    if k not in used:
                        v = take(u, k)
                        if v is not None:
                            queue.append(v)
        for s in self.joint_specs:
            # Two bodies joined with collisionEnabled false never collide (a world end has none).
            if not s["collide"] and s["b0"] >= 0 and s["b1"] >= 0:
                self.b.add_exclusion(s["b0"], s["b1"])

    def _add_free(self, r: int):
        self.b.add_joint_free(r, name=f"{self.body_prims[r].GetPath()}:free")

    def _add_joint(self, s, flip: bool):
        e0, e1 = s["e"]
        X0, X1 = s["X0"], s["X1"]
        # A static end is the world: its frame goes to world coordinates.
        if e0 < 0 and s["b0"] >= 0:
            X0 = self._to_world(s["b0"], X0)
        if e1 < 0 and s["b1"] >= 0:
            X1 = self._to_world(s["b1"], X1)
        parent, child, X_p, X_c = (e0, e1, X0, X1) if not flip else (e1, e0, X1, X0)
        sign = -1.0 if flip else 1.0
        kw = {}
        if s["limit"] is not None:
            lo, hi = s["limit"]
            kw["limit"] = (lo, hi) if not flip else (-hi, -lo)
        name = s["name"]
        if s["drive"] is not None and s["type"] in (JointType.HINGE, JointType.SLIDE):
            d = s["drive"]
            kw.update(target_ke=d["ke"], target_kd=d["kd"], drive=True)
            self.report.joint_targets[name] = (sign * d["q"], sign * d["qd"])
        if flip:
            self.mark(
                s["prim"],
                "physics:body0",
                Status.CONVERTED,
                "body0 is the tree child here: the joint is"
                " flipped (body1 -> body0), so its coordinate, limits and targets change sign",
            )
        self.b.add_joint(
            s["type"], parent, child, child_xform=X_c, parent_xform=X_p, axis=s["axis"], name=name, **kw
        )

    def _to_world(self, b, X):
        R, t = self.body_frame[b]
        return R @ X[0] + t, _matrix_to_quat(R @ _quat_to_matrix(X[1]))

    # -- filtering ------------------------------------------------------------------------------
    def _bodies_under(self, prim) -> list:
        b = self.body_of(prim)
        if b >= 0:
            return [b]
        pre = str(prim.GetPath()).rstrip("/") + "/"
        under = [i for i, q in enumerate(self.body_prims) if str(q.GetPath()).startswith(pre)]
        return under or [-1]

    def filtering(self):
        UsdPhysics, Usd = self.UsdPhysics, self.Usd
        for p in self.prims:
            if not p.HasAPI(UsdPhysics.FilteredPairsAPI):
                continue
            mine = self._bodies_under(p)
            n = 0
            for t in self.targets(p, "physics:filteredPairs"):
                q = self.stage.GetPrimAtPath(t)
                if not q or not q.IsValid():
                    raise self.error(
                        p, "physics:filteredPairs", f"targets {t}, which does not exist on the stage"
                    )
                for a in mine:
                    for b in self._bodies_under(q):
                        if a != b:
                            self.b.add_exclusion(a, b)
                            n += 1
            part = (
                p.HasAPI(UsdPhysics.CollisionAPI)
                and self.body_of(p) >= 0
                and sum(g["body"] == self.body_of(p) for g in self.shapes) > 1
            )
            st = Status.CONVERTED if part else Status.HONOURED
            how = f"{n} body pair(s) never collide" + (
                " (applied to the whole body of this collider)" if part else ""
            )
            self.mark(p, "PhysicsFilteredPairsAPI", st, how)
            self.mark(p, "physics:filteredPairs", st, how)
        groups = [p for p in self.prims if p.IsA(UsdPhysics.CollisionGroup)]
        if not groups:
            return
        merged: dict = {}
        for g in groups:
            key = str(self.value(g, "physics:mergeGroup", "")) or str(g.GetPath())
            merged.setdefault(key, []).append(g)
        gid = {}
        for k, (key, gs) in enumerate(merged.items()):
            for g in gs:
                gid[g.GetPath()] = k
        G = len(merged)
        member = np.zeros((G, len(self.shapes)), dtype=bool)
        filt = np.zeros((G, G), dtype=bool)
        invert = np.zeros(G, dtype=bool)
        for g in groups:
            k = gid[g.GetPath()]
            q = Usd.CollectionAPI(g, "colliders").ComputeMembershipQuery()
            for s, sh in enumerate(self.shapes):
                if q.IsPathIncluded(sh["prim"].GetPath()):
                    member[k, s] = True
            for t in self.targets(g, "physics:filteredGroups"):
                if t not in gid:
                    raise self.error(
                        g, "physics:filteredGroups", f"targets {t}, which is not a PhysicsCollisionGroup"
                    )
                filt[k, gid[t]] = True
            invert[k] |= bool(self.value(g, "physics:invertFilteredGroups", False))
            self.mark(g, g.GetTypeName(), Status.HONOURED, "collision filter over its colliders collection")
            for a in ("physics:filteredGroups", "physics:invertFilteredGroups", "physics:mergeGroup"):
                self.mark(
                    g,
                    a,
                    Status.HONOURED,
                    "body exclusions plus explicit shape pairs where a body pair is only partly filtered",
                )
            for prop in g.GetAuthoredProperties():
                if prop.GetName().startswith("collection:colliders"):
                    self.mark(g, prop.GetName(), Status.HONOURED, "the group's members")
            self.mark(g, "CollectionAPI:colliders", Status.HONOURED, "the group's members")
        if not filt.any() and not invert.any():
            return
        # Shape i avoids shape k when a group of i filters a group of k (or, inverted, filters every
        # group but those it lists, ungrouped colliders included); either side's filter suffices.
        reach = np.zeros((G, len(self.shapes)), dtype=bool)  # group g lists a group holding shape s
        for k in range(G):
            reach[k] = member[filt[k]].any(axis=0)
        blocked = np.where(invert[:, None], ~reach, reach)  # (G, S): group k blocks shape s
        deny = (member.T.astype(np.int64) @ blocked.astype(np.int64)) > 0  # (S, S): some group of i blocks k
        deny = deny | deny.T
        pairs: dict = {}
        for i, si in enumerate(self.shapes):
            for k in range(i + 1, len(self.shapes)):
                sk = self.shapes[k]
                a, b = self._end(si["body"]), self._end(sk["body"])
                if a == b:
                    continue
                key = frozenset((si["body"], sk["body"]))
                pairs.setdefault(key, []).append((i, k, bool(deny[i, k])))
        for key, lst in pairs.items():
            if not any(d for _, _, d in lst) or key in self.b.exclusions:
                continue
            self.b.add_exclusion(*tuple(key))
            for i, k, d in lst:
                if not d and self.shapes[i]["enabled"] and self.shapes[k]["enabled"]:
                    self.b.add_contact_pair(self.shapes[i]["index"], self.shapes[k]["index"])

    # -- report sweep ---------------------------------------------------------------------------
    def sweep(self):
        """Every physics-schema property and applied API not yet in the report: IGNORED."""
        Usd = self.Usd
        pred = Usd.TraverseInstanceProxies(Usd.PrimAllPrimsPredicate)
        for p in Usd.PrimRange(self.stage.GetPseudoRoot(), pred):
            if p.IsPseudoRoot():
                continue
            path = p.GetPath()
            if not p.IsDefined():
                why = "an `over` with no `def`: not part of the composed scene"
            elif p.IsAbstract():
                why = "an abstract `class` prim: not part of the scene"
            else:
                why = None
            items = []
            t = p.GetTypeName()
            if t and _schema_family(t):
                items.append((t, _schema_family(t), "prim type"))
            for api in _apis(p):
                fam = _schema_family(api)
                if fam:
                    items.append((api, fam, "API schema"))
            for prop in p.GetAuthoredProperties():
                n = prop.GetName()
                fam = _schema_family(n)
                if fam:
                    items.append((n, fam, "attribute"))
            for n, fam, what in items:
                if self.report.has(path, n):
                    continue
                if why:
                    detail = why
                elif (
                    fam == "UsdPhysics"
                    and what == "attribute"
                    and not p.GetPrimDefinition().GetPropertyDefinition(n)
                ):
                    detail = "custom attribute in the physics namespace (no schema usd-core knows defines it)"
                elif fam == "UsdPhysics":
                    detail = f"UsdPhysics {what} not supported by warpphys"
                else:
                    detail = f"{fam} {what}: the engine has no equivalent"
                if what == "attribute":
                    a = p.GetAttribute(n)
                    if a:
                        v = " ".join(str(a.Get()).split())
                        detail += f" (value {v[:60]}{'...' if len(v) > 60 else ''})"
                self.report.ignored(path, n, detail)

    def build(self):
        self.open()
        self.scene()
        self.bodies()
        self.colliders()
        self.joints()  # may make bodies fixed to the world static
        self.masses()
        self.add_bodies()
        self.add_shapes()
        self.add_joints()
        self.filtering()
        self.sweep()
        return self.b, self.report


def builder_from_usd(path: str):
    """Read a USD stage into a (Builder, ConformanceReport); SceneError on bad input."""
    return _Importer(str(path)).build()


class Coordinates(enum.Enum):
    """How ``load_usd`` builds a stage's joints.

    MAXIMAL: one engine joint per USD joint, for the maximal-coordinate solvers (jacobi,
    colored-gs, pgs); D6 joints with several open axes are an error. REDUCED: the articulation is
    compiled by MuJoCo's compiler into a joint tree (``warpphys.usd_articulation``) for the
    reduced solver (hinges, slides, balls, several joints on a body), loaded as an MJCF model is.
    AUTO: REDUCED when the stage has a revolute, prismatic, spherical or D6 joint, else MAXIMAL
    (the CLI's ``--solver auto``, as for MJCF articulations)."""

    AUTO = "auto"
    MAXIMAL = "maximal"
    REDUCED = "reduced"


def has_articulation(path: str) -> bool:
    """Whether the stage has an enabled joint other than a fixed joint (what AUTO reads); False
    when usd-core cannot open it (the importer then raises its own one-line error)."""
    _, _, Tf, Usd, _, UsdPhysics, _ = _pxr()
    try:
        stage = Usd.Stage.Open(str(path), Usd.Stage.LoadAll)
    except Tf.ErrorException:
        return False
    if stage is None:
        return False
    pred = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
    for p in Usd.PrimRange(stage.GetPseudoRoot(), pred):
        if p.IsA(UsdPhysics.Joint) and not p.IsA(UsdPhysics.FixedJoint):
            en = p.GetAttribute("physics:jointEnabled")
            if not en or en.Get() is None or bool(en.Get()):
                return True
    return False


def load_usd(path, world_count: int = 1, device=None, strict: bool = False,
             coordinates: Coordinates = Coordinates.MAXIMAL):
    """Load a USD stage (.usd, .usda, .usdc, .usdz) into a Model of ``world_count`` worlds.

    ``coordinates`` (Coordinates): MAXIMAL (default) builds the engine joints of the maximal
    solvers; REDUCED compiles the articulation with MuJoCo into ``model.tree`` for the reduced
    solver (``warpphys.usd_articulation``); AUTO picks REDUCED for stages with articulations.

    Returns:
        (model, report): the Model (``model.body_names`` are the rigid bodies' prim paths) and the
        ConformanceReport of every physics attribute and schema on the stage (also
        ``model.report``, as ``load_mjcf`` sets it).
    Raises:
        SceneError naming the prim and attribute for bad input; with ``strict`` also when anything
        authored is ignored.
    """
    if not isinstance(coordinates, Coordinates):
        raise TypeError(f"coordinates must be a warpphys.usd.Coordinates, got {coordinates!r}")
    if coordinates == Coordinates.AUTO:
        coordinates = Coordinates.REDUCED if has_articulation(path) else Coordinates.MAXIMAL
    if coordinates == Coordinates.REDUCED:
        from .usd_articulation import load_usd_reduced

        return load_usd_reduced(path, world_count, device, strict)
    builder, report = builder_from_usd(path)
    if strict:
        report.check_strict()
    model = builder.finalize(world_count, device)
    model.report = report
    return model, report
