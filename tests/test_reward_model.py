"""The differentiable reward model against the env's own slot, and its gradient against finite differences."""

import numpy as np
import pytest
import torch

from swarm_env import FlatSwarmEnv, SwarmConfig
from swarm_env.controllers.demonstrator import EndfireDemonstrator
from swarm_env.reward_model import FormationRewardModel
from swarm_env.slot import slot_outcome

CFG = SwarmConfig(num_uavs=6, action_mode="formation", observation="phase", episode_length=10)


def _states(n=5):
    env, demo = FlatSwarmEnv(CFG), EndfireDemonstrator(CFG)
    s, _ = env.reset(seed=7_500)
    rows, actions = [], []
    for _ in range(n):
        positions, _, eve = env.joint_state()
        a = demo.act(positions, eve)
        rows.append(s)
        actions.append(a.reshape(-1))
        s, *_ = env.step(a.reshape(-1))
    return np.array(rows), np.array(actions, dtype=np.float64)


def test_model_is_the_env_slot_averaged_over_its_draws():
    model = FormationRewardModel(CFG, draws=4, beta=200.0)
    states, actions = _states()
    positions, eve = model.decode(torch.tensor(states))
    eves = model.eve_draws(eve)
    value = model.expected_reward(positions, eve, torch.tensor(actions, dtype=torch.float64), eves).numpy()
    k = CFG.num_uavs
    exact = []
    for n in range(len(states)):
        pos = np.broadcast_to(positions[n].numpy(), (4, k, 3))
        act = np.broadcast_to(actions[n].reshape(k, -1), (4, k, 11))
        _, _, outcome = slot_outcome(
            pos, act, eves[n].numpy(), CFG, observed_eve=np.broadcast_to(eve[n].numpy(), (4, 3))
        )
        exact.append(outcome.team_reward.mean())
    # float32 states (um), the softplus (beta 200: < 0.01 bps/Hz where R_SE > 0.05) and no collisions here
    np.testing.assert_allclose(value, exact, atol=0.02)


def test_gradient_matches_finite_differences():
    model = FormationRewardModel(CFG, draws=4)
    states, actions = _states(3)
    positions, eve = model.decode(torch.tensor(states))
    eves = model.eve_draws(eve)
    a = torch.tensor(actions, dtype=torch.float64, requires_grad=True)
    model.expected_reward(positions, eve, a, eves).sum().backward()
    rng = np.random.default_rng(0)
    for _ in range(5):
        i, j = rng.integers(len(states)), rng.integers(actions.shape[1])
        h = 1e-6
        plus, minus = actions.copy(), actions.copy()
        plus[i, j] += h
        minus[i, j] -= h
        f = lambda x: float(model.expected_reward(positions, eve, torch.tensor(x), eves).sum())  # noqa: E731
        assert a.grad[i, j].item() == pytest.approx((f(plus) - f(minus)) / (2 * h), rel=1e-3, abs=1e-4)


def test_model_needs_the_formation_mode():
    with pytest.raises(ValueError, match="formation"):
        FormationRewardModel(SwarmConfig())


def _flown(horizon=6, seed=7_600):
    """The env flown by the demonstrator: (states (horizon + 1, S), eavesdropper positions (horizon, 3) m at
    each slot's pay time, positions after each slot (horizon, K, 3) m, team rewards (horizon,))."""
    env, demo = FlatSwarmEnv(CFG), EndfireDemonstrator(CFG)
    s, _ = env.reset(seed=seed)
    states, eves, trail, rewards = [s], [], [], []
    for _ in range(horizon):
        s, r, *_ = env.step(demo.act_on_states(s[None])[0])
        positions, _, eve = env.joint_state()
        states.append(s), eves.append(eve), trail.append(positions), rewards.append(r)
    return np.array(states), np.array(eves), np.array(trail), np.array(rewards)


def test_encode_is_the_simulators_phase_state():
    model = FormationRewardModel(CFG)
    env = FlatSwarmEnv(CFG)
    s, _ = env.reset(seed=7_700)
    s, *_ = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    previous = env.joint_state()[2]
    s, *_ = env.step(EndfireDemonstrator(CFG).act_on_states(s[None])[0])
    positions, weights, eve = env.joint_state()
    t = lambda x: torch.tensor(np.asarray(x, dtype=np.float64))[None]  # noqa: E731
    np.testing.assert_allclose(model.encode(t(positions), t(weights), t(eve), t(previous))[0].numpy(), s, atol=1e-6)


