import numpy as np
import pytest

from swarm_env import SwarmConfig
from swarm_env.eavesdropper import EveState, gauss_markov_step

CFG = SwarmConfig()


def run(cfg, steps, seed=0, n=256):
    rng = np.random.default_rng(seed)
    heading = rng.uniform(-np.pi, np.pi, n)
    state = EveState(rng.uniform(-200, 240, (n, 2)), np.full(n, 5.0), heading, heading.copy())
    speeds, xs = [], []
    for _ in range(steps):
        state = gauss_markov_step(state, rng.standard_normal((n, 2)), cfg)
        speeds.append(state.speed)
        xs.append(state.position_xy)
    return state, np.array(speeds), np.array(xs)


def test_full_memory_keeps_speed_and_heading():
    cfg = CFG.replace(eve_memory=1.0)
    s0 = EveState(np.array([[0.0, 0.0]]), np.array([3.0]), np.array([0.5]), np.array([-1.0]))
    s1 = gauss_markov_step(s0, np.array([[2.0, -2.0]]), cfg)
    assert s1.speed[0] == 3.0 and s1.heading[0] == 0.5
    assert np.allclose(s1.position_xy[0], 3.0 * np.array([np.cos(0.5), np.sin(0.5)]))


def test_zero_memory_is_mean_plus_noise():
    cfg = CFG.replace(eve_memory=0.0, eve_speed_std=2.0)
    s0 = EveState(np.array([[0.0, 0.0]]), np.array([30.0]), np.array([3.0]), np.array([1.0]))
    s1 = gauss_markov_step(s0, np.array([[0.5, 0.1]]), cfg)
    assert s1.speed[0] == pytest.approx(5.0 + 2.0 * 0.5)
    assert s1.heading[0] == pytest.approx(1.0 + 0.1)


def test_stays_in_region_and_mean_speed_is_the_configured_one():
    state, speeds, xs = run(CFG, 400)
    assert np.all(xs >= -200.0) and np.all(xs <= 240.0)
    # Stationary mean of the speed process is the configured mean (floor at 0 is ~5 sigma away).
    assert speeds[50:].mean() == pytest.approx(5.0, abs=0.05)
    assert speeds[50:].std() == pytest.approx(1.0, abs=0.05)
