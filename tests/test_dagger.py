"""The end-fire demonstrator (memoryless, observable, a null at the eavesdropper) and the DAgger learner."""

import numpy as np
import pytest
import torch

from agents.dagger import DAgger, DAggerConfig
from agents.registry import make_agent
from swarm_env import FlatSwarmEnv, SwarmArrayEnv, SwarmConfig, physics
from swarm_env.controllers.demonstrator import EndfireDemonstrator, positions_from_state
from swarm_env.controllers.strong import binomial_weights
from swarm_env.slot import formation_move
from train.config import ConfigError, TrainConfig
from train.evaluate import evaluate, evaluate_controller, summarise

CFG = SwarmConfig(num_uavs=8, action_mode="formation", observation="phase", episode_length=30)
SEEDS = 7_300  # test episodes, far from the evaluation seeds


def test_demonstrator_labels_are_a_function_of_each_observation():
    """The flat state and each UAV's own observation give the demonstrator's action for the env's true
    positions (float32 observations: to a few micrometres)."""
    demo = EndfireDemonstrator(CFG)
    flat, arr = FlatSwarmEnv(CFG), SwarmArrayEnv(CFG)
    state, _ = flat.reset(seed=SEEDS)
    obs, _ = arr.reset(seed=SEEDS)
    positions, _, eve = flat.joint_state()
    truth = demo.act(positions, eve)
    np.testing.assert_allclose(demo.act_on_states(state[None])[0], truth.reshape(-1), atol=2e-4)
    np.testing.assert_allclose(demo.act_on_observations(obs.obs[None])[0], truth, atol=2e-4)
    decoded, _ = positions_from_state(state[None], CFG)
    assert np.abs(decoded[0] - positions).max() < 1e-4


@pytest.mark.parametrize("pattern", ["binomial", "thue_morse"])
def test_demonstrator_holds_a_line_with_a_null_at_the_observed_eavesdropper(pattern):
    demo = EndfireDemonstrator(CFG, pattern=pattern)
    env = FlatSwarmEnv(CFG)
    env.reset(seed=SEEDS + 1)
    for _ in range(6):  # fly there (at most 20 m/s)
        positions, _, eve = env.joint_state()
        env.step(demo.act(positions, eve).reshape(-1))
    positions, weights, eve = env.joint_state()
    expected = binomial_weights(8) if pattern == "binomial" else np.ones(8)
    np.testing.assert_allclose(weights, expected, atol=1e-6)
    held, _ = formation_move(positions, demo.act(positions, eve), eve, CFG)
    assert np.abs(held - positions).max() < 0.2  # the formation holds (it only turns with her: cm per slot)
    gain = physics.secrecy_metrics(held, weights, eve, CFG)
    assert gain.gain_eve < 1e-6 * gain.gain_bs  # a deep null at where she was seen
    # and a robust one: her largest Gauss-Markov step (8 m) in any direction keeps it 40 dB below the beam
    ring = np.stack([np.cos(np.linspace(0, 2 * np.pi, 16)), np.sin(np.linspace(0, 2 * np.pi, 16)), np.zeros(16)], -1)
    moved = physics.secrecy_metrics(
        np.broadcast_to(held, (16, 8, 3)), np.broadcast_to(weights, (16, 8)), eve + 8.0 * ring, CFG
    )
    assert np.all(moved.gain_eve < 1e-4 * moved.gain_bs)


def test_level_altitude_keeps_the_swarms_height_where_hold_lowers_the_line():
    """A formed line 110 m up, one UAV 1 m under its place: 'hold' lowers the whole line to it (a vertical vote of
    -1 m over the slot, 0.1 of V_z = 10 m/s), 'level' keeps the centre at the swarm's mean altitude (a zero vote);
    'ceiling' climbs towards z_max.  Far from the area's faces, so no face clips the centre."""
    eve = np.array([-100.0, -100.0, 0.0])
    hold = EndfireDemonstrator(CFG)
    centre, offsets = hold.formation(eve, 110.0)
    assert centre[2] == pytest.approx(110.0)
    positions = centre + offsets
    positions[3, 2] -= 1.0
    mean_z = positions[:, 2].mean()
    votes = {a: EndfireDemonstrator(CFG, altitude=a).act(positions, eve)[:, 2] for a in ("hold", "level", "ceiling")}
    for vote in votes.values():  # the translation is one vote, every UAV's
        assert np.ptp(vote) == 0.0
    # hold: the centre drops to UAV 3's height less its offset, 1 m under where it stood (to 1e-4: the line's
    # direction is taken from the swarm's mean, an eighth of a metre off the centre)
    assert votes["hold"][0] == pytest.approx((110.0 - 1.0 - mean_z) / CFG.max_speed_vertical, abs=1e-4)
    assert votes["hold"][0] < -0.08
    assert abs(votes["level"][0]) < 1e-6  # the line centred at the mean: no vote
    assert votes["ceiling"][0] > 0.5  # towards the ceiling, clipped at full speed
    with pytest.raises(ValueError, match="altitude must be one of"):
        EndfireDemonstrator(CFG, altitude="up")


