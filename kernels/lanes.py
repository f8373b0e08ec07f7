"""World lanes: the math of a step written once for one world (scalars) and for a lane group of
L worlds in SIMD lanes.

A lane group holds the same quantity of L worlds: a per-world scalar is a ``lane``
(``wp.types.vector(length=L)``), a vec3 a ``lane3`` (a 3 x L matrix: row k holds component k
of every world), a quaternion a ``laneq`` (4 x L, rows x, y, z, w), a 3x3 matrix a ``lane33``
(9 x L, row-major entries), a transform a ``lanex`` (7 x L: position, then quaternion) and a
spatial vector a ``lane6`` (6 x L). Addition, subtraction, negation and scaling by a float shared
by all worlds are Warp's own infix operators on both kinds; everything else goes through the
overloaded functions below, which are Warp's builtins for scalar worlds and lane-wise code for
lane groups. The physics (kernels/kinematics.py, dynamics.py, joint_space.py) calls only these,
with ``typing.Any`` arguments, so one source compiles into the one-world-per-thread kernel (CUDA,
and the CPU for small world counts) and into the lane-group kernel (the CPU), and the two agree
to float32 rounding (tests/test_lanes.py).

Branches on per-world data become masks: a comparison returns a bool for a scalar world and a
lane of 0 / 1 for a lane group, ``select`` blends, and ``any_`` lets a lane group skip work that
no lane needs (a limit row no world touches), exactly where the scalar code skipped it.

The lane width is fixed when this module is imported: 16 on a CPU with AVX-512 (one register
holds 16 float32), 8 otherwise (AVX2), overridden by the environment variable
``WARPPHYS_LANES`` (8 or 16). ``../shared/lanes`` measured 8-13x per core from 16 lanes on this
machine's AVX-512.
"""

import os
from typing import Any

import warp as wp


def _cpu_lanes() -> int:
    env = os.environ.get("WARPPHYS_LANES", "").strip()
    if env:
        if env not in ("8", "16"):
            raise ValueError(f"WARPPHYS_LANES={env!r}: supported lane widths are 8 and 16")
        return int(env)
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("flags"):
                    return 16 if " avx512f" in line else 8
    except OSError:
        pass
    return 8


LANES = _cpu_lanes()
L = LANES

lane = wp.types.vector(length=L, dtype=wp.float32)
lane3 = wp.types.matrix(shape=(3, L), dtype=wp.float32)
laneq = wp.types.matrix(shape=(4, L), dtype=wp.float32)
lane33 = wp.types.matrix(shape=(9, L), dtype=wp.float32)
lanex = wp.types.matrix(shape=(7, L), dtype=wp.float32)
lane6 = wp.types.matrix(shape=(6, L), dtype=wp.float32)


# ---------------------------------------------------------------- native lane primitives
# Comparisons and selects on explicit L-wide vectors (clang's ext_vector_type), as lanes.
# fused_dot3 below: written as a loop over the lanes in Warp's language, each is L scalar
# statements that LLVM's SLP vectorizer must pack again, and in a large function (the box-box
# routine in lanes) it left most of them scalar (box_face_pick: 794 scalar multiplies against
# 94 packed); explicit vectors are packed whatever the code around them. Same results: a
# comparison is 1.0 or 0.0 per lane, a select takes a or b whole.

_NATIVE_HEAD = f"""
    typedef float wp_lv __attribute__((ext_vector_type({L})));
    typedef int wp_li __attribute__((ext_vector_type({L})));
"""


def _native_compare(op: str) -> str:
    return _NATIVE_HEAD + f"""
    wp_lv x, y, one = 1.0f;
    __builtin_memcpy(&x, a.c, sizeof(x));
    __builtin_memcpy(&y, b.c, sizeof(y));
    wp_li m = x {op} y;
    wp_li r = m & __builtin_bit_cast(wp_li, one);
    wp::vec_t<{L}, wp::float32> out;
    __builtin_memcpy(out.c, &r, sizeof(r));
    return out;
"""


@wp.func_native(_native_compare("<"))
def lt_lanes(a: lane, b: lane) -> lane:
    ...


@wp.func_native(_native_compare(">"))
def gt_lanes(a: lane, b: lane) -> lane:
    ...


@wp.func_native(_native_compare(">="))
def ge_lanes(a: lane, b: lane) -> lane:
    ...


@wp.func_native(_native_compare("<="))
def le_lanes(a: lane, b: lane) -> lane:
    ...


@wp.func_native(_native_compare("=="))
def eq_lanes(a: lane, b: lane) -> lane:
    ...


