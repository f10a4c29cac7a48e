"""Learning past a teacher: demonstrations from any controller in any action mode, and the offline-to-online
mechanisms of the TD3 family (critic warm-up, a decaying behaviour-cloning weight, demonstrations in every batch,
per-channel noise, a bounded residual on a frozen clone)."""

import dataclasses

import numpy as np
import pytest
import torch

from agents.buffer import ReplayBuffer
from agents.multi_agent import make_multi_agent
from agents.registry import make_agent
from agents.residual import FrozenPolicy, ResidualActor, bc_weight_at, set_residual_ramp
from agents.td3 import TD3Config, make_gdmtd3, make_td3, smoothed_target_action
from swarm_env import FlatSwarmEnv, SwarmConfig
from swarm_env.controllers.adapter import InActionMode
from swarm_env.controllers.causal import CausalController
from swarm_env.controllers.demonstrator import EndfireDemonstrator
from swarm_env.slot import formation_move, move_actions, velocity_move
from train.config import ConfigError, TrainConfig
from train.demonstrations import demonstrations
from train.loop import load_base_policy, load_trained, train

FORMATION = SwarmConfig(num_uavs=4, action_mode="formation", observation="phase", episode_length=6)


def _moves(rng, cfg, n=20):
    low, high = (np.asarray(b) for b in cfg.uav_bounds)
    old = rng.uniform(low + 2.0, high - 2.0, (n, cfg.num_uavs, 3))
    step = rng.uniform(-1.0, 1.0, (n, cfg.num_uavs, 3)) * np.array([6.0, 6.0, 3.0])  # within the speed bounds
    return old, np.clip(old + step, low, high), rng.uniform(0.0, 1.0, (n, cfg.num_uavs))


@pytest.mark.parametrize("mode", ["velocity", "position", "formation"])
def test_move_actions_fly_the_swarm_where_asked_in_every_action_mode(mode):
    cfg = SwarmConfig(num_uavs=4, action_mode=mode)
    rng = np.random.default_rng(3)
    old, new, weights = _moves(rng, cfg)
    eve = np.array([120.0, -40.0, 0.0])
    actions = move_actions(old, new, weights, eve, cfg)
    assert actions.shape[-1] == (11 if mode == "formation" else 4) and np.all(np.abs(actions) <= 1.0)
    if mode == "velocity":
        flown, _ = velocity_move(old, actions, cfg)
    elif mode == "formation":
        flown, _ = formation_move(old, actions, np.broadcast_to(eve, old.shape[:1] + (3,)), cfg)
    else:  # the position mode's action is the target scaled to the area
        low, high = (np.asarray(b) for b in cfg.uav_bounds)
        flown = low + (actions[..., :3] + 1.0) * 0.5 * (high - low)
    np.testing.assert_allclose(flown, new, atol=1e-9)
    np.testing.assert_allclose((actions[..., -1] + 1.0) / 2.0, weights, atol=1e-12)


def _trajectory(cfg, controller, seed=7):
    env = FlatSwarmEnv(cfg)
    env.reset(seed=seed)
    controller.reset()
    path, secrecy = [], []
    for _ in range(cfg.episode_length):
        positions, _, eve = env.joint_state()
        _, _, _, _, info = env.step(controller.act(positions, eve).reshape(-1))
        path.append(env.joint_state()[0])
        secrecy.append(info["secrecy_rate"])
    return np.array(path), np.array(secrecy)


def test_the_causal_controller_replayed_in_the_formation_mode_flies_its_own_swarm():
    velocity = SwarmConfig(num_uavs=4, episode_length=6)
    formation = velocity.replace(action_mode="formation")
    path_v, secrecy_v = _trajectory(velocity, CausalController(velocity, seed=0, draws=8, iterations=5))
    adapted = InActionMode(CausalController(velocity, seed=0, draws=8, iterations=5), "velocity", formation)
    path_f, secrecy_f = _trajectory(formation, adapted)
    np.testing.assert_allclose(path_f, path_v, atol=1e-5)  # float32 actions: micrometres
    np.testing.assert_allclose(secrecy_f, secrecy_v, atol=1e-3)


