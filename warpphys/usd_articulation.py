"""USD articulations in reduced coordinates: the stage's joint tree compiled by MuJoCo.

``load_usd(path, coordinates=Coordinates.REDUCED)`` (and ``Coordinates.AUTO`` on a stage with
joints, the CLI's ``--solver auto``) comes here. The USD importer (``warpphys.usd``) reads the
stage as it does for the maximal solvers (units, up axis, bodies, UsdPhysics mass rules,
colliders, materials, filtering, the joint tree from the world or a floating base); the joints are
then written into a ``mujoco.MjSpec`` and compiled by MuJoCo's compiler (it compiles, it never
steps), and the compiled ``MjModel`` is loaded through the MJCF path (``builder_from_mjmodel``,
``warpphys.tree.build_tree``), so the reduced solver sees the same kind of model an MJCF file
gives. Why this route: the reduced solver's tree is read from MuJoCo's compiled model (body order,
qpos / qvel layout, dof parents, invweight0 for the soft rows), and a second tree builder would
have to reproduce all of it; MuJoCo's compiler also checks the spec (inertia, ranges) by name.

Mapping (one MuJoCo body per RigidBodyAPI prim, named by its prim path; coordinates in SI):

* Bodies: a body reached by a joint is placed where its joint frames coincide (the joint's zero),
  ``X_p X_c^-1`` from the parent; the authored pose is the initial state (a keyframe: the joint
  coordinates that reproduce it). A floating-base root gets a free joint at its authored pose;
  static bodies (disabled, kinematic, fixed to the world) are world children without joints.
  Mass, COM and full inertia as the UsdPhysics mass rules give them (explicit inertial).
* Joints: Revolute -> hinge, Prismatic -> slide, Spherical and a D6 with three free rotations
  (translations locked, no rotation limited or driven) -> ball, Fixed -> no joint (the child is welded to its
  parent, exact), a D6 with any other combination -> one slide per open translation (X, Y, Z) then
  one hinge per open rotation, in the order the joint's PhysicsLimitAPI / PhysicsDriveAPI instances
  are authored (the order of the MJCF joints the asset came from, as Newton's importer reads it);
  axes free of any API follow in X, Y, Z order. The joint's relative transform is then
  ``Trans(t) R_a1(q1) R_a2(q2) ...``: intrinsic angles about the joint frame's axes. A joint whose
  body0 is the tree child is inverted: its hinges come in reverse order before its slides, each
  coordinate negated (limits and targets follow).
* Limits: MuJoCo's soft joint limits (solref 0.02 s, solimp defaults) on each coordinate; a
  one-sided limit gets +-1e10 on the open side. Ball (cone) limits stay ignored.
* Drives (DriveAPI): damping kd becomes the joint's damping (implicit, as MuJoCo's Euler steps
  it); stiffness ke and the targets become a MuJoCo actuator with gain ke and affine bias
  ``ke q* + kd qd* - ke q``, so ``Control.ctrl`` = 0 holds the authored targets and ctrl offsets
  the target position (a drive with ke = 0 and a target velocity: gain kd, ctrl offsets the target
  velocity). A finite maxForce moves the damping into the actuator too and clamps the drive force
  there (MuJoCo's forcerange). Damping-only drives with a zero target velocity have no actuator.
* Contacts: the importer's colliders as MuJoCo geoms (meshes as their hulls); the engine's pair
  filter is the importer's (FilteredPairsAPI, CollisionGroups, joint collisionEnabled), its
  friction per collider the bound material's ``dynamicFriction``; restitution is not simulated by
  the reduced solver's contact law (reported ignored where nonzero).
"""

from __future__ import annotations

import math

import numpy as np

from .errors import SceneError
from .report import Status
from .types import JointType, ShapeType
from .usd import _AXES, _D6_AXES, _DEG, _apis, _Importer, _matrix_to_quat, _quat_to_matrix

ONE_SIDED = 1e10  # [rad or m] the open side of a one-sided limit: never reached
# Authored pose vs the joint: how far the authored relative pose of a joint's bodies may be off
# the joint's own motion before it is reported (float32 USD frames carry ~1e-7 relative error).
POSE_TOL_M, POSE_TOL_RAD = 1e-5, 1e-5


