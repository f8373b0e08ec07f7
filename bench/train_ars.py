"""Augmented random search (Mania et al. 2018, the basic version with the top-b directions) of
a linear policy on a warpphys.envs task, all candidate policies rolled out in one batch.

Each iteration draws D directions delta (each a (NU, O) matrix of N(0, 1) entries) and rolls out
the policies M + nu delta and M - nu delta, plus the current M on E more worlds (the learning
curve), as 2 D + E worlds of one vector env, each until it first terminates or truncates;
then M += alpha / (b sigma_R) sum over the b best directions of (R+ - R-) delta, sigma_R the
standard deviation of those 2 b returns. Returns are Gymnasium's episode returns (the task's own
rewards, max_episode_steps included).

Run: ``python bench/train_ars.py`` (InvertedPendulum-v5; ``--png`` writes the learning curve,
needs matplotlib). Prints one line per iteration, the wall time, and the returns of the learned
policy in Gymnasium's own env (``--gymnasium-episodes``).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np


class ObsStats:
    """Running mean and standard deviation of the observations visited (ARS V2's normalization)."""

    def __init__(self, n: int):
        self.count, self.sum, self.sumsq = 0, np.zeros(n), np.zeros(n)
        self.mean, self.std = np.zeros(n), np.ones(n)

    def add(self, obs: np.ndarray, alive: np.ndarray) -> None:
        x = obs[alive].astype(np.float64)
        self.count += len(x)
        self.sum += x.sum(0)
        self.sumsq += (x * x).sum(0)

    def update(self) -> None:
        if self.count > 1:
            self.mean = self.sum / self.count
            self.std = np.sqrt(np.maximum(self.sumsq / self.count - self.mean ** 2, 1e-8))


def episode_returns(env, policies: np.ndarray, seed: int, stats: ObsStats | None = None) -> tuple[np.ndarray, int]:
    """Return of each world's first episode with its linear policy (W, NU, O) on the normalized
    observation (stats' mean and std; raw without stats); env steps run."""
    import warpphys.envs as E

    assert env.autoreset_mode == E.AutoresetMode.DISABLED
    obs, _ = env.reset(seed=seed)
    W = env.num_envs
    lo, hi = env.single_action_space.low, env.single_action_space.high
    total = np.zeros(W)
    alive = np.ones(W, bool)
    steps = 0
    mean, std = (stats.mean, stats.std) if stats is not None else (0.0, 1.0)
    while alive.any():
        if stats is not None:
            stats.add(obs, alive)
        act = np.clip(np.einsum("wao,wo->wa", policies, (obs - mean) / std), lo, hi)
        obs, rew, term, trunc, _ = env.step(act)
        total += np.where(alive, rew, 0.0)
        alive &= ~(term | trunc)
        steps += 1
    return total, steps


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="InvertedPendulum-v5")
    ap.add_argument("--iterations", type=int, default=15)
    ap.add_argument("--directions", type=int, default=16)
    ap.add_argument("--top", type=int, default=8)
    ap.add_argument("--eval-worlds", type=int, default=16)
    ap.add_argument("--step-size", type=float, default=0.5)
    ap.add_argument("--noise", type=float, default=0.5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--normalize", action="store_true", help="ARS V2: policies act on normalized observations")
    ap.add_argument("--gymnasium-episodes", type=int, default=3,
                    help="then run the learned policy this many episodes in Gymnasium's own env (0: skip)")
    ap.add_argument("--png", default=None, help="write the learning curve here (needs matplotlib)")
    args = ap.parse_args(argv)
    import warpphys.envs as E

    D, b, Ev = args.directions, args.top, args.eval_worlds
    env = E.make_vec(args.task, 2 * D + Ev, seed=args.seed, autoreset_mode=E.AutoresetMode.DISABLED,
                     backend=E.ArrayBackend.NUMPY)
    nu, no = env.single_action_space.shape[0], env.single_observation_space.shape[0]
    rng = np.random.default_rng(args.seed)
    M = np.zeros((nu, no))
    stats = ObsStats(no) if args.normalize else None
    curve, env_steps = [], 0
    t0 = time.perf_counter()
    for it in range(args.iterations):
        delta = rng.standard_normal((D, nu, no))
        pol = np.concatenate([M + args.noise * delta, M - args.noise * delta, np.repeat(M[None], Ev, 0)])
        ret, steps = episode_returns(env, pol, seed=args.seed + it, stats=stats)
        if stats is not None:
            stats.update()
        env_steps += steps * env.num_envs
        rp, rm, re = ret[:D], ret[D:2 * D], ret[2 * D:]
        curve.append((it, float(re.mean()), float(re.min()), float(re.max()), time.perf_counter() - t0))
        print(f"iter {it:3d}  return of M: mean {re.mean():7.1f}  min {re.min():7.1f}  max {re.max():7.1f}"
              f"  ({time.perf_counter() - t0:5.1f} s)", flush=True)
        top = np.argsort(-np.maximum(rp, rm))[:b]
        sigma = np.concatenate([rp[top], rm[top]]).std()
        if sigma > 0:
            M = M + args.step_size / (b * sigma) * np.einsum("d,dao->ao", rp[top] - rm[top], delta[top])
    wall = time.perf_counter() - t0
    print(f"wall {wall:.1f} s, {env_steps} env steps over {env.num_envs} worlds; final mean return"
          f" {curve[-1][1]:.1f} (max_episode_steps {env.max_episode_steps})")
    if args.gymnasium_episodes:
        # The learned policy on Gymnasium's own env (MuJoCo, the model's RK4 integrator).
        import gymnasium as gym

        g = gym.make(args.task)
        lo, hi = g.action_space.low, g.action_space.high
        rets = []
        for ep in range(args.gymnasium_episodes):
            o, _ = g.reset(seed=1000 + ep)
            total, done = 0.0, False
            while not done:
                x = (o - stats.mean) / stats.std if stats is not None else o
                o, r, te, tr, _ = g.step(np.clip(M @ x, lo, hi).astype(np.float32))
                total += r
                done = te or tr
            rets.append(round(float(total), 1))
        print(f"the policy on gymnasium.make({args.task!r}): returns {rets}")
    if args.png:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        c = np.array(curve)
        fig, ax = plt.subplots(figsize=(6, 3.5))
        ax.plot(c[:, 0], c[:, 1], label=f"mean over {Ev} worlds")
        ax.fill_between(c[:, 0], c[:, 2], c[:, 3], alpha=0.25, label="min .. max")
        ax.set_xlabel("ARS iteration")
        ax.set_ylabel("episode return")
        ax.set_title(f"ARS on warpphys.envs {args.task} ({wall:.0f} s wall)", fontsize=10)
        ax.legend(loc="lower right")
        fig.tight_layout()
        fig.savefig(args.png, dpi=90)
        print(f"wrote {args.png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
