"""USD import (warpphys.usd.load_usd): stages authored here with pxr, checked against values computed
by hand; the four twin scenes against their MJCF twins (model and trajectory); Newton's example
assets when the newton package is installed; the conformance report and --strict."""

import glob
import math
import os

import numpy as np
import pytest

pxr = pytest.importorskip("pxr")
from pxr import Gf, Sdf, Usd, UsdGeom, UsdPhysics, UsdShade  # noqa: E402

import warpphys as wpp  # noqa: E402
from warpphys.report import Status  # noqa: E402
from warpphys.usd import builder_from_usd, hull_mass_properties, load_usd  # noqa: E402

from .conftest import scene_path  # noqa: E402

# Mass properties pass through usd-core's ComputeMassProperties, which works in float32: relative
# error ~1e-7 of the value (6e-8 is float32's epsilon / 2, a few operations accumulate it).
F32 = 1e-6


def _stage(tmp_path, name="s.usda", up="Z", mpu=1.0, kpu=None):
    path = str(tmp_path / name)
    st = Usd.Stage.CreateNew(path)
    UsdGeom.SetStageUpAxis(st, UsdGeom.Tokens.y if up == "Y" else UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(st, mpu)
    if kpu is not None:
        UsdPhysics.SetStageKilogramsPerUnit(st, kpu)
    return st, path


def _body(st, path, pos=(0, 0, 0)):
    x = UsdGeom.Xform.Define(st, path)
    x.AddTranslateOp().Set(Gf.Vec3d(*pos))
    UsdPhysics.RigidBodyAPI.Apply(x.GetPrim())
    return x


def _collider(schema, st, path, **attrs):
    g = schema.Define(st, path)
    for k, v in attrs.items():
        g.GetPrim().GetAttribute(k).Set(v)
    UsdPhysics.CollisionAPI.Apply(g.GetPrim())
    return g


def _box_inertia(m, full):
    a, b, c = full
    return m / 12.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])


# -- units, up axis, transforms -----------------------------------------------------------------
def test_centimeter_stage_scale_and_gravity(tmp_path):
    """metersPerUnit 0.01: a 10-unit cube scaled (2, 1, 1) is a 0.2 x 0.1 x 0.1 m box of
    1000 kg/m^3 x 0.002 m^3 = 2 kg; its inertia m (b^2 + c^2) / 12 etc.; 100 units up is 1 m;
    gravity 981 units/s^2 is 9.81 m/s^2."""
    st, path = _stage(tmp_path, mpu=0.01)
    sc = UsdPhysics.Scene.Define(st, "/scene")
    sc.CreateGravityDirectionAttr(Gf.Vec3f(0, 0, -1))
    sc.CreateGravityMagnitudeAttr(981.0)
    _body(st, "/b", (0, 0, 100))
    c = _collider(UsdGeom.Cube, st, "/b/c", size=10.0)
    c.AddScaleOp().Set(Gf.Vec3f(2, 1, 1))
    model, report = load_usd(path)
    assert model.body_names == ["/b"]
    np.testing.assert_allclose(model.body_q0[0, :3], [0, 0, 1.0], atol=1e-12)
    np.testing.assert_allclose(model.body_mass.numpy()[0, 0], 2.0, rtol=F32)
    np.testing.assert_allclose(
        np.diag(model.body_inertia.numpy()[0, 0]), _box_inertia(2.0, (0.2, 0.1, 0.1)), rtol=F32
    )
    np.testing.assert_allclose(model.shapes[0].size, [0.1, 0.05, 0.05], rtol=1e-12)
    np.testing.assert_allclose(model.gravity.numpy()[0], [0, 0, -9.81], rtol=1e-6)
    assert report.get("/", "metersPerUnit").status == Status.HONOURED


def test_y_up_stage_is_rotated_into_z_up(tmp_path):
    """Y up: stage (x, y, z) maps to engine (x, -z, y) (+90 degrees about x); a capsule along the
    stage's Y runs along the engine's z; a stage velocity (0, 1, 0) is (0, 0, 1); gravity with no
    PhysicsScene is 9.81 m/s^2 along -up = (0, 0, -9.81)."""
    st, path = _stage(tmp_path, up="Y")
    b = _body(st, "/b", (1, 2, 3))
    rb = UsdPhysics.RigidBodyAPI(b.GetPrim())
    rb.CreateVelocityAttr(Gf.Vec3f(0, 1, 0))
    rb.CreateAngularVelocityAttr(Gf.Vec3f(0, 0, 90))  # deg/s about stage z = engine -y
    _collider(UsdGeom.Capsule, st, "/b/c", radius=0.1, height=0.4, axis="Y")
    j = UsdPhysics.RevoluteJoint.Define(st, "/j")  # world end at stage (1, 2, 3), axis stage Y
    j.CreateBody1Rel().SetTargets(["/b"])
    j.CreateAxisAttr("Y")
    j.CreateLocalPos0Attr(Gf.Vec3f(1, 2, 3))
    model, _ = load_usd(path)
    np.testing.assert_allclose(model.body_q0[0, :3], [1, -3, 2], atol=1e-12)
    X_p = model.arrays.joint_X_p.numpy()[0]
    np.testing.assert_allclose(X_p[:3], [1, -3, 2], atol=1e-6)
    hinge_axis = _rot(X_p[3:]) @ model.arrays.joint_axis.numpy()[0]
    np.testing.assert_allclose(hinge_axis, [0, 0, 1], atol=1e-6)  # stage up = engine z
    np.testing.assert_allclose(model.body_qd0[0], [0, 0, 1, 0, -math.pi / 2, 0], atol=1e-12)
    sh = model.shapes[0]
    R = _rot(model.body_q0[0, 3:]) @ _rot(sh.quat)
    np.testing.assert_allclose(np.abs(R[:, 2]), [0, 0, 1], atol=1e-12)  # capsule axis = engine z
    np.testing.assert_allclose(sh.size[:2], [0.1, 0.2], rtol=1e-12)
    np.testing.assert_allclose(model.gravity.numpy()[0], [0, 0, -9.81], rtol=1e-6)


def _rot(q):
    from warpphys.usd import _quat_to_matrix

    return _quat_to_matrix(q)


def test_xform_stack_rotated_parent_and_matrix_op(tmp_path):
    """Any op order and a matrix op: parent rotated 90 degrees about z, child translated by a
    transform matrix (1, 0, 0): the body sits at (0, 1, 0) in the world; a box collider under a
    scale of (1, 3, 1) in a child rotated 90 degrees about z has half extents (3, 1, 1) x 0.05
    along the body's x, y, z."""
    st, path = _stage(tmp_path)
    p = UsdGeom.Xform.Define(st, "/p")
    p.AddRotateZOp().Set(90.0)
    b = UsdGeom.Xform.Define(st, "/p/b")
    b.AddTransformOp().Set(Gf.Matrix4d().SetTranslate(Gf.Vec3d(1, 0, 0)))
    UsdPhysics.RigidBodyAPI.Apply(b.GetPrim())
    c = _collider(UsdGeom.Cube, st, "/p/b/c", size=0.1)
    c.AddRotateZOp().Set(90.0)
    c.AddScaleOp().Set(Gf.Vec3f(1, 3, 1))
    model, _ = load_usd(path)
    np.testing.assert_allclose(model.body_q0[0, :3], [0, 1, 0], atol=1e-12)
    sh = model.shapes[0]
    R = _rot(sh.quat)
    extent_in_body = np.abs(R) @ sh.size  # half extents along the body axes
    np.testing.assert_allclose(extent_in_body, [0.15, 0.05, 0.05], atol=1e-12)


# -- mass rules -----------------------------------------------------------------------------
def test_density_derived_mass_com_and_inertia_match_the_hand_formula(tmp_path):
    """Body = sphere r 0.1 at the origin (collider MassAPI density 500) + box 0.2 x 0.4 x 0.2 at
    x = 0.5 (bound material density 2000) + cylinder r 0.05 h 0.2 along x at y = -0.3 (default
    1000 kg/m^3). Hand: m_i = rho_i V_i; COM = sum m_i c_i / m; I = sum I_i + m_i (|d|^2 E - d d^T)."""
    st, path = _stage(tmp_path)
    _body(st, "/b")
    s = _collider(UsdGeom.Sphere, st, "/b/s", radius=0.1)
    UsdPhysics.MassAPI.Apply(s.GetPrim()).CreateDensityAttr(500.0)
    bx = _collider(UsdGeom.Cube, st, "/b/x", size=1.0)
    bx.AddTranslateOp().Set(Gf.Vec3d(0.5, 0, 0))
    bx.AddScaleOp().Set(Gf.Vec3f(0.2, 0.4, 0.2))
    mat = UsdShade.Material.Define(st, "/mat")
    UsdPhysics.MaterialAPI.Apply(mat.GetPrim()).CreateDensityAttr(2000.0)
    UsdShade.MaterialBindingAPI.Apply(bx.GetPrim()).Bind(
        mat, UsdShade.Tokens.weakerThanDescendants, "physics"
    )
    cy = _collider(UsdGeom.Cylinder, st, "/b/y", radius=0.05, height=0.2, axis="X")
    cy.AddTranslateOp().Set(Gf.Vec3d(0, -0.3, 0))
    model, report = load_usd(path)

    ms = 500 * 4 / 3 * math.pi * 0.1**3
    mb = 2000 * 0.2 * 0.4 * 0.2
    mc = 1000 * math.pi * 0.05**2 * 0.2
    m = ms + mb + mc
    cs, cb, cc = np.zeros(3), np.array([0.5, 0, 0]), np.array([0, -0.3, 0])
    com = (ms * cs + mb * cb + mc * cc) / m
    Is = np.eye(3) * 0.4 * ms * 0.01
    Ib = np.diag(_box_inertia(mb, (0.2, 0.4, 0.2)))
    perp = mc * (3 * 0.05**2 + 0.2**2) / 12
    Ic = np.diag([mc * 0.05**2 / 2, perp, perp])  # axis along x
    inertia = np.zeros((3, 3))
    for mi, ci, Ii in ((ms, cs, Is), (mb, cb, Ib), (mc, cc, Ic)):
        d = ci - com
        inertia += Ii + mi * (d @ d * np.eye(3) - np.outer(d, d))
    np.testing.assert_allclose(model.body_mass.numpy()[0, 0], m, rtol=F32)
    np.testing.assert_allclose(model.body_com.numpy()[0, 0], com, atol=F32 * 0.5)
    np.testing.assert_allclose(model.body_inertia.numpy()[0, 0], inertia, atol=F32 * np.abs(inertia).max())
    assert report.get("/mat", "physics:density").status == Status.HONOURED


