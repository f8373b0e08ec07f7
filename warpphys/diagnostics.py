"""Host-side measurements of a State (numpy; for tests, benchmarks and users' checks)."""

from __future__ import annotations

import numpy as np

from .builder import quat_conj, quat_mul, quat_rotate
from .types import JointType, Model, State


def _pose(body_q: np.ndarray, b: int):
    if b < 0:
        return np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])
    return body_q[b, :3].astype(np.float64), body_q[b, 3:].astype(np.float64)


def joint_errors(model: Model, state: State):
    """Constraint violation of every joint in every world.

    Returns:
        (separation, misalignment): (W, J) arrays; anchor separation [m] normal to the free
        directions (all of it for hinge, ball and fixed, the part normal to the axis for slide),
        and axis misalignment [rad] (angle between the two hinge axes; full relative rotation for
        fixed and slide; 0 for ball and free).
    """
    q = state.body_q.numpy()
    Xp = model.arrays.joint_X_p.numpy().astype(np.float64)
    Xc = model.arrays.joint_X_c.numpy().astype(np.float64)
    axis = model.arrays.joint_axis.numpy().astype(np.float64)
    W, J = model.world_count, model.joint_count
    sep = np.zeros((W, J))
    ang = np.zeros((W, J))
    for w in range(W):
        for j in range(J):
            t = JointType(int(model.joint_type_np[j]))
            if t == JointType.FREE:
                continue
            pp, qp = _pose(q[w], int(model.joint_parent_np[j]))
            pc, qc = _pose(q[w], int(model.joint_child_np[j]))
            qa = quat_mul(qp, Xp[j, 3:])
            qb = quat_mul(qc, Xc[j, 3:])
            d = (pc + quat_rotate(qc, Xc[j, :3])) - (pp + quat_rotate(qp, Xp[j, :3]))
            if t == JointType.SLIDE:
                a = quat_rotate(qa, axis[j])
                d = d - a * np.dot(a, d)
            sep[w, j] = np.linalg.norm(d)
            if t == JointType.HINGE:
                aa, ab = quat_rotate(qa, axis[j]), quat_rotate(qb, axis[j])
                ang[w, j] = np.arctan2(np.linalg.norm(np.cross(aa, ab)), np.dot(aa, ab))
            elif t in (JointType.SLIDE, JointType.FIXED):
                e = quat_mul(qb, quat_conj(qa))
                ang[w, j] = 2.0 * np.arctan2(np.linalg.norm(e[:3]), abs(e[3]))
    return sep, ang


def body_com(model: Model, state: State) -> np.ndarray:
    """(W, B, 3) world position of every body's center of mass [m]."""
    q = state.body_q.numpy().astype(np.float64)
    com = model.body_com.numpy().astype(np.float64)
    out = np.zeros(q.shape[:2] + (3,))
    for w in range(q.shape[0]):
        for b in range(q.shape[1]):
            out[w, b] = q[w, b, :3] + quat_rotate(q[w, b, 3:], com[w, b])
    return out
