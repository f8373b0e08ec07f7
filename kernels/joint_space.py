"""Constraint rows in joint space and the reduced solver's sweep and position update.

Every row r has a joint-space Jacobian J_r (NV,) and Y_r = M^-1 J_r^T, with M the step's
implicit mass matrix (dynamics.py), so one projected update of row r is the same ``row_delta``
the maximal-coordinate sweeps use, with K_r = J_r Y_r:

    jv = J_r . u,   d = row_delta(row, lambda_r, jv),   lambda_r += d,   u += Y_r d

Rows, in sweep order: joint limits (one per limited hinge / slide, on the nearer bound,
speculative inside the range like the maximal limit rows), dof friction loss (|lambda| <=
frictionloss dt), fixed tendon limits and tendon friction loss (the same rows with J = +-J_ten),
then the contacts of the narrow phase (normal, two tangent rows; their
body-space Jacobians are mapped through the tree: a body's COM velocity is
sum_d (cdof_lin_d + cdof_ang_d x (com - origin)) qd_d). A contact is solved as MuJoCo's
pyramidal friction cone: four soft edge rows J_n +- mu J_t with lambda_e >= 0, updated together
on the contact's 3x3 block of J M^-1 J^T (``map_contact``, ``cone_sweep``); its three impulse
slots keep (normal, friction t1, friction t2) = (sum lambda_e, mu (l+ - l-) per tangent), what
the contact read-outs and the warm start use.
"""

from typing import Any

import warp as wp

from .arrays import ModelArrays, Scratch, TreeArrays, TreeScratch, vec5
from .lanes import (L, abs_, any_, bc, bc3, both, contact_slot, cross3, dot3, fdiv, ge, gt, lane, len3, lt, max_, min_, mk3, mkq,
                    fmul, nonzero, norm3, qmul, qnormalize, recip, pick)
from .constants import (KEY_SLOTS, SHAPE_BOX, SHAPE_CAPSULE, SHAPE_CYLINDER, SHAPE_ELLIPSOID, SHAPE_PLANE,
                        SHAPE_SPHERE)
from .heightfield import SHAPE_HFIELD
from .contacts import active_contacts, contact_row0
from .dynamics import solve_mass, solve_mass3
from .kinematics import JNT_BALL, JNT_FREE, JNT_HINGE, JNT_SLIDE
from .joint_rows import body_com
from .math import contact_frame, nearer_bound, quat_exp, rotation_vector
from .rows import Row, RowLanes, row_delta

BIG = wp.constant(1.0e30)


@wp.func
def body_jacobian_add(t: Any, s: Any, ts: Any, world: int, r: int, b: int, j_lin: Any, j_ang: Any):
    """J_r += (j_lin, j_ang) mapped from body b's (COM velocity, angular velocity) to its dofs."""
    if b >= 0:
        arm = s.com[world, b] - ts.origin[world, b]
        d = t.body_last_dof[b]
        while d >= 0:
            sa = ts.cdof_ang[world, d]
            ts.jac[world, r, d] = ts.jac[world, r, d] + dot3(j_lin, ts.cdof_lin[world, d] + cross3(sa, arm)) \
                + dot3(j_ang, sa)
            d = t.dof_parent[d]


@wp.func
def finish_row(t: Any, ts: Any, world: int, r: int, nv: int):
    """Y_r = M^-1 J_r^T and K_r = J_r Y_r (0 when the row moves no dof)."""
    for d in range(nv):
        ts.minv_jt[world, r, d] = ts.jac[world, r, d]
    solve_mass(t, ts, world, r, nv)
    k = bc(0.0, ts.u[world, 0])
    for d in range(nv):
        k = k + fmul(ts.jac[world, r, d], ts.minv_jt[world, r, d])
    return k


@wp.func
def clear_row(ts: Any, world: int, r: int, nv: int):
    z = bc(0.0, ts.u[world, 0])
    for d in range(nv):
        ts.jac[world, r, d] = z


@wp.func
def impedance(solimp: vec5, x: float):
    """MuJoCo's constraint impedance d(x) in (0, 1) of the violation x [m or rad] from solimp =
    (d0, dmax, width, midpoint, power): d0 at x = 0 rising to dmax at |x| >= width."""
    d0 = wp.clamp(solimp[0], 1.0e-4, 0.9999)
    dmax = wp.clamp(solimp[1], 1.0e-4, 0.9999)
    width = solimp[2]
    out = 0.5 * (d0 + dmax)
    if d0 != dmax and width > 1.0e-15:
        y = wp.abs(x) / width
        mid = solimp[3]
        power = solimp[4]
        if y >= 1.0:
            out = dmax
        elif y <= 0.0:
            out = d0
        else:
            z = float(0.0)
            if y <= mid:
                z = wp.pow(y, power) / wp.pow(mid, power - 1.0)
            else:
                z = 1.0 - wp.pow(1.0 - y, power) / wp.pow(1.0 - mid, power - 1.0)
            out = d0 + z * (dmax - d0)
    return out