def test_capsule_and_hull_mass_properties():
    """Capsule r 0.05, half length 0.1 (exact: cylinder + hemispheres, MuJoCo's formula) against a
    dense hull of its surface points; a unit cube hull against V = 1, I = 1/6 (unit density)."""
    from warpphys.types import ShapeType
    from warpphys.usd import _unit_inertia

    vol, I = hull_mass_properties(
        np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float), "cube"
    )[0::2]
    assert vol == pytest.approx(1.0, rel=1e-12)
    np.testing.assert_allclose(I, np.eye(3) / 6.0, atol=1e-12)
    v, d = _unit_inertia(ShapeType.CAPSULE, np.array([0.05, 0.1, 0]))
    r, h = 0.05, 0.1
    assert v == pytest.approx(math.pi * r * r * 2 * h + 4 / 3 * math.pi * r**3, rel=1e-12)
    # Axis: cylinder m r^2 / 2 + sphere 2/5 m r^2 (density 1).
    assert d[2] == pytest.approx(
        math.pi * r * r * 2 * h * r * r / 2 + 0.4 * 4 / 3 * math.pi * r**5, rel=1e-12
    )


def test_kilograms_per_unit(tmp_path):
    """kilogramsPerUnit 0.001 (grams): an authored mass of 3000 is 3 kg and inertia (1000, 2000,
    3000) g m^2 is (1, 2, 3) kg m^2; a collider's default density is still 1000 kg/m^3, so a
    0.1 m cube weighs 1 kg."""
    st, path = _stage(tmp_path, kpu=0.001)
    ma = UsdPhysics.MassAPI.Apply(_body(st, "/a").GetPrim())
    ma.CreateMassAttr(3000.0)
    ma.CreateDiagonalInertiaAttr(Gf.Vec3f(1000, 2000, 3000))
    _body(st, "/b", (1, 0, 0))
    _collider(UsdGeom.Cube, st, "/b/c", size=0.1)
    model, _ = load_usd(path)
    np.testing.assert_allclose(model.body_mass.numpy()[0], [3.0, 1.0], rtol=F32)
    np.testing.assert_allclose(np.diag(model.body_inertia.numpy()[0, 0]), [1, 2, 3], rtol=F32)


def test_authored_mass_without_collider(tmp_path):
    """No collider: physics:mass, diagonalInertia, principalAxes (90 deg about z swaps x and y) and
    centerOfMass are used as authored."""
    st, path = _stage(tmp_path)
    b = _body(st, "/b")
    ma = UsdPhysics.MassAPI.Apply(b.GetPrim())
    ma.CreateMassAttr(3.0)
    ma.CreateDiagonalInertiaAttr(Gf.Vec3f(1, 2, 3))
    ma.CreatePrincipalAxesAttr(Gf.Quatf(math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)))
    ma.CreateCenterOfMassAttr(Gf.Vec3f(0.1, 0, 0))
    model, _ = load_usd(path)
    assert model.body_mass.numpy()[0, 0] == pytest.approx(3.0)
    np.testing.assert_allclose(model.body_inertia.numpy()[0, 0], np.diag([2, 1, 3]), atol=1e-6)
    np.testing.assert_allclose(model.body_com.numpy()[0, 0], [0.1, 0, 0], atol=1e-7)


def test_kinematic_and_disabled_bodies_are_static(tmp_path):
    """rigidBodyEnabled false and kinematicEnabled true both give a static body (the engine has
    no kinematic bodies: reported CONVERTED; a kinematic velocity is reported IGNORED); the
    dynamic body keeps its initial velocity (2, 0, 0) m/s."""
    st, path = _stage(tmp_path)
    for n, x in (("off", 0), ("kin", 1), ("dyn", 2)):
        _body(st, f"/{n}", (x, 0, 1))
        _collider(UsdGeom.Sphere, st, f"/{n}/s", radius=0.1)
    UsdPhysics.RigidBodyAPI(st.GetPrimAtPath("/off")).CreateRigidBodyEnabledAttr(False)
    kin = UsdPhysics.RigidBodyAPI(st.GetPrimAtPath("/kin"))
    kin.CreateKinematicEnabledAttr(True)
    kin.CreateVelocityAttr(Gf.Vec3f(1, 0, 0))
    UsdPhysics.RigidBodyAPI(st.GetPrimAtPath("/dyn")).CreateVelocityAttr(Gf.Vec3f(2, 0, 0))
    model, report = load_usd(path)
    assert model.body_static.tolist() == [True, True, False]
    np.testing.assert_allclose(model.body_qd0[:, :3], [[0, 0, 0], [0, 0, 0], [2, 0, 0]])
    assert report.get("/kin", "physics:kinematicEnabled").status == Status.CONVERTED
    assert report.get("/kin", "physics:velocity").status == Status.IGNORED
    assert report.get("/off", "physics:rigidBodyEnabled").status == Status.HONOURED


# -- joints ---------------------------------------------------------------------------------
def _d6(st, path, b0, b1, locked=(), limited=None):
    j = UsdPhysics.Joint.Define(st, path)
    if b0:
        j.CreateBody0Rel().SetTargets([b0])
    j.CreateBody1Rel().SetTargets([b1])
    for ax in locked:
        lim = UsdPhysics.LimitAPI.Apply(j.GetPrim(), ax)
        lim.CreateLowAttr(1.0)
        lim.CreateHighAttr(-1.0)
    for ax, (lo, hi) in (limited or {}).items():
        lim = UsdPhysics.LimitAPI.Apply(j.GetPrim(), ax)
        lim.CreateLowAttr(lo)
        lim.CreateHighAttr(hi)
    return j


def test_d6_locked_axes_map_to_hinge_slide_ball_fixed(tmp_path):
    """D6 joints: translations + rotX, rotY locked, rotZ limited [-30, 45] deg -> hinge about z,
    limit [-pi/6, pi/4]; rotations + transY, transZ locked -> slide along x; translations locked
    -> ball; everything locked -> fixed (between two bodies). A universal joint is an error."""
    st, path = _stage(tmp_path)
    T, R = ("transX", "transY", "transZ"), ("rotX", "rotY", "rotZ")
    for k, z in enumerate((1, 2, 3, 4, 5)):
        _body(st, f"/b{k}", (0, 0, z))
        _collider(UsdGeom.Sphere, st, f"/b{k}/c", radius=0.1)
    _d6(st, "/hinge", None, "/b0", T + R[:2], {"rotZ": (-30.0, 45.0)})
    _d6(st, "/slide", None, "/b1", T[1:] + R)
    _d6(st, "/ball", None, "/b2", T)
    _d6(st, "/fixed", "/b2", "/b3", T + R)
    model, report = load_usd(path)
    jt = dict(zip(model.joint_names, model.joint_type_np))
    assert jt["/hinge"] == wpp.JointType.HINGE and jt["/slide"] == wpp.JointType.SLIDE
    assert jt["/ball"] == wpp.JointType.BALL and jt["/fixed"] == wpp.JointType.FIXED
    assert jt["/b4:free"] == wpp.JointType.FREE
    h = model.joint_names.index("/hinge")
    np.testing.assert_allclose(model.arrays.joint_axis.numpy()[h], [0, 0, 1])
    np.testing.assert_allclose(
        [model.arrays.joint_lower.numpy()[h], model.arrays.joint_upper.numpy()[h]],
        [-math.pi / 6, math.pi / 4],
        rtol=1e-6,
    )
    np.testing.assert_allclose(model.arrays.joint_axis.numpy()[model.joint_names.index("/slide")], [1, 0, 0])
    assert report.get("/hinge", "PhysicsJoint").status == Status.CONVERTED
    _d6(st, "/universal", "/b3", "/b4", T + R[2:])
    st.Save()
    with pytest.raises(
        wpp.SceneError, match=r"prim /universal PhysicsLimitAPI: D6 joint \(.*rotX free, rotY free"
    ):
        load_usd(path)


