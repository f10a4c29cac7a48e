"""Learning tests that can fail: trained agents beat the random deployment on a small swarm.

K = 2, 25-slot episodes, 80 training episodes (2000 steps, 1801 updates), seed 0.
Measured when this test was written (seeds 0 and 1): evaluated secrecy rate
per step TD3 0.301 / 0.285, GDMTD3 0.254 / 0.292, random strategy 0.124; episode
reward TD3 -16.9 / -16.4, GDMTD3 -20.1 / -17.7, random -59.9.  The margins
below (1.5x the random secrecy rate, +20 reward) sit well inside that.  GDMTD3 trains 60 episodes (1500 steps,
1301 updates): measured 2026-12-20 on seeds 0 / 1 / 2, secrecy 0.322 / 0.415 / 0.404 and reward -30.5 / -21.1 /
-35.4, each inside both margins (at 40 episodes every seed's reward, -57.1 / -59.6 / -49.5, misses the +20).
"""

import pytest

from swarm_env import FlatSwarmEnv
from train.config import TrainConfig
from train.evaluate import evaluate, evaluate_deployment, summarise
from train.loop import build_agent, load_agent_checkpoint, train

ENV = {"num_uavs": 2, "episode_length": 25}


@pytest.fixture(scope="module")
def random_strategy():
    return evaluate_deployment("random", TrainConfig(env=ENV).swarm_config(), 20)  # only the row compared


@pytest.mark.parametrize("algo, episodes", [("td3", 80), ("gdmtd3", 60)])
def test_trained_agent_beats_the_random_strategy(tmp_path, algo, episodes, random_strategy):
    cfg = TrainConfig(
        algo=algo,
        episodes=episodes,
        seed=0,
        eval_every=0,
        eval_episodes=1,
        checkpoint_every=1000,
        env=ENV,
        agent={"learning_starts": 200, "batch_size": 64},
    )
    train(cfg, tmp_path / algo, progress=False)
    env = FlatSwarmEnv(cfg.swarm_config())
    agent = build_agent(cfg, env)
    load_agent_checkpoint(agent, tmp_path / algo / "checkpoint.pt", 2)
    learned = summarise(evaluate(env, lambda o: agent.act(o, explore=False), 20))
    assert learned["secrecy_rate"]["mean"] > 1.5 * random_strategy["secrecy_rate"]["mean"]
    assert learned["reward"]["mean"] > random_strategy["reward"]["mean"] + 20.0