@wp.func
def soft_reference(solref: wp.vec2, solimp: vec5, pos: float, vel: float, diag: float, dt: float,
                   refsafe: float):
    """MuJoCo's reference acceleration aref = -b vel - k d pos and regularizer R = (1 - d) / d
    diag of a soft constraint at violation ``pos`` (< 0 inside) moving at ``vel``; solref =
    (timeconst, dampratio) > 0 (timeconst at least refsafe dt, MuJoCo's refsafe) or (-stiffness,
    -damping); ``diag`` is MuJoCo's diagApprox of the row."""
    dmax = wp.clamp(solimp[1], 1.0e-4, 0.9999)
    d = impedance(solimp, pos)
    b = float(0.0)
    k = float(0.0)
    if solref[0] > 0.0:
        tc = wp.max(solref[0], refsafe * dt)
        dr = solref[1]
        b = 2.0 / (dmax * tc)
        k = 1.0 / (dmax * dmax * tc * tc * dr * dr)
    else:
        b = -solref[1] / dmax
        k = -solref[0] / (dmax * dmax)
    return -b * vel - k * d * pos, wp.max(1.0e-15, (1.0 - d) / d * diag)


@wp.func
def soft_reference(solref: wp.vec2, solimp: vec5, pos: lane, vel: lane, diag: float, dt: float, refsafe: float):
    """``soft_reference`` of each world of a lane group (kernels/lanes.py)."""
    aref = lane()
    reg = lane()
    for i in range(L):
        a, r = soft_reference(solref, solimp, pos[i], vel[i], diag, dt, refsafe)
        aref[i] = a
        reg[i] = r
    return aref, reg


@wp.func
def soft_terms(k: Any, jv0: Any, aref: Any, reg: Any, dt: float):
    """inv_k, imp_scale and target of ``soft_row``."""
    return recip(k + reg), fdiv(reg, k + reg), jv0 + aref * dt


@wp.func
def soft_row(r: Any, k: Any, jv0: Any, aref: Any, reg: Any, dt: float):
    """``r`` as MuJoCo's soft constraint (K = J M^-1 J^T = k, regularizer R = reg): the converged
    impulse solves (K + R) lambda = jv0 + dt aref - J u, dt times MuJoCo's constraint force."""
    inv_k, imp_scale, target = soft_terms(k, jv0, aref, reg, dt)
    r.inv_k = inv_k
    r.imp_scale = imp_scale
    r.target = target
    r.target_relax = r.target
    return r


@wp.func
def inert_row():
    r = Row()
    r.body_a = -1
    r.body_b = -1
    r.normal_row = -1
    return r


@wp.func
def blank_row(like: float):
    """An inert row of the kind of ``like``: a Row for a scalar world, a RowLanes for a lane group."""
    return inert_row()


@wp.func
def blank_row(like: lane):
    r = RowLanes()
    r.normal_row = -1
    return r


@wp.func
def keep_row(on: bool, r: Row, other: Row):
    """r where the mask holds, else other (per world of a lane group for RowLanes)."""
    out = other
    if on:
        out = r
    return out


@wp.func
def keep_row(on: lane, r: RowLanes, other: RowLanes):
    out = r  # the shared fields (normal_row) are r's
    out.inv_k = pick(on, r.inv_k, other.inv_k)
    out.imp_scale = pick(on, r.imp_scale, other.imp_scale)
    out.target = pick(on, r.target, other.target)
    out.target_relax = pick(on, r.target_relax, other.target_relax)
    out.lo = pick(on, r.lo, other.lo)
    out.hi = pick(on, r.hi, other.hi)
    out.mu = pick(on, r.mu, other.mu)
    out.floor_k = pick(on, r.floor_k, other.floor_k)
    return out


