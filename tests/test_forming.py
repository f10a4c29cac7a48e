"""Forming the line: the end-fire teacher's staggered arrival, worked by hand, and the collisions counted while the
formation forms."""

import dataclasses

import numpy as np
import pytest

from swarm_env import SwarmConfig, physics
from swarm_env.controllers.demonstrator import ARRIVED_M, MAX_STAGGER_M, EndfireDemonstrator
from swarm_env.controllers.shield import CollisionShield, hold_conflicts, push_apart
from swarm_env.evaluation import FORMING_SLOTS, evaluate, evaluate_controller, run_episode
from swarm_env.flat import FlatSwarmEnv
from swarm_env.simulator import SwarmSimulator
from swarm_env.slot import formation_move, offset_range
from train.config import ConfigError, TrainConfig
from train.loop import evaluation_policy, load_trained, train
from train.plots import read_progress

SEEDS = 8_300  # test episodes, far from the evaluation seeds


def _config(k: int = 8) -> SwarmConfig:
    return SwarmConfig(num_uavs=k, action_mode="formation", observation="phase", episode_length=8)


def _start(cfg: SwarmConfig, seed: int) -> tuple[np.ndarray, np.ndarray]:
    sim = SwarmSimulator(cfg)
    sim.reset(0, seed)
    return sim.positions[0], sim.eve_positions()[0]


@pytest.mark.parametrize("k", [8, 5])
def test_arriving_uavs_aim_sideways_to_alternate_sides(k):
    """Far from the line, place k's coarse offset is the direct teacher's moved by (-1)^k stagger along the
    horizontal unit vector across the line; neighbours' aims are then sqrt(s^2 + 4 stagger^2) apart."""
    cfg = _config(k)
    positions, eve = _start(cfg, SEEDS + k)
    direct = EndfireDemonstrator(cfg, spacing_margin=0.2)
    staggered = EndfireDemonstrator(cfg, spacing_margin=0.2, stagger=0.3)
    scale = offset_range(cfg)
    aim_direct = direct.act(positions, eve)[:, 3:6].astype(np.float64) * scale
    aim = staggered.act(positions, eve)[:, 3:6].astype(np.float64) * scale
    line = aim_direct[-1] - aim_direct[0]
    across = np.array([-line[1], line[0], 0.0]) / np.hypot(line[0], line[1])
    sign = np.where(np.arange(k) % 2 == 0, 1.0, -1.0)
    np.testing.assert_allclose(aim - aim_direct, 0.3 * sign[:, None] * across[None, :], atol=1e-4)
    spacing = cfg.min_separation + 0.2
    np.testing.assert_allclose(np.linalg.norm(np.diff(aim, axis=0), axis=-1), np.hypot(spacing, 0.6), atol=1e-4)
    # the rest of the action is the direct teacher's: the swarm's velocity, the phases and the weights
    np.testing.assert_array_equal(
        staggered.act(positions, eve)[:, [0, 1, 2, 9, 10]], direct.act(positions, eve)[:, [0, 1, 2, 9, 10]]
    )


def test_a_staggered_line_closes_onto_the_line_in_one_slot():
    """UAVs standing at their staggered aims are within ARRIVED_M of their places: the teacher's next move puts
    every UAV on the direct teacher's line, D_min + margin apart, to the millimetre."""
    cfg = _config(8)
    positions, eve = _start(cfg, SEEDS)
    staggered = EndfireDemonstrator(cfg, spacing_margin=0.2, stagger=0.3)
    centre, offsets = staggered.formation(eve, float(positions[:, 2].mean()))
    line = offsets[-1] - offsets[0]
    across = np.array([-line[1], line[0], 0.0]) / np.hypot(line[0], line[1])
    sign = np.where(np.arange(8) % 2 == 0, 1.0, -1.0)
    standing = centre + offsets + 0.3 * sign[:, None] * across[None, :]
    assert np.all(np.abs(standing - standing.mean(0) - offsets) < ARRIVED_M)
    new, _ = formation_move(standing, staggered.act(standing, eve).astype(np.float64), eve, cfg)
    gaps = np.linalg.norm(np.diff(new, axis=0), axis=-1)
    # the phase channel moves each UAV along u_E - u_B by under a turn (6-12 cm): the gaps stay within it
    np.testing.assert_allclose(gaps, cfg.min_separation + 0.2, atol=0.13)
    rel = new - new.mean(0)
    sideways = rel @ across
    np.testing.assert_allclose(sideways, sideways.mean(), atol=0.13)


