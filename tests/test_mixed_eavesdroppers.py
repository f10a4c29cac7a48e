"""One world for one to E eavesdroppers (SwarmConfig.eavesdropper_counts): each episode with E' present is the
E'-eavesdropper world's episode, the absent slots copies, a mask at the end of every observation and state."""

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from swarm_env import SwarmConfig, parallel_env
from swarm_env.controllers.multinull_demonstrator import ENullDemonstrator
from swarm_env.evaluation import evaluate_controller
from swarm_env.simulator import SwarmSimulator, obs_dim, state_dim, state_layout
from swarm_env.slot import eavesdropper_copies, formation_move

MIXED = SwarmConfig(num_eavesdroppers=3, eavesdropper_counts=(1, 2, 3), episode_length=12)


@pytest.mark.parametrize("present", [1, 2])
def test_an_episode_with_fewer_present_is_that_worlds_episode(present):
    """The same seed and actions: the present eavesdroppers walk, and the swarm scores, exactly as in the world
    with only them; the absent slots stand where their sources do."""
    mixed = SwarmSimulator(MIXED.replace(eavesdropper_counts=(present,)), 1)
    alone = SwarmSimulator(MIXED.replace(num_eavesdroppers=present, eavesdropper_counts=()), 1)
    mixed.reset(0, 42)
    alone.reset(0, 42)
    rng = np.random.default_rng(0)
    for _ in range(12):
        actions = rng.uniform(-1, 1, (1, MIXED.num_uavs, 4))
        got, want = mixed.step(actions), alone.step(actions)
        xy = mixed.eve.position_xy[0]
        np.testing.assert_array_equal(xy[:present], alone.eve.position_xy[0])
        for slot in range(present, 3):
            np.testing.assert_array_equal(xy[slot], xy[slot % present])
        np.testing.assert_array_equal(got.metrics.secrecy_rate, want.metrics.secrecy_rate)
        np.testing.assert_array_equal(got.team_reward, want.team_reward)
    np.testing.assert_array_equal(mixed.states()[0, -3:], [1.0] * present + [0.0] * (3 - present))
    np.testing.assert_array_equal(mixed.observations()[0, :, -3:], [[1.0] * present + [0.0] * (3 - present)] * 8)


def test_counts_are_drawn_per_episode_and_seeded():
    sim = SwarmSimulator(MIXED, 1)
    drawn = []
    for seed in range(40):
        sim.reset(0, seed)
        drawn.append(int(sim.present[0]))
    assert set(drawn) == {1, 2, 3}
    again = SwarmSimulator(MIXED, 1)
    for seed in (3, 17, 29):
        again.reset(0, seed)
        assert again.present[0] == drawn[seed]


def test_sizes_and_layout_carry_the_mask():
    cfg = MIXED.replace(observation="phase")
    plain = cfg.replace(eavesdropper_counts=())
    assert obs_dim(cfg) == obs_dim(plain) + 3 and state_dim(cfg) == state_dim(plain) + 3
    uav, glob = state_layout(cfg)
    assert sorted(np.concatenate([uav.ravel(), glob])) == list(range(state_dim(cfg)))
    assert list(glob[-3:]) == [state_dim(cfg) - 3, state_dim(cfg) - 2, state_dim(cfg) - 1]
    parallel_api_test(parallel_env(config=cfg.replace(num_uavs=3, action_mode="formation")), num_cycles=20)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"eavesdropper_counts": (0, 2)}, "eavesdropper_counts"),
        ({"eavesdropper_counts": (4,)}, r"1\.\.num_eavesdroppers \(3\)"),
        ({"eavesdropper_counts": (1.5,)}, "eavesdropper_counts"),
        ({"eavesdropper_counts": [1, 2]}, "tuple"),
        ({"eavesdropper_combining": "colluding"}, "colluding"),
    ],
)
def test_bad_counts_name_the_field(change, message):
    with pytest.raises(ValueError, match=message):
        MIXED.replace(**change)


def test_the_phase_snap_ignores_a_copys_channel():
    """Slot 2 a copy of slot 0: whatever its channel asks, the swarm flies as in the two-eavesdropper world."""
    cfg = MIXED.replace(action_mode="formation", formation_phases="every")
    two = cfg.replace(num_eavesdroppers=2, eavesdropper_counts=())
    eves = np.array([[60.0, -120.0, 0.0], [-30.0, 150.0, 0.0]])
    rng = np.random.default_rng(5)
    positions = np.array([20.0, 20.0, 110.0]) + rng.uniform(-2, 2, (8, 3))
    action = rng.uniform(-1, 1, (8, 12))
    want, _ = formation_move(positions, action, eves, two)
    with_copy = np.insert(action, 11, rng.uniform(-1, 1, 8), axis=1)  # the copy's phase channel, arbitrary
    got, _ = formation_move(positions, with_copy, np.vstack([eves, eves[:1]]), cfg)
    np.testing.assert_allclose(got, want, atol=1e-12)
    assert list(eavesdropper_copies(np.vstack([eves, eves[:1], eves[1:]]))) == [False, False, True, True]


def test_the_enull_teacher_flies_each_world_as_its_own():
    """The E-null demonstrator, every phase channel, with E' present of 3 slots: the same slots' secrecy as the
    demonstrator of the E'-eavesdropper world (its copies' channels take their sources' labels)."""
    base = MIXED.replace(action_mode="formation", formation_phases="every", episode_length=8)
    for present in (1, 2):
        mixed = base.replace(eavesdropper_counts=(present,))
        world = base.replace(
            num_eavesdroppers=present, eavesdropper_counts=(), formation_phases="every" if present > 1 else "first"
        )
        got = evaluate_controller(mixed, ENullDemonstrator(mixed, spacing="constant"), 1, 7, "formation")
        want = evaluate_controller(world, ENullDemonstrator(world, spacing="constant"), 1, 7, "formation")
        np.testing.assert_allclose(got[0]["secrecy_rate"], want[0]["secrecy_rate"], rtol=1e-9)


def test_the_set_policy_refuses_the_mask_it_cannot_cut_out(tmp_path):
    """At E = 4 the mask's length is a multiple of a token's, so split_observation would take it for a fifth UAV."""
    from train.config import ConfigError, TrainConfig
    from train.loop import train

    cfg = TrainConfig(
        algo="dagger",
        setting="ctde",
        episodes=1,
        eval_every=0,
        env={"action_mode": "formation", "num_uavs": 4, "num_eavesdroppers": 4, "eavesdropper_counts": [1, 4]},
        agent={"network": "set", "hidden": [16], "set_width": 8, "max_agents": 8, "batch_size": 16, "capacity": 1000},
        demonstrator={"order": "projection"},
    )
    with pytest.raises(ConfigError, match="eavesdropper_counts"):
        train(cfg, tmp_path / "run", progress=False)
