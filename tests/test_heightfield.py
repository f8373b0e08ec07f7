"""Heightfields (MJCF hfield geoms; kernels/heightfield.py): contacts against MuJoCo's
mj_collision, rest heights on a flat grid (closed form), settling on a bumpy grid against
MuJoCo, run-time height data (the file leaves it zero, as dm_control's quadruped does), bad
input. One scene (four free bodies: sphere, capsule, box, ellipsoid over one 25 x 31 grid), so
every test shares one compiled kernel; gravity and heights change per test.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import warpphys as wpp
from warpphys.errors import SceneError
from warpphys.report import Status
from warpphys.tree import joint_q_to_qpos, qpos_to_joint_q

NR, NC = 25, 31
SX, SY, SZ = 1.5, 1.2, 0.6
# Free joints with damping 1.5 (all six dofs, implicit in both engines) so bodies settle.
XML = f"""<mujoco><option timestep="0.002"/>
<asset><hfield name="h" nrow="{NR}" ncol="{NC}" size="{SX} {SY} {SZ} 0.1"/></asset>
<worldbody><geom name="terrain" type="hfield" hfield="h" pos="0.1 -0.05 0" friction="0.8"/>
<body name="ball" pos="0.6 0.2 0.6"><joint type="free" damping="1.5"/><geom type="sphere" size="0.1"/></body>
<body name="box" pos="-0.5 -0.3 0.6"><joint type="free" damping="1.5"/><geom type="box" size="0.1 0.15 0.05"/></body>
<body name="cap" pos="0.2 -0.6 0.6" euler="0 90 30"><joint type="free" damping="1.5"/>
  <geom type="capsule" size="0.05 0.15"/></body>
<body name="ell" pos="-0.4 0.6 0.6" euler="20 0 0"><joint type="free" damping="1.5"/>
  <geom type="ellipsoid" size="0.12 0.08 0.06"/></body>
