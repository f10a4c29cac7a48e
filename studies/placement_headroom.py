"""What is left to learn under position errors: the error-aware E-null controller's placement against every other.

Under ``position_error_std_m`` every UAV's error is fresh each slot and unobserved, so a policy cannot correct it;
the expected power of a nominal zero is ``K (1 - e^{-s^2})`` whatever the formation, and full weights are best
whenever the BS's channel beats hers (:meth:`swarm_env.controllers.multinull.MultiNullController.expected_secrecy`).
What a policy still chooses is where the swarm flies.  This study flies, on the same paired episodes (each the
same start, walk and error draws for every policy, the noise being counter-based), the error-aware controller
(its place the best of a ``grid``-point grid of the area by the expected secrecy), the same on a finer grid, the
error-blind one (the corner with the best BS channel, under the ceiling) and the formation held at each of the
area's eight corners, and reports each one's paired difference from the error-aware controller with its standard
error.

Writes ``OUT/placement.csv`` (one row per policy and episode) and ``OUT/summary.md``.

Run (from the repository's root, as it imports the paired difference of ``studies/imperfect_paired.py``; this is
``studies/placement_headroom.py``): ``python -m studies.placement_headroom [--position-error 0.01] [--episodes 20]
[--seed-base 2500000000] [--out runs/placement_headroom]``
"""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path

import numpy as np

from studies.imperfect_paired import paired
from swarm_env.config import SwarmConfig
from swarm_env.controllers.multinull import MultiNullController
from swarm_env.evaluation import METRICS, VALIDATION_SEED_BASE, evaluate_controller
from train.logs import atomic_write_rows, atomic_write_text


class HeldAt(MultiNullController):
    """The E-null controller with its anchor fixed at ``place (3,)`` m (clipped inside the area as any anchor)."""

    def __init__(self, config: SwarmConfig, place) -> None:
        super().__init__(config)
        self.place_m = np.asarray(place, dtype=np.float64)

    def anchor(self, now: np.ndarray, eves: np.ndarray) -> np.ndarray:
        return self.place_m.copy()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--position-error", type=float, default=0.01, help="m, per axis")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--seed-base", type=int, default=VALIDATION_SEED_BASE)
    p.add_argument("--out", default="runs/placement_headroom")
    args = p.parse_args()
    if not args.position_error > 0:
        p.error(f"--position-error must be > 0 m, got {args.position_error}")
    if args.episodes < 2:
        p.error(f"--episodes must be >= 2 (a paired standard error), got {args.episodes}")
    cfg = SwarmConfig(position_error_std_m=args.position_error)
    low, high = (np.asarray(b, dtype=np.float64) for b in cfg.uav_bounds)
    policies = {
        "error-aware (grid 9)": MultiNullController(cfg, error_aware=True),
        "error-aware (grid 17)": MultiNullController(cfg, error_aware=True, grid=17),
        "error-blind": MultiNullController(cfg),
    }
    for corner in itertools.product(*zip(low, high)):
        policies[f"held at ({corner[0]:g}, {corner[1]:g}, {corner[2]:g}) m"] = HeldAt(cfg, corner)
    runs = {name: evaluate_controller(cfg, c, args.episodes, args.seed_base) for name, c in policies.items()}
    reference = [r["secrecy_rate"] for r in runs["error-aware (grid 9)"]]
    rows, lines = [], []
    for name, results in runs.items():
        rows += [dict(policy=name, episode=i, **{k: r[k] for k in METRICS}) for i, r in enumerate(results)]
        rate = [r["secrecy_rate"] for r in results]
        d, se = paired(rate, reference)
        lines.append(f"| {name} | {np.mean(rate):.3f} | {d:+.3f} ± {se:.3f} |")
        print(lines[-1], flush=True)
    out = Path(args.out)
    atomic_write_rows(out / "placement.csv", rows, lineterminator="\n")
    text = (
        f"Secrecy rate (bps/Hz per slot) under {1000 * args.position_error:g} mm of position error, K = 8, E = 1, on "
        f"{args.episodes} paired episodes (seeds {args.seed_base} + i); difference from the error-aware controller: "
        "mean ± standard error of the episode-by-episode difference.\n\n"
        "| policy | secrecy | minus error-aware (grid 9) |\n|---|---|---|\n" + "\n".join(lines) + "\n"
    )
    atomic_write_text(out / "summary.md", text)
    print(text)


if __name__ == "__main__":
    main()
