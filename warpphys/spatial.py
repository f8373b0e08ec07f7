"""Spatial tendons (MJCF ``<spatial>``) for the reduced solver: the host side of kernels/tendon.py.

A spatial tendon's wraps (MuJoCo's wrap_type / wrap_objid / wrap_prm of the compiled model)
are read into segments the way MuJoCo's mj_tendon walks them: a pulley starts a new branch
whose lengths and Jacobians are divided by the pulley's divisor; otherwise a site followed by
a site is a straight segment, and a site, a sphere or cylinder geom (with its optional side
site) and a site is a segment that may wrap over the geom. Sites and geoms are stored in their
bodies' frames; the device computes world points from the step's body frames.
"""

from __future__ import annotations

import numpy as np
import warp as wp


def _wrap_codes():
    import mujoco

    W = mujoco.mjtWrap
    return int(W.mjWRAP_JOINT), int(W.mjWRAP_PULLEY), int(W.mjWRAP_SITE), int(W.mjWRAP_SPHERE), \
        int(W.mjWRAP_CYLINDER)


def is_spatial(m, i: int) -> bool:
    """Whether tendon i of the compiled model is spatial (any wrap other than a joint)."""
    joint = _wrap_codes()[0]
    a, n = int(m.tendon_adr[i]), int(m.tendon_num[i])
    return bool(np.any(m.wrap_type[a:a + n] != joint))


def spatial_problems(m, name) -> list[str]:
    """What the reduced solver refuses in the model's spatial tendons, one string per tendon
    (``name(i)`` gives tendon i's name): wrap objects other than sites, pulleys, spheres and
    cylinders, and armature (a spatial tendon's armature also brings a velocity-product bias
    force, J^T a Jdot qd, which is not simulated)."""
    import mujoco

    _, pulley, site, sphere, cyl = _wrap_codes()
    out = []
    for i in range(int(m.ntendon)):
        if not is_spatial(m, i):
            continue
        a, n = int(m.tendon_adr[i]), int(m.tendon_num[i])
        bad = sorted({mujoco.mjtWrap(int(w)).name.removeprefix("mjWRAP_").lower()
                      for w in m.wrap_type[a:a + n] if int(w) not in (pulley, site, sphere, cyl)})
        if bad:
            out.append(f"spatial tendon {name(i)!r}: wrap {', '.join(bad)} (supported: sites, pulleys,"
                       " sphere and cylinder geoms)")
        if m.tendon_armature[i] != 0:
            out.append(f"spatial tendon {name(i)!r}: armature {float(m.tendon_armature[i])} (supported on"
                       " fixed tendons; a spatial tendon's armature bias J^T a Jdot qd is not simulated)")
    return out


def _chain_dofs(m, body: int) -> list[int]:
    """The dofs moving MuJoCo body ``body`` (0: the world, none)."""
    out = []
    b = body
    while b > 0:
        n = int(m.body_dofnum[b])
        out.extend(range(int(m.body_dofadr[b]), int(m.body_dofadr[b]) + n))
        b = int(m.body_parentid[b])
    return out


def _xyzw(q) -> tuple:
    return (float(q[1]), float(q[2]), float(q[3]), float(q[0]))


def build_spatial(m, t, shared) -> tuple[np.ndarray, np.ndarray]:
    """Fill the spatial tendon arrays of TreeArrays ``t`` (``shared(array, dtype)`` makes a device
    array). Returns (spatial (NT,) bool, dof pattern (NT, NV) bool: the dofs that move a spatial
    tendon's sites and wrap geoms, its ten_dof list)."""
    _, pulley, _, sphere, cyl = _wrap_codes()
    NT, NV = int(m.ntendon), int(m.nv)
    spatial = np.array([is_spatial(m, i) for i in range(NT)], bool)
    pattern = np.zeros((NT, NV), bool)
    ten, start, count = [], [], []
    seg = {k: [] for k in ("body0", "pos0", "body1", "pos1", "div", "gtype", "gbody", "gpos", "gquat", "grad",
                           "sbody", "spos")}

    def site_of(s):
        b = int(m.site_bodyid[s])
        pattern[i, _chain_dofs(m, b)] = True
        return b - 1, m.site_pos[s].astype(np.float32)

    for i in np.flatnonzero(spatial):
        i = int(i)
        a, n = int(m.tendon_adr[i]), int(m.tendon_num[i])
        types, ids = m.wrap_type[a:a + n].astype(int), m.wrap_objid[a:a + n].astype(int)
        prm = m.wrap_prm[a:a + n]
        ten.append(i)
        start.append(len(seg["div"]))
        divisor, j = 1.0, 0
        while j < n - 1:
            if types[j] == pulley or types[j + 1] == pulley:
                if types[j] == pulley:
                    divisor = float(prm[j])
                j += 1
                continue
            b0, p0 = site_of(ids[j])
            if types[j + 1] in (sphere, cyl):
                g = ids[j + 1]
                side = round(float(prm[j + 1]))
                s1 = ids[j + 2]
                gb = int(m.geom_bodyid[g])
                pattern[i, _chain_dofs(m, gb)] = True
                seg["gtype"].append(int(types[j + 1]))
                seg["gbody"].append(gb - 1)
                seg["gpos"].append(m.geom_pos[g].astype(np.float32))
                seg["gquat"].append(_xyzw(m.geom_quat[g]))
                seg["grad"].append(float(m.geom_size[g, 0]))
                if side >= 0:
                    sb, sp = site_of(side)
                else:
                    sb, sp = -2, np.zeros(3, np.float32)
                seg["sbody"].append(sb)
                seg["spos"].append(sp)
                j += 2
            else:
                s1 = ids[j + 1]
                for k, v in (("gtype", 0), ("gbody", -1), ("gpos", np.zeros(3, np.float32)),
                             ("gquat", (0.0, 0.0, 0.0, 1.0)), ("grad", 0.0), ("sbody", -2),
                             ("spos", np.zeros(3, np.float32))):
                    seg[k].append(v)
                j += 1
            b1, p1 = site_of(s1)
            seg["body0"].append(b0)
            seg["pos0"].append(p0)
            seg["body1"].append(b1)
            seg["pos1"].append(p1)
            seg["div"].append(divisor)
        count.append(len(seg["div"]) - start[-1])

    def vec3s(v):
        return np.array(v, np.float32).reshape(-1, 3)

    t.spt_ten = shared(np.array(ten, np.int32), int)
    t.spt_seg_start = shared(np.array(start, np.int32), int)
    t.spt_seg_count = shared(np.array(count, np.int32), int)
    t.seg_body0 = shared(np.array(seg["body0"], np.int32), int)
    t.seg_pos0 = shared(vec3s(seg["pos0"]), wp.vec3)
    t.seg_body1 = shared(np.array(seg["body1"], np.int32), int)
    t.seg_pos1 = shared(vec3s(seg["pos1"]), wp.vec3)
    t.seg_divisor = shared(np.array(seg["div"], np.float32), float)
    t.seg_geom_type = shared(np.array(seg["gtype"], np.int32), int)
    t.seg_geom_body = shared(np.array(seg["gbody"], np.int32), int)
    t.seg_geom_pos = shared(vec3s(seg["gpos"]), wp.vec3)
    t.seg_geom_quat = shared(np.array(seg["gquat"], np.float32).reshape(-1, 4), wp.quat)
    t.seg_geom_radius = shared(np.array(seg["grad"], np.float32), float)
    t.seg_side_body = shared(np.array(seg["sbody"], np.int32), int)
    t.seg_side_pos = shared(vec3s(seg["spos"]), wp.vec3)
    return spatial, pattern