</worldbody></mujoco>"""
GEOM = {"ball": 1, "box": 2, "cap": 3, "ell": 4}  # MuJoCo geom ids (0: the terrain)


def bumpy() -> np.ndarray:
    """(NR, NC) heights in [0, 1]: an off-center bowl with ripples (row r at y, column c at x,
    so a transposed or mirrored grid lands elsewhere)."""
    y = np.linspace(-SY, SY, NR)[:, None]
    x = np.linspace(-SX, SX, NC)[None, :]
    h = ((x - 0.2) / 1.5) ** 2 + ((y + 0.1) / 1.2) ** 2 + 0.05 * np.sin(5 * x) * np.cos(4 * y)
    return (h - h.min()) / (h.max() - h.min())


@pytest.fixture(scope="module")
def scene():
    model, mjm = wpp.load_mjcf(XML)
    solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED))
    return model, mjm, solver


def mj_with(heights):
    """The scene compiled by MuJoCo with ``heights`` in its hfield_data."""
    m = mujoco.MjModel.from_xml_string(XML)
    m.hfield_data[:] = heights.ravel()
    return m


def run_both(scene, heights, qpos0, seconds, gravity=(0.0, 0.0, -9.81)):
    """Step both engines from qpos0 for ``seconds``; (ours joint_q (nq,) in MuJoCo's qpos
    layout, MuJoCo's MjData)."""
    model, _, solver = scene
    model.set_heightfield("terrain", heights)
    model.set_gravity(gravity)
    m = mj_with(heights)
    m.opt.gravity[:] = gravity
    d = mujoco.MjData(m)
    d.qpos[:] = qpos0
    n = int(round(seconds / m.opt.timestep))
    for _ in range(n):
        mujoco.mj_step(m, d)
    st, c = start_state(scene, qpos0)
    solver.step(st, st, c, m.opt.timestep, steps=n)
    solver.check()
    return joint_q_to_qpos(m, st.joint_q.numpy()[0].astype(np.float64)), d, solver


def start_state(scene, qpos):
    """A state of every world at MuJoCo's ``qpos`` (body frames by forward kinematics)."""
    model, mjm, solver = scene
    st, c = model.state(), model.control()
    q = st.joint_q.numpy()
    q[:] = qpos_to_joint_q(mjm, qpos)
    st.joint_q.assign(q)
    solver.forward(st)
    return st, c


def body_pos(qpos, name):
    i = list(GEOM).index(name)
    return np.asarray(qpos[7 * i:7 * i + 3])


def test_contacts_match_mj_collision(scene):
    """Each body placed (random orientation, random spot over the bumpy grid) where MuJoCo's
    deepest contact with the terrain is 5 mm deep: our deepest contact of that body has the same
    depth (the box: see below) within 0.6 mm (MuJoCo's convex-prism collision is MPR, converged to ~1e-4 m; the
    measured gap is 0.04-0.54 mm; the ellipsoid on a ridge within 1 mm, see below) and the same normal within 0.03 (the deepest of neighbouring
    triangles may differ; measured <= 0.021)."""
    model, _, solver = scene
    H = bumpy()
    m = mj_with(H)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(1)
    qpos = m.qpos0.copy()
    for i, name in enumerate(GEOM):
        spot = np.array([(0.6, 0.2), (-0.5, -0.3), (0.2, -0.6), (-0.4, 0.6)][i])
        qpos[7 * i:7 * i + 2] = spot + rng.uniform(-0.2, 0.2, 2)
        quat = rng.normal(size=4)
        qpos[7 * i + 3:7 * i + 7] = quat / np.linalg.norm(quat)

    def deepest(z, i):
        qpos[7 * i + 2] = z
        d.qpos[:] = qpos
        mujoco.mj_forward(m, d)
        dist = [d.contact[k].dist for k in range(d.ncon) if GEOM[list(GEOM)[i]] in (d.contact[k].geom1, d.contact[k].geom2)]
        return min(dist, default=1.0)

    for i in range(4):
        z = 1.5
        while deepest(z, i) > -0.005:
            z -= 0.02
        lo, hi = z, z + 0.02
        for _ in range(25):  # bisect to a 5 mm deep deepest contact
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if deepest(mid, i) < -0.005 else (lo, mid)
        qpos[7 * i + 2] = lo
    d.qpos[:] = qpos
    mujoco.mj_forward(m, d)
    model.set_gravity((0.0, 0.0, 0.0))
    model.set_heightfield("terrain", H)
    st, c = start_state(scene, qpos)
    solver.step(st, st, c, 1.0e-6)  # contacts are found at the step start
    con = solver.contacts(0)
    for i, name in enumerate(GEOM):
        g = GEOM[name]
        mine = np.nonzero((con["pair"] == i + 1).any(axis=1))[0]  # shape i + 1: the body's geom
        assert len(mine), name
        k = mine[np.argmax(con["depth"][mine])]
        theirs = [j for j in range(d.ncon) if g in (d.contact[j].geom1, d.contact[j].geom2)]
        j = min(theirs, key=lambda j: d.contact[j].dist)
        if name == "box":
            # A box corner in the terrain: MuJoCo's depth is the box's escape from one triangular
            # prism, which may leave through the prism's vertical side (5.0 mm here) before the
            # surface; ours is the corner's distance to the surface, checked exactly below.
            exact = box_corner_depth(d, H)
            assert abs(con["depth"][k] - exact) < 1e-5 and con["depth"][k] >= -d.contact[j].dist - 6e-4, (
                con["depth"][k], exact, d.contact[j].dist)
            continue
        # The ellipsoid here rests on a ridge, where our depth is measured along the ray from its
        # center (kernels/heightfield.ellipsoid_edge), not along the normal: 0.67 mm short.
        tol = 1e-3 if name == "ell" else 6e-4
        assert abs(con["depth"][k] - (-d.contact[j].dist)) < tol, (name, con["depth"][k], d.contact[j].dist)
        # MuJoCo's frame normal points from geom1 (the terrain) to the body; ours from the body.
        assert np.linalg.norm(con["normal"][k] + d.contact[j].frame[:3]) < 0.03, name


def box_corner_depth(d, heights) -> float:
    """Deepest penetration [m] of the box's corners below the triangulated surface, by brute
    force over every triangle (closest points on triangles, numpy): the hand oracle."""
    g = GEOM["box"]
    half = np.array([0.1, 0.15, 0.05])
    signs = np.array([[(i & 1) * 2 - 1, ((i >> 1) & 1) * 2 - 1, ((i >> 2) & 1) * 2 - 1] for i in range(8)])
    corners = d.geom_xpos[g] + (signs * half) @ d.geom_xmat[g].reshape(3, 3).T - d.geom_xpos[0]
    xs = np.linspace(-SX, SX, NC)
    ys = np.linspace(-SY, SY, NR)
    z = SZ * heights
    tris = []
    for r in range(NR - 1):
        for c in range(NC - 1):
            v = lambda rr, cc: np.array([xs[cc], ys[rr], z[rr, cc]])  # noqa: E731
            tris += [(v(r, c), v(r, c + 1), v(r + 1, c)), (v(r, c + 1), v(r + 1, c + 1), v(r + 1, c))]
    deepest = -np.inf
    for q in corners:
        # Below the surface? Height of the triangle under q (bilinear cell, diagonal split).
        fu, fv = (q[0] + SX) / (xs[1] - xs[0]), (q[1] + SY) / (ys[1] - ys[0])
        c, r = int(fu), int(fv)
        a, b, e = tris[2 * (r * (NC - 1) + c) + (0 if (fu - c) + (fv - r) <= 1 else 1)]
        n = np.cross(b - a, e - a)
        if np.dot(n, q - a) >= 0:
            continue
        deepest = max(deepest, min(np.linalg.norm(q - closest_on_triangle(q, *t)) for t in tris))
    return deepest


def closest_on_triangle(p, a, b, c):
    """Closest point of triangle abc to p: minimize over the face (barycentric, if inside) and
    the three edges."""
    n = np.cross(b - a, c - a)
    n = n / np.linalg.norm(n)
    q = p - np.dot(p - a, n) * n
    w = [np.dot(np.cross(v1 - v0, q - v0), n) for v0, v1 in ((a, b), (b, c), (c, a))]
    if min(w) >= 0:
        return q
    best = None
    for v0, v1 in ((a, b), (b, c), (c, a)):
        t = np.clip(np.dot(p - v0, v1 - v0) / np.dot(v1 - v0, v1 - v0), 0, 1)
        x = v0 + t * (v1 - v0)
        if best is None or np.linalg.norm(p - x) < np.linalg.norm(p - best):
            best = x
    return best


def test_flat_grid_rest_height_closed_form(scene):
    """Heights filled at run time (the file's grid is zero) to a flat 0.5: the terrain top is
    z = 0.5 SZ = 0.3 m. Dropped flat from 2 cm, after 1 s the sphere rests at 0.3 + r, the
    capsule lying flat at 0.3 + r, the box at 0.3 + its half height, within 1 mm: MuJoCo's soft
    contact sinks a resting body by about its weight over the contact stiffness, 0.37 mm for the
    sphere in MuJoCo at these solref defaults; the same bound holds against MuJoCo itself."""
    model, mjm, solver = scene
    flat = np.full((NR, NC), 0.5)
    top = 0.5 * SZ
    qpos = mjm.qpos0.copy()
    rest = {"ball": 0.1, "box": 0.05, "cap": 0.05, "ell": 0.06}
    q_flat = {"ball": [1, 0, 0, 0], "box": [1, 0, 0, 0], "cap": [np.cos(np.pi / 4), 0, np.sin(np.pi / 4), 0],
              "ell": [1, 0, 0, 0]}
    for i, name in enumerate(GEOM):
        qpos[7 * i + 2] = top + rest[name] + 0.02
        qpos[7 * i + 3:7 * i + 7] = q_flat[name]
    ours, d, _ = run_both(scene, flat, qpos, 1.0)
    for name, r in rest.items():
        z = body_pos(ours, name)[2]
        assert abs(z - (top + r)) < 1e-3, (name, z, top + r)
        assert abs(z - body_pos(d.qpos, name)[2]) < 1e-3, (name, z, body_pos(d.qpos, name)[2])


def test_bumpy_grid_settles_where_mujoco_settles(scene):
    """Dropped from z = 0.6 m onto the bumpy bowl, 3 s later (damped free joints) each body
    is where MuJoCo has it: sphere, box and capsule within 1 cm, the ellipsoid within 2.5 cm
    (measured 5.3-7.7 mm and 16.6 mm: the engines' friction laws differ, rigid Coulomb box
    against MuJoCo's soft pyramid, so the landings slide differently; heights above the
    terrain agree to < 1 mm, test_contacts_match_mj_collision)."""
    model, mjm, solver = scene
    ours, d, _ = run_both(scene, bumpy(), mjm.qpos0.copy(), 3.0)
    for name, tol in (("ball", 0.01), ("box", 0.01), ("cap", 0.01), ("ell", 0.025)):
        err = np.linalg.norm(body_pos(ours, name) - body_pos(d.qpos, name))
        assert err < tol, (name, err, body_pos(ours, name), body_pos(d.qpos, name))


def test_set_heightfield_bad_input(scene):
    """Wrong grid shape, values outside [0, 1], non-finite values and a shape that is not a
    heightfield: one-line SceneErrors naming the shape and what is supported."""
    model, _, _ = scene
    with pytest.raises(SceneError, match=r"shape 'terrain'.*\(25, 31\)"):
        model.set_heightfield("terrain", np.zeros((31, 25)))
    with pytest.raises(SceneError, match=r"\[0, 1\].*got \[0, 2\]"):
        model.set_heightfield("terrain", np.full((NR, NC), 2.0) * (np.arange(NC) > 0))
    with pytest.raises(SceneError, match="non-finite"):
        model.set_heightfield("terrain", np.full((NR, NC), np.nan))
    with pytest.raises(SceneError, match="not a heightfield shape; heightfields: \\['terrain'\\]"):
        model.set_heightfield(1, np.zeros((NR, NC)))
    # A flat MuJoCo-order slice is accepted (hfield_data's layout).
    model.set_heightfield("terrain", np.zeros(NR * NC))
    assert float(model.arrays.hfield_data.numpy().max()) == 0.0


def test_report_lists_the_hfield_converted(scene):
    """The conformance report lists the hfield element as converted (how it collides) and
    nothing about it as ignored; its geom is a shape of the model."""
    model, _, _ = scene
    assert model.shapes[0].type == wpp.ShapeType.HFIELD
    assert model.report.get("hfield 'h'", "hfield").status == Status.CONVERTED
    assert not [e for e in model.report.of(Status.IGNORED) if "hfield" in e.line()]


# --------------------------------------------------------------------------------------------
# dm_control's quadruped on its terrain (the hfield its file leaves zero), MuJoCo as the oracle
# --------------------------------------------------------------------------------------------
QUAD_T = 3.0  # s at the model's own dt (5 ms)
QUAD_CTRL = np.tile([0.3, 0.4, -0.2], 4)  # yaw, lift, extend per leg: the filter actuators' targets
# Bounds on the torso after 3 s (position [m], tilt between the two torso orientations [rad]),
# at 30 Gauss-Seidel sweeps (below). The contacts are MuJoCo's soft pyramid in both engines
# (joint_space.map_contact); measured, ours vs MuJoCo's Euler: flat xy 4.7e-7 m, z 9.9e-8 m,
# tilt 4.1e-7 rad; flat with the model's ball left on the torso (it balances there in both)
# xy 3.6e-5, z 1.1e-4, tilt 3.8e-5; bumpy xy 9.0 mm, z 0.23 mm, tilt 0.0066 rad (our terrain
# contacts are not MuJoCo's: kernels/heightfield.py). (With the earlier rigid Coulomb box:
# flat 19.1 mm lower, tilt 0.038; bumpy xy 50 mm, z 19 mm, tilt 0.12; the ball rolled off.)
# MuJoCo's own Euler-vs-RK4 spread of the same runs: flat 3e-17 m / 3.9e-6 m / 5.1e-4 rad,
# flat with the ball 6e-16 / 1.5e-5 / 5.8e-4, bumpy 1.7 mm / 5.1 mm / 0.030 rad. Each bound is
# the measurement plus that spread, rounded up by 30% (asserted below: the spread fits inside).
# At the default 4 sweeps the solve has not converged: flat xy 2.0 mm, z 5.9 mm, tilt 0.041,
# the legs still at 2.2 rad/s after 3 s (MuJoCo 0.0061), and the ball rolls off; 20 sweeps
# match 30 on the flat terrain.
QUAD_BOUNDS = {"flat": dict(xy=1e-6, z=6e-6, tilt=7e-4), "flat_ball": dict(xy=5e-5, z=1.6e-4, tilt=8e-4),
               "bumpy": dict(xy=0.014, z=0.007, tilt=0.048)}


def quadruped_path():
    import importlib.util
    import os

    spec = importlib.util.find_spec("dm_control")
    if spec is None or not spec.submodule_search_locations:
        return None
    return os.path.join(spec.submodule_search_locations[0], "suite", "quadruped.xml")


@pytest.fixture(scope="module")
def quadruped():
    path = quadruped_path()
    if path is None:
        pytest.skip("dm_control is not installed")
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # sensors, cameras: reported ignored
        model, mjm = wpp.load_mjcf(path, world_count=1, device="cpu")
    # 30 sweeps: with the default 4 the quadruped's tendon-equality and contact rows do not
    # converge (QUAD_BOUNDS; the solve is the engine's, not this test's topic).
    solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED, iterations=30))
    return path, model, mjm, solver


