"""Constraint rows in joint space and the reduced solver's sweep and position update.

Every row r has a joint-space Jacobian J_r (NV,) and Y_r = M^-1 J_r^T, with M the step's
implicit mass matrix (dynamics.py), so one projected update of row r is the same ``row_delta``
the maximal-coordinate sweeps use, with K_r = J_r Y_r:

    jv = J_r . u,   d = row_delta(row, lambda_r, jv),   lambda_r += d,   u += Y_r d

Rows, in sweep order: joint limits (one per limited hinge / slide, on the nearer bound,
speculative inside the range like the maximal limit rows), dof friction loss (|lambda| <=
frictionloss dt), fixed tendon limits and tendon friction loss (the same rows with J = +-J_ten),
then the contacts of the narrow phase (normal, two friction rows; their
body-space Jacobians are mapped through the tree: a body's COM velocity is
sum_d (cdof_lin_d + cdof_ang_d x (com - origin)) qd_d).
"""

from typing import Any

import warp as wp

from .arrays import ModelArrays, Scratch, TreeArrays, TreeScratch, vec5
from .lanes import (L, any_, bc, bc3, both, cross3, dot3, fdiv, ge, gt, lane, len3, lt, mk3, mkq, fmul, nonzero,
                    norm3, qmul, qnormalize, recip, pick)
from .constants import (KEY_SLOTS, SHAPE_BOX, SHAPE_CAPSULE, SHAPE_CYLINDER, SHAPE_ELLIPSOID, SHAPE_PLANE,
                        SHAPE_SPHERE)
from .heightfield import SHAPE_HFIELD
from .contacts import active_contacts, contact_row0
from .dynamics import solve_mass, solve_mass3
from .kinematics import JNT_BALL, JNT_FREE, JNT_HINGE, JNT_SLIDE
from .math import nearer_bound, quat_exp, rotation_vector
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
def prepare_tendon_rows(t: TreeArrays, s: Scratch, ts: TreeScratch, world: int, nv: int, dt: float, row0: int):
    """Tendon limit rows (row0 .. row0 + NTL - 1) and tendon friction-loss rows (the NTF after
    them), with J = +-J_ten: the joint limit and dof friction rows of prepare_tree_rows on the
    tendon length (ts.ten_length / ten_velocity of the step start), with the tendon's solref /
    solimp / margin and MuJoCo's diagApprox tendon_invweight0."""
    ntl = t.tlimit_ten.shape[0]
    for i in range(ntl):
        row = row0 + i
        te = t.tlimit_ten[i]
        length = ts.ten_length[world, te]
        sign, gap = nearer_bound(length, t.tlimit_lower[i], t.tlimit_upper[i])
        r = inert_row()
        k = float(0.0)
        if gap < t.tlimit_margin[i]:
            for d in range(nv):
                ts.jac[world, row, d] = sign * ts.ten_jacobian[world, te, d]
            k = finish_row(t, ts, world, row, nv)
        if k > 1.0e-12:
            jv0 = sign * ts.ten_velocity[world, te]
            aref, reg = soft_reference(t.tlimit_solref[i], t.tlimit_solimp[i], gap - t.tlimit_margin[i], jv0,
                                       t.tlimit_invweight[i], dt, t.refsafe)
            r = soft_row(r, k, jv0, aref, reg, dt)
            r.hi = BIG
        else:
            s.lam[world, row] = 0.0
        s.rows[world, row] = r
    for i in range(t.tfriction_ten.shape[0]):
        row = row0 + ntl + i
        te = t.tfriction_ten[i]
        for d in range(nv):
            ts.jac[world, row, d] = ts.ten_jacobian[world, te, d]
        k = finish_row(t, ts, world, row, nv)
        r = inert_row()
        if k > 1.0e-12:
            # MuJoCo's friction loss is a soft row too: violation 0, so aref = -b v and R from
            # solimp's d(0) (solreffriction / solimpfriction). Measured against mj_step over 300
            # steps of tests/test_tendons.py's arm: a hard row leaves 4.7e-4 rad, this one 2.6e-6.
            jv0 = ts.ten_velocity[world, te]
            aref, reg = soft_reference(t.tfriction_solref[i], t.tfriction_solimp[i], 0.0, jv0,
                                       t.tfriction_invweight[i], dt, t.refsafe)
            bound = t.ten_frictionloss[world, te] * dt
            r = soft_row(r, k, jv0, aref, reg, dt)
            r.lo = -bound
            r.hi = bound
        s.rows[world, row] = r


@wp.func
def map_contact_rows(m: ModelArrays, t: TreeArrays, s: Scratch, ts: TreeScratch, qd: wp.array2d(dtype=float),
                     world: int, nv: int, dt: float):
    """Map the narrow phase's contact rows (two bodies' Jacobians) into joint space; a contact's
    three rows are solved together (solve_mass3).

    The normal row is MuJoCo's soft contact once the shapes' inflated surfaces (MJCF geom
    margins) touch: it solves (K + R) lambda = jv0 + dt aref - jv with the pair's solref /
    solimp (aref = -b jv0 - k d gap, R = (1 - d) / d diagApprox, diagApprox the two bodies'
    translational invweight0), so a resting contact sinks as MuJoCo's does (dm cheetah: 0.56
    mm in both). Without it the contacts were rigid and redundant supports (the ant's four feet)
    had no unique forces: the Gauss-Seidel order tipped the ant and walked it 4.5 cm in 3 s where
    MuJoCo stands still. The friction rows stay rigid (stick exactly, |lambda_t| <= mu lambda_n):
    regularized like MuJoCo's (R / impratio) they let the Gymnasium hopper creep at 0.035 rad/s
    after 3 s where MuJoCo settles to 0.0035 (MuJoCo's pyramid spreads R over its edges). While
    still apart the normal row is speculative: it binds only for an approach that would go past
    the surfaces by more than ``speculative_allowance`` in the step (no tunnelling), so a slower
    approach moves into the floor freely as in MuJoCo, whose soft contact acts from the next
    step."""
    row0 = contact_row0(s)
    for c in range(active_contacts(s, world)):
        i0 = row0 + 3 * c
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
        map_contact(m, t, s, ts, qd, world, i0, nv, dt, gap, contact_diag(m, rn.body_a, rn.body_b), p)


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


