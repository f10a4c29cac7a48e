"""The E-null controller's cruise and its formation-mode demonstrator: the zeros held while the swarm flies at the
rotor's cheapest speed, the phase-locked design, the held multiples, labels read from any observation, and the
``teacher`` option of the DAgger recipe."""

import math

import numpy as np
import pytest

from swarm_env import FlatSwarmEnv, SwarmArrayEnv, SwarmConfig, physics
from swarm_env.controllers.demonstrator import positions_from_observation, positions_from_state
from swarm_env.controllers.flight import min_power_speed
from swarm_env.controllers.multinull import MultiNullController
from swarm_env.controllers.multinull_demonstrator import ENullDemonstrator
from swarm_env.evaluation import evaluate_controller, summarise
from swarm_env.slot import formation_move, velocity_move
from train.config import ConfigError, TrainConfig

CFG = SwarmConfig(num_uavs=8, num_eavesdroppers=2)
SEEDS = 7_400  # test episodes, far from the evaluation and validation seeds


def _af(positions, eve, cfg):
    """|AF| / K at ``eve``, the beam steered at the BS from the array's centre, every weight 1."""
    centre = positions.mean(axis=0)
    to_bs, to_eve = np.asarray(cfg.bs_position) - centre, eve - centre
    return float(np.abs(physics.array_factor(positions, np.ones(len(positions)), to_bs, to_eve, cfg)) / len(positions))


def test_cruising_flies_the_least_power_speed_and_keeps_the_zeros():
    """Once formed, the centre shuttles one stride of ``min_power_speed * delta_t`` along x, so every UAV's
    energy per slot is within 5 % of the level-flight power at that speed (the rotor model's minimum), below
    hovering's, and each eavesdropper stays on a zero of the formation flown."""
    cfg = CFG.replace(episode_length=40)
    controller = MultiNullController(cfg, cruise_speed=None)
    v = min_power_speed(cfg)
    p_cruise = float(physics.flight_power(np.array([[v, 0.0, 0.0]]), cfg)[0]) * cfg.slot_duration
    p_hover = float(physics.flight_power(np.zeros((1, 3)), cfg)[0]) * cfg.slot_duration
    assert p_cruise < 0.8 * p_hover
    env = FlatSwarmEnv(cfg)
    env.reset(seed=SEEDS)
    centres = []
    for t in range(40):
        positions, _, eves = env.joint_state()
        action = controller.act(positions, eves)
        _, _, _, _, info = env.step(action.reshape(-1))
        new, _, _ = env.joint_state()
        centres.append(new.mean(axis=0))
        if t >= 10:
            assert info["energy_j"] == pytest.approx(cfg.num_uavs * p_cruise, rel=0.05)
            for eve in eves:  # the zeros were planned for where she was: still deep where she is seen
                assert _af(new, eve, cfg) < 1e-4  # float32 actions: micrometres
    strides = np.linalg.norm(np.diff(np.array(centres[10:]), axis=0)[:, :2], axis=-1)
    np.testing.assert_allclose(strides, v * cfg.slot_duration, rtol=0.02)


def test_cruising_costs_less_than_hovering_and_little_secrecy():
    """On the same two episodes: cruising saves at least 15 % of the energy and keeps 97 % of the secrecy."""
    cfg = CFG.replace(episode_length=40)
    hover = summarise(evaluate_controller(cfg, MultiNullController(cfg), 2, seed_base=SEEDS))
    cruise = summarise(evaluate_controller(cfg, MultiNullController(cfg, cruise_speed=None), 2, seed_base=SEEDS))
    assert cruise["energy_j"]["mean"] < 0.85 * hover["energy_j"]["mean"]
    assert cruise["secrecy_rate"]["mean"] > 0.97 * hover["secrecy_rate"]["mean"]


