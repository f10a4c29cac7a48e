"""The options that make the formation mode learnable from scratch, checked against moves and penalties worked
by hand: ``formation_offsets='relative'`` (the offset channels as changes of the current offsets: its inverse,
the torch twin and every view's conformance) and ``out_of_area_shape='excursion'``."""

import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

from swarm_env import FlatSwarmEnv, SwarmConfig, parallel_env, torch_physics
from swarm_env.controllers.demonstrator import EndfireDemonstrator
from swarm_env.slot import formation_actions, formation_move, formation_targets, phase_gradient, slot_outcome

REL = SwarmConfig(num_uavs=4, action_mode="formation", formation_offsets="relative", episode_length=10)
EVE = np.array([60.0, -120.0, 0.0])
SQUARE = np.array([[18.0, 18.0, 110.0], [22.0, 18.0, 110.0], [18.0, 22.0, 110.0], [22.0, 22.0, 110.0]])


def _no_phase_shift(cfg=REL):
    """Actions whose phase channel asks for each UAV's current phase (so the phase move is zero)."""
    centre = SQUARE.mean(0)
    psi = cfg.phase_constant * (SQUARE - centre) @ phase_gradient(centre, EVE, cfg)
    a = np.zeros((4, 11))
    a[:, 9] = np.angle(np.exp(1j * psi)) / np.pi
    return a


def test_zero_offset_channels_hold_the_formation():
    a = _no_phase_shift()
    np.testing.assert_allclose(formation_targets(SQUARE, a, EVE, REL), SQUARE, atol=1e-9)


def test_offset_change_is_the_step_times_the_channel_then_recentred():
    a = _no_phase_shift()
    a[0, 3] = 0.5  # UAV 0 asks for +1 m in x (step 2 m); the mean change, 0.25 m, is removed from all four
    a[1, 7] = -1.0  # UAV 1 asks for -0.5 m in y by its fine channel
    target = formation_targets(SQUARE, a, EVE, REL)
    expected = SQUARE.copy()
    expected[0, 0] += 1.0
    expected[1, 1] -= 0.5
    expected[:, 0] -= 0.25
    expected[:, 1] += 0.125
    # the phase channel still asks for the phases of the square, so the two moved UAVs slide along g to keep them
    g = phase_gradient(SQUARE.mean(0), EVE, REL)
    g_unit = g / np.linalg.norm(g)
    off_line = (target - expected) - np.outer((target - expected) @ g_unit, g_unit)
    np.testing.assert_allclose(off_line, 0.0, atol=1e-9)
    assert np.abs((target - expected) @ g_unit).max() < REL.wavelength / np.linalg.norm(g)  # under one turn


def test_absolute_channels_mean_something_else():
    """The same action under the default absolute channels puts every UAV near the centre (offset 0): the option
    changes the decode, not only a constant."""
    a = _no_phase_shift()
    absolute = SwarmConfig(num_uavs=4, action_mode="formation", episode_length=10)
    target = formation_targets(SQUARE, a, EVE, absolute)
    assert np.abs(target - SQUARE.mean(0))[:, :2].max() < 0.2


def test_inverse_flies_any_move_within_reach():
    rng = np.random.default_rng(0)
    low, high = (np.asarray(b) for b in REL.uav_bounds)
    old = rng.uniform(low + 5, high - 5, (40, 4, 3))
    new = old + rng.uniform(-1.2, 1.2, old.shape)  # offset changes within 2.4 m: inside the 2.5 m reach
    weights = rng.uniform(0, 1, (40, 4))
    eve = rng.uniform([-200, -200, 0], [240, 240, 0], (40, 3))
    actions = formation_actions(old, new, weights, eve, REL)
    assert np.abs(actions).max() <= 1.0
    flown, outside = formation_move(old, actions, eve, REL)
    np.testing.assert_allclose(flown, new, atol=1e-9)
    assert not outside.any()


def test_torch_twin_and_numba_fall_back_agree_with_numpy():
    rng = np.random.default_rng(3)
    low, high = (np.asarray(b) for b in REL.uav_bounds)
    old = rng.uniform(low, high, (20, 4, 3))
    actions = rng.uniform(-1, 1, (20, 4, 11))
    eve = rng.uniform([-200, -200, 0], [240, 240, 0], (20, 3))
    flown, _ = formation_move(old, actions, eve, REL)
    twin = torch_physics.formation_move(torch.tensor(old), torch.tensor(actions), torch.tensor(eve), REL)
    np.testing.assert_allclose(twin.numpy(), flown, atol=1e-9)
    pytest.importorskip("numba")
    compiled = SwarmConfig(**{**REL.__dict__, "pair_kernel": "numba"})
    np.testing.assert_array_equal(formation_move(old, actions, eve, compiled)[0], flown)


