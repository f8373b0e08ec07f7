"""MJCF <option><flag>: every MuJoCo disable / enable bit is honoured, has no effect on what
warpphys computes, or is refused with one line naming it (warpphys.mjcf.DISABLE_POLICY,
ENABLE_POLICY).

Honoured flags are checked against MuJoCo on the same flagged model, with the oracle tolerance
of test_oracle_mujoco.py: both are first-order integrators, so warpphys must lie within
2 e_mj + 1e-4 m of MuJoCo's body COM path, e_mj being MuJoCo's own distance from its RK4 at
dt / 10 (the 1e-4 m floor is float32 round-off over the run). Each also asserts the effect the
flag has in closed form (a pendulum swinging through its range, no energy lost, free fall)."""

import mujoco
import numpy as np
import pytest

import warpphys as wpp
from warpphys.diagnostics import body_com
from warpphys.errors import SceneError
from warpphys.kernels import constants as kc
from warpphys.mjcf import DISABLE_POLICY, ENABLE_POLICY
from warpphys.oracle import mj_body_q, mj_body_qd, write_state

G = 9.81


def pendulum(joint="", flags="", extra="", qvel=0.0):
    """A 1 m capsule pendulum on a hinge about y (contact-free), started at 0.2 rad with qvel."""
    return f"""<mujoco><option timestep="0.002" gravity="0 0 -{G}"><flag {flags}/></option>
      <default><geom contype="0" conaffinity="0" density="1000"/></default>
      <worldbody><body name="link" pos="0 0 2">
        <joint name="hinge" type="hinge" axis="0 1 0" {joint}/>
        <geom type="capsule" fromto="0 0 0 0 0 -1" size="0.03"/>
      </body>{extra}</worldbody>
      <keyframe><key qpos="0.2" qvel="{qvel}"/></keyframe></mujoco>"""


def against_mujoco(text, seconds=1.0, solver=wpp.SolverType.PGS):
    """(max |x_ours - x_mj|, e_mj, our COM path (T, B, 3), MuJoCo's (T, B, 3)) over ``seconds``."""
    model, m = wpp.load_mjcf(text, 1, "cpu", is_xml=True)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    ref_m = mujoco.MjModel.from_xml_string(text)
    ref_m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    ref_m.opt.timestep = m.opt.timestep / 10
    ref = mujoco.MjData(ref_m)
    ref.qpos[:], ref.qvel[:] = d.qpos, d.qvel
    state, control = model.state(), model.control()
    write_state(state, 0, mj_body_q(m, d), mj_body_qd(m, d))
    s = wpp.Solver(model, wpp.SolverConfig(solver=solver))
    ours, theirs = [], []
    e_mj = 0.0
    for _ in range(int(round(seconds / m.opt.timestep))):
        mujoco.mj_step(m, d)
        mujoco.mj_step(ref_m, ref, 10)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_kinematics(ref_m, ref)
        s.step(state, state, control, m.opt.timestep)
        ours.append(body_com(model, state)[0].copy())
        theirs.append(d.xipos[1:].copy())
        e_mj = max(e_mj, np.abs(d.xipos[1:] - ref.xipos[1:]).max())
    s.check()
    ours, theirs = np.array(ours), np.array(theirs)
    return np.abs(ours - theirs).max(), e_mj, ours, theirs, model


def swing_angle(com):
    """Pendulum angle [rad] about y from the COM path of the link (hinge at z = 2, COM below)."""
    return np.arctan2(-com[:, 0, 0], 2.0 - com[:, 0, 2])


def test_mask_constants_and_every_flag_is_classified():
    # The masks the solvers read are MuJoCo's own values; every bit of the installed MuJoCo is
    # in a policy table (a new bit fails here until it is classified).
    D = mujoco.mjtDisableBit
    for name in ("CONSTRAINT", "EQUALITY", "FRICTIONLOSS", "LIMIT", "CONTACT", "SPRING", "DAMPER",
                 "GRAVITY", "CLAMPCTRL", "WARMSTART", "FILTERPARENT", "ACTUATION"):
        assert getattr(kc, f"MJ_DSBL_{name}") == int(getattr(D, f"mjDSBL_{name}"))
    for enum, policy in ((D, DISABLE_POLICY), (mujoco.mjtEnableBit, ENABLE_POLICY)):
        names = {k.split("_", 1)[1].lower() for k in enum.__members__ if not k.startswith("mjN")}
        assert names == set(policy), names ^ set(policy)


