"""The causal reference controller and its end-fire null formations, against independent truths:
pattern multiplication, the order of a zero, the analytic bound, the level-flight power minimum."""

import math

import numpy as np
import pytest
import torch

from swarm_env import FlatSwarmEnv, SwarmConfig
from swarm_env import physics as P
from swarm_env.controllers.causal import CausalController, min_power_speed, path_min_distances
from swarm_env.controllers.formations import (
    line_array_factor,
    line_design,
    line_factors,
    symmetric_factor,
)
from swarm_env.evaluation import evaluate_causal
from swarm_env.simulator import SwarmSimulator
from swarm_env.slot import velocity_move
from train.evaluate import EVAL_SEED_BASE

CFG8 = SwarmConfig(num_uavs=8)
# Test episodes: seeds 1 and 2, far from the evaluation seeds EVAL_SEED_BASE + i.
TEST_SEEDS = 1
assert abs(TEST_SEEDS - EVAL_SEED_BASE) > 1_000_000


def level_power(v, cfg):
    return P.flight_power(np.stack([v, 0 * v, 0 * v], -1)[..., None, :], cfg)[..., 0]


# ----------------------------------------------------------------------------- formations
@pytest.mark.parametrize(
    "k, factors",
    [(1, ()), (2, (2,)), (4, (2, 2)), (6, (3, 2)), (7, (7,)), (12, (3, 2, 2)), (16, (2, 2, 2, 2)), (45, (5, 3, 3))],
)
def test_line_factors(k, factors):
    assert line_factors(k) == factors
    assert math.prod(factors) == k


@pytest.mark.parametrize("k", [4, 8, 16])
@pytest.mark.parametrize("gamma_deg", [150.0, 90.0, 40.0, 15.0])
def test_binary_line_is_the_subset_sums_of_odd_multiples_and_pattern_multiplies(k, gamma_deg):
    cfg = CFG8
    alpha = cfg.phase_constant * (1.0 - math.cos(math.radians(gamma_deg)))
    d = line_design(k, alpha, 0.505)
    p = int(round(math.log2(k)))
    assert d.factors == (2,) * p and d.order == p
    spacings = d.spacings
    # Each spacing an odd multiple of pi / alpha, super-increasing, so neighbours are >= 0.505 m apart.
    multiples = spacings * alpha / math.pi
    np.testing.assert_allclose(multiples, np.round(multiples), atol=1e-9)
    assert np.all(np.round(multiples) % 2 == 1)
    assert np.all(spacings[1:] >= np.cumsum(spacings)[:-1] + 0.505 - 1e-12)
    assert np.diff(d.positions).min() >= 0.505 - 1e-12
    # The 2^p subset sums of the spacings, centred.
    subset = np.array([sum(spacings[i] for i in range(p) if (m >> i) & 1) for m in range(k)])
    np.testing.assert_allclose(d.positions, np.sort(subset - subset.mean()), atol=1e-12)
    # Pattern multiplication: |AF(alpha')| = prod |1 + exp(j alpha' Delta_i)| for every alpha'.
    a = alpha * np.linspace(0.5, 1.5, 41)
    direct = np.abs(np.exp(1j * a[:, None] * d.positions).sum(-1))
    np.testing.assert_allclose(direct, np.prod(2 * np.abs(np.cos(a[:, None] * spacings / 2)), -1), atol=1e-9)
    np.testing.assert_allclose(np.abs(line_array_factor(d, a)), direct, atol=1e-9)
    assert abs(np.exp(1j * alpha * d.positions).sum()) < 1e-9 * k


@pytest.mark.parametrize("k", [2, 3, 4, 5, 6, 7, 8, 10, 12, 16])
def test_zero_order_at_the_eavesdropper(k):
    """|AF(alpha (1 - eta))| ~ eta^order: halving eta divides it by 2^order (the order the design claims)."""
    alpha = CFG8.phase_constant * (1.0 - math.cos(1.2))
    d = line_design(k, alpha, 0.505)
    assert np.diff(d.positions).min() >= 0.505 - 1e-12
    # Binary factors give 1 each, a factor 3 gives 1, a factor 5 gives 2, a factor 7 gives 3 (or 2 where
    # the order-3 solve finds no short enough solution).
    expected = {2: {1}, 3: {1}, 4: {2}, 5: {2}, 6: {2}, 7: {2, 3}, 8: {3}, 10: {3}, 12: {3}, 16: {4}}[k]
    assert d.order in expected
    af = [abs(np.exp(1j * alpha * (1 - eta) * d.positions).sum()) for eta in (2e-3, 1e-3)]
    assert af[0] / af[1] == pytest.approx(2.0**d.order, rel=0.05)


