"""The algorithm names, torch-free (the CLI lists them in ``--help`` without importing torch)."""

#: Every algorithm ``make_agent`` and ``swarmcb train --algo`` build, by name.
ALGORITHMS = ("gdmtd3", "td3", "ddpg", "transformer_td3", "sac", "ppo", "dagger", "apg")

__all__ = ["ALGORITHMS"]