def quadruped_bumps(mjm) -> np.ndarray:
    """(201, 201) heights in [0, 1] for the quadruped's 60 x 60 m, 5 m-elevation terrain: gentle
    bumps 2-6 cm above its floor plane near the origin (1.3-2 m wavelengths, asymmetric in x
    and y), so every foot lands on a slope."""
    nr, nc, sx = int(mjm.hfield_nrow[0]), int(mjm.hfield_ncol[0]), float(mjm.hfield_size[0, 0])
    y = np.linspace(-sx, sx, nr)[:, None]
    x = np.linspace(-sx, sx, nc)[None, :]
    return 0.006 + 0.004 * (1 + np.sin(3.1 * x + 0.4) * np.cos(4.7 * y - 0.3))


def quadruped_start(mjm, lift, ball_on_torso=False):
    """qpos0 with the torso raised by ``lift`` [m] and the model's ball (which the file drops
    on the torso; dm_control's tasks remove it) put on the floor 7 m away, or left where the
    file drops it (raised with the torso)."""
    import mujoco

    q = mjm.qpos0.copy()
    q[2] += lift
    ball = int(mjm.jnt_qposadr[mujoco.mj_name2id(mjm, mujoco.mjtObj.mjOBJ_JOINT, "ball_root")])
    if ball_on_torso:
        q[ball + 2] += lift
    else:
        q[ball:ball + 3] = (5.0, 5.0, 0.8)
    return q