def test_symmetric_factor_is_a_double_zero_with_the_gaps_asked():
    for gap in (0.3, 3.0, 27.0):
        theta, order = symmetric_factor(5, gap)
        assert order == 2 and np.diff(theta).min() >= gap * (1 - 1e-9)
        np.testing.assert_allclose(theta, -theta[::-1], atol=1e-12)
        assert abs(np.exp(1j * theta).sum()) < 1e-9
        assert abs((theta * np.exp(1j * theta)).sum()) < 1e-8 * theta.max()
    with pytest.raises(ValueError, match="f = 5 or 7"):
        symmetric_factor(3, 1.0)
    with pytest.raises(ValueError, match="gap"):
        symmetric_factor(5, -1.0)


def test_line_design_rejects_bad_arguments():
    with pytest.raises(ValueError, match="alpha"):
        line_design(8, 0.0, 0.5)
    with pytest.raises(ValueError, match="spacing"):
        line_design(8, 1.0, float("nan"))
    with pytest.raises(ValueError, match="zeros"):
        line_design(8, 1.0, 0.5, zeros=4)
    with pytest.raises(ValueError, match="num_uavs"):
        line_factors(0)


# ------------------------------------------------------------------------- the formation in the env's physics
@pytest.mark.parametrize("k, margin", [(4, 1e-5), (8, 1e-7), (16, 1e-9)])
def test_endfire_formation_nulls_the_eavesdropper_and_her_5_m_neighbourhood(k, margin):
    """The env's array factor (steered at the BS from the centre) of the planned formation is ~0 towards the
    eavesdropper's current position and |AF|^2 / K^2 < margin (measured worst cases 6e-7, 1e-9, 2e-11) for
    every 5 m displacement; its zero is p-fold in 1 - e.u, which moves as delta^2: halving the
    displacement divides |AF|^2 by ~2^(4p).  A broadside line with the same positions does not null her."""
    cfg = SwarmConfig(num_uavs=k)
    ctl = CausalController(cfg)
    rng = np.random.default_rng(5)
    bs = np.array(cfg.bs_position)
    p = int(round(math.log2(k)))
    checked = 0
    for _ in range(40):
        eve = np.array([*rng.uniform(-200, 240, 2), 0.0])
        centre, design, offsets = ctl.formation(np.array([40.0, 40.0, 120.0]), eve)
        if design.zeros < ctl.full_zeros:
            continue  # near the BS direction: the fallback's case
        pos = centre + offsets
        low, high = cfg.uav_bounds
        assert np.all(pos >= np.array(low)) and np.all(pos <= np.array(high))
        d = P.pairwise_distances(pos) + np.diag(np.full(k, np.inf))
        assert d.min() >= cfg.min_separation
        u = P.unit_vector(eve - centre)
        np.testing.assert_allclose(np.abs(offsets @ u), np.linalg.norm(offsets, axis=-1), atol=1e-9)  # end-fire
        assert abs(P.array_factor(pos, np.ones(k), bs - centre, eve - centre, cfg)) < 1e-9 * k
        ang = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        step = np.stack([np.cos(ang), np.sin(ang), 0 * ang], -1)
        af5 = np.abs(P.array_factor(pos, np.ones(k), bs - centre, eve + 5 * step - centre, cfg)) ** 2 / k**2
        af25 = np.abs(P.array_factor(pos, np.ones(k), bs - centre, eve + 2.5 * step - centre, cfg)) ** 2 / k**2
        assert af5.max() < margin
        i = int(np.argmax(af5))
        if af25[i] > 1e-22:  # above rounding: the p-fold zero of a quadratic phase error
            assert af5[i] / af25[i] == pytest.approx(2.0 ** (4 * p), rel=0.3)
        broadside = np.cross(u, [0.0, 0.0, 1.0])
        side = centre + design.positions[:, None] * broadside / np.linalg.norm(broadside)
        assert (
            np.abs(P.array_factor(side, np.ones(k), bs - centre, eve + 5 * step - centre, cfg)).max() ** 2 / k**2
            > 1e3 * margin
        )
        checked += 1
    assert checked >= 30


def test_min_power_speed_is_the_level_flight_minimum():
    v = np.linspace(0.0, 20.0, 200_001)
    power = level_power(v, CFG8)
    speed = min_power_speed(CFG8)
    assert speed == pytest.approx(v[np.argmin(power)], abs=2e-4)
    assert float(level_power(np.array(speed), CFG8)) == pytest.approx(power.min(), rel=1e-9)
    assert 124.9 < power.min() < 125.0 and power.min() < CFG8.hover_power


