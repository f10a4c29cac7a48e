"""The E-null controller made a demonstrator for imitation learners (:class:`ENullDemonstrator`): its move in the
formation action mode, a smooth function of what a policy observes."""

from __future__ import annotations

import numpy as np

from swarm_env.config import SwarmConfig
from swarm_env.controllers.adapter import InActionMode
from swarm_env.controllers.demonstrator import ObservedDemonstrator
from swarm_env.controllers.multinull import MultiNullController
from swarm_env.slot import phase_channels


class ENullDemonstrator(ObservedDemonstrator):
    """The E-null controller made a demonstrator for imitation learners: ``act(positions (K, 3) m,
    eve_positions (E, 3) | (3,) m) -> (K, 11)`` formation-mode action.

    :class:`MultiNullController`'s move re-encoded in the formation mode
    (:class:`swarm_env.controllers.adapter.InActionMode`: the coarse offsets carry the places, the fine channel
    their change), with three defaults that make it a smooth function of what a policy observes:
    ``assignment="fixed"`` (factor i always zeros eavesdropper ``i mod E`` in the env's order, so the formation
    never rearranges when two channels swap order), ``multiples=1`` (the shortest zeroing spacing of each factor,
    not the shortest formation among several: that choice flips) and ``phase_lock=True`` (the other
    eavesdroppers' pair vectors nudged so that the phases at the first one are her factors' pattern alone): the
    phase channel is then the constant label ``+-1/2`` (pi times the parity of UAV k's bits of her factors), as the
    end-fire demonstrator's Thue-Morse pattern, and the env's phase snap keeps her zeros where a learner's
    offsets are a little off.  Memoryless, with a fixed UAV-to-place order (UAV k takes the bit pattern of k), so
    a label exists for any state a learner visits (:meth:`act_on_states`, :meth:`act_on_observations` read
    every eavesdropper).  What is left unsmooth cannot be avoided while every zero holds: a factor's spacing
    steps to the next odd multiple of its zeroing spacing where the eavesdropper's angle asks for it.

    config: the scenario (any action mode; the action is the formation mode's).  The other keywords go to
    :class:`MultiNullController` (margin, spacing_margin, multiples, assignment).
    """

    def __init__(
        self,
        config: SwarmConfig,
        assignment: str = "fixed",
        multiples: int = 4,
        phase_lock: bool = True,
        hold: bool = True,
        nudge_cost: float = 100.0,
        **controller_args,
    ) -> None:
        if not isinstance(config, SwarmConfig):
            raise ValueError(f"config must be a SwarmConfig, got {type(config).__name__}")
        k = config.num_uavs
        if k < 2 or k & (k - 1):
            raise ValueError(f"ENullDemonstrator needs K a power of 2 (its +-1/2 phase labels), got num_uavs={k}")
        self.cfg = config.replace(action_mode="formation")
        self.channels = phase_channels(self.cfg)
        self.controller = MultiNullController(
            config,
            assignment=assignment,
            multiples=multiples,
            phase_lock=phase_lock,
            hold=hold,
            nudge_cost=nudge_cost,
            **controller_args,
        )
        self._move = InActionMode(self.controller, "velocity", self.cfg)

    def reset(self, seed: int | None = None) -> None:
        """Memoryless: only the controller's counters restart."""
        self.controller.reset()

    def act(self, positions: np.ndarray, eve_positions: np.ndarray) -> np.ndarray:
        """The slot's formation-mode action ``(K, 11)`` float32 (the class docstring)."""
        eves = np.atleast_2d(np.asarray(eve_positions, dtype=np.float64))
        action = self._move.act(positions, eves)
        # Each phase channel's eavesdropper's own factors set each UAV's phase there, pi times the parity of its
        # bits of them (a common phase is free: +-1/2, away from the wrap at +-1), whatever the geometry.
        assigned = self.controller.assignment(np.mean(positions, axis=0), eves)
        for channel in range(self.channels):
            if channel == 0 and not self.controller.phase_lock and self.channels == 1:
                break  # unlocked, one channel: the geometry's own phases (InActionMode's)
            mine = [i for i, e in enumerate(assigned) if e == channel]
            parity = self.controller.bits[:, mine].sum(axis=1) % 2
            action[:, 9 + channel] = np.where(parity > 0, -0.5, 0.5)
        return action


__all__ = ["ENullDemonstrator"]