@wp.func_native(_native_compare("!="))
def ne_lanes(a: lane, b: lane) -> lane:
    ...


@wp.func_native(_NATIVE_HEAD + f"""
    wp_lv x, y, z;
    __builtin_memcpy(&x, m.c, sizeof(x));
    __builtin_memcpy(&y, a.c, sizeof(y));
    __builtin_memcpy(&z, b.c, sizeof(z));
    wp_li k = x != 0.0f;
    wp_li r = (k & __builtin_bit_cast(wp_li, y)) | (~k & __builtin_bit_cast(wp_li, z));
    wp::vec_t<{L}, wp::float32> out;
    __builtin_memcpy(out.c, &r, sizeof(r));
    return out;
""")
def pick_lanes(m: lane, a: lane, b: lane) -> lane:
    """a where the mask m is not 0, else b, in every lane."""
    ...


@wp.func_native(_NATIVE_HEAD + f"""
    wp_lv x0, x1, x2, y0, y1, y2;
    __builtin_memcpy(&x0, a.data[0], sizeof(x0));
    __builtin_memcpy(&x1, a.data[1], sizeof(x1));
    __builtin_memcpy(&x2, a.data[2], sizeof(x2));
    __builtin_memcpy(&y0, b.data[0], sizeof(y0));
    __builtin_memcpy(&y1, b.data[1], sizeof(y1));
    __builtin_memcpy(&y2, b.data[2], sizeof(y2));
    wp_lv r = x0 * y0 + x1 * y1 + x2 * y2;
    wp::vec_t<{L}, wp::float32> out;
    __builtin_memcpy(out.c, &r, sizeof(r));
    return out;
""")
def dot3_lanes(a: lane3, b: lane3) -> lane:
    """Each lane's a . b, in wp.dot's order (the sweeps' J u: as Warp-language lane code the SLP
    vectorizer packed it into pairs of floats, vmovsd loads and 4-wide products)."""
    ...


def _native_load3(name: str, var: str) -> str:
    return "".join(f"    __builtin_memcpy(&{var}{k}, {name}.data[{k}], sizeof({var}{k}));\n" for k in range(3))


_NATIVE_STORE3 = f"""
    wp::mat_t<3, {L}, wp::float32> out;
    __builtin_memcpy(out.data[0], &r0, sizeof(r0));
    __builtin_memcpy(out.data[1], &r1, sizeof(r1));
    __builtin_memcpy(out.data[2], &r2, sizeof(r2));
    return out;
"""


@wp.func_native(_NATIVE_HEAD + "    wp_lv x0, x1, x2, y0, y1, y2;\n" + _native_load3("a", "x") + _native_load3("b", "y") + """
    wp_lv r0 = x1 * y2 - x2 * y1;
    wp_lv r1 = x2 * y0 - x0 * y2;
    wp_lv r2 = x0 * y1 - x1 * y0;
""" + _NATIVE_STORE3)
def cross3_lanes(a: lane3, b: lane3) -> lane3:
    """Each lane's a x b, in wp.cross's order."""
    ...


@wp.func_native(_NATIVE_HEAD + "    wp_lv s, y0, y1, y2;\n    __builtin_memcpy(&s, a.c, sizeof(s));\n"
                + _native_load3("v", "y") + """
    wp_lv r0 = s * y0;
    wp_lv r1 = s * y1;
    wp_lv r2 = s * y2;
""" + _NATIVE_STORE3)
def smul3_lanes(a: lane, v: lane3) -> lane3:
    """Each lane's scalar times its vector."""
    ...


@wp.func_native(_NATIVE_HEAD + f"""
    wp_lv x, one = 1.0f;
    __builtin_memcpy(&x, a.c, sizeof(x));
    wp_lv r = one / x;
    wp::vec_t<{L}, wp::float32> out;
    __builtin_memcpy(out.c, &r, sizeof(r));
    return out;
""")
def recip_lanes(a: lane) -> lane:
    """Each lane's 1 / a."""
    ...


# ---------------------------------------------------------------- scalars (float | lane)

@wp.func
def fmul(a: float, b: float):
    return a * b


@wp.func
def fmul(a: lane, b: lane):
    return wp.cw_mul(a, b)


@wp.func
def fmul(a: lane, b: float):
    return a * b


@wp.func
def fdiv(a: float, b: float):
    return a / b


@wp.func
def fdiv(a: lane, b: lane):
    return wp.cw_div(a, b)


@wp.func
def recip(a: float):
    return 1.0 / a


@wp.func
def recip(a: lane):
    return recip_lanes(a)


