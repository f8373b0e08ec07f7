"""Actuator activation dynamics (MuJoCo's ``act``; host side and the equations: warpphys/activation.py).

Written with kernels/lanes.py's operations (``typing.Any`` arguments), like the rest of the
tree physics, so the same source compiles for one world per thread and for lane groups. The
reduced step calls ``actuator_input`` from dynamics.actuator_forces (the value the force
multiplies: the clamped ctrl, the step-start act, or the next act with actearly) and
``advance_activations`` once the joints are integrated (MuJoCo's mj_advance, from the same
step-start act and ctrl).
"""

from typing import Any

import warp as wp

from .lanes import bc, clamp_, fdiv
from .muscle import muscle_act_dot

DYN_INTEGRATOR = wp.constant(1)
DYN_FILTER = wp.constant(2)
DYN_FILTEREXACT = wp.constant(3)
DYN_MUSCLE = wp.constant(4)


@wp.func
def next_activation(t: Any, a: int, act: Any, ctrl: Any, dt: float):
    """MuJoCo's mj_nextActivation for actuator ``a``: the act after one step of dt [s] from
    ``act`` under the clamped control ``ctrl``, clamped to actrange (where actlimited)."""
    tau = t.act_tau[a]
    dyn = t.act_dyn[a]
    # act_dot: 0 where the host froze the activations (<flag actuation="disable">: MuJoCo
    # computes no act_dot then and mj_advance keeps act, clamped), ctrl (integrator) or the filter's.
    act_dot = bc(0.0, act)
    if dyn == DYN_INTEGRATOR:
        act_dot = ctrl
    elif dyn == DYN_MUSCLE:
        act_dot = muscle_act_dot(ctrl, act, t.act_mdyn[a])
    elif dyn >= DYN_FILTER:
        act_dot = fdiv(ctrl - act, bc(tau, act))
    # Euler (integrator, filter), or the exact step of the linear filter: act_dot tau (1 - e^(-dt/tau))
    # is (ctrl - act) (1 - e^(-dt/tau)) in MuJoCo's order of operations.
    h = dt
    if dyn == DYN_FILTEREXACT:
        h = tau * (1.0 - wp.exp(-dt / tau))
    nxt = act + act_dot * h
    return clamp_(nxt, bc(t.act_lo[a], act), bc(t.act_hi[a], act))


@wp.func
def actuator_input(t: Any, act: Any, world: int, a: int, ctrl: Any, dt: float):
    """What actuator ``a``'s gain multiplies: ``ctrl`` (already clamped) for dyntype none, else
    its activation, the step-start one or (actearly) the next one."""
    adr = t.act_adr[a]
    out = ctrl
    if adr >= 0:
        out = act[world, adr]
        if t.act_early[a] != 0:
            out = next_activation(t, a, act[world, adr], ctrl, dt)
    return out


@wp.func
def advance_activations(t: Any, c: Any, act: Any, world: int, dt: float):
    """act <- next_activation(act, clamped ctrl) for every actuator with dynamics (MuJoCo's
    mj_advance; call after the forces of the step have read the step-start act)."""
    for a in range(t.act_adr.shape[0]):
        adr = t.act_adr[a]
        if adr >= 0:
            x = act[world, adr]
            ctrl = clamp_(c.ctrl[world, a], bc(t.act_ctrl_lo[a], x), bc(t.act_ctrl_hi[a], x))
            act[world, adr] = next_activation(t, a, x, ctrl, dt)
