"""One policy for any swarm size: the observation as a set, a teacher blind to the UAVs' names, the deep-sets
DAgger, and runs that train on several sizes."""

import dataclasses

import numpy as np
import pytest
import torch

from agents.dagger import DAggerConfig
from agents.set_policy import SUM_SCALE, DeepSetActor, SetDAgger
from swarm_env import SwarmArrayEnv, SwarmConfig
from swarm_env.controllers.demonstrator import EndfireDemonstrator
from swarm_env.entities import TOKEN_DIM, own_dim, split_observation, uavs_in_observation
from swarm_env.simulator import SwarmSimulator, obs_dim
from train.config import ConfigError, TrainConfig
from train.loop import load_trained, train

SEEDS = 7_900  # test episodes, far from the evaluation seeds


def _config(k: int, **changes) -> SwarmConfig:
    return SwarmConfig(num_uavs=k, action_mode="formation", observation="phase", episode_length=6, **changes)


@pytest.mark.parametrize("kind", ["paper", "phase"])
@pytest.mark.parametrize("e", [1, 3])
def test_the_swarm_size_is_read_off_the_observation_length(kind, e):
    for k in (2, 3, 8, 17, 64):
        assert uavs_in_observation(obs_dim(k, kind, e), e, kind) == k
    # 4K + 4 + 2E (+ 6E): a length between two swarms' is no observation, and K = 1 has no other UAV
    for bad in (obs_dim(5, kind, e) + 1, obs_dim(1, kind, e), 3):
        with pytest.raises(ValueError, match=f"length {bad}"):
            uavs_in_observation(bad, e, kind)


def test_split_observation_gives_each_other_uav_its_offset_and_weight():
    """Against the geometry: token i of UAV k is ((q_j - q_k) / span, I_j) for the i-th other UAV j in agent order,
    and the own part is UAV k's scaled position and weight followed by the K-free tail."""
    cfg = SwarmConfig(num_uavs=5, num_eavesdroppers=2, observation="phase")
    sim = SwarmSimulator(cfg, num_envs=2)
    sim.reset(0, SEEDS)
    sim.reset(1, SEEDS + 1)
    obs = sim.observations()
    own, others = split_observation(obs, 2, "phase")
    assert own.shape == (2, 5, own_dim(2, "phase")) and others.shape == (2, 5, 4, TOKEN_DIM)
    low, high = (np.asarray(b) for b in cfg.uav_bounds)
    for k in range(5):
        j = [i for i in range(5) if i != k]
        np.testing.assert_allclose(
            others[:, k, :, :3], (sim.positions[:, j] - sim.positions[:, k, None]) / (high - low), atol=1e-6
        )
        np.testing.assert_allclose(others[:, k, :, 3], sim.weights[:, j], atol=1e-6)
        np.testing.assert_allclose(own[:, k, :3], 2 * (sim.positions[:, k] - low) / (high - low) - 1, atol=1e-6)
        np.testing.assert_allclose(own[:, k, 3], sim.weights[:, k], atol=1e-6)
    np.testing.assert_array_equal(own[..., 4:], obs[..., 4 + 4 * 4 :])  # the tail as the env laid it out


def _line_start(cfg: SwarmConfig, seed: int) -> tuple[np.ndarray, np.ndarray]:
    sim = SwarmSimulator(cfg)
    sim.reset(0, seed)
    return sim.positions[0], sim.eve_positions()[0]


@pytest.mark.parametrize("k", [4, 8, 7])
def test_the_ranked_teacher_is_blind_to_the_uavs_names(k):
    """order='projection': renaming the UAVs permutes the action rows (a permutation-equivariant map), which the
    index-ordered line is not."""
    cfg = _config(k)
    positions, eve = _line_start(cfg, SEEDS + k)
    perm = np.random.default_rng(k).permutation(k)
    ranked = EndfireDemonstrator(cfg, order="projection")
    np.testing.assert_allclose(ranked.act(positions[perm], eve), ranked.act(positions, eve)[perm], atol=1e-6)
    indexed = EndfireDemonstrator(cfg)
    assert np.abs(indexed.act(positions[perm], eve) - indexed.act(positions, eve)[perm]).max() > 1e-2


