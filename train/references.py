"""The ceilings every comparison reads, measured once per scenario and cached: the per-step optimiser's
summary (the oracle, :mod:`swarm_env.controllers.optimizer`) and the causal controller's
(:mod:`swarm_env.controllers.causal`, the ceiling without an oracle), each in ``OUT/<kind>-<key>.json``
keyed by the scenario, the episodes and the arguments.  Used by ``swarmcb experiment``
(:mod:`train.experiment_report`) and ``swarmcb compare`` (:mod:`train.compare`).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any, Iterator, Mapping

from train.logs import read_json, write_json


@contextlib.contextmanager
def _one_torch_thread() -> Iterator[None]:
    """Small networks and one-swarm batches: one thread is fastest; the caller's setting is restored."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


def _cached_summary(kind: str, key: Mapping[str, Any], out: Path, measure) -> dict[str, Any]:
    """``measure()``'s summary, cached in ``out/{kind}-<digest of key>.json`` (an unreadable or stale
    file is measured again and replaced), so an experiment started again does not pay for it twice."""
    key = json.loads(json.dumps(key, sort_keys=True))
    digest = hashlib.sha1(json.dumps(key, sort_keys=True).encode()).hexdigest()[:12]
    path = out / f"{kind}-{digest}.json"
    if path.exists():
        try:
            cached = read_json(path)
            if cached.get("key") == key:
                return cached["summary"]
        except ValueError:
            pass  # unreadable: measure again and replace it
    with _one_torch_thread():
        summary = measure()
    out.mkdir(parents=True, exist_ok=True)
    write_json(path, {"key": key, "summary": summary})
    return summary


def optimizer_reference(swarm, episodes: int, optimizer_args: Mapping[str, Any], out: Path) -> dict[str, Any]:
    """The optimiser's summary (:func:`swarm_env.evaluation.summarise`) on the first ``episodes``
    evaluation episodes of ``swarm``, plus ``wall_time_s``; cached in ``out``."""
    from train.evaluate import evaluate_optimizer, summarise

    def measure() -> dict[str, Any]:
        start = time.perf_counter()
        summary = summarise(evaluate_optimizer(swarm, episodes, **optimizer_args))
        summary["wall_time_s"] = time.perf_counter() - start
        return summary

    key = {
        "swarm": asdict(swarm.replace(action_mode="velocity")),
        "episodes": episodes,
        "optimizer": dict(optimizer_args),
    }
    return _cached_summary("optimizer", key, out, measure)


def causal_reference(swarm, episodes: int, out: Path) -> dict[str, Any]:
    """The causal controller's summary (:func:`swarm_env.evaluation.evaluate_causal`) on the first
    ``episodes`` evaluation episodes of ``swarm``: the ceiling a policy that observes no more than the env
    shows could reach; cached in ``out`` like the optimiser's."""
    from swarm_env.evaluation import evaluate_causal
    from train.evaluate import summarise

    key = {"swarm": asdict(swarm.replace(action_mode="velocity")), "episodes": episodes, "reference": "causal"}
    return _cached_summary("causal", key, out, lambda: summarise(evaluate_causal(swarm, episodes)))


__all__ = ["causal_reference", "optimizer_reference"]