@wp.func
def bc(c: float, like: float):
    """The shared value c as a value of the kind of ``like`` (a scalar world or a lane group)."""
    return c


@wp.func
def bc(c: float, like: lane):
    return lane(c)


@wp.func
def lt(a: float, b: float):
    return a < b


@wp.func
def lt(a: lane, b: lane):
    return lt_lanes(a, b)


@wp.func
def gt(a: float, b: float):
    return a > b


@wp.func
def gt(a: lane, b: lane):
    return gt_lanes(a, b)


@wp.func
def ge(a: float, b: float):
    return a >= b


@wp.func
def ge(a: lane, b: lane):
    return ge_lanes(a, b)


@wp.func
def eq(a: float, b: float):
    return a == b


@wp.func
def eq(a: lane, b: lane):
    return eq_lanes(a, b)


@wp.func
def both(a: bool, b: bool):
    return a and b


@wp.func
def both(a: lane, b: lane):
    return wp.cw_mul(a, b)


@wp.func
def any_(m: bool):
    """True when the mask holds for the world (scalar) or for some lane of the group."""
    return m


@wp.func
def any_(m: lane):
    return wp.max(m) > 0.0


@wp.func
def nonzero(a: float):
    return a != 0.0


@wp.func
def nonzero(a: lane):
    """True when some lane is not zero."""
    return wp.max(wp.abs(a)) > 0.0


@wp.func
def pick(m: bool, a: float, b: float):
    """a where the mask holds, else b (exact: no blending arithmetic)."""
    return wp.where(m, a, b)


@wp.func
def pick(m: lane, a: lane, b: lane):
    return pick_lanes(m, a, b)


@wp.func
def clamp_(x: float, lo: float, hi: float):
    return wp.clamp(x, lo, hi)


@wp.func
def clamp_(x: lane, lo: lane, hi: lane):
    return wp.min(wp.max(x, lo), hi)


@wp.func
def max_(a: float, b: float):
    return wp.max(a, b)


@wp.func
def max_(a: lane, b: lane):
    return wp.max(a, b)


@wp.func
def min_(a: float, b: float):
    return wp.min(a, b)


@wp.func
def min_(a: lane, b: lane):
    return wp.min(a, b)


@wp.func
def not_(m: bool):
    return not m


@wp.func
def not_(m: lane):
    return lane(1.0) - m


@wp.func
def pick(m: lane, a: float, b: lane):
    return pick_lanes(m, lane(a), b)


# ---------------------------------------------------------------- vec3 (wp.vec3 | lane3)

@wp.func
def mk3(x: float, y: float, z: float):
    return wp.vec3(x, y, z)


@wp.func
def mk3(x: lane, y: lane, z: lane):
    r = lane3()
    r[0] = x
    r[1] = y
    r[2] = z
    return r


@wp.func
def bc3(v: wp.vec3, like: float):
    return v


@wp.func
def bc3(v: wp.vec3, like: lane):
    r = lane3()
    r[0] = lane(v[0])
    r[1] = lane(v[1])
    r[2] = lane(v[2])
    return r


@wp.func
def zero3(like: float):
    return wp.vec3(0.0)


@wp.func
def zero3(like: lane):
    return lane3()


@wp.func
def dot3(a: wp.vec3, b: wp.vec3):
    return wp.dot(a, b)


@wp.func
def dot3(a: lane3, b: lane3):
    return dot3_lanes(a, b)


@wp.func
def dot3(a: wp.vec3, b: lane3):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@wp.func
def cross3(a: wp.vec3, b: wp.vec3):
    return wp.cross(a, b)


@wp.func
def cross3(a: lane3, b: lane3):
    return cross3_lanes(a, b)


@wp.func
def smul3(s: float, v: wp.vec3):
    """Per-world scalar times per-world vector."""
    return v * s


@wp.func
def smul3(s: lane, v: lane3):
    return smul3_lanes(s, v)


# ---------------------------------------------------------------- quaternions (wp.quat | laneq)

@wp.func
def mkq(x: float, y: float, z: float, w: float):
    return wp.quat(x, y, z, w)


@wp.func
def mkq(x: lane, y: lane, z: lane, w: lane):
    r = laneq()
    r[0] = x
    r[1] = y
    r[2] = z
    r[3] = w
    return r


@wp.func
def bcq(q: wp.quat, like: float):
    return q


@wp.func
def bcq(q: wp.quat, like: lane):
    return mkq(lane(q[0]), lane(q[1]), lane(q[2]), lane(q[3]))


@wp.func
def qmul(a: wp.quat, b: wp.quat):
    return a * b


