"""SwarmCB agents: TD3-family learners with pluggable (MLP / diffusion / transformer) actors,
SAC, PPO, and a uniform :class:`Agent` interface built by :func:`make_agent`.

Agents depend only on array shapes, never on ``swarm_env``.  The names below are imported on first
use (PEP 562), so importing one torch-free submodule (``agents.checkpoint``'s atomic writes, for the
CLI's ``--help``) does not import torch.
"""

from __future__ import annotations

import importlib
from typing import Any

_WHERE = {
    "Agent": "base",
    "OffPolicyAgent": "base",
    "ReplayBuffer": "buffer",
    "atomic_save": "checkpoint",
    "load_checkpoint": "checkpoint",
    "DiffusionActor": "diffusion",
    "NoisePredictor": "diffusion",
    "diffusion_coefficients": "diffusion",
    "make_beta_schedule": "diffusion",
    "Mish": "networks",
    "MLPActor": "networks",
    "TransformerActor": "networks",
    "TwinCritic": "networks",
    "mish": "networks",
    "mlp": "networks",
    "PPO": "ppo",
    "PPOConfig": "ppo",
    "compute_gae": "ppo",
    "ALGORITHMS": "registry",
    "algorithm_defaults": "registry",
    "make_agent": "registry",
    "SAC": "sac",
    "SACConfig": "sac",
    "TD3": "td3",
    "TD3Config": "td3",
    "make_ddpg": "td3",
    "make_gdmtd3": "td3",
    "make_td3": "td3",
    "make_transformer_td3": "td3",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module 'agents' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"agents.{_WHERE[name]}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
