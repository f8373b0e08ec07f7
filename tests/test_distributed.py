"""warpphys.distributed on a local Ray cluster (2 CPUs): sharded rollouts reproduce one
process bitwise (world seeds by global index), with an uneven split, autoresets, masked
resets and randomization."""

import numpy as np
import pytest

ray = pytest.importorskip("ray")
pytest.importorskip("gymnasium")
pytest.importorskip("imageio")

import warpphys.envs as E
from warpphys.distributed import ray_vec, shard_bounds
from warpphys.errors import WarpphysError


@pytest.fixture(scope="module")
def cluster():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, ignore_reinit_error=True)
    yield
    ray.shutdown()


def test_shard_bounds():
    assert shard_bounds(7, 2) == [(0, 4), (4, 3)]
    assert shard_bounds(6, 3) == [(0, 2), (2, 2), (4, 2)]


def test_two_shards_equal_one_process_bitwise(cluster):
    n, steps = 7, 30
    rng = np.random.default_rng(0)
    actions = rng.uniform(-3, 3, (steps, n, 1)).astype(np.float32)  # terminations and autoresets
    one = E.make_vec("InvertedPendulum-v5", n, seed=5, backend=E.ArrayBackend.NUMPY)
    sharded = ray_vec("InvertedPendulum-v5", n, 2, seed=5)
    try:
        assert sharded.shards == [(0, 4), (4, 3)]
        assert sharded.single_observation_space.shape == (4,)
        f1 = sharded.randomize(seed=2, mass_scale=(0.8, 1.2), friction_scale=(0.5, 1.5))
        one.randomize(seed=2, mass_scale=(0.8, 1.2), friction_scale=(0.5, 1.5))
        np.testing.assert_array_equal(f1["mass"], one.randomization["mass"])  # drawn by global index
        o1, _ = one.reset()
        o2, _ = sharded.reset()
        np.testing.assert_array_equal(o1, o2)
        done = 0
        for a in actions:
            r1 = one.step(a)
            r2 = sharded.step(a)
            for x, y in zip(r1[:4], r2[:4]):
                np.testing.assert_array_equal(x, y)
            np.testing.assert_array_equal(r1[4]["reward_survive"], r2[4]["reward_survive"])
            done += int(r1[2].sum())
        assert done > 0, "the rollout should include terminations (autoresets)"
        mask = np.array([True, False, False, False, False, True, False])
        o1, _ = one.reset(options={"reset_mask": mask})
        o2, _ = sharded.reset(options={"reset_mask": mask})
        np.testing.assert_array_equal(o1, o2)
        with pytest.raises(WarpphysError, match="actions must have 7 rows"):
            sharded.step(np.zeros((6, 1), np.float32))
    finally:
        sharded.close()