@wp.func
def qmul(a: laneq, b: laneq):
    # Hamilton product, (x, y, z, w) storage, in the operation order of Warp's quat mul (so a
    # lane rounds exactly as a scalar world does).
    ax = a[0]
    ay = a[1]
    az = a[2]
    aw = a[3]
    bx = b[0]
    by = b[1]
    bz = b[2]
    bw = b[3]
    return mkq(wp.cw_mul(aw, bx) + wp.cw_mul(bw, ax) + wp.cw_mul(ay, bz) - wp.cw_mul(by, az),
               wp.cw_mul(aw, by) + wp.cw_mul(bw, ay) + wp.cw_mul(az, bx) - wp.cw_mul(bz, ax),
               wp.cw_mul(aw, bz) + wp.cw_mul(bw, az) + wp.cw_mul(ax, by) - wp.cw_mul(bx, ay),
               wp.cw_mul(aw, bw) - wp.cw_mul(ax, bx) - wp.cw_mul(ay, by) - wp.cw_mul(az, bz))


@wp.func
def qrot(q: wp.quat, v: wp.vec3):
    return wp.quat_rotate(q, v)


@wp.func
def qrot(q: laneq, v: lane3):
    # v' = v (2 w^2 - 1) + 2 u (u . v) + 2 w (u x v), u = (x, y, z), in the operation order of
    # Warp's quat_rotate.
    u = mk3(q[0], q[1], q[2])
    w = q[3]
    c = wp.cw_mul(w * 2.0, w) - lane(1.0)
    d = (wp.cw_mul(u[0], v[0]) + wp.cw_mul(u[1], v[1]) + wp.cw_mul(u[2], v[2])) * 2.0
    x = cross3(u, v)
    return mk3(wp.cw_mul(v[0], c) + wp.cw_mul(u[0], d) + wp.cw_mul(x[0], w) * 2.0,
               wp.cw_mul(v[1], c) + wp.cw_mul(u[1], d) + wp.cw_mul(x[1], w) * 2.0,
               wp.cw_mul(v[2], c) + wp.cw_mul(u[2], d) + wp.cw_mul(x[2], w) * 2.0)


@wp.func
def qrot_inv(q: wp.quat, v: wp.vec3):
    return wp.quat_rotate_inv(q, v)


@wp.func
def qrot_inv(q: laneq, v: lane3):
    # The inverse rotation, v (2 w^2 - 1) + 2 u (u . v) - 2 w (u x v), in the operation order of
    # Warp's quat_rotate_inv.
    u = mk3(q[0], q[1], q[2])
    w = q[3]
    c = wp.cw_mul(w * 2.0, w) - lane(1.0)
    d = (wp.cw_mul(u[0], v[0]) + wp.cw_mul(u[1], v[1]) + wp.cw_mul(u[2], v[2])) * 2.0
    x = cross3(u, v)
    return mk3(wp.cw_mul(v[0], c) + wp.cw_mul(u[0], d) - wp.cw_mul(x[0], w) * 2.0,
               wp.cw_mul(v[1], c) + wp.cw_mul(u[1], d) - wp.cw_mul(x[1], w) * 2.0,
               wp.cw_mul(v[2], c) + wp.cw_mul(u[2], d) - wp.cw_mul(x[2], w) * 2.0)


@wp.func
def qinv(q: wp.quat):
    return wp.quat_inverse(q)


@wp.func
def qinv(q: laneq):
    # Warp's quat_inverse: the conjugate (unit quaternions).
    return mkq(-q[0], -q[1], -q[2], q[3])


@wp.func
def xident(like: float):
    return wp.transform_identity()


@wp.func
def xident(like: lane):
    return xmake(bc3(wp.vec3(0.0), like), bcq(wp.quat_identity(), like))


@wp.func
def sqrt_(a: float):
    return wp.sqrt(a)


@wp.func
def sqrt_(a: lane):
    r = lane()
    for i in range(L):
        r[i] = wp.sqrt(a[i])
    return r


@wp.func
def on_(flag: int):
    """A per-world on / off flag (int for a scalar world; a lane of 0 / 1 for a group) as a mask."""
    return flag != 0


@wp.func
def on_(flag: lane):
    return gt(flag, lane(0.0))


@wp.func
def qnormalize(q: wp.quat):
    return wp.normalize(q)


