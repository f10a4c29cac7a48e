"""The E-null controller: its formation zeros the array factor at every eavesdropper it is given, keeps the
UAVs apart, and never reads where they will be."""

import numpy as np
import pytest

from swarm_env import FlatSwarmEnv, SwarmConfig, physics
from swarm_env.controllers.multinull import MultiNullController
from swarm_env.evaluation import evaluate_controller

CFG = SwarmConfig(num_uavs=8, num_eavesdroppers=3)


def _af_at(offsets, centre, eve, cfg):
    """|AF| / sum I at the eavesdropper, the beam steered at the BS, every weight 1."""
    positions = centre + offsets
    to_bs, to_eve = np.asarray(cfg.bs_position) - centre, eve - centre
    return float(np.abs(physics.array_factor(positions, np.ones(len(positions)), to_bs, to_eve, cfg)) / len(positions))


@pytest.mark.parametrize("eves", [1, 2, 3])
def test_the_formation_zeros_every_eavesdropper_and_keeps_the_uavs_apart(eves):
    cfg = CFG.replace(num_eavesdroppers=eves)
    controller = MultiNullController(cfg)
    rng = np.random.default_rng(eves)
    centre = np.array([38.0, 38.0, 100.0])
    for _ in range(5):
        positions = rng.uniform([-200, -200, 0], [240, 240, 0], (eves, 3))
        offsets, unzeroed = controller.formation(centre, positions)
        assert unzeroed == 0
        gaps = np.linalg.norm(offsets[:, None] - offsets[None], axis=-1) + np.eye(8) * 1e9
        assert gaps.min() >= cfg.min_separation + 0.5 - 1e-9
        for eve in positions:  # each eavesdropper sits on a zero of some factor: the product vanishes
            assert _af_at(offsets, centre, eve, cfg) < 1e-6
        # and the zero is robust: 5 m away (her move within a slot) the leak stays small
        for eve in positions:
            moved = eve + np.array([3.0, 4.0, 0.0])
            assert _af_at(offsets, centre, moved, cfg) < 0.05


def test_it_never_reads_the_next_eavesdropper_position(monkeypatch):
    def oracle(*_a, **_k):
        raise AssertionError("the controller read the eavesdropper's next position")

    monkeypatch.setattr(FlatSwarmEnv, "next_eve_position", oracle)
    noisy = CFG.replace(episode_length=6, position_error_std_m=0.01)
    for controller in (MultiNullController(noisy), MultiNullController(noisy, error_aware=True)):
        (row,) = evaluate_controller(noisy, controller, 1)
        assert np.isfinite(row["secrecy_rate"])


def test_bad_input_names_what_is_wrong():
    with pytest.raises(ValueError, match="K >= 2"):
        MultiNullController(SwarmConfig(num_uavs=1))
    with pytest.raises(ValueError, match="positions"):
        MultiNullController(CFG).act(np.zeros((3, 3)), np.zeros((3, 3)))


def test_error_aware_placement_is_the_blind_one_without_errors_and_moves_away_from_her_with_them():
    blind, aware = MultiNullController(CFG), MultiNullController(CFG, error_aware=True)
    rng = np.random.default_rng(4)
    positions = rng.uniform([5, 5, 105], [35, 35, 115], (8, 3))
    eves = np.array([[150.0, 150.0, 0.0], [-150.0, 200.0, 0.0], [200.0, -150.0, 0.0]])  # one towards the BS
    np.testing.assert_array_equal(blind.act(positions, eves), aware.act(positions, eves))
    noisy = CFG.replace(position_error_std_m=0.01)
    controller = MultiNullController(noisy, error_aware=True)
    corner = np.array([controller.high[0], controller.high[1], positions[:, 2].mean()])
    chosen = controller.anchor(positions.mean(axis=0), eves)
    assert controller.expected_secrecy(chosen[None], eves)[0] > controller.expected_secrecy(corner[None], eves)[0]
    assert np.linalg.norm(chosen[:2] - eves[0, :2]) > np.linalg.norm(corner[:2] - eves[0, :2])


def test_the_travel_cost_of_the_error_aware_placement_trades_secrecy_for_distance():
    """The placement maximises ``expected_secrecy(c) - travel_cost |c - now|`` over the grid: at 0 it is the best
    grid point wherever the swarm is, and with a cost far above any secrecy gain it is the grid point nearest the
    swarm, worked from the grid's definition (``grid`` points per axis, ``margin`` m inside the faces)."""
    noisy = CFG.replace(position_error_std_m=0.01)
    eves = np.array([[150.0, 150.0, 0.0], [-150.0, 200.0, 0.0], [200.0, -150.0, 0.0]])
    free, costly = (MultiNullController(noisy, error_aware=True, travel_cost=c) for c in (0.0, 1e6))
    low, high = np.asarray(noisy.uav_bounds[0], float) + 1.0, np.asarray(noisy.uav_bounds[1], float) - 1.0
    step = (high - low) / 8
    for now in (np.array([3.0, 31.0, 104.0]), np.array([22.0, 9.0, 117.0])):
        best = free.anchor(now, eves)
        np.testing.assert_allclose(free.anchor(now + 5.0, eves), best)  # the same wherever the swarm is
        nearest = low + np.round((now - low) / step) * step
        np.testing.assert_allclose(costly.anchor(now, eves), nearest)
    with pytest.raises(ValueError, match="travel_cost"):
        MultiNullController(noisy, error_aware=True, travel_cost=-0.1)


@pytest.mark.parametrize("beyond", [1.04, 1.08, 1.2, 1.3])
def test_near_the_bs_direction_it_gives_up_the_fewest_zeros_instead_of_all(beyond):
    """Her direction 0.3-2.7 degrees from the BS's: an end-fire zero needs ``pi / (c_p (1 - cos gamma))`` of
    spacing, and the three together no longer fit the area.  ``unzeroable="fewest"`` keeps what fits (a zero
    on her: the array factor, worked from its definition, vanishes); ``"shortest"`` flies a uniform line that
    zeros nothing (|AF| / K near 1: she hears what the BS does)."""
    cfg = SwarmConfig(num_uavs=8, num_eavesdroppers=1)
    centre, bs = np.array([36.0, 36.0, 110.0]), np.asarray(cfg.bs_position, dtype=float)
    eve = centre + (bs - centre) * beyond
    eve[2] = 0.0  # on the ground, beyond the BS along its bearing
    offsets, unzeroed = MultiNullController(cfg).formation(centre, eve[None])
    assert unzeroed < 3 and _af_at(offsets, centre, eve, cfg) < 1e-6
    gaps = np.linalg.norm(offsets[:, None] - offsets[None], axis=-1) + np.eye(8) * 1e9
    assert gaps.min() >= cfg.min_separation + 0.5 - 1e-9
    offsets, unzeroed = MultiNullController(cfg, unzeroable="shortest").formation(centre, eve[None])
    assert unzeroed == 3 and _af_at(offsets, centre, eve, cfg) > 0.9
    with pytest.raises(ValueError, match="unzeroable"):
        MultiNullController(cfg, unzeroable="all")
