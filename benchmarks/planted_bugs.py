"""Planted bugs in the code mutmut cannot reach: the numba-compiled slot (``@numba.njit`` functions, which mutmut 3
leaves alone as it does every decorated function) and the collision shield.

``python -m benchmarks.planted_bugs [--only 0 5 ...] [--out docs/results/mutation/compiled.csv]``: for each bug of
:data:`BUGS` a copy of the checkout (code and tests only, in a temporary folder: the checkout is never touched) gets
the one change, and the fast tests named beside it run there (``pytest -x``); a bug is *killed* when a test fails.
Writes one row per bug (file, the line as it is, the planted line, the tests, killed or survived, pytest's last
line).  One bug at a time, about 15 s each (numba compiles the changed loop).
"""

from __future__ import annotations

import argparse
import csv
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
KERNELS, SHIELD = "tests/test_pair_kernels.py", "tests/test_forming.py"

#: (file, the code as it is, the planted bug, the tests that must fail).
BUGS: tuple[tuple[str, str, str, str], ...] = (
    (
        "swarm_env/fused_slot.py",
        "excess = p_los * mu1 + (1.0 - p_los) * mu2",
        "excess = p_los * mu1 + p_los * mu2",
        KERNELS,
    ),
    (
        "swarm_env/fused_slot.py",
        "profile = p_0 * (1.0 + 3.0 * v2 / u_tip2)",
        "profile = p_0 * (1.0 + 2.0 * v2 / u_tip2)",
        KERNELS,
    ),
    ("swarm_env/fused_slot.py", "weight * max(vz, 0.0)", "weight * vz", KERNELS),
    ("swarm_env/fused_slot.py", " + pen_s * speed_excess[b, k]", "", KERNELS),
    (
        "swarm_env/fused_slot.py",
        "max(metrics[4, b] - metrics[5, b], 0.0), power",
        "metrics[4, b] - metrics[5, b], power",
        KERNELS,
    ),
    ("swarm_env/fused_slot.py", "(k_o * dist) ** alpha", "(k_o * dist) ** 2.0", KERNELS),
    ("swarm_env/fused_slot.py", "v2 / norm, time[b]", "v2 / norm, 0.0", KERNELS),
    (
        "swarm_env/pair_kernels.py",
        "            im += w[k] * np.sin(phase)",
        "            im += w[k] * np.cos(phase)",
        KERNELS,
    ),
    ("swarm_env/pair_kernels.py", "counts[k] += total", "counts[k] += 0.0", KERNELS),
    (
        "swarm_env/move_kernels.py",
        "if abs(coarse - current) < fine_m else coarse",
        "if abs(coarse - current) <= 2 * fine_m else coarse",
        KERNELS,
    ),
    (
        "swarm_env/move_kernels.py",
        "shift_mean = _pairwise_sum(shift, 0, k_count) / k_count",
        "shift_mean = 0.0",
        KERNELS,
    ),
    ("swarm_env/move_kernels.py", "abs(desired - new[b, k, d]) > 1e-9", "abs(desired - new[b, k, d]) > 1e-3", KERNELS),
    (
        "swarm_env/controllers/shield.py",
        "later = np.triu(close & moving[:, None] & moving[None, :], 1).any(axis=0)",
        "later = np.triu(close & moving[:, None] & moving[None, :], 1).any(axis=1)",
        SHIELD,
    ),
    (
        "swarm_env/controllers/shield.py",
        "away * ((separation + 1e-3) / norm)",
        "away * (separation / norm)",
        SHIELD,
    ),
    (
        "swarm_env/controllers/shield.py",
        "new = limit_speed(old, np.clip(new, low, high), config)",
        "new = np.clip(new, low, high)",
        SHIELD,
    ),
    ("swarm_env/controllers/shield.py", "            if still[mover]:\n", "            if False:\n", SHIELD),
)


def run_bug(index: int) -> dict[str, str]:
    """Plant bug ``index`` in a temporary copy of the checkout and run its tests there."""
    path, code, bug, tests = BUGS[index]
    with tempfile.TemporaryDirectory(prefix="planted-") as tmp:
        tree = Path(tmp) / "tree"
        for part in ("swarm_env", "agents", "train", "studies", "benchmarks", "tests", "pyproject.toml"):
            source = ROOT / part
            copy = shutil.copytree if source.is_dir() else shutil.copy2
            copy(source, tree / part, **({"ignore": shutil.ignore_patterns("__pycache__")} if source.is_dir() else {}))
        target = tree / path
        text = target.read_text()
        if text.count(code) != 1:
            raise ValueError(f"bug {index}: {code!r} occurs {text.count(code)} times in {path}, not once")
        target.write_text(text.replace(code, bug))
        result = subprocess.run(
            [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", tests],
            cwd=tree,
            capture_output=True,
            text=True,
        )
    lines = result.stdout.strip().splitlines() or [result.stderr.strip()[-200:]]
    return {
        "file": path,
        "code": code.strip(),
        "bug": bug.strip(),
        "tests": tests,
        "outcome": "killed" if result.returncode else "survived",
        "pytest": lines[-1],
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--only", type=int, nargs="*", default=[], help="indices of BUGS to plant (default: all)")
    p.add_argument("--out", default="docs/results/mutation/compiled.csv")
    args = p.parse_args()
    rows = []
    for i in args.only or range(len(BUGS)):
        rows.append(run_bug(i))
        print(i, rows[-1]["outcome"], rows[-1]["file"], rows[-1]["code"][:60], "|", rows[-1]["pytest"], flush=True)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp")
    with tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    tmp.replace(out)
    survived = [r for r in rows if r["outcome"] == "survived"]
    print(f"{len(rows) - len(survived)} of {len(rows)} killed; wrote {out}")


if __name__ == "__main__":
    main()
