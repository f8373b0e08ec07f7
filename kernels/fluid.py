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

import warp as wp

from .arrays import ModelArrays, Scratch, TreeArrays, TreeScratch

PI = wp.constant(3.141592653589793)


@wp.func
def box_wrench(box: wp.vec3, v: wp.vec3, w: wp.vec3, rho: float, mu: float):
    """(force, torque) [N, N m] on an inertia box of sides ``box`` [m] moving at v [m/s] and
    w [rad/s] (box axes) through a fluid of density rho [kg/m^3] and viscosity mu [Pa s]."""
    f = wp.vec3(0.0)
    t = wp.vec3(0.0)
    if mu > 0.0:
        d = (box[0] + box[1] + box[2]) / 3.0
        f = v * (-3.0 * PI * d * mu)
        t = w * (-PI * d * d * d * mu)
    if rho > 0.0:
        b0 = box[0]
        b1 = box[1]
        b2 = box[2]
        f = f - 0.5 * rho * wp.vec3(b1 * b2 * wp.abs(v[0]) * v[0], b0 * b2 * wp.abs(v[1]) * v[1],
                                    b0 * b1 * wp.abs(v[2]) * v[2])
        q0 = b0 * b0 * b0 * b0
        q1 = b1 * b1 * b1 * b1
        q2 = b2 * b2 * b2 * b2
        t = t - (rho / 64.0) * wp.vec3(b0 * (q1 + q2) * wp.abs(w[0]) * w[0], b1 * (q0 + q2) * wp.abs(w[1]) * w[1],
                                       b2 * (q0 + q1) * wp.abs(w[2]) * w[2])
    return f, t


@wp.func
def fluid_forces(m: ModelArrays, t: TreeArrays, s: Scratch, ts: TreeScratch,
                 body_q: wp.array2d(dtype=wp.transform), world: int):
    """Add every body's fluid wrench (from the step-start COM velocity s.v, angular velocity
    s.w and COM s.com) to ts.qfrc; nothing for a model without fluid (m.fluid_box empty)."""
    if m.fluid_box.shape[0] == 0:
        return
    medium = m.fluid_medium[0]  # (density, viscosity, 0)
    wind = m.fluid_medium[1]  # [m/s], world
    for b in range(m.fluid_box.shape[0]):
        box = m.fluid_box[b]
        if box[0] > 0.0:
            rot = wp.transform_get_rotation(body_q[world, b]) * m.fluid_iquat[b]
            v = wp.quat_rotate_inv(rot, s.v[world, b] - wind)
            w = wp.quat_rotate_inv(rot, s.w[world, b])
            fl, tl = box_wrench(box, v, w, medium[0], medium[1])
            f = wp.quat_rotate(rot, fl)
            n_o = wp.quat_rotate(rot, tl) + wp.cross(s.com[world, b] - ts.origin[world, b], f)
            # J^T (f, torque about the tree origin) along the dofs that move body b.
            d = t.body_last_dof[b]
            while d >= 0:
                ts.qfrc[world, d] = ts.qfrc[world, d] + wp.dot(ts.cdof_ang[world, d], n_o) + wp.dot(
                    ts.cdof_lin[world, d], f)
                d = t.dof_parent[d]