def _rot(k: int, a: float) -> np.ndarray:
    """Rotation by ``a`` [rad] about axis k (0: x, 1: y, 2: z)."""
    c, s = math.cos(a), math.sin(a)
    R = np.eye(3)
    i, j = (k + 1) % 3, (k + 2) % 3
    R[i, i] = R[j, j] = c
    R[j, i], R[i, j] = s, -s
    return R


def decompose(R: np.ndarray, order: list) -> list:
    """Angles [rad] q with R = R_{order[0]}(q0) R_{order[1]}(q1) ... (intrinsic, axes 0..2), for
    1 to 3 distinct axes. One axis: the twist of R about it (exact when R turns about that axis
    only). Two or three: the Tait-Bryan decomposition in that order completed by the missing axis,
    whose angle (zero when R is reachable) is dropped."""
    order = [int(k) for k in order]
    if len(order) == 1:
        q = _matrix_to_quat(R)
        return [2.0 * math.atan2(q[order[0]], q[3])]
    seq = order + [k for k in range(3) if k not in order]
    i, j, k = seq
    par = 1.0 if (i, j, k) in ((0, 1, 2), (1, 2, 0), (2, 0, 1)) else -1.0
    b = math.asin(max(-1.0, min(1.0, par * R[i, k])))
    a = math.atan2(-par * R[j, k], R[k, k])
    c = math.atan2(-par * R[i, j], R[i, i])
    return [a, b, c][: len(order)]


def _angle(R: np.ndarray) -> float:
    """Rotation angle [rad] of R."""
    return math.acos(max(-1.0, min(1.0, 0.5 * (np.trace(R) - 1.0))))


def _wxyz(q) -> list:
    return [float(q[3]), float(q[0]), float(q[1]), float(q[2])]


