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


@pytest.mark.parametrize("k", [1, 2, 7, 9, 64, 300])
def test_the_fused_formation_move_matches_numpys(k):
    """swarm_env.move_kernels against slot.formation_move's numpy arithmetic: snapped and unsnapped offsets, a
    formation wider than the area (clipped), one shifted back inside it, and moves past the speed bounds."""
    from swarm_env.slot import formation_move

    rng = np.random.default_rng(k)
    cfg = SwarmConfig(num_uavs=k, action_mode="formation")
    low, high = (np.asarray(b) for b in cfg.uav_bounds)
    pos = rng.uniform(low, high, (3, 4, k, 3))
    actions = rng.uniform(-1, 1, (3, 4, k, 11))
    actions[0, :, :, 3:6] = (pos[0] - pos[0].mean(axis=-2, keepdims=True)) / (high - low)  # every axis snaps
    actions[1, :, :, 3:6] *= 0.05  # a small formation near the centre, shifted back inside as a whole
    eve = rng.uniform([-60, -60, 0], [60, 60, 0], (3, 4, 3))
    ref_new, ref_out = formation_move(pos, actions, eve, cfg)
    new, out = formation_move(pos, actions, eve, cfg.replace(pair_kernel="numba"))
    assert new.shape == ref_new.shape and out.shape == ref_out.shape == (3, 4, k)
    np.testing.assert_allclose(new, ref_new, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(out, ref_out)
    assert ref_out.any() and not ref_out.all()  # both branches of the area's edge were taken


@pytest.mark.parametrize("n", [1, 7, 8, 9, 16, 127, 128, 129, 300, 1000, 4099])
def test_the_move_kernels_sum_is_numpys_pairwise_sum(n):
    """The phase channel's circular mean adds its K sines as numpy's sum(-1) does: bit for bit."""
    from swarm_env import move_kernels

    x = np.random.default_rng(n).normal(size=n) * 10.0 ** np.random.default_rng(n + 1).integers(-8, 8, n)
    assert move_kernels._pairwise_sum(x, 0, n) == np.sum(x)
