"""Demonstrations from the causal reference controller, for learners that learn from them.

:func:`causal_demonstrations` runs :class:`swarm_env.controllers.causal.CausalController` on a
:class:`swarm_env.FlatSwarmEnv` and returns its transitions in the flat env's own observation and action
spaces (whatever ``SwarmConfig.observation`` says), so an agent stores them exactly as it stores its own.
The controller reads the env's joint state (the UAV positions and the eavesdropper's current position) to
act; the agent only ever sees the arrays.
"""

from __future__ import annotations

import numpy as np

from swarm_env import FlatSwarmEnv, SwarmConfig
from swarm_env.controllers.causal import CausalController

DEMONSTRATION_STREAM = 0xDE70


def demonstration_seed(seed: int, episode: int) -> int:
    """Seed of demonstration episode ``episode`` of a run seeded ``seed``: a stream of its own, below
    :data:`train.evaluate.EVAL_SEED_BASE` (so never an evaluation episode)."""
    state = np.random.SeedSequence([int(seed), DEMONSTRATION_STREAM, int(episode)]).generate_state(1, np.uint32)
    return int(state[0]) % 2_000_000_000


def causal_demonstrations(swarm: SwarmConfig, episodes: int, seed: int = 0, **controller_args) -> dict[str, np.ndarray]:
    """``episodes`` episodes of the causal controller: ``obs``, ``action``, ``reward`` (the team reward),
    ``next_obs``, ``terminated`` arrays with one row per slot (``episodes * N`` rows), float32; plus
    ``secrecy_rate (episodes,)``, the per-slot mean of each episode (what the demonstrations are worth)."""
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"causal_demonstrations: episodes must be an integer >= 1, got {episodes!r}")
    if swarm.action_mode != "velocity":
        raise ValueError(f"causal_demonstrations: the controller acts in velocity mode, got action_mode={swarm.action_mode!r}")
    env = FlatSwarmEnv(swarm)
    controller = CausalController(swarm, seed=seed, **controller_args)
    rows: dict[str, list] = {k: [] for k in ("obs", "action", "reward", "next_obs", "terminated")}
    secrecy = []
    for i in range(episodes):
        obs, _ = env.reset(seed=demonstration_seed(seed, i))
        controller.reset()
        done, total, steps = False, 0.0, 0
        while not done:
            positions, _weights, eve_now = env.joint_state()
            action = controller.act(positions, eve_now).reshape(-1)
            next_obs, reward, terminated, truncated, info = env.step(action)
            for key, value in (("obs", obs), ("action", action), ("reward", reward), ("next_obs", next_obs),
                               ("terminated", terminated)):
                rows[key].append(value)
            total += info["secrecy_rate"]
            steps += 1
            obs, done = next_obs, terminated or truncated
        secrecy.append(total / steps)
    out = {k: np.asarray(v, dtype=np.float32) for k, v in rows.items()}
    out["secrecy_rate"] = np.asarray(secrecy)
    return out


__all__ = ["causal_demonstrations", "demonstration_seed"]