@pytest.mark.parametrize("eves", [2, 3])
def test_the_phase_locked_formation_zeros_every_eavesdropper_with_the_first_ones_pattern(eves):
    """With ``phase_lock`` each UAV's phase at the first eavesdropper, ``c_p d_k . (u_E0 - u_B)``, is pi times
    the parity of its bits of her factors (up to one common phase), and every eavesdropper still sits on a
    zero (worked from the array factor's definition, eq. (4))."""
    cfg = CFG.replace(num_eavesdroppers=eves)
    controller = MultiNullController(cfg, phase_lock=True, assignment="fixed")
    rng = np.random.default_rng(eves)
    centre = np.array([38.0, 38.0, 100.0])
    bs = np.asarray(cfg.bs_position, dtype=float)
    for _ in range(5):
        positions = rng.uniform([-200, -200, 0], [240, 240, 0], (eves, 3))
        offsets, unzeroed = controller.formation(centre, positions)
        assert unzeroed == 0
        g0 = physics.unit_vector(positions[0] - centre) - physics.unit_vector(bs - centre)
        mine = [i for i in range(3) if i % eves == 0]
        parity = controller.bits[:, mine].sum(axis=1) % 2
        residue = cfg.phase_constant * offsets @ g0 - math.pi * parity
        spread = np.angle(np.exp(1j * (residue - residue[0])))
        assert np.abs(spread).max() < 1e-6
        for eve in positions:
            assert _af(centre + offsets, eve, cfg) < 1e-6


def test_the_demonstrator_flies_the_controllers_swarm_with_a_constant_phase_label():
    """In the formation mode the demonstrator's action moves the swarm where the (velocity-mode) controller
    would, to a micrometre: the env's phase snap adds nothing to a locked formation; its phase channel is
    the +-1/2 pattern in every slot."""
    cfg = CFG.replace(action_mode="formation", observation="phase", episode_length=30)
    demo = ENullDemonstrator(cfg)
    controller = demo.controller
    env = FlatSwarmEnv(cfg)
    env.reset(seed=SEEDS + 1)
    velocity_cfg = cfg.replace(action_mode="velocity")
    for t in range(20):
        positions, _, eves = env.joint_state()
        action = demo.act(positions, eves)
        assert set(np.round(action[:, 9], 6)) <= {-0.5, 0.5}
        flown, _ = formation_move(positions, action.astype(np.float64), eves[0], cfg)
        planned, _ = velocity_move(positions, controller.act(positions, eves).astype(np.float64), velocity_cfg)
        if t >= 5:  # formed: the snap is (numerically) nothing
            assert np.abs(flown - planned).max() < 1e-3
        env.step(action.reshape(-1))


def test_holding_the_multiples_removes_the_formations_jumps():
    """Along one episode after the assembly, the shortest-multiple design steps some UAV's place by more than
    30 cm in over 10 % of the slots at E = 1 (the odd multiple follows her angle); the held one in at most 2."""
    cfg = SwarmConfig(num_uavs=8, action_mode="formation", observation="phase", episode_length=60)
    jumps = {}
    for hold in (False, True):
        demo = ENullDemonstrator(cfg, hold=hold)
        env = FlatSwarmEnv(cfg)
        env.reset(seed=SEEDS + 2)
        prev, count = None, 0
        for t in range(60):
            positions, _, eves = env.joint_state()
            action = demo.act(positions, eves)
            if prev is not None and t > 10:
                count += int(np.any(np.abs(action[:, 3:6] - prev[:, 3:6]) * 40.0 > 0.3))
            prev = action
            env.step(action.reshape(-1))
        jumps[hold] = count
    assert jumps[False] > 5
    assert jumps[True] <= 2


