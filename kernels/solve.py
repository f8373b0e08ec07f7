"""The two in-world sweep schedules over prepared rows; both use the same row math (rows.py).

* ``sweep_jacobi``: every row reads the velocities of the sweep start; impulse changes are
  accumulated in s.dv / s.dw and applied together, each scaled by ``row_weight * relaxation``
  (the weight averages the rows acting on one body so the sum does not overshoot).
* ``sweep_sequential``: rows visited in ``sweep_order``, each applied at once (projected
  Gauss-Seidel; ``relaxation`` > 1 is SOR). With the colored order, rows of one color share no
  dynamic body, so this equals updating a color in parallel.
"""

import warp as wp

from .arrays import ModelArrays, Scratch
from .rows import row_apply, row_delta, row_velocity


@wp.func
def sweep_jacobi(
    m: ModelArrays, s: Scratch, world: int, row_count: int, body_count: int, use_bias: bool,
    relaxation: float,
):
    for b in range(body_count):
        s.dv[world, b] = wp.vec3(0.0)
        s.dw[world, b] = wp.vec3(0.0)
    for r in range(row_count):
        row = s.rows[world, r]
        lam = s.lam[world, r]
        jv = row_velocity(row, world, s.v, s.w)
        d = row_delta(row, lam, jv, use_bias, relaxation * m.row_weight[r])
        s.lam[world, r] = lam + d
        row_apply(row, d, world, s.dv, s.dw)
    for b in range(body_count):
        s.v[world, b] = s.v[world, b] + s.dv[world, b]
        s.w[world, b] = s.w[world, b] + s.dw[world, b]


@wp.func
def sweep_sequential(
    m: ModelArrays, s: Scratch, world: int, row_count: int, body_count: int, use_bias: bool,
    relaxation: float,
):
    for k in range(row_count):
        r = m.sweep_order[k]
        row = s.rows[world, r]
        lam = s.lam[world, r]
        jv = row_velocity(row, world, s.v, s.w)
        d = row_delta(row, lam, jv, use_bias, relaxation)
        s.lam[world, r] = lam + d
        row_apply(row, d, world, s.v, s.w)


@wp.func
def warm_start_rows(s: Scratch, world: int, row_count: int, factor: float):
    """Apply the previous step's impulses, scaled by ``factor``, as the starting guess."""
    for r in range(row_count):
        lam = s.lam[world, r] * factor
        s.lam[world, r] = lam
        row_apply(s.rows[world, r], lam, world, s.v, s.w)
