"""Memory plan (warpphys/memory.py): the estimate against the arrays the engine really allocates,
and the refusal of a world count that cannot fit, before anything is allocated.

The plan counts bytes exactly (element sizes times shapes), so the per-world comparisons are
equalities: any difference is an allocation the plan does not know about. Building a Solver does
not compile its kernel; only two tests step, both with chain5's reduced kernel (compiled once).
"""

import json
import os
import resource
import subprocess
import sys
import time

import numpy as np
import pytest
from warpphys.kernels.arrays import TreeScratch

import warpphys as wpp
from warpphys import memory
from warpphys.default_scene import BOX_PILE_XML, CHAIN5_XML

W = 3  # worlds of the small models below
# The plan against the allocation: everything held at W2 worlds minus everything held at W1,
# over W2 - W1, is each array's bytes per world, whatever holds it (shared arrays cancel). Both
# are multiples of every lane width (8, 16), so lane-group copies scale by W too.
W1, W2 = 16, 32


def _cheetah():
    suite = pytest.importorskip("dm_control.suite")
    return os.path.join(os.path.dirname(suite.__file__), "cheetah.xml")


def _held(model, solver, state, control) -> dict:
    """Bytes of every array the model (and its Tree), the solver, a State and a Control hold, named
    as the plan names them (``scratch.rows`` -> ``rows``); names the plan does not have stay."""
    out = {}
    for k, v in memory.held_arrays(model).items():
        out[k.removeprefix("arrays.")] = v
    if model.tree is not None:
        for k, v in memory.held_arrays(model.tree).items():
            out["tree." + k.removeprefix("arrays.")] = v
    # ReducedSolver._lanes: (bodies, tree, control, state, scratch, tree scratch) lane structs.
    lanes = ("bodies", "tree", "control", "state", "scratch", "tree_scratch")
    for k, v in memory.held_arrays(solver, exclude=model).items():
        if k.startswith("_lanes["):
            i, field = k.removeprefix("_lanes[").split("].", 1)
            k = f"lanes.{lanes[int(i)]}.{field}"
        else:
            k = k.removeprefix("scratch.")
        out[k] = out.get(k, 0) + v
    out.update(memory.held_arrays(state))
    for k, v in memory.held_arrays(control).items():
        if not k.startswith("_arrays."):  # Control.arrays()' bundle: the same arrays
            out[k] = v
    return out


def _measured_per_world(load, solver_type) -> tuple:
    """(plan at W2, measured bytes per world of each array, nonzero only)."""
    held = {}
    for n in (W1, W2):
        model = load(n)
        s = wpp.Solver(model, wpp.SolverConfig(solver=solver_type))
        held[n] = _held(model, s, model.state(), model.control())
        p = memory.model_plan(model, solver_type)
    per = {k: (held[W2].get(k, 0) - held[W1].get(k, 0)) / (W2 - W1) for k in set(held[W1]) | set(held[W2])}
    return p, {k: v for k, v in per.items() if v}


def _assert_plan_is_allocation(p, measured):
    planned = {k: v for k, v in p.by_array().items() if v}
    unplanned = {k: v for k, v in measured.items() if k not in planned}
    assert not unplanned, f"per-world arrays the memory plan does not know (bytes per world): {unplanned}"
    assert planned == measured


def _load_xml(xml):
    return lambda n: wpp.load_mjcf(xml, world_count=n, is_xml=True)[0]


@pytest.fixture(scope="module")
def box_pile():
    return wpp.load_mjcf(BOX_PILE_XML, world_count=W, is_xml=True)[0]


@pytest.fixture(scope="module")
def chain5():
    return wpp.load_mjcf(CHAIN5_XML, world_count=W, is_xml=True)[0]


@pytest.mark.parametrize("solver", [wpp.SolverType.PGS, wpp.SolverType.COLORED_GS, wpp.SolverType.JACOBI])
def test_plan_equals_allocation_box_pile(solver):
    p, measured = _measured_per_world(_load_xml(BOX_PILE_XML), solver)
    _assert_plan_is_allocation(p, measured)
    # The box pile's 204 contacts (28 box-box pairs x 5 + 8 plane-box x 8, builder.finalize's
    # default) make 612 rows of 140 bytes: the 85.7 KB that dominates its ~104 KB per world.
    assert p.by_array()["rows"] == 3 * (28 * 5 + 8 * 8) * memory.row_bytes() == 85680
    assert p.largest(1)[0][0] == "rows"
    # Only the Jacobi sweep keeps its accumulators (2 x 8 bodies x 12 B).
    assert p.by_array()["dv"] + p.by_array()["dw"] == (192 if solver == wpp.SolverType.JACOBI else 0)