def test_labels_read_every_eavesdropper_from_the_state_and_each_observation():
    cfg = CFG.replace(num_eavesdroppers=3, action_mode="formation", observation="phase", episode_length=10)
    demo = ENullDemonstrator(cfg)
    flat, arr = FlatSwarmEnv(cfg), SwarmArrayEnv(cfg)
    state, _ = flat.reset(seed=SEEDS + 3)
    obs, _ = arr.reset(seed=SEEDS + 3)
    positions, _, eves = flat.joint_state()
    assert eves.shape == (3, 3)
    decoded, decoded_eves = positions_from_state(state[None], cfg)
    assert decoded_eves.shape == (1, 3, 3)
    assert np.abs(decoded_eves[0] - eves).max() < 1e-3 and np.abs(decoded[0] - positions).max() < 1e-4
    own, own_eves = positions_from_observation(obs.obs[5], 5, cfg)
    assert np.abs(own_eves - eves).max() < 1e-3 and np.abs(own - positions).max() < 1e-4
    truth = demo.act(positions, eves)
    np.testing.assert_allclose(demo.act_on_states(state[None])[0], truth.reshape(-1), atol=2e-3)
    np.testing.assert_allclose(demo.act_on_observations(obs.obs[None])[0], truth, atol=2e-3)


def test_the_recipe_takes_the_enull_teacher_and_bad_options_are_named():
    env = {"observation": "phase", "action_mode": "formation", "num_eavesdroppers": 2}
    cfg = TrainConfig(algo="dagger", teacher="multinull", env=env, demonstrator={"assignment": "strongest"})
    teacher = cfg.make_demonstrator()
    assert isinstance(teacher, ENullDemonstrator) and teacher.controller.assignment_rule == "strongest"
    with pytest.raises(ConfigError, match="teacher 'oracle'"):
        TrainConfig(algo="dagger", teacher="oracle", env=env)
    with pytest.raises(ConfigError, match="demonstrator: .*pattern"):
        TrainConfig(algo="dagger", teacher="multinull", env=env, demonstrator={"pattern": "thue_morse"})
    with pytest.raises(ConfigError, match="apg"):
        TrainConfig(algo="apg", teacher="multinull", env=env)
    with pytest.raises(ValueError, match="cruise_speed"):
        MultiNullController(CFG, cruise_speed=25.0)
    with pytest.raises(ValueError, match="assignment"):
        MultiNullController(CFG, assignment="nearest")


# ------------------------------------------------------------------ formation_phases="every"
EVERY = SwarmConfig(num_uavs=8, num_eavesdroppers=3, action_mode="formation", formation_phases="every")


def test_every_mode_gives_each_uav_its_phase_at_every_eavesdropper():
    """The defining property: after the move each UAV's phase at eavesdropper e, ``c_p (q_k - c) . (u_Ee - u_B)``,
    is ``pi a[9 + e]`` up to one common phase per eavesdropper (to the regularised solve's 0.02 rad)."""
    rng = np.random.default_rng(11)
    positions = np.array([30.0, 30.0, 110.0]) + rng.normal(0.0, 2.0, (8, 3))
    eves = rng.uniform([-150, -150, 0], [200, 200, 0], (3, 3))
    actions = rng.uniform(-1, 1, (8, 13)) * np.array([0.1] * 3 + [0.0] * 3 + [0.3] * 3 + [1.0] * 4)
    from swarm_env.slot import formation_targets, phase_gradient

    targets = formation_targets(positions, actions, eves, EVERY)
    centre = targets.mean(axis=0)
    for e in range(3):
        g = phase_gradient(centre, eves[e], EVERY)
        residue = EVERY.phase_constant * (targets - centre) @ g - np.pi * actions[:, 9 + e]
        spread = np.angle(np.exp(1j * (residue - residue[0])))
        assert np.abs(spread).max() < 0.02


def test_every_mode_has_a_channel_per_eavesdropper_and_its_inverse():
    from swarm_env.slot import action_dim, formation_actions

    assert action_dim(EVERY) == 13 and action_dim(EVERY.replace(formation_phases="first")) == 11
    assert action_dim(EVERY.replace(num_eavesdroppers=1)) == 11
    assert FlatSwarmEnv(EVERY).action_space.shape == (8 * 13,)
    rng = np.random.default_rng(12)
    positions = np.array([30.0, 30.0, 110.0]) + rng.normal(0.0, 2.0, (8, 3))
    new = positions + rng.normal(0.0, 0.5, (8, 3))
    eves = rng.uniform([-150, -150, 0], [200, 200, 0], (3, 3))
    actions = formation_actions(positions, new, np.ones(8), eves, EVERY)
    flown, _ = formation_move(positions, actions, eves, EVERY)
    assert np.abs(flown - new).max() < 1e-9
    with pytest.raises(ValueError, match="formation_phases"):
        SwarmConfig(formation_phases="all")


