"""A joint's equality rows solved together as one block (up to 6 rows).

The rows of a joint are the components of the relative twist at the child anchor p_b,

    e = R^T [ v_b + w_b x r_b - v_a - w_a x r_a ;  w_b - w_a ]      (joint-frame coordinates)

that the joint type constrains (R: joint frame axes in world; r_*: arms from the COMs to p_b).
Rows of one joint share both bodies and are strongly coupled (a hinge anchor far from a light
body's COM couples its linear and angular rows by |r|^2 m / I), which stalls a row-by-row sweep;
solving the block exactly with the inverse of its effective mass

    K = J M^-1 J^T = [[A, B], [B^T, D]]  (A = (1/m_a + 1/m_b) I - [r_a] I_a^-1 [r_a] - [r_b] ...,
                                          B = -[r_a] I_a^-1 - [r_b] I_b^-1, D = I_a^-1 + I_b^-1)

leaves only the coupling between joints to the sweep. Free coordinates are masked out of K
(identity row and column before inversion, zero after), so they get no impulse. The block update
d_lambda = relaxation * K^-1 (target - e) is the row update of rows.py with gamma = 0 and no
bounds, applied to all rows of the joint at once.
"""

import warp as wp


@wp.struct
class Block:
    body_a: int
    body_b: int
    rot: wp.mat33  # columns: joint frame axes in world
    ra: wp.vec3  # COM of a to the child anchor [m]
    rb: wp.vec3  # COM of b to the child anchor [m]
    k_ll: wp.mat33  # blocks of K^-1 in joint coordinates
    k_la: wp.mat33
    k_aa: wp.mat33
    target_lin: wp.vec3  # target relative velocity with position bias
    target_ang: wp.vec3


@wp.func
def zero_row(mat: wp.mat33, row: int):
    out = mat
    if row >= 0:
        for i in range(3):
            out[row, i] = 0.0
    return out


@wp.func
def zero_col(mat: wp.mat33, col: int):
    out = mat
    if col >= 0:
        for i in range(3):
            out[i, col] = 0.0
    return out


@wp.func
def masked(mat: wp.mat33, free: int):
    """``mat`` with row and column ``free`` (0..2) replaced by those of the identity; -1: none."""
    out = zero_col(zero_row(mat, free), free)
    if free >= 0:
        out[free, free] = 1.0
    return out


@wp.func
def make_block(
    body_a: int,
    body_b: int,
    rot: wp.mat33,
    ra: wp.vec3,
    rb: wp.vec3,
    inv_mass_a: float,
    inv_inertia_a: wp.mat33,
    inv_mass_b: float,
    inv_inertia_b: wp.mat33,
    free_lin: int,
    free_ang: int,
    all_ang_free: bool,
    target_lin: wp.vec3,
    target_ang: wp.vec3,
):
    """Block of one joint. ``free_lin`` / ``free_ang``: joint-frame coordinate (0..2) left free
    (-1: none); ``all_ang_free``: no angular rows (ball joint). Built in joint coordinates: with
    S = [r] and I^-1 rotated into the joint frame, A = (1/m_a + 1/m_b) 1 - S_a I_a^-1 S_a - ...,
    B = (I_a^-1 S_a)^T + (I_b^-1 S_b)^T, D = I_a^-1 + I_b^-1."""
    rt = wp.transpose(rot)
    ib = rt * inv_inertia_b * rot
    sb = wp.skew(rt * rb)
    isb = ib * sb
    a = inv_mass_b * wp.identity(n=3, dtype=float) - sb * isb
    b = wp.transpose(isb)
    d = ib
    if body_a >= 0:
        ia = rt * inv_inertia_a * rot
        sa = wp.skew(rt * ra)
        isa = ia * sa
        a += inv_mass_a * wp.identity(n=3, dtype=float) - sa * isa
        b += wp.transpose(isa)
        d += ia
    a = masked(a, free_lin)
    b = zero_col(zero_row(b, free_lin), free_ang)
    d = masked(d, free_ang)
    if all_ang_free:
        b = wp.mat33(0.0)
        d = wp.identity(n=3, dtype=float)
    # Schur complement inverse of [[a, b], [b^T, d]] (both diagonal blocks are SPD).
    a_inv = wp.inverse(a)
    ab = a_inv * b
    s_inv = wp.inverse(d - wp.transpose(b) * ab)
    blk = Block()
    blk.body_a = body_a
    blk.body_b = body_b
    blk.rot = rot
    blk.ra = ra
    blk.rb = rb
    blk.k_la = -(ab * s_inv)
    blk.k_ll = a_inv - blk.k_la * wp.transpose(ab)
    blk.k_aa = s_inv
    # Zero the free coordinates so they never receive an impulse.
    blk.k_ll = zero_row(zero_col(blk.k_ll, free_lin), free_lin)
    blk.k_la = zero_col(zero_row(blk.k_la, free_lin), free_ang)
    blk.k_aa = zero_row(zero_col(blk.k_aa, free_ang), free_ang)
    if all_ang_free:
        blk.k_la = wp.mat33(0.0)
        blk.k_aa = wp.mat33(0.0)
    blk.target_lin = target_lin
    blk.target_ang = target_ang
    return blk


