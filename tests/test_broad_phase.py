"""Broad phase against a brute-force reference, the contact and pair buffers' overflow report,
and speculative contacts against tunneling."""

import numpy as np
import pytest

import warpphys as wpp
from warpphys.types import BroadPhase, ShapeType

G = 9.81
DT = 0.002
MARGIN = wpp.SolverConfig().contact_margin


def quat_matrix(q):
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def random_scene(n, seed, world_count=1):
    """n bodies (spheres, capsules, boxes) scattered in a 1.2 m cube above a plane, with random
    velocities, so the broad phase sees overlaps, near misses and fast movers."""
    rng = np.random.default_rng(seed)
    b = wpp.Builder()
    b.add_shape(ShapeType.PLANE, -1)
    for i in range(n):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        body = b.add_body(mass=1.0, inertia=[0.01] * 3, pos=rng.uniform([-0.6, -0.6, 0.0], [0.6, 0.6, 1.2]),
                          quat=q, lin_vel=rng.normal(scale=2.0, size=3), ang_vel=rng.normal(scale=3.0, size=3))
        t = (ShapeType.SPHERE, ShapeType.CAPSULE, ShapeType.BOX)[i % 3]
        size = {ShapeType.SPHERE: (0.06, 0, 0), ShapeType.CAPSULE: (0.04, 0.08, 0),
                ShapeType.BOX: (0.05, 0.07, 0.04)}[t]
        b.add_shape(t, body, size=size)
    return b.finalize(world_count, "cpu")


def reference_pairs(model, body_q, body_qd):
    """Brute force over every shape pair: the AABBs of broad_phase.py's definition (the shape's
    box grown by e = margin / 2 + dt (|v| + |w| reach) + dt^2 |g|) overlap on all three axes,
    and the pair is a candidate. Returns the set of pairs and the smallest |gap| of any pair, so
    a pair within round-off of touching can be left out of the comparison."""
    shapes = model.shapes
    candidate = {tuple(p) for p, n in zip(model.shape_pairs, model.pair_slots) if n > 0}  # routed
    lo, hi, bounded = {}, {}, []
    for k, sh in enumerate(shapes):
        if sh.type == ShapeType.PLANE:
            continue
        x = body_q[sh.body]
        rot = quat_matrix(x[3:])
        c = x[:3] + rot @ sh.pos
        r = rot @ quat_matrix(sh.quat)
        reach = np.linalg.norm(sh.pos) + wpp.shapes.shape_radius(sh)
        e = MARGIN / 2 + DT * (np.linalg.norm(body_qd[sh.body, :3]) + np.linalg.norm(body_qd[sh.body, 3:]) * reach)
        e += DT * DT * G
        if sh.type == ShapeType.SPHERE:
            h = np.full(3, sh.size[0])
        elif sh.type == ShapeType.BOX:
            h = np.abs(r) @ sh.size
        else:  # capsule: segment along the local z, grown by the radius
            h = np.abs(r[:, 2]) * sh.size[1] + sh.size[0]
        lo[k], hi[k] = c - h - e, c + h + e
        bounded.append(k)
    found, closest = set(), np.inf
    for i in bounded:
        for j in bounded:
            if i < j:
                gap = np.maximum(lo[i] - hi[j], lo[j] - hi[i]).max()  # > 0: apart on some axis
                closest = min(closest, abs(gap))
                if gap <= 0 and ((i, j) in candidate or (j, i) in candidate):
                    found.add((min(i, j), max(i, j)))
    return found, closest


@pytest.mark.parametrize("broad", [BroadPhase.ALL_PAIRS, BroadPhase.SAP], ids=lambda b: b.cli_name)
def test_broad_phase_matches_brute_force(broad):
    model = random_scene(45, seed=3)
    s = wpp.Solver(model, wpp.SolverConfig(broad_phase=broad))
    assert s.broad_phase == broad
    state, control = model.state(), model.control()
    checked = 0
    for step in range(60):
        q0, qd0 = state.body_q.numpy()[0].copy(), state.body_qd.numpy()[0].copy()
        s.step(state, state, control, DT)
        if step % 10:
            continue
        ref, closest = reference_pairs(model, q0.astype(np.float64), qd0.astype(np.float64))
        got = {(min(a, b), max(a, b)) for a, b in s.broad_pairs(0)
               if model.shapes[a].type != ShapeType.PLANE}
        if closest < 1e-5:
            continue  # a float32 round-off apart from touching: either answer is right
        assert got == ref, (sorted(got - ref), sorted(ref - got))
        assert len(ref) > 5  # the scene does overlap
        checked += 1
    assert checked >= 4
    s.check()


def test_auto_broad_phase_picks_sap_for_many_shapes():
    assert wpp.Solver(random_scene(45, seed=1)).broad_phase == BroadPhase.SAP
    assert wpp.Solver(random_scene(5, seed=1)).broad_phase == BroadPhase.ALL_PAIRS


def box_pile(world_count=3):
    from .conftest import scene_path

    model, _ = wpp.load_mjcf(scene_path("box_pile.xml"), world_count, "cpu")
    return model


