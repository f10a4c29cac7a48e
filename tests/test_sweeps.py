"""The pareto and robustness sweeps: the front and its hypervolume against brute force, and both sweeps
end to end on tiny budgets (files, finite figures, the expected loss under a 5 cm position error)."""

import csv
import importlib.util
import json

import numpy as np
import pytest

from swarm_env.config import SwarmConfig
from swarm_env.controllers.multinull import MultiNullController
from swarm_env.evaluation import EVAL_SEED_BASE, evaluate_controller
from train.config import ConfigError
from train.main_job import SHIELD_CLEARANCE_M
from train.sweeps import QUICK_SWEEPS, expected_utility, hypervolume, pareto_front, run_sweep


def test_pareto_front_keeps_exactly_the_non_dominated_points():
    points = [(1000.0, 5.0), (1100.0, 4.0), (1200.0, 8.0), (900.0, 2.0), (1200.0, 7.0), (1300.0, 8.0)]
    assert pareto_front(points) == [(900.0, 2.0), (1000.0, 5.0), (1200.0, 8.0)]


def test_hypervolume_equals_the_dominated_area_counted_on_a_grid():
    rng = np.random.default_rng(0)
    points = [(float(e), float(s)) for e, s in zip(rng.uniform(0.0, 10.0, 12), rng.uniform(0.0, 5.0, 12))]
    reference = (9.0, 0.5)
    e, s = np.meshgrid(np.linspace(0, 10, 1001)[:-1] + 0.005, np.linspace(0, 5, 1001)[:-1] + 0.0025)
    dominated = np.zeros_like(e, dtype=bool)
    for pe, ps in points:
        dominated |= (e >= pe) & (s <= ps)
    dominated &= (e <= reference[0]) & (s >= reference[1])
    area = dominated.sum() * 0.01 * 0.005
    assert hypervolume(points, reference) == pytest.approx(area, rel=0.01)
    assert hypervolume([(2.0, 3.0)], (5.0, 1.0)) == pytest.approx(6.0)  # one rectangle
    assert hypervolume([(6.0, 3.0)], (5.0, 1.0)) == 0.0  # beyond the reference point


TINY = [
    "experiment.eval_episodes=1",
    "experiment.train_episodes=2",
    "experiment.demonstrations=1",
    "experiment.weight_iterations=5",
]


UNSEEN = 4_000_000_000


def test_robustness_sweep_end_to_end(tmp_path):
    report = run_sweep(
        "robustness",
        "quick",
        tmp_path,
        jobs=1,
        echo=lambda _: None,
        overrides=TINY
        + [
            "experiment.position_errors_m=[0.05]",
            "experiment.phase_errors_deg=[]",
            "experiment.eavesdroppers=[3]",
            f"experiment.eval_seed_base={UNSEEN}",
        ],
    )
    rows = list(csv.DictReader((tmp_path / "results.csv").open()))
    # eval_seed_base moves every cell onto episodes UNSEEN + i: the E-null controller flown directly on episode
    # UNSEEN gives the paper-model cell, and on the default first evaluation episode a different figure.
    enull = next(
        float(r["secrecy_rate"])
        for r in rows
        if r["condition"] == "paper model" and r["policy"] == "E-null controller (a zero on every eavesdropper)"
    )
    direct = {
        base: evaluate_controller(SwarmConfig(), MultiNullController(SwarmConfig()), 1, base)[0]["secrecy_rate"]
        for base in (UNSEEN, EVAL_SEED_BASE)
    }
    assert enull == pytest.approx(direct[UNSEEN], rel=1e-6)
    assert abs(direct[EVAL_SEED_BASE] - enull) > 1e-3
    assert {r["condition"] for r in rows} == {"paper model", "50 mm", "spherical", "E = 3", "E = 3 colluding"}
    rate = {(r["condition"], r["policy"]): float(r["secrecy_rate"]) for r in rows}
    assert all(rate[("E = 3 colluding", p)] <= rate[("E = 3", p)] + 1e-12 for p in {p for _, p in rate})
    assert {r["policy"] for r in rows} == {
        "LAA",
        "end-fire binomial line",
        "causal controller",
        "learned (recipe)",
        "line + optimal weights (nulls every eavesdropper)",
        "E-null controller (a zero on every eavesdropper)",
        "E-null controller, error-aware (places itself by the expected secrecy)",
        "learned in its world (E-null teachers: error-aware under 1 cm and 10 deg, spherical, per E)",
    }
    assert all(np.isfinite(float(r["secrecy_rate"])) for r in rows)
    # The world column's runs: the error-aware E-null teacher's clone under 1 cm, the E-null teacher's clones under
    # spherical waves (flying under the ceiling, assembling in reach) and, in the factored mode, at E = 3.
    trained = {p.name: json.loads((p / "config.json").read_text()) for p in (tmp_path / "runs").iterdir()}
    assert set(trained) == {"recipe", "enull_position_error", "enull_spherical", "enull_factored_e3"}
    erring = trained["enull_position_error"]
    assert erring["env"]["position_error_std_m"] == 0.01 and erring["teacher"] == "multinull"
    assert erring["demonstrator"]["error_aware"] and erring["env"]["formation_phases"] == "factored"
    spherical = trained["enull_spherical"]
    assert spherical["env"]["propagation"] == "spherical" and spherical["teacher"] == "multinull"
    assert spherical["demonstrator"] == {"spacing": "constant", "altitude": "ceiling", "assembly": "reachable"}
    assert spherical["shield"] == SHIELD_CLEARANCE_M  # its clone assembles in one slot: behind the shield
    several = trained["enull_factored_e3"]  # the factored mode's clone, behind the shield
    assert several["teacher"] == "multinull" and several["env"]["num_eavesdroppers"] == 3
    assert several["env"]["formation_phases"] == "factored" and several["shield"] == SHIELD_CLEARANCE_M
    causal = {r["condition"]: float(r["secrecy_rate"]) for r in rows if r["policy"] == "causal controller"}
    # A 5 cm error is 0.4 lambda: the null at the eavesdropper and the BS coherence are gone.
    assert causal["50 mm"] < 0.5 * causal["paper model"]
    assert (tmp_path / "robustness.png").stat().st_size > 0
    assert json.loads((tmp_path / "experiment.json").read_text())["experiment"] == "robustness"
    assert "| condition | bound |" in (tmp_path / "summary.md").read_text() and report["rows"]
    # Every cell is read against its condition's bound, which no policy exceeds (the sinc couplings the bound
    # neglects lift the BS gain by at most 0.1 %), and which 5 cm of position error lowers.
    bound = {r["condition"]: float(r["bound"]) for r in rows}
    assert all(float(r["of_bound"]) <= 1.002 for r in rows)
    assert bound["50 mm"] < bound["paper model"] == bound["E = 3"] == bound["spherical"]


