"""The strong deployments (null-steering formations beside the paper's LAA/PAA/CAA), against independent
truths: the binomial pattern's closed form, the torch twin's gradient, the numpy physics, a measured margin."""

import math

import numpy as np
import pytest
import torch

from swarm_env import FlatSwarmEnv, SwarmConfig, links
from swarm_env import physics as P
from swarm_env.controllers.strong import (
    STRONG_DEPLOYMENTS,
    StrongDeployment,
    binomial_weights,
    cube_offsets,
    endfire_spacing,
)
from swarm_env.slot import velocity_move
from swarm_env.torch_physics import rates as torch_rates
from train.evaluate import EVAL_SEED_BASE, evaluate_baselines, evaluate_controller, summarise

CFG8 = SwarmConfig(num_uavs=8)
TEST_SEED_BASE = 7_000  # far from the evaluation seeds
assert abs(TEST_SEED_BASE - EVAL_SEED_BASE) > 1_000_000


def test_binomial_weights_and_cube_closed_forms():
    np.testing.assert_allclose(binomial_weights(4), [1 / 3, 1, 1, 1 / 3])
    np.testing.assert_allclose(binomial_weights(1), [1.0])
    cube = cube_offsets(8, 0.5)
    d = P.pairwise_distances(cube) + np.eye(8)
    assert d.min() == pytest.approx(0.5) and np.allclose(cube.mean(axis=0), 0.0)
    assert np.ptp(cube, axis=0) == pytest.approx([0.5, 0.5, 0.5])


@pytest.mark.parametrize("alpha, floor", [(2.0, 0.5), (20.0, 0.505), (80.0, 0.505)])
def test_endfire_spacing_is_the_smallest_odd_multiple_above_the_floor(alpha, floor):
    spacing, zeros = endfire_spacing(alpha, floor, longest=100.0)
    m = spacing * alpha / math.pi
    assert zeros and abs(m - round(m)) < 1e-9 and round(m) % 2 == 1 and spacing >= floor
    assert spacing - 2 * math.pi / alpha < floor  # the next smaller odd multiple is below the floor
    spacing, zeros = endfire_spacing(alpha, floor, longest=0.1)
    assert not zeros and spacing == floor


def test_endfire_binomial_line_is_a_k_minus_1_fold_zero_at_the_eavesdropper():
    # Pattern multiplication: sum_k C(K-1, k) e^{j k phi} = (1 + e^{j phi})^{K-1}, zero at phi = pi.
    env = FlatSwarmEnv(CFG8)
    env.reset(seed=TEST_SEED_BASE)
    controller = StrongDeployment("endfire_binomial", CFG8)
    for _ in range(4):  # from the random start to the formation
        positions, _, eve = env.joint_state()
        env.step(controller.act(positions, eve).reshape(-1))
    positions, _, eve = env.joint_state()
    action = controller.act(positions, eve).astype(np.float64)
    targets, _ = velocity_move(positions, action, CFG8)
    weights = (action[:, 3] + 1.0) / 2.0
    np.testing.assert_allclose(np.sort(weights), np.sort(binomial_weights(8)), atol=1e-6)
    centre = targets.mean(axis=0)
    af = P.array_factor(targets, weights, CFG8.bs_position - centre, eve - centre, CFG8)
    assert abs(af) < 1e-4 * weights.sum()
    # and near her: 3 m away the (K-1)-fold zero is still deep
    af_near = P.array_factor(targets, weights, CFG8.bs_position - centre, eve + [3.0, 0, 0] - centre, CFG8)
    assert abs(af_near) < 1e-2 * weights.sum()


def test_weight_objective_matches_the_torch_twin_value_and_gradient():
    rng = np.random.default_rng(3)
    controller = StrongDeployment("line_opt", CFG8)
    pos = np.array([20.0, 20.0, 110.0]) + rng.normal(0.0, 1.0, (8, 3))
    eve = np.array([[-50.0, 30.0, 0.0], [100.0, -20.0, 0.0], [10.0, 200.0, 0.0]])
    w = rng.uniform(0.2, 1.0, 8)
    value, grad = controller.weight_objective(pos, eve)(w)
    wt = torch.tensor(w, requires_grad=True)
    r_bs, r_eve = torch_rates(torch.tensor(pos), wt, torch.tensor(eve), CFG8)
    (r_bs - r_eve).mean().backward()
    assert value == pytest.approx(float((r_bs - r_eve).mean().detach()), rel=1e-12)
    np.testing.assert_allclose(grad, wt.grad.numpy(), rtol=1e-9, atol=1e-12)
    m = P.secrecy_metrics(np.broadcast_to(pos, (3, 8, 3)), np.broadcast_to(w, (3, 8)), eve, CFG8)
    assert value == pytest.approx(float(np.mean(m.rate_bs - m.rate_eve)), rel=1e-9)


