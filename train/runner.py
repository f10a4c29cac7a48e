"""Run a list of independent training runs in parallel, locally or on Ray.

Each :class:`RunSpec` names a run folder that only its own run writes, so runs
need no coordination and the whole list is restartable: a finished run (its
logs reach ``episodes`` and its last evaluation is at the final episode, with
the same config) is skipped without starting a process, and any other run is
trained again with ``resume=True`` when its folder already holds a
``config.json``, so an interrupted run continues from its last checkpoint.

Two backends run the same worker function :func:`run_one`:

* ``local``: a ``ProcessPoolExecutor`` with ``jobs`` spawned workers, or, when only one run trains at a time
  (``jobs=1`` or a single run to train), this process itself: no interpreter to start, and a debugger or a
  profiler sees the training;
* ``ray``: one ``num_cpus=1`` Ray task per run, on a local Ray (``ray_address``
  None) or an existing cluster (whose nodes must share the run folders' file
  system and have this package installed).  Ray is optional: ``pip install .[ray]``.

A run that raises is reported as ``failed`` with its error; the others go on.
"""

from __future__ import annotations

import csv
import multiprocessing
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Mapping, Sequence

from train.config import ConfigError

BACKENDS = ("local", "ray")
Status = Literal["done", "skipped", "failed"]

# Keys that may differ between a finished run's config.json and its spec
# without making the results stale: ``episodes`` is checked separately and
# ``torch_threads`` only changes speed (the runner itself lowers it to 1).
_RUNTIME_KEYS = ("episodes", "torch_threads")


@dataclass(frozen=True)
class RunSpec:
    """One run: a display ``name``, a TrainConfig mapping and the folder it owns."""

    name: str
    config: dict
    run_dir: str


@dataclass(frozen=True)
class RunResult:
    """What happened to one run; ``wall_time_s`` is this call's time on it (0 when skipped)."""

    name: str
    run_dir: str
    status: Status
    wall_time_s: float
    error: str | None = None


# ------------------------------------------------------------------------- run folders
def complete_rows(path: str | Path) -> list[dict[str, str]]:
    """The complete rows of a run's CSV log ([] when it does not exist).

    Like :meth:`train.logs.CsvLog.rows`, text after the last newline is a torn
    row from a crash and is ignored; unlike it, this never creates the file.
    """
    path = Path(path)
    if not path.exists():
        return []
    text = path.read_text(encoding="utf-8")
    complete = text[: text.rfind("\n") + 1]
    rows = list(csv.DictReader(complete.splitlines()))
    return [r for r in rows if None not in r and None not in r.values()]


def is_finished(spec: RunSpec) -> bool:
    """True when ``spec.run_dir`` holds the whole run ``spec.config`` asks for.

    That is: progress.csv has ``episodes`` rows, eval.csv's last row is at
    episode ``episodes``, and config.json matches the spec apart from
    ``_RUNTIME_KEYS``.  An invalid spec is "not finished", so the worker
    runs it and reports its error like any other failure.
    """
    from train.config import from_mapping, resolved
    from train.logs import read_json

    run_dir = Path(spec.run_dir)
    try:
        cfg = from_mapping(spec.config)
        # Through from_mapping, as train.loop.prepare_run does: JSON has lists where the config has tuples.
        saved = resolved(from_mapping(read_json(run_dir / "config.json")))
    except ValueError:  # ConfigError is a ValueError; so is a missing or torn config.json
        return False
    mine = resolved(cfg)
    # A changed config must not be silently "finished"; running it makes train()
    # refuse the folder with a message naming the differing keys.
    if any(mine.get(k) != saved.get(k) for k in set(mine) | set(saved) if k not in _RUNTIME_KEYS):
        return False
    progress = complete_rows(run_dir / "progress.csv")
    evals = complete_rows(run_dir / "eval.csv")
    try:
        evaluated = cfg.eval_episodes == 0 or (bool(evals) and int(evals[-1]["episode"]) == cfg.episodes)
        return len(progress) == cfg.episodes and evaluated
    except (KeyError, ValueError):
        return False


# ------------------------------------------------------------------------------ worker
def run_one(name: str, config: Mapping[str, Any], run_dir: str, torch_threads: int | None = None) -> RunResult:
    """Train one run in this process and report it; never raises an ordinary exception.

    ``torch_threads`` (when given) replaces the config's value for a new run.
    A resumed run keeps the threads saved in its config.json, because
    :func:`train.loop.prepare_run` refuses a resume whose config differs in
    anything but ``episodes``.
    """
    start = time.perf_counter()
    try:
        from train.config import from_mapping
        from train.logs import read_json
        from train.loop import train

        folder = Path(run_dir)
        resume = (folder / "config.json").exists()
        values = dict(config)
        if resume:
            values["torch_threads"] = read_json(folder / "config.json").get("torch_threads", torch_threads)
        elif torch_threads is not None:
            values["torch_threads"] = torch_threads
        train(from_mapping(values), folder, resume=resume, progress=False)
    except Exception as exc:  # one bad run must not take the others down
        return RunResult(name, run_dir, "failed", time.perf_counter() - start, f"{type(exc).__name__}: {exc}")
    return RunResult(name, run_dir, "done", time.perf_counter() - start)