def test_gathering_forms_the_line_within_reach_and_flies_it_formed_to_its_anchor():
    """Eight UAVs bunched 40-50 m from the anchor corner, beyond a slot's 20 m of flight: the default teacher sends
    each straight to its place, the env's move (:func:`swarm_env.slot.formation_move`, the truth) stops every one
    short, and after a slot the swarm is no line.  ``gather=True`` forms the line round a centre every UAV
    reaches, pointed from there at her, none stopped short, so the slot ends with the line (within the phase snap's turn, 13 cm) and its
    null robust to her 8 m step; it then flies the line formed, every UAV reaching its commanded place each slot,
    and arrives at the anchor as fast as 20 m a slot allows."""
    from swarm_env.slot import formation_targets

    rng = np.random.default_rng(3)
    positions = np.array([6.0, 6.0, 110.0]) + rng.uniform(-3.0, 3.0, size=(8, 3))
    eve = np.array([-100.0, 160.0, 0.0])
    anchor, line = EndfireDemonstrator(CFG).formation(eve, float(positions[:, 2].mean()))
    ring = np.stack([np.cos(np.linspace(0, 2 * np.pi, 16)), np.sin(np.linspace(0, 2 * np.pi, 16)), np.zeros(16)], -1)

    along = line @ physics.unit_vector(line[-1] - line[0])  # each place's distance along the line, m

    def shape_error(p):  # from the end-fire line of these places pointed from p's centre at her
        centre = p.mean(axis=0)
        return np.abs(p - centre - along[:, None] * physics.unit_vector(eve - centre)).max()

    direct, _ = formation_move(positions, EndfireDemonstrator(CFG).act(positions, eve), eve, CFG)
    assert shape_error(direct) > 1.0
    gather = EndfireDemonstrator(CFG, gather=True)
    now, slots = positions, 0
    while np.linalg.norm(now.mean(axis=0)[:2] - anchor[:2]) > 0.5:
        action = gather.act(now, eve)
        commanded = formation_targets(now, action.astype(np.float64), eve, CFG)
        new, outside = formation_move(now, action, eve, CFG)
        assert not outside.any()
        np.testing.assert_allclose(new, commanded, atol=1e-6)  # nobody stopped short: its phase lands where it flies
        assert shape_error(new) < 0.13
        weights = (action[:, -1].astype(np.float64) + 1.0) * 0.5
        moved = physics.secrecy_metrics(
            np.broadcast_to(new, (16, 8, 3)), np.broadcast_to(weights, (16, 8)), eve + 8.0 * ring, CFG
        )
        assert np.all(moved.gain_eve < 1e-4 * moved.gain_bs)
        now, slots = new, slots + 1
        assert slots < 10
    distance = np.linalg.norm(anchor[:2] - positions.mean(axis=0)[:2])
    assert slots == int(np.ceil(distance / (CFG.max_speed_horizontal - gather.reach_margin)))
    for bad in ({"gather": 1}, {"gather": True, "reach_margin": -0.1}, {"gather": True, "reach_margin": 10.0}):
        with pytest.raises(ValueError, match=next(iter(bad)) if len(bad) == 1 else "reach_margin"):
            EndfireDemonstrator(CFG, **bad)


def test_a_reachable_transit_lands_every_phase_and_still_cannot_hold_her_step():
    """The same bunched start with ``transit='reachable'``: no UAV is stopped short (the env's move equals the
    commanded, snapped position), so the pattern's phases at her observed position cancel (the array factor there
    is the pattern's sum, 0) where the direct teacher's do not; but the swarm is spread over 40 m, not a line, and
    a step of hers of 8 m (within a slot's Gauss-Markov move) lifts her gain to within 20 dB of the beam."""
    from swarm_env.slot import formation_targets

    rng = np.random.default_rng(3)
    positions = np.array([6.0, 6.0, 110.0]) + rng.uniform(-3.0, 3.0, size=(8, 3))
    positions[:4, :2] -= 12.0  # two bunches: the swarm does not form in one slot either way
    eve = np.array([-100.0, 160.0, 0.0])
    ring = np.stack([np.cos(np.linspace(0, 2 * np.pi, 16)), np.sin(np.linspace(0, 2 * np.pi, 16)), np.zeros(16)], -1)
    gains = {}
    for transit in ("direct", "reachable"):
        action = EndfireDemonstrator(CFG, transit=transit).act(positions, eve)
        new, _ = formation_move(positions, action, eve, CFG)
        commanded = formation_targets(positions, action.astype(np.float64), eve, CFG)
        assert (np.abs(new - commanded).max() < 1e-6) == (transit == "reachable")
        weights = (action[:, -1].astype(np.float64) + 1.0) * 0.5
        gains[transit] = physics.secrecy_metrics(new, weights, eve, CFG)
        if transit == "reachable":
            moved = physics.secrecy_metrics(
                np.broadcast_to(new, (16, 8, 3)), np.broadcast_to(weights, (16, 8)), eve + 8.0 * ring, CFG
            )
            assert np.max(moved.gain_eve / moved.gain_bs) > 1e-2
    assert gains["reachable"].gain_eve < 1e-6 * gains["reachable"].gain_bs
    assert gains["direct"].gain_eve > 1e-3 * gains["direct"].gain_bs
    with pytest.raises(ValueError, match="transit"):
        EndfireDemonstrator(CFG, transit="jump")


