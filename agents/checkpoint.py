"""Crash-safe checkpoint files.

``atomic_save`` never leaves a torn file at ``path``: it writes a temp file in
the same directory (so ``os.replace`` is an atomic rename on one filesystem),
fsyncs it, renames it over ``path`` and fsyncs the directory so the rename
itself survives a power cut.

``load_checkpoint`` uses ``torch.load(weights_only=True)``, i.e. no arbitrary
code execution from a checkpoint, with a small allowlist so that the numpy
arrays / scalars our state dicts hold (replay buffer contents, PPO
normalisers) load too. Numpy ``Generator`` states are plain dicts of ints and
need no allowlisting.
"""

from __future__ import annotations

import copy
import os
import tempfile
from typing import IO, Any, Callable

import numpy as np

__all__ = ["atomic_save", "atomic_write", "load_checkpoint", "load_optimizer_state", "SAFE_NUMPY_GLOBALS"]


def _numpy_globals() -> list[Any]:
    # Taken from __reduce__ rather than imported by name: the module moved
    # from numpy.core to numpy._core in numpy 2.
    reconstruct = np.zeros(1).__reduce__()[0]
    scalar = np.float64(1.0).__reduce__()[0]
    dtypes = (
        np.bool_,
        np.int8,
        np.int16,
        np.int32,
        np.int64,
        np.uint8,
        np.uint16,
        np.uint32,
        np.uint64,
        np.float16,
        np.float32,
        np.float64,
    )
    return [reconstruct, scalar, np.ndarray, np.dtype] + [type(np.dtype(t)) for t in dtypes]


SAFE_NUMPY_GLOBALS: list[Any] = _numpy_globals()


def _fsync_dir(d: str) -> None:
    try:  # not supported on every platform / filesystem (e.g. Windows): best effort
        fd = os.open(d, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError:
        pass


def atomic_write(path: str | os.PathLike[str], write: Callable[[IO[bytes]], None]) -> None:
    """Write ``path`` all or nothing: ``write(f)`` fills a temp file in the same
    folder, which is fsynced and renamed over ``path``.

    On any failure (including KeyboardInterrupt) the temp file is removed and
    an existing ``path`` is untouched.  The file gets the usual umask mode.
    """
    path = os.fspath(path)
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-" + os.path.basename(path) + "-", dir=d)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    _fsync_dir(d)


def atomic_save(obj: Any, path: str | os.PathLike[str]) -> None:
    """``torch.save(obj)`` to ``path`` atomically (see :func:`atomic_write`)."""
    import torch  # here, not at the top: atomic_write alone (the CLI's logs) needs no torch

    atomic_write(path, lambda f: torch.save(obj, f))


def load_optimizer_state(optimizer: Any, state: Any) -> None:
    """``optimizer.load_state_dict`` on a deep copy of ``state``.

    torch keeps the moment tensors of a state dict it is given wherever their dtype and device already fit, so a
    learner loaded from another live learner's ``state_dict()`` would step the same Adam moments as its source
    (both drift; measured: actions 1e-4 apart a few updates after such a resume).  A checkpoint read from a file
    is unaffected; the copy makes the in-memory round trip resume exactly too.
    """
    optimizer.load_state_dict(copy.deepcopy(state))


def load_checkpoint(path: str | os.PathLike[str], map_location: Any = "cpu") -> Any:
    """Load a file written by :func:`atomic_save` (or ``torch.save``).

    Raises ``ValueError`` naming ``path`` if it is missing, truncated/corrupt,
    or holds types outside the weights-only allowlist.
    """
    import torch

    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ValueError(f"checkpoint {path!r} does not exist or is not a file")
    try:
        with torch.serialization.safe_globals(SAFE_NUMPY_GLOBALS):
            return torch.load(path, map_location=map_location, weights_only=True)
    except Exception as e:  # zipfile / pickle / EOF / allowlist errors all mean "unusable file"
        raise ValueError(f"checkpoint {path!r} could not be loaded ({type(e).__name__}: {e})") from e