@pytest.mark.parametrize("which", ["chain5", "cheetah"])
def test_plan_equals_allocation_reduced(which):
    load = _load_xml(CHAIN5_XML) if which == "chain5" else (lambda n: wpp.load_mjcf(_cheetah(), world_count=n)[0])
    p, measured = _measured_per_world(load, wpp.SolverType.REDUCED)
    _assert_plan_is_allocation(p, measured)
    assert set(TreeScratch.vars) <= {n.removeprefix("tree_scratch.") for n in p.by_array()}
    if which == "cheetah":
        model = load(W)
        s = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.REDUCED))
        # NR = the tree's rows (its limited hinges) + 3 C contact rows, each nv = 9 floats in jac,
        # NR + 1 of them in minv_jt (the last is a work vector).
        nr = model.tree.row_count + 3 * s.contact_capacity
        assert p.by_array()["tree_scratch.jac"] == nr * model.tree.nv * 4
        assert p.by_array()["tree_scratch.minv_jt"] == (nr + 1) * model.tree.nv * 4


def test_reduced_slim_scratch_is_bitwise_the_same(chain5, monkeypatch):
    """The hook offered to ReducedSolver (allocate_scratch(..., solver=SolverType.REDUCED)): the
    joint blocks, their impulses and the Jacobi accumulators come out empty, the trajectory is
    bitwise the same (the reduced step never reads them) and the plan follows (memory
    .REDUCED_SCRATCH_SLIM). chain5: 5 blocks of 200 B + 2 x 5 vec3 impulses + 2 x 5 vec3
    accumulators = 1240 B per world less."""
    from warpphys import reduced

    def run():
        s = wpp.Solver(chain5, wpp.SolverConfig(solver=wpp.SolverType.REDUCED))
        state, control = chain5.state(), chain5.control()
        s.step(state, state, control, chain5.timestep, steps=50)
        s.check()
        return s, state.joint_q.numpy().copy(), state.body_q.numpy().copy()

    # ReducedSolver allocates the slim scratch (the hook is applied); the full one for comparison.
    slim, q_slim, x_slim = run()
    assert slim.scratch.blocks.shape == (W, 0) and slim.scratch.dv.shape == (W, 0)
    p_slim = memory.model_plan(chain5, wpp.SolverType.REDUCED)
    p, measured = _measured_per_world(_load_xml(CHAIN5_XML), wpp.SolverType.REDUCED)
    _assert_plan_is_allocation(p, measured)
    orig = reduced.allocate_scratch
    monkeypatch.setattr(reduced, "allocate_scratch", lambda *a, **k: orig(*a, **{**k, "solver": None}))
    monkeypatch.setattr(memory, "REDUCED_SCRATCH_SLIM", False)
    full, q_full, x_full = run()
    assert full.scratch.blocks.shape == (W, 5)
    assert np.array_equal(q_full, q_slim) and np.array_equal(x_full, x_slim)
    p_full = memory.model_plan(chain5, wpp.SolverType.REDUCED)
    assert p_full.bytes_per_world - p_slim.bytes_per_world == 1240


