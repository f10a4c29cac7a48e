"""The one timing helper of the benchmark suite."""

from __future__ import annotations

import time
from typing import Any, Callable


def best_time(fn: Callable[[], Any], number: int, repeats: int = 3) -> float:
    """Seconds per call, best of ``repeats`` blocks of ``number`` calls (after one warm-up call):
    the least disturbed estimate on a shared machine."""
    fn()
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best
