"""Batched environments sharded over processes and machines with Ray (the ``ray`` extra).

``ray_vec(env_id, num_envs, num_shards, seed=None, **kwargs)`` splits ``num_envs`` worlds into
``num_shards`` contiguous shards (sizes differing by at most one) and starts one Ray actor per
shard. Each actor builds its own ``warpphys.envs.make_vec`` env (model, solver, buffers) in its
own process, for its worlds only, with ``world_offset`` = the global index of its first world;
nothing of the engine crosses a process boundary. ``reset`` / ``step`` send each actor its rows
of the actions and gather numpy arrays (observations, rewards, terminated, truncated, the
``infos`` columns), concatenated in world order.

Determinism: a shard's world w draws its reset noise and its ``randomize`` factors from
(seed, world_offset + w), and a world's trajectory does not depend on which other worlds step
with it (warpphys.envs), so the same seed and actions give bitwise the observations of one
process stepping all ``num_envs`` worlds (tests/test_distributed.py).

Ray is imported when ``ray_vec`` is called; ``ray.init`` is the caller's (``ray.init()`` for a
local cluster, ``ray.init(address="auto")`` on a node of a running cluster); without it Ray
starts a local one on first use.
"""

from __future__ import annotations

import numpy as np

from .errors import WarpphysError


class _Shard:
    """One Ray actor's worlds: a VecEnv with numpy outputs (copied out of the env's buffers,
    which the next step overwrites)."""

    def __init__(self, env_id: str, num_envs: int, world_offset: int, device: str, threads: int | None,
                 kwargs: dict):
        import warpphys.envs as E
        from warpphys.solver import SolverConfig
        from warpphys.types import SolverType

        kwargs = dict(kwargs)
        if "solver_config" not in kwargs:
            # The actor's CPUs, not the machine's: actors sharing a node do not oversubscribe it.
            kwargs["solver_config"] = SolverConfig(solver=SolverType.REDUCED, threads=threads)
        self.env = E.make_vec(env_id, num_envs, device=device, world_offset=world_offset,
                              backend=E.ArrayBackend.NUMPY, **kwargs)

    def spaces(self):
        e = self.env
        return e.single_observation_space, e.single_action_space, e.dt, e.metadata

    def reset(self, seed, options):
        obs, infos = self.env.reset(seed=seed, options=options)
        return obs.copy(), infos

    def step(self, actions):
        obs, rew, term, trunc, infos = self.env.step(actions)
        return (obs.copy(), rew.copy(), term.copy(), trunc.copy(),
                {k: np.array(v, copy=True) for k, v in infos.items()})

    def randomize(self, kwargs):
        self.env.randomize(**kwargs)
        return self.env.randomization

    def close(self):
        self.env.close()
        return True


def shard_bounds(num_envs: int, num_shards: int) -> list:
    """[(first world, count)] of each shard: contiguous, sizes differing by at most one."""
    base, extra = divmod(num_envs, num_shards)
    out, start = [], 0
    for k in range(num_shards):
        n = base + (1 if k < extra else 0)
        out.append((start, n))
        start += n
    return out


