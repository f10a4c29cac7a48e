"""The formation action mode: its decode against its own definition, its inverse, every view, and the
precision it keeps where the velocity mode loses the null (studies/action_precision.py, small)."""

import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test

from swarm_env import (
    FlatSwarmEnv,
    SharedRewardWrapper,
    SwarmArrayEnv,
    SwarmConfig,
    parallel_env,
    propagation,
    swarmcb_v0,
    torch_physics,
)
from swarm_env.simulator import SwarmSimulator
from swarm_env.slot import (
    FINE_OFFSET_M,
    FORMATION_ACTION_DIM,
    action_dim,
    formation_actions,
    formation_move,
    formation_targets,
    offset_range,
    phase_gradient,
    slot_outcome,
)
from swarm_env.vector import SwarmArrayVectorEnv, SwarmVectorEnv

CFG = SwarmConfig(num_uavs=8, action_mode="formation", episode_length=20)
EVE = np.array([60.0, -120.0, 0.0])


def _line(cfg=CFG, centre=(20.0, 20.0, 110.0), spacing=0.6):
    k = cfg.num_uavs
    return np.asarray(centre) + (np.arange(k) - (k - 1) / 2)[:, None] * spacing * np.array([1.0, 0.3, 0.0])


def test_action_dim_and_spaces_in_every_view():
    assert action_dim(CFG) == FORMATION_ACTION_DIM == 11 and action_dim(CFG.replace(action_mode="velocity")) == 4
    k = CFG.num_uavs
    assert parallel_env(config=CFG).action_space("uav_0").shape == (11,)
    assert FlatSwarmEnv(CFG).action_space.shape == (11 * k,)
    assert SwarmArrayEnv(CFG).act_dim == 11
    assert SwarmVectorEnv(CFG, num_envs=2).action_space.shape == (2, 11 * k)
    assert SwarmArrayVectorEnv(CFG, num_envs=2).act_dim == 11


def test_pettingzoo_and_gymnasium_conformance():
    small = CFG.replace(num_uavs=3)
    parallel_api_test(parallel_env(config=small), num_cycles=40)
    parallel_api_test(SharedRewardWrapper(parallel_env(config=small)), num_cycles=40)
    parallel_seed_test(lambda: parallel_env(config=small), num_cycles=30)
    api_test(swarmcb_v0.env(config=small), num_cycles=30)
    check_env(FlatSwarmEnv(small), skip_render_check=True)
    parallel_api_test(parallel_env(config=small.replace(num_eavesdroppers=3)), num_cycles=20)


def test_wrong_shape_names_the_agent_and_the_shape():
    env = parallel_env(config=CFG)
    env.reset(seed=0)
    actions = {a: np.zeros(11, np.float32) for a in env.agents}
    actions["uav_2"] = np.zeros(4, np.float32)
    with pytest.raises(ValueError, match=r"uav_2.*\(11,\)"):
        env.step(actions)
    with pytest.raises(ValueError, match="observed_eve"):
        slot_outcome(_line(), np.zeros((8, 11)), EVE, CFG)


def test_inverse_flies_any_reachable_move_exactly():
    rng = np.random.default_rng(0)
    low, high = (np.asarray(b) for b in CFG.uav_bounds)
    old = rng.uniform(low + 3, high - 3, (50, 8, 3))
    new = old + rng.uniform(-2.0, 2.0, old.shape) * rng.choice([0.01, 0.1, 1.0], (50, 8, 1))
    weights = rng.uniform(0, 1, (50, 8))
    eve = rng.uniform([-200, -200, 0], [240, 240, 0], (50, 3))
    actions = formation_actions(old, new, weights, eve, CFG)
    assert actions.shape == (50, 8, 11) and np.abs(actions).max() <= 1.0
    flown, outside = formation_move(old, actions, eve, CFG)
    np.testing.assert_allclose(flown, new, atol=1e-9)
    assert not outside.any()