def test_revolute_frames_scale_drive_and_flip(tmp_path):
    """A revolute joint between a scaled parent (scale 2: localPos0 (0.5, 0, 0) is 1 m out) and a
    child whose body0 is the child in the tree (authored body0 = leaf, body1 = root side): the
    joint is flipped, the limit [-10, 20] deg becomes [-20, 10] deg, and the angular drive's
    stiffness 2 N m/deg is 2 * 180 / pi N m/rad."""
    st, path = _stage(tmp_path)
    a = _body(st, "/a", (0, 0, 1))
    a.AddScaleOp().Set(Gf.Vec3f(2, 2, 2))
    _collider(UsdGeom.Sphere, st, "/a/c", radius=0.05)
    _body(st, "/b", (1, 0, 1))
    _collider(UsdGeom.Sphere, st, "/b/c", radius=0.1)
    fix = UsdPhysics.FixedJoint.Define(st, "/root")
    fix.CreateBody1Rel().SetTargets(["/a"])
    j = UsdPhysics.RevoluteJoint.Define(st, "/j")
    j.CreateBody0Rel().SetTargets(["/b"])
    j.CreateBody1Rel().SetTargets(["/a"])
    j.CreateAxisAttr("Y")
    j.CreateLocalPos1Attr(Gf.Vec3f(0.5, 0, 0))
    j.CreateLowerLimitAttr(-10.0)
    j.CreateUpperLimitAttr(20.0)
    d = UsdPhysics.DriveAPI.Apply(j.GetPrim(), "angular")
    d.CreateStiffnessAttr(2.0)
    d.CreateTargetPositionAttr(5.0)
    model, report = load_usd(path)
    assert model.body_static.tolist() == [True, False]  # /a fixed to the world: static
    k = model.joint_names.index("/j")
    assert model.joint_parent_np[k] == -1 and model.joint_child_np[k] == 1
    # The joint anchor (1, 0, 1) in the world frame; in /b's frame the origin.
    np.testing.assert_allclose(model.arrays.joint_X_p.numpy()[k, :3], [1, 0, 1], atol=1e-7)
    np.testing.assert_allclose(model.arrays.joint_X_c.numpy()[k, :3], [0, 0, 0], atol=1e-7)
    np.testing.assert_allclose(
        [model.arrays.joint_lower.numpy()[k], model.arrays.joint_upper.numpy()[k]],
        np.radians([-20.0, 10.0]),
        rtol=1e-6,
    )
    assert model.arrays.joint_target_ke.numpy()[0, k] == pytest.approx(2.0 * 180 / math.pi, rel=1e-6)
    assert report.joint_targets["/j"][0] == pytest.approx(-math.radians(5.0))
    assert report.get("/j", "physics:body0").status == Status.CONVERTED
    assert report.get("/root", "PhysicsFixedJoint").status == Status.CONVERTED


def test_closed_loop_is_reported(tmp_path):
    """Three bodies hinged in a triangle to each other and one to the world. Breadth first from
    the world, b0's joints j1 and j3 come first, so j2 closes the loop: IGNORED in the report,
    the other three form the tree. With j3 marked excludeFromArticulation, j3 is the closure."""
    st, path = _stage(tmp_path)
    for k in range(3):
        _body(st, f"/b{k}", (k, 0, 1))
        _collider(UsdGeom.Sphere, st, f"/b{k}/c", radius=0.1)
    for name, b0, b1 in (
        ("/j0", None, "/b0"),
        ("/j1", "/b0", "/b1"),
        ("/j2", "/b1", "/b2"),
        ("/j3", "/b2", "/b0"),
    ):
        j = UsdPhysics.RevoluteJoint.Define(st, name)
        if b0:
            j.CreateBody0Rel().SetTargets([b0])
        j.CreateBody1Rel().SetTargets([b1])
    model, report = load_usd(path)
    assert model.joint_names == ["/j0", "/j1", "/j3"]
    assert report.get("/j2", "PhysicsRevoluteJoint").status == Status.IGNORED
    with pytest.raises(wpp.SceneError, match="strict mode: 1 authored item"):
        load_usd(path, strict=True)
    UsdPhysics.Joint(st.GetPrimAtPath("/j3")).CreateExcludeFromArticulationAttr(True)
    st.Save()
    model, report = load_usd(path)
    assert model.joint_names == ["/j0", "/j1", "/j2"]
    assert report.get("/j3", "PhysicsRevoluteJoint").status == Status.IGNORED


# -- instancing, filtering -------------------------------------------------------------------
def test_instanced_colliders(tmp_path):
    """Two bodies each reference an instanceable prototype holding a 0.2 m cube collider: two
    boxes of 8 kg (1000 kg/m^3 x 0.008 m^3), one per body, found through the instance proxies.
    A collider on an `over` without a `def` is reported, not simulated."""
    st, path = _stage(tmp_path)
    proto = st.CreateClassPrim("/Proto")
    c = UsdGeom.Cube.Define(st, "/Proto/box")
    c.GetSizeAttr().Set(0.2)
    UsdPhysics.CollisionAPI.Apply(c.GetPrim())
    del proto
    for k in range(2):
        _body(st, f"/b{k}", (k, 0, 1))
        inst = st.DefinePrim(f"/b{k}/geo", "Xform")
        inst.GetReferences().AddInternalReference("/Proto")
        inst.SetInstanceable(True)
    ghost = st.OverridePrim("/ghost")  # an `over` with no `def`: not part of the scene
    UsdPhysics.CollisionAPI.Apply(ghost)
    model, report = load_usd(path)
    assert report.get("/ghost", "PhysicsCollisionAPI").status == Status.IGNORED
    assert "`over` with no `def`" in report.get("/ghost", "PhysicsCollisionAPI").detail
    assert [s.body for s in model.shapes] == [0, 1]
    assert [s.name for s in model.shapes] == ["/b0/geo/box", "/b1/geo/box"]
    np.testing.assert_allclose(model.body_mass.numpy()[0], [8.0, 8.0], rtol=F32)
    np.testing.assert_allclose(model.shapes[1].size, [0.1, 0.1, 0.1])


def test_filtered_pairs_and_collision_groups(tmp_path):
    """Four spheres on four bodies: FilteredPairsAPI on /a targets /b; group g1 {c} filters g2 {d}:
    of the 6 body pairs a-b and c-d go. A group with invertFilteredGroups and no filtered groups
    (/g3 {a}) then keeps a from everything: only b-c, b-d remain (c-d filtered)."""
    st, path = _stage(tmp_path)
    for k, n in enumerate("abcd"):
        _body(st, f"/{n}", (k, 0, 1))
        _collider(UsdGeom.Sphere, st, f"/{n}/s", radius=0.1)
    UsdPhysics.FilteredPairsAPI.Apply(st.GetPrimAtPath("/a")).CreateFilteredPairsRel().SetTargets(["/b"])
    g1 = UsdPhysics.CollisionGroup.Define(st, "/g1")
    g2 = UsdPhysics.CollisionGroup.Define(st, "/g2")
    g1.GetCollidersCollectionAPI().CreateIncludesRel().SetTargets(["/c"])
    g2.GetCollidersCollectionAPI().CreateIncludesRel().SetTargets(["/d"])
    g1.CreateFilteredGroupsRel().SetTargets(["/g2"])
    st.Save()

    def body_pairs(model):
        return sorted(
            "".join(
                sorted(model.body_names[model.shapes[i].body][1] + model.body_names[model.shapes[k].body][1])
            )
            for i, k in model.shape_pairs
        )

    model, report = load_usd(path)
    assert body_pairs(model) == ["ac", "ad", "bc", "bd"]
    assert report.get("/a", "physics:filteredPairs").status == Status.HONOURED
    g3 = UsdPhysics.CollisionGroup.Define(st, "/g3")
    g3.GetCollidersCollectionAPI().CreateIncludesRel().SetTargets(["/a"])
    g3.CreateInvertFilteredGroupsAttr(True)
    st.Save()
    model, _ = load_usd(path)
    assert body_pairs(model) == ["bc", "bd"]


