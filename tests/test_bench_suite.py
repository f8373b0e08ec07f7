"""The machinery of ``warpphys bench`` (warpphys/bench_suite.py, warpphys/trade.py,
kernels/stage_probe.py): metrics against closed forms, the Pareto front and the budget pick on
hand-built points and a tiny sweep, the reproduction of the budget's error by ``warpphys run``,
the stage probe against the production kernel. No timings are asserted."""

import json
import math
import sys

import numpy as np
import pytest

from warpphys import trade as T
from warpphys.types import SolverType

from .conftest import scene_path

G = 9.81

FREE_FALL = """
<mujoco model="free_fall">
  <option timestep="0.002" gravity="0 0 -9.81"/>
  <worldbody>
    <body name="ball" pos="0 0 1"><freejoint/>
      <geom type="sphere" size="0.1" contype="0" conaffinity="0" density="1000"/></body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def free_fall(tmp_path_factory):
    p = tmp_path_factory.mktemp("scenes") / "free_fall.xml"
    p.write_text(FREE_FALL)
    return str(p)


# -- metrics --------------------------------------------------------------------------------

def test_position_error_exact_is_zero_and_known_shift_is_its_length():
    rng = np.random.default_rng(0)
    ref = rng.standard_normal((11, 4, 3))
    assert T.max_position_error(ref, ref) == 0.0
    moved = ref.copy()
    moved[5, 2] += (3e-3, 4e-3, 0.0)      # one body at one time moved by a 3-4-5 triangle
    moved[7, 1] += (1e-3, 0.0, 0.0)       # a smaller move elsewhere does not count
    assert T.max_position_error(moved, ref) == pytest.approx(5e-3, rel=1e-12)
    moved[3, 0, 0] = np.nan
    assert T.max_position_error(moved, ref) == math.inf
    with pytest.raises(ValueError, match="differ in shape"):
        T.max_position_error(ref[:3], ref)


def test_rotation_error_known_angle():
    """A quarter-turn about z against the identity is pi / 2; q and -q are the same rotation; a
    0.3 rad turn about x at one time of one body is the largest."""
    ident = np.tile([0.0, 0.0, 0.0, 1.0], (5, 2, 1))
    assert T.max_rotation_error(ident, ident) == 0.0
    assert T.max_rotation_error(-ident, ident) == 0.0
    q = ident.copy()
    q[2, 1] = [0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)]
    assert T.max_rotation_error(q, ident) == pytest.approx(math.pi / 2, rel=1e-12)
    q[2, 1] = [math.sin(0.15), 0.0, 0.0, math.cos(0.15)]
    assert T.max_rotation_error(q, ident) == pytest.approx(0.3, rel=1e-9)


def test_reference_is_exact_on_free_fall(free_fall):
    """RK4 integrates x'' = g exactly (a quadratic): the reference is x0 - g t^2 / 2 to rounding."""
    import mujoco

    mjm = mujoco.MjModel.from_xml_path(free_fall)
    dt, steps = 1 / 60, 60
    ref = T.reference_positions(mjm, dt, steps)
    t = dt * np.arange(steps + 1)
    assert np.abs(ref[:, 0, 2] - (1.0 - 0.5 * G * t * t)).max() < 1e-9
    assert np.abs(ref[:, 0, :2]).max() == 0.0


def _float32_fall_error(dt: float) -> float:
    """Largest |x_k - (1 - g t_k^2 / 2)| of semi-implicit Euler in float32 (v -= g dt, then
    x += v dt, each product and sum rounded to float32) over the first second."""
    f = np.float32
    v, x, err = f(0.0), f(1.0), 0.0
    for k in range(1, round(1 / dt) + 1):
        v = f(v - f(f(G) * f(dt)))
        x = f(x + f(v * f(dt)))
        err = max(err, abs(float(x) - (1.0 - 0.5 * G * (k * dt) ** 2)))
    return err


def test_measured_error_of_semi_implicit_euler_free_fall(free_fall):
    """warpphys steps v += g dt, x += v dt, so x_k = x0 - g dt^2 k (k + 1) / 2, which is
    g dt t_k / 2 below the exact fall: over the first second the error is g dt / 2 (at t = 1 s).
    In float32 each velocity update rounds by up to ulp(10 m/s) / 2 = 4.8e-7 m/s; over 500 steps
    that bounds the position's rounding drift by 500 * 4.8e-7 m/s * 1 s / 2 = 1.2e-4 m. The
    engine's figure is also checked against the float32 recurrence itself, to 1e-9 m."""
    scene = T.Scene("free_fall", free_fall)
    assert scene.kind == {"contacts": False, "conservative": True, "free_zero_g": False, "column": None, "slide": None}
    for dt in (0.002, 1 / 60):
        r = T.measure(scene, T.Setting(SolverType.PGS, 4, dt, 1), conservation_seconds=0)
        assert r["steps"] == round(1 / dt) and r["error_metric"] == "pos_error_m"
        assert abs(r["error_m"] - G * dt / 2) < 1.2e-4
        assert abs(r["error_m"] - _float32_fall_error(dt)) < 1e-9
    # Two substeps of dt / 2 halve it: the error is g (dt / 2) / 2.
    r = T.measure(scene, T.Setting(SolverType.PGS, 4, 0.002, 2), conservation_seconds=0)
    assert abs(r["error_m"] - G * 0.001 / 2) < 1.2e-4 * 2 ** 0.5


