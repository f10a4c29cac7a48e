"""SwarmCB environments: UAV-swarm collaborative beamforming against a mobile eavesdropper.

``parallel_env`` / ``env`` (PettingZoo, one agent per UAV), ``SharedRewardWrapper``
(the paper's team reward), ``FlatSwarmEnv`` (the paper's single agent, also
registered as ``SwarmCB-Flat-v0``; its vector-reward twin ``SwarmCB-MO-Flat-v0``, :mod:`swarm_env.mo`), and the pure physics in ``swarm_env.physics``.
"""

import gymnasium

from swarm_env.array_env import MultiAgentObs, SwarmArrayEnv
from swarm_env.config import SwarmConfig
from swarm_env.flat import FlatSwarmEnv
from swarm_env.parallel_env import UavSwarmParallelEnv, env, parallel_env, raw_env
from swarm_env.wrappers import SharedRewardWrapper

if "SwarmCB-Flat-v0" not in gymnasium.registry:
    # vector_entry_point: gymnasium.make_vec("SwarmCB-Flat-v0", num_envs=B) returns the batched SwarmVectorEnv.
    gymnasium.register(
        id="SwarmCB-Flat-v0",
        entry_point="swarm_env.flat:FlatSwarmEnv",
        vector_entry_point="swarm_env.vector:SwarmVectorEnv",
    )
if "SwarmCB-MO-Flat-v0" not in gymnasium.registry:
    # MO-Gymnasium's form: the vector reward of swarm_env.objectives (reward_space, reward_dim).  Gymnasium's
    # passive checker wants a scalar reward, so it is off by default, as mo_gymnasium.make turns it off.
    gymnasium.register(
        id="SwarmCB-MO-Flat-v0",
        disable_env_checker=True,
        entry_point="swarm_env.mo:MOFlatSwarmEnv",
        vector_entry_point="swarm_env.mo:MOSwarmVectorEnv",
    )

__all__ = [
    "FlatSwarmEnv",
    "MultiAgentObs",
    "SwarmArrayEnv",
    "SharedRewardWrapper",
    "SwarmConfig",
    "UavSwarmParallelEnv",
    "env",
    "parallel_env",
    "raw_env",
]
