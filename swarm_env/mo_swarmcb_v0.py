"""MOMAland-style versioned entry module: ``from swarm_env import mo_swarmcb_v0; mo_swarmcb_v0.parallel_env()``.

``parallel_env`` (a ``momaland.utils.env.MOParallelEnv``, :class:`swarm_env.mo_parallel.MOSwarmParallelEnv`),
``env`` (its AEC form, MOMAland's ``mo_parallel_to_aec``) and ``raw_env``, as MOMAland's own environment modules
expose them.  Needs the ``mo`` extra (``pip install 'swarmcb[mo]'``).
"""

from __future__ import annotations

from typing import Any

from momaland.utils.conversions import mo_parallel_to_aec

from swarm_env.config import SwarmConfig
from swarm_env.mo_parallel import MOSwarmParallelEnv
from swarm_env.parallel_env import factory_config


def parallel_env(
    config: SwarmConfig | None = None,
    render_mode: str | None = None,
    max_cycles: int | None = None,
    reward: str = "shared",
    **overrides: Any,
) -> MOSwarmParallelEnv:
    """The MO parallel env.  ``max_cycles`` sets ``episode_length``; other keyword arguments override
    :class:`SwarmConfig` fields.  ``reward``: ``"shared"`` (every UAV the swarm's vector) or ``"difference"``."""
    return MOSwarmParallelEnv(factory_config(config, max_cycles, overrides), render_mode, reward)


def env(**kwargs: Any):
    """The AEC version (MOMAland's ``mo_parallel_to_aec``) of :func:`parallel_env`, with the same options."""
    return mo_parallel_to_aec(parallel_env(**kwargs))


raw_env = MOSwarmParallelEnv

__all__ = ["env", "parallel_env", "raw_env"]