@pytest.mark.parametrize("setting", ["flat", "ctde"])
def test_endfire_demonstrations_are_the_demonstrators_actions_with_the_envs_team_reward(setting):
    demos = demonstrations(FORMATION, 2, seed=1, setting=setting, source="endfire")
    rows, k = 2 * FORMATION.episode_length, FORMATION.num_uavs
    if setting == "flat":
        assert demos["obs"].shape[0] == rows and demos["action"].shape == (rows, 11 * k)
    else:
        state, agent_obs = demos["obs"]
        assert state.shape[0] == rows and agent_obs.shape[:2] == (rows, k) and demos["action"].shape == (rows, k, 11)
    np.testing.assert_allclose(demos["team_reward"], demos["reward"].reshape(2, -1).sum(axis=1), rtol=1e-5)
    # Replay the first episode by hand: the demonstrator's own action in every slot, the env's own reward.
    env = FlatSwarmEnv(FORMATION)
    from train.demonstrations import demonstration_seed

    env.reset(seed=demonstration_seed(1, 0))
    demonstrator = EndfireDemonstrator(FORMATION)
    for t in range(FORMATION.episode_length):
        positions, _, eve = env.joint_state()
        action = demonstrator.act(positions, eve)
        np.testing.assert_array_equal(demos["action"][t].reshape(k, 11), action)
        _, reward, *_ = env.step(action.reshape(-1))
        assert demos["reward"][t] == pytest.approx(reward, rel=1e-6)


def test_bc_weight_decays_linearly_to_zero():
    cfg = TD3Config(bc_weight=2.0, bc_decay_updates=100)
    assert [bc_weight_at(cfg, u) for u in (0, 25, 50, 100, 400)] == [2.0, 1.5, 1.0, 0.0, 0.0]
    assert bc_weight_at(TD3Config(bc_weight=2.0), 10**6) == 2.0


def test_mixed_batches_draw_the_asked_share_from_the_demonstrations():
    online, demos = ReplayBuffer(2, 1, 100, seed=0), ReplayBuffer(2, 1, 100, seed=1)
    online.add(np.zeros((50, 2)), np.zeros((50, 1)), np.zeros(50), np.zeros((50, 2)), np.zeros(50))
    demos.add(np.ones((20, 2)), np.ones((20, 1)), np.ones(20), np.ones((20, 2)), np.zeros(20))
    for fraction, expected in ((0.5, 32), (0.25, 16), (0.0, 0)):
        batch = online.sample_mixed(64, demos, fraction)
        assert batch["reward"].shape == (64,) and int(batch["reward"].sum()) == expected
    assert int(online.sample_mixed(64, None, 0.5)["reward"].sum()) == 0


def test_per_channel_noise_scales_exploration_and_target_smoothing():
    scale = (1.0, 0.0, 0.1)
    cfg = TD3Config(exploration_noise=0.2, policy_noise=0.2, noise_clip=0.5, noise_scale=scale, learning_starts=0)
    learner = make_td3(3, 6, cfg, seed=0)
    obs = np.zeros((4000, 3), np.float32)
    spread = (learner.act(obs, explore=True) - learner.act(obs, explore=False)).std(axis=0)
    np.testing.assert_allclose(spread, 0.2 * np.tile(scale, 2), rtol=0.08, atol=1e-7)
    zero = torch.zeros(4000, 6)
    smoothed = smoothed_target_action(zero, cfg, torch.Generator().manual_seed(0), learner.noise_scale)
    # eq. (25): noise N(0, 0.2^2) clipped at 0.5, then times the channel's scale
    assert float(smoothed[:, [1, 4]].abs().max()) == 0.0
    assert float(smoothed[:, [2, 5]].abs().max()) <= 0.05 + 1e-7
    assert float(smoothed[:, 0].std()) == pytest.approx(0.2, rel=0.05)


def _frozen(in_dim, act_dim, seed=0):
    torch.manual_seed(seed)
    net = torch.nn.Sequential(torch.nn.Linear(in_dim, 16), torch.nn.SiLU(), torch.nn.Linear(16, act_dim))
    return FrozenPolicy(net, np.zeros(in_dim), np.ones(in_dim), np.zeros(act_dim), np.full(act_dim, 0.3))


def test_the_residual_stays_within_its_reach_of_the_frozen_base_and_only_it_learns():
    base = _frozen(5, 4)
    scale = (0.0, 0.05, 0.2, 0.5)
    cfg = TD3Config(residual_scale=scale, learning_starts=0, batch_size=32, policy_delay=1)
    learner = make_gdmtd3(5, 4, cfg, seed=0, base=base)
    assert isinstance(learner.actor, ResidualActor)
    x = torch.randn(256, 5)
    with torch.no_grad():
        gap = (learner.actor(x, generator=torch.Generator().manual_seed(1)) - base(x)).abs()
    assert float(gap[:, 0].max()) == 0.0  # reach 0: the base's channel exactly
    assert np.all(gap.max(dim=0).values.numpy() <= np.array(scale) + 1e-6)
    assert float(gap[:, 3].max()) > 0.05  # the residual does move the channels it may
    before = {k: v.clone() for k, v in learner.actor.state_dict().items()}
    batch = {
        "obs": x[:32],
        "action": torch.rand(32, 4) * 2 - 1,
        "reward": torch.randn(32),
        "next_obs": x[32:64],
        "done": torch.zeros(32),
    }
    for _ in range(3):
        learner.update(batch)
    after = learner.actor.state_dict()
    assert all(torch.equal(before[k], after[k]) for k in before if k.startswith("base."))
    assert any(not torch.equal(before[k], after[k]) for k in before if k.startswith("residual."))


