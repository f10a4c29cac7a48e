"""One episode of the batched core: the ``B = 1`` case every single env is a view of.

:class:`SingleEpisode` wraps a :class:`~swarm_env.simulator.SwarmSimulator` with
one env and adds what a single (non-vector) env needs on top of the batch: the
"episode is over" guard, the eavesdropper's trail and the renderer.  The
PettingZoo parallel env, :class:`~swarm_env.flat.FlatSwarmEnv` and
:class:`~swarm_env.array_env.SwarmArrayEnv` translate its arrays into their
API's shapes; none of them computes physics or rewards.
"""

from __future__ import annotations

import numpy as np

from swarm_env.config import SwarmConfig
from swarm_env.simulator import SwarmSimulator, swarm_info_keys
from swarm_env.slot import StepOutcome

RENDER_MODES = ("human", "rgb_array")


def check_render_mode(render_mode: str | None) -> None:
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode must be one of {list(RENDER_MODES)} or None, got {render_mode!r}")


class SingleEpisode:
    """State of one episode: ``reset(seed)``, ``step(joint (K, 4))`` -> :class:`StepOutcome` (B = 1).

    ``joint`` must already be validated and clipped to [-1, 1] (the views name the
    offending agent in their own terms).  ``step`` after the last slot, or before
    the first ``reset``, raises ``ValueError``.
    """

    def __init__(self, config: SwarmConfig, render_mode: str | None = None, difference_rewards: bool = False) -> None:
        if not isinstance(config, SwarmConfig):
            raise ValueError(f"config must be a SwarmConfig, got {type(config).__name__}")
        check_render_mode(render_mode)
        self.config = config
        self.render_mode = render_mode
        self.sim = SwarmSimulator(config, 1, difference_rewards=difference_rewards)
        self.running = False
        self.last_outcome: StepOutcome | None = None
        self._eve_trail: list[np.ndarray] = []
        self._renderer = None

    def reset(self, seed: int | None) -> None:
        self.sim.reset(0, seed)
        self.running = True
        self.last_outcome = None
        self._eve_trail = [self.sim.eve.position_xy[0].copy()]  # (E, 2) per slot

    def step(self, joint: np.ndarray) -> StepOutcome:
        if not self.running:
            raise ValueError("no agent is alive: the episode is over (or reset() was not called); call reset()")
        outcome = self.sim.step(joint[None])
        self._eve_trail.append(self.sim.eve.position_xy[0].copy())
        self.running = not self.truncated
        self.last_outcome = outcome
        return outcome

    @property
    def truncated(self) -> bool:
        return bool(self.sim.slot[0] >= self.config.episode_length)

    @property
    def slot(self) -> int:
        """Slots elapsed in the current episode."""
        return int(self.sim.slot[0])

    def swarm_info(self, outcome: StepOutcome | None) -> dict[str, float]:
        """The swarm figures of the slot (:func:`swarm_info_keys` and ``penalty``), numpy float64 scalars;
        ``outcome=None``: the reset slot."""
        figures = self.sim.swarm_figures(outcome)
        return {key: np.float64(figures[key][0]) for key in swarm_info_keys(self.config) + ("penalty",)}

    def joint_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Copies of ``(positions (K, 3) m, weights (K,), eve_position (3,) m)`` (``(E, 3)`` with E > 1)."""
        return self.sim.positions[0].copy(), self.sim.weights[0].copy(), self.sim.eve_positions()[0].copy()

    def next_eve_position(self) -> np.ndarray:
        """``(3,)`` m (``(E, 3)``): the eavesdropper's position in the slot the next ``step`` rewards (an oracle
        for the reference optimiser only; no agent observes it)."""
        return self.sim.next_eve_positions()[0]

    def render(self):
        if self.render_mode is None:
            return None
        if self._renderer is None:
            from swarm_env.render import SwarmRenderer

            self._renderer = SwarmRenderer(self.config, human=self.render_mode == "human")
        positions, weights, eve = self.joint_state()
        frame = self._renderer.draw(positions, weights, eve, np.asarray(self._eve_trail), self.slot)
        return frame if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self) -> dict:
        # The matplotlib figure is not picklable and is rebuilt on demand.
        return {**self.__dict__, "_renderer": None}


def check_uav_actions(actions: np.ndarray, names: list[str]) -> np.ndarray:
    """``actions (K, 4)`` -> float64 clipped to [-1, 1]; NaN or inf raises naming the UAV."""
    finite = np.isfinite(actions).all(axis=-1)
    if not finite.all():
        bad = int(np.flatnonzero(~finite)[0])
        raise ValueError(f"action for agent {names[bad]!r} contains NaN or inf: {actions[bad].tolist()}")
    return np.clip(actions, -1.0, 1.0)


__all__ = ["RENDER_MODES", "SingleEpisode", "check_render_mode", "check_uav_actions"]
