"""MJCF equality constraints for the reduced solver: the host side of kernels/equality.py.

``build_equalities`` reads MuJoCo's compiled equalities (eq_type, eq_obj1id / eq_obj2id,
eq_objtype, eq_data, eq_solref, eq_solimp, eq_active0) into the TreeArrays ``eq_*`` fields and
returns an ``Equalities`` description (names, types, row layout). Rows per equality: connect 3,
weld 6, joint 1, tendon 1 (MuJoCo's efc rows), placed after the tendon rows of the tree.

Mapping from MuJoCo's data (body semantic; site semantic uses the sites' frames instead):

    connect  anchor_a = eq_data[0:3] in body1's frame, anchor_b = eq_data[3:6] in body2's
    weld     anchor_a = eq_data[3:6] in body1's frame, anchor_b = eq_data[0:3] in body2's,
             frame a = body1 * relpose (eq_data[6:10]), frame b = body2, torquescale eq_data[10]
    joint    joints obj1 (a), obj2 (b, optional), refs qpos0, polynomial eq_data[0:5]
    tendon   fixed tendons obj1, obj2 (optional), refs tendon_length0, polynomial eq_data[0:5]

diagApprox (MuJoCo's mj_diagApprox): body_invweight0 (translation, rotation) of both bodies,
dof_invweight0 or tendon_invweight0 of both objects. ``set_active`` switches equalities on and
off per world between steps (MuJoCo's ``d.eq_active``); ``residuals`` evaluates them.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
import warp as wp

from .errors import SceneError
from .kernels.arrays import vec5


class EqualityType(enum.IntEnum):
    """MuJoCo's mjtEq codes of the equality types the reduced solver simulates."""

    CONNECT = 0
    WELD = 1
    JOINT = 2
    TENDON = 3


ROWS = {EqualityType.CONNECT: 3, EqualityType.WELD: 6, EqualityType.JOINT: 1, EqualityType.TENDON: 1}


@dataclass
class Equalities:
    """The model's equalities: ``names`` / ``types`` (NE,), ``row`` (NE,) the first row of each
    counted from the first equality row, ``row_count`` rows in all."""

    names: list
    types: list
    row: np.ndarray
    row_count: int

    def index(self, equality) -> int:
        """Index of an equality given by name or index (SceneError naming the known ones)."""
        if isinstance(equality, (int, np.integer)) and 0 <= int(equality) < len(self.names):
            return int(equality)
        if equality in self.names:
            return self.names.index(equality)
        raise SceneError(f"equality {equality!r}: no such equality constraint (the model has:"
                         f" {', '.join(self.names) or 'none'})")


def _xyzw(q_wxyz) -> tuple:
    return (float(q_wxyz[1]), float(q_wxyz[2]), float(q_wxyz[3]), float(q_wxyz[0]))


