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


#: A world with none of the paper's constants (Table I's path-loss exponent 2 made 2.7, the LoS model, the rotor).
OTHER_CONSTANTS = dict(path_loss_exponent=2.7, los_c0=9.6, los_c1=0.28, tip_speed=110.0, uav_weight=25.0)


@pytest.mark.parametrize(
    "k, mode, world",
    [
        (2, "velocity", {}),
        (8, "velocity", OTHER_CONSTANTS),
        (8, "formation", {}),
        (64, "position", {}),
        (129, "velocity", {}),
    ],
)
def test_the_fused_slot_gives_every_figure_of_numpys(k, mode, world):
    """swarm_env.fused_slot against slot_outcome's numpy path, field by field: the link figures of eqs. (3)-(13),
    the energy of eqs. (14)-(17), collisions (some UAVs placed closer than D_min), penalties and eq. (20)."""
    from swarm_env.slot import slot_outcome

    rng = np.random.default_rng(k)
    cfg = SwarmConfig(num_uavs=k, action_mode=mode, min_separation=3.0, **world)
    low, high = (np.asarray(b) for b in cfg.uav_bounds)
    pos = rng.uniform(low, high, (5, k, 3))
    pos[:, 1] = pos[:, 0] + [1.0, 0.5, 0.0]  # neighbours closer than D_min
    actions = rng.uniform(-1, 1, (5, k, 11 if mode == "formation" else 4))
    actions[0, :, :3] = 0.0  # a swarm that hovers (the formation one holds its centre)
    actions[1, :, -1] = -1.0  # nothing radiates: the gains are 0
    eve = rng.uniform([-60, -60, 0], [60, 60, 0], (5, 3))
    eve[2:] = [[-500.0, -500.0, 0.0]]  # far from the BS's side: a positive secrecy rate
    ref = slot_outcome(pos, actions, eve, cfg, observed_eve=eve)
    fast = slot_outcome(pos, actions, eve, cfg.replace(pair_kernel="numba"), observed_eve=eve)
    np.testing.assert_array_equal(fast[0], ref[0])
    one, other = ref[2], fast[2]
    for name in ("rewards", "team_reward", "uav_energy", "collisions", "out_of_area", "speed_excess", "penalty"):
        np.testing.assert_allclose(getattr(other, name), getattr(one, name), rtol=1e-12, atol=1e-12, err_msg=name)
    for name in ("gain_bs", "gain_eve", "channel_bs", "channel_eve", "rate_bs", "rate_eve", "secrecy_rate"):
        a, b = getattr(other.metrics, name), getattr(one.metrics, name)
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-300, err_msg=name)
    np.testing.assert_allclose(other.metrics.transmit_power, one.metrics.transmit_power, rtol=1e-15)
    assert one.collisions.sum() >= 2 and one.metrics.gain_bs[1] == 0.0 and one.metrics.secrecy_rate.max() > 0


def test_the_compiled_velocity_move_is_numpys_bit_for_bit():
    """swarm_env.move_kernels.velocity_move against slot.velocity_move's numpy arithmetic: diagonal commands
    clipped to V_max, moves clipped at the area's faces (and flagged), and moves inside it."""
    from swarm_env import move_kernels
    from swarm_env.slot import velocity_move

    rng = np.random.default_rng(3)
    cfg = SwarmConfig(num_uavs=9)
    low, high = (np.asarray(b) for b in cfg.uav_bounds)
    pos = rng.uniform(low, high, (2, 6, 9, 3))
    pos[0, 0, :, 0] = low[0]  # at the face, flying out of it
    pos[1, 0, :, 0] = low[0] + 1e-4  # 0.1 mm inside it, flying 0.2 mm out: flagged
    actions = rng.uniform(-1, 1, (2, 6, 9, 4))
    actions[0, 0, :, 0] = -1.0
    actions[1, 0, :, :3] = [-2e-4 / (cfg.max_speed_horizontal * cfg.slot_duration), 0.0, 0.0]
    ref_new, ref_off = velocity_move(pos, actions, cfg)
    new, off = move_kernels.velocity_move(pos, actions, cfg)
    np.testing.assert_array_equal(new, ref_new)
    np.testing.assert_array_equal(off, ref_off)
    assert ref_off[0, 0].all() and ref_off[1, 0].all() and not ref_off.all()