def test_hand_computed_sphere_on_plane():
    """One free sphere over a plane, PGS: every per-world byte counted by hand from the array
    shapes (float32 / int32 = 4 B, vec3 12, mat33 36, transform 28, spatial vector 24, Row 140)."""
    b = wpp.Builder()
    body = b.add_body(mass=1.0, inertia=(0.1, 0.1, 0.1), pos=(0.0, 0.0, 1.0))
    b.add_shape(wpp.ShapeType.SPHERE, body, size=(0.1, 0.0, 0.0))
    b.add_shape(wpp.ShapeType.PLANE, -1)
    model = b.finalize(W, "cpu")
    s = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.PGS, lanes=1))
    # 1 body, 0 joints, 2 shapes, 1 candidate pair (plane-sphere: 1 contact slot), no bounded
    # pair (so no sweep-and-prune shape): contact capacity C = 1, pair capacity Q = 1.
    assert (s.contact_capacity, s.pair_capacity) == (1, 1)
    model_b = (4 + 36 + 36 + 12 + 12 + 4  # inv_mass, inertia, inv_inertia, com, gravity, body_mass
               + 4 + 2 * 4)  # pair_mu (1 pair), shape_reach (2 shapes): per world (randomizable)
    state_b = 28 + 24  # body_q, body_qd
    control_b = 24  # body_f (no joints, no actuators)
    scratch_b = (3 * 140 + 3 * 4  # rows and lam of one contact (normal + 2 friction rows)
                 + 3 * 12 + 36  # v, w, com; world inverse inertia (dv, dw empty outside Jacobi)
                 + 4 + 4  # world_flags, body_load
                 + 2 * 2 * 12 + 2 * 4  # aabb_lo / aabb_hi and shape_margin of 2 shapes
                 + 4 + 4  # broad_pairs (Q = 1), broad_count
                 + 4 + 12 + 12 + 4 + 4  # contact key, point, normal, sep; contact_count
                 + 4 + 3 * 4 + 4  # prev_key, prev_lam, prev_count
                 + 4 + 4 + 4)  # pair_prev (1 pair), contact_demand, pair_demand
    # The one-world-per-thread layout (lanes=1); the SIMD lane arrays' plan is tested in
    # tests/test_lanes.py.
    p = memory.model_plan(model, wpp.SolverType.PGS, config=wpp.SolverConfig(solver=wpp.SolverType.PGS, lanes=1))
    assert p.bytes_per_world == model_b + state_b + control_b + scratch_b == 836
    held = {n: _held(m, wpp.Solver(m, wpp.SolverConfig(solver=wpp.SolverType.PGS, lanes=1)), m.state(), m.control())
            for n, m in ((n, b.finalize(n, "cpu")) for n in (W1, W2))}
    assert sum(held[W2].values()) - sum(held[W1].values()) == (W2 - W1) * 836


def test_finalize_plan_bounds_the_real_one(box_pile, chain5):
    """finalize's check plans the tree from the MjModel before the tree exists (an upper bound on
    its rows); on these scenes it is exact: the estimate that refuses is the one that allocates."""
    seen = []
    orig = memory.check_fits

    def spy(p, device, what):
        seen.append(p)
        return orig(p, device, what)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(memory, "check_fits", spy)
        m1 = wpp.load_mjcf(BOX_PILE_XML, world_count=W, is_xml=True)[0]
        m2 = wpp.load_mjcf(CHAIN5_XML, world_count=W, is_xml=True)[0]
    exact = [memory.model_plan(m1), memory.model_plan(m2)]
    assert [p.bytes_per_world for p in seen] == [p.bytes_per_world for p in exact]


def _limited_available(monkeypatch, nbytes):
    monkeypatch.setattr(memory, "available_bytes", lambda device=None: (int(nbytes), "test limit"))


def test_solver_refuses_scratch_that_does_not_fit(box_pile, monkeypatch):
    cfg = wpp.SolverConfig(solver=wpp.SolverType.PGS)
    need = W * memory.solver_plan(box_pile, cfg.validated()).bytes_per_world
    # Exactly enough builds; one byte less is refused, in one line, before any scratch exists.
    _limited_available(monkeypatch, need)
    wpp.Solver(box_pile, cfg)
    _limited_available(monkeypatch, need - 1)
    with pytest.raises(memory.MemoryPlanError) as e:
        wpp.Solver(box_pile, cfg)
    msg = str(e.value)
    assert "\n" not in msg
    assert f"{W} worlds need an estimated {memory.fmt_bytes(need)}" in msg
    assert "test limit" in msg and "pgs solver's scratch" in msg and "at most 2 worlds fit" in msg


def test_refusal_names_the_world_count_that_fits_without_lanes(monkeypatch, capsys, tmp_path):
    """The maximal solvers' auto lanes hold contact-slot copies (182.6 vs 100.9 KB per world for
    this pile at 32 worlds): where they do not fit but one world per thread does, the refusal
    says so, and lanes=1 (the solver's and `warpphys run --lanes 1`'s plan alike) fits."""
    from warpphys import cli

    W32 = 32
    model = wpp.load_mjcf(BOX_PILE_XML, world_count=W32, is_xml=True)[0]
    auto = wpp.SolverConfig(solver=wpp.SolverType.PGS)
    one = wpp.SolverConfig(solver=wpp.SolverType.PGS, lanes=1)
    p_auto, p_one = (memory.solver_plan(model, c.validated()) for c in (auto, one))
    assert p_auto.by_part()["lanes"] > 0 and "lanes" not in p_one.by_part()
    _limited_available(monkeypatch, W32 * p_one.bytes_per_world)
    with pytest.raises(memory.MemoryPlanError) as e:
        wpp.Solver(model, auto)
    msg = str(e.value)
    assert "\n" not in msg and f"at most {W32} worlds fit" not in msg
    assert (f"with SolverConfig.lanes=1 (--lanes 1: one world per thread, no lane copies,"
            f" {memory.fmt_bytes(p_one.bytes_per_world)} per world) at most {W32}") in msg
    assert wpp.Solver(model, one).lanes == 1
    # The CLI plans the run it was asked for: --lanes 1 leaves the lane copies out.
    monkeypatch.undo()
    path = tmp_path / "box_pile.xml"
    path.write_text(BOX_PILE_XML)
    assert cli.main(["run", str(path), "--worlds", str(W32), "--steps", "1", "--solver", "pgs", "--lanes", "1",
                     "--json"]) in (0, None)
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert json.loads(line)["bytes_per_world"] < p_auto.bytes_per_world


