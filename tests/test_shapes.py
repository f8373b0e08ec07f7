"""Collision shapes: MJCF geoms import with MuJoCo's sizes, poses and friction, and the static
candidate-pair filter (rigid groups, parent-child, contype/conaffinity, <exclude>, <pair>) selects
exactly the pairs MuJoCo's own collision filter lets through."""

import mujoco
import numpy as np
import pytest

import warpphys as wpp
from warpphys.types import ShapeType

# Every geom overlaps every other at the origin, so MuJoCo reports a contact for each pair its
# filter admits; one free body keeps a geom of each supported type.
OVERLAP_XML = """
<mujoco>
  <asset><mesh name="tet" vertex="0 0 0  .3 0 0  0 .3 0  0 0 .3"/></asset>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 .1" friction="0.8 0.005 0.0001"/>
    <body name="a" pos="0 0 0">
      <freejoint/>
      <geom name="a_sphere" type="sphere" size=".2" friction="0.5 0.005 0.0001"/>
      <geom name="a_box" type="box" size=".2 .1 .15" pos=".05 0 0" euler="0 0 30"/>
      <body name="b" pos="0 0 0">
        <joint type="hinge" axis="0 0 1"/>
        <geom name="b_capsule" type="capsule" size=".1 .2"/>
        <body name="c" pos="0 0 0">
          <joint type="hinge" axis="0 1 0"/>
          <geom name="c_cylinder" type="cylinder" size=".15 .1" euler="90 0 0"/>
        </body>
      </body>
    </body>
    <body name="d" pos="0 0 0">
      <freejoint/>
      <geom name="d_mesh" type="mesh" mesh="tet" pos="-.1 -.1 -.1"/>
      <geom name="d_masked" type="sphere" size=".2" contype="2" conaffinity="2"/>
    </body>
    <body name="e" pos="0 0 0">
      <freejoint/>
      <geom name="e_sphere" type="sphere" size=".25"/>
      <body name="e_welded" pos="0 0 0">
        <geom name="e_welded_box" type="box" size=".1 .1 .1"/>
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="d" body2="e"/>
    <pair geom1="d_masked" geom2="floor"/>
  </contact>
</mujoco>
"""


def mujoco_contact_pairs(m):
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    name = lambda g: mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g)  # noqa: E731
    return {frozenset((name(c.geom1), name(c.geom2))) for c in d.contact[:d.ncon]}


def test_candidate_pairs_equal_mujoco_filter():
    model, m = wpp.load_mjcf(OVERLAP_XML, 1, "cpu", is_xml=True)
    ours = {frozenset((model.shapes[i].name, model.shapes[j].name)) for i, j in model.shape_pairs}
    theirs = mujoco_contact_pairs(m)
    assert ours == theirs, (sorted(map(sorted, ours - theirs)), sorted(map(sorted, theirs - ours)))
    # Each pair is stored lower ShapeType first.
    for i, j in model.shape_pairs:
        assert model.shapes[i].type <= model.shapes[j].type
    assert (ShapeType.PLANE, ShapeType.SPHERE) in model.features.pair_types


def test_geoms_import_with_mujoco_values():
    model, m = wpp.load_mjcf(OVERLAP_XML, 1, "cpu", is_xml=True)
    by_name = {s.name: s for s in model.shapes}
    for g in range(m.ngeom):
        s = by_name[mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g)]
        assert s.body == m.geom_bodyid[g] - 1
        np.testing.assert_allclose(s.pos, m.geom_pos[g])
        np.testing.assert_allclose(s.quat, np.roll(m.geom_quat[g], -1))  # wxyz -> xyzw
        assert s.friction == pytest.approx(m.geom_friction[g, 0])
        if s.type != ShapeType.HULL:
            n = {ShapeType.PLANE: 0, ShapeType.SPHERE: 1, ShapeType.CAPSULE: 2,
                 ShapeType.CYLINDER: 2, ShapeType.BOX: 3}[s.type]
            np.testing.assert_allclose(s.size[:n], m.geom_size[g, :n])
    hull = by_name["d_mesh"]
    assert hull.type == ShapeType.HULL and hull.vertices.shape == (4, 3)


@pytest.mark.parametrize("kwargs, needle", [
    (dict(type=ShapeType.SPHERE, size=(0.0,)), "sphere needs 1 positive size"),
    (dict(type=ShapeType.BOX, size=(0.1, -0.1, 0.1)), "box needs 3 positive size"),
    (dict(type=ShapeType.PLANE, body=0), "planes are infinite and must be static"),
    (dict(type=ShapeType.HULL, vertices=np.zeros((3, 3))), "at least 4 finite vertices"),
    (dict(type=ShapeType.SPHERE, size=(0.1,), friction=-1.0), "friction must be finite and >= 0"),
    (dict(type=42), "shape type 42 is not supported"),
])
def test_bad_shapes(kwargs, needle):
    b = wpp.Builder()
    b.add_body()
    with pytest.raises(wpp.SceneError, match=needle):
        b.add_shape(**kwargs)


