"""One episode of random actions on the default config: per-step metrics and a rendered frame."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

from swarm_env import SharedRewardWrapper, SwarmConfig, parallel_env


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="results/demo", help="folder for frame.png and metrics.csv")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    env = SharedRewardWrapper(parallel_env(config=SwarmConfig(), render_mode="rgb_array"))
    env.reset(seed=args.seed)
    for agent in env.possible_agents:
        env.action_space(agent).seed(args.seed)
    rows = []
    print(f"{'slot':>4} {'R_SE':>6} {'R_bs':>6} {'R_eve':>6} {'G_bs':>6} {'G_eve':>6} {'E (J)':>8} {'reward':>8}")
    while env.agents:
        _, rewards, _, _, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
        i = infos["uav_0"]
        rows.append(
            [
                env.unwrapped.slot,
                i["secrecy_rate"],
                i["rate_bs"],
                i["rate_eve"],
                i["gain_bs"],
                i["gain_eve"],
                i["energy_j"],
                rewards["uav_0"],
            ]
        )
        print(
            f"{rows[-1][0]:>4d} "
            + " ".join(f"{v:>6.2f}" for v in rows[-1][1:6])
            + f" {rows[-1][6]:>8.1f} {rows[-1][7]:>8.3f}"
        )
    frame = env.render()
    import matplotlib.image

    matplotlib.image.imsave(out / "frame.png", frame)
    table = np.array(rows)
    tmp = out / "metrics.csv.tmp"
    np.savetxt(
        tmp,
        table,
        delimiter=",",
        fmt="%.6g",
        header="slot,secrecy_rate,rate_bs,rate_eve,gain_bs,gain_eve,energy_j,reward",
        comments="",
    )
    os.replace(tmp, out / "metrics.csv")
    print(f"mean secrecy rate {table[:, 1].mean():.3f} bps/Hz, mean energy {table[:, 6].mean():.1f} J/slot")
    print(f"wrote {out / 'frame.png'} and {out / 'metrics.csv'}")
    env.close()


if __name__ == "__main__":
    main()