@wp.func
def prepare_tree_rows(t: Any, s: Any, ts: Any, q: Any, qd: Any, world: int, nv: int, dt: float, with_limits: bool,
                      with_friction: bool):
    """Limit and friction-loss rows (rows 0 .. NL + NF - 1 of s.rows)."""
    nl = t.limit_jnt.shape[0]
    if with_limits:
        for i in range(nl):
            j = t.limit_jnt[i]
            d = t.jnt_dadr[j]
            a = t.jnt_qadr[j]
            qv = q[world, a]
            zero = bc(0.0, qv)
            sign, gap = nearer_bound(qv, t.limit_lower[i], t.limit_upper[i])
            # A ball joint's limit is a cone: MuJoCo's row on the rotation angle theta of its
            # quaternion, gap = range_max - theta, Jacobian -axis on its three rotational dofs.
            # The joint type is the same in every lane: a branch, not a mask.
            ball = t.jnt_type[j] == 1
            axis = bc3(wp.vec3(0.0), qv)
            if ball:
                rv = rotation_vector(qnormalize(mkq(qv, q[world, a + 1], q[world, a + 2], q[world, a + 3])))
                angle = len3(rv)
                axis = norm3(rv)
                gap = bc(t.limit_upper[i], qv) - angle
            r = blank_row(qv)
            # MuJoCo's soft limit, as a velocity-level row: active while gap < margin, it solves
            # (K + R) lambda = jv0 + dt aref - jv with MuJoCo's aref and regularizer R, so the
            # converged impulse is dt times MuJoCo's limit force (jv0: step-start velocity).
            # Inactive rows get no Jacobian (measured: preparing all six of the cheetah's limit
            # rows cost 1.8 us of its 11 us step); a lane group prepares a row when any of its
            # worlds needs it and masks the others.
            k = zero
            near = lt(gap, bc(t.limit_margin[i], qv))
            if any_(near):
                clear_row(ts, world, i, nv)
                if ball:
                    for c in range(3):
                        ts.jac[world, i, d + c] = -axis[c]
                else:
                    ts.jac[world, i, d] = sign
                k = pick(near, finish_row(t, ts, world, i, nv), zero)
            on = gt(k, bc(1.0e-12, qv))
            if any_(on):
                jv0 = fmul(sign, qd[world, d])
                if ball:
                    jv0 = -(fmul(axis[0], qd[world, d]) + fmul(axis[1], qd[world, d + 1])
                            + fmul(axis[2], qd[world, d + 2]))
                aref, reg = soft_reference(t.limit_solref[i], t.limit_solimp[i], gap - bc(t.limit_margin[i], qv),
                                           jv0, t.limit_invweight[i], dt, t.refsafe)
                active = soft_row(blank_row(qv), k, jv0, aref, reg, dt)
                active.hi = bc(BIG, qv)
                r = keep_row(on, active, r)
            s.lam[world, i] = pick(on, s.lam[world, i], zero)
            s.rows[world, i] = r
    if with_friction:
        for i in range(t.friction_dof.shape[0]):
            row = nl + i
            d = t.friction_dof[i]
            clear_row(ts, world, row, nv)
            ts.jac[world, row, d] = bc(1.0, ts.u[world, 0])
            k = finish_row(t, ts, world, row, nv)
            r = blank_row(k)
            on = gt(k, bc(1.0e-12, k))
            if any_(on):
                bound = t.dof_frictionloss[world, d] * dt
                active = blank_row(k)
                active.inv_k = recip(k)
                active.lo = -bound
                active.hi = bound
                r = keep_row(on, active, r)
            s.rows[world, row] = r


@wp.func
def prepare_tendon_rows(t: Any, s: Any, ts: Any, world: int, nv: int, dt: float, row0: int):
    """Tendon limit rows (row0 .. row0 + NTL - 1) and tendon friction-loss rows (the NTF after
    them), with J = +-J_ten: the joint limit and dof friction rows of prepare_tree_rows on the
    tendon length (ts.ten_length / ten_velocity of the step start), with the tendon's solref /
    solimp / margin and MuJoCo's diagApprox tendon_invweight0. A lane group prepares a limit row
    when any of its worlds is within the margin and masks the others, as prepare_tree_rows."""
    ntl = t.tlimit_ten.shape[0]
    for i in range(ntl):
        row = row0 + i
        te = t.tlimit_ten[i]
        length = ts.ten_length[world, te]
        zero = bc(0.0, length)
        sign, gap = nearer_bound(length, t.tlimit_lower[i], t.tlimit_upper[i])
        r = blank_row(length)
        k = zero
        near = lt(gap, bc(t.tlimit_margin[i], length))
        if any_(near):
            for d in range(nv):
                ts.jac[world, row, d] = fmul(sign, ts.ten_jacobian[world, te, d])
            k = pick(near, finish_row(t, ts, world, row, nv), zero)
        on = gt(k, bc(1.0e-12, length))
        if any_(on):
            jv0 = fmul(sign, ts.ten_velocity[world, te])
            aref, reg = soft_reference(t.tlimit_solref[i], t.tlimit_solimp[i], gap - bc(t.tlimit_margin[i], length),
                                       jv0, t.tlimit_invweight[i], dt, t.refsafe)
            active = soft_row(blank_row(length), k, jv0, aref, reg, dt)
            active.hi = bc(BIG, length)
            r = keep_row(on, active, r)
        s.lam[world, row] = pick(on, s.lam[world, row], zero)
        s.rows[world, row] = r
    for i in range(t.tfriction_ten.shape[0]):
        row = row0 + ntl + i
        te = t.tfriction_ten[i]
        for d in range(nv):
            ts.jac[world, row, d] = ts.ten_jacobian[world, te, d]
        k = finish_row(t, ts, world, row, nv)
        r = blank_row(k)
        on = gt(k, bc(1.0e-12, k))
        if any_(on):
            # MuJoCo's friction loss is a soft row too: violation 0, so aref = -b v and R from
            # solimp's d(0) (solreffriction / solimpfriction). Measured against mj_step over 300
            # steps of tests/test_tendons.py's arm: a hard row leaves 4.7e-4 rad, this one 2.6e-6.
            jv0 = ts.ten_velocity[world, te]
            aref, reg = soft_reference(t.tfriction_solref[i], t.tfriction_solimp[i], bc(0.0, k), jv0,
                                       t.tfriction_invweight[i], dt, t.refsafe)
            bound = t.ten_frictionloss[world, te] * dt
            active = soft_row(blank_row(k), k, jv0, aref, reg, dt)
            active.lo = -bound
            active.hi = bound
            r = keep_row(on, active, r)
        s.rows[world, row] = r


