"""Recording a run for viewing: a rerun recording (.rrd, or a spawned viewer) and a USD stage.

``RerunRecorder`` logs the chosen worlds of a Model: every collision shape as a rerun primitive
under its body, each body's pose over time (``rr.Transform3D`` on the timelines ``sim_time``
[s] and ``step``), the contacts of the last step (points and normals) and per-world scalar
plots (total energy [J], deepest penetration [m], joint constraint error [m] and [rad]).
``UsdRecorder`` writes one world's trajectory as a USD stage: one Xform per body with
time-sampled translate and orient ops, its collision shapes as UsdGeom prims under it.

Entity layout of a rerun recording (``{b}``, ``{s}``: body and shape names, escaped)::

    world_{w}/{b}                 Transform3D per logged time (body frame in the world)
    world_{w}/{b}/{s}             static Transform3D (shape frame in the body) + primitive
    world_{w}/ground/{s}          shapes on the world body (shape frame in the world)
    world_{w}/contacts            Points3D (+ AnyValues depth [m], force [N]) of the last step
    world_{w}/contacts/normals    Arrows3D along the contact normals
    plots/energy/world_{w}        Scalars: kinetic + gravitational potential energy [J]
    plots/penetration/world_{w}   Scalars: deepest contact penetration [m] (0 when none)
    plots/joint_error/world_{w}   Scalars: largest joint anchor separation [m]
    plots/joint_angle_error/world_{w}  Scalars: largest joint axis misalignment [rad]

(``ground`` and ``contacts`` get a trailing ``_`` when a body already has that name.)
"""

from __future__ import annotations

import os
import shutil
import sys
import warnings

import numpy as np

from .errors import WarpphysError
from .types import JointType, Model, ShapeType, State

# Half extent [m] drawn for a plane whose MJCF size is 0 (infinite there).
PLANE_DRAW_HALF = 10.0
# Length [m] of a drawn contact normal.
NORMAL_DRAW_LENGTH = 0.05

_PALETTE = np.array([[230, 159, 0], [86, 180, 233], [0, 158, 115], [240, 228, 66], [0, 114, 178],
                     [213, 94, 0], [204, 121, 167], [153, 153, 153]], np.uint8)
_GROUND_COLOR = (120, 120, 120)
# Shape types added after this module was written are drawn when listed here; others are
# reported (a warning naming the shape) and left out of the drawing.
_ELLIPSOID = getattr(ShapeType, "ELLIPSOID", None)


_DRAWN = {ShapeType.PLANE, ShapeType.SPHERE, ShapeType.CAPSULE, ShapeType.CYLINDER, ShapeType.BOX,
          ShapeType.HULL} | ({_ELLIPSOID} if _ELLIPSOID is not None else set())


def _undrawn(model: Model, drawn) -> None:
    missing = [f"{s.name} ({s.type.name.lower()})" for s in model.shapes if s.type not in drawn]
    if missing:
        warnings.warn("recording: shapes of a type the recorder cannot draw are left out: " + ", ".join(missing),
                      stacklevel=3)