def test_finalize_refuses_at_the_boundary(monkeypatch):
    b = wpp.Builder()
    body = b.add_body(mass=1.0, inertia=(0.1, 0.1, 0.1), pos=(0.0, 0.0, 1.0))
    b.add_shape(wpp.ShapeType.SPHERE, body, size=(0.1, 0.0, 0.0))
    b.add_shape(wpp.ShapeType.PLANE, -1)
    # 836 B per world (test_hand_computed_sphere_on_plane) and shared S^2 * 4 + P * 48 + S * 160
    # = 16 + 48 + 320 = 384 B (finalize's estimate of the pair lookup and tables; the pair's
    # Coulomb coefficient is per world, in the 836).
    need = 1000 * 836 + 384
    _limited_available(monkeypatch, need)
    assert b.finalize(1000, "cpu").world_count == 1000
    _limited_available(monkeypatch, need - 1)
    with pytest.raises(memory.MemoryPlanError, match=r"<builder>: 1000 worlds need an estimated 836\.4 KB"
                                                     r" \(836 B per world: .*at most 999 worlds fit"):
        b.finalize(1000, "cpu")


def test_huge_world_count_is_refused_fast_without_allocating():
    """The issue's case: 10^8 box piles (10.4 TB) used to die in a numpy traceback."""
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    t0 = time.perf_counter()
    with pytest.raises(memory.MemoryPlanError) as e:
        wpp.load_mjcf(BOX_PILE_XML, world_count=100_000_000, is_xml=True)
    elapsed = time.perf_counter() - t0
    msg = str(e.value)
    assert "\n" not in msg and "100000000 worlds need an estimated 10.4 TB" in msg and "available" in msg
    # Refused from the dimensions alone: well under a second (loading one world takes ~0.1 s
    # here), and the process peak did not grow by the 10 MB a single per-world array of 10^8
    # floats would take.
    assert elapsed < 2.0
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0 < 10_000


def test_cli_refusal_is_one_line(tmp_path):
    env = dict(os.environ)
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "warpphys", "run", "box_pile", "--worlds", "100000000", "--steps",
                        "10"], check=False, capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 1
    err = [line for line in r.stderr.splitlines() if line.startswith("warpphys:")]
    assert len(err) == 1 and "Traceback" not in r.stderr
    assert err[0].startswith("warpphys: error: embedded scene box_pile: 100000000 worlds need an estimated")
    assert time.perf_counter() - t0 < 60.0
    # The --out trajectory is planned too: 10^6 frames of 1000 box piles (224 MB per world) are
    # refused after the model loads, before the solver allocates.
    r = subprocess.run([sys.executable, "-m", "warpphys", "run", "box_pile", "--worlds", "1000", "--steps",
                        "1000000", "--out", str(tmp_path / "x.npz")], check=False, capture_output=True, text=True, env=env,
                       timeout=120)
    assert r.returncode == 1 and "recording 224.0 MB" in r.stderr and "loaded model holds" in r.stderr


def test_inspect_prints_the_plan(box_pile):
    from argparse import Namespace

    from warpphys.cli import inspect

    text = inspect(Namespace(scene="box_pile", strict=False))
    line = next(line for line in text.splitlines() if line.strip().startswith("memory:"))
    p = memory.model_plan(box_pile, wpp.SolverType.PGS)
    assert f"memory: {p.describe()} (pgs, default buffers" in line
    assert "worlds fit in the" in line