def test_every_mode_passes_the_api_conformance_tests():
    from gymnasium.utils.env_checker import check_env
    from pettingzoo.test import parallel_api_test

    from swarm_env import parallel_env

    small = dict(num_uavs=4, num_eavesdroppers=2, action_mode="formation", formation_phases="every", episode_length=8)
    parallel_api_test(parallel_env(**small), num_cycles=20)
    check_env(FlatSwarmEnv(SwarmConfig(**small)), skip_render_check=True)


def test_every_mode_makes_the_demonstrators_zeros_tolerate_a_learners_imprecision():
    """Gaussian noise of 5 mm on the fine channel (an imitation learner's error) costs the one-channel mode's
    demonstrator over 15 % of its secrecy at E = 2 (the second zero has no snap), the every-channel one under 5 %."""
    loss = {}
    for phases in ("first", "every"):
        cfg = SwarmConfig(num_eavesdroppers=2, action_mode="formation", formation_phases=phases, episode_length=40)
        env, demo = FlatSwarmEnv(cfg), ENullDemonstrator(cfg)
        secrecy = {}
        for sigma in (0.0, 0.01):
            rng, total = np.random.default_rng(0), 0.0
            for episode in range(2):
                env.reset(seed=SEEDS + 20 + episode)
                for _ in range(40):
                    positions, _, eves = env.joint_state()
                    action = demo.act(positions, eves).astype(np.float64)
                    assert set(np.round(action[:, 9 : 9 + demo.channels].ravel(), 6)) <= {-0.5, 0.5}
                    action[:, 6:9] = np.clip(action[:, 6:9] + rng.normal(0.0, sigma, (8, 3)), -1, 1)
                    total += env.step(action.reshape(-1))[4]["secrecy_rate"]
            secrecy[sigma] = total
        loss[phases] = 1.0 - secrecy[0.01] / secrecy[0.0]
    assert loss["first"] > 0.15
    assert loss["every"] < 0.05


def test_the_torch_twin_refuses_the_every_mode():
    import torch

    from swarm_env import torch_physics

    with pytest.raises(ValueError, match="formation_phases"):
        torch_physics.formation_move(torch.zeros(8, 3), torch.zeros(8, 13), torch.zeros(3, 3), EVERY)


# ------------------------------------------------------------------ spherical waves, collision-free flight
def _exact_field(positions, eve, cfg):
    """F / K at ``eve`` under spherical waves, worked from the propagation model's definition: each UAV's sync
    phase compensates its exact path to the BS, its contribution its exact path and amplitude to her."""
    bs = np.asarray(cfg.bs_position, dtype=float)
    centre = positions.mean(axis=0)
    psi = cfg.phase_constant * (np.linalg.norm(positions - bs, axis=1) - np.linalg.norm(centre - bs))
    d, r = np.linalg.norm(centre - eve), np.linalg.norm(positions - eve, axis=1)
    amplitude = (d / r) ** (0.5 * cfg.path_loss_exponent)
    return np.sum(amplitude * np.exp(1j * (psi - cfg.phase_constant * (r - d)))) / len(positions)