# -- conformance report ----------------------------------------------------------------------
def test_unsupported_attributes_are_reported_ignored_and_strict_fails(tmp_path, capsys):
    """Attributes the importer does not simulate appear as IGNORED (PhysX and Newton schemas,
    custom physics attributes, break forces, drive max force, a static friction that differs from
    the dynamic one, a distance joint); --strict turns them into one error line."""
    st, path = _stage(tmp_path)
    b = _body(st, "/b", (0, 0, 1))
    p = b.GetPrim()
    p.AddAppliedSchema("PhysxRigidBodyAPI")
    p.CreateAttribute("physxRigidBody:angularDamping", Sdf.ValueTypeNames.Float).Set(0.5)
    p.CreateAttribute("newton:selfCollision", Sdf.ValueTypeNames.Bool).Set(True)
    c = _collider(UsdGeom.Sphere, st, "/b/s", radius=0.1)
    mat = UsdShade.Material.Define(st, "/mat")
    mapi = UsdPhysics.MaterialAPI.Apply(mat.GetPrim())
    mapi.CreateStaticFrictionAttr(0.9)
    mapi.CreateDynamicFrictionAttr(0.5)
    UsdShade.MaterialBindingAPI.Apply(c.GetPrim()).Bind(mat, UsdShade.Tokens.weakerThanDescendants, "physics")
    j = UsdPhysics.RevoluteJoint.Define(st, "/j")
    j.CreateBody1Rel().SetTargets(["/b"])
    j.CreateBreakForceAttr(100.0)
    UsdPhysics.DriveAPI.Apply(j.GetPrim(), "angular").CreateMaxForceAttr(10.0)
    dj = UsdPhysics.DistanceJoint.Define(st, "/dist")
    dj.CreateBody1Rel().SetTargets(["/b"])
    st.Save()
    model, report = load_usd(path)
    ignored = {(e.source, e.name) for e in report.of(Status.IGNORED)}
    for item in [
        ("/b", "PhysxRigidBodyAPI"),
        ("/b", "physxRigidBody:angularDamping"),
        ("/b", "newton:selfCollision"),
        ("/mat", "physics:staticFriction"),
        ("/j", "physics:breakForce"),
        ("/j", "drive:angular:physics:maxForce"),
        ("/dist", "PhysicsDistanceJoint"),
    ]:
        assert item in ignored, (item, report.lines())
    assert report.get("/mat", "physics:dynamicFriction").status == Status.HONOURED
    assert model.shapes[0].friction == pytest.approx(0.5)
    # Every authored physics item has an entry: count them independently of the importer.
    n_items = 0
    for q in Usd.PrimRange(st.GetPseudoRoot()):
        n_items += sum(a.startswith(("Physics", "Physx")) for a in q.GetPrimTypeInfo().GetAppliedAPISchemas())
        n_items += q.GetTypeName().startswith("Physics")
        n_items += sum(
            1
            for a in q.GetAuthoredProperties()
            if a.GetName().split(":")[0] in ("physics", "physxRigidBody", "newton")
            or ":physics:" in a.GetName()
            or a.GetName() == "material:binding:physics"
        )
    stage_items = sum(1 for e in report if e.source == "/")
    assert len(report) - stage_items == n_items
    with pytest.raises(wpp.SceneError) as e:
        load_usd(path, strict=True)
    assert "\n" not in str(e.value) and "strict mode: 7 authored item(s) ignored" in str(e.value)

    from warpphys.cli import main

    assert main(["inspect", path, "--strict"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("warpphys: error: ") and "strict mode" in err[0]


# -- bad input ------------------------------------------------------------------------------
def test_bad_input_names_prim_and_attribute(tmp_path):
    not_usd = tmp_path / "x.usda"
    not_usd.write_text("hello, I am not USD\n")
    with pytest.raises(wpp.SceneError, match=r"x.usda: not a USD file usd-core can open"):
        load_usd(str(not_usd))
    with pytest.raises(wpp.SceneError, match="scene file not found"):
        load_usd(str(tmp_path / "missing.usda"))

    st, path = _stage(tmp_path, "massless.usda")
    _body(st, "/b")
    st.Save()
    with pytest.raises(
        wpp.SceneError, match=r"prim /b physics:mass: the body has zero mass .* no enabled collider"
    ):
        load_usd(path)

    st, path = _stage(tmp_path, "missing_body.usda")
    _body(st, "/b")
    _collider(UsdGeom.Sphere, st, "/b/s", radius=0.1)
    j = UsdPhysics.RevoluteJoint.Define(st, "/j")
    j.CreateBody0Rel().SetTargets(["/b"])
    j.CreateBody1Rel().SetTargets(["/nope"])
    st.Save()
    with pytest.raises(wpp.SceneError, match=r"prim /j physics:body1: targets /nope, which does not exist"):
        load_usd(path)

    st, path = _stage(tmp_path, "singular.usda")
    p = UsdGeom.Xform.Define(st, "/p")
    p.AddScaleOp().Set(Gf.Vec3f(1, 0, 1))
    _body(st, "/p/b")
    _collider(UsdGeom.Sphere, st, "/p/b/s", radius=0.1)
    st.Save()
    with pytest.raises(
        wpp.SceneError, match=r"prim /p xformOpOrder: the transform is not invertible \(xformOp:scale"
    ):
        load_usd(path)

    st, path = _stage(tmp_path, "ellipsoid.usda")
    _body(st, "/b")
    s = _collider(UsdGeom.Sphere, st, "/b/s", radius=0.1)
    s.AddScaleOp().Set(Gf.Vec3f(1, 2, 1))
    st.Save()
    with pytest.raises(
        wpp.SceneError, match=r"prim /b/s xformOp:scale: sphere collider under a non-uniform scale"
    ):
        load_usd(path)


# -- twins ----------------------------------------------------------------------------------
TWINS = ["pendulum", "cartpole", "box_stack10", "mixed_pile"]


@pytest.mark.parametrize("name", TWINS)
def test_twin_loads_to_the_same_model_and_trajectory(name):
    """scenes/NAME.usda against scenes/NAME.xml: masses, inertias, COMs, initial poses, joint
    frames, axes, limits and shape frames agree within 1e-6 (float32 model arrays; the USD mass
    rules run in float32: ~1e-7 relative); then 100 PGS steps of both agree within 1e-6 (a few
    float32 ulps of the ~1 m coordinates: the float32 model arrays are equal or one ulp apart, so
    the two runs stay together; measured bitwise equal on three twins, 2e-15 on the cart-pole)."""
    mu, report = load_usd(scene_path(f"{name}.usda"))
    mj, _ = wpp.load_mjcf(scene_path(f"{name}.xml"))
    assert not report.of(Status.IGNORED), report.lines()
    assert [n.rsplit("/", 1)[-1] for n in mu.body_names] == mj.body_names
    assert mu.joint_type_np.tolist() == mj.joint_type_np.tolist()
    m_u, m_j = mu.body_mass.numpy(), mj.body_mass.numpy()
    np.testing.assert_allclose(m_u, m_j, rtol=1e-6)
    np.testing.assert_allclose(
        mu.body_inertia.numpy(), mj.body_inertia.numpy(), atol=1e-6 * np.abs(mj.body_inertia.numpy()).max()
    )
    np.testing.assert_allclose(mu.body_com.numpy(), mj.body_com.numpy(), atol=1e-6)
    np.testing.assert_allclose(mu.body_q0, mj.body_q0, atol=1e-6)
    for k in ("joint_X_p", "joint_X_c", "joint_axis", "joint_lower", "joint_upper"):
        np.testing.assert_allclose(
            getattr(mu.arrays, k).numpy(), getattr(mj.arrays, k).numpy(), atol=1e-6, err_msg=k
        )
    # MJCF joint damping is a USD drive's damping (target_kd toward a zero target velocity).
    np.testing.assert_allclose(
        mu.arrays.joint_damping.numpy() + mu.arrays.joint_target_kd.numpy(),
        mj.arrays.joint_damping.numpy() + mj.arrays.joint_target_kd.numpy(),
        atol=1e-7,
    )
    assert len(mu.shapes) == len(mj.shapes)
    for su, sj in zip(mu.shapes, mj.shapes):
        assert su.type == sj.type and su.body == sj.body
        assert su.friction == pytest.approx(sj.friction) and su.restitution == sj.restitution
        if su.type == wpp.ShapeType.HULL:
            # MuJoCo re-centres a mesh geom; compare the vertices in the body frame.
            vu = su.vertices @ _rot(su.quat).T + su.pos
            vj = sj.vertices @ _rot(sj.quat).T + sj.pos
            np.testing.assert_allclose(np.sort(vu, axis=0), np.sort(vj, axis=0), atol=1e-6)
            continue
        np.testing.assert_allclose(su.pos, sj.pos, atol=1e-6)
        # MuJoCo may turn a symmetric shape by 180 degrees (fromto): compare axes up to sign.
        np.testing.assert_allclose(np.abs(_rot(su.quat).T @ _rot(sj.quat)), np.eye(3), atol=1e-6)
        if su.type != wpp.ShapeType.PLANE:
            np.testing.assert_allclose(su.size, sj.size, atol=1e-7)
    assert sorted(map(tuple, mu.shape_pairs.tolist())) == sorted(map(tuple, mj.shape_pairs.tolist()))
    traj = []
    for model in (mu, mj):
        solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.PGS))
        state, control = model.state(), model.control()
        solver.step(state, state, control, model.timestep, steps=100)
        solver.check()
        traj.append(state.body_q.numpy().copy())
    moved = np.abs(traj[1] - mj.body_q0[None]).max()
    assert moved > 1e-3  # the scene does something in 0.2 s
    np.testing.assert_allclose(traj[0], traj[1], atol=1e-6)


# -- Newton's example assets ------------------------------------------------------------------
def _newton_assets():
    try:
        import newton
    except ImportError:
        return []
    return sorted(glob.glob(os.path.join(os.path.dirname(newton.__file__), "examples", "assets", "*.usd*")))


@pytest.mark.skipif(not _newton_assets(), reason="newton package (its example assets) not installed")
@pytest.mark.parametrize("path", _newton_assets(), ids=os.path.basename)
def test_newton_example_assets_load_or_fail_clearly(path):
    """Each asset loads, or fails with one SceneError line naming the file; a loaded asset's
    joint frames coincide at the authored pose (parent side and child side within 1e-5 m), which
    checks localPos0/1 under scaled bodies, and every body has a positive mass."""
    try:
        b, report = builder_from_usd(path)
    except wpp.SceneError as e:
        assert path in str(e) and "\n" not in str(e)
        return
    from warpphys.builder import xform_mul

    for j in b.joints:
        if j.type == wpp.JointType.FREE:
            continue
        wp_ = xform_mul((b.bodies[j.parent].pos, b.bodies[j.parent].quat), j.X_p) if j.parent >= 0 else j.X_p
        wc = xform_mul((b.bodies[j.child].pos, b.bodies[j.child].quat), j.X_c)
        assert np.linalg.norm(wp_[0] - wc[0]) < 1e-5, j.name
    assert all(x.static or x.mass > 0 for x in b.bodies)
    assert len(report) > 0
    b.finalize(1, "cpu")


