"""The MJCF conformance report (warpphys.mjcf_report): every element of the compiled model appears
with what the engine does with it; --strict / strict=True turn ignored items into one error line.

Loading builds no kernels, so these tests are quick. Expected values are read off the MJCF text
below (names, gear, ranges in radians) or off MuJoCo's compiled counts (nbody, njnt, ...)."""

import os

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

import warpphys as wpp  # noqa: E402
from warpphys import cli  # noqa: E402
from warpphys.mjcf import DISABLE_POLICY  # noqa: E402
from warpphys.report import Status  # noqa: E402

# Every kind the engine ignores (sensor, camera, light, site, body user data, material, a second
# keyframe, noslip iterations, a condim-6 geom) beside honoured ones (a geom margin)
# (a limited hinge, a motor, a fixed tendon, keyframe 0) and converted ones (a mesh, an elliptic cone).
XML = """<mujoco model="report">
  <compiler angle="radian"/>
  <option cone="elliptic" timestep="0.001" noslip_iterations="3"><flag sensor="disable"/></option>
  <asset>
    <material name="red" rgba="1 0 0 1"/>
    <mesh name="tet" vertex="0 0 0  0.1 0 0  0 0.1 0  0 0 0.1"/>
  </asset>
  <worldbody>
    <light name="lamp" pos="0 0 3"/>
    <camera name="cam0" pos="0 -2 1"/>
    <geom name="floor" type="plane" size="2 2 0.1"/>
    <body name="arm" pos="0 0 1" user="7 8">
      <joint name="hinge" type="hinge" axis="0 1 0" range="-1 0.5" damping="0.1"/>
      <geom name="rod" type="capsule" fromto="0 0 0 0.5 0 0" size="0.05" material="red"/>
      <site name="tip" pos="0.5 0 0"/>
    </body>
    <body name="block" pos="1 0 0.3">
      <freejoint name="float"/>
      <geom name="cube" type="box" size="0.1 0.1 0.1" condim="6" margin="0.01"/>
      <geom name="hull" type="mesh" mesh="tet" pos="0 0 0.2"/>
    </body>
  </worldbody>
  <tendon><fixed name="twice"><joint joint="hinge" coef="2"/></fixed></tendon>
  <actuator><motor name="m0" joint="hinge" gear="2" ctrlrange="-1 1" ctrllimited="true"/></actuator>
  <sensor><jointpos name="angle" joint="hinge"/></sensor>
  <keyframe>
    <key name="home" qpos="0.1  1 0 0.3 1 0 0 0"/>
    <key name="other" qpos="0.3  1 0 0.3 1 0 0 0"/>
  </keyframe>
</mujoco>
"""


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    import warp as wp

    wp.init()  # Warp's start-up lines are printed now, not inside a captured CLI call
    path = str(tmp_path_factory.mktemp("report") / "report.xml")
    with open(path, "w") as f:
        f.write(XML)
    with pytest.warns(UserWarning, match="sensor"):
        model, m = wpp.load_mjcf(path)
    return path, model, m


def test_ignored_elements_are_listed_by_name(scene):
    _, model, _ = scene
    r = model.report
    expected = [("sensor 'angle'", "sensor"), ("camera 'cam0'", "camera"), ("light 'lamp'", "light"),
                ("site 'tip'", "site"), ("body 'arm'", "user"), ("material 'red'", "material"),
                ("key 'other'", "key"), ("option", "noslip_iterations"),
                ("geom 'cube'", "condim"), ("geom 'rod'", "matid")]
    for source, name in expected:
        e = r.get(source, name)
        assert e is not None, (source, name)
        assert e.status == Status.IGNORED, e.line()
    assert "user=[7 8]" in r.get("body 'arm'", "user").detail
    # The elliptic cone is converted: the reduced solver's normal rows take its compliance.
    assert r.get("option", "cone").status == Status.CONVERTED
    assert r.get("option", "cone").detail.startswith("elliptic:")
    assert r.get("option", "noslip_iterations").detail.startswith("3:")
    assert r.get("geom 'cube'", "condim").detail.startswith("6:")
    assert r.get("geom 'cube'", "margin").status == Status.HONOURED  # the inflated contact surface
    # Nothing else is ignored: the list above is the model's whole set of ignored items.
    assert sorted((e.source, e.name) for e in r.of(Status.IGNORED)) == sorted(expected)
    assert not r.of(Status.REFUSED)


