"""PettingZoo-style versioned entry module: ``from swarm_env import swarmcb_v0; swarmcb_v0.env()``.

Exposes ``env`` (AEC), ``parallel_env`` and ``raw_env`` as PettingZoo's own
environment modules do (and as ``pettingzoo.test.max_cycles_test`` expects).
"""

from swarm_env.parallel_env import env, parallel_env, raw_env

__all__ = ["env", "parallel_env", "raw_env"]