class RayVecEnv:
    """``num_envs`` worlds of a ``warpphys.envs`` task on ``num_shards`` Ray actors (module doc).

    The VecEnv interface with numpy arrays: ``reset(seed=, options=)`` (``options["reset_mask"]``
    a (W,) bool array, split over the shards), ``step(actions)`` with (W, NU) actions, returning
    (obs (W, O), rewards (W,), terminated, truncated, infos of (W,) columns); ``randomize(**kw)``
    as ``VecEnv.randomize`` (each shard draws its worlds' factors by global index);
    ``single_observation_space``, ``single_action_space``, ``dt``, ``metadata``, ``shards``
    ([(first world, count)]), ``actors``; ``close()`` ends the actors."""

    def __init__(self, env_id: str, num_envs: int, num_shards: int, seed=None, device: str = "cpu",
                 num_cpus_per_shard: float = 1, **kwargs):
        try:
            import ray
        except ImportError:
            raise WarpphysError("warpphys.distributed needs ray (pip install 'warpphys[ray]')") from None
        if not (isinstance(num_envs, (int, np.integer)) and num_envs >= 1):
            raise WarpphysError(f"{env_id}: num_envs must be an int >= 1, got {num_envs!r}")
        if not (isinstance(num_shards, (int, np.integer)) and 1 <= num_shards <= num_envs):
            raise WarpphysError(f"{env_id}: num_shards must be an int in [1, num_envs={num_envs}], got {num_shards!r}")
        if "world_offset" in kwargs or "backend" in kwargs:
            raise WarpphysError(f"{env_id}: ray_vec sets world_offset and backend (numpy) itself")
        self._ray = ray
        self.env_id = env_id
        self.num_envs = int(num_envs)
        self.shards = shard_bounds(self.num_envs, int(num_shards))
        threads = max(1, int(num_cpus_per_shard)) if num_cpus_per_shard >= 1 else 1
        actor = ray.remote(num_cpus=num_cpus_per_shard)(_Shard)
        self.actors = [actor.remote(env_id, n, start, device, threads, kwargs) for start, n in self.shards]
        obs_space, act_space, self.dt, self.metadata = ray.get(self.actors[0].spaces.remote())
        self.single_observation_space, self.single_action_space = obs_space, act_space
        self._seed = seed
        self.closed = False

    def _split(self, a: np.ndarray, name: str):
        a = np.asarray(a)
        if a.shape[:1] != (self.num_envs,):
            raise WarpphysError(f"{self.env_id}: {name} must have {self.num_envs} rows, got shape {a.shape}")
        return [a[s:s + n] for s, n in self.shards]

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Reset every world (or the masked ones); returns (obs (W, O), {})."""
        if seed is None and self._seed is not None:
            seed, self._seed = self._seed, None
        options = dict(options or {})
        per = [dict(options) for _ in self.shards]
        if "reset_mask" in options:
            for o, part in zip(per, self._split(options["reset_mask"], "options['reset_mask']")):
                o["reset_mask"] = np.ascontiguousarray(part)
        out = self._ray.get([a.reset.remote(seed, o) for a, o in zip(self.actors, per)])
        return np.concatenate([o for o, _ in out]), {}

    def step(self, actions):
        """Step every shard with its rows of ``actions`` (W, NU); returns the concatenated batch."""
        parts = self._split(actions, "actions")
        out = self._ray.get([a.step.remote(np.ascontiguousarray(p)) for a, p in zip(self.actors, parts)])
        infos = {k: np.concatenate([o[4][k] for o in out]) for k in out[0][4]}
        return tuple(np.concatenate([o[k] for o in out]) for k in range(4)) + (infos,)

    def randomize(self, **kwargs) -> dict:
        """``VecEnv.randomize`` on every shard (``mask`` (W,) split over them); returns the
        concatenated ``randomization`` factors."""
        per = [dict(kwargs) for _ in self.shards]
        if kwargs.get("mask") is not None:
            for o, part in zip(per, self._split(kwargs["mask"], "mask")):
                o["mask"] = np.ascontiguousarray(part)
        out = self._ray.get([a.randomize.remote(o) for a, o in zip(self.actors, per)])
        return {k: np.concatenate([o[k] for o in out]) for k in out[0]}

    def close(self) -> None:
        if not self.closed:
            for a in self.actors:
                self._ray.kill(a)
            self.closed = True


def ray_vec(env_id: str, num_envs: int, num_shards: int, seed: int | None = None, **kwargs) -> RayVecEnv:
    """``num_envs`` worlds of ``env_id`` (a ``warpphys.envs.TASKS`` task) on ``num_shards`` Ray
    actors; ``seed`` seeds the first reset; other keyword arguments as ``make_vec``'s (``device``,
    the task's Gymnasium ones, ``solver_config``; ``num_cpus_per_shard``: each actor's Ray CPU
    reservation and solver threads, default 1)."""
    return RayVecEnv(env_id, num_envs, num_shards, seed=seed, **kwargs)