def test_thue_morse_pattern_is_the_product_of_two_element_arrays():
    """Equal weights and phases pi * popcount(k) on a uniform line: the array factor at a progressive phase
    theta is prod_i (1 - e^{j 2^i theta}) (a log2(K)-fold zero at theta = 0), times a phase."""
    demo = EndfireDemonstrator(CFG, pattern="thue_morse")
    k = np.arange(8)
    phases = np.pi * demo.phases - np.pi * demo.phases[0]
    for theta in (0.0, 0.01, 0.3, 2.0):
        af = np.sum(np.exp(1j * (phases + theta * k)))
        product = np.prod([1 - np.exp(1j * (2**i) * theta) for i in range(3)])
        assert abs(abs(af) - abs(product)) < 1e-9
    assert abs(np.sum(np.exp(1j * (phases + 0.01 * k)))) < 1e-5  # third order: ~0.01^3
    with pytest.raises(ValueError, match="power of 2"):
        EndfireDemonstrator(CFG.replace(num_uavs=6), pattern="thue_morse")
    assert EndfireDemonstrator(CFG.replace(num_uavs=6)).pattern == "binomial"


def test_demonstrator_beats_the_paper_deployments_on_the_same_episodes():
    demo = summarise(evaluate_controller(CFG, EndfireDemonstrator(CFG), 3, SEEDS, "formation"))
    from train.evaluate import evaluate_deployment

    laa = evaluate_deployment("laa", CFG.replace(action_mode="position"), 3)
    assert demo["secrecy_rate"]["mean"] > 1.5 * laa["secrecy_rate"]["mean"]


def test_dagger_aggregates_expert_labels_and_learns_to_imitate():
    """A few DAgger episodes on a short K = 4 scenario: the network's action approaches the expert's on
    held-out states, and flying it keeps most of the expert's secrecy."""
    cfg = CFG.replace(num_uavs=4, episode_length=25)
    demo = EndfireDemonstrator(cfg)
    env = FlatSwarmEnv(cfg)
    agent = DAgger(
        env.observation_space.shape[0],
        env.action_space.shape[0],
        demo.act_on_states,
        DAggerConfig(hidden=(128, 128), batch_size=128, updates_per_step=8, lr_decay_updates=2000),
        seed=0,
    )
    before = None
    for episode in range(12):
        obs, _ = env.reset(seed=SEEDS + 10 + episode)
        done = False
        while not done:
            action = agent.act(obs, explore=True)
            nxt, r, term, trunc, _ = env.step(action)
            agent.observe(obs, action, r, nxt, term, trunc)
            obs, done = nxt, term or trunc
        if episode == 1:
            before = agent.num_updates
    assert agent.num_updates > before > 0 and agent.size == 12 * 25
    policy = lambda o: agent.act(o, explore=False)  # noqa: E731
    learned = summarise(evaluate(env, policy, 2, seed_base=SEEDS + 100))["secrecy_rate"]["mean"]
    expert = summarise(evaluate_controller(cfg, demo, 2, SEEDS + 100, "formation"))["secrecy_rate"]["mean"]
    assert learned > 0.5 * expert


