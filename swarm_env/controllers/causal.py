"""The causal reference controller: plans with what a policy observes plus the known model.

Unlike :class:`swarm_env.controllers.optimizer.PerStepOptimizer` (an oracle: it reads where the
eavesdropper will be when the slot's reward is computed), :class:`CausalController` reads only
the UAV positions and the eavesdropper's *current* position, remembers the previous one, and
knows the physics and the Gauss-Markov model.  Three parts:

1. **End-fire robust null formation** (:mod:`swarm_env.controllers.formations`): a compact line
   (about 4 m at K = 8) through the array centre pointed at the eavesdropper's current position,
   every weight 1, the UAVs at the mixed-radix sums (for K = 2^p: the 2^p subset sums) of
   super-increasing spacings that are odd multiples of ``pi / (c_p (1 - cos gamma))``, so the array
   factor has a p-fold zero towards the eavesdropper that stays on her through her ~5 m move within
   the slot (the end-fire phase is stationary there: the error is second order in her angular move,
   and p-fold).  K with odd factors: a factor 3 gives a simple zero, 5 a double, 7 a triple one
   (symmetric factors, see the formations module).  The UAVs take the line's places in the order of
   their projections on it (the assignment of least total squared flight).
2. **Flight.**  The centre flies back and forth along the x edge through the corner
   (x_max, y_max, z_max) of the area, where the BS channel gain is best, ``cruise_speed * delta_t``
   per slot (default the speed of least level-flight power, 10.1 m/s) and as close to the corner and
   the ceiling as the line allows (it climbs back slowly after small drops: climbing costs
   ``W v_z``, descending nothing).  Each slot the targets are the formation around the next centre,
   and the action flies there in one slot.  After the random start (or a long line) the centre is
   the reachable one nearest the track; if none is reachable in one slot, every UAV flies the same
   fraction of its way to the formation around the minimax centre (the swarm gathers) and the next
   slot completes it.
3. **Fallback** where the full line is longer than ``max_length`` (the eavesdropper within about
   10, 15 and 23 degrees of the BS direction at K = 4, 8, 16), and in gathering slots: a sample-average optimiser.  ``draws``
   next eavesdropper positions from :func:`swarm_env.eavesdropper.gauss_markov_step` with the
   controller's own seeded noise, from the observed position and its estimates of speed, heading
   (the last displacement) and mean heading (the running mean of the displacements' directions);
   Adam on the torch twin (:mod:`swarm_env.torch_physics`) maximises the mean smooth team reward
   over the draws, from the partial line, the lines with every number of zeroing factors (longer,
   further from the corner) and full lines tilted from end-fire towards ``u_E - u_B``; the exact
   mean reward (:func:`swarm_env.slot.slot_outcome`) over fresh draws, less the climb back from
   any descent, picks the action.

It never reads the env's noise or ``next_eve_position()``.  Everything is seeded (``seed``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

from swarm_env import physics
from swarm_env.config import SwarmConfig
from swarm_env.controllers.formations import LineDesign, best_line, endfire_offsets, fits, line_design, line_factors
from swarm_env.controllers.optimizer import adam_ascent
from swarm_env.controllers.targeting import planning_config, target_eavesdropper
from swarm_env.eavesdropper import EveState, eve_position_3d, gauss_markov_step
from swarm_env.slot import COLLISION_SLACK_M, slot_outcome, team_reward, velocity_move
from swarm_env.torch_physics import flight_power as torch_flight_power
from swarm_env.torch_physics import rates as torch_rates
from swarm_env.torch_physics import velocity_move as torch_velocity_move


def min_power_speed(config: SwarmConfig) -> float:
    """m/s: the horizontal speed of least level-flight power (golden-section search on
    :func:`swarm_env.physics.flight_power`, within ``[0, max_speed_horizontal]``)."""
    lo, hi = 0.0, float(config.max_speed_horizontal)
    r = (math.sqrt(5.0) - 1.0) / 2.0

    def power(v: float) -> float:
        return float(physics.flight_power(np.array([[v, 0.0, 0.0]]), config)[0])

    a, b = hi - r * (hi - lo), lo + r * (hi - lo)
    for _ in range(80):
        if power(a) < power(b):
            hi, b = b, a
            a = hi - r * (hi - lo)
        else:
            lo, a = a, b
            b = lo + r * (hi - lo)
    return 0.5 * (lo + hi)


def path_min_distances(start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """``(K, K)`` m: the closest approach of every pair of UAVs flying straight from ``start (K, 3)``
    to ``end (K, 3)`` at constant velocity within one slot (``inf`` on the diagonal)."""
    a = start[:, None, :] - start[None, :, :]
    b = (end[:, None, :] - end[None, :, :]) - a
    bb = np.sum(b * b, axis=-1)
    t = np.clip(-np.sum(a * b, axis=-1) / np.where(bb > 0.0, bb, 1.0), 0.0, 1.0)
    d = np.linalg.norm(a + t[..., None] * b, axis=-1)
    np.fill_diagonal(d, np.inf)
    return d


def _project_discs_box(point, centres, radius, lo, hi, iterations: int = 300):
    """Dykstra's projection of ``point (2,)`` onto the intersection of the discs ``centres (K, 2)``
    of ``radius`` and the box ``[lo, hi] (2,)``; returns (point, whether it lies in every set)."""
    sets = len(centres) + 1
    x = np.asarray(point, dtype=np.float64).copy()
    corrections = np.zeros((sets, 2))
    for _ in range(iterations):
        before = x.copy()
        for i in range(sets):
            y = x + corrections[i]
            if i == len(centres):
                proj = np.clip(y, lo, hi)
            else:
                v = y - centres[i]
                n = np.linalg.norm(v)
                proj = y if n <= radius else centres[i] + v * (radius / n)
            corrections[i] = y - proj
            x = proj
        if np.max(np.abs(x - before)) < 1e-10:
            break
    ok = bool(np.all(x >= lo - 1e-9) and np.all(x <= hi + 1e-9)
              and np.all(np.linalg.norm(centres - x, axis=-1) <= radius * (1.0 + 1e-9) + 1e-9))
    return x, ok


def _minimax_centre(points: np.ndarray, iterations: int = 400) -> np.ndarray:
    """``(2,)``: an approximate centre of the smallest disc holding ``points (K, 2)`` (Badoiu-Clarkson)."""
    c = points.mean(axis=0)
    for i in range(1, iterations + 1):
        far = points[np.argmax(np.sum((points - c) ** 2, axis=-1))]
        c = c + (far - c) / (i + 1.0)
    return c


class CausalController:
    """``act(positions (K, 3) m, eve_position (3,) m) -> action (K, 4) float32`` in velocity mode.

    config: the scenario's ``SwarmConfig`` (``action_mode="velocity"``).  seed: the controller's
    own random draws (the fallback's eavesdropper samples).
    spacing: m, the least distance between neighbours on the line (default ``D_min + 5 mm``,
        at least lambda / 2); margin: m kept from the area's faces.
    max_length: m, the longest line that is flown without the fallback.
    choices: admissible multiples tried per zeroing spacing (1: the shortest line; more: the one
        with the best BS directivity among the combinations, costs ``choices^p`` designs a slot).
    cruise_speed: m/s of the centre along the track (default: :func:`min_power_speed`).
    draws, iterations, lr: the fallback's eavesdropper samples, Adam steps and step size (action
        units: 1e-4 moves a UAV 2 mm horizontally).
    fallback_length: m, the longest line the fallback starts from; tilts: the fallback also starts from
        full lines turned from end-fire towards ``u_E - u_B`` by these multiples of gamma (their zeros
        need shorter spacings but move with the eavesdropper to first order).
    reach: fraction of the speed limits a planned flight may use (the rest absorbs rounding).
    climb_rate m/s, climb_deadband m: the centre climbs towards the highest altitude the line allows
        at most ``climb_rate`` when that is less than ``climb_deadband`` above it (climbing costs
        ``W v_z``, descending nothing, and the ceiling moves up and down a little every slot).

    ``stats`` counts slots, ``fallback`` slots, ``gather`` slots (no formation reachable) and
    ``path_conflicts`` (slots where two UAVs' straight flights come closer than D_min mid-slot;
    the env checks only the slot's end).  ``last_mode`` is the last slot's mode.
    """

    def __init__(self, config: SwarmConfig, seed: int = 0, *, spacing: float | None = None, margin: float = 0.01,
                 max_length: float = 16.0, choices: int = 1, cruise_speed: float | None = None,
                 draws: int = 128, iterations: int = 60, lr: float = 2e-4, reach: float = 0.995,
                 climb_rate: float = 0.02, climb_deadband: float = 0.5, fallback_length: float = 60.0,
                 tilts: tuple[float, ...] = (0.5, 1.0, 2.0, 4.0)) -> None:
        if not isinstance(config, SwarmConfig):
            raise ValueError(f"config must be a SwarmConfig, got {type(config).__name__}")
        if config.action_mode != "velocity":
            raise ValueError(f"CausalController plans velocity-mode actions; got action_mode={config.action_mode!r}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
            raise ValueError(f"CausalController.seed must be an integer, got {seed!r}")
        for name, value, minimum in (("choices", choices, 1), ("draws", draws, 1), ("iterations", iterations, 0)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
                raise ValueError(f"CausalController.{name} must be an integer >= {minimum}, got {value!r}")
        self.cfg = planning_config(config)
        lam = config.wavelength
        spacing = max(config.min_separation + 0.005, lam / 2.0) if spacing is None else spacing
        for name, value in (("spacing", spacing), ("max_length", max_length), ("lr", lr)):
            if not isinstance(value, (int, float, np.floating)) or not math.isfinite(value) or value <= 0:
                raise ValueError(f"CausalController.{name} must be a finite number > 0, got {value!r}")
        if spacing < config.min_separation:
            raise ValueError(f"CausalController.spacing={spacing!r} is below min_separation={config.min_separation}")
        if not isinstance(margin, (int, float, np.floating)) or not math.isfinite(margin) or margin < 0:
            raise ValueError(f"CausalController.margin must be a finite number >= 0, got {margin!r}")
        for name, value in (("climb_rate", climb_rate), ("climb_deadband", climb_deadband)):
            if not isinstance(value, (int, float, np.floating)) or not math.isfinite(value) or value < 0:
                raise ValueError(f"CausalController.{name} must be a finite number >= 0, got {value!r}")
        self.climb_rate, self.climb_deadband = float(climb_rate), float(climb_deadband)
        if not isinstance(reach, (int, float, np.floating)) or not 0.0 < reach <= 1.0:
            raise ValueError(f"CausalController.reach must lie in (0, 1], got {reach!r}")
        self.cruise_speed = min_power_speed(config) if cruise_speed is None else float(cruise_speed)
        if not math.isfinite(self.cruise_speed) or not 0.0 <= self.cruise_speed <= config.max_speed_horizontal:
            raise ValueError(f"CausalController.cruise_speed must lie in [0, {config.max_speed_horizontal}], "
                             f"got {cruise_speed!r}")
        self.spacing, self.margin, self.max_length, self.choices = float(spacing), float(margin), float(max_length), int(choices)
        self.draws, self.iterations, self.lr, self.reach = int(draws), int(iterations), float(lr), float(reach)
        if not isinstance(fallback_length, (int, float, np.floating)) or not fallback_length > 0:
            raise ValueError(f"CausalController.fallback_length must be a number > 0, got {fallback_length!r}")
        self.fallback_length = float(fallback_length)
        try:
            self.tilts = tuple(float(t) for t in tilts)
        except TypeError:
            raise ValueError(f"CausalController.tilts must be a sequence of numbers, got {tilts!r}") from None
        if not all(math.isfinite(t) and t > 0 for t in self.tilts):
            raise ValueError(f"CausalController.tilts must be finite numbers > 0, got {tilts!r}")
        self.seed = int(seed)
        low, high = config.uav_bounds
        self.low, self.high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
        self.bs = np.asarray(config.bs_position, dtype=np.float64)
        self.scale = np.array([config.max_speed_horizontal] * 2 + [config.max_speed_vertical])
        self.full_zeros = len(line_factors(config.num_uavs))
        self.reset()

    # ----------------------------------------------------------------------- memory
    def reset(self, seed: int | None = None) -> None:
        """Forget the episode: the previous eavesdropper position, the track's phase; restart the draws'
        generator from ``seed`` (default: the constructor's)."""
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
                raise ValueError(f"CausalController.reset: seed must be an integer, got {seed!r}")
            self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self._prev_eve: np.ndarray | None = None
        self._speed: float | None = None
        self._heading: float | None = None
        self._mean_vec = np.zeros(2)
        self._to_corner = True
        self.last_mode = "none"
        self.last_choice = ""
        self._track_targets: np.ndarray | None = None
        self.last_design: LineDesign | None = None
        self.stats = {"slots": 0, "fallback": 0, "gather": 0, "path_conflicts": 0}

    def _observe_eve(self, eve_xy: np.ndarray) -> None:
        """Update the estimates of the eavesdropper's speed, heading and mean heading from her displacement."""
        cfg = self.cfg
        if self._prev_eve is not None:
            d = eve_xy - self._prev_eve
            dist = float(np.linalg.norm(d))
            self._speed = dist / cfg.slot_duration
            if dist > 1e-9:
                heading = math.atan2(d[1], d[0])
                unit = d / dist
                # After a reflection at a wall the model mirrors the mean heading too: mirror the
                # running mean when she is near a wall it points into and she now moves away from it.
                near = (cfg.eve_mean_speed + 3.0 * cfg.eve_speed_std) * cfg.slot_duration
                for axis, (lo, hi) in enumerate((cfg.eve_area_x, cfg.eve_area_y)):
                    m = self._mean_vec[axis]
                    if (eve_xy[axis] > hi - near and m > 0 > unit[axis]) or (eve_xy[axis] < lo + near and m < 0 < unit[axis]):
                        self._mean_vec[axis] = -m
                self._mean_vec = self._mean_vec + unit
                self._heading = heading
        self._prev_eve = eve_xy.copy()

    def eve_draws(self, eve_xy: np.ndarray, n: int) -> np.ndarray:
        """``(n, 3)`` m: samples of the eavesdropper's next position from the Gauss-Markov model, started at
        the observed position with the estimated speed, heading and mean heading (uniform headings
        when nothing has been observed yet), with the controller's own standard-normal noise."""
        cfg = self.cfg
        if self._heading is None:
            heading = self.rng.uniform(-np.pi, np.pi, n)
            mean_heading = heading
        else:
            heading = np.full(n, self._heading)
            norm = np.linalg.norm(self._mean_vec)
            mean = math.atan2(self._mean_vec[1], self._mean_vec[0]) if norm > 1e-9 else self._heading
            # Keep the mean within pi of the heading (the model mixes the two linearly).
            mean = self._heading + (mean - self._heading + np.pi) % (2 * np.pi) - np.pi
            mean_heading = np.full(n, mean)
        speed = np.full(n, cfg.eve_mean_speed if self._speed is None else self._speed)
        state = EveState(np.broadcast_to(eve_xy, (n, 2)).copy(), speed, heading, mean_heading)
        noise = self.rng.standard_normal((n, 2))
        return eve_position_3d(gauss_markov_step(state, noise, cfg).position_xy)

    # -------------------------------------------------------------------- formation
    def _fit_box(self, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The centres that put every UAV of ``offsets (K, 3)`` inside the area (less the margin)."""
        return self.low + self.margin - offsets.min(axis=0), self.high - self.margin - offsets.max(axis=0)

    def _directivity_score(self, centre: np.ndarray, e: np.ndarray):
        """``score(design)``: minus the radiation integral of the line along ``e`` at ``centre`` (higher is
        a larger BS gain; every design has the same ``|AF_BS|^2 = K^2``)."""
        u_b = physics.unit_vector(self.bs - centre)

        def score(design: LineDesign) -> float:
            pos = centre + endfire_offsets(design, e)
            return -float(physics.radiation_integral(pos, np.ones(len(pos)), u_b, self.cfg))

        return score

    def line_direction(self, centre: np.ndarray, eve: np.ndarray, tilt: float = 0.0) -> tuple[np.ndarray, float]:
        """``(e (3,), alpha rad/m)``: the line's unit direction, ``u_E`` turned by ``tilt`` rad towards
        ``u_E - u_B`` (0: end-fire), and the phase rate ``c_p e . (u_E - u_B)`` towards the eavesdropper."""
        u_e = physics.unit_vector(eve - centre)
        u_b = physics.unit_vector(self.bs - centre)
        e = u_e
        if tilt != 0.0:
            w = (u_e - u_b) - np.dot(u_e - u_b, u_e) * u_e
            norm = float(np.linalg.norm(w))
            if norm > 1e-12:
                e = math.cos(tilt) * u_e + math.sin(tilt) * (w / norm)
        return e, max(self.cfg.phase_constant * float(np.dot(e, u_e - u_b)), 1e-9)

    def formation(self, nominal: np.ndarray, eve: np.ndarray, zeros: int | None = None, tilt: float = 0.0):
        """The end-fire line pointed from the centre at ``eve (3,)`` m, the centre as close to ``nominal (3,)`` m
        as the area allows: ``(centre (3,) m, design, offsets (K, 3) m, sorted along the line)``.
        ``zeros``: the design's number of zeroing factors regardless of ``max_length`` (None if it does not fit
        the area); default: as many as fit within ``max_length``.  ``tilt`` rad: turn the line from
        end-fire towards ``u_E - u_B`` (shorter spacings, less robust zeros; the fallback's starts)."""
        k = self.cfg.num_uavs
        centre = np.asarray(nominal, dtype=np.float64).copy()
        design = offsets = None
        for _ in range(6):
            e, alpha = self.line_direction(centre, eve, tilt)
            if zeros is None:
                score = self._directivity_score(centre, e) if self.choices > 1 else None
                design = best_line(k, alpha, self.spacing, e, self.low, self.high, self.margin, self.max_length,
                                   self.choices, score)
                offsets = endfire_offsets(design, e)
            else:
                design = line_design(k, alpha, self.spacing, zeros)
                offsets = endfire_offsets(design, e)
                if not fits(offsets, self.low, self.high, self.margin):
                    return None
            lo, hi = self._fit_box(offsets)
            fitted = np.clip(nominal, lo, hi)
            moved = float(np.max(np.abs(fitted - centre)))
            centre = fitted
            if moved < 1e-7:
                break
        return centre, design, offsets

    @staticmethod
    def _assign(positions: np.ndarray, offsets: np.ndarray) -> np.ndarray:
        """``(K, 3)``: ``offsets`` (sorted along the line) reordered so that the UAV with the j-th
        smallest projection on the line gets the j-th place: the least total squared flight."""
        direction = offsets[-1] - offsets[0]
        proj = (positions - positions.mean(axis=0)) @ direction
        out = np.empty_like(offsets)
        out[np.argsort(proj, kind="stable")] = offsets
        return out

    def _reachable(self, positions: np.ndarray, targets: np.ndarray, slots: float = 1.0) -> bool:
        """Whether every UAV flies from ``positions`` to ``targets (K, 3)`` m within ``slots`` slots."""
        move = targets - positions
        cfg = self.cfg
        reach = cfg.slot_duration * self.reach * slots
        horiz = np.linalg.norm(move[:, :2], axis=-1) <= cfg.max_speed_horizontal * reach
        vert = np.abs(move[:, 2]) <= cfg.max_speed_vertical * reach
        return bool(np.all(horiz & vert))

    def _reachable_centre(self, positions: np.ndarray, assigned: np.ndarray, nominal: np.ndarray,
                          lo: np.ndarray, hi: np.ndarray):
        """The centre nearest ``nominal`` from which every UAV reaches its place in one slot, or None."""
        cfg = self.cfg
        rh = cfg.max_speed_horizontal * cfg.slot_duration * self.reach * (1.0 - 1e-3)
        rv = cfg.max_speed_vertical * cfg.slot_duration * self.reach * (1.0 - 1e-3)
        q = positions - assigned
        z_lo, z_hi = max(lo[2], float(np.max(q[:, 2])) - rv), min(hi[2], float(np.min(q[:, 2])) + rv)
        if z_lo > z_hi:
            return None
        xy, ok = _project_discs_box(nominal[:2], q[:, :2], rh, lo[:2], hi[:2])
        if not ok:
            return None
        return np.array([xy[0], xy[1], float(np.clip(nominal[2], z_lo, z_hi))])

    def _gather(self, positions: np.ndarray, eve: np.ndarray):
        """``(targets, mode, design)`` of a slot that cannot reach the formation near the track: every UAV
        flies the same fraction of its way to the formation around the minimax centre (so the next slot
        can finish it), the fraction that keeps the UAVs farthest apart at the slot's end; the mode is
        'gather' unless the whole way is flown."""
        cfg = self.cfg
        centre = np.append(_minimax_centre(positions[:, :2]), 0.5 * (positions[:, 2].min() + positions[:, 2].max()))
        for _ in range(3):
            centre, design, offsets = self.formation(centre, eve)
            assigned = self._assign(positions, offsets)
            q = positions - assigned
            centre = np.append(_minimax_centre(q[:, :2]), 0.5 * (q[:, 2].min() + q[:, 2].max()))
            lo, hi = self._fit_box(offsets)
            centre = np.clip(centre, lo, hi)
        targets = centre + assigned
        move = targets - positions
        rho = max(float(np.max(np.linalg.norm(move[:, :2], axis=-1))) / (cfg.max_speed_horizontal * cfg.slot_duration * self.reach),
                  float(np.max(np.abs(move[:, 2]))) / (cfg.max_speed_vertical * cfg.slot_duration * self.reach), 1e-12)
        t_max = min(1.0, 1.0 / rho)
        best, best_t, best_gap = None, 0.0, -np.inf
        for t in np.linspace(t_max, max(0.0, 1.0 - t_max) if rho <= 2.0 else 0.5 * t_max, 9):
            end = positions + t * move
            d = physics.pairwise_distances(end)
            np.fill_diagonal(d, np.inf)
            gap = float(d.min())
            if gap > best_gap:
                best, best_t, best_gap = end, t, gap
            if gap >= cfg.min_separation + self.margin:
                break
        if best_t >= 1.0:
            return best, self._mode(design), design
        return best, "gather", None

    # ----------------------------------------------------------------------- track
    def _nominal_centre(self, positions: np.ndarray) -> np.ndarray:
        """The track point this slot flies to: the corner (x_max, y_max, z_max), or the point one cruise
        step back along x from the current centre when the centre is at the corner end."""
        corner = self.high.copy()
        if self._to_corner:
            return corner
        here = positions.mean(axis=0)
        return np.array([here[0] - self.cruise_speed * self.cfg.slot_duration, corner[1], corner[2]])

    # ------------------------------------------------------------------------ plan
    def plan(self, positions: np.ndarray, eve: np.ndarray) -> tuple[np.ndarray, str, LineDesign | None]:
        """``(targets (K, 3) m, mode, design)``: mode 'formation' (the full end-fire line), 'partial' (a
        line with fewer zeroing factors: the fallback refines it) or 'gather'."""
        nominal = self._nominal_centre(positions)
        centre, design, offsets = self.formation(nominal, eve)
        # Climbing costs W v_z (19.6 W per m/s), descending nothing: follow the ceiling's small ups and
        # downs (the line's tilt changes) only downwards, and climb slowly unless far below it.
        here_z = float(positions[:, 2].mean())
        if here_z < centre[2] <= here_z + self.climb_deadband:
            nominal = np.append(nominal[:2], min(centre[2], here_z + self.climb_rate * self.cfg.slot_duration))
            centre, design, offsets = self.formation(nominal, eve)
        track_point = centre
        self._track_targets = centre + self._assign(positions, offsets)
        found = self._reachable_formation(positions, eve, (centre, design, offsets))
        if found is None:
            return self._gather(positions, eve)
        targets, design = found
        # The track's phase flips once the end it flew to is reached (not cut short by the reach).
        if np.max(np.abs(targets.mean(axis=0) - track_point)) < 1e-6:
            self._to_corner = not self._to_corner
        return targets, self._mode(design), design

    def _reachable_formation(self, positions: np.ndarray, eve: np.ndarray, planned, tilt: float = 0.0):
        """``(targets (K, 3) m, design)`` of the ``planned = (centre, design, offsets)`` formation, moved to
        the nearest centre every UAV reaches in one slot (same zeros and tilt), or None."""
        centre, design, offsets = planned
        assigned = self._assign(positions, offsets)
        targets = centre + assigned
        if self._reachable(positions, targets):
            return targets, design
        lo, hi = self._fit_box(offsets)
        reach_centre = self._reachable_centre(positions, assigned, centre, lo, hi)
        found = None if reach_centre is None else self.formation(reach_centre, eve, zeros=design.zeros, tilt=tilt)
        if found is None:
            return None
        targets = found[0] + self._assign(positions, found[2])
        return (targets, found[1]) if self._reachable(positions, targets) else None

    def _mode(self, design: LineDesign) -> str:
        return "formation" if design.zeros == self.full_zeros else "partial"

    def _to_actions(self, positions: np.ndarray, targets: np.ndarray, weight_actions: np.ndarray | float = 1.0):
        velocity = (targets - positions) / self.cfg.slot_duration
        weights = np.broadcast_to(np.asarray(weight_actions, dtype=np.float64), targets.shape[:-1])[..., None]
        return np.concatenate([np.clip(velocity / self.scale, -1.0, 1.0), weights], axis=-1)

    # -------------------------------------------------------------------- fallback
    def _surrogate(self, actions: torch.Tensor, positions: torch.Tensor, eve: torch.Tensor) -> torch.Tensor:
        """``(N,)``: the smooth team reward of ``actions (N, K, 4)`` averaged over the eavesdropper
        draws ``eve (M, 3)``: softplus for max(., 0), hinges for D_min and the area."""
        cfg = self.cfg
        new, outside = torch_velocity_move(positions, actions, cfg)
        weights = (actions[..., 3] + 1.0) * 0.5
        r_bs, r_eve = torch_rates(new.unsqueeze(1), weights.unsqueeze(1), eve.unsqueeze(0), cfg)  # (N, M)
        secrecy = torch.nn.functional.softplus(r_bs - r_eve, beta=8.0).mean(-1)
        energy = cfg.slot_duration * torch_flight_power((new - positions) / cfg.slot_duration, cfg) / cfg.energy_scale
        diff = new.unsqueeze(-2) - new.unsqueeze(-3)
        dist = torch.sqrt((diff * diff).sum(-1) + 1e-12)
        off = ~torch.eye(new.shape[-2], dtype=torch.bool)
        too_close = (torch.relu(cfg.min_separation + self.margin - dist) * off).sum(-1) / max(cfg.min_separation, 1e-9)
        uav_terms = (-cfg.energy_weight * energy - 10.0 * cfg.collision_penalty * too_close
                     - cfg.out_of_area_penalty * outside)
        return team_reward(secrecy, uav_terms, cfg)

    def mean_rewards(self, positions: np.ndarray, actions: np.ndarray, eve_draws: np.ndarray) -> np.ndarray:
        """``(N,)``: the exact team reward of ``actions (N, K, 4)`` averaged over ``eve_draws (M, 3)``
        (:func:`swarm_env.slot.slot_outcome`, the env's own slot)."""
        n, m, k = actions.shape[0], eve_draws.shape[0], positions.shape[0]
        pos = np.broadcast_to(positions, (n, m, k, 3))
        act = np.broadcast_to(actions[:, None], (n, m, k, 4))
        _, _, outcome = slot_outcome(pos, act, np.broadcast_to(eve_draws, (n, m, 3)), self.cfg)
        return outcome.team_reward.mean(axis=-1)

    def _fallback(self, positions: np.ndarray, eve: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """Sample-average optimisation from ``targets`` (the partial line, or a gathering move) and the
        lines with every number of zeroing factors (and the tilted full lines) that fit the area and
        ``fallback_length``, around the targets' centre and the swarm's, moved where every UAV reaches
        them in one slot, and from which the track's formation is reachable within two slots."""
        starts, labels = [targets], ["plan"]
        centres = [targets.mean(axis=0), positions.mean(axis=0)]
        u_e, u_b = physics.unit_vector(eve - centres[0]), physics.unit_vector(self.bs - centres[0])
        gamma = math.acos(float(np.clip(np.dot(u_e, u_b), -1.0, 1.0)))
        options = [(z, 0.0) for z in range(self.full_zeros, -1, -1)]
        options += [(self.full_zeros, f * gamma) for f in self.tilts]
        for z, tilt in options:
            for centre in centres:
                planned = self.formation(centre, eve, zeros=z, tilt=tilt)
                if planned is None or planned[1].length > self.fallback_length:
                    continue
                found = self._reachable_formation(positions, eve, planned, tilt)
                if (found is not None and self._reachable(found[0], self._track_targets, slots=2.0)
                        and not any(np.max(np.abs(found[0] - t)) < 1e-6 for t in starts)):
                    starts.append(found[0])
                    labels.append(f"zeros={z}" + (f" tilt={tilt / gamma:g}gamma" if tilt else ""))
        start = self._to_actions(positions, np.stack(starts))
        draws = self.eve_draws(eve[:2], self.draws)
        pool = [start]
        if self.iterations > 0:
            pos_t = torch.as_tensor(positions, dtype=torch.float64)
            eve_t = torch.as_tensor(draws, dtype=torch.float64)
            pool.append(adam_ascent(lambda a: self._surrogate(a, pos_t, eve_t), start, self.iterations, self.lr))
        pool = np.concatenate(pool)
        # Hard constraints the smooth surrogate only leans on: inside the area (less half the margin),
        # and every pair D_min apart (the unrefined lines always are).
        end, _ = velocity_move(positions, pool, self.cfg)
        end = np.clip(end, self.low + 0.5 * self.margin, self.high - 0.5 * self.margin)
        pool = self._to_actions(positions, end, pool[..., 3])
        end, _ = velocity_move(positions, pool, self.cfg)
        gaps = physics.pairwise_distances(end) + np.where(np.eye(len(positions), dtype=bool), np.inf, 0.0)
        apart = gaps.min(axis=(-1, -2)) >= self.cfg.min_separation + 0.1 * self.margin
        if not apart.any():  # a gathering move that cannot keep them apart: the exact penalties decide
            apart[:] = True
        scores = self.mean_rewards(positions, pool, self.eve_draws(eve[:2], self.draws))
        # Descending is free but the climb back to the track is not: charge it now.
        climb_back = self.cfg.uav_weight * np.maximum(positions[None, :, 2] - end[..., 2], 0.0).sum(-1)
        scores = scores - self.cfg.energy_weight * climb_back / self.cfg.energy_scale
        best = int(np.argmax(np.where(apart, scores, -np.inf)))
        self.last_choice = labels[best % len(labels)] + (" +adam" if best >= len(labels) else "")
        return pool[best]

    # ------------------------------------------------------------------------- act
    def act(self, positions: np.ndarray, eve_position: np.ndarray) -> np.ndarray:
        """The slot's velocity-mode action ``(K, 4)`` float32 (weights a_3 = +1 unless the fallback
        lowers one), from the UAV positions ``(K, 3)`` m and the eavesdropper's current position ``(3,)`` m
        (``(E, 3)``: it nulls :func:`~swarm_env.controllers.targeting.target_eavesdropper`)."""
        k = self.cfg.num_uavs
        positions = np.asarray(positions, dtype=np.float64)
        eve = target_eavesdropper(positions, eve_position, self.cfg)
        if positions.shape != (k, 3):
            raise ValueError(f"CausalController.act: positions must have shape ({k}, 3), got {positions.shape}")
        if eve.shape != (3,):
            raise ValueError(f"CausalController.act: eve_position must have shape (3,), got {eve.shape}")
        if not np.all(np.isfinite(positions)):
            raise ValueError(f"CausalController.act: positions must be finite, got {positions.tolist()}")
        if not np.all(np.isfinite(eve)):
            raise ValueError(f"CausalController.act: eve_position must be finite, got {eve.tolist()}")
        self._observe_eve(eve[:2])
        targets, mode, design = self.plan(positions, eve)
        self.last_design = design
        self.stats["slots"] += 1
        if mode == "gather":
            self.stats["gather"] += 1
        action = self._to_actions(positions, targets)
        # The fallback: a partial line, or a gathering slot (before any displacement is seen its draws
        # take uniform headings).
        if k > 1 and mode in ("partial", "gather"):
            self.stats["fallback"] += 1
            action = self._fallback(positions, eve, targets)
        action = action.astype(np.float32)
        end, _ = velocity_move(positions, action, self.cfg)
        if k > 1 and np.min(path_min_distances(positions, end)) < self.cfg.min_separation - COLLISION_SLACK_M:
            self.stats["path_conflicts"] += 1
        self.last_mode = mode
        return action


class _ResettingEnv:
    """A :class:`FlatSwarmEnv` whose ``reset`` also resets the controller, and which records the analytic
    bound at the positions flown every slot (for :func:`evaluate_causal`)."""

    def __init__(self, env, controller: CausalController) -> None:
        self.env, self.controller = env, controller
        self.bounds: list[float] = []

    def reset(self, **kwargs):
        self.controller.reset()
        self.bounds = []
        return self.env.reset(**kwargs)

    def step(self, action):
        out = self.env.step(action)
        positions, weights, _ = self.env.joint_state()
        self.bounds.append(float(physics.secrecy_rate_upper_bound(positions, weights, self.env.config)))
        return out


def evaluate_causal(swarm: SwarmConfig, episodes: int, seed_base: int | None = None,
                    **controller_args: Any) -> list[dict[str, float]]:
    """The causal controller on ``episodes`` seeded episodes (seeds ``seed_base + i``, default
    :data:`train.evaluate.EVAL_SEED_BASE`), velocity mode, mirroring
    :func:`train.evaluate.evaluate_optimizer`: per episode the dict of :func:`train.evaluate.run_episode`
    plus ``bound`` (the mean analytic bound at the positions flown, bps/Hz), ``fallback_share`` and
    ``gather_share`` (fractions of slots) and ``path_conflicts`` (slots).  The policy reads the env's
    joint state (UAV positions and the eavesdropper's current position), never ``next_eve_position()``;
    ``controller_args`` go to :class:`CausalController`."""
    from swarm_env.flat import FlatSwarmEnv
    from train.evaluate import EVAL_SEED_BASE, run_episode

    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 0:
        raise ValueError(f"episodes must be an integer >= 0, got {episodes!r}")
    seed_base = EVAL_SEED_BASE if seed_base is None else seed_base
    swarm = swarm.replace(action_mode="velocity")
    env = FlatSwarmEnv(swarm)
    controller = CausalController(swarm, **controller_args)
    wrapped = _ResettingEnv(env, controller)

    def policy(_obs: np.ndarray) -> np.ndarray:
        positions, _weights, eve_now = env.joint_state()
        return controller.act(positions, eve_now).reshape(-1)

    results = []
    for i in range(episodes):
        row = run_episode(wrapped, policy, seed_base + i)
        slots = max(controller.stats["slots"], 1)
        row.update(bound=float(np.mean(wrapped.bounds)), fallback_share=controller.stats["fallback"] / slots,
                   gather_share=controller.stats["gather"] / slots,
                   path_conflicts=float(controller.stats["path_conflicts"]))
        results.append(row)
    return results


__all__ = ["CausalController", "evaluate_causal", "min_power_speed", "path_min_distances"]
