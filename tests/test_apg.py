"""APG: the gradient phase ascends the window return through the twin, fine-tunes a DAgger run, and says
what is wrong with a bad configuration."""

import numpy as np
import pytest
import torch

from agents.apg import APG, APGConfig
from agents.registry import make_agent
from swarm_env import SwarmConfig
from swarm_env.controllers.demonstrator import EndfireDemonstrator
from swarm_env.reward_model import FormationRewardModel
from train.config import ConfigError, TrainConfig
from train.loop import load_trained, train

ENV = {"num_uavs": 4, "action_mode": "formation", "observation": "phase", "episode_length": 8}
AGENT = {"hidden": [32, 32], "batch_size": 32, "apg_batch": 8, "horizon": 3, "lr_decay_updates": 50}


def _dagger_run(tmp_path):
    cfg = TrainConfig(
        algo="dagger",
        episodes=3,
        eval_every=0,
        eval_episodes=1,
        save_buffer=True,
        env=ENV,
        agent={k: v for k, v in AGENT.items() if k in ("hidden", "batch_size", "lr_decay_updates")},
    )
    return train(cfg, tmp_path / "dagger", progress=False)


def test_gradient_phase_ascends_the_window_return(tmp_path):
    """From a DAgger clone, one pure analytic-gradient step (bc_weight 0, a small Adam step) raises the window
    return on the very start states and eavesdropper path the step differentiated."""
    run = _dagger_run(tmp_path)
    cfg = SwarmConfig(**ENV)
    model = FormationRewardModel(cfg, seed=1)
    agent = APG(
        5 * 4 + 6,
        11 * 4,
        EndfireDemonstrator(cfg).act_on_states,
        model,
        APGConfig(
            hidden=(32, 32), batch_size=24, apg_batch=24, horizon=3, apg_lr=1e-6, bc_weight=0.0, imitation_episodes=0
        ),
        seed=0,
    )
    from train.loop import load_agent_checkpoint

    load_agent_checkpoint(agent, run / "checkpoint.pt", 4)
    agent.size = 24
    agent.rng = np.random.default_rng(0)
    starts = torch.as_tensor(agent.data_obs[np.random.default_rng(0).integers(0, 24, 24), 0])
    noise = model.generator.get_state()

    def window_return():
        model.generator.set_state(noise)
        with torch.no_grad():
            return float(model.rollout(agent._policy_tensor, starts, 3, 0.95)[0].mean())

    before = window_return()
    model.generator.set_state(noise)
    agent.update()
    assert agent.last_return == pytest.approx(before, rel=1e-5)  # the step saw exactly these windows
    assert window_return() > before


def test_apg_fine_tunes_a_dagger_run(tmp_path):
    run = _dagger_run(tmp_path)
    cfg = TrainConfig(
        algo="apg",
        episodes=2,
        eval_every=0,
        eval_episodes=1,
        env=ENV,
        init_from=str(run),
        agent={**AGENT, "imitation_episodes": 0, "apg_updates_per_step": 0.5},
    )
    out = train(cfg, tmp_path / "apg", progress=False)
    _, agent, _ = load_trained(out)
    assert agent.episodes == 3 + 2  # the DAgger run's counter, carried over: its checkpoint was loaded
    assert not agent.expert_flies
    rows = (out / "progress.csv").read_text().splitlines()
    q_mean = rows[0].split(",").index("q_mean")
    assert len(rows) == 3 and rows[-1].split(",")[q_mean] != ""  # q_mean, the window return, logged


def test_bad_configurations_name_what_is_wrong(tmp_path):
    with pytest.raises(ConfigError, match="init_from"):
        TrainConfig(algo="apg", env=ENV, init_from=str(tmp_path / "missing"))
    with pytest.raises(ConfigError, match="observation='phase'"):
        TrainConfig(algo="apg", env={**ENV, "observation": "paper"})
    with pytest.raises(ValueError, match="model="):
        make_agent("apg", 26, 44, expert=lambda o: o)
    for field, value in (("horizon", 0), ("discount", 0.0), ("apg_lr", 0.0), ("bc_weight", -1.0)):
        with pytest.raises(ValueError, match=field):
            APGConfig(**{field: value})