@wp.func
def qnormalize(q: laneq):
    n2 = wp.cw_mul(q[0], q[0]) + wp.cw_mul(q[1], q[1]) + wp.cw_mul(q[2], q[2]) + wp.cw_mul(q[3], q[3])
    inv = lane()
    ok = lane()
    for i in range(L):
        n = wp.sqrt(n2[i])
        inv[i] = wp.where(n > 0.0, 1.0 / n, 0.0)
        ok[i] = wp.where(n > 0.0, 1.0, 0.0)
    # Warp's normalize returns the identity where the norm is not > 0 (zero or NaN), as here.
    return mkq(pick(ok, wp.cw_mul(q[0], inv), lane()), pick(ok, wp.cw_mul(q[1], inv), lane()),
               pick(ok, wp.cw_mul(q[2], inv), lane()), pick(ok, wp.cw_mul(q[3], inv), lane(1.0)))


@wp.func
def qaxis_angle(axis: wp.vec3, angle: float):
    return wp.quat_from_axis_angle(axis, angle)


@wp.func
def qaxis_angle(axis: wp.vec3, angle: lane):
    s = lane()
    c = lane()
    for i in range(L):
        h = angle[i] * 0.5
        s[i] = wp.sin(h)
        c[i] = wp.cos(h)
    # As Warp's quat_from_axis_angle: the axis is taken as given (unit), not renormalized.
    return mkq(s * axis[0], s * axis[1], s * axis[2], c)


@wp.func
def qmat(q: wp.quat):
    return wp.quat_to_matrix(q)


@wp.func
def qmat(q: laneq):
    # Warp's quat_to_matrix: the columns are the rotated unit axes.
    ex = qrot(q, bc3(wp.vec3(1.0, 0.0, 0.0), q[0]))
    ey = qrot(q, bc3(wp.vec3(0.0, 1.0, 0.0), q[0]))
    ez = qrot(q, bc3(wp.vec3(0.0, 0.0, 1.0), q[0]))
    r = lane33()
    for k in range(3):
        r[3 * k + 0] = ex[k]
        r[3 * k + 1] = ey[k]
        r[3 * k + 2] = ez[k]
    return r


# ---------------------------------------------------------------- 3x3 matrices (wp.mat33 | lane33)

@wp.func
def e33(m: wp.mat33, r: int, c: int):
    """Entry (r, c) of a 3x3 matrix (of every world of a lane group: lane33 row 3 r + c)."""
    return m[r, c]


@wp.func
def e33(m: lane33, r: int, c: int):
    return m[3 * r + c]


@wp.func
def mk33(a00: float, a01: float, a02: float, a10: float, a11: float, a12: float, a20: float, a21: float,
         a22: float):
    return wp.mat33(a00, a01, a02, a10, a11, a12, a20, a21, a22)


@wp.func
def mk33(a00: lane, a01: lane, a02: lane, a10: lane, a11: lane, a12: lane, a20: lane, a21: lane, a22: lane):
    r = lane33()
    r[0] = a00
    r[1] = a01
    r[2] = a02
    r[3] = a10
    r[4] = a11
    r[5] = a12
    r[6] = a20
    r[7] = a21
    r[8] = a22
    return r


@wp.func
def zero33(like: float):
    return wp.mat33(0.0)


@wp.func
def zero33(like: lane):
    return lane33()


@wp.func
def tr33(m: wp.mat33):
    return wp.transpose(m)


@wp.func
def tr33(m: lane33):
    return mk33(m[0], m[3], m[6], m[1], m[4], m[7], m[2], m[5], m[8])


@wp.func
def skew3(v: wp.vec3):
    """The cross-product matrix [v]x (Warp's skew)."""
    return wp.skew(v)


@wp.func
def skew3(v: lane3):
    z = lane()
    return mk33(z, -v[2], v[1], v[2], z, -v[0], -v[1], v[0], z)


@wp.func
def pick33(m: bool, a: wp.mat33, b: wp.mat33):
    out = b
    if m:
        out = a
    return out


@wp.func
def pick33(m: lane, a: lane33, b: lane33):
    r = lane33()
    for k in range(9):
        r[k] = pick(m, a[k], b[k])
    return r