class ArticulationImporter(_Importer):
    """The USD importer with the joints kept as a tree of MuJoCo joints (``edges``)."""

    def __init__(self, path: str):
        super().__init__(path)
        self.edges = []  # dicts: parent, child (importer body indices, -1 world), X_p, X_c, flip, spec
        self.free_roots = []
        self.joint_qd = {}  # MuJoCo joint name -> initial velocity from an authored joint state

    # -- joints: per-coordinate specs ---------------------------------------------------------------
    def _joint_kind(self, p, spec, kind):
        spec["dofs"] = []
        # PhysX's joint armature (PhysxJointAPI) is MuJoCo's: inertia added to each coordinate's
        # mass-matrix diagonal. The maximal path has no such term and reports it ignored.
        arm = self.value(p, "physxJoint:armature")
        spec["armature"] = 0.0
        if arm is not None:
            arm = float(arm)
            if not (np.isfinite(arm) and arm >= 0):
                raise self.error(p, "physxJoint:armature", f"must be finite and >= 0, got {arm}")
            spec["armature"] = arm
            self.mark(p, "physxJoint:armature", Status.HONOURED,
                      f"{arm:g} (stage units): MuJoCo armature on each of the joint's coordinates"
                      " (kg m^2 for rotations, kg for translations after unit scaling)")
        if kind in ("PhysicsRevoluteJoint", "PhysicsPrismaticJoint"):
            ang = kind == "PhysicsRevoluteJoint"
            ax = _AXES[str(self.value(p, "physics:axis", "X"))]
            self.mark(p, "physics:axis", Status.HONOURED, f"{'XYZ'[ax]} of the joint frame")
            lo = float(self.value(p, "physics:lowerLimit", float("-inf")))
            hi = float(self.value(p, "physics:upperLimit", float("inf")))
            lim, locked = self._limit_r(p, lo, hi, ang, "physics:lowerLimit", "physics:upperLimit", True)
            if locked:
                spec["type"] = JointType.FIXED
                self.mark(p, kind, Status.CONVERTED, "lowerLimit > upperLimit locks it: the child is welded")
                self._drive_unused(p, "angular" if ang else "linear", "the joint is locked")
                return spec
            i = ax + (3 if ang else 0)
            drive = self._drive_r(p, "angular" if ang else "linear", ang)
            spec.update(type=JointType.HINGE, dofs=[dict(i=i, limit=lim, drive=drive,
                                                         state=self._state_r(p, "angular" if ang else "linear", ang))])
            self.mark(p, kind, Status.HONOURED, f"a MuJoCo {'hinge' if ang else 'slide'} joint")
            return spec
        if kind == "PhysicsSphericalJoint":
            spec["type"] = JointType.BALL
            self.mark(p, kind, Status.HONOURED, "a MuJoCo ball joint")
            self._mark_cone_limits(p)
            return spec
        if kind == "PhysicsFixedJoint":
            spec["type"] = JointType.FIXED
            self.mark(p, kind, Status.HONOURED, "no joint: the child body is welded to its parent (exact)")
            return spec
        if kind == "PhysicsJoint":
            return self._d6_r(p, spec)
        self.mark(p, kind, Status.IGNORED, f"joint type {kind} has no engine equivalent: not simulated")
        return None

    def _d6_r(self, p, spec):
        kind = p.GetTypeName()
        state = self._d6_state(p)
        desc = ", ".join(
            f"{_D6_AXES[i]} {'limited' if isinstance(state[i], tuple) else state[i]}" for i in range(6)
        )
        open_t = [i for i in range(3) if state[i] != "locked"]
        open_r = [i for i in range(3, 6) if state[i] != "locked"]
        if not open_t and not open_r:
            spec["type"] = JointType.FIXED
            self.mark(p, kind, Status.CONVERTED, "D6 joint with every axis locked: the child is welded")
            for ax in _D6_AXES:
                self._drive_unused(p, ax, "the axis is locked")
            return spec
        if all(state[i] == "free" for i in range(6)):
            self.mark(p, kind, Status.CONVERTED, "D6 joint with no axis locked or limited: no constraint")
            return None
        driven = any(f"PhysicsDriveAPI:{_D6_AXES[i]}" in _apis(p) for i in open_r)
        if not open_t and len(open_r) == 3 and all(state[i] == "free" for i in open_r) and not driven:
            spec["type"] = JointType.BALL
            self.mark(p, kind, Status.CONVERTED, f"D6 joint ({desc}): a MuJoCo ball joint")
            for ax in _D6_AXES[:3]:
                self._drive_unused(p, ax, f"{ax} is locked")
            return spec
        # Hinge order: the authored order of the axes' LimitAPI / DriveAPI instances.
        seen = []
        for api in _apis(p):
            head, _, inst = api.partition(":")
            if head in ("PhysicsLimitAPI", "PhysicsDriveAPI") and inst in _D6_AXES[3:]:
                k = _D6_AXES.index(inst)
                if k in open_r and k not in seen:
                    seen.append(k)
        rot = seen + [k for k in open_r if k not in seen]
        dofs = []
        for i in open_t + rot:
            ax = _D6_AXES[i]
            lim = None
            if isinstance(state[i], tuple):
                multi = i >= 3 and len(rot) > 1
                lim, _ = self._limit_r(
                    p, state[i][1], state[i][2], i >= 3, f"limit:{ax}:physics:low", f"limit:{ax}:physics:high",
                    not multi,
                )
                self.mark(p, f"PhysicsLimitAPI:{ax}", Status.CONVERTED if multi else Status.HONOURED,
                          f"{ax} limited" + (" (on its angle in the hinge sequence)" if multi else ""))
            dofs.append(dict(i=i, limit=lim, drive=self._drive_r(p, ax, i >= 3), state=self._state_r(p, ax, i >= 3)))
        for i in range(6):
            if i not in open_t + rot:
                self._drive_unused(p, _D6_AXES[i], f"{_D6_AXES[i]} is locked")
        names = [_D6_AXES[i] for i in open_t + rot]
        what = (
            f"D6 joint ({desc}): MuJoCo "
            + " then ".join(("slide " if i < 3 else "hinge ") + _D6_AXES[i] for i in open_t + rot)
            + " on the child body"
        )
        if len(rot) > 1:
            what += (
                " (hinges in the authored LimitAPI / DriveAPI order; the joint rotation is their"
                " intrinsic product, not PhysX's twist and swing)"
            )
        spec.update(type=JointType.HINGE, dofs=dofs, axis_names=names)
        self.mark(p, kind, Status.CONVERTED, what)
        return spec

    def _limit_r(self, p, lo, hi, ang, lo_n, hi_n, exact: bool):
        """(limit (lo, hi) in rad or m, or None; locked) from USD limits (degrees for angles)."""
        if not np.isfinite(lo) and not np.isfinite(hi):
            self.mark(p, lo_n, Status.HONOURED, "unlimited")
            self.mark(p, hi_n, Status.HONOURED, "unlimited")
            return None, False
        if lo > hi:
            for n in (lo_n, hi_n):
                self.mark(p, n, Status.CONVERTED, "lower > upper: the axis is locked")
            return None, True
        f = _DEG if ang else self.mpu
        unit = "rad" if ang else "m"
        out = []
        for v, nm, side in ((lo, lo_n, -1.0), (hi, hi_n, 1.0)):
            if not np.isfinite(v):
                out.append(side * ONE_SIDED)
                self.mark(p, nm, Status.CONVERTED,
                          f"unlimited on this side of a one-sided limit: MuJoCo's range gets {side * ONE_SIDED:g} {unit}")
                continue
            out.append(v * f)
            self.mark(p, nm, Status.HONOURED if exact else Status.CONVERTED,
                      f"{v * f:g} {unit} from the frames' alignment: MuJoCo's soft joint limit (solref 0.02 s)"
                      + ("" if exact else " on this axis's angle in the hinge sequence"))
        return (out[0], out[1]), False

    def _state_r(self, p, inst: str, ang: bool):
        """The joint state (PhysicsJointStateAPI:inst) of a coordinate: (position, velocity) in SI,
        each None where unauthored; the initial coordinate and velocity of the MuJoCo joint."""
        pre = f"state:{inst}:physics:"
        f_x = _DEG if ang else self.mpu
        out = []
        for nm in ("position", "velocity"):
            if self.authored(p, pre + nm):
                v = float(self.value(p, pre + nm, 0.0)) * f_x
                out.append(v)
                self.mark(p, pre + nm, Status.HONOURED,
                          f"initial joint {nm} {v:g} {'rad' if ang else 'm'}{'/s' if nm == 'velocity' else ''}")
            else:
                out.append(None)
        f = float(self.value(p, pre + "appliedForce", 0.0))
        self.mark(p, pre + "appliedForce", Status.HONOURED if f == 0 else Status.IGNORED,
                  "0: no force" if f == 0 else f"{f:g}: a held joint force is not simulated")
        self.mark(p, f"PhysicsJointStateAPI:{inst}", Status.HONOURED, "the coordinate's initial state")
        return tuple(out)

    def _drive_unused(self, p, inst, why):
        api = f"PhysicsDriveAPI:{inst}"
        if api in _apis(p):
            for a in [api] + [f"drive:{inst}:physics:{n}" for n in
                              ("stiffness", "damping", "targetPosition", "targetVelocity", "maxForce", "type")]:
                self.mark(p, a, Status.IGNORED, f"drive on {inst}: {why}")

    def _drive_r(self, p, inst: str, ang: bool):
        """A drive's gains and targets in SI (angular per rad), or None when none is authored."""
        pre = f"drive:{inst}:physics:"
        api = f"PhysicsDriveAPI:{inst}"
        if api not in _apis(p) and not any(
            self.authored(p, pre + a) for a in ("stiffness", "damping", "targetPosition", "targetVelocity")
        ):
            return None
        f_k = (self.kpu * self.mpu**2 / _DEG) if ang else self.kpu
        f_x = _DEG if ang else self.mpu
        f_f = self.kpu * self.mpu**2 if ang else self.kpu * self.mpu
        ke = float(self.value(p, pre + "stiffness", 0.0)) * f_k
        kd = float(self.value(p, pre + "damping", 0.0)) * f_k
        q = float(self.value(p, pre + "targetPosition", 0.0)) * f_x
        qd = float(self.value(p, pre + "targetVelocity", 0.0)) * f_x
        fmax = float(self.value(p, pre + "maxForce", float("inf"))) * f_f
        accel = str(self.value(p, pre + "type", "force")) == "acceleration"
        for nm, v in (("stiffness", ke), ("damping", kd), ("maxForce", fmax)):
            if not (v >= 0):
                raise self.error(p, pre + nm, f"must be >= 0, got {v}")
        u_k, u_d = ("N m/rad", "N m s/rad") if ang else ("N/m", "N s/m")
        actuator = ke > 0 or qd != 0 or np.isfinite(fmax)
        self.mark(p, api, Status.HONOURED,
                  "a MuJoCo actuator on the coordinate (gain and affine bias)" if actuator
                  else "damping only: the coordinate's joint damping (no actuator)")
        self.mark(p, pre + "stiffness", Status.HONOURED, f"actuator gain and position bias {ke:g} {u_k}")
        self.mark(p, pre + "damping", Status.HONOURED,
                  f"{kd:g} {u_d}: " + ("inside the actuator (its force is clamped)" if np.isfinite(fmax)
                                       else "joint damping (implicit, as MuJoCo's Euler)"))
        for nm, v in (("targetPosition", q), ("targetVelocity", qd)):
            self.mark(p, pre + nm, Status.HONOURED,
                      f"{v:g} {'rad' if ang else 'm'}{'/s' if 'Vel' in nm else ''}: in the actuator's bias"
                      " (Control.ctrl = 0 holds it; ctrl offsets the target)" if actuator
                      else "0: no target velocity")
        self.mark(p, pre + "maxForce", Status.HONOURED,
                  f"actuator forcerange +-{fmax:g} {'N m' if ang else 'N'}" if np.isfinite(fmax) else "unlimited")
        if accel:
            self.mark(p, pre + "type", Status.IGNORED, "acceleration drives (gains scaled by the joint's"
                      " inertia) are not supported: the gains act as force gains")
        else:
            self.mark(p, pre + "type", Status.HONOURED, "force drive")
        return dict(ke=ke, kd=kd, q=q, qd=qd, fmax=fmax)

    # -- the tree ---------------------------------------------------------------------------------
    def _add_free(self, r: int):
        self.free_roots.append(r)

    def _add_joint(self, s, flip: bool):
        e0, e1 = s["e"]
        X0, X1 = s["X0"], s["X1"]
        if e0 < 0 and s["b0"] >= 0:
            X0 = self._to_world(s["b0"], X0)
        if e1 < 0 and s["b1"] >= 0:
            X1 = self._to_world(s["b1"], X1)
        parent, child, X_p, X_c = (e0, e1, X0, X1) if not flip else (e1, e0, X1, X0)
        self.edges.append(dict(parent=parent, child=child, X_p=X_p, X_c=X_c, flip=flip, spec=s))
        if flip:
            self.mark(s["prim"], "physics:body0", Status.CONVERTED,
                      "body0 is the tree child here: the joint is inverted (body1 -> body0): its"
                      " coordinates, limits and targets change sign, hinges come in reverse order")

    def _material(self, p):
        friction, restitution = super()._material(p)
        if restitution > 0:
            from pxr import UsdShade

            mat, _ = UsdShade.MaterialBindingAPI(p).ComputeBoundMaterial("physics")
            self.mark(mat.GetPrim(), "physics:restitution", Status.IGNORED,
                      f"{restitution:g}: the reduced solver's contacts follow MuJoCo's soft normal law"
                      " (no restitution)")
        return friction, restitution

    # -- MuJoCo spec ------------------------------------------------------------------------------
    def spec(self):
        """(MjSpec, joint_values): the compiled-to-be articulation and, per MuJoCo joint name, its
        initial coordinate(s) (a float; a ball's (w, x, y, z); a free joint's 7 values)."""
        import mujoco

        sp = mujoco.MjSpec()
        sp.modelname = "usd"
        sp.compiler.degree = False
        sp.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
        sp.option.timestep = float(self.b.timestep)
        sp.option.gravity = [float(x) for x in self.b.gravity]
        edge_of = {e["child"]: e for e in self.edges}
        kids: dict = {}
        B = len(self.body_prims)
        for b in range(B):
            e = edge_of.get(b)
            kids.setdefault(-1 if e is None else e["parent"], []).append(b)
        values: dict = {}
        mj_body = {-1: sp.worldbody}

        def add(b, parent_spec):
            R, t = self.body_frame[b]
            e = edge_of.get(b)
            if e is None:
                pos, quat = t, _matrix_to_quat(R)
            else:
                (p_p, q_p), (p_c, q_c) = e["X_p"], e["X_c"]
                R_rel = _quat_to_matrix(q_p) @ _quat_to_matrix(q_c).T
                pos, quat = p_p - R_rel @ p_c, _matrix_to_quat(R_rel)
            body = parent_spec.add_body(name=str(self.body_prims[b].GetPath()), pos=[float(x) for x in pos],
                                        quat=_wxyz(quat))
            mj_body[b] = body
            if not self.body_static[b]:
                m, I, com = self.body_mass[b]
                body.mass = float(m)
                body.ipos = [float(x) for x in com]
                body.fullinertia = [float(I[0, 0]), float(I[1, 1]), float(I[2, 2]), float(I[0, 1]),
                                    float(I[0, 2]), float(I[1, 2])]
                body.explicitinertial = True
            if b in self.free_roots:
                name = f"{self.body_prims[b].GetPath()}:free"
                body.add_freejoint(name=name)
                values[name] = list(t) + _wxyz(_matrix_to_quat(R))
            elif e is not None:
                self._joints(sp, body, e, values)
            for c in kids.get(b, []):
                add(c, body)

        for b in kids.get(-1, []):
            add(b, sp.worldbody)
        self._geoms(sp, mj_body)
        return sp, values

    def _joints(self, sp, body, e, values):
        import mujoco

        s = e["spec"]
        (p_p, q_p), (p_c, q_c) = e["X_p"], e["X_c"]
        R_p, R_c = _quat_to_matrix(q_p), _quat_to_matrix(q_c)
        # The authored joint transform J' = X_p^-1 T_parent^-1 T_child X_c (MuJoCo parent to child).
        R_a, t_a = (np.eye(3), np.zeros(3)) if e["parent"] < 0 else self.body_frame[e["parent"]]
        R_b, t_b = self.body_frame[e["child"]]
        R_j = R_p.T @ R_a.T @ R_b @ R_c
        t_j = R_p.T @ (R_a.T @ (t_b + R_b @ p_c - t_a) - p_p)
        prim = s["prim"]
        if s["type"] == JointType.FIXED:
            self._pose_check(prim, t_j, _angle(R_j), "the weld")
            return
        if s["type"] == JointType.BALL:
            name = s["name"]
            body.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_BALL, pos=[float(x) for x in p_c],
                           armature=s.get("armature", 0.0) * self.kpu * self.mpu**2)
            values[name] = _wxyz(_matrix_to_quat(R_c @ R_j @ R_c.T))
            self._pose_check(prim, t_j, 0.0, "the ball joint")
            return
        flip = e["flip"]
        sign = -1.0 if flip else 1.0
        # USD's joint transform from frame0 to frame1: J' itself, or its inverse when flipped.
        R_u, t_u = (R_j.T, -R_j.T @ t_j) if flip else (R_j, t_j)
        dofs = s["dofs"]
        rot = [d["i"] - 3 for d in dofs if d["i"] >= 3]
        angles = decompose(R_u, rot) if rot else []
        usd_value = {}
        for d in dofs:
            usd_value[d["i"]] = float(t_u[d["i"]]) if d["i"] < 3 else angles[rot.index(d["i"] - 3)]
        # Residual: what the open coordinates do not reproduce of the authored transform.
        R_hat = np.eye(3)
        for k, a in zip(rot, angles):
            R_hat = R_hat @ _rot(k, a)
        t_hat = np.zeros(3)
        for d in dofs:
            if d["i"] < 3:
                t_hat[d["i"]] = t_u[d["i"]]
        self._pose_check(prim, t_u - t_hat, _angle(R_hat.T @ R_u), "the joint's open axes")
        for d in (reversed(dofs) if flip else dofs):
            i = d["i"]
            name = s["name"] if len(dofs) == 1 else f"{s['name']}:{_D6_AXES[i]}"
            kw = {}
            if d["limit"] is not None:
                lo, hi = d["limit"]
                kw.update(limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                          range=[-hi, -lo] if flip else [lo, hi])
            if s.get("armature", 0.0) > 0:
                kw["armature"] = s["armature"] * self.kpu * (self.mpu**2 if i >= 3 else 1.0)
            drv = d["drive"]
            fmax = drv["fmax"] if drv else float("inf")
            if drv and not np.isfinite(fmax):
                kw["damping"] = drv["kd"]
            body.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_SLIDE if i < 3 else mujoco.mjtJoint.mjJNT_HINGE,
                           pos=[float(x) for x in p_c], axis=[float(x) for x in R_c[:, i % 3]], **kw)
            pos0, vel0 = d.get("state", (None, None))
            if pos0 is not None:
                # An authored joint state sets the coordinate; the bodies' poses follow from it.
                off = abs(pos0 - usd_value[i])
                if off > (POSE_TOL_M if i < 3 else POSE_TOL_RAD):
                    inst = _D6_AXES[i] if s.get("axis_names") else ("linear" if i < 3 else "angular")
                    self.report.converted(prim.GetPath(), f"state:{inst}:physics:position",
                                          f"{pos0:g}: the initial coordinate, {off:.3g} from the bodies'"
                                          " authored pose (the joint state wins: the child starts there)")
                usd_value[i] = pos0
            values[name] = sign * usd_value[i]
            if vel0 is not None:
                self.joint_qd[name] = sign * vel0
            if drv and (drv["ke"] > 0 or drv["qd"] != 0 or np.isfinite(fmax)):
                ke, kd = drv["ke"], drv["kd"]
                # force = gain ctrl + b0 + b1 q + b2 qd, q in MuJoCo's sign: the target flips with it.
                b0 = sign * (ke * drv["q"] + kd * drv["qd"])
                gain = ke if (ke > 0 or drv["qd"] == 0) else kd
                a = sp.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
                a.gaintype = mujoco.mjtGain.mjGAIN_FIXED
                a.biastype = mujoco.mjtBias.mjBIAS_AFFINE
                gp = np.zeros(10)
                gp[0] = gain
                a.gainprm = gp
                bp = np.zeros(10)
                bp[:3] = [b0, -ke, -kd if np.isfinite(fmax) else 0.0]
                a.biasprm = bp
                if np.isfinite(fmax):
                    a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
                    a.forcerange = [-fmax, fmax]

    def _pose_check(self, prim, dt, dr: float, what: str):
        dt = float(np.linalg.norm(dt))
        if dt > POSE_TOL_M or dr > POSE_TOL_RAD:
            self.report.converted(
                prim.GetPath(), "physics:localPos0" if dt > POSE_TOL_M else "physics:localRot0",
                f"the authored poses of the joined bodies are {dt:.3g} m / {dr:.3g} rad off {what}:"
                " the child starts where the joint's coordinates put it",
            )

    def _geoms(self, sp, mj_body):
        import mujoco

        G = mujoco.mjtGeom
        types = {ShapeType.SPHERE: G.mjGEOM_SPHERE, ShapeType.CAPSULE: G.mjGEOM_CAPSULE,
                 ShapeType.CYLINDER: G.mjGEOM_CYLINDER, ShapeType.BOX: G.mjGEOM_BOX, ShapeType.PLANE: G.mjGEOM_PLANE}
        for g in self.shapes:
            body = mj_body[g["body"]]
            name = str(g["prim"].GetPath())
            on = 1 if g["enabled"] else 0
            kw = dict(name=name, pos=[float(x) for x in g["pos"]], quat=_wxyz(g["quat"]), contype=on,
                      conaffinity=on, friction=[float(g["friction"]), 0.005, 0.0001])
            if g["type"] == ShapeType.HULL:
                sp.add_mesh(name=name, uservert=np.asarray(g["verts"], np.float64).reshape(-1).tolist())
                body.add_geom(type=G.mjGEOM_MESH, meshname=name, **kw)
                continue
            size = [float(x) for x in g["size"]]
            if g["type"] == ShapeType.PLANE:
                size = [0.0, 0.0, 1.0]  # infinite (MuJoCo's planes collide as infinite planes)
            body.add_geom(type=types[g["type"]], size=size, **kw)


