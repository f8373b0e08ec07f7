"""Recording for viewing: rerun (.rrd read back with rerun's own chunk reader) and USD (reopened
with pxr). Poses are compared with the simulated State / npz values at the logged times, the
scalar plots with hand-computed energies, separations and depths, the drawn shapes with the
model's sizes; bad options give one-line errors."""

import json
import math
import os

import numpy as np
import pytest

import warpphys as wpp
from warpphys import cli
from warpphys.mjcf import load_mjcf
from warpphys.types import ShapeType

from .conftest import scene_path

rr = pytest.importorskip("rerun")
pytest.importorskip("pxr")
from pxr import Gf, Usd, UsdGeom  # noqa: E402
from rerun.chunk import RrdReader  # noqa: E402

from warpphys.record import RerunRecorder, UsdRecorder, hull_mesh  # noqa: E402

G = 9.81


def read_rrd(path):
    """{entity path: {"step": (T,), "sim_time": (T,) [s], component: [per-row values]}} from an
    .rrd, rows of all an entity's temporal chunks in step order; static rows under "static"."""
    out = {}
    for chunk in RrdReader(path).stream().to_chunks():
        rb = chunk.to_record_batch()
        e = out.setdefault(chunk.entity_path, {"static": {}, "rows": []})
        names = [n for n in rb.schema.names if n not in ("rerun.controls.RowId", "log_time")]
        cols = {n: rb.column(n) for n in names}
        if chunk.is_static:
            for n, c in cols.items():
                e["static"][n] = c.to_pylist()[-1]
            continue
        step = cols.pop("step").to_pylist()
        sim = cols.pop("sim_time").cast("int64").to_pylist()
        for i in range(rb.num_rows):
            e["rows"].append((step[i], sim[i] * 1e-9, {n: c[i].as_py() for n, c in cols.items()}))
    for e in out.values():
        e["rows"].sort(key=lambda r: r[0])
    return out


def series(entity, component):
    """(steps, values) of one component over an entity's rows that carry it."""
    rows = [(s, v[component]) for s, _, v in entity["rows"] if v.get(component) is not None]
    return [s for s, _ in rows], [v for _, v in rows]


# -- one CLI run records npz, rrd and usda of the same trajectory --------------------------------
STEPS, EVERY, WORLDS = 40, 10, 3


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("rec")
    paths = {k: str(d / f"run.{k}") for k in ("npz", "rrd", "usda")}
    argv = ["run", scene_path("sphere_pile.xml"), "--worlds", str(WORLDS), "--steps", str(STEPS),
            "--record-every", str(EVERY), "--out", paths["npz"], "--rerun", paths["rrd"],
            "--view-worlds", "2,0", "--usd-out", paths["usda"], "--json"]
    assert cli.main(argv) == 0
    return paths


def test_cli_rrd_poses_equal_the_npz_at_every_logged_step(cli_run, capsys):
    npz = np.load(cli_run["npz"])
    data = read_rrd(cli_run["rrd"])
    names = [str(n) for n in npz["body_names"]]
    for w in (2, 0):
        for b, name in enumerate(names):
            ent = data[f"/world_{w}/{name}"]
            steps, tr = series(ent, "Transform3D:translation")
            _, quat = series(ent, "Transform3D:quaternion")
            # The initial state and every 10th step: the npz frames, one for one.
            assert steps == list(range(0, STEPS + 1, EVERY))
            assert [t for _, t, _ in ent["rows"]] == pytest.approx(npz["time"].tolist(), abs=1e-9)
            # Both are float32 copies of the same State: bitwise equal.
            np.testing.assert_array_equal(np.array(tr)[:, 0], npz["body_q"][:, w, b, :3])
            np.testing.assert_array_equal(np.array(quat)[:, 0], npz["body_q"][:, w, b, 3:])
    # The spheres fall: a test on equal arrays that never moved would prove little.
    assert npz["body_q"][-1, 0, 7, 2] < npz["body_q"][0, 0, 7, 2] - 0.01


