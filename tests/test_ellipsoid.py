"""Ellipsoid shapes (MuJoCo mjGEOM_ELLIPSOID): every pair's contact against MuJoCo's
mj_collision on the same geoms (the tolerances of test_narrow_phase.py: point and depth 1e-4 m,
normal cos > 0.9999), the plane-ellipsoid deepest point in closed form, and dynamics on a plane
in closed form: resting at the height of the vertical semi-axis, rocking at the rolling
pendulum's period."""

import mujoco
import numpy as np
import pytest

import warpphys as wpp
from warpphys.types import ShapeType

from .conftest import scene_path
from .test_narrow_phase import both, xml

# The maximal-coordinate sweeps (the solvers this contact routine is written for).
MAXIMAL = [wpp.SolverType.JACOBI, wpp.SolverType.COLORED_GS, wpp.SolverType.PGS]
ELL = '<geom type="ellipsoid" size=".2 .15 .1"/>'

# (moving geom, its position, its quaternion (w first), the fixed geom at z = 1 or None: the plane)
CASES = {
    "plane-ellipsoid": ('<geom type="ellipsoid" size=".2 .15 .1"/>', "0 0 .105", "0.98 0.15 0.1 0", None),
    "sphere-ellipsoid": ('<geom type="sphere" size=".1"/>', "0.15 0.05 1.16", "1 0 0 0", ELL),
    "ellipsoid-ellipsoid": ('<geom type="ellipsoid" size=".2 .1 .08"/>', "0.1 0.05 1.15", "0.98 0.15 0.1 0",
                            ELL),
    "box-ellipsoid-face": ('<geom type="box" size=".1 .1 .1"/>', "0.05 0.03 1.195", "1 0 0 0", ELL),
    "box-ellipsoid-edge": ('<geom type="box" size=".1 .1 .1"/>', "0.05 0.03 1.235", "0.9239 0.3827 0 0",
                           ELL),
    "capsule-ellipsoid": ('<geom type="capsule" size=".05 .2" euler="0 90 0"/>', "0.05 0.03 1.145", "1 0 0 0",
                          ELL),
    "cylinder-ellipsoid-rim": ('<geom type="cylinder" size=".05 .1"/>', "0.05 0.03 1.195", "1 0 0 0", ELL),
}


def quat_matrix(wxyz) -> np.ndarray:
    q = np.asarray(wxyz, dtype=np.float64)
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, q / np.linalg.norm(q))
    return out.reshape(3, 3)


def ellipsoid_support(center, rot, radii, d) -> np.ndarray:
    """Point of the ellipsoid farthest along d: c + R diag(r^2) R^T d / |diag(r) R^T d|."""
    rd = radii * (rot.T @ d)
    return center + rot @ (radii * rd) / np.linalg.norm(rd)


@pytest.mark.parametrize("case", sorted(CASES))
def test_matches_mj_collision(case):
    theirs, ours, names, m, _ = both(xml(*CASES[case]))
    pen = ours["depth"] > 0
    assert pen.sum() == len(theirs), (case, pen.sum(), len(theirs))
    for pos, depth, normal, g1, _g2 in theirs:
        k = np.argmin(np.linalg.norm(ours["point"][pen] - pos, axis=1))
        i, _j = ours["pair"][pen][k]
        first = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g1)
        sign = 1.0 if (first or f"geom{g1}") == names[i] else -1.0
        np.testing.assert_allclose(ours["point"][pen][k], pos, atol=1e-4, err_msg=case)
        assert abs(ours["depth"][pen][k] - depth) < 1e-4, (case, ours["depth"][pen][k], depth)
        assert sign * ours["normal"][pen][k] @ normal > 0.9999, (case, ours["normal"][pen][k], normal)


def test_plane_ellipsoid_deepest_point_closed_form():
    # Deepest point p = c - R diag(r^2) R^T n / |diag(r) R^T n| (n = +z), depth -p_z, contact at
    # the midpoint p - n (p.n) / 2; float32 round-off only (1e-6 m).
    _, ours, _, _, _ = both(xml(*CASES["plane-ellipsoid"]))
    rot = quat_matrix([0.98, 0.15, 0.1, 0.0])
    p = ellipsoid_support(np.array([0.0, 0.0, 0.105]), rot, np.array([0.2, 0.15, 0.1]),
                          np.array([0.0, 0.0, -1.0]))
    assert len(ours["depth"]) == 1
    assert abs(ours["depth"][0] + p[2]) < 1e-6, (ours["depth"][0], -p[2])
    np.testing.assert_allclose(ours["point"][0], p - np.array([0, 0, 0.5 * p[2]]), atol=1e-6)
    np.testing.assert_allclose(ours["normal"][0], [0, 0, 1], atol=1e-6)