#: A residual anchored at its base, cloning alone (the critic still warming up): channel 0 has no reach.
_ANCHORED = dict(
    residual_scale=(0.0, 0.05, 0.2, 0.5),
    learning_starts=0,
    batch_size=16,
    policy_delay=1,
    bc_weight=1.0,
    bc_in_reach=True,
    bc_target="base",
    critic_warmup=10,
)


def test_cloning_the_base_penalises_the_residual_in_reach_units_whatever_the_demonstrations():
    """``bc_target='base'``: the cloning term is ``mean (scale r / reach)^2`` = ``mean r^2`` on the channels with reach
    (``bc_in_reach``), worked from the residual's own output (an MLP's: deterministic); the demonstrated actions do
    not enter it."""
    base = _frozen(5, 4)
    cfg = TD3Config(**_ANCHORED)
    x = torch.randn(16, 5)
    batch = {"obs": x, "action": torch.zeros(16, 4), "reward": torch.randn(16), "next_obs": x, "done": torch.zeros(16)}
    losses = []
    for demo_action in (torch.full((16, 4), 0.9), torch.full((16, 4), -0.9)):
        learner = make_td3(5, 4, cfg, seed=0, base=base)
        r = learner.actor.residual(x).detach()
        losses.append(learner.update(batch, {"obs": x, "action": demo_action})["bc_loss"])
        # channel 0 has no reach: the residual cannot move it and the base is its target, so it adds 0
        expected = float((torch.cat([torch.zeros(16, 1), r[:, 1:]], 1) ** 2).mean())
        assert losses[-1] == pytest.approx(expected, rel=1e-5)
    assert losses[0] == losses[1]  # the demonstrations' actions do not enter it
    with pytest.raises(ValueError, match="bc_target='base'.*residual_base"):
        make_agent("gdmtd3", 5, 4, overrides={"bc_target": "base"})
    with pytest.raises(ValueError, match="bc_target='base'.*residual_base"):
        make_multi_agent("ctde", "gdmtd3", 4, 5, 20, 4, overrides={"bc_target": "base"})
    with pytest.raises(ValueError, match="bc_target"):
        TD3Config(bc_target="teacher")
    with pytest.raises(ValueError, match="diffusion_output='sigmoid'"):
        make_agent("gdmtd3", 5, 4, overrides={"diffusion_output": "sigmoid"})


def test_the_centralised_learner_clones_its_base_as_the_flat_one_does():
    """ctde (one residual actor shared by the UAVs, its input each UAV's observation and one-hot id):
    ``bc_target='base'`` gives ``mean r^2`` over the UAVs and the channels with reach, the base's channel adding 0."""
    k, d, state_dim, a = 3, 5, 7, 4
    base = _frozen(d + k, a)
    learner = make_multi_agent("ctde", "td3", k, d, state_dim, a, overrides=_ANCHORED, base=base)
    gen = torch.Generator().manual_seed(0)
    flat = torch.randn(16, state_dim + k * d, generator=gen)
    batch = {
        "obs": flat,
        "action": torch.zeros(16, k * a),
        "reward": torch.randn(16),
        "next_obs": flat,
        "done": torch.zeros(16),
    }
    obs = flat[:, state_dim:].reshape(16, k, d)
    x = torch.cat([obs, torch.eye(k).expand(16, k, k)], -1).reshape(16 * k, d + k)
    torch.testing.assert_close(learner.actors.base_actions(obs).reshape(16 * k, a), base(x))
    r = learner.actors.nets[0].residual(x).detach()
    expected = float((torch.cat([torch.zeros(16 * k, 1), r[:, 1:]], 1) ** 2).mean())
    info = learner.update(batch, {"obs": flat, "action": torch.full((16, k * a), 0.9)})
    assert info["bc_loss"] == pytest.approx(expected, rel=1e-5)