# MJCF twin of Newton's examples/assets/cartpole.usda, every value read off the USD file:
#   rail   PhysicsFixedJoint rootJoint (body1 only: fixed to the world) -> a body without joint;
#          Cube size 1 under xformOp:scale (0.03, 8, 0.03) -> box half extents (0.015, 4, 0.015).
#   cart   xformOp:translate (0, 0, 0), scale (0.2, 0.25, 0.2) on the body, Cube size 1 ->
#          half extents (0.1, 0.125, 0.1); physics:mass 1, physics:diagonalInertia
#          (0.0085, 0.0067, 0.0085), principalAxes identity; railCartJoint: Prismatic axis "Y",
#          limits [-4, 4] (metersPerUnit 1), frames at the bodies' origins.
#   pole1  translate (0.11, 0, 0.5), scale (0.04, 0.06, 1) -> half extents (0.02, 0.03, 0.5);
#          mass 0.25, diagonalInertia (0.0209, 0.0209, 0.0001), centerOfMass 0; cartPoleJoint:
#          Revolute axis "X", localPos0 (0.55, 0, 0) in the cart's scaled space = (0.11, 0, 0) m,
#          localPos1 (0, 0, -0.5) in pole1's = (0, 0, -0.5) m: the hinge at (0.11, 0, 0).
#   pole2  translate (0.11, 0, 1.5), same scale, mass and inertia; polePoleJoint: Revolute "X",
#          localPos0 (0, 0, 0.5) in pole1, localPos1 (0, 0, -0.5) in pole2: hinge at (0.11, 0, 1).
#   gravity (0, 0, -9.81) from the PhysicsScene; dt: warpphys's default 2 ms (USD has none).
# Contacts are off in the twin: the poles swing in the y-z plane at x = 0.09 .. 0.13 m, clear of
# the rail (|x| <= 0.015) and of the cart's x range (+-0.1) above z = 1 (pole2), so the USD model's
# candidate pairs (pole-rail, pole2-cart) never touch either.
NEWTON_CARTPOLE_TWIN = """<mujoco model="newton_cartpole_twin">
  <option timestep="0.002" gravity="0 0 -9.81"/>
  <default><geom contype="0" conaffinity="0"/></default>
  <worldbody>
    <body name="rail"><geom type="box" size="0.015 4 0.015"/></body>
    <body name="cart">
      <joint name="railCartJoint" type="slide" axis="0 1 0" range="-4 4"/>
      <inertial pos="0 0 0" mass="1" diaginertia="0.0085 0.0067 0.0085"/>
      <geom type="box" size="0.1 0.125 0.1"/>
      <body name="pole1" pos="0.11 0 0.5">
        <joint name="cartPoleJoint" type="hinge" axis="1 0 0" pos="0 0 -0.5"/>
        <inertial pos="0 0 0" mass="0.25" diaginertia="0.0209 0.0209 0.0001"/>
        <geom type="box" size="0.02 0.03 0.5"/>
        <body name="pole2" pos="0 0 1">
          <joint name="polePoleJoint" type="hinge" axis="1 0 0" pos="0 0 -0.5"/>
          <inertial pos="0 0 0" mass="0.25" diaginertia="0.0209 0.0209 0.0001"/>
          <geom type="box" size="0.02 0.03 0.5"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def _newton_cartpole():
    return next((p for p in _newton_assets() if os.path.basename(p) == "cartpole.usda"), None)


@pytest.mark.skipif(_newton_cartpole() is None, reason="newton package (its cartpole.usda) not installed")
def test_newton_cartpole_swings_as_its_mjcf_twin_in_mujoco(tmp_path):
    """Newton's cartpole.usda in warpphys (PGS) against its MJCF twin above stepped by MuJoCo,
    from one perturbed start (seeded noise on the three joints), 1 s: the model values agree
    within 1e-6 and the COM paths within the oracle tolerance of tests/test_oracle_mujoco.py,
    2 e_mj + 1e-4 m, e_mj being MuJoCo's own Euler error against its RK4 at dt / 10."""
    import mujoco

    from warpphys.diagnostics import body_com
    from warpphys.oracle import mj_body_q, mj_body_qd, perturbed_start, reference_model, write_state

    twin = tmp_path / "newton_cartpole_twin.xml"
    twin.write_text(NEWTON_CARTPOLE_TWIN)
    model, _ = load_usd(_newton_cartpole())
    mjm = mujoco.MjModel.from_xml_path(str(twin))
    assert model.body_names == ["/cartPole/rail", "/cartPole/cart", "/cartPole/pole1", "/cartPole/pole2"]
    assert model.body_static.tolist() == [True, False, False, False]
    np.testing.assert_allclose(model.body_mass.numpy()[0, 1:], mjm.body_mass[2:], rtol=1e-6)
    np.testing.assert_allclose(
        np.diagonal(model.body_inertia.numpy()[0, 1:], axis1=1, axis2=2), mjm.body_inertia[2:], rtol=1e-6
    )
    d = mujoco.MjData(mjm)
    mujoco.mj_kinematics(mjm, d)
    np.testing.assert_allclose(model.body_q0, mj_body_q(mjm, d), atol=1e-6)
    np.testing.assert_allclose([s.size for s in model.shapes], mjm.geom_size, atol=1e-7)

    dt = mjm.opt.timestep
    d = perturbed_start(mjm, seed=2)
    ref_m = reference_model(str(twin), dt, refine=10)
    ref = mujoco.MjData(ref_m)
    ref.qpos[:], ref.qvel[:] = d.qpos, d.qvel
    state, control = model.state(), model.control()
    write_state(state, 0, mj_body_q(mjm, d), mj_body_qd(mjm, d))
    solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.PGS))
    e_mj = e_ours = swing = 0.0
    for _ in range(int(round(1.0 / dt))):
        mujoco.mj_step(mjm, d)
        for _ in range(10):
            mujoco.mj_step(ref_m, ref)
        mujoco.mj_kinematics(mjm, d)
        mujoco.mj_kinematics(ref_m, ref)
        solver.step(state, state, control, dt)
        x = body_com(model, state)[0]
        e_mj = max(e_mj, np.abs(d.xipos[1:] - ref.xipos[1:]).max())
        e_ours = max(e_ours, np.abs(x - d.xipos[1:]).max())
        swing = max(swing, abs(d.qpos[2]))
    solver.check()
    assert swing > 0.1  # the poles do swing (rad)
    assert e_ours <= 2.0 * e_mj + 1e-4, (e_ours, e_mj, swing)


# -- reduced coordinates (warpphys.usd_articulation) ------------------------------------------
from warpphys.usd import Coordinates  # noqa: E402
from warpphys.usd_articulation import _rot as _axis_rot  # noqa: E402
from warpphys.usd_articulation import compile_usd, decompose  # noqa: E402


