"""Contact dynamics against closed forms: resting, Coulomb sliding and ramps, restitution, a
sphere pile, force read-out, and the compile-only-what-is-present rule. (Per-pair geometry is
checked against mj_collision in test_narrow_phase.py.)"""

import numpy as np
import pytest

import warpphys as wpp
from warpphys.types import ShapeType

G = 9.81


CUBE = np.array([[x, y, z] for x in (-0.1, 0.1) for y in (-0.1, 0.1) for z in (-0.1, 0.1)])


def scene(shapes, plane_quat=(0.0, 0.0, 0.0, 1.0), mu=0.5, e=0.0):
    """A static plane plus one body per (type, size, pos, quat, lin_vel) entry; a hull entry's
    size is its vertices."""
    b = wpp.Builder()
    b.add_shape(ShapeType.PLANE, -1, quat=plane_quat, friction=mu, restitution=e)
    for t, size, pos, quat, vel in shapes:
        m = 1.0
        verts = None
        if t == ShapeType.SPHERE:
            inertia = [0.4 * m * size[0] ** 2] * 3
        elif t == ShapeType.CYLINDER:
            r, h = size[0], size[1]
            side = m * (3 * r * r + 4 * h * h) / 12
            inertia = [side, side, 0.5 * m * r * r]
        else:
            if t == ShapeType.HULL:
                verts, size = np.asarray(size), (0, 0, 0)
            hx, hy, hz = np.abs(verts).max(axis=0) if verts is not None else size
            inertia = [m / 3 * (hy * hy + hz * hz), m / 3 * (hx * hx + hz * hz), m / 3 * (hx * hx + hy * hy)]
        body = b.add_body(mass=m, inertia=inertia, pos=pos, quat=quat, lin_vel=vel)
        b.add_shape(t, body, size=size, vertices=verts, friction=mu, restitution=e)
    return b.finalize(1, "cpu")