# -- host math (float64, batched over leading axes) -----------------------------------------
def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (..., 4) quaternions (x, y, z, w)."""
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def _qrot(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate (..., 3) vectors by (..., 4) unit quaternions."""
    u, w = q[..., :3], q[..., 3:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def _qmat(q: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices of (..., 4) unit quaternions."""
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], -2)


# -- per-world measurements ------------------------------------------------------------------
def world_rows(arr, worlds) -> np.ndarray:
    """``arr.numpy()[worlds]`` for a per-world array (leading dimension W), copying only the
    chosen worlds' rows off a GPU (on the CPU ``numpy()`` is a view of the whole array)."""
    w = [int(i) for i in worlds]
    if arr.device.is_cpu:
        return arr.numpy()[w]
    return np.stack([arr[i:i + 1].numpy()[0] for i in w])


def world_energy(model: Model, state: State, worlds) -> np.ndarray:
    """(len(worlds),) total mechanical energy [J] of each world: sum over dynamic bodies of
    1/2 m |v|^2 + 1/2 w . (R I R^T) w - m g . c (v, w: COM and angular velocity; c: world COM;
    I: body-frame inertia about the COM; g: the world's gravity). Static bodies count nothing."""
    w = np.asarray(worlds)
    q = world_rows(state.body_q, w).astype(np.float64)
    qd = world_rows(state.body_qd, w).astype(np.float64)
    m = world_rows(model.body_mass, w).astype(np.float64) * ~model.body_static
    inertia = world_rows(model.body_inertia, w).astype(np.float64)
    com = world_rows(model.body_com, w).astype(np.float64)
    g = world_rows(model.gravity, w).astype(np.float64)
    R = _qmat(q[..., 3:])
    v, omega = qd[..., :3], qd[..., 3:]
    Iw_omega = np.einsum("nbij,nbjk,nblk,nbl->nbi", R, inertia, R, omega)
    kinetic = 0.5 * m * np.einsum("nbi,nbi->nb", v, v) + 0.5 * np.einsum("nbi,nbi->nb", omega, Iw_omega)
    c = q[..., :3] + _qrot(q[..., 3:], com)
    potential = -m * np.einsum("nbi,ni->nb", c, g)
    return (kinetic + potential).sum(axis=1)


def world_joint_error(model: Model, state: State, worlds):
    """Largest joint constraint violation in each world, ((n,), (n,)): anchor separation [m]
    normal to the free directions and axis misalignment [rad], with the definitions of
    ``warpphys.diagnostics.joint_errors`` (vectorized here over joints and the chosen worlds)."""
    w = np.asarray(worlds)
    n = len(w)
    jt = model.joint_type_np.astype(np.int64)
    keep = np.nonzero(jt != int(JointType.FREE))[0]
    if keep.size == 0:
        return np.zeros(n), np.zeros(n)
    jt = jt[keep]
    q = world_rows(state.body_q, w).astype(np.float64)
    Xp = model.arrays.joint_X_p.numpy().astype(np.float64)[keep]
    Xc = model.arrays.joint_X_c.numpy().astype(np.float64)[keep]
    axis = model.arrays.joint_axis.numpy().astype(np.float64)[keep]
    parent, child = model.joint_parent_np[keep], model.joint_child_np[keep]
    ident = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    qp = np.where((parent < 0)[None, :, None], ident, q[:, np.maximum(parent, 0)])
    qc = q[:, child]
    qa = _qmul(qp[..., 3:], Xp[None, :, 3:])
    qb = _qmul(qc[..., 3:], Xc[None, :, 3:])
    d = (qc[..., :3] + _qrot(qc[..., 3:], Xc[None, :, :3])) - (qp[..., :3] + _qrot(qp[..., 3:], Xp[None, :, :3]))
    aa = _qrot(qa, np.broadcast_to(axis, qa.shape[:-1] + (3,)))
    ab = _qrot(qb, np.broadcast_to(axis, qb.shape[:-1] + (3,)))
    slide = (jt == int(JointType.SLIDE))[None, :, None]
    d = np.where(slide, d - aa * np.einsum("nji,nji->nj", aa, d)[..., None], d)
    sep = np.linalg.norm(d, axis=-1)
    hinge_ang = np.arctan2(np.linalg.norm(np.cross(aa, ab), axis=-1), np.einsum("nji,nji->nj", aa, ab))
    e = _qmul(qb, qa * np.array([-1.0, -1.0, -1.0, 1.0]))
    rel_ang = 2.0 * np.arctan2(np.linalg.norm(e[..., :3], axis=-1), np.abs(e[..., 3]))
    ang = np.where(jt == int(JointType.HINGE), hinge_ang,
                   np.where(np.isin(jt, (int(JointType.SLIDE), int(JointType.FIXED))), rel_ang, 0.0))
    return sep.max(axis=1), ang.max(axis=1)


def parse_worlds(worlds, world_count: int, what: str = "worlds") -> tuple:
    """Validate world indices against ``world_count``; returns them as a tuple of ints, in the
    order given, duplicates dropped. Raises WarpphysError naming the offending value."""
    out = []
    for x in worlds:
        i = int(x)
        if not 0 <= i < world_count:
            raise WarpphysError(f"{what}: world {i} is out of range; the run has {world_count} worlds"
                                f" (0..{world_count - 1})")
        if i not in out:
            out.append(i)
    if not out:
        raise WarpphysError(f"{what}: no world chosen")
    return tuple(out)


def _check_writable(path: str, what: str) -> None:
    d = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise WarpphysError(f"{what} {path}: is a directory, expected a file path")
    if not os.path.isdir(d):
        raise WarpphysError(f"{what} {path}: directory {d} does not exist")
    if not os.access(d, os.W_OK):
        raise WarpphysError(f"{what} {path}: directory {d} is not writable")


def _unique_names(names, escape) -> list:
    """Names made path-safe by ``escape`` and unique (a repeat gets its index appended). A USD
    prim path (a scene imported from USD) contributes its last element."""
    out, seen = [], set()
    for i, n in enumerate(names):
        n = n.rstrip("/").rsplit("/", 1)[-1] if n.startswith("/") else n
        e = escape(n)
        if e in seen:
            e = escape(f"{n}_{i}")
        seen.add(e)
        out.append(e)
    return out


def _shape_names(model: Model, escape) -> list:
    """(S,) shape names, unique among the shapes of one body (the path under it)."""
    out = [""] * len(model.shapes)
    for body in {sh.body for sh in model.shapes}:
        ks = [k for k, sh in enumerate(model.shapes) if sh.body == body]
        for k, n in zip(ks, _unique_names([model.shapes[k].name or f"shape{k}" for k in ks], escape)):
            out[k] = n
    return out


def _free_name(name: str, taken) -> str:
    """``name``, or it with underscores appended until no body uses it."""
    while name in taken:
        name += "_"
    return name


def hull_mesh(model: Model, k: int):
    """The convex hull the engine uses for shape ``k``: (V, 3) vertices [m, shape frame] and a
    list of faces, each an array of vertex indices counter-clockwise about the outward normal."""
    a = model.arrays
    vs, vc = int(a.shape_vert_start.numpy()[k]), int(a.shape_vert_count.numpy()[k])
    fs, fc = int(a.shape_face_start.numpy()[k]), int(a.shape_face_count.numpy()[k])
    verts = a.hull_vert.numpy()[vs:vs + vc].astype(np.float64)
    fvs, fvc, fv = a.face_vert_start.numpy(), a.face_vert_count.numpy(), a.face_vert.numpy()
    faces = [fv[fvs[f]:fvs[f] + fvc[f]] - vs for f in range(fs, fs + fc)]
    return verts, faces


def _plane_half(shape) -> tuple:
    sx, sy = float(shape.size[0]), float(shape.size[1])
    return (sx if sx > 0 else PLANE_DRAW_HALF, sy if sy > 0 else PLANE_DRAW_HALF)


def spawn_viewer_check() -> str:
    """Path of a rerun viewer that can open a window here; raises WarpphysError saying why not."""
    exe = shutil.which("rerun") or shutil.which("rerun", path=os.path.dirname(sys.executable))
    if exe is None:
        raise WarpphysError("--rerun-spawn: no rerun viewer executable found (install rerun-sdk, which ships"
                            " `rerun`); or write a file with --rerun FILE.rrd and open it elsewhere")
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise WarpphysError("--rerun-spawn: no display to open the rerun viewer on (DISPLAY and WAYLAND_DISPLAY"
                            " are unset); write a file with --rerun FILE.rrd and open it with `rerun FILE.rrd`"
                            " where there is a display")
    return exe


class RerunRecorder:
    """Log chosen worlds of a run to a rerun recording.

    Args:
        model: the Model being stepped.
        path: .rrd file to write (None: no file; then ``spawn`` must be set).
        worlds: world indices to log (validated against ``model.world_count``).
        spawn: also spawn a rerun viewer and stream to it (raises WarpphysError when no viewer
            can open a window here).
        contacts: log contact points and normals (needs ``solver`` in ``log``).

    ``log(state, solver, t, step)`` logs one time; ``close()`` flushes and closes the file (also
    on leaving a ``with`` block). Only the chosen worlds are read back from the device.
    """

    def __init__(self, model: Model, path: str | None, worlds=(0,), spawn: bool = False,
                 contacts: bool = True, application_id: str = "warpphys"):
        import rerun as rr

        self.rr = rr
        self.model = model
        self.worlds = parse_worlds(worlds, model.world_count, "view worlds")
        self.path = path
        self.contacts = contacts
        if path is None and not spawn:
            raise WarpphysError("RerunRecorder: give a path to write or spawn=True")
        if path is not None:
            _check_writable(path, "--rerun")
        rec = rr.RecordingStream(application_id)
        # Wall-clock log time would make the file differ run to run and costs a column.
        rec.set_log_time_enabled(False)
        sinks = []
        if spawn:
            exe = spawn_viewer_check()
            from rerun._spawn import _spawn_viewer

            pid = _spawn_viewer(executable_path=exe)
            if pid is not None and not _alive(pid):
                raise WarpphysError("--rerun-spawn: the rerun viewer exited at start (no usable display?);"
                                    " write a file with --rerun FILE.rrd instead")
            sinks.append(rr.GrpcSink("rerun+http://127.0.0.1:9876/proxy"))
        if path is not None:
            sinks.append(rr.FileSink(path))
        try:
            rec.set_sinks(*sinks)
        except Exception as e:  # rerun reports sink failures as assorted exception types
            raise WarpphysError(f"--rerun {path}: cannot open for writing: {e}") from None
        self.rec = rec
        self.body_paths = _unique_names(model.body_names, rr.escape_entity_path_part)
        self.shape_paths = _shape_names(model, rr.escape_entity_path_part)
        # Containers beside the bodies: renamed if a body already has the name.
        self.ground = _free_name("ground", self.body_paths)
        self.contacts_name = _free_name("contacts", self.body_paths)
        self._dynamic = np.nonzero(~model.body_static)[0]
        # Free joints constrain nothing: no joint-error plot for a scene of free bodies only.
        self._constrained = bool(np.any(model.joint_type_np != int(JointType.FREE)))
        self._log_static()

    # entity paths --------------------------------------------------------------------------
    def body_entity(self, world: int, body: int) -> str:
        return f"world_{world}/{self.body_paths[body]}"

    def shape_entity(self, world: int, k: int) -> str:
        b = self.model.shapes[k].body
        parent = f"world_{world}/{self.ground}" if b < 0 else self.body_entity(world, b)
        return f"{parent}/{self.shape_paths[k]}"

    # static content ------------------------------------------------------------------------
    def _primitive(self, k: int, color):
        rr, s = self.rr, self.model.shapes[k]
        t, size = s.type, s.size
        solid = rr.components.FillMode.Solid
        if t == ShapeType.BOX:
            return rr.Boxes3D(half_sizes=[size], colors=[color], fill_mode=solid)
        if t == ShapeType.SPHERE:
            return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=[color], fill_mode=solid)
        if t == ShapeType.CAPSULE:
            # rerun's capsule runs from its translation along +z for `length`; ours is centered.
            return rr.Capsules3D(lengths=[2.0 * size[1]], radii=[size[0]], translations=[[0.0, 0.0, -size[1]]],
                                 colors=[color], fill_mode=solid)
        if t == ShapeType.CYLINDER:
            return rr.Cylinders3D(lengths=[2.0 * size[1]], radii=[size[0]], colors=[color], fill_mode=solid)
        if t == ShapeType.PLANE:
            hx, hy = _plane_half(s)
            return rr.Boxes3D(half_sizes=[[hx, hy, 0.0]], colors=[_GROUND_COLOR], fill_mode=solid)
        if t == _ELLIPSOID:
            return rr.Ellipsoids3D(half_sizes=[size], colors=[color], fill_mode=solid)
        if t != ShapeType.HULL:
            return None
        verts, faces = hull_mesh(self.model, k)
        # One vertex copy per face so each face renders flat with its own normal.
        pos, nrm, tri = [], [], []
        for f in faces:
            p = verts[f]
            n = np.cross(p[1] - p[0], p[2] - p[0])
            n /= np.linalg.norm(n) or 1.0
            base = len(pos)
            pos.extend(p)
            nrm.extend([n] * len(f))
            tri.extend([base, base + i, base + i + 1] for i in range(1, len(f) - 1))
        return rr.Mesh3D(vertex_positions=np.array(pos), vertex_normals=np.array(nrm),
                         triangle_indices=np.array(tri, np.uint32), albedo_factor=color)

    def _log_static(self) -> None:
        rr, rec, model = self.rr, self.rec, self.model
        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        _undrawn(model, _DRAWN)
        for w in self.worlds:
            for k, s in enumerate(model.shapes):
                color = tuple(int(c) for c in _PALETTE[s.body % len(_PALETTE)]) if s.body >= 0 else _GROUND_COLOR
                prim = self._primitive(k, color)
                if prim is None:
                    continue
                rec.log(self.shape_entity(w, k),
                        rr.Transform3D(translation=s.pos, quaternion=rr.Quaternion(xyzw=s.quat)), prim, static=True)
            # Bodies welded to the world never move: their pose is logged once.
            for b in np.nonzero(model.body_static)[0]:
                p = model.body_q0[b]
                rec.log(self.body_entity(w, b),
                        rr.Transform3D(translation=p[:3], quaternion=rr.Quaternion(xyzw=p[3:])), static=True)

    # per time --------------------------------------------------------------------------------
    def log(self, state: State, solver=None, t: float = 0.0, step: int | None = None) -> None:
        """Log the chosen worlds of ``state`` at sim time ``t`` [s], step index ``step``
        (default: round(t / model.timestep)). ``solver``: the Solver that produced ``state``;
        its last step's contacts and penetration are logged (None: no contact entities, e.g.
        for the initial state, before any step)."""
        rr, rec, model = self.rr, self.rec, self.model
        rec.set_time("sim_time", duration=float(t))
        rec.set_time("step", sequence=int(round(t / model.timestep)) if step is None else int(step))
        q = world_rows(state.body_q, self.worlds)
        for i, w in enumerate(self.worlds):
            qw = q[i]
            for b in self._dynamic:
                rec.log(self.body_entity(w, b), rr.Transform3D(translation=qw[b, :3],
                                                               quaternion=rr.Quaternion(xyzw=qw[b, 3:])))
        energy = world_energy(model, state, self.worlds)
        sep, ang = world_joint_error(model, state, self.worlds)
        for i, w in enumerate(self.worlds):
            rec.log(f"plots/energy/world_{w}", rr.Scalars(energy[i]))
            if self._constrained:
                rec.log(f"plots/joint_error/world_{w}", rr.Scalars(sep[i]))
                rec.log(f"plots/joint_angle_error/world_{w}", rr.Scalars(ang[i]))
        if solver is None or not solver.contact_capacity:
            return
        for w in self.worlds:
            c = solver.contacts(w)
            depth = c["depth"]
            rec.log(f"plots/penetration/world_{w}", rr.Scalars(max(0.0, float(depth.max())) if depth.size else 0.0))
            if not self.contacts:
                continue
            if depth.size == 0:
                # Nothing touches: clear last frame's points, values and normals.
                rec.log(f"world_{w}/{self.contacts_name}", rr.Clear(recursive=False))
                rec.log(f"world_{w}/{self.contacts_name}/normals", rr.Clear(recursive=False))
                continue
            colors = np.where((depth >= 0.0)[:, None], np.array([220, 40, 40], np.uint8),
                              np.array([150, 150, 150], np.uint8))
            rec.log(f"world_{w}/{self.contacts_name}", rr.Points3D(c["point"], radii=0.01, colors=colors),
                    rr.AnyValues(depth=depth, force=c["force"]))
            rec.log(f"world_{w}/{self.contacts_name}/normals",
                    rr.Arrows3D(origins=c["point"], vectors=c["normal"] * NORMAL_DRAW_LENGTH, colors=colors))

    def close(self) -> None:
        """Flush everything logged and close the sinks (the file is complete afterwards)."""
        if self.rec is None:
            return
        self.rec.flush()
        self.rec.disconnect()
        self.rec = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except OSError:
        return False
    return True


# -- USD ----------------------------------------------------------------------------------------
class UsdRecorder:
    """Write one world's trajectory as a USD stage (pxr, from usd-core).

    Args:
        model: the Model being stepped.
        path: .usda / .usd / .usdc file to write.
        world: the world index to write.
        frame_dt: simulated time [s] between two time codes (the CLI uses dt * record_every);
            a state logged at time t gets time code t / frame_dt, and the stage's
            timeCodesPerSecond and framesPerSecond are 1 / frame_dt.

    Stage: upAxis Z, metersPerUnit 1, defaultPrim /World. ``/World/{body}``: an Xform per body
    with time-sampled ``xformOp:translate`` (double3, body-frame origin [m]) and
    ``xformOp:orient`` (quatd) in the world; its collision shapes as children with their local
    pose (translate, orient): Cube (size 2 scaled by the half extents), Sphere (radius), Capsule
    and Cylinder (radius, height = 2 half lengths, axis Z), Mesh (the engine's convex hull) for
    hulls. Shapes of the world body go under ``/World/ground``, planes as a Plane prim (axis Z,
    width x length = the MJCF plane size, or 2 PLANE_DRAW_HALF when that is 0).
    """

    def __init__(self, model: Model, path: str, world: int = 0, frame_dt: float | None = None):
        from pxr import Sdf, Tf, Usd, UsdGeom

        self.model = model
        self.world = parse_worlds([world], model.world_count, "usd world")[0]
        self.path = path
        ext = os.path.splitext(path)[1].lower()
        if ext not in (".usda", ".usd", ".usdc"):
            raise WarpphysError(f"--usd-out {path}: unsupported extension {ext!r}; supported: .usda, .usd, .usdc")
        _check_writable(path, "--usd-out")
        self.frame_dt = float(frame_dt or model.timestep)
        stage = Usd.Stage.CreateInMemory()
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        stage.SetTimeCodesPerSecond(1.0 / self.frame_dt)
        stage.SetFramesPerSecond(1.0 / self.frame_dt)
        root = UsdGeom.Xform.Define(stage, "/World")
        stage.SetDefaultPrim(root.GetPrim())
        self.stage = stage
        names = _unique_names(model.body_names, Tf.MakeValidIdentifier)
        self.body_paths = [f"/World/{n}" for n in names]
        ground = f"/World/{_free_name('ground', names)}"
        shape_names = _shape_names(model, Tf.MakeValidIdentifier)
        self._ops = []
        for b, p in enumerate(self.body_paths):
            x = UsdGeom.Xform.Define(stage, p)
            x.GetPrim().SetCustomDataByKey("warpphys:body_name", model.body_names[b])
            self._ops.append((x.AddTranslateOp(UsdGeom.XformOp.PrecisionDouble),
                              x.AddOrientOp(UsdGeom.XformOp.PrecisionDouble)))
        if any(s.body < 0 for s in model.shapes):
            UsdGeom.Xform.Define(stage, ground)
        self.shape_paths = []  # (S,) prim path of each shape; None: not drawn (reported)
        _undrawn(model, _DRAWN)
        for k, s in enumerate(model.shapes):
            parent = ground if s.body < 0 else self.body_paths[s.body]
            sp = Sdf.Path(f"{parent}/{shape_names[k]}")
            self.shape_paths.append(str(sp) if self._define_shape(stage, sp, k) else None)
        self.times = []

    def _define_shape(self, stage, sp, k: int) -> None:
        from pxr import Gf, UsdGeom, Vt

        s = self.model.shapes[k]
        size = [float(v) for v in s.size]
        t = s.type
        if t == ShapeType.BOX:
            g = UsdGeom.Cube.Define(stage, sp)
            g.CreateSizeAttr(2.0)
        elif t == ShapeType.SPHERE:
            g = UsdGeom.Sphere.Define(stage, sp)
            g.CreateRadiusAttr(size[0])
        elif t in (ShapeType.CAPSULE, ShapeType.CYLINDER):
            g = (UsdGeom.Capsule if t == ShapeType.CAPSULE else UsdGeom.Cylinder).Define(stage, sp)
            g.CreateRadiusAttr(size[0])
            g.CreateHeightAttr(2.0 * size[1])
            g.CreateAxisAttr(UsdGeom.Tokens.z)
        elif t == ShapeType.PLANE:
            g = UsdGeom.Plane.Define(stage, sp)
            hx, hy = _plane_half(s)
            g.CreateWidthAttr(2.0 * hx)
            g.CreateLengthAttr(2.0 * hy)
            g.CreateAxisAttr(UsdGeom.Tokens.z)
        elif t == _ELLIPSOID:
            # A unit sphere scaled by the semi-axes.
            g = UsdGeom.Sphere.Define(stage, sp)
            g.CreateRadiusAttr(1.0)
        elif t != ShapeType.HULL:
            return False
        else:
            g = UsdGeom.Mesh.Define(stage, sp)
            verts, faces = hull_mesh(self.model, k)
            g.CreatePointsAttr(Vt.Vec3fArray([Gf.Vec3f(*map(float, v)) for v in verts]))
            g.CreateFaceVertexCountsAttr(Vt.IntArray([len(f) for f in faces]))
            g.CreateFaceVertexIndicesAttr(Vt.IntArray([int(i) for f in faces for i in f]))
            g.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        color = _GROUND_COLOR if s.body < 0 else _PALETTE[s.body % len(_PALETTE)]
        g.CreateDisplayColorAttr([Gf.Vec3f(*(float(c) / 255.0 for c in color))])
        g.AddTranslateOp(UsdGeom.XformOp.PrecisionDouble).Set(Gf.Vec3d(*map(float, s.pos)))
        qx, qy, qz, qw = map(float, s.quat)
        g.AddOrientOp(UsdGeom.XformOp.PrecisionDouble).Set(Gf.Quatd(qw, qx, qy, qz))
        if t in (ShapeType.BOX, _ELLIPSOID):
            g.AddScaleOp(UsdGeom.XformOp.PrecisionDouble).Set(Gf.Vec3d(*size))
        return True

    def time_code(self, t: float) -> float:
        # Rounded so that k * frame_dt maps to the integer k despite float error.
        return round(float(t) / self.frame_dt, 6)

    def log(self, state: State, t: float = 0.0) -> None:
        """Add time samples of every body of the world at sim time ``t`` [s]."""
        from pxr import Gf

        q = world_rows(state.body_q, [self.world])[0].astype(np.float64)
        code = self.time_code(t)
        for b, (tr, orient) in enumerate(self._ops):
            tr.Set(Gf.Vec3d(*q[b, :3]), code)
            orient.Set(Gf.Quatd(q[b, 6], q[b, 3], q[b, 4], q[b, 5]), code)
        self.times.append(code)

    def close(self) -> None:
        """Set the stage's start and end time codes and write the file."""
        if self.stage is None:
            return
        if self.times:
            self.stage.SetStartTimeCode(min(self.times))
            self.stage.SetEndTimeCode(max(self.times))
        try:
            self.stage.GetRootLayer().Export(self.path)
        except Exception as e:  # pxr raises Tf.ErrorException
            raise WarpphysError(f"--usd-out {self.path}: cannot write: {str(e).strip().splitlines()[-1]}") from None
        self.stage = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# -- the CLI's recording -------------------------------------------------------------------------
def check_view_options(args, world_count: int) -> tuple:
    """Validate ``warpphys run``'s --rerun / --rerun-spawn / --view-worlds / --usd-out before any
    stepping; returns the chosen worlds. Raises WarpphysError with a one-line reason."""
    viewing = bool(args.rerun or args.rerun_spawn or args.usd_out)
    if args.view_worlds is not None and not viewing:
        raise WarpphysError("--view-worlds: nothing records the worlds; add --rerun FILE.rrd, --rerun-spawn"
                            " or --usd-out FILE.usda")
    worlds = parse_worlds(args.view_worlds if args.view_worlds is not None else [0], world_count,
                          "--view-worlds")
    # Importing here checks the package is there before any stepping, and keeps its one-time
    # import (~0.4 s for rerun) out of record_s, which measures the recording itself.
    if args.rerun or args.rerun_spawn:
        try:
            import rerun  # noqa: F401
        except ImportError:
            raise WarpphysError("--rerun: needs the rerun-sdk package (pip install rerun-sdk)") from None
    if args.usd_out:
        try:
            import pxr.Usd  # noqa: F401
        except ImportError:
            raise WarpphysError("--usd-out: needs the usd-core package (pip install usd-core)") from None
    if args.rerun:
        if not args.rerun.lower().endswith(".rrd"):
            raise WarpphysError(f"--rerun {args.rerun}: expected a .rrd file path")
        _check_writable(args.rerun, "--rerun")
    if args.rerun_spawn:
        spawn_viewer_check()
    if args.usd_out:
        ext = os.path.splitext(args.usd_out)[1].lower()
        if ext not in (".usda", ".usd", ".usdc"):
            raise WarpphysError(f"--usd-out {args.usd_out}: unsupported extension {ext!r}; supported: .usda,"
                                " .usd, .usdc")
        _check_writable(args.usd_out, "--usd-out")
    return worlds


class RunRecording:
    """What ``warpphys run`` records for viewing, timed apart from the stepping (``record_s``).

    Built after the warm-up; ``log`` is called with the initial state (solver None) and after
    every --record-every-th step; ``close`` writes the files and returns the --json fields."""

    def __init__(self, model: Model, args, worlds: tuple, frame_dt: float):
        import time

        self._clock = time.perf_counter
        t0 = self._clock()
        self.args, self.worlds = args, worlds
        self.rerun = (RerunRecorder(model, args.rerun, worlds, spawn=args.rerun_spawn)
                      if args.rerun or args.rerun_spawn else None)
        self.usd = UsdRecorder(model, args.usd_out, worlds[0], frame_dt) if args.usd_out else None
        self.seconds = self._clock() - t0

    def log(self, state: State, solver, t: float, step: int) -> None:
        t0 = self._clock()
        if self.rerun is not None:
            self.rerun.log(state, solver, t, step)
        if self.usd is not None:
            self.usd.log(state, t)
        self.seconds += self._clock() - t0

    def close(self) -> dict:
        t0 = self._clock()
        out = {"view_worlds": list(self.worlds)}
        if self.rerun is not None:
            self.rerun.close()
            if self.args.rerun:
                out["rerun"] = self.args.rerun
        if self.usd is not None:
            self.usd.close()
            out["usd_out"] = self.args.usd_out
        self.seconds += self._clock() - t0
        out["record_s"] = self.seconds
        return out
