"""The factored formation mode (``formation_phases='factored'``): the offsets made a product array whose factors
zero the eavesdroppers the phase channels give them, checked against the array factor of eq. (1) evaluated
directly (:func:`swarm_env.physics.array_factor`) and the product array's definition."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_env import physics
from swarm_env.config import SwarmConfig
from swarm_env.controllers.multinull_demonstrator import ENullDemonstrator
from swarm_env.evaluation import VALIDATION_SEED_BASE, evaluate_controller
from swarm_env.flat import FlatSwarmEnv
from swarm_env.phase_snap import factor_signs
from swarm_env.slot import action_dim, formation_move, formation_targets, offset_range

FACTORED = SwarmConfig(num_uavs=8, num_eavesdroppers=2, action_mode="formation", formation_phases="factored")


def _array_factor_at(targets: np.ndarray, eve: np.ndarray, cfg: SwarmConfig) -> float:
    """|AF| / K towards ``eve`` of the BS-steered array at ``targets``, equal weights (eq. (1) directly)."""
    centre = targets.mean(axis=0)
    bs = np.asarray(cfg.bs_position) - centre
    af = physics.array_factor(targets, np.ones(len(targets)), bs, eve - centre, cfg)
    return float(np.abs(af)) / len(targets)


def _case(seed: int, zeroing: list[list[int]]):
    """A swarm near (30, 30, 110) m, two ground eavesdroppers, and labels asking factor i to zero eavesdropper e
    for each (i, e) pair given: UAV k's label at e is +-1/2 by the parity of its bits of e's factors."""
    rng = np.random.default_rng(seed)
    factors = rng.normal(0.0, 2.0, (3, 3))
    offsets = factor_signs(8) @ factors + rng.normal(0.0, 0.3, (8, 3))  # a product array plus some noise
    positions = np.array([30.0, 30.0, 110.0]) + offsets
    eves = np.array([[120.0, -60.0, 0.0], [-90.0, 140.0, 0.0]])
    bits = (np.arange(8)[:, None] >> np.arange(3)) & 1
    actions = np.zeros((8, 12))
    actions[:, 3:6] = (offsets - offsets.mean(axis=0)) / offset_range(FACTORED)  # these offsets, held
    for e, mine in enumerate(zeroing):
        parity = bits[:, mine].sum(axis=1) % 2 if mine else np.zeros(8, dtype=int)
        actions[:, 9 + e] = np.where(parity > 0, -0.5, 0.5)
    actions[:, 11] = 1.0
    return positions, eves, actions


def test_factored_mode_flies_a_product_array():
    """Every step between two UAVs that differ in bit i only is the same vector (the product's definition),
    whatever noise the commanded offsets carry."""
    positions, eves, actions = _case(1, [[0, 2], [1]])
    targets = formation_targets(positions, actions, eves, FACTORED)
    for i in range(3):
        low = np.flatnonzero(((np.arange(8) >> i) & 1) == 0)
        steps = targets[low + (1 << i)] - targets[low]
        assert np.abs(steps - steps[0]).max() < 1e-9


def test_factored_mode_zeros_each_eavesdropper_with_the_factors_the_labels_give_her():
    """Factors 0 and 2 zero the first eavesdropper and factor 1 the second: |AF| vanishes at both (to
    1e-9 of K), and each zeroing factor's phase ``c_p v_i . (u_E - u_B)`` is an odd multiple of pi."""
    cfg = FACTORED
    positions, eves, actions = _case(2, [[0, 2], [1]])
    targets = formation_targets(positions, actions, eves, cfg)
    centre = targets.mean(axis=0)
    for e in range(2):
        assert _array_factor_at(targets, eves[e], cfg) < 1e-9
    g = physics.unit_vector(eves - centre) - physics.unit_vector(np.asarray(cfg.bs_position) - centre)
    for i, e in ((0, 0), (2, 0), (1, 1)):
        v = targets[1 << i] - targets[0]
        half_turns = cfg.phase_constant * v @ g[e] / np.pi
        assert abs((half_turns - 1.0) / 2.0 - round((half_turns - 1.0) / 2.0)) < 1e-6


def test_factored_mode_moves_only_the_zeroing_factors_and_by_less_than_half_a_turn():
    """A factor no label asks to zero anything keeps the least-squares factor of the commanded offsets; a
    zeroing one moves by at most half a turn along ``u_E - u_B``, ``pi / (c_p |u_E - u_B|)``."""
    cfg = FACTORED
    positions, eves, actions = _case(3, [[0], []])
    targets = formation_targets(positions, actions, eves, cfg)
    offsets = positions - positions.mean(axis=0)
    fitted = (4.0 / 8) * factor_signs(8).T @ offsets  # least squares: the columns are orthogonal, |s|^2 = K / 4
    flown = [targets[1 << i] - targets[0] for i in range(3)]
    assert np.abs(flown[1] - fitted[1]).max() < 1e-9 and np.abs(flown[2] - fitted[2]).max() < 1e-9
    centre = targets.mean(axis=0)
    g = physics.unit_vector(eves[0] - centre) - physics.unit_vector(np.asarray(cfg.bs_position) - centre)
    move = flown[0] - fitted[0]
    assert np.linalg.norm(np.cross(move, g)) < 1e-9 * max(np.linalg.norm(move), 1.0)
    assert np.linalg.norm(move) <= np.pi / (cfg.phase_constant * np.linalg.norm(g)) + 1e-12


def test_two_factors_make_a_double_zero_where_the_every_uav_snap_makes_a_simple_one():
    """The product's zero with two factors on her is of second order: her direction off by delta leaves |AF|
    ~ delta^2 (doubling delta multiplies it by 4), where the per-UAV snap of 'every' leaves ~ delta (by 2)."""
    positions, eves, actions = _case(4, [[0, 2], [1]])
    direction = np.array([0.0, 1.0, 0.0])
    ratios = {}
    for phases in ("factored", "every"):
        cfg = FACTORED.replace(formation_phases=phases)
        targets = formation_targets(positions, actions, eves, cfg)
        small, large = (_array_factor_at(targets, eves[0] + d * direction, cfg) for d in (0.05, 0.1))
        ratios[phases] = large / small
    assert 3.6 < ratios["factored"] < 4.4
    assert 1.6 < ratios["every"] < 2.4


def test_factored_mode_channels_and_errors():
    assert action_dim(FACTORED) == 12 and action_dim(FACTORED.replace(num_eavesdroppers=3)) == 13
    assert FlatSwarmEnv(FACTORED).action_space.shape == (8 * 12,)
    with pytest.raises(ValueError, match="factored.*power of 2, got 6"):
        FACTORED.replace(num_uavs=6)
    with pytest.raises(ValueError, match="factored.*far field.*spherical"):
        FACTORED.replace(propagation="spherical")


def test_factored_mode_with_one_eavesdropper_zeros_her_thrice():
    """E = 1: every factor on her (the end-fire demonstrator's triple zero): |AF| ~ delta^3."""
    cfg = FACTORED.replace(num_eavesdroppers=1)
    positions, eves, actions = _case(5, [[0, 1, 2]])
    targets, _ = formation_move(positions, actions[:, :11], eves[0], cfg.replace(max_speed_horizontal=1e3))
    small, large = (_array_factor_at(targets, eves[0] + d * np.array([0.0, 1.0, 0.0]), cfg) for d in (0.05, 0.1))
    assert 7.0 < large / small < 9.0


def test_factored_mode_passes_the_api_conformance_tests():
    from gymnasium.utils.env_checker import check_env
    from pettingzoo.test import parallel_api_test

    from swarm_env import parallel_env

    small = dict(
        num_uavs=4, num_eavesdroppers=2, action_mode="formation", formation_phases="factored", episode_length=8
    )
    parallel_api_test(parallel_env(**small), num_cycles=20)
    check_env(FlatSwarmEnv(SwarmConfig(**small)), skip_render_check=True)


def test_the_factored_teacher_leaks_less_than_the_every_uav_snap():
    """A measured margin (docs "experiments"): the compact constant E-null teacher at E = 3 on 2 validation
    episodes flies above the per-UAV snap's by more than 1 bps/Hz (measured: 6.645 against 4.120)."""
    teacher = dict(spacing="constant", spacing_margin=0.2)
    rates = {}
    for phases in ("factored", "every"):
        swarm = FACTORED.replace(num_eavesdroppers=3, formation_phases=phases)
        runs = evaluate_controller(swarm, ENullDemonstrator(swarm, **teacher), 2, VALIDATION_SEED_BASE, "formation")
        rates[phases] = np.mean([r["secrecy_rate"] for r in runs])
        assert all(r["collisions"] == 0 for r in runs)
    assert rates["factored"] > rates["every"] + 1.0


def test_the_shield_keeps_the_factored_mode_apart(monkeypatch):
    """The collision shield in the factored mode: the env flies the nearest product array of what the shield
    re-expresses, which can bring pushed UAVs back into conflict; pushing again what the model's flight still
    puts within D_min (``FACTORED_ROUNDS``) leaves 1 of 40 random swarms in conflict, against 5 after one push
    (each commanding a product formation of short random factors, harder than a clone's: behind it the E = 2 / 3
    clones fly 40 / 40 validation episodes without a collision).  Not a guarantee: no factored action can place
    UAVs off a product array."""
    from swarm_env.controllers import shield as shield_module
    from swarm_env.controllers.shield import CollisionShield
    from swarm_env.slot import slot_move

    cfg = FACTORED
    rng = np.random.default_rng(21)
    cases = []
    for _ in range(40):
        positions = np.array([20.0, 20.0, 100.0]) + rng.uniform(-6.0, 6.0, (8, 3))
        if (physics.pairwise_distances(positions) + 9 * np.eye(8)).min() < cfg.min_separation + 0.1:
            continue
        factors = rng.normal(0.0, 0.6, (3, 3))
        actions = np.zeros((8, 12))
        actions[:, 3:6] = factor_signs(8) @ factors / offset_range(cfg)
        actions[:, 9:11] = rng.choice([-0.5, 0.5], (8, 2))
        actions[:, 11] = 1.0
        cases.append((positions, actions, np.array([[120.0, -60.0, 0.0], [-90.0, 140.0, 0.0]])))

    def closest(rounds: int) -> list[float]:
        monkeypatch.setattr(shield_module, "FACTORED_ROUNDS", rounds)
        guard, gaps = CollisionShield(cfg), []
        for positions, actions, eves in cases:
            safe = guard.filter(positions, actions, eves).astype(np.float64)
            flown, _, _ = slot_move(positions, safe, eves, cfg)
            gaps.append(float((physics.pairwise_distances(flown) + 9 * np.eye(8)).min()))
        return gaps

    rounds = shield_module.FACTORED_ROUNDS
    conflicts = {n: sum(g < cfg.min_separation for g in closest(n)) for n in (0, rounds)}
    assert len(cases) == 40 and conflicts[0] >= 4 and conflicts[rounds] <= 1  # measured: 5 and 1 of 40
