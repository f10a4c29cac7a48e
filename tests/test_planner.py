"""agents.planner: decision-time planning on the slot's reward model.

Truths: the paper's flight power (its least-power speed, found here on a grid of swarm_env.physics.flight_power,
which tests/test_physics.py checks against eq. (4)), and the planner's own contract (it never acts with less
than the model pays its proposal; with nothing to try it flies the proposal)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from agents.planner import PlannedPolicy, SlotPlanner, SlotPlannerConfig
from swarm_env import physics
from swarm_env.config import SwarmConfig
from swarm_env.flat import hold_action
from swarm_env.reward_model import FormationRewardModel

CFG = SwarmConfig(num_uavs=4, action_mode="formation", observation="phase", formation_offsets="relative")


def _state(cfg: SwarmConfig, centre=(0.0, 0.0, 0.0)) -> np.ndarray:
    """A flat state: a 4-UAV square of 2 m sides hovering around ``centre`` (offset from the area's middle,
    m), the eavesdropper 30 m off, one slot after she stood 5 m further."""
    low, high = (np.asarray(b) for b in cfg.uav_bounds)
    middle = (low + high) / 2 + np.asarray(centre)
    square = np.array([[-1.0, -1, 0], [1, -1, 0], [-1, 1, 0], [1, 1, 0]])
    positions = torch.tensor(middle + square).unsqueeze(0)
    eve = torch.tensor([[middle[0] + 30.0, middle[1], 0.0]])
    model = FormationRewardModel(cfg)
    state = model.encode(positions, torch.ones(1, 4, dtype=torch.float64), eve, eve - torch.tensor([[5.0, 0, 0]]))
    return state.numpy()


@pytest.mark.parametrize(
    "field, value",
    [
        ("candidates", -1),
        ("refine_steps", 1.5),
        ("draws", 0),
        ("seed", True),
        ("refine_lr", 0.0),
        ("refine_lr", np.nan),
    ],
)
def test_config_names_the_bad_field(field, value):
    with pytest.raises(ValueError, match=field):
        SlotPlannerConfig(**{field: value})


def test_bad_proposals_are_named():
    planner = SlotPlanner(CFG)
    state = _state(CFG)
    with pytest.raises(ValueError, match="proposals must be"):
        planner.plan(state, np.zeros((1, 43)))
    bad = hold_action(state, CFG).copy()
    bad[0, 3] = np.nan
    with pytest.raises(ValueError, match="proposals hold non-finite"):
        planner.plan(state, bad)


def test_with_nothing_to_try_it_flies_the_proposal():
    state = _state(CFG)
    proposal = np.clip(hold_action(state, CFG) + 0.3, -1, 1).astype(np.float32)
    planner = SlotPlanner(CFG, SlotPlannerConfig(candidates=0))
    np.testing.assert_array_equal(planner.plan(state, proposal), proposal)
    assert planner.last_gain == pytest.approx([0.0])


def test_the_plan_is_never_worse_than_the_proposal_on_the_model():
    states = np.concatenate([_state(CFG, (dx, 0.0, 0.0)) for dx in (-5.0, 0.0, 5.0)])
    proposal = hold_action(states, CFG)
    planner = SlotPlanner(CFG, SlotPlannerConfig(candidates=16, refine_steps=5))
    planner.plan(states, proposal)
    assert np.all(planner.last_gain >= 0.0)


def test_an_energy_bound_plan_cruises_at_the_least_power_speed():
    """With the energy term weighted 1000x, the secrecy rate is noise: the best translation is the speed of
    least flight power (about 10.1 m/s for the paper's rotor), where hovering is the power's local maximum."""
    cfg = CFG.replace(energy_weight=1000.0)
    state = _state(cfg)
    planner = SlotPlanner(cfg, SlotPlannerConfig(candidates=512, seed=3))
    action = planner.plan(state, hold_action(state, cfg)).reshape(4, 11)
    speed = np.hypot(*action[:, :2].mean(0)) * cfg.max_speed_horizontal
    grid = np.linspace(0.0, cfg.max_speed_horizontal, 20_001)
    power = physics.flight_power(np.stack([grid, 0 * grid, 0 * grid], -1)[:, None, :], cfg)[:, 0]
    assert speed == pytest.approx(grid[np.argmin(power)], abs=1.0)
    assert 9.0 < speed < 11.2


def test_planned_policy_keeps_the_observation_shape():
    state = _state(CFG)
    policy = PlannedPolicy(lambda s: hold_action(s, CFG), SlotPlanner(CFG, SlotPlannerConfig(candidates=4)))
    assert policy(state[0]).shape == (44,)
    assert policy(np.repeat(state, 2, 0)).shape == (2, 44)


def test_dagger_flies_the_planned_action_and_refuses_a_missing_planner():
    from agents.dagger import DAgger, DAggerConfig

    cfg = DAggerConfig(hidden=(8,), plan_candidates=8)
    expert = lambda s: hold_action(s, CFG)  # noqa: E731
    with pytest.raises(ValueError, match="plan_candidates > 0 needs planner="):
        DAgger(26, 44, expert, cfg)
    with pytest.raises(ValueError, match="plan_candidates must be an integer >= 0"):
        DAggerConfig(plan_candidates=-2)
    planner = SlotPlanner(CFG, SlotPlannerConfig(candidates=8))
    agent = DAgger(26, 44, expert, cfg, planner=planner)
    plain = DAgger(26, 44, expert, DAggerConfig(hidden=(8,)))
    state = _state(CFG)
    acted, proposal = agent.act(state, explore=False), plain.act(state, explore=False)
    model = FormationRewardModel(CFG, draws=64)
    paid = [model(torch.as_tensor(state), torch.as_tensor(a).reshape(1, -1)).item() for a in (acted, proposal)]
    assert not np.allclose(acted, proposal)
    assert paid[0] > paid[1]


def test_the_planner_option_is_refused_outside_the_flat_setting():
    from train.config import ConfigError, TrainConfig
    from train.loop import build_agent, make_env

    cfg = TrainConfig(
        algo="dagger",
        setting="ctde",
        env={"observation": "phase", "action_mode": "formation"},
        agent={"plan_candidates": 4, "hidden": [8]},
    )
    with pytest.raises(ConfigError, match="plan_candidates"):
        build_agent(cfg, make_env(cfg))
