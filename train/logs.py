"""Crash-safe run files: atomic JSON, an append-only CSV log, optional TensorBoard."""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path
from typing import Any, Iterable, Mapping

from agents.checkpoint import atomic_write


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` via a temp file and ``os.replace``: never a torn file."""
    atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))


def atomic_write_rows(path: str | Path, rows: Iterable[Mapping[str, Any]], lineterminator: str = "\r\n") -> None:
    """``rows`` (dicts with the first one's keys) as a CSV with a header line, written atomically (a study's
    table rewritten after every evaluation is never torn)."""
    rows = list(rows)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]) if rows else [], lineterminator=lineterminator)
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_text(path, buf.getvalue())


def write_json(path: str | Path, data: Any) -> None:
    atomic_write_text(path, json.dumps(data, indent=2, sort_keys=False) + "\n")


def read_json(path: str | Path) -> Any:
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"{path} does not exist") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path} is not valid JSON: {exc}") from None


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux; elsewhere what the ``platform`` module knows)."""
    import platform

    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            found = next((ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")), None)
    except OSError:  # not Linux
        found = None
    return found or platform.processor() or platform.machine()


def numpy_simd() -> str:
    """The highest SIMD extension numpy dispatches to on this CPU (``AVX512_SKX``, ``AVX2``, ...), or its
    compiled baseline when it dispatches to none."""
    import numpy as np

    core = (getattr(np, "_core", None) or np.core)._multiarray_umath  # numpy < 2 names it np.core
    found = [k for k in core.__cpu_dispatch__ if core.__cpu_features__.get(k)]
    return found[-1] if found else "+".join(core.__cpu_baseline__)


def provenance() -> dict[str, Any]:
    """Where a result was computed: the Python and package versions, the CPU model, torch's CPU capability and
    numpy's SIMD level.

    A learned policy reproduces to every digit only on the same matrix-multiply kernels, which MKL picks by CPU
    (docs/reproducibility.md), so a results file says which CPU gave it."""
    import platform
    from importlib import metadata

    import torch

    versions = {}
    for name in ("numpy", "torch", "gymnasium", "pettingzoo", "supersuit"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {
        "python": platform.python_version(),
        "packages": versions,
        "cpu": cpu_model(),
        "cpu_count": os.cpu_count(),
        "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "numpy_simd": numpy_simd(),
    }


class CsvLog:
    """One row per line, flushed and fsynced as written, so a crash loses at most
    the row being written; :meth:`truncate` cuts it back to a checkpoint's rows.

    A value of ``None`` is written as an empty cell (a figure that does not exist
    for that row, e.g. a loss before the first update). A file whose header is a
    leading part of ``columns`` (a log written before columns were added) gains
    the new columns, empty in its old rows, so such a run can still be resumed.
    """

    def __init__(self, path: str | Path, columns: Iterable[str]) -> None:
        self.path = Path(path)
        self.columns = list(columns)
        if not self.path.exists() or self.path.stat().st_size == 0:
            atomic_write_text(self.path, ",".join(self.columns) + "\n")
        else:
            with self.path.open(newline="", encoding="utf-8") as fh:
                header = next(csv.reader(fh), [])
            if header != self.columns and header and header == self.columns[: len(header)]:
                self._add_columns(header)
            elif header != self.columns:
                raise ValueError(f"{self.path} has columns {header}, expected {self.columns}")

    def _add_columns(self, header: list[str]) -> None:
        """Rewrite (atomically) a log with the older, shorter ``header`` under the full column set."""
        old, self.columns = self.columns, header
        rows = self.rows()  # complete rows under the old header (a torn last line is dropped)
        self.columns = old
        lines = [",".join(self.columns)] + [",".join(r.get(c, "") for c in self.columns) for r in rows]
        atomic_write_text(self.path, "\n".join(lines) + "\n")

    def rows(self) -> list[dict[str, str]]:
        """Complete rows (a torn last line from a crash is dropped)."""
        with self.path.open(newline="", encoding="utf-8") as fh:
            lines = fh.read().split("\n")
        body = [ln for ln in lines[1:-1] if ln]  # the text after the last newline may be torn
        return [dict(zip(self.columns, r)) for r in csv.reader(body) if len(r) == len(self.columns)]

    def truncate(self, keep: int) -> None:
        """Keep the first ``keep`` rows (rewritten atomically)."""
        rows = self.rows()[:keep]
        lines = [",".join(self.columns)] + [",".join(r[c] for c in self.columns) for r in rows]
        atomic_write_text(self.path, "\n".join(lines) + "\n")

    def append(self, row: Mapping[str, Any]) -> None:
        missing = [c for c in self.columns if c not in row]
        if missing:
            raise ValueError(f"log row lacks columns {missing}")
        text = ",".join(_fmt(row[c]) for c in self.columns) + "\n"
        with self.path.open("a", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())


def _fmt(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


class Scalars:
    """TensorBoard scalars when tensorboard is installed; otherwise a no-op."""

    def __init__(self, log_dir: str | Path) -> None:
        try:
            from torch.utils.tensorboard import SummaryWriter
        except Exception:  # tensorboard is an optional extra
            self._writer = None
        else:
            self._writer = SummaryWriter(log_dir=str(log_dir))

    @property
    def enabled(self) -> bool:
        return self._writer is not None

    def log(self, values: Mapping[str, float], step: int, prefix: str = "") -> None:
        if self._writer is None:
            return
        for key, value in values.items():
            self._writer.add_scalar(f"{prefix}{key}", value, step)

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()


__all__ = ["CsvLog", "Scalars", "atomic_write_text", "read_json", "write_json"]
