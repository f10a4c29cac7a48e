"""SwarmCB agents: TD3-family learners with pluggable (MLP / diffusion / transformer) actors,
SAC, PPO, and a uniform :class:`Agent` interface built by :func:`make_agent`.

Agents depend only on array shapes, never on ``swarm_env``.
"""
from agents.base import Agent, OffPolicyAgent
from agents.buffer import ReplayBuffer
from agents.checkpoint import atomic_save, load_checkpoint
from agents.diffusion import DiffusionActor, NoisePredictor, diffusion_coefficients, make_beta_schedule
from agents.networks import Mish, MLPActor, TransformerActor, TwinCritic, mish, mlp
from agents.ppo import PPO, PPOConfig, compute_gae
from agents.registry import ALGORITHMS, algorithm_defaults, make_agent
from agents.sac import SAC, SACConfig
from agents.td3 import TD3, TD3Config, make_ddpg, make_gdmtd3, make_td3, make_transformer_td3

__all__ = [
    "ReplayBuffer", "DiffusionActor", "NoisePredictor", "diffusion_coefficients", "make_beta_schedule",
    "Mish", "mish", "mlp", "MLPActor", "TransformerActor", "TwinCritic",
    "TD3", "TD3Config", "make_ddpg", "make_gdmtd3", "make_td3", "make_transformer_td3",
    "SAC", "SACConfig", "PPO", "PPOConfig", "compute_gae",
    "Agent", "OffPolicyAgent", "make_agent", "algorithm_defaults", "ALGORITHMS",
    "atomic_save", "load_checkpoint",
]
