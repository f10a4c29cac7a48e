"""Batch-first simulator of B independent swarm episodes.

It owns the state (UAV positions and excitation weights, the eavesdropper's
Gauss-Markov state, the slot counter) and the per-env random generators; the
figures of each slot come from :func:`swarm_env.slot.slot_outcome` (pure: :mod:`swarm_env.physics`).  The PettingZoo env
is a thin layer over one of these with ``B = 1``.

Shapes: ``B`` envs, ``K`` UAVs.  Positions ``(B, K, 3)`` m, weights ``(B, K)``,
actions ``(B, K, A)`` in [-1, 1], ``A = action_dim(config)``.
"""

from __future__ import annotations

import numpy as np

from swarm_env import fused_slot, physics
from swarm_env.config import SwarmConfig
from swarm_env.counter_rng import counter_normal, episode_key, next_key
from swarm_env.eavesdropper import EveState, eve_position_3d, gauss_markov_step
from swarm_env.phase_snap import relative_phases
from swarm_env.slot import StepOutcome, action_dim, slot_metrics, slot_outcome, sum_over_uavs

ACTION_DIM = 4  # the paper's modes: (v_x or x, v_y or y, v_z or z, weight); the formation mode: action_dim(config)

#: Keys of ``infos[agent]``, fixed and in this order; every value a numpy float64 scalar (a float subclass:
#: JSON and plain arithmetic take it, and readers that ask for ``.dtype``, such as TorchRL's, find one).
SWARM_INFO_KEYS = (
    "secrecy_rate",
    "rate_bs",
    "rate_eve",
    "gain_bs",
    "gain_eve",
    "energy_j",
    "collisions",
    "out_of_area",
)
UAV_INFO_KEYS = ("uav_energy_j", "uav_collisions", "uav_out_of_area", "uav_speed_excess", "uav_penalty")
INFO_KEYS = SWARM_INFO_KEYS + UAV_INFO_KEYS


def _sizes(config: SwarmConfig | int, observation: str, num_eavesdroppers: int) -> tuple[int, str, int]:
    if isinstance(config, SwarmConfig):
        return config.num_uavs, config.observation, config.num_eavesdroppers
    return config, observation, num_eavesdroppers


def obs_dim(config: SwarmConfig | int, observation: str = "paper", num_eavesdroppers: int = 1) -> int:
    """Length of one UAV's observation of ``config`` (:meth:`SwarmSimulator.observations`); the older form
    ``obs_dim(num_uavs, observation, num_eavesdroppers)`` gives the same."""
    num_uavs, observation, e = _sizes(config, observation, num_eavesdroppers)
    return 4 * num_uavs + 4 + 2 * e + (6 * e if observation == "phase" else 0) + _mask_dim(config)


def _mask_dim(config: SwarmConfig | int) -> int:
    """The present-eavesdropper mask's length at the end of each observation and state: E with
    ``eavesdropper_counts``, else 0."""
    return config.num_eavesdroppers if isinstance(config, SwarmConfig) and config.eavesdropper_counts else 0


def swarm_info_keys(config: SwarmConfig) -> tuple[str, ...]:
    """The swarm-level info keys of ``config``: :data:`SWARM_INFO_KEYS`, then with E > 1 eavesdroppers
    ``rate_eve_0 .. rate_eve_{E-1}`` and ``gain_eve_0 ..`` (each one's own figures; ``rate_eve`` and
    ``gain_eve`` are then the combined leak and the loudest eavesdropper's gain)."""
    e = config.num_eavesdroppers
    if e == 1:
        return SWARM_INFO_KEYS
    return SWARM_INFO_KEYS + tuple(f"rate_eve_{i}" for i in range(e)) + tuple(f"gain_eve_{i}" for i in range(e))


def info_keys(config: SwarmConfig) -> tuple[str, ...]:
    """Keys of every ``infos[agent]`` of ``config``, in order (:data:`INFO_KEYS` for one eavesdropper)."""
    return swarm_info_keys(config) + UAV_INFO_KEYS


def state_dim(config: SwarmConfig | int, observation: str = "paper", num_eavesdroppers: int = 1) -> int:
    """Length of the global state s = (q, q_E^xy) of ``config`` (``observation='phase'``: plus 2K + 4 phase
    features), the eavesdropper's part once per eavesdropper; ``state_dim(num_uavs, observation, E)`` too."""
    num_uavs, observation, e = _sizes(config, observation, num_eavesdroppers)
    return 3 * num_uavs + 2 * e + ((2 * num_uavs + 4) * e if observation == "phase" else 0) + _mask_dim(config)