def test_the_ranked_teacher_keeps_a_standing_line_in_its_places():
    """Once the line stands (UAV k at place k), the ranks are the places: the two orders give the same action."""
    cfg = _config(8)
    demo = EndfireDemonstrator(cfg)
    positions, eve = _line_start(cfg, SEEDS)
    centre, offsets = demo.formation(eve, float(positions[:, 2].mean()))
    standing = centre + offsets
    np.testing.assert_allclose(
        EndfireDemonstrator(cfg, order="projection").act(standing, eve), demo.act(standing, eve), atol=1e-6
    )
    with pytest.raises(ValueError, match="order must be one of"):
        EndfireDemonstrator(cfg, order="random")


def _split(obs):
    return split_observation(obs, 1, "phase")


def _agent(max_agents: int = 16, seed: int = 0, expert=None) -> SetDAgger:
    cfg = DAggerConfig(
        network="set", hidden=(32, 32), set_width=16, max_agents=max_agents, capacity=5000, batch_size=64
    )
    return SetDAgger(
        own_dim(1, "phase"), TOKEN_DIM, 11, expert or (lambda o: np.zeros(o.shape[:-1] + (11,))), _split, cfg, seed
    )


def _standardised(agent: SetDAgger, obs: np.ndarray) -> SetDAgger:
    """The agent with its standardisation fixed from ``obs`` (as after a first episode)."""
    rows, _ = agent._rows(obs)
    agent.data_obs[: len(rows)] = rows
    agent.size = len(rows)
    agent.data_label[: len(rows)] = 0.1
    agent._fix_standardisation()
    return agent


def test_one_set_policy_acts_at_any_size_and_ignores_the_others_order():
    """The same weights at K = 3, 8 and 16; shuffling the other UAVs inside an observation does not change its
    action (the pools are order-free), and each UAV's action depends on its own observation only."""
    agent = _agent()
    obs8 = SwarmArrayEnv(_config(8)).reset(seed=SEEDS)[0].obs
    _standardised(agent, obs8)
    for k in (3, 8, 16):
        obs = SwarmArrayEnv(_config(k)).reset(seed=SEEDS + k)[0].obs
        action = agent.act(obs, explore=False)
        assert action.shape == (k, 11) and np.all(np.isfinite(action))
        n = k - 1
        shuffled = obs.copy()
        perm = np.random.default_rng(k).permutation(n)
        offsets = obs[:, 4 : 4 + 3 * n].reshape(k, n, 3)
        shuffled[:, 4 : 4 + 3 * n] = offsets[:, perm].reshape(k, 3 * n)
        shuffled[:, 4 + 3 * n : 4 + 4 * n] = obs[:, 4 + 3 * n : 4 + 4 * n][:, perm]
        np.testing.assert_allclose(agent.act(shuffled, explore=False), action, atol=1e-5)
        np.testing.assert_allclose(agent.act(obs[:1], explore=False)[0], action[0], atol=1e-6)
    with pytest.raises(ValueError, match="17 UAVs exceeds DAggerConfig.max_agents=16"):
        agent.act(SwarmArrayEnv(_config(17)).reset(seed=SEEDS)[0].obs, explore=False)


