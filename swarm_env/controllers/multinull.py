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
the BS direction for any spacing to fit gives up the fewest zeros (``unzeroable``).  Every weight is 1 (full
power and directivity).  The formation hovers at the anchor nearest the corner ``(x_max, y_max)`` under the
ceiling, where the BS channel is best, or (``cruise_speed``) shuttles from there at the rotor's cheapest speed,
as the causal controller flies; from the random start it assembles, as the causal controller does, around the
centre nearest that anchor from which every UAV reaches its place in one slot (round the minimax centre where
none does).  On 5 validation episodes (seeds 2_500_000_000 + i, K = 8) hovering gave 8.807 / 8.452 / 7.130
bps/Hz at 1351 / 1346 / 1343 J per slot for E = 1 / 2 / 3, cruising at 10.1 m/s 8.761 / 8.405 / 7.002 at 1048 /
1032 / 1030 J; before the ceiling and the reachable assembly (``altitude="current"``, ``assembly="direct"``,
``unzeroable="shortest"``, the settings :class:`~swarm_env.controllers.multinull_demonstrator.ENullDemonstrator`
keeps) hovering gave 8.675 / 8.295 / 6.814.

It reads only the UAV positions and the eavesdroppers' current positions (never ``next_eve_position()``);
memoryless and deterministic.  Velocity mode; :class:`swarm_env.controllers.multinull_demonstrator.ENullDemonstrator`
is its formation-mode demonstrator for imitation learners.  Under ``propagation="spherical"`` it refines every plan to zero the exact
field at each eavesdropper from a compact formation (one eavesdropper: each UAV slid along the end-fire line,
:meth:`MultiNullController.exact_line`; several: :meth:`MultiNullController.refine_near_field`); its move is
scaled back where it would end a slot with two UAVs closer than D_min + 1 cm.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from swarm_env import physics
from swarm_env.config import SwarmConfig
from swarm_env.controllers.flight import _minimax_centre, min_power_speed, reachable_centre
from swarm_env.controllers.formations import line_factors
from swarm_env.controllers.strong import endfire_spacing
from swarm_env.links import expected_directivity, phase_error_variance
from swarm_env.phase_snap import eavesdropper_copies
from swarm_env.propagation import received_field, sync_phases
from swarm_env.slot import phase_channels, velocity_move

ASSIGNMENTS = ("strongest", "fixed")
ALTITUDES = ("ceiling", "current")
ASSEMBLIES = ("reachable", "direct")
UNZEROABLE = ("fewest", "shortest")
SPACING_RULES = ("zeroing", "constant")
#: Gauss-Newton steps of the near-field refinement (:meth:`MultiNullController.refine_near_field`).
NEAR_FIELD_STEPS = 3


