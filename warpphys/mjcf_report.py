"""Conformance report of an MJCF model: what warpphys does with every element of MuJoCo's compiled
model (``warpphys.report.ConformanceReport``, the same design as the USD importer's).

Sources name the element as ``kind 'name'`` (``kind #i`` when unnamed: ``geom #3``); names are
either the element's tag (one entry per element: ``body``, ``joint``, ``geom``, ``site``,
``camera``, ``light``, ``sensor``, ``actuator``, ``tendon``, ``equality``, ``mesh``, ``hfield``,
``material``, ``texture``, ``key``, ``pair``, ``exclude``, ``plugin``, ...) or one of its
attributes (``range``, ``condim``, ``user``, ...). ``option`` holds the <option> fields and
``option/flag`` the <flag> bits. Statuses: HONOURED, CONVERTED (how), IGNORED (why; ``--strict``
turns these into an error), REFUSED (the loader raises SceneError naming it).

What counts as authored: the compiled model does not say which values a file wrote, so an
attribute warpphys ignores is listed when its value differs from MuJoCo's default (read from a
reference model MuJoCo compiles here, not from constants written down twice). Every MjModel field
of the per-element arrays is classified below (``_FIELDS``); a field this table does not know (a
later MuJoCo) is listed IGNORED wherever it differs from the default, so nothing is dropped
unlisted. Viewer settings (<visual>, <statistic>) and buffer sizes (<size>) are not physics and
are not listed.
"""

from __future__ import annotations

import functools

import numpy as np

from .activation import activation_problems, force_model_phrase, force_model_problems
from .activation import describe as describe_activation
from .report import ConformanceReport, Status

# MuJoCo defaults, read off a model MuJoCo compiles: one element of each kind, attributes unset.
_REFERENCE_XML = """<mujoco><asset><texture name="t" type="2d" builtin="checker" width="8" height="8"/>
<material name="m"/></asset><worldbody><body><joint name="j"/><geom size="0.1"/><site/><camera/><light/>
</body></worldbody><actuator><motor joint="j"/></actuator><sensor><jointpos joint="j"/></sensor>
<tendon><fixed><joint joint="j" coef="1"/></fixed></tendon><keyframe><key/></keyframe></mujoco>"""


@functools.lru_cache(maxsize=1)
def _reference():
    import mujoco

    return mujoco.MjModel.from_xml_string(_REFERENCE_XML)


# Per-element MjModel arrays and what warpphys does with each. "derived": compiled bookkeeping
# (addresses, counts, bounds) or a value the element entry itself covers; "ignored <why>": listed
# IGNORED where it differs from MuJoCo's default; other values name the handler in _Builder.
_FIELDS = {
    "body": {"derived": "parentid rootid weldid jntnum jntadr dofnum dofadr treeid geomnum geomadr simple"
                        " sameframe pos quat ipos iquat mass subtreemass inertia invweight0 bvhadr bvhnum"
                        " contype conaffinity margin",
             "handled": "mocapid gravcomp",
             "ignored user": "user data is not read",
             "ignored plugin": "engine plugins are not run"},
    "jnt": {"derived": "type qposadr dofadr bodyid limited range solref solimp pos axis stiffness margin actuatorid",
            "handled": "actgravcomp",
            "ignored group": "visual grouping only",
            "ignored actfrclimited": "the actuator force on the joint is not clamped to actuatorfrcrange",
            "ignored actfrcrange": "the actuator force on the joint is not clamped to actuatorfrcrange",
            "ignored stiffnesspoly": "only the linear spring term is simulated",
            "ignored springyield": "spring plasticity is not simulated",
            "ignored plasticadr": "spring plasticity is not simulated",
            "ignored user": "user data is not read"},
    "dof": {"derived": "bodyid jntid parentid treeid Madr simplenum invweight0 M0 length armature damping"
                       " frictionloss",
            "ignored dampingpoly": "only linear damping is simulated",
            "ignored solref": "friction-loss rows are hard bounds (|impulse| <= frictionloss dt), not soft",
            "ignored solimp": "friction-loss rows are hard bounds (|impulse| <= frictionloss dt), not soft"},
    "geom": {"derived": "type contype conaffinity bodyid dataid sameframe size aabb rbound pos quat friction condim",
             "handled": "margin gap solref solimp",
             "ignored solmix": "the two geoms' solref / solimp are averaged (equal solmix)",
             "ignored priority": "frictions combine by the engine's rule whatever the priority",
             "ignored group": "visual grouping only",
             "ignored rgba": "visual only",
             "ignored matid": "visual only",
             "ignored castshadow": "visual only",
             "ignored fluid": "the geom's ellipsoid fluid model (fluidshape) is refused by the loader; the"
                              " inertia-box model runs from <option density viscosity wind>",
             "ignored adhesion": "adhesion is not simulated",
             "ignored surfacevel": "surface velocity (conveyor contacts) is not simulated",
             "ignored user": "user data is not read",
             "ignored plugin": "engine plugins are not run"},
    "site": {"derived": "bodyid type size pos quat sameframe",
             "ignored group": "visual", "ignored rgba": "visual", "ignored matid": "visual",
             "ignored dataid": "visual", "ignored user": "user data is not read"},
    "cam": {"derived": "bodyid targetbodyid mode pos quat pos0 poscom0 mat0 fovy ipd resolution sensorsize"
                       " intrinsic projection output distortion",
            "ignored user": "user data is not read"},
    "actuator": {"derived": "trntype dyntype gaintype biastype trnid gear gainprm biasprm ctrllimited ctrlrange"
                            " forcelimited forcerange actadr actnum ctrladr ctrlnum outadr outnum historyadr"
                            " length0 lengthrange acc0 dynprm actlimited actrange group cranklength"
                            " ctrlspec",
                 "handled": "damping armature dampingpoly actearly",
                 "ignored delay": "actuator delays are not simulated",
                 "ignored history": "actuator delays are not simulated",
                 "ignored user": "user data is not read",
                 "ignored plugin": "engine plugins are not run"},
    "tendon": {"derived": "adr num limited range margin solref_lim solimp_lim solref_fri solimp_fri frictionloss"
                          " stiffness stiffnesspoly damping dampingpoly armature lengthspring length0 invweight0"
                          " treenum treeid actfrclimited actfrcrange springyield plasticadr actuatorid type",
               "ignored group": "visual", "ignored rgba": "visual", "ignored matid": "visual",
               "ignored width": "visual", "ignored user": "user data is not read"},
}


