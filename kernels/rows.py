"""One velocity-level constraint row: preparation and the projected update.

Scalar constraints (joint limits and drives now, contacts next) are rows of the form

    w = J_a . u_a + J_b . u_b        (relative velocity along the row [m/s or rad/s])
    d_lambda = inv_k (target - w) - imp_scale * lambda

clamped so that lo <= lambda <= hi, where lambda [N s or N m s] is the impulse accumulated over the
step. ``inv_k = 1 / (J M^-1 J^T + gamma)`` and ``imp_scale = gamma * inv_k`` carry a compliance
``gamma``: zero for a hard row, 1 / B for an implicit spring-damper row (see ``joint_rows``). A
joint's equality rows are solved together instead (blocks.py). All three solver sweeps call
``row_delta`` and ``row_apply``; only the order and the moment at which the velocity change is
applied differ.

Body index -1 is the static world; such a side contributes nothing.
"""

from typing import Any

import warp as wp

from .lanes import bc, clamp_, dot3, fdiv, gt, lane, max_, fmul, mv33, pick, recip, smul3


@wp.struct
class Row:
    body_a: int
    body_b: int
    # Jacobian of body a and b: linear part (acts on the COM velocity) and angular part.
    ja_lin: wp.vec3
    ja_ang: wp.vec3
    jb_lin: wp.vec3
    jb_ang: wp.vec3
    # M^-1 J^T of body a and b, so an impulse d_lambda changes u by d_lambda * m_*.
    ma_lin: wp.vec3
    ma_ang: wp.vec3
    mb_lin: wp.vec3
    mb_ang: wp.vec3
    inv_k: float
    imp_scale: float
    # Target relative velocity with position bias (solve) and without it (relax pass).
    target: float
    target_relax: float
    lo: float
    hi: float
    # Friction rows: |lambda| <= mu * lambda of row ``normal_row`` (-1: fixed lo, hi).
    normal_row: int
    mu: float
    # Rigid floor (a soft contact's normal row): 1 / (J M^-1 J^T) > 0 keeps every update from
    # leaving the row approaching (J u < 0), so the soft step shapes only the push-out.
    floor_k: float


@wp.struct
class RowLanes:
    """The fields of ``Row`` that a joint-space row of the reduced solver uses, for a lane group
    of worlds (kernels/lanes.py): the lanes' Jacobians live in TreeScratch.jac."""

    inv_k: lane
    imp_scale: lane
    target: lane
    target_relax: lane
    lo: lane
    hi: lane
    normal_row: int
    mu: lane
    floor_k: lane


@wp.func
def row_mass(ja_lin: Any, ja_ang: Any, jb_lin: Any, jb_ang: Any, inv_mass_a: Any, inv_inertia_a: Any,
             inv_mass_b: Any, inv_inertia_b: Any, gamma: float):
    """A row's M^-1 J^T by parts (ma_lin, ma_ang, mb_lin, mb_ang) and its inv_k = 1 / (J M^-1 J^T
    + gamma) and imp_scale = gamma inv_k, from the bodies' world-frame inverse mass [1/kg] and
    inertia [1/(kg m^2)]; one world (vec3, float, mat33) or a lane group (lane3, lane, lane33:
    kernels/step_lanes.py's contact rows). A row between two static sides has no mass to act
    on: it is left inert (inv_k = imp_scale = 0) instead of dividing by 0."""
    ma_lin = smul3(inv_mass_a, ja_lin)
    ma_ang = mv33(inv_inertia_a, ja_ang)
    mb_lin = smul3(inv_mass_b, jb_lin)
    mb_ang = mv33(inv_inertia_b, jb_ang)
    k = dot3(ja_lin, ma_lin) + dot3(ja_ang, ma_ang) + dot3(jb_lin, mb_lin) + dot3(jb_ang, mb_ang) + bc(gamma, inv_mass_a)
    zero = bc(0.0, k)
    on = gt(k, bc(1.0e-12, k))
    return ma_lin, ma_ang, mb_lin, mb_ang, pick(on, recip(k), zero), pick(on, fdiv(bc(gamma, k), k), zero)


