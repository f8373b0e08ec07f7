"""Body stages: step-start body quantities, velocity update (Newton-Euler with the gyroscopic
term), and the semi-implicit (symplectic) position update.

Equations, per body with mass m, body-frame inertia I_b about the COM and rotation R:

    v'  = v + dt (g + f / m)
    w_b' solves I_b (w_b' - w_b) + dt w_b' x I_b w_b' = 0   (one Newton step, implicit gyroscopic
          term: the explicit w x I w gains energy for an asymmetric body; this one does not)
    w'  = R w_b' + dt I_w^-1 tau
    x'  = x + dt v''         q' = exp(dt w'' / 2) q          (v'', w'': after the constraint solve)

The math is written once, generic over one world (wp.vec3, wp.quat, wp.mat33, wp.transform,
float) and a lane group of L worlds (lane3, laneq, lane33, lanex, lane: kernels/lanes.py):
``body_frame``, ``gyroscopic_step``, ``velocity_update``, ``position_update`` and
``state_nonfinite`` take and return values. The scalar stage functions below (load_body,
integrate_velocity, integrate_position, store_velocity: one body of one world, reading and
writing Scratch) call them for the one-world-per-thread kernels (kernels/step.py,
reduced_step.py); the maximal lane kernel (kernels/step_lanes.py) calls them on a body's L worlds
at once. Each lane operation rounds as Warp's scalar one does, so both give every world bitwise
the same numbers (tests/test_lanes.py).
"""

from typing import Any

import warp as wp

from .arrays import ControlArrays, ModelArrays, Scratch
from .constants import FLAG_NONFINITE
from .lanes import (bc, cross3, dot3, eq, lt, mm33, mv33, not_, pick3, qmat, qrot, qrot_inv, skew3, smul3, tr33,
                    xmake, xpoint, xpos, xrot, zero3)
from .math import inv33, quat_integrate


@wp.func
def body_frame(x: Any, body_com: Any, body_inv_inertia: Any):
    """(world COM [m], world inverse inertia [1/(kg m^2)]) of a body at pose ``x`` with its COM
    ``body_com`` [m] and inverse inertia ``body_inv_inertia`` in the body frame: R I^-1 R^T, in
    Warp's mat33 products (fused multiply-adds)."""
    rot = qmat(xrot(x))
    return xpoint(x, body_com), mm33(mm33(rot, body_inv_inertia), tr33(rot))


@wp.func
def gyroscopic_jacobian_inverse(inertia: Any, w: Any, dt: float):
    """The inverse of the Jacobian of the implicit gyroscopic residual at body-frame angular
    velocity w [rad/s]: (I + dt ([w]x I - [I w]x))^-1, ``inertia`` the body-frame inertia
    [kg m^2] (zero where singular: a static body's)."""
    iw = mv33(inertia, w)
    return inv33(inertia + dt * (mm33(skew3(w), inertia) - skew3(iw)))


@wp.func
def gyroscopic_residual(inertia: Any, w: Any, dt: float):
    """dt w x I w: the implicit gyroscopic residual at w (body frame) [kg m^2 rad/s]."""
    return dt * cross3(w, mv33(inertia, w))


@wp.func
def gyroscopic_step(inertia: Any, w: Any, dt: float):
    """Body-frame angular velocity [rad/s] after dt of torque-free motion (one implicit Newton
    step); ``inertia`` the body-frame inertia [kg m^2]."""
    return w - mv33(gyroscopic_jacobian_inverse(inertia, w, dt), gyroscopic_residual(inertia, w, dt))


@wp.func
def velocity_prepare(w: Any, q: Any, inertia: Any, dt: float):
    """The first half of velocity_update: the body-frame angular velocity, its gyroscopic
    Jacobian's inverse and residual. (The lane kernel stores them between two loops over the
    bodies: in one basic block with the second half, LLVM's SLP vectorizer left the inverse and
    the Newton step scalar, 1104 scalar multiplies against 138 packed; the residual's cross
    product feeding the Newton step's matrix product left that part scalar at optimization level
    3, 399 scalar against 257 packed; apart, all packed.)"""
    w_body = qrot_inv(q, w)
    return w_body, gyroscopic_jacobian_inverse(inertia, w_body, dt), gyroscopic_residual(inertia, w_body, dt)


