"""MuJoCo's muscle model (MJCF ``<muscle>``, or ``<general>`` with muscle dyntype / gaintype /
biastype): the activation dynamics, the active force-length-velocity gain and the passive
force, for the reduced solver. Written from MuJoCo's documented model and checked point by
point against its compiled functions (the passive curve of MuJoCo 4.1 is the quadratic below,
not the cubic of the documentation's older FLV.m: measured with mju_muscleBias).

Shapes: one actuator's scalars; ``prm`` is the actuator's 9 parameters (gainprm or biasprm):
range (2), force, scale, lmin, lmax, vmax, fpmax, fvmax. Lengths in the actuator's units
(gear x joint coordinate or tendon length), ``lrange`` MuJoCo's compiled actuator_lengthrange,
``acc0`` its actuator_acc0 (the force a unit control produces per unit acceleration: a negative
``force`` means scale / acc0).

Normalized: L0 = (lrange[1] - lrange[0]) / (range[1] - range[0]) is the optimal length,
L = range[0] + (len - lrange[0]) / L0 the length in optimal lengths and V = vel / (L0 vmax).

    FL(L)   active force-length: two smooth quadratic bumps meeting at 1 on [lmin, lmax]
    FV(V)   force-velocity: 0 below -1, (V + 1)^2 to 0, then rising to fvmax at fvmax - 1
    FP(L)   passive: 0 up to 1, the quadratic fpmax / 2 ((L - 1) / (b - 1))^2 to b = (1 + lmax) / 2
            (fpmax / 2 there), then its tangent line fpmax / 2 (1 + 2 (L - b) / (b - 1))
    gain = -F0 FL(L) FV(V),  bias = -F0 FP(L)

The activation follows act_dot = (clamp(ctrl, 0, 1) - act) / tau with tau = tau_act (0.5 + 1.5 a)
when activating and tau_deact / (0.5 + 1.5 a) when deactivating (a = clamp(act, 0, 1)), blended
by a quintic smoothstep over ``tausmooth`` when it is positive.

Each function has a lane overload that evaluates the scalar one per lane (the piecewise
curves branch on per-world values): one copy of the math. tests/test_muscle.py checks them
against mujoco.mju_muscleGain / mju_muscleBias / mju_muscleDynamics on random arguments.
"""

import warp as wp

from .arrays import vec9
from .lanes import L, lane

MINVAL = wp.constant(1.0e-15)  # MuJoCo's mjMINVAL guard on divisors



@wp.func
def _norm_length(length: float, lrange: wp.vec2, prm: vec9):
    """(L0, L): the optimal length and the length in optimal lengths."""
    l0 = (lrange[1] - lrange[0]) / wp.max(MINVAL, prm[1] - prm[0])
    return l0, prm[0] + (length - lrange[0]) / wp.max(MINVAL, l0)


@wp.func
def _peak_force(acc0: float, prm: vec9):
    f0 = prm[2]
    if f0 < 0.0:
        f0 = prm[3] / wp.max(MINVAL, acc0)
    return f0


@wp.func
def muscle_length_curve(x: float, lmin: float, lmax: float):
    """FL: 0 outside [lmin, lmax]; quadratic rises to 1 at x = 1 from both ends, joined at the
    midpoints a = (lmin + 1) / 2 and b = (1 + lmax) / 2."""
    out = float(0.0)
    if x >= lmin and x <= lmax:
        a = 0.5 * (lmin + 1.0)
        b = 0.5 * (1.0 + lmax)
        if x <= a:
            y = (x - lmin) / wp.max(MINVAL, a - lmin)
            out = 0.5 * y * y
        elif x <= 1.0:
            y = (1.0 - x) / wp.max(MINVAL, 1.0 - a)
            out = 1.0 - 0.5 * y * y
        elif x <= b:
            y = (x - 1.0) / wp.max(MINVAL, b - 1.0)
            out = 1.0 - 0.5 * y * y
        else:
            y = (lmax - x) / wp.max(MINVAL, lmax - b)
            out = 0.5 * y * y
    return out


