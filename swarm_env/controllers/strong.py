"""Strong fixed deployments: formations that point a null at the eavesdropper, beside the paper's LAA/PAA/CAA.

Each is a controller ``act(positions (K, 3) m, eve_position (3,) m) -> (K, 4)`` velocity-mode action that
reads only what a policy observes (the UAV positions and the eavesdropper's *current* position), like
:class:`swarm_env.controllers.causal.CausalController`, but with no planning beyond one closed form or one
small weight optimisation per slot.  The swarm hovers at the formation anchored as close as it fits to the
corner ``(x_max, y_max, z_max)`` of the area (the best BS channel: nearest the BS, highest elevation).

- ``endfire_binomial``: a uniform line of K UAVs through the anchor pointed at the eavesdropper (end-fire,
  the line along ``u_E``), spacing the smallest odd multiple of ``pi / (c_p (1 - cos gamma))`` above
  ``spacing`` (``gamma`` the angle eavesdropper-array-BS), binomial weights ``I_k = C(K-1, k) / max_k C(K-1, k)``.
  The array factor towards the eavesdropper is ``(1 + e^{j phi})^{K-1}`` with ``phi = pi``: a (K-1)-fold zero
  that her move within the slot shifts only to second order (the end-fire phase is stationary there).
  Where no odd multiple fits the area (the eavesdropper within a few degrees of the BS direction) the line
  takes the longest spacing that fits and no null.
- ``line_opt``, ``grid_opt``, ``cube_opt``: compact formations (the LAA line, the PAA grid and a
  ``ceil(K^(1/3))``-cube, all with ``spacing`` between neighbours) whose excitation weights are optimised every
  slot for the mean secrecy rate over the eavesdropper's current position and a ring of 5 m around it
  (Adam with the closed-form gradient of :meth:`StrongDeployment.weight_objective`, from all weights 1,
  kept in [0, 1]).

UAVs take the formation's places in the order of their projections on its main axis (as the causal
controller does).  From the random start the first slot or two fly there at full speed and straight (no
gathering manoeuvre: two UAVs may end such a slot closer than D_min, a collision the env counts).
"""

from __future__ import annotations

import math

import numpy as np

from swarm_env import physics
from swarm_env.config import SwarmConfig
from swarm_env.controllers.deployments import formation_offsets
from swarm_env.controllers.formations import fits
from swarm_env.controllers.targeting import planning_config, target_eavesdropper

#: The null-steering deployments of :class:`StrongDeployment`, by name.
STRONG_DEPLOYMENTS = ("endfire_binomial", "line_opt", "grid_opt", "cube_opt")


def binomial_weights(num_uavs: int) -> np.ndarray:
    """``(K,)`` in (0, 1]: ``C(K-1, k)`` over its largest value."""
    c = np.array([math.comb(num_uavs - 1, k) for k in range(num_uavs)], dtype=np.float64)
    return c / c.max()


