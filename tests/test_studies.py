"""The studies' own arithmetic against hand-worked values (the studies themselves run outside the suite)."""

import math

import pytest

from studies.imperfect_paired import conditions, paired


def test_paired_difference_and_its_standard_error_by_hand():
    # d = (1, 2, 3): mean 2, sample std 1, standard error 1 / sqrt(3)
    mean, se = paired([1.5, 2.0, 3.25], [0.5, 0.0, 0.25])
    assert mean == pytest.approx(2.0) and se == pytest.approx(1 / math.sqrt(3))
    with pytest.raises(ValueError, match="at least 2"):
        paired([1.0], [0.0])


def test_conditions_name_the_errors_in_their_units():
    assert conditions([0.005], [10.0]) == [
        ("5 mm", {"position_error_std_m": 0.005}),
        ("10 deg", {"phase_error_std_rad": math.radians(10.0)}),
    ]


def test_the_index_lists_every_study_and_each_names_its_command():
    from pathlib import Path

    import studies

    folder = Path(studies.__file__).parent
    files = {p.stem for p in folder.glob("*.py") if p.stem != "__init__"}
    lines = studies.__doc__.splitlines()  # the table's rows lie between its second and third rule
    rules = [i for i, line in enumerate(lines) if line.startswith("====")]
    listed = {line.split()[0] for line in lines[rules[1] + 1 : rules[2]]}
    assert listed == files
    for name in files:
        text = (folder / f"{name}.py").read_text()
        assert f"studies/{name}.py" in text.split('"""')[1], f"{name}: its docstring gives no run command"


# --------------------------------------------------------------------------- paired evolution strategies
def _head_corrected(k=2, obs_dim=8):
    import numpy as np
    import torch

    from agents.dagger import _mlp
    from agents.residual import FrozenPolicy
    from studies.paired_es import HeadCorrected
    from train.finetune import FORMATION_CHANNEL_SCALE

    torch.manual_seed(0)
    act_dim = 11 * k
    base = FrozenPolicy(
        _mlp(obs_dim, act_dim, (16,)), np.zeros(obs_dim), np.ones(obs_dim), np.zeros(act_dim), 0.1 * np.ones(act_dim)
    )
    return HeadCorrected(base, np.tile(np.asarray(FORMATION_CHANNEL_SCALE, dtype=np.float32), k)), base


def test_paired_es_head_correction_is_the_clone_at_zero_and_moves_one_row_by_its_reach():
    import torch

    policy, base = _head_corrected()
    s = torch.randn(3, 8)
    dw, db = torch.zeros(3, 22, 16), torch.zeros(3, 22)
    torch.testing.assert_close(policy(s, dw, db), base(s))
    db[1, 6] = 0.5  # row 1, UAV 0's first fine offset (reach 0.02 action units): +0.01
    moved = policy(s, dw, db) - base(s)
    expected = torch.zeros(3, 22)
    expected[1, 6] = 0.01
    torch.testing.assert_close(moved, expected)


def test_paired_es_pairs_fly_common_random_numbers():
    """One seed and one policy give one return (the pair's difference is the direction's alone); two seeds do not."""
    import numpy as np
    import torch

    from studies.paired_es import fly
    from swarm_env import SwarmConfig

    policy, _ = _head_corrected()
    cfg = SwarmConfig(num_uavs=2, episode_length=4, action_mode="formation")
    f = fly(policy, cfg, torch.zeros(3, 22, 16), torch.zeros(3, 22), [7, 7, 8])["reward"]
    assert f[0] == f[1] and f[0] != f[2] and np.isfinite(f).all()


# --------------------------------------------------------------------------- template search (CEM)
def test_a_template_flown_from_flat_states_through_an_empty_planner_pays_what_the_controller_pays():
    """studies/template_search.py --plan: the template read from the flat state (float32, [-1, 1]) through a planner
    with nothing to try, its episodes in lockstep, pays episode for episode what the same template flown as a
    controller on the simulator's own positions pays (:func:`swarm_env.evaluation.evaluate_controller`), up to the
    state's float32 rounding."""
    import numpy as np

    from agents.planner import SlotPlannerConfig
    from studies.template_search import evaluate_planned, evaluate_theta
    from swarm_env import SwarmConfig
    from swarm_env.controllers.template import parameter_count

    cfg = SwarmConfig(num_uavs=4, action_mode="formation", episode_length=12)
    theta = np.random.default_rng(4).standard_normal(parameter_count("her_line", 4))  # one that pays secrecy
    controller = evaluate_theta("her_line", theta, cfg, 3, 77)
    planned = evaluate_planned("her_line", theta, cfg, 3, 77, SlotPlannerConfig(candidates=0))
    assert controller["secrecy_rate"] > 0.1
    for key, value in controller.items():
        assert abs(planned[key] - value) <= 1e-3 * max(1.0, abs(value)), key


@pytest.mark.parametrize(
    "argv, why",
    [
        (["--self-imitation", "8"], "options of --learner gdmtd3"),
        (["--learner", "gdmtd3", "--no-q"], "needs --self-imitation N"),
        (["--learner", "gdmtd3", "--self-imitation", "-1"], "must be >= 0, got -1"),
    ],
)
def test_template_search_refuses_self_imitation_options_it_cannot_honour(argv, why, monkeypatch, capsys):
    """A self-imitation option the CEM has no use for, the cloning term alone with no demonstrations, and a
    negative count are refused by name before anything is flown."""
    import sys

    from studies import template_search

    monkeypatch.setattr(sys, "argv", ["template_search", *argv, "--out", "/nonexistent/never_written"])
    with pytest.raises(SystemExit):
        template_search.main()
    assert why in capsys.readouterr().err


def test_the_climb_threshold_by_hand():
    """Table II: W = 19.6 N, P_hover = 165.84 W, so a metre of climb costs 19.6 / 165.84 = 0.11819 reward once; a
    metre paying 0.0092 a slot is worth 0.0092 / (1 - gamma), which passes 0.11819 above gamma = 1 - 0.0092 /
    0.11819 = 0.92216; with energy weight 2 the cost doubles."""
    from studies.gap_to_causal import climb_cost, climb_pays_above
    from swarm_env.config import SwarmConfig

    cfg = SwarmConfig()
    assert climb_cost(cfg) == pytest.approx(0.11819, abs=1e-5)
    assert climb_pays_above(0.0092, cfg) == pytest.approx(0.92216, abs=1e-5)
    assert climb_cost(cfg.replace(energy_weight=2.0)) == pytest.approx(0.23637, abs=1e-5)
    assert climb_cost(cfg.replace(num_uavs=16)) == pytest.approx(climb_cost(cfg))
