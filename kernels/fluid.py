"""Fluid forces of MuJoCo's inertia-box model (``<option density viscosity wind>``), as
generalized forces of the reduced solver.

Each moving body is its equivalent inertia box: the uniform box of the body's mass and principal
inertia, with sides b_i = sqrt(6 (I_j + I_k - I_i) / m) along the inertia axes. In those axes,
with v the COM velocity relative to the wind and w the angular velocity (both in the box frame),
the force and torque at the COM are (MuJoCo's "Fluid forces", inertia-based model)

    viscous (Stokes, sphere of diameter d = mean of b):   f = -3 pi d mu v,     t = -pi d^3 mu w
    quadratic drag (density rho):                         f_i = -rho/2 b_j b_k |v_i| v_i,
                                                          t_i = -rho/64 b_i (b_j^4 + b_k^4) |w_i| w_i

summed, rotated to world axes and mapped to the dofs as J^T (f, t) through the tree (the
step-start velocities: explicit, as MuJoCo's Euler applies them). Host side: warpphys/fluid.py.
"""

from typing import Any

import warp as wp

from .dynamics import body_force_to_dofs
from .lanes import abs_, bc3, bcq, fmul, mk3, qmul, qrot, qrot_inv, svbottom, svtop, xrot, zero3

PI = wp.constant(3.141592653589793)


@wp.func
def box_wrench(box: wp.vec3, v: Any, w: Any, rho: float, mu: float):
    """(force, torque) [N, N m] on an inertia box of sides ``box`` [m] moving at v [m/s] and
    w [rad/s] (box axes) through a fluid of density rho [kg/m^3] and viscosity mu [Pa s]
    (vec3, or lane3 for a lane group: kernels/lanes.py)."""
    f = zero3(v[0])
    t = zero3(v[0])
    if mu > 0.0:
        d = (box[0] + box[1] + box[2]) / 3.0
        f = v * (-3.0 * PI * d * mu)
        t = w * (-PI * d * d * d * mu)
    if rho > 0.0:
        b0 = box[0]
        b1 = box[1]
        b2 = box[2]
        f = f - mk3(fmul(abs_(v[0]) * (b1 * b2), v[0]), fmul(abs_(v[1]) * (b0 * b2), v[1]),
                    fmul(abs_(v[2]) * (b0 * b1), v[2])) * (0.5 * rho)
        q0 = b0 * b0 * b0 * b0
        q1 = b1 * b1 * b1 * b1
        q2 = b2 * b2 * b2 * b2
        t = t - mk3(fmul(abs_(w[0]) * (b0 * (q1 + q2)), w[0]), fmul(abs_(w[1]) * (b1 * (q0 + q2)), w[1]),
                    fmul(abs_(w[2]) * (b2 * (q0 + q1)), w[2])) * (rho / 64.0)
    return f, t


@wp.func
def fluid_forces(m: Any, t: Any, ts: Any, body_q: Any, body_qd: Any, com: Any, world: int):
    """Add every body's fluid wrench (from the step-start COM velocity and angular velocity
    body_qd, COM ``com`` and frame body_q) to ts.qfrc; nothing for a model without fluid
    (m.fluid_box empty). One world (scalar arrays) or a lane group (lane arrays): the same
    arithmetic per world."""
    if m.fluid_box.shape[0] == 0:
        return
    medium = m.fluid_medium[0]  # (density, viscosity, 0)
    wind = m.fluid_medium[1]  # [m/s], world
    for b in range(m.fluid_box.shape[0]):
        box = m.fluid_box[b]
        if box[0] > 0.0:
            qd = body_qd[world, b]
            like = qd[0]
            rot = qmul(xrot(body_q[world, b]), bcq(m.fluid_iquat[b], like))
            v = qrot_inv(rot, svtop(qd) - bc3(wind, like))
            w = qrot_inv(rot, svbottom(qd))
            fl, tl = box_wrench(box, v, w, medium[0], medium[1])
            # J^T (f, torque about the tree origin) along the dofs that move body b.
            body_force_to_dofs(t, ts, world, b, com[world, b], qrot(rot, fl), qrot(rot, tl))