def test_stagger_is_checked():
    cfg = _config(4)
    for bad in (-0.1, MAX_STAGGER_M + 0.01, float("nan"), "0.3"):
        with pytest.raises(ValueError, match="stagger must be a number in"):
            EndfireDemonstrator(cfg, stagger=bad)


class _Counting:
    """A FlatSwarmEnv that keeps each slot's collisions, an independent tally for run_episode's split."""

    def __init__(self, cfg: SwarmConfig) -> None:
        self.env, self.per_slot = FlatSwarmEnv(cfg), []

    def reset(self, **kwargs):
        self.per_slot = []
        return self.env.reset(**kwargs)

    def step(self, action):
        out = self.env.step(action)
        self.per_slot.append(out[-1]["collisions"])
        return out


def test_forming_collisions_are_those_of_the_first_slots():
    """A swarm told to hold still from a packed reset collides every slot: run_episode's forming_collisions is the
    sum over the first FORMING_SLOTS slots of the env's own per-slot count, the total over all of them."""
    cfg = SwarmConfig(num_uavs=8, action_mode="formation", episode_length=FORMING_SLOTS + 3, min_separation=6.0)
    env = _Counting(cfg)
    hold = EndfireDemonstrator(cfg.replace(min_separation=0.5), spacing_margin=0.0)
    result = run_episode(env, lambda _obs: hold.act(*env.env.joint_state()[::2]).reshape(-1), SEEDS)
    assert len(env.per_slot) == FORMING_SLOTS + 3 and sum(env.per_slot[FORMING_SLOTS:]) > 0
    assert result["forming_collisions"] == pytest.approx(sum(env.per_slot[:FORMING_SLOTS]))
    assert result["collisions"] == pytest.approx(sum(env.per_slot))
    assert evaluate_controller(cfg, hold, 1, SEEDS, "formation")[0]["forming_collisions"] == pytest.approx(
        result["forming_collisions"]
    )


def test_hold_conflicts_worked_by_hand():
    """Three UAVs, D = 0.5 m: 0 and 1 would end 0.2 m apart, so 1 (the later) holds; 2 would end 0.3 m from where
    1 now stays, so 2 holds too; 3 is far from all and flies on."""
    old = np.array([[0.0, 0, 10], [4.0, 0, 10], [4.0, 3, 10], [20.0, 20, 10]])
    new = np.array([[2.0, 0, 10], [2.2, 0, 10], [4.0, 0.3, 10], [21.0, 20, 10]])
    safe, held = hold_conflicts(old, new, 0.5)
    np.testing.assert_array_equal(held, [False, True, True, False])
    np.testing.assert_array_equal(safe, [new[0], old[1], old[2], new[3]])
    # already too close at the start: both hold, and nothing else changes
    safe, held = hold_conflicts(old[:2] * 0.01, old[:2] * 0.01, 0.5)
    np.testing.assert_array_equal(held, [True, True])


def _pile_up(cfg: SwarmConfig, positions: np.ndarray, eve: np.ndarray) -> np.ndarray:
    """A formation-mode action that flies UAV 1 onto UAV 0's place of the teacher's line."""
    action = EndfireDemonstrator(cfg, spacing_margin=0.2).act(positions, eve).astype(np.float64)
    action[1, 3:9] = action[0, 3:9]
    return action