def test_inspect_lists_pair_types_and_stages(tmp_path):
    from .test_bad_input import cli

    p = tmp_path / "overlap.xml"
    p.write_text(OVERLAP_XML)
    r = cli("inspect", str(p))
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert "9 shapes" in out and "hull" in out
    # 23 candidate pairs: the counts printed per pair type add up to them.
    line = next(ln for ln in out.splitlines() if ln.startswith("shape-pair types:"))
    assert sum(int(tok.split("x")[-1]) for tok in line.split(":", 1)[1].split(",")) == 23
    assert "plane-sphere x" in line and "box-box x" in line
    assert "joint types compiled: free, hinge" in out
    line = next(x for x in out.splitlines() if "collision: compiled for" in x)
    assert all(t in line for t in ("plane-sphere", "plane-capsule", "plane-box", "capsule-box", "box-hull"))
    assert "no routine" not in out  # every pair type of the scene has one
    assert "stages (pgs): load bodies -> joint rows -> aabbs -> plane pairs -> all pairs -> narrow phase" in out
    assert "collide_convex" in out and "collide_box_box" in out


def test_convex_hull_of_a_point_cloud():
    # A 2 x 4 x 1 box's 8 corners plus 200 interior points: the hull is the box, 8 vertices and
    # 6 quadrilateral faces (coplanar triangles merged), outward unit normals, offsets the half
    # extents.
    from warpphys.hull import convex_hull

    half = np.array([1.0, 2.0, 0.5])
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * half
    inner = np.random.default_rng(0).uniform(-1, 1, (200, 3)) * half * 0.99
    h = convex_hull(np.vstack([inner, corners]))
    assert len(h.vertices) == 8 and sorted(len(f) for f in h.faces) == [4] * 6
    normals, offsets = h.planes[:, :3], h.planes[:, 3]
    for axis in range(3):
        for sgn in (-1, 1):
            e = np.zeros(3)
            e[axis] = sgn
            k = int(np.argmax(normals @ e))
            np.testing.assert_allclose(normals[k], e, atol=1e-12)
            assert abs(offsets[k] - half[axis]) < 1e-12
    # Every face loop runs counter-clockwise about its normal, and every point lies inside.
    for loop, n in zip(h.faces, normals):
        v = h.vertices[loop]
        area = sum(np.cross(v[i] - v[0], v[i + 1] - v[0]) for i in range(1, len(v) - 1))
        assert area @ n > 0
    pts = np.vstack([inner, corners])
    assert (pts @ normals.T - offsets <= 1e-12).all()


def test_convex_hull_of_points_on_a_sphere():
    from warpphys.hull import convex_hull

    p = np.random.default_rng(1).normal(size=(300, 3))
    p /= np.linalg.norm(p, axis=1)[:, None]
    h = convex_hull(p)
    # Points on a sphere are all vertices, and the faces close a sphere: V - E + F = 2, each
    # edge shared by two faces.
    edges = sum(len(f) for f in h.faces) / 2
    assert len(h.vertices) == 300 and len(h.vertices) - edges + len(h.faces) == 2
    assert (p @ h.planes[:, :3].T - h.planes[:, 3] <= 1e-12).all()