@pytest.mark.parametrize("eves", [1, 2, 3])
def test_near_field_refinement_zeros_the_exact_field_at_every_eavesdropper(eves):
    cfg = SwarmConfig(num_uavs=8, num_eavesdroppers=eves, propagation="spherical")
    controller = MultiNullController(cfg)
    assert controller.near_field and controller.spacing_margin == 0.2
    assert not MultiNullController(cfg.replace(propagation="far_field")).near_field
    rng = np.random.default_rng(20 + eves)
    centre = np.array([36.0, 36.0, 110.0])
    positions = rng.uniform([-150, -150, 0], [200, 200, 0], (eves, 3))
    offsets, _ = controller.formation(centre, positions)
    far_field = centre + offsets
    refined = controller.refine_near_field(far_field, positions)
    before = max(abs(_exact_field(far_field, eve, cfg)) for eve in positions)
    after = max(abs(_exact_field(refined, eve, cfg)) for eve in positions)
    assert before > 1e-3  # spherical waves fill the far-field design's zeros
    assert after < 1e-7
    assert np.abs(refined - far_field).max() < 0.1  # centimetres, not a new formation


def test_the_end_fire_line_under_spherical_waves_keeps_its_zero_exact_and_stationary_on_her():
    """One eavesdropper: every factor's pair lies on the line through her, so sliding each UAV along it to the
    place where its exact phase at her is the far-field design's (:meth:`MultiNullController.exact_line`)
    zeros the exact field there and keeps the design's triple zero: 3 m from her (her move within a slot) the
    exact field stays two orders below the far-field plan's and the least-norm refinement's (a simple zero)."""
    cfg = SwarmConfig(num_uavs=8, num_eavesdroppers=1, propagation="spherical")
    controller = MultiNullController(cfg)
    eve = np.array([10.0, 5.0, 0.0])
    centre, offsets, _ = controller.place(controller.anchor(np.array([30.0, 30.0, 110.0]), eve[None]), eve[None])
    far_field = centre + offsets
    line = controller.exact_line(far_field, eve)
    least_norm = controller.refine_near_field(far_field, eve[None])
    u = physics.unit_vector(eve - line.mean(axis=0))
    along = (line - line.mean(axis=0)) @ u
    np.testing.assert_allclose(line - line.mean(axis=0), along[:, None] * u[None, :], atol=1e-9)  # still a line
    assert abs(_exact_field(line, eve, cfg)) < 1e-5 < 1e-3 < abs(_exact_field(far_field, eve, cfg))
    for step in ([3.0, 0.0, 0.0], [0.0, 3.0, 0.0], [-2.0, 2.0, 0.0]):
        moved = eve + np.array(step)
        assert 100 * abs(_exact_field(line, moved, cfg)) < abs(_exact_field(least_norm, moved, cfg))
        assert 100 * abs(_exact_field(line, moved, cfg)) < abs(_exact_field(far_field, moved, cfg))
    assert np.abs(line - far_field).max() < 0.05  # millimetres: the BS path's curvature


def test_the_assembly_stands_in_the_formation_after_one_slot_when_a_centre_is_in_reach():
    """From a start 30 m across (every UAV within one slot's reach, 20 m across, 10 m up, of a common centre but
    not of the corner), ``assembly="reachable"`` flies to the formation around the nearest centre in reach: after
    one slot the eavesdropper sits on its zero (the array factor worked from its definition) and no UAV moved
    faster than the speed limits; ``"direct"`` flies towards the corner and has no zero yet."""
    cfg = SwarmConfig(num_uavs=8, num_eavesdroppers=1)
    rng = np.random.default_rng(3)
    start = rng.uniform([2.0, 2.0, 101.0], [14.0, 14.0, 108.0], (8, 3))
    eve = np.array([60.0, -40.0, 0.0])
    leaks = {}
    for assembly in ("reachable", "direct"):
        controller = MultiNullController(cfg, assembly=assembly)
        action = controller.act(start, eve).astype(np.float64)
        moved, _ = velocity_move(start, action, cfg)
        leaks[assembly] = _af(moved, eve, cfg)
        if assembly == "reachable":  # the places were in reach: nothing of the move was clipped
            np.testing.assert_allclose(moved, start + action[:, :3] * np.array([20.0, 20.0, 10.0]), atol=1e-9)
            assert np.linalg.norm(action[:, :2], axis=-1).max() <= 1.0 and np.abs(action[:, 2]).max() <= 1.0
    assert leaks["reachable"] < 1e-3 < 0.03 < leaks["direct"]


