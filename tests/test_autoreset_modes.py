"""SwarmVectorEnv's autoreset modes against Gymnasium's own SyncVectorEnv of FlatSwarmEnvs, mode by mode."""

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from swarm_env import FlatSwarmEnv, SwarmConfig
from swarm_env.vector import SwarmVectorEnv

CFG = SwarmConfig(num_uavs=2, episode_length=3)


@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_every_autoreset_mode_matches_gymnasiums_sync_vector_env(mode):
    ours = SwarmVectorEnv(CFG, num_envs=2, autoreset_mode=mode)
    ref = gymnasium.vector.SyncVectorEnv([lambda: FlatSwarmEnv(CFG)] * 2, autoreset_mode=mode)
    assert ours.autoreset_mode == mode and ours.metadata["autoreset_mode"] == mode
    o1, _ = ours.reset(seed=5)
    o2, _ = ref.reset(seed=5)
    np.testing.assert_array_equal(o1, o2)
    rng = np.random.default_rng(0)
    for t in range(10):
        if mode == AutoresetMode.DISABLED and t > 0 and t % 3 == 0:
            mask = np.array([True, t % 2 == 0])
            if not mask[1]:
                mask = np.array([True, True])
            o1, i1 = ours.reset(seed=[11 + t, 12 + t], options={"reset_mask": mask.copy()})
            o2, i2 = ref.reset(seed=[11 + t, 12 + t], options={"reset_mask": mask.copy()})
            np.testing.assert_array_equal(o1, o2)
        a = rng.uniform(-1, 1, (2, 8)).astype(np.float32)
        r1, r2 = ours.step(a), ref.step(a)
        np.testing.assert_array_equal(r1[0], r2[0])
        np.testing.assert_allclose(r1[1], r2[1], rtol=1e-12)
        np.testing.assert_array_equal(r1[2], r2[2])
        np.testing.assert_array_equal(r1[3], r2[3])
        np.testing.assert_allclose(r1[4]["secrecy_rate"], r2[4]["secrecy_rate"], rtol=1e-12)
        assert ("final_obs" in r1[4]) == ("final_obs" in r2[4])
        if "final_obs" in r2[4]:
            done = r2[4]["_final_obs"]
            np.testing.assert_array_equal(r1[4]["_final_obs"], done)
            for i in np.flatnonzero(done):
                np.testing.assert_array_equal(r1[4]["final_obs"][i], r2[4]["final_obs"][i])
            np.testing.assert_allclose(
                r1[4]["final_info"]["secrecy_rate"][done], r2[4]["final_info"]["secrecy_rate"][done], rtol=1e-12
            )


def test_disabled_mode_refuses_to_step_an_ended_env_and_bad_masks():
    env = SwarmVectorEnv(CFG, num_envs=2, autoreset_mode=AutoresetMode.DISABLED)
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.zeros((2, 8), dtype=np.float32))
    with pytest.raises(ValueError, match=r"envs \[0, 1\] have ended"):
        env.step(np.zeros((2, 8), dtype=np.float32))
    with pytest.raises(ValueError, match="reset_mask"):
        env.reset(options={"reset_mask": np.array([1, 0])})
    with pytest.raises(ValueError, match="at least one True"):
        env.reset(options={"reset_mask": np.zeros(2, dtype=bool)})
    with pytest.raises(ValueError, match="autoreset_mode must be one of"):
        SwarmVectorEnv(CFG, num_envs=2, autoreset_mode="later")
