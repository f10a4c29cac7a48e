"""What a single-target controller plans with when the env is richer than the paper's model.

The reference controllers know the propagation model, but they cannot know a slot's position or phase
errors (drawn after they act).  With E > 1 eavesdroppers the causal controller, the oracle optimiser and
the end-fire line aim their null at the one whose channel from the array centre is strongest (the
nearest, up to LoS), so the others leak through the sidelobes (what the robustness experiment measures);
the compact formations' per-slot weights (:class:`~swarm_env.controllers.strong.StrongDeployment`) are
optimised against all of them.
"""

from __future__ import annotations

import numpy as np

from swarm_env.config import SwarmConfig
from swarm_env.links import target_index  # the env's own rule too (TargetEavesdropperView)


def planning_config(config: SwarmConfig) -> SwarmConfig:
    """``config`` with one eavesdropper and no imperfections: the model a controller scores its plans in."""
    return config.replace(
        num_eavesdroppers=1, eavesdropper_counts=(), position_error_std_m=0.0, phase_error_std_rad=0.0
    )


def target_eavesdropper(positions: np.ndarray, eve_positions: np.ndarray, config: SwarmConfig) -> np.ndarray:
    """``(3,)`` m: ``eve_positions`` itself when it is one point ``(3,)``; of ``(E, 3)``, the one
    :func:`target_index` picks."""
    eves = np.asarray(eve_positions, dtype=np.float64)
    return eves if eves.ndim == 1 else eves[target_index(positions, eves, config)]


__all__ = ["planning_config", "target_eavesdropper", "target_index"]