@wp.func
def map_contact_rows(m: ModelArrays, t: TreeArrays, s: Scratch, ts: TreeScratch, qd: wp.array2d(dtype=float),
                     world: int, nv: int, dt: float):
    """Map the narrow phase's contact rows (two bodies' Jacobians along the normal and the two
    tangents) into joint space (solve_mass3: one walk of the factor for the three) and set up
    each contact's friction pyramid (``map_contact``).

    A contact is solved as MuJoCo's pyramidal cone (``cone_sweep``): edge rows J_n +- mu J_t
    with lambda_e >= 0, each soft (MuJoCo's aref and regularizer). Before, the normal row was
    soft and the two friction rows rigid in a Coulomb box; then redundant supports (the
    quadruped's four feet) had no unique friction and the Gauss-Seidel order chose one (the
    stance turned asymmetric and drifted 12 cm in 3 s at 4 sweeps), and regularizing the two
    friction rows instead let the Gymnasium hopper creep (0.035 rad/s after 3 s, MuJoCo
    0.0035)."""
    row0 = contact_row0(s)
    for c in range(active_contacts(s, world)):
        i0 = row0 + 3 * c
        # The tangent rows along MuJoCo's contact frame (the narrow phase's perp_basis serves the
        # maximal solvers' Coulomb box, which it leaves unchanged; the pyramid is frame-dependent).
        n = s.contact_normal[world, c]
        point = s.contact_point[world, c]
        t1, t2 = contact_frame(n)
        for k in range(1, 3):
            r = s.rows[world, i0 + k]
            tk = t1
            if k == 2:
                tk = t2
            r.ja_lin = -tk
            r.ja_ang = -wp.cross(point - body_com(s, world, r.body_a), tk)
            r.jb_lin = tk
            r.jb_ang = wp.cross(point - body_com(s, world, r.body_b), tk)
            s.rows[world, i0 + k] = r
        for k in range(3):
            i = i0 + k
            r = s.rows[world, i]
            clear_row(ts, world, i, nv)
            body_jacobian_add(t, s, ts, world, i, r.body_a, r.ja_lin, r.ja_ang)
            body_jacobian_add(t, s, ts, world, i, r.body_b, r.jb_lin, r.jb_ang)
            for d in range(nv):
                ts.minv_jt[world, i, d] = ts.jac[world, i, d]
        solve_mass3(t, ts, world, i0, nv)
        p = s.contact_key[world, c] // KEY_SLOTS
        sa = m.pair_a[p]
        sb = m.pair_b[p]
        gap = s.contact_sep[world, c] - (m.shape_inflate[sa] + m.shape_inflate[sb])
        rn = s.rows[world, i0]
        map_contact(m, t, s, ts, qd, world, c, i0, nv, dt, gap, contact_diag(m, rn.body_a, rn.body_b), p, True)


@wp.func
def contact_diag(m: ModelArrays, a: int, b: int):
    """MuJoCo's diagApprox of a contact between bodies a and b: their translational invweight0."""
    diag = float(0.0)
    if a >= 0:
        diag += m.body_invweight[a]
    if b >= 0:
        diag += m.body_invweight[b]
    return diag


@wp.func
def shape_thickness(m: ModelArrays, k: int):
    """Half the thinnest extent of shape k [m] (a plane or heightfield: unbounded; a hull: 0)."""
    ty = m.shape_type[k]
    h = m.shape_size[k]
    out = float(0.0)
    if ty == SHAPE_PLANE or ty == SHAPE_HFIELD:
        out = 1.0e30
    elif ty == SHAPE_SPHERE or ty == SHAPE_CAPSULE:
        out = h[0]
    elif ty == SHAPE_CYLINDER:
        out = wp.min(h[0], h[1])
    elif ty == SHAPE_BOX or ty == SHAPE_ELLIPSOID:
        out = wp.min(wp.min(h[0], h[1]), h[2])
    return out