def test_the_shield_holds_the_uav_that_would_collide_and_passes_the_rest():
    cfg = _config(6)
    positions, eve = _start(cfg, SEEDS + 1)
    action = _pile_up(cfg, positions, eve)
    unshielded, _ = formation_move(positions, action, eve, cfg)
    shield = CollisionShield(cfg, rule="hold")
    safe_action = shield.filter(positions, action, eve)
    flown, _ = formation_move(positions, safe_action.astype(np.float64), eve, cfg)
    assert np.linalg.norm(unshielded[0] - unshielded[1]) < cfg.min_separation
    np.testing.assert_array_equal(shield.last_held, [False, True, False, False, False, False])
    np.testing.assert_allclose(flown[1], positions[1], atol=1e-4)  # held (float32 actions: 0.1 mm)
    others = [0, 2, 3, 4, 5]
    np.testing.assert_allclose(flown[others], unshielded[others], atol=1e-4)
    assert physics.pairwise_distances(flown)[np.triu_indices(6, 1)].min() >= cfg.min_separation
    # no conflict: the action passes as it came
    fine = EndfireDemonstrator(cfg, spacing_margin=0.2).act(positions, eve)
    np.testing.assert_array_equal(shield.filter(positions, fine, eve), fine)


def test_push_apart_worked_by_hand():
    """D = 0.5 m: 0 and 1 would end 0.2 m apart on the x axis, both moving; 1 (the later) is pushed on along
    +x to 0.501 m from 0; 2 stays put and 3 would end 0.1 m beside it: 3 is pushed away from 2 (along -y)."""
    cfg = _config(4)
    old = np.array([[10.0, 10, 110], [14.0, 10, 110], [20.0, 20, 110], [20.0, 25, 110]])
    new = np.array([[12.0, 10, 110], [12.2, 10, 110], [20.0, 20, 110], [20.0, 20.1, 110]])
    safe, moved = push_apart(old, new, 0.5, cfg)
    np.testing.assert_array_equal(moved, [False, True, False, True])
    np.testing.assert_allclose(safe[1], [12.501, 10, 110])
    np.testing.assert_allclose(safe[3], [20.0, 20.501, 110])
    np.testing.assert_array_equal(safe[[0, 2]], new[[0, 2]])


def test_push_apart_leaves_a_pair_that_both_stay_put():
    """Two UAVs already 0.3 m apart that both hold (D = 0.5 m): nothing flies them, so nothing is pushed (the
    conflict is hold_conflicts' to report); a mover beside them still is."""
    cfg = _config(3)
    old = np.array([[10.0, 10, 110], [10.3, 10, 110], [20.0, 20, 110]])
    new = np.array([[10.0, 10, 110], [10.3, 10, 110], [10.0, 10.2, 110]])
    safe, moved = push_apart(old, new, 0.5, cfg)
    np.testing.assert_array_equal(safe[:2], old[:2])
    np.testing.assert_array_equal(moved, [False, False, True])


def test_the_pushing_shield_flies_the_policy_on_beside_the_other_uav():
    """The default rule: the UAV flown onto another's place arrives D_min + clearance from it instead of
    staying behind, and nothing else moves differently."""
    cfg = _config(6)
    positions, eve = _start(cfg, SEEDS + 1)
    action = _pile_up(cfg, positions, eve)
    unshielded, _ = formation_move(positions, action, eve, cfg)
    shield = CollisionShield(cfg)
    flown, _ = formation_move(positions, shield.filter(positions, action, eve).astype(np.float64), eve, cfg)
    np.testing.assert_array_equal(shield.last_pushed, [False, True, False, False, False, False])
    assert not shield.last_held.any()
    assert np.linalg.norm(flown[1] - flown[0]) == pytest.approx(cfg.min_separation + 0.05 + 1e-3, abs=1e-4)
    np.testing.assert_allclose(flown[[0, 2, 3, 4, 5]], unshielded[[0, 2, 3, 4, 5]], atol=1e-4)


