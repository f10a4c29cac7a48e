"""Matplotlib frames of one slot: a top view and the beam pattern.

Left: top view of the eavesdropper's region with the swarm (marker size by
excitation weight), the base-station direction, and the eavesdropper with its
trail.  Right: the array gain in dBi over azimuth, on the cone through the
base station's elevation (polar cut), with the BS and eavesdropper azimuths marked.
"""

from __future__ import annotations

import numpy as np

from swarm_env import physics
from swarm_env.config import SwarmConfig

_AZIMUTHS = np.linspace(-np.pi, np.pi, 361)


class SwarmRenderer:
    """Owns one figure; ``draw`` returns an ``(H, W, 3)`` uint8 frame."""

    def __init__(self, config: SwarmConfig, human: bool = False) -> None:
        from matplotlib.figure import Figure

        self.config = config
        self.human = human
        if human:
            import matplotlib.pyplot as plt

            self._plt = plt
            self.fig = plt.figure(figsize=(9, 4.5), dpi=80)
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg

            self.fig = Figure(figsize=(9, 4.5), dpi=80)
            FigureCanvasAgg(self.fig)
        self.ax_top = self.fig.add_subplot(1, 2, 1)
        self.ax_beam = self.fig.add_subplot(1, 2, 2, projection="polar")

    def draw(
        self, positions: np.ndarray, weights: np.ndarray, eve: np.ndarray, eve_trail: np.ndarray, slot: int
    ) -> np.ndarray:
        """Render the slot; positions (K, 3) m, weights (K,), eve (3,) m (``(E, 3)`` for E > 1), trail
        (n, E, 2) m."""
        from swarm_env.slot import slot_metrics

        cfg = self.config
        bs = np.asarray(cfg.bs_position, dtype=np.float64)
        centre = physics.array_centre(positions)
        to_bs = physics.unit_vector(bs - centre)
        eves = np.asarray(eve, dtype=np.float64).reshape(-1, 3)
        trail = np.asarray(eve_trail, dtype=np.float64).reshape(len(eve_trail), -1, 2)
        metrics = slot_metrics(
            np.asarray(positions, dtype=np.float64),
            np.asarray(weights, dtype=np.float64),
            np.asarray(eve, dtype=np.float64),
            cfg,
        )

        ax = self.ax_top
        ax.clear()
        ax.add_patch(_rectangle(cfg.area_x, cfg.area_y, color="tab:blue", alpha=0.1))
        for e in range(eves.shape[0]):
            ax.plot(trail[:, e, 0], trail[:, e, 1], "-", color="tab:red", alpha=0.5, lw=1)
        ax.plot(eves[:, 0], eves[:, 1], "x", color="tab:red", ms=9, mew=2, label="eavesdropper")
        ax.scatter(positions[:, 0], positions[:, 1], s=10 + 40 * weights, c="tab:blue", label="UAVs")
        ax.annotate("", xy=bs[:2], xytext=centre[:2], arrowprops=dict(arrowstyle="->", color="tab:green"))
        ax.plot(bs[0], bs[1], "^", color="tab:green", ms=9, label="base station")
        lo = min(cfg.eve_area_x[0], cfg.eve_area_y[0], bs[0], bs[1]) - 10
        hi = max(cfg.eve_area_x[1], cfg.eve_area_y[1], bs[0], bs[1]) + 10
        ax.set_xlim(lo, hi)
        ax.set_ylim(lo, hi)
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.legend(loc="lower right", fontsize=7)
        ax.set_title(f"slot {slot}  R_SE={float(metrics.secrecy_rate):.2f} bps/Hz", fontsize=9)

        theta_bs = np.arccos(np.clip(to_bs[2], -1.0, 1.0))
        dirs = physics.spherical_direction(np.full_like(_AZIMUTHS, theta_bs), _AZIMUTHS)
        n = len(_AZIMUTHS)
        gain = physics.antenna_gain(
            np.broadcast_to(positions, (n,) + positions.shape),
            np.broadcast_to(weights, (n,) + weights.shape),
            to_bs,
            dirs,
            cfg,
        )
        gain_db = 10.0 * np.log10(np.maximum(gain, 1e-3))
        axb = self.ax_beam
        axb.clear()
        axb.plot(_AZIMUTHS, np.maximum(gain_db, -30.0), color="tab:blue", lw=1)
        axb.axvline(np.arctan2(to_bs[1], to_bs[0]), color="tab:green", lw=1)
        for to_eve in eves - centre:
            axb.axvline(np.arctan2(to_eve[1], to_eve[0]), color="tab:red", lw=1, ls="--")
        axb.set_ylim(-30.0, max(10.0 * np.log10(max(cfg.num_uavs, 1)) + 3.0, 3.0))
        axb.set_title("gain (dBi) over azimuth at the BS elevation", fontsize=9)

        self.fig.canvas.draw()
        frame = np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()
        if self.human:
            self._plt.pause(0.001)
        return frame

    def close(self) -> None:
        if self.human:
            self._plt.close(self.fig)
        self.fig = None


def _rectangle(xs, ys, **kwargs):
    from matplotlib.patches import Rectangle

    return Rectangle((xs[0], ys[0]), xs[1] - xs[0], ys[1] - ys[0], **kwargs)
