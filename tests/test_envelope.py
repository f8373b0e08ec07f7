"""Stability envelope machinery (warpphys/envelope.py) and per-world non-finite detection.

Small sizes only: one or a few worlds, one compiled kernel per solver on two scene families
(the 1-dof spring and two boxes on a floor), shared with the envelope itself.
"""

import numpy as np
import pytest

import warpphys as wpp
from warpphys import envelope as E

mujoco = pytest.importorskip("mujoco")

# omega dt = 0.01 sqrt(k / 1 kg): 0.5, 1.9 (stable for semi-implicit Euler, |lambda| = 1) and 2.1
# (unstable: the step matrix [[1 - h^2 w^2, h], [-h w^2, 1]] has eigenvalues
# ((2 - h^2 w^2) +- sqrt((2 - h^2 w^2)^2 - 4)) / 2, the larger |lambda| = 1.88 at h w = 2.1).
K = (2500.0, 36100.0, 44100.0)


@pytest.fixture(scope="module")
def spring_rows():
    return E.run_envelope(quick=True, cases=["spring"], variants=["reduced", "reduced-explicit"])


def test_rows_carry_the_contract(spring_rows):
    # The keys warpphys bench renders (issue 12, item 4).
    for r in spring_rows:
        for key in ("case", "solver", "engine", "parameter", "value", "stable", "criterion"):
            assert key in r, (key, r)
        assert isinstance(r["stable"], bool) and isinstance(r["criterion"], str) and r["criterion"]
    assert {r["solver"] for r in spring_rows} == {"reduced", "reduced-explicit"}
    assert {r["engine"] for r in spring_rows} == {"warpphys"}


def test_explicit_stiff_spring_unstable_implicit_stable(spring_rows):
    rows = {(r["solver"], r["value"]): r for r in spring_rows}
    # Quick values 2500, 36100, 44100, 1e6: omega dt 0.5, 1.9, 2.1, 10.
    for k in (2500.0, 36100.0):
        assert rows[("reduced-explicit", k)]["stable"], rows[("reduced-explicit", k)]
        # Bounded: the energy peaks of the last quarter equal those of the first within the
        # sampling of a swing (one step of 0.5-1.9 rad of phase).
        assert rows[("reduced-explicit", k)]["energy_growth"] < 1.1
    for k in (44100.0, 1e6):
        r = rows[("reduced-explicit", k)]
        assert not r["stable"] and (r["nonfinite"] or r["energy_growth"] > 1e6), r
    for k in (2500.0, 36100.0, 44100.0, 1e6):
        r = rows[("reduced", k)]
        # implicit_stiffness_ratio = 1: explicit below omega dt = 1 (bounded, k = 2500), implicit
        # from there on (dissipative): the energy peaks never grow.
        assert r["stable"] and not r["nonfinite"] and r["energy_growth"] <= 1.0 + 1e-3, r
    s = {x["solver"]: x for x in E.summarize(spring_rows)}
    assert (
        s["reduced-explicit"]["last_stable"] == 36100.0 and s["reduced-explicit"]["first_unstable"] == 44100.0
    )
    assert s["reduced"]["last_stable"] == 1e6 and s["reduced"]["first_unstable"] is None
    table = E.envelope_table(spring_rows)
    assert "| spring |" in table and "reduced-explicit | 3.61e+04 | 4.41e+04 |" in table