def compile_usd(path: str):
    """Read a USD stage and compile its articulation with MuJoCo.

    Returns:
        (mjmodel, importer): the compiled ``mujoco.MjModel`` (one body per rigid body, named by
        prim path; keyframe 0 the authored initial state) and the ArticulationImporter (its
        ``report``, ``b`` the maximal Builder it read the stage into).
    Raises:
        SceneError naming the prim and attribute for bad input, or MuJoCo's compiler message.
    """
    import mujoco

    imp = ArticulationImporter(str(path))
    imp.build()
    sp, values = imp.spec()
    sp.add_key(name="usd_authored")
    try:
        m = sp.compile()
    except ValueError as e:  # MuJoCo's compiler errors: its message names the element
        raise SceneError(f"{path}: MuJoCo could not compile the articulation: {' '.join(str(e).split())}") from None
    qpos = m.qpos0.copy()
    for name, v in values.items():
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        a = int(m.jnt_qposadr[j])
        v = np.atleast_1d(np.asarray(v, np.float64))
        qpos[a:a + v.size] = v
    m.key_qpos[0] = qpos
    qvel = _initial_qvel(m, imp, qpos)
    for name, v in imp.joint_qd.items():
        qvel[int(m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)])] = v
    m.key_qvel[0] = qvel
    return m, imp