def test_demonstrator_flies_the_same_moves_in_either_decode():
    """Once its line is formed (40 slots), each slot's move is within the relative channel's reach, so the
    demonstrator's action in either decode flies the same move."""
    absolute = SwarmConfig(num_uavs=4, action_mode="formation", episode_length=10)
    p = SQUARE.copy()
    for _ in range(40):
        p, _ = formation_move(p, EndfireDemonstrator(absolute).act(p, EVE), EVE, absolute)
    eve = EVE + np.array([3.0, -2.0, 0.0])  # she moved: the line turns a little
    flown = [formation_move(p, EndfireDemonstrator(cfg).act(p, eve), eve, cfg)[0] for cfg in (absolute, REL)]
    assert np.abs(flown[0] - p).max() > 1e-3  # a real move
    np.testing.assert_allclose(flown[1], flown[0], atol=1e-5)


def test_conformance_and_bad_value():
    parallel_api_test(parallel_env(REL), num_cycles=5)
    check_env(FlatSwarmEnv(REL), skip_render_check=True)
    with pytest.raises(ValueError, match="formation_offsets"):
        SwarmConfig(action_mode="formation", formation_offsets="delta")
    with pytest.raises(ValueError, match="formation_offset_step"):
        SwarmConfig(action_mode="formation", formation_offsets="relative", formation_offset_step=0.0)


def test_excursion_penalty_is_the_distance_outside_over_one_slots_reach():
    """Velocity mode, UAV 0 at x = 39 m told +20 m/s: commanded to x = 59 m, 19 m outside, so it pays the count's
    1 and 19 / 20 more; UAV 1, inside, pays nothing.  The paper's count is the default."""
    positions = np.array([[39.0, 20.0, 110.0], [10.0, 10.0, 110.0]])
    actions = np.array([[1.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0]])
    eve = np.array([60.0, -120.0, 0.0])
    base = SwarmConfig(num_uavs=2, out_of_area_penalty=2.0)
    shaped = base.replace(out_of_area_shape="excursion")
    _, _, count = slot_outcome(positions, actions, eve, base)
    _, _, excursion = slot_outcome(positions, actions, eve, shaped)
    np.testing.assert_allclose(count.penalty, [2.0, 0.0])
    np.testing.assert_allclose(excursion.penalty, [2.0 * (1.0 + 19.0 / 20.0), 0.0])
    np.testing.assert_array_equal(excursion.out_of_area, count.out_of_area)  # the info still counts UAVs
    assert count.team_reward - excursion.team_reward == pytest.approx(1.9)


def test_excursion_penalty_in_the_formation_mode():
    """The square voted +x at full speed: each commanded x is its own + 20 m, so the two at x = 22 m lie 2 m out
    (each pays 1 + 2 / 20) and the two at 18 m none (the env shifts the square back rigidly; the count flags two)."""
    cfg = REL.replace(out_of_area_shape="excursion")
    a = _no_phase_shift(cfg)
    a[:, 0] = 1.0
    _, _, outcome = slot_outcome(SQUARE, a, EVE, cfg, observed_eve=EVE)
    target = formation_targets(SQUARE, a, EVE, cfg)
    np.testing.assert_allclose(target[:, 0], SQUARE[:, 0] + 20.0, atol=0.2)  # the phase move is centimetres
    expected = (target[:, 0] > 40.0) + np.maximum(target[:, 0] - 40.0, 0.0) / 20.0
    np.testing.assert_allclose(outcome.penalty, expected, atol=1e-12)
    assert outcome.out_of_area.tolist() == [0.0, 1.0, 0.0, 1.0]
    with pytest.raises(ValueError, match="out_of_area_shape"):
        SwarmConfig(out_of_area_shape="hinge")


def test_evaluation_pays_the_papers_count():
    from train.config import TrainConfig

    cfg = TrainConfig(env={"action_mode": "formation", "out_of_area_shape": "excursion"})
    assert cfg.swarm_config().out_of_area_shape == "excursion"
    assert cfg.evaluation_swarm_config().out_of_area_shape == "count"