def _reduced_run(model, steps, chunk=50):
    """joint_q (steps // chunk + 1, W, nq) and body_q of the reduced solver every ``chunk`` steps."""
    solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED))
    state, control = model.state(), model.control()
    jq, bq = [state.joint_q.numpy().copy()], [state.body_q.numpy().copy()]
    for _ in range(steps // chunk):
        solver.step(state, state, control, model.timestep, steps=chunk)
        jq.append(state.joint_q.numpy().copy())
        bq.append(state.body_q.numpy().copy())
    solver.check()
    return np.array(jq), np.array(bq)


def test_decompose_inverts_every_hinge_sequence():
    """decompose(R_a(q0) R_b(q1) [R_c(q2)], order) returns q for every ordered choice of 1-3 axes
    (angles within +-80 deg, away from the gimbal lock at 90): exact up to double rounding."""
    import itertools

    rng = np.random.default_rng(3)
    for n in (1, 2, 3):
        for order in itertools.permutations(range(3), n):
            q = rng.uniform(-1.4, 1.4, n)
            R = np.eye(3)
            for k, a in zip(order, q):
                R = R @ _axis_rot(k, a)
            np.testing.assert_allclose(decompose(R, list(order)), q, atol=1e-12, err_msg=str(order))


@pytest.mark.parametrize("name", ["pendulum", "cartpole"])
def test_twin_reduced_trajectory_matches_the_mjcf_twin(name):
    """scenes/NAME.usda compiled through MuJoCo (Coordinates.REDUCED) against scenes/NAME.xml,
    both in the reduced solver for 1 s (500 steps of 2 ms): the same tree (nq, nv, joint types)
    and joint_q within 1e-6 (rad / m). Where it comes from: the USD masses and inertias pass
    through usd-core's float32 mass rules (~1e-7 relative, test above), and a 1e-7 relative change
    of the pendulum's inertia moves its phase by ~1e-7 x the ~3 rad travelled; the rest is float32
    rounding of the two runs. Measured: 4.5e-8 on joint_q, 6e-8 on body_q (float32 ulps of ~1 rad
    and ~1 m); the 1e-6 bound leaves 15x for other platforms' rounding."""
    mu, report = load_usd(scene_path(f"{name}.usda"), coordinates=Coordinates.REDUCED)
    mj, _ = wpp.load_mjcf(scene_path(f"{name}.xml"))
    assert not report.of(Status.IGNORED), report.lines()
    assert [n.rsplit("/", 1)[-1] for n in mu.body_names] == mj.body_names
    assert (mu.tree.nq, mu.tree.nv, mu.tree.nu) == (mj.tree.nq, mj.tree.nv, mj.tree.nu)
    np.testing.assert_allclose(mu.tree.q0, mj.tree.q0, atol=1e-7)
    ju, bu = _reduced_run(mu, 500)
    jm, bm = _reduced_run(mj, 500)
    assert np.abs(jm[-1] - jm[0]).max() > 0.05  # it swings (rad or m)
    print(name, "max |joint_q USD - MJCF|", np.abs(ju - jm).max(), "body_q", np.abs(bu - bm).max())
    np.testing.assert_allclose(ju, jm, atol=1e-6)
    np.testing.assert_allclose(bu, bm, atol=1e-6)


def _quatf(R):
    from warpphys.usd import _matrix_to_quat

    x, y, z, w = _matrix_to_quat(R)
    return Gf.Quatf(float(w), float(x), float(y), float(z))


# A universal joint: a 0.1 x 0.2 x 1 m box (1000 kg/m^3: 20 kg, COM 0.5 m below the joint)
# hanging from the world at (0, 0, 1) by a D6 joint whose frame is turned 30 deg about z;
# translations and rotZ locked, rotX limited to [-80, 70] deg (never reached: the swing stays
# within 0.5 rad), a drive on rotY (1 N m/deg = 57.3 N m/rad, 0.1 N m s/deg, target 10 deg),
# started at rotX = 0.3 rad, rotY = -0.2 rad through the link's authored orientation.
UNIVERSAL_TWIN = """<mujoco model="universal_twin">
  <compiler angle="radian"/>
  <option timestep="0.002" gravity="0 0 -9.81"/>
  <worldbody>
    <body name="link" pos="0 0 1" euler="0 0 0.5235987755982988">
      <joint name="rotX" type="hinge" axis="1 0 0" limited="true" range="-1.3962634015954636 1.2217304763960306"/>
      <joint name="rotY" type="hinge" axis="0 1 0" damping="5.729577951308232"/>
      <inertial pos="0 0 -0.5" mass="20" diaginertia="1.7333333333 1.6833333333 0.0833333333"/>
    </body>
  </worldbody>
  <actuator><position joint="rotY" kp="57.29577951308232"/></actuator>
  <keyframe><key qpos="0.3 -0.2" ctrl="0.17453292519943295"/></keyframe>
</mujoco>
"""


def _universal_stage(tmp_path, flipped: bool):
    """The universal-joint pendulum above; ``flipped`` authors the same joint from the link's
    side (body0 = the link, body1 = the world): its transform is the inverse, so its axes are
    listed rotY first, the limit is [-70, 80] deg and the target -10 deg."""
    st, path = _stage(tmp_path, "universal_flipped.usda" if flipped else "universal.usda")
    Rz = _axis_rot(2, math.pi / 6)
    x = _body(st, "/link", (0, 0, 1))
    x.AddOrientOp().Set(_quatf(Rz @ _axis_rot(0, 0.3) @ _axis_rot(1, -0.2)))
    c = _collider(UsdGeom.Cube, st, "/link/box", size=1.0)
    c.AddTranslateOp().Set(Gf.Vec3d(0, 0, -0.5))
    c.AddScaleOp().Set(Gf.Vec3f(0.1, 0.2, 1.0))
    j = UsdPhysics.Joint.Define(st, "/joint")
    world, link = (1, 0) if flipped else (0, 1)
    getattr(j, f"CreateBody{link}Rel")().SetTargets(["/link"])
    getattr(j, f"CreateLocalPos{world}Attr")(Gf.Vec3f(0, 0, 1))
    getattr(j, f"CreateLocalRot{world}Attr")(_quatf(Rz))
    getattr(j, f"CreateLocalPos{link}Attr")(Gf.Vec3f(0, 0, 0))
    getattr(j, f"CreateLocalRot{link}Attr")(Gf.Quatf(1, 0, 0, 0))
    prim = j.GetPrim()

    def limit(ax, lo, hi):
        lim = UsdPhysics.LimitAPI.Apply(prim, ax)
        lim.CreateLowAttr(lo)
        lim.CreateHighAttr(hi)

    def drive(sign):
        d = UsdPhysics.DriveAPI.Apply(prim, "rotY")
        d.CreateStiffnessAttr(1.0)
        d.CreateDampingAttr(0.1)
        d.CreateTargetPositionAttr(sign * 10.0)

    for ax in ("transX", "transY", "transZ", "rotZ"):
        limit(ax, 1.0, -1.0)
    if flipped:
        drive(-1.0)  # rotY first: the inverse transform R_y(-b) R_x(-a)
        limit("rotX", -70.0, 80.0)
    else:
        limit("rotX", -80.0, 70.0)
        drive(1.0)
    st.Save()
    return path


def test_d6_universal_joint_swings_as_a_two_hinge_mjcf_twin_in_mujoco(tmp_path):
    """A D6 joint with two open rotations (the universal joint above) in the reduced solver
    against UNIVERSAL_TWIN (two hinges, written by hand from the USD values) stepped by MuJoCo for
    1 s from the same start: joint angles within 3e-6 rad. Both integrate the same equations with
    semi-implicit Euler at 2 ms (joint damping implicit, the position gain explicit in both: omega
    dt = 0.006); the difference is float32 rounding (~1e-7 a step) and the float32 inertia of the
    USD mass rules: measured 1.8e-7; 3e-6 leaves 15x. The same joint authored from the other side
    (flipped) compiles to the same MuJoCo joints and runs the same trajectory within 1e-6."""
    import mujoco

    path = _universal_stage(tmp_path, False)
    m, imp = compile_usd(path)
    assert [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, k) for k in range(m.njnt)] == [
        "/joint:rotX", "/joint:rotY"]
    assert imp.report.get("/joint", "PhysicsJoint").status == Status.CONVERTED
    assert imp.report.get("/joint", "limit:rotX:physics:low").status == Status.CONVERTED
    assert imp.report.get("/joint", "drive:rotY:physics:stiffness").status == Status.HONOURED
    assert not imp.report.of(Status.IGNORED), imp.report.lines()
    twin = mujoco.MjModel.from_xml_string(UNIVERSAL_TWIN)
    np.testing.assert_allclose(m.jnt_range, twin.jnt_range, atol=1e-6)
    np.testing.assert_allclose(m.jnt_axis, twin.jnt_axis, atol=1e-7)
    np.testing.assert_allclose(m.body_mass, twin.body_mass, rtol=F32)
    np.testing.assert_allclose(m.key_qpos[0], twin.key_qpos[0], atol=1e-6)

    model, _ = load_usd(path, world_count=2, coordinates=Coordinates.REDUCED)
    assert model.tree.actuator_names == ["/joint:rotY"]
    ours, _ = _reduced_run(model, 500)
    d = mujoco.MjData(twin)
    mujoco.mj_resetDataKeyframe(twin, d, 0)
    ref = [d.qpos.copy()]
    for _ in range(10):
        for _ in range(50):
            mujoco.mj_step(twin, d)
        ref.append(d.qpos.copy())
    ref = np.array(ref)
    assert np.ptp(ref[:, 0]) > 0.3 and np.ptp(ref[:, 1]) > 0.2  # both axes swing
    assert np.abs(ref[:, 0]).max() < 1.2  # the rotX limit is never reached
    err = np.abs(ours[:, 0] - ref).max()
    print("universal: max |q - q_MuJoCo|", err)
    assert err < 3e-6
    # The flipped authoring: the same model, the same motion.
    flipped = _universal_stage(tmp_path, True)
    mf, impf = compile_usd(flipped)
    np.testing.assert_allclose(mf.jnt_range, m.jnt_range, atol=1e-6)
    np.testing.assert_allclose(mf.jnt_axis, m.jnt_axis, atol=1e-7)
    np.testing.assert_allclose(mf.actuator_biasprm, m.actuator_biasprm, atol=1e-5)
    np.testing.assert_allclose(mf.key_qpos, m.key_qpos, atol=1e-6)
    assert impf.report.get("/joint", "physics:body0").status == Status.CONVERTED
    model_f, _ = load_usd(flipped, world_count=2, coordinates=Coordinates.REDUCED)
    ours_f, _ = _reduced_run(model_f, 500)
    np.testing.assert_allclose(ours_f, ours, atol=1e-6)
    # The maximal path has no such joint: one line naming it and the way out.
    with pytest.raises(wpp.SceneError, match=r"prim /joint PhysicsLimitAPI: D6 joint .*--solver reduced"):
        load_usd(path)


def _newton_asset(name):
    return next((p for p in _newton_assets() if os.path.basename(p) == name), None)


# (asset, hinge joints, drives): Newton's humanoid has 2- and 3-rotation D6 joints (hips, waist,
# ankles, shoulders) beside its revolute knees, elbows and abdomen; the ant revolute hips and
# ankles only.
NEWTON_ARTICULATIONS = [("humanoid.usda", 21, 16), ("ant.usda", 8, 8)]