def test_cli_json_fields(tmp_path):
    from warpphys.cli import build_parser, run

    out = tmp_path / "t.npz"
    args = build_parser().parse_args(["run", "chain5", "--worlds", "4", "--steps", "6", "--record-every", "2",
                                      "--out", str(out)])
    summary = run(args)
    model = wpp.load_mjcf(CHAIN5_XML, world_count=4, is_xml=True)[0]
    base = memory.model_plan(model, wpp.SolverType.REDUCED)
    # --out keeps T = 1 + 6 / 2 = 4 frames of 5 poses (28 B) and 5 joint coordinates (4 B).
    assert summary["bytes_per_world"] == base.bytes_per_world + 4 * (5 * 28 + 5 * 4)
    assert summary["memory_estimate_bytes"] == 4 * summary["bytes_per_world"] + base.shared_bytes
    assert summary["memory_available_bytes"] > summary["memory_estimate_bytes"]
    d = np.load(out)
    assert d["body_q"].shape == (4, 4, 5, 7) and d["body_q"].dtype == np.float32
    assert d["joint_q"].shape == (4, 4, 5) and d["time"].tolist() == pytest.approx([0.0, 0.004, 0.008, 0.012])


def test_available_bytes_reads_the_system():
    avail, what = memory.available_bytes("cpu")
    with open("/proc/meminfo") as f:
        total = next(int(line.split()[1]) * 1024 for line in f if line.startswith("MemTotal:"))
    assert 0 < avail <= total and ("available" in what or "cgroup" in what)


@pytest.mark.slow
@pytest.mark.parametrize("scene", ["chain5", "box_pile"])
def test_estimate_matches_resident_growth(scene):
    """Resident memory growth per world between 1024 and 16384 worlds (fresh processes, after the
    solver, a State and a Control exist and 10 steps ran) against the plan. Measured on the
    2-core machine (bench/RESULTS.md): 1.004x (box pile) and 1.035x (chain5 in lanes: small arrays
    round up to pages and the allocator's headers) between 1024 and 16384; 10% bounds that (a few
    MB of allocator noise, e.g. the thread pool's arenas, against chain5's 94 MB of slope)."""
    rows = []
    for n in (1024, 16384):
        r = subprocess.run([sys.executable, "-m", "warpphys.memory", scene, "--worlds", str(n), "--one"],
                           capture_output=True, text=True, check=True, timeout=300)
        import json

        rows.append(json.loads(r.stdout.strip().splitlines()[-1]))
    slope = (rows[1]["rss_after_steps_bytes"] - rows[0]["rss_after_steps_bytes"]) / (16384 - 1024)
    assert slope == pytest.approx(rows[0]["bytes_per_world"], rel=0.10)


def test_plan_equals_allocation_reduced_lanes_with_contacts():
    """The reduced solver in lanes with plane contact slots (tests/test_lanes.py's arm and box
    on a floor): the plan lists every lane array the solver holds, bytes per world exact."""
    from .test_lanes import CONTACT_XML

    p, measured = _measured_per_world(_load_xml(CONTACT_XML), wpp.SolverType.REDUCED)
    assert any(k.startswith("lanes.scratch.slot_point") for k in measured)
    _assert_plan_is_allocation(p, measured)


def test_plan_equals_allocation_reduced_lanes_with_fixed_tendons():
    """The reduced solver in lanes with fixed tendons (tests/test_tendons.py's arm: tendon rows,
    their per-world parameters and constant Jacobians in lanes): the plan lists every lane array
    the solver holds, bytes per world exact."""
    from .test_tendons import ARM

    p, measured = _measured_per_world(_load_xml(ARM.format(integ="implicitfast")), wpp.SolverType.REDUCED)
    assert measured.get("lanes.tree_scratch.ten_jacobian", 0) > 0 and measured.get("lanes.tree.ten_stiffness", 0) > 0
    _assert_plan_is_allocation(p, measured)


def test_plan_equals_allocation_reduced_lanes_with_activations():
    """The reduced solver in lanes with actuator activations (tests/test_activation.py's six
    filters and integrators): the lane copy of State.act is planned, bytes per world exact."""
    from .test_activation import XML

    p, measured = _measured_per_world(_load_xml(XML), wpp.SolverType.REDUCED)
    assert measured.get("lanes.state.act", 0) == 6 * 4
    _assert_plan_is_allocation(p, measured)


def test_plan_equals_allocation_reduced_lanes_with_equalities():
    """The reduced solver in lanes with equality constraints (tests/test_equality.py's site connect
    and weld): the per-world eq_active flags' lane copy is planned, bytes per world exact."""
    from .test_equality import SITES

    p, measured = _measured_per_world(_load_xml(SITES), wpp.SolverType.REDUCED)
    assert measured.get("lanes.tree.eq_active", 0) == 2 * 4  # two equalities, a float lane each
    _assert_plan_is_allocation(p, measured)
