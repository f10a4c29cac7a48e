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

import numpy as np

from swarm_env import physics
from swarm_env.config import SwarmConfig
from swarm_env.controllers.fallback import SampleAverageFallback
from swarm_env.controllers.flight import _minimax_centre, min_power_speed, path_min_distances, reachable_centre
from swarm_env.controllers.formations import LineDesign, best_line, endfire_offsets, fits, line_design, line_factors
from swarm_env.controllers.targeting import planning_config, target_eavesdropper
from swarm_env.slot import COLLISION_SLACK_M, velocity_move


class CausalController(SampleAverageFallback):
    """``act(positions (K, 3) m, eve_position (3,) m) -> action (K, 4) float32`` in velocity mode.

    - config: the scenario's ``SwarmConfig`` (``action_mode="velocity"``).  seed: the controller's
      own random draws (the fallback's eavesdropper samples).
    - spacing: m, the least distance between neighbours on the line (default ``D_min + 5 mm``,
      at least lambda / 2); margin: m kept from the area's faces.
    - max_length: m, the longest line that is flown without the fallback.
    - choices: admissible multiples tried per zeroing spacing (1: the shortest line; more: the one
      with the best BS directivity among the combinations, costs ``choices^p`` designs a slot).
    - cruise_speed: m/s of the centre along the track (default: :func:`min_power_speed`).
    - draws, iterations, lr: the fallback's eavesdropper samples, Adam steps and step size (action
      units: 1e-4 moves a UAV 2 mm horizontally).
    - fallback_length: m, the longest line the fallback starts from; tilts: the fallback also starts from
      full lines turned from end-fire towards ``u_E - u_B`` by these multiples of gamma (their zeros
      need shorter spacings but move with the eavesdropper to first order).
    - reach: fraction of the speed limits a planned flight may use (the rest absorbs rounding).
    - climb_rate m/s, climb_deadband m: the centre climbs towards the highest altitude the line allows
      at most ``climb_rate`` when that is less than ``climb_deadband`` above it (climbing costs
      ``W v_z``, descending nothing, and the ceiling moves up and down a little every slot).

    ``stats`` counts slots, ``fallback`` slots, ``gather`` slots (no formation reachable) and
    ``path_conflicts`` (slots where two UAVs' straight flights come closer than D_min mid-slot;
    the env checks only the slot's end).  ``last_mode`` is the last slot's mode.
    """

    def __init__(
        self,
        config: SwarmConfig,
        seed: int = 0,
        *,
        spacing: float | None = None,
        margin: float = 0.01,
        max_length: float = 16.0,
        choices: int = 1,
        cruise_speed: float | None = None,
        draws: int = 128,
        iterations: int = 60,
        lr: float = 2e-4,
        reach: float = 0.995,
        climb_rate: float = 0.02,
        climb_deadband: float = 0.5,
        fallback_length: float = 60.0,
        tilts: tuple[float, ...] = (0.5, 1.0, 2.0, 4.0),
    ) -> None:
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
            raise ValueError(
                f"CausalController.cruise_speed must lie in [0, {config.max_speed_horizontal}], got {cruise_speed!r}"
            )
        self.spacing, self.margin, self.max_length, self.choices = (
            float(spacing),
            float(margin),
            float(max_length),
            int(choices),
        )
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
                design = best_line(
                    k, alpha, self.spacing, e, self.low, self.high, self.margin, self.max_length, self.choices, score
                )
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

    def _reachable_centre(
        self, positions: np.ndarray, assigned: np.ndarray, nominal: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ):
        """The centre nearest ``nominal`` from which every UAV reaches its place in one slot, or None."""
        cfg = self.cfg
        rh = cfg.max_speed_horizontal * cfg.slot_duration * self.reach * (1.0 - 1e-3)
        rv = cfg.max_speed_vertical * cfg.slot_duration * self.reach * (1.0 - 1e-3)
        return reachable_centre(nominal, positions - assigned, rh, rv, lo, hi)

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
        rho = max(
            float(np.max(np.linalg.norm(move[:, :2], axis=-1)))
            / (cfg.max_speed_horizontal * cfg.slot_duration * self.reach),
            float(np.max(np.abs(move[:, 2]))) / (cfg.max_speed_vertical * cfg.slot_duration * self.reach),
            1e-12,
        )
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


__all__ = ["CausalController", "min_power_speed", "path_min_distances"]
