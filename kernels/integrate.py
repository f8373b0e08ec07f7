"""Body stages: step-start body quantities, velocity update (Newton-Euler with the gyroscopic
term), and the semi-implicit (symplectic) position update.

Equations, per body with mass m, body-frame inertia I_b about the COM and rotation R:

    v'  = v + dt (g + f / m)
    w_b' solves I_b (w_b' - w_b) + dt w_b' x I_b w_b' = 0   (one Newton step, implicit gyroscopic
          term: the explicit w x I w gains energy for an asymmetric body; this one does not)
    w'  = R w_b' + dt I_w^-1 tau
    x'  = x + dt v''         q' = exp(dt w'' / 2) q          (v'', w'': after the constraint solve)
"""

import warp as wp

from .arrays import ControlArrays, ModelArrays, Scratch
from .constants import FLAG_NONFINITE
from .math import quat_integrate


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
    x = body_q[world, b]
    rot = wp.quat_to_matrix(wp.transform_get_rotation(x))
    s.com[world, b] = wp.transform_point(x, m.body_com[world, b])
    s.inv_inertia[world, b] = rot * m.body_inv_inertia[world, b] * wp.transpose(rot)
    qd = body_qd[world, b]
    s.v[world, b] = wp.spatial_top(qd)
    s.w[world, b] = wp.spatial_bottom(qd)


@wp.func
def gyroscopic_step(inertia: wp.mat33, w: wp.vec3, dt: float):
    """Body-frame angular velocity after dt of torque-free motion (one implicit Newton step)."""
    iw = inertia * w
    f = dt * wp.cross(w, iw)
    jac = inertia + dt * (wp.skew(w) * inertia - wp.skew(iw))
    return w - wp.inverse(jac) * f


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
        s.v[world, b] = wp.vec3(0.0)
        s.w[world, b] = wp.vec3(0.0)
        return
    f = c.body_f[world, b]
    s.v[world, b] = s.v[world, b] + dt * (m.gravity[world] + wp.spatial_top(f) * inv_mass)
    q = wp.transform_get_rotation(body_q[world, b])
    w_body = wp.quat_rotate_inv(q, s.w[world, b])
    w_body = gyroscopic_step(m.body_inertia[world, b], w_body, dt)
    s.w[world, b] = wp.quat_rotate(q, w_body) + dt * (s.inv_inertia[world, b] * wp.spatial_bottom(f))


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
    q = quat_integrate(wp.transform_get_rotation(body_q_in[world, b]), s.w[world, b], dt)
    com = s.com[world, b] + dt * s.v[world, b]
    body_q_out[world, b] = wp.transform(com - wp.quat_rotate(q, m.body_com[world, b]), q)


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
    x = body_q_out[world, b]
    p = wp.transform_get_translation(x)
    q = wp.transform_get_rotation(x)
    total = wp.dot(v, v) + wp.dot(w, w) + wp.dot(p, p) + q[0] + q[1] + q[2] + q[3]
    # One sum catches any NaN or inf in the body's state (a NaN fails every comparison); the
    # host reads the flags on demand.
    if not (total < 1.0e30):
        s.world_flags[world] = s.world_flags[world] | FLAG_NONFINITE