def _fmt(v) -> str:
    a = np.asarray(v)
    if a.ndim == 0:
        return f"{a.item():g}" if np.issubdtype(a.dtype, np.floating) else str(a.item())
    return "[" + " ".join(f"{x:g}" if np.issubdtype(a.dtype, np.floating) else str(x) for x in a.ravel()) + "]"


def _differs(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape != b.shape or not np.array_equal(a, b)


class _Builder:
    def __init__(self, m, source, builder=None, tree=None):
        import mujoco

        self.mj = mujoco
        self.m = m
        self.ref = _reference()
        self.r = ConformanceReport(source)
        self.builder = builder
        self.tree = tree
        D = mujoco.mjtDisableBit
        off = lambda bit: bool(m.opt.disableflags & int(bit))  # noqa: E731
        self.no_constraint = off(D.mjDSBL_CONSTRAINT)
        self.no_limit = self.no_constraint or off(D.mjDSBL_LIMIT)
        self.no_friction = self.no_constraint or off(D.mjDSBL_FRICTIONLOSS)
        self.no_contact = self.no_constraint or off(D.mjDSBL_CONTACT)
        self.no_damper, self.no_spring = off(D.mjDSBL_DAMPER), off(D.mjDSBL_SPRING)
        self.no_equality = self.no_constraint or off(D.mjDSBL_EQUALITY)
        self.no_gravity = off(D.mjDSBL_GRAVITY)

    # -- helpers ---------------------------------------------------------------------------
    def src(self, kind: str, obj, i: int) -> str:
        n = self.mj.mj_id2name(self.m, obj, i)
        return f"{kind} '{n}'" if n else f"{kind} #{i}"

    def generic(self, prefix: str, i: int, source: str, done: set = frozenset()) -> None:
        """The ignored and unclassified fields of element ``i`` of the ``prefix_*`` arrays,
        listed where they differ from the reference model's first element."""
        table = _FIELDS[prefix]
        known = set(table.get("derived", "").split()) | set(table.get("handled", "").split())
        why = {k.split(" ", 1)[1]: v for k, v in table.items() if k.startswith("ignored ")}
        for attr in dir(self.m):
            if not attr.startswith(prefix + "_"):
                continue
            f = attr[len(prefix) + 1:]
            if f in known or f in done:
                continue
            val = getattr(self.m, attr)
            ref = getattr(self.ref, attr, None)
            if not isinstance(val, np.ndarray) or val.ndim == 0 or len(val) <= i:
                continue
            if ref is None or len(ref) == 0:
                default = np.zeros_like(val[i])
            else:
                default = ref[0] if prefix != "body" else ref[min(1, len(ref) - 1)]
            if not _differs(val[i], default):
                continue
            if f == "user" and not np.any(val[i]):
                continue  # user arrays are zero-padded to nuser_*: nothing authored here
            if f == "plugin" and int(np.asarray(val[i]).ravel()[0]) < 0:
                continue
            self.r.ignored(source, f, f"{f}={_fmt(val[i])}: "
                           + why.get(f, f"MuJoCo field {attr} is not read by warpphys"))

    def equality_detail(self, i: int, kind: str) -> str:
        """What the reduced solver does with equality i (warpphys/equality.py)."""
        m, OBJ = self.m, self.mj.mjtObj
        o1, o2 = int(m.eq_obj1id[i]), int(m.eq_obj2id[i])
        if kind in ("connect", "weld"):
            obj = OBJ.mjOBJ_SITE if int(m.eq_objtype[i]) == int(OBJ.mjOBJ_SITE) else OBJ.mjOBJ_BODY
            word = "site" if obj == OBJ.mjOBJ_SITE else "body"
            what = (f"{self.src(word, obj, o1)} to " + ("the world" if obj == OBJ.mjOBJ_BODY and o2 == 0
                                                       else self.src(word, obj, o2)))
            rows = "3 rows (anchor points)" if kind == "connect" else (
                f"6 rows (anchor points, rotation x torquescale {float(m.eq_data[i, 10]):g})")
        else:
            obj = OBJ.mjOBJ_JOINT if kind == "joint" else OBJ.mjOBJ_TENDON
            c = ", ".join(f"{v:g}" for v in m.eq_data[i, :5])
            what = self.src(kind, obj, o1) + (f" = poly({self.src(kind, obj, o2)}), coefficients {c}" if o2 >= 0
                                             else f" held at its reference + {float(m.eq_data[i, 0]):g}")
            rows = "1 row"
        active = "active" if m.eq_active0[i] else "inactive at start (active=false; warpphys.equality.set_active)"
        aref = "aref with Jdot qd" if kind in ("connect", "weld") else "aref"
        return (f"{kind}: {what}; {rows}; {active}; MuJoCo's soft equality in the reduced solver's Gauss-Seidel"
                f" (solref {_fmt(m.eq_solref[i])}, solimp {_fmt(m.eq_solimp[i])}: {aref} and R as"
                " MuJoCo); the maximal solvers refuse it")

    # -- options and flags -----------------------------------------------------------------
    def options(self) -> None:
        import mujoco

        from .mjcf import option_flag_outcomes

        m, o, ref = self.m, self.m.opt, self.ref.opt
        r = self.r
        r.honoured("option", "timestep", f"{o.timestep:g} s: the model's dt (Model.timestep)")
        if self.no_gravity:
            r.honoured("option", "gravity", f"{_fmt(o.gravity)} m/s^2, 0 by <flag gravity=\"disable\"/>")
        else:
            r.honoured("option", "gravity", f"{_fmt(o.gravity)} m/s^2")
        IT = mujoco.mjtIntegrator
        integ = int(o.integrator)
        iname = IT(integ).name.removeprefix("mjINT_").lower()
        how = self.tree.integrator if self.tree is not None else "(not built: the model was refused)"
        status = Status.HONOURED if integ in (int(IT.mjINT_EULER), int(IT.mjINT_IMPLICITFAST)) else Status.CONVERTED
        r.add("option", "integrator", status, f"{iname}: reduced solver {how}; the maximal solvers step"
              " semi-implicit Euler")
        done = {"timestep", "gravity", "integrator", "disableflags", "enableflags"}
        solve = "warpphys's projected Gauss-Seidel solve (SolverConfig.iterations) replaces MuJoCo's"
        why = {
            "tolerance": solve, "ls_tolerance": solve, "ls_iterations": solve, "iterations": solve,
            "solver": solve, "jacobian": solve,
            "noslip_iterations": "no noslip post-pass", "noslip_tolerance": "no noslip post-pass",
            "ccd_iterations": "warpphys's own convex collision runs its fixed iteration count",
            "ccd_tolerance": "warpphys's own convex collision runs its fixed iteration count",
            "sdf_iterations": "SDF geoms are not simulated", "sdf_initpoints": "SDF geoms are not simulated",
            "disableactuator": "actuator groups are not disabled: every actuator acts",
            "fricmix": "frictions combine by the engine's rule (Builder.friction_combine)",
            "solmix": "contacts use the engine's soft step, not a mix of the geoms' solref",
        }
        no_effect = {
            "magnetic": "no effect on dynamics (magnetometer sensors only)",
            "sleep_tolerance": "no effect without <flag sleep>, which is refused",
            "o_margin": "no effect without <flag override>, which is refused",
            "o_solref": "no effect without <flag override>, which is refused",
            "o_solimp": "no effect without <flag override>, which is refused",
            "o_friction": "no effect without <flag override>, which is refused",
        }
        for f in dir(o):
            if f.startswith("_") or f in done:
                continue
            val, dflt = getattr(o, f), getattr(ref, f, None)
            if callable(val) or not _differs(val, dflt):
                continue
            shown = _fmt(val)
            if f == "cone":
                shown = mujoco.mjtCone(int(val)).name.removeprefix("mjCONE_").lower()
            elif f == "solver":
                shown = mujoco.mjtSolver(int(val)).name.removeprefix("mjSOL_").lower()
            elif f == "jacobian":
                shown = mujoco.mjtJacobian(int(val)).name.removeprefix("mjJAC_").lower()
            if f == "cone":
                r.converted("option", f, f"{shown}: the reduced solver solves MuJoCo's pyramidal cone (four soft"
                            " edge rows per contact) with this cone's normal compliance (MuJoCo's R for the"
                            " normal, R_e = 4 R on each edge): friction bounded by |f1| + |f2| <= mu n instead of"
                            " the circle; the maximal solvers use their own contact model")
            elif f == "impratio":
                if int(o.cone) == int(mujoco.mjtCone.mjCONE_PYRAMIDAL):
                    r.honoured("option", f, f"{shown}: divides the reduced solver's pyramid edge regularizer R_e"
                               " (MuJoCo's efc_R); the maximal solvers' contacts do not use it")
                else:
                    r.ignored("option", f, f"{shown}: the elliptic cone is solved as the pyramid with the elliptic"
                              " normal compliance (see cone), which does not use impratio")
            elif f in ("density", "viscosity", "wind"):
                r.converted("option", f, f"{shown}: MuJoCo's inertia-box fluid forces (kernels/fluid.py), applied"
                            " by the reduced solver from the step-start velocities (explicit; MuJoCo's implicit"
                            " integrators also take their velocity derivative); the maximal solvers refuse them")
            elif f in no_effect:
                r.honoured("option", f, f"{shown}: {no_effect[f]}")
            else:
                r.ignored("option", f, f"{shown}: " + why.get(f, f"MuJoCo option {f} is not read by warpphys"))
        for flag, word, action, reason in option_flag_outcomes(m):
            status = {"honoured": Status.HONOURED, "no effect": Status.HONOURED}.get(action, Status.REFUSED)
            detail = f"{word}d: {reason}" if action == "honoured" else f"{word}d: {action}: {reason}"
            r.add("option/flag", flag, status, detail)
        if m.nuserdata:
            r.ignored("size", "nuserdata", f"{m.nuserdata}: user data is not read")

    # -- contacts (model level) ------------------------------------------------------------
    def contacts(self) -> None:
        # Builder.friction_combine (FrictionCombine) where the Builder has one; its default rule,
        # the geometric mean, otherwise.
        combine = getattr(getattr(self.builder, "friction_combine", None), "name", "GEOMETRIC_MEAN")
        self.mu_max = combine == "MAX"
        rule = ("max, as MuJoCo's for equal priorities," if self.mu_max else "geometric mean (MuJoCo: the max)"
                if self.builder is not None else "importer's combination (Builder.friction_combine)")
        self.r.converted("contact", "model", "MuJoCo's soft contact: in the reduced solver MuJoCo's pyramidal cone"
                         " past the geoms' margins (four soft edge rows J_n +- mu J_t per contact with MuJoCo's"
                         " solref / solimp aref and regularizer, in MuJoCo's contact frame; a rigid frictionless"
                         " normal row only against tunnelling while apart); the maximal solvers: contact_hertz,"
                         " contact_damping_ratio and two rigid tangent rows bounded by mu times the normal impulse"
                         " (a Coulomb box); mu is the "
                         f"{rule} of the two shapes' friction[0]"
                         + ("; disabled by <flag contact> / <flag constraint>" if self.no_contact else ""))

    # -- bodies, joints, geoms -------------------------------------------------------------
    def bodies(self) -> None:
        m, OBJ, r = self.m, self.mj.mjtObj, self.r
        r.honoured("body 'world'" if not self.mj.mj_id2name(m, OBJ.mjOBJ_BODY, 0) else self.src("body", OBJ.mjOBJ_BODY, 0),
                   "body", "the world frame; its geoms are static shapes")
        static = np.zeros(m.nbody, bool)
        static[0] = True
        for i in range(1, m.nbody):
            s = self.src("body", OBJ.mjOBJ_BODY, i)
            p = int(m.body_parentid[i])
            nj = int(m.body_jntnum[i])
            static[i] = nj == 0 and static[p]
            if m.body_mocapid[i] >= 0:
                r.add(s, "body", Status.CONVERTED, "mocap body: static at its model pose (MuJoCo's mocap_pos /"
                      " mocap_quat after reset); moving it between steps is not supported yet")
            else:
                how = ("static (welded to the world)" if static[i] else
                       "welded to its parent (fixed joint)" if nj == 0 else f"{nj} joint(s)")
                extra = "; the maximal solvers refuse it (several joints)" if nj > 1 else ""
                r.honoured(s, "body", f"mass {m.body_mass[i]:.6g} kg, inertia and COM as compiled, {how}{extra}")
            if m.body_gravcomp[i] != 0:
                r.honoured(s, "gravcomp", f"{m.body_gravcomp[i]:g}: that fraction of the body's weight cancelled by a"
                           " force at its COM (MuJoCo's qfrc_gravcomp), reduced solver"
                           + (": 0 by <flag gravity>" if self.no_gravity else ""))
            self.generic("body", i, s)

    def joints(self) -> None:
        m, OBJ, r = self.m, self.mj.mjtObj, self.r
        tnames = {0: "free", 1: "ball", 2: "slide", 3: "hinge"}
        for j in range(m.njnt):
            s = self.src("joint", OBJ.mjOBJ_JOINT, j)
            t = int(m.jnt_type[j])
            q, d = int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j])
            nd = {0: 6, 1: 3}.get(t, 1)
            dofs = slice(d, d + nd)
            where = {0: "", 1: f" at {_fmt(m.jnt_pos[j])}"}.get(t, f", axis {_fmt(m.jnt_axis[j])} at {_fmt(m.jnt_pos[j])}")
            r.honoured(s, "joint", f"{tnames[t]}{where}: coordinates of the reduced solver, a joint of the maximal ones")
            if m.jnt_actgravcomp[j]:
                dropped = m.nu == 0 or bool(m.opt.disableflags & int(self.mj.mjtDisableBit.mjDSBL_ACTUATION))
                r.honoured(s, "actgravcomp", "gravity compensation on its dofs counts as actuator force, as in MuJoCo"
                           + (": none, the model has no actuation (MuJoCo drops it too)" if dropped else
                              " (actuatorfrcrange, which would clamp it, is not applied)"))
            if m.jnt_limited[j]:
                if self.no_limit:
                    r.honoured(s, "range", f"{_fmt(m.jnt_range[j])}: off by <flag limit> / <flag constraint>")
                elif t == 1:
                    r.honoured(s, "range", f"{_fmt(m.jnt_range[j])}: a cone on the rotation angle (at most"
                               f" {max(m.jnt_range[j]):g} rad), MuJoCo's soft limit row in the reduced solver; the"
                               " maximal solvers refuse it")
                else:
                    r.honoured(s, "range", f"{_fmt(m.jnt_range[j])}: MuJoCo's soft limit row (solref, solimp,"
                               " margin) in the reduced solver; the maximal solvers' limit rows use joint_hertz")
                    r.honoured(s, "solref", f"{_fmt(m.jnt_solref[j])}: the limit row's reduced-solver softness")
                    r.honoured(s, "solimp", f"{_fmt(m.jnt_solimp[j])}: the limit row's reduced-solver impedance")
                    if m.jnt_margin[j] != 0:
                        r.honoured(s, "margin", f"{m.jnt_margin[j]:g}: the limit row activates this far from the range")
            elif m.jnt_margin[j] != 0:
                r.honoured(s, "margin", f"{m.jnt_margin[j]:g}: no effect (the joint is not limited)")
            if t in (2, 3):
                ref = float(m.qpos0[q])
                if ref != 0:
                    r.honoured(s, "ref", f"{ref:g}: the coordinate's reference (qpos0)")
                if m.qpos_spring[q] != ref:
                    r.honoured(s, "springref", f"{m.qpos_spring[q]:g}: the spring's rest position")
            if m.jnt_stiffness[j] > 0:
                if t in (0, 1):
                    r.honoured(s, "stiffness", f"{m.jnt_stiffness[j]:g}: MuJoCo's spring toward qpos_spring ("
                               + ("position and " if t == 0 else "") + "orientation, explicit) in the reduced"
                               " solver" + (": 0 by <flag spring>" if self.no_spring else ""))
                else:
                    r.honoured(s, "stiffness", f"{m.jnt_stiffness[j]:g} N m/rad (N/m)"
                               + (": 0 by <flag spring>" if self.no_spring else ""))
            for attr, arr, unit in (("damping", m.dof_damping, "implicit, as MuJoCo's Euler"),
                                    ("armature", m.dof_armature, "added to the mass matrix diagonal")):
                v = arr[dofs]
                if np.any(v > 0):
                    note = ": 0 by <flag damper>" if attr == "damping" and self.no_damper else ""
                    maxi = "; the maximal solvers refuse it on ball and free joints" if t in (0, 1) else ""
                    r.honoured(s, attr, f"{_fmt(v if nd > 1 else v[0])}: {unit}{note}{maxi}")
            fl = m.dof_frictionloss[dofs]
            if np.any(fl > 0):
                if self.no_friction:
                    r.honoured(s, "frictionloss", f"{_fmt(fl if nd > 1 else fl[0])}: off by <flag frictionloss>")
                else:
                    r.honoured(s, "frictionloss", f"{_fmt(fl if nd > 1 else fl[0])}: a friction-loss row of the"
                               " reduced solver; the maximal solvers refuse it")
                for dd in range(d, d + nd):
                    self.generic("dof", dd, s)
            else:
                for dd in range(d, d + nd):
                    self.generic("dof", dd, s, done={"solref", "solimp"})  # only friction-loss rows read them
            self.generic("jnt", j, s)

    def geoms(self) -> None:
        import mujoco

        from .mjcf import _GEOM_MAP

        m, OBJ, r = self.m, mujoco.mjtObj, self.r
        G = mujoco.mjtGeom
        for g in range(m.ngeom):
            s = self.src("geom", OBJ.mjOBJ_GEOM, g)
            t = int(m.geom_type[g])
            tn = G(t).name.removeprefix("mjGEOM_").lower()
            body = self.src("body", OBJ.mjOBJ_BODY, int(m.geom_bodyid[g]))
            collide = (m.geom_contype[g] or m.geom_conaffinity[g]) and not self.no_contact
            filt = (f"contype {m.geom_contype[g]} conaffinity {m.geom_conaffinity[g]}"
                    + ("" if collide else " (collides only in <pair>s)"))
            if t not in _GEOM_MAP:
                r.ignored(s, "geom", f"{tn} on {body}: no {tn} shape; the geom is skipped")
                continue
            if t == int(G.mjGEOM_MESH):
                mid = int(m.geom_dataid[g])
                r.converted(s, "geom", f"mesh '{mujoco.mj_id2name(m, OBJ.mjOBJ_MESH, mid) or mid}' on {body}: its"
                            f" convex hull; {filt}")
            else:
                r.honoured(s, "geom", f"{tn} size {_fmt(m.geom_size[g])} on {body}; {filt}")
            fr = m.geom_friction[g]
            r.converted(s, "friction", f"{fr[0]:g}: the Coulomb coefficient, combined per pair by the engine's"
                        " rule (see contact model)")
            cd = int(m.geom_condim[g])
            if cd == 1:
                r.converted(s, "condim", "1: frictionless in the reduced solver (the normal row alone, as MuJoCo);"
                            " the maximal solvers apply friction[0] to every contact")
            elif cd > 3:
                r.ignored(s, "condim", f"{cd}: torsional and rolling friction are not simulated"
                          f" (friction[1:] = {_fmt(fr[1:])}); contacts are condim 3 (the reduced solver: MuJoCo's"
                          f" four condim-3 pyramid edges, their regularizer scaled by 4 / {2 * (cd - 1)} so the"
                          f" normal compliance is that of MuJoCo's {2 * (cd - 1)} edges)")
            if m.geom_margin[g] != 0 or m.geom_gap[g] != 0:
                r.honoured(s, "margin", f"margin={m.geom_margin[g]:g} gap={m.geom_gap[g]:g}: the contact surface"
                           " lies margin - gap outside the shape, so a pair rests at the sum (every solver)")
            for f in ("solref", "solimp"):
                v = getattr(m, "geom_" + f)[g]
                if _differs(v, getattr(self.ref, "geom_" + f)[0]):
                    r.honoured(s, f, f"{_fmt(v)}: the reduced solver's soft normal contact rows (the maximal"
                               " solvers use contact_hertz, contact_damping_ratio)")
            self.generic("geom", g, s)

    # -- the rest --------------------------------------------------------------------------
    def actuators(self) -> None:
        import mujoco

        m, OBJ, r = self.m, mujoco.mjtObj, self.r
        for a in range(int(getattr(m, "nactuator", m.nu))):
            s = self.src("actuator", OBJ.mjOBJ_ACTUATOR, a)
            trn, j = int(m.actuator_trntype[a]), int(m.actuator_trnid[a, 0])
            problems = []
            if trn in (int(mujoco.mjtTrn.mjTRN_TENDON), int(mujoco.mjtTrn.mjTRN_SITE)):
                pass
            elif trn != int(mujoco.mjtTrn.mjTRN_JOINT) or m.jnt_type[j] not in (2, 3):
                problems.append(f"transmission {mujoco.mjtTrn(trn).name} (supported: a hinge or slide joint,"
                                " a tendon, a site)")
            problems += [p.split(": ", 1)[1] for p in activation_problems(m, a, "")]
            problems += force_model_problems(m, a)
            if np.any(m.actuator_gear[a, 1:] != 0):
                problems.append(f"gear {_fmt(m.actuator_gear[a])} (a joint transmission uses gear[0] only)")
            if m.actuator_damping[a] != 0 or m.actuator_armature[a] != 0 or np.any(m.actuator_dampingpoly[a] != 0):
                problems.append("actuator-inherited damping / armature (put them on the joint or tendon)")
            if problems and self.tree is None:
                # Only for a model the loader refused: a loaded model's actuators all run.
                r.add(s, "actuator", Status.REFUSED, "; ".join(problems))
                continue
            jn = (self.src("tendon", OBJ.mjOBJ_TENDON, j) if trn == int(mujoco.mjtTrn.mjTRN_TENDON)
                  else self.src("site", OBJ.mjOBJ_SITE, j) + f" (a wrench, gear {_fmt(m.actuator_gear[a])} in its frame)"
                  if trn == int(mujoco.mjtTrn.mjTRN_SITE) else self.src("joint", OBJ.mjOBJ_JOINT, j))
            ranges = []
            if m.actuator_ctrllimited[a]:
                ranges.append(f"ctrlrange {_fmt(m.actuator_ctrlrange[a])}")
            if m.actuator_forcelimited[a]:
                ranges.append(f"forcerange {_fmt(m.actuator_forcerange[a])}")
            dyn = describe_activation(m, a)
            r.honoured(s, "actuator", f"on {jn}: force = gear ({m.actuator_gear[a, 0]:g}) x ("
                       + force_model_phrase(m, a, "act" if dyn else "ctrl") + ")"
                       + (", " + ", ".join(ranges) if ranges else "") + (", " + dyn if dyn else "")
                       + " in the reduced solver; the maximal solvers refuse actuated models")
            self.generic("actuator", a, s)

    def spatial_path(self, i: int) -> str:
        """A spatial tendon's path as MJCF names it: sites, wrap geoms (with side sites), pulleys."""
        import mujoco

        m, OBJ, W = self.m, mujoco.mjtObj, mujoco.mjtWrap
        parts = []
        for w in range(int(m.tendon_adr[i]), int(m.tendon_adr[i] + m.tendon_num[i])):
            tp, obj = int(m.wrap_type[w]), int(m.wrap_objid[w])
            if tp == int(W.mjWRAP_SITE):
                parts.append(self.src("site", OBJ.mjOBJ_SITE, obj))
            elif tp == int(W.mjWRAP_PULLEY):
                parts.append(f"pulley (divisor {m.wrap_prm[w]:g})")
            elif tp in (int(W.mjWRAP_SPHERE), int(W.mjWRAP_CYLINDER)):
                side = int(round(float(m.wrap_prm[w])))
                kind = "sphere" if tp == int(W.mjWRAP_SPHERE) else "cylinder"
                side_site = f" (side site {self.src('site', OBJ.mjOBJ_SITE, side)})" if side >= 0 else ""
                parts.append(f"wrap over {kind} " + self.src("geom", OBJ.mjOBJ_GEOM, obj) + side_site)
            else:
                parts.append(W(tp).name.removeprefix("mjWRAP_").lower())
        return " -> ".join(parts)

    def listed(self) -> None:
        """Elements warpphys refuses or ignores as a whole."""
        import mujoco

        m, OBJ, r = self.m, mujoco.mjtObj, self.r
        ST = mujoco.mjtSensor
        loaded = set(getattr(self.tree, "tendon_names", ()) or ())
        for i in range(m.ntendon):
            s = self.src("tendon", OBJ.mjOBJ_TENDON, i)
            wraps = range(int(m.tendon_adr[i]), int(m.tendon_adr[i] + m.tendon_num[i]))
            fixed = all(int(m.wrap_type[w]) == int(mujoco.mjtWrap.mjWRAP_JOINT) for w in wraps)
            tn = self.mj.mj_id2name(m, OBJ.mjOBJ_TENDON, i) or f"#{i}"
            if self.tree is not None and tn not in loaded:
                r.add(s, "tendon", Status.REFUSED, "tendons are not supported")
                continue
            if not fixed:
                r.honoured(s, "tendon", "spatial: " + self.spatial_path(i) + "; length and Jacobian from the"
                           " body frames each step; limit, friction-loss rows, stiffness, damping, tendon"
                           " actuators in the reduced solver; the maximal solvers refuse tendons")
                self.generic("tendon", i, s)
                continue
            joints = ", ".join(f"{m.wrap_prm[w]:g} x " + self.src("joint", OBJ.mjOBJ_JOINT, int(m.wrap_objid[w]))
                               for w in wraps)
            r.honoured(s, "tendon", f"fixed: length = {joints}; limit, friction-loss rows, stiffness, damping,"
                       " armature in the reduced solver; the maximal solvers refuse tendons")
            self.generic("tendon", i, s)
        for i in range(m.neq):
            s = self.src("equality", OBJ.mjOBJ_EQUALITY, i)
            kind = mujoco.mjtEq(int(m.eq_type[i])).name.removeprefix("mjEQ_").lower()
            if self.no_equality:
                r.honoured(s, "equality", f"{kind}: off by <flag equality> / <flag constraint>, as in MuJoCo")
            elif kind in ("connect", "weld", "joint", "tendon"):
                r.honoured(s, "equality", self.equality_detail(i, kind))
            else:
                r.add(s, "equality", Status.REFUSED, f"{kind}: not supported (supported: connect, weld, joint,"
                      " tendon)")
        for i in range(getattr(m, "nflex", 0)):
            r.add(self.src("flex", OBJ.mjOBJ_FLEX, i), "flex", Status.REFUSED, "flex objects are not supported")
        for i in range(m.nsensor):
            s = self.src("sensor", OBJ.mjOBJ_SENSOR, i)
            try:
                tn = ST(int(m.sensor_type[i])).name.removeprefix("mjSENS_").lower()
            except ValueError:
                tn = str(int(m.sensor_type[i]))
            r.ignored(s, "sensor", f"{tn}: sensors are not computed")
            if m.nuser_sensor and np.any(m.sensor_user[i]):
                r.ignored(s, "user", f"user={_fmt(m.sensor_user[i])}: user data is not read")
        # Sites on a spatial tendon's path (wrap objects, or side sites of its wrap geoms) are read.
        W = mujoco.mjtWrap
        on_path = {int(m.wrap_objid[w]) for w in range(m.nwrap) if int(m.wrap_type[w]) == int(W.mjWRAP_SITE)}
        on_path |= {int(round(float(m.wrap_prm[w]))) for w in range(m.nwrap)
                    if int(m.wrap_type[w]) in (int(W.mjWRAP_SPHERE), int(W.mjWRAP_CYLINDER))}
        for i in range(m.nsite):
            s = self.src("site", OBJ.mjOBJ_SITE, i)
            if i in on_path and self.tree is not None:
                r.honoured(s, "site", "a point of a spatial tendon's path (its position on its body)")
            else:
                r.ignored(s, "site", "sites are frames for sensors, spatial tendons and visuals; no tendon"
                          " here passes through this one")
            self.generic("site", i, s, done={"group", "rgba", "matid", "dataid"})
        for i in range(m.ncam):
            s = self.src("camera", OBJ.mjOBJ_CAMERA, i)
            r.ignored(s, "camera", "visual: cameras are not rendered")
            self.generic("cam", i, s)
        for i in range(m.nlight):
            r.ignored(self.src("light", OBJ.mjOBJ_LIGHT, i), "light", "visual: lights are not rendered")
        visual = (("material", OBJ.mjOBJ_MATERIAL, m.nmat), ("texture", OBJ.mjOBJ_TEXTURE, m.ntex),
                  ("skin", OBJ.mjOBJ_SKIN, m.nskin))
        for kind, obj, n in visual:
            for i in range(n):
                r.ignored(self.src(kind, obj, i), kind, f"visual: {kind}s are not rendered")
        for i in range(m.nmesh):
            r.converted(self.src("mesh", OBJ.mjOBJ_MESH, i), "mesh", f"{m.mesh_vertnum[i]} vertices: its geoms"
                        " collide as the convex hull")
        for i in range(m.nhfield):
            r.converted(self.src("hfield", OBJ.mjOBJ_HFIELD, i), "hfield", f"{m.hfield_nrow[i]} x {m.hfield_ncol[i]}"
                        " grid: its geoms collide as the triangulated surface (MuJoCo's diagonal split) with a"
                        " solid below, the compiled hfield_data as MuJoCo steps it (Model.set_heightfield"
                        " replaces it); at most 16 contacts per pair (MuJoCo: 50)")
        for kind, obj, n in (("numeric", OBJ.mjOBJ_NUMERIC, m.nnumeric), ("text", OBJ.mjOBJ_TEXT, m.ntext),
                             ("tuple", OBJ.mjOBJ_TUPLE, m.ntuple)):
            for i in range(n):
                r.ignored(self.src(kind, obj, i), kind, "custom data is not read")
        for i in range(m.nplugin):
            r.ignored(self.src("plugin", OBJ.mjOBJ_PLUGIN, i), "plugin", "engine plugins are not run")
        for i in range(m.nkey):
            s = self.src("key", OBJ.mjOBJ_KEY, i)
            if i > 0:
                r.ignored(s, "key", "only keyframe 0 sets the initial state")
                continue
            r.honoured(s, "key", "qpos and qvel are the initial state")
            if m.key_time[0] != 0:
                r.ignored(s, "time", f"{m.key_time[0]:g}: the run's time starts at 0")
            if m.nu and np.any(m.key_ctrl[0]):
                r.ignored(s, "ctrl", f"{_fmt(m.key_ctrl[0])}: Control.ctrl starts at zero")
            if m.na and np.any(m.key_act[0]):
                r.honoured(s, "act", f"{_fmt(m.key_act[0])}: the initial State.act (actuator activations)")

    def pairs(self) -> None:
        import mujoco

        m, OBJ, r, ref = self.m, mujoco.mjtObj, self.r, _reference()
        explicit = getattr(self.builder, "pair_friction", None)  # the pair's own mu, where the Builder has them
        for p in range(m.npair):
            s = self.src("pair", OBJ.mjOBJ_PAIR, p)
            g1, g2 = int(m.pair_geom1[p]), int(m.pair_geom2[p])
            a, b = self.src("geom", OBJ.mjOBJ_GEOM, g1), self.src("geom", OBJ.mjOBJ_GEOM, g2)
            r.honoured(s, "pair", f"{a} and {b} always tested"
                       + ("; no contacts by <flag contact> / <flag constraint>" if self.no_contact else ""))
            f1, f2 = float(m.geom_friction[g1, 0]), float(m.geom_friction[g2, 0])
            mu = max(f1, f2) if self.mu_max else float(np.sqrt(f1 * f2))
            if explicit:
                r.honoured(s, "friction", f"{m.pair_friction[p, 0]:g}: the pair's Coulomb coefficient")
            elif self.builder is not None and not np.isclose(m.pair_friction[p, 0], mu, rtol=1e-6, atol=0.0):
                r.ignored(s, "friction", f"{m.pair_friction[p, 0]:g}: the pair's mu is {mu:g} from its geoms")
            pd = int(m.pair_dim[p])
            if pd == 1:
                r.converted(s, "condim", "1: frictionless in the reduced solver; the maximal solvers apply friction")
            elif pd > 3:
                r.ignored(s, "condim", f"{pd}: torsional and rolling friction are not simulated; contacts are condim"
                          f" 3 (the reduced solver: four pyramid edges with the normal compliance of {2 * (pd - 1)})")
            for f, why in (("margin", "the engine's contact_margin applies"), ("gap", "the engine's contact_margin applies")):
                v = getattr(m, "pair_" + f)[p]
                if v != 0:
                    r.ignored(s, f, f"{v:g}: {why}")
            for f, dflt in (("solref", ref.geom_solref[0]), ("solimp", ref.geom_solimp[0]),
                            ("solreffriction", np.zeros(2))):
                v = getattr(m, "pair_" + f)[p]
                if _differs(v, dflt):
                    r.ignored(s, f, f"{_fmt(v)}: contacts use the engine's soft step")
        for k, sig in enumerate(m.exclude_signature):
            b1, b2 = int(sig >> 16), int(sig & 0xFFFF)
            r.honoured(f"exclude #{k}", "exclude", f"no contacts between {self.src('body', OBJ.mjOBJ_BODY, b1)}"
                       f" and {self.src('body', OBJ.mjOBJ_BODY, b2)}")

    def solvers(self) -> None:
        if self.builder is not None and self.builder.maximal_unsupported:
            self.r.honoured("model", "solvers", "the reduced solver runs it; the maximal solvers (jacobi,"
                            " colored-gs, pgs) refuse: " + "; ".join(self.builder.maximal_unsupported))