@pytest.mark.parametrize("world", [dict(num_uavs=2), dict(num_uavs=8), dict(num_uavs=5, num_eavesdroppers=3)])
def test_the_compiled_observations_are_numpys_bit_for_bit(world):
    """SwarmSimulator.observations ('paper' layout) compiled against numpy, over an episode's slots and resets
    (UAVs pressed against the area's faces, so the clip to [-1, 1] acts)."""
    from swarm_env.simulator import SwarmSimulator

    cfg = SwarmConfig(episode_length=6, **world)
    ref, fast = SwarmSimulator(cfg, num_envs=3), SwarmSimulator(cfg.replace(pair_kernel="numba"), num_envs=3)
    for sim in (ref, fast):
        for i in range(3):
            sim.reset(i, 7 + i)
    acts = np.random.default_rng(0).uniform(-1, 1, (6, 3, cfg.num_uavs, 4))
    acts[:, 0, :, :3] = 1.0
    for a in acts:
        np.testing.assert_array_equal(fast.observations(), ref.observations())
        ref.step(a)
        fast.step(a)
    assert np.abs(ref.observations()).max() == 1.0


@pytest.mark.parametrize(
    "world, kwargs",
    [
        (dict(), dict(position_error=True)),
        (dict(), dict(phase_error=True)),
        (dict(), dict(difference_rewards=True)),
        (dict(action_mode="formation", num_eavesdroppers=2, formation_phases="every"), dict()),
        (dict(propagation="spherical"), dict()),
    ],
)
def test_the_worlds_the_compiled_slot_leaves_to_numpy_give_numpys_figures(world, kwargs):
    """With pair_kernel='numba', a slot with position or phase errors, difference rewards, a phase channel per
    eavesdropper or spherical waves takes the numpy path after the move (fused_slot.applies): every figure, the
    difference rewards and secrecy gains included, is numpy's."""
    from swarm_env.slot import action_dim, slot_outcome

    cfg = SwarmConfig(num_uavs=6, min_separation=3.0, **world)
    rng = np.random.default_rng(11)
    low, high = (np.asarray(b) for b in cfg.uav_bounds)
    pos = rng.uniform(low, high, (4, 6, 3))
    actions = rng.uniform(-1, 1, (4, 6, action_dim(cfg)))
    e = cfg.num_eavesdroppers
    eve = rng.uniform([-300, -300, 0], [300, 300, 0], (4, 3) if e == 1 else (4, e, 3))
    args = dict(difference_rewards=kwargs.get("difference_rewards", False), observed_eve=eve)
    if kwargs.get("position_error"):
        args["position_error"] = rng.normal(0.0, 0.01, (4, 6, 3))
    if kwargs.get("phase_error"):
        args["phase_error"] = rng.normal(0.0, 0.2, (4, 6))
    ref = slot_outcome(pos, actions, eve, cfg, **args)
    fast = slot_outcome(pos, actions, eve, cfg.replace(pair_kernel="numba"), **args)
    np.testing.assert_allclose(fast[0], ref[0], rtol=0, atol=1e-12)
    for name in ("rewards", "team_reward", "uav_energy", "collisions", "penalty", "difference_rewards", "secrecy_gain"):
        a, b = getattr(fast[2], name), getattr(ref[2], name)
        assert (a is None) == (b is None), name
        if a is not None:
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12, err_msg=name)
    np.testing.assert_allclose(fast[2].metrics.secrecy_rate, ref[2].metrics.secrecy_rate, rtol=1e-12, atol=1e-12)
    assert (ref[2].difference_rewards is not None) == bool(kwargs.get("difference_rewards"))