@wp.func
def speculative_allowance(m: ModelArrays, p: int):
    """How far [m] a contact of pair p that is still apart at the step start may go past the
    inflated surfaces in the step: half the thinner shape's half extent, or 0 with restitution.

    MuJoCo has no row before the surfaces overlap: a body moves freely into the floor by v dt
    - gap and its soft contact acts from the next step. A rigid speculative row (target -gap /
    dt) instead stops it exactly at the surface and then holds it there rigidly (gap = 0 is
    not the soft side), so a loaded contact never sank as MuJoCo's does: the Gymnasium hopper's
    foot stayed 2 mm above its pressed-in MuJoCo twin and 0.2 s later the bodies were 5 cm
    apart (MuJoCo's own dt / 2 run: 1.2 mm). The allowance keeps MuJoCo's behaviour for every
    approach slower than (gap + allowance) / dt and still stops a fast body before it crosses
    the thinner shape's middle (tunnelling)."""
    sa = m.pair_a[p]
    sb = m.pair_b[p]
    out = float(0.0)
    if m.shape_restitution[sa] <= 0.0 and m.shape_restitution[sb] <= 0.0:
        out = 0.5 * wp.min(shape_thickness(m, sa), shape_thickness(m, sb))
    return out


# A contact's friction pyramid of the step, TreeScratch.cone[world, c, :] (map_contact writes
# it, cone_sweep reads it): the 3x3 block K = J M^-1 J^T of its basis rows (normal n, tangents
# t1, t2), the edge regularizer R_e, the edge coefficient mu (0: the normal row alone) and the
# three components of the edges' targets (edge e = n + s mu t_i: target_e = T_n + s mu T_i),
# and each edge's 1 / (K_e + R_e) (constant over the step's sweeps: computed once).
CONE_KNN = wp.constant(0)
CONE_KN1 = wp.constant(1)
CONE_KN2 = wp.constant(2)
CONE_K11 = wp.constant(3)
CONE_K12 = wp.constant(4)
CONE_K22 = wp.constant(5)
CONE_R = wp.constant(6)
CONE_MU = wp.constant(7)
CONE_TN = wp.constant(8)
CONE_T1 = wp.constant(9)
CONE_T2 = wp.constant(10)
CONE_INV = wp.constant(11)  # 11 .. 14: 1 / (K_e + R_e) of the edges +t1, -t1, +t2, -t2 (0: none)
CONE_FIELDS = 15
# Gauss-Seidel passes over a contact's four edges per sweep. The edges of one contact are
# strongly coupled (at mu 2 the + and - edges of a tangent have K = 15 and -13 times K_nn), and
# a pass costs only local arithmetic on the 3x3 block (the joint-space work, 3 dot products and
# 3 updates of u, is once per sweep). Measured on test_reduced's sliding, spinning box at mu 2
# (per-contact force error against MuJoCo after one step): 4 passes 0.27 N at 10 sweeps and
# 1.7e-4 N at 30, one pass 1.6 N and 7.8e-3 N (of 17 N); on the resting box the two are alike.
# Cost (bench/RESULTS.md, lanes at 4096 worlds, CPU time): 4 passes take the Gymnasium hopper
# (nv 6, where the local arithmetic dominates) to ~0.7x the rigid-box solver, 2 passes to 0.78x
# (0.36 / 0.23 N at 30 / 10 sweeps on the mu 2 box); the ant (nv 14) 0.92x at 4.
CONE_PASSES = wp.constant(4)