def test_the_sum_pool_counts_and_the_mean_pool_averages():
    """With phi's last layer set to emit a constant for every token, rho sees the number of other UAVs over SUM_SCALE
    times it and the constant itself, and the tokens' mean over the real ones: the pools are a count and averages
    over the real tokens, whatever the padding holds."""
    net = DeepSetActor(own_dim=2, token_dim=4, max_tokens=6, act_dim=2, width=3, hidden=(4,))
    seen = {}
    net.rho.register_forward_hook(lambda m, inp, out: seen.update(x=inp[0]))
    with torch.no_grad():
        last = net.phi[0][-1]
        last.weight.zero_()
        last.bias.fill_(10.0)  # SiLU(10) = 10 / (1 + e^-10)
        rows = torch.zeros(2, 1, 2 + 6 * 4 + 6)
        rows[0, 0, -6:-3] = 1.0  # 3 real tokens
        rows[1, 0, -6:] = 1.0  # 6 real tokens
        rows[:, 0, 2:26] = torch.randn(2, 24)  # the padding's values must not reach rho
        net(rows)
    silu = 10.0 / (1.0 + np.exp(-10.0))
    x = seen["x"].numpy()
    tokens = rows[:, 0, 2:26].reshape(2, 6, 4).numpy()
    np.testing.assert_allclose(x[:, 2:6], [tokens[0, :3].mean(0), tokens[1].mean(0)], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(x[:, 6:9], silu, rtol=1e-6)
    np.testing.assert_allclose(x[:, 9:12], np.broadcast_to([[3.0], [6.0]], (2, 3)) * silu / SUM_SCALE, rtol=1e-6)


def test_standardisation_is_over_the_real_tokens_only():
    agent = _agent()
    obs = SwarmArrayEnv(_config(4)).reset(seed=SEEDS)[0].obs
    _standardised(agent, obs)
    _, others = _split(obs)
    d = own_dim(1, "phase")
    np.testing.assert_allclose(agent.obs_mean[d : d + 4], others.reshape(-1, 4).mean(axis=0), atol=1e-6)
    assert np.all(agent.obs_mean[-15:] == 0) and np.all(agent.obs_std[-15:] == 1)  # the mask passes as it is


def test_set_dagger_refuses_what_it_cannot_do():
    with pytest.raises(ValueError, match="network must be one of"):
        DAggerConfig(network="transformer")
    with pytest.raises(ValueError, match="max_agents must be an integer >= 2"):
        DAggerConfig(max_agents=1)
    with pytest.raises(ValueError, match="needs DAggerConfig.network='set'"):
        SetDAgger(16, 4, 11, lambda o: o, _split, DAggerConfig())


def _sizes_run(tmp_path, sizes=(4, 3), **changes) -> TrainConfig:
    return TrainConfig(
        algo="dagger",
        setting="ctde",
        episodes=2 * len(sizes),
        eval_every=0,
        eval_episodes=1,
        save_buffer=True,
        sizes=list(sizes),
        env={"action_mode": "formation", "observation": "phase", "episode_length": 5, "num_uavs": 4},
        agent={"network": "set", "hidden": [16], "set_width": 8, "max_agents": 8, "batch_size": 16, "capacity": 1000},
        demonstrator={"order": "projection"},
        **changes,
    )


def test_a_run_trains_on_its_sizes_in_turn_and_its_policy_evaluates_at_any_size(tmp_path):
    cfg = _sizes_run(tmp_path)
    train(cfg, tmp_path / "run", progress=False)
    env, agent, _ = load_trained(tmp_path / "run", cfg.at_size(6))
    assert agent.act(env.reset(seed=SEEDS)[0], explore=False).shape == (6, 11)
    # 2 episodes of 5 slots at K = 4 (3 real tokens per row) and at K = 3 (2): every row the run aggregated
    real = agent.data_obs[: agent.size, 0, -7:].sum(axis=-1)
    assert sorted(np.unique(real, return_counts=True)[1].tolist()) == [2 * 5 * 3, 2 * 5 * 4]
    assert set(np.unique(real).tolist()) == {2.0, 3.0}


def test_sizes_need_a_policy_that_takes_any_size(tmp_path):
    with pytest.raises(ConfigError, match="sizes=\\[4, 3\\] needs a policy that takes any swarm size"):
        dataclasses.replace(_sizes_run(tmp_path), agent={"hidden": [16]})
    with pytest.raises(ConfigError, match="sizes must be a list of swarm sizes"):
        dataclasses.replace(_sizes_run(tmp_path), sizes=[4, 1])
    cfg = dataclasses.replace(_sizes_run(tmp_path), sizes=[], agent={"hidden": [16]}, episodes=1)
    train(cfg, tmp_path / "mlp", progress=False)
    with pytest.raises(ConfigError, match="trained with num_uavs=4, this config has num_uavs=6"):
        load_trained(tmp_path / "mlp", cfg.at_size(6))


def test_the_place_codes_are_the_uavs_places_in_agent_order():
    """set_place='binary': k's binary digits, least significant first, ceil(log2(max_agents)) of them; 'fraction':
    k / (K - 1).  Each is appended to the own features of UAV k's row, the same width at every K."""
    obs = SwarmArrayEnv(_config(6)).reset(seed=SEEDS)[0].obs
    d = own_dim(1, "phase")
    for code, width, expected in (
        ("binary", 4, [[0, 0, 0, 0], [1, 0, 0, 0], [0, 1, 0, 0], [1, 1, 0, 0], [0, 0, 1, 0], [1, 0, 1, 0]]),
        ("fraction", 1, [[0.0], [0.2], [0.4], [0.6], [0.8], [1.0]]),
    ):
        cfg = DAggerConfig(network="set", hidden=(8,), set_width=4, max_agents=16, set_place=code)
        agent = SetDAgger(d, TOKEN_DIM, 11, lambda o: o, _split, cfg)
        assert agent.own_dim == d + width
        rows, _ = agent._rows(np.stack([obs, obs]))  # two envs: the code repeats per env
        np.testing.assert_allclose(rows[:, 0, d : d + width], np.concatenate([expected, expected]), atol=1e-7)
        with pytest.raises(ValueError, match="every UAV's row"):
            agent._rows(obs[0])
    with pytest.raises(ValueError, match="set_place must be one of"):
        DAggerConfig(set_place="onehot")


def test_sizes_are_set_from_the_command_line():
    from train.config import apply_overrides

    assert apply_overrides({}, ["sizes=[32,16]"]) == {"sizes": [32, 16]}
    with pytest.raises(ConfigError, match="sizes expects a list, got '4'"):
        apply_overrides({}, ["sizes=4"])


def test_a_set_run_refuses_sizes_beyond_its_reach(tmp_path):
    with pytest.raises(ConfigError, match="a swarm of 9 UAVs exceeds agent.max_agents=8"):
        train(dataclasses.replace(_sizes_run(tmp_path), sizes=[9, 4]), tmp_path / "big", progress=False)
    with pytest.raises(ConfigError, match="it takes share=True"):
        train(dataclasses.replace(_sizes_run(tmp_path), share=False), tmp_path / "unshared", progress=False)


def test_the_any_k_study_runs_end_to_end(tmp_path, monkeypatch):
    """studies/any_k.py at toy sizes: both kinds of run train, every policy is evaluated at every size (and the any-K
    one at a size it never trained at), and the forming split adds up to the collisions the evaluation counted."""
    import csv
    import sys

    from studies import any_k

    out = tmp_path / "any_k"
    argv = ["any_k.py", "--sizes", "2", "3", "--episodes", "1", "--eval-episodes", "1", "--jobs", "1"]
    argv += ["--unseen-sizes", "4", "--forming-slots", "3", "--teacher-margins", "0.2", "--out", str(out)]
    monkeypatch.setattr(sys, "argv", argv)
    any_k.main()
    with open(out / "any_k.csv") as fh:
        rows = list(csv.DictReader(fh))
    seen = {(int(r["num_uavs"]), r["policy"]) for r in rows}
    assert seen == {(k, p) for k in (2, 3) for p in any_k.POLICIES[:3]} | {(4, p) for p in any_k.POLICIES[:3:2]}
    text = (out / "summary.md").read_text()
    for k in (2, 3):
        for name in any_k.POLICIES[:2]:
            line = next(x for x in text.splitlines() if x.startswith(f"| {k} | {name} |"))
            first, rest = (float(v) for v in line.strip("| ").split(" | ")[2:4])
            counted = next(float(r["collisions"]) for r in rows if int(r["num_uavs"]) == k and r["policy"] == name)
            assert first + rest == pytest.approx(counted)
    # the teacher alone at margin 0.2 is the run's own teacher: the same secrecy as its rows
    for k in (2, 3):
        line = next(x for x in text.splitlines() if x.startswith(f"| {k} | 0.2 |"))
        mine = [float(r["secrecy_rate"]) for r in rows if int(r["num_uavs"]) == k and r["policy"] == any_k.POLICIES[2]]
        assert float(line.split(" | ")[2]) == pytest.approx(np.mean(mine), abs=1e-3)
    assert (out / "curves.png").stat().st_size > 0
