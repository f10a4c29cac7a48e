"""The E-null controller made a demonstrator for imitation learners (:class:`ENullDemonstrator`): its move in the
formation action mode, a smooth function of what a policy observes."""

from __future__ import annotations

import numpy as np

from swarm_env.config import SwarmConfig
from swarm_env.controllers.adapter import InActionMode
from swarm_env.controllers.demonstrator import ObservedDemonstrator
from swarm_env.controllers.multinull import MultiNullController
from swarm_env.phase_snap import eavesdropper_copies
from swarm_env.slot import phase_channels


class ENullDemonstrator(ObservedDemonstrator):
    """The E-null controller made a demonstrator for imitation learners: ``act(positions (K, 3) m,
    eve_positions (E, 3) | (3,) m) -> (K, 10 + C)`` formation-mode action, C its phase channels (1, or E with
    ``formation_phases='every'``).

    :class:`MultiNullController`'s move re-encoded in the formation mode
    (:class:`swarm_env.controllers.adapter.InActionMode`: the coarse offsets carry the places, the fine channel
    their change), with defaults that make it a smoother function of what a policy observes:
    ``assignment="fixed"`` (factor i always zeros eavesdropper ``i mod E`` in the env's order, so the formation
    never rearranges when two channels swap order), ``hold=True`` (a factor keeps its current odd multiple while
    it fits), ``phase_lock=True`` with ``multiples=4`` and ``nudge_cost=100`` (the pair vectors nudged, the least
    nudged combination preferred, so that the phases at each eavesdropper a phase channel refers to are her
    factors' pattern alone).  Each phase channel is then the constant label ``+-1/2`` (pi times the parity of UAV
    k's bits of that eavesdropper's factors), as the end-fire demonstrator's Thue-Morse pattern, and the env's
    phase snap keeps those zeros where a learner's offsets are a little off; unlocked, the labels stay the pattern
    with several channels (the snap then makes the zeros) and are the geometry's own phases with one.  Memoryless,
    with a fixed UAV-to-place order (UAV k takes the bit pattern of k), so a label exists for any state a learner
    visits (:meth:`~swarm_env.controllers.demonstrator.ObservedDemonstrator.act_on_states`,
    :meth:`~swarm_env.controllers.demonstrator.ObservedDemonstrator.act_on_observations` read every eavesdropper).  ``spacing="constant"``
    (pairs at ``(D_min + spacing_margin) 2^i``) is the smooth alternative to the zeroing multiples, whose
    staircase a clone copies badly (``studies/multi_eve.py``).

    It keeps the controller's earlier flight (``altitude="current"``, ``assembly="direct"``,
    ``unzeroable="shortest"``: at the swarm's altitude, every UAV straight to its place), the teacher every learned
    E-null run was trained on; they can be given like any other keyword.

    config: the scenario (any action mode; the action is the formation mode's).  The other keywords go to
    :class:`MultiNullController` (margin, spacing_margin, spacing, cruise_speed, near_field, ...).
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
            **{"altitude": "current", "assembly": "direct", "unzeroable": "shortest", **controller_args},
        )
        self._move = InActionMode(self.controller, "velocity", self.cfg)

    def reset(self, seed: int | None = None) -> None:
        """Memoryless: only the controller's counters restart."""
        self.controller.reset()

    def act(self, positions: np.ndarray, eve_positions: np.ndarray) -> np.ndarray:
        """The slot's formation-mode action ``(K, 10 + C)`` float32 (the class docstring)."""
        eves = np.atleast_2d(np.asarray(eve_positions, dtype=np.float64))
        action = self._move.act(positions, eves)
        # Each phase channel's eavesdropper's own factors set each UAV's phase there, pi times the parity of its
        # bits of them (a common phase is free: +-1/2, away from the wrap at +-1), whatever the geometry.  The
        # controller plans for the distinct eavesdroppers (an absent slot's copy is its source): a copy's channel
        # takes its source's label.
        copies = eavesdropper_copies(eves)
        distinct = np.cumsum(~copies) - 1  # each present eavesdropper's index among the distinct ones
        same = np.all(eves[:, None, :] == eves[None, :, :], axis=-1)
        source = distinct[np.argmax(same, axis=1)]  # the first eavesdropper where each one stands
        assigned = self.controller.assignment(np.mean(positions, axis=0), eves[~copies])
        for channel in range(self.channels):
            if channel == 0 and not self.controller.phase_lock and self.channels == 1:
                break  # unlocked, one channel: the geometry's own phases (InActionMode's)
            mine = [i for i, e in enumerate(assigned) if e == source[channel]]
            parity = self.controller.bits[:, mine].sum(axis=1) % 2
            action[:, 9 + channel] = np.where(parity > 0, -0.5, 0.5)
        return action


__all__ = ["ENullDemonstrator"]
