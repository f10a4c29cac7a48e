"""Test-session settings: one torch thread per process.

`make test` runs the suite in two worker processes (pytest-xdist) on the 2-core CI machine; two torch threads
per worker would oversubscribe the cores, and small matmuls then slow down many-fold (thread contention).
"""

import torch

torch.set_num_threads(1)
