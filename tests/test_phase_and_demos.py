"""The phase-structure observation option and learning from the causal controller's demonstrations."""

import numpy as np
import pytest
import torch
from pettingzoo.test import parallel_api_test
from truths import BS, C_P

from agents.registry import make_agent
from swarm_env import FlatSwarmEnv, SwarmConfig
from swarm_env.controllers.causal import CausalController
from swarm_env.parallel_env import parallel_env
from swarm_env.simulator import obs_dim, state_dim
from train.config import ConfigError, TrainConfig
from train.demonstrations import causal_demonstrations, demonstration_seed
from train.evaluate import EVAL_SEED_BASE
from train.loop import episode_seed, load_trained, train

PHASE = SwarmConfig(observation="phase")


def test_paper_observation_is_unchanged_and_phase_extends_it():
    paper, phase = FlatSwarmEnv(SwarmConfig()), FlatSwarmEnv(PHASE)
    assert paper.observation_space.shape == (state_dim(8),) == (26,)
    assert phase.observation_space.shape == (state_dim(8, "phase"),) == (26 + 2 * 8 + 4,)
    o1, _ = paper.reset(seed=5)
    o2, _ = phase.reset(seed=5)
    np.testing.assert_array_equal(o1, o2[:26])
    rng = np.random.default_rng(0)
    for _ in range(5):
        a = rng.uniform(-1, 1, 32).astype(np.float32)
        o1, r1, *_ = paper.step(a)
        o2, r2, *_ = phase.step(a)
        np.testing.assert_array_equal(o1, o2[:26])
        assert r1 == r2


def test_phase_features_are_the_array_factor_terms_and_her_last_step():
    env = FlatSwarmEnv(PHASE)
    env.reset(seed=11)
    rng = np.random.default_rng(1)
    for _ in range(3):
        _, _, eve_before = env.joint_state()
        obs, *_ = env.step(rng.uniform(-1, 1, 32).astype(np.float32))
    positions, weights, eve = env.joint_state()
    k = 8
    cos_psi, sin_psi = obs[26 : 26 + k], obs[26 + k : 26 + 2 * k]
    af = obs[26 + 2 * k : 28 + 2 * k]
    centre = positions.mean(axis=0)
    # Eqs. (1)-(2) by hand: UAV k's phase at the eavesdropper relative to the BS-steered beam is
    # psi_k = c_p (q_k - q_c) . (u_E - u_B), c_p = 2 pi f_c / c; the features are cos psi_k, sin psi_k (absolute,
    # each UAV's own) and AF_E / sum I = sum_k I_k e^{j psi_k} / sum_k I_k.
    u_e = (eve - centre) / np.linalg.norm(eve - centre)
    u_b = (BS - centre) / np.linalg.norm(BS - centre)
    psi = C_P * (positions - centre) @ (u_e - u_b)
    np.testing.assert_allclose(cos_psi, np.cos(psi), atol=1e-6)
    np.testing.assert_allclose(sin_psi, np.sin(psi), atol=1e-6)
    expected = np.sum(weights * np.exp(1j * psi)) / weights.sum()
    np.testing.assert_allclose(af[0] + 1j * af[1], expected, atol=1e-6)
    largest = PHASE.eve_mean_speed + 3 * PHASE.eve_speed_std
    np.testing.assert_allclose(obs[-2:], np.clip((eve - eve_before)[:2] / largest, -1, 1), atol=1e-6)


def test_phase_observation_shows_the_causal_controllers_null():
    env = FlatSwarmEnv(PHASE)
    env.reset(seed=12)
    controller = CausalController(SwarmConfig())
    magnitudes = []
    for _ in range(10):
        positions, _, eve = env.joint_state()
        obs, *_ = env.step(controller.act(positions, eve).reshape(-1))
        magnitudes.append(np.hypot(*obs[42:44]))
    # The controller plans against her position a slot ago; her new position is still in the null.
    assert np.median(magnitudes[3:]) < 0.05