@wp.func
def block_velocity(
    blk: Block, world: int, v: wp.array2d(dtype=wp.vec3), w: wp.array2d(dtype=wp.vec3)
):
    """Relative twist (linear, angular) at the child anchor, in joint coordinates."""
    lin = wp.vec3(0.0)
    ang = wp.vec3(0.0)
    if blk.body_a >= 0:
        wa = w[world, blk.body_a]
        lin = -(v[world, blk.body_a] + wp.cross(wa, blk.ra))
        ang = -wa
    wb = w[world, blk.body_b]
    lin += v[world, blk.body_b] + wp.cross(wb, blk.rb)
    ang += wb
    rt = wp.transpose(blk.rot)
    return rt * lin, rt * ang


@wp.func
def block_delta(
    blk: Block, e_lin: wp.vec3, e_ang: wp.vec3, lam_lin: wp.vec3, lam_ang: wp.vec3, use_bias: bool,
    relaxation: float, mass_scale: float, impulse_scale: float,
):
    """Impulse change (linear, angular; joint coordinates) of the block.

    With bias, the soft step of Catto (Solver2D, 2024): d = mass_scale K^-1 (target - e)
    - impulse_scale lambda, a spring-damper of the joint's frequency and damping ratio toward
    zero error; its compliance also conditions a block whose bodies have very unequal inertias.
    Without bias (relax pass) the block is rigid: d = K^-1 (-e).
    """
    r_lin = -e_lin
    r_ang = -e_ang
    ms = float(1.0)
    if use_bias:
        r_lin += blk.target_lin
        r_ang += blk.target_ang
        ms = mass_scale
    d_lin = (ms * relaxation) * (blk.k_ll * r_lin + blk.k_la * r_ang)
    d_ang = (ms * relaxation) * (wp.transpose(blk.k_la) * r_lin + blk.k_aa * r_ang)
    if use_bias:
        d_lin -= (relaxation * impulse_scale) * lam_lin
        d_ang -= (relaxation * impulse_scale) * lam_ang
    return d_lin, d_ang


@wp.func
def block_apply(
    blk: Block,
    d_lin: wp.vec3,
    d_ang: wp.vec3,
    world: int,
    inv_mass: wp.array2d(dtype=float),
    inv_inertia: wp.array2d(dtype=wp.mat33),
    v: wp.array2d(dtype=wp.vec3),
    w: wp.array2d(dtype=wp.vec3),
):
    """Apply the joint-coordinate impulse (d_lin at the child anchor, d_ang) to both bodies."""
    p = blk.rot * d_lin
    l = blk.rot * d_ang
    b = blk.body_b
    v[world, b] = v[world, b] + inv_mass[world, b] * p
    w[world, b] = w[world, b] + inv_inertia[world, b] * (wp.cross(blk.rb, p) + l)
    a = blk.body_a
    if a >= 0:
        v[world, a] = v[world, a] - inv_mass[world, a] * p
        w[world, a] = w[world, a] - inv_inertia[world, a] * (wp.cross(blk.ra, p) + l)