def test_rollout_flies_the_env_slots():
    """Fed the env's own eavesdropper path, the window is the env's episode: the same positions (to the
    float32 state's micrometres) and the same team rewards (softplus at beta 200, no collisions here)."""
    horizon = 6
    states, eves, trail, rewards = _flown(horizon)
    demo = EndfireDemonstrator(CFG)
    policy = lambda s: torch.as_tensor(demo.act_on_states(s.detach().numpy()))  # noqa: E731
    model = FormationRewardModel(CFG, beta=200.0)
    value, positions = model.rollout(policy, torch.tensor(states[:1]), horizon, eve_path=torch.tensor(eves[None]))
    np.testing.assert_allclose(positions[0].numpy(), trail, atol=2e-4)
    assert float(value) == pytest.approx(rewards.mean(), abs=0.02)


def test_rollout_gradient_is_the_total_derivative_through_the_states():
    """A policy with linear feedback on the state: the window's autograd gradient matches finite differences,
    so the gradient flows through each next state the twin encodes, not only each slot's own action."""
    states, *_ = _flown(1)
    model = FormationRewardModel(CFG)
    s0 = torch.tensor(states[:1])
    a0 = torch.as_tensor(EndfireDemonstrator(CFG).act_on_states(states[:1]), dtype=torch.float64)
    path = model.eve_paths(s0, 3)
    value = lambda w: model.rollout(lambda s: a0 + s.to(torch.float64) @ w, s0, 3, eve_path=path)[0].sum()  # noqa: E731
    w = torch.zeros(states.shape[1], a0.shape[1], dtype=torch.float64, requires_grad=True)
    grad = torch.autograd.grad(value(w), w)[0]
    rng = np.random.default_rng(1)
    for _ in range(4):
        i, j = int(rng.integers(w.shape[0])), int(rng.integers(w.shape[1]))
        h = torch.zeros_like(w)
        h[i, j] = 1e-5
        fd = (float(value(h)) - float(value(-h))) / 2e-5
        assert float(grad[i, j]) == pytest.approx(fd, rel=2e-3, abs=2e-3)


def test_rollout_rejects_a_bad_horizon_and_the_paper_observation():
    with pytest.raises(ValueError, match="horizon"):
        FormationRewardModel(CFG).rollout(lambda s: s, torch.zeros(1, 36), 0)
    with pytest.raises(ValueError, match="observation"):
        FormationRewardModel(SwarmConfig(action_mode="formation")).rollout(lambda s: s, torch.zeros(1, 26), 2)


def test_out_of_area_stand_in_flags_what_the_env_flags():
    """The twin's excursion is positive exactly where the env's formation move flags a UAV out of the area,
    and the model pays the env's penalty for it once the excursion passes the ramp."""
    from swarm_env import slot, torch_physics

    states, actions = _states(4)
    model = FormationRewardModel(CFG)
    positions, eve = model.decode(torch.tensor(states))
    rng = np.random.default_rng(3)
    a = np.clip(actions + rng.normal(0.0, 0.5, actions.shape), -1, 1).reshape(len(states), CFG.num_uavs, 11)
    a[..., 3:6] = rng.uniform(-1, 1, a[..., 3:6].shape)  # coarse offsets anywhere: some past the edge
    _, excursion = torch_physics.formation_move(positions, torch.tensor(a), eve, CFG, excursion=True)
    _, outside = slot.formation_move(positions.numpy(), a, eve.numpy(), CFG)
    assert outside.any() and not outside.all()
    np.testing.assert_array_equal(excursion.numpy() > 1e-9, outside)
    far = excursion.numpy() > 0.05
    inside = torch.zeros_like(excursion)
    eves = model.eve_draws(eve)
    new = torch_physics.formation_move(positions, torch.tensor(a), eve, CFG)
    weights = torch.tensor((a[..., -1] + 1) / 2)
    gap = model.slot_reward(positions, new, weights, eves, inside) - model.slot_reward(
        positions, new, weights, eves, excursion
    )
    np.testing.assert_allclose(
        gap.numpy(),
        CFG.out_of_area_penalty * far.sum(-1)
        + CFG.out_of_area_penalty * np.where(far, 0, excursion.numpy() / 0.05).sum(-1),
        rtol=1e-9,
    )
