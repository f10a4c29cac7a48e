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
        ("eval_refine_lr", -1e-3),
        ("eval_refine_lr", True),
        ("refine_vertical", 1),
        ("clip_vertical", None),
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


def test_the_evaluation_copy_refines_at_its_own_step_size():
    """``eval_refine_lr`` is the deployed planner's step: its evaluation copy plans as a planner built at that step
    (the truth: the same options, ``refine_lr`` set directly), and not as the training planner at its own."""
    states = np.concatenate([_state(CFG, (dx, 0.0, 0.0)) for dx in (-5.0, 5.0)])
    proposal = hold_action(states, CFG)
    opts = SlotPlannerConfig(candidates=4, refine_steps=10, refine_lr=1e-2, seed=3, eval_refine_lr=3e-3)
    deployed = SlotPlanner(CFG, opts).evaluation_copy().plan(states, proposal)
    direct = SlotPlanner(CFG, SlotPlannerConfig(candidates=4, refine_steps=10, refine_lr=3e-3, seed=3))
    np.testing.assert_array_equal(deployed, direct.plan(states, proposal))
    trained = SlotPlanner(CFG, opts).plan(states, proposal)
    assert not np.array_equal(trained, deployed)


def test_a_refinement_told_to_keep_the_altitude_never_moves_the_vertical_vote():
    """``refine_vertical=False``: every UAV's vertical translation channel is the proposal's to the bit (with no
    candidates the proposal is the best), while the other channels still move; by default the vertical moves too.
    The square's centre 5 m under the area's middle, so the vertical has room both ways."""
    states = np.concatenate([_state(CFG, (dx, 0.0, -5.0)) for dx in (-5.0, 5.0)])
    proposal = hold_action(states, CFG)
    plans = {}
    for vertical in (True, False):
        opts = SlotPlannerConfig(candidates=0, refine_steps=20, refine_lr=1e-2, refine_vertical=vertical)
        plans[vertical] = SlotPlanner(CFG, opts).plan(states, proposal).reshape(2, 4, 11)
    start = proposal.reshape(2, 4, 11)
    np.testing.assert_array_equal(plans[False][..., 2], start[..., 2])
    assert np.abs(plans[False][..., 6:] - start[..., 6:]).max() > 1e-3  # the fine offsets, phase and weight move
    assert np.abs(plans[True][..., 2] - start[..., 2]).max() > 1e-3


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


def test_plan_labels_store_the_plan_flown_where_the_network_flies_and_the_experts_label_where_it_does_not():
    """Expert iteration (``plan_labels``): a state the network flew is labelled with the planner's plan, which a
    second planner of the same seed makes again from the network's proposal, but for the UAVs' horizontal
    translation, the expert's; a state the expert flew keeps the expert's label; the option without a planner is
    refused by name."""
    from agents.dagger import DAgger, DAggerConfig

    with pytest.raises(ValueError, match="plan_labels"):
        DAggerConfig(plan_labels=True)
    expert = lambda s: hold_action(s, CFG)  # noqa: E731
    opts = SlotPlannerConfig(candidates=8, refine_steps=5)
    agent = DAgger(
        26, 44, expert, DAggerConfig(hidden=(8,), plan_candidates=8, plan_labels=True), planner=SlotPlanner(CFG, opts)
    )
    state = _state(CFG)
    done = np.array([False])
    agent.expert_flies = False
    proposal = agent.policy(agent._rows(state)[0]).reshape(1, -1)
    flown = agent.act(state, explore=True)
    agent.observe(state, flown, 0.0, state, done, done)
    again = SlotPlanner(CFG, opts).plan(state, proposal).reshape(4, 11)
    label, teacher = agent.data_label[0, 0].reshape(4, 11), expert(state)[0].reshape(4, 11)
    np.testing.assert_allclose(label[:, 2:], again[:, 2:], atol=1e-6)
    np.testing.assert_allclose(label[:, :2], teacher[:, :2], atol=1e-6)
    assert not np.allclose(again[:, 2:], teacher[:, 2:], atol=1e-3)
    agent.expert_flies = True
    agent.observe(state, agent.act(state, explore=True), 0.0, state, done, done)
    np.testing.assert_allclose(agent.data_label[1, 0], expert(state)[0], atol=1e-6)


#: The ctde setting on CFG's scenario with the energy term weighted 1000x (the least-power cruise is the best plan).
CTDE_ENV = {"observation": "phase", "action_mode": "formation", "num_uavs": 4, "formation_offsets": "relative"}


def _least_power_speed(cfg: SwarmConfig) -> float:
    grid = np.linspace(0.0, cfg.max_speed_horizontal, 20_001)
    power = physics.flight_power(np.stack([grid, 0 * grid, 0 * grid], -1)[:, None, :], cfg)[:, 0]
    return float(grid[np.argmin(power)])


