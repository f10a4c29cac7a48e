"""The paper's deployment strategies (VI-A) as policies on the flat env in position mode.

Each maps a flat observation to the flat position-mode action: UAV k's target
position scaled affinely from the area to [-1, 1], then its weight mapped to
[-1, 1].  They take the area bounds as arrays and never look at env internals.

- ``random``: a random position in the area and random weights every slot.
- ``laa``: a line along x with ``spacing`` between neighbours, weights 1.
- ``paa``: a square-ish grid (ceil(sqrt(K)) columns) with ``spacing``, weights 1.
- ``caa``: K UAVs equally spaced on a circle of radius 0.5 m, weights 1.  With
  K > 6 a 0.5 m radius puts neighbours closer than a 0.5 m D_min, so the radius
  is raised to ``spacing / (2 sin(pi / K))`` there (0.653 m for K = 8).

All formations are centred on the area (mid-altitude).  Starting from the env's
random initial positions, the first slot flies to the formation, so the energy
of that flight (and its speed penalty) is counted.
"""

from __future__ import annotations

import math

import numpy as np

#: The paper's four deployments (random, LAA, PAA, CAA), by name.
DEPLOYMENTS = ("random", "laa", "paa", "caa")


def formation_offsets(name: str, num_uavs: int, spacing: float = 0.5, radius: float = 0.5) -> np.ndarray:
    """``(K, 3)`` m offsets from the formation centre for ``laa``, ``paa`` or ``caa``."""
    k = num_uavs
    offsets = np.zeros((k, 3))
    if name == "laa":
        offsets[:, 0] = (np.arange(k) - (k - 1) / 2.0) * spacing
    elif name == "paa":
        cols = math.ceil(math.sqrt(k))
        rows = math.ceil(k / cols)
        idx = np.arange(k)
        offsets[:, 0] = (idx % cols - (cols - 1) / 2.0) * spacing
        offsets[:, 1] = (idx // cols - (rows - 1) / 2.0) * spacing
    elif name == "caa":
        if k > 1:
            radius = max(radius, spacing / (2.0 * math.sin(math.pi / k)))
            angle = 2.0 * math.pi * np.arange(k) / k
            offsets[:, 0] = radius * np.cos(angle)
            offsets[:, 1] = radius * np.sin(angle)
    else:
        raise ValueError(f"unknown formation {name!r}; formations are 'laa', 'paa', 'caa'")
    return offsets


class DeploymentPolicy:
    """A fixed or random deployment as a policy: ``act(obs) -> (4K,)`` action.

    low, high: ``(3,)`` m area bounds (x, y, z).  The observation is ignored:
    these strategies do not react to the eavesdropper.
    """

    def __init__(self, name: str, num_uavs: int, low, high, spacing: float = 0.5, seed: int = 0) -> None:
        if name not in DEPLOYMENTS:
            raise ValueError(f"unknown deployment {name!r}; choose from {DEPLOYMENTS}")
        self.name = name
        self.num_uavs = num_uavs
        self.low = np.asarray(low, dtype=np.float64)
        self.high = np.asarray(high, dtype=np.float64)
        self.rng = np.random.default_rng(seed)
        if name != "random":
            centre = (self.low + self.high) / 2.0
            targets = centre + formation_offsets(name, num_uavs, spacing)
            if np.any(targets < self.low) or np.any(targets > self.high):
                raise ValueError(f"the {name} formation of {num_uavs} UAVs does not fit in the area")
            scaled = 2.0 * (targets - self.low) / (self.high - self.low) - 1.0
            self._action = np.concatenate([scaled, np.ones((num_uavs, 1))], axis=1).reshape(-1)

    def act(self, obs: np.ndarray | None = None, explore: bool = False) -> np.ndarray:
        if self.name == "random":
            return self.rng.uniform(-1.0, 1.0, 4 * self.num_uavs).astype(np.float32)
        return self._action.astype(np.float32)


__all__ = ["DEPLOYMENTS", "DeploymentPolicy", "formation_offsets"]