def test_limit_disabled_pendulum_swings_through_its_range():
    # Range +-0.3 rad, started at 0.2 rad with 3 rad/s: energy carries it to
    # acos(cos 0.2 - w^2 I / (2 m g l_c)) ~ 0.8 rad, well past the range MuJoCo switched off.
    text = pendulum('limited="true" range="-0.3 0.3"', 'limit="disable"', qvel=3.0)
    err, e_mj, ours, theirs, model = against_mujoco(text)
    assert not model.features.has_limit and model.mj_disable_flags == int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
    assert swing_angle(theirs).max() > 0.6 and swing_angle(ours).max() > 0.6
    assert err <= 2 * e_mj + 1e-4, (err, e_mj)
    # The same model with the flag enabled keeps its limit row (the flag made the difference).
    limited, _ = wpp.load_mjcf(pendulum('limited="true" range="-0.3 0.3"', qvel=3.0), 1, "cpu", is_xml=True)
    assert limited.features.has_limit


def test_damper_disabled_pendulum_keeps_its_energy():
    # damping = 5 N m s would stop the swing within a second; disabled, the amplitude stays at
    # 0.2 rad like MuJoCo's (semi-implicit Euler: bounded energy error, O(dt)).
    err, e_mj, ours, theirs, model = against_mujoco(pendulum('damping="5"', 'damper="disable"'), seconds=2.0)
    assert not model.features.has_drive
    assert err <= 2 * e_mj + 1e-4, (err, e_mj)
    late = swing_angle(ours)[-500:]  # the last second: a full period (2.0 s at 1 m)
    assert abs(np.abs(late).max() - 0.2) < 0.01 and abs(np.abs(swing_angle(theirs)[-500:]).max() - 0.2) < 0.01


def test_spring_disabled_pendulum_swings_at_the_gravity_period():
    # stiffness = 200 N m / rad would dominate (period ~0.4 s); disabled, the small-angle period
    # is the compound pendulum's 2 pi sqrt(I / (m g l_c)) like MuJoCo's.
    err, e_mj, ours, _, model = against_mujoco(pendulum('stiffness="200"', 'spring="disable"'), seconds=2.0)
    assert not model.features.has_drive
    assert err <= 2 * e_mj + 1e-4, (err, e_mj)
    phi = swing_angle(ours)
    t = np.arange(1, len(phi) + 1) * 0.002
    i = np.nonzero((phi[:-1] > 0) & (phi[1:] <= 0))[0]
    assert len(i) >= 1
    # A 1 m capsule of radius 3 cm: COM 0.5 m below the hinge, I about the hinge ~ m l^2 / 3
    # (the caps and radius add ~0.3%); the first downward crossing is a quarter period.
    quarter = t[i[0]]
    period = 2 * np.pi * np.sqrt((1.0 / 3) / (G * 0.5))
    assert abs(4 * quarter / period - 1) < 0.02, (4 * quarter, period)


def test_constraint_disabled_box_falls_through_the_floor():
    # No contact and no limit rows: a free box over a plane falls freely, z = z0 - g t^2 / 2,
    # as in MuJoCo (semi-implicit Euler: z_n = z0 - g dt^2 n (n + 1) / 2, which both follow).
    text = f"""<mujoco><option timestep="0.002" gravity="0 0 -{G}"><flag constraint="disable"/></option>
      <worldbody><geom type="plane" size="5 5 .1"/>
        <body name="box" pos="0 0 0.2"><freejoint/><geom type="box" size=".1 .1 .1"/></body>
      </worldbody><keyframe><key qpos="0 0 0.2 1 0 0 0"/></keyframe></mujoco>"""
    err, e_mj, ours, theirs, model = against_mujoco(text, seconds=0.5)
    assert model.features.contact_types == ()
    n = np.arange(1, len(ours) + 1)
    np.testing.assert_allclose(ours[:, 0, 2], 0.2 - G * 0.002 ** 2 * n * (n + 1) / 2, atol=1e-5)
    assert ours[-1, 0, 2] < -0.9 and theirs[-1, 0, 2] < -0.9  # well through the floor
    assert err <= 2 * e_mj + 1e-4


