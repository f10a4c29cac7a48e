"""A parameter set as a formation-mode controller: a line (or a free template) in the eavesdropper's frame.

The policy classes ``studies/template_search.py`` searches from the team reward alone, with no demonstrator
(the cross-entropy method over a few dozen numbers), as a memoryless controller a learner can imitate:

- ``constant``: one action for every slot, ``clip(theta)`` (K x 11 numbers; the fine channel zero);
- ``her_frame``: the swarm flies to an anchor (3 numbers, inside the area) and holds a template of K offsets
  (3K numbers, m) in the eavesdropper's frame: along the unit direction from the centre to her, across it
  horizontally, and the third axis, so the template turns with her; each UAV's phase at her (K numbers) and
  its weight (K numbers) are constants.  The action is the formation mode's encoding of that move
  (:func:`swarm_env.slot.formation_actions`), then the constant phases and weights;
- ``her_line``: ``her_frame`` with the template a line along the first axis (K - 1 numbers: the gaps between
  neighbours, each at least D_min + :data:`LINE_CLEARANCE_M`; UAV k at place k).

``shuttle`` adds a stride (3 numbers, m): the centre flies to whichever end of the track from the anchor to the
anchor plus the stride is farther from it.  Every formation is kept :data:`WALL_MARGIN_M` inside the area.

:class:`TemplateController` is the DAgger teacher ``teacher="template"`` (``TrainConfig.demonstrator``: ``theta``,
``policy``, ``shuttle``) and the demonstration source ``"template"``: a teacher found by search, not designed.
"""

from __future__ import annotations

import numpy as np

from swarm_env import physics
from swarm_env.config import SwarmConfig
from swarm_env.controllers.demonstrator import ObservedDemonstrator, positions_from_state
from swarm_env.slot import formation_actions, limit_speed

#: The policy classes, by name (the module docstring describes each).
POLICIES = ("constant", "her_frame", "her_line")
#: m: the template's offsets are ``TEMPLATE_SCALE_M * theta`` (its sampling std of 1 spans a few metres).
TEMPLATE_SCALE_M = 3.0
#: m kept from the area's faces by every formation.
WALL_MARGIN_M = 0.25
#: m beyond D_min: the least gap between neighbours of the ``her_line`` template.
LINE_CLEARANCE_M = 0.1
#: m: the shuttle's stride is ``STRIDE_SCALE_M * theta`` (one slot at the least-power speed is 10.1 m).
STRIDE_SCALE_M = 10.0


def parameter_count(policy: str, k: int, shuttle: bool = False) -> int:
    """How many numbers a parameter set of ``policy`` has at K = ``k`` UAVs (``shuttle``: 3 more, the stride)."""
    if policy == "constant":
        return 11 * k
    template = 3 * k if policy == "her_frame" else k - 1
    return 3 + template + 2 * k + (3 if shuttle else 0)