# ------------------------------------------------------------------------------ runner
def run_all(
    specs: Sequence[RunSpec],
    backend: str = "local",
    jobs: int = 2,
    ray_address: str | None = None,
    progress: bool = False,
) -> list[RunResult]:
    """Run every spec that is not finished yet; results come back in the order of ``specs``.

    backend: ``local`` (``jobs`` worker processes; one job trains in this process) or ``ray`` (``ray_address``:
    None starts a local Ray with ``jobs`` CPUs unless Ray is already initialised).
    progress: print one line per run as it ends.
    """
    if backend not in BACKENDS:
        raise ConfigError(f"unknown backend {backend!r}; choose from {', '.join(BACKENDS)}")
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ConfigError(f"jobs must be an integer >= 1, got {jobs!r}")
    if ray_address is not None and backend != "ray":
        raise ConfigError("a Ray address needs the ray backend (--backend ray)")
    # Absolute folders: Ray workers (and a user's later cd) must not depend on this process's cwd.
    specs = [RunSpec(s.name, dict(s.config), str(Path(s.run_dir).resolve())) for s in specs]
    _check_unique(specs)

    results: dict[int, RunResult] = {}
    todo: list[int] = []
    for i, spec in enumerate(specs):
        if is_finished(spec):
            results[i] = RunResult(spec.name, spec.run_dir, "skipped", 0.0)
            _report(progress, results[i], len(results), len(specs))
        else:
            todo.append(i)
    if todo:
        # Each run is single-threaded when runs share the machine: on the 2-core
        # CI box, 2 runs x 2 torch threads oversubscribe the cores and every run
        # slows down (thread contention in small matmuls costs more than it gains).
        # A Ray task reserves exactly one CPU, so it gets one thread too.
        threads = 1 if (jobs > 1 or backend == "ray") else None
        submit = _run_ray if backend == "ray" else _run_local
        for i, result in submit([specs[i] for i in todo], todo, jobs, ray_address, threads):
            results[i] = result
            _report(progress, result, len(results), len(specs))
    return [results[i] for i in range(len(specs))]


def check_trained(result: RunResult) -> RunResult:
    """``result`` itself, or RuntimeError naming the run, its folder and its error where it failed."""
    if result.status == "failed":
        raise RuntimeError(f"training {result.name} into {result.run_dir} failed: {result.error}")
    return result


def train_all(specs: Sequence[RunSpec], jobs: int = 2, progress: bool = False) -> list[RunResult]:
    """:func:`run_all` on the local backend for callers that need every run trained: the first failed run (in the
    order of ``specs``) raises :func:`check_trained`'s RuntimeError."""
    return [check_trained(result) for result in run_all(specs, jobs=jobs, progress=progress)]


def _check_unique(specs: Sequence[RunSpec]) -> None:
    """Two specs writing one folder would corrupt it; refuse before starting anything."""
    seen: dict[str, str] = {}
    for spec in specs:
        if spec.run_dir in seen:
            raise ConfigError(f"runs {seen[spec.run_dir]!r} and {spec.name!r} share the folder {spec.run_dir}")
        seen[spec.run_dir] = spec.name


def _report(progress: bool, result: RunResult, done: int, total: int) -> None:
    if progress:
        extra = f": {result.error}" if result.error else ""
        print(
            f"[{done}/{total}] {result.name} {result.status} ({result.wall_time_s:.1f} s){extra}",
            file=sys.stderr,
            flush=True,
        )


def _run_local(specs: Sequence[RunSpec], index: Sequence[int], jobs: int, _address: str | None, threads: int | None):
    """Yield ``(index, RunResult)`` as local worker processes finish (in order, in this process, for one job)."""
    if min(jobs, len(specs)) == 1:
        # A spawned worker costs an interpreter and torch's import (seconds) and buys nothing when the runs
        # go one at a time; the caller's torch thread count is put back after each run, which sets its own.
        import torch

        caller_threads = torch.get_num_threads()
        for s, i in zip(specs, index):
            try:
                yield i, run_one(s.name, s.config, s.run_dir, threads)
            finally:
                torch.set_num_threads(caller_threads)
        return
    # spawn, not fork: forking a process that has imported torch (threads,
    # OpenMP state) can deadlock the child, and spawn behaves the same on every OS.
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(jobs, len(specs)), mp_context=ctx) as pool:
        futures = {pool.submit(run_one, s.name, s.config, s.run_dir, threads): (i, s) for s, i in zip(specs, index)}
        for future in as_completed(futures):
            i, spec = futures[future]
            try:
                yield i, future.result()
            except Exception as exc:  # the worker process itself died (killed, out of memory)
                yield i, RunResult(spec.name, spec.run_dir, "failed", 0.0, f"worker process died: {exc!r}")


def _run_ray(specs: Sequence[RunSpec], index: Sequence[int], jobs: int, address: str | None, threads: int | None):
    """Yield ``(index, RunResult)`` as Ray tasks finish."""
    try:
        import ray
    except ImportError:
        raise ConfigError("the ray backend needs `pip install .[ray]`") from None

    started_here = not ray.is_initialized()
    if started_here:
        if address is None:
            ray.init(num_cpus=jobs, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    try:
        # max_retries=0: run_one already turns exceptions into "failed"; a task
        # lost with its worker is reported once rather than silently restarted.
        task = ray.remote(num_cpus=1, max_retries=0)(run_one)
        pending = {task.remote(s.name, s.config, s.run_dir, threads): (i, s) for s, i in zip(specs, index)}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            i, spec = pending.pop(ready[0])
            try:
                yield i, ray.get(ready[0])
            except Exception as exc:  # the task's worker died
                yield i, RunResult(spec.name, spec.run_dir, "failed", 0.0, f"ray task failed: {exc}")
    finally:
        if started_here:
            ray.shutdown()


__all__ = [
    "BACKENDS",
    "RunResult",
    "RunSpec",
    "check_trained",
    "complete_rows",
    "is_finished",
    "run_all",
    "run_one",
    "train_all",
]
