"""MJCF equality constraints (connect, weld, joint, tendon) in the reduced solver, in numbers.

(a) The rows against MuJoCo's on the same state: residuals (efc_pos), Jacobians (efc_J),
    regularizers (efc_R) and reference accelerations (efc_aref, which MuJoCo 4 gives the
    connect and weld rows' Jdot qd too).
(b) MuJoCo as the oracle from a perturbed start (oracle.perturbed_start, seed 3) at the models'
    timestep: step by step with a converged solve, and at the default 4 sweeps against MuJoCo's
    own Euler-versus-RK4 error (the rule of tests/test_reduced.py).
(c) Closed forms: the static sag of a soft connect and of a soft joint equality, a body whose
    equality is off falling as semi-implicit Euler says, set_active switching one world.
(d) dm_control's manipulator and stacker (a tendon equality couples the fingers) load and run,
    their equality residual following MuJoCo's.

The connect, weld and joint models share one compiled kernel (same specialization), the tendon
model a second one.
"""

from __future__ import annotations

import importlib.util
import os
import warnings

import mujoco
import numpy as np
import pytest

import warpphys as wpp
from warpphys import equality as weq
from warpphys.errors import SceneError
from warpphys.oracle import mj_body_q, perturbed_start
from warpphys.report import Status
from warpphys.tree import qpos_to_joint_q

G = 9.81
F32 = 2.0 ** -24

CONNECT = """
<mujoco model="connect"><option timestep="0.002"/>
  <worldbody>
    <body name="bob" pos="0 0 1"><freejoint/>
      <geom type="capsule" fromto="0 0 0 0.4 0 -0.1" size="0.03" mass="1" contype="0" conaffinity="0"/></body>
  </worldbody>
  <equality><connect name="pin" body1="bob" anchor="0 0 0"/></equality>
</mujoco>"""

WELD = """
<mujoco model="weld"><option timestep="0.002"/>
  <worldbody>
    <body name="arm" pos="0 0 1"><joint name="h" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.03" mass="1" contype="0" conaffinity="0"/></body>
    <body name="box" pos="0.5 0 1"><freejoint/>
      <geom type="box" size="0.05 0.08 0.1" mass="0.5" contype="0" conaffinity="0"/></body>
  </worldbody>
  <equality><weld name="glue" body1="box" body2="arm" torquescale="0.7"/></equality>
</mujoco>"""

# Impedance width 0.05: the residuals (0.01 - 0.1) cross solimp's curve, not only its plateau.
JOINT = """
<mujoco model="joint"><option timestep="0.002"/>
  <worldbody>
    <body name="a" pos="0 0 1"><joint name="ha" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.03" mass="1" contype="0" conaffinity="0"/></body>
    <body name="b" pos="0 0.5 1"><joint name="hb" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" mass="2" contype="0" conaffinity="0"/></body>
  </worldbody>
  <equality><joint name="couple" joint1="ha" joint2="hb" polycoef="0.1 -0.8 0.3 0.2 -0.1"
    solimp="0.9 0.95 0.05 0.5 2"/></equality>
</mujoco>"""

TENDON = """
<mujoco model="tendon"><option timestep="0.002"/>
  <worldbody>
    <body name="a" pos="0 0 1"><joint name="ha" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.03" mass="1" contype="0" conaffinity="0"/>
      <body name="b" pos="0.4 0 0"><joint name="hb" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" mass="0.5" contype="0" conaffinity="0"/></body></body>
  </worldbody>
  <tendon><fixed name="t1"><joint joint="ha" coef="1"/><joint joint="hb" coef="0.5"/></fixed>
          <fixed name="t2"><joint joint="hb" coef="1"/></fixed></tendon>
  <equality><tendon name="tcouple" tendon1="t1" tendon2="t2" polycoef="0 0.7 0.2 0 0"/></equality>
</mujoco>"""

