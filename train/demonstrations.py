"""Demonstrations from the causal reference controller, for learners that learn from them.

:func:`causal_demonstrations` runs :class:`swarm_env.controllers.causal.CausalController` on the
setting's env (:class:`swarm_env.FlatSwarmEnv`, or :class:`swarm_env.array_env.SwarmArrayEnv` for the
multi-agent settings) and returns its transitions in that env's own observation and action spaces
(whatever ``SwarmConfig.observation`` says), so an agent stores them exactly as it stores its own.
The controller reads the env's joint state (the UAV positions and the eavesdropper's current position) to
act; the agent only ever sees the arrays.
"""

from __future__ import annotations

import numpy as np

from swarm_env import FlatSwarmEnv, SwarmConfig
from swarm_env.array_env import SwarmArrayEnv
from swarm_env.controllers.causal import CausalController

DEMONSTRATION_STREAM = 0xDE70


def demonstration_seed(seed: int, episode: int) -> int:
    """Seed of demonstration episode ``episode`` of a run seeded ``seed``: a stream of its own, below
    :data:`swarm_env.evaluation.EVAL_SEED_BASE` (so never an evaluation episode)."""
    state = np.random.SeedSequence([int(seed), DEMONSTRATION_STREAM, int(episode)]).generate_state(1, np.uint32)
    return int(state[0]) % 2_000_000_000


def causal_demonstrations(
    swarm: SwarmConfig, episodes: int, seed: int = 0, setting: str = "flat", **controller_args
) -> dict:
    """``episodes`` episodes of the causal controller: ``obs``, ``action``, ``reward`` (the team reward),
    ``next_obs``, ``terminated`` with one row per slot (``episodes * N`` rows), float32; plus
    ``secrecy_rate (episodes,)``, the per-slot mean of each episode (what the demonstrations are worth).

    setting: ``"flat"`` (:class:`FlatSwarmEnv`: ``obs (rows, S)``, ``action (rows, 4K)``) or a multi-agent
    setting (:class:`swarm_env.array_env.SwarmArrayEnv` with the team reward: ``obs`` and ``next_obs`` are
    ``(state (rows, S), agent_obs (rows, K, D))`` pairs, as the multi-agent learners take them,
    ``action (rows, K, 4)``)."""
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"causal_demonstrations: episodes must be an integer >= 1, got {episodes!r}")
    if swarm.action_mode != "velocity":
        raise ValueError(
            f"causal_demonstrations: the controller acts in velocity mode, got action_mode={swarm.action_mode!r}"
        )
    multi = setting != "flat"
    env = SwarmArrayEnv(swarm, reward_mode="shared") if multi else FlatSwarmEnv(swarm)
    controller = CausalController(swarm, seed=seed, **controller_args)
    rows: dict[str, list] = {k: [] for k in ("obs", "action", "reward", "next_obs", "terminated")}
    secrecy = []
    for i in range(episodes):
        obs, _ = env.reset(seed=demonstration_seed(seed, i))
        controller.reset()
        done, total, steps = False, 0.0, 0
        while not done:
            positions, _weights, eve_now = env.joint_state()
            action = controller.act(positions, eve_now)
            action = action if multi else action.reshape(-1)
            next_obs, reward, terminated, truncated, info = env.step(action)
            reward = info["team_reward"] if multi else reward
            for key, value in (
                ("obs", obs),
                ("action", action),
                ("reward", reward),
                ("next_obs", next_obs),
                ("terminated", terminated),
            ):
                rows[key].append(value)
            total += info["secrecy_rate"]
            steps += 1
            obs, done = next_obs, terminated or truncated
        secrecy.append(total / steps)
    out: dict = {k: np.asarray(v, dtype=np.float32) for k, v in rows.items() if k not in ("obs", "next_obs")}
    for key in ("obs", "next_obs"):
        if multi:
            out[key] = (
                np.asarray([o.state for o in rows[key]], dtype=np.float32),
                np.asarray([o.obs for o in rows[key]], dtype=np.float32),
            )
        else:
            out[key] = np.asarray(rows[key], dtype=np.float32)
    out["secrecy_rate"] = np.asarray(secrecy)
    return out


__all__ = ["causal_demonstrations", "demonstration_seed"]
