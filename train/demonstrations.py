"""Demonstrations from any reference controller, in any action mode, for the learners that learn from them.

:func:`demonstrations` runs a controller (:data:`DEMONSTRATION_SOURCES`: the causal controller, the end-fire
demonstrator the DAgger recipe imitates, the E-null controller) on the setting's env
(:class:`swarm_env.FlatSwarmEnv`, or :class:`swarm_env.array_env.SwarmArrayEnv` for the multi-agent settings)
and returns its transitions in that env's own observation and action spaces (whatever
``SwarmConfig.observation`` and ``SwarmConfig.action_mode`` say: a controller that plans in another mode is
replayed through :class:`swarm_env.controllers.adapter.InActionMode`), so an agent stores them exactly as it
stores its own.  The controller reads the env's joint state (the UAV positions and the eavesdroppers' current
positions) to act; the agent only ever sees the arrays: the flat state, or the global state for a centralised
critic beside each UAV's own observation for its actor.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from swarm_env import FlatSwarmEnv, SwarmConfig
from swarm_env.array_env import SwarmArrayEnv
from swarm_env.controllers.adapter import InActionMode

DEMONSTRATION_STREAM = 0xDE70

#: name -> the action mode the controller plans in.
DEMONSTRATION_SOURCES = {"causal": "velocity", "endfire": "formation", "multinull": "velocity", "template": "formation"}


def demonstration_seed(seed: int, episode: int) -> int:
    """Seed of demonstration episode ``episode`` of a run seeded ``seed``: a stream of its own, below
    :data:`swarm_env.evaluation.EVAL_SEED_BASE` (so never an evaluation episode)."""
    state = np.random.SeedSequence([int(seed), DEMONSTRATION_STREAM, int(episode)]).generate_state(1, np.uint32)
    return int(state[0]) % 2_000_000_000


def make_controller(source: str, swarm: SwarmConfig, seed: int = 0, **controller_args: Any) -> InActionMode:
    """The controller ``source`` (:data:`DEMONSTRATION_SOURCES`) acting in ``swarm.action_mode``;
    ``controller_args`` go to its constructor."""
    if source not in DEMONSTRATION_SOURCES:
        raise ValueError(f"demonstrations: unknown source {source!r}; valid: {', '.join(DEMONSTRATION_SOURCES)}")
    native = DEMONSTRATION_SOURCES[source]
    planning = swarm.replace(action_mode=native)
    if source == "causal":
        from swarm_env.controllers.causal import CausalController

        controller = CausalController(planning, seed=seed, **controller_args)
    elif source == "endfire":
        from swarm_env.controllers.demonstrator import EndfireDemonstrator

        controller = EndfireDemonstrator(planning, **controller_args)
    elif source == "template":
        from swarm_env.controllers.template import TemplateController

        controller = TemplateController(planning, **controller_args)
    else:
        from swarm_env.controllers.multinull import MultiNullController

        controller = MultiNullController(planning, **controller_args)
    return InActionMode(controller, native, swarm)


def demonstrations(
    swarm: SwarmConfig, episodes: int, seed: int = 0, setting: str = "flat", source: str = "causal", **controller_args
) -> dict:
    """``episodes`` episodes of the controller ``source``: ``obs``, ``action``, ``reward`` (the team reward),
    ``next_obs``, ``terminated`` with one row per slot (``episodes * N`` rows), float32; plus
    ``secrecy_rate (episodes,)`` and ``team_reward (episodes,)``, each episode's per-slot mean secrecy rate and
    its summed team reward (what the demonstrations are worth).

    setting: ``"flat"`` (:class:`FlatSwarmEnv`: ``obs (rows, S)``, ``action (rows, A K)``) or a multi-agent
    setting (:class:`swarm_env.array_env.SwarmArrayEnv` with the team reward: ``obs`` and ``next_obs`` are
    ``(state (rows, S), agent_obs (rows, K, D))`` pairs, as the multi-agent learners take them,
    ``action (rows, K, A)``)."""
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"demonstrations: episodes must be an integer >= 1, got {episodes!r}")
    controller = make_controller(source, swarm, seed=seed, **controller_args)
    multi = setting != "flat"
    env = SwarmArrayEnv(swarm, reward_mode="shared") if multi else FlatSwarmEnv(swarm)
    rows: dict[str, list] = {k: [] for k in ("obs", "action", "reward", "next_obs", "terminated")}
    secrecy, returns = [], []
    for i in range(episodes):
        obs, _ = env.reset(seed=demonstration_seed(seed, i))
        controller.reset()
        done, total, ret, steps = False, 0.0, 0.0, 0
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
            ret += float(reward)
            steps += 1
            obs, done = next_obs, terminated or truncated
        secrecy.append(total / steps)
        returns.append(ret)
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
    out["team_reward"] = np.asarray(returns)
    return out


def causal_demonstrations(swarm: SwarmConfig, episodes: int, seed: int = 0, setting: str = "flat", **controller_args):
    """:func:`demonstrations` of the causal controller (``source="causal"``), in ``swarm``'s action mode."""
    return demonstrations(swarm, episodes, seed, setting, "causal", **controller_args)


__all__ = [
    "DEMONSTRATION_SOURCES",
    "causal_demonstrations",
    "demonstration_seed",
    "demonstrations",
    "make_controller",
]