def test_a_channel_freed_from_the_anchor_adds_nothing_to_the_cloning_term():
    """``bc_free_channels=(2,)``: the anchored cloning term is ``mean r^2`` with channel 2's residual zeroed as
    well as channel 0's (no reach), worked from the residual's own output, in the flat and the ctde learner; a
    channel index outside ``residual_scale`` is named."""
    cfg = TD3Config(**_ANCHORED, bc_free_channels=(2,))
    keep = torch.tensor([0.0, 1.0, 0.0, 1.0])
    x = torch.randn(16, 5)
    batch = {"obs": x, "action": torch.zeros(16, 4), "reward": torch.randn(16), "next_obs": x, "done": torch.zeros(16)}
    learner = make_td3(5, 4, cfg, seed=0, base=_frozen(5, 4))
    r = learner.actor.residual(x).detach()
    loss = learner.update(batch, {"obs": x, "action": torch.zeros(16, 4)})["bc_loss"]
    assert loss == pytest.approx(float(((r * keep) ** 2).mean()), rel=1e-5)
    k = 3
    ctde = make_multi_agent(
        "ctde", "td3", k, 5, 7, 4, overrides={**_ANCHORED, "bc_free_channels": [2]}, base=_frozen(5 + k, 4)
    )
    flat = torch.randn(16, 7 + k * 5)
    obs = flat[:, 7:].reshape(16, k, 5)
    rows = torch.cat([obs, torch.eye(k).expand(16, k, k)], -1).reshape(16 * k, 5 + k)
    r = ctde.actors.nets[0].residual(rows).detach()
    batch = {"obs": flat, "action": torch.zeros(16, k * 4), "reward": torch.randn(16), "next_obs": flat}
    info = ctde.update({**batch, "done": torch.zeros(16)}, {"obs": flat, "action": torch.zeros(16, k * 4)})
    assert info["bc_loss"] == pytest.approx(float(((r * keep) ** 2).mean()), rel=1e-5)
    for bad in ((4,), (-1,), (True,)):
        with pytest.raises(ValueError, match="bc_free_channels"):
            TD3Config(**_ANCHORED, bc_free_channels=bad)
    with pytest.raises(ValueError, match="bc_free_channels"):
        TD3Config(bc_free_channels=(0,))  # no residual_scale: no channel to free


def test_a_ramped_residual_starts_as_its_base_exactly():
    base = _frozen(5, 4)
    cfg = TD3Config(residual_scale=(0.5,), residual_ramp_updates=10, learning_starts=0, batch_size=8)
    learner = make_gdmtd3(5, 4, cfg, seed=0, base=base)
    obs = np.random.default_rng(0).normal(size=(8, 5)).astype(np.float32)
    with torch.no_grad():
        np.testing.assert_array_equal(learner.act(obs, explore=False), base(torch.as_tensor(obs)).numpy())
    assert float(learner.actor_target.ramp) == 0.0
    for updates, share in ((0, 0.0), (5, 0.0), (10, 0.5), (20, 1.0)):
        set_residual_ramp((learner.actor,), dataclasses.replace(cfg, critic_warmup=5), updates)
        assert float(learner.actor.ramp) == share


def test_critic_warmup_holds_the_actor_or_moves_it_by_behaviour_cloning_alone():
    cfg = TD3Config(critic_warmup=4, policy_delay=1, learning_starts=0, batch_size=16)
    learner = make_td3(3, 2, cfg, seed=0)
    batch = {k: torch.randn(16, *s) for k, s in (("obs", (3,)), ("action", (2,)), ("next_obs", (3,)))}
    batch.update(reward=torch.randn(16), done=torch.zeros(16))
    start = [p.clone() for p in learner.actor.parameters()]
    for _ in range(4):
        info = learner.update(batch)
        assert "actor_loss" not in info
    assert all(torch.equal(a, b) for a, b in zip(start, learner.actor.parameters()))
    assert "actor_loss" in learner.update(batch)  # the fifth update: the Q term is on
    bc = make_td3(3, 2, dataclasses.replace(cfg, bc_weight=1.0), seed=0)
    demo = {"obs": batch["obs"], "action": torch.full((16, 2), 0.5)}
    losses = [bc.update(batch, demo)["bc_loss"] for _ in range(4)]
    assert losses[-1] < losses[0]  # cloning alone while the critic warms up


