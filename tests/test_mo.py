"""The multi-objective envs against the standards' own checks (MOMAland's api_test, MO-Gymnasium's wrappers)
and against independent truths: the scalar env's eq. (20), the hovering swarm's energy unit, a lone UAV's
counterfactual and hand-weighted sums."""

import gymnasium as gym
import numpy as np
import pytest

import swarm_env  # noqa: F401  (registers the envs)
from swarm_env import FlatSwarmEnv, SharedRewardWrapper, SwarmConfig, parallel_env
from swarm_env.mo import MOFlatSwarmEnv, MOSwarmVectorEnv
from swarm_env.objectives import OBJECTIVES, linear_weights

momaland = pytest.importorskip("momaland")
mo_gym = pytest.importorskip("mo_gymnasium")
from mo_gymnasium.wrappers import LinearReward, MOClipReward, MONormalizeReward, MORecordEpisodeStatistics  # noqa: E402
from mo_gymnasium.wrappers.vector import MOSyncVectorEnv  # noqa: E402
from momaland.test.api_test import api_test  # noqa: E402
from pettingzoo.test import parallel_api_test, parallel_seed_test  # noqa: E402

from swarm_env import mo_swarmcb_v0  # noqa: E402

# Distinct weights and penalties, so that an objective in the wrong slot or a weight put inside the vector fails.
WEIGHTED = dict(
    num_uavs=4,
    episode_length=10,
    secrecy_weight=0.7,
    energy_weight=2.5,
    collision_penalty=3.0,
    out_of_area_penalty=0.4,
    speed_penalty=1.7,
)


def _actions(n, shape, seed):
    return np.random.default_rng(seed).uniform(-1.2, 1.2, (n,) + shape).astype(np.float32)


def test_objectives_are_named_in_the_documented_order():
    assert OBJECTIVES == ("secrecy_rate", "neg_energy", "neg_penalty")
    assert gym.make("SwarmCB-MO-Flat-v0").unwrapped.reward_dim == 3


@pytest.mark.parametrize("mode", ["velocity", "position", "formation"])
def test_linear_reward_with_the_config_weights_is_eq_20(mode):
    """MO-Gymnasium's LinearReward with (w1, w2, 1) pays the scalar env's team reward, to float32 precision."""
    cfg = SwarmConfig(**WEIGHTED, action_mode=mode)
    mo = LinearReward(gym.make("SwarmCB-MO-Flat-v0", config=cfg), weight=linear_weights(cfg))
    scalar = FlatSwarmEnv(cfg)
    mo.reset(seed=3)
    scalar.reset(seed=3)
    penalties = 0.0
    for a in _actions(cfg.episode_length, scalar.action_space.shape, seed=1):
        _, r_mo, _, _, info_mo = mo.step(a)
        _, r, _, _, info = scalar.step(a)
        assert r_mo == pytest.approx(r, abs=1e-6 * max(1.0, abs(r)))
        penalties += info["penalty"]
    assert penalties > 0  # the penalty objective was exercised


def test_vector_entries_are_the_secrecy_the_energy_unit_and_the_penalty():
    """Hovering (velocity 0) costs exactly one swarm-hover unit; the secrecy and penalty entries are the
    slot's figures, unweighted."""
    cfg = SwarmConfig(**WEIGHTED)
    env = MOFlatSwarmEnv(cfg)
    env.reset(seed=5)
    hover = np.tile([0.0, 0.0, 0.0, 0.6], cfg.num_uavs).astype(np.float32)
    _, vec, _, _, info = env.step(hover)
    assert vec.dtype == np.float32 and vec.shape == (3,)
    assert vec[1] == pytest.approx(-1.0, abs=1e-6)
    assert vec[0] == pytest.approx(info["secrecy_rate"], rel=1e-6)
    assert vec[2] == pytest.approx(-info["penalty"], rel=1e-6)
    # w1 R - w2 * 1 - r_P, worked by hand from the entries
    assert info["team_reward"] == pytest.approx(0.7 * info["secrecy_rate"] - 2.5 - info["penalty"], rel=1e-9)