def test_holding_a_formation_is_a_fixed_point_whatever_the_coarse_noise():
    """Zero translation and fine offsets, the current phases: the UAVs stay exactly where they are, and a coarse
    offset anywhere within the snap window of the current one changes nothing."""
    old = _line()
    hold = formation_actions(old, old, np.ones(8), EVE, CFG)
    noisy = hold.copy()
    noisy[:, 3:6] += np.random.default_rng(1).uniform(-0.9, 0.9, (8, 3)) * FINE_OFFSET_M / offset_range(CFG)
    for a in (hold, noisy):
        flown, _ = formation_move(old, a, EVE, CFG)
        np.testing.assert_allclose(flown, old, atol=1e-9)


def test_phase_channel_sets_every_relative_phase_at_the_eavesdropper():
    old = _line(spacing=0.7)
    action = formation_actions(old, old, np.ones(8), EVE, CFG)
    target = np.pi * np.where(np.arange(8) % 2 == 0, 0.0, 1.0)  # alternate 0, pi: the end-fire zero
    action[:, 9] = target / np.pi
    flown, _ = formation_move(old, action, EVE, CFG)
    centre = flown.mean(axis=0)
    g = phase_gradient(centre, EVE, CFG)
    psi = CFG.phase_constant * (flown - centre) @ g
    residual = np.angle(np.exp(1j * (psi - target)))
    assert np.ptp(np.unwrap(residual)) < 1e-6  # one common phase: every relative phase as asked
    # and the array factor at the observed eavesdropper vanishes (equal weights, phases alternating)
    assert abs(np.exp(1j * psi).sum()) < 1e-6
    assert np.abs(flown - old).max() < CFG.wavelength / np.linalg.norm(g)  # the least move: under one turn


def _field_phases(flown, eve, cfg):
    """Each UAV's phase in the exact field at ``eve``, from swarm_env.propagation's sync and per-UAV field."""
    centre, psi = flown.mean(axis=0), propagation.sync_phases(flown, cfg)
    k = flown.shape[0]
    return np.array(
        [np.angle(propagation.received_field(centre, flown, np.eye(k)[i], psi, eve, cfg)) for i in range(k)]
    )


@pytest.mark.parametrize("phases", ["first", "every"])
def test_phase_channel_sets_the_exact_phase_under_spherical_waves(phases):
    """Under propagation='spherical' the channel sets each UAV's phase in the exact field (path lengths, not the
    far-field u_E - u_B): a 4 m line 100 m above her, where the far-field rule is off by about a radian."""
    cfg = CFG.replace(propagation="spherical", num_eavesdroppers=2 if phases == "every" else 1, formation_phases=phases)
    eves = np.array([EVE, [-20.0, 90.0, 0.0]])
    seen = eves if phases == "every" else EVE
    old = _line(spacing=0.57)
    action = formation_actions(old, old, np.ones(8), seen, cfg)
    assert abs(action[:, 9:-1]).max() <= 1.0
    flown_hold, _ = formation_move(old, action, seen, cfg)
    np.testing.assert_allclose(flown_hold, old, atol=1e-9)  # its inverse holds the formation
    rng = np.random.default_rng(4)
    action[:, 9:-1] = rng.uniform(-1, 1, action[:, 9:-1].shape)
    flown, _ = formation_move(old, action, seen, cfg)
    far, _ = formation_move(old, action, seen, cfg.replace(propagation="far_field"))
    for e in range(action.shape[1] - 10):
        wanted = np.pi * action[:, 9 + e]
        exact = np.angle(np.exp(1j * (_field_phases(flown, eves[e], cfg) - wanted)))
        assert np.ptp(np.unwrap(exact)) < 1e-5  # one common phase at her: every relative phase as asked
        stale = np.angle(np.exp(1j * (_field_phases(far, eves[e], cfg) - wanted)))
        assert np.ptp(np.unwrap(stale)) > 0.3  # the far-field rule misses by far more in this world
    assert np.abs(flown - old).max() < 0.2


