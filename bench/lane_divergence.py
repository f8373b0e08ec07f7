"""How often the L lanes of one contact pair slot take different narrow-phase branches.

    python bench/lane_divergence.py [--scene box_pile] [--worlds 256] [--steps 1000] [--perturb 0.01]

Steps the maximal PGS solver one world per thread (lanes=1) one step per call and reads each
world's contact buffer after every step. For every lane group (L consecutive worlds) and every
candidate pair it compares the lanes' branch signatures: whether the pair was a broad-phase
candidate, and the set of features the narrow phase wrote (box-box: 0..3 the face manifold's
diagonal slots, 4 the edge-edge point or the face's deepest point; plane-box: the corners; no
feature: not touching). A group-pair is *divergent* in a step when its lanes' signatures differ
(some lanes would take a branch the others skip in a lane routine). ``--perturb D`` displaces
each world's bodies by a uniform random offset in [-D, D] m per axis and yaw in [-D, D] rad
(what rollouts with randomized resets see); 0 is the benchmark's protocol (identical worlds).
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from lanes import scene_path  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default="box_pile")
    ap.add_argument("--worlds", type=int, default=256)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--perturb", type=float, default=0.0)
    ap.add_argument("--lanes", type=int, default=16)
    args = ap.parse_args()
    import warp as wp

    wp.config.quiet = True
    import warpphys as wpp
    from warpphys.kernels.constants import KEY_SLOTS

    model, _ = wpp.load_mjcf(scene_path(args.scene), args.worlds, "cpu")
    solver = wpp.Solver(model, wpp.SolverConfig(solver=wpp.SolverType.PGS, lanes=1))
    state, control = model.state(), model.control()
    if args.perturb > 0:
        rng = np.random.default_rng(0)
        q = state.body_q.numpy()
        W, B = q.shape[:2]
        q[:, :, :3] += rng.uniform(-args.perturb, args.perturb, (W, B, 3))
        yaw = rng.uniform(-args.perturb, args.perturb, (W, B)) * 0.5
        dq = np.stack([np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw), np.cos(yaw)], -1)
        x, y, z, w = (q[..., 3 + i] for i in range(4))
        a, b, c, d = (dq[..., i] for i in range(4))
        # dq * q (Hamilton, xyzw)
        q[..., 3:] = np.stack([d * x + a * w + b * z - c * y, d * y + b * w + c * x - a * z,
                               d * z + c * w + a * y - b * x, d * w - a * x - b * y - c * z], -1)
        state.body_q.assign(q)
    a = model.arrays
    stype = a.shape_type.numpy()
    pa, pb = a.pair_a.numpy(), a.pair_b.numpy()
    names = {int(t): wpp.ShapeType(int(t)).name.lower() for t in set(stype)}
    ptype = {p: names[int(stype[pa[p]])] + "-" + names[int(stype[pb[p]])] for p in range(len(pa))}
    s = solver.scratch
    L, G = args.lanes, args.worlds // args.lanes
    stats = {}  # pair type -> [group-pair-steps with any lane active, divergent, divergent in touching, feature counts]
    for step in range(args.steps):
        solver.step(state, state, control, model.timestep)
        wp.synchronize_device("cpu")
        if step < args.steps // 2:
            continue  # the second half: the pile settling and settled
        keys = s.contact_key.numpy()
        cnt = np.minimum(s.contact_count.numpy(), keys.shape[1])
        bp = s.broad_pairs.numpy()
        bc = np.minimum(s.broad_count.numpy(), bp.shape[1])
        sig = {}
        cand = {}
        for wld in range(G * L):
            for k in keys[wld, : cnt[wld]]:
                sig.setdefault((wld, int(k) // KEY_SLOTS), set()).add(int(k) % KEY_SLOTS)
            for p in bp[wld, : bc[wld]]:
                cand[(wld, int(p))] = True
        for g in range(G):
            for p in range(len(pa)):
                cs = [cand.get((g * L + i, p), False) for i in range(L)]
                if not any(cs):
                    continue
                ss = [frozenset(sig.get((g * L + i, p), ())) for i in range(L)]
                st = stats.setdefault(ptype[p], [0, 0, 0, 0, 0])
                st[0] += 1
                div = len(set(ss)) > 1 or len(set(cs)) > 1
                st[1] += div
                touching = any(len(x) for x in ss)
                st[2] += touching
                st[3] += div and touching
                # edge-edge (box-box: feature 4 alone) in some lanes and a face manifold in others
                if ptype[p] == "box-box":
                    kinds = {("edge" if x == frozenset({4}) else "face") for x in ss if x}
                    st[4] += len(kinds) > 1
    print(f"{args.scene}, {args.worlds} worlds, lane groups of {L}, steps {args.steps // 2}-{args.steps},"
          f" perturb {args.perturb:g}")
    print()
    print("| pair type | group-pair-steps (candidate in some lane) | divergent | touching in some lane |"
          " divergent and touching | box-box: face in some lanes, edge-edge in others |")
    print("|---|---|---|---|---|---|")
    for t, (n, d, tc, dt_, fe) in sorted(stats.items()):
        print(f"| {t} | {n} | {d} ({100 * d / max(n, 1):.1f}%) | {tc} | {dt_} ({100 * dt_ / max(tc, 1):.1f}%) |"
              f" {fe} |")


if __name__ == "__main__":
    main()