def test_multi_agent_residual_on_a_trained_clone_starts_as_the_clone(tmp_path):
    """A DAgger clone (ctde) frozen under a ctde GDMTD3 residual: the fine-tune's first policy is the clone's."""
    env = {"num_uavs": 4, "episode_length": 6, "action_mode": "formation", "observation": "phase"}
    clone = TrainConfig(algo="dagger", setting="ctde", episodes=2, eval_every=0, eval_episodes=1, env=env)
    train(clone, tmp_path / "clone", progress=False)
    cfg = TrainConfig(
        algo="gdmtd3",
        setting="ctde",
        episodes=1,
        eval_every=0,
        eval_episodes=1,
        env=env,
        residual_base=str(tmp_path / "clone"),
        demonstrations=1,
        demonstrations_from="endfire",
        agent={"learning_starts": 0, "batch_size": 8, "residual_scale": [0.1], "residual_ramp_updates": 1000},
    )
    base = load_base_policy(cfg.residual_base, cfg)
    _, dagger, _ = load_trained(tmp_path / "clone")
    from swarm_env.array_env import SwarmArrayEnv

    obs, _ = SwarmArrayEnv(cfg.swarm_config()).reset(seed=3)
    rows = np.concatenate([obs.obs, np.eye(4, dtype=np.float32)], axis=1)
    np.testing.assert_allclose(base(torch.as_tensor(rows)).numpy(), dagger.act(obs, explore=False), atol=1e-5)
    agent = make_multi_agent(
        "ctde", "gdmtd3", 4, obs.obs.shape[1], obs.state.shape[0], 11, overrides=cfg.agent, base=base
    )
    np.testing.assert_allclose(agent.act(obs, explore=False), dagger.act(obs, explore=False), atol=1e-5)
    train(cfg, tmp_path / "fine", progress=False)  # the whole path runs, demonstrations in the formation mode


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"algo": "sac", "residual_base": "CLONE"}, "residual_base needs --algo td3 or gdmtd3"),
        ({"algo": "td3", "residual_base": "/nowhere"}, "residual_base must be a --algo dagger run folder"),
        (
            {"algo": "td3", "demonstrator": {"pattern": "binomial"}, "demonstrations": 1},
            "demonstrations_from='endfire'",
        ),
    ],
)
def test_offline_online_config_errors_name_the_option(changes, message, tmp_path):
    if changes.get("residual_base") == "CLONE":
        (tmp_path / "checkpoint.pt").write_bytes(b"")
        changes = {**changes, "residual_base": str(tmp_path)}
    with pytest.raises(ConfigError, match=message):
        TrainConfig(**changes)


def test_td3_config_rejects_bad_offline_online_values():
    for field, value in (("demo_fraction", 1.0), ("critic_warmup", -1), ("noise_scale", (-0.1,))):
        with pytest.raises(ValueError, match=field):
            TD3Config(**{field: value})


def test_cloning_in_reach_units_weighs_each_channel_by_its_reach():
    from agents.residual import bc_error, bc_reach

    cfg = TD3Config(residual_scale=(1.0, 0.01, 0.0), bc_in_reach=True)
    reach = bc_reach(cfg, 6, torch.device("cpu"))
    np.testing.assert_allclose(
        reach.numpy(), [1.0, 0.01, 1.0] * 2, rtol=1e-6
    )  # a channel with no reach counts in action units
    pi = torch.tensor([[0.5, 0.01, 0.2, 0.0, 0.0, 0.0]])
    # by hand: ((0.5 / 1)^2 + (0.01 / 0.01)^2 + (0.2 / 1)^2) / 6 = (0.25 + 1 + 0.04) / 6
    assert float(bc_error(pi, torch.zeros(1, 6), reach)) == pytest.approx(1.29 / 6, rel=1e-6)
    assert float(bc_error(pi, torch.zeros(1, 6), None)) == pytest.approx((0.25 + 1e-4 + 0.04) / 6, rel=1e-5)
    assert bc_reach(TD3Config(residual_scale=(1.0,)), 6, torch.device("cpu")) is None


@pytest.mark.parametrize("setting", ["ctde", "independent"])
def test_multi_agent_batches_draw_their_share_from_the_demonstrations(setting, monkeypatch):
    """demo_fraction reaches every multi-agent learner's batches (RLPD's 50/50), not only the flat one's."""
    k, d, s_dim = 2, 3, 4
    agent = make_multi_agent(
        setting, "td3", k, d, s_dim, 2, overrides={"learning_starts": 0, "batch_size": 8, "demo_fraction": 0.5}
    )
    rows = lambda n, r: (  # noqa: E731
        (np.zeros((n, s_dim), np.float32), np.zeros((n, k, d), np.float32)),
        np.zeros((n, k, 2), np.float32),
        np.full(n, r, np.float32),
        (np.zeros((n, s_dim), np.float32), np.zeros((n, k, d), np.float32)),
        np.zeros(n, np.float32),
    )
    agent.add_demonstrations(*rows(4, 1.0))
    seen = []
    from agents.td3 import TD3

    original = TD3.update if setting == "independent" else type(agent).update
    monkeypatch.setattr(
        TD3 if setting == "independent" else type(agent),
        "update",
        lambda self, batch, demo=None: seen.append(batch["reward"].clone()) or original(self, batch, demo),
    )
    obs, action, _, next_obs, done = rows(20, 0.0)
    agent.observe(obs, action, np.zeros(20, np.float32), next_obs, done, done)
    # the last 4 of every 8 rows come from the demonstrations (reward 1); the replay half may hold some too (DDPGfD)
    assert seen and all(bool((r[4:] == 1.0).all()) for r in seen)
    assert any(bool((r[:4] == 0.0).any()) for r in seen)