# Site semantics (the sites' frames are the anchors and the weld's frames) and two equalities
# in one model (row offsets): body a hangs from a world site, body b is welded to a by sites.
SITES = """
<mujoco model="sites"><option timestep="0.002"/>
  <worldbody>
    <site name="hook" pos="0 0 1.2"/>
    <body name="a" pos="0 0 1"><freejoint/>
      <geom type="box" size="0.05 0.05 0.15" mass="1" contype="0" conaffinity="0"/>
      <site name="a_top" pos="0 0 0.15" quat="0.9 0.1 0.3 0"/>
      <site name="a_bot" pos="0.02 0 -0.15" quat="0.8 0 0.2 0.1"/></body>
    <body name="b" pos="0.05 0 0.7"><freejoint/>
      <geom type="sphere" size="0.08" mass="0.7" contype="0" conaffinity="0"/>
      <site name="b_top" pos="0 0 0.1" quat="0.7 0.3 0 0.2"/></body>
  </worldbody>
  <equality>
    <connect name="hang" site1="a_top" site2="hook"/>
    <weld name="stick" site1="b_top" site2="a_bot" torquescale="2"/>
  </equality>
</mujoco>"""

# A closed kinematic loop: a connect between two bodies of one chain (shared dofs on both sides
# of the Jacobian), a planar four-bar (the out-of-plane row has no Jacobian: inert, as MuJoCo's
# row carries no force).
LOOP = """
<mujoco model="loop"><option timestep="0.002"/>
  <worldbody>
    <body name="l1" pos="0 0 1"><joint name="j1" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02" mass="1" contype="0" conaffinity="0"/>
      <body name="l2" pos="0.3 0 0"><joint name="j2" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.02" mass="0.7" contype="0" conaffinity="0"/>
        <body name="l3" pos="0 0 -0.3"><joint name="j3" type="hinge" axis="0 1 0"/>
          <geom type="capsule" fromto="0 0 0 -0.3 0 0" size="0.02" mass="0.5" contype="0" conaffinity="0"/>
        </body></body></body>
  </worldbody>
  <equality><connect name="close" body1="l3" body2="l1" anchor="-0.3 0 0"/></equality>
</mujoco>"""

MODELS = {"connect": CONNECT, "weld": WELD, "joint": JOINT, "tendon": TENDON, "sites": SITES, "loop": LOOP}


def load(xml: str, worlds: int = 1, **config):
    model, mjm = wpp.load_mjcf(xml, world_count=worlds, device="cpu", is_xml=True)
    solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED, **config))
    return model, mjm, solver


def set_start(solver, state, mjm, qpos, qvel):
    W = state.joint_q.shape[0]
    state.joint_q.assign(np.broadcast_to(qpos_to_joint_q(mjm, qpos), (W, mjm.nq)).astype(np.float32))
    state.joint_qd.assign(np.broadcast_to(qvel, (W, mjm.nv)).astype(np.float32))
    solver.forward(state)


def equality_rows(d) -> np.ndarray:
    return np.array([i for i in range(d.nefc) if d.efc_type[i] == int(mujoco.mjtConstraint.mjCNSTR_EQUALITY)], int)


def rot_err(q, q_ref):
    """Angle [rad] between (x, y, z, w) quaternions over the leading axes (2 atan2(|v|, |w|))."""
    a, b = np.asarray(q, np.float64), np.asarray(q_ref, np.float64)
    bv, bw, av, aw = -b[..., :3], b[..., 3:], a[..., :3], a[..., 3:]
    v = bw * av + aw * bv + np.cross(bv, av)
    w = bw * aw - np.sum(bv * av, axis=-1, keepdims=True)
    return 2.0 * np.arctan2(np.linalg.norm(v, axis=-1), np.abs(w[..., 0]))


def pose_err(a, b):
    return float(np.abs(a[..., :3] - b[..., :3]).max()), float(rot_err(a[..., 3:], b[..., 3:]).max())


