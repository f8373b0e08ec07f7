"""Narrow phase against MuJoCo's mj_collision on the same geoms: every penetrating contact MuJoCo
reports has a warpphys contact at the same point and depth (1e-4 m; both use the midpoint between
the surfaces) with the same normal (cos > 0.9999, oriented from the pair's first shape).

Where the two manifolds pick different points of the same contact region (a cylinder's rim,
MuJoCo's 3 points against our up to 5), the deepest contacts must agree instead, and every one
of ours must lie on MuJoCo's contact plane."""

import mujoco
import numpy as np
import pytest

import warpphys as wpp

CASES = {
    "plane-sphere": ('<geom type="sphere" size=".1"/>', "0 0 .09", "1 0 0 0", None),
    "plane-capsule": ('<geom type="capsule" size=".05 .2"/>', "0 0 .2", "0.995 0.0998 0 0", None),
    "plane-box": ('<geom type="box" size=".1 .2 .15"/>', "0 0 .15", "0.9988 0.0349 0.0349 0", None),
    "sphere-sphere": ('<geom type="sphere" size=".1"/>', "0.15 0.05 1", "1 0 0 0",
                      '<geom type="sphere" size=".08"/>'),
    "sphere-capsule": ('<geom type="sphere" size=".1"/>', "0.05 0.12 1", "1 0 0 0",
                       '<geom type="capsule" size=".05 .3" euler="90 0 0"/>'),
    "sphere-box-face": ('<geom type="sphere" size=".1"/>', "0.25 0.02 1.03", "1 0 0 0",
                        '<geom type="box" size=".2 .1 .1"/>'),
    "sphere-box-edge": ('<geom type="sphere" size=".1"/>', "0.26 0.15 1.0", "1 0 0 0",
                        '<geom type="box" size=".2 .1 .1"/>'),
    "box-box": ('<geom type="box" size=".1 .1 .1"/>', "0.05 0.03 1.198", "1 0 0 0",
                '<geom type="box" size=".15 .12 .1"/>'),
    "capsule-capsule": ('<geom type="capsule" size=".05 .3" euler="0 90 0"/>', "0.02 0.03 1.09", "1 0 0 0",
                        '<geom type="capsule" size=".05 .3" euler="90 0 0"/>'),
    # Pairs of the generic convex routine (MPR and feature clipping).
    "capsule-box": ('<geom type="capsule" size=".05 .3" euler="0 90 0"/>', "0.02 0.03 1.148", "1 0 0 0",
                    '<geom type="box" size=".15 .12 .1"/>'),
    "sphere-cylinder-cap": ('<geom type="sphere" size=".1"/>', "0.05 0.02 1.298", "1 0 0 0",
                            '<geom type="cylinder" size=".15 .2"/>'),
    "sphere-cylinder-side": ('<geom type="sphere" size=".1"/>', "0.248 0.02 1.05", "1 0 0 0",
                             '<geom type="cylinder" size=".15 .2"/>'),
    "box-mesh": ('<geom type="box" size=".1 .1 .1"/>', "0.02 0.03 1.198", "0.9997 0 0 0.0249",
                 '<geom type="mesh" mesh="slab"/>'),
}

# Same region, other points: compare the deepest contact and the contact plane.
REGION_CASES = {
    "plane-cylinder-tilted": ('<geom type="cylinder" size=".1 .2"/>', "0 0 .2", "0.995 0.0998 0 0", None),
    "plane-cylinder-upright": ('<geom type="cylinder" size=".1 .2"/>', "0 0 .199", "1 0 0 0", None),
    "capsule-box-crossing": ('<geom type="capsule" size=".05 .3" euler="0 80 0"/>', "0.3 0.03 1.12", "1 0 0 0",
                             '<geom type="box" size=".15 .12 .1"/>'),
    "box-cylinder": ('<geom type="box" size=".1 .1 .1"/>', "0.02 0.03 1.298", "1 0 0 0",
                     '<geom type="cylinder" size=".15 .2"/>'),
}

SLAB = ('<asset><mesh name="slab" vertex="-.15 -.12 -.1  .15 -.12 -.1  -.15 .12 -.1  .15 .12 -.1'
        '  -.15 -.12 .1  .15 -.12 .1  -.15 .12 .1  .15 .12 .1"/></asset>')