def test_flat_hull_is_rejected_naming_the_shape():
    b = wpp.Builder()
    body = b.add_body(mass=1.0, inertia=[0.1] * 3)
    b.add_shape(ShapeType.HULL, body, vertices=[[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], name="tile")
    b.add_shape(ShapeType.PLANE, -1)
    with pytest.raises(wpp.SceneError, match=r"'tile'.*coplanar"):
        b.finalize(1, "cpu")


def reference_candidate_pairs(static, joints, shapes, exclusions, explicit, filter_parent):
    """The pair filter written out pair by pair, from the scene itself: ``static`` (B,) flags,
    ``joints`` (parent, child, fixed) with each child once, ``shapes`` (body, type, contype,
    conaffinity), ``exclusions`` body pairs, ``explicit`` shape pairs."""
    B = len(static)
    parent = [-1] * B
    for p, c, _ in joints:
        parent[c] = p
    # Rigid groups: bodies linked by fixed joints; a group holding a static body or fixed to the
    # world is the world's (-1), any other is named by its top body.
    label = list(range(B))
    for b in range(B):
        members, todo = {b}, [b]
        while todo:
            x = todo.pop()
            for p, c, fixed in joints:
                if fixed and x in (p, c):
                    for y in (p, c):
                        if y >= 0 and y not in members:
                            members.add(y)
                            todo.append(y)
        world = any(static[x] for x in members) or any(
            fixed and p == -1 and c in members for p, c, fixed in joints)
        label[b] = -1 if world else next(x for x in members if parent[x] not in members)
    group = lambda body: -1 if body < 0 else label[body]  # noqa: E731
    up = lambda g: group(parent[g])  # noqa: E731  (the group of the top body's parent)
    excluded = {frozenset(e) for e in exclusions}
    keep = set()
    for i, (bi, ti, ci, ai) in enumerate(shapes):
        for j in range(i + 1, len(shapes)):
            bj, tj, cj, aj = shapes[j]
            gi, gj = group(bi), group(bj)
            if gi == gj:
                continue
            if filter_parent and gi >= 0 and gj >= 0 and (up(gi) == gj or up(gj) == gi):
                continue
            if frozenset((bi, bj)) in excluded:
                continue
            if (ci & aj) == 0 and (cj & ai) == 0:
                continue
            keep.add((i, j))
    keep |= {(min(i, j), max(i, j)) for i, j in explicit}
    oriented = [(i, j) if shapes[i][1] <= shapes[j][1] else (j, i) for i, j in keep]
    return sorted(oriented, key=lambda p: (shapes[p[0]][1], shapes[p[1]][1], p))


@pytest.mark.parametrize("seed", range(24))
def test_vectorized_pair_filter_equals_reference(seed, monkeypatch):
    """Random scenes (fixed-joint groups, hinge parents, static bodies, world shapes, random
    contype / conaffinity bits, one above 64 bits, exclusions, explicit pairs): finalize's pairs,
    their order and every per-pair table equal the pair-by-pair reference above."""
    import warnings

    from warpphys import shapes as shapes_mod
    from warpphys.kernels.narrow_phase import PAIR_SLOTS
    from warpphys.types import JointType

    rng = np.random.default_rng(seed)
    if seed % 2:  # several row blocks, the last one partial
        monkeypatch.setattr(shapes_mod, "_BLOCK_PAIRS", int(rng.integers(1, 40)))
    b = wpp.Builder()
    b.filter_parent = bool(seed % 3)
    B = int(rng.integers(1, 20))
    static = [bool(rng.random() < 0.15) for _ in range(B)]
    joints = []
    for k in range(B):
        b.add_body(mass=1.0, inertia=[0.1] * 3, static=static[k])
        if not static[k] and rng.random() < 0.8:
            p, fixed = int(rng.integers(-1, k)), bool(rng.random() < 0.4)
            b.add_joint(JointType.FIXED if fixed else JointType.HINGE, p, k)
            joints.append((p, k, fixed))
    kinds = [ShapeType.SPHERE, ShapeType.BOX, ShapeType.CAPSULE, ShapeType.CYLINDER, ShapeType.ELLIPSOID]
    shapes = []
    for body in range(-1, B):
        for _ in range(int(rng.integers(0, 4))):
            still = body < 0 or static[body]
            t = ShapeType.PLANE if still and rng.random() < 0.4 else kinds[int(rng.integers(len(kinds)))]
            bits = [int(rng.integers(0, 8)), int(rng.integers(0, 8))]
            if seed == 5 and not shapes:
                bits = [1 << 70, (1 << 70) | 2]  # Python ints beyond int64
            b.add_shape(t, body, size=(0.1, 0.1, 0.1), collision_type=bits[0], collision_affinity=bits[1])
            shapes.append((body, int(t), bits[0], bits[1]))
    S = len(shapes)
    exclusions = [tuple(int(x) for x in rng.integers(-1, B, 2)) for _ in range(int(rng.integers(0, 8)))]
    for e in exclusions:
        b.add_exclusion(*e)
    explicit = [tuple(int(x) for x in rng.choice(S, 2, replace=False)) for _ in range(int(rng.integers(0, 5)))
                ] if S >= 2 else []
    explicit += explicit[:1]  # a repeat
    for i, j in explicit:
        b.add_contact_pair(i, j)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pair types without a routine are reported and dropped
        model = b.finalize(1, "cpu")
    want = reference_candidate_pairs(static, joints, shapes, exclusions, explicit, b.filter_parent)
    assert [tuple(p) for p in model.shape_pairs.tolist()] == want
    # Per-pair tables: pair types with counts, routine index and slots, the (S, S) lookup.
    types = {}
    for i, j in want:
        key = (ShapeType(shapes[i][1]), ShapeType(shapes[j][1]))
        types[key] = types.get(key, 0) + 1
    assert shapes_mod.pair_types(model.shapes, model.shape_pairs) == types
    assert model.features.pair_types == tuple(sorted(types))
    routed = model.features.contact_types
    kind = model.arrays.pair_kind.numpy()
    lookup = model.arrays.pair_lookup.numpy().reshape(S, S)
    want_lookup = np.full((S, S), -1)
    for p, (i, j) in enumerate(want):
        key = (shapes[i][1], shapes[j][1])
        assert kind[p] == (routed.index(key) if key in PAIR_SLOTS else -1)
        assert model.pair_slots[p] == PAIR_SLOTS.get(key, 0)
        want_lookup[i, j] = want_lookup[j, i] = p
    np.testing.assert_array_equal(lookup, want_lookup)