@pytest.mark.parametrize("algo", ["dagger", "gdmtd3"])
def test_ctde_learners_fly_the_joint_action_planned_on_the_global_state(algo):
    """In the ctde setting the planner reads the global state and plans the UAVs' joint action: with energy
    weighted 1000x the swarm cruises at the paper's least-power speed (every UAV's translation channels alike),
    where the same learner without the planner does not."""
    from train.config import TrainConfig
    from train.loop import build_agent, make_env

    env_options = {**CTDE_ENV, "energy_weight": 1000.0}
    # the proposals are the zero action, which holds the relative formation (an untrained DAgger net's; GDMTD3 as a
    # zero-reach residual on the zero base), so the swarm's translation is every UAV's velocity
    small = (
        {"hidden": [8]} if algo == "dagger" else {"diffusion_hidden": 8, "learning_starts": 0, "residual_scale": [0.0]}
    )
    base = {} if algo == "dagger" else {"residual_base": "zero"}
    speeds = []
    for candidates in (512, 0):
        cfg = TrainConfig(
            algo=algo, setting="ctde", seed=3, env=env_options, agent={**small, "plan_candidates": candidates}, **base
        )
        env = make_env(cfg)
        obs, _ = env.reset(seed=5)
        action = build_agent(cfg, env).act(obs, explore=False)
        assert action.shape == (4, 11)
        assert np.ptp(action[:, :2], axis=0) == pytest.approx([0.0, 0.0], abs=1e-6) or candidates == 0
        speeds.append(np.hypot(*action[:, :2].mean(0)) * cfg.swarm_config().max_speed_horizontal)
    assert speeds[0] == pytest.approx(_least_power_speed(cfg.swarm_config()), abs=1.0)
    assert abs(speeds[1] - speeds[0]) > 1.0


def test_the_ctde_actor_ascends_the_slot_reward_model():
    """``model_weight``: the actors' step climbs the paper's reward of their joint action, measured on a separate
    model with other draws; without it (the critic alone, unfitted) the same steps do not."""
    from train.config import TrainConfig
    from train.loop import build_agent, make_env

    cfg_swarm = SwarmConfig(**CTDE_ENV)
    judge = FormationRewardModel(cfg_swarm, draws=64, seed=11)
    gains = {}
    for weight in (100.0, 0.0):
        cfg = TrainConfig(
            algo="td3",
            setting="ctde",
            seed=2,
            env=CTDE_ENV,
            agent={
                "learning_starts": 0,
                "batch_size": 32,
                "actor_hidden": [32],
                "model_weight": weight,
                "exploration_noise": 0.0,
                "actor_lr": 3e-3,
            },
        )
        env = make_env(cfg)
        agent = build_agent(cfg, env)
        obs, _ = env.reset(seed=1)
        states, observations = [], []
        for _ in range(40):
            action = agent.act(obs, explore=True)
            nxt, reward, term, trunc, _ = env.step(action)
            agent.observe(obs, action, reward, nxt, term, trunc)
            states.append(obs.state)
            observations.append(obs.obs)
            obs = nxt

        def paid() -> float:
            joint = agent.act(type(obs)(np.stack(states), np.stack(observations)), explore=False)
            return (
                judge(torch.as_tensor(np.stack(states)), torch.as_tensor(joint).reshape(len(states), -1)).mean().item()
            )

        before = paid()
        for _ in range(150):
            agent.update(agent.buffer.sample(32))
        gains[weight] = paid() - before
    assert gains[100.0] > 0.5 and gains[100.0] > gains[0.0] + 0.5


def test_the_planner_and_model_options_are_refused_where_no_global_state_reaches_them():
    from train.config import ConfigError, TrainConfig
    from train.loop import build_agent, make_env

    cases = [
        ("gdmtd3", "flat", {"plan_candidates": 4}, "plan_candidates"),
        ("td3", "flat", {"model_weight": 1.0}, "model_weight"),
        ("gdmtd3", "independent", {"plan_candidates": 4}, "plan_candidates"),
        ("dagger", "ctde", {"plan_candidates": 4, "network": "set"}, "plan_candidates"),
    ]
    for algo, setting, agent, field in cases:
        cfg = TrainConfig(algo=algo, setting=setting, env=CTDE_ENV, agent=agent)
        with pytest.raises(ConfigError, match=field):
            build_agent(cfg, make_env(cfg))