def test_honoured_and_converted_items_carry_the_model_values(scene):
    _, model, _ = scene
    r = model.report
    assert r.get("joint 'hinge'", "joint").status == Status.HONOURED
    rng = r.get("joint 'hinge'", "range")
    assert rng.status == Status.HONOURED and rng.detail.startswith("[-1 0.5]:")
    assert r.get("joint 'hinge'", "damping").detail.startswith("0.1:")
    act = r.get("actuator 'm0'", "actuator")
    assert act.status == Status.HONOURED
    assert "on joint 'hinge'" in act.detail and "gear (2)" in act.detail and "ctrlrange [-1 1]" in act.detail
    assert r.get("key 'home'", "key").status == Status.HONOURED
    ten = r.get("tendon 'twice'", "tendon")
    assert ten.status == Status.HONOURED and "length = 2 x joint 'hinge'" in ten.detail
    assert r.get("option", "timestep").detail.startswith("0.001 s")
    assert r.get("mesh 'tet'", "mesh").status == Status.CONVERTED
    assert r.get("geom 'hull'", "geom").status == Status.CONVERTED
    # The reduced solver's own description of the integrator, read from model.tree.
    assert model.tree.integrator in r.get("option", "integrator").detail
    # <flag sensor="disable"/>: the outcome and the reason of warpphys.mjcf.DISABLE_POLICY.
    flag = r.get("option/flag", "sensor")
    assert flag.status == Status.HONOURED and DISABLE_POLICY["sensor"][1] in flag.detail


def test_every_element_has_exactly_one_entry(scene):
    _, model, m = scene
    kinds = {"body": m.nbody, "joint": m.njnt, "geom": m.ngeom, "actuator": m.nu, "sensor": m.nsensor,
             "site": m.nsite, "camera": m.ncam, "light": m.nlight, "mesh": m.nmesh, "key": m.nkey,
             "material": m.nmat, "tendon": m.ntendon}
    assert kinds == {"body": 3, "joint": 2, "geom": 4, "actuator": 1, "sensor": 1, "site": 1, "camera": 1,
                     "light": 1, "mesh": 1, "key": 2, "material": 1, "tendon": 1}
    for kind, n in kinds.items():
        entries = [e for e in model.report if e.name == kind and e.source.startswith(kind + " ")]
        assert len(entries) == n, kind
        assert len({e.source for e in entries}) == n, kind  # one per element, none twice


def test_strict_cli_fails_in_one_line_naming_the_first_ignored_item(scene, capsys):
    path, model, _ = scene
    first = model.report.of(Status.IGNORED)[0]
    n = len(model.report.of(Status.IGNORED))
    for argv in (["inspect", path, "--strict"], ["run", path, "--strict", "--worlds", "1", "--steps", "1"]):
        capsys.readouterr()
        assert cli.main(argv) == 1
        out, err = capsys.readouterr()
        lines = err.strip("\n").split("\n")
        assert len(lines) == 1, err
        assert lines[0].startswith(f"warpphys: error: {path}: strict mode: {n} authored item(s) ignored; first:"
                                   f" {first.source} {first.name}: ")
        assert out == ""


def test_strict_loader_argument_raises_scene_error(scene):
    path, _, _ = scene
    with pytest.raises(wpp.SceneError, match=r"strict mode: \d+ authored item\(s\) ignored") as e:
        wpp.load_mjcf(path, strict=True)
    assert "\n" not in str(e.value)
    # A model with nothing ignored passes strict (only honoured and converted items).
    clean = ("<mujoco><worldbody><body><joint type='slide' range='-1 1'/><geom size='0.1'/></body>"
             "</worldbody></mujoco>")
    model, _ = wpp.load_mjcf(clean, strict=True)
    assert not model.report.of(Status.IGNORED) and len(model.report) > 0


def test_inspect_prints_the_report(scene, capsys):
    path, model, _ = scene
    assert cli.main(["inspect", path]) == 0
    out = capsys.readouterr().out
    head = model.report.lines()[0]
    assert head in out
    assert "  ignored   sensor 'angle' sensor: jointpos: sensors are not computed" in out


def test_refused_model_reports_why_and_inspect_still_prints_it(tmp_path, capsys):
    # (Equality constraints, mocap bodies and muscles, the refused examples until they loaded:
    # tests/test_equality.py, tests/test_muscle.py.) A PID actuator (two controls) is refused.
    xml = ("<mujoco><worldbody><body name='a'><joint name='j' type='hinge' range='-1 1' limited='true'/>"
           "<geom size='0.1'/></body></worldbody><actuator><general name='pid' joint='j' dyntype='pid' gaintype='pid' biastype='affine'/></actuator>"
           "</mujoco>")
    path = tmp_path / "pid.xml"
    path.write_text(xml)
    with pytest.raises(wpp.SceneError, match=r"actuators with more than one control \(ctrlnum; supported: one\): pid \(2\)") as e:
        wpp.load_mjcf(str(path))
    r = e.value.report
    assert r.get("actuator 'pid'", "actuator").status == Status.REFUSED
    assert r.get("model", "load").detail == str(e.value)
    assert cli.main(["inspect", str(path)]) == 1
    out, err = capsys.readouterr()
    assert "refused   actuator 'pid' actuator: dyntype mjDYN_PID" in out
    assert err.strip() == f"warpphys: error: {e.value}"


def test_every_mjmodel_field_of_the_element_arrays_is_classified():
    """A MuJoCo field the report's table does not know would only show up where it differs from
    the default; on this MuJoCo every per-element field is classified."""
    from warpphys.mjcf_report import _FIELDS

    m = mujoco.MjModel.from_xml_string("<mujoco/>")
    unknown = []
    for prefix, table in _FIELDS.items():
        known = set(" ".join(table.get(k, "") for k in ("derived", "handled")).split())
        known |= {k.split(" ", 1)[1] for k in table if k.startswith("ignored ")}
        fields = {a[len(prefix) + 1:] for a in dir(m) if a.startswith(prefix + "_")}
        unknown += [f"{prefix}_{f}" for f in sorted(fields - known)]
    assert unknown == []