def test_a_shielded_policy_flies_the_env_without_collisions():
    """In the flat env, a policy that piles two UAVs together collides every slot; shielded (it reads the state
    the env returns) it never does."""
    cfg = _config(6)
    env = FlatSwarmEnv(cfg)
    pile = lambda _obs: _pile_up(cfg, *env.joint_state()[::2]).reshape(-1)  # noqa: E731
    assert run_episode(env, pile, SEEDS)["collisions"] > 0
    shielded = run_episode(env, CollisionShield(cfg).wrap(pile), SEEDS)
    assert shielded["collisions"] == 0
    with pytest.raises(ValueError, match="action_mode must be one of"):
        CollisionShield(cfg.replace(action_mode="position"))
    with pytest.raises(ValueError, match="clearance must be a finite number"):
        CollisionShield(cfg, clearance=-0.1)
    with pytest.raises(ValueError, match="rule must be one of"):
        CollisionShield(cfg, rule="swerve")


@pytest.mark.parametrize("rule", ["push", "hold"])
@pytest.mark.parametrize("mode", ["formation", "velocity"])
def test_random_actions_never_collide_behind_the_shield(mode, rule):
    """From a reset (every pair at least D_min apart), every move the shield passes ends D_min + clearance from
    every other UAV or holds: random actions that pile the swarm up (formation offsets within 2 m of the centre)
    then never collide (float32 positions and actions cost micrometres, the clearance is 5 cm)."""
    cfg = SwarmConfig(num_uavs=8, action_mode=mode, episode_length=30, min_separation=2.0)
    env = FlatSwarmEnv(cfg)
    rng = np.random.default_rng(0)

    def wild(_obs):
        action = rng.uniform(-1, 1, (8, env.action_space.shape[0] // 8))
        if mode == "formation":
            action[:, 3:6] *= 0.05
        return action.reshape(-1).astype(np.float32)

    assert run_episode(env, wild, SEEDS)["collisions"] > 0
    assert run_episode(env, CollisionShield(cfg, rule=rule).wrap(wild), SEEDS)["collisions"] == 0


def _shielded_run(**changes) -> TrainConfig:
    return TrainConfig(
        algo="dagger",
        setting="ctde",
        episodes=2,
        eval_every=0,
        eval_episodes=2,
        env={
            "action_mode": "formation",
            "observation": "phase",
            "episode_length": 10,
            "num_uavs": 6,
            "min_separation": 3.0,
        },
        agent={"hidden": [16], "batch_size": 16, "capacity": 1000, "beta_decay": 0.0},
        shield=0.05,
        **changes,
    )


def test_a_shielded_run_trains_and_evaluates_behind_its_shield(tmp_path):
    """TrainConfig.shield: the learner's own training episodes (beta_decay 0: no teacher flies) and the run's
    evaluations (eval.csv, and evaluation_policy as swarmcb eval flies it) are shielded; the same untrained-ish
    agent without the shield collides, so the zeros are the shield's."""
    cfg = _shielded_run()
    train(cfg, tmp_path / "run", progress=False)
    progress = read_progress(tmp_path / "run")
    assert np.all(np.asarray(progress["collisions"]) == 0)
    env, agent, _ = load_trained(tmp_path / "run")
    shielded = evaluate(env, evaluation_policy(agent, cfg), 3, seed_base=SEEDS)
    plain = evaluate(env, evaluation_policy(agent, dataclasses.replace(cfg, shield=None)), 3, seed_base=SEEDS)
    assert sum(r["collisions"] for r in shielded) == 0 < sum(r["collisions"] for r in plain)


def test_the_shield_option_is_checked():
    with pytest.raises(ConfigError, match="shield must be a clearance in m"):
        dataclasses.replace(_shielded_run(), shield=-0.1)
    with pytest.raises(ConfigError, match="shield needs env.action_mode"):
        TrainConfig(env={"action_mode": "position"}, shield=0.05)


def test_the_forming_study_runs_end_to_end(tmp_path, monkeypatch):
    """studies/forming.py at a toy size: both networks train, each clone flies plain, behind both shield rules and
    with its phase from the teacher; the shielded rows never collide, and the teacher with a stagger is the teacher
    whose rows the table gives."""
    import csv
    import sys

    from studies import forming

    out = tmp_path / "forming"
    argv = ["forming.py", "--sizes", "3", "--episodes", "1", "--eval-episodes", "1", "--jobs", "1", "--staggers"]
    argv += ["0.3", "--networks", "mlp", "set", "--shield-rules", "push", "hold", "--swap-channels", "phase"]
    argv += ["--offset-errors"]
    monkeypatch.setattr(sys, "argv", argv + ["--out", str(out)])
    forming.main()
    with open(out / "forming.csv") as fh:
        rows = list(csv.DictReader(fh))
    policies = {(r["network"], r["policy"]) for r in rows}
    clone_rows = {"clone", "clone + shield (push)", "clone + shield (hold)", "clone, phase from the teacher"}
    assert policies == {(net, p) for net in ("mlp", "set") for p in clone_rows} | {("-", "teacher")}
    assert all(float(r["collisions"]) == 0 for r in rows if "shield" in r["policy"])
    cfg = forming.forming_config(3, 1, 0, 0.5, 0.3).swarm_config()
    teacher = EndfireDemonstrator(cfg, spacing_margin=0.5, stagger=0.3)
    mine = next(float(r["secrecy_rate"]) for r in rows if r["policy"] == "teacher")
    base = forming.VALIDATION_SEED_BASE
    assert mine == pytest.approx(evaluate_controller(cfg, teacher, 1, base, "formation")[0]["secrecy_rate"])
    text = (out / "summary.md").read_text()
    assert "| 3 | 0.5 | 0.3 | set | clone + shield (push) |" in text
    errors = next(line for line in text.splitlines() if line.startswith("| 3 | 0.5 | 0.3 | mlp | ") and "/" in line)
    medians_maxima = [tuple(float(v) for v in cell.split(" / ")) for cell in errors.strip("| ").split(" | ")[4:]]
    assert len(medians_maxima) == 7 and all(0 <= med <= top for med, top in medians_maxima)


def test_a_line_that_would_not_fit_the_area_shrinks_to_fit():
    """K = 32 at 0.7 m pointed down at an eavesdropper below the swarm: 31 x 0.7 |e_z| m of line, more than the 18 m
    the 20 m high area leaves with 1 m kept from each face.  The line shrinks until its height is exactly 18 m, its
    gaps equal, and it lies inside the area; a line pointed along the ground keeps its 0.7 m."""
    cfg = SwarmConfig(num_uavs=32, action_mode="formation")
    demo = EndfireDemonstrator(cfg, spacing_margin=0.2)
    low, high = (np.asarray(b) for b in cfg.uav_bounds)
    centre, offsets = demo.formation(np.array([20.0, 20.0, 0.0]), None)
    direction = (offsets[-1] - offsets[0]) / np.linalg.norm(offsets[-1] - offsets[0])
    assert 31 * 0.7 * abs(direction[2]) > 18.0  # the unshrunk line would not fit
    assert np.ptp(offsets[:, 2]) == pytest.approx(high[2] - low[2] - 2.0, rel=1e-9)
    gaps = np.linalg.norm(np.diff(offsets, axis=0), axis=-1)
    np.testing.assert_allclose(gaps, 18.0 / (31 * abs(direction[2])), rtol=1e-9)
    assert np.all(centre + offsets >= low + 1.0 - 1e-9) and np.all(centre + offsets <= high - 1.0 + 1e-9)
    _, level = demo.formation(np.array([3040.0, 20.0, 0.0]), None)  # nearly level: 21.7 m fits along x
    np.testing.assert_allclose(np.linalg.norm(np.diff(level, axis=0), axis=-1), 0.7, rtol=1e-9)
