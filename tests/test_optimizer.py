"""The torch physics twin against the numpy physics, and the per-step optimiser's guarantees."""

import numpy as np
import pytest
import torch

from agents.optimizer import PerStepOptimizer
from agents.torch_physics import flight_power, rates
from swarm_env import SharedRewardWrapper, SwarmConfig, parallel_env
from swarm_env import physics as P

CFG = SwarmConfig(num_uavs=4, episode_length=6)


def random_state(rng, n, k=4):
    pos = rng.uniform([0, 0, 100], [40, 40, 120], (n, k, 3))
    eve = np.concatenate([rng.uniform(-200, 240, (n, 2)), np.zeros((n, 1))], -1)
    return pos, rng.uniform(0.05, 1, (n, k)), eve


def test_torch_twin_equals_numpy_physics():
    pos, w, eve = random_state(np.random.default_rng(0), 64)
    m = P.secrecy_metrics(pos, w, eve, CFG)
    r_bs, r_eve = rates(torch.tensor(pos), torch.tensor(w), torch.tensor(eve), CFG)
    np.testing.assert_allclose(r_bs.numpy(), m.rate_bs, rtol=1e-10)
    np.testing.assert_allclose(r_eve.numpy(), m.rate_eve, rtol=1e-9, atol=1e-12)
    vel = np.random.default_rng(1).uniform(-20, 20, (64, 4, 3))
    np.testing.assert_allclose(flight_power(torch.tensor(vel), CFG).numpy(), P.flight_power(vel, CFG), rtol=1e-12)


def test_gradient_matches_finite_differences_of_the_numpy_physics():
    pos, w, eve = random_state(np.random.default_rng(2), 1)
    pos, w, eve = pos[0], w[0], eve[0]
    x = torch.tensor(pos, requires_grad=True)
    wt = torch.tensor(w, requires_grad=True)
    r_bs, r_eve = rates(x, wt, torch.tensor(eve), CFG)
    (r_bs - r_eve).backward()
    h = 1e-6

    def diff(p, ww):
        m = P.secrecy_metrics(p, ww, eve, CFG)
        return float(m.rate_bs - m.rate_eve)

    for k in range(4):
        for d in range(3):
            up, down = pos.copy(), pos.copy()
            up[k, d] += h
            down[k, d] -= h
            fd = (diff(up, w) - diff(down, w)) / (2 * h)
            assert x.grad[k, d].item() == pytest.approx(fd, rel=1e-4, abs=1e-6)
        up, down = w.copy(), w.copy()
        up[k] += h
        down[k] -= h
        assert wt.grad[k].item() == pytest.approx((diff(pos, up) - diff(pos, down)) / (2 * h), rel=1e-4, abs=1e-6)


def test_optimizer_beats_random_actions_every_step_and_stays_under_the_bound():
    torch.set_num_threads(1)
    env = SharedRewardWrapper(parallel_env(config=CFG))
    env.reset(seed=3)
    opt = PerStepOptimizer(CFG, candidates=256, iterations=40, seed=0)
    rng = np.random.default_rng(0)
    while env.agents:
        pos, _, eve = env.unwrapped.joint_state()
        action = opt.act(pos, eve)
        planned = opt.exact_rewards(pos, eve, action[None])[0]
        random_actions = rng.uniform(-1, 1, (64, 4, 4))
        assert planned > opt.exact_rewards(pos, eve, random_actions).mean()
        env.step(dict(zip(env.possible_agents, action)))
        new, weights, _ = env.unwrapped.joint_state()
        secrecy = P.secrecy_metrics(new, weights, eve, CFG).secrecy_rate
        assert secrecy <= P.secrecy_rate_upper_bound(new, weights, CFG) + 1e-9


def test_optimizer_rejects_position_mode():
    with pytest.raises(ValueError, match="velocity"):
        PerStepOptimizer(CFG.replace(action_mode="position"))
