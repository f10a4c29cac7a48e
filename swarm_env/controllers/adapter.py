"""Any controller in any action mode: a controller's move replayed in the env's own action mode.

Each reference controller plans in one action mode (:class:`~swarm_env.controllers.causal.CausalController`
and :class:`~swarm_env.controllers.multinull.MultiNullController` in velocity mode,
:class:`~swarm_env.controllers.demonstrator.EndfireDemonstrator` in the formation mode).
:class:`InActionMode` decodes the controller's action with its own mode's move
(:func:`swarm_env.slot.velocity_move`, :func:`swarm_env.slot.formation_move`) and re-encodes the same positions
and weights in the target mode (:func:`swarm_env.slot.move_actions`), so the env flies the controller's swarm
whatever its mode: demonstrations for a learner in the formation mode from the causal controller, say.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from swarm_env.config import ACTION_MODES, SwarmConfig
from swarm_env.slot import formation_move, move_actions, phase_channels, velocity_move


class InActionMode:
    """``act(positions (K, 3) m, eve_position (3,) | (E, 3) m) -> (K, A)`` float32 in ``config.action_mode``.

    controller: has ``act(positions, eve_position)`` returning ``(K, A_native)`` actions in ``native_mode``
    (and optionally ``reset``).  config: the env's scenario (its ``action_mode`` is the target)."""

    def __init__(self, controller: Any, native_mode: str, config: SwarmConfig) -> None:
        if native_mode not in ("velocity", "formation"):
            raise ValueError(f"InActionMode.native_mode must be 'velocity' or 'formation', got {native_mode!r}")
        if config.action_mode not in ACTION_MODES:
            raise ValueError(f"InActionMode: unknown target action_mode {config.action_mode!r}")
        self.controller, self.native_mode, self.cfg = controller, native_mode, config
        self.native_cfg = config.replace(action_mode=native_mode)

    def reset(self, seed: int | None = None) -> None:
        reset = getattr(self.controller, "reset", None)
        if reset is not None:
            reset() if seed is None else reset(seed)

    def act(self, positions: np.ndarray, eve_position: np.ndarray) -> np.ndarray:
        native = np.asarray(self.controller.act(positions, eve_position), dtype=np.float64)
        if self.native_mode == self.cfg.action_mode:
            return native.astype(np.float32)
        positions = np.asarray(positions, dtype=np.float64)
        eve = np.asarray(eve_position, dtype=np.float64)
        # The phase channel refers to the first eavesdropper (to each, with formation_phases='every').
        observed = eve[0] if eve.ndim == 2 and phase_channels(self.cfg) == 1 else eve
        if self.native_mode == "velocity":
            new, _ = velocity_move(positions, native, self.native_cfg)
        else:
            new, _ = formation_move(positions, native, observed, self.native_cfg)
        weights = (native[..., -1] + 1.0) * 0.5
        return move_actions(positions, new, weights, observed, self.cfg).astype(np.float32)


__all__ = ["InActionMode"]