@wp.func
def map_contact(m: Any, t: Any, s: Any, ts: Any, qd: Any, world: int, c: int, i0: int, nv: int, dt: float,
                gap: Any, diag: float, p: int, on: Any):
    """Contact c of pair p, rows i0 .. i0 + 2 (n, t1, t2) with their Jacobians (ts.jac) and
    M^-1 J^T (ts.minv_jt) in place: its pyramid into ts.cone[world, c] (``CONE_*``), masked to
    ``on`` (a lane group's worlds whose feature is within the margin; True for a scalar world).

    While the inflated surfaces overlap (gap < 0) the contact is MuJoCo's pyramidal cone of
    condim 3: four edges J_n +- mu J_t1, J_n +- mu J_t2, each with lambda_e >= 0, MuJoCo's
    aref_e = -b J_e v0 - k d gap (every edge has the contact's distance, checked against
    efc_pos / efc_aref) and R_e = (1 - d) / d diagApprox 2 mu^2 (1 + mu^2) / impratio (efc_R
    for condim 3, 4, 6; the same for every edge), so the normal compliance of a load shared by
    the edges is R_e / 4 and the friction is soft too. Converted (mjcf_report): condim 4 and 6
    keep the four edges (no torsional or rolling friction) with R_e scaled by 4 / (2 (condim -
    1)), the normal compliance of MuJoCo's 2 (condim - 1) edges; condim 1 is the normal row
    alone with MuJoCo's plain R; an elliptic cone is this pyramid with the elliptic cone's normal
    compliance (R_e = 4 R).

    Still apart (gap >= 0) MuJoCo has no row; the contact is then the speculative normal row
    alone, rigid and frictionless: the narrow phase's target -gap / dt less
    ``speculative_allowance`` / dt, which binds only for an approach that would cross the
    thinner shape's middle in the step (tunnelling). It carries no friction because MuJoCo has
    no force there at all; the soft pyramid takes over on the next step, when the surfaces
    overlap. The warm-start impulses (n, f1, f2) are projected onto this step's cone."""
    zero = bc(0.0, gap)
    knn = zero
    kn1 = zero
    kn2 = zero
    k11 = zero
    k12 = zero
    k22 = zero
    vn = zero
    v1 = zero
    v2 = zero
    for d in range(nv):
        jn = ts.jac[world, i0, d]
        j1 = ts.jac[world, i0 + 1, d]
        j2 = ts.jac[world, i0 + 2, d]
        yn = ts.minv_jt[world, i0, d]
        y1 = ts.minv_jt[world, i0 + 1, d]
        y2 = ts.minv_jt[world, i0 + 2, d]
        knn = knn + fmul(jn, yn)
        kn1 = kn1 + fmul(jn, y1)
        kn2 = kn2 + fmul(jn, y2)
        k11 = k11 + fmul(j1, y1)
        k12 = k12 + fmul(j1, y2)
        k22 = k22 + fmul(j2, y2)
        v = qd[world, d]
        vn = vn + fmul(jn, v)
        v1 = v1 + fmul(j1, v)
        v2 = v2 + fmul(j2, v)
    live = both(gt(knn, bc(1.0e-12, gap)), on)
    rn = s.rows[world, i0]
    mu = s.rows[world, i0 + 1].mu
    tn = rn.target
    apart = ge(gap, zero)
    if any_(apart):
        allow = speculative_allowance(m, p)
        if allow > 0.0:
            tn = pick(apart, tn - bc(allow / dt, gap), tn)
    reg = zero
    mue = zero
    t1 = zero
    t2 = zero
    soft = both(live, lt(gap, zero))
    if any_(soft):
        aref, rp = soft_reference(m.pair_solref[p], m.pair_solimp[p], gap, vn, diag, dt, t.refsafe)
        # A tangent's share of the edges' aref: -b v_t (the position term is the normal's).
        a1, r1 = soft_reference(m.pair_solref[p], m.pair_solimp[p], zero, v1, diag, dt, t.refsafe)
        a2, r2 = soft_reference(m.pair_solref[p], m.pair_solimp[p], zero, v2, diag, dt, t.refsafe)
        edges = m.pair_edges[p]
        rnorm = rp
        if edges > 0.0:
            mue = pick(soft, mu, zero)
            if t.cone_pyramidal != 0.0:
                mu2 = fmul(mu, mu)
                rnorm = fmul(rp, fmul(mu2, bc(1.0, mu2) + mu2) * (2.0 / (edges * t.impratio)))
        reg = pick(soft, rnorm * 4.0, zero)
        tn = pick(soft, vn + aref * dt, tn)
        t1 = pick(soft, v1 + a1 * dt, zero)
        t2 = pick(soft, v2 + a2 * dt, zero)
    rn.inv_k = pick(live, recip(knn), zero)
    rn.imp_scale = zero
    rn.floor_k = zero
    s.rows[world, i0] = rn
    ts.cone[world, c, CONE_KNN] = pick(live, knn, zero)
    ts.cone[world, c, CONE_KN1] = pick(live, kn1, zero)
    ts.cone[world, c, CONE_KN2] = pick(live, kn2, zero)
    ts.cone[world, c, CONE_K11] = pick(live, k11, zero)
    ts.cone[world, c, CONE_K12] = pick(live, k12, zero)
    ts.cone[world, c, CONE_K22] = pick(live, k22, zero)
    ts.cone[world, c, CONE_R] = reg
    ts.cone[world, c, CONE_MU] = mue
    ts.cone[world, c, CONE_TN] = pick(live, tn, zero)
    ts.cone[world, c, CONE_T1] = t1
    ts.cone[world, c, CONE_T2] = t2
    for e in range(4):
        ms = mue
        if e % 2 == 1:
            ms = -mue
        kni = pick(live, kn1, zero)
        kii = pick(live, k11, zero)
        if e >= 2:
            kni = pick(live, kn2, zero)
            kii = pick(live, k22, zero)
        den = (pick(live, knn, zero) + fmul(ms, kni + kni) + fmul(fmul(ms, ms), kii)) + reg
        ts.cone[world, c, CONE_INV + e] = pick(gt(den, zero), recip(den), zero)
    # Warm start: last step's impulses onto this step's cone |f1| + |f2| <= mu n (none on a
    # speculative or frictionless contact).
    ln = pick(live, s.lam[world, i0], zero)
    l1 = s.lam[world, i0 + 1]
    l2 = s.lam[world, i0 + 2]
    cap = fmul(mue, ln)
    ft = abs_(l1) + abs_(l2)
    over = gt(ft, cap)
    scale = pick(over, fdiv(cap, max_(ft, bc(1.0e-30, gap))), bc(1.0, gap))
    s.lam[world, i0] = ln
    s.lam[world, i0 + 1] = fmul(l1, scale)
    s.lam[world, i0 + 2] = fmul(l2, scale)


