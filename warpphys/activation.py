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

# MuJoCo's mjtDyn values, the device codes of kernels/activation.py.
DYN_NONE, DYN_INTEGRATOR, DYN_FILTER, DYN_FILTEREXACT = 0, 1, 2, 3
SUPPORTED = {DYN_NONE: "none", DYN_INTEGRATOR: "integrator", DYN_FILTER: "filter", DYN_FILTEREXACT: "filterexact"}


def activation_problems(m, a: int, name: str) -> list[str]:
    """Why actuator ``a`` of the compiled model ``m`` cannot run (empty: it can)."""
    import mujoco

    dyn = int(m.actuator_dyntype[a])
    if dyn not in SUPPORTED:
        return [(f"actuator {name!r}: dyntype {mujoco.mjtDyn(dyn).name} (supported: none, integrator, filter,"
                 " filterexact; muscle, PID, DC-motor and user dynamics are not simulated)")]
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


def describe(m, a: int) -> str:
    """One report phrase for actuator ``a``'s dynamics ('' for dyntype none)."""
    dyn = int(m.actuator_dyntype[a])
    if dyn == DYN_NONE:
        return ""
    tau = float(m.actuator_dynprm[a, 0])
    what = {DYN_INTEGRATOR: "integrator (act_dot = ctrl, Euler)",
            DYN_FILTER: f"filter (act_dot = (ctrl - act) / {tau:g}, Euler)",
            DYN_FILTEREXACT: f"exact filter (act += (ctrl - act) (1 - exp(-dt / {tau:g})))"}[dyn]
    if m.actuator_actlimited[a]:
        what += f", act clamped to [{m.actuator_actrange[a, 0]:g}, {m.actuator_actrange[a, 1]:g}]"
    what += ", force from the next act (actearly)" if m.actuator_actearly[a] else ", force from the step-start act"
    return "dynamics " + what


def has_activations(tree) -> bool:
    """True when the tree's model has activation states (the kernels compile them in)."""
    return tree is not None and int(getattr(tree, "na", 0)) > 0