def test_energy_and_momentum_by_hand():
    """One 2 kg body at z = 3 m, turned -90 degrees about x (body z -> world y), moving at
    (1, 0, 0) m/s and spinning at (0, 3, 0) rad/s; inertia diag(1, 2, 4) in the body frame, so
    about world y (body z) it is 4:
    E = 1/2 2 1^2 + 1/2 4 3^2 + 2 g 3 = 1 + 18 + 6 g;
    p = (2, 0, 0); L = I w + x x m v = (0, 12, 0) + (0, 0, 3) x (2, 0, 0) = (0, 12 + 6, 0)."""
    s = math.sqrt(0.5)
    q = np.array([[0.0, 0.0, 3.0, -s, 0.0, 0.0, s]])         # x, y, z, then quaternion x, y, z, w
    qd = np.array([[1.0, 0.0, 0.0, 0.0, 3.0, 0.0]])
    inertia = np.diag([1.0, 2.0, 4.0])[None]
    e = T.mechanical_energy(q, qd, [2.0], inertia, np.zeros((1, 3)), (0.0, 0.0, -G))
    assert e == pytest.approx(1.0 + 18.0 + 6.0 * G, rel=1e-12)
    p, L = T.momentum(q, qd, [2.0], inertia, np.zeros((1, 3)))
    np.testing.assert_allclose(p, [2.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(L, [0.0, 18.0, 0.0], atol=1e-12)


def test_box_column_rest_heights():
    """box_stack10: ten 0.2 m boxes on a plane at z = 0: centres at 0.1, 0.3, ..., 1.9 m. Not a
    column: the box pile (boxes turned and offset), the chain (no boxes)."""
    import mujoco

    rest = T.box_column_rest_heights(mujoco.MjModel.from_xml_path(scene_path("box_stack10.xml")))
    np.testing.assert_allclose(rest, 0.1 + 0.2 * np.arange(10), atol=1e-12)
    for name in ("box_pile.xml", "chain5.xml"):
        assert T.box_column_rest_heights(mujoco.MjModel.from_xml_path(scene_path(name))) is None


def test_slide_distance_closed_form():
    """The suite's slide scene: a box at 2 m/s on friction 0.5 stops after v0^2 / (2 mu g) =
    4 / 9.81 = 0.40775 m (the continuous closed form the metric compares with). Semi-implicit
    Euler with a rigid Coulomb bound steps v_k = v0 - mu g k dt until it would turn negative (then
    0), so it slides dt sum_k v_k: that is v0 dt / 2 short when v0 / (mu g dt) is whole. The
    measured error matches the discrete sum; the tolerance, 2e-4 m, covers the Gauss-Seidel sweeps'
    friction bound following the normal impulse of the same sweep (4 iterations; 1e-5 m at 2 ms,
    7e-5 m at 1/60 s measured)."""
    from warpphys.bench_suite import scene_path

    scene = T.Scene("slide", scene_path("slide"))
    d, u, b = scene.kind["slide"]
    assert d == pytest.approx(4.0 / (2 * 0.5 * G), rel=1e-12) and list(u) == [1.0, 0.0, 0.0] and b == 0
    a = 0.5 * G
    for dt in (1 / 60, 0.002):
        n = math.floor(2.0 / (a * dt))
        discrete = dt * sum(2.0 - a * k * dt for k in range(1, n + 1))
        r = T.measure(scene, T.Setting(SolverType.PGS, 4, dt, 1))
        assert r["error_metric"] == "slide_error_m"
        assert abs(r["error_m"] - (d - discrete)) < 2e-4


# -- Pareto front and budget ------------------------------------------------------------------

def _pt(name, error, speed):
    return {"name": name, "error_m": error, "sim_s_per_s": speed}


POINTS = [_pt("A", 1.0, 100.0), _pt("B", 0.5, 50.0), _pt("C", 0.6, 40.0), _pt("D", 0.1, 10.0),
          _pt("E", math.nan, 1000.0), _pt("F", math.inf, 500.0), _pt("G", 0.5, 30.0), _pt("H", 2.0, 100.0)]


def test_pareto_front_hand_built():
    """C (0.6 at 40) is beaten by B (0.5 at 50), G (0.5 at 30) by B, H (2.0 at 100) by A (1.0 at
    100); E and F diverged. The front, fastest first: A, B, D."""
    assert [r["name"] for r in T.pareto_front(POINTS)] == ["A", "B", "D"]
    assert T.pareto_front([]) == []


def test_fastest_within_budget():
    pick = lambda e: (T.fastest_within(POINTS, e) or {}).get("name")
    assert pick(1.0) == "A"        # A and H are equally fast; H is over budget
    assert pick(0.99) == "B"
    assert pick(0.5) == "B"        # B and G tie on error; B is faster
    assert pick(0.2) == "D"
    assert pick(0.05) is None
    tie = [_pt("slow", 0.1, 10.0), _pt("x", 0.3, 20.0), _pt("y", 0.2, 20.0)]
    assert T.fastest_within(tie, 1.0)["name"] == "y"   # equal speed: the smaller error


def test_grid_drops_iterations_where_they_do_not_matter():
    g = T.grid([SolverType.REDUCED, SolverType.PGS], [1, 4], [0.01, 0.002], [1, 2],
               iterations_matter=lambda s: s != SolverType.REDUCED)
    assert len(g) == 1 * 2 * 2 + 2 * 2 * 2
    assert {s.iterations for s in g if s.solver == SolverType.REDUCED} == {1}


TINY_GRID = {"solvers": ["pgs"], "iterations": [4], "dts": [1 / 60, 1 / 500], "substeps": [1]}


@pytest.fixture(scope="module")
def budget_pick():
    """The budget query on chain5 over a tiny sweep: pgs, 4 iterations, dt 1/60 (error ~7 cm) and
    1/500 (~4 mm, bench/RESULTS.md). With a 1 cm budget only dt = 1/500 qualifies, whatever the
    timings."""
    from warpphys.bench_suite import budget_query

    lines = []
    return budget_query("chain5", 0.01, worlds=4, grid=TINY_GRID, log=lines.append), lines


def test_budget_pick_on_tiny_sweep(budget_pick):
    pick, lines = budget_pick
    assert (pick["solver"], pick["iterations"], pick["dt"], pick["substeps"], pick["steps"]) == ("pgs", 4, 0.002, 1, 500)
    assert 1e-3 < pick["error_m"] <= 0.01
    assert any(line.startswith("| pgs | 4 | 0.002 |") for line in lines)


def test_budget_error_is_reproduced_by_warpphys_run(budget_pick, tmp_path, capsys):
    """`warpphys run SCENE --solver S --iterations K --dt DT` with the pick's values, its
    trajectory written by --out, has the pick's error against the same reference: the same
    float32 trajectory, so the same number."""
    from warpphys.cli import main

    pick, _ = budget_pick
    out = tmp_path / "traj.npz"
    argv = ["run", scene_path("chain5.xml"), "--solver", pick["solver"], "--iterations", str(pick["iterations"]),
            "--dt", repr(pick["dt"]), "--substeps", str(pick["substeps"]), "--steps", str(pick["steps"]),
            "--worlds", "1", "--out", str(out)]
    assert main(argv) == 0
    capsys.readouterr()
    assert T.error_of_npz(str(out), scene_path("chain5.xml")) == pytest.approx(pick["error_m"], rel=1e-12)


def test_budget_out_of_reach_is_one_line(capsys):
    from warpphys.bench_suite import budget_query
    from warpphys.cli import main
    from warpphys.errors import WarpphysError

    with pytest.raises(WarpphysError, match=r"no setting of the sweep on chain5 is within it; the smallest error"
                                            r" was 0\.00\d+ m \(pgs, 4 iterations, dt 0\.002 s"):
        budget_query("chain5", 1e-6, worlds=4, grid=TINY_GRID, log=lambda s: None)
    capsys.readouterr()
    with pytest.raises(WarpphysError, match="box_stack10 has contacts; the budget is a body position error"):
        budget_query("box_stack10", 0.01, worlds=4, grid=TINY_GRID, log=lambda s: None)
    assert main(["bench", "--budget", "0.01"]) == 1
    err = capsys.readouterr().err.strip()
    assert err == "warpphys: error: --budget needs --scene SCENE (a contact-free MJCF scene, e.g. chain5)"
    assert main(["bench", "--budget", "0.01", "--scene", "nosuch"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--scene nosuch: unknown scene; supported" in err
    with pytest.raises(SystemExit) as e:
        main(["bench", "--budget", "-1", "--scene", "chain5"])
    assert e.value.code == 2


# -- runner, report ---------------------------------------------------------------------------

def test_recorder_resume(tmp_path):
    from warpphys.bench_suite import Recorder

    rec = Recorder(str(tmp_path), False, {"device_name": "test"})
    rec.add({"suite": "trade", "scene": "s", "engine": "warpphys", "solver": "pgs", "iterations": 4, "dt": 0.002,
             "substeps": 1, "worlds": 8, "error_m": 0.25})
    again = Recorder(str(tmp_path), True, {})
    row = again.have(suite="trade", scene="s", engine="warpphys", solver="pgs", iterations=4, dt=0.002, substeps=1,
                     worlds=8)
    assert row is not None and row["error_m"] == 0.25 and row["device_name"] == "test"
    assert again.have(suite="trade", scene="s", engine="warpphys", solver="pgs", iterations=8, dt=0.002,
                      substeps=1, worlds=8) is None
    fresh = Recorder(str(tmp_path), False, {})
    assert fresh.rows == [] and (tmp_path / "results.jsonl").read_text() == ""


def test_resume_measures_nothing_twice(tmp_path, monkeypatch):
    """A trade sweep written to results.jsonl and read back with resume returns the same rows
    without measuring: every measuring function is replaced by one that fails."""
    from warpphys import bench_suite as B

    grid = {"solvers": ["pgs"], "iterations": [4], "dts": [1 / 60], "substeps": [1]}
    first = B.trade_rows(B.Recorder(str(tmp_path), False, {}), "chain5", grid, 4, "cpu", lambda s: None)
    assert [r["engine"] for r in first] == ["mujoco-rollout", "warpphys"]

    def fail(*a, **k):
        raise AssertionError("measured again")

    for name in ("time_warpphys", "time_mujoco_rollout"):
        monkeypatch.setattr(B, name, fail)
    monkeypatch.setattr(T, "measure", fail)
    monkeypatch.setattr(T, "mujoco_euler_error", fail)
    again = B.trade_rows(B.Recorder(str(tmp_path), True, {}), "chain5", grid, 4, "cpu", lambda s: None)
    assert again == json.loads(json.dumps(first))


def test_report_ratios_and_front():
    """The headline ratio is the best warpphys rate over the rollout's at the largest world
    count (250 / 100 = 2.50x; the 64-world row does not count); the trade table lists MuJoCo's
    row and the front only, and names the fastest setting at MuJoCo's accuracy (B: 0.5 <= 0.55,
    50 / 25 = 2.00x)."""
    from warpphys.bench_suite import headline, markdown_report

    th = [{"suite": "throughput", "scene": "s", "worlds": n, "engine": e, "solver": sv, "world_steps_per_s": v}
          for n, e, sv, v in ((64, "mujoco-rollout", None, 10.0), (64, "warpphys", "pgs", 1000.0),
                              (4096, "mujoco-rollout", None, 100.0), (4096, "warpphys", "pgs", 250.0),
                              (4096, "warpphys", "jacobi", 120.0))]
    assert headline(th) == [("s", 4096, "pgs", 250.0, 100.0, 2.5)]
    tr = [{"suite": "trade", "scene": "s", "worlds": 8, "engine": "mujoco-rollout", "solver": None, "dt": 0.002,
           "error_m": 0.55, "sim_s_per_s": 25.0, "world_steps_per_s": 12500.0, "integrator": "euler"}]
    for p in POINTS[:4]:
        tr.append({"suite": "trade", "scene": "s", "worlds": 8, "engine": "warpphys", "solver": p["name"],
                   "iterations": 4, "dt": 0.002, "substeps": 1, "error_m": p["error_m"],
                   "sim_s_per_s": p["sim_s_per_s"], "world_steps_per_s": p["sim_s_per_s"] / 0.002,
                   "error_metric": "pos_error_m"})
    md = markdown_report(th + tr, {"command": "warpphys bench", "date": "d", "machine": "m", "device": "cpu",
                                   "device_name": "x", "load_start": 1.0, "load_end": 2.0, "wall_s": 3.0})
    assert "| s | 4096 | pgs | 250 | 100 | 2.50x |" in md
    assert "| A | 4 | 0.002 | 1 | 1.00e+00 |" in md and "| C | 4 |" not in md
    assert "| MuJoCo euler (rollout) | - | 0.002 | 1 | 5.50e-01 |" in md
    assert "At MuJoCo's own accuracy (5.50e-01 m): B, 4 iterations, dt 0.002 s, 1 substep(s) at 2.00x" in md
    assert "3 of 4 settings on the front; 0 diverged or refused." in md


def test_array_bytes_counts_each_array_once():
    """10 float32 (40 B) held twice and a (3, 4) vec3 array (12 x 12 B = 144 B) one level down:
    184 B, the shared array once."""
    import types

    import warp as wp

    from warpphys.bench_suite import array_bytes

    a = wp.zeros(10, dtype=float, device="cpu")
    b = wp.zeros((3, 4), dtype=wp.vec3, device="cpu")
    holder = types.SimpleNamespace(a=a, again=a, inner=types.SimpleNamespace(b=b))
    assert array_bytes(holder, a) == 40 + 144


def test_envelope_missing_is_skipped_with_a_line(tmp_path, monkeypatch, capsys):
    from warpphys import bench_suite as B

    monkeypatch.setitem(sys.modules, "warpphys.envelope", None)   # import of it raises ImportError
    rec = B.Recorder(str(tmp_path), False, {})
    B.run_envelope(rec, True, print)
    assert rec.rows == []
    assert capsys.readouterr().out.startswith("envelope: skipped (warpphys.envelope is not there yet")


def test_envelope_rows_are_recorded_and_summarized(tmp_path, monkeypatch):
    """Rows of warpphys.envelope.run_envelope go to results.jsonl as they are; the report gives
    per case and solver the last stable value before the first failing one (10, 100 pass, 1000
    fails: 100 and 1000; a pass after the failure does not move the envelope)."""
    import types

    from warpphys import bench_suite as B

    calls = []

    def row(solver, value, stable):
        return {"case": "mass ratio", "solver": solver, "parameter": "ratio", "value": value, "stable": stable,
                "criterion": "no NaN"}

    def fake(quick, progress=None):
        calls.append(quick)
        progress(1, 2, "case")
        return [row("pgs", 10, True), row("pgs", 100, True), row("pgs", 1000, False), row("pgs", 10000, True),
                row("jacobi", 10, False)]

    monkeypatch.setitem(sys.modules, "warpphys.envelope", types.SimpleNamespace(run_envelope=fake))
    rec = B.Recorder(str(tmp_path), False, {})
    B.run_envelope(rec, True, lambda s: None)
    assert calls == [True]
    rows = [json.loads(x) for x in (tmp_path / "results.jsonl").read_text().splitlines()]
    assert rows[2] == {"suite": "envelope", "engine": "warpphys", **row("pgs", 1000, False)} and len(rows) == 5
    md = B.markdown_report(rec.rows, {"command": "c", "date": "d", "machine": "m", "device": "cpu",
                                      "device_name": "x", "load_start": 0.0})
    assert "| mass ratio | ratio | no NaN | pgs | 100 | 1000 |" in md
    assert "| mass ratio | ratio | no NaN | jacobi | - | 10 |" in md


# -- stage probe ------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def pile():
    """box_pile, 4 worlds, pgs, stepped 150 steps into the drop (contacts present)."""
    import warpphys as wpp

    model, _ = wpp.load_mjcf(scene_path("box_pile.xml"), 4, "cpu")
    solver = wpp.Solver(model, wpp.SolverConfig(solver=SolverType.PGS, graph=False))
    state, control = model.state(), model.control()
    solver.step(state, state, control, model.timestep, steps=150)
    return model, solver, state, control


def _probe(model, solver):
    from warpphys.kernels import stage_probe as sp

    from warpphys.bench_suite import StageLauncher

    f = model.features
    kernel = sp.make_probe_kernel(f.joint_types, f.has_limit, f.has_drive, int(solver.config.solver),
                                  f.contact_types, int(solver.broad_phase), f.has_plane_pairs, f.has_bounded_pairs)
    return sp, kernel, StageLauncher(solver, kernel)


def test_stage_probe_full_run_is_the_step_kernel_bitwise(pile):
    """With every stage on, the probe computes what the production kernel computes: two copies
    of the same state (and the same warm start) stepped 20 steps by each agree bitwise."""
    model, solver, state, control = pile
    sp, kernel, launcher = _probe(model, solver)
    assert kernel is solver.kernel  # the probe is the solver's own kernel
    assert [name for _, name in kernel.numbered_stages] == [s for s in solver.kernel.stages]
    assert solver.contacts(0)["depth"].size > 0
    a, b = model.state(), model.state()
    a.assign(state)
    b.assign(state)
    saved = {k: getattr(solver.scratch, k).numpy().copy() for k in ("lam", "prev_lam", "prev_key", "prev_count",
                                                                     "pair_prev", "sap_order")}
    solver.step(a, a, control, model.timestep, steps=20)
    for k, v in saved.items():
        getattr(solver.scratch, k).assign(v)
    launcher.run(b, control, model.timestep, 20, sp.STAGE_ALL)
    assert np.array_equal(a.body_q.numpy(), b.body_q.numpy())
    assert np.array_equal(a.body_qd.numpy(), b.body_qd.numpy())


def test_stage_probe_truncated_run_leaves_the_poses(pile):
    """Stopping before 'integrate positions' runs broad and narrow phase and the sweeps but moves
    nothing: every step of the launch then repeats the same work on the same poses."""
    model, solver, state, control = pile
    sp, _, launcher = _probe(model, solver)
    s = model.state()
    s.assign(state)
    launcher.run(s, control, model.timestep, 5, sp.STAGE_SWEEPS)
    assert np.array_equal(s.body_q.numpy(), state.body_q.numpy())
    assert int(solver.scratch.contact_count.numpy().min()) > 0   # the narrow phase did run
