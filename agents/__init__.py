"""SwarmCB agents: TD3-family learners with pluggable (MLP / diffusion / transformer) actors.

Agents depend only on array shapes, never on ``swarm_env``.
"""
from agents.buffer import ReplayBuffer
from agents.diffusion import DiffusionActor, NoisePredictor, diffusion_coefficients, make_beta_schedule
from agents.networks import Mish, MLPActor, TransformerActor, TwinCritic, mish, mlp
from agents.td3 import TD3, TD3Config, make_ddpg, make_gdmtd3, make_td3, make_transformer_td3

__all__ = [
    "ReplayBuffer", "DiffusionActor", "NoisePredictor", "diffusion_coefficients", "make_beta_schedule",
    "Mish", "mish", "mlp", "MLPActor", "TransformerActor", "TwinCritic",
    "TD3", "TD3Config", "make_ddpg", "make_gdmtd3", "make_td3", "make_transformer_td3",
]