def build_equalities(m, t, world_count: int, device, source: str = "<mjcf>") -> Equalities:
    """Fill the TreeArrays ``t``'s eq_* arrays from the compiled ``mujoco.MjModel`` ``m`` for
    ``world_count`` worlds on ``device``. With <flag equality="disable"/> or constraint
    disabled there are none (as in MuJoCo). Raises SceneError naming the equality for the
    types the reduced solver does not simulate (flex equalities) and joint equalities on
    joints other than hinges and slides."""
    import mujoco

    OBJ = mujoco.mjtObj
    DB = mujoco.mjtDisableBit
    off = bool(m.opt.disableflags & (int(DB.mjDSBL_EQUALITY) | int(DB.mjDSBL_CONSTRAINT)))

    def name(i):
        n = mujoco.mj_id2name(m, OBJ.mjOBJ_EQUALITY, i)
        return n if n else f"equality{i}"

    NE = 0 if off else int(m.neq)
    problems = []
    for i in range(NE):
        tp = int(m.eq_type[i])
        if tp not in {int(k) for k in EqualityType}:
            problems.append(f"equality {name(i)!r}: type {mujoco.mjtEq(tp).name} (supported: connect, weld,"
                            " joint, tendon)")
        elif tp == EqualityType.JOINT:
            for j in (int(m.eq_obj1id[i]), int(m.eq_obj2id[i])):
                if j >= 0 and int(m.jnt_type[j]) not in (2, 3):
                    jn = mujoco.mj_id2name(m, OBJ.mjOBJ_JOINT, j) or f"#{j}"
                    problems.append(f"equality {name(i)!r}: joint {jn!r} is a"
                                    f" {mujoco.mjtJoint(int(m.jnt_type[j])).name} joint (supported: hinge, slide)")
        # Tendon equalities use the step's tendon Jacobians (TreeScratch.ten_jacobian): fixed
        # and spatial tendons alike.
    if problems:
        raise SceneError(f"{source}: not supported by the reduced solver: " + "; ".join(problems))

    types = [EqualityType(int(m.eq_type[i])) for i in range(NE)]
    sizes = np.array([ROWS[tp] for tp in types], np.int32)
    row = (np.cumsum(sizes) - sizes).astype(np.int32)
    body_a = np.full(NE, -1, np.int32)
    body_b = np.full(NE, -1, np.int32)
    anchor_a = np.zeros((NE, 3), np.float32)
    anchor_b = np.zeros((NE, 3), np.float32)
    quat_a = np.tile(np.array([0, 0, 0, 1], np.float32), (NE, 1))
    quat_b = quat_a.copy()
    torquescale = np.ones(NE, np.float32)
    obj_a = np.full(NE, -1, np.int32)
    obj_b = np.full(NE, -1, np.int32)
    ref = np.zeros((NE, 2), np.float32)
    poly = np.zeros((NE, 5), np.float32)
    invweight = np.zeros((NE, 2), np.float32)
    for i, tp in enumerate(types):
        o1, o2 = int(m.eq_obj1id[i]), int(m.eq_obj2id[i])
        data = m.eq_data[i]
        if tp in (EqualityType.CONNECT, EqualityType.WELD):
            site = int(m.eq_objtype[i]) == int(OBJ.mjOBJ_SITE)
            b1 = int(m.site_bodyid[o1]) if site else o1
            b2 = int(m.site_bodyid[o2]) if site else o2
            body_a[i], body_b[i] = b1 - 1, b2 - 1
            if site:
                anchor_a[i], anchor_b[i] = m.site_pos[o1], m.site_pos[o2]
                if tp == EqualityType.WELD:
                    quat_a[i], quat_b[i] = _xyzw(m.site_quat[o1]), _xyzw(m.site_quat[o2])
            elif tp == EqualityType.CONNECT:
                anchor_a[i], anchor_b[i] = data[0:3], data[3:6]
            else:
                anchor_a[i], anchor_b[i] = data[3:6], data[0:3]
                quat_a[i] = _xyzw(data[6:10] / np.linalg.norm(data[6:10]))
            if tp == EqualityType.WELD:
                torquescale[i] = data[10]
            invweight[i] = m.body_invweight0[b1] + m.body_invweight0[b2]
        else:
            obj_a[i], obj_b[i] = o1, o2
            poly[i] = data[0:5]
            for k, o in enumerate((o1, o2)):
                if o < 0:
                    continue
                if tp == EqualityType.JOINT:
                    ref[i, k] = m.qpos0[m.jnt_qposadr[o]]
                    invweight[i, 0] += m.dof_invweight0[m.jnt_dofadr[o]]
                else:
                    ref[i, k] = m.tendon_length0[o]
                    invweight[i, 0] += m.tendon_invweight0[o]

    dev = wp.get_device(device)
    W = int(world_count)

    def shared(a, dtype):
        return wp.array(np.ascontiguousarray(a), dtype=dtype, device=dev)

    t.eq_type = shared(np.array([int(tp) for tp in types], np.int32), int)
    t.eq_row = shared(row, int)
    t.eq_body_a = shared(body_a, int)
    t.eq_body_b = shared(body_b, int)
    t.eq_anchor_a = shared(anchor_a, wp.vec3)
    t.eq_anchor_b = shared(anchor_b, wp.vec3)
    t.eq_quat_a = shared(quat_a, wp.quat)
    t.eq_quat_b = shared(quat_b, wp.quat)
    t.eq_torquescale = shared(torquescale, float)
    t.eq_obj_a = shared(obj_a, int)
    t.eq_obj_b = shared(obj_b, int)
    t.eq_ref = shared(ref, wp.vec2)
    t.eq_poly = shared(poly, vec5)
    t.eq_solref = shared(m.eq_solref[:NE].astype(np.float32).reshape(-1, 2), wp.vec2)
    t.eq_solimp = shared(m.eq_solimp[:NE].astype(np.float32).reshape(-1, 5), vec5)
    t.eq_invweight = shared(invweight, wp.vec2)
    active = m.eq_active0[:NE].astype(np.int32)
    t.eq_active = wp.array(np.ascontiguousarray(np.broadcast_to(active, (W, NE))), dtype=int, device=dev)
    return Equalities(names=[name(i) for i in range(NE)], types=types, row=row, row_count=int(sizes.sum()))


def set_active(model, equality, active, worlds=None) -> None:
    """Switch ``equality`` (name or index) on (``active`` True) or off in ``worlds`` (indices,
    default all), MuJoCo's ``d.eq_active``; ``active`` may be one bool or one per world. A host
    write between steps (a captured step graph reads the new values); an equality switched on
    starts from a zero impulse and pulls its residual back at the rate its solref sets."""
    tree = model.tree
    if tree is None or tree.equality is None:
        raise SceneError(f"{model.source}: equality constraints run in the reduced solver of an MJCF model")
    e = tree.equality.index(equality)
    arr = tree.arrays.eq_active
    a = arr.numpy()
    rows = slice(None) if worlds is None else np.asarray(worlds, dtype=np.int64)
    a[rows, e] = np.asarray(active, dtype=bool).astype(np.int32)
    arr.assign(a)


def residuals(solver, state) -> np.ndarray:
    """(W, NER) residuals of every equality at ``state`` (rows in ``model.tree.equality.row``
    order: connect p_a - p_b [m], weld the same then torquescale imag(conj(Q_b) Q_a), joint and
    tendon x_a - ref_a - poly(x_b - ref_b) [rad or m]), MuJoCo's efc_pos of the equality rows.
    Runs ``solver.forward(state)`` first (refreshes body_q / body_qd)."""
    from .kernels.equality import equality_residual_kernel

    tree = solver.tree
    solver.forward(state)
    W = solver.model.world_count
    out = wp.zeros((W, tree.equality_rows), dtype=float, device=solver.model.device)
    if tree.equality_rows:
        wp.launch(equality_residual_kernel, dim=W, device=solver.model.device,
                  inputs=[tree.arrays, solver.tree_scratch, state.joint_q, state.body_q, out])
    return out.numpy()