@wp.func_native(f"""
    // Explicit {L}-wide vectors (clang's ext_vector_type): the fused multiply-adds stay packed
    // whatever the SLP vectorizer makes of the code around them (a scalar loop of fmaf was
    // packed at optimization level 2 but not at 3, the lane kernel's level).
    typedef float wp_lane_v __attribute__((ext_vector_type({L})));
    wp_lane_v x0, x1, x2, y0, y1, y2;
    __builtin_memcpy(&x0, a0.c, sizeof(x0));
    __builtin_memcpy(&x1, a1.c, sizeof(x1));
    __builtin_memcpy(&x2, a2.c, sizeof(x2));
    __builtin_memcpy(&y0, b0.c, sizeof(y0));
    __builtin_memcpy(&y1, b1.c, sizeof(y1));
    __builtin_memcpy(&y2, b2.c, sizeof(y2));
    wp_lane_v zero = 0.0f;
    wp_lane_v acc = __builtin_elementwise_fma(x2, y2, __builtin_elementwise_fma(x1, y1, __builtin_elementwise_fma(x0, y0, zero)));
    wp::vec_t<{L}, wp::float32> r;
    __builtin_memcpy(r.c, &acc, sizeof(acc));
    return r;
""")
def fused_dot3(a0: lane, a1: lane, a2: lane, b0: lane, b1: lane, b2: lane) -> lane:
    """fma(a2, b2, fma(a1, b1, fma(a0, b0, +0))) in every lane: an entry of Warp's mat33 product,
    which accumulates with fmaf (native mat.h mul(mat, mat)), while Warp's language has no fused
    multiply-add. Native, because a per-lane loop over Warp's own 1x3 by 3x1 product (the same
    rounding) stayed scalar: body_frame 1936 scalar multiplies against 78 packed (objdump); the
    explicit vectors give packed vfmadd at optimization levels 2 and 3."""
    ...


@wp.func
def mm33(a: wp.mat33, b: wp.mat33):
    """The 3x3 matrix product a b (Warp's, whose entries are fused multiply-add chains)."""
    return a * b


@wp.func
def mm33(a: lane33, b: lane33):
    r = lane33()
    for i in range(3):
        for j in range(3):
            r[3 * i + j] = fused_dot3(a[3 * i], a[3 * i + 1], a[3 * i + 2], b[j], b[3 + j], b[6 + j])
    return r



@wp.func
def mv33(m: wp.mat33, v: wp.vec3):
    return m * v


@wp.func
def mv33(m: lane33, v: lane3):
    return mk3(wp.cw_mul(m[0], v[0]) + wp.cw_mul(m[1], v[1]) + wp.cw_mul(m[2], v[2]),
               wp.cw_mul(m[3], v[0]) + wp.cw_mul(m[4], v[1]) + wp.cw_mul(m[5], v[2]),
               wp.cw_mul(m[6], v[0]) + wp.cw_mul(m[7], v[1]) + wp.cw_mul(m[8], v[2]))


@wp.func
def rot_inertia(r: wp.mat33, i: wp.mat33, mass: float, c: wp.vec3):
    """R I R^T + m (|c|^2 1 - c c^T): a body's rotational inertia about a point c away from its
    COM. Written out (not Warp's mat33 product, which fuses multiply-adds) so the lane version
    rounds the same."""
    ri = wp.mat33()
    for a in range(3):
        for b in range(3):
            ri[a, b] = r[a, 0] * i[0, b] + r[a, 1] * i[1, b] + r[a, 2] * i[2, b]
    out = wp.mat33()
    cc = wp.dot(c, c)
    for a in range(3):
        for b in range(3):
            e = ri[a, 0] * r[b, 0] + ri[a, 1] * r[b, 1] + ri[a, 2] * r[b, 2]
            diag = float(0.0)
            if a == b:
                diag = cc
            out[a, b] = e + mass * (diag - c[a] * c[b])
    return out


@wp.func
def rot_inertia(r: lane33, i: lane33, mass: lane, c: lane3):
    ri = lane33()
    for a in range(3):
        for b in range(3):
            ri[3 * a + b] = wp.cw_mul(r[3 * a], i[b]) + wp.cw_mul(r[3 * a + 1], i[3 + b]) + wp.cw_mul(r[3 * a + 2],
                                                                                                    i[6 + b])
    out = lane33()
    cc = dot3(c, c)
    for a in range(3):
        for b in range(3):
            e = wp.cw_mul(ri[3 * a], r[3 * b]) + wp.cw_mul(ri[3 * a + 1], r[3 * b + 1]) + wp.cw_mul(
                ri[3 * a + 2], r[3 * b + 2])
            diag = lane()
            if a == b:
                diag = cc
            out[3 * a + b] = e + wp.cw_mul(mass, diag - wp.cw_mul(c[a], c[b]))
    return out


# ---------------------------------------------------------------- transforms and spatial vectors

@wp.func
def xmake(p: wp.vec3, q: wp.quat):
    return wp.transform(p, q)


@wp.func
def xmake(p: lane3, q: laneq):
    r = lanex()
    for k in range(3):
        r[k] = p[k]
    for k in range(4):
        r[3 + k] = q[k]
    return r


@wp.func
def xpos(x: wp.transform):
    return wp.transform_get_translation(x)


@wp.func
def xpos(x: lanex):
    return mk3(x[0], x[1], x[2])