# --------------------------------------------------------------------------------------------
# (a) rows against MuJoCo's
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("key", list(MODELS))
def test_rows_match_mujoco(key):
    """At the perturbed start: residuals = MuJoCo's efc_pos within 1e-6 (float32 positions of
    O(1 m): 2^-24 per rounding, a handful of roundings); after one step (whose rows are built
    at that state) the rows' Jacobians = efc_J within 1e-5 (entries O(1), the lever arms and
    quaternion products in float32), R = efc_R and aref = efc_aref within 1e-4 relative to the
    row's largest |aref| (aref ~ k |r| + b |v| with k ~ 3e3, so a 1e-7 m position rounding is
    ~3e-4 of acceleration against |aref| ~ 1e2)."""
    model, mjm, solver = load(MODELS[key])
    state, control = model.state(), model.control()
    d = perturbed_start(mjm, seed=3)
    set_start(solver, state, mjm, d.qpos, d.qvel)
    rows = equality_rows(d)
    assert solver.tree.equality_rows == len(rows) == {"connect": 3, "weld": 6, "joint": 1, "tendon": 1, "sites": 9, "loop": 3}[key]
    np.testing.assert_allclose(weq.residuals(solver, state)[0], d.efc_pos[rows], atol=1e-6)

    solver.step(state, state, control, mjm.opt.timestep)
    r0 = solver.tree.row_count - solver.tree.equality_rows
    jac = solver.tree_scratch.jac.numpy()[0, r0:r0 + len(rows)]
    np.testing.assert_allclose(jac, d.efc_J.reshape(d.nefc, mjm.nv)[rows], atol=1e-5)
    prepared = solver.scratch.rows.numpy()[0, r0:r0 + len(rows)]
    # A row that moves no dof (the loop's out-of-plane row) is inert; MuJoCo's has J = 0 too
    # (checked above), so it carries no force there either.
    live = prepared["inv_k"] > 0.0
    assert live.sum() == (np.abs(d.efc_J.reshape(d.nefc, mjm.nv)[rows]).max(axis=1) > 1e-6).sum()
    reg = prepared["imp_scale"][live] / prepared["inv_k"][live]
    np.testing.assert_allclose(reg, d.efc_R[rows][live], rtol=1e-5)
    # target = J qd + dt aref (joint_space.soft_row)
    aref = (prepared["target"][live] - jac[live] @ d.qvel) / mjm.opt.timestep
    scale = np.abs(d.efc_aref[rows]).max()
    assert np.abs(aref - d.efc_aref[rows][live]).max() <= 1e-4 * scale, (aref, d.efc_aref[rows])


# --------------------------------------------------------------------------------------------
# (b) trajectories against MuJoCo
# --------------------------------------------------------------------------------------------
def run_oracle(key, seconds=1.0):
    """Ours with a converged solve (50 sweeps) and with the default 4, MuJoCo's Euler, its twin
    rounded to float32 every step and RK4 at dt / 10, from the same perturbed start: body poses
    (T, B, 7) and equality residuals (T, NER) of each."""
    xml = MODELS[key]
    runs = {}
    for name, iters in (("conv", 50), ("ours", 4)):
        model, mjm, solver = load(xml, iterations=iters)
        runs[name] = (model, solver)
    dt = float(mjm.opt.timestep)
    steps = round(seconds / dt)
    d0 = perturbed_start(mjm, seed=3)
    ref_m = mujoco.MjModel.from_xml_string(xml)
    ref_m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    ref_m.opt.timestep = dt / 10
    d_e, d_32, d_ref = mujoco.MjData(mjm), mujoco.MjData(mjm), mujoco.MjData(ref_m)
    for d in (d_e, d_32, d_ref):
        d.qpos[:], d.qvel[:] = d0.qpos, d0.qvel
    d_32.qpos[:], d_32.qvel[:] = d0.qpos.astype(np.float32), d0.qvel.astype(np.float32)
    states = {}
    for name, (model, solver) in runs.items():
        states[name] = (model.state(), model.control())
        set_start(solver, states[name][0], mjm, d0.qpos, d0.qvel)
    nb = mjm.nbody - 1
    out = {k: np.zeros((steps, nb, 7)) for k in ("conv", "ours", "mj", "mj32", "ref")}
    res = {k: [] for k in ("conv", "ours", "mj", "ref")}
    for k in range(steps):
        for name, (model, solver) in runs.items():
            state, control = states[name]
            solver.step(state, state, control, dt)
            out[name][k] = state.body_q.numpy()[0]
            res[name].append(weq.residuals(solver, state)[0])
        mujoco.mj_step(mjm, d_e)
        mujoco.mj_step(mjm, d_32)
        d_32.qpos[:], d_32.qvel[:] = d_32.qpos.astype(np.float32), d_32.qvel.astype(np.float32)
        mujoco.mj_step(ref_m, d_ref, 10)
        for d, mm in ((d_e, mjm), (d_32, mjm), (d_ref, ref_m)):
            mujoco.mj_forward(mm, d)
        out["mj"][k], out["mj32"][k], out["ref"][k] = mj_body_q(mjm, d_e), mj_body_q(mjm, d_32), mj_body_q(ref_m, d_ref)
        res["mj"].append(d_e.efc_pos[equality_rows(d_e)].copy())
        res["ref"].append(d_ref.efc_pos[equality_rows(d_ref)].copy())
    for _, solver in runs.values():
        solver.check()
    return out, {k: np.array(v) for k, v in res.items()}