def test_the_formation_hovers_under_the_ceiling_unless_told_to_keep_its_altitude():
    cfg = SwarmConfig(num_uavs=8, num_eavesdroppers=2)
    now, eves = np.array([20.0, 20.0, 104.0]), np.array([[60.0, -40.0, 0.0], [-50.0, 80.0, 0.0]])
    high = cfg.uav_bounds[1][2]
    assert MultiNullController(cfg).anchor(now, eves)[2] == high
    assert MultiNullController(cfg, altitude="current").anchor(now, eves)[2] == 104.0
    centre, offsets, _ = MultiNullController(cfg).place(np.array([40.0, 40.0, high]), eves)
    assert (centre + offsets)[:, 2].max() == pytest.approx(high - 1.0)  # the margin from the ceiling
    with pytest.raises(ValueError, match="altitude"):
        MultiNullController(cfg, altitude="top")
    with pytest.raises(ValueError, match="assembly"):
        MultiNullController(cfg, assembly="teleport")


def test_a_move_that_would_end_in_a_collision_is_scaled_back():
    """Two UAVs 2 m apart on x flying 0.9 m towards each other would end 0.2 m apart (D_min 0.5 m): the largest
    of 3/4, 1/2, 1/4 that keeps them D_min + 1 cm apart is 3/4 (0.65 m); a harmless move is left as it is."""
    cfg = SwarmConfig(num_uavs=2, num_eavesdroppers=1)
    controller = MultiNullController(cfg)
    positions = np.array([[10.0, 10.0, 110.0], [12.0, 10.0, 110.0]])
    toward = np.array([[0.9 / 20.0, 0.0, 0.0, 1.0], [-0.9 / 20.0, 0.0, 0.0, 1.0]])
    scaled = controller._without_collision(positions, toward)
    np.testing.assert_allclose(scaled[:, 0], 0.75 * toward[:, 0])
    assert controller.stats["collision_holds"] == 1
    np.testing.assert_array_equal(controller._without_collision(positions, -toward), -toward)


@pytest.mark.parametrize("num_uavs, eves", [(6, 1), (6, 2), (12, 2), (12, 3)])
def test_any_swarm_size_puts_a_zero_on_every_eavesdropper(num_uavs, eves):
    """K with an odd factor (the mixed-radix chain 3 x 2 (x 2)): each factor of f UAVs along its eavesdropper at
    an admissible multiple of ``2 pi / (f alpha)`` zeros the array factor there (worked from its definition), and
    any two UAVs stay ``D_min + spacing_margin / 2`` apart."""
    cfg = SwarmConfig(num_uavs=num_uavs, num_eavesdroppers=eves)
    controller = MultiNullController(cfg)
    rng = np.random.default_rng(num_uavs + eves)
    centre = np.array([36.0, 36.0, 110.0])
    for _ in range(4):
        positions = rng.uniform([-200, -200, 0], [240, 240, 0], (eves, 3))
        offsets, unzeroed = controller.formation(centre, positions)
        assert unzeroed == 0
        gaps = np.linalg.norm(offsets[:, None] - offsets[None], axis=-1) + np.eye(num_uavs) * 1e9
        assert gaps.min() >= cfg.min_separation + 0.5 - 1e-9
        for eve in positions:
            assert _af(centre + offsets, eve, cfg) < 1e-6
    with pytest.raises(ValueError, match="power of 2"):
        ENullDemonstrator(cfg.replace(action_mode="formation"))


def _every_world(seed: int, eves: np.ndarray):
    """A formed swarm of 8 near the area's centre, the every-mode config at E = len(eves), its phase gradients."""
    from swarm_env.slot import phase_gradient

    cfg = EVERY.replace(num_eavesdroppers=len(eves))
    positions = np.array([20.0, 20.0, 110.0]) + np.random.default_rng(seed).normal(0.0, 2.0, (8, 3))
    centre = positions.mean(axis=0)
    grads = np.stack([phase_gradient(centre, eve, cfg) for eve in eves])
    return cfg, positions, centre, grads


