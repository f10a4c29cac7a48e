"""The env's dynamics, rewards, infos, seeding and error handling."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from truths import level_power_by_hand

from swarm_env import FlatSwarmEnv, SharedRewardWrapper, SwarmConfig, parallel_env
from swarm_env import physics as P
from swarm_env.simulator import INFO_KEYS


def actions_for(env, value):
    return {a: np.asarray(value, dtype=np.float32) for a in env.agents}


def test_reset_is_seeded_and_respects_min_separation():
    env = parallel_env(num_uavs=16, min_separation=3.0)
    o1, _ = env.reset(seed=11)
    pos1 = env.joint_state()[0]
    d = P.pairwise_distances(pos1)[~np.eye(16, dtype=bool)]
    assert d.min() >= 3.0
    o2, _ = env.reset(seed=11)
    assert all(np.array_equal(o1[a], o2[a]) for a in o1)
    o3, _ = env.reset(seed=12)
    assert not np.array_equal(o1["uav_0"], o3["uav_0"])


def test_observation_layout():
    cfg = SwarmConfig(num_uavs=3)
    env = parallel_env(config=cfg)
    obs, _ = env.reset(seed=0)
    pos, w, eve = env.joint_state()
    span = np.array([40.0, 40.0, 20.0])
    low = np.array([0.0, 0.0, 100.0])
    o = obs["uav_1"]
    assert o.shape == (4 * 3 + 6,)
    np.testing.assert_allclose(o[:3], 2 * (pos[1] - low) / span - 1, atol=1e-6)
    assert o[3] == pytest.approx(w[1], abs=1e-6)
    np.testing.assert_allclose(o[4:7], (pos[0] - pos[1]) / span, atol=1e-6)
    np.testing.assert_allclose(o[7:10], (pos[2] - pos[1]) / span, atol=1e-6)
    np.testing.assert_allclose(o[10:12], [w[0], w[2]], atol=1e-6)
    np.testing.assert_allclose(o[12:14], (eve[:2] - pos[1, :2]) / 240.0, atol=1e-6)
    bs_dir = np.array(cfg.bs_position) - pos[1]
    np.testing.assert_allclose(o[14:17], bs_dir / np.linalg.norm(bs_dir), atol=1e-6)
    assert o[17] == 0.0
    s = env.state()
    np.testing.assert_allclose(s[:9], (2 * (pos - low) / span - 1).ravel(), atol=1e-6)
    np.testing.assert_allclose(s[9:], 2 * (eve[:2] + 200) / 440 - 1, atol=1e-6)


def test_velocity_mode_moves_and_clips_the_horizontal_speed():
    env = parallel_env(num_uavs=2, area_x=(0, 400), area_y=(0, 400))
    env.reset(seed=1)
    before = env.joint_state()[0]
    _, _, _, _, infos = env.step(actions_for(env, [1.0, 1.0, 0.0, 1.0]))
    after, weights, _ = env.joint_state()
    moved = after - before
    np.testing.assert_allclose(np.linalg.norm(moved[:, :2], axis=1), 20.0)  # not 20 * sqrt(2)
    np.testing.assert_allclose(moved[:, 0], moved[:, 1])
    np.testing.assert_allclose(weights, 1.0)
    assert infos["uav_0"]["uav_energy_j"] == pytest.approx(level_power_by_hand(20.0), rel=1e-10)  # eq. (14) by hand


def test_leaving_the_area_is_clipped_and_penalised():
    env = parallel_env(num_uavs=2)
    env.reset(seed=2)
    _, rewards, _, _, infos = env.step(actions_for(env, [0.0, 0.0, 1.0, 0.0]))
    for _ in range(3):  # climb 10 m/s into the 120 m ceiling
        _, rewards, _, _, infos = env.step(actions_for(env, [0.0, 0.0, 1.0, 0.0]))
    pos = env.joint_state()[0]
    np.testing.assert_allclose(pos[:, 2], 120.0)
    assert infos["uav_0"]["uav_out_of_area"] == 1.0 and infos["uav_0"]["out_of_area"] == 2.0
    hover = env.config.hover_power
    assert infos["uav_0"]["uav_energy_j"] == pytest.approx(hover)  # clipped: no actual climb
    assert rewards["uav_0"] == pytest.approx(-hover / env.config.energy_scale - 1.0)


def test_position_mode_reaches_target_and_penalises_speed_and_collisions():
    env = parallel_env(num_uavs=2, action_mode="position")
    env.reset(seed=3)
    before = env.joint_state()[0]
    _, rewards, _, _, infos = env.step(actions_for(env, [0.0, 0.0, 0.0, 1.0]))
    after = env.joint_state()[0]
    np.testing.assert_allclose(after, [[20.0, 20.0, 110.0]] * 2)
    speed = np.linalg.norm(after - before, axis=1)
    assert infos["uav_0"]["collisions"] == 1.0 and infos["uav_0"]["uav_collisions"] == 1.0
    flown = after - before
    excess = max(np.linalg.norm(flown[0, :2]) / 20 - 1, 0) + max(abs(flown[0, 2]) / 10 - 1, 0)
    assert infos["uav_0"]["uav_speed_excess"] == pytest.approx(excess)
    climb = 19.6 * max(flown[0, 2], 0.0)  # eq. (16)
    energy = level_power_by_hand(float(np.linalg.norm(flown[0, :2]))) + climb  # eq. (14) by hand
    assert rewards["uav_0"] == pytest.approx(-energy / env.config.energy_scale - 1.0 - excess)
    assert speed.max() > 0


def test_team_reward_is_eq_20_for_every_agent():
    env = SharedRewardWrapper(parallel_env(num_uavs=4))
    env.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(10):
        _, rewards, _, _, infos = env.step({a: rng.uniform(-1, 1, 4) for a in env.agents})
        i = infos["uav_0"]
        penalty = sum(infos[a]["uav_penalty"] for a in infos)
        expected = i["secrecy_rate"] - i["energy_j"] / (4 * 165.8387184) - penalty
        assert len(set(rewards.values())) == 1
        assert rewards["uav_0"] == pytest.approx(expected, rel=1e-6)


def test_difference_reward_of_a_silent_uav_is_its_own_terms():
    env = SharedRewardWrapper(parallel_env(num_uavs=3), mode="difference")
    base = env.unwrapped
    env.reset(seed=5)
    acts = {"uav_0": [0, 0, 0, -1.0], "uav_1": [0.2, 0, 0, 1.0], "uav_2": [0, 0.3, 0, 0.5]}
    _, rewards, _, _, infos = env.step({a: np.array(v) for a, v in acts.items()})
    own0 = -infos["uav_0"]["uav_energy_j"] / base.config.energy_scale - infos["uav_0"]["uav_penalty"]
    assert rewards["uav_0"] == pytest.approx(own0)  # weight 0: silencing it changes nothing
    pos, w, eve = base.joint_state()
    w_minus = w.copy()
    w_minus[1] = 0.0
    delta = (
        P.secrecy_metrics(pos, w, eve, base.config).secrecy_rate
        - P.secrecy_metrics(pos, w_minus, eve, base.config).secrecy_rate
    )
    own1 = -infos["uav_1"]["uav_energy_j"] / base.config.energy_scale - infos["uav_1"]["uav_penalty"]
    assert rewards["uav_1"] == pytest.approx(float(delta) + own1)


def test_infos_have_fixed_keys_of_plain_floats():
    env = parallel_env(num_uavs=3)
    _, infos = env.reset(seed=0)
    for info in infos.values():
        assert tuple(info) == INFO_KEYS and all(type(v) is np.float64 for v in info.values())
    _, _, _, _, infos = env.step(actions_for(env, [0.1, 0.2, 0.3, 0.4]))
    for info in infos.values():
        assert tuple(info) == INFO_KEYS and all(type(v) is np.float64 for v in info.values())


def test_truncates_after_episode_length_and_never_terminates():
    env = parallel_env(num_uavs=2, episode_length=5)
    env.reset(seed=0)
    for step in range(5):
        _, _, terms, truncs, _ = env.step(actions_for(env, [0, 0, 0, 0]))
        assert not any(terms.values())
        assert all(truncs.values()) == (step == 4)
    assert env.agents == []
    with pytest.raises(ValueError, match="reset"):
        env.step({})


@pytest.mark.parametrize(
    "bad, match",
    [
        ({"uav_0": np.zeros(3)}, r"uav_0.*shape"),
        ({"uav_1": np.array([0, np.nan, 0, 0])}, r"uav_1.*NaN"),
        ({"uav_1": np.array([0, 0, np.inf, 0])}, r"uav_1.*inf"),
        ({"uav_0": "fast"}, r"uav_0"),
    ],
)
def test_bad_actions_raise_naming_the_agent(bad, match):
    env = parallel_env(num_uavs=2)
    env.reset(seed=0)
    actions = {**actions_for(env, [0, 0, 0, 0]), **bad}
    with pytest.raises(ValueError, match=match):
        env.step(actions)


def test_actions_for_unknown_or_missing_agents_raise():
    env = parallel_env(num_uavs=2)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="uav_7.*not alive"):
        env.step({**actions_for(env, [0, 0, 0, 0]), "uav_7": np.zeros(4)})
    with pytest.raises(ValueError, match="uav_1"):
        env.step({"uav_0": np.zeros(4)})


def test_out_of_range_actions_are_clipped_to_the_box():
    a, b = parallel_env(num_uavs=2), parallel_env(num_uavs=2)
    a.reset(seed=9)
    b.reset(seed=9)
    ra = a.step(actions_for(a, [5.0, -7.0, 2.0, 3.0]))
    rb = b.step(actions_for(b, [1.0, -1.0, 1.0, 1.0]))
    assert ra[1] == rb[1]
    np.testing.assert_array_equal(a.joint_state()[0], b.joint_state()[0])


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    mode=st.sampled_from(["velocity", "position"]),
    acts=arrays(np.float64, (6, 3, 4), elements=st.floats(-1e6, 1e6)),
)
def test_no_nan_anywhere_for_any_finite_actions(seed, mode, acts):
    env = SharedRewardWrapper(parallel_env(num_uavs=3, action_mode=mode), mode="difference")
    obs, _ = env.reset(seed=seed)
    for step_actions in acts:
        obs, rewards, _, _, infos = env.step({a: step_actions[i] for i, a in enumerate(env.agents)})
        for a in obs:
            assert env.observation_space(a).contains(obs[a])
            assert np.isfinite(rewards[a])
            assert all(np.isfinite(v) for v in infos[a].values())
        assert env.state_space.contains(env.state())


def test_flat_env_matches_the_parallel_env():
    cfg = SwarmConfig(num_uavs=3, episode_length=8)
    flat = FlatSwarmEnv(cfg)
    par = SharedRewardWrapper(parallel_env(config=cfg))
    s, info = flat.reset(seed=21)
    par.reset(seed=21)
    np.testing.assert_array_equal(s, par.state())
    rng = np.random.default_rng(1)
    for _ in range(8):
        action = rng.uniform(-1, 1, 12).astype(np.float32)
        s, r, term, trunc, info = flat.step(action)
        _, rewards, _, truncs, infos = par.step({f"uav_{k}": action[4 * k : 4 * k + 4] for k in range(3)})
        assert r == rewards["uav_0"] and trunc == truncs["uav_0"] and not term
        np.testing.assert_array_equal(s, par.state())
        assert info["secrecy_rate"] == infos["uav_0"]["secrecy_rate"]
    assert trunc
    with pytest.raises(ValueError, match="shape"):
        flat.reset(seed=0)
        flat.step(np.zeros(5))


def test_rgb_frame():
    env = parallel_env(num_uavs=4, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(actions_for(env, [0.2, 0.1, 0.0, 0.5]))
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 5  # something is drawn
    env.close()