@wp.func
def velocity_finish(v: Any, w_body: Any, jac_inv: Any, residual: Any, q: Any, inv_inertia: Any, inv_mass: Any,
                    gravity: Any, f_lin: Any, f_ang: Any, dt: float):
    """The second half of velocity_update, from velocity_prepare's results."""
    v1 = v + dt * (gravity + smul3(inv_mass, f_lin))
    w1 = qrot(q, w_body - mv33(jac_inv, residual)) + dt * mv33(inv_inertia, f_ang)
    dynamic = not_(eq(inv_mass, bc(0.0, inv_mass)))
    z = zero3(inv_mass)
    return pick3(dynamic, v1, z), pick3(dynamic, w1, z)


@wp.func
def velocity_update(v: Any, w: Any, q: Any, inertia: Any, inv_inertia: Any, inv_mass: Any, gravity: Any,
                    f_lin: Any, f_ang: Any, dt: float):
    """(v', w') of a body over dt [s]: COM velocity v [m/s] and world angular velocity w [rad/s]
    at rotation q, body-frame inertia, world inverse inertia (body_frame), inverse mass [1/kg],
    gravity [m/s^2], applied force [N] and torque [N m]; zero where the body is static (inverse
    mass 0)."""
    w_body, jac_inv, residual = velocity_prepare(w, q, inertia, dt)
    return velocity_finish(v, w_body, jac_inv, residual, q, inv_inertia, inv_mass, gravity, f_lin, f_ang, dt)


@wp.func
def position_update(x: Any, com: Any, v: Any, w: Any, body_com: Any, dt: float):
    """The pose after dt [s] of a body at step-start pose ``x`` (world COM ``com`` [m]) moving at
    v [m/s], w [rad/s]; ``body_com`` its COM in the body frame [m]."""
    q = quat_integrate(xrot(x), w, dt)
    return xmake(com + dt * v - qrot(q, body_com), q)


@wp.func
def state_nonfinite(v: Any, w: Any, x: Any):
    """Whether a body's velocities or pose hold a NaN or inf (or exceed 1e30): one sum of them,
    since a NaN fails every comparison (a bool, or a lane of 0 / 1)."""
    p = xpos(x)
    q = xrot(x)
    total = dot3(v, v) + dot3(w, w) + dot3(p, p) + q[0] + q[1] + q[2] + q[3]
    return not_(lt(total, bc(1.0e30, total)))


@wp.func
def load_body(
    m: ModelArrays,
    s: Scratch,
    body_q: wp.array2d(dtype=wp.transform),
    body_qd: wp.array2d(dtype=wp.spatial_vector),
    world: int,
    b: int,
):
    """Store the world COM, world inverse inertia and step-start velocity of body ``b``."""
    com, inv_i = body_frame(body_q[world, b], m.body_com[world, b], m.body_inv_inertia[world, b])
    s.com[world, b] = com
    s.inv_inertia[world, b] = inv_i
    qd = body_qd[world, b]
    s.v[world, b] = wp.spatial_top(qd)
    s.w[world, b] = wp.spatial_bottom(qd)


@wp.func
def integrate_velocity(
    m: ModelArrays,
    c: ControlArrays,
    s: Scratch,
    body_q: wp.array2d(dtype=wp.transform),
    world: int,
    b: int,
    dt: float,
):
    inv_mass = m.body_inv_mass[world, b]
    if inv_mass == 0.0:
        # velocity_update's result for a static body, without computing the rest.
        s.v[world, b] = wp.vec3(0.0)
        s.w[world, b] = wp.vec3(0.0)
        return
    f = c.body_f[world, b]
    v, w = velocity_update(s.v[world, b], s.w[world, b], wp.transform_get_rotation(body_q[world, b]),
                           m.body_inertia[world, b], s.inv_inertia[world, b], inv_mass, m.gravity[world],
                           wp.spatial_top(f), wp.spatial_bottom(f), dt)
    s.v[world, b] = v
    s.w[world, b] = w


@wp.func
def integrate_position(
    m: ModelArrays,
    s: Scratch,
    body_q_in: wp.array2d(dtype=wp.transform),
    body_q_out: wp.array2d(dtype=wp.transform),
    world: int,
    b: int,
    dt: float,
):
    body_q_out[world, b] = position_update(body_q_in[world, b], s.com[world, b], s.v[world, b], s.w[world, b],
                                           m.body_com[world, b], dt)


@wp.func
def store_velocity(
    s: Scratch,
    body_q_out: wp.array2d(dtype=wp.transform),
    body_qd_out: wp.array2d(dtype=wp.spatial_vector),
    world: int,
    b: int,
):
    v = s.v[world, b]
    w = s.w[world, b]
    body_qd_out[world, b] = wp.spatial_vector(v, w)
    # The host reads the flags on demand.
    if state_nonfinite(v, w, body_q_out[world, b]):
        s.world_flags[world] = s.world_flags[world] | FLAG_NONFINITE