def test_explicit_spring_growth_matches_mujoco(spring_rows):
    # Oracle: MuJoCo's Euler on the same model is the explicit step (stiffness not implicit), so
    # its energy growth, measured the same way, agrees; float32 against float64 over 200 steps
    # of a stable oscillation: 1e-3 relative.
    rows = {r["value"]: r for r in spring_rows if r["solver"] == "reduced-explicit"}
    for k in K:
        m = mujoco.MjModel.from_xml_string(E._spring_xml(False))
        m.jnt_stiffness[0] = k
        d = mujoco.MjData(m)
        e = [0.5 * k * E.SPRING_X0**2]
        with np.errstate(all="ignore"):
            for _ in range(200):
                mujoco.mj_step(m, d)
                e.append(0.5 * d.qvel[0] ** 2 + 0.5 * k * (d.qpos[0] - E.SPRING_X0) ** 2)
        e = np.array(e)
        n = len(e)
        growth = e[-(n // 4) :].max() / e[: n // 4].max()
        # MuJoCo resets a diverging simulation to qpos0 and counts a bad-qacc warning.
        diverged = d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0
        assert diverged == (k > 40000.0), k  # omega dt = 2 at k = 40000 (closed form above)
        ours = rows[k]
        if not diverged:
            assert not ours["nonfinite"] and abs(ours["energy_growth"] / growth - 1.0) < 1e-3, (
                k,
                ours,
                growth,
            )
        else:
            assert ours["nonfinite"] or ours["energy_growth"] > 1e6, (k, ours, growth)


def test_summary_and_table_by_hand():
    rows = [
        {
            "case": "c",
            "solver": "s",
            "parameter": "p",
            "criterion": "crit",
            "value": v,
            "stable": ok,
            "drift_m": d,
        }
        for v, ok, d in ((1.0, True, 0.001), (10.0, True, 0.002), (100.0, False, 0.05))
    ]
    rows.append(
        {
            "case": "c",
            "solver": "t",
            "parameter": "p",
            "criterion": "crit",
            "value": 1.0,
            "stable": False,
            "nonfinite": True,
        }
    )
    s = {x["solver"]: x for x in E.summarize(rows)}
    assert (s["s"]["last_stable"], s["s"]["first_unstable"]) == (10.0, 100.0)
    assert s["s"]["why"] == "drift 0.05 m"
    assert (s["t"]["last_stable"], s["t"]["first_unstable"], s["t"]["why"]) == (None, 1.0, "non-finite")
    table = E.envelope_table(rows).splitlines()
    assert table[2] == "| c | p | s | 10 | 100 | drift 0.05 m |"
    assert table[3] == "| c | p | t | - | 1 | non-finite |"
    assert "* c: crit" in table


def test_unknown_case_is_one_line():
    with pytest.raises(wpp.WarpphysError, match=r"unknown case\(s\) \['nope'\]; cases: \['mass_ratio_stack'"):
        E.run_envelope(True, cases=["nope"])


def test_angular_momentum_by_hand():
    # One free box, half sizes (0.05, 0.1, 0.15), 1 kg: I = m/3 (b^2 + c^2, a^2 + c^2, a^2 + b^2)
    # = (0.0108333, 0.0083333, 0.0041667); turned 90 degrees about z, world w = (1, 2, 3):
    # body-frame w = R^T w = (2, -1, 3), L_body = I w_body, |L| = |L_body|.
    model, _ = wpp.load_mjcf(E._mjcf("box", E._box("b", (0, 0, 1), (0.05, 0.1, 0.15), 1.0)), 1, "cpu")
    state = model.state()
    q = state.body_q.numpy()
    q[0, 0, 3:] = (0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4))
    state.body_q.assign(q)
    qd = state.body_qd.numpy()
    qd[0, 0, 3:] = (1.0, 2.0, 3.0)
    state.body_qd.assign(qd)
    inertia = np.array([0.0325, 0.025, 0.0125]) / 3.0
    expect = np.linalg.norm(inertia * np.array([2.0, -1.0, 3.0]))
    assert abs(E.angular_momentum(model, state)[0] - expect) < 1e-6 * expect


# -- per-world NaN / inf detection ------------------------------------------------------------

W = 4
BAD = 2


def _two_boxes(worlds):
    # The mass-ratio stack's scene family (floor, boxes): the envelope's compiled kernels.
    xml = E._mjcf(
        "nan",
        E._FLOOR
        + E._box("light", (0, 0, 0.1), 0.1, 1.0)
        + E._box("heavy", (0.02, 0, 0.31), 0.1, 3.0, (np.cos(0.1), 0, 0, np.sin(0.1))),
    )
    return wpp.load_mjcf(xml, worlds, "cpu")[0]


def _run(solver_type, inject):
    model = _two_boxes(W)
    solver = wpp.Solver(model, wpp.SolverConfig(solver=solver_type))
    state, control = model.state(), model.control()
    reduced = solver_type == wpp.SolverType.REDUCED
    if inject is not None:
        arr = state.joint_q if reduced else state.body_q
        a = arr.numpy()
        a[BAD, 0] = inject  # the first coordinate of the first body: its x position
        arr.assign(a)
    for _ in range(5):
        # 5 calls of 10 steps: 40 world-steps a call, split over the CPU threads (worlds 0-1
        # and 2-3), so the bad world shares a launch with a good one.
        solver.step(state, state, control, 0.002, steps=10)
    out = {"body_q": state.body_q.numpy(), "body_qd": state.body_qd.numpy()}
    if reduced:
        out["joint_q"], out["joint_qd"] = state.joint_q.numpy(), state.joint_qd.numpy()
    return solver, out


@pytest.mark.parametrize(
    "solver_type",
    [wpp.SolverType.JACOBI, wpp.SolverType.COLORED_GS, wpp.SolverType.PGS, wpp.SolverType.REDUCED],
    ids=lambda s: s.cli_name,
)
@pytest.mark.parametrize("value", [np.nan, np.inf], ids=["nan", "inf"])
def test_nonfinite_world_is_named_and_others_run_unchanged(solver_type, value):
    ref_solver, ref = _run(solver_type, None)
    assert ref_solver.nonfinite_worlds().tolist() == []
    ref_solver.check()
    solver, got = _run(solver_type, value)
    assert solver.nonfinite_worlds().tolist() == [BAD]
    with pytest.raises(wpp.SimulationError, match=rf"non-finite .* in 1 world\(s\): {BAD};"):
        solver.check()
    good = [w for w in range(W) if w != BAD]
    for key in ref:
        assert np.array_equal(got[key][good], ref[key][good]), key  # bitwise, NaN-free
        assert np.isfinite(ref[key]).all()
    assert not np.isfinite(got["body_q"][BAD]).all()
    # The flag is sticky until the world is reset.
    solver.reset([BAD])
    assert solver.nonfinite_worlds().tolist() == []


def test_mujoco_baseline_rows_are_mujoco():
    # The MUJOCO variant (MjRun) reads MuJoCo's state through warpphys.oracle into a float32
    # State: its spring rows must be MuJoCo's own Euler run (computed directly here in float64),
    # to float32 rounding of the state (1e-5 relative on an energy ratio).
    rows = {r["value"]: r for r in E.run_envelope(True, cases=["spring"], variants=["mujoco"])}
    assert {r["engine"] for r in rows.values()} == {"mujoco"}
    for k in (2500.0, 36100.0):
        m = mujoco.MjModel.from_xml_string(E._spring_xml(False))
        m.jnt_stiffness[0] = k
        d = mujoco.MjData(m)
        e = [0.5 * k * E.SPRING_X0**2]
        for _ in range(200):
            mujoco.mj_step(m, d)
            e.append(0.5 * d.qvel[0] ** 2 + 0.5 * k * (d.qpos[0] - E.SPRING_X0) ** 2)
        e = np.array(e)
        growth = e[-(len(e) // 4) :].max() / e[: len(e) // 4].max()
        assert rows[k]["stable"] and abs(rows[k]["energy_growth"] / growth - 1.0) < 1e-5, (k, rows[k], growth)
    assert rows[44100.0]["nonfinite"] and not rows[44100.0]["stable"]  # MuJoCo's bad-qacc reset counts


def test_depth_measurement_against_mujoco():
    # A 1 kg box resting on the floor for 1 s: the reduced solver's contact follows MuJoCo's soft
    # normal law, so the depth read from the solver's contact buffer (Run.depth) equals the one
    # read from MuJoCo's contact dist (MjRun.depth): 1.08e-4 m; float32 solve against float64,
    # 1e-3 relative.
    xml = E._mjcf("rest", E._FLOOR + E._box("b", (0, 0, 0.1), 0.1, 1.0))
    depth = {}
    for v in (E.REDUCED, E.MUJOCO):
        run = E.make_run(E._load(xml), v)
        depth[v.label] = run.steps(0.002, 500, 50, lambda r: r.depth()[0])[-1]
    assert 5e-5 < depth["mujoco"] < 2e-4, depth
    assert abs(depth["reduced"] / depth["mujoco"] - 1.0) < 1e-3, depth