def test_path_min_distances_closed_form():
    start = np.array([[0.0, 0, 0], [2.0, 0, 0], [0.0, 5, 0]])
    end = np.array([[2.0, 0, 0], [0.0, 0, 0], [1.0, 5, 0]])
    d = path_min_distances(start, end)
    assert d[0, 1] == pytest.approx(0.0, abs=1e-12)  # they swap: they meet half way
    assert d[0, 2] == pytest.approx(5.0)  # closest at the start: UAV 0 draws ahead along x
    assert np.isinf(np.diag(d)).all()
    np.testing.assert_allclose(d, d.T)


def test_eavesdropper_estimate_and_draws_follow_the_observed_motion():
    ctl = CausalController(CFG8, seed=3)
    first = ctl.eve_draws(np.array([0.0, 0.0]), 4000)  # nothing observed: headings uniform
    assert abs(np.mean(first[:, 0])) < 0.3 and abs(np.mean(first[:, 1])) < 0.3
    heading, speed = 0.7, 5.0
    for n in range(6):  # a straight walk at 5 m/s
        ctl._observe_eve(np.array([math.cos(heading), math.sin(heading)]) * speed * n)
    assert ctl._speed == pytest.approx(speed) and ctl._heading == pytest.approx(heading)
    here = np.array([math.cos(heading), math.sin(heading)]) * speed * 5
    draws = ctl.eve_draws(here, 4000)
    moves = draws[:, :2] - here
    assert np.allclose(draws[:, 2], 0.0)
    # The Gauss-Markov step: speed 0.1 s + 0.9 * 5 + N(0, 0.99), heading 0.1 h + 0.9 h + N(0, 0.99).
    assert np.mean(np.linalg.norm(moves, axis=-1)) == pytest.approx(5.0, abs=0.1)
    mean_dir = math.atan2(
        np.mean(np.sin(np.arctan2(moves[:, 1], moves[:, 0]))), np.mean(np.cos(np.arctan2(moves[:, 1], moves[:, 0])))
    )
    assert mean_dir == pytest.approx(heading, abs=0.05)


# ------------------------------------------------------------------------------- episodes
@pytest.fixture(scope="module")
def flown():
    """One seeded 100-slot episode per K flown by the controller through the flat env, with the oracle
    made to raise; per K: (per-episode dicts, per-slot secrecy, bound, energy)."""
    torch.set_num_threads(1)
    out = {}
    with pytest.MonkeyPatch.context() as mp:

        def oracle(*_args, **_kwargs):
            raise AssertionError("the causal controller read the eavesdropper's next position")

        mp.setattr(SwarmSimulator, "next_eve_positions", oracle)
        mp.setattr(FlatSwarmEnv, "next_eve_position", oracle)
        for k in (4, 8, 16):
            out[k] = evaluate_causal(SwarmConfig(num_uavs=k), 1, seed_base=TEST_SEEDS)
    return out


@pytest.mark.parametrize("k", [4, 8, 16])
def test_secrecy_reaches_97_percent_of_the_bound_where_it_flies(flown, k):
    rows = flown[k]
    secrecy = np.mean([r["secrecy_rate"] for r in rows])
    bound = np.mean([r["bound"] for r in rows])
    assert secrecy >= 0.97 * bound
    # The bound assumes directivity K; at D_min = 4 lambda couplings may lift the BS gain a hair above it.
    assert secrecy <= 1.01 * bound


@pytest.mark.parametrize("k", [4, 8, 16])
def test_no_collisions_no_clipping_and_energy_near_the_floor(flown, k):
    cfg = SwarmConfig(num_uavs=k)
    floor = k * cfg.slot_duration * float(level_power(np.array(min_power_speed(cfg)), cfg))
    for r in flown[k]:
        assert r["collisions"] == 0.0 and r["out_of_area"] == 0.0 and r["penalty"] == 0.0
        # No UAV can fly below the least level-flight power; the gathering and climbing of the first
        # slots and the fallback's longer lines cost the rest.
        assert floor <= r["energy_j"] <= 1.09 * floor


def test_cruise_is_at_the_floor_in_steady_formation():
    """After the first slots, formation slots cost within 1.5 % of K delta_t P_min (cruising at the
    minimum-power speed); the actions are float32 in [-1, 1] with every weight 1."""
    cfg = CFG8
    env = FlatSwarmEnv(cfg)
    ctl = CausalController(cfg)
    env.reset(seed=TEST_SEEDS + 7)
    floor = 8 * float(level_power(np.array(min_power_speed(cfg)), cfg))
    energies = []
    for n in range(40):
        positions, _, eve = env.joint_state()
        action = ctl.act(positions, eve)
        assert action.dtype == np.float32 and action.shape == (8, 4) and np.all(np.abs(action) <= 1.0)
        _, _, _, _, info = env.step(action.reshape(-1))
        if ctl.last_mode == "formation":
            np.testing.assert_array_equal(action[:, 3], 1.0)
            if n >= 5:
                energies.append(info["energy_j"])
    assert len(energies) >= 25
    assert floor <= np.mean(energies) <= 1.015 * floor