def test_mo_vector_env_is_separate_mo_envs_and_pays_zero_on_reset():
    cfg = SwarmConfig(**WEIGHTED, action_mode="formation")
    vec = gym.make_vec("SwarmCB-MO-Flat-v0", num_envs=3, config=cfg)
    assert isinstance(vec, MOSwarmVectorEnv) and vec.reward_space.shape == (3,)
    singles = [MOFlatSwarmEnv(cfg) for _ in range(3)]
    vec.reset(seed=20)
    for i, e in enumerate(singles):
        e.reset(seed=20 + i)
    acts = _actions(cfg.episode_length + 1, (3,) + singles[0].action_space.shape, seed=2)
    for t, a in enumerate(acts):
        _, r, _, trunc, infos = vec.step(a)
        assert r.shape == (3, 3) and r.dtype == np.float32
        if t == cfg.episode_length:  # NEXT_STEP autoreset: the step after the last resets and pays nothing
            np.testing.assert_array_equal(r, 0.0)
            continue
        for i, e in enumerate(singles):
            np.testing.assert_array_equal(r[i], e.step(a[i])[1])
        np.testing.assert_array_equal(infos["objectives"], r)
        assert trunc.all() == (t == cfg.episode_length - 1)


def test_mo_gymnasium_wrappers_run_and_sum_the_vector():
    cfg = SwarmConfig(num_uavs=4, episode_length=8)
    env = MORecordEpisodeStatistics(gym.make("SwarmCB-MO-Flat-v0", config=cfg), gamma=1.0)
    env.reset(seed=0)
    total = np.zeros(3)
    for a in _actions(cfg.episode_length, env.action_space.shape, seed=3):
        _, r, _, trunc, info = env.step(a)
        total += r
    assert trunc and info["episode"]["r"].shape == (3,)
    np.testing.assert_allclose(info["episode"]["r"], total, rtol=1e-5)
    for wrapped in (
        MONormalizeReward(gym.make("SwarmCB-MO-Flat-v0", config=cfg), idx=0),
        MOClipReward(gym.make("SwarmCB-MO-Flat-v0", config=cfg), idx=1, min_r=-0.5, max_r=0.0),
    ):
        wrapped.reset(seed=1)
        r = wrapped.step(wrapped.action_space.sample())[1]
        assert r.shape == (3,) and np.all(np.isfinite(r))
    sync = MOSyncVectorEnv([lambda: gym.make("SwarmCB-MO-Flat-v0", config=cfg) for _ in range(2)])
    sync.reset(seed=4)
    r = sync.step(sync.action_space.sample())[1]
    assert r.shape == (2, 3)


@pytest.mark.parametrize("reward", ["shared", "difference"])
def test_momaland_api_test_passes(reward):
    api_test(mo_swarmcb_v0.env(reward=reward, num_uavs=3, action_mode="formation", max_cycles=30), num_cycles=60)


def test_mo_parallel_env_passes_pettingzoo_parallel_and_seed_tests():
    parallel_api_test(mo_swarmcb_v0.parallel_env(num_uavs=3, max_cycles=30), num_cycles=60)
    parallel_seed_test(lambda: mo_swarmcb_v0.parallel_env(num_uavs=3, max_cycles=30))
    env = mo_swarmcb_v0.parallel_env()
    assert isinstance(env, momaland.utils.env.MOParallelEnv)
    assert env.reward_space("uav_0") is env.reward_spaces["uav_0"]


@pytest.mark.parametrize("reward", ["shared", "difference"])
def test_mo_parallel_rewards_scalarise_to_the_scalar_envs(reward):
    cfg = SwarmConfig(**WEIGHTED)
    mo = mo_swarmcb_v0.parallel_env(config=cfg, reward=reward)
    scalar = SharedRewardWrapper(parallel_env(config=cfg), mode=reward)
    mo.reset(seed=9)
    scalar.reset(seed=9)
    w = linear_weights(cfg)
    for a in _actions(cfg.episode_length, (cfg.num_uavs, 4), seed=6):
        joint = {f"uav_{k}": a[k] for k in range(cfg.num_uavs)}
        _, r_mo, _, _, _ = mo.step(joint)
        _, r, _, _, _ = scalar.step(joint)
        assert set(r_mo) == set(r)
        for agent in r:
            assert r_mo[agent].dtype == np.float32
            assert float(w @ r_mo[agent]) == pytest.approx(r[agent], abs=1e-5 * max(1.0, abs(r[agent])))


