"""The numba pair kernels (``SwarmConfig(pair_kernel="numba")``) against the numpy reference: the radiation
integral to 1e-12 relative, the collision counts exactly (against a brute-force count), and whole episodes."""

import numpy as np
import pytest

from swarm_env import SwarmConfig
from swarm_env import physics as P
from swarm_env.vector import SwarmVectorEnv

kernels = pytest.importorskip("swarm_env.pair_kernels")
if not kernels.available():
    pytest.skip("numba is not installed (pip install 'swarmcb[fast]')", allow_module_level=True)


@pytest.mark.parametrize("k", [1, 2, 3, 8, 33, 64])
def test_radiation_integral_matches_numpy(k):
    rng = np.random.default_rng(k)
    pos = rng.uniform([0, 0, 100], [40, 40, 120], (2, 5, k, 3))
    if k >= 3:
        pos[0, 0, 1] = pos[0, 0, 0]  # two UAVs at one point: sinc(0) = 1
    w = rng.uniform(0, 1, (2, 5, k))
    steer = P.unit_vector(np.array([250.0, 250.0, 10.0]) - P.array_centre(pos))
    ref = P.radiation_integral(pos, w, steer, SwarmConfig(num_uavs=k))
    fast = P.radiation_integral(pos, w, steer, SwarmConfig(num_uavs=k, pair_kernel="numba"))
    assert fast.shape == ref.shape == (2, 5)
    np.testing.assert_allclose(fast, ref, rtol=1e-12, atol=0)


def test_a_swarm_kilometres_wide_takes_libms_sine_and_still_matches():
    """Pairs 5 km apart have c_p d above FAST_SIN_LIMIT: the kernel's fallback path."""
    rng = np.random.default_rng(2)
    pos = rng.uniform([0, 0, 100], [5000, 5000, 120], (3, 6, 3))
    w = rng.uniform(0, 1, (3, 6))
    cfg = SwarmConfig(num_uavs=6)
    assert cfg.phase_constant * P.pairwise_distances(pos).max() > kernels.FAST_SIN_LIMIT
    steer = P.unit_vector(np.array([250.0, 250.0, 10.0]) - P.array_centre(pos))
    ref = P.radiation_integral(pos, w, steer, cfg)
    fast = P.radiation_integral(pos, w, steer, cfg.replace(pair_kernel="numba"))
    np.testing.assert_allclose(fast, ref, rtol=1e-12, atol=0)


def test_the_kernels_sine_is_within_an_ulp_of_numpys():
    x = np.concatenate([np.random.default_rng(0).uniform(-1e5, 1e5, 200_000), np.arange(-50, 50) * np.pi / 2])
    x = np.concatenate([x, [0.0, 1e-300, 5e-9, 2e5, -3e6]])  # tiny arguments and the libm fallback
    error = np.abs(kernels.sines(x) - np.sin(x))
    assert error.max() <= 4.5e-16, (x[np.argmax(error)], error.max())  # two ulps of 1


def test_close_neighbours_is_the_brute_force_count():
    rng = np.random.default_rng(0)
    pos = rng.uniform(0, 2.0, (4, 7, 3))
    pos[0, 1] = pos[0, 0] + [0.5, 0.0, 0.0]  # exactly at the threshold: not closer
    counts = kernels.close_neighbours(pos, 0.5)
    for b in range(4):
        for k in range(7):
            brute = sum(np.linalg.norm(pos[b, k] - pos[b, m]) < 0.5 for m in range(7) if m != k)
            assert counts[b, k] == brute


@pytest.mark.parametrize(
    "world",
    [
        dict(action_mode="velocity"),
        dict(action_mode="formation", observation="phase"),
        dict(action_mode="position", num_eavesdroppers=3, position_error_std_m=0.01, phase_error_std_rad=0.1),
        dict(action_mode="velocity", propagation="spherical", min_separation=4.0),
    ],
)
def test_episodes_match_numpy(world):
    cfg = SwarmConfig(num_uavs=6, episode_length=15, **world)
    ref, fast = (SwarmVectorEnv(c, num_envs=4) for c in (cfg, cfg.replace(pair_kernel="numba")))
    o1, _ = ref.reset(seed=5)
    o2, _ = fast.reset(seed=5)
    acts = np.random.default_rng(1).uniform(-1, 1, (15,) + ref.action_space.shape).astype(np.float32)
    collided = 0.0
    for a in acts:
        o1, r1, _, _, i1 = ref.step(a)
        o2, r2, _, _, i2 = fast.step(a)
        np.testing.assert_allclose(o2, o1, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(r2, r1, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(i2["collisions"], i1["collisions"])
        collided += i1["collisions"].sum()
    if world.get("min_separation"):
        assert collided > 0  # the collision count was exercised


def test_the_config_names_the_field_and_its_choices():
    with pytest.raises(ValueError, match="pair_kernel must be one of"):
        SwarmConfig(pair_kernel="cuda")
