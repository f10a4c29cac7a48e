"""Adapters for the RL libraries that need more than the standard PettingZoo / Gymnasium API.

- :mod:`swarm_env.clients.sb3`: Stable-Baselines3 on the multi-agent env (one shared policy for every UAV);
- :mod:`swarm_env.clients.torchrl`: TorchRL's info reader with the info figures' real dtypes;
- ``swarm_env.clients.benchmarl``: SwarmCB as a BenchMARL task (``pip install -e '.[benchmarl]'``).

Each imports its library only when imported itself; the envs need none of them.
"""