def test_pareto_sweep_end_to_end(tmp_path):
    run_sweep(
        "pareto",
        "quick",
        tmp_path,
        jobs=1,
        echo=lambda _: None,
        overrides=TINY
        + [
            "experiment.energy_weights=[1]",
            "experiment.cruise_speeds=[null, 16]",
            "experiment.capql_steps=150",
            "experiment.mission_episodes=1",
        ],
    )
    report = json.loads((tmp_path / "experiment.json").read_text())
    families = {r["family"] for r in report["rows"]}
    expected = {"learned (recipe)", "learned (GDMTD3, centralised critic)", "causal controller", "deployments"}
    if importlib.util.find_spec("morl_baselines") is not None:
        expected.add("MORL-Baselines CAPQL")
    assert families == expected
    assert set(report["expected_utility"]) == set(report["hypervolume"]) == families | {"all"}
    assert "expected utility" in (tmp_path / "summary.md").read_text()
    on_front = [(r["energy_j"], r["secrecy_rate"]) for r in report["rows"] if r["on_front"]]
    assert sorted(on_front) == sorted(tuple(p) for p in report["front"])
    assert report["hypervolume"]["all"] >= max(v for k, v in report["hypervolume"].items() if k != "all")
    assert (tmp_path / "pareto.png").stat().st_size > 0


def test_hypervolume_equals_pymoos_indicator():
    """Against an independent implementation: pymoo's HV (MORL-Baselines' hypervolume) on the same points,
    energy negated so that both objectives are maximised."""
    mo = pytest.importorskip("morl_baselines.common.performance_indicators")
    rng = np.random.default_rng(3)
    points = [(float(e), float(s)) for e, s in zip(rng.uniform(900, 2100, 25), rng.uniform(0, 9, 25))]
    reference = (1990.0, 0.0)
    theirs = mo.hypervolume(np.array([0.0, -reference[0]]), [np.array([s, -e]) for e, s in points])
    assert hypervolume(points, reference) == pytest.approx(theirs, rel=1e-9)


def test_expected_utility_worked_by_hand():
    """Two points in hover units, (0.5, 1 bps/Hz) and (1.0, 3 bps/Hz): for w < 0.2 the thrifty one is best
    (1.5 w - 0.5), above it the other (4 w - 1); over w = 0, 0.1, ..., 1 the mean of the best is 11.75 / 11."""
    e = 1000.0
    assert expected_utility([(0.5 * e, 1.0), (1.0 * e, 3.0)], e) == pytest.approx(11.75 / 11)
    assert expected_utility([(e, 2.0)], e) == pytest.approx(0.5)  # 2 w - (1 - w), averaged over symmetric w
    with pytest.raises(ValueError, match="no points"):
        expected_utility([], e)


def test_sweep_overrides_are_checked_by_name():
    with pytest.raises(ConfigError, match="experiment.eval_episodes takes an integer"):
        run_sweep(
            "pareto", "quick", __import__("pathlib").Path("/nonexistent"), overrides=["experiment.eval_episodes=0"]
        )
    with pytest.raises(ConfigError, match="KEY one of"):
        run_sweep("robustness", "quick", __import__("pathlib").Path("/nonexistent"), overrides=["experiment.nope=1"])
    assert QUICK_SWEEPS["robustness"].position_errors_m[-1] == 0.05


def test_capql_runs_repeat_with_their_seed():
    """train_capql seeds what CAPQL's own seed does not reach (torch, random, the action space, the resets)."""
    pytest.importorskip("morl_baselines")
    from swarm_env import SwarmConfig
    from train.mo_learners import capql_weights, evaluate_capql, train_capql

    swarm = SwarmConfig(num_uavs=2, episode_length=20)
    weights = capql_weights(3)
    runs = [evaluate_capql(train_capql(swarm, 170, seed=3, learning_starts=128), swarm, weights, 1) for _ in range(2)]
    assert runs[0] == runs[1]
    with pytest.raises(ValueError, match="learning_starts must be >= 128"):
        train_capql(swarm, 10, learning_starts=64)