def test_phase_observation_passes_the_pettingzoo_api_test_and_grows_the_agent_obs():
    env = parallel_env(PHASE)
    assert env.observation_space("uav_0").shape == (obs_dim(8, "phase"),) == (4 * 8 + 12,)
    assert env.state_space.shape == (state_dim(8, "phase"),)
    parallel_api_test(env, num_cycles=30)


def test_bad_observation_name_is_refused():
    with pytest.raises(ValueError, match="observation must be one of"):
        SwarmConfig(observation="phases")


# ----------------------------------------------------------------------------- demonstrations
def test_demonstrations_are_the_envs_own_transitions_on_seeds_of_their_own():
    cfg = SwarmConfig(num_uavs=4, episode_length=6)
    demos = causal_demonstrations(cfg, 2, seed=0)
    assert demos["obs"].shape == (12, state_dim(4)) and demos["action"].shape == (12, 16)
    # Replaying the actions in the env reproduces rewards and next observations exactly.
    env = FlatSwarmEnv(cfg)
    env.reset(seed=demonstration_seed(0, 0))
    for t in range(6):
        obs, reward, *_ = env.step(demos["action"][t])
        np.testing.assert_array_equal(obs, demos["next_obs"][t])
        assert reward == pytest.approx(float(demos["reward"][t]), rel=1e-6)
    seeds = {demonstration_seed(0, i) for i in range(100)}
    assert len(seeds) == 100 and max(seeds) < EVAL_SEED_BASE
    assert not seeds & {episode_seed(0, e) for e in range(100_000)}


def test_bc_weight_zero_is_plain_td3_and_bc_fits_the_demonstrations():
    rng = np.random.default_rng(0)
    batch = {
        k: torch.as_tensor(v, dtype=torch.float32)
        for k, v in dict(
            obs=rng.uniform(-1, 1, (64, 6)),
            action=rng.uniform(-1, 1, (64, 2)),
            reward=rng.normal(size=64),
            next_obs=rng.uniform(-1, 1, (64, 6)),
            done=np.zeros(64),
        ).items()
    }
    demo = {"obs": batch["obs"], "action": torch.tanh(batch["obs"][:, :2] * 2.0)}
    plain, with_demo = (make_agent("td3", 6, 2, seed=3, overrides={"learning_starts": 0}).learner for _ in range(2))
    for _ in range(4):
        plain.update(batch)
        with_demo.update(batch, demo=demo)  # bc_weight = 0: the demo batch must change nothing
    for p, q in zip(plain.actor.parameters(), with_demo.actor.parameters()):
        assert torch.equal(p, q)
    cloner = make_agent("td3", 6, 2, seed=3, overrides={"learning_starts": 0, "bc_weight": 10.0}).learner
    losses = [cloner.update(batch, demo=demo).get("bc_loss") for _ in range(400)]
    losses = [x for x in losses if x is not None]
    assert losses[-1] < 0.2 * losses[0]


def test_agent_keeps_demonstrations_apart_from_its_env_steps_and_in_checkpoints():
    agent = make_agent("td3", 6, 2, seed=0, overrides={"learning_starts": 5, "bc_weight": 1.0, "batch_size": 4})
    rng = np.random.default_rng(0)
    agent.add_demonstrations(
        rng.uniform(-1, 1, (10, 6)),
        rng.uniform(-1, 1, (10, 2)),
        np.zeros(10),
        rng.uniform(-1, 1, (10, 6)),
        np.zeros(10),
    )
    assert len(agent.buffer) == 10 and agent.env_steps == 0 and agent.has_demonstrations
    info = agent.observe(rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 2), 0.0, rng.uniform(-1, 1, 6), False, False)
    assert agent.num_updates == 1 and "critic_loss" in info
    clone = make_agent("td3", 6, 2, seed=0, overrides={"learning_starts": 5, "bc_weight": 1.0, "batch_size": 4})
    clone.load_state_dict(agent.state_dict())
    np.testing.assert_array_equal(clone.demos.action[:10], agent.demos.action[:10])
    # Without the saved replay buffer, the resumed one starts with the demonstrations again.
    assert len(clone.buffer) == 10
    np.testing.assert_array_equal(clone.buffer.action[:10], agent.demos.action[:10])
    full = make_agent("td3", 6, 2, seed=0, overrides={"learning_starts": 5, "bc_weight": 1.0, "batch_size": 4})
    full.load_state_dict(agent.state_dict(include_buffer=True))
    assert len(full.buffer) == 11  # the saved buffer as it was: 10 demonstrations and one own row
    with pytest.raises(ValueError, match="no transitions"):
        agent.add_demonstrations(np.zeros((0, 6)), np.zeros((0, 2)), np.zeros(0), np.zeros((0, 6)), np.zeros(0))


