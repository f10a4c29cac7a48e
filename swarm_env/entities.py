"""One UAV's observation as a set: its own features and one token per other UAV, for any swarm size.

:meth:`swarm_env.simulator.SwarmSimulator.observations` lays UAV k's observation out as its own position (3) and
weight (1), then the other UAVs' offsets ``(q_j - q_k) / span`` (3 each) and their weights (1 each), then what
does not depend on K (the eavesdroppers' x-y offsets, the BS direction, the elapsed fraction and, with
``observation='phase'``, the phase features).  :func:`split_observation` cuts that layout into
``own (..., own_dim)`` and ``others (..., K - 1, 4)`` (one ``(offset (3), weight (1))`` token per other UAV, in
agent order), so a policy that pools over the tokens (deep sets, attention) takes the same parameters at any K
and is blind to the agents' order.  The swarm size is read off the observation's length
(:func:`uavs_in_observation`), the inverse of :func:`swarm_env.simulator.obs_dim`.
"""

from __future__ import annotations

import numpy as np

from swarm_env.simulator import obs_dim

#: Features of one other-UAV token: its offset from the observing UAV over the area's span (3), its weight (1).
TOKEN_DIM = 4


def own_dim(num_eavesdroppers: int = 1, observation: str = "paper") -> int:
    """Length of the own-feature part :func:`split_observation` returns, the observation's part that does not
    depend on K (own position and weight included): a one-UAV swarm's observation."""
    return obs_dim(1, observation, num_eavesdroppers)


def uavs_in_observation(length: int, num_eavesdroppers: int = 1, observation: str = "paper") -> int:
    """The swarm size K whose UAV observation is ``length`` long (the inverse of :func:`obs_dim`); ValueError
    naming the length where no K >= 2 gives it."""
    rest = int(length) - own_dim(num_eavesdroppers, observation)
    if rest < TOKEN_DIM or rest % TOKEN_DIM:
        raise ValueError(
            f"an observation of length {length} is no UAV's observation with {num_eavesdroppers} eavesdropper(s) "
            f"and observation={observation!r} (length {own_dim(num_eavesdroppers, observation)} + 4 (K - 1), K >= 2)"
        )
    return rest // TOKEN_DIM + 1


def split_observation(
    observation: np.ndarray, num_eavesdroppers: int = 1, observation_kind: str = "paper"
) -> tuple[np.ndarray, np.ndarray]:
    """``(own (..., own_dim), others (..., K - 1, 4))`` from UAV observations ``(..., obs_dim)`` of any K.

    ``own`` is the UAV's position and weight followed by the K-free tail (eavesdroppers, BS direction, time,
    phase features), in the env's order; ``others[..., i]`` is the i-th other UAV's ``(offset / span (3),
    weight (1))``.  ``observation_kind``: the config's ``observation`` ('paper' or 'phase')."""
    obs = np.asarray(observation)
    k = uavs_in_observation(obs.shape[-1], num_eavesdroppers, observation_kind)
    n = k - 1
    offsets = obs[..., 4 : 4 + 3 * n].reshape(obs.shape[:-1] + (n, 3))
    weights = obs[..., 4 + 3 * n : 4 + 4 * n, None]
    own = np.concatenate([obs[..., :4], obs[..., 4 + 4 * n :]], axis=-1)
    return own, np.concatenate([offsets, weights], axis=-1)


__all__ = ["TOKEN_DIM", "own_dim", "split_observation", "uavs_in_observation"]
