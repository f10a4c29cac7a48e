"""TorchRL's info-dict reader for the SwarmCB envs, with the info figures' real dtypes.

Every value of ``infos`` is a numpy float64 scalar (:data:`swarm_env.simulator.SWARM_INFO_KEYS`): sums over an
episode keep their digits.  TorchRL's ``default_info_dict_reader(keys)`` declares each key float32 unless told
otherwise, so ``check_env_specs`` then fails on the dtype ("fake float32, real float64"); this reader declares
them float64::

    from torchrl.envs import GymWrapper, check_env_specs
    from swarm_env.clients.torchrl import info_dict_reader

    env = GymWrapper(gymnasium.make("SwarmCB-Flat-v0")).set_info_dict_reader(
        info_dict_reader(["secrecy_rate", "energy_j"]))
    check_env_specs(env)
"""

from __future__ import annotations

from collections.abc import Sequence

from swarm_env.simulator import INFO_KEYS

try:
    import torch
    from torchrl.data import Unbounded
    from torchrl.envs.libs.gym import default_info_dict_reader
except ImportError as exc:  # pragma: no cover - only without torchrl
    raise ImportError("swarm_env.clients.torchrl needs TorchRL: pip install torchrl") from exc


def info_dict_reader(keys: Sequence[str] = ("secrecy_rate", "energy_j")) -> default_info_dict_reader:
    """A ``default_info_dict_reader`` for ``keys`` (names of :data:`swarm_env.simulator.INFO_KEYS`, or the
    per-eavesdropper ``rate_eve_i`` / ``gain_eve_i``) with a float64 scalar spec each."""
    keys = list(keys)
    unknown = [k for k in keys if k not in INFO_KEYS and not k.startswith(("rate_eve_", "gain_eve_"))]
    if unknown:
        raise ValueError(f"info_dict_reader: unknown info key(s) {unknown}; the env's keys are {list(INFO_KEYS)}")
    return default_info_dict_reader(keys, spec=[Unbounded((), dtype=torch.float64) for _ in keys])


__all__ = ["info_dict_reader"]