@wp.func
def map_contact(m: Any, t: Any, s: Any, ts: Any, qd: Any, world: int, i0: int, nv: int, dt: float, gap: Any,
                diag: float, p: int):
    """The three joint-space rows i0 .. i0 + 2 of a contact of pair p whose Jacobians (ts.jac)
    and M^-1 J^T (ts.minv_jt) are in place: the normal row MuJoCo's soft contact while the
    inflated surfaces overlap (gap < 0), with the pyramidal cone's normal compliance when the
    model's cone is pyramidal, else speculative (the narrow phase's target -gap / dt, less
    ``speculative_allowance`` / dt); the friction rows rigid (``map_contact_rows``). A lane group
    computes both kinds and keeps each lane's own."""
    for k in range(3):
        i = i0 + k
        r = s.rows[world, i]
        kq = bc(0.0, gap)
        jv0 = bc(0.0, gap)
        for d in range(nv):
            kq = kq + fmul(ts.jac[world, i, d], ts.minv_jt[world, i, d])
            jv0 = jv0 + fmul(ts.jac[world, i, d], qd[world, d])
        zero = bc(0.0, gap)
        pos = gt(kq, bc(1.0e-12, gap))
        r.inv_k = pick(pos, recip(kq), zero)
        r.imp_scale = zero
        r.floor_k = zero
        if k == 0:
            apart = ge(gap, zero)
            if any_(apart):
                allow = speculative_allowance(m, p)
                if allow > 0.0:
                    r.target = pick(apart, r.target - bc(allow / dt, gap), r.target)
            soft = both(pos, lt(gap, zero))
            if any_(soft):
                aref, reg = soft_reference(m.pair_solref[p], m.pair_solimp[p], gap, jv0, diag, dt, t.refsafe)
                edges = m.pair_edges[p]
                if t.cone_pyramidal != 0.0 and edges > 0.0:
                    # MuJoCo's pyramidal cone solves a contact of condim c as 2 (c - 1) edge rows
                    # J_n +- mu_i J_i, each with R_e = (1 - d) / d diagApprox (1 + mu^2) 2 mu^2
                    # (checked against efc_R for condim 3, 4, 6); a normal load spread over the
                    # edges is a normal compliance R_e / (2 (c - 1)). condim 1 is one plain row.
                    # Measured: the Gymnasium hopper's foot (mu 2: 10x MuJoCo's plain R) sank
                    # 13 mm where MuJoCo's sinks 24 mm under the same push.
                    mu2 = fmul(s.rows[world, i0 + 1].mu, s.rows[world, i0 + 1].mu)
                    reg = fmul(reg, fmul(mu2, bc(1.0, mu2) + mu2) * (2.0 / edges))
                inv_k, imp_scale, target = soft_terms(kq, jv0, aref, reg, dt)
                r.inv_k = pick(soft, inv_k, r.inv_k)
                r.imp_scale = pick(soft, imp_scale, zero)
                r.target = pick(soft, target, r.target)
                r.target_relax = pick(soft, target, r.target_relax)
        s.rows[world, i] = r


@wp.func
def tree_row_count(s: Any, world: int):
    return contact_row0(s) + 3 * active_contacts(s, world)


@wp.func
def apply_row(ts: Any, world: int, r: int, d_lambda: Any, nv: int):
    for d in range(nv):
        ts.u[world, d] = ts.u[world, d] + fmul(ts.minv_jt[world, r, d], d_lambda)


@wp.func
def tree_warm_start(s: Any, ts: Any, world: int, nv: int, factor: float):
    for r in range(tree_row_count(s, world)):
        lam = s.lam[world, r] * factor
        s.lam[world, r] = lam
        if nonzero(lam):
            apply_row(ts, world, r, lam, nv)


@wp.func
def tree_sweep(s: Any, ts: Any, world: int, nv: int, relaxation: float):
    """One projected Gauss-Seidel sweep over the rows (a contact's normal row before its
    friction rows, so their Coulomb bound follows the same sweep's normal impulse). A lane
    group sweeps a row when any of its worlds has it active: the others' rows are inert
    (inv_k = imp_scale = 0, lambda = lo = hi = 0), so their update is exactly zero."""
    for r in range(tree_row_count(s, world)):
        row = s.rows[world, r]
        if any_(gt(row.inv_k, bc(0.0, row.inv_k))):
            if row.normal_row >= 0:
                bound = fmul(row.mu, s.lam[world, row.normal_row])
                row.lo = -bound
                row.hi = bound
            jv = bc(0.0, row.inv_k)
            for d in range(nv):
                jv = jv + fmul(ts.jac[world, r, d], ts.u[world, d])
            lam = s.lam[world, r]
            dl = row_delta(row, lam, jv, True, relaxation)
            if nonzero(dl):
                s.lam[world, r] = lam + dl
                apply_row(ts, world, r, dl, nv)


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
