"""A demonstrator built to be learned: an end-fire line in the formation action mode.

:class:`EndfireDemonstrator` is the end-fire line of :class:`swarm_env.controllers.strong.StrongDeployment`
(``endfire_binomial``: K UAVs on a line pointed at the eavesdropper, binomial weights, a (K-1)-fold zero at
her) re-derived so that its action is a smooth function of what a policy observes, for imitation learners:

- two patterns along the line: binomial weights (neighbours pi apart, the (K-1)-fold zero of the strong
  deployment) or, for K a power of 2, the Thue-Morse pattern: equal weights and UAV k's phase
  ``pi popcount(k)``, so the array factor factorises as ``prod_i (1 - e^{j 2^i theta})`` (the pattern
  multiplication of log2(K) two-element arrays): a log2(K)-fold zero at her, with the full power and
  directivity the binomial weights give up (at K = 8 they radiate 3.7 of the 8 UAVs' power).  On 10
  validation episodes at K = 8 (seeds 2_500_000_000 + i): Thue-Morse 8.572 bps/Hz, binomial 6.484, LAA 2.631;
- no memory: the action depends only on the UAV positions and the eavesdropper's current position, both in
  the flat state and in every UAV's own observation (:func:`positions_from_state`,
  ``positions_from_observations``), so a label can be recomputed for any state a learner visits (DAgger);
- by default a fixed UAV-to-slot order (UAV k always takes place k of the line; ``order="projection"`` ranks the
  UAVs along the line instead) and a constant spacing
  (``spacing="constant"``): the line turns continuously with her direction.  The zero comes from the
  formation mode's phase channel, the same for every slot: neighbours ``pi`` apart at her observed
  position (:func:`swarm_env.slot.formation_targets` moves each UAV along ``u_E - u_B`` by under one turn).
  ``spacing="endfire"`` takes the strong deployment's odd multiple of ``pi / (c_p (1 - cos gamma))`` instead
  (the exact end-fire line: piecewise constant, it jumps where the multiple changes);
- the line hovers at the anchor nearest the corner ``(x_max, y_max)`` (the best BS channel) that keeps
  ``margin`` m from the area's faces, so a learner's centimetre of translation error never meets a wall; with
  ``altitude="hold"`` (default) at the swarm's current altitude (climbing costs ``W v_z``, 19.6 W per m/s:
  on 10 validation episodes at K = 8 holding gave 6.48 bps/Hz at 1330 J per slot, the ceiling
  ``altitude="ceiling"`` 6.58 at 1340 J against LAA's 1331 J).  ``altitude="level"`` keeps the line's centre at
  the swarm's mean altitude, so its UAVs below their places climb: 'hold' lowers the line whenever one is below,
  so a swarm started high descends while it forms and every drift down is kept, and a clone of it never sees a
  formed line high up (``studies/altitude.py``).
- ``gather=True``: the line is formed where every UAV reaches its place in one slot and then flown, formed, to
  its anchor, as the causal controller assembles.  By default each UAV flies straight to its place at the anchor,
  and the swarm spends the 2-3 slots that takes spread over the area.  Its null at her observed position is exact
  even then, once each UAV's phase lands where it flies, but she moves about 5 m in the slot, and the single zero of a
  40 m wide geometry does not hold her.  The formed line's multiple zero does (``studies/gathering.py``).
- ``transit="reachable"``: a UAV further from its place than a slot's flight is commanded to the point of its
  straight path it reaches, ``reach_margin`` m short of the speed bounds, so the formation mode's phase snap lands
  where it flies (by default the snap sets its phase at the place and the speed limit stops it short).  The flight
  is the same; the zero at her observed position is then exact in transit, and no use: she moves (above).
"""

from __future__ import annotations

import math

import numpy as np

from swarm_env import physics
from swarm_env.config import SwarmConfig
from swarm_env.controllers.flight import _minimax_centre, reachable_centre
from swarm_env.controllers.strong import binomial_weights, endfire_spacing
from swarm_env.controllers.targeting import planning_config, target_eavesdropper
from swarm_env.eavesdropper import eve_position_3d
from swarm_env.slot import commanded_velocity, limit_speed, offset_channels