@wp.func
def xrot(x: wp.transform):
    return wp.transform_get_rotation(x)


@wp.func
def xrot(x: lanex):
    return mkq(x[3], x[4], x[5], x[6])


@wp.func
def xpoint(x: wp.transform, p: wp.vec3):
    return wp.transform_point(x, p)


@wp.func
def xpoint(x: lanex, p: wp.vec3):
    return qrot(xrot(x), bc3(p, x[0])) + xpos(x)


@wp.func
def xpoint(x: lanex, p: lane3):
    return qrot(xrot(x), p) + xpos(x)


@wp.func
def xmul(a: wp.transform, b: wp.transform):
    """The pose a b (Warp's transform_multiply) of a shared frame ``b`` in a per-world frame ``a``."""
    return a * b


@wp.func
def xmul(a: lanex, b: wp.transform):
    # transform_multiply's (quat_rotate(a.q, b.p) + a.p, a.q b.q), the same operations.
    return xmake(xpoint(a, wp.transform_get_translation(b)), qmul(xrot(a), bcq(wp.transform_get_rotation(b), a[0])))


@wp.func
def xvec(x: wp.transform, v: wp.vec3):
    return wp.transform_vector(x, v)


@wp.func
def xvec(x: lanex, v: wp.vec3):
    return qrot(xrot(x), bc3(v, x[0]))


@wp.func
def svmake(top: wp.vec3, bottom: wp.vec3):
    return wp.spatial_vector(top, bottom)


@wp.func
def svmake(top: lane3, bottom: lane3):
    r = lane6()
    for k in range(3):
        r[k] = top[k]
        r[3 + k] = bottom[k]
    return r


@wp.func
def svtop(x: wp.spatial_vector):
    return wp.spatial_top(x)


@wp.func
def svtop(x: lane6):
    return mk3(x[0], x[1], x[2])


@wp.func
def svbottom(x: wp.spatial_vector):
    return wp.spatial_bottom(x)


@wp.func
def svbottom(x: lane6):
    return mk3(x[3], x[4], x[5])


@wp.func
def len3(v: wp.vec3):
    return wp.length(v)


@wp.func
def len3(v: lane3):
    """Warp's length of each lane's vector (its range-safe sum of squares, exactly)."""
    r = lane()
    for i in range(L):
        r[i] = wp.length(wp.vec3(v[0, i], v[1, i], v[2, i]))
    return r


@wp.func
def norm3(v: wp.vec3):
    return wp.normalize(v)


@wp.func
def norm3(v: lane3):
    """Warp's normalize of each lane's vector, exactly."""
    r = lane3()
    for i in range(L):
        n = wp.normalize(wp.vec3(v[0, i], v[1, i], v[2, i]))
        for k in range(3):
            r[k, i] = n[k]
    return r


@wp.func
def div3(v: wp.vec3, s: float):
    return v / s


@wp.func
def div3(v: lane3, s: lane):
    return mk3(wp.cw_div(v[0], s), wp.cw_div(v[1], s), wp.cw_div(v[2], s))


@wp.func
def pick3(m: bool, a: wp.vec3, b: wp.vec3):
    out = b
    if m:
        out = a
    return out


@wp.func
def pick3(m: lane, a: lane3, b: lane3):
    return mk3(pick(m, a[0], b[0]), pick(m, a[1], b[1]), pick(m, a[2], b[2]))


@wp.func
def abs_(a: float):
    return wp.abs(a)


@wp.func
def abs_(a: lane):
    return wp.abs(a)


# ---------------------------------------------------------------- one lane of a group

@wp.func
def lane_bits(m: lane, n: int):
    """The mask ``m`` of a lane group as bits (bit i: lane i holds), lanes n and up left out."""
    bits = int(0)
    for i in range(L):
        bits = bits | wp.where(m[i] != 0.0, 1 << i, 0)
    return bits & ((1 << n) - 1)


@wp.func
def lane_x(x: lanex, i: int):
    """Lane i of a lane transform, as one world's wp.transform."""
    return wp.transform(wp.vec3(x[0, i], x[1, i], x[2, i]), wp.quat(x[3, i], x[4, i], x[5, i], x[6, i]))


@wp.func
def lane_v3(x: lane3, i: int):
    """Lane i of a lane3, as one world's vec3."""
    return wp.vec3(x[0, i], x[1, i], x[2, i])


@wp.func
def with_lane(x: lane, i: int, v: float):
    """``x`` with lane i set to ``v``."""
    out = x
    out[i] = v
    return out