@pytest.mark.parametrize("name,hinges,drives", NEWTON_ARTICULATIONS)
def test_newton_articulation_runs_reduced_as_mujoco_steps_its_compiled_model(name, hinges, drives):
    """Newton's humanoid.usda / ant.usda in reduced coordinates: a floating base plus one MuJoCo
    hinge per open rotation, one actuator per drive; the keyframe's forward kinematics puts every
    body at its authored pose within 1e-4 (m, quaternion components): the humanoid's abdomen_x
    frames are 3.3e-5 rad apart at the authored pose (reported as converted), which moves the
    bodies below it by 3.1e-5 m (measured; the ant: 6e-8). Then 0.4 s of the reduced solver against
    MuJoCo stepping the compiled model (MuJoCo as the oracle on the same model; the assets have no
    ground, so they fall and nothing touches): qpos within 2e-5, float32 rounding over 200 steps
    (measured 1.0e-6 humanoid, 4.7e-7 ant; 20x margin)."""
    import mujoco

    from warpphys.tree import joint_q_to_qpos

    path = _newton_asset(name)
    if path is None:
        pytest.skip(f"newton package (its {name}) not installed")
    m, imp = compile_usd(path)
    assert m.nu == drives and sum(int(t) == 3 for t in m.jnt_type) == hinges
    assert int(m.jnt_type[0]) == 0 and m.nq == 7 + hinges  # the floating base
    # The ant authors physxJoint:armature = 0.01 on every joint (PhysX's armature is MuJoCo's).
    np.testing.assert_allclose(m.dof_armature[6:], 0.01 if name == "ant.usda" else 0.0, rtol=1e-6)
    model, report = load_usd(path, world_count=2, coordinates=Coordinates.REDUCED)
    assert model.tree.nq == m.nq and model.tree.nu == drives
    assert model.maximal_unsupported or name == "ant.usda"
    # Every UsdPhysics item is simulated (honoured or converted); what is ignored is other schemas'
    # (PhysX, Warp, MuJoCo's) or custom attributes in the physics namespace.
    from warpphys.usd import _schema_family

    for e in report.of(Status.IGNORED):
        assert _schema_family(e.name) != "UsdPhysics" or "custom attribute" in e.detail, e.line()
    authored = {x.name: np.concatenate([x.pos, x.quat]) for x in imp.b.bodies}
    for k, bn in enumerate(model.body_names):
        a, q0 = authored[bn], model.body_q0[k]
        assert np.abs(a[:3] - q0[:3]).max() < 1e-4, bn
        assert min(np.abs(a[3:] - q0[3:]).max(), np.abs(a[3:] + q0[3:]).max()) < 1e-4, bn
    ours, _ = _reduced_run(model, 200)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    ref = [d.qpos.copy()]
    ncon = 0
    if name == "humanoid.usda":
        assert report.get("/nv_humanoid/joints/abdomen_x", "physics:localRot0").status == Status.CONVERTED
    for _ in range(4):
        for _ in range(50):
            mujoco.mj_step(m, d)
            ncon = max(ncon, d.ncon)
        ref.append(d.qpos.copy())
    assert ncon == 0
    qpos = joint_q_to_qpos(m, ours[:, 0].astype(np.float64))
    assert ref[-1][2] < ref[0][2] - 0.5  # falls (no ground)
    err = np.abs(qpos - np.array(ref)).max()
    print(name, "max |qpos - MuJoCo|", err)
    assert err < 2e-5


def test_reduced_velocity_drive_and_max_force_follow_the_discrete_closed_form(tmp_path):
    """Two 1 kg boxes on prismatic joints along x from the world (gravity along -z does no work
    on them), each with a velocity drive (stiffness 0, damping 2 N s/m, target 1 m/s). The first
    becomes joint damping (implicit) plus an actuator whose bias kd v* pushes it (explicit):
    v_{n+1} (1 + dt kd/m) = v_n + dt kd v*/m, so v_n = v* (1 - r^n) + v_0 r^n, r = 1 / (1 + dt kd/m),
    from its authored initial velocity v_0 = 0.3 m/s (physics:velocity, projected onto the slide).
    The second has maxForce 0.5 N: the whole drive is in the actuator, clamped, so it ramps at
    F/m = 0.5 m/s^2 while kd (v* - v) > F (until v = 0.75 m/s): v_n = n dt F/m. After 250 steps
    of 2 ms both match to 1e-6 m/s (float32 rounding of ~0.5 m/s summed over 250 steps)."""
    st, path = _stage(tmp_path)
    for k, name in enumerate(("free", "clamped")):
        x = _body(st, f"/{name}", (0, 2.0 * k, 1))
        _collider(UsdGeom.Cube, st, f"/{name}/c", size=0.1)  # 1 kg at 1000 kg/m^3
        if name == "free":
            UsdPhysics.RigidBodyAPI(x.GetPrim()).CreateVelocityAttr(Gf.Vec3f(0.3, 0, 0))
        j = UsdPhysics.PrismaticJoint.Define(st, f"/{name}_slide")
        j.CreateBody1Rel().SetTargets([str(x.GetPath())])
        j.CreateAxisAttr("X")
        j.CreateLocalPos0Attr(Gf.Vec3f(0, 2.0 * k, 1))
        d = UsdPhysics.DriveAPI.Apply(j.GetPrim(), "linear")
        d.CreateStiffnessAttr(0.0)
        d.CreateDampingAttr(2.0)
        d.CreateTargetVelocityAttr(1.0)
        if name == "clamped":
            d.CreateMaxForceAttr(0.5)
    st.Save()
    model, report = load_usd(path, coordinates=Coordinates.REDUCED)
    assert model.tree.actuator_names == ["/free_slide", "/clamped_slide"]
    assert report.get("/clamped_slide", "drive:linear:physics:maxForce").status == Status.HONOURED
    np.testing.assert_allclose(model.body_mass.numpy()[0], [1.0, 1.0], rtol=F32)
    solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED))
    state, control = model.state(), model.control()
    dt, n = 0.002, 250
    solver.step(state, state, control, dt, steps=n)
    solver.check()
    v = state.joint_qd.numpy()[0]
    r = 1.0 / (1.0 + dt * 2.0 / 1.0)
    np.testing.assert_allclose(model.tree.qd0, [0.3, 0.0], atol=1e-7)
    np.testing.assert_allclose(v, [1.0 - r**n + 0.3 * r**n, n * dt * 0.5], atol=1e-6)


def test_cli_runs_usd_articulations_in_reduced_coordinates(tmp_path, capsys):
    """`warpphys run` on a USD stage: --solver auto picks reduced for a stage with joints (the
    pendulum twin) and pgs for a pile (box_stack10); Newton's humanoid runs reduced with the npz
    contract (body_names the prim paths, joint_q (T, N, nq)); --solver pgs on it is one error
    line naming the universal joint."""
    import json

    from warpphys.cli import main

    def run(*argv):
        assert main(["run", *argv, "--worlds", "2", "--steps", "10", "--json"]) == 0
        return json.loads(capsys.readouterr().out.strip().splitlines()[-1])

    assert run(scene_path("pendulum.usda"))["solver"] == "reduced"
    assert run(scene_path("pendulum.usda"), "--solver", "pgs")["solver"] == "pgs"
    assert run(scene_path("box_stack10.usda"))["solver"] == "pgs"
    path = _newton_asset("humanoid.usda")
    if path is None:
        pytest.skip("newton package (its humanoid.usda) not installed")
    out = str(tmp_path / "h.npz")
    s = run(path, "--out", out)
    assert s["solver"] == "reduced" and s["bodies"] == 16
    z = np.load(out)
    assert z["body_names"][0] == "/nv_humanoid/torso" and z["joint_q"].shape == (11, 2, 28)
    assert z["body_q"].shape == (11, 2, 16, 7)  # the initial state and each of 10 steps
    assert main(["run", path, "--solver", "pgs", "--steps", "1"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "D6 joint" in err[0] and "--solver reduced" in err[0], err


@pytest.mark.parametrize("flipped", [False, True], ids=["world_body0", "link_body0"])
def test_compiled_d6_joints_reproduce_the_usd_joint_transform(tmp_path, flipped):
    """The MuJoCo joints a D6 compiles to move the link exactly as UsdPhysics defines the joint:
    frame1 = frame0 Trans(t) R_a1(q1) R_a2(q2), t along frame0's open axes, the rotations in the
    authored LimitAPI order (here rotZ then rotX; transY and rotY locked), with turned and offset
    joint frames on both sides. For random coordinates u (USD's), qpos = u (or -u when the link is
    body0 and the joint is inverted); after mj_kinematics, frame0^-1 frame1 equals the transform
    of u within 1e-9 (double rounding)."""
    import mujoco

    st, path = _stage(tmp_path)
    _body(st, "/link", (0.2, 0.1, 0.8))
    _collider(UsdGeom.Sphere, st, "/link/c", radius=0.1)
    Rw, tw = _axis_rot(2, 0.4) @ _axis_rot(0, 0.2), np.array([0.3, -0.2, 1.0])
    Rl, tl = _axis_rot(1, 0.3), np.array([0.1, 0.05, -0.2])
    j = UsdPhysics.Joint.Define(st, "/j")
    wk, lk = (1, 0) if flipped else (0, 1)
    getattr(j, f"CreateBody{lk}Rel")().SetTargets(["/link"])
    getattr(j, f"CreateLocalPos{wk}Attr")(Gf.Vec3f(*tw.tolist()))
    getattr(j, f"CreateLocalRot{wk}Attr")(_quatf(Rw))
    getattr(j, f"CreateLocalPos{lk}Attr")(Gf.Vec3f(*tl.tolist()))
    getattr(j, f"CreateLocalRot{lk}Attr")(_quatf(Rl))
    for ax, lo, hi in (("transY", 1, -1), ("rotY", 1, -1), ("transZ", -0.5, 0.5), ("rotZ", -90, 90),
                       ("rotX", -90, 90)):
        lim = UsdPhysics.LimitAPI.Apply(j.GetPrim(), ax)
        lim.CreateLowAttr(float(lo))
        lim.CreateHighAttr(float(hi))
    st.Save()
    m, _ = compile_usd(path)
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, k) for k in range(m.njnt)]
    order = ["/j:transX", "/j:transZ", "/j:rotZ", "/j:rotX"]
    assert names == (order[::-1] if flipped else order)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(5)
    # Frames as float32 USD attributes hold them: compare against what the stage stores.
    Rw, Rl = (_quat_to_m(j.GetPrim().GetAttribute(f"physics:localRot{k}").Get()) for k in (wk, lk))
    tw, tl = (np.array(j.GetPrim().GetAttribute(f"physics:localPos{k}").Get(), np.float64) for k in (wk, lk))
    for _ in range(5):
        u = dict(zip(order, rng.uniform(-0.8, 0.8, 4)))
        for n, v in u.items():
            d.qpos[m.jnt_qposadr[names.index(n)]] = -v if flipped else v
        mujoco.mj_kinematics(m, d)
        Rb, tb = d.xmat[1].reshape(3, 3), d.xpos[1]
        fw, fl = (Rw, tw), (Rb @ Rl, Rb @ tl + tb)
        (R0, t0), (R1, t1) = (fl, fw) if flipped else (fw, fl)
        RJ, tJ = R0.T @ R1, R0.T @ (t1 - t0)
        np.testing.assert_allclose(tJ, [u["/j:transX"], 0.0, u["/j:transZ"]], atol=1e-9)
        np.testing.assert_allclose(RJ, _axis_rot(2, u["/j:rotZ"]) @ _axis_rot(0, u["/j:rotX"]), atol=1e-9)