def test_start_altitude_band_starts_the_swarm_together_at_every_height():
    """band 2 m: in every episode the UAVs start within 2 m of each other in height, every height inside the
    altitude bounds, and over 200 episodes the floors span the range (their least near 100 m, their largest near
    118 m); the paper's draw (band 0) spreads a swarm over the range (8 draws uniform over 20 m: a spread of about
    15.6 m on average)."""
    from swarm_env.simulator import SwarmSimulator

    def starts(band: float) -> np.ndarray:
        sim = SwarmSimulator(SwarmConfig(start_altitude_band=band), 200)
        for i in range(200):
            sim.reset(i, 1000 + i)
        return sim.positions[..., 2]

    banded, paper = starts(2.0), starts(0.0)
    spread = banded.max(axis=1) - banded.min(axis=1)
    assert spread.max() <= 2.0 and banded.min() >= 100.0 and banded.max() <= 120.0
    assert banded.min(axis=1).min() < 101.0 and banded.min(axis=1).max() > 117.0
    assert (paper.max(axis=1) - paper.min(axis=1)).mean() > 12.0
    for bad in (-1.0, 20.0, float("nan")):
        with pytest.raises(ValueError, match="start_altitude_band"):
            SwarmConfig(start_altitude_band=bad)


def test_evaluation_starts_where_the_paper_does():
    from train.config import TrainConfig

    cfg = TrainConfig(env={"action_mode": "formation", "start_altitude_band": 2.0})
    assert cfg.swarm_config().start_altitude_band == 2.0
    assert cfg.evaluation_swarm_config().start_altitude_band == 0.0


def test_a_fixed_base_bounds_a_fresh_diffusion_actor_by_its_reach():
    """residual_base='zero': whatever the fresh diffusion actor outputs (its raw output spans [-1, 1]), the
    policy's deterministic action lies within ``scale`` of zero, channel by channel."""
    from agents.residual import ResidualActor, ZeroPolicy
    from agents.td3 import TD3Config, make_gdmtd3

    scale = (0.1, 0.0, 1.0)
    agent = make_gdmtd3(5, 6, TD3Config(residual_scale=scale), seed=0, base=ZeroPolicy(6))
    assert isinstance(agent.actor, ResidualActor)
    obs = np.random.default_rng(0).uniform(-1, 1, (32, 5)).astype(np.float32)
    acted = np.stack([agent.act(o, explore=False) for o in obs])
    raw = agent.actor.residual(torch.as_tensor(obs)).detach().numpy()
    assert np.abs(raw).max() > 0.5  # the network itself is not small
    assert np.all(np.abs(acted) <= np.tile(scale, 2) + 1e-6)
    assert np.abs(acted[:, 2]).max() > 0.3  # a channel of reach 1 stays free


def test_hold_action_flies_no_move_from_the_envs_own_state():
    """swarm_env.flat.hold_action from the observation alone: five slots of it leave every UAV where it started
    (to float32 rounding of the action), at the full weight; in torch it is the same action."""
    from swarm_env.flat import hold_action

    cfg = SwarmConfig(num_uavs=4, action_mode="formation", observation="phase", formation_offsets="relative")
    env = FlatSwarmEnv(cfg)
    obs, _ = env.reset(seed=3)
    start = env.unwrapped._episode.sim.positions.copy()
    for _ in range(5):
        action = hold_action(obs, cfg)
        np.testing.assert_allclose(hold_action(torch.as_tensor(obs), cfg).numpy(), action, atol=1e-6)
        assert np.all(action.reshape(4, 11)[:, 10] == 1.0)
        obs, *_ = env.step(action.astype(np.float32))
    np.testing.assert_allclose(env.unwrapped._episode.sim.positions, start, atol=1e-4)
    with pytest.raises(ValueError, match="formation_offsets='relative'"):
        from swarm_env.flat import check_hold_config

        check_hold_config(cfg.replace(formation_offsets="absolute"))


def test_hold_base_needs_the_flat_relative_phase_setting():
    from train.config import ConfigError, TrainConfig

    env = {"action_mode": "formation", "observation": "phase", "formation_offsets": "relative"}
    TrainConfig(algo="td3", residual_base="hold", env=env)
    with pytest.raises(ConfigError, match="residual_base='hold'.*observation='phase'"):
        TrainConfig(algo="td3", residual_base="hold", env={**env, "observation": "paper"})
    with pytest.raises(ConfigError, match="setting 'flat'"):
        TrainConfig(algo="td3", residual_base="hold", setting="ctde", env=env)