def _holding_actions(cfg, positions, centre, grads, phases):
    """Actions that hold the formation (no translation, the coarse offsets snapped, no fine change) and ask each UAV
    for ``phases (K, E)`` rad at the eavesdroppers."""
    from swarm_env.slot import offset_range

    k, e = positions.shape[0], grads.shape[0]
    actions = np.zeros((k, 10 + e))
    actions[:, 3:6] = (positions - centre) / offset_range(cfg)
    actions[:, 9 : 9 + e] = np.angle(np.exp(1j * phases)) / np.pi
    return actions


def test_every_mode_moves_each_uav_by_its_phase_errors_least_move_and_keeps_the_centre():
    """Asked for its current phases plus one common phase per eavesdropper (free) plus a small per-UAV error of at
    most 0.3 rad, every UAV moves by millimetres (the least move: the common phases are taken by the circular mean,
    wherever they sit on the circle) and the formation's centre stays where it is (the mean move is removed)."""
    from swarm_env.slot import formation_targets

    eves = np.array([[-150.0, 120.0, 0.0], [180.0, -160.0, 0.0]])
    cfg, positions, centre, grads = _every_world(3, eves)
    assert np.linalg.norm(grads, axis=-1).min() > 0.8 and abs(np.linalg.det(grads[:, :2] @ grads[:, :2].T)) > 0.1
    psi = cfg.phase_constant * (positions - centre) @ grads.T  # (K, E)
    small = np.random.default_rng(4).uniform(-0.3, 0.3, psi.shape)
    for common in (0.0, 1.5, -2.9, np.pi / 2):
        targets = formation_targets(
            positions, _holding_actions(cfg, positions, centre, grads, psi + common + small), eves, cfg
        )
        np.testing.assert_allclose(targets.mean(axis=0), centre, atol=1e-9)
        assert np.linalg.norm(targets - positions, axis=-1).max() < 0.02, common


def test_every_mode_never_flings_a_uav_when_two_eavesdroppers_lie_nearly_in_one_direction():
    """Two eavesdroppers 1 m apart, 250 m away: their gradients are near-parallel, and the damped solve (mu =
    MIN_PHASE_GRADIENT^2) caps a UAV's move at about pi / (c_p MIN_PHASE_GRADIENT) = 1.26 m whatever it is asked."""
    from swarm_env.slot import MIN_PHASE_GRADIENT, formation_targets

    eves = np.array([[-200.0, 150.0, 0.0], [-200.0, 151.0, 0.0]])
    cfg, positions, centre, grads = _every_world(5, eves)
    phases = np.random.default_rng(6).uniform(-np.pi, np.pi, (8, 2))
    targets = formation_targets(positions, _holding_actions(cfg, positions, centre, grads, phases), eves, cfg)
    cap = np.pi / (cfg.phase_constant * MIN_PHASE_GRADIENT)
    assert np.linalg.norm(targets - positions, axis=-1).max() < 1.05 * cap


def test_every_mode_at_two_eavesdroppers_inverts_its_move():
    from swarm_env.slot import action_dim, formation_actions

    cfg = EVERY.replace(num_eavesdroppers=2)
    assert action_dim(cfg) == 12
    rng = np.random.default_rng(13)
    positions = np.array([30.0, 30.0, 110.0]) + rng.normal(0.0, 2.0, (8, 3))
    new = positions + rng.normal(0.0, 0.5, (8, 3))
    eves = rng.uniform([-150, -150, 0], [200, 200, 0], (2, 3))
    flown, _ = formation_move(positions, formation_actions(positions, new, np.ones(8), eves, cfg), eves, cfg)
    assert np.abs(flown - new).max() < 1e-9