def template_actions(
    policy: str, theta: np.ndarray, positions: np.ndarray, eves: np.ndarray, cfg: SwarmConfig, shuttle: bool = False
) -> np.ndarray:
    """``(B, K, 11)`` formation-mode actions of parameter sets ``theta (B, P)`` for swarms ``positions (B, K, 3)`` m
    and the eavesdroppers where they are seen, ``eves (B, 3)`` m."""
    b, k = positions.shape[:2]
    if policy not in POLICIES:
        raise ValueError(f"template_actions: unknown policy {policy!r}; valid: {', '.join(POLICIES)}")
    if policy == "constant":
        a = np.clip(theta.reshape(b, k, 11), -1.0, 1.0).copy()
        a[..., 6:9] = 0.0
        return a
    low, high = (np.asarray(x, dtype=np.float64) for x in cfg.uav_bounds)
    anchor = low + 0.5 * (np.tanh(theta[:, :3]) + 1.0) * (high - low)
    if policy == "her_frame":
        n = 3 * k
        template = TEMPLATE_SCALE_M * theta[:, 3 : 3 + n].reshape(b, k, 3)
    else:  # her_line: UAV k at place k of a line along the first axis, every gap at least D_min + LINE_CLEARANCE_M
        n = k - 1
        gaps = cfg.min_separation + LINE_CLEARANCE_M + TEMPLATE_SCALE_M * np.logaddexp(0.0, theta[:, 3 : 3 + n])
        along = np.concatenate([np.zeros((b, 1)), np.cumsum(gaps, axis=-1)], axis=-1)
        template = np.stack([along, np.zeros_like(along), np.zeros_like(along)], axis=-1)
    phases = np.tanh(theta[:, 3 + n : 3 + n + k])
    weights = 0.5 * (np.tanh(theta[:, 3 + n + k : 3 + n + 2 * k]) + 1.0)
    centre = positions.mean(axis=1)
    along = physics.unit_vector(eves - centre)
    across = np.cross(np.array([0.0, 0.0, 1.0]), along)
    across /= np.maximum(np.linalg.norm(across, axis=-1, keepdims=True), 1e-9)
    third = np.cross(along, across)
    frame = np.stack([along, across, third], axis=-2)  # (B, 3, 3): rows are the frame's axes
    offsets = np.einsum("bki,bid->bkd", template, frame)
    offsets -= offsets.mean(axis=1, keepdims=True)
    if shuttle:  # fly to the end of the track farther from the centre
        far = anchor + STRIDE_SCALE_M * theta[:, 3 + n + 2 * k : 6 + n + 2 * k]
        nearer = np.linalg.norm(centre - anchor, axis=-1) < np.linalg.norm(centre - far, axis=-1)
        anchor = np.where(nearer[:, None], far, anchor)
    new_centre = limit_speed(centre[:, None, :], anchor[:, None, :], cfg)[:, 0]
    targets = new_centre[:, None, :] + offsets
    # back inside as a whole, WALL_MARGIN_M from the faces (an edge never bends it; the phase snap's move of under
    # a turn never takes a UAV out)
    inner_low, inner_high = low + WALL_MARGIN_M, high - WALL_MARGIN_M
    targets += np.maximum(inner_low - targets.min(axis=1, keepdims=True), 0.0) + np.minimum(
        inner_high - targets.max(axis=1, keepdims=True), 0.0
    )
    targets = limit_speed(positions, np.clip(targets, low, high), cfg)
    a = formation_actions(positions, targets, weights, eves, cfg)
    a[..., 9] = phases
    return np.clip(a, -1.0, 1.0)


class TemplateController(ObservedDemonstrator):
    """A parameter set ``theta`` of the class ``policy`` (:data:`POLICIES`) as a memoryless controller
    ``act(positions (K, 3) m, eve_position (3,) m) -> (K, 11)`` formation-mode action; one eavesdropper."""

    def __init__(
        self, cfg: SwarmConfig, theta: list[float] | np.ndarray, policy: str = "her_line", shuttle: bool = False
    ) -> None:
        if policy not in POLICIES:
            raise ValueError(f"TemplateController: unknown policy {policy!r}; valid: {', '.join(POLICIES)}")
        if cfg.num_eavesdroppers != 1:
            raise ValueError(
                f"TemplateController points at one eavesdropper, got num_eavesdroppers={cfg.num_eavesdroppers}"
            )
        if shuttle and policy == "constant":
            raise ValueError("TemplateController: shuttle needs a her-frame policy (her_frame or her_line)")
        theta = np.asarray(theta, dtype=np.float64)
        size = parameter_count(policy, cfg.num_uavs, shuttle)
        if theta.shape != (size,) or not np.all(np.isfinite(theta)):
            raise ValueError(
                f"TemplateController: theta must be {size} finite numbers for policy={policy!r} at K = "
                f"{cfg.num_uavs}{' with a shuttle' if shuttle else ''}, got shape {theta.shape}"
            )
        self.cfg, self.theta, self.policy, self.shuttle = cfg, theta, policy, bool(shuttle)

    def reset(self, seed: int | None = None) -> None:
        """Nothing to forget (memoryless); kept for the controllers' common interface."""

    def act(self, positions: np.ndarray, eve_position: np.ndarray) -> np.ndarray:
        pos = np.asarray(positions, dtype=np.float64)[None]
        eve = np.asarray(eve_position, dtype=np.float64).reshape(1, 3)
        return template_actions(self.policy, self.theta[None], pos, eve, self.cfg, self.shuttle)[0].astype(np.float32)

    def act_on_states(self, states: np.ndarray) -> np.ndarray:
        """``(N, 11K)``: the action for each flat state ``(N, S)`` (:meth:`SwarmSimulator.states`), in one batch."""
        positions, eves = positions_from_state(states, self.cfg)
        thetas = np.broadcast_to(self.theta, (len(positions), self.theta.size))
        a = template_actions(self.policy, thetas, positions, eves, self.cfg, self.shuttle)
        return a.reshape(len(positions), -1).astype(np.float32)


__all__ = [
    "LINE_CLEARANCE_M",
    "POLICIES",
    "STRIDE_SCALE_M",
    "TEMPLATE_SCALE_M",
    "TemplateController",
    "WALL_MARGIN_M",
    "parameter_count",
    "template_actions",
]