SPACINGS = ("constant", "endfire")
ORDERS = ("index", "projection")
PATTERNS = ("binomial", "thue_morse")
ALTITUDES = ("hold", "ceiling", "level")
TRANSITS = ("direct", "reachable")
#: m: a UAV this close to its place on every axis closes onto it (``stagger``): inside the fine window
#: (:data:`swarm_env.slot.FINE_OFFSET_M`, 0.5 m) with room for a learner's arrival error.
ARRIVED_M = 0.45
#: m beyond D_min: the closest spacing a constant-spacing line shrinks to where it would not fit the area.
FIT_FLOOR_M = 0.05
#: m: the largest ``stagger``, so that a staggered place lies within :data:`ARRIVED_M` of its place.
MAX_STAGGER_M = 0.4


class ObservedDemonstrator:
    """A memoryless demonstrator's labels for the states a learner visits: its ``act(positions (K, 3) m,
    eve_positions (3,) | (E, 3) m) -> (K, A)`` applied to what the flat state or each UAV's own observation
    carries (:func:`positions_from_state`, :func:`positions_from_observation`).  ``cfg``: the scenario."""

    cfg: SwarmConfig

    def act(self, positions: np.ndarray, eve_position: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def act_on_states(self, states: np.ndarray) -> np.ndarray:
        """``(N, A K)``: the action for each flat state ``(N, S)`` (:meth:`SwarmSimulator.states`)."""
        positions, eves = positions_from_state(states, self.cfg)
        return np.stack([self.act(p, e).reshape(-1) for p, e in zip(positions, eves)])

    def act_on_observations(self, observations: np.ndarray) -> np.ndarray:
        """``(N, K, A)``: every UAV's action from the UAVs' own observations ``(N, K, obs_dim)``
        (UAV k's row decoded from its own observation alone)."""
        obs = np.asarray(observations)
        rows = []
        for n in range(obs.shape[0]):
            rows.append([self.act(*positions_from_observation(obs[n, k], k, self.cfg))[k] for k in range(obs.shape[1])])
        return np.asarray(rows, dtype=np.float32)


class EndfireDemonstrator(ObservedDemonstrator):
    """``act(positions (K, 3) m, eve_position (3,) m) -> (K, 11)`` formation-mode action, memoryless.

    config: the scenario (any action mode; the action is the formation mode's).  spacing: 'constant'
    (``D_min + spacing_margin`` between neighbours, closer where that line would not fit the area ``margin`` m inside
    its faces, down to ``D_min +`` :data:`FIT_FLOOR_M`: at K = 32 and 0.7 m a line pointed down at an eavesdropper
    below the swarm is 21.7 m tall in a 20 m high area, and clipped there its UAVs piled up, 25 and 69 collisions in
    2 of 10 evaluation episodes) or 'endfire' (module docstring).  margin: m kept from the
    area's faces.  altitude: 'hold' (the swarm's current altitude, lowered until no UAV climbs to its place), 'level' (the
    swarm's mean altitude, never lowered) or 'ceiling' (``z_max``).  pattern: the
    weights and phases along the line, 'binomial' (a (K-1)-fold zero) or 'thue_morse' (K a power of 2: equal
    weights, phases ``pi popcount(k)``, a log2(K)-fold zero); None: 'thue_morse' where K allows it.
    order: which UAV takes which place of the line: 'index' (UAV k place k) or 'projection' (the UAVs ranked by
    their offsets from the swarm's centre along the line's direction: the action is then permutation-equivariant,
    a function of the geometry and not of the agents' names; once the line stands the ranks are its places).  A
    policy blind to the ids could copy it in principle; measured, DAgger does not learn it: its labels jump where
    two ranks cross, and UAVs an early policy flies together cannot be told apart again (docs "performance").
    stagger: m, 0 (default) or up to :data:`MAX_STAGGER_M`: a UAV not yet within :data:`ARRIVED_M` (every axis) of
    its place flies to the place moved ``stagger`` m sideways, horizontally across the line, to alternate sides
    (place k to the side ``(-1)^k``); once there it is within the fine channel's window and closes onto the line
    in one fine move: neighbours arrive ``sqrt(s^2 + 4 stagger^2)`` apart instead of ``s``.  Measured
    (``studies/forming.py``, K = 16, 75 episodes): it does not keep a clone from colliding (1.20 collisions per
    episode against 1.40), whose first-slot offsets are a metre off; the collision shield does
    (:mod:`swarm_env.controllers.shield`).
    gather: True: where some UAV cannot reach its place at the anchor this slot, the line's centre is the one
    nearest the anchor from which every UAV reaches its place, ``reach_margin`` m inside the speed bounds (room
    for the phase snap and a learner's error), and where no centre is, the minimax centre of the UAVs' places
    (the swarm gathers there, and the next slot completes the line).  transit: 'direct' (default) or 'reachable'
    (module docstring).
    """

    def __init__(
        self,
        config: SwarmConfig,
        spacing: str = "constant",
        margin: float = 1.0,
        spacing_margin: float = 1.0,
        altitude: str = "hold",
        pattern: str | None = None,
        order: str = "index",
        stagger: float = 0.0,
        gather: bool = False,
        reach_margin: float = 0.5,
        transit: str = "direct",
    ) -> None:
        if not isinstance(config, SwarmConfig):
            raise ValueError(f"config must be a SwarmConfig, got {type(config).__name__}")
        if spacing not in SPACINGS:
            raise ValueError(f"EndfireDemonstrator.spacing must be one of {SPACINGS}, got {spacing!r}")
        if altitude not in ALTITUDES:
            raise ValueError(f"EndfireDemonstrator.altitude must be one of {ALTITUDES}, got {altitude!r}")
        if order not in ORDERS:
            raise ValueError(f"EndfireDemonstrator.order must be one of {ORDERS}, got {order!r}")
        if not isinstance(gather, bool):
            raise ValueError(f"EndfireDemonstrator.gather must be a bool, got {gather!r}")
        reach = min(config.max_speed_horizontal, config.max_speed_vertical) * config.slot_duration
        if not isinstance(reach_margin, (int, float)) or not 0.0 <= reach_margin < reach:
            raise ValueError(
                f"EndfireDemonstrator.reach_margin must be a number in [0, {reach}) m (a slot's vertical reach), "
                f"got {reach_margin!r}"
            )
        if transit not in TRANSITS:
            raise ValueError(f"EndfireDemonstrator.transit must be one of {TRANSITS}, got {transit!r}")
        self.gather, self.reach_margin, self.transit = gather, float(reach_margin), transit
        self.altitude, self.order = altitude, order
        if pattern is None:  # the stronger pattern where it exists
            pattern = "binomial" if config.num_uavs & (config.num_uavs - 1) else "thue_morse"
        if pattern not in PATTERNS:
            raise ValueError(f"EndfireDemonstrator.pattern must be one of {PATTERNS}, got {pattern!r}")
        if pattern == "thue_morse" and config.num_uavs & (config.num_uavs - 1):
            raise ValueError(f"EndfireDemonstrator: pattern='thue_morse' needs K a power of 2, got {config.num_uavs}")
        self.pattern = pattern
        for name, value in (("margin", margin), ("spacing_margin", spacing_margin)):
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ValueError(f"EndfireDemonstrator.{name} must be a finite number >= 0, got {value!r}")
        if not isinstance(stagger, (int, float)) or not 0.0 <= stagger <= MAX_STAGGER_M:
            raise ValueError(f"EndfireDemonstrator.stagger must be a number in [0, {MAX_STAGGER_M}] m, got {stagger!r}")
        self.stagger = float(stagger)
        self.cfg = planning_config(config)
        self.spacing_rule, self.margin = spacing, float(margin)
        self.spacing = config.min_separation + float(spacing_margin)
        low, high = config.uav_bounds
        self.low, self.high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
        self.bs = np.asarray(config.bs_position, dtype=np.float64)
        k = config.num_uavs
        self.slots = np.arange(k) - (k - 1) / 2.0
        if pattern == "binomial":
            self.weights = binomial_weights(k)
            # Neighbours pi apart, the pattern centred on the middle of the line (labels +-pi/2 for even K).
            self.phases = np.angle(np.exp(1j * np.pi * self.slots)) / np.pi
        else:
            # Equal weights, UAV k's phase pi * popcount(k): the array factor is prod_i (1 - e^{j 2^i theta}), a
            # log2(K)-fold zero with every UAV at full power (binomial weights radiate sum C(K-1, k) / max = 3.7
            # of 8 at K = 8, and a lower directivity).
            self.weights = np.ones(k)
            parity = np.array([bin(i).count("1") % 2 for i in range(k)], dtype=np.float64)
            self.phases = np.where(parity > 0, -0.5, 0.5)
        self.scale = np.array([config.max_speed_horizontal] * 2 + [config.max_speed_vertical])

    def reset(self, seed: int | None = None) -> None:
        """Nothing to forget (memoryless); kept for the controllers' common interface."""

    def formation(self, eve: np.ndarray, altitude: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(centre (3,) m, offsets (K, 3) m)``: the line for the eavesdropper at ``eve (3,)`` m, its centre at
        ``altitude`` m (None: as high as it fits), always ``margin`` m inside the area."""
        k = self.cfg.num_uavs
        anchor = self.high.copy() if altitude is None else np.array([self.high[0], self.high[1], altitude])
        centre = np.clip(anchor, self.low + self.margin, self.high - self.margin)
        offsets = np.zeros((k, 3))
        for _ in range(4):  # the direction depends on the centre, the centre on the line's extent
            e = physics.unit_vector(eve - centre)
            spacing = self.spacing
            if self.spacing_rule == "endfire":
                cos_gamma = float(np.dot(e, physics.unit_vector(self.bs - centre)))
                room = self._fitting_spacing(e)
                spacing, _ = endfire_spacing(self.cfg.phase_constant * (1.0 - cos_gamma), self.spacing, room)
            else:  # the line shrinks to fit the area: clipped at a face, its UAVs would pile up there
                spacing = min(spacing, max(self._fitting_spacing(e), self.cfg.min_separation + FIT_FLOOR_M))
            offsets = self.slots[:, None] * spacing * e[None, :]
            centre = np.clip(
                anchor, self.low + self.margin - offsets.min(axis=0), self.high - self.margin - offsets.max(axis=0)
            )
        return centre, offsets

    def _fitting_spacing(self, direction: np.ndarray) -> float:
        """m: the largest spacing at which the line along the unit ``direction (3,)`` fits the area ``margin`` m
        inside its faces on every axis (inf for a single UAV)."""
        extent = np.abs(direction) * (self.cfg.num_uavs - 1)
        room = self.high - self.low - 2 * self.margin
        return float(np.min(np.where(extent > 1e-12, room / np.maximum(extent, 1e-12), np.inf)))

    def act(self, positions: np.ndarray, eve_position: np.ndarray) -> np.ndarray:
        """The slot's formation-mode action ``(K, 11)`` float32 from the UAV positions ``(K, 3)`` m and the
        eavesdropper's current position ``(3,)`` m (``(E, 3)``: the strongest one)."""
        k = self.cfg.num_uavs
        positions = np.asarray(positions, dtype=np.float64)
        if positions.shape != (k, 3) or not np.all(np.isfinite(positions)):
            raise ValueError(
                f"EndfireDemonstrator.act: positions must be finite with shape ({k}, 3), got {positions!r}"
            )
        eve = target_eavesdropper(positions, np.asarray(eve_position, dtype=np.float64), self.cfg)
        if eve.shape != (3,) or not np.all(np.isfinite(eve)):
            raise ValueError(f"EndfireDemonstrator.act: eve_position must be finite with shape (3,), got {eve!r}")
        now = positions.mean(axis=0)
        centre, offsets = self.formation(eve, None if self.altitude == "ceiling" else float(now[2]))
        place = np.arange(k)
        if self.order == "projection" and k > 1:
            # the places are in line order along offsets[-1] - offsets[0]: the UAV ranked r takes place r
            place[np.argsort((positions - now) @ (offsets[-1] - offsets[0]), kind="stable")] = np.arange(k)
        direction = offsets[-1] - offsets[0]  # along the line, before the places are dealt
        offsets = offsets[place]
        if self.altitude == "hold":  # lower the line until no UAV climbs to its place (descending is free)
            floor = self.low[2] + self.margin - offsets[:, 2].min()
            centre[2] = max(min(centre[2], float(np.min(positions[:, 2] - offsets[:, 2]))), floor)
        if self.gather:
            centre, offsets = self._gathered(positions, eve, centre, offsets)
        translation = np.clip((centre - now) / self.cfg.slot_duration / self.scale, -1.0, 1.0)
        if self.stagger > 0.0:
            offsets = self._staggered(offsets, positions - now, place, direction)
        if self.transit == "reachable":
            translation, offsets = self._reached(positions, translation, offsets)
        coarse, fine = offset_channels(offsets, positions - now, self.cfg)
        action = np.concatenate(
            [
                np.broadcast_to(translation, (k, 3)),
                coarse,
                fine,
                self.phases[place, None],
                2.0 * self.weights[place, None] - 1.0,
            ],
            axis=-1,
        )
        return action.astype(np.float32)

    def _gathered(
        self, positions: np.ndarray, eve: np.ndarray, centre: np.ndarray, offsets: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(centre (3,) m, offsets (K, 3) m)``: the line ``centre + offsets`` where every UAV of ``positions
        (K, 3)`` m reaches its place this slot, else the line round :meth:`_reachable_centre`, pointed from there at
        ``eve (3,)`` m (end-fire: her step within the slot moves her along its multiple zero)."""
        along = offsets @ physics.unit_vector(offsets[-1] - offsets[0]) if len(offsets) > 1 else np.zeros(1)
        for _ in range(3):  # the line's direction depends on its centre, the centre on the line
            reached = self._reachable_centre(positions, centre, offsets)
            if np.array_equal(reached, centre):
                break
            centre = reached
            offsets = along[:, None] * physics.unit_vector(eve - centre)[None, :]
        return centre, offsets

    def _reachable_centre(self, positions: np.ndarray, centre: np.ndarray, offsets: np.ndarray) -> np.ndarray:
        """``(3,)`` m: ``centre`` where every UAV of ``positions (K, 3)`` m reaches its place ``centre + offsets``
        this slot; else the centre nearest it from which every one does
        (:func:`swarm_env.controllers.flight.reachable_centre`); else the minimax centre of ``positions - offsets``."""
        cfg = self.cfg
        reach_h = cfg.max_speed_horizontal * cfg.slot_duration - self.reach_margin
        reach_v = cfg.max_speed_vertical * cfg.slot_duration - self.reach_margin
        q = positions - offsets  # the centres from which each UAV's place is where it stands
        move = centre - q
        if np.all(np.hypot(move[:, 0], move[:, 1]) <= reach_h) and np.all(np.abs(move[:, 2]) <= reach_v):
            return centre
        lo = self.low + self.margin - offsets.min(axis=0)
        hi = self.high - self.margin - offsets.max(axis=0)
        reached = reachable_centre(centre, q, reach_h, reach_v, lo, hi)
        if reached is not None:
            return reached
        gathering = np.append(_minimax_centre(q[:, :2]), 0.5 * (q[:, 2].min() + q[:, 2].max()))
        return np.clip(gathering, lo, hi)

    def _reached(
        self, positions: np.ndarray, translation: np.ndarray, offsets: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(translation (3,), offsets (K, 3) m)``: where some UAV's place (the env's centre after ``translation``
        plus its offset) lies beyond a slot's flight from ``positions (K, 3)`` m, the formation of the points each
        UAV reaches along its straight path, ``reach_margin`` m short of the speed bounds; else unchanged."""
        cfg, now = self.cfg, positions.mean(axis=0)
        places = now + commanded_velocity(translation, cfg) * cfg.slot_duration + offsets
        slow = cfg.replace(
            max_speed_horizontal=cfg.max_speed_horizontal - self.reach_margin / cfg.slot_duration,
            max_speed_vertical=cfg.max_speed_vertical - self.reach_margin / cfg.slot_duration,
        )
        reached = limit_speed(positions, places, slow)
        if np.allclose(reached, places, rtol=0.0, atol=1e-9):
            return translation, offsets
        centre = reached.mean(axis=0)
        return (centre - now) / cfg.slot_duration / self.scale, reached - centre

    def _staggered(
        self, offsets: np.ndarray, current: np.ndarray, place: np.ndarray, direction: np.ndarray
    ) -> np.ndarray:
        """``offsets (K, 3)`` m with those of the UAVs not yet within :data:`ARRIVED_M` of them (``current (K, 3)``
        m from the centre) moved ``stagger`` m sideways (horizontal, across ``direction (3,)``, the line's), to
        the side of their place's parity."""
        side = np.array([-direction[1], direction[0], 0.0])
        norm = float(np.linalg.norm(side))
        side = side / norm if norm > 1e-12 else np.array([0.0, 1.0, 0.0])  # a vertical line: any horizontal side
        arriving = np.any(np.abs(offsets - current) >= ARRIVED_M, axis=-1)
        sign = np.where(place % 2 == 0, 1.0, -1.0)
        return offsets + (arriving * sign * self.stagger)[:, None] * side[None, :]


def positions_from_state(states: np.ndarray, config: SwarmConfig) -> tuple[np.ndarray, np.ndarray]:
    """``(positions (N, K, 3) m, eavesdroppers (N, 3) m)`` from flat states ``(N, S)`` (their first ``3K + 2E``
    entries: the paper's state, scaled to [-1, 1]); with ``config.num_eavesdroppers = E > 1`` the
    eavesdroppers are ``(N, E, 3)``, in the env's order."""
    s = np.atleast_2d(np.asarray(states, dtype=np.float64))
    k = config.num_uavs
    low, high = (np.asarray(b, dtype=np.float64) for b in config.uav_bounds)
    positions = low + (s[:, : 3 * k].reshape(-1, k, 3) + 1.0) * 0.5 * (high - low)
    eve_low = np.array([config.eve_area_x[0], config.eve_area_y[0]])
    eve_high = np.array([config.eve_area_x[1], config.eve_area_y[1]])
    e = config.num_eavesdroppers
    eve_xy = eve_low + (s[:, 3 * k : 3 * k + 2 * e].reshape(-1, e, 2) + 1.0) * 0.5 * (eve_high - eve_low)
    eves = eve_position_3d(eve_xy)
    return positions, eves[:, 0] if e == 1 else eves


def positions_from_observation(
    observation: np.ndarray, agent: int, config: SwarmConfig
) -> tuple[np.ndarray, np.ndarray]:
    """``(positions (K, 3) m, eavesdropper (3,) m)`` from UAV ``agent``'s own observation (its position, the
    others' offsets, the eavesdroppers' x-y offsets: :meth:`SwarmSimulator.observations`); with
    ``config.num_eavesdroppers = E > 1`` the eavesdroppers are ``(E, 3)``, in the env's order."""
    o = np.asarray(observation, dtype=np.float64)
    k = config.num_uavs
    low, high = (np.asarray(b, dtype=np.float64) for b in config.uav_bounds)
    span = high - low
    own = low + (o[:3] + 1.0) * 0.5 * span
    others = own + o[4 : 4 + 3 * (k - 1)].reshape(k - 1, 3) * span
    positions = np.insert(others, agent, own, axis=0)
    eve_low = np.array([config.eve_area_x[0], config.eve_area_y[0]])
    eve_high = np.array([config.eve_area_x[1], config.eve_area_y[1]])
    rel_scale = np.maximum(eve_high - low[:2], high[:2] - eve_low)
    start = 4 + 3 * (k - 1) + (k - 1)
    e = config.num_eavesdroppers
    eves = eve_position_3d(own[:2] + o[start : start + 2 * e].reshape(e, 2) * rel_scale)
    return positions, eves[0] if e == 1 else eves


__all__ = [
    "ALTITUDES",
    "EndfireDemonstrator",
    "ORDERS",
    "TRANSITS",
    "ObservedDemonstrator",
    "PATTERNS",
    "SPACINGS",
    "positions_from_observation",
    "positions_from_state",
]