@wp.func
def cone_edge(l: Any, jn: Any, ji: Any, jo: Any, knn: Any, kni: Any, kii: Any, kno: Any, kio: Any, te: Any,
              ms: Any, inv: Any, reg: Any, relaxation: float):
    """One projected update of the pyramid edge J_e = J_n + ms J_i (ms = +-mu; o the other
    tangent) of impulse l >= 0: MuJoCo's soft row (K_e + R) dl = target_e - J_e u - R l, with
    inv = 1 / (K_e + R), K_e = K_nn + 2 ms K_ni + ms^2 K_ii from the contact's 3x3 block, which
    also carries the change into the contact's velocities (jn, ji, jo). Returns (l, jn, ji, jo)."""
    z = bc(0.0, l)
    dl = fmul(fmul(inv, te - (jn + fmul(ms, ji)) - fmul(reg, l)), relaxation)
    nl = max_(l + dl, z)
    dl = nl - l
    dt_ = fmul(ms, dl)
    return nl, jn + fmul(knn, dl) + fmul(kni, dt_), ji + fmul(kni, dl) + fmul(kii, dt_), \
        jo + fmul(kno, dl) + fmul(kio, dt_)


@wp.func
def cone_sweep(s: Any, ts: Any, world: int, c: int, i0: int, nv: int, relaxation: float):
    """One Gauss-Seidel visit of contact c (rows i0 .. i0 + 2): its impulses (n, f1, f2) in
    s.lam are expanded into the four edge impulses that carry them with the least regularizer
    energy (for fixed (n, f1, f2) MuJoCo's objective depends on the split between the t1 and t2
    edge pairs only through R sum l_e^2, smallest at an even split, clamped to the cone: so the
    converged edges are this expansion of the converged (n, f1, f2) and the split needs no
    storage), CONE_PASSES passes of ``cone_edge`` over them, and the change applied to u once.
    A speculative or frictionless contact (mu 0) is four copies of its normal row."""
    rn = s.rows[world, i0]
    if any_(gt(rn.inv_k, bc(0.0, rn.inv_k))):
        z = bc(0.0, rn.inv_k)
        jn = z
        j1 = z
        j2 = z
        for d in range(nv):
            ud = ts.u[world, d]
            jn = jn + fmul(ts.jac[world, i0, d], ud)
            j1 = j1 + fmul(ts.jac[world, i0 + 1, d], ud)
            j2 = j2 + fmul(ts.jac[world, i0 + 2, d], ud)
        knn = ts.cone[world, c, CONE_KNN]
        kn1 = ts.cone[world, c, CONE_KN1]
        kn2 = ts.cone[world, c, CONE_KN2]
        k11 = ts.cone[world, c, CONE_K11]
        k12 = ts.cone[world, c, CONE_K12]
        k22 = ts.cone[world, c, CONE_K22]
        reg = ts.cone[world, c, CONE_R]
        mu = ts.cone[world, c, CONE_MU]
        tn = ts.cone[world, c, CONE_TN]
        t1 = ts.cone[world, c, CONE_T1]
        t2 = ts.cone[world, c, CONE_T2]
        n0 = s.lam[world, i0]
        f1 = s.lam[world, i0 + 1]
        f2 = s.lam[world, i0 + 2]
        inv_mu = pick(gt(mu, z), recip(mu), z)
        q1 = fmul(f1, inv_mu)
        q2 = fmul(f2, inv_mu)
        a = min_(max_(fmul(n0, 0.5), abs_(q1)), n0 - abs_(q2))
        b = n0 - a
        lp1 = max_(fmul(a + q1, 0.5), z)
        lm1 = max_(fmul(a - q1, 0.5), z)
        lp2 = max_(fmul(b + q2, 0.5), z)
        lm2 = max_(fmul(b - q2, 0.5), z)
        mt1 = fmul(mu, t1)
        mt2 = fmul(mu, t2)
        tp1 = tn + mt1
        tm1 = tn - mt1
        tp2 = tn + mt2
        tm2 = tn - mt2
        ip1 = ts.cone[world, c, CONE_INV]
        im1 = ts.cone[world, c, CONE_INV + 1]
        ip2 = ts.cone[world, c, CONE_INV + 2]
        im2 = ts.cone[world, c, CONE_INV + 3]
        for _pass in range(CONE_PASSES):
            lp1, jn, j1, j2 = cone_edge(lp1, jn, j1, j2, knn, kn1, k11, kn2, k12, tp1, mu, ip1, reg, relaxation)
            lm1, jn, j1, j2 = cone_edge(lm1, jn, j1, j2, knn, kn1, k11, kn2, k12, tm1, -mu, im1, reg, relaxation)
            lp2, jn, j2, j1 = cone_edge(lp2, jn, j2, j1, knn, kn2, k22, kn1, k12, tp2, mu, ip2, reg, relaxation)
            lm2, jn, j2, j1 = cone_edge(lm2, jn, j2, j1, knn, kn2, k22, kn1, k12, tm2, -mu, im2, reg, relaxation)
        en = (lp1 + lm1) + (lp2 + lm2)
        e1 = fmul(mu, lp1 - lm1)
        e2 = fmul(mu, lp2 - lm2)
        dn = en - n0
        d1 = e1 - f1
        d2 = e2 - f2
        s.lam[world, i0] = en
        s.lam[world, i0 + 1] = e1
        s.lam[world, i0 + 2] = e2
        for d in range(nv):
            ts.u[world, d] = ts.u[world, d] + fmul(ts.minv_jt[world, i0, d], dn) \
                + fmul(ts.minv_jt[world, i0 + 1, d], d1) + fmul(ts.minv_jt[world, i0 + 2, d], d2)