def state_layout(config: SwarmConfig) -> tuple[np.ndarray, np.ndarray]:
    """Where each UAV's features lie in the global state :meth:`SwarmSimulator.states` lays out:
    ``(uav_index (K, 3 + 2E) int, global_index (G,) int)``, ``state[..., uav_index]`` being ``(..., K, 3 + 2E)``
    (UAV k's scaled position, then with ``observation='phase'`` its ``cos psi_k, sin psi_k`` at each eavesdropper)
    and ``state[..., global_index]`` the rest (each eavesdropper's x-y, then its array factor and last step), so a
    network that pools over the UAVs reads the same flat state.  ``G + K (3 + 2E) = state_dim(config)``."""
    k, e = config.num_uavs, config.num_eavesdroppers
    uav = [list(range(3 * i, 3 * i + 3)) for i in range(k)]
    glob = list(range(3 * k, 3 * k + 2 * e))
    if config.observation == "phase":
        for j in range(e):
            block = 3 * k + 2 * e + j * (2 * k + 4)  # cos psi (K), sin psi (K), AF_E (2), her last step (2)
            for i in range(k):
                uav[i] += [block + i, block + k + i]
            glob += list(range(block + 2 * k, block + 2 * k + 4))
    end = 3 * k + 2 * e + ((2 * k + 4) * e if config.observation == "phase" else 0)
    glob += list(range(end, end + _mask_dim(config)))  # the present-eavesdropper mask
    return np.array(uav, dtype=np.int64), np.array(glob, dtype=np.int64)