@wp.func
def with_v3(x: lane3, i: int, v: wp.vec3):
    """``x`` with lane i set to ``v``."""
    out = x
    for c in range(3):
        out[c, i] = v[c]
    return out


@wp.func
def contact_slot(order: wp.array2d(dtype=int), world: int, c: int, like: float):
    """Where contact c of a world's buffer keeps its rows: contact c itself (one world per
    thread: the buffer holds only this step's contacts)."""
    return c


@wp.func
def contact_slot(order: wp.array2d(dtype=int), world: int, c: int, like: lane):
    """Where active contact c of a lane group keeps its rows: its fixed slot order[world, c]
    (ScratchLanes.contact_key, the slots some lane holds this step, ascending)."""
    return order[world, c]


# ---------------------------------------------------------------- box-box helpers (narrow_phase.py)
# 4-vectors (a box face's corners, the manifold policy's slots: wp.vec4 | lane4, row k of every
# world) and four points (wp.mat43 rows | lane12, rows 3 k .. 3 k + 2), comparisons the box-box
# routine needs, and a vector's component or a matrix's column by a per-world index (a float
# 0, 1, 2 for a scalar world; a lane of them for a group).

lane4 = wp.types.matrix(shape=(4, L), dtype=wp.float32)
lane12 = wp.types.matrix(shape=(12, L), dtype=wp.float32)
mat43 = wp.types.matrix(shape=(4, 3), dtype=wp.float32)


@wp.func
def le(a: float, b: float):
    return a <= b


@wp.func
def le(a: lane, b: lane):
    return le_lanes(a, b)


@wp.func
def ne(a: bool, b: bool):
    """Masks that differ (exclusive or)."""
    return a != b


@wp.func
def ne(a: float, b: float):
    return a != b


@wp.func
def ne(a: lane, b: lane):
    return ne_lanes(a, b)


@wp.func
def either(a: bool, b: bool):
    return a or b


@wp.func
def either(a: lane, b: lane):
    return wp.max(a, b)


@wp.func
def flag_(m: bool):
    """A mask as a stored 0 / 1 (on_ reads it back)."""
    return wp.where(m, 1.0, 0.0)


@wp.func
def flag_(m: lane):
    return m


@wp.func
def on_(flag: float):
    return flag != 0.0


@wp.func
def zero4(like: float):
    return wp.vec4()


@wp.func
def zero4(like: lane):
    return lane4()


@wp.func
def mk4(a: float, b: float, c: float, d: float):
    return wp.vec4(a, b, c, d)


@wp.func
def mk4(a: lane, b: lane, c: lane, d: lane):
    r = lane4()
    r[0] = a
    r[1] = b
    r[2] = c
    r[3] = d
    return r


@wp.func
def row43(m: mat43, k: int):
    return m[k]


@wp.func
def row43(m: lane12, k: int):
    return mk3(m[3 * k], m[3 * k + 1], m[3 * k + 2])


@wp.func
def with_row43(m: mat43, k: int, v: wp.vec3):
    r = m
    r[k] = v
    return r


@wp.func
def with_row43(m: lane12, k: int, v: lane3):
    r = m
    r[3 * k] = v[0]
    r[3 * k + 1] = v[1]
    r[3 * k + 2] = v[2]
    return r


@wp.func
def col3(r: Any, i: int):
    """Column i (a constant) of a 3x3 matrix (wp.mat33 | lane33)."""
    return mk3(e33(r, 0, i), e33(r, 1, i), e33(r, 2, i))


@wp.func
def col3_at(r: Any, i: Any):
    """Column i of a 3x3 matrix, i a per-world index (float | lane of 0, 1, 2)."""
    return pick3(eq(i, bc(0.0, i)), col3(r, 0), pick3(eq(i, bc(1.0, i)), col3(r, 1), col3(r, 2)))


@wp.func
def comp_at(v: Any, i: Any):
    """Component i of a vector (wp.vec3 | lane3), i a per-world index (float | lane of 0, 1, 2)."""
    return pick(eq(i, bc(0.0, i)), v[0], pick(eq(i, bc(1.0, i)), v[1], v[2]))


@wp.func
def next3(i: Any):
    """(i + 1) mod 3 of a per-world index (float | lane of 0, 1, 2)."""
    return pick(eq(i, bc(2.0, i)), bc(0.0, i), i + bc(1.0, i))


@wp.func
def rt(n: int):
    """``n`` as a run-time value: Warp unrolls a loop over a constant range, and the box-box
    routine's unrolled axis and candidate loops made basic blocks too large for LLVM's vectorizer
    in a lane group (box_sat: 2356 scalar multiplies against 115 vector ones)."""
    return n