def test_train_with_demonstrations_and_resume_does_not_add_them_twice(tmp_path):
    cfg = TrainConfig(
        algo="td3",
        episodes=2,
        eval_every=0,
        eval_episodes=1,
        checkpoint_every=1,
        demonstrations=1,
        env={"num_uavs": 2, "episode_length": 5},
        agent={"learning_starts": 4, "bc_weight": 1.0, "batch_size": 4},
    )
    train(cfg, tmp_path / "run", progress=False)
    _, agent, _ = load_trained(tmp_path / "run")
    assert len(agent.demos) == 5
    train(TrainConfig(**{**cfg.to_dict(), "episodes": 3}), tmp_path / "run", resume=True, progress=False)
    _, agent, _ = load_trained(tmp_path / "run")
    assert len(agent.demos) == 5


@pytest.mark.parametrize("setting", ["ctde", "independent"])
@pytest.mark.parametrize("share", [True, False])
def test_multi_agent_learners_take_demonstrations_and_clone_them(setting, share, tmp_path):
    cfg = SwarmConfig(num_uavs=2, episode_length=8)
    demos = causal_demonstrations(cfg, 2, seed=0, setting=setting)
    state, agent_obs = demos["obs"]
    assert state.shape == (16, state_dim(2)) and agent_obs.shape == (16, 2, obs_dim(2))
    assert demos["action"].shape == (16, 2, 4)
    from agents.multi_agent import make_multi_agent

    agent = make_multi_agent(
        setting,
        "td3",
        2,
        obs_dim(2),
        state_dim(2),
        4,
        seed=0,
        share=share,
        overrides={"learning_starts": 0, "batch_size": 16, "bc_weight": 20.0},
    )
    agent.add_demonstrations(demos["obs"], demos["action"], demos["reward"], demos["next_obs"], demos["terminated"])
    assert agent.has_demonstrations and agent.env_steps == 0
    losses = []
    for t in range(300):
        i = t % 16
        info = agent.observe(
            (state[i], agent_obs[i]),
            demos["action"][i],
            demos["reward"][i],
            (demos["next_obs"][0][i], demos["next_obs"][1][i]),
            False,
            False,
        )
        if "bc_loss" in info:
            losses.append(info["bc_loss"])
    assert losses and losses[-1] < 0.5 * losses[0]
    clone = make_multi_agent(
        setting,
        "td3",
        2,
        obs_dim(2),
        state_dim(2),
        4,
        seed=0,
        share=share,
        overrides={"learning_starts": 0, "batch_size": 16, "bc_weight": 20.0},
    )
    clone.load_state_dict(agent.state_dict())
    assert clone.has_demonstrations
    buffers = clone.buffers if setting == "independent" else [clone.buffer]
    assert all(len(b) > 0 for b in buffers)  # the resumed replay buffers start with the demonstrations


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"setting": "ctde", "algo": "td3", "reward": "difference"}, "reward='shared'"),
        ({"demonstrations_from": "oracle"}, "demonstrations_from 'oracle'"),
        ({"algo": "ppo"}, "off-policy"),
        ({"demonstrations": -1}, "demonstrations must be >= 0"),
    ],
)
def test_demonstration_config_errors_name_the_problem(changes, message):
    with pytest.raises(ConfigError, match=message):
        TrainConfig(**{"demonstrations": 2, **changes})