def test_usd_loader_sets_model_report_too():
    pytest.importorskip("pxr")
    path = os.path.join(os.path.dirname(__file__), "..", "scenes", "pendulum.usda")
    model, report = wpp.load_usd(path)
    assert model.report is report
    assert len(report) > 0 and np.all([e.status in Status for e in report])


def test_report_agrees_with_the_loader_on_the_dm_control_suite():
    """A model that loads has no REFUSED entry; a refused one names, as REFUSED, an element its
    SceneError names. dog.xml is left out for time (its 2,684 entries load for minutes here)."""
    dm_control = pytest.importorskip("dm_control")
    import glob
    import re
    import warnings

    files = sorted(glob.glob(os.path.join(os.path.dirname(dm_control.__file__), "suite", "*.xml")))
    files = [f for f in files if os.path.basename(f) != "dog.xml"]
    assert len(files) >= 15
    loaded = refused = 0
    for f in files:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                model, m = wpp.load_mjcf(f)
            except wpp.SceneError as e:
                r = e.report
                assert r.get("model", "load").detail == str(e)
                named = [re.search(r"'(.*)'", x.source) for x in r.of(Status.REFUSED) if x.source != "model"]
                options = [x.name for x in r.of(Status.REFUSED) if x.source == "option"]
                if "no bodies" not in str(e):  # lqr.xml: a bodiless template
                    assert any(n and n.group(1) in str(e) for n in named) or any(
                        f"option {o}=" in str(e) or f"{o}=" in str(e) for o in options), (f, str(e))
                refused += 1
                continue
        assert not model.report.of(Status.REFUSED), f
        for kind, n in (("body", m.nbody), ("joint", m.njnt), ("geom", m.ngeom), ("actuator", m.nu),
                        ("sensor", m.nsensor), ("site", m.nsite), ("tendon", m.ntendon)):
            assert sum(e.name == kind and e.source.startswith(kind + " ") for e in model.report) == n, (f, kind)
        loaded += 1
    assert loaded >= 10 and refused >= 1


def test_sensors_that_stop_mujocos_compile_are_dropped_and_reported(tmp_path):
    """A sensor naming an object the file never defines stops MuJoCo's whole compile (Newton's
    nv_humanoid.xml: a touch sensor on a missing site). Sensors are never fatal here: the loader
    compiles the model without its sensors, warns in one line, and lists each removed sensor as
    ignored by name and type; the model is the same as the file without the sensor block (its
    masses, joints and actuators equal, bitwise); --strict fails naming the first sensor."""
    body = ('<worldbody><body name="b" pos="0 0 1"><joint name="j" type="hinge" axis="0 1 0"/>'
            '<geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.05"/><site name="tip"/></body></worldbody>'
            '<actuator><motor name="m" joint="j" gear="2"/></actuator>')
    broken = f'<mujoco>{body}<sensor><touch name="t1" site="tip"/><touch name="t2" site="head"/>' \
             '<jointpos name="p" joint="j"/></sensor></mujoco>'
    path = tmp_path / "broken.xml"
    path.write_text(broken)
    with pytest.raises(ValueError):
        mujoco.MjModel.from_xml_path(str(path))  # MuJoCo itself refuses the file
    with pytest.warns(UserWarning, match="refused the model's sensors") as rec:
        model, m = wpp.load_mjcf(str(path), 1, "cpu")
    assert len([w for w in rec if "sensors" in str(w.message)]) == 1
    clean = mujoco.MjModel.from_xml_string(f"<mujoco>{body}</mujoco>")
    assert m.nsensor == 0 and (m.nbody, m.njnt, m.nu) == (clean.nbody, clean.njnt, clean.nu)
    np.testing.assert_array_equal(m.body_mass, clean.body_mass)
    np.testing.assert_array_equal(m.actuator_gear, clean.actuator_gear)
    ignored = {e.source: e.detail for e in model.report.of(Status.IGNORED) if e.name == "sensor"}
    assert set(ignored) == {"sensor 't1'", "sensor 't2'", "sensor 'p'"}, ignored
    assert ignored["sensor 't2'"].startswith("touch: removed before compiling") and "head" in ignored["sensor 't2'"]
    assert ignored["sensor 'p'"].startswith("jointpos")
    with pytest.raises(wpp.SceneError) as err, pytest.warns(UserWarning, match="sensors"):
        wpp.load_mjcf(str(path), 1, "cpu", strict=True)
    assert "\n" not in str(err.value) and "sensor 't1'" in str(err.value)
    # A file that fails for another reason still fails with MuJoCo's message.
    other = tmp_path / "other.xml"
    other.write_text(broken.replace('joint="j" gear', 'joint="nope" gear'))
    with pytest.raises(wpp.SceneError) as err:
        wpp.load_mjcf(str(other), 1, "cpu")
    assert "MuJoCo could not compile" in str(err.value) and "nope" in str(err.value)