class SwarmSimulator:
    """State and transition of ``num_envs`` swarm episodes."""

    def __init__(self, config: SwarmConfig, num_envs: int = 1, difference_rewards: bool = False) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        num_envs = int(num_envs)
        self.config = config
        # Whether step() also computes the counterfactual difference rewards (K extra physics rows).
        self.difference_rewards = bool(difference_rewards)
        self.num_envs = num_envs
        k = config.num_uavs
        low, high = (np.asarray(b, dtype=np.float64) for b in config.uav_bounds)
        self.low, self.high = low, high
        self.span = high - low
        self.eve_low = np.array([config.eve_area_x[0], config.eve_area_y[0]])
        self.eve_high = np.array([config.eve_area_x[1], config.eve_area_y[1]])
        # Largest |eve - uav| per axis, so the relative eavesdropper feature is in [-1, 1].
        self.eve_rel_scale = np.maximum(self.eve_high - low[:2], high[:2] - self.eve_low)
        self.bs = np.asarray(config.bs_position, dtype=np.float64)
        self._others = np.array([[j for j in range(k) if j != i] for i in range(k)], dtype=np.intp).reshape(k, k - 1)
        self.positions = np.zeros((num_envs, k, 3))
        self.weights = np.zeros((num_envs, k))
        e = config.num_eavesdroppers
        zeros = np.zeros((num_envs, e))
        # Every eavesdropper figure carries an axis E (1 for the paper's single eavesdropper).
        self.eve = EveState(np.zeros((num_envs, e, 2)), zeros.copy(), zeros.copy(), zeros.copy())
        self.prev_eve_xy = np.zeros((num_envs, e, 2))  # a slot ago (her last displacement is observable)
        # How many eavesdroppers each episode has (SwarmConfig.eavesdropper_counts); slot j >= present[b] is a copy.
        self.present = np.full(num_envs, e, dtype=np.int64)
        self.slot = np.zeros(num_envs, dtype=np.int64)
        # Episode keys of the counter-based noise (see swarm_env.counter_rng); unseeded envs draw
        # fresh entropy at their first reset.
        self.keys = np.zeros(num_envs, dtype=np.uint64)
        self._seeded = np.zeros(num_envs, dtype=bool)

    # ------------------------------------------------------------------ reset
    def reset(self, env_index: int, seed: int | None) -> None:
        """Start a new episode in env ``env_index``; ``seed`` fixes the whole episode."""
        if seed is not None:
            self.keys[env_index] = episode_key(seed)
        elif not self._seeded[env_index]:
            self.keys[env_index] = episode_key(int(np.random.SeedSequence().entropy % 2**63))
        else:
            self.keys[env_index] = next_key(self.keys[env_index])
        self._seeded[env_index] = True
        # The episode's initial state from its key; the per-slot noise is counter_normal(key, slot).
        rng = np.random.default_rng(int(self.keys[env_index]))
        cfg = self.config
        self.positions[env_index] = self._sample_positions(rng)
        self.weights[env_index] = rng.uniform(0.0, 1.0, cfg.num_uavs)
        # The first eavesdropper's draws come first, so E = 1 is the paper's episode draw for draw.
        xy, heading = [rng.uniform(self.eve_low, self.eve_high)], [rng.uniform(-np.pi, np.pi)]
        for _ in range(1, cfg.num_eavesdroppers):
            xy.append(rng.uniform(self.eve_low, self.eve_high))
            heading.append(rng.uniform(-np.pi, np.pi))
        eve = self.eve
        eve.position_xy[env_index] = xy
        eve.speed[env_index] = cfg.eve_mean_speed
        eve.heading[env_index] = heading
        eve.mean_heading[env_index] = heading
        if cfg.eavesdropper_counts:  # drawn last: the present ones are the E'-eavesdropper world's draws
            self.present[env_index] = cfg.eavesdropper_counts[rng.integers(len(cfg.eavesdropper_counts))]
            self.eve = self._copy_absent(self.eve)
        self.prev_eve_xy[env_index] = self.eve.position_xy[env_index]
        self.slot[env_index] = 0

    def _copy_absent(self, eve: EveState) -> EveState:
        """``eve`` with every absent slot j (``j >= present``) set to present eavesdropper ``j mod present``."""
        if not self.config.eavesdropper_counts:
            return eve
        slots = np.arange(self.config.num_eavesdroppers)[None, :]
        source = np.where(slots < self.present[:, None], slots, slots % self.present[:, None])
        return EveState(
            np.take_along_axis(eve.position_xy, source[..., None], axis=1),
            *(np.take_along_axis(field, source, axis=1) for field in eve[1:]),
        )

    def eavesdropper_mask(self) -> np.ndarray:
        """``(B, E)`` float: 1 for each present eavesdropper, 0 for a copy (``SwarmConfig.eavesdropper_counts``)."""
        return (np.arange(self.config.num_eavesdroppers)[None, :] < self.present[:, None]).astype(np.float64)

    def _sample_positions(self, rng: np.random.Generator) -> np.ndarray:
        """K positions uniform in the area, pairwise at least D_min apart (rejection: each candidate
        is drawn in turn and kept if it is D_min from every kept one)."""
        cfg = self.config
        k = cfg.num_uavs
        low, high = self.low, self.high
        if cfg.start_altitude_band > 0.0:  # drawn first; the paper's draw (band 0) consumes the stream as before
            floor = rng.uniform(low[2], high[2] - cfg.start_altitude_band)
            low, high = low.copy(), high.copy()
            low[2], high[2] = floor, floor + cfg.start_altitude_band
        # The first K candidates are always drawn; drawing them as one block consumes the stream
        # exactly as K single draws do, and a rare rejection draws the rest one at a time.
        candidates = list(rng.uniform(low, high, (k, 3)))
        placed: list[np.ndarray] = []
        attempts = 0
        while len(placed) < k:
            if not candidates:
                if attempts >= 10_000 * k:
                    raise ValueError(
                        f"could not place {k} UAVs min_separation={cfg.min_separation} m "
                        "apart by rejection sampling; enlarge the area or lower num_uavs"
                    )
                candidates.append(rng.uniform(low, high))
            candidate = candidates.pop(0)
            attempts += 1
            if not placed or np.sqrt(((np.asarray(placed) - candidate) ** 2).sum(-1)).min() >= cfg.min_separation:
                placed.append(candidate)
        return np.stack(placed)

    # ------------------------------------------------------------------- step
    def step(self, actions: np.ndarray) -> StepOutcome:
        """Apply ``actions (B, K, A)`` (already validated and clipped to [-1, 1]).

        Moves the eavesdropper one Gauss-Markov step, then :func:`slot_outcome` moves the
        UAVs and computes everything the slot produces.  Advances the slot counter.
        """
        cfg = self.config
        position_error, phase_error = self.imperfections()
        observed = self.eve_positions()  # where the policy saw her: the formation mode's phase reference
        self.prev_eve_xy = self.eve.position_xy
        self.eve = self._copy_absent(gauss_markov_step(self.eve, self._eve_noise(), cfg))
        self.slot = self.slot + 1
        self.positions, self.weights, outcome = slot_outcome(
            self.positions,
            actions,
            self.eve_positions(),
            cfg,
            self.difference_rewards,
            position_error,
            phase_error,
            observed,
        )
        return outcome

    def imperfections(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """This slot's ``(position error (B, K, 3) m, phase error (B, K) rad)`` from the counter-based noise
        (streams of their own, so the eavesdropper's path is the same with or without them); None where
        the config's std is 0."""
        cfg, k = self.config, self.config.num_uavs
        position_error = phase_error = None
        if cfg.position_error_std_m > 0.0:
            position_error = cfg.position_error_std_m * counter_normal(self.keys, self.slot, 3 * k, stream=1).reshape(
                self.num_envs, k, 3
            )
        if cfg.phase_error_std_rad > 0.0:
            phase_error = cfg.phase_error_std_rad * counter_normal(self.keys, self.slot, k, stream=2)
        return position_error, phase_error

    def _eve_noise(self) -> np.ndarray:
        """``(B, E, 2)``: the Gauss-Markov noise of the current slot (counter-based: drawing it changes nothing);
        with ``eavesdropper_counts`` each episode's present ones draw as in their own world (the copies' rows are
        overwritten after the step)."""
        e = self.config.num_eavesdroppers
        if not self.config.eavesdropper_counts:
            return counter_normal(self.keys, self.slot, 2 * e).reshape(self.num_envs, -1, 2)
        noise = np.zeros((self.num_envs, e, 2))
        for count in np.unique(self.present):
            rows = self.present == count
            noise[rows, :count] = counter_normal(self.keys[rows], self.slot[rows], 2 * count).reshape(-1, count, 2)
        return noise

    def eve_positions(self, eve: EveState | None = None) -> np.ndarray:
        """The eavesdroppers' positions (of ``eve``, default the current state) as the physics takes them:
        ``(B, 3)`` m for one, ``(B, E, 3)`` for E > 1."""
        xyz = eve_position_3d((self.eve if eve is None else eve).position_xy)
        return xyz[:, 0] if self.config.num_eavesdroppers == 1 else xyz

    def next_eve_positions(self) -> np.ndarray:
        """``(B, 3)`` m (``(B, E, 3)`` with E > 1): where the eavesdropper will be when the next slot's
        reward is computed.

        An oracle for the reference optimiser (:mod:`swarm_env.controllers.optimizer`), not an
        observation: the per-slot noise is counter-based, so this peeks at the next
        Gauss-Markov step without drawing anything or changing the state.
        """
        return self.eve_positions(self._copy_absent(gauss_markov_step(self.eve, self._eve_noise(), self.config)))

    def initial_metrics(self) -> physics.SecrecyMetrics:
        """Link figures of the current configuration (used for the reset infos)."""
        return slot_metrics(self.positions, self.weights, self.eve_positions(), self.config)

    # ------------------------------------------------------------ observations
    def observations(self) -> np.ndarray:
        """``(B, K, 4K + 6)`` float32 (:func:`obs_dim`), every entry in [-1, 1].

        Layout for UAV k: own position scaled to [-1, 1] within the area (3),
        own weight I_k in [0, 1] (1), the other UAVs' offsets ``(q_j - q_k) / span``
        in agent order (3 (K-1)), their weights (K-1), the eavesdropper's x-y
        offset scaled by its largest possible value (2; with E eavesdroppers one pair each), the unit direction to
        the base station (3), and the elapsed fraction of the episode n/N (1); with
        ``observation='phase'`` then its own ``cos psi_k, sin psi_k`` (2), the array factor at the
        eavesdropper (2) and her last step (2) (:meth:`phase_features`), ``4K + 12`` in all (with E
        eavesdroppers the cos/sin pair for each, then each one's array factor and step: ``4K + 4 + 8E``); with
        ``eavesdropper_counts`` then the present-eavesdropper mask (E, :meth:`eavesdropper_mask`).
        """
        k = self.config.num_uavs
        pos, w = self.positions, self.weights
        fused = self.config.pair_kernel == "numba" and self.config.observation == "paper"
        if fused and not self.config.eavesdropper_counts:  # one compiled loop
            time = self.slot / self.config.episode_length
            args = (pos, w, self.eve.position_xy, time, self.low, self.span, self.eve_rel_scale, self.bs)
            return fused_slot.observations(*(np.ascontiguousarray(a, dtype=np.float64) for a in args))
        own = 2.0 * (pos - self.low) / self.span - 1.0
        # Row k of `others` lists the other UAVs in agent order: [b, k, i] = q_{others[k, i]} - q_k.
        others = self._others
        rel_others = ((pos[:, others, :] - pos[:, :, None, :]) / self.span).reshape(self.num_envs, k, 3 * (k - 1))
        w_others = w[:, others]
        e = self.config.num_eavesdroppers
        eve_rel = ((self.eve.position_xy[:, None, :, :] - pos[:, :, None, :2]) / self.eve_rel_scale).reshape(
            self.num_envs, k, 2 * e
        )
        to_bs = physics.unit_vector(self.bs - pos)
        time = np.broadcast_to((self.slot / self.config.episode_length)[:, None, None], (self.num_envs, k, 1))
        parts = [own, w[..., None], rel_others, w_others, eve_rel, to_bs, time]
        if self.config.observation == "phase":
            cos_psi, sin_psi, af, step = self.phase_features()
            own_phase = np.stack([cos_psi, sin_psi], axis=-1).transpose(0, 2, 1, 3).reshape(self.num_envs, k, 2 * e)
            shared = np.concatenate([af, step], axis=-1).reshape(self.num_envs, 1, 4 * e)
            parts += [own_phase, np.broadcast_to(shared, (self.num_envs, k, 4 * e))]
        if self.config.eavesdropper_counts:
            parts.append(np.broadcast_to(self.eavesdropper_mask()[:, None, :], (self.num_envs, k, e)))
        return np.clip(np.concatenate(parts, axis=-1), -1.0, 1.0).astype(np.float32)

    def phase_features(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """What ``observation='phase'`` adds, from the current slot, one row per eavesdropper:
        ``cos psi_k, sin psi_k (B, E, K)`` with
        ``psi_k = c_p d_k . (u_E - u_B)`` rad (UAV k's phase at the eavesdropper relative to the BS-steered
        beam, ``d_k`` its offset from the array centre, the unit directions from the centre: the terms of
        :func:`swarm_env.physics.array_factor`; under ``propagation='spherical'`` the exact phase,
        :func:`swarm_env.phase_snap.relative_phases`), the array factor there over ``sum_k I_k`` as
        ``(Re, Im) (B, E, 2)`` (``|.| = 0``: a null on her, 1: the full beam), and her last displacement
        ``(B, E, 2)`` m over the largest Gauss-Markov step ``(eve_mean_speed + 3 eve_speed_std) delta_t``."""
        cfg = self.config
        pos, w = self.positions, self.weights
        centre = pos.mean(axis=-2)
        eve = eve_position_3d(self.eve.position_xy)
        if cfg.propagation == "spherical":  # the exact phase there, as the formation mode's phase channel sets it
            psi = np.swapaxes(relative_phases(pos - centre[:, None, :], centre, eve, cfg), -1, -2)
        else:
            direction = (
                physics.unit_vector(eve - centre[:, None, :]) - physics.unit_vector(self.bs - centre)[:, None, :]
            )
            psi = cfg.phase_constant * np.einsum("bkd,bed->bek", pos - centre[:, None, :], direction)
        cos_psi, sin_psi = np.cos(psi), np.sin(psi)
        w = w[:, None, :]
        total = np.maximum(w.sum(axis=-1, keepdims=True), 1e-12)
        af = np.stack([(w * cos_psi).sum(-1), (w * sin_psi).sum(-1)], axis=-1) / total
        largest = (cfg.eve_mean_speed + 3.0 * cfg.eve_speed_std) * cfg.slot_duration
        step = (self.eve.position_xy - self.prev_eve_xy) / largest
        return cos_psi, sin_psi, af, step

    def states(self) -> np.ndarray:
        """``(B, 3K + 2)`` float32: the paper's s = (q, q_E^xy), each scaled to [-1, 1]; with
        ``observation='phase'`` then ``cos psi (K), sin psi (K), AF_E (2), her last step (2)``
        (:meth:`phase_features`), ``(B, 5K + 6)``; with E eavesdroppers each one's part in turn, and with
        ``eavesdropper_counts`` the present-eavesdropper mask (E) last (:func:`state_dim`)."""
        q = 2.0 * (self.positions - self.low) / self.span - 1.0
        eve = 2.0 * (self.eve.position_xy - self.eve_low) / (self.eve_high - self.eve_low) - 1.0
        parts = [q.reshape(self.num_envs, -1), eve.reshape(self.num_envs, -1)]
        if self.config.observation == "phase":
            cos_psi, sin_psi, af, step = self.phase_features()
            parts += [np.concatenate([cos_psi, sin_psi, af, step], axis=-1).reshape(self.num_envs, -1)]
        if self.config.eavesdropper_counts:
            parts.append(self.eavesdropper_mask())
        return np.clip(np.concatenate(parts, axis=-1), -1.0, 1.0).astype(np.float32)

    def swarm_figures(self, outcome: StepOutcome | None) -> dict[str, np.ndarray]:
        """The swarm-level figures of every env, ``(B,)`` float64 each: :func:`swarm_info_keys`
        and ``penalty`` (the swarm's r_P).  ``outcome=None``: the reset slot (nothing flown yet)."""
        if outcome is None:
            m, zeros = self.initial_metrics(), np.zeros(self.num_envs)
            energy = collisions = out_of_area = penalty = zeros
        else:
            m = outcome.metrics
            energy = outcome.uav_energy.sum(axis=1)
            collisions = outcome.collisions.sum(axis=1) / 2.0  # pairs, each seen by both UAVs
            out_of_area = outcome.out_of_area.sum(axis=1)
            penalty = sum_over_uavs(outcome.penalty)
        return {
            "secrecy_rate": np.array(m.secrecy_rate, dtype=np.float64),
            "rate_bs": np.array(m.rate_bs, dtype=np.float64),
            "rate_eve": np.array(m.rate_eve, dtype=np.float64),
            "gain_bs": np.array(m.gain_bs, dtype=np.float64),
            "gain_eve": np.array(m.gain_eve, dtype=np.float64),
            "energy_j": energy,
            "collisions": collisions,
            "out_of_area": out_of_area,
            "penalty": penalty,
            **self._each_eavesdropper(m),
        }

    def _each_eavesdropper(self, m: physics.SecrecyMetrics) -> dict[str, np.ndarray]:
        """``rate_eve_e``, ``gain_eve_e`` ``(B,)`` for every eavesdropper when there are E > 1."""
        if self.config.num_eavesdroppers == 1:
            return {}
        out = {}
        for name, values in (("rate_eve", m.rate_eve_each), ("gain_eve", m.gain_eve_each)):
            for e in range(self.config.num_eavesdroppers):
                out[f"{name}_{e}"] = np.array(values[..., e], dtype=np.float64)
        return out

    def infos(self, env_index: int, outcome: StepOutcome | None) -> list[dict[str, float]]:
        """One info dict per UAV (keys :func:`info_keys`, numpy float64 scalars)."""
        k = self.config.num_uavs
        b = env_index
        figures = self.swarm_figures(outcome)
        swarm = {key: np.float64(figures[key][b]) for key in swarm_info_keys(self.config)}
        if outcome is None:
            zeros = np.zeros((self.num_envs, k))
            energy = excess = coll = oob = pen = zeros
        else:
            energy, coll, oob = outcome.uav_energy, outcome.collisions, outcome.out_of_area
            excess, pen = outcome.speed_excess, outcome.penalty
        return [
            {
                **swarm,
                "uav_energy_j": np.float64(energy[b, i]),
                "uav_collisions": np.float64(coll[b, i]),
                "uav_out_of_area": np.float64(oob[b, i]),
                "uav_speed_excess": np.float64(excess[b, i]),
                "uav_penalty": np.float64(pen[b, i]),
            }
            for i in range(k)
        ]


__all__ = [
    "ACTION_DIM",
    "INFO_KEYS",
    "action_dim",
    "SWARM_INFO_KEYS",
    "UAV_INFO_KEYS",
    "SwarmSimulator",
    "info_keys",
    "obs_dim",
    "state_dim",
    "state_layout",
    "swarm_info_keys",
]