def cube_offsets(num_uavs: int, spacing: float) -> np.ndarray:
    """``(K, 3)`` m: the first K points of an ``n x n x n`` lattice (``n = ceil(K^(1/3))``), centred."""
    n = max(1, math.ceil(round(num_uavs ** (1.0 / 3.0), 9)))
    idx = np.arange(num_uavs)
    grid = np.stack([idx % n, (idx // n) % n, idx // (n * n)], axis=-1).astype(np.float64) * spacing
    return grid - grid.mean(axis=0)


def endfire_spacing(alpha: float, floor: float, longest: float) -> tuple[float, bool]:
    """``(spacing m, whether it zeros)``: the smallest odd multiple of ``pi / alpha`` (alpha rad/m) that is
    ``>= floor`` m; if that exceeds ``longest`` m (the line would not fit), ``max(floor, longest)`` and no zero."""
    unit = math.pi / max(alpha, 1e-12)
    m = max(1, math.ceil(floor / unit - 1e-12))
    if m % 2 == 0:
        m += 1
    spacing = m * unit
    if spacing <= longest:
        return spacing, True
    return max(floor, longest), False


class StrongDeployment:
    """One of :data:`STRONG_DEPLOYMENTS` as a causal controller (velocity mode).

    config: the scenario; spacing: m between neighbours (default ``D_min + 5 mm``); margin: m kept from the
    area's faces; iterations, lr: the per-slot weight optimisation (``*_opt`` only).
    ``stats`` counts ``slots`` and ``no_null`` slots (``endfire_binomial`` without a zero).
    """

    def __init__(
        self,
        name: str,
        config: SwarmConfig,
        spacing: float | None = None,
        margin: float = 0.01,
        iterations: int = 200,
        lr: float = 0.02,
        robust_radius: float = 5.0,
    ) -> None:
        if name not in STRONG_DEPLOYMENTS:
            raise ValueError(f"unknown strong deployment {name!r}; choose from {STRONG_DEPLOYMENTS}")
        if not isinstance(config, SwarmConfig):
            raise ValueError(f"config must be a SwarmConfig, got {type(config).__name__}")
        if config.action_mode != "velocity":
            raise ValueError(f"StrongDeployment plans velocity-mode actions; got action_mode={config.action_mode!r}")
        spacing = config.min_separation + 0.005 if spacing is None else spacing
        if not isinstance(spacing, (int, float)) or not math.isfinite(spacing) or spacing < config.min_separation:
            raise ValueError(
                f"StrongDeployment.spacing must be a number >= min_separation={config.min_separation}, got {spacing!r}"
            )
        if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 0:
            raise ValueError(f"StrongDeployment.iterations must be an integer >= 0, got {iterations!r}")
        self.name, self.cfg = name, planning_config(config)
        self.robust_radius = float(robust_radius)
        self.spacing, self.margin, self.iterations, self.lr = float(spacing), float(margin), iterations, float(lr)
        low, high = config.uav_bounds
        self.low, self.high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
        self.bs = np.asarray(config.bs_position, dtype=np.float64)
        self.scale = np.array([config.max_speed_horizontal] * 2 + [config.max_speed_vertical])
        k = config.num_uavs
        if name == "endfire_binomial":
            self._weights = binomial_weights(k)
            self._fixed = None
        else:
            shape = {"line_opt": "laa", "grid_opt": "paa"}.get(name)
            self._fixed = formation_offsets(shape, k, self.spacing) if shape else cube_offsets(k, self.spacing)
            if not fits(self._fixed, self.low, self.high, self.margin):
                raise ValueError(f"the {name} formation of {k} UAVs does not fit in the area")
            self._weights = np.ones(k)
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Forget the episode's counters (the formations keep no other memory)."""
        self.stats = {"slots": 0, "no_null": 0}

    def _anchor(self, offsets: np.ndarray) -> np.ndarray:
        """The centre nearest the corner (x_max, y_max, z_max) that keeps every UAV inside the area."""
        return np.clip(
            self.high, self.low + self.margin - offsets.min(axis=0), self.high - self.margin - offsets.max(axis=0)
        )

    def _endfire(self, eve: np.ndarray) -> np.ndarray:
        k = self.cfg.num_uavs
        centre = self._anchor(np.zeros((k, 3)))
        offsets = np.zeros((k, 3))
        for _ in range(4):  # the direction depends on the centre, the centre on the line's extent
            e = physics.unit_vector(eve - centre)
            cos_gamma = float(np.dot(e, physics.unit_vector(self.bs - centre)))
            alpha = self.cfg.phase_constant * (1.0 - cos_gamma)
            extent = np.abs(e) * (k - 1)
            room = np.min(
                np.where(extent > 1e-12, (self.high - self.low - 2.0 * self.margin) / np.maximum(extent, 1e-12), np.inf)
            )
            spacing, zeros = endfire_spacing(alpha, self.spacing, float(room))
            offsets = (np.arange(k) - (k - 1) / 2.0)[:, None] * spacing * e[None, :]
            centre = self._anchor(offsets)
        self._zeros = zeros
        return offsets

    def _assign(self, positions: np.ndarray, offsets: np.ndarray, weights: np.ndarray):
        direction = offsets[-1] - offsets[0]
        if np.linalg.norm(direction) < 1e-12:
            return offsets, weights
        order = np.argsort((positions - positions.mean(axis=0)) @ direction, kind="stable")
        out_offsets, out_weights = np.empty_like(offsets), np.empty_like(weights)
        out_offsets[order], out_weights[order] = offsets, weights
        return out_offsets, out_weights

    def weight_objective(self, targets: np.ndarray, eve_points: np.ndarray):
        """``f(w (K,)) -> (value, gradient (K,))``: the mean over ``eve_points (M, 3)`` m of ``R_bs - R_eve``
        bps/Hz at fixed positions ``targets (K, 3)`` m, and its gradient in the weights.  With the positions
        fixed every term of the physics is a quadratic form in the weights (the radiation integral
        ``I = w^T M w``, ``|AF_E|^2 = (c_e . w)^2 + (s_e . w)^2``, ``|AF_B|^2 = (sum w)^2``), so the matrices
        are built once (:func:`swarm_env.physics.secrecy_metrics`' terms) and each call is O(M K^2) numpy."""
        cfg = self.cfg
        pos = np.asarray(targets, dtype=np.float64)
        eve = np.asarray(eve_points, dtype=np.float64)
        centre = pos.mean(axis=0)
        offsets = pos - centre
        to_bs, to_eve = physics.unit_vector(self.bs - centre), physics.unit_vector(eve - centre)
        cp = cfg.phase_constant
        psi = -cp * offsets @ to_bs
        kernel = physics._sinc_kernel(cp * physics.pairwise_distances(pos))
        c, s = np.cos(psi), np.sin(psi)
        m = c[:, None] * kernel * c[None, :] + s[:, None] * kernel * s[None, :]
        phase = cp * (to_eve - to_bs) @ offsets.T  # (M, K)
        ce, se = np.cos(phase), np.sin(phase)
        scale = cfg.max_transmit_power / cfg.noise_power
        a = scale * float(physics.channel_gain(centre, self.bs, cfg))
        b = scale * physics.channel_gain(np.broadcast_to(centre, eve.shape), eve, cfg)  # (M,)

        def objective(w: np.ndarray) -> tuple[float, np.ndarray]:
            total = float(w.sum())
            mw = m @ w
            integral = max(float(w @ mw), 1e-12)
            u = a * total**3 / integral
            grad_u = a * (3.0 * total**2 / integral - total**3 * 2.0 * mw / integral**2)
            pc, ps = ce @ w, se @ w
            q = pc**2 + ps**2  # (M,)
            v = b * total * q / integral
            grad_q = 2.0 * (pc[:, None] * ce + ps[:, None] * se)  # (M, K)
            grad_v = b[:, None] * (
                q[:, None] / integral
                + total * grad_q / integral
                - (total * q / integral**2)[:, None] * 2.0 * mw[None, :]
            )
            value = (math.log2(1.0 + u) - np.log2(1.0 + v)).mean()
            grad = (grad_u / (1.0 + u) - (grad_v / (1.0 + v)[:, None]).mean(axis=0)) / math.log(2.0)
            return float(value), grad

        return objective

    def _optimal_weights(self, targets: np.ndarray, eves: np.ndarray) -> np.ndarray:
        """``(K,)`` in [0, 1]: Adam ascent (projected on the box), from all weights 1, of the mean of
        ``R_bs - R_eve`` at ``targets`` over every eavesdropper at ``eves (E, 3)`` m and on a ring of
        ``robust_radius`` m around each (where she may be when the slot is paid: the null must be wider than
        a point; with E > 1 the K - 1 degrees of freedom of the weights are spread over E nulls)."""
        ring = np.linspace(0.0, 2.0 * np.pi, 8, endpoint=False)
        circle = self.robust_radius * np.stack([np.cos(ring), np.sin(ring), np.zeros_like(ring)], axis=-1)
        points = np.concatenate([np.concatenate([eve[None], eve + circle]) for eve in np.reshape(eves, (-1, 3))])
        objective = self.weight_objective(targets, points)
        w = np.ones(self.cfg.num_uavs)
        first, second = np.zeros_like(w), np.zeros_like(w)
        beta1, beta2 = 0.9, 0.999
        for t in range(1, self.iterations + 1):
            _, grad = objective(w)
            first = beta1 * first + (1.0 - beta1) * grad
            second = beta2 * second + (1.0 - beta2) * grad**2
            step = self.lr * (first / (1.0 - beta1**t)) / (np.sqrt(second / (1.0 - beta2**t)) + 1e-8)
            w = np.clip(w + step, 0.0, 1.0)
        return w

    def act(self, positions: np.ndarray, eve_position: np.ndarray) -> np.ndarray:
        """The slot's velocity-mode action ``(K, 4)`` float32 from the UAV positions ``(K, 3)`` m and the
        eavesdropper's current position ``(3,)`` m (``(E, 3)``: the end-fire line points at
        :func:`~swarm_env.controllers.targeting.target_eavesdropper`, the compact formations' weights null
        all of them)."""
        k = self.cfg.num_uavs
        positions = np.asarray(positions, dtype=np.float64)
        everyone = np.asarray(eve_position, dtype=np.float64)
        if not np.all(np.isfinite(everyone)):
            raise ValueError(f"StrongDeployment.act: eve_position must be finite, got {everyone!r}")
        eve = target_eavesdropper(positions, everyone, self.cfg)
        if positions.shape != (k, 3) or not np.all(np.isfinite(positions)):
            raise ValueError(f"StrongDeployment.act: positions must be finite with shape ({k}, 3), got {positions!r}")
        if eve.shape != (3,) or not np.all(np.isfinite(eve)):
            raise ValueError(f"StrongDeployment.act: eve_position must be finite with shape (3,), got {eve!r}")
        self.stats["slots"] += 1
        if self._fixed is None:
            offsets = self._endfire(eve)
            self.stats["no_null"] += int(not self._zeros)
        else:
            offsets = self._fixed
        offsets, weights = self._assign(positions, offsets, self._weights)
        targets = self._anchor(offsets) + offsets
        if self._fixed is not None and self.iterations:
            weights = self._optimal_weights(targets, everyone)
        velocity = (targets - positions) / self.cfg.slot_duration
        action = np.concatenate([np.clip(velocity / self.scale, -1.0, 1.0), 2.0 * weights[:, None] - 1.0], axis=-1)
        return action.astype(np.float32)


__all__ = ["STRONG_DEPLOYMENTS", "StrongDeployment", "binomial_weights", "cube_offsets", "endfire_spacing"]