@wp.func
def make_row(
    body_a: int,
    body_b: int,
    ja_lin: wp.vec3,
    ja_ang: wp.vec3,
    jb_lin: wp.vec3,
    jb_ang: wp.vec3,
    inv_mass_a: float,
    inv_inertia_a: wp.mat33,
    inv_mass_b: float,
    inv_inertia_b: wp.mat33,
    gamma: float,
    target: float,
    target_relax: float,
    lo: float,
    hi: float,
):
    """Build a row from its Jacobian and the bodies' world-frame inverse mass and inertia."""
    r = Row()
    r.body_a = body_a
    r.body_b = body_b
    r.ja_lin = ja_lin
    r.ja_ang = ja_ang
    r.jb_lin = jb_lin
    r.jb_ang = jb_ang
    ma_lin, ma_ang, mb_lin, mb_ang, inv_k, imp_scale = row_mass(ja_lin, ja_ang, jb_lin, jb_ang, inv_mass_a,
                                                                 inv_inertia_a, inv_mass_b, inv_inertia_b, gamma)
    r.ma_lin = ma_lin
    r.ma_ang = ma_ang
    r.mb_lin = mb_lin
    r.mb_ang = mb_ang
    r.inv_k = inv_k
    r.imp_scale = imp_scale
    r.target = target
    r.target_relax = target_relax
    r.lo = lo
    r.hi = hi
    r.normal_row = -1
    r.mu = 0.0
    r.floor_k = 0.0
    return r


@wp.func
def jacobian_velocity(
    body_a: int, body_b: int, ja_lin: Any, ja_ang: Any, jb_lin: Any, jb_ang: Any, world: int, v: Any, w: Any,
):
    """J u for a Jacobian given by parts: one world (vec3 parts, v / w (W, B) of vec3) or a lane
    group (lane3 parts, v / w (G, B) of lane3, ``world`` the group; the bodies are the same in
    every lane, as in a contact slot of kernels/step_lanes.py)."""
    s = bc(0.0, ja_lin[0])
    if body_a >= 0:
        s = s + (dot3(ja_lin, v[world, body_a]) + dot3(ja_ang, w[world, body_a]))
    if body_b >= 0:
        s = s + (dot3(jb_lin, v[world, body_b]) + dot3(jb_ang, w[world, body_b]))
    return s


@wp.func
def row_velocity(r: Row, world: int, v: wp.array2d(dtype=wp.vec3), w: wp.array2d(dtype=wp.vec3)):
    """Relative velocity J u of the row in world ``world``."""
    return jacobian_velocity(r.body_a, r.body_b, r.ja_lin, r.ja_ang, r.jb_lin, r.jb_ang, world, v, w)


@wp.func
def row_delta(r: Any, lam: Any, jv: Any, use_bias: bool, relaxation: float):
    """Projected impulse change of one row given its current J u and accumulated impulse (a
    scalar world's Row or a lane group's RowLanes)."""
    return row_delta_in(r, lam, jv, r.lo, r.hi, use_bias, relaxation)


@wp.func
def row_delta_in(r: Any, lam: Any, jv: Any, lo: Any, hi: Any, use_bias: bool, relaxation: Any):
    """``row_delta`` with the bounds given (a friction row's follow its normal impulse);
    ``relaxation`` is shared (float) or per lane (a Jacobi weight in kernels/step_lanes.py)."""
    target = r.target_relax
    if use_bias:
        target = r.target
    d = fmul(fmul(r.inv_k, target - jv) - fmul(r.imp_scale, lam), relaxation)
    d = pick(gt(r.floor_k, bc(0.0, lam)), max_(d, fmul(fmul(r.floor_k, -relaxation), jv)), d)
    return clamp_(lam + d, lo, hi) - lam


@wp.func
def row_apply(
    r: Row, d_lambda: float, world: int, v: wp.array2d(dtype=wp.vec3), w: wp.array2d(dtype=wp.vec3)
):
    """Change the bodies' velocities by M^-1 J^T d_lambda."""
    apply_impulse(r.body_a, r.body_b, r.ma_lin, r.ma_ang, r.mb_lin, r.mb_ang, d_lambda, world, v, w)


@wp.func
def apply_impulse(
    body_a: int, body_b: int, ma_lin: Any, ma_ang: Any, mb_lin: Any, mb_ang: Any, d_lambda: Any, world: int,
    v: Any, w: Any,
):
    """u += M^-1 J^T d_lambda by parts, for one world or a lane group (as jacobian_velocity)."""
    if body_a >= 0:
        v[world, body_a] = v[world, body_a] + smul3(d_lambda, ma_lin)
        w[world, body_a] = w[world, body_a] + smul3(d_lambda, ma_ang)
    if body_b >= 0:
        v[world, body_b] = v[world, body_b] + smul3(d_lambda, mb_lin)
        w[world, body_b] = w[world, body_b] + smul3(d_lambda, mb_ang)