@pytest.mark.parametrize("key", list(MODELS))
def test_oracle_from_perturbed_start(key):
    """1 s at dt = 2 ms from oracle.perturbed_start (seed 3: every constraint starts violated by
    0.1 - 0.3 m or rad).
    Converged (50 sweeps): body poses follow MuJoCo's Euler step by step within the float32
    tolerance of tests/test_reduced.py, 8 max(e32, n 2^-24) (e32: MuJoCo's own trajectory
    against its twin rounded to float32 every step), and so do the residuals. Measured (position m /
    rotation rad): connect 3e-7 / 1.4e-4 (the free capsule's spin, float32 quaternion
    renormalization), weld 7e-6 / 1.1e-5, joint - / 1.8e-6, tendon 8e-7 / 3.4e-6, sites 2.7e-6 /
    7.7e-5, loop 4.7e-7 / 1.5e-6, against a tolerance of 2.4e-4.
    Default (4 sweeps): within 3 x MuJoCo's Euler error against RK4 at dt / 10 plus that
    tolerance, poses and residuals (the weld's 6 coupled rows are the slowest to converge:
    measured 2.9 mm from MuJoCo's Euler, whose own error against RK4 is 8.5 mm)."""
    out, res = run_oracle(key)
    n = out["ours"].shape[0]
    e32 = pose_err(out["mj32"], out["mj"])
    tol = [8.0 * max(e, n * F32) for e in e32]
    e_conv = pose_err(out["conv"], out["mj"])
    e_mj = pose_err(out["mj"], out["ref"])
    e_ours = pose_err(out["ours"], out["ref"])
    msg = f"{key}: conv-mj {e_conv}, mj-ref {e_mj}, ours-ref {e_ours}, tol {tol}"
    for k in range(2):
        assert e_conv[k] <= tol[k], msg
        assert e_ours[k] <= 3.0 * e_mj[k] + tol[k], msg
    r_tol = max(tol)
    assert np.abs(res["conv"] - res["mj"]).max() <= r_tol, msg
    r_mj = np.abs(res["mj"] - res["ref"]).max()
    assert np.abs(res["ours"] - res["ref"]).max() <= 3.0 * r_mj + r_tol, (msg, r_mj)
    # The constraint acts (so the agreement above is about its rows): over the last 0.5 s the
    # residual stays under half its perturbed start. Measured max-over-last-half / start:
    # connect 0.003, weld 0.075, joint 0.30 (the quartic coupling holds 0.03 rad under gravity),
    # tendon 0.014, sites 0.007, loop 0.006.
    r_mj = np.abs(res["mj"]).max(axis=1)
    assert r_mj[n // 2:].max() < 0.5 * r_mj[0], (r_mj[0], r_mj[n // 2:].max())


# --------------------------------------------------------------------------------------------
# (c) closed forms, the active flag
# --------------------------------------------------------------------------------------------
# solimp d0 = dmax: a flat impedance d = 0.95 whatever the violation, so the sag is one formula.
SAG_CONNECT = """
<mujoco model="sag"><option timestep="0.002"/>
  <worldbody>
    <body name="bob" pos="0 0 1"><freejoint/>
      <geom type="capsule" fromto="0 0 0 0 0 -0.4" size="0.03" mass="1.5" contype="0" conaffinity="0"/></body>
  </worldbody>
  <equality><connect name="pin" body1="bob" anchor="0 0 0" solref="0.02 1" solimp="0.95 0.95 0.001 0.5 2"/>
  </equality>
</mujoco>"""

SAG_JOINT = """
<mujoco model="sag_joint"><option timestep="0.002"/>
  <worldbody>
    <body name="arm" pos="0 0 1"><joint name="h" type="hinge" axis="0 -1 0" damping="0"/>
      <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.02" mass="2" contype="0" conaffinity="0"/></body>
  </worldbody>
  <equality><joint name="hold" joint1="h" polycoef="0.3 0 0 0 0" solref="0.05 1"
    solimp="0.9 0.9 0.001 0.5 2"/></equality>
</mujoco>"""


def test_connect_static_sag_closed_form():
    """A body hanging at rest from a soft connect (COM straight below the anchor) settles where
    MuJoCo's soft constraint balances its weight: at rest J qacc = 0, so the constraint force f
    satisfies R f = aref = -k d r, and f carries the weight m g. With the flat impedance d,
    R = (1 - d) / d diagApprox and k = 1 / (d^2 tc^2 dr^2):
        r_z = -(1 - d) diagApprox m g tc^2 dr^2,    r_x = r_y = 0
    (diagApprox = body_invweight0[translation]). After 1 s (50 time constants) the transient
    is gone; tolerance 1e-6 m: float32 positions of O(1 m) round at 6e-8 m, and the residual is
    a difference of two such positions through ~10 operations. MuJoCo (float64) gives the same
    r_z within 1e-9."""
    model, mjm, solver = load(SAG_CONNECT)
    state, control = model.state(), model.control()
    solver.step(state, state, control, mjm.opt.timestep, steps=500)
    solver.check()
    diag = float(mjm.body_invweight0[1, 0])
    m = float(mjm.body_mass[1])
    expected = -(1.0 - 0.95) * diag * m * G * 0.02 ** 2
    r = weq.residuals(solver, state)[0]
    np.testing.assert_allclose(r, [0.0, 0.0, expected], atol=1e-6)
    d = mujoco.MjData(mjm)
    mujoco.mj_step(mjm, d, 500)
    mujoco.mj_forward(mjm, d)
    np.testing.assert_allclose(d.efc_pos[equality_rows(d)], [0.0, 0.0, expected], atol=1e-9)


def test_joint_equality_static_sag_closed_form():
    """A horizontal-ish arm (hinge about -y, mass m, length L) held at q = c0 = 0.3 rad by a
    one-joint equality (q - q0 - c0 = 0): the same balance with the gravity torque
    tau = m g (L / 2) cos(q) about the hinge and diagApprox = dof_invweight0:
        r = -(1 - d) diagApprox tau tc^2 dr^2,   d = 0.9 (flat), tc = 0.05
    (tau at q = c0 + r; r ~ 1e-3 rad moves tau by 3e-4 relative, which the formula takes in).
    Tolerance 2e-6 rad: float32 coordinates of O(1 rad) round at 6e-8 and the arm's torque
    enters through the mass matrix solve."""
    model, mjm, solver = load(SAG_JOINT)
    state, control = model.state(), model.control()
    set_start(solver, state, mjm, np.array([0.3]), np.zeros(1))
    solver.step(state, state, control, mjm.opt.timestep, steps=1000)
    solver.check()
    r = float(weq.residuals(solver, state)[0, 0])
    diag = float(mjm.dof_invweight0[0])
    m, half = float(mjm.body_mass[1]), 0.25
    tau = m * G * half * np.cos(0.3 + r)
    expected = -(1.0 - 0.9) * diag * tau * 0.05 ** 2
    assert abs(r - expected) <= 2e-6, (r, expected)
    assert abs(r) > 1e-4  # the sag is there to be measured


def test_inactive_equality_and_set_active():
    """MJCF active="false" (eq_active0): world 0's body falls freely, z_n = z_0 - g dt^2 n (n +
    1) / 2 (semi-implicit Euler, exact up to float32: 1e-5 m over 100 steps); world 1, switched
    on by equality.set_active before the first step, is held as MuJoCo holds it with
    d.eq_active[0] = 1 (converged solve: within the float32 tolerance 8 n 2^-24 of
    test_oracle_from_perturbed_start, 4.8e-5 m over 100 steps)."""
    xml = SAG_CONNECT.replace('name="pin"', 'name="pin" active="false"')
    model, mjm, solver = load(xml, worlds=2, iterations=50)
    assert model.tree.arrays.eq_active.numpy().tolist() == [[0], [0]]
    weq.set_active(model, "pin", True, worlds=[1])
    assert model.tree.arrays.eq_active.numpy().tolist() == [[0], [1]]
    state, control = model.state(), model.control()
    d = mujoco.MjData(mjm)
    d.eq_active[0] = 1
    dt = float(mjm.opt.timestep)
    z0 = float(state.body_q.numpy()[0, 0, 2])
    err = 0.0
    for n in range(1, 101):
        solver.step(state, state, control, dt)
        mujoco.mj_step(mjm, d)
        q = state.body_q.numpy()
        assert abs(q[0, 0, 2] - (z0 - G * dt * dt * n * (n + 1) / 2)) <= 1e-5
        err = max(err, float(np.abs(q[1, 0, :3] - d.xpos[1]).max()))
    assert err <= 8 * 100 * F32, err
    with pytest.raises(SceneError, match="no such equality"):
        weq.set_active(model, "nail", True)


def test_disabled_by_flag():
    """<flag equality="disable"/>: no equality rows (MuJoCo drops them), the report says so, and
    the pinned body falls freely: z_n = z_0 - g dt^2 n (n + 1) / 2 over 50 steps (semi-implicit
    Euler; 1e-5 m of float32). (A tendon equality on a spatial tendon runs:
    tests/test_spatial_tendons.py.)"""
    xml = SAG_CONNECT.replace('<option timestep="0.002"/>', '<option timestep="0.002"><flag equality="disable"/></option>')
    model, _, solver = load(xml)
    assert model.tree.eq_count == 0 and solver.row_count == 0
    assert "off by <flag equality>" in model.report.get("equality 'pin'", "equality").detail
    state, control = model.state(), model.control()
    z0 = float(state.body_q.numpy()[0, 0, 2])
    solver.step(state, state, control, 0.002, steps=50)
    assert abs(float(state.body_q.numpy()[0, 0, 2]) - (z0 - G * 0.002 ** 2 * 50 * 51 / 2)) <= 1e-5


def test_maximal_solvers_refuse_and_report_lists_equalities():
    """The maximal sweeps have no equality rows: Solver(PGS) is a one-line SceneError naming the
    equality; the conformance report lists each equality as honoured, with its kind."""
    model, _ = wpp.load_mjcf(WELD, world_count=1, device="cpu", is_xml=True)
    assert wpp.solver.default_solver(model) == wpp.SolverType.REDUCED
    with pytest.raises(SceneError) as e:
        wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.PGS))
    assert "\n" not in str(e.value) and "equality constraints: glue" in str(e.value)
    entry = model.report.get("equality 'glue'", "equality")
    assert entry.status == Status.HONOURED and entry.detail.startswith("weld")