def mjcf_report(m, source: str = "<mjcf>", builder=None, tree=None, error: str | None = None,
                dropped_sensors=None) -> ConformanceReport:
    """The conformance report of a compiled ``mujoco.MjModel``.

    ``builder`` (the Builder ``warpphys.mjcf.builder_from_mjmodel`` made) and ``tree`` (the
    reduced solver's ``warpphys.tree.Tree``) supply facts of the loaded model (the friction rule,
    the integrator, what the maximal solvers refuse); without them (a model the loader refuses)
    those entries say less, and elements are marked REFUSED by the reasons the loader gives;
    ``error`` (the loader's SceneError message) is then the entry ``model load``, the
    authoritative word. ``dropped_sensors`` (warpphys.mjcf.compile_mjcf_dropping_sensors: the
    compiler's message and the (name, type) of the sensors removed before compiling) lists
    those sensors as ignored. Never raises for content.
    """
    b = _Builder(m, source, builder, tree)
    if error is not None:
        b.r.add("model", "load", Status.REFUSED, error)
    if dropped_sensors is not None:
        msg, sensors = dropped_sensors
        for k, (name, kind) in enumerate(sensors):
            b.r.ignored(f"sensor '{name}'" if name else f"sensor #{k}", "sensor",
                        f"{kind}: removed before compiling (MuJoCo's compiler refused the model's sensors: {msg});"
                        " sensors are not computed")
    b.options()
    b.contacts()
    b.bodies()
    b.joints()
    b.geoms()
    b.actuators()
    b.pairs()
    b.listed()
    b.solvers()
    return b.r
