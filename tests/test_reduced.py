"""The reduced-coordinate solver (SolverType.REDUCED) in numbers: MuJoCo as the oracle on the
same models, closed forms where there is one.

(a) contact-free models against MuJoCo's Euler and a fine RK4 reference; step by step against
    MuJoCo's Euler to float32 rounding;
(b) a stiff position drive (kp = 1e5 at dt = 10 ms) settles with the implicit stiffness and
    diverges without it (as MuJoCo's Euler does); an actuated arm tracks a target like MuJoCo;
(c) joint drift of a swinging 10-link chain (reduced: none by construction; maximal: bounded)
    and the energy drift of the undamped chain;
(d) a world's result is bitwise independent of its index and of the world count;
(e) contact models (dm_control, Gymnasium) against MuJoCo on settled quantities.

The third-party models need dm_control / gymnasium (``pip install -e ".[models]"``); their
cases skip without them.
"""

from __future__ import annotations

import importlib.util
import os
import warnings

import mujoco
import numpy as np
import pytest

import warpphys as wpp
from warpphys.diagnostics import joint_errors
from warpphys.errors import SceneError, SimulationError
from warpphys.oracle import mj_body_q, perturbed_start, reference_model
from warpphys.solver import soft_step
from warpphys.tree import joint_q_to_qpos, qpos_to_joint_q

from .conftest import scene_path

EULER = int(mujoco.mjtIntegrator.mjINT_EULER)
RK4 = int(mujoco.mjtIntegrator.mjINT_RK4)


def package_model(package: str, name: str) -> str:
    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        pytest.skip(f"{package} is not installed")
    root = spec.submodule_search_locations[0]
    sub = ("suite",) if package == "dm_control" else ("envs", "mujoco", "assets")
    return os.path.join(root, *sub, name)


def model_path(key: str) -> str:
    """'scenes/x.xml', 'dm/x.xml' or 'gym/x.xml' -> a file path (skips a missing package)."""
    where, name = key.split("/", 1)
    if where == "scenes":
        return scene_path(name)
    return package_model("dm_control" if where == "dm" else "gymnasium", name)


def load(path_or_xml: str, worlds: int = 1, **config):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # integrator conversion notes, sensors
        model, mjm = wpp.load_mjcf(path_or_xml, world_count=worlds, device="cpu")
    solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED, **config))
    return model, mjm, solver


def set_start(solver, state, mjm, qpos: np.ndarray, qvel: np.ndarray) -> None:
    """Write MuJoCo (qpos, qvel) (W, nq) / (W, nv) into ``state`` and forward it."""
    W = state.joint_q.shape[0]
    state.joint_q.assign(np.broadcast_to(qpos_to_joint_q(mjm, qpos), (W, mjm.nq)).astype(np.float32))
    state.joint_qd.assign(np.broadcast_to(qvel, (W, mjm.nv)).astype(np.float32))
    solver.forward(state)


def euler_twin(path_or_xml: str, is_xml: bool = False):
    """MuJoCo's model of the same file, stepped with the integrator the reduced solver uses:
    Euler stays Euler, RK4 becomes Euler (the loader converts it), implicit* stay."""
    m = mujoco.MjModel.from_xml_string(path_or_xml) if is_xml else mujoco.MjModel.from_xml_path(path_or_xml)
    if int(m.opt.integrator) == RK4:
        m.opt.integrator = EULER
    return m