def test_cli_inspect_and_run(tmp_path, capsys):
    """`warpphys inspect` names the equalities and their rows and lists each in the report;
    `warpphys run` steps the model on the reduced solver (the auto choice) with the rows counted
    in the --json `rows` (6 weld rows, no other joint-space rows, no contacts)."""
    import json

    from warpphys import cli

    path = tmp_path / "weld.xml"
    path.write_text(WELD)
    assert cli.main(["inspect", str(path)]) == 0
    out = capsys.readouterr().out
    assert "equality constraints: glue (weld): 6 soft rows" in out
    assert "honoured  equality 'glue' equality: weld: body 'box' to body 'arm'; 6 rows" in out
    assert cli.main(["run", str(path), "--worlds", "2", "--steps", "20", "--json"]) == 0
    info = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert info["solver"] == "reduced" and info["rows"] == 6


# --------------------------------------------------------------------------------------------
# (d) dm_control
# --------------------------------------------------------------------------------------------
def dm_model(name: str) -> str:
    spec = importlib.util.find_spec("dm_control")
    if spec is None or not spec.submodule_search_locations:
        pytest.skip("dm_control is not installed")
    return os.path.join(spec.submodule_search_locations[0], "suite", name)


@pytest.mark.parametrize("name", ["manipulator.xml", "stacker.xml"])
def test_dm_control_equalities_hold(name):
    """manipulator / stacker: the fingers are coupled by a tendon equality (ten_length(coupling)
    = tendon_length0, solref 0.005). From oracle.perturbed_start (seed 3; the coupling starts
    0.078 / 0.073 m violated), 1 s at the model's dt = 1 ms, default solver settings, sampled
    every 10 steps: our equality residual follows MuJoCo's Euler within the float32 tolerance of
    test_oracle_from_perturbed_start, 8 max(e32, n 2^-24) with e32 the residual's divergence
    from MuJoCo's twin rounded to float32 every step (n = 1000: 4.8e-4 m at least). Measured:
    4.3e-7 m (manipulator), 6.2e-5 m (stacker). MuJoCo's own Euler-vs-RK4 rule is no bound
    here: the coupling's timeconst is 5 steps, RK4 at dt / 10 closes the residual within 10 ms
    while Euler rings through zero for ~0.1 s, 0.077 m apart, the size of the residual itself.
    The equality acts: after 0.1 s |r| stays under 0.6 of its first sample (measured 0.51 /
    0.54: Euler's ring decays)."""
    path = dm_model(name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        model, mjm = wpp.load_mjcf(path, world_count=1, device="cpu")
    solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED))
    assert [weq.EqualityType.TENDON] == model.tree.equality.types
    state, control = model.state(), model.control()
    d0 = perturbed_start(mjm, seed=3)
    set_start(solver, state, mjm, d0.qpos, d0.qvel)
    d, d_32 = mujoco.MjData(mjm), mujoco.MjData(mjm)
    d.qpos[:], d.qvel[:] = d0.qpos, d0.qvel
    d_32.qpos[:], d_32.qvel[:] = d0.qpos.astype(np.float32), d0.qvel.astype(np.float32)
    ours, mj, mj32 = [], [], []
    for _ in range(100):
        solver.step(state, state, control, mjm.opt.timestep, steps=10)
        mujoco.mj_step(mjm, d, 10)
        for _k in range(10):
            mujoco.mj_step(mjm, d_32)
            d_32.qpos[:], d_32.qvel[:] = d_32.qpos.astype(np.float32), d_32.qvel.astype(np.float32)
        mujoco.mj_forward(mjm, d)
        mujoco.mj_forward(mjm, d_32)
        ours.append(weq.residuals(solver, state)[0, 0])
        mj.append(d.efc_pos[equality_rows(d)][0])
        mj32.append(d_32.efc_pos[equality_rows(d_32)][0])
    solver.check()
    ours, mj, mj32 = np.array(ours), np.array(mj), np.array(mj32)
    tol = 8.0 * max(np.abs(mj32 - mj).max(), 1000 * F32)
    assert np.abs(ours - mj).max() <= tol, (np.abs(ours - mj).max(), tol)
    assert abs(mj[0]) > 0.05 and np.abs(ours[10:]).max() <= 0.6 * abs(ours[0]), (ours[0], np.abs(ours[10:]).max())