def test_first_slot_gathers_without_collisions_even_along_the_way():
    for k, seed in ((8, 11), (16, 12)):
        cfg = SwarmConfig(num_uavs=k)
        env = FlatSwarmEnv(cfg)
        ctl = CausalController(cfg)
        env.reset(seed=seed)
        for _ in range(3):
            positions, _, eve = env.joint_state()
            action = ctl.act(positions, eve)
            end, clipped = velocity_move(positions, action, cfg)
            assert not clipped.any()
            gaps = P.pairwise_distances(end) + np.diag(np.full(k, np.inf))
            assert gaps.min() >= cfg.min_separation
            _, _, _, _, info = env.step(action.reshape(-1))
            assert info["collisions"] == 0.0
        assert ctl.stats["path_conflicts"] == 0


def test_seeded_and_reset_makes_it_reproducible():
    cfg = SwarmConfig(num_uavs=4, episode_length=30)
    a = evaluate_causal(cfg, 1, seed_base=TEST_SEEDS + 13, seed=5)
    b = evaluate_causal(cfg, 1, seed_base=TEST_SEEDS + 13, seed=5)
    assert a == b


# ------------------------------------------------------------------------------ bad input
def test_bad_input_raises():
    with pytest.raises(ValueError, match="action_mode='position'"):
        CausalController(CFG8.replace(action_mode="position"))
    with pytest.raises(ValueError, match="draws"):
        CausalController(CFG8, draws=0)
    with pytest.raises(ValueError, match="spacing=0.4"):
        CausalController(CFG8, spacing=0.4)
    with pytest.raises(ValueError, match="max_length"):
        CausalController(CFG8, max_length=-1.0)
    with pytest.raises(ValueError, match="cruise_speed"):
        CausalController(CFG8, cruise_speed=30.0)
    with pytest.raises(ValueError, match="seed"):
        CausalController(CFG8, seed=1.5)
    with pytest.raises(ValueError, match="config"):
        CausalController({"num_uavs": 8})
    ctl = CausalController(CFG8)
    pos = np.random.default_rng(0).uniform([0, 0, 100], [40, 40, 120], (8, 3))
    with pytest.raises(ValueError, match=r"positions must have shape \(8, 3\)"):
        ctl.act(pos[:4], np.zeros(3))
    with pytest.raises(ValueError, match=r"eve_position must have shape \(3,\)"):
        ctl.act(pos, np.zeros(2))
    bad = pos.copy()
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="positions must be finite"):
        ctl.act(bad, np.zeros(3))
    with pytest.raises(ValueError, match="eve_position must be finite"):
        ctl.act(pos, np.array([0.0, np.inf, 0.0]))
    with pytest.raises(ValueError, match="episodes"):
        evaluate_causal(CFG8, -1)


def test_the_reachable_centre_worked_by_hand():
    """Two UAVs whose places are reached from centres within 20 m of (0, 0) and of (30, 0): the discs meet in a lens
    whose top is (15, sqrt(20^2 - 15^2)); a nominal centre straight above it projects there, and its height is
    clipped into both vertical reaches (5 m round 110 and 112: 107-115).  Inside the lens a centre stays; discs 50 m
    apart, or vertical reaches that do not meet, leave none; the box bounds it too."""
    from swarm_env.controllers.flight import reachable_centre

    q = np.array([[0.0, 0.0, 110.0], [30.0, 0.0, 112.0]])
    lo, hi = np.array([-100.0, -100.0, 100.0]), np.array([100.0, 100.0, 120.0])
    top = reachable_centre(np.array([15.0, 40.0, 119.0]), q, 20.0, 5.0, lo, hi)
    np.testing.assert_allclose(top, [15.0, math.sqrt(20.0**2 - 15.0**2), 115.0], atol=1e-6)
    inside = np.array([14.0, 3.0, 111.0])
    np.testing.assert_allclose(reachable_centre(inside, q, 20.0, 5.0, lo, hi), inside, atol=1e-9)
    boxed = reachable_centre(np.array([15.0, 40.0, 111.0]), q, 20.0, 5.0, lo, np.array([100.0, 5.0, 120.0]))
    np.testing.assert_allclose(boxed, [15.0, 5.0, 111.0], atol=1e-6)
    assert reachable_centre(inside, q * [50.0 / 30.0, 1.0, 1.0], 20.0, 5.0, lo, hi) is None
    assert reachable_centre(inside, q, 20.0, 0.5, lo, hi) is None  # 110 + 0.5 < 112 - 0.5