def run(model, seconds, solver, dt=0.002, record=None, iterations=None):
    s = wpp.Solver(model, wpp.SolverConfig(solver=solver, iterations=iterations))
    state, control = model.state(), model.control()
    out = []
    n = int(round(seconds / dt))
    every = record or n
    for _ in range(n // every):
        s.step(state, state, control, dt, steps=every)
        out.append((state.body_q.numpy()[0].copy(), state.body_qd.numpy()[0].copy()))
    s.check()
    return out


@pytest.mark.parametrize("solver", wpp.SolverType.maximal(), ids=lambda s: s.cli_name)
def test_sphere_and_box_rest_for_10_s(solver):
    # Resting contact: the soft contact holds the weight at a penetration g / (2 pi f)^2 (16 um at
    # the default f = 0.25 / dt); the box stands on its four corners, so it neither drifts nor
    # rotates.
    model = scene([(ShapeType.SPHERE, (0.1, 0, 0), (0, 0, 0.1), (0, 0, 0, 1), (0, 0, 0)),
                   (ShapeType.BOX, (0.1, 0.1, 0.1), (1, 0, 0.1), (0, 0, 0, 1), (0, 0, 0))])
    rec = run(model, 10.0, solver, record=500)
    for q, qd in rec:
        assert 0.1 - q[0, 2] < 1e-3 and 0.1 - q[1, 2] < 1e-3  # penetration
        assert np.abs(q[:, :2] - [[0, 0], [1, 0]]).max() < 1e-3  # horizontal drift
        assert 2 * np.arccos(min(1.0, abs(q[1, 6]))) < 0.01  # box rotation
    assert np.abs(rec[-1][1]).max() < 1e-3  # at rest


@pytest.mark.parametrize("solver", wpp.SolverType.maximal(), ids=lambda s: s.cli_name)
def test_cylinders_and_hull_rest_for_10_s(solver):
    # The generic convex routines: an upright cylinder stands on its cap (manifold on the rim), a
    # lying one on its side line (two ends), a hull cube on a face; same bounds as the resting
    # test above (soft-contact penetration, drift, rotation).
    r = np.sqrt(0.5)
    model = scene([(ShapeType.CYLINDER, (0.1, 0.2, 0), (0, 0, 0.2), (0, 0, 0, 1), (0, 0, 0)),
                   (ShapeType.CYLINDER, (0.1, 0.2, 0), (1, 0, 0.1), (r, 0, 0, r), (0, 0, 0)),
                   (ShapeType.HULL, CUBE, (2, 0, 0.1), (0, 0, 0, 1), (0, 0, 0))])
    q0 = model.state().body_q.numpy()[0]
    rec = run(model, 10.0, solver, record=500)
    for q, qd in rec:
        assert (q0[:, 2] - q[:, 2]).max() < 1e-3  # penetration
        assert np.abs(q[:, :2] - q0[:, :2]).max() < 1e-3  # horizontal drift
        rot = 2 * np.arccos(np.minimum(1.0, np.abs((q[:, 3:] * q0[:, 3:]).sum(axis=1))))
        assert rot.max() < 0.01
    assert np.abs(rec[-1][1]).max() < 1e-3  # at rest


@pytest.mark.parametrize("solver", wpp.SolverType.maximal(), ids=lambda s: s.cli_name)
def test_sliding_block_stops_at_v2_over_2_mu_g(solver):
    # Kinetic friction decelerates at mu g: the block stops after d = v^2 / (2 mu g).
    v, mu = 2.0, 0.5
    model = scene([(ShapeType.BOX, (0.1, 0.1, 0.1), (0, 0, 0.1), (0, 0, 0, 1), (v, 0, 0))], mu=mu)
    q, qd = run(model, 1.5, solver)[-1]
    d = v * v / (2 * mu * G)
    assert abs(q[0, 0] / d - 1) < 0.03, (q[0, 0], d)
    assert abs(qd[0, 0]) < 1e-3


@pytest.mark.parametrize("solver", wpp.SolverType.maximal(), ids=lambda s: s.cli_name)
@pytest.mark.parametrize("theta", [0.3, 0.6])
def test_ramp_holds_below_and_slides_above_the_friction_angle(solver, theta):
    # Ramp of angle theta, mu = 0.5 (friction angle 0.4636 rad): at rest when tan(theta) < mu,
    # else sliding down at a = g (sin theta - mu cos theta).
    mu = 0.5
    q = (0.0, np.sin(theta / 2), 0.0, np.cos(theta / 2))  # plane and box tilted about y
    n = np.array([np.sin(theta), 0.0, np.cos(theta)])
    start = 0.1 * n
    model = scene([(ShapeType.BOX, (0.1, 0.1, 0.1), tuple(start), q, (0, 0, 0))], plane_quat=q, mu=mu)
    T = 1.0
    # Every solver at its default iterations (Jacobi's 20 leave a creep of 0.4 mm in 1 s while
    # holding, measured; 40 leave 0.14 mm).
    holding = np.tan(theta) < mu
    qe, qde = run(model, T, solver)[-1]
    down = np.array([-np.cos(theta), 0.0, np.sin(theta)])  # slope direction, downhill is -down
    travelled = -(qe[0, :3] - start) @ down
    if holding:
        assert abs(travelled) < 1e-3, travelled
    else:
        a = G * (np.sin(theta) - mu * np.cos(theta))
        assert abs(travelled / (0.5 * a * T * T) - 1) < 0.03, (travelled, 0.5 * a * T * T)


@pytest.mark.parametrize("solver", wpp.SolverType.maximal(), ids=lambda s: s.cli_name)
def test_restitution_bounce_height_ratio_is_e_squared(solver):
    # Drop from h: impact speed sqrt(2 g h), rebound e times that, rebound height e^2 h.
    e, h, r = 0.5, 1.0, 0.05
    model = scene([(ShapeType.SPHERE, (r, 0, 0), (0, 0, r + h), (0, 0, 0, 1), (0, 0, 0))], e=e)
    rec = run(model, 1.2, solver, record=1)
    z = np.array([q[0, 2] for q, _ in rec]) - r
    first = int(np.argmax(np.array([qd[0, 2] for _, qd in rec]) > 0))  # first step moving up
    peak = z[first:].max()
    assert abs(peak / (e * e * h) - 1) < 0.05, (peak, e * e * h)


def test_only_present_pair_types_are_compiled():
    # Asserted on what the step kernel was built from (the routines inlined, the stage list).
    spheres = scene([(ShapeType.SPHERE, (0.1, 0, 0), (0, 0, 0.1), (0, 0, 0, 1), (0, 0, 0))])
    assert spheres.features.contact_types == ((int(ShapeType.PLANE), int(ShapeType.SPHERE)),)
    k = wpp.Solver(spheres).kernel
    assert k.pair_routines == ("collide_plane_sphere",)  # no box, no hull, no generic convex code
    assert "narrow phase" in k.stages and "all pairs" not in k.stages  # one sphere: no bounded pair
    mixed = scene([(ShapeType.BOX, (0.1, 0.1, 0.1), (0, 0, 0.1), (0, 0, 0, 1), (0, 0, 0)),
                   (ShapeType.HULL, CUBE, (1, 0, 0.1), (0, 0, 0, 1), (0, 0, 0))])
    assert set(wpp.Solver(mixed).kernel.pair_routines) == {"collide_plane_box", "collide_plane_convex",
                                                           "collide_convex"}
    chain, _ = wpp.load_mjcf(__import__("tests.conftest", fromlist=["x"]).scene_path("chain5.xml"))
    assert chain.features.contact_types == () and chain.features.pair_types == ()
    k = wpp.Solver(chain).kernel
    assert k.pair_routines == () and not {"aabbs", "narrow phase", "keep contacts"} & set(k.stages)


@pytest.mark.parametrize("solver", wpp.SolverType.maximal(), ids=lambda s: s.cli_name)
def test_sphere_pile_keeps_spheres_apart_and_gains_no_energy(solver):
    # scenes/sphere_pile.xml: 8 spheres (r = 0.1 m) dropped in a column. Contacts only remove
    # energy (inelastic, e = 0, friction), so E(t) <= E(0). Penetration: a soft contact of
    # frequency f carrying n spheres sinks n g / (2 pi f)^2; the column lands on its bottom
    # sphere, so the bound is that for all 8 (0.13 mm at f = 125 Hz), plus 1 mm for the impacts
    # (the resting test's bound).
    from .conftest import scene_path
    from .test_stability import mechanical_energy

    model, _ = wpp.load_mjcf(scene_path("sphere_pile.xml"), 1, "cpu")
    # Jacobi gets 40 iterations here: an 8-high column passes its load down one contact per
    # sweep, and the averaged sweep moves each contact a fraction of its correction. Measured,
    # the deepest sphere-sphere overlap against the bound of 1.13 mm: 0.99 mm at 20 iterations
    # (a thin margin), 0.32 mm at 40, 0.04 mm at 80.
    iterations = 40 if solver == wpp.SolverType.JACOBI else None
    s = wpp.Solver(model, wpp.SolverConfig(solver=solver, iterations=iterations))
    state, control = model.state(), model.control()
    e0 = mechanical_energy(model, state)[0]
    r = 0.1
    sink = 8 * G / (2 * np.pi * 0.25 / model.timestep) ** 2  # default contact_hertz = 0.25 / dt
    for _ in range(20):
        s.step(state, state, control, model.timestep, steps=50)
        s.check()
        p = state.body_q.numpy()[0, :, :3].astype(np.float64)
        dist = np.linalg.norm(p[:, None] - p[None], axis=-1) + np.eye(len(p))
        assert dist.min() > 2 * r - sink - 1e-3 and p[:, 2].min() > r - sink - 1e-3, (dist.min(), p[:, 2].min())
        assert mechanical_energy(model, state)[0] <= e0 + 1e-3


def test_contact_forces_sum_to_the_load():
    # Static scene: the plane carries each body's weight, F = m g up, and (box on four corners,
    # sphere on one point) no net torque about the COM.
    model = scene([(ShapeType.SPHERE, (0.1, 0, 0), (0, 0, 0.1), (0, 0, 0, 1), (0, 0, 0)),
                   (ShapeType.BOX, (0.1, 0.1, 0.1), (1, 0, 0.1), (0, 0, 0, 1), (0, 0, 0))])
    s = wpp.Solver(model)
    state, control = model.state(), model.control()
    s.step(state, state, control, 0.002, steps=500)
    f = s.contact_forces()[0]
    np.testing.assert_allclose(f[:, :3], [[0, 0, G], [0, 0, G]], atol=1e-3 * G)
    np.testing.assert_allclose(f[:, 3:], 0.0, atol=1e-3 * G * 0.1)


def boxes(positions, h=0.1, mu=0.6):
    b = wpp.Builder()
    b.add_shape(ShapeType.PLANE, -1, friction=mu)
    for p in positions:
        body = b.add_body(mass=1.0, inertia=[2.0 / 3.0 * h * h] * 3, pos=p)
        b.add_shape(ShapeType.BOX, body, size=(h, h, h), friction=mu)
    return b.finalize(1, "cpu")


# Every solver stacks at its default iterations. Jacobi passes a stack's load down one contact
# per sweep and moves each contact a fraction of its correction, so it is the closest: the
# 10-stack's top moves 5.8 mm in 10 s at its default 20 iterations (measured); the 5-row
# pyramid, 1.3 mm.


@pytest.mark.parametrize("solver", wpp.SolverType.maximal(), ids=lambda s: s.cli_name)
def test_stack_of_10_boxes_stands_10_s(solver):
    # 10 boxes (0.2 m) stacked: after 10 s the top box has moved less than 1 cm.
    model = boxes([(0.0, 0.0, 0.1 + 0.2 * i) for i in range(10)])
    q0 = model.state().body_q.numpy()[0]
    q, _ = run(model, 10.0, solver)[-1]
    assert np.linalg.norm(q[-1, :3] - q0[-1, :3]) < 0.01, q[-1, :3] - q0[-1, :3]


@pytest.mark.parametrize("solver", wpp.SolverType.maximal(), ids=lambda s: s.cli_name)
def test_pyramid_of_15_boxes_stands(solver):
    # Rows of 5, 4, 3, 2, 1 boxes, 2 mm apart: every box stays within 1 cm of where it started
    # over 5 s, every solver at its default iterations.
    pos = [(-0.4 + 0.1 * r + 0.202 * i, 0.0, 0.1 + 0.2 * r) for r in range(5) for i in range(5 - r)]
    model = boxes(pos)
    q0 = model.state().body_q.numpy()[0]
    q, _ = run(model, 5.0, solver)[-1]
    assert np.linalg.norm(q[:, :3] - q0[:, :3], axis=1).max() < 0.01


def test_box_pile_settles_on_device(device):
    # scenes/box_pile.xml (the make-run demo) on every available device: after 3 s the 8 boxes
    # have come to rest (every body slower than 1 cm/s) with the soft contacts' penetration under
    # the 1 mm of the resting test, in every world alike (worlds are independent copies).
    from .conftest import scene_path

    model, _ = wpp.load_mjcf(scene_path("box_pile.xml"), 3, device)
    s = wpp.Solver(model)
    state, control = model.state(), model.control()
    s.step(state, state, control, model.timestep, steps=1499)
    v0 = state.body_qd.numpy()[..., :3].astype(np.float64)
    s.step(state, state, control, model.timestep)
    s.check()
    qd = state.body_qd.numpy()
    # Momentum balance of the whole pile over the last step: the contact forces (box-box ones
    # cancel in pairs) equal dp/dt - M g, to the float32 round-off of the 628 N sum (1e-7
    # relative per operation; measured 4e-5 N, bound 1e-3 N).
    mass = model.body_mass.numpy()[0].astype(np.float64)
    dp = (mass[:, None] * (qd[..., :3] - v0)).sum(axis=1) / model.timestep
    f = s.contact_forces()[:, :, :3].sum(axis=1)
    np.testing.assert_allclose(f, dp - mass.sum() * np.array([0.0, 0.0, -G]), atol=1e-3)
    assert abs(f[0, 2] / (mass.sum() * G) - 1.0) < 0.01  # at rest: the weight
    assert np.linalg.norm(qd[..., :3], axis=-1).max() < 0.01
    for w in range(3):
        assert s.contacts(w)["depth"].max() < 1e-3
    q = state.body_q.numpy()
    np.testing.assert_array_equal(q[0], q[1])
    np.testing.assert_array_equal(q[0], q[2])
