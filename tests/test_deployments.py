import math

import numpy as np
import pytest

from swarm_env import FlatSwarmEnv, SwarmConfig
from swarm_env import physics as P
from swarm_env.controllers.deployments import DeploymentPolicy, formation_offsets

CFG = SwarmConfig(action_mode="position", episode_length=5)
LOW, HIGH = CFG.uav_bounds


def neighbour_distances(offsets):
    d = P.pairwise_distances(offsets)
    np.fill_diagonal(d, np.inf)
    return d.min(axis=1)


def test_laa_is_a_centred_line_with_half_metre_spacing():
    off = formation_offsets("laa", 8)
    np.testing.assert_allclose(np.diff(off[:, 0]), 0.5)
    np.testing.assert_allclose(off[:, 1:], 0.0)
    np.testing.assert_allclose(off.mean(axis=0), 0.0, atol=1e-12)


def test_paa_is_a_centred_grid_with_half_metre_spacing():
    off = formation_offsets("paa", 9)
    np.testing.assert_allclose(neighbour_distances(off), 0.5)
    np.testing.assert_allclose(off.mean(axis=0), 0.0, atol=1e-12)
    assert len({round(x, 9) for x in off[:, 0]}) == 3


@pytest.mark.parametrize("k, radius", [(4, 0.5), (6, 0.5), (8, 0.25 / math.sin(math.pi / 8))])
def test_caa_circle_radius_and_equal_spacing(k, radius):
    off = formation_offsets("caa", k)
    np.testing.assert_allclose(np.linalg.norm(off, axis=1), radius)
    nd = neighbour_distances(off)
    np.testing.assert_allclose(nd, nd[0])
    assert nd[0] >= 0.5 - 1e-12


@pytest.mark.parametrize("name", ["laa", "paa", "caa"])
def test_formations_fly_there_then_hover_with_full_weights(name):
    env = FlatSwarmEnv(CFG)
    env.reset(seed=0)
    policy = DeploymentPolicy(name, CFG.num_uavs, LOW, HIGH)
    _, _, _, _, first = env.step(policy.act())
    positions, weights, _ = env.joint_state()
    centre = (np.array(LOW) + np.array(HIGH)) / 2
    np.testing.assert_allclose(positions, centre + formation_offsets(name, CFG.num_uavs), atol=1e-4)
    np.testing.assert_allclose(weights, 1.0, atol=1e-6)
    assert first["energy_j"] > CFG.num_uavs * CFG.hover_power  # the flight to the formation counts
    assert first["collisions"] == 0.0
    _, _, _, _, second = env.step(policy.act())
    assert second["energy_j"] == pytest.approx(CFG.num_uavs * CFG.hover_power, rel=1e-6)


def test_random_strategy_redeploys_every_slot():
    env = FlatSwarmEnv(CFG)
    env.reset(seed=0)
    policy = DeploymentPolicy("random", CFG.num_uavs, LOW, HIGH, seed=1)
    seen = []
    for _ in range(3):
        env.step(policy.act())
        seen.append(env.joint_state()[1])
    assert not np.allclose(seen[0], seen[1]) and not np.allclose(seen[1], seen[2])


def test_unknown_deployment_is_rejected():
    with pytest.raises(ValueError, match="zigzag"):
        DeploymentPolicy("zigzag", 4, LOW, HIGH)