def test_residual_ppo_policy_starts_as_its_clone_and_has_the_gaussian_log_density():
    """studies/residual_ppo.py's policy: at the start its mean is the frozen clone's action exactly (the last
    layer is zero), and its log-probability is the closed-form Gaussian density over the channels with reach > 0."""
    from torch import nn

    from studies.residual_ppo import ResidualGaussian

    torch.manual_seed(0)
    net = nn.Sequential(nn.Linear(5, 8), nn.Tanh(), nn.Linear(8, 3))
    base = FrozenPolicy(net, np.zeros(5), np.full(5, 2.0), np.full(3, 0.1), np.full(3, 0.5))
    scale = np.array([0.2, 0.0, 0.05], np.float32)
    policy = ResidualGaussian(base, scale, hidden=16, sigma0=0.3)
    s = torch.randn(7, 5)
    np.testing.assert_array_equal(policy.mean(s).detach().numpy(), base(s).numpy())
    a = torch.randn(7, 3) * 0.1
    mu, std = base(s).numpy(), scale * 0.3
    by_hand = sum(
        -0.5 * ((a.numpy()[:, c] - mu[:, c]) / std[c]) ** 2 - np.log(std[c]) - 0.5 * np.log(2 * np.pi) for c in (0, 2)
    )
    np.testing.assert_allclose(policy.log_prob(s, a).detach().numpy(), by_hand, rtol=1e-5)


def test_q_gated_base_acts_with_the_higher_valued_proposal_and_bootstraps_from_the_better_one():
    """IBRL's gate against hand-set critics: a critic that prefers actions near +1 picks the actor's action where it
    lies above the base's, the base's elsewhere; the TD target is the larger of the two proposals' targets."""
    from agents.td3 import td_target

    base = _frozen(5, 4)
    cfg = TD3Config(residual_scale=(0.5,), q_gated_base=True, learning_starts=0, batch_size=8, exploration_noise=0.0)
    cfg = dataclasses.replace(cfg, target_smoothing=False)
    learner = make_td3(5, 4, cfg, seed=0, base=base)
    obs = torch.as_tensor(np.random.default_rng(1).normal(size=(64, 5)).astype(np.float32))
    with torch.no_grad():
        actor_act, base_act = learner.actor(obs).clamp(-1, 1), base(obs)
        q_sum = lambda o, a: a.sum(dim=-1, keepdim=True)  # noqa: E731 - the hand-set critic
        gated = learner._gate(q_sum, obs, base_act, actor_act)
    pick_actor = actor_act.sum(-1) > base_act.sum(-1)
    assert 0 < int(pick_actor.sum()) < 64  # both proposals win somewhere
    np.testing.assert_array_equal(gated[pick_actor].numpy(), actor_act[pick_actor].numpy())
    np.testing.assert_array_equal(gated[~pick_actor].numpy(), base_act[~pick_actor].numpy())
    # act() goes through the same gate with the learner's own critic 1
    with torch.no_grad():
        expected = learner._gate(learner.critic.q1, obs, base_act, actor_act).numpy()
    np.testing.assert_array_equal(learner.act(obs.numpy(), explore=False), expected)
    # the bootstrap: the larger of the actor's and the base's targets (smoothing off: no noise to match)
    reward, done, nxt = torch.ones(16), torch.zeros(16), obs[:16]
    with torch.no_grad():
        y_actor = td_target(learner.critic_target, nxt, learner.actor_target(nxt), reward, done, cfg.gamma)
        y_base = td_target(learner.critic_target, nxt, base(nxt), reward, done, cfg.gamma)
    y = learner.td_target(nxt, reward, done)
    np.testing.assert_allclose(y.numpy(), torch.maximum(y_actor, y_base).numpy(), rtol=1e-6)
    assert bool((y_base > y_actor).any()) and bool((y_actor > y_base).any())  # both proposals bootstrap somewhere
    plain = make_td3(5, 4, dataclasses.replace(cfg, q_gated_base=False), seed=0, base=base)
    np.testing.assert_allclose(plain.td_target(nxt, reward, done).numpy(), y_actor.numpy(), rtol=1e-6)


def test_q_gated_bootstrap_smooths_both_proposals_with_the_learners_own_noise_eq_25():
    """With target smoothing each proposal gets its own clipped noise, per channel, from the training stream: the
    actor's draw first, then the base's; y = max(y(actor'), y(base))."""
    from agents.td3 import td_target

    base = _frozen(5, 4)
    cfg = TD3Config(residual_scale=(0.5,), q_gated_base=True, policy_noise=0.4, noise_clip=0.5, noise_scale=(0.5, 2.0))
    learner = make_td3(5, 4, cfg, seed=0, base=base)
    nxt = torch.as_tensor(np.random.default_rng(2).normal(size=(32, 5)).astype(np.float32))
    reward, done = torch.ones(32), torch.zeros(32)
    g = torch.Generator()
    g.set_state(learner.generator.get_state())
    scale = torch.tensor([0.5, 2.0, 0.5, 2.0])
    with torch.no_grad():
        proposals = []
        for act in (learner.actor_target(nxt), base(nxt)):
            noise = (torch.randn(act.shape, generator=g) * 0.4).clamp(-0.5, 0.5)
            proposals.append((act + noise * scale).clamp(-1, 1))
        want = torch.maximum(*(td_target(learner.critic_target, nxt, a, reward, done, cfg.gamma) for a in proposals))
    np.testing.assert_allclose(learner.td_target(nxt, reward, done).numpy(), want.numpy(), rtol=1e-6)


