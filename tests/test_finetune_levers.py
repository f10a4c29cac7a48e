"""Every fine-tuning lever of ``train.finetune`` builds a config its learner accepts (``studies/offline_online.py``
runs them by name; a lever whose overrides its algorithm refuses fails only when its run starts)."""

import json

import pytest

from agents.registry import parse_overrides
from train.finetune import FORMATION_CHANNEL_SCALE, LEVERS, lever_config
from train.main_job import recipe_config


@pytest.fixture
def clone_dir(tmp_path):
    (tmp_path / "config.json").write_text(json.dumps(recipe_config(2, 0).to_dict()))
    (tmp_path / "checkpoint.pt").write_bytes(b"")  # configs check the file is there; nothing loads it here
    return str(tmp_path)


@pytest.mark.parametrize("lever", list(LEVERS))
def test_every_lever_builds_a_config_its_algorithm_accepts(lever, clone_dir):
    cfg = lever_config(lever, clone_dir, episodes=3, seed=1)
    assert cfg.episodes == 3 and cfg.seed == 1
    if cfg.algo != "dagger":
        td3_config, _ = parse_overrides(cfg.algo, cfg.agent)
        assert len(td3_config.noise_scale) == len(FORMATION_CHANNEL_SCALE)


def test_the_mlp_rows_take_the_noise_predictors_width_as_their_own(clone_dir):
    cfg = lever_config("td3: cloning in reach units", clone_dir, episodes=3)
    assert cfg.algo == "td3" and "diffusion_hidden" not in cfg.agent and cfg.agent["actor_hidden"] == [128, 128]


def test_translation_only_moves_the_swarms_x_y_alone_away_from_the_corner(clone_dir):
    agent = lever_config("translation only", clone_dir, episodes=3).agent
    assert agent["residual_scale"][:2] == [0.25, 0.25] and not any(agent["residual_scale"][2:])
    assert agent["residual_shift"][:2] == [-0.25, -0.25] and agent.get("bc_weight", 0.0) == 0.0


def test_a_fine_tunes_buffer_holds_every_transition_it_makes_and_no_more(tmp_path):
    """(3 episodes + 20 demonstration episodes + 1) x 100 slots; at K = 32 in the ctde setting the default 2e6 rows
    of 4,646 floats were more address space than the machine maps (the main job at K = 32 failed so), and the
    agent now builds."""
    from train.loop import build_agent, make_env
    from train.main_job import clone_at_size

    clone = clone_at_size(32, 2)
    (tmp_path / "config.json").write_text(json.dumps(clone.to_dict()))
    (tmp_path / "checkpoint.pt").write_bytes(b"")
    cfg = lever_config("residual+demos, cloning in reach units", str(tmp_path), episodes=3)
    assert cfg.agent["buffer_capacity"] == (3 + 20 + 1) * 100
    env = make_env(cfg)
    agent = build_agent(cfg.__class__(**{**cfg.to_dict(), "residual_base": None}), env)
    assert agent.buffer.capacity == 2400 and agent.buffer.obs.shape[1] > 4000


def test_the_slot_planner_lever_is_the_control_with_the_planner_and_nothing_else(clone_dir):
    control = lever_config("control", clone_dir, episodes=3).to_dict()
    planned = lever_config("dagger: slot planner", clone_dir, episodes=3).to_dict()
    assert planned["agent"].pop("plan_candidates") == 32
    assert planned == control
    assert control["agent"] == recipe_config(2, 0).agent  # the control keeps the clone's learner as it was


def test_the_mission_flies_through_the_planner_with_no_translation_or_climb_of_its_own(tmp_path):
    """The planner owns the swarm's horizontal translation and the base its altitude (docs "results": with 1 m/s of
    vertical reach a reward-model actor climbed out of the area, 95.9 events an episode on one seed)."""
    from train.finetune import MISSION_LEVER, mission_config
    from train.main_job import clone_config

    (tmp_path / "config.json").write_text(json.dumps(clone_config(2, 0).to_dict()))
    (tmp_path / "checkpoint.pt").write_bytes(b"")
    cfg = mission_config(str(tmp_path), episodes=3)
    assert LEVERS[MISSION_LEVER][0] == "gdmtd3" and cfg.setting == "ctde"
    assert cfg.agent["plan_candidates"] == 32
    assert cfg.agent["residual_scale"][:3] == [0.0, 0.0, 0.0] and all(cfg.agent["residual_scale"][6:])
