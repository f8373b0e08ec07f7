"""Narrow phase against MuJoCo's mj_collision on the same geoms: every penetrating contact MuJoCo
reports has a warpphys contact at the same point and depth (1e-4 m; both use the midpoint between
the surfaces) with the same normal (cos > 0.9999, oriented from the pair's first shape)."""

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
}


def xml(moving, pos, quat, other):
    # The first body moves; a second geom (or the plane) is fixed on a second body at z = 1.
    fixed = f'<body name="fixed" pos="0 0 1"><freejoint/>{other}</body>' if other else ""
    floor = "" if other else '<geom name="floor" type="plane" size="5 5 .1"/>'
    return f"""<mujoco><option gravity="0 0 0"/><worldbody>{floor}
      <body name="moving" pos="{pos}" quat="{quat}"><freejoint/>{moving}</body>{fixed}
    </worldbody></mujoco>"""


@pytest.mark.parametrize("case", sorted(CASES))
def test_matches_mj_collision(case):
    text = xml(*CASES[case])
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
    ours = solver.contacts(0)
    pen = ours["depth"] > 0
    assert pen.sum() == len(theirs), (case, pen.sum(), len(theirs))
    names = [s.name for s in model.shapes]
    for pos, depth, normal, g1, g2 in theirs:
        k = np.argmin(np.linalg.norm(ours["point"][pen] - pos, axis=1))
        i, j = ours["pair"][pen][k]
        # MuJoCo's normal points from geom1 to geom2; ours from pair[0] to pair[1].
        first = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g1)
        sign = 1.0 if (first or f"geom{g1}") == names[i] else -1.0
        np.testing.assert_allclose(ours["point"][pen][k], pos, atol=1e-4, err_msg=case)
        assert abs(ours["depth"][pen][k] - depth) < 1e-4, (case, ours["depth"][pen][k], depth)
        assert sign * ours["normal"][pen][k] @ normal > 0.9999, (case, ours["normal"][pen][k], normal)
