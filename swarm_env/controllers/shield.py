"""A collision shield: a safety layer between any policy and the swarm, for the line's forming.

A clone of the end-fire demonstrator collides while its line forms, not once it stands (issue 28): the formation
mode's coarse offset channel spans the area (40 m per unit), and in the few, diverse states of a swarm flying in
from a random start the clone's offsets are metres off (the K = 16 recipe's clone, ``studies/forming.py
--offset-errors``: median 1.13 m in the first slot, 0.03 m once the line stands), so neighbours meet.

The shield predicts the slot's move with the env's own pure function (:func:`swarm_env.slot.slot_move`, the
one :func:`swarm_env.slot.slot_outcome` moves with).  With ``rule='push'`` (default) a UAV whose move would end within ``D_min +
clearance`` of another is pushed straight away from it to that distance, then kept inside the area and the speed
bounds (:func:`push_apart`); what conflict is left, and every conflict with ``rule='hold'``, holds
(:func:`hold_conflicts`: of a pair the later UAV in agent order holds, the earlier flies on).  The moves are then
re-expressed as the same mode's action (:func:`swarm_env.slot.move_actions`, the exact inverse).  A slot without
conflict passes unchanged.

It reads the UAV positions and the eavesdropper from what the policy sees (the flat state: the first entries of
every observation of the flat env and ``MultiAgentObs.state``), never the env.  It is central: it needs the whole
joint action.  The collisions it cannot prevent are those already there (two UAVs closer than ``D_min`` at the
start of the slot, which both hold).
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from swarm_env import physics
from swarm_env.config import SwarmConfig
from swarm_env.controllers.demonstrator import positions_from_state
from swarm_env.slot import limit_speed, move_actions, phase_reference, slot_move

MODES = ("formation", "velocity")
#: What the shield does to a UAV in conflict: 'push' it out to the separation (then hold what is left), or 'hold'.
RULES = ("push", "hold")
#: Rounds of pushing again what the factored formation mode's product projection brought back into conflict.
FACTORED_ROUNDS = 4


def hold_conflicts(old: np.ndarray, new: np.ndarray, separation: float) -> tuple[np.ndarray, np.ndarray]:
    """``(positions (K, 3) m, held (K,) bool)``: ``new (K, 3)`` m with every UAV that would end within
    ``separation`` m of another put back at ``old (K, 3)`` m: of a conflicting pair that both move the later in
    agent order holds, a mover in conflict with a holder holds, until no moving UAV is in conflict (at most K
    rounds)."""
    new = np.array(new, dtype=np.float64)
    old = np.asarray(old, dtype=np.float64)
    k = len(new)
    held = np.zeros(k, dtype=bool)
    for _ in range(k):
        close = physics.pairwise_distances(new) < separation
        np.fill_diagonal(close, False)
        moving = ~held
        # pair (i, j), i < j, both moving: j holds; a mover next to a holder holds
        later = np.triu(close & moving[:, None] & moving[None, :], 1).any(axis=0)
        beside_holder = (close & held[None, :]).any(axis=1) & moving
        hold = later | beside_holder
        if not hold.any():
            break
        new[hold] = old[hold]
        held |= hold
    return new, held


def push_apart(
    old: np.ndarray, new: np.ndarray, separation: float, config: SwarmConfig
) -> tuple[np.ndarray, np.ndarray]:
    """``(positions (K, 3) m, moved (K,) bool)``: ``new (K, 3)`` m with each UAV that would end within
    ``separation`` m of another pushed straight away from it to ``separation`` m (+1 mm), the later of a pair
    that both move (a mover beside a UAV that stays put), then kept inside the area and the speed bounds from
    ``old (K, 3)`` m; up to K rounds, as a push can make a new conflict.  Conflicts it leaves are
    :func:`hold_conflicts`' to settle.  Why not hold at once: a policy shown the same state again acts the same,
    so a UAV held where its policy's aim conflicts stays held (measured: a clone's UAV held for 60-70 of 100
    slots in 2 of 10 episodes at K = 16); pushed, it arrives beside the other and its policy sees a new state."""
    new = np.array(new, dtype=np.float64)
    old = np.asarray(old, dtype=np.float64)
    low, high = (np.asarray(b, dtype=np.float64) for b in config.uav_bounds)
    still = np.all(np.abs(new - old) < 1e-9, axis=-1)
    moved = np.zeros(len(new), dtype=bool)
    for _ in range(len(new)):
        d = physics.pairwise_distances(new)
        np.fill_diagonal(d, np.inf)
        pairs = np.argwhere(np.triu(d < separation, 1))
        if not len(pairs):
            break
        for i, j in pairs:
            mover, other = (i, j) if still[j] and not still[i] else (j, i)
            if still[mover]:
                continue  # both stay put: nothing to push
            away = new[mover] - new[other]
            norm = float(np.linalg.norm(away))
            if norm < 1e-9:  # on top of each other: sideways, horizontally
                away, norm = np.array([1.0, 0.0, 0.0]), 1.0
            new[mover] = new[other] + away * ((separation + 1e-3) / norm)
            moved[mover] = True
        new = limit_speed(old, np.clip(new, low, high), config)
    return new, moved


class CollisionShield:
    """``filter(positions (K, 3) m, actions (K, A), observed_eve (3,) m) -> (K, A)`` float32: the actions with the
    UAVs that would end a slot within ``D_min + clearance`` m of another pushed out to that distance
    (``rule='push'``, then held where a conflict is left) or held where they are (``rule='hold'``).

    config: the scenario (``action_mode`` 'formation' or 'velocity').  clearance: m kept beyond ``D_min``
    (finite, >= 0), covering the positions' float32 rounding in the observation (about 1e-6 of the area's span)."""

    def __init__(self, config: SwarmConfig, clearance: float = 0.05, rule: str = "push") -> None:
        if not isinstance(config, SwarmConfig):
            raise ValueError(f"config must be a SwarmConfig, got {type(config).__name__}")
        if config.action_mode not in MODES:
            raise ValueError(f"CollisionShield: action_mode must be one of {MODES}, got {config.action_mode!r}")
        if not isinstance(clearance, (int, float)) or not math.isfinite(clearance) or clearance < 0:
            raise ValueError(f"CollisionShield.clearance must be a finite number >= 0, got {clearance!r}")
        if rule not in RULES:
            raise ValueError(f"CollisionShield.rule must be one of {RULES}, got {rule!r}")
        self.cfg, self.separation, self.rule = config, config.min_separation + float(clearance), rule
        self.last_held = np.zeros(config.num_uavs, dtype=bool)
        self.last_pushed = np.zeros(config.num_uavs, dtype=bool)

    def filter(self, positions: np.ndarray, actions: np.ndarray, observed_eve: np.ndarray) -> np.ndarray:
        cfg = self.cfg
        a = np.asarray(actions, dtype=np.float64).reshape(cfg.num_uavs, -1)
        old = np.asarray(positions, dtype=np.float64)
        new, _, _ = slot_move(old, a, observed_eve, cfg)
        if self.rule == "push":
            new, self.last_pushed = push_apart(old, new, self.separation, cfg)
        safe, self.last_held = hold_conflicts(old, new, self.separation)
        if not (self.last_held.any() or self.last_pushed.any()):
            return np.asarray(actions, dtype=np.float32).reshape(a.shape)
        weights = (a[:, -1] + 1.0) * 0.5
        seen = phase_reference(observed_eve, cfg)
        shielded = move_actions(old, safe, weights, seen, cfg)
        # The factored mode flies the nearest product array of what it is told, so the inverse is exact only for
        # product arrays: fly the shielded action in the model and push again what still conflicts.
        for _ in range(FACTORED_ROUNDS if cfg.formation_phases == "factored" else 0):
            flown, _, _ = slot_move(old, shielded, observed_eve, cfg)
            d = physics.pairwise_distances(flown)
            np.fill_diagonal(d, np.inf)
            if d.min() >= cfg.min_separation:
                break
            pushed, _ = push_apart(old, flown, self.separation, cfg)
            safe, held = hold_conflicts(old, pushed, self.separation)
            self.last_held |= held
            shielded = move_actions(old, safe, weights, seen, cfg)
        return shielded.astype(np.float32)

    def filter_state(self, state: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """:meth:`filter` with the positions and the eavesdropper decoded from the flat ``state`` (its first
        ``3K + 2E`` entries, :func:`swarm_env.controllers.demonstrator.positions_from_state`)."""
        positions, eve = positions_from_state(np.asarray(state)[None, ...], self.cfg)
        return self.filter(positions[0], actions, eve[0])

    def filter_observation(self, observation: Any, action: np.ndarray) -> np.ndarray:
        """The joint ``action`` a policy chose on ``observation``, shielded: for the flat env (the observation is
        the state) and the multi-agent array env (``MultiAgentObs``, its ``state``), one swarm or a batch of them
        (their vector envs: a leading batch axis on the state and the action); the action keeps its shape and
        dtype."""
        action = np.asarray(action)
        state = np.asarray(getattr(observation, "state", observation))
        if state.ndim == 1:
            return self.filter_state(state, action).reshape(action.shape).astype(action.dtype)
        rows = action.reshape(len(state), -1)
        safe = [self.filter_state(s, a).reshape(-1) for s, a in zip(state, rows)]
        return np.stack(safe).reshape(action.shape).astype(action.dtype)

    def wrap(self, policy: Callable[[Any], np.ndarray]) -> Callable[[Any], np.ndarray]:
        """``policy`` (observation -> joint action) with the shield after it (:meth:`filter_observation`)."""
        return lambda observation: self.filter_observation(observation, policy(observation))


__all__ = ["CollisionShield", "MODES", "RULES", "hold_conflicts", "push_apart"]