def test_q_gated_base_needs_a_base_and_the_flat_setting():
    with pytest.raises(ValueError, match="q_gated_base needs a frozen base"):
        make_td3(5, 4, TD3Config(q_gated_base=True), seed=0)
    with pytest.raises(ValueError, match="flat setting only"):
        make_multi_agent("ctde", "td3", 3, 6, 8, 4, overrides={"q_gated_base": True})


def test_episode_returns_write_each_rows_discounted_return_to_go_by_hand():
    """gamma 0.5, two envs in lockstep.  Env 0 earns 1, 1, 1 and ends: G = 1 + 0.5 (1 + 0.5 * 1) = 1.75, then 1.5
    and 1.  Env 1 earns 2, 0, 4 and goes on: no floor yet (-inf), then 4 more and an end: 2 + 0.5 (0 + 0.5 (4 + 0.5
    * 4)) = 3.5, 3, 6, 4."""
    from agents.buffer import EpisodeReturns

    buf = ReplayBuffer(1, 1, 64, seed=0)
    returns = EpisodeReturns(buf, 0.5)
    rows = []
    for t, (r0, r1) in enumerate([(1, 2), (1, 0), (1, 4)]):
        idx = buf.add(np.zeros((2, 1)), np.zeros((2, 1)), [r0, r1], np.zeros((2, 1)), [0, 0])
        returns.track(idx, [r0, r1], [t == 2, False])
        rows.append(idx)
    env0, env1 = [int(i[0]) for i in rows], [int(i[1]) for i in rows]
    np.testing.assert_allclose(buf.return_floor[env0], [1.75, 1.5, 1.0])
    assert np.isneginf(buf.return_floor[env1]).all()
    idx = buf.add(np.zeros((2, 1)), np.zeros((2, 1)), [0, 4], np.zeros((2, 1)), [0, 0])
    returns.track(idx, [0, 4], [False, True])
    np.testing.assert_allclose(buf.return_floor[env1 + [int(idx[1])]], [3.5, 3.0, 6.0, 4.0])
    assert np.isneginf(buf.return_floor[int(idx[0])])  # env 0's new episode is still open
    batch = buf.sample(256)
    assert "return_floor" in batch and torch.isneginf(batch["return_floor"]).any()


def test_episode_returns_leave_rows_the_ring_overwrote_without_a_floor():
    from agents.buffer import EpisodeReturns

    buf = ReplayBuffer(1, 1, 4, seed=0)
    returns = EpisodeReturns(buf, 0.9)
    for t in range(5):  # an episode longer than the ring: its first row is gone
        returns.track(buf.add([0.0], [0.0], [1.0], [0.0], [0.0]), [1.0], [t == 4])
    assert np.isneginf(buf.return_floor).all()


def test_return_floor_lifts_the_ctde_critics_target_to_the_episodes_return(monkeypatch):
    """A fresh critic's TD target for the first slot of a 4-slot episode paying 1 a slot is about 1 (its Q' is
    near 0); floored, it is the episode's 1 + 0.9 + 0.81 + 0.729 = 3.439.  The flat and independent learners refuse
    the option."""
    import agents.multi_agent as multi_agent

    k, d, s, a = 2, 3, 5, 2
    agent = make_multi_agent(
        "ctde", "td3", k, d, s, a, overrides={"return_floor": True, "gamma": 0.9, "learning_starts": 100}
    )
    state, obs = np.zeros((1, s), np.float32), np.zeros((1, k, d), np.float32)
    for t in range(4):
        agent.observe((state, obs), np.zeros((1, k, a)), [1.0], (state, obs), [False], [t == 3])
    np.testing.assert_allclose(agent.buffer.return_floor[:4], [3.439, 2.71, 1.9, 1.0], rtol=1e-6)
    seen = []
    original = multi_agent.critic_step
    monkeypatch.setattr(multi_agent, "critic_step", lambda *args: seen.append(args[-1]) or original(*args))
    agent.update(agent.buffer.sample(64))
    first = agent.buffer.return_floor[0]
    y = seen[0]
    assert torch.all(y >= torch.as_tensor(agent.buffer.return_floor[:4]).min() - 1e-6)
    assert float(y.max()) == pytest.approx(float(first), rel=1e-6)
    with pytest.raises(ValueError, match="return_floor"):
        make_td3(5, 4, TD3Config(return_floor=True), seed=0)
    with pytest.raises(ValueError, match="return_floor"):
        make_multi_agent("independent", "td3", k, d, s, a, overrides={"return_floor": True})