def xml(moving, pos, quat, other):
    # The first body moves; a second geom (or the plane) is fixed on a second body at z = 1.
    fixed = f'<body name="fixed" pos="0 0 1"><freejoint/>{other}</body>' if other else ""
    floor = "" if other else '<geom name="floor" type="plane" size="5 5 .1"/>'
    asset = SLAB if "mesh=" in moving + (other or "") else ""
    return f"""<mujoco><option gravity="0 0 0"/>{asset}<worldbody>{floor}
      <body name="moving" pos="{pos}" quat="{quat}"><freejoint/>{moving}</body>{fixed}
    </worldbody></mujoco>"""


def both(text):
    """MuJoCo's penetrating contacts (point, depth, normal, geom1, geom2), our contacts from the
    step-start state, and our shape names."""
    m = mujoco.MjModel.from_xml_string(text)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    theirs = [(np.array(c.pos), -float(c.dist), np.array(c.frame[:3]), int(c.geom1), int(c.geom2))
              for c in d.contact[:d.ncon] if c.dist < 0]
    assert theirs, "the case must penetrate"
    model, _ = wpp.load_mjcf(text, 1, "cpu", is_xml=True)
    assert len(model.features.contact_types) == 1
    solver = wpp.Solver(model)
    state, control = model.state(), model.control()
    solver.step(state, state, control, 1e-4)  # contacts are generated from the step-start state
    sign = 1.0
    first = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, theirs[0][3])
    ours = solver.contacts(0)
    if len(ours["pair"]) and (first or f"geom{theirs[0][3]}") != model.shapes[ours["pair"][0][0]].name:
        sign = -1.0  # MuJoCo's normal points from geom1 to geom2; ours from pair[0] to pair[1]
    return theirs, ours, [s.name for s in model.shapes], m, sign


@pytest.mark.parametrize("case", sorted(REGION_CASES))
def test_deepest_contact_matches_mj_collision(case):
    theirs, ours, _, _, sign = both(xml(*REGION_CASES[case]))
    pen = ours["depth"] > 0
    assert pen.any()
    k = int(np.argmax(ours["depth"]))
    pos, depth, normal, _, _ = max(theirs, key=lambda c: c[1])
    assert abs(ours["depth"][k] - depth) < 1e-4, (case, ours["depth"][k], depth)
    assert sign * ours["normal"][k] @ normal > 0.9999, (case, ours["normal"][k], normal)
    if sum(abs(c[1] - depth) < 1e-6 for c in theirs) == 1:  # a unique deepest point
        np.testing.assert_allclose(ours["point"][k], pos, atol=1e-4, err_msg=case)
    # Every contact of ours lies on MuJoCo's contact plane: the midpoint plane shifted by the
    # depth difference (contacts of one region share the normal).
    for p, dp in zip(ours["point"][pen], ours["depth"][pen]):
        assert abs(normal @ (p - pos) - 0.0) < 1e-4 + 0.5 * abs(dp - depth), (case, p, dp)


@pytest.mark.parametrize("case", sorted(CASES))
def test_matches_mj_collision(case):
    theirs, ours, names, m, _ = both(xml(*CASES[case]))
    pen = ours["depth"] > 0
    assert pen.sum() == len(theirs), (case, pen.sum(), len(theirs))
    for pos, depth, normal, g1, g2 in theirs:
        k = np.argmin(np.linalg.norm(ours["point"][pen] - pos, axis=1))
        i, j = ours["pair"][pen][k]
        # MuJoCo's normal points from geom1 to geom2; ours from pair[0] to pair[1].
        first = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g1)
        sign = 1.0 if (first or f"geom{g1}") == names[i] else -1.0
        np.testing.assert_allclose(ours["point"][pen][k], pos, atol=1e-4, err_msg=case)
        assert abs(ours["depth"][pen][k] - depth) < 1e-4, (case, ours["depth"][pen][k], depth)
        assert sign * ours["normal"][pen][k] @ normal > 0.9999, (case, ours["normal"][pen][k], normal)