def test_box_face_on_tilted_ellipsoid_closed_form():
    # The ellipsoid's top under a box face: the contact is the ellipsoid's support point along +z
    # (closed form above), depth its height over the face, normal the face's. Checked against the
    # closed form to 1e-6 m (MuJoCo's convex collider puts this witness point 2.3e-4 m off the
    # support point, beyond the 1e-4 tolerance, so MuJoCo gives the depth and normal only).
    case = ('<geom type="box" size=".1 .1 .1"/>', "0.05 0.03 1.19", "1 0 0 0",
            '<geom type="ellipsoid" size=".2 .15 .1" euler="10 5 0"/>')
    theirs, ours, _, _, sign = both(xml(*case))
    q = np.zeros(4)
    mujoco.mju_euler2Quat(q, np.deg2rad([10.0, 5.0, 0.0]), "xyz")
    top = ellipsoid_support(np.array([0.0, 0.0, 1.0]), quat_matrix(q), np.array([0.2, 0.15, 0.1]),
                            np.array([0.0, 0.0, 1.0]))
    face = 1.19 - 0.1
    assert len(ours["depth"]) == 1 and len(theirs) == 1
    assert abs(ours["depth"][0] - (top[2] - face)) < 1e-6
    np.testing.assert_allclose(ours["point"][0], [top[0], top[1], 0.5 * (top[2] + face)], atol=1e-6)
    assert abs(ours["depth"][0] - theirs[0][1]) < 1e-4
    assert sign * ours["normal"][0] @ theirs[0][2] > 0.9999


@pytest.fixture(scope="module")
def drop_scene():
    model, m = wpp.load_mjcf(scene_path("ellipsoid_drop.xml"), 1, "cpu")
    return model, m


@pytest.mark.parametrize("solver", MAXIMAL, ids=lambda s: s.cli_name)
def test_resting_and_dropped_ellipsoids_rest_at_the_vertical_semi_axis(drop_scene, solver):
    # An ellipsoid standing on its shortest axis (0.1 m) rests with its center at that height,
    # less the soft contact's sag g / (2 pi f)^2 = 16 um; bounds of test_contacts.py's resting
    # test (1 mm penetration and drift, 0.01 rad rotation, at rest).
    model, _ = drop_scene
    s = wpp.Solver(model, wpp.SolverConfig(solver=solver))
    state, control = model.state(), model.control()
    q0 = state.body_q.numpy()[0]
    for _ in range(10):
        s.step(state, state, control, 0.002, steps=500)  # 10 s
        q = state.body_q.numpy()[0]
        assert abs(q[0, 2] - 0.1) < 1e-3, q[0, 2]
        rot = 2 * np.arccos(np.minimum(1.0, np.abs((q[:2, 3:] * q0[:2, 3:]).sum(axis=1))))
        assert rot.max() < 0.01, rot
        assert np.abs(q[:2, :2] - q0[:2, :2]).max() < 1e-3
    s.check()
    assert abs(q[1, 2] - 0.1) < 1e-3, q[1, 2]  # the dropped one landed and came to rest
    assert np.abs(state.body_qd.numpy()[0][:2]).max() < 1e-3