def test_a_lone_uavs_secrecy_gain_is_the_whole_secrecy_rate():
    """With K = 1, silencing the only UAV leaves no array: its counterfactual gain is R_SE itself."""
    env = mo_swarmcb_v0.parallel_env(num_uavs=1, reward="difference")
    env.reset(seed=2)
    for a in _actions(5, (4,), seed=7):
        _, r, _, _, infos = env.step({"uav_0": a})
        assert r["uav_0"][0] == pytest.approx(infos["uav_0"]["secrecy_rate"], rel=1e-6, abs=1e-7)


def test_bad_reward_mode_and_unknown_agent_are_named():
    with pytest.raises(ValueError, match="reward must be one of"):
        mo_swarmcb_v0.parallel_env(reward="team")
    with pytest.raises(ValueError, match="uav_9"):
        mo_swarmcb_v0.parallel_env(num_uavs=3).reward_space("uav_9")


@pytest.mark.parametrize("reward", ["shared", "difference"])
def test_reward_spaces_bound_what_the_objectives_can_be_and_hold_every_reward(reward):
    """Secrecy >= 0 for the swarm (a UAV's secrecy gain may be negative), energy and penalty never positive."""
    env = mo_swarmcb_v0.parallel_env(num_uavs=4, reward=reward, max_cycles=30)
    space = env.reward_space("uav_0")
    low_secrecy = 0.0 if reward == "shared" else -np.inf
    np.testing.assert_array_equal(space.low, [low_secrecy, -np.inf, -np.inf])
    np.testing.assert_array_equal(space.high, [np.inf, 0.0, 0.0])
    env.reset(seed=4)
    for a in _actions(30, (4, 4), seed=8):
        _, rewards, _, _, _ = env.step({f"uav_{k}": a[k] for k in range(4)})
        assert all(space.contains(r) for r in rewards.values())
    flat = gym.make("SwarmCB-MO-Flat-v0").unwrapped.reward_space
    np.testing.assert_array_equal(flat.low, [0.0, -np.inf, -np.inf])
    np.testing.assert_array_equal(flat.high, [np.inf, 0.0, 0.0])


def test_objective_helpers_name_what_is_missing():
    from swarm_env.objectives import difference_objectives, reward_bounds
    from swarm_env.simulator import SwarmSimulator

    with pytest.raises(ValueError, match="mode must be 'shared' or 'difference', got 'team'"):
        reward_bounds("team")
    sim = SwarmSimulator(SwarmConfig(num_uavs=3), 1)
    sim.reset(0, 1)
    outcome = sim.step(np.zeros((1, 3, 4)))
    with pytest.raises(ValueError, match="difference_rewards=True"):
        difference_objectives(outcome, sim.config)


def test_mo_envs_pass_their_options_on_and_declare_float32_vector_spaces():
    """What the MO envs hand to the scalar envs they extend (mutation testing found these unchecked)."""
    from gymnasium.vector import AutoresetMode

    flat = MOFlatSwarmEnv(num_uavs=3, render_mode="rgb_array")
    assert flat.config.num_uavs == 3 and flat.render_mode == "rgb_array"
    vec = MOSwarmVectorEnv(num_uavs=3, autoreset_mode="SameStep")
    assert vec.num_envs == 1 and MOSwarmVectorEnv(num_envs=2).num_envs == 2
    assert vec.config.num_uavs == 3 and vec.autoreset_mode == AutoresetMode.SAME_STEP
    assert vec.reward_dim == flat.reward_dim == 3
    par = mo_swarmcb_v0.parallel_env(num_uavs=3, render_mode="rgb_array")
    assert par.render_mode == par.swarm.render_mode == "rgb_array" and par.objectives == OBJECTIVES
    assert par.observation_spaces == par.swarm.observation_spaces and par.action_spaces == par.swarm.action_spaces
    assert par.state_space is par.swarm.state_space
    for space in (flat.reward_space, vec.reward_space, par.reward_space("uav_1")):
        assert space.shape == (3,) and space.dtype == np.float32
    vec.reset(seed=2)
    flat.reset(seed=2)
    a = _actions(1, flat.action_space.shape, seed=9)[0]
    _, r, _, _, infos = vec.step(a[None])
    _, r_flat, _, _, info = flat.step(a)
    assert infos["team_reward"][0] == info["team_reward"] and infos["secrecy_rate"][0] == info["secrecy_rate"]
    assert infos["objectives"].dtype == np.float32
    vec.reset(seed=3)
    assert vec._infos(None)["objectives"].dtype == np.float32