def _initial_qvel(m, imp, qpos) -> np.ndarray:
    """Joint velocities reproducing the authored body velocities (COM linear and angular, world)
    in the least-squares sense; zero when none is authored."""
    import mujoco

    bodies = [(i, x) for i, x in enumerate(imp.b.bodies) if not x.static]
    if not any(np.any(x.lin_vel != 0) or np.any(x.ang_vel != 0) for _, x in bodies):
        return np.zeros(m.nv)
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    rows, rhs = [], []
    for _, x in bodies:
        bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, x.name)
        jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mujoco.mj_jacBodyCom(m, d, jp, jr, bid)
        rows += [jp, jr]
        rhs += [np.asarray(x.lin_vel, np.float64), np.asarray(x.ang_vel, np.float64)]
    J, v = np.vstack(rows), np.concatenate(rhs)
    qvel = np.linalg.lstsq(J, v, rcond=None)[0]
    res = float(np.abs(J @ qvel - v).max())
    if res > 1e-6 * max(1.0, float(np.abs(v).max())):
        for _, x in bodies:
            p = imp.stage.GetPrimAtPath(x.name)
            for a in ("physics:velocity", "physics:angularVelocity"):
                imp.mark(p, a, Status.CONVERTED, f"projected onto the joint velocities (the authored body"
                         f" velocities leave a residual of {res:.3g} the joints cannot follow)")
    return qvel