@pytest.mark.parametrize("algo", ["dagger", "gdmtd3"])
def test_a_checkpoint_resumes_the_planners_streams(algo):
    """An agent loaded from another's state dict plans what the original plans next (the candidates' and the
    reward model's random streams travel in the checkpoint)."""
    from train.config import TrainConfig
    from train.loop import build_agent, make_env

    small = {"hidden": [8]} if algo == "dagger" else {"diffusion_hidden": 8, "learning_starts": 0, "model_weight": 1.0}
    cfg = TrainConfig(algo=algo, setting="ctde", seed=4, env=CTDE_ENV, agent={**small, "plan_candidates": 8})
    env = make_env(cfg)
    first, second = build_agent(cfg, env), build_agent(cfg, env)
    obs, _ = env.reset(seed=2)
    first.act(obs, explore=False)
    second.load_state_dict(first.state_dict())
    for agent in (first, second):  # the diffusion actor's evaluation noise restarts as before every evaluation
        agent.seed_evaluation()
    np.testing.assert_array_equal(first.act(obs, explore=False), second.act(obs, explore=False))
    if algo == "gdmtd3":
        assert torch.equal(first.model.generator.get_state(), second.model.generator.get_state())


@pytest.mark.parametrize("algo", ["dagger", "gdmtd3"])
def test_an_evaluation_plans_the_same_whatever_the_training_planner_drew(algo):
    """Evaluation plans with its own planner, restarted at the seed before every evaluation (``seed_evaluation``),
    as the diffusion actor's evaluation noise is: a fresh agent and one whose training planner has drawn for a
    while fly the same deterministic action."""
    from train.config import TrainConfig
    from train.loop import build_agent, make_env

    small = {"hidden": [8]} if algo == "dagger" else {"diffusion_hidden": 8, "learning_starts": 0}
    cfg = TrainConfig(algo=algo, setting="ctde", seed=6, env=CTDE_ENV, agent={**small, "plan_candidates": 8})
    env = make_env(cfg)
    fresh, used = build_agent(cfg, env), build_agent(cfg, env)
    obs, _ = env.reset(seed=3)
    if algo == "dagger":
        used.expert_flies = False  # the network (untrained) flies, through the training planner
    for _ in range(5):
        used.act(obs, explore=True)
    used.act(obs, explore=False)  # an evaluation that was not restarted draws too
    for agent in (fresh, used):
        agent.seed_evaluation()
    np.testing.assert_array_equal(fresh.act(obs, explore=False), used.act(obs, explore=False))


@pytest.mark.parametrize("algo", ["dagger", "gdmtd3"])
def test_plan_eval_refine_steps_refines_the_deployed_policy_only(algo):
    """``agent.plan_eval_refine_steps`` refines the evaluation planner's plan on the model and leaves training's
    alone: the deployed action is paid at least what the unrefined plan is, on a separate model of many draws, and
    the option without a planner, or below -1, is refused by name."""
    from train.config import ConfigError, TrainConfig
    from train.loop import build_agent, make_env

    small = {"hidden": [8]} if algo == "dagger" else {"diffusion_hidden": 8, "learning_starts": 0}
    plain = {**small, "plan_candidates": 8}
    refined = {**plain, "plan_eval_refine_steps": 30}
    agents = []
    for agent_opts in (plain, refined):
        cfg = TrainConfig(algo=algo, setting="ctde", seed=5, env=CTDE_ENV, agent=agent_opts)
        env = make_env(cfg)
        agents.append(build_agent(cfg, env))
        agents[-1].seed_evaluation()
    assert agents[1].planner.opts.refine_steps == 0 and agents[1].eval_planner.opts.refine_steps == 30
    slower = TrainConfig(algo=algo, setting="ctde", env=CTDE_ENV, agent={**refined, "plan_refine_lr": 3e-3})
    assert build_agent(slower, make_env(slower)).eval_planner.opts.refine_lr == 3e-3
    deployed = TrainConfig(algo=algo, setting="ctde", env=CTDE_ENV, agent={**refined, "plan_eval_refine_lr": 3e-3})
    both = build_agent(deployed, make_env(deployed))
    assert (both.planner.opts.refine_lr, both.eval_planner.opts.refine_lr) == (1e-2, 3e-3)
    level = TrainConfig(algo=algo, setting="ctde", env=CTDE_ENV, agent={**refined, "plan_refine_vertical": False})
    kept = build_agent(level, make_env(level))
    assert not kept.planner.opts.refine_vertical and not kept.eval_planner.opts.refine_vertical
    assert both.eval_planner.opts.refine_vertical
    obs, _ = env.reset(seed=1)
    swarm = cfg.swarm_config()
    model = FormationRewardModel(swarm, draws=256, seed=11)
    state = torch.as_tensor(np.asarray(obs.state, np.float64)[None])
    paid = [
        model(state, torch.as_tensor(a.act(obs, explore=False), dtype=torch.float64).reshape(1, -1)).item()
        for a in agents
    ]
    assert paid[1] > paid[0] + 0.01
    for bad, field in (
        ({**small, "plan_eval_refine_steps": 5}, "plan_eval_refine_steps"),
        ({**small, "plan_refine_steps": 5}, "plan_refine_steps"),
        ({**plain, "plan_eval_refine_steps": -2}, "plan_eval_refine_steps"),
        ({**plain, "plan_refine_lr": 0.0}, "plan_refine_lr"),
        ({**plain, "plan_eval_refine_lr": float("inf")}, "plan_eval_refine_lr"),
        ({**plain, "plan_refine_vertical": "no"}, "plan_refine_vertical"),
    ):
        cfg = TrainConfig(algo=algo, setting="ctde", env=CTDE_ENV, agent=bad)
        with pytest.raises((ConfigError, ValueError), match=field):
            build_agent(cfg, make_env(cfg))


