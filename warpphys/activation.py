"""Actuator activation dynamics of the reduced solver (MuJoCo's ``act``), host side.

An actuator with dynamics keeps one activation state a (MuJoCo ``d.act[actuator_actadr]``) per
world in ``State.act`` (W, na). Each step, with u the control clamped to ctrlrange:

    integrator    a_dot = u                 a' = a + dt a_dot
    filter        a_dot = (u - a) / tau     a' = a + dt a_dot                   (Euler)
    filterexact   a_dot = (u - a) / tau     a' = a + a_dot tau (1 - exp(-dt / tau))

(tau = dynprm[0], at least MuJoCo's mjMINVAL), then a' is clamped to actrange where actlimited.
The actuator's force is gain * a + bias, from the step-start a, or from a' where actearly
(MuJoCo's mj_fwdActuation / mj_nextActivation / mj_advance). Muscle, PID, DC-motor and user
dynamics are refused by name. The device side is kernels/activation.py.
"""

from __future__ import annotations

import numpy as np
import warp as wp

# MuJoCo's mjtDyn values, the device codes of kernels/activation.py.
DYN_NONE, DYN_INTEGRATOR, DYN_FILTER, DYN_FILTEREXACT, DYN_MUSCLE = 0, 1, 2, 3, 4
SUPPORTED = {DYN_NONE: "none", DYN_INTEGRATOR: "integrator", DYN_FILTER: "filter", DYN_FILTEREXACT: "filterexact",
             DYN_MUSCLE: "muscle"}
# MuJoCo's mjtGain / mjtBias values the reduced solver runs (kernels/dynamics.py actuator_forces).
GAIN_FIXED, GAIN_AFFINE, GAIN_MUSCLE = 0, 1, 2
BIAS_NONE, BIAS_AFFINE, BIAS_MUSCLE = 0, 1, 2
GAINS = {GAIN_FIXED: "fixed", GAIN_AFFINE: "affine", GAIN_MUSCLE: "muscle"}
BIASES = {BIAS_NONE: "none", BIAS_AFFINE: "affine", BIAS_MUSCLE: "muscle"}


def force_model_problems(m, a: int) -> list[str]:
    """Why actuator ``a``'s gain or bias type cannot run (empty: it can), as phrases."""
    import mujoco

    out = []
    gain, bias = int(m.actuator_gaintype[a]), int(m.actuator_biastype[a])
    if gain not in GAINS:
        out.append(f"gaintype {mujoco.mjtGain(gain).name} (supported: fixed, affine, muscle)")
    if bias not in BIASES:
        out.append(f"biastype {mujoco.mjtBias(bias).name} (supported: none, affine, muscle)")
    return out


def activation_problems(m, a: int, name: str) -> list[str]:
    """Why actuator ``a`` of the compiled model ``m`` cannot run (empty: it can)."""
    import mujoco

    dyn = int(m.actuator_dyntype[a])
    if dyn not in SUPPORTED:
        return [(f"actuator {name!r}: dyntype {mujoco.mjtDyn(dyn).name} (supported: none, integrator, filter,"
                 " filterexact, muscle; PID, DC-motor and user dynamics are not simulated)")]
    if dyn != DYN_NONE and int(m.actuator_actnum[a]) != 1:
        return [(f"actuator {name!r}: {int(m.actuator_actnum[a])} activation states (supported: one per actuator"
                 " with dynamics; actuator plugins are not run)")]
    return []


def build_activations(m, t, shared, actuation: bool = True) -> None:
    """The activation arrays of TreeArrays ``t`` (kernels/arrays.py), from the compiled model:
    act_adr (NU,) slot in State.act (-1: no dynamics), act_dyn (NU,) DYN_* code, act_tau (NU,)
    filter time constant [s], act_early (NU,) 1 where actearly, act_lo / act_hi (NU,) actrange
    (+-3e38 where not actlimited). ``shared(array, dtype)`` makes a device array. Without
    ``actuation`` (<flag actuation="disable">) the activations keep their values: MuJoCo
    computes no act_dot then (act_dyn 0 with a slot: act_dot = 0, act only clamped)."""
    NU = int(m.nu)
    dyn = np.asarray(m.actuator_dyntype, np.int32).reshape(NU)
    has = dyn != DYN_NONE
    adr = np.where(has, np.asarray(m.actuator_actadr).reshape(NU) + np.asarray(m.actuator_actnum).reshape(NU) - 1,
                   -1).astype(np.int32)
    big = np.float32(3.0e38)
    limited = np.asarray(m.actuator_actlimited, bool).reshape(NU) & has
    rng = np.asarray(m.actuator_actrange, np.float64).reshape(NU, 2)
    # MuJoCo floors tau at mjMINVAL (1e-15): a zero dynprm[0] filter follows its control in one step.
    tau = np.maximum(np.asarray(m.actuator_dynprm, np.float64).reshape(NU, -1)[:, 0] if NU else np.zeros(0), 1e-15)
    t.act_adr = shared(adr, int)
    t.act_dyn = shared(np.where(has & actuation, dyn, DYN_NONE).astype(np.int32), int)
    t.act_tau = shared(tau.astype(np.float32), float)
    t.act_early = shared((np.asarray(m.actuator_actearly, bool).reshape(NU) & has).astype(np.int32), int)
    t.act_lo = shared(np.where(limited, rng[:, 0], -big).astype(np.float32), float)
    t.act_hi = shared(np.where(limited, rng[:, 1], big).astype(np.float32), float)
    # Muscle dynamics: (tau_act, tau_deact, tausmooth) [s] (dynprm[0:3]); zeros elsewhere.
    mdyn = np.asarray(m.actuator_dynprm, np.float64).reshape(NU, -1)[:, :3] if NU else np.zeros((0, 3))
    t.act_mdyn = shared(np.where((dyn == DYN_MUSCLE)[:, None], mdyn, 0.0).astype(np.float32).reshape(-1, 3), wp.vec3)


