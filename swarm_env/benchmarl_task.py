"""Deprecated path: use :mod:`swarm_env.clients.benchmarl` (this module re-exports it for one release)."""

import warnings

from swarm_env.clients.benchmarl import *  # noqa: F401,F403
from swarm_env.clients.benchmarl import __all__  # noqa: F401

warnings.warn(
    "swarm_env.benchmarl_task moved to swarm_env.clients.benchmarl; the old path goes in the next release",
    DeprecationWarning,
    stacklevel=2,
)