def test_a_clipped_plan_never_climbs_through_the_ceiling_or_sinks_through_the_floor():
    """``clip_vertical``: a square 8 m above (below) the area's middle voting a full climb (descent), 10 m in the slot,
    would command its UAVs 8 m past the ceiling (floor); the env's own move (:func:`swarm_env.slot.slot_move`, the
    truth) flags them out of the area.  Clipped, it flags none, and its top (bottom) stands just inside the face:
    the vote is lowered by about the least that fits (in action units, 0.8 of V_z = 10 m/s over a 1 s slot).
    A plan inside the range passes unchanged."""
    from swarm_env.slot import slot_move

    planner = SlotPlanner(CFG, SlotPlannerConfig(candidates=0, clip_vertical=True))
    plain = SlotPlanner(CFG, SlotPlannerConfig(candidates=0))
    low, high = (b[2] for b in CFG.uav_bounds)
    for dz, vote, face in ((8.0, 1.0, high), (-8.0, -1.0, low)):
        state = _state(CFG, (0.0, 0.0, dz))
        proposal = hold_action(state, CFG).reshape(1, 4, 11).copy()
        proposal[..., 2] = vote
        proposal = proposal.reshape(1, -1)
        positions, eve = (t.numpy() for t in planner.model.decode(torch.as_tensor(state, dtype=torch.float64)))
        for p, flagged in ((plain, 4), (planner, 0)):
            plan = p.plan(state, proposal).reshape(1, 4, 11).astype(np.float64)
            new, out, _ = slot_move(positions, plan, eve, CFG)
            assert out.sum() == flagged
        # inside by 1 mm to 3 cm: the phase snap moves a UAV along u_E - u_B by under a turn (6-12 cm) as the
        # centre moves, so the least vote that fits is found to a few cm
        assert 9e-4 < np.abs(new[..., 2] - face).min() < 0.03
        assert plan[0, 0, 2] == pytest.approx(vote - np.sign(vote) * 0.8, abs=3e-3)
    inside = hold_action(_state(CFG), CFG)
    np.testing.assert_array_equal(planner.plan(_state(CFG), inside), plain.plan(_state(CFG), inside))


def test_refinement_never_commands_a_uav_out_of_the_area_the_env_would_flag():
    """The env flags any commanded position outside the area (numpy :func:`swarm_env.slot.slot_move`, the truth
    here); refinement keeps a step only if it commands no more UAVs outside than its start.  With the model's
    out-of-area ramp switched off (penalty 0) nothing else holds the refinement inside: from a square hovering on
    each edge, the hover plan flags none, and neither may any refined one, while the refinement still gains."""
    from swarm_env.slot import slot_move

    cfg = CFG.replace(out_of_area_penalty=0.0)
    low, high = (np.asarray(b) for b in cfg.uav_bounds)
    edge = (high - low)[:2] / 2 - 1.0  # the square's outer UAVs on the area's edge
    gains = []
    for centre in ((edge[0], 0.0), (edge[0], edge[1]), (0.0, edge[1]), (-edge[0], 0.0)):
        state = _state(cfg, (*centre, 0.0))
        hover = hold_action(state, cfg)
        model = FormationRewardModel(cfg)
        positions, eve = (t.numpy() for t in model.decode(torch.as_tensor(state)))
        for seed in range(4):
            planner = SlotPlanner(cfg, SlotPlannerConfig(candidates=0, refine_steps=100, seed=seed))
            plan = planner.plan(state, hover)
            for action in (hover, plan):
                _, flagged, _ = slot_move(positions, action.reshape(1, 4, 11).astype(np.float64), eve, cfg)
                assert flagged.sum() == 0, (centre, seed)
            gains.append(planner.last_gain[0])
    assert max(gains) > 0.1