def force_model_phrase(m, a: int, inp: str) -> str:
    """The report's words for actuator ``a``'s force: gain x ``inp`` + bias."""
    gain, bias = int(m.actuator_gaintype[a]), int(m.actuator_biastype[a])
    g, b = m.actuator_gainprm[a], m.actuator_biasprm[a]
    fmt = lambda v: "[" + " ".join(f"{x:g}" for x in v) + "]"  # noqa: E731
    gain_s = {GAIN_FIXED: f"gain {g[0]:g}", GAIN_AFFINE: f"gain {fmt(g[:3])} . (1, l, ldot)",
              GAIN_MUSCLE: f"muscle gain (range {fmt(g[:2])}, force {g[2]:g}, scale {g[3]:g}, lmin {g[4]:g},"
                           f" lmax {g[5]:g}, vmax {g[6]:g}, fvmax {g[8]:g}; lengthrange"
                           f" {fmt(m.actuator_lengthrange[a])})"}.get(gain, "?")
    bias_s = {BIAS_NONE: "", BIAS_AFFINE: f" + bias {fmt(b[:3])} . (1, l, ldot)",
              BIAS_MUSCLE: f" + passive muscle force (fpmax {b[7]:g})"}.get(bias, " + ?")
    return f"{gain_s} {inp}{bias_s}"


def build_force_models(m, t, shared, actuation: bool = True) -> None:
    """The gain and bias models of TreeArrays ``t`` beyond the per-world fixed gain and affine
    bias (act_gain, act_bias): act_gaintype / act_biastype (NU,) GAIN_* / BIAS_* codes,
    act_gain_lv (NU,) vec2 an affine gain's length and velocity terms (gainprm[1:3]),
    act_mgain / act_mbias (NU,) the 9 muscle parameters of gainprm / biasprm, act_lrange (NU,)
    vec2 MuJoCo's compiled actuator_lengthrange and act_acc0 (NU,) its actuator_acc0. Without
    ``actuation`` (<flag actuation="disable">) every actuator is a fixed zero gain without bias,
    as act_gain / act_bias are then zero: no actuator force."""
    import mujoco

    from .kernels.arrays import vec9

    NU = int(m.nu)
    gain = np.asarray(m.actuator_gaintype, np.int32).reshape(NU) * int(actuation)
    bias = np.asarray(m.actuator_biastype, np.int32).reshape(NU) * int(actuation)
    nprm = int(mujoco.mjNGAIN)
    gprm = np.asarray(m.actuator_gainprm, np.float64).reshape(NU, nprm)
    bprm = np.asarray(m.actuator_biasprm, np.float64).reshape(NU, nprm)
    t.act_gaintype = shared(gain, int)
    t.act_biastype = shared(bias, int)
    t.act_gain_lv = shared(np.where((gain == GAIN_AFFINE)[:, None], gprm[:, 1:3], 0.0).astype(np.float32).reshape(-1, 2),
                           wp.vec2)
    t.act_mgain = shared(np.where((gain == GAIN_MUSCLE)[:, None], gprm[:, :9], 0.0).astype(np.float32).reshape(-1, 9),
                         vec9)
    t.act_mbias = shared(np.where((bias == BIAS_MUSCLE)[:, None], bprm[:, :9], 0.0).astype(np.float32).reshape(-1, 9),
                         vec9)
    t.act_lrange = shared(np.asarray(m.actuator_lengthrange, np.float32).reshape(-1, 2), wp.vec2)
    t.act_acc0 = shared(np.asarray(m.actuator_acc0, np.float32).reshape(NU), float)


def describe(m, a: int) -> str:
    """One report phrase for actuator ``a``'s dynamics ('' for dyntype none)."""
    dyn = int(m.actuator_dyntype[a])
    if dyn == DYN_NONE:
        return ""
    tau = float(m.actuator_dynprm[a, 0])
    prm = m.actuator_dynprm[a]
    what = {DYN_INTEGRATOR: "integrator (act_dot = ctrl, Euler)",
            DYN_FILTER: f"filter (act_dot = (ctrl - act) / {tau:g}, Euler)",
            DYN_FILTEREXACT: f"exact filter (act += (ctrl - act) (1 - exp(-dt / {tau:g})))",
            DYN_MUSCLE: f"muscle activation (tau_act {prm[0]:g} s, tau_deact {prm[1]:g} s, tausmooth {prm[2]:g},"
                        " Euler)"}[dyn]
    if m.actuator_actlimited[a]:
        what += f", act clamped to [{m.actuator_actrange[a, 0]:g}, {m.actuator_actrange[a, 1]:g}]"
    what += ", force from the next act (actearly)" if m.actuator_actearly[a] else ", force from the step-start act"
    return "dynamics " + what


def has_activations(tree) -> bool:
    """True when the tree's model has activation states (the kernels compile them in)."""
    return tree is not None and int(getattr(tree, "na", 0)) > 0
