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
    step = config.slot_duration * speed[..., None] * np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    xy = np.asarray(state.position_xy, dtype=np.float64) + step
    mean_heading = np.asarray(state.mean_heading, dtype=np.float64)

    for axis, (lo, hi) in enumerate((config.eve_area_x, config.eve_area_y)):
        coord = xy[..., axis]
        hit = (coord < lo) | (coord > hi)
        reflected = np.where(coord < lo, 2.0 * lo - coord, np.where(coord > hi, 2.0 * hi - coord, coord))
        xy = xy.copy()
        xy[..., axis] = np.clip(reflected, lo, hi)
        # Mirror across the wall's normal: x-walls map h -> pi - h, y-walls h -> -h.
        mirror = (lambda h: np.pi - h) if axis == 0 else (lambda h: -h)
        heading = np.where(hit, mirror(heading), heading)
        mean_heading = np.where(hit, mirror(mean_heading), mean_heading)

    # Headings are left unwrapped: wrapping one of heading / mean_heading but not
    # the other would break the convex combination above.
    return EveState(xy, speed, heading, mean_heading)


def eve_position_3d(position_xy: np.ndarray) -> np.ndarray:
    """``(..., 3)`` m: the ground position with z = 0."""
    xy = np.asarray(position_xy, dtype=np.float64)
    return np.concatenate([xy, np.zeros(xy.shape[:-1] + (1,))], axis=-1)


__all__ = ["EveState", "gauss_markov_step", "eve_position_3d"]