def load_usd_reduced(path, world_count: int = 1, device=None, strict: bool = False):
    """``load_usd(..., coordinates=Coordinates.REDUCED)``: (model, report) with ``model.tree`` the
    joint tree of the stage's articulation, compiled by MuJoCo (see the module doc).

    ``model.body_names`` are the prim paths in the tree's order (parents first; the maximal path
    keeps the stage's order), ``model.tree.joint_names`` the MuJoCo joints (a D6 joint's
    ``PRIM:rotX`` ...), ``model.tree.actuator_names`` the drives' actuators (Control.ctrl order).
    """
    from .mjcf import builder_from_mjmodel
    from .tree import build_tree

    m, imp = compile_usd(path)
    report = imp.report
    if strict:
        report.check_strict()
    b = builder_from_mjmodel(m, str(path))
    # The pair filter, friction rule and per-collider materials are the USD importer's.
    src = imp.b
    bnames = [y.name for y in b.bodies]
    body_map = {i: bnames.index(x.name) for i, x in enumerate(src.bodies)}
    body_map[-1] = -1
    names = [s.name for s in b.shapes]
    shape_map = {k: names.index(s.name) for k, s in enumerate(src.shapes)}
    b.exclusions = {frozenset(body_map[x] for x in pair) for pair in src.exclusions}
    b.contact_pairs = [(shape_map[i], shape_map[k]) for i, k in src.contact_pairs]
    b.pair_friction = {frozenset(shape_map[x] for x in key): v for key, v in src.pair_friction.items()}
    for k, s in enumerate(src.shapes):
        t = b.shapes[shape_map[k]]
        # Restitution is reported IGNORED (_material): MuJoCo's soft contacts have none, so it
        # must not reach the shapes, where the speculative contact row would bounce on it.
        t.friction, t.restitution = s.friction, 0.0
        t.collision_type, t.collision_affinity = s.collision_type, s.collision_affinity
    b.friction_combine = src.friction_combine
    b.filter_parent = False
    model = b.finalize(world_count, device)
    model.tree = build_tree(m, world_count, model.device, str(path))
    model.report = report
    return model, report