def rot_err(q: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
    """Angle [rad] between (x, y, z, w) quaternions, elementwise over leading axes: 2 atan2(|v|,
    |w|) of the relative rotation q_ref^-1 q (well conditioned at small angles, unlike acos of
    the dot product, which float32 inputs leave 5e-4 rad uncertain)."""
    a, b = np.asarray(q, np.float64), np.asarray(q_ref, np.float64)
    bv, bw = -b[..., :3], b[..., 3:]
    av, aw = a[..., :3], a[..., 3:]
    v = bw * av + aw * bv + np.cross(bv, av)
    w = bw * aw - np.sum(bv * av, axis=-1, keepdims=True)
    return 2.0 * np.arctan2(np.linalg.norm(v, axis=-1), np.abs(w[..., 0]))


# --------------------------------------------------------------------------------------------
# (a) contact-free oracle
# --------------------------------------------------------------------------------------------
FREE_MODELS = ["scenes/pendulum.xml", "scenes/double_pendulum.xml", "scenes/chain5.xml", "scenes/cartpole.xml",
               "scenes/ball_pendulum.xml", "scenes/floating_base.xml", "scenes/free_spin.xml",
               "dm/pendulum.xml", "dm/acrobot.xml", "gym/inverted_pendulum.xml",
               "gym/inverted_double_pendulum.xml", "gym/reacher.xml"]


def run_free(key: str, seconds: float = 2.0):
    """Reduced solver, MuJoCo's Euler twin, the twin with its state rounded to float32 every
    step, and MuJoCo RK4 at dt / 10, from the same perturbed start with zero control.

    Returns (T, B, 7) body poses of each and the warpphys model."""
    path = model_path(key)
    model, mjm, solver = load(path)
    dt = float(mjm.opt.timestep)
    steps = int(round(seconds / dt))
    m_e = euler_twin(path)
    d0 = perturbed_start(m_e, seed=3)
    d_e, d_32 = mujoco.MjData(m_e), mujoco.MjData(m_e)
    ref_m = reference_model(path, dt, refine=10)
    d_ref = mujoco.MjData(ref_m)
    for d in (d_e, d_32, d_ref):
        d.qpos[:], d.qvel[:] = d0.qpos, d0.qvel
    # The float32 twin starts rounded, as the reduced solver's state does.
    d_32.qpos[:], d_32.qvel[:] = d0.qpos.astype(np.float32), d0.qvel.astype(np.float32)
    state, control = model.state(), model.control()
    set_start(solver, state, mjm, d0.qpos, d0.qvel)
    out = {k: np.zeros((steps, mjm.nbody - 1, 7)) for k in ("ours", "mj", "mj32", "ref")}
    constrained = 0
    for k in range(steps):
        solver.step(state, state, control, dt)
        mujoco.mj_step(m_e, d_e)
        constrained += d_e.nefc > 0
        mujoco.mj_step(m_e, d_32)
        d_32.qpos[:] = d_32.qpos.astype(np.float32)
        d_32.qvel[:] = d_32.qvel.astype(np.float32)
        for _ in range(10):
            mujoco.mj_step(ref_m, d_ref)
        for d, mm in ((d_e, m_e), (d_32, m_e), (d_ref, ref_m)):
            mujoco.mj_kinematics(mm, d)
        out["ours"][k] = state.body_q.numpy()[0]
        out["mj"][k], out["mj32"][k], out["ref"][k] = mj_body_q(m_e, d_e), mj_body_q(m_e, d_32), mj_body_q(ref_m, d_ref)
    solver.check()
    return out, model, m_e, constrained


def pose_err(a: np.ndarray, b: np.ndarray) -> tuple:
    return float(np.abs(a[..., :3] - b[..., :3]).max()), float(rot_err(a[..., 3:], b[..., 3:]).max())


# Float32 tolerance of the step-by-step comparison. The reduced solver computes in float32;
# MuJoCo in float64. Each step rounds every coordinate by up to 2^-24 relative (~6e-8 of a 1 m /
# 1 rad scale, the size of these models), so n steps accumulate up to n 2^-24 when the error is
# systematic (the ball joint's renormalized quaternion: 7.8e-5 rad over 1000 steps, where MuJoCo's
# own float32-rounded twin stays at 2e-6), and a chaotic motion amplifies rounding beyond that:
# e32, the divergence of MuJoCo's float64 trajectory from itself when its state is rounded to
# float32 after every step, measures that amplification on the very trajectory. The solver
# rounds several times per step (kinematics, mass matrix, factor, solve), the twin once, hence a
# factor: tolerance 8 max(e32, n 2^-24). Measured ours-vs-MuJoCo / max(e32, n 2^-24): at most
# 4.0 (inverted_double_pendulum rotations), 2.7 (chain5), 1.4 and below elsewhere.
F32 = 2.0 ** -24


@pytest.mark.parametrize("key", FREE_MODELS)
def test_contact_free_oracle(key):
    """2 s from a perturbed start (oracle.perturbed_start seed 3), zero control, the model's own
    timestep. Accuracy: the reduced solver's body poses (frame positions [m], orientations
    [rad]) stay within 3 x MuJoCo's own Euler error against RK4 at dt / 10 (plus the float32
    tolerance for models where MuJoCo's error is 0, e.g. a pendulum's frame at its hinge).
    Measured (max over 2 s and bodies, position m / rotation rad), MuJoCo Euler vs RK4 -> reduced
    vs RK4: chain5 0.0935 / 1.157 -> 0.0935 / 1.157, cartpole 0.0100 / 0.204 -> 0.0100 / 0.204,
    acrobot 0.916 / 0.968 -> 0.916 / 0.968, inverted_double_pendulum 1.017 / 3.138 -> same,
    ball_pendulum - / 0.0118 -> - / 0.0117, free_spin 1e-12 / 0.0158 -> 1.9e-5 / 0.0158: the
    same first-order error as MuJoCo's Euler (ratio 1.00).
    Step by step: where MuJoCo's twin (integrator Euler; RK4 models run as Euler, which the
    loader does) never activates a constraint (no limit or contact row in 2 s: MuJoCo's soft
    constraint solver and the reduced solver's limit rows are different discretizations), the
    poses agree within the float32 tolerance above."""
    out, model, m_e, constrained = run_free(key)
    n = out["ours"].shape[0]
    e_mj = pose_err(out["mj"], out["ref"])
    e_ours = pose_err(out["ours"], out["ref"])
    e_step = pose_err(out["ours"], out["mj"])
    e_32 = pose_err(out["mj32"], out["mj"])
    tol = [8.0 * max(e, n * F32) for e in e_32]
    msg = (f"{key}: mj-ref {e_mj}, ours-ref {e_ours}, ours-mj {e_step}, float32 tolerance {tol},"
           f" steps with MuJoCo constraints {constrained}")
    for k in range(2):
        assert e_ours[k] <= 3.0 * e_mj[k] + tol[k], msg
    if len(model.features.contact_types) == 0 and constrained == 0:
        for k in range(2):
            assert e_step[k] <= tol[k], msg
    else:
        # The models that hit a limit (gym inverted_pendulum's hinge at 90 deg, reacher's
        # ranges) are covered by the accuracy bound only.
        assert key in ("gym/inverted_pendulum.xml", "gym/reacher.xml"), msg


# --------------------------------------------------------------------------------------------
# (b) stiff drive, actuated arm
# --------------------------------------------------------------------------------------------
STIFF_XML = """
<mujoco model="stiff_drive">
  <option timestep="0.01"/>
  <worldbody>
    <body name="link">
      <joint name="hinge" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.02" mass="1" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator><position name="drive" joint="hinge" kp="1e5"/></actuator>
</mujoco>
"""


def test_stiff_drive_implicit_settles_explicit_diverges():
    """kp = 1e5 N m/rad on a 1 kg, 0.5 m link about its end (I = m L^2 / 3 + capsule caps ~
    0.085 kg m^2): omega dt = sqrt(kp / I) dt ~ 11 at dt = 10 ms, far past the explicit
    (symplectic Euler) stability limit omega dt = 2. Target 0.5 rad, start at 0.
    Reduced, default implicit_stiffness_ratio (dt^2 kp = 10 >= I: implicit): settles at the
    static equilibrium kp (q - target) = m g (L / 2) cos q (2.15e-5 rad past the target) within
    1e-6 rad, |qd| < 1e-4 rad/s after 1 s.
    Reduced with implicit_stiffness_ratio = inf (MuJoCo's explicit springs) and MuJoCo's Euler
    itself: non-finite, or |q - target| grown 1e6 times within 100 steps."""
    target = 0.5
    model, mjm, solver = load(STIFF_XML)
    state, control = model.state(), model.control()
    control.ctrl.assign(np.full((1, 1), target, np.float32))
    dt = float(mjm.opt.timestep)
    solver.step(state, state, control, dt, steps=100)
    solver.check()
    q, qd = float(state.joint_q.numpy()[0, 0]), float(state.joint_qd.numpy()[0, 0])
    offset = 1.0 * 9.81 * 0.25 * np.cos(q) / 1e5
    print(f"\nimplicit: q - target {q - target:.3e} (static {offset:.3e}) qd {qd:.2e}")
    assert abs(q - (target + offset)) <= 1e-6 and abs(qd) <= 1e-4, (q, qd, offset)

    model_x, _, solver_x = load(STIFF_XML, implicit_stiffness_ratio=float("inf"))
    state_x, control_x = model_x.state(), model_x.control()
    control_x.ctrl.assign(np.full((1, 1), target, np.float32))
    err = []
    for _ in range(100):
        solver_x.step(state_x, state_x, control_x, dt)
        err.append(abs(float(state_x.joint_q.numpy()[0, 0]) - target))
    with pytest.raises(SimulationError):
        solver_x.check()  # flagged non-finite / diverging
    d = mujoco.MjData(mjm)
    d.ctrl[0] = target
    err_mj = []
    for _ in range(100):
        mujoco.mj_step(mjm, d)
        err_mj.append(abs(float(d.qpos[0]) - target))
        if d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number:
            break  # MuJoCo resets a diverged state to qpos0 and warns: stop at the reset
    err, err_mj = np.asarray(err), np.asarray(err_mj)
    print(f"explicit: |q - target| max {np.nanmax(err):.2e} finite {np.isfinite(err).all()}; MuJoCo max"
          f" {err_mj.max():.2e}, bad-qacc warnings {d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number}")
    for e in (err, err_mj):
        # Growing: 1e3 x the initial error of 0.5 rad (a stable explicit step never leaves the
        # initial amplitude: the spring stores 0.5 kp 0.5^2 and nothing adds energy), or not finite.
        assert (not np.isfinite(e).all()) or np.nanmax(e) >= 1e3 * target, e[:5]


ARM_XML = """
<mujoco model="arm">
  <option timestep="0.002"/>
  <default><geom type="capsule" size="0.03" contype="0" conaffinity="0" density="1000"/></default>
  <worldbody>
    <body name="upper">
      <joint name="shoulder" type="hinge" axis="0 1 0" damping="6"/>
      <geom fromto="0 0 0 0.4 0 0"/>
      <body name="fore" pos="0.4 0 0">
        <joint name="elbow" type="hinge" axis="0 1 0" damping="3"/>
        <geom fromto="0 0 0 0.3 0 0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position joint="shoulder" kp="60"/>
    <position joint="elbow" kp="30"/>
  </actuator>
</mujoco>
"""


def test_arm_tracks_target_like_mujoco():
    """A 2-link arm (1.2 + 0.9 kg capsules) in a vertical plane with position actuators kp = 60 /
    30 N m/rad and joint damping 6 / 3 N m s/rad at dt = 2 ms (omega dt ~ 0.02: explicit in both
    solvers) tracks ctrl = (0.6, -0.4) rad for 3 s: the joint angles follow MuJoCo's Euler step by
    step within the float32 tolerance of test_contact_free_oracle (measured 5e-7 rad against a
    tolerance of 7e-4), both settle (|qd| < 1e-3 rad/s), and the rest pose is the static
    equilibrium kp (target - q) = qfrc_bias(q, 0) (gravity torque from MuJoCo at our final q;
    0.1 / 0.04 rad off the target) within the damping torque of the residual speed + 1e-3 N m."""
    model, mjm, solver = load(ARM_XML)
    state, control = model.state(), model.control()
    ctrl = np.array([0.6, -0.4])
    control.ctrl.assign(ctrl[None].astype(np.float32))
    d, d32 = mujoco.MjData(mjm), mujoco.MjData(mjm)
    d.ctrl[:] = d32.ctrl[:] = ctrl
    n = int(round(3.0 / mjm.opt.timestep))
    err = e32 = 0.0
    for _ in range(n):
        solver.step(state, state, control, mjm.opt.timestep)
        mujoco.mj_step(mjm, d)
        mujoco.mj_step(mjm, d32)
        d32.qpos[:], d32.qvel[:] = d32.qpos.astype(np.float32), d32.qvel.astype(np.float32)
        err = max(err, np.abs(state.joint_q.numpy()[0] - d.qpos).max())
        e32 = max(e32, np.abs(d32.qpos - d.qpos).max())
    q, qd = state.joint_q.numpy()[0], state.joint_qd.numpy()[0]
    tol = 8.0 * max(e32, n * F32)
    print(f"\narm: max |q - q_mj| {err:.2e} (tol {tol:.2e}), q - target {q - ctrl}, qd {qd}")
    assert err <= tol, (err, tol)
    assert np.abs(qd).max() <= 1e-3 and np.abs(d.qvel).max() <= 1e-3, (qd, d.qvel)
    dq = mujoco.MjData(mjm)
    dq.qpos[:] = q
    mujoco.mj_forward(mjm, dq)
    kp, damping = np.array([60.0, 30.0]), np.array([6.0, 3.0])
    residual = kp * (ctrl - q) - dq.qfrc_bias
    assert np.all(np.abs(residual) <= damping * np.abs(qd) + 1e-3), residual
    assert np.abs(q - ctrl).max() >= 0.03, q - ctrl  # gravity-loaded: not trivially at the target


# --------------------------------------------------------------------------------------------
# (c) joint drift and energy of a 10-link chain
# --------------------------------------------------------------------------------------------
def chain_xml(n: int = 10, damping: float = 0.0, dt: float = 0.002) -> str:
    """n capsule links of 0.1 m (0.2 kg each... density 1000, radius 0.02) hinged about y,
    starting horizontal along +x (qpos0), so the chain swings down from rest."""
    body = ""
    for i in reversed(range(n)):
        inner = body
        pos = "0 0 0" if i == 0 else "0.1 0 0"
        body = (f'<body name="l{i}" pos="{pos}"><joint name="j{i}" type="hinge" axis="0 1 0" damping="{damping}"/>'
                f'<geom fromto="0 0 0 0.1 0 0"/>{inner}</body>')
    return (f'<mujoco model="chain{n}"><option timestep="{dt}"><flag energy="enable"/></option>'
            '<default><geom type="capsule" size="0.02" contype="0" conaffinity="0" density="1000"/></default>'
            f'<worldbody>{body}</worldbody></mujoco>')


def test_chain_joint_drift_reduced_none_maximal_bounded():
    """10-link chain swinging for 10 s at dt = 2 ms from horizontal. Anchor separation
    (warpphys.diagnostics.joint_errors): reduced, where joints are not constraints, only the
    float32 rounding of forward kinematics: <= 10 links x 1 m x 2^-24 x 4 = 2.4e-6 m. Maximal
    solvers at their defaults: a velocity-level step lets a joint open by (w dt)^2 per unit lever
    per step and the soft step removes the fraction dt * bias_rate of it, so the error stays
    below 2 (w dt)^2 / (dt bias_rate) x 1 m (the chain's length), with w the largest angular
    speed of the run (tests/test_oracle_mujoco.py's bound). Measured: reduced 4.6e-8 m; jacobi
    1.1e-3 m (w_max 51 rad/s, bound 0.047 m), colored-gs 2.0e-3 m and pgs 2.1e-3 m (w_max 95,
    bound 0.16 m)."""
    xml = chain_xml()
    dt, chunk, seconds = 0.002, 50, 10.0
    results = {}
    for solver_type in (wpp.SolverType.REDUCED,) + tuple(wpp.SolverType.maximal()):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            model, mjm = wpp.load_mjcf(xml, world_count=1, device="cpu")
        solver = wpp.Solver(model, wpp.SolverConfig(solver=solver_type))
        state, control = model.state(), model.control()
        sep_max = w_max = 0.0
        for _ in range(int(round(seconds / dt)) // chunk):
            solver.step(state, state, control, dt, steps=chunk)
            sep, _ = joint_errors(model, state)
            sep_max = max(sep_max, float(sep.max()))
            w_max = max(w_max, float(np.linalg.norm(state.body_qd.numpy()[0, :, 3:], axis=-1).max()))
        solver.check()
        results[solver_type] = (sep_max, w_max, solver.config.joint_damping_ratio)
    print("\n" + "; ".join(f"{k.name}: sep {v[0]:.2e} m, w_max {v[1]:.1f}" for k, v in results.items()))
    assert results[wpp.SolverType.REDUCED][0] <= 10 * 1.0 * F32 * 4, results
    for solver_type in wpp.SolverType.maximal():
        sep_max, w_max, zeta = results[solver_type]
        bias_rate = soft_step(0.5 / dt, zeta, dt)[0]
        bound = 2.0 * (w_max * dt) ** 2 / (dt * bias_rate) * 1.0
        assert sep_max <= bound, (solver_type, sep_max, bound)


def test_chain_energy_drift():
    """The undamped 10-link chain swinging from 0.6 rad off the vertical (hanging: q0 = pi/2 -
    0.6), 10 s: total energy (MuJoCo's energy of the reduced solver's state). Semi-implicit
    Euler conserves energy only to O(dt): the drift max |E - E0| is first order in dt. Asserted:
    (1) at dt = 2 ms it is at most 1.1 x MuJoCo's own Euler drift on the same chain + 1e-4 J
    (same integrator; 1e-4 J covers float32); (2) halving dt divides it by 2 +- 0.5 (first order).
    Measured: reduced 0.0717 J at 2 ms, 0.0356 J at 1 ms; MuJoCo the same to 4 digits, of a
    swing energy of 1.36 J (5 %)."""
    xml = chain_xml()
    model, mjm, solver = load(xml)
    q0 = mujoco.MjData(mjm).qpos.copy()
    q0[0] = np.pi / 2 - 0.6
    drifts = []
    for dt in (0.002, 0.001):
        m_dt = mujoco.MjModel.from_xml_string(chain_xml(dt=dt))
        state, control = model.state(), model.control()
        set_start(solver, state, mjm, q0, np.zeros(mjm.nv))
        d, dm = mujoco.MjData(m_dt), mujoco.MjData(m_dt)
        dm.qpos[:] = q0
        mujoco.mj_forward(m_dt, dm)
        e0 = float(dm.energy.sum())
        drift = drift_mj = 0.0
        chunk = 50
        for _ in range(int(round(10.0 / dt)) // chunk):
            solver.step(state, state, control, dt, steps=chunk)
            d.qpos[:] = joint_q_to_qpos(mjm, state.joint_q.numpy()[0])
            d.qvel[:] = state.joint_qd.numpy()[0]
            mujoco.mj_forward(m_dt, d)
            for _ in range(chunk):
                mujoco.mj_step(m_dt, dm)
            mujoco.mj_forward(m_dt, dm)
            drift = max(drift, abs(float(d.energy.sum()) - e0))
            drift_mj = max(drift_mj, abs(float(dm.energy.sum()) - e0))
        solver.check()
        drifts.append((drift, drift_mj))
    print(f"\nenergy drift (reduced, MuJoCo) at 2 ms {drifts[0]}, 1 ms {drifts[1]} J")
    assert drifts[0][0] <= 1.1 * drifts[0][1] + 1e-4, drifts
    assert 1.5 <= drifts[0][0] / drifts[1][0] <= 2.5, drifts


# --------------------------------------------------------------------------------------------
# (d) batching
# --------------------------------------------------------------------------------------------
def test_world_independent_of_index_and_count():
    """dm_control cheetah (contacts, limits, actuators): 7 distinct starts (perturbed_start seeds
    0..6) and random controls; world i of a 7-world run, world i + 7 k of a 64-world run (start
    i repeated) and a 1-world run of start i give bitwise identical joint_q, joint_qd and body_q
    after 100 steps (64 worlds split over both CPU threads; 7 over both, 1 over one)."""
    path = package_model("dm_control", "cheetah.xml")
    results = {}
    for W in (1, 7, 64):
        model, mjm, solver = load(path, W)
        starts = [perturbed_start(mjm, seed=i % 7) for i in range(W)]
        state, control = model.state(), model.control()
        state.joint_q.assign(np.stack([qpos_to_joint_q(mjm, s.qpos) for s in starts]).astype(np.float32))
        state.joint_qd.assign(np.stack([s.qvel for s in starts]).astype(np.float32))
        rng = np.random.default_rng(5)
        ctrl = rng.uniform(-1, 1, (7, mjm.nu)).astype(np.float32)
        control.ctrl.assign(ctrl[np.arange(W) % 7])
        solver.step(state, state, control, mjm.opt.timestep, steps=100)
        solver.check()
        results[W] = (state.joint_q.numpy(), state.joint_qd.numpy(), state.body_q.numpy())
    # The 1-world run holds start 0; compare every copy of start 0, and starts 0..6 across 7 / 64.
    for arr1, arr7, arr64 in zip(results[1], results[7], results[64]):
        for i in range(7):
            for w in range(i, 64, 7):
                assert np.array_equal(arr64[w], arr7[i]), (i, w)
        assert np.array_equal(arr1[0], arr7[0])
    # Distinct starts stay distinct (the comparison above is not between copies of one state).
    assert not np.array_equal(results[7][0][0], results[7][0][1])


DROP_XML = """<mujoco><option timestep="0.002" cone="{cone}"/><worldbody>
<geom type="plane" size="2 2 .1" friction="{mu} 0.005 0.0001" condim="{condim}"/>
<body pos="0 0 0.3"><freejoint/>
<geom type="sphere" size="0.1" mass="1" friction="{mu} 0.005 0.0001" condim="{condim}"/></body>
</worldbody></mujoco>"""


@pytest.mark.parametrize("mu,cone,vz,condim", [(0.5, "pyramidal", 0.0, 3), (2.0, "pyramidal", 0.0, 3),
                                               (2.0, "pyramidal", -3.0, 3), (2.0, "elliptic", 0.0, 3),
                                               (1.5, "pyramidal", 0.0, 1), (1.5, "pyramidal", 0.0, 6)])
def test_sphere_drop_follows_mujocos_soft_contact(mu, cone, vz, condim):
    """A sphere dropped (or thrown down at vz) onto a plane, 0.5 s at dt 2 ms: its height equals
    MuJoCo's Euler through the impact, the soft sinking and the rest depth. Two things make it
    so: no row acts before the surfaces overlap (MuJoCo has none; a rigid speculative row had
    stopped the sphere exactly at the surface and held it rigidly there), and the normal row's
    compliance is MuJoCo's, which for the pyramidal cone is that of its 2 (condim - 1) edge rows
    (R_e / 4 at condim 3, R_e = (1 - d) / d diagApprox (1 + mu^2) 2 mu^2: 10x the elliptic
    cone's at mu 2, so the rest depth depends on mu: 1.97 mm at mu 2, 0.37 mm at mu 1; R_e / 10
    at condim 6; condim 1 is one plain row). A vertical impact loads the edges equally, so the
    two agree to float32 rounding: measured 1.7e-7 m, bound 1e-6 m (7 digits of the 0.3 m
    start over 250 steps, x3). (warpphys applies friction at condim 1 too, reported in the
    conformance report; a vertical drop loads no friction.)"""
    xml = DROP_XML.format(mu=mu, cone=cone, condim=condim)
    model, mjm, solver = load(xml)
    d = mujoco.MjData(mjm)
    d.qvel[2] = vz
    state, control = model.state(), model.control()
    set_start(solver, state, mjm, d.qpos, d.qvel)
    z, z_mj = [], []
    for _ in range(250):
        solver.step(state, state, control, float(mjm.opt.timestep))
        mujoco.mj_step(mjm, d)
        z.append(float(state.joint_q.numpy()[0, 2]))
        z_mj.append(float(d.qpos[2]))
    z, z_mj = np.array(z), np.array(z_mj)
    assert z_mj.min() < 0.1 - 0.01  # the impact sinks the sphere > 1 cm: the soft phase is exercised
    assert np.abs(z - z_mj).max() <= 1e-6, (np.abs(z - z_mj).max(), z.min(), z_mj.min())


BOX_XML = """<mujoco><option timestep="0.002" cone="pyramidal" impratio="{impratio}" gravity="{gx} 0 {gz}"/>
<worldbody><geom type="plane" size="2 2 .1" friction="{mu} 0.01 0.001" condim="{condim}"/>
<body pos="0 0 0.0995"><freejoint/>
<geom type="box" size="0.1 0.1 0.1" mass="1" friction="{mu} 0.01 0.001" condim="{condim}"/></body>
</worldbody></mujoco>"""


@pytest.mark.parametrize("mu,tilt,vx,spin,condim,impratio,regime", [
    (0.5, 0.0, 0.0, 0.0, 3, 1.0, "stick"),  # resting flat: four redundant supports
    (0.5, 0.3, 0.0, 0.0, 3, 1.0, "stick"),  # incline, tan 0.31 < mu
    (0.5, 0.6, 0.0, 0.0, 3, 1.0, "slide"),  # incline, tan 0.68 > mu
    (2.0, 0.0, 0.5, 0.5, 3, 3.0, "mixed"),  # thrown sideways and spinning, impratio 3
    (0.5, 0.0, 0.5, 0.5, 1, 1.0, "frictionless")])
def test_one_step_contact_forces_follow_mujocos_pyramid(mu, tilt, vx, spin, condim, impratio, regime):
    """One step of a 1 kg box (0.2 m cube) pressed 0.5 mm into a plane (an incline: gravity
    tilted by ``tilt``), from the same state in both engines: each of the four corner contacts'
    normal and friction force (ours: the impulses over dt, normal = sum of the edge impulses,
    friction = mu (l+ - l-) along each tangent; MuJoCo: mj_contactForce of efc_force after
    mj_forward, Newton at tolerance 1e-14) and the velocity after mj_step. Both solve MuJoCo's
    soft pyramid (edges J_n +- mu J_t, aref and R_e = (1 - d) / d diagApprox 2 mu^2 (1 + mu^2)
    / impratio); ours to convergence with 4000 Gauss-Seidel sweeps (the four stiff redundant
    supports of the resting box converge slowest: 200 sweeps leave 0.07 N of 2.8 N, 1000
    sweeps 5e-4 N, 4000 6e-6 N). Then what is left is float32: the Jacobians, K and targets
    are rounded to 6e-8 relative and the block's condition (K_nn / R_e ~ 1e2) amplifies it, so
    forces agree to 1e-5 of the largest force and velocities to 1e-6 m/s (measured: 1.6e-5 N of
    17 N, 9e-6 N of 3.7 N; velocities 4e-7 m/s). The regime is asserted on MuJoCo's side: a
    sticking contact lies inside the pyramid (|f1| + |f2| < mu n), a sliding one on it."""
    g = 9.81 * np.array([np.sin(tilt), 0.0, -np.cos(tilt)])
    xml = BOX_XML.format(mu=mu, condim=condim, impratio=impratio, gx=g[0], gz=g[2])
    model, mjm, solver = load(xml, iterations=4000)
    mjm.opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
    mjm.opt.tolerance = 1e-14
    mjm.opt.iterations = 1000
    d = mujoco.MjData(mjm)
    d.qvel[0], d.qvel[1], d.qvel[5] = vx, 0.3 * vx, spin
    state, control = model.state(), model.control()
    set_start(solver, state, mjm, d.qpos, d.qvel)
    mujoco.mj_forward(mjm, d)
    mj = []
    for i in range(d.ncon):
        f = np.zeros(6)
        mujoco.mj_contactForce(mjm, d, i, f)
        frame = d.contact[i].frame.reshape(3, 3)  # rows: normal (plane to box), t1, t2
        mj.append((d.contact[i].pos.copy(), f[0], frame[1:].T @ f[1:3], abs(f[1]) + abs(f[2])))
    mujoco.mj_step(mjm, d)
    solver.step(state, state, control, float(mjm.opt.timestep))
    ours = solver.contacts(0)
    assert len(mj) == 4 and len(ours["force"]) == 4
    scale = max(max(abs(n) for _, n, _, _ in mj), max(np.abs(f).max() for _, _, f, _ in mj))
    for pos, n, fric, tsum in mj:
        k = int(np.argmin(np.linalg.norm(ours["point"] - pos, axis=1)))
        assert np.linalg.norm(ours["point"][k] - pos) < 1e-6
        assert abs(ours["force"][k] - n) <= 1e-5 * scale, (k, ours["force"][k], n)
        np.testing.assert_allclose(ours["friction"][k], fric, rtol=0, atol=1e-5 * scale)
        if regime == "stick":
            assert tsum < 0.99 * mu * n
        elif regime == "slide":
            assert tsum > 0.999 * mu * n
        elif regime == "frictionless":
            assert tsum == 0.0 and np.abs(ours["friction"][k]).max() == 0.0
    if regime == "mixed":
        assert 0 < sum(t > 0.999 * mu * n for _, n, _, t in mj) < 4  # some contacts slide, some stick
    np.testing.assert_allclose(state.joint_qd.numpy()[0], d.qvel, rtol=0, atol=1e-6)


# --------------------------------------------------------------------------------------------
# (e) contact models against MuJoCo
# --------------------------------------------------------------------------------------------
CONTACT_MODELS = ["dm/cheetah.xml", "dm/hopper.xml", "dm/walker.xml", "gym/ant.xml", "gym/half_cheetah.xml",
                  "gym/hopper.xml", "gym/walker2d.xml"]


def mj_penetration(d) -> float:
    """Deepest MuJoCo contact [m] (positive: penetration)."""
    return float(max(0.0, -d.contact.dist.min())) if d.ncon else 0.0


# Tolerances of the settled comparison (3 s, zero control, perturbed_start seed 2 with 0.05
# rad / 0.1 rad/s noise). The contacts are MuJoCo's soft pyramid (joint_space.map_contact),
# but the contact points are the engine's and the solve is 4 Gauss-Seidel sweeps, so the
# trajectories may part while landing and the comparison is on the state they settle in.
# Measured (reduced vs MuJoCo at the model's own integrator and dt) with the pyramid: final body
# positions max |dx| cheetah 1.2e-5, dm hopper 0.002, walker 0.018 (8 sweeps: 0.015), ant 0.197,
# half_cheetah 1.5e-6, gym hopper 6.2e-5, walker2d 0.007 m (with the earlier rigid Coulomb box:
# 0.010, 0.002, 0.049, 0.076, 0.042, 0.019, 0.048); torso-subtree COM height |dz| <= 0.0031 m
# (was 0.023); deepest contact over the last second as MuJoCo's within 0.03 mm except the dm
# hopper (1.0 vs 2.2 mm); max |qvel| at 3 s within 12% of MuJoCo's, the dm hopper at rest where
# MuJoCo's rocks at 0.23 rad/s. MuJoCo's own outcome is well determined except for the ant:
# halving its dt moves its final bodies by 0.001-0.011 m, the ant's by 0.30 m (its hips start
# outside their ranges and the recovery decides where it walks), so the ant's position bound is
# twice that spread. The bounds below are those of the rigid-box model, kept.
POSITION_TOL = {"gym/ant.xml": 0.6}  # m; others DEFAULT_POSITION_TOL
DEFAULT_POSITION_TOL = 0.2  # m: a fall (walker2d) lands 0.15 m apart; standing models 0.01-0.05
COM_TOL = 0.04  # m
# Penetration: the reduced solver's normal contact rows follow MuJoCo's soft law (solref,
# solimp), so a resting contact sinks as MuJoCo's does (cheetah 0.56 vs 0.56 mm); how the load is
# shared between contacts can differ (our contact points, 4 sweeps),
# so the bound is twice MuJoCo's own deepest contact, or 1 mm where MuJoCo's is shallower.
PENETRATION_MAX = 1e-3  # m
# The Gymnasium ant at zero control does not settle from every start, in MuJoCo either: its legs
# rest on their ankle limits with the hips free (damping 1), and body yaw with counter-rotating
# hips is a slow mode that some landings leave unstable. Measured, max |qvel| at 3 s from
# perturbed_start seeds 0..6 (qpos 0.05, qvel 0.1): MuJoCo Euler 0.185 0.131 0.0033 0.123 0.057
# 0.054 0.127, the reduced solver 0.088 0.174 0.0041 0.118 0.051 0.161 0.129 (with the rigid
# Coulomb box: 0.160 0.130 0.029 0.140 0.031 0.073 0.153, seed 2 swinging where MuJoCo's rests).
# So the ant's settling is compared over those starts (test_ant_settling_over_starts), not
# from one.
ENSEMBLE_SETTLE = {"gym/ant.xml": range(7)}
# Sweeps where the default 4 leave the settling to the solve rather than the contact model: the
# dm walker's feet slip once near 3 s at 4 sweeps (max |qvel| 0.090 at 3.0 s, 0.003 at 4.0 s, 0
# at 4.5 s, while MuJoCo's creeps at 0.035-0.050 rad/s from 2.5 s to 5 s, the same at dt / 2);
# at 8 sweeps 0.045 at 3 s, at 50 sweeps 0.038 (MuJoCo 0.040).
SETTLE_SWEEPS = {"dm/walker.xml": 8}


@pytest.mark.parametrize("key", CONTACT_MODELS)
def test_contact_model_settles_like_mujoco(key):
    """Final body positions, torso-subtree COM height, deepest penetration over the last second
    and settling (max |qvel| at 3 s) against MuJoCo, tolerances above. The maximal solvers
    cannot run these (actuators): they refuse with a SceneError naming them (so there is no
    maximal column here; bench/robots.py records the same)."""
    path = model_path(key)
    model, mjm, solver = load(path, **({"iterations": SETTLE_SWEEPS[key]} if key in SETTLE_SWEEPS else {}))
    # The engine steps an RK4 model as semi-implicit Euler (README, inspect): the oracle steps
    # the same integrator. MuJoCo's own RK4 and Euler runs of the ant part by 0.13 m in torso
    # height from this start, more than any tolerance here.
    if mjm.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
        mjm.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    dt = float(mjm.opt.timestep)
    n = int(round(3.0 / dt))
    d0 = perturbed_start(mjm, seed=2, qpos_noise=0.05, qvel_noise=0.1)
    d = mujoco.MjData(mjm)
    d.qpos[:], d.qvel[:] = d0.qpos, d0.qvel
    state, control = model.state(), model.control()
    set_start(solver, state, mjm, d0.qpos, d0.qvel)
    dw = mujoco.MjData(mjm)
    pen = pen_mj = 0.0
    for k in range(n):
        solver.step(state, state, control, dt)
        mujoco.mj_step(mjm, d)
        if k >= n - int(round(1.0 / dt)):
            c = solver.contacts(0)
            pen = max(pen, float(c["depth"].max(initial=0.0)))
            mujoco.mj_forward(mjm, d)
            pen_mj = max(pen_mj, mj_penetration(d))
    mujoco.mj_forward(mjm, d)
    dw.qpos[:] = joint_q_to_qpos(mjm, state.joint_q.numpy()[0])
    dw.qvel[:] = state.joint_qd.numpy()[0]
    mujoco.mj_forward(mjm, dw)
    solver.check()
    x, x_mj = state.body_q.numpy()[0, :, :3], d.xpos[1:]
    dx = float(np.abs(x - x_mj).max())
    dz = abs(float(dw.subtree_com[1, 2] - d.subtree_com[1, 2]))
    settle, settle_mj = float(np.abs(dw.qvel).max()), float(np.abs(d.qvel).max())
    msg = (f"{key}: body positions |dx| {dx:.3e} m, COM z {dw.subtree_com[1, 2]:.4f} vs {d.subtree_com[1, 2]:.4f} m,"
           f" penetration {pen * 1e3:.2f} vs {pen_mj * 1e3:.2f} mm, max |qvel| {settle:.2e} vs {settle_mj:.2e}")
    print("\n" + msg)
    assert dx <= POSITION_TOL.get(key, DEFAULT_POSITION_TOL), msg
    assert dz <= COM_TOL, msg
    assert pen <= max(PENETRATION_MAX, 2.0 * pen_mj), msg
    if key not in ENSEMBLE_SETTLE:
        assert settle <= max(2.0 * settle_mj, 0.01), msg
    with pytest.raises(SceneError, match="actuators"):
        wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.PGS))


@pytest.mark.parametrize("key", sorted(ENSEMBLE_SETTLE))
def test_ant_settling_over_starts(key):
    """Settling of a model whose rest is not determined by one start (ENSEMBLE_SETTLE): one
    world per start (perturbed_start seeds, as above), 3 s at zero control, against MuJoCo's
    Euler from the same starts. Asserted: the median over starts of max |qvel| at 3 s within a
    factor 2 of MuJoCo's (measured 0.130 vs 0.123 rad/s; a solver that pumped or dissipated
    energy in the hip-yaw mode moves every start the same way and shifts the median), and as many
    starts at rest (max |qvel| < 0.03) as MuJoCo's within one (measured 1 and 1)."""
    path = model_path(key)
    seeds = list(ENSEMBLE_SETTLE[key])
    model, mjm, solver = load(path, worlds=len(seeds))
    if mjm.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
        mjm.opt.integrator = mujoco.mjtIntegrator.mjINT_EULER
    dt = float(mjm.opt.timestep)
    n = int(round(3.0 / dt))
    starts = [perturbed_start(mjm, seed=s, qpos_noise=0.05, qvel_noise=0.1) for s in seeds]
    state, control = model.state(), model.control()
    state.joint_q.assign(np.stack([qpos_to_joint_q(mjm, d.qpos) for d in starts]).astype(np.float32))
    state.joint_qd.assign(np.stack([d.qvel for d in starts]).astype(np.float32))
    solver.forward(state)
    solver.step(state, state, control, dt, steps=n)
    solver.check()
    ours = np.abs(state.joint_qd.numpy()).max(axis=1)
    theirs = []
    for d in starts:
        for _ in range(n):
            mujoco.mj_step(mjm, d)
        theirs.append(float(np.abs(d.qvel).max()))
    theirs = np.array(theirs)
    msg = f"{key}: max |qvel| at 3 s per start, ours {np.round(ours, 4)}, MuJoCo {np.round(theirs, 4)}"
    print("\n" + msg)
    assert np.isfinite(ours).all(), msg
    ratio = float(np.median(ours) / np.median(theirs))
    assert 0.5 <= ratio <= 2.0, msg
    assert abs(int((ours < 0.03).sum()) - int((theirs < 0.03).sum())) <= 1, msg
