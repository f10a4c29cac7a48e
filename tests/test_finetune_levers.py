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
