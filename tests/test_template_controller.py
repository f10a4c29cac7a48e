"""The searched template as a controller and a teacher (:mod:`swarm_env.controllers.template`)."""

import numpy as np
import pytest


def test_her_frame_template_flies_a_line_pointed_at_her_with_the_phases_it_holds():
    """A template along the first axis becomes a line through the centre pointed at the eavesdropper, its UAVs
    at the template's spacing, each UAV's phase at her the constant asked (the phase snap's arithmetic by hand)."""
    import numpy as np

    from swarm_env import SwarmConfig
    from swarm_env.controllers.template import TEMPLATE_SCALE_M, parameter_count
    from swarm_env.controllers.template import template_actions as actions
    from swarm_env.slot import formation_move, phase_gradient

    cfg = SwarmConfig(num_uavs=4, action_mode="formation")
    k = cfg.num_uavs
    theta = np.zeros(parameter_count("her_frame", k))  # the anchor at the area's centre, where the swarm is
    theta[3 : 3 + 3 * k : 3] = np.array([-1.5, -0.5, 0.5, 1.5]) * 1.6 / TEMPLATE_SCALE_M  # 1.6 m apart
    phases = np.array([0.5, -0.5, -0.5, 0.5])
    theta[3 + 3 * k : 3 + 4 * k] = np.arctanh(phases)
    theta[3 + 4 * k :] = 5.0  # weights ~1
    positions = np.array([20.0, 20.0, 110.0]) + np.array([[-2.4, 0, 0], [-0.8, 0, 0], [0.8, 0, 0], [2.4, 0, 0]])
    eve = np.array([80.0, -60.0, 0.0])
    a = actions("her_frame", theta[None], positions[None], eve[None], cfg)[0]
    flown, _ = formation_move(positions, a, eve, cfg)
    centre = flown.mean(axis=0)
    np.testing.assert_allclose(centre, positions.mean(axis=0), atol=1e-6)
    direction = (eve - centre) / np.linalg.norm(eve - centre)
    offsets = flown - centre
    along = offsets @ direction
    assert np.ptp(np.diff(along)) < 0.2 and abs(np.diff(along).mean() - 1.6) < 0.1  # the spacing, up to the snap
    assert np.abs(offsets - along[:, None] * direction).max() < 0.15  # on the line, up to the snap's sub-turn move
    psi = cfg.phase_constant * offsets @ phase_gradient(centre, eve, cfg)
    residual = np.angle(np.exp(1j * (psi - np.pi * phases)))
    assert np.ptp(np.unwrap(residual)) < 1e-6


def test_the_shuttle_flies_to_the_far_end_of_its_track():
    import numpy as np

    from swarm_env import SwarmConfig
    from swarm_env.controllers.template import STRIDE_SCALE_M, parameter_count
    from swarm_env.controllers.template import template_actions as actions
    from swarm_env.slot import formation_move

    cfg = SwarmConfig(num_uavs=2, action_mode="formation")
    theta = np.zeros(parameter_count("her_frame", 2, shuttle=True))  # anchor at the area's centre (20, 20, 110)
    theta[3:9] = [0.0, -0.3, 0.0, 0.0, 0.3, 0.0]  # two UAVs 1.8 m apart across her
    theta[-3:] = np.array([8.0, 0.0, 0.0]) / STRIDE_SCALE_M  # the far end 8 m along +x
    eve = np.array([100.0, 20.0, 0.0])
    at_anchor = np.array([[20.0, 19.1, 110.0], [20.0, 20.9, 110.0]])
    moved, _ = formation_move(
        at_anchor, actions("her_frame", theta[None], at_anchor[None], eve[None], cfg, True)[0], eve, cfg
    )
    np.testing.assert_allclose(moved.mean(axis=0), [28.0, 20.0, 110.0], atol=1e-6)
    back, _ = formation_move(moved, actions("her_frame", theta[None], moved[None], eve[None], cfg, True)[0], eve, cfg)
    np.testing.assert_allclose(back.mean(axis=0), [20.0, 20.0, 110.0], atol=1e-6)


def _line(k: int, seed: int = 4) -> list[float]:
    from swarm_env.controllers.template import parameter_count

    return np.random.default_rng(seed).standard_normal(parameter_count("her_line", k)).tolist()


def test_each_uav_reads_its_own_row_of_the_template_from_its_own_observation():
    """A teacher for the ctde clone: UAV k's action decoded from its own observation alone is row k of the action
    the template takes on the simulator's true positions and her true position (up to the observation's float32
    rounding of metres)."""
    from swarm_env import SwarmConfig
    from swarm_env.array_env import SwarmArrayEnv
    from swarm_env.controllers.template import TemplateController

    cfg = SwarmConfig(num_uavs=4, action_mode="formation", episode_length=6)
    teacher = TemplateController(cfg, _line(4))
    env = SwarmArrayEnv(cfg)
    obs, _ = env.reset(seed=11)
    for _ in range(3):
        positions, _weights, eve = env.joint_state()
        truth = teacher.act(positions, eve)
        from_obs = teacher.act_on_observations(obs.obs[None])[0]
        np.testing.assert_allclose(from_obs, truth, atol=2e-3)
        from_state = teacher.act_on_states(obs.state[None])[0].reshape(truth.shape)
        np.testing.assert_allclose(from_state, truth, atol=2e-3)
        obs, *_ = env.step(truth)


@pytest.mark.parametrize(
    ("options", "named"),
    [({}, "theta"), ({"theta": [0.0] * 5}, "theta must be 26"), ({"theta": [float("nan")] * 26}, "finite")],
)
def test_a_template_teacher_without_a_whole_finite_theta_is_refused_by_name(options, named):
    from train.config import ConfigError, TrainConfig

    with pytest.raises(ConfigError, match=named):
        TrainConfig(algo="dagger", env={"action_mode": "formation"}, teacher="template", demonstrator=options)


def test_the_levers_on_a_template_clone_take_their_demonstrations_from_that_template(tmp_path):
    """The mission's chain from a searched teacher: its planned and refined bases keep the template as the teacher,
    and the mission's demonstrations are the template's flights (their return is the template's own return on the
    demonstration seed, flown as a controller)."""
    import dataclasses
    import json

    from swarm_env.controllers.template import TemplateController
    from swarm_env.evaluation import evaluate_controller
    from train.demonstrations import demonstration_seed, demonstrations
    from train.finetune import lever_config, mission_config, refined_base_config
    from train.main_job import clone_config

    theta = _line(8)
    clone = dataclasses.replace(clone_config(2, 0), teacher="template", demonstrator={"theta": theta})
    (tmp_path / "config.json").write_text(json.dumps(clone.to_dict()))
    (tmp_path / "checkpoint.pt").write_bytes(b"")  # configs check the file is there; nothing loads it here
    for base in (lever_config("dagger: slot planner", str(tmp_path), 2), refined_base_config(str(tmp_path), 2)):
        assert base.teacher == "template" and base.demonstrator == {"theta": theta}
    mission = mission_config(str(tmp_path), 2)
    assert mission.algo == "gdmtd3" and mission.demonstrations_from == "template" and mission.demonstrations > 0
    swarm = mission.swarm_config().replace(episode_length=5)
    demos = demonstrations(swarm, 1, seed=3, setting=mission.setting, source="template", **mission.demonstrator)
    flown = evaluate_controller(
        swarm, TemplateController(swarm, theta), 1, seed_base=demonstration_seed(3, 0), action_mode="formation"
    )
    assert abs(demos["team_reward"][0] - flown[0]["reward"]) < 1e-3 * max(1, abs(flown[0]["reward"]))