def test_rocking_ellipsoid_period_closed_form_and_mujoco(drop_scene):
    # Rolling without slipping about the bottom of the y-z ellipse (b = 0.15, c = 0.1): the
    # contact point's curvature radius is rho = b^2 / c, the COM sits c above it, so small
    # oscillations have omega^2 = g (rho - c) / (I_x / m + c^2), I_x / m = (b^2 + c^2) / 5:
    # T = 0.7288 s. At 5 degrees and dt = 2 ms MuJoCo's own period is 0.53% longer (measured);
    # ours must lie within 1% of the closed form and 0.5% of MuJoCo's.
    model, m = drop_scene
    s = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.PGS))
    state, control = model.state(), model.control()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    ours, theirs = [], []
    for _ in range(2500):  # 5 s
        s.step(state, state, control, 0.002)
        mujoco.mj_step(m, d)
        q = state.body_q.numpy()[0, 2]
        ours.append(2 * np.arctan2(q[3], q[6]))  # roll about x (the rotation stays about x)
        theirs.append(2 * np.arctan2(d.xquat[3, 1], d.xquat[3, 0]))

    def period(phi):
        phi = np.asarray(phi)
        t = np.arange(1, len(phi) + 1) * 0.002
        i = np.nonzero((phi[:-1] < 0) & (phi[1:] >= 0))[0]
        tc = t[i] + (0 - phi[i]) / (phi[i + 1] - phi[i]) * 0.002
        assert len(tc) >= 6
        return np.diff(tc).mean()

    b, c = 0.15, 0.1
    closed = 2 * np.pi / np.sqrt(9.81 * (b * b / c - c) / ((b * b + c * c) / 5 + c * c))
    assert abs(period(ours) / closed - 1) < 0.01, (period(ours), closed)
    assert abs(period(ours) / period(theirs) - 1) < 0.005, (period(ours), period(theirs))


def test_ellipsoid_type_code_is_appended_and_mjcf_maps_it():
    # Existing codes stay put (pairs of older scenes keep their order); the MJCF ellipsoid geom
    # becomes an ELLIPSOID shape with MuJoCo's semi-axes.
    # (HFIELD, 7, was appended after it.)
    assert [int(t) for t in ShapeType][:7] == [0, 1, 2, 3, 4, 5, 6] and ShapeType.ELLIPSOID == 6
    model, m = wpp.load_mjcf(scene_path("ellipsoid_drop.xml"), 1, "cpu")
    ell = [sh for sh in model.shapes if sh.type == ShapeType.ELLIPSOID]
    assert len(ell) == 3
    np.testing.assert_allclose(ell[0].size, m.geom_size[1])
    e = int(ShapeType.ELLIPSOID)
    assert model.features.contact_types == ((int(ShapeType.PLANE), e), (e, e))


def test_ellipsoid_rests_on_a_box_table():
    # Newton's tabletop failure mode (ellipsoids fell through the table while they were skipped):
    # an ellipsoid dropped 2 cm onto a static box comes to rest on it, its center the vertical
    # semi-axis (0.03 m) above the table top, within test_contacts.py's 1 mm resting bound.
    text = """<mujoco><option timestep="0.002"/><worldbody>
      <geom name="table" type="box" pos="0 0 0.75" size="0.5 0.5 0.01"/>
      <body name="e" pos="0.1 0.05 0.80"><freejoint/><geom type="ellipsoid" size="0.05 0.04 0.03"/></body>
    </worldbody></mujoco>"""
    model, _ = wpp.load_mjcf(text, 1, "cpu", is_xml=True)
    assert model.features.contact_types == ((int(ShapeType.BOX), int(ShapeType.ELLIPSOID)),)
    s = wpp.Solver(model)
    state, control = model.state(), model.control()
    s.step(state, state, control, 0.002, steps=1000)  # 2 s
    s.check()
    q, qd = state.body_q.numpy()[0, 0], state.body_qd.numpy()[0, 0]
    assert abs(q[2] - (0.76 + 0.03)) < 1e-3, q[2]
    assert np.abs(q[:2] - [0.1, 0.05]).max() < 1e-3 and np.abs(qd).max() < 1e-3


def test_newton_tabletop_maps_its_ellipsoids():
    # The model from Newton's examples (used from the installed package, not copied): its four
    # ellipsoid geoms become ELLIPSOID shapes (no "skipped" warning) paired with the table's box.
    newton = pytest.importorskip("newton")
    import os
    import warnings

    from warpphys.mjcf import builder_from_mjmodel

    path = os.path.join(os.path.dirname(newton.__file__), "examples", "assets", "tabletop.xml")
    if not os.path.exists(path):
        pytest.skip("newton without examples/assets/tabletop.xml")
    m = mujoco.MjModel.from_xml_path(path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a skipped geom would warn
        b = builder_from_mjmodel(m, path)
    ell = [s for s in b.shapes if s.type == ShapeType.ELLIPSOID]
    assert len(ell) == int((m.geom_type == mujoco.mjtGeom.mjGEOM_ELLIPSOID).sum()) == 4
    np.testing.assert_allclose(ell[0].size, [0.05, 0.04, 0.03])
