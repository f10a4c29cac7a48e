"""A causal controller that places a robust zero on every eavesdropper at once: pattern multiplication of
end-fire pairs.

With K = 2^p UAVs at the offsets ``sum_i b_i(k) v_i`` (``b_i(k)`` the bits of k) and equal weights, the array
factor towards a direction ``u`` (the beam steered at the BS, ``u_B``) factorises as
``prod_i (1 + e^{j c_p v_i . (u - u_B)})``: each of the p pair vectors ``v_i`` contributes its own zero, where
``c_p v_i . (u - u_B)`` is an odd multiple of pi.  :class:`MultiNullController` gives each factor to an
eavesdropper (round robin from the strongest channel, so with E = 2 and K = 8 the strongest gets a double
zero, with E = 3 each one a simple zero) and points ``v_i`` at her (end-fire: ``v_i = d_i u_E``, so the zero
is stationary in her direction and survives her move within the slot to first order), with ``d_i`` an odd
multiple of ``pi / (c_p (1 - cos gamma_i))`` (:func:`swarm_env.controllers.strong.endfire_spacing`). The
multiples are chosen, among the first few above ``(D_min + spacing_margin) 2^j``, so that every two UAVs stay
at least ``spacing_margin / 2`` more than D_min apart and the formation fits the area with the shortest extent; a factor whose eavesdropper is too close to
the BS direction for any spacing to fit keeps the shortest one (no zero there).  Every weight is 1 (full
power and directivity).  The formation hovers at the anchor nearest the corner ``(x_max, y_max)`` at the
swarm's altitude, as the end-fire demonstrator's does.

It reads only the UAV positions and the eavesdroppers' current positions (never ``next_eve_position()``);
memoryless and deterministic.  Velocity mode.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from swarm_env import physics
from swarm_env.config import SwarmConfig
from swarm_env.controllers.strong import endfire_spacing
from swarm_env.links import expected_directivity, phase_error_variance


class MultiNullController:
    """``act(positions (K, 3) m, eve_positions (E, 3) | (3,) m) -> (K, 4)`` velocity-mode action (module docstring).

    config: the scenario (K a power of 2).  margin: m kept from the area's faces.  spacing_margin: m above
    D_min of the shortest spacing (any two UAVs stay at least half of it above D_min).
    error_aware: with ``config``'s position or phase errors, choose where the formation hovers by the expected
    secrecy rate the errors leave (:meth:`expected_secrecy`) on a ``grid``-point grid of the area per axis,
    instead of the corner with the best BS channel.  multiples: how many odd multiples of each factor's zeroing spacing are tried
    above each of ``(D_min + spacing_margin) 2^j``, j < log2 K.
    """

    def __init__(
        self,
        config: SwarmConfig,
        margin: float = 1.0,
        spacing_margin: float = 1.0,
        multiples: int = 2,
        error_aware: bool = False,
        grid: int = 9,
    ) -> None:
        if not isinstance(config, SwarmConfig):
            raise ValueError(f"config must be a SwarmConfig, got {type(config).__name__}")
        k = config.num_uavs
        if k < 2 or k & (k - 1):
            raise ValueError(f"MultiNullController needs K a power of 2 (pattern multiplication), got num_uavs={k}")
        for name, value in (("margin", margin), ("spacing_margin", spacing_margin)):
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ValueError(f"MultiNullController.{name} must be a finite number >= 0, got {value!r}")
        if isinstance(multiples, bool) or not isinstance(multiples, int) or multiples < 1:
            raise ValueError(f"MultiNullController.multiples must be an integer >= 1, got {multiples!r}")
        if not isinstance(error_aware, bool):
            raise ValueError(f"MultiNullController.error_aware must be true or false, got {error_aware!r}")
        if isinstance(grid, bool) or not isinstance(grid, int) or grid < 2:
            raise ValueError(f"MultiNullController.grid must be an integer >= 2, got {grid!r}")
        self.error_aware, self.grid = error_aware, grid
        self.cfg = config.replace(action_mode="velocity")
        self.margin, self.spacing_margin, self.multiples = float(margin), float(spacing_margin), multiples
        self.factors = k.bit_length() - 1
        self.bits = np.array([[(j >> i) & 1 for i in range(self.factors)] for j in range(k)], dtype=np.float64)
        # Every nonzero difference of two UAVs' bit vectors, up to sign: the pair distances are |c . V|.
        combos = np.array(list(itertools.product((-1, 0, 1), repeat=self.factors)), dtype=np.float64)
        self.differences = combos[[tuple(c) > tuple(-c) for c in combos]]
        low, high = config.uav_bounds
        self.low, self.high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
        self.bs = np.asarray(config.bs_position, dtype=np.float64)
        self.scale = np.array([config.max_speed_horizontal] * 2 + [config.max_speed_vertical])
        self.stats = {"slots": 0, "unzeroed_factors": 0}

    def reset(self, seed: int | None = None) -> None:
        """Memoryless: only the counters restart."""
        self.stats = {"slots": 0, "unzeroed_factors": 0}

    def assignment(self, centre: np.ndarray, eves: np.ndarray) -> list[int]:
        """Which eavesdropper of ``eves (E, 3)`` each factor zeros: round robin over them, strongest channel
        from ``centre (3,)`` m first."""
        gains = physics.channel_gain(np.broadcast_to(centre, eves.shape), eves, self.cfg)
        order = [int(e) for e in np.argsort(-gains)]
        return [order[i % len(order)] for i in range(self.factors)]

    def formation(self, centre: np.ndarray, eves: np.ndarray) -> tuple[np.ndarray, int]:
        """``(offsets (K, 3) m from the array centre, factors without a zero)`` for the eavesdroppers at ``eves
        (E, 3)`` m seen from ``centre (3,)`` m."""
        cfg = self.cfg
        floor = cfg.min_separation + self.spacing_margin
        # The spacings start at floor * 2^j; their odd-multiple roundings may bring two UAVs closer than floor
        # (a binary sum of three rounded spacings), never closer than this.
        apart = cfg.min_separation + 0.5 * self.spacing_margin
        room = float(np.min(self.high - self.low - 2.0 * self.margin))
        u_b = physics.unit_vector(self.bs - centre)
        directions, options, unzeroed = [], [], 0
        for e in self.assignment(centre, eves):
            u_e = physics.unit_vector(eves[e] - centre)
            alpha = cfg.phase_constant * (1.0 - float(np.dot(u_e, u_b)))
            # the zeroing spacings near floor * 2^j (a binary line, as the Thue-Morse one, when every factor
            # has the same eavesdropper), the next ones above each
            unit = math.pi / max(alpha, 1e-12)
            spacings = []
            for j in range(self.factors):
                first, zeros = endfire_spacing(alpha, floor * 2**j, room)
                if zeros:
                    spacings += [first + 2 * n * unit for n in range(self.multiples) if first + 2 * n * unit <= room]
            if not spacings:
                spacings = [floor * 2**j for j in range(self.factors)]
            unzeroed += not endfire_spacing(alpha, floor, room)[1]
            directions.append(u_e)
            options.append(spacings)
        choices = np.array(list(itertools.product(*options)))  # (M, p): every combination of the spacings
        vectors = choices[:, :, None] * np.array(directions)[None]  # (M, p, 3)
        gaps = np.linalg.norm(np.einsum("dp,mpx->mdx", self.differences, vectors), axis=-1).min(axis=-1)
        offsets = np.einsum("kp,mpx->mkx", self.bits, vectors)
        offsets -= offsets.mean(axis=1, keepdims=True)
        extent = (offsets.max(axis=1) - offsets.min(axis=1)).max(axis=-1)
        ok = (gaps >= apart) & (extent <= room)
        best = offsets[int(np.argmin(np.where(ok, extent, np.inf)))] if ok.any() else None
        if best is None:  # no combination keeps them apart inside the area: a line along the first factor
            line = (np.arange(len(self.bits)) - (len(self.bits) - 1) / 2.0) * floor
            best = line[:, None] * directions[0][None, :]
            unzeroed = self.factors
        return best, unzeroed

    def expected_secrecy(self, centres: np.ndarray, eves: np.ndarray) -> np.ndarray:
        """``(N,)`` bps/Hz: the secrecy rate expected of the formation hovering at ``centres (N, 3)`` m under the
        config's errors, every weight 1 and a nominal zero on every eavesdropper of ``eves (E, 3)`` m.

        With independent Gaussian phase errors of variance ``s^2`` (:func:`swarm_env.links.phase_error_variance`;
        a position error's phase is ``c_p e . u`` towards any direction u, the same variance), the field's
        expected power towards u is ``|AF(u)|^2 e^{-s^2} + K (1 - e^{-s^2})``: the BS keeps
        ``K^2 e^{-s^2} + K (1 - e^{-s^2})``, and a nominal zero leaks ``K (1 - e^{-s^2})`` whatever the
        formation, so the place is what is left to choose: the BS channel against the eavesdroppers'
        (``strongest``: the loudest one; ``colluding``: their sum).  Each rate is taken at its expected gain
        (the uncoupled radiated power, as :func:`swarm_env.links.expected_secrecy_rate_upper_bound`)."""
        cfg = self.cfg
        k = cfg.num_uavs
        coherent = math.exp(-phase_error_variance(cfg))
        snr = cfg.max_transmit_power * k / cfg.noise_power
        g_bs = physics.channel_gain(centres, np.broadcast_to(self.bs, centres.shape), cfg)
        g_e = physics.channel_gain(centres[:, None, :], eves[None, :, :], cfg)  # (N, E)
        leak = g_e.sum(-1) if cfg.eavesdropper_combining == "colluding" else g_e.max(-1)
        r_bs = np.log2(1.0 + snr * g_bs * expected_directivity(k, cfg))
        r_eve = np.log2(1.0 + snr * leak * (1.0 - coherent))
        return np.maximum(r_bs - r_eve, 0.0)

    def anchor(self, now: np.ndarray, eves: np.ndarray) -> np.ndarray:
        """``(3,)`` m: where the formation hovers: the corner ``(x_max, y_max)`` at the swarm's altitude ``now[2]``
        or, error-aware under errors, the best place of the area by :meth:`expected_secrecy`."""
        if not self.error_aware or phase_error_variance(self.cfg) == 0.0:
            return np.array([self.high[0], self.high[1], now[2]])
        axes = [np.linspace(lo + self.margin, hi - self.margin, self.grid) for lo, hi in zip(self.low, self.high)]
        centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        return centres[int(np.argmax(self.expected_secrecy(centres, eves)))]

    def act(self, positions: np.ndarray, eve_positions: np.ndarray) -> np.ndarray:
        """The slot's velocity-mode action ``(K, 4)`` float32: every UAV flies to its place of the formation
        around the anchor (at most the speed limit this slot), every weight 1."""
        k = self.cfg.num_uavs
        positions = np.asarray(positions, dtype=np.float64)
        eves = np.atleast_2d(np.asarray(eve_positions, dtype=np.float64))
        if positions.shape != (k, 3) or not np.all(np.isfinite(positions)):
            raise ValueError(
                f"MultiNullController.act: positions must be finite with shape ({k}, 3), got {positions!r}"
            )
        if eves.shape[-1] != 3 or not np.all(np.isfinite(eves)):
            raise ValueError(f"MultiNullController.act: eve_positions must be finite (E, 3) m, got {eve_positions!r}")
        now = positions.mean(axis=0)
        anchor = self.anchor(now, eves)
        centre = np.clip(anchor, self.low + self.margin, self.high - self.margin)
        for _ in range(3):  # the directions depend on the centre, the centre on the formation's extent
            offsets, unzeroed = self.formation(centre, eves)
            centre = np.clip(
                anchor, self.low + self.margin - offsets.min(axis=0), self.high - self.margin - offsets.max(axis=0)
            )
        self.stats["slots"] += 1
        self.stats["unzeroed_factors"] += unzeroed
        velocity = (centre + offsets - positions) / self.cfg.slot_duration
        action = np.concatenate([np.clip(velocity / self.scale, -1.0, 1.0), np.ones((k, 1))], axis=-1)
        return action.astype(np.float32)


__all__ = ["MultiNullController"]
