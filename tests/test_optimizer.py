"""The torch physics twin against the numpy physics, and the per-step optimiser's guarantees."""

import numpy as np
import pytest
import torch

from swarm_env import SharedRewardWrapper, SwarmConfig, parallel_env
from swarm_env import physics as P
from swarm_env.controllers.optimizer import PerStepOptimizer
from swarm_env.torch_physics import flight_power, rates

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


def _optimizer_episode(opt, seed=3):
    """Per slot: (reward planned, reward the env paid, mean exact reward of 64 random actions,
    secrecy rate, analytic bound) of one seeded episode flown by ``opt``."""
    env = SharedRewardWrapper(parallel_env(config=CFG))
    env.reset(seed=seed)
    rng = np.random.default_rng(0)
    rows = []
    while env.agents:
        pos, _, _ = env.unwrapped.joint_state()
        eve = env.unwrapped.next_eve_position()
        action = opt.act(pos, eve)
        planned = opt.exact_rewards(pos, eve, action[None])[0]
        random_mean = opt.exact_rewards(pos, eve, rng.uniform(-1, 1, (64, 4, 4))).mean()
        _, rewards, *_ = env.step(dict(zip(env.possible_agents, action)))
        new, weights, eve_now = env.unwrapped.joint_state()
        np.testing.assert_allclose(eve_now, eve)  # the oracle saw the slot's eavesdropper
        secrecy = float(P.secrecy_metrics(new, weights, eve_now, CFG).secrecy_rate)
        rows.append(
            (
                planned,
                rewards[env.possible_agents[0]],
                random_mean,
                secrecy,
                float(P.secrecy_rate_upper_bound(new, weights, CFG)),
            )
        )
    return np.array(rows)


def test_optimizer_beats_random_actions_every_step_and_stays_under_the_bound():
    torch.set_num_threads(1)
    rows = _optimizer_episode(PerStepOptimizer(CFG, candidates=128, iterations=10, seed=0))
    planned, paid, random_mean, secrecy, bound = rows.T
    np.testing.assert_allclose(paid, planned, rtol=1e-6, atol=1e-6)  # it plans with the exact reward
    assert np.all(paid > random_mean)
    # The bound takes directivity K at the BS, exact for spacings >> lambda.  At D_min = 4 lambda the
    # sinc couplings of the radiation integral can lift it slightly (measured: by <= 0.1 %); Gershgorin
    # caps the lift at 1 / (1 - (K - 1) / (c_p D_min)), since |sin x / x| <= 1 / x.
    assert np.all(secrecy <= bound + 0.01)
    lift = 1.0 / (1.0 - (CFG.num_uavs - 1) / (CFG.phase_constant * CFG.min_separation))
    assert np.all(secrecy <= np.log2(1.0 + (2.0**bound - 1.0) * lift))
    # Null steering: equal weights with evenly spread phases cancel at the eavesdropper, so the
    # secrecy rate reaches the bound (measured: >= 99.9 % of it on every slot).
    assert np.all(secrecy >= 0.98 * bound)


def test_gradient_ascent_alone_reaches_close_to_the_bound():
    """Without the closed-form null steering the Adam stage must find the null itself
    (measured on this episode: >= 99 % of the bound on every slot; coarse moves alone: 12 %)."""
    torch.set_num_threads(1)
    rows = _optimizer_episode(PerStepOptimizer(CFG, candidates=128, iterations=40, sweeps=0, seed=0))
    secrecy, bound = rows[:, 3], rows[:, 4]
    assert np.all(secrecy >= 0.9 * bound)
    coarse_only = _optimizer_episode(PerStepOptimizer(CFG, candidates=128, iterations=0, sweeps=0, seed=0))
    assert np.mean(secrecy) > np.mean(coarse_only[:, 3]) + 1.0  # the gradient stage does the work


def test_optimizer_rejects_bad_arguments():
    with pytest.raises(ValueError, match="restarts"):
        PerStepOptimizer(CFG, restarts=0)
    with pytest.raises(ValueError, match="lr"):
        PerStepOptimizer(CFG, lr=float("nan"))
    with pytest.raises(ValueError, match="eve_position"):
        PerStepOptimizer(CFG).act(np.zeros((4, 3)), np.zeros(2))


def test_optimizer_rejects_position_mode():
    with pytest.raises(ValueError, match="velocity"):
        PerStepOptimizer(CFG.replace(action_mode="position"))


def test_the_oracle_is_what_makes_the_null():
    """Planned against where the eavesdropper is at decision time (what a policy observes), the
    null has moved off it by the time the reward is computed: measured 0.42 vs 6.65 bps/Hz here."""
    from train.evaluate import evaluate_optimizer, summarise

    torch.set_num_threads(1)
    kwargs = dict(candidates=128, iterations=10)
    oracle = summarise(evaluate_optimizer(CFG, 2, **kwargs))["secrecy_rate"]["mean"]
    observed = summarise(evaluate_optimizer(CFG, 2, oracle=False, **kwargs))["secrecy_rate"]["mean"]
    assert observed < oracle / 4