def test_dagger_checkpoint_round_trip_and_config_errors():
    cfg = CFG.replace(num_uavs=3)
    demo = EndfireDemonstrator(cfg)
    env = SwarmArrayEnv(cfg)
    agent = make_agent("dagger", env.obs_dim, env.act_dim, seed=1, overrides={"hidden": [32]}, expert=lambda o: o)
    assert isinstance(agent, DAgger)
    multi = DAgger(
        env.obs_dim,
        env.act_dim,
        demo.act_on_observations,
        DAggerConfig(hidden=(32,), batch_size=8),
        seed=2,
        num_agents=3,
    )
    obs, _ = env.reset(seed=SEEDS)
    for _ in range(cfg.episode_length):
        action = multi.act(obs, explore=True)
        nxt, r, term, trunc, _ = env.step(action)
        multi.observe(obs, action, r, nxt, term, trunc)
        obs = nxt
    clone = DAgger(
        env.obs_dim,
        env.act_dim,
        demo.act_on_observations,
        DAggerConfig(hidden=(32,), batch_size=8),
        seed=3,
        num_agents=3,
    )
    clone.load_state_dict(multi.state_dict(include_buffer=True))
    np.testing.assert_array_equal(clone.act(obs, explore=False), multi.act(obs, explore=False))
    assert clone.size == multi.size
    with pytest.raises(ValueError, match="expert"):
        make_agent("dagger", 4, 4)
    with pytest.raises(ValueError, match="beta_decay"):
        DAggerConfig(beta_decay=1.5)
    with pytest.raises(ConfigError, match="formation"):
        TrainConfig(algo="dagger", episodes=1)
    formation = {"action_mode": "formation"}
    assert (
        TrainConfig(algo="dagger", env=formation, demonstrator={"pattern": "binomial"}).make_demonstrator().pattern
        == "binomial"
    )
    with pytest.raises(ConfigError, match="pattern"):
        TrainConfig(algo="dagger", env=formation, demonstrator={"pattern": "ring"})
    with pytest.raises(ConfigError, match="foo"):
        TrainConfig(algo="dagger", env=formation, demonstrator={"foo": 1})
    with pytest.raises(ConfigError, match="dagger"):
        TrainConfig(algo="td3", demonstrator={"pattern": "binomial"})


def test_a_run_from_a_clone_keeps_its_newest_rows_in_order_whatever_its_ring():
    """A DAgger of another capacity than the checkpoint's (a run started from a clone) holds the clone's rows
    oldest first, the newest that fit, and writes its next row after them; the rows are the observations fed,
    numbered, so their order is the truth."""
    stored = DAgger(3, 3, lambda o: o, DAggerConfig(hidden=(4,), capacity=10))
    no = np.array([False])
    for i in range(13):  # the ring wraps: rows 3..12 kept, row 10 at index 0
        stored.observe(np.full((1, 3), i, np.float32), np.zeros((1, 3)), 0.0, None, no, no)
    saved = stored.state_dict(include_buffer=True)
    for capacity, kept in ((4, [9, 10, 11, 12]), (20, list(range(3, 13))), (10, [10, 11, 12, *range(3, 10)])):
        agent = DAgger(3, 3, lambda o: o, DAggerConfig(hidden=(4,), capacity=capacity))
        agent.load_state_dict(saved)
        assert agent.data_obs[: agent.size, 0, 0].tolist() == kept, capacity
        agent.observe(np.full((1, 3), 99, np.float32), np.zeros((1, 3)), 0.0, None, no, no)
        newest = (len(kept) % capacity) if capacity != 10 else 3  # the same ring resumes where it stood
        assert agent.data_obs[newest, 0, 0] == 99, capacity


def test_label_weights_weight_each_channel_of_the_squared_error():
    """With the network's output held at zero (its last layer zeroed, lr 0), one update's loss is the batch's
    standardised labels squared, weighted per channel and the weights normalised to a mean of 1, worked here
    from the stored rows; the weights repeat over the UAVs of a flat row."""
    weights = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 8.0, 1.0)
    agent = DAgger(
        6,
        22,
        lambda o: o,
        DAggerConfig(hidden=(8,), batch_size=4, lr=1e-12, lr_final=1e-12, label_weights=weights),
        seed=0,
    )
    rng = np.random.default_rng(0)
    agent.data_obs[:4, 0] = rng.normal(size=(4, 6))
    agent.data_label[:4, 0] = rng.uniform(-1, 1, size=(4, 22))
    agent.size = 4
    agent._fix_standardisation()
    last = agent.nets[0][-1]
    torch.nn.init.zeros_(last.weight)
    torch.nn.init.zeros_(last.bias)
    idx = np.random.default_rng(0).integers(0, 4, 4)  # the batch the agent's own rng draws first
    y = (agent.data_label[idx, 0] - agent.label_mean) / agent.label_std
    w = np.tile(weights, 2) / np.mean(weights)
    assert agent.update() == pytest.approx(float(np.mean(y**2 * w)), rel=1e-5)
    with pytest.raises(ValueError, match="label_weights has 4 entries, which does not divide the action's 22"):
        DAgger(6, 22, lambda o: o, DAggerConfig(label_weights=(1, 1, 1, 1)))
    with pytest.raises(ValueError, match="label_weights must be finite numbers > 0"):
        DAggerConfig(label_weights=(1.0, -1.0))