def test_contact_overflow_is_reported_naming_the_world():
    # World 1 rests its boxes on the plane (many contacts); worlds 0 and 2 are lifted 5 m, so
    # their boxes are in free fall and touch nothing: only world 1 can overflow a 6-contact buffer.
    model = box_pile(3)
    s = wpp.Solver(model, wpp.SolverConfig(contact_capacity=6))
    state, control = model.state(), model.control()
    q = state.body_q.numpy()
    q[[0, 2], :, 2] += 5.0
    state.body_q.assign(q)
    s.step(state, state, control, model.timestep, steps=200)
    with pytest.raises(wpp.SimulationError, match=r"contacts overflowed the buffer of 6 per world in 1 world\(s\)"
                       r".*world \(most wanted in a step\): 1 \(\d+\).*contact_capacity") as err:
        s.check()
    need = int(str(err.value).split("at least ")[1])
    assert need > 6
    assert np.isfinite(state.body_q.numpy()).all()  # dropped contacts, no NaN
    # With the capacity it asked for, the same run fits.
    s2 = wpp.Solver(model, wpp.SolverConfig(contact_capacity=need + 8))
    state2 = model.state()
    state2.body_q.assign(q)
    s2.step(state2, state2, control, model.timestep, steps=200)
    s2.check()


def test_pair_overflow_is_reported():
    model = box_pile(1)
    s = wpp.Solver(model, wpp.SolverConfig(pair_capacity=2))
    state, control = model.state(), model.control()
    s.step(state, state, control, model.timestep, steps=200)
    with pytest.raises(wpp.SimulationError, match=r"broad-phase pairs overflowed the buffer of 2 per world"
                       r".*: 0 \(\d+\).*pair_capacity"):
        s.check()


def test_default_buffers_hold_a_settled_box_pile():
    model = box_pile(2)
    s = wpp.Solver(model)
    state, control = model.state(), model.control()
    s.step(state, state, control, model.timestep, steps=500)
    s.check()
    assert s.scratch.contact_demand.numpy().max() <= s.contact_capacity


@pytest.mark.parametrize("solver", wpp.SolverType.maximal(), ids=lambda s: s.cli_name)
def test_fast_sphere_does_not_tunnel_through_a_thin_wall(solver):
    # A 1 cm sphere at 50 m/s moves 10 cm a step at dt = 2 ms, ten times the 1 cm wall's
    # thickness, so a fixed 1 cm contact margin would never see the wall. The speculative reach
    # (|v| dt = 10 cm) makes the contact a step early and the speculative row lets the sphere
    # close the gap but not pass: it must end on the near side, at rest against the wall
    # (e = 0), within the soft contact's penetration.
    r, v, wall_x, half_t = 0.01, 50.0, 1.0, 0.005
    b = wpp.Builder()
    b.gravity = (0.0, 0.0, 0.0)
    b.add_shape(ShapeType.BOX, -1, pos=(wall_x, 0.0, 0.0), size=(half_t, 0.5, 0.5))
    body = b.add_body(mass=0.01, inertia=[0.4 * 0.01 * r * r] * 3, pos=(0.0, 0.0, 0.0), lin_vel=(v, 0.0, 0.0))
    b.add_shape(ShapeType.SPHERE, body, size=(r, 0, 0))
    model = b.finalize(1, "cpu")
    s = wpp.Solver(model, wpp.SolverConfig(solver=solver))
    state, control = model.state(), model.control()
    for _ in range(50):
        s.step(state, state, control, DT)
        x = float(state.body_q.numpy()[0, 0, 0])
        assert x < wall_x - half_t - r + 1e-3, x
    s.check()
    assert x > wall_x - half_t - r - 1e-3  # it reached the wall and stopped there
    assert abs(float(state.body_qd.numpy()[0, 0, 0])) < 0.05


@pytest.mark.parametrize("solver", wpp.SolverType.maximal(), ids=lambda s: s.cli_name)
def test_fast_box_does_not_tunnel_through_a_thin_box_wall(solver):
    # The box-box version of the test above: a 1 cm cube at 30 m/s moves 6 cm a step (dt = 2
    # ms) toward a 5 mm box wall, faces aligned. Separating-axis selection once preferred an
    # edge-edge axis (the cross of two face axes repeats the face normal) over the face while
    # the boxes were still apart, and the one edge-edge point sat 25 cm off the cube, so the
    # cube flew through. Now the speculative face manifold (4 corners) stops it: it stays on the
    # near side every step and reaches the wall (its face at wall_x - half_t - h, within 1 mm:
    # the soft push-out's penetration). The contact is inelastic (e = 0), but 4 sweeps do not
    # make the four corners' impulses equal after a 30 m/s impact: the cube leaves with a small
    # spin and rebound (measured 0.2 m/s, 0.7% of the impact speed), bounded here by 2%.
    h, v, wall_x, half_t = 0.005, 30.0, 1.0, 0.0025
    b = wpp.Builder()
    b.gravity = (0.0, 0.0, 0.0)
    b.add_shape(ShapeType.BOX, -1, pos=(wall_x, 0.0, 0.0), size=(half_t, 0.5, 0.5))
    body = b.add_body(mass=0.01, inertia=[0.01 * (2 * h) ** 2 / 6.0] * 3, pos=(0.0, 0.0, 0.0), lin_vel=(v, 0.0, 0.0))
    b.add_shape(ShapeType.BOX, body, size=(h, h, h))
    model = b.finalize(1, "cpu")
    s = wpp.Solver(model, wpp.SolverConfig(solver=solver))
    state, control = model.state(), model.control()
    x_max = -1.0
    for _ in range(50):
        s.step(state, state, control, DT)
        x = float(state.body_q.numpy()[0, 0, 0])
        assert x < wall_x - half_t - h + 1e-3, x
        x_max = max(x_max, x)
    s.check()
    assert x_max > wall_x - half_t - h - 1e-3  # it reached the wall
    assert abs(float(state.body_qd.numpy()[0, 0, 0])) < 0.02 * v
