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
        _, _, outcome = slot_outcome(pos, act, eves[n].numpy(), CFG, observed_eve=np.broadcast_to(eve[n].numpy(), (4, 3)))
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