MOCAP = """<mujoco><option timestep="0.002"/><worldbody><geom type="plane" size="2 2 .1"/>
<body name="target" mocap="true" pos="0.2 0 0.8" quat="0.9 0.1 0.3 0">
  <geom type="sphere" size=".02" contype="0" conaffinity="0"/></body>
<body name="box" pos="0 0 0.5"><freejoint/><geom type="box" size=".05 .05 .05" mass="1"/></body>
</worldbody><equality><weld body1="box" body2="target" solref="0.02 1"/></equality></mujoco>"""


def test_mocap_body_is_static_and_holds_its_weld():
    """A mocap body (the usual teleoperation target) loads as a static body at its model pose,
    reported CONVERTED (moving it is not supported yet), and a box welded to it moves as in
    MuJoCo: 300 steps with 50 sweeps (a converged solve) follow mj_step within (n + 1) 2e-7
    (measured 1.8e-6; float32 accumulation as tests/test_activation.py)."""
    model, m = wpp.load_mjcf(MOCAP, 1, "cpu", is_xml=True)
    entry = model.report.get("body 'target'", "body")
    assert entry.status == Status.CONVERTED and "mocap" in entry.detail
    d = mujoco.MjData(m)
    solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED, iterations=50))
    state = model.state()
    for _ in range(300):
        mujoco.mj_step(m, d)
    solver.step(state, state, model.control(), 0.002, steps=300)
    solver.check()
    from warpphys.tree import joint_q_to_qpos

    q = joint_q_to_qpos(m, state.joint_q.numpy())[0]
    err = float(np.abs(q - d.qpos).max())
    print("mocap weld: max |qpos - MuJoCo|", err)
    assert err <= 301 * 2e-7, err
    # The weld held: without it the box would have fallen onto the plane (z 0.05) in 0.6 s.
    assert q[2] > 0.4