def test_n_step_returns_by_hand():
    """n_step 2, gamma 0.5, one env, rewards 1, 2, 4 then the end: row 0 reads 1 + 0.5 * 2 = 2 and bootstraps from
    row 1's next state at 0.25; row 1 reads 2 + 0.5 * 4 = 4 from row 2's at 0.25; row 2, one slot left, reads 4 from
    its own at 0.5.  A sample carries the tail's next observation."""
    from agents.buffer import EpisodeReturns

    buf = ReplayBuffer(1, 1, 16, seed=0)
    returns = EpisodeReturns(buf, 0.5, n_step=2)
    for t, r in enumerate([1.0, 2.0, 4.0]):
        returns.track(buf.add([float(t)], [0.0], [r], [float(t + 1)], [0.0]), [r], [t == 2])
    np.testing.assert_allclose(buf.nstep_return[:3], [2.0, 4.0, 4.0])
    np.testing.assert_allclose(buf.nstep_discount[:3], [0.25, 0.25, 0.5])
    np.testing.assert_array_equal(buf.nstep_tail[:3], [1, 2, 2])
    batch = buf.sample(64)
    np.testing.assert_allclose(batch["nstep_next_obs"][:, 0].numpy(), np.minimum(batch["obs"][:, 0].numpy() + 2, 3))
    with pytest.raises(ValueError, match="n_step"):
        EpisodeReturns(buf, 0.5, n_step=-1)


def test_n_step_target_reads_the_measured_rewards_then_bootstraps(monkeypatch):
    """ctde, gamma 0.9, n_step 3, an episode of 4 slots paying 1: row 0's target is 1 + 0.9 + 0.81 + 0.729 Q'(s_3),
    which with the target critic's own value at s_3 is checked against the one-step target's pieces; the flat and
    independent learners refuse the option."""
    import agents.multi_agent as multi_agent
    from agents.td3 import td_target

    k, d, s, a = 2, 3, 5, 2
    agent = make_multi_agent("ctde", "td3", k, d, s, a, overrides={"n_step": 3, "gamma": 0.9, "learning_starts": 100})
    rng = np.random.default_rng(0)
    states = rng.normal(size=(5, 1, s)).astype(np.float32)
    obs = rng.normal(size=(5, 1, k, d)).astype(np.float32)
    for t in range(4):
        agent.observe((states[t], obs[t]), np.zeros((1, k, a)), [1.0], (states[t + 1], obs[t + 1]), [False], [t == 3])
    np.testing.assert_allclose(agent.buffer.nstep_return[:4], [2.71, 2.71, 1.9, 1.0], rtol=1e-6)
    np.testing.assert_allclose(agent.buffer.nstep_discount[:4], [0.729, 0.729, 0.81, 0.9], rtol=1e-6)
    seen = []
    original = multi_agent.critic_step
    monkeypatch.setattr(
        multi_agent, "critic_step", lambda *args: seen.append((args[2].clone(), args[-1])) or original(*args)
    )
    agent.update(agent.buffer.sample(32))
    critic_in, y = seen[0]
    row0 = torch.all(critic_in == torch.as_tensor(states[0]), dim=1)
    assert row0.any()
    # the target critics' value at s_3 (row 2's next state), through the target actors' action: its spread over
    # the smoothing noise bounds the check
    tail = torch.as_tensor(np.concatenate([states[3], obs[3].reshape(1, -1)], axis=1)).repeat(256, 1)
    values = [
        float(
            agent._n_step_target(
                {
                    "nstep_next_obs": tail,
                    "nstep_return": torch.zeros(256),
                    "nstep_done": torch.zeros(256),
                    "nstep_discount": torch.ones(256),
                }
            ).mean()
        )
        for _ in range(4)
    ]
    assert float(y[row0][0]) == pytest.approx(2.71 + 0.729 * np.mean(values), abs=0.729 * 0.05 + 1e-4)
    one_step = td_target(
        agent.critic_target, torch.as_tensor(states[1]), torch.zeros(1, k * a), torch.ones(1), torch.zeros(1), 0.9
    )
    assert abs(float(y[row0][0]) - float(one_step)) > 0.5  # not the one-step target
    with pytest.raises(ValueError, match="n_step"):
        make_td3(5, 4, TD3Config(n_step=3), seed=0)
    with pytest.raises(ValueError, match="n_step"):
        make_multi_agent("independent", "td3", k, d, s, a, overrides={"n_step": 3})