def test_cli_rrd_passes_rerun_verify(cli_run):
    # rerun's own loader check (the viewer's code path), when its executable is installed.
    import shutil
    import subprocess
    import sys

    exe = shutil.which("rerun") or shutil.which("rerun", path=os.path.dirname(sys.executable))
    if exe is None:
        pytest.skip("no rerun executable")
    r = subprocess.run([exe, "rrd", "verify", cli_run["rrd"]], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "1 file verified without error" in r.stdout + r.stderr, r.stdout + r.stderr


def test_cli_rrd_has_every_shape_of_the_chosen_worlds_only(cli_run):
    data = read_rrd(cli_run["rrd"])
    model, _ = load_mjcf(scene_path("sphere_pile.xml"), 1, "cpu")
    expect = set()
    for w in (0, 2):
        for s in model.shapes:
            parent = "ground" if s.body < 0 else model.body_names[s.body]
            expect.add(f"/world_{w}/{parent}/{s.name}")
    drawn = {e for e, v in data.items() if any(k.split(":")[0] in ("Ellipsoids3D", "Boxes3D") for k in v["static"])}
    assert drawn == expect
    assert not any(e.startswith("/world_1") or "world_1" in e for e in data)
    for w in (0, 2):
        for s in model.shapes:
            if s.type == ShapeType.SPHERE:
                st = data[f"/world_{w}/{model.body_names[s.body]}/{s.name}"]["static"]
                np.testing.assert_allclose(st["Ellipsoids3D:half_sizes"], [[0.1] * 3], rtol=1e-7)
    plots = {e for e in data if e.startswith("/plots/")}
    assert plots == {f"/plots/{p}/world_{w}" for p in ("energy", "penetration") for w in (0, 2)}


def test_cli_json_reports_the_recording(cli_run, capsys):
    # The module fixture's run printed its summary before this test's capture began: rerun a
    # tiny case and check the fields and that the stepping time is kept apart.
    d = os.path.dirname(cli_run["rrd"])
    argv = ["run", scene_path("sphere_pile.xml"), "--worlds", "2", "--steps", "20", "--record-every", "10",
            "--rerun", os.path.join(d, "j.rrd"), "--json"]
    assert cli.main(argv) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["view_worlds"] == [0] and summary["rerun"].endswith("j.rrd")
    assert summary["record_s"] > 0 and summary["wall_s"] > 0 and summary["steps_per_call"] == 10
    assert read_rrd(summary["rerun"])["/world_0/s0"]["rows"][-1][0] == 20


def test_cli_usd_transforms_equal_the_npz_and_shapes_the_model(cli_run):
    npz = np.load(cli_run["npz"])
    stage = Usd.Stage.Open(cli_run["usda"])
    # USD's own validators (stage metadata, encapsulation, schema types ...) find nothing; on a
    # bare stage the same set reports the missing upAxis, metersPerUnit and defaultPrim.
    from pxr import UsdValidation

    ctx = UsdValidation.ValidationContext(UsdValidation.ValidationRegistry().GetOrLoadAllValidators())
    assert [e.GetMessage() for e in ctx.Validate(stage)] == []
    bare = Usd.Stage.CreateInMemory()
    UsdGeom.Xform.Define(bare, "/A")
    assert {e.GetName() for e in ctx.Validate(bare)} >= {"MissingUpAxisMetadata", "MissingMetersPerUnitMetadata"}
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    # One time code per recorded frame: 1 / (dt * record_every) = 1 / 0.02 s = 50 per second.
    assert stage.GetTimeCodesPerSecond() == pytest.approx(50.0)
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, STEPS / EVERY)
    w = 2  # the first --view-worlds world
    model, _ = load_mjcf(scene_path("sphere_pile.xml"), 1, "cpu")
    for b, name in enumerate(model.body_names):
        prim = stage.GetPrimAtPath(f"/World/{name}")
        x = UsdGeom.Xformable(prim)
        ops = {op.GetOpName(): op for op in x.GetOrderedXformOps()}
        assert list(ops) == ["xformOp:translate", "xformOp:orient"]
        assert ops["xformOp:translate"].GetTimeSamples() == [float(k) for k in range(STEPS // EVERY + 1)]
        for k in range(STEPS // EVERY + 1):
            p = np.array(ops["xformOp:translate"].Get(k))
            q = ops["xformOp:orient"].Get(k)
            np.testing.assert_allclose(p, npz["body_q"][k, w, b, :3], atol=1e-6)
            np.testing.assert_allclose([*q.GetImaginary(), q.GetReal()], npz["body_q"][k, w, b, 3:], atol=1e-6)
            # The sphere prim sits at the body's COM (its local pose is the identity here).
            sphere = stage.GetPrimAtPath(f"/World/{name}/{model.shapes[b + 1].name}")
            m = UsdGeom.Xformable(sphere).ComputeLocalToWorldTransform(k)
            np.testing.assert_allclose(np.array(m.ExtractTranslation()), npz["body_q"][k, w, b, :3], atol=1e-6)
            assert UsdGeom.Sphere(sphere).GetRadiusAttr().Get() == pytest.approx(0.1, abs=1e-9)
    floor = UsdGeom.Plane(stage.GetPrimAtPath("/World/ground/floor"))
    # MJCF plane size 5 5: half extents, so 10 m x 10 m.
    assert (floor.GetWidthAttr().Get(), floor.GetLengthAttr().Get()) == (10.0, 10.0)


# -- Python API: worlds that differ, energy, penetration and joint error plots ---------------------
@pytest.fixture(scope="module")
def sphere_model():
    model, _ = load_mjcf(scene_path("sphere_pile.xml"), 3, "cpu")
    return model


def test_api_logs_each_world_its_own_pose_and_contacts(sphere_model, tmp_path):
    model = sphere_model
    solver = wpp.Solver(model, wpp.SolverConfig())
    state, control = model.state(), model.control()
    q = state.body_q.numpy().copy()
    q[1, 0, 2] = 0.09  # world 1: sphere s0 (r = 0.1 m) 1 cm into the floor
    q[2, :, 0] += 1.0  # world 2: everything shifted 1 m along x
    state.body_q.assign(q)
    path = str(tmp_path / "api.rrd")
    snaps = {}
    with RerunRecorder(model, path, worlds=(1, 2)) as rec:
        rec.log(state, None, 0.0, 0)
        snaps[0] = state.body_q.numpy().copy()
        solver.step(state, state, control, model.timestep, steps=1)
        rec.log(state, solver, model.timestep, 1)
        snaps[1] = state.body_q.numpy().copy()
        contacts = solver.contacts(1)
    data = read_rrd(path)
    for w in (1, 2):
        for b, name in enumerate(model.body_names):
            _, tr = series(data[f"/world_{w}/{name}"], "Transform3D:translation")
            np.testing.assert_array_equal(np.array(tr)[:, 0], [snaps[0][w, b, :3], snaps[1][w, b, :3]])
    # Penetration in world 1: the narrow phase runs on the pose at the start of the step, where
    # s0's depth is r - z = 0.1 - 0.09 = 0.01 m; world 2 only rests its spheres apart (depth <= 0).
    _, pen1 = series(data["/plots/penetration/world_1"], "Scalars:scalars")
    _, pen2 = series(data["/plots/penetration/world_2"], "Scalars:scalars")
    assert pen1 == [pytest.approx([0.01], abs=1e-6)]
    assert pen2 == [[0.0]]
    # The contact points and normals logged are the solver's for that world.
    pts = data["/world_1/contacts"]
    _, p = series(pts, "Points3D:positions")
    np.testing.assert_allclose(np.array(p[-1]), contacts["point"], atol=1e-7)
    _, v = series(data["/world_1/contacts/normals"], "Arrows3D:vectors")
    np.testing.assert_allclose(np.array(v[-1]), contacts["normal"] * 0.05, atol=1e-7)
    # s0 - floor at (x0, y0) of s0; the normal is along z.
    np.testing.assert_allclose(np.abs(contacts["normal"][0]), [0, 0, 1], atol=1e-6)
    assert "/world_0/s0" not in data


def test_energy_plot_equals_the_closed_form_for_a_known_state(sphere_model, tmp_path):
    # Spheres r = 0.1 m of density 1000: m = 4/3 pi r^3 rho = 4.18879 kg, I = 2/5 m r^2. World 0 at
    # rest: E = sum m g z. World 1: s3 also moves with v = (1, -2, 0.5) m/s and w = (3, 0, -4) rad/s:
    # E += 1/2 m |v|^2 + 1/2 I |w|^2.
    model = sphere_model
    state = model.state()
    qd = state.body_qd.numpy().copy()
    qd[1, 3] = [1.0, -2.0, 0.5, 3.0, 0.0, -4.0]
    state.body_qd.assign(qd)
    path = str(tmp_path / "energy.rrd")
    with RerunRecorder(model, path, worlds=(0, 1)) as rec:
        rec.log(state, None, 0.0, 0)
    m = 4.0 / 3.0 * math.pi * 0.1 ** 3 * 1000.0
    z = [0.150, 0.400, 0.650, 0.900, 1.150, 1.400, 1.650, 1.900]
    e0 = m * G * sum(z)
    e1 = e0 + 0.5 * m * (1 + 4 + 0.25) + 0.5 * (0.4 * m * 0.01) * (9 + 16)
    data = read_rrd(path)
    # float32 masses and positions: relative error ~1e-7.
    assert series(data["/plots/energy/world_0"], "Scalars:scalars")[1] == [pytest.approx([e0], rel=1e-6)]
    assert series(data["/plots/energy/world_1"], "Scalars:scalars")[1] == [pytest.approx([e1], rel=1e-6)]


def test_pendulum_energy_and_joint_error_plots(tmp_path):
    # Capsule r = 0.03 m, 1 m long (fromto 0 0 0 to 0 0 -1), density 1000, hinged at (0, 0, 2) and
    # tilted 0.1 rad about y: m = rho (pi r^2 L + 4/3 pi r^3), COM 0.5 m down the axis, so at rest
    # E = m g (2 - 0.5 cos 0.1). World 1's link is moved 3 mm along x and 4 mm along y off its
    # hinge: anchor separation 5 mm, axes still parallel (0 rad).
    from warpphys.diagnostics import joint_errors

    model, _ = load_mjcf(scene_path("pendulum.xml"), 2, "cpu")
    state = model.state()
    q = state.body_q.numpy().copy()
    q[1, 0, :2] += [0.003, 0.004]
    state.body_q.assign(q)
    path = str(tmp_path / "pend.rrd")
    with RerunRecorder(model, path, worlds=(0, 1)) as rec:
        rec.log(state, None, 0.0, 0)
    data = read_rrd(path)
    r = 0.03
    m = 1000.0 * (math.pi * r * r * 1.0 + 4.0 / 3.0 * math.pi * r ** 3)
    e = m * G * (2.0 - 0.5 * math.cos(0.1))
    # 5.7296 deg in the file is 0.1 rad to 5e-7 rad; float32 state: rel 1e-6.
    assert series(data["/plots/energy/world_0"], "Scalars:scalars")[1] == [pytest.approx([e], rel=1e-6)]
    sep = [series(data[f"/plots/joint_error/world_{w}"], "Scalars:scalars")[1][0][0] for w in (0, 1)]
    ang = [series(data[f"/plots/joint_angle_error/world_{w}"], "Scalars:scalars")[1][0][0] for w in (0, 1)]
    assert sep == [pytest.approx(0.0, abs=1e-6), pytest.approx(0.005, abs=1e-6)]
    assert ang == [pytest.approx(0.0, abs=1e-6)] * 2
    # The loop-per-joint diagnostics agree with the vectorized plot.
    ds, da = joint_errors(model, state)
    np.testing.assert_allclose(sep, ds.max(axis=1), atol=1e-9)
    np.testing.assert_allclose(ang, da.max(axis=1), atol=1e-9)
    # The capsule: rerun's runs from its translation along +z, ours is centered on the shape frame.
    cap = data[f"/world_0/link/{model.shapes[0].name}"]["static"]
    h = float(model.shapes[0].size[1])
    assert h == pytest.approx(0.5, abs=1e-6)
    np.testing.assert_allclose(cap["Capsules3D:lengths"], [2 * h], rtol=1e-6)
    np.testing.assert_allclose(cap["Capsules3D:radii"], [r], rtol=1e-6)
    np.testing.assert_allclose(cap["Capsules3D:translations"], [[0, 0, -h]], atol=1e-7)


def test_cartpole_joint_error_counts_only_the_slide_directions_it_locks(tmp_path):
    # Cart on a slider along x with a pole hinged on it. Both bodies moved together by
    # (0.01, 0, 0) (world 1): along the slide axis, so no violation; by (0.01, 0.004, 0.003)
    # (world 2): 5 mm normal to the axis at the slider, none at the hinge (the pole moved along).
    from warpphys.diagnostics import joint_errors

    model, _ = load_mjcf(scene_path("cartpole.xml"), 3, "cpu")
    state = model.state()
    q = state.body_q.numpy().copy()
    q[1, :, :3] += [0.01, 0.0, 0.0]
    q[2, :, :3] += [0.01, 0.004, 0.003]
    state.body_q.assign(q)
    path = str(tmp_path / "cartpole.rrd")
    with RerunRecorder(model, path, worlds=(0, 1, 2)) as rec:
        rec.log(state, None, 0.0, 0)
    data = read_rrd(path)
    sep = [series(data[f"/plots/joint_error/world_{w}"], "Scalars:scalars")[1][0][0] for w in (0, 1, 2)]
    assert sep == [pytest.approx(0.0, abs=1e-6), pytest.approx(0.0, abs=1e-6), pytest.approx(0.005, abs=1e-6)]
    np.testing.assert_allclose(sep, joint_errors(model, state)[0].max(axis=1), atol=1e-9)


# -- every shape type drawn, in rerun and USD, with the model's sizes ---------------------------------
def test_mixed_pile_shapes_in_rerun_and_usd(tmp_path):
    model, _ = load_mjcf(scene_path("mixed_pile.xml"), 2, "cpu")
    types = {s.type for s in model.shapes}
    assert {ShapeType.PLANE, ShapeType.SPHERE, ShapeType.BOX, ShapeType.CAPSULE, ShapeType.CYLINDER,
            ShapeType.HULL} <= types
    state = model.state()
    path, usda = str(tmp_path / "mixed.rrd"), str(tmp_path / "mixed.usda")
    with RerunRecorder(model, path, worlds=(1,)) as rec, UsdRecorder(model, usda, world=1) as usd:
        rec.log(state, None, 0.0, 0)
        usd.log(state, 0.0)
    data = read_rrd(path)
    stage = Usd.Stage.Open(usda)
    plane_half = None
    for k, s in enumerate(model.shapes):
        parent = "ground" if s.body < 0 else model.body_names[s.body]
        st = data[f"/world_1/{parent}/{s.name}"]["static"]
        np.testing.assert_allclose(st["Transform3D:translation"], [s.pos], atol=1e-7)
        prim = stage.GetPrimAtPath(usd.shape_paths[k])
        assert prim.IsValid()
        ops = {op.GetOpName(): op.Get() for op in UsdGeom.Xformable(prim).GetOrderedXformOps()}
        np.testing.assert_allclose(np.array(ops["xformOp:translate"]), s.pos, atol=1e-12)
        r, h = float(s.size[0]), float(s.size[1])
        if s.type == ShapeType.BOX:
            np.testing.assert_allclose(st["Boxes3D:half_sizes"], [s.size], rtol=1e-7)
            assert UsdGeom.Cube(prim).GetSizeAttr().Get() == 2.0
            np.testing.assert_allclose(np.array(ops["xformOp:scale"]), s.size, rtol=1e-12)
        elif s.type == ShapeType.SPHERE:
            np.testing.assert_allclose(st["Ellipsoids3D:half_sizes"], [[r] * 3], rtol=1e-7)
            assert UsdGeom.Sphere(prim).GetRadiusAttr().Get() == pytest.approx(r, rel=1e-12)
        elif s.type in (ShapeType.CAPSULE, ShapeType.CYLINDER):
            kind = "Capsules3D" if s.type == ShapeType.CAPSULE else "Cylinders3D"
            np.testing.assert_allclose(st[f"{kind}:lengths"], [2 * h], rtol=1e-7)
            np.testing.assert_allclose(st[f"{kind}:radii"], [r], rtol=1e-7)
            g = (UsdGeom.Capsule if s.type == ShapeType.CAPSULE else UsdGeom.Cylinder)(prim)
            assert (g.GetRadiusAttr().Get(), g.GetHeightAttr().Get(), g.GetAxisAttr().Get()) == \
                (pytest.approx(r, rel=1e-12), pytest.approx(2 * h, rel=1e-12), "Z")
        elif s.type == ShapeType.PLANE:
            plane_half = st["Boxes3D:half_sizes"][0]
            g = UsdGeom.Plane(prim)
            assert (g.GetWidthAttr().Get(), g.GetLengthAttr().Get()) == (2 * plane_half[0], 2 * plane_half[1])
        elif s.type == ShapeType.HULL:
            verts, faces = hull_mesh(model, k)
            planes = model.arrays.face_plane.numpy()[model.arrays.shape_face_start.numpy()[k]:][:len(faces)]
            # rerun: one copy of each face's loop, fan-triangulated; every drawn vertex lies on
            # its face plane n . x = d (float32 hull data: 1e-6 m).
            pos = np.array(st["Mesh3D:vertex_positions"])
            tri = np.array(st["Mesh3D:triangle_indices"])
            assert len(pos) == sum(len(f) for f in faces) and len(tri) == sum(len(f) - 2 for f in faces)
            start = 0
            for f, pl in zip(faces, planes):
                np.testing.assert_allclose(pos[start:start + len(f)] @ pl[:3], pl[3], atol=1e-6)
                start += len(f)
            # USD: the hull's vertices and loops as they are.
            mesh = UsdGeom.Mesh(prim)
            np.testing.assert_allclose(np.array(mesh.GetPointsAttr().Get()), verts, atol=1e-7)
            assert list(mesh.GetFaceVertexCountsAttr().Get()) == [len(f) for f in faces]
    assert plane_half is not None and plane_half[2] == 0.0
    assert not any("world_0" in e for e in data)


def test_usd_scene_round_trip_puts_every_collider_back_where_the_file_has_it(tmp_path):
    # scenes/mixed_pile.usda imported (body and shape names are prim paths), exported by
    # UsdRecorder at t = 0: each exported shape prim's world transform equals the source
    # collider's (translation, rotation; for cubes the corner +size/2 of either convention, since
    # the source authors size 1 scaled by the full extents and the export size 2 scaled by the
    # half extents). float32 engine poses: 1e-6.
    usd = pytest.importorskip("warpphys.usd")
    model, _ = usd.load_usd(scene_path("mixed_pile.usda"), 2, "cpu")
    out = str(tmp_path / "round.usda")
    with UsdRecorder(model, out, world=1) as rec:
        rec.log(model.state(), 0.0)
    src, dst = Usd.Stage.Open(scene_path("mixed_pile.usda")), Usd.Stage.Open(out)
    for k, s in enumerate(model.shapes):
        # Prim names are the last element of the source path, under /World/{body leaf}.
        leaf = s.name.rsplit("/", 1)[-1]
        assert rec.shape_paths[k].endswith("/" + leaf)
        a_prim, b_prim = src.GetPrimAtPath(s.name), dst.GetPrimAtPath(rec.shape_paths[k])
        assert a_prim.GetTypeName() == b_prim.GetTypeName()
        a = UsdGeom.Xformable(a_prim).ComputeLocalToWorldTransform(0)
        b = UsdGeom.Xformable(b_prim).ComputeLocalToWorldTransform(0)
        np.testing.assert_allclose(np.array(b.ExtractTranslation()), np.array(a.ExtractTranslation()), atol=1e-6)
        if a_prim.GetTypeName() == "Cube":
            ca = a.Transform(Gf.Vec3d(*[UsdGeom.Cube(a_prim).GetSizeAttr().Get() / 2] * 3))
            cb = b.Transform(Gf.Vec3d(*[UsdGeom.Cube(b_prim).GetSizeAttr().Get() / 2] * 3))
            np.testing.assert_allclose(np.array(cb), np.array(ca), atol=1e-6)
        else:
            np.testing.assert_allclose(np.array(b.ExtractRotationMatrix()), np.array(a.ExtractRotationMatrix()),
                                       atol=1e-6)
    assert dst.GetPrimAtPath("/World/box0/geom").IsValid()


# -- bad input: one-line errors, exit status 1 -----------------------------------------------------
def _fails(argv, capsys, *needles):
    assert cli.main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    err = [e for e in err if not e.startswith("Warp CUDA warning")]
    assert len(err) == 1 and err[0].startswith("warpphys: error:"), err
    for n in needles:
        assert n in err[0], err[0]


def test_bad_view_options_are_one_line_errors(tmp_path, capsys, monkeypatch):
    scene = scene_path("sphere_pile.xml")
    base = ["run", scene, "--worlds", "3", "--steps", "10"]
    good = str(tmp_path / "x.rrd")
    _fails(base + ["--rerun", good, "--view-worlds", "0,5"], capsys, "--view-worlds", "world 5", "3 worlds")
    _fails(base + ["--usd-out", str(tmp_path / "x.usda"), "--view-worlds", "3"], capsys, "world 3")
    _fails(base + ["--view-worlds", "1"], capsys, "--view-worlds", "--rerun")
    _fails(base + ["--rerun", str(tmp_path / "missing" / "x.rrd")], capsys, "--rerun", "does not exist")
    (tmp_path / "d.rrd").mkdir()
    _fails(base + ["--rerun", str(tmp_path / "d.rrd")], capsys, "--rerun", "is a directory")
    _fails(base + ["--rerun", str(tmp_path / "x.txt")], capsys, "--rerun", ".rrd")
    _fails(base + ["--usd-out", str(tmp_path / "missing" / "x.usda")], capsys, "--usd-out", "does not exist")
    _fails(base + ["--usd-out", str(tmp_path / "x.obj")], capsys, "--usd-out", ".usda")
    if os.name == "posix" and not __import__("sys").platform.startswith("darwin"):
        monkeypatch.delenv("DISPLAY", raising=False)
        monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
        _fails(base + ["--rerun-spawn"], capsys, "--rerun-spawn", "display")
    assert not os.path.exists(good)  # nothing was written by the failed runs
    # A malformed list is argparse's one line, exit status 2.
    with pytest.raises(SystemExit) as e:
        cli.main(base + ["--rerun", good, "--view-worlds", "0,x"])
    assert e.value.code == 2
    assert "comma-separated world indices" in capsys.readouterr().err