@wp.func
def muscle_gain(length: float, vel: float, lrange: wp.vec2, acc0: float, prm: vec9):
    """MuJoCo's muscle gain -F0 FL(L) FV(V) [N per unit activation]."""
    l0, x = _norm_length(length, lrange, prm)
    v = vel / wp.max(MINVAL, l0 * prm[6])
    fl = muscle_length_curve(x, prm[4], prm[5])
    fvmax = prm[8]
    c = fvmax - 1.0
    fv = fvmax
    if v <= -1.0:
        fv = 0.0
    elif v <= 0.0:
        fv = (v + 1.0) * (v + 1.0)
    elif v <= c:
        fv = fvmax - (c - v) * (c - v) / wp.max(MINVAL, c)
    return -_peak_force(acc0, prm) * fl * fv


@wp.func
def muscle_gain_vel(length: float, vel: float, lrange: wp.vec2, acc0: float, prm: vec9):
    """d muscle_gain / d vel [N s / m per unit activation]: -F0 FL(L) FV'(V) / (L0 vmax), the term
    MuJoCo's implicitfast puts in its velocity derivative (qDeriv, checked against it)."""
    l0, x = _norm_length(length, lrange, prm)
    scale = wp.max(MINVAL, l0 * prm[6])
    v = vel / scale
    c = prm[8] - 1.0
    dfv = float(0.0)
    if v > -1.0 and v <= 0.0:
        dfv = 2.0 * (v + 1.0)
    elif v > 0.0 and v <= c:
        dfv = 2.0 * (c - v) / wp.max(MINVAL, c)
    return -_peak_force(acc0, prm) * muscle_length_curve(x, prm[4], prm[5]) * dfv / scale


@wp.func
def muscle_bias(length: float, lrange: wp.vec2, acc0: float, prm: vec9):
    """MuJoCo's passive muscle force -F0 FP(L) [N]."""
    l0, x = _norm_length(length, lrange, prm)
    b = 0.5 * (1.0 + prm[5])
    fp = float(0.0)
    if x > 1.0:
        if x <= b:
            y = (x - 1.0) / wp.max(MINVAL, b - 1.0)
            fp = 0.5 * prm[7] * y * y
        else:
            y = (x - b) / wp.max(MINVAL, b - 1.0)
            fp = 0.5 * prm[7] * (1.0 + 2.0 * y)
    return -_peak_force(acc0, prm) * fp


@wp.func
def muscle_act_dot(ctrl: float, act: float, prm: wp.vec3):
    """MuJoCo's muscle activation rate [1/s]; prm = (tau_act, tau_deact, tausmooth) [s]."""
    u = wp.clamp(ctrl, 0.0, 1.0)
    a = wp.clamp(act, 0.0, 1.0)
    tau_act = prm[0] * (0.5 + 1.5 * a)
    tau_deact = prm[1] / (0.5 + 1.5 * a)
    du = u - act
    tau = tau_deact
    if prm[2] < MINVAL:
        if du > 0.0:
            tau = tau_act
    else:
        # quintic smoothstep of du / tausmooth + 1/2 on [0, 1]
        s = du / prm[2] + 0.5
        w = float(0.0)
        if s >= 1.0:
            w = 1.0
        elif s > 0.0:
            w = s * s * s * (s * (6.0 * s - 15.0) + 10.0)
        tau = tau_deact + (tau_act - tau_deact) * w
    return du / wp.max(MINVAL, tau)


@wp.func
def muscle_gain(length: lane, vel: lane, lrange: wp.vec2, acc0: float, prm: vec9):
    r = lane()
    for i in range(L):
        r[i] = muscle_gain(length[i], vel[i], lrange, acc0, prm)
    return r


@wp.func
def muscle_gain_vel(length: lane, vel: lane, lrange: wp.vec2, acc0: float, prm: vec9):
    r = lane()
    for i in range(L):
        r[i] = muscle_gain_vel(length[i], vel[i], lrange, acc0, prm)
    return r


@wp.func
def muscle_bias(length: lane, lrange: wp.vec2, acc0: float, prm: vec9):
    r = lane()
    for i in range(L):
        r[i] = muscle_bias(length[i], lrange, acc0, prm)
    return r


@wp.func
def muscle_act_dot(ctrl: lane, act: lane, prm: wp.vec3):
    r = lane()
    for i in range(L):
        r[i] = muscle_act_dot(ctrl[i], act[i], prm)
    return r