def test_eve_speed_schedule_flies_its_stages_in_order(tmp_path, monkeypatch):
    """Six episodes over the stages [0.5, 2, 5] m/s: two each, in order; the evaluations fly env's 5 m/s."""
    import train.loop as loop
    from train.config import ConfigError, TrainConfig

    flown = []
    original = loop.collect_episodes

    def recording(env, agent, seeds, shield=None):
        flown.append(env.config.eve_mean_speed)
        return original(env, agent, seeds, shield)

    monkeypatch.setattr(loop, "collect_episodes", recording)
    cfg = TrainConfig(
        algo="td3",
        episodes=6,
        eval_every=0,
        eve_speed_schedule=[0.5, 2.0, 5.0],
        env={"num_uavs": 2, "episode_length": 3},
        agent={"learning_starts": 1000},
    )
    loop.train(cfg, tmp_path / "run", progress=False)
    assert flown == [0.5, 0.5, 2.0, 2.0, 5.0, 5.0]
    assert cfg.evaluation_swarm_config().eve_mean_speed == 5.0
    with pytest.raises(ConfigError, match="eve_speed_schedule"):
        TrainConfig(eve_speed_schedule=[0.0, 5.0])


def test_a_residual_learners_warm_up_explores_within_its_reach():
    """The random warm-up of a learner on a fixed base draws inside base +- reach (here 0 +- 0.1 on the first of
    every two channels, 0 +- 1 on the second); a learner with no base draws over the whole box."""
    from agents.registry import make_agent
    from agents.residual import ZeroPolicy

    obs = np.zeros((400, 5), dtype=np.float32)
    on_base = make_agent("td3", 5, 4, overrides={"residual_scale": (0.1, 1.0)}, base=ZeroPolicy(4))
    free = make_agent("td3", 5, 4)
    drawn, wide = on_base.act(obs, explore=True), free.act(obs, explore=True)
    assert np.abs(drawn[:, 0::2]).max() <= 0.1 + 1e-6 and np.abs(drawn[:, 0::2]).max() > 0.09
    assert np.abs(drawn[:, 1::2]).max() > 0.9 and np.abs(wide).max() > 0.9


def test_an_angle_channel_wraps_where_the_others_clamp():
    """wrap_channels: 1.2 on a wrapped channel is the phase of -0.8 (pi a: the same angle), -1.3 that of 0.7; an
    unwrapped channel clamps.  A residual of 0.5 on a base at 0.9 then acts -0.6 there, not the bound 1."""
    from agents.residual import ResidualActor, bound

    wrap = torch.tensor([True, False])
    out = bound(torch.tensor([[1.2, 1.2], [-1.3, -1.3], [0.5, 0.5]]), wrap)
    np.testing.assert_allclose(out.numpy(), [[-0.8, 1.0], [0.7, -1.0], [0.5, 0.5]], atol=1e-6)

    class Const(torch.nn.Module):
        def __init__(self, value):
            super().__init__()
            self.value = value

        def forward(self, x):
            return torch.full((x.shape[0], 2), self.value)

    actor = ResidualActor(Const(0.9), Const(0.5), [1.0, 1.0], wrap=wrap)
    np.testing.assert_allclose(actor(torch.zeros(1, 3)).numpy(), [[-0.6, 1.0]], atol=1e-6)


def test_the_ctde_learners_exploration_wraps_an_angle_channel():
    """In the ctde setting too: an action held at 0.99 (a zero base shifted there, no residual reach) explored with
    noise of std 0.2 crosses the bound about half the time; on the wrapped channel it comes round near -1, on the
    clamped one it stops at 1 (reaching -0.5 there would take a 7-sigma draw)."""
    from agents.multi_agent import make_multi_agent
    from agents.residual import ZeroPolicy

    overrides = {
        "learning_starts": 0,
        "exploration_noise": 0.2,
        "residual_scale": (0.0, 0.0),
        "residual_shift": (0.99, 0.99),
        "wrap_channels": (1, 0),
    }
    agent = make_multi_agent("ctde", "td3", 3, 4, 6, 2, seed=0, overrides=overrides, base=ZeroPolicy(2))
    obs = np.zeros((200, 3, 4), dtype=np.float32)
    acted = agent.act((np.zeros((200, 6), dtype=np.float32), obs), explore=True)
    assert (acted[..., 0] < -0.5).mean() > 0.3  # 0.99 + N(0, 0.2) in (1, 1.5): P = 0.47
    assert acted[..., 1].min() > -0.5 and acted[..., 1].max() == 1.0
