"""The two in-world sweep schedules over prepared constraints (joint blocks and scalar rows);
both call the same block and row math (blocks.py, rows.py).

* ``sweep_jacobi``: every constraint reads the velocities of the sweep start; impulse changes
  are accumulated in s.dv / s.dw and applied together, each scaled by
  ``relaxation / max(load_a, load_b)`` (load: the constraints acting on a body this step,
  joints' and contacts', so their sum does not overshoot).
* ``sweep_sequential``: joint constraints visited in ``sweep_order``, then the contacts (in
  their color order for colored Gauss-Seidel), each applied at once (projected Gauss-Seidel;
  ``relaxation`` > 1 is SOR). With the colored orders, constraints of one color share no
  dynamic body, so this equals updating a color in parallel.

A contact's three rows are updated together, normal first, so its friction bound follows the
normal impulse of the same sweep.
"""

import warp as wp

from .arrays import ModelArrays, Scratch
from .blocks import block_apply, block_delta, block_velocity
from .contacts import active_contacts, contact_row0
from .rows import row_apply, row_delta, row_velocity


@wp.func
def jacobi_weight(s: Scratch, world: int, a: int, b: int):
    """1 / max(load_a, load_b): for K = J M^-1 J^T scaled by its block diagonal, the
    off-diagonal blocks have norm <= 1, so lambda_max <= n_a + n_b - 1 (n: constraints on a
    body) and this weight keeps the averaged sweep below the divergence bound 2 / lambda_max.

    A contact counts as one constraint, not as its three rows: the friction rows are held in
    |lambda_t| <= mu lambda_n by the normal row's impulse, so they cannot pile onto it. Measured
    (tests/test_contacts.py scenes, 20 iterations): counting rows, a 10-box stack's top moved
    1.5 cm in 10 s and a box of the pile crept off an edge; counting contacts, 5.8 mm and at
    rest, and no Jacobi test diverges."""
    n = int(1)
    if a >= 0:
        n = wp.max(n, s.body_load[world, a])
    if b >= 0:
        n = wp.max(n, s.body_load[world, b])
    return 1.0 / float(n)


@wp.func
def update_constraint(
    m: ModelArrays,
    s: Scratch,
    world: int,
    c: int,
    use_bias: bool,
    relaxation: float,
    soft: wp.vec3,
    read_v: wp.array2d(dtype=wp.vec3),
    read_w: wp.array2d(dtype=wp.vec3),
    write_v: wp.array2d(dtype=wp.vec3),
    write_w: wp.array2d(dtype=wp.vec3),
):
    """One projected update of constraint id ``c``: velocities read from read_*, the velocity
    change added to write_* (the same arrays for Gauss-Seidel, accumulators for Jacobi).
    ``soft`` = (bias_rate [1/s], mass_scale, impulse_scale) of the joint soft step."""
    joint_count = m.joint_type.shape[0]
    if c < joint_count:
        blk = s.blocks[world, c]
        e_lin, e_ang = block_velocity(blk, world, read_v, read_w)
        lam_lin = s.block_lam_lin[world, c]
        lam_ang = s.block_lam_ang[world, c]
        d_lin, d_ang = block_delta(blk, e_lin, e_ang, lam_lin, lam_ang, use_bias, relaxation,
                                   soft[1], soft[2])
        s.block_lam_lin[world, c] = lam_lin + d_lin
        s.block_lam_ang[world, c] = lam_ang + d_ang
        block_apply(blk, d_lin, d_ang, world, m.body_inv_mass, s.inv_inertia, write_v, write_w)
    else:
        r = c - joint_count
        row = s.rows[world, r]
        if row.normal_row >= 0:
            # Coulomb: the friction bound follows the current normal impulse.
            bound = row.mu * s.lam[world, row.normal_row]
            row.lo = -bound
            row.hi = bound
        lam = s.lam[world, r]
        d = row_delta(row, lam, row_velocity(row, world, read_v, read_w), use_bias, relaxation)
        s.lam[world, r] = lam + d
        row_apply(row, d, world, write_v, write_w)


@wp.func
def contact_at(s: Scratch, world: int, k: int, colored: bool):
    """Buffer index of the k-th contact a sweep visits."""
    if colored:
        return s.contact_order[world, k]
    return k


@wp.func
def sweep_jacobi(
    m: ModelArrays, s: Scratch, world: int, body_count: int, use_bias: bool, relaxation: float,
    soft: wp.vec3, colored: bool,
):
    joint_count = m.joint_type.shape[0]
    for b in range(body_count):
        s.dv[world, b] = wp.vec3(0.0)
        s.dw[world, b] = wp.vec3(0.0)
    for k in range(m.sweep_order.shape[0]):
        c = m.sweep_order[k]
        a = int(0)
        b = int(0)
        if c < joint_count:
            a = s.blocks[world, c].body_a
            b = s.blocks[world, c].body_b
        else:
            a = s.rows[world, c - joint_count].body_a
            b = s.rows[world, c - joint_count].body_b
        update_constraint(m, s, world, c, use_bias, relaxation * jacobi_weight(s, world, a, b), soft,
                          s.v, s.w, s.dv, s.dw)
    c0 = joint_count + contact_row0(s)
    for k in range(active_contacts(s, world)):
        r = s.rows[world, c0 - joint_count + 3 * k]
        weight = relaxation * jacobi_weight(s, world, r.body_a, r.body_b)
        for i in range(3):
            update_constraint(m, s, world, c0 + 3 * k + i, use_bias, weight, soft, s.v, s.w, s.dv, s.dw)
    for b in range(body_count):
        s.v[world, b] = s.v[world, b] + s.dv[world, b]
        s.w[world, b] = s.w[world, b] + s.dw[world, b]


@wp.func
def sweep_sequential(
    m: ModelArrays, s: Scratch, world: int, body_count: int, use_bias: bool, relaxation: float,
    soft: wp.vec3, colored: bool,
):
    for k in range(m.sweep_order.shape[0]):
        update_constraint(m, s, world, m.sweep_order[k], use_bias, relaxation, soft, s.v, s.w, s.v, s.w)
    c0 = m.joint_type.shape[0] + contact_row0(s)
    for k in range(active_contacts(s, world)):
        i = contact_at(s, world, k, colored)
        for r in range(3):
            update_constraint(m, s, world, c0 + 3 * i + r, use_bias, relaxation, soft, s.v, s.w, s.v, s.w)


@wp.func
def warm_row(s: Scratch, world: int, r: int, factor: float):
    lam = s.lam[world, r] * factor
    s.lam[world, r] = lam
    row_apply(s.rows[world, r], lam, world, s.v, s.w)


@wp.func
def warm_start(m: ModelArrays, s: Scratch, world: int, factor: float):
    """Apply the previous step's impulses (contacts: those of the matched contact), scaled by
    ``factor``, as the starting guess."""
    joint_count = m.joint_type.shape[0]
    for k in range(m.sweep_order.shape[0]):
        c = m.sweep_order[k]
        if c < joint_count:
            d_lin = s.block_lam_lin[world, c] * factor
            d_ang = s.block_lam_ang[world, c] * factor
            s.block_lam_lin[world, c] = d_lin
            s.block_lam_ang[world, c] = d_ang
            block_apply(s.blocks[world, c], d_lin, d_ang, world, m.body_inv_mass, s.inv_inertia, s.v, s.w)
        else:
            warm_row(s, world, c - joint_count, factor)
    row0 = contact_row0(s)
    for k in range(3 * active_contacts(s, world)):
        warm_row(s, world, row0 + k, factor)
