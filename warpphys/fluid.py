"""Fluid forces on the host: MuJoCo's inertia-box model from ``<option density viscosity wind>``
(device side and equations: kernels/fluid.py). The reduced solver applies them; the maximal
solvers refuse a model that has them (``Model.maximal_unsupported``).

Per body (MuJoCo body i = warpphys body i - 1): the equivalent inertia box sides
b_i = sqrt(max(1e-15, I_j + I_k - I_i) / m * 6) from the principal inertia (mjModel.body_inertia)
and mass, its frame body_iquat; bodies with mass < 1e-15 get no force (MuJoCo's mjMINVAL rule).
Geoms with ``fluidshape="ellipsoid"`` (MuJoCo's ellipsoid model) are refused by name.
"""

from __future__ import annotations

import numpy as np
import warp as wp

MINVAL = 1e-15  # MuJoCo's mjMINVAL


def has_fluid(mjm) -> bool:
    return bool(mjm.opt.density > 0 or mjm.opt.viscosity > 0)


def check_fluid(mjm) -> list:
    """Reasons (one line each) a fluid model cannot run: geoms of MuJoCo's ellipsoid fluid model."""
    import mujoco

    if not has_fluid(mjm):
        return []
    ell = [mujoco.mj_id2name(mjm, mujoco.mjtObj.mjOBJ_GEOM, g) or f"#{g}" for g in range(mjm.ngeom)
           if mjm.geom_fluid[g, 0] > 0]
    if ell:
        return [f"fluidshape=\"ellipsoid\" (MuJoCo's ellipsoid fluid model) on geoms: {', '.join(ell)}; supported:"
                " the inertia-box model (fluidshape=\"none\")"]
    return []


def inertia_boxes(mjm) -> np.ndarray:
    """(nbody - 1, 3) equivalent inertia box sides [m] of MuJoCo's bodies 1.. (0 where massless)."""
    mass = np.asarray(mjm.body_mass[1:], np.float64)
    inertia = np.asarray(mjm.body_inertia[1:], np.float64)
    out = np.zeros_like(inertia)
    ok = mass >= MINVAL
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        out[ok, i] = np.sqrt(np.maximum(MINVAL, inertia[ok, j] + inertia[ok, k] - inertia[ok, i]) / mass[ok] * 6.0)
    return out


def attach(model, mjm) -> None:
    """Fill ``model.arrays`` fluid_box / fluid_iquat / fluid_medium from the compiled model
    (empty arrays without fluid: the kernel's fluid stage is then a no-op)."""
    a, dev = model.arrays, model.device
    if not has_fluid(mjm):
        a.fluid_box = wp.zeros(0, dtype=wp.vec3, device=dev)
        a.fluid_iquat = wp.zeros(0, dtype=wp.quat, device=dev)
        a.fluid_medium = wp.zeros(2, dtype=wp.vec3, device=dev)
        return
    box = inertia_boxes(mjm)
    box[np.asarray(model.body_static, bool)] = 0.0  # welded to the world: never moves
    iq = np.asarray(mjm.body_iquat[1:], np.float64)
    a.fluid_box = wp.array(box.astype(np.float32), dtype=wp.vec3, device=dev)
    a.fluid_iquat = wp.array(np.concatenate([iq[:, 1:], iq[:, :1]], axis=1).astype(np.float32), dtype=wp.quat,
                             device=dev)
    medium = np.array([[mjm.opt.density, mjm.opt.viscosity, 0.0], list(mjm.opt.wind)], np.float32)
    a.fluid_medium = wp.array(medium, dtype=wp.vec3, device=dev)


def maximal_reason(mjm) -> list:
    """What the maximal solvers cannot simulate here (they apply no fluid forces)."""
    if not has_fluid(mjm):
        return []
    return [f"fluid forces (option density={mjm.opt.density:g}, viscosity={mjm.opt.viscosity:g}; the reduced"
            " solver applies them)"]