@wp.func
def apply_row(ts: Any, world: int, r: int, d_lambda: Any, nv: int):
    for d in range(nv):
        ts.u[world, d] = ts.u[world, d] + fmul(ts.minv_jt[world, r, d], d_lambda)


@wp.func
def tree_warm_start(s: Any, ts: Any, world: int, nv: int, factor: float):
    """u += M^-1 J^T (factor lambda) over the joint rows and the active contacts' rows (a lane
    group's slots no lane holds have lambda 0 and are not visited: lanes.contact_slot)."""
    row0 = contact_row0(s)
    for r in range(row0):
        warm_start_row(s, ts, world, r, nv, factor)
    like = ts.u[world, 0]
    for c in range(active_contacts(s, world)):
        i0 = row0 + 3 * contact_slot(s.contact_key, world, c, like)
        for k in range(3):
            warm_start_row(s, ts, world, i0 + k, nv, factor)


@wp.func
def warm_start_row(s: Any, ts: Any, world: int, r: int, nv: int, factor: float):
    lam = s.lam[world, r] * factor
    s.lam[world, r] = lam
    if nonzero(lam):
        apply_row(ts, world, r, lam, nv)


@wp.func
def tree_sweep(s: Any, ts: Any, world: int, nv: int, relaxation: float):
    """One projected Gauss-Seidel sweep: the joint-space rows in order, then each contact's
    pyramid (``cone_sweep``). A lane group sweeps a row when any of its worlds has it active:
    the others' rows are inert (inv_k = imp_scale = 0, lambda = lo = hi = 0; a contact's cone
    zero), so their update is exactly zero."""
    row0 = contact_row0(s)
    for r in range(row0):
        row = s.rows[world, r]
        if any_(gt(row.inv_k, bc(0.0, row.inv_k))):
            jv = bc(0.0, row.inv_k)
            for d in range(nv):
                jv = jv + fmul(ts.jac[world, r, d], ts.u[world, d])
            lam = s.lam[world, r]
            dl = row_delta(row, lam, jv, True, relaxation)
            if nonzero(dl):
                s.lam[world, r] = lam + dl
                apply_row(ts, world, r, dl, nv)
    like = ts.u[world, 0]
    for c in range(active_contacts(s, world)):
        j = contact_slot(s.contact_key, world, c, like)
        cone_sweep(s, ts, world, j, row0 + 3 * j, nv, relaxation)


@wp.func
def quat_integrate_local(q: Any, w: Any, dt: float):
    """q exp(dt w / 2) for a body-frame angular velocity w (MuJoCo's mju_quatIntegrate)."""
    return qnormalize(qmul(q, quat_exp(w, dt)))


@wp.func
def write_quat(q: Any, world: int, a: int, v: Any):
    for k in range(4):
        q[world, a + k] = v[k]


@wp.func
def integrate_joints(t: Any, ts: Any, q: Any, qd: Any, world: int, dt: float):
    """q += dt u on the joints' manifolds (MuJoCo's mj_integratePos); qd = u. Returns the sum of
    squares of the new state (the NaN / overflow check)."""
    for j in range(t.jnt_type.shape[0]):
        jt = t.jnt_type[j]
        a = t.jnt_qadr[j]
        d = t.jnt_dadr[j]
        if jt == JNT_HINGE or jt == JNT_SLIDE:
            q[world, a] = q[world, a] + ts.u[world, d] * dt
        elif jt == JNT_BALL:
            w = mk3(ts.u[world, d], ts.u[world, d + 1], ts.u[world, d + 2])
            qq = mkq(q[world, a], q[world, a + 1], q[world, a + 2], q[world, a + 3])
            write_quat(q, world, a, quat_integrate_local(qq, w, dt))
        elif jt == JNT_FREE:
            for k in range(3):
                q[world, a + k] = q[world, a + k] + ts.u[world, d + k] * dt
            w = mk3(ts.u[world, d + 3], ts.u[world, d + 4], ts.u[world, d + 5])
            qq = mkq(q[world, a + 3], q[world, a + 4], q[world, a + 5], q[world, a + 6])
            write_quat(q, world, a + 3, quat_integrate_local(qq, w, dt))
    total = bc(0.0, q[world, 0])
    for d in range(ts.u.shape[1]):
        qd[world, d] = ts.u[world, d]
        total = total + fmul(ts.u[world, d], ts.u[world, d])
    for k in range(q.shape[1]):
        total = total + fmul(q[world, k], q[world, k])
    return total