def test_frictionloss_and_equality_disabled_are_dropped_like_mujoco():
    # Without the flags the maximal solver refuses frictionloss and the importer refuses
    # equalities; disabled, MuJoCo ignores them and so does warpphys: the pendulum swings free.
    extra = '<body name="free" pos="2 0 1"><freejoint/><geom type="sphere" size=".1"/></body>'
    eq = "<equality><weld body1=\"free\"/></equality>"
    text = pendulum('frictionloss="2"', 'frictionloss="disable" equality="disable"', extra).replace(
        "<keyframe>", eq + "<keyframe>").replace('qpos="0.2"', 'qpos="0.2 2 0 1 1 0 0 0"').replace(
        'qvel="0.0"', 'qvel="0 0 0 0 0 0 0"')
    err, e_mj, ours, theirs, _ = against_mujoco(text)
    assert err <= 2 * e_mj + 1e-4, (err, e_mj)
    assert abs(swing_angle(ours)).max() > 0.19  # friction loss of 2 N m would hold it at 0.2
    assert ours[-1, 1, 2] < 1.0 - 0.5 * G * 0.9  # the un-welded sphere fell


def test_warmstart_disabled_starts_every_solve_from_zero():
    # A box resting on a plane: with the flag the solver's warm start is 0 (unless set), the
    # same steps as SolverConfig(warm_start=0) on the flagless model, and not those of the
    # default warm start.
    box = """<mujoco><option timestep="0.002">{flag}</option><worldbody><geom type="plane" size="5 5 .1"/>
      <body pos="0 0 0.1"><freejoint/><geom type="box" size=".1 .1 .1"/></body></worldbody></mujoco>"""
    flagged, _ = wpp.load_mjcf(box.format(flag='<flag warmstart="disable"/>'), 1, "cpu", is_xml=True)
    plain, _ = wpp.load_mjcf(box.format(flag=""), 1, "cpu", is_xml=True)

    def run(model, config):
        s = wpp.Solver(model, config)
        state, control = model.state(), model.control()
        s.step(state, state, control, 0.002, steps=200)
        return s.config.warm_start, state.body_q.numpy()[0]

    w, q = run(flagged, wpp.SolverConfig())
    assert w == 0.0
    _, q_cold = run(plain, wpp.SolverConfig(warm_start=0.0))
    _, q_warm = run(plain, wpp.SolverConfig())
    np.testing.assert_array_equal(q, q_cold)
    assert np.abs(q - q_warm).max() > 0.0
    assert run(flagged, wpp.SolverConfig(warm_start=1.0))[0] == 1.0  # an explicit choice wins


NO_EFFECT = ['refsafe="disable"', 'sensor="disable"', 'midphase="disable"', 'autoreset="disable"',
             'nativeccd="disable"', 'island="disable"', 'eulerdamp="disable"', 'multiccd="disable"',
             'actuation="disable"', 'clampctrl="disable"', 'energy="enable"', 'fwdinv="enable"',
             'invdiscrete="enable"', 'diagexact="enable"', 'speculative="enable"']


@pytest.mark.parametrize("flag", NO_EFFECT)
def test_no_effect_flags_leave_the_model_unchanged(flag):
    # On this model (no sensors, actuators, damping, meshes or cylinders) these flags change
    # nothing warpphys computes: the same rows and the bitwise same 200 steps as without it.
    def run(text):
        model, m = wpp.load_mjcf(text, 1, "cpu", is_xml=True)
        s = wpp.Solver(model)
        state, control = model.state(), model.control()
        s.step(state, state, control, 0.002, steps=200)
        return model, state.body_q.numpy()

    flagged, q = run(pendulum(flags=flag))
    plain, q0 = run(pendulum())
    assert flagged.row_count == plain.row_count and flagged.features == plain.features
    np.testing.assert_array_equal(q, q0)
    assert flagged.mj_disable_flags | flagged.mj_enable_flags  # the mask is kept for the solvers


REFUSED = {
    "override": ('override="enable"', "", ""),
    "sleep": ('sleep="enable"', "", ""),
    "eulerdamp": ('eulerdamp="disable"', 'damping="1"', ""),
    "multiccd": ('multiccd="disable"', "",
                 '<body pos="3 0 1"><freejoint/><geom type="cylinder" size=".1 .1"/></body>'),
}
# actuation and clampctrl are honoured by the reduced solver, which runs actuators
# (tests/test_actuators.py checks both against MuJoCo).


@pytest.mark.parametrize("flag", sorted(REFUSED))
def test_refused_flags_raise_one_line_naming_the_flag(flag):
    flags, joint, extra = REFUSED[flag]
    text = pendulum(joint, flags, extra)
    with pytest.raises(SceneError) as e:
        wpp.load_mjcf(text, 1, "cpu", is_xml=True)
    msg = str(e.value)
    assert "\n" not in msg and f"<flag {flags}/>" in msg and "not supported" in msg, msg