def test_phase_observation_reads_the_exact_phase_under_spherical_waves():
    """The phase observation's psi_k is the exact field's phase at her (up to a common one), and its array factor
    vanishes on the null the channel set."""
    cfg = CFG.replace(propagation="spherical", observation="phase")
    old = _line(spacing=0.57)
    action = formation_actions(old, old, np.ones(8), EVE, cfg)
    action[:, 9] = np.where(np.arange(8) % 2 == 0, -0.5, 0.5)
    flown, _ = formation_move(old, action, EVE, cfg)
    sim = SwarmSimulator(cfg, 1)
    sim.reset(0, 0)
    sim.positions[0], sim.weights[0] = flown, 1.0
    sim.eve = sim.eve._replace(position_xy=np.array([[EVE[:2]]]))
    cos_psi, sin_psi, af, _ = sim.phase_features()
    psi = np.arctan2(sin_psi[0, 0], cos_psi[0, 0])
    exact = np.angle(np.exp(1j * (psi - _field_phases(flown, EVE, cfg))))
    assert np.ptp(np.unwrap(exact)) < 1e-6
    assert np.abs(af).max() < 1e-6


def test_torch_twin_refuses_the_spherical_phase_channel():
    with pytest.raises(ValueError, match="propagation='spherical'"):
        torch_physics.formation_move(
            torch.zeros(8, 3, dtype=torch.float64),
            torch.zeros(8, 11, dtype=torch.float64),
            torch.tensor(EVE),
            CFG.replace(propagation="spherical"),
        )


def test_edge_shifts_the_formation_rigidly_and_flags_the_uavs():
    old = _line(centre=(35.0, 20.0, 110.0))
    action = formation_actions(old, old, np.ones(8), EVE, CFG)
    action[:, 0] = 1.0  # everyone votes full speed +x: the line would leave the area
    commanded = formation_targets(old, action, EVE, CFG)
    flown, outside = formation_move(old, action, EVE, CFG)
    high = np.asarray(CFG.uav_bounds[1])
    assert commanded[:, 0].max() > high[0] + 10 and flown[:, 0].max() == pytest.approx(high[0])
    np.testing.assert_allclose(flown - flown.mean(0), commanded - commanded.mean(0), atol=1e-9)  # not bent
    assert outside.all()  # every commanded position left the area: each UAV is flagged (and penalised)


def test_translation_is_the_mean_of_the_votes_and_speed_is_limited():
    old = _line()
    action = formation_actions(old, old, np.ones(8), EVE, CFG)
    action[0, 0] = 1.0  # one agent of 8 votes full speed +x
    flown, _ = formation_move(old, action, EVE, CFG)
    assert (flown - old)[:, 0].mean() == pytest.approx(CFG.max_speed_horizontal / 8, rel=1e-9)
    far = formation_actions(old, old, np.ones(8), EVE, CFG)
    far[:, 3] = -0.9  # a coarse offset 36 m away: every UAV flies at most V_max for one slot
    flown, _ = formation_move(old, far, EVE, CFG)
    assert np.linalg.norm((flown - old)[:, :2], axis=-1).max() <= CFG.max_speed_horizontal + 1e-9


def test_torch_twin_matches_numpy():
    rng = np.random.default_rng(3)
    low, high = (np.asarray(b) for b in CFG.uav_bounds)
    old = rng.uniform(low, high, (20, 8, 3))
    actions = rng.uniform(-1, 1, (20, 8, 11))
    eve = rng.uniform([-200, -200, 0], [240, 240, 0], (20, 3))
    flown, _ = formation_move(old, actions, eve, CFG)
    twin = torch_physics.formation_move(torch.tensor(old), torch.tensor(actions), torch.tensor(eve), CFG)
    np.testing.assert_allclose(twin.numpy(), flown, atol=1e-9)


def test_formation_mode_keeps_the_precision_the_velocity_mode_loses():
    """The causal controller's own moves through 1/4096 rounding + 0.1 % noise (the benchmark, 2 episodes of 40
    slots at K = 4): the velocity mode keeps under half of the unperturbed secrecy, the formation mode over 90 %."""
    from studies.action_precision import fly

    cfg = SwarmConfig(num_uavs=4, episode_length=40)
    seeds = [5_200_000, 5_200_001]
    reference = fly(cfg, "velocity", None, 1, 0.0, seeds)
    velocity = fly(cfg, "velocity", slice(0, None), 4096, 0.001, seeds)
    formation = fly(cfg, "formation", slice(0, None), 4096, 0.001, seeds)
    assert reference > 4.0
    assert velocity < 0.5 * reference
    assert formation > 0.9 * reference