def torso_gap(a, b):
    """(xy distance, |dz|, tilt angle) between two qpos' torso poses (free joint first)."""
    xy = float(np.linalg.norm(a[:2] - b[:2]))
    dot = min(1.0, abs(float(np.dot(a[3:7], b[3:7])) / np.linalg.norm(a[3:7]) / np.linalg.norm(b[3:7])))
    return xy, abs(float(a[2] - b[2])), 2.0 * float(np.arccos(dot))


@pytest.mark.parametrize("terrain", ["flat", "flat_ball", "bumpy"])
def test_quadruped_settles_on_its_terrain_like_mujoco(quadruped, terrain):
    """dm_control's quadruped (filter actuators, fixed tendons with tendon equalities, the
    heightfield its file leaves zero) dropped under constant controls: on the file's zero
    terrain (the floor plane holds it; the hfield lies 1 cm below), there with the file's ball
    left on the torso (it balances there in both engines), and on bumps filled at run time
    through Model.set_heightfield and the same data in MuJoCo's hfield_data, the torso after 3 s
    is where MuJoCo's is, within QUAD_BOUNDS (derivation there)."""
    import mujoco

    path, model, mjm, solver = quadruped
    nr, nc = int(mjm.hfield_nrow[0]), int(mjm.hfield_ncol[0])
    flat = terrain.startswith("flat")
    ball = terrain == "flat_ball"
    heights = np.zeros((nr, nc)) if flat else quadruped_bumps(mjm)
    lift = 0.0 if flat else 0.1
    model.set_heightfield("terrain", heights)
    st, c = model.state(), model.control()
    st.joint_q.assign(qpos_to_joint_q(mjm, quadruped_start(mjm, lift, ball)[None]).astype(np.float32))
    c.ctrl.assign(QUAD_CTRL[None].astype(np.float32))
    solver.reset()
    n = int(round(QUAD_T / mjm.opt.timestep))
    solver.step(st, st, c, mjm.opt.timestep, steps=n)
    solver.check()
    ours = joint_q_to_qpos(mjm, st.joint_q.numpy()[0].astype(np.float64))

    def mj_run(integrator):
        m = mujoco.MjModel.from_xml_path(path)
        m.hfield_data[:] = heights.ravel()
        m.opt.integrator = integrator
        d = mujoco.MjData(m)
        d.qpos[:] = quadruped_start(m, lift, ball)
        d.ctrl[:] = QUAD_CTRL
        for _ in range(n):
            mujoco.mj_step(m, d)
        return d

    d = mj_run(mujoco.mjtIntegrator.mjINT_EULER)
    d_rk4 = mj_run(mujoco.mjtIntegrator.mjINT_RK4)
    bound = QUAD_BOUNDS[terrain]
    spread = torso_gap(d.qpos, d_rk4.qpos)
    gap = torso_gap(ours, d.qpos)
    msg = f"{terrain}: ours vs MuJoCo xy, dz, tilt {gap}; MuJoCo Euler vs RK4 {spread}"
    for (key, b), g, s in zip(bound.items(), gap, spread):
        assert s <= b, msg  # MuJoCo's own integration error fits inside the bound (its derivation)
        assert g <= b, msg
    # Both stand on their legs (the torso frame rests 0.57 m up at qpos0), on the terrain's top.
    assert ours[2] > 0.5 and d.qpos[2] > 0.5, msg
    if ball:  # the ball (its center 0.15 m up on the floor) still rests on the torso in both
        bq = int(mjm.jnt_qposadr[mujoco.mj_name2id(mjm, mujoco.mjtObj.mjOBJ_JOINT, "ball_root")])
        assert ours[bq + 2] > 0.9 and d.qpos[bq + 2] > 0.9, (msg, ours[bq:bq + 3], d.qpos[bq:bq + 3])
    # The activations reached their (clamped) controls: 3 s is 30 filter time constants.
    np.testing.assert_allclose(st.act.numpy()[0], d.act, atol=1e-6)
