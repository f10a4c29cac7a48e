"""Gauss-Markov mobility of the ground eavesdropper (paper VI-A, He et al. 2017).

A pure, batched step function: the caller owns the state and draws the noise,
so the same function serves one env and a batch of them.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from swarm_env.config import SwarmConfig


class EveState(NamedTuple):
    """Kinematic state of the eavesdropper(s); every field shaped ``(...)`` or ``(..., 2)``.

    position_xy (..., 2) m on the ground (z = 0); speed (...) m/s;
    heading (...) rad from +x; mean_heading (...) rad, the asymptotic heading
    of the Gauss-Markov process.
    """

    position_xy: np.ndarray
    speed: np.ndarray
    heading: np.ndarray
    mean_heading: np.ndarray


def gauss_markov_step(state: EveState, noise: np.ndarray, config: SwarmConfig) -> EveState:
    """Advance the eavesdropper by one slot.

    ``s_n = a s_{n-1} + (1 - a) s_mean + sqrt(1 - a^2) sigma_s w_s`` and the
    same for the heading (memory ``a = config.eve_memory``); ``noise (..., 2)``
    holds the standard-normal ``(w_s, w_h)``.  The speed is floored at 0.  At
    the region's edge the eavesdropper is reflected, and its heading and
    mean heading are mirrored so that the mean does not drive it straight back
    into the wall.
    """
    noise = np.asarray(noise, dtype=np.float64)
    a = config.eve_memory
    scale = np.sqrt(1.0 - a * a)
    speed = np.maximum(
        a * state.speed + (1.0 - a) * config.eve_mean_speed + scale * config.eve_speed_std * noise[..., 0],
        0.0,
    )
    heading = a * state.heading + (1.0 - a) * state.mean_heading + scale * config.eve_heading_std * noise[..., 1]
    travel = config.slot_duration * speed
    xy = np.asarray(state.position_xy, dtype=np.float64)
    x = xy[..., 0] + travel * np.cos(heading)
    y = xy[..., 1] + travel * np.sin(heading)
    mean_heading = np.asarray(state.mean_heading, dtype=np.float64)

    # Mirror across the wall's normal: x-walls map h -> pi - h, y-walls h -> -h.
    (x_lo, x_hi), (y_lo, y_hi) = config.eve_area_x, config.eve_area_y
    hit_x = (x < x_lo) | (x > x_hi)
    if hit_x.any():  # a slot with no wall hit leaves every figure as it is
        x = np.clip(np.where(x < x_lo, 2.0 * x_lo - x, np.where(x > x_hi, 2.0 * x_hi - x, x)), x_lo, x_hi)
        heading = np.where(hit_x, np.pi - heading, heading)
        mean_heading = np.where(hit_x, np.pi - mean_heading, mean_heading)
    hit_y = (y < y_lo) | (y > y_hi)
    if hit_y.any():
        y = np.clip(np.where(y < y_lo, 2.0 * y_lo - y, np.where(y > y_hi, 2.0 * y_hi - y, y)), y_lo, y_hi)
        heading = np.where(hit_y, -heading, heading)
        mean_heading = np.where(hit_y, -mean_heading, mean_heading)

    # Headings are left unwrapped: wrapping one of heading / mean_heading but not
    # the other would break the convex combination above.
    return EveState(np.stack([x, y], axis=-1), speed, heading, mean_heading)


def eve_position_3d(position_xy: np.ndarray) -> np.ndarray:
    """``(..., 3)`` m: the ground position with z = 0."""
    xy = np.asarray(position_xy, dtype=np.float64)
    return np.concatenate([xy, np.zeros(xy.shape[:-1] + (1,))], axis=-1)


__all__ = ["EveState", "gauss_markov_step", "eve_position_3d"]
