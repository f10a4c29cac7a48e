"""The client examples in examples/ run end to end on a tiny budget and print their one-line result."""

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
RESULT = re.compile(
    r"^evaluated secrecy rate: (-?\d+\.\d{3}) bps/Hz per slot over (\d+) episodes \(seeds (\d+)\.\.\d+\); "
    r"on the same episodes all-zero actions \(hover\) (\d+\.\d{3}), uniformly random actions (\d+\.\d{3})$"
)


def run_example(script: str, *argv: str) -> float:
    out = subprocess.run(
        [sys.executable, str(EXAMPLES / script), *argv, "--seed", "1", "--eval-episodes", "1"],
        capture_output=True,
        text=True,
        timeout=180,
        cwd=EXAMPLES.parent,
    )
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-4000:]
    last = out.stdout.strip().splitlines()[-1]
    match = RESULT.match(last)
    assert match, f"last line {last!r} is not the result line"
    assert match.group(2) == "1"
    rate = float(match.group(1))
    assert math.isfinite(rate) and rate >= 0.0  # a secrecy rate is never negative
    # The baselines printed beside it are the hovering swarm's on those very episodes (the examples' K = 4).
    from swarm_env import FlatSwarmEnv, SwarmConfig

    env, seed = FlatSwarmEnv(SwarmConfig(num_uavs=4)), int(match.group(3))
    obs, _ = env.reset(seed=seed)
    slots, done = [], False
    while not done:
        obs, _, terminated, truncated, info = env.step(np.zeros(env.action_space.shape, np.float32))
        slots.append(info["secrecy_rate"])
        done = terminated or truncated
    assert float(match.group(4)) == pytest.approx(np.mean(slots), abs=5e-4)
    return rate


def test_torchrl_mappo():
    pytest.importorskip("torchrl")
    run_example(
        "torchrl_mappo.py",
        "--total-frames",
        "400",
        "--frames-per-batch",
        "200",
        "--minibatch-size",
        "100",
        "--epochs",
        "1",
    )


def test_sb3_ppo_flat():
    pytest.importorskip("stable_baselines3")
    run_example("sb3_ppo_flat.py", "--total-steps", "200", "--n-steps", "200")


def test_sb3_ppo_multiagent():
    pytest.importorskip("stable_baselines3")
    run_example("sb3_ppo_multiagent.py", "--total-steps", "400", "--n-steps", "50")


def test_cleanrl_td3_vector():
    run_example("cleanrl_td3_vector.py", "--total-steps", "400", "--learning-starts", "200", "--batch-size", "32")


def test_morl_baselines_capql_on_the_mo_env():
    """MORL-Baselines' CAPQL trains unmodified on SwarmCB-MO-Flat-v0; the hovering swarm's scores printed beside
    it are the closed forms: it spends exactly one hover unit per slot, so against the reference (0, -1.5) its
    hypervolume is 0.5 s and its expected utility over symmetric weights (w, 1 - w) is 0.5 s - 0.5."""
    pytest.importorskip("morl_baselines")
    out = subprocess.run(
        [
            sys.executable,
            str(EXAMPLES / "morl_capql.py"),
            "--total-steps",
            "300",
            "--learning-starts",
            "200",
            "--eval-episodes",
            "1",
            "--weights",
            "3",
            "--seed",
            "1",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=EXAMPLES.parent,
    )
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-4000:]
    lines = out.stdout.strip().splitlines()
    score = re.compile(r"hypervolume (-?\d+\.\d{3}), expected utility (-?\d+\.\d{3})$")
    hover = score.search(next(line for line in lines if "hovering swarm" in line))
    front = score.search(lines[-1])
    assert lines[-1].startswith("CAPQL front (3 weights, 1 episodes each)") and front
    assert float(front.group(1)) >= 0.0 and math.isfinite(float(front.group(2)))
    from swarm_env import SwarmConfig
    from swarm_env.evaluation import baseline_secrecy

    s = baseline_secrecy(SwarmConfig(num_uavs=4), [4_000_000_000])["zero"]
    assert float(hover.group(1)) == pytest.approx(0.5 * s, abs=1e-3)
    assert float(hover.group(2)) == pytest.approx(0.5 * s - 0.5, abs=1e-3)


@pytest.mark.parametrize("algo", ["mappo", "ippo"])
def test_skrl_mappo_and_ippo(algo):
    pytest.importorskip("skrl")
    run_example("skrl_mappo.py", "--timesteps", "400", "--algo", algo)