def test_optimal_weights_beat_uniform_weights_on_the_same_formation():
    controller = StrongDeployment("line_opt", CFG8)
    pos = controller._anchor(controller._fixed) + controller._fixed
    eve = np.array([-80.0, 60.0, 0.0])
    w = controller._optimal_weights(pos, eve)
    assert np.all((w >= 0) & (w <= 1))
    m_opt = P.secrecy_metrics(pos, w, eve, CFG8)
    m_one = P.secrecy_metrics(pos, np.ones(8), eve, CFG8)
    assert float(m_opt.secrecy_rate) > float(m_one.secrecy_rate) + 0.5


def test_strong_deployments_beat_the_paper_line_on_seeded_episodes():
    # Measured on 3 episodes: end-fire binomial ~7, line + optimal weights ~4.4, LAA ~2.6 bps/Hz.
    out = {}
    for name in ("endfire_binomial", "line_opt"):
        out[name] = summarise(evaluate_controller(CFG8, StrongDeployment(name, CFG8), 3, seed_base=TEST_SEED_BASE))
    from swarm_env.controllers.deployments import DeploymentPolicy
    from train.evaluate import evaluate

    paper = CFG8.replace(action_mode="position")
    laa = DeploymentPolicy("laa", 8, *paper.uav_bounds)
    laa_s = summarise(evaluate(FlatSwarmEnv(paper), laa.act, 3, seed_base=TEST_SEED_BASE))["secrecy_rate"]["mean"]
    assert out["endfire_binomial"]["secrecy_rate"]["mean"] > 2.0 * laa_s
    assert out["line_opt"]["secrecy_rate"]["mean"] > 1.3 * laa_s
    for s in out.values():  # only the first slot's straight flights from the random start may meet
        assert s["collisions"]["mean"] <= 1.0


def test_evaluate_baselines_lists_the_strong_ones_and_they_fit():
    cfg = SwarmConfig(num_uavs=4, episode_length=3)
    results = evaluate_baselines(cfg, 1, weight_iterations=5)
    assert list(results) == ["random", "laa", "paa", "caa", *STRONG_DEPLOYMENTS]
    assert "endfire_binomial" not in evaluate_baselines(cfg, 1, strong=False)


def test_strong_deployment_rejects_bad_input():
    with pytest.raises(ValueError, match="unknown strong deployment 'star'"):
        StrongDeployment("star", CFG8)
    with pytest.raises(ValueError, match="spacing"):
        StrongDeployment("line_opt", CFG8, spacing=0.1)
    with pytest.raises(ValueError, match="velocity"):
        StrongDeployment("line_opt", CFG8.replace(action_mode="position"))
    controller = StrongDeployment("endfire_binomial", CFG8)
    with pytest.raises(ValueError, match="eve_position"):
        controller.act(np.zeros((8, 3)), np.array([np.nan, 0.0, 0.0]))


def test_compact_formation_weights_null_every_eavesdropper():
    """With two eavesdroppers the per-slot weights of the line formation serve both: at the same positions,
    against the worse of the two (the strongest-eavesdropper R_SE of the physics), they leave a higher
    secrecy rate than weights that null only the eavesdropper with the strongest channel (measured on 4
    episodes of 40 slots, seeds 700000+: 3.42 against 2.87 bps/Hz; a margin of 0.2 is asserted here)."""
    cfg = CFG8.replace(num_eavesdroppers=2, episode_length=25)
    ctl = StrongDeployment("line_opt", cfg)
    env = FlatSwarmEnv(cfg)
    gains = []
    for episode in range(2):
        env.reset(seed=TEST_SEED_BASE + 40 + episode)
        for slot in range(cfg.episode_length):
            positions, _, eves = env.joint_state()
            action = ctl.act(positions, eves)
            env.step(action.reshape(-1))
            if slot < 5:  # still flying into the formation
                continue
            targets, weights, eves_paid = env.joint_state()
            strongest = eves[int(np.argmax(P.channel_gain(np.broadcast_to(targets.mean(0), eves.shape), eves, cfg)))]
            one = ctl._optimal_weights(targets, strongest)
            worst = [
                float(links.eavesdroppers_metrics(targets, w, eves_paid, cfg).secrecy_rate) for w in (weights, one)
            ]
            gains.append(worst[0] - worst[1])
    assert np.mean(gains) > 0.2, np.mean(gains)