class MultiNullController:
    """``act(positions (K, 3) m, eve_positions (E, 3) | (3,) m) -> (K, 4)`` velocity-mode action (module docstring).

    config: the scenario (any K >= 2: K = 2^p as pairs, otherwise the mixed-radix chain).  margin: m kept from the area's faces.  spacing_margin: m above
    D_min of the shortest spacing (any two UAVs stay at least half of it above D_min).
    error_aware: with ``config``'s position or phase errors, choose where the formation hovers by the expected
    secrecy rate the errors leave (:meth:`expected_secrecy`) on a ``grid``-point grid of the area per axis,
    instead of the corner with the best BS channel.  travel_cost: bps/Hz per m of the error-aware placement: the
    place maximises the expected secrecy less ``travel_cost`` times its distance from the swarm's centre, so it
    moves to another grid point only for a gain worth the flight (0: the best place wherever the swarm is; at 1 cm
    the best corner flips 38 m and back as she walks, which a clone cannot follow).  multiples: how many odd
    multiples of each factor's zeroing spacing are tried above each of ``(D_min + spacing_margin) 2^j``, j < log2 K.  assignment: which eavesdropper each factor
    zeros, ``"strongest"`` (round robin from the strongest channel: the strongest gets the spare factors) or
    ``"fixed"`` (factor i zeros eavesdropper ``i mod E`` in the env's order: the formation never rearranges when
    their channels swap order, so the action is a smoother function of what a policy observes).
    cruise_speed: m/s of the formation's centre while it holds its zeros (0: it hovers at the anchor; None:
    :func:`swarm_env.controllers.flight.min_power_speed`, the rotor's cheapest speed): it flies back and forth
    between the anchor and the point ``cruise_speed * delta_t`` back along x from it (towards the area's
    inside), memoryless: from wherever the centre is nearer the anchor it flies to the far point, otherwise to
    the anchor (level flight costs less than hovering up to about twice that speed).
    phase_lock: each pair vector is nudged (by about half a turn at most along the other eavesdroppers'
    ``u_E - u_B``, ``_locked``) so that every UAV's phase at each eavesdropper a formation-mode phase channel
    refers to (the first, or each with ``formation_phases='every'``) is the pattern of her own factors, ``pi``
    times the parity of those bits: the phase channels then carry constant labels (:class:`~swarm_env.controllers.multinull_demonstrator.ENullDemonstrator`)
    and the env's phase snap holds those zeros.
    altitude: ``"ceiling"`` (the anchor under the area's ceiling) or ``"current"`` (at the swarm's altitude).
    assembly: ``"reachable"`` (:meth:`reachable`: where the planned formation is out of one slot's reach, the
    nearest centre in reach) or ``"direct"`` (every UAV flies towards its place at the speed limits).
    unzeroable: where not every factor's end-fire zero fits (her direction near the BS's; K = 2^p), ``"fewest"``
    gives up the fewest zeros (the combinations of the spacings include each factor's shortest one, which zeros
    nothing, at a cost above any length), and a factor with no end-fire zero that fits the area points its pair
    along ``u_E - u_B`` at an odd multiple of ``pi / (c_p |u_E - u_B|)`` (a zero, not stationary in her
    direction); ``"shortest"`` keeps the shortest spacings of such a factor and, where no combination fits, a
    uniform line with no zero.
    hold: keep the current formation's odd multiples while they fit (:meth:`formation`): the
    formation then changes continuously with the eavesdroppers' angles, stepping only where a spacing leaves
    its range, instead of at every change of the shortest multiple.
    """

    def __init__(
        self,
        config: SwarmConfig,
        margin: float = 1.0,
        spacing_margin: float | None = None,
        multiples: int = 2,
        error_aware: bool = False,
        grid: int = 9,
        travel_cost: float = 0.0,
        assignment: str = "strongest",
        cruise_speed: float | None = 0.0,
        phase_lock: bool = False,
        hold: bool = False,
        nudge_cost: float = 0.0,
        spacing: str = "zeroing",
        near_field: bool | None = None,
        altitude: str = "ceiling",
        assembly: str = "reachable",
        unzeroable: str = "fewest",
    ) -> None:
        if not isinstance(config, SwarmConfig):
            raise ValueError(f"config must be a SwarmConfig, got {type(config).__name__}")
        if altitude not in ALTITUDES:
            raise ValueError(f"MultiNullController.altitude must be one of {ALTITUDES}, got {altitude!r}")
        if assembly not in ASSEMBLIES:
            raise ValueError(f"MultiNullController.assembly must be one of {ASSEMBLIES}, got {assembly!r}")
        if unzeroable not in UNZEROABLE:
            raise ValueError(f"MultiNullController.unzeroable must be one of {UNZEROABLE}, got {unzeroable!r}")
        self.altitude, self.assembly, self.unzeroable = altitude, assembly, unzeroable
        k = config.num_uavs
        if k < 2:
            raise ValueError(f"MultiNullController needs K >= 2 UAVs (pattern multiplication), got num_uavs={k}")
        if spacing_margin is None:  # spherical waves favour compact formations (their zeros move less with her)
            spacing_margin = 0.2 if config.propagation == "spherical" else 1.0
        for name, value in (("margin", margin), ("spacing_margin", spacing_margin), ("travel_cost", travel_cost)):
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ValueError(f"MultiNullController.{name} must be a finite number >= 0, got {value!r}")
        if isinstance(multiples, bool) or not isinstance(multiples, int) or multiples < 1:
            raise ValueError(f"MultiNullController.multiples must be an integer >= 1, got {multiples!r}")
        if not isinstance(error_aware, bool):
            raise ValueError(f"MultiNullController.error_aware must be true or false, got {error_aware!r}")
        if isinstance(grid, bool) or not isinstance(grid, int) or grid < 2:
            raise ValueError(f"MultiNullController.grid must be an integer >= 2, got {grid!r}")
        if assignment not in ASSIGNMENTS:
            raise ValueError(f"MultiNullController.assignment must be one of {ASSIGNMENTS}, got {assignment!r}")
        self.error_aware, self.grid, self.assignment_rule = error_aware, grid, assignment
        self.travel_cost = float(travel_cost)
        speed = min_power_speed(config) if cruise_speed is None else cruise_speed
        if (
            isinstance(speed, bool)
            or not isinstance(speed, (int, float))
            or not 0.0 <= speed <= config.max_speed_horizontal
        ):
            raise ValueError(
                f"MultiNullController.cruise_speed must be None or a number in [0, {config.max_speed_horizontal}] "
                f"m/s, got {cruise_speed!r}"
            )
        self.cruise_speed = float(speed)
        if not isinstance(phase_lock, bool):
            raise ValueError(f"MultiNullController.phase_lock must be true or false, got {phase_lock!r}")
        self.phase_lock = phase_lock
        if not isinstance(hold, bool):
            raise ValueError(f"MultiNullController.hold must be true or false, got {hold!r}")
        self.hold = hold
        if isinstance(nudge_cost, bool) or not isinstance(nudge_cost, (int, float)) or not nudge_cost >= 0:
            raise ValueError(f"MultiNullController.nudge_cost must be a number >= 0, got {nudge_cost!r}")
        self.nudge_cost = float(nudge_cost)
        if spacing not in SPACING_RULES:
            raise ValueError(f"MultiNullController.spacing must be one of {SPACING_RULES}, got {spacing!r}")
        self.spacing_rule = spacing
        if near_field is None:
            near_field = config.propagation == "spherical"
        if not isinstance(near_field, bool):
            raise ValueError(f"MultiNullController.near_field must be None, true or false, got {near_field!r}")
        self.near_field = near_field
        self.cfg = config.replace(action_mode="velocity")
        self.margin, self.spacing_margin, self.multiples = float(margin), float(spacing_margin), multiples
        # K = 2^p: p pairs (the bits of k); otherwise the mixed-radix chain of line_factors (odd factors first),
        # each an f-element uniform factor with a simple zero, UAV k at the digits of k in that radix.
        self.radices = line_factors(k)
        self.binary = not k & (k - 1)
        digits, rest = [], np.arange(k)
        for f in self.radices:
            digits.append(rest % f)
            rest = rest // f
        self.digits = np.stack(digits, axis=-1)  # (K, n)
        self.factors = len(self.radices)
        self.bits = self.digits.astype(np.float64)  # K = 2^p: the bits of k
        # Every nonzero difference of two UAVs' bit vectors, up to sign: the pair distances are |c . V|.
        combos = np.array(list(itertools.product((-1, 0, 1), repeat=self.factors)), dtype=np.float64)
        self.differences = combos[[tuple(c) > tuple(-c) for c in combos]]
        low, high = config.uav_bounds
        self.low, self.high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
        self.bs = np.asarray(config.bs_position, dtype=np.float64)
        self.scale = np.array([config.max_speed_horizontal] * 2 + [config.max_speed_vertical])
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Memoryless: only the counters restart."""
        self.stats = {"slots": 0, "unzeroed_factors": 0, "collision_holds": 0}

    def assignment(self, centre: np.ndarray, eves: np.ndarray) -> list[int]:
        """Which eavesdropper of ``eves (E, 3)`` each factor zeros: round robin over them, strongest channel
        from ``centre (3,)`` m first; with ``assignment="fixed"``, factor i zeros eavesdropper ``i mod E``."""
        if self.assignment_rule == "fixed":
            return [i % len(eves) for i in range(self.factors)]
        gains = physics.channel_gain(np.broadcast_to(centre, eves.shape), eves, self.cfg)
        order = [int(e) for e in np.argsort(-gains)]
        return [order[i % len(order)] for i in range(self.factors)]

    def formation(
        self, centre: np.ndarray, eves: np.ndarray, current: np.ndarray | None = None
    ) -> tuple[np.ndarray, int]:
        """``(offsets (K, 3) m from the array centre, factors without a zero)`` for the eavesdroppers at ``eves
        (E, 3)`` m seen from ``centre (3,)`` m.  ``current (K, 3)`` m: the UAVs' offsets from their centroid now;
        with ``hold`` and a current formation that is one of these lattices (to 25 cm rms), the choice keeps its
        odd multiples where they still fit (the nearest formation, not the shortest)."""
        if not self.binary:
            return self._mixed_radix_formation(centre, eves)
        return self._binary_formation(centre, eves, current)

    def _mixed_radix_formation(self, centre: np.ndarray, eves: np.ndarray) -> tuple[np.ndarray, int]:
        """:meth:`formation` for K with odd factors: factor i (of f_i elements, chain order of
        :func:`~swarm_env.controllers.formations.line_factors`) along its eavesdropper's direction at a spacing
        ``m 2 pi / (f_i alpha)``, m not a multiple of f_i (a simple zero), the smallest of ``multiples`` such m
        above the chain's floor (``sum_{j<i} (f_j - 1) g_j + D_min + spacing_margin``, super-increasing); the
        shortest combination that keeps every two UAVs ``D_min + spacing_margin / 2`` apart and fits the area."""
        cfg = self.cfg
        floor = cfg.min_separation + self.spacing_margin
        apart = cfg.min_separation + 0.5 * self.spacing_margin
        room = float(np.min(self.high - self.low - 2.0 * self.margin))
        u_b = physics.unit_vector(self.bs - centre)
        options, unzeroed, span, directions = [], 0, 0.0, []
        for i, e in enumerate(self.assignment(centre, eves)):
            f = self.radices[i]
            gap = span + floor
            u_e = physics.unit_vector(eves[e] - centre)
            alpha = cfg.phase_constant * (1.0 - float(np.dot(u_e, u_b)))
            unit = 2.0 * math.pi / (f * max(alpha, 1e-12))
            m, spacings = max(1, math.ceil(gap / unit - 1e-12)), []
            while len(spacings) < self.multiples and m * unit * (f - 1) <= room:
                if m % f:
                    spacings.append(m * unit)
                m += 1
            if not spacings:
                spacings, unzeroed = [gap], unzeroed + 1
            directions.append(u_e)
            options.append([np.arange(f)[:, None] * d * u_e[None, :] for d in spacings])
            span += (f - 1) * gap
        best, best_extent = None, np.inf
        for combo in itertools.product(*options):
            offsets = sum(option[self.digits[:, i]] for i, option in enumerate(combo))
            offsets = offsets - offsets.mean(axis=0)
            extent = float((offsets.max(axis=0) - offsets.min(axis=0)).max())
            gaps = physics.pairwise_distances(offsets) + np.eye(len(offsets)) * 1e9
            if gaps.min() >= apart and extent <= room and extent < best_extent:
                best, best_extent = offsets, extent
        if best is None:  # no combination keeps them apart inside the area: a line along the first factor
            line = (np.arange(len(self.digits)) - (len(self.digits) - 1) / 2.0) * floor
            best, unzeroed = line[:, None] * directions[0][None, :], self.factors
        return best, unzeroed

    def _binary_formation(
        self, centre: np.ndarray, eves: np.ndarray, current: np.ndarray | None = None
    ) -> tuple[np.ndarray, int]:
        """:meth:`formation` for K = 2^p: the pair lattice of the module docstring."""
        cfg = self.cfg
        floor = cfg.min_separation + self.spacing_margin
        # The spacings start at floor * 2^j; their odd-multiple roundings may bring two UAVs closer than floor
        # (a binary sum of three rounded spacings), never closer than this.
        apart = cfg.min_separation + 0.5 * self.spacing_margin
        room = float(np.min(self.high - self.low - 2.0 * self.margin))
        u_b = physics.unit_vector(self.bs - centre)
        # The gradients u_E - u_B of the eavesdroppers the formation mode's phase channels refer to: the first one,
        # or each of them with formation_phases='every'.
        gradients = physics.unit_vector(eves - centre) - u_b
        referred = range(len(eves)) if phase_channels(cfg) > 1 else range(1)
        held = None
        if self.hold and current is not None:
            basis = self.bits - self.bits.mean(axis=0)
            now = current - current.mean(axis=0)
            fit = np.linalg.lstsq(basis, now, rcond=None)[0]  # (p, 3): the current pair vectors
            if np.sqrt(np.mean((basis @ fit - now) ** 2)) < 0.25:
                held = fit
        directions, options, nudges, lost, unzeroed = [], [], [], [], 0
        for i, e in enumerate(self.assignment(centre, eves)):
            u_e = physics.unit_vector(eves[e] - centre)
            if self.spacing_rule == "constant":  # factor i at floor 2^i: super-increasing, so any two UAVs stay
                directions.append(u_e)  # floor apart; the env's phase snap makes the zeros
                options.append([floor * 2**i * u_e])
                nudges.append([0.0])
                lost.append([0])
                continue
            spacings, unit = self._zeroing_spacings(cfg.phase_constant * (1.0 - float(np.dot(u_e, u_b))), floor, room)
            if not spacings and self.unzeroable == "fewest":  # no end-fire zero fits: a zero along u_E - u_B
                g_norm = float(np.linalg.norm(gradients[e]))
                spacings, unit = self._zeroing_spacings(cfg.phase_constant * g_norm, floor, room)
                u_e = gradients[e] / max(g_norm, 1e-12)
            flags = [0] * len(spacings)  # 1: a spacing that gives up this factor's zero
            if not spacings:
                spacings, flags = [floor * 2**j for j in range(self.factors)], [0] * self.factors
                unzeroed += 1
            elif self.unzeroable == "fewest":  # a factor may give up its zero where no combination fits
                spacings, flags = spacings + [floor * 2**j for j in range(self.factors)], flags + [1] * self.factors
            if held is not None:  # the odd multiple nearest the current pair's spacing, where it still fits
                near = (2 * max(round((float(np.dot(held[i], u_e)) / unit - 1.0) / 2.0), 0) + 1) * unit
                if floor <= near <= room and all(abs(near - d) > 1e-9 for d in spacings):
                    spacings, flags = spacings + [near], flags + [0]
            directions.append(u_e)
            vectors_e = [d * u_e for d in spacings]
            if self.phase_lock:
                others = gradients[[f for f in referred if f != e]]
                vectors_e = [self._locked(d, u_e, gradients[e], others) for d in spacings]
            options.append(vectors_e)
            nudges.append([float(np.linalg.norm(v - d * u_e)) for v, d in zip(vectors_e, spacings)])
            lost.append(flags)
        best = self._shortest(options, nudges, lost, apart, room, held, current, give_up=False)
        if best is None and self.unzeroable == "fewest":  # every zero that fits before any length
            best = self._shortest(options, nudges, lost, apart, room, held, current, give_up=True)
        if best is not None:
            best, given_up = best
            unzeroed += given_up
        if best is None:  # no combination keeps them apart inside the area: a line along the first factor
            line = (np.arange(len(self.bits)) - (len(self.bits) - 1) / 2.0) * floor
            best = line[:, None] * directions[0][None, :]
            unzeroed = self.factors
        return best, unzeroed

    def _zeroing_spacings(self, alpha: float, floor: float, room: float) -> tuple[list[float], float]:
        """``(spacings m, pi / alpha m)``: for a pair whose phase grows ``alpha`` rad per m along its direction, the
        zeroing spacings (odd multiples of ``pi / alpha``, :func:`~swarm_env.controllers.strong.endfire_spacing`)
        from the first above each ``floor 2^j`` (a binary line, as the Thue-Morse one, when every factor has the
        same eavesdropper), :attr:`multiples` of them, those within ``room`` m."""
        unit = math.pi / max(alpha, 1e-12)
        spacings = []
        for j in range(self.factors):
            first, zeros = endfire_spacing(alpha, floor * 2**j, room)
            if zeros:
                spacings += [first + 2 * n * unit for n in range(self.multiples) if first + 2 * n * unit <= room]
        return spacings, unit

    def _shortest(self, options, nudges, lost, apart, room, held, current, give_up: bool):
        """``(offsets (K, 3) m, zeros given up)`` of the best combination of the factors' pair vectors
        ``options`` (the shortest extent, or the nearest to ``current`` where ``held``, plus the locks' ``nudges``;
        without ``give_up`` only the spacings that keep their factor's zero, ``lost`` 0), or None where none keeps
        every two UAVs ``apart`` inside ``room``."""
        keep = [[n for n, flag in enumerate(flags) if give_up or not flag] for flags in lost]
        if any(not k for k in keep):
            return None

        def pick(rows):
            return [[row[n] for n in k] for row, k in zip(rows, keep)]

        vectors = np.array(list(itertools.product(*pick(options))))  # (M, p, 3): every combination of the spacings
        nudge = np.array(list(itertools.product(*pick(nudges)))).sum(axis=-1)  # (M,) m: the locks' corrections
        given_up = np.array(list(itertools.product(*pick(lost)))).sum(axis=-1)  # (M,) zeros given up to fit
        gaps = np.linalg.norm(np.einsum("dp,mpx->mdx", self.differences, vectors), axis=-1).min(axis=-1)
        offsets = np.einsum("kp,mpx->mkx", self.bits, vectors)
        offsets -= offsets.mean(axis=1, keepdims=True)
        extent = (offsets.max(axis=1) - offsets.min(axis=1)).max(axis=-1)
        ok = (gaps >= apart) & (extent <= room)
        if not ok.any():
            return None
        cost = extent if held is None else np.sum((offsets - (current - current.mean(axis=0))) ** 2, axis=(1, 2))
        chosen = int(np.argmin(np.where(ok, cost + self.nudge_cost * nudge + 1e9 * given_up, np.inf)))
        return offsets[chosen], int(given_up[chosen])

    def _locked(self, spacing: float, u_e: np.ndarray, g_e: np.ndarray, others: np.ndarray) -> np.ndarray:
        """``(3,)`` m: the pair vector ``d u_e + sum_f eps_f g_f`` nearest the end-fire one ``spacing u_e`` that
        keeps its zero on its eavesdropper (``c_p v . g_e``, ``g_e = u_e - u_B``, the same odd multiple of pi) and
        adds a whole number of turns (the nearest) at each of the ``others (F, 3)`` (their ``g_f``), so the
        formation's phases there are the patterns of their own factors alone: each correction is at most about
        half a turn (``lambda / (2 |g_f|)``, 3-6 cm), which leaves the zero stationary to first order but for it.
        The whole numbers cannot be held from slot to slot (a pair of 2 m turns by about a radian at her as she
        moves 5 m), so a correction steps by a turn where it passes half of one.  A degenerate geometry (the
        gradients dependent) keeps the end-fire vector."""
        if len(others) == 0:
            return spacing * u_e
        cp = self.cfg.phase_constant
        basis = np.vstack([u_e, others])  # (1 + F, 3): the directions v is built from
        rows = np.vstack([g_e, others])  # the gradients whose phases are fixed
        system = rows @ basis.T
        if abs(np.linalg.det(system)) < 1e-9:
            return spacing * u_e
        end_fire = spacing * u_e
        turns = np.round(cp * (others @ end_fire) / (2.0 * math.pi))
        target = np.concatenate([[float(g_e @ end_fire)], 2.0 * math.pi * turns / cp])
        return np.linalg.solve(system, target) @ basis

    def near_field_fields(self, positions: np.ndarray, eves: np.ndarray) -> np.ndarray:
        """``(..., E)`` complex: the field ``F / K`` at ``eves (E, 3)`` m of the swarm at ``positions (..., K, 3)`` m,
        every weight 1, in the config's propagation model (spherical: each UAV's exact path and amplitude,
        :func:`swarm_env.propagation.received_field`, the sync phases compensating the exact paths to the BS)."""
        pos = np.asarray(positions, dtype=np.float64)[..., None, :, :]  # (..., 1, K, 3)
        k = pos.shape[-2]
        psi = sync_phases(pos, self.cfg)
        centre = pos.mean(axis=-2)
        return received_field(centre, pos, np.ones(k), psi, eves, self.cfg) / k

    def reachable(
        self,
        positions: np.ndarray,
        centre: np.ndarray,
        offsets: np.ndarray,
        unzeroed: int,
        eves: np.ndarray,
        current: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, int]:
        """``(centre, offsets, unzeroed)``: the plan, or where its formation is out of one slot's reach of
        ``positions (K, 3)`` m (after the random start), the same formation around the centre nearest ``centre``
        from which every UAV reaches its place this slot (the intersection of the discs of the horizontal reach
        around ``positions - offsets``, the vertical interval and the area, as the causal controller assembles),
        replanned there; the plan unchanged where no such centre exists (the swarm flies towards it and the
        next slots finish the assembly)."""
        cfg = self.cfg
        reach_h = cfg.max_speed_horizontal * cfg.slot_duration * (1.0 - 1e-3)
        reach_v = cfg.max_speed_vertical * cfg.slot_duration * (1.0 - 1e-3)
        for _ in range(2):  # the formation's directions depend on its centre
            q = positions - offsets  # the centres from which each UAV's place is
            move = centre - q
            if np.all(np.hypot(move[:, 0], move[:, 1]) <= reach_h) and np.all(np.abs(move[:, 2]) <= reach_v):
                break
            lo = self.low + self.margin - offsets.min(axis=0)
            hi = self.high - self.margin - offsets.max(axis=0)
            reached = reachable_centre(centre, q, reach_h, reach_v, lo, hi)
            if reached is None:  # out of reach: gather round the minimax centre, in reach next slot
                gather = np.append(_minimax_centre(q[:, :2]), 0.5 * (q[:, 2].min() + q[:, 2].max()))
                return self.place(np.clip(gather, lo, hi), eves, current)
            centre, offsets, unzeroed = self.place(reached, eves, current)
        return centre, offsets, unzeroed

    @staticmethod
    def _on_line(targets: np.ndarray, eves: np.ndarray) -> bool:
        """Whether ``targets (K, 3)`` m are an end-fire line on the one eavesdropper of ``eves (E, 3)`` m (every
        factor on her, its direction the centre's to her up to the last re-centring)."""
        if len(eves) != 1:
            return False
        axis = np.linalg.svd(targets - targets.mean(axis=0))[2][0]
        return abs(float(axis @ physics.unit_vector(eves[0] - targets.mean(axis=0)))) > 0.99

    def exact_line(self, targets: np.ndarray, eve: np.ndarray, steps: int = 4) -> np.ndarray:
        """``(K, 3)`` m: the end-fire line ``targets`` (every factor zeroing the one eavesdropper at ``eve (3,)`` m)
        with each UAV slid along the line through her to the place where its exact phase at her,
        ``c_p ((d_B - d_B(c)) - (d_E - d_E(c)))``, is the far-field design's ``c_p s (1 - u_E . u_B)`` (``s`` its
        offset along ``u_E`` from the centre ``c``).  On that line ``d_E = d_E(c) - s`` exactly, so only the BS
        path's curvature (about ``s^2 sin^2 gamma / (2 d_B)``, two thirds of a radian at 4 m) is solved out, by
        Newton's method on the monotone ``s -> d_B(s) + s``: the pattern, and with it the factors' p-fold zero that
        stays on her as she moves, is the far-field design's, where the least-norm solve of
        :meth:`refine_near_field` would keep one simple zero."""
        centre = targets.mean(axis=0)
        u_e = physics.unit_vector(eve - centre)
        to_bs = self.bs - centre
        u_b = physics.unit_vector(to_bs)
        along = (targets - centre) @ u_e
        goal = along * (1.0 - float(u_e @ u_b))  # m: the far-field path difference each UAV must keep
        base = float(np.linalg.norm(to_bs))
        s = along.copy()
        for _ in range(steps):
            to = centre + s[:, None] * u_e - self.bs  # (K, 3)
            dist = np.linalg.norm(to, axis=-1)
            s = s - ((dist - base) + s - goal) / (1.0 + (to @ u_e) / dist)
        return centre + s[:, None] * u_e

    def refine_near_field(self, targets: np.ndarray, eves: np.ndarray) -> np.ndarray:
        """``(K, 3)`` m: ``targets`` moved by the least distance (Gauss-Newton, :data:`NEAR_FIELD_STEPS` steps of a
        minimum-norm solve on a finite-difference Jacobian) that zeros the exact field at every eavesdropper of
        ``eves (E, 3)`` m: the far-field design's zeros, where the formation's metres matter at her 100-300 m, put
        back where spherical waves have them."""
        k = targets.shape[0]
        step = 1e-6
        basis = np.eye(3 * k).reshape(3 * k, k, 3) * step
        out = np.array(targets, dtype=np.float64)
        for _ in range(NEAR_FIELD_STEPS):
            field = self.near_field_fields(out, eves)  # (E,)
            moved = self.near_field_fields(out[None] + basis, eves)  # (3K, E)
            jac = (moved - field[None]) / step  # (3K, E)
            a = np.concatenate([jac.real, jac.imag], axis=1).T  # (2E, 3K)
            b = np.concatenate([field.real, field.imag])
            delta = -a.T @ np.linalg.solve(a @ a.T + 1e-12 * np.eye(len(b)), b)
            out = out + delta.reshape(k, 3)
        return out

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
        """``(3,)`` m: where the formation hovers: the corner ``(x_max, y_max)`` under the ceiling (``altitude=
        "ceiling"``, the BS's best channel) or at the swarm's altitude ``now[2]`` (``"current"``), or, error-aware
        under errors, the best place of the area by :meth:`expected_secrecy` less ``travel_cost`` per m from
        ``now`` (the swarm's centre, m)."""
        if not self.error_aware or phase_error_variance(self.cfg) == 0.0:
            return np.array([self.high[0], self.high[1], self.high[2] if self.altitude == "ceiling" else now[2]])
        axes = [np.linspace(lo + self.margin, hi - self.margin, self.grid) for lo, hi in zip(self.low, self.high)]
        centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        score = self.expected_secrecy(centres, eves) - self.travel_cost * np.linalg.norm(centres - now, axis=-1)
        return centres[int(np.argmax(score))]

    def place(
        self, anchor: np.ndarray, eves: np.ndarray, current: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, int]:
        """``(centre (3,) m, offsets (K, 3) m, factors without a zero)``: the formation for ``eves (E, 3)`` m
        around the point nearest ``anchor (3,)`` m where it keeps ``margin`` from the area's faces."""
        centre = np.clip(anchor, self.low + self.margin, self.high - self.margin)
        for _ in range(3):  # the directions depend on the centre, the centre on the formation's extent
            offsets, unzeroed = self.formation(centre, eves, current)
            centre = np.clip(
                anchor, self.low + self.margin - offsets.min(axis=0), self.high - self.margin - offsets.max(axis=0)
            )
        if self.phase_lock:  # the locks hold at the centre flown to, not at the last iterate's
            offsets, unzeroed = self.formation(centre, eves, current)
        return centre, offsets, unzeroed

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
        eves = eves[~eavesdropper_copies(eves)]  # an absent slot's copy is the same eavesdropper: one zero
        now = positions.mean(axis=0)
        anchor = self.anchor(now, eves)
        current = positions - now
        centre, offsets, unzeroed = self.place(anchor, eves, current)
        stride = self.cruise_speed * self.cfg.slot_duration
        if stride > 0.0:  # the far end of the track: one stride from the anchor's centre towards the inside
            inward = math.copysign(stride, centre[0] - 0.5 * (self.low[0] + self.high[0]))
            far = self.place(centre - np.array([inward, 0.0, 0.0]), eves, current)
            if np.linalg.norm(now[:2] - centre[:2]) < np.linalg.norm(now[:2] - far[0][:2]):
                centre, offsets, unzeroed = far
        if self.assembly == "reachable":
            centre, offsets, unzeroed = self.reachable(positions, centre, offsets, unzeroed, eves, current)
        self.stats["slots"] += 1
        self.stats["unzeroed_factors"] += unzeroed
        targets = centre + offsets
        if self.near_field:
            targets = (
                self.exact_line(targets, eves[0])
                if self._on_line(targets, eves)
                else self.refine_near_field(targets, eves)
            )
        velocity = (targets - positions) / self.cfg.slot_duration
        action = np.concatenate([np.clip(velocity / self.scale, -1.0, 1.0), np.ones((k, 1))], axis=-1)
        return self._without_collision(positions, action).astype(np.float32)

    def _without_collision(self, positions: np.ndarray, action: np.ndarray) -> np.ndarray:
        """``action`` or, where its move would end a slot with two UAVs closer than ``D_min`` + 1 cm (straight
        flights of the assembly, each clipped to the speed limit, can meet), the same move scaled by the largest of
        3/4, 1/2, 1/4, 0 that keeps them apart (0: hover, where they are apart): the env counts collisions at
        slot ends."""
        floor = self.cfg.min_separation + 0.01
        for fraction in (1.0, 0.75, 0.5, 0.25, 0.0):
            scaled = np.concatenate([action[:, :3] * fraction, action[:, 3:]], axis=-1)
            new, _ = velocity_move(positions, scaled, self.cfg)
            gaps = physics.pairwise_distances(new) + np.eye(len(new)) * 1e9
            if gaps.min() >= floor:
                if fraction < 1.0:
                    self.stats["collision_holds"] += 1
                return scaled
        return scaled


__all__ = ["ALTITUDES", "ASSEMBLIES", "ASSIGNMENTS", "MultiNullController", "SPACING_RULES", "UNZEROABLE"]