def _quat_to_m(q):
    im = q.GetImaginary()
    from warpphys.usd import _quat_to_matrix

    return _quat_to_matrix([im[0], im[1], im[2], q.GetReal()])


@pytest.mark.skipif(not _newton_assets(), reason="newton package (its example assets) not installed")
@pytest.mark.parametrize("path", _newton_assets(), ids=os.path.basename)
def test_newton_example_assets_load_reduced_or_fail_clearly(path):
    """Each of Newton's assets loads in reduced coordinates too (MuJoCo compiles its tree), or
    fails with one SceneError line naming the file; a loaded one has one tree body per rigid body
    and the tree's coordinate count is 7 per floating base plus one per hinge or slide plus 4 per
    ball (MuJoCo's qpos layout)."""
    try:
        model, _ = load_usd(path, coordinates=Coordinates.REDUCED)
    except wpp.SceneError as e:
        assert path in str(e) and "\n" not in str(e)
        return
    stage = Usd.Stage.Open(path)
    pred = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
    rigid = sorted(str(q.GetPath()) for q in Usd.PrimRange(stage.GetPseudoRoot(), pred)
                   if q.HasAPI(UsdPhysics.RigidBodyAPI))
    assert sorted(model.body_names) == rigid
    m, _ = compile_usd(path)
    sizes = {0: 7, 1: 4, 2: 1, 3: 1}
    assert model.tree.nq == sum(sizes[int(t)] for t in m.jnt_type) and m.nbody - 1 == len(rigid)


@pytest.mark.skipif(_newton_cartpole() is None, reason="newton package (its cartpole.usda) not installed")
def test_newton_cartpole_reduced_steps_as_its_mjcf_twin_in_mujoco(tmp_path):
    """Newton's cartpole.usda in reduced coordinates against NEWTON_CARTPOLE_TWIN (written from the
    USD values, above) stepped by MuJoCo, from the perturbed start of the PGS test, 1 s: the same
    coordinates (slide, hinge, hinge) and qpos within 1e-5. The reduced solver steps MuJoCo's
    Euler in float32 (the USD masses and inertias are authored, so equal to float32 rounding);
    measured 7.7e-7 over 500 steps of a double pendulum on a cart (chaotic, so the float32
    difference grows with time; 1e-5 is 13x), where the maximal solver needs 2 e_mj + 1e-4 m."""
    import mujoco

    from warpphys.oracle import perturbed_start
    from warpphys.tree import joint_q_to_qpos, qpos_to_joint_q

    twin = tmp_path / "newton_cartpole_twin.xml"
    twin.write_text(NEWTON_CARTPOLE_TWIN)
    mjm = mujoco.MjModel.from_xml_path(str(twin))
    model, _ = load_usd(_newton_cartpole(), coordinates=Coordinates.REDUCED)
    assert model.tree.joint_names == [
        "/cartPole/railCartJoint", "/cartPole/cartPoleJoint", "/cartPole/polePoleJoint"]
    d = perturbed_start(mjm, seed=2)
    state, control = model.state(), model.control()
    state.joint_q.assign(qpos_to_joint_q(mjm, d.qpos[None]).astype(np.float32))
    state.joint_qd.assign(d.qvel[None].astype(np.float32))
    solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED))
    err = swing = 0.0
    for _ in range(10):
        solver.step(state, state, control, mjm.opt.timestep, steps=50)
        for _ in range(50):
            mujoco.mj_step(mjm, d)
        err = max(err, np.abs(joint_q_to_qpos(mjm, state.joint_q.numpy()[0]) - d.qpos).max())
        swing = max(swing, abs(d.qpos[2]))
    solver.check()
    print("newton cartpole reduced: max |qpos - MuJoCo|", err)
    assert swing > 0.1 and err < 1e-5


@pytest.mark.parametrize("flipped", [False, True], ids=["world_body0", "link_body0"])
def test_spherical_joint_keyframe_puts_the_link_at_its_authored_pose(tmp_path, flipped):
    """A spherical joint with turned frames on both sides and the link authored at an arbitrary
    orientation about the joint point (the joint holds: frames' origins coincide) compiles to a
    MuJoCo ball whose keyframe quaternion reproduces that pose: forward kinematics of keyframe 0
    gives the authored body frame within 1e-6 (float32 USD attributes), from either side."""
    import mujoco

    st, path = _stage(tmp_path)
    Rw, tw = _axis_rot(2, 0.4) @ _axis_rot(0, 0.2), np.array([0.3, -0.2, 1.0])
    Rl, tl = _axis_rot(1, 0.3), np.array([0.0, 0.0, 0.25])
    R_link = _axis_rot(0, 0.7) @ _axis_rot(2, -1.1) @ _axis_rot(1, 0.4)
    # The link's origin such that its joint point (tl in the link) sits on the world's (tw).
    t_link = tw - R_link @ tl
    x = _body(st, "/link", t_link.tolist())
    x.AddOrientOp().Set(_quatf(R_link))
    _collider(UsdGeom.Sphere, st, "/link/c", radius=0.1)
    j = UsdPhysics.SphericalJoint.Define(st, "/ball")
    wk, lk = (1, 0) if flipped else (0, 1)
    getattr(j, f"CreateBody{lk}Rel")().SetTargets(["/link"])
    getattr(j, f"CreateLocalPos{wk}Attr")(Gf.Vec3f(*tw.tolist()))
    getattr(j, f"CreateLocalRot{wk}Attr")(_quatf(Rw))
    getattr(j, f"CreateLocalPos{lk}Attr")(Gf.Vec3f(*tl.tolist()))
    getattr(j, f"CreateLocalRot{lk}Attr")(_quatf(Rl))
    st.Save()
    m, imp = compile_usd(path)
    assert int(m.jnt_type[0]) == 1 and m.nq == 4  # one ball joint
    assert imp.report.get("/ball", "physics:localPos0") is None or imp.report.get(
        "/ball", "physics:localPos0").status == Status.HONOURED  # the authored pose satisfies it
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_kinematics(m, d)
    np.testing.assert_allclose(d.xpos[1], t_link, atol=1e-6)
    np.testing.assert_allclose(d.xmat[1].reshape(3, 3), R_link, atol=1e-6)


def test_reduced_restitution_is_reported_ignored_and_changes_nothing(tmp_path):
    """In reduced coordinates the contacts are MuJoCo's soft contacts, which have no restitution:
    a bound material's restitution is reported IGNORED, so it must change nothing. A ball on a
    vertical slide dropped 0.3 m onto a ground box (impact at sqrt(2 g 0.3) = 2.4 m/s) with
    restitution 0.8 follows, bitwise, the same stage with restitution 0 over 0.6 s (the impact at
    0.25 s and the settling). Before, the importer passed the restitution to the shapes and the
    speculative contact row bounced the ball back at 0.8 of its approach speed."""
    runs = {}
    for e in (0.8, 0.0):
        st, path = _stage(tmp_path, name=f"r{e}.usda")
        UsdPhysics.Scene.Define(st, "/scene")
        g = _collider(UsdGeom.Cube, st, "/ground", size=1.0)
        g.AddTranslateOp().Set(Gf.Vec3d(0, 0, -0.5))
        g.AddScaleOp().Set(Gf.Vec3f(4, 4, 1))
        _body(st, "/b", (0, 0, 0.4))
        c = _collider(UsdGeom.Sphere, st, "/b/s", radius=0.1)
        mat = UsdShade.Material.Define(st, "/mat")
        UsdPhysics.MaterialAPI.Apply(mat.GetPrim()).CreateRestitutionAttr(e)
        for prim in (c.GetPrim(), g.GetPrim()):
            UsdShade.MaterialBindingAPI.Apply(prim).Bind(mat, UsdShade.Tokens.weakerThanDescendants, "physics")
        j = UsdPhysics.PrismaticJoint.Define(st, "/slide")
        j.CreateBody1Rel().SetTargets(["/b"])
        j.CreateAxisAttr("Z")
        j.CreateLocalPos0Attr(Gf.Vec3f(0, 0, 0.4))
        st.Save()
        model, report = load_usd(path, coordinates=Coordinates.REDUCED)
        ignored = {(x.source, x.name) for x in report.of(Status.IGNORED)}
        assert (("/mat", "physics:restitution") in ignored) == (e > 0), report.lines()
        assert not model.arrays.shape_restitution.numpy().any()
        jq, _ = _reduced_run(model, 300, chunk=10)
        runs[e] = jq[:, 0, 0]
    # It fell and came to rest on the ground (q = -0.3 m at contact, sinking a little).
    assert runs[0.0].min() < -0.29 and abs(runs[0.0][-1] + 0.3) < 0.01, runs[0.0]
    np.testing.assert_array_equal(runs[0.8], runs[0.0])
