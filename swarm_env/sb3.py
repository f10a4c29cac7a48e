"""Deprecated path: use :mod:`swarm_env.clients.sb3` (this module re-exports it for one release)."""

import warnings

from swarm_env.clients.sb3 import *  # noqa: F401,F403
from swarm_env.clients.sb3 import __all__  # noqa: F401

warnings.warn(
    "swarm_env.sb3 moved to swarm_env.clients.sb3; the old path goes in the next release",
    DeprecationWarning,
    stacklevel=2,
)
