"""Beyond the paper's idealisations (issue 13): spherical propagation against its far-field limit and a
two-element closed form, position and phase errors against the expected loss of coherence, several
eavesdroppers against single-eavesdropper secrecy rates, and the defaults unchanged."""

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from swarm_env import FlatSwarmEnv, SwarmConfig, links, parallel_env, physics
from swarm_env.propagation import fraunhofer_distance, link_metrics
from swarm_env.simulator import SwarmSimulator, info_keys, obs_dim, state_dim
from swarm_env.vector import SwarmVectorEnv

CFG = SwarmConfig(num_uavs=4)


def _compact_swarm(rng, k=4, spread=0.8):
    centre = np.array([20.0, 20.0, 110.0])
    return centre + rng.uniform(-spread, spread, (k, 3)), rng.uniform(0.2, 1.0, k)


def test_spherical_tends_to_far_field_beyond_100x_the_fraunhofer_distance():
    """Beyond 100x 2 D^2 / lambda: the gains agree to 1e-3 relative at the BS (the main lobe) and to 1e-3 of
    the peak directivity K at the eavesdropper (a sidelobe, where a residual wavefront curvature of a few
    mrad weighs more relative to the small field), and the gap shrinks as 1 / distance."""
    rng = np.random.default_rng(0)
    for _trial in range(5):
        pos, w = _compact_swarm(rng)
        gaps = []
        for factor in (100.0, 1000.0):
            far = factor * float(fraunhofer_distance(pos, CFG))
            bs = pos.mean(0) + far * np.array([0.6, 0.8, -0.02]) * 1.2
            eve = pos.mean(0) + far * np.array([-0.3, 0.9, -0.1]) * 1.5
            cfg = CFG.replace(bs_position=tuple(bs))
            exact = link_metrics(pos, w, eve, cfg.replace(propagation="spherical"))
            paper = links.secrecy_metrics(pos, w, eve, cfg)
            assert exact.gain_bs == pytest.approx(paper.gain_bs, rel=1e-3)
            gaps.append(abs(float(exact.gain_eve - paper.gain_eve)))
            assert gaps[-1] <= 1e-3 * CFG.num_uavs
        assert gaps[1] < 0.2 * gaps[0]


def test_spherical_two_elements_closed_form():
    """Two UAVs: |F|^2 = sum of the two amplitudes squared plus the cross term, over the exact integral."""
    cfg = CFG.replace(num_uavs=2, propagation="spherical")
    pos = np.array([[10.0, 10.0, 105.0], [10.3, 10.1, 105.2]])
    w = np.array([0.9, 0.4])
    eve = np.array([60.0, -30.0, 0.0])
    bs = np.asarray(cfg.bs_position)
    cp, centre = cfg.phase_constant, pos.mean(0)
    psi = cp * (np.linalg.norm(pos - bs, axis=1) - np.linalg.norm(centre - bs))
    d12 = np.linalg.norm(pos[0] - pos[1])
    integral = w[0] ** 2 + w[1] ** 2 + 2 * w[0] * w[1] * np.cos(psi[0] - psi[1]) * np.sin(cp * d12) / (cp * d12)

    def gain(x):
        r, d = np.linalg.norm(pos - x, axis=1), np.linalg.norm(centre - x)
        amp, phase = w * d / r, psi - cp * (r - d)  # path-loss exponent 2: amplitude d / r
        power = amp[0] ** 2 + amp[1] ** 2 + 2 * amp[0] * amp[1] * np.cos(phase[0] - phase[1])
        return power / integral

    m = links.secrecy_metrics(pos, w, eve, cfg)
    assert float(m.gain_bs) == pytest.approx(gain(bs), rel=1e-10)
    assert float(m.gain_eve) == pytest.approx(gain(eve), rel=1e-10)
    # At the BS the sync makes both contributions add in phase: the gain is (amp_1 + amp_2)^2 / integral.
    r, d = np.linalg.norm(pos - bs, axis=1), np.linalg.norm(centre - bs)
    assert float(m.gain_bs) == pytest.approx((w @ (d / r)) ** 2 / integral, rel=1e-10)


def test_spherical_differs_from_far_field_for_a_spread_swarm():
    """Spread over the 40 m area the array is far inside its Fraunhofer distance: the models disagree."""
    rng = np.random.default_rng(1)
    pos = np.column_stack([rng.uniform(0, 40, 8), rng.uniform(0, 40, 8), rng.uniform(100, 120, 8)])
    w = np.ones(8)
    eve = np.array([100.0, -50.0, 0.0])
    assert float(fraunhofer_distance(pos, CFG)) > 10_000.0
    exact = links.secrecy_metrics(pos, w, eve, CFG.replace(num_uavs=8, propagation="spherical"))
    paper = links.secrecy_metrics(pos, w, eve, CFG.replace(num_uavs=8))
    assert abs(float(exact.gain_eve) / float(paper.gain_eve) - 1.0) > 0.05


def test_general_path_with_zero_errors_matches_the_far_field_path():
    rng = np.random.default_rng(2)
    pos, w = _compact_swarm(rng, spread=5.0)
    eve = np.array([-40.0, 80.0, 0.0])
    zero = links.secrecy_metrics(pos, w, eve, CFG, position_error=np.zeros((4, 3)), phase_error=np.zeros(4))
    paper = links.secrecy_metrics(pos, w, eve, CFG)
    for name in ("gain_bs", "gain_eve", "rate_bs", "rate_eve", "secrecy_rate"):
        assert getattr(zero, name) == pytest.approx(getattr(paper, name), rel=1e-9), name


@pytest.mark.parametrize("kind", ["phase", "position"])
def test_errors_lose_coherence_at_the_bs_as_gaussian_phases_predict(kind):
    """With independent Gaussian phase errors of std s at the BS, E|sum_k I_k e^{j eps_k}|^2 =
    (sum I)^2 e^{-s^2} + sum I^2 (1 - e^{-s^2}); a position error of std sigma per axis shifts each phase
    by c_p e_k . u_B, std c_p sigma (far field)."""
    rng = np.random.default_rng(3)
    pos, w = _compact_swarm(rng, spread=3.0)
    n = 20_000
    if kind == "phase":
        s = 0.5
        errors = dict(phase_error=rng.normal(0.0, s, (n, 4)))
    else:
        sigma = 0.01
        s = CFG.phase_constant * sigma
        errors = dict(position_error=rng.normal(0.0, sigma, (n, 4, 3)))
    m = links.secrecy_metrics(
        np.broadcast_to(pos, (n, 4, 3)), np.broadcast_to(w, (n, 4)), np.array([0.0, 0.0, 0.0]), CFG, **errors
    )
    psi_bs = physics.steering_phases(pos, np.asarray(CFG.bs_position) - pos.mean(0), CFG)
    # |F(BS)|^2 = gain_bs * integral / (4 pi); the integral of each draw from its own phases and positions.
    radiating = pos + errors.get("position_error", np.zeros((n, 4, 3)))
    psi = psi_bs + errors.get("phase_error", np.zeros((n, 4)))
    integral = physics._radiation_integral_of_phases(psi, w, physics.pairwise_distances(radiating), CFG)
    power_bs = np.mean(m.gain_bs * integral / (4.0 * np.pi))
    expected = w.sum() ** 2 * np.exp(-s * s) + (w**2).sum() * (1.0 - np.exp(-s * s))
    assert power_bs == pytest.approx(expected, rel=0.02)
    assert power_bs < 0.9 * w.sum() ** 2  # a measurable loss, not the perfect-sync figure


def _episode(cfg, seed, steps=6):
    env = FlatSwarmEnv(cfg)
    env.reset(seed=seed)
    act = np.random.default_rng(seed).uniform(-1, 1, (steps,) + env.action_space.shape)
    return [env.step(a)[4]["secrecy_rate"] for a in act]


def test_zero_error_stds_and_one_eavesdropper_are_the_paper_model_bit_for_bit():
    """With the options at their defaults the env reports exactly the far-field eqs. (1)-(13) of the state it
    holds (the public physics call on its positions, weights and eavesdropper), with the paper's spaces and keys."""
    from swarm_env.simulator import INFO_KEYS

    explicit = CFG.replace(
        propagation="far_field", position_error_std_m=0.0, phase_error_std_rad=0.0, num_eavesdroppers=1
    )
    assert _episode(explicit, 5) == _episode(CFG, 5)
    assert SwarmSimulator(explicit).imperfections() == (None, None)
    env = FlatSwarmEnv(explicit)
    env.reset(seed=11)
    for a in np.random.default_rng(11).uniform(-1, 1, (5,) + env.action_space.shape):
        info = env.step(a)[4]
        positions, weights, eve = env.joint_state()
        paper = links.secrecy_metrics(positions, weights, eve, SwarmConfig(num_uavs=4))
        assert info["secrecy_rate"] == paper.secrecy_rate and info["gain_eve"] == paper.gain_eve
    assert env.observation_space.shape == (3 * 4 + 2,) and eve.shape == (3,)
    assert info_keys(explicit) == INFO_KEYS and obs_dim(4) == 4 * 4 + 6


def test_imperfect_env_is_seeded_and_batched_envs_equal_separate_envs():
    cfg = CFG.replace(position_error_std_m=0.01, phase_error_std_rad=0.2)
    assert _episode(cfg, 7) == _episode(cfg, 7)
    assert _episode(cfg, 7) != _episode(CFG, 7)
    vec = SwarmVectorEnv(cfg, num_envs=3)
    vec.reset(seed=20)
    act = np.random.default_rng(0).uniform(-1, 1, (3,) + vec.single_action_space.shape)
    batched = vec.step(act)[4]["secrecy_rate"]
    for i in range(3):
        env = FlatSwarmEnv(cfg)
        env.reset(seed=20 + i)
        assert env.step(act[i])[4]["secrecy_rate"] == batched[i]


def test_imperfections_leave_the_eavesdropper_path_alone():
    a, b = SwarmSimulator(CFG), SwarmSimulator(CFG.replace(position_error_std_m=0.02, phase_error_std_rad=0.3))
    for sim in (a, b):
        sim.reset(0, 9)
        for _ in range(4):
            sim.step(np.zeros((1, 4, 4)))
    assert np.array_equal(a.eve.position_xy, b.eve.position_xy)
    assert np.array_equal(a.positions, b.positions)  # the nominal positions: what the UAVs fly and observe


@pytest.mark.parametrize("combining", ["strongest", "colluding"])
def test_several_eavesdroppers_against_single_eavesdropper_figures(combining):
    cfg = CFG.replace(num_eavesdroppers=3, eavesdropper_combining=combining)
    rng = np.random.default_rng(4)
    pos, w = _compact_swarm(rng, spread=4.0)
    eves = np.array([[-50.0, 30.0, 0.0], [120.0, -80.0, 0.0], [200.0, 190.0, 0.0]])
    m = links.eavesdroppers_metrics(pos, w, eves, cfg)
    single = [links.secrecy_metrics(pos, w, e, CFG) for e in eves]
    assert m.rate_eve_each == pytest.approx([float(s.rate_eve) for s in single], rel=1e-12)
    if combining == "strongest":
        assert float(m.secrecy_rate) == pytest.approx(min(float(s.secrecy_rate) for s in single), rel=1e-12)
    else:
        snr = sum(2.0 ** float(s.rate_eve) - 1.0 for s in single)
        assert float(m.rate_eve) == pytest.approx(np.log2(1.0 + snr), rel=1e-12)
        assert float(m.rate_eve) >= max(float(s.rate_eve) for s in single)


def test_several_eavesdroppers_env_spaces_infos_and_pettingzoo_api():
    cfg = CFG.replace(num_eavesdroppers=3, observation="phase", episode_length=8)
    parallel_api_test(parallel_env(cfg), num_cycles=10)
    env = parallel_env(cfg)
    obs, infos = env.reset(seed=1)
    assert obs["uav_0"].shape == (obs_dim(4, "phase", 3),) == (4 * 4 + 4 + 8 * 3,)
    assert env.state().shape == (state_dim(4, "phase", 3),) == (3 * 4 + 3 * (2 + 2 * 4 + 4),)
    assert tuple(infos["uav_0"]) == info_keys(cfg)
    _, _, _, _, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
    info = infos["uav_0"]
    each = [info[f"rate_eve_{e}"] for e in range(3)]
    assert info["rate_eve"] == max(each)
    assert info["secrecy_rate"] == max(info["rate_bs"] - max(each), 0.0)
    # Each eavesdropper walks its own Gauss-Markov path from its own start.
    sim = env.unwrapped._episode.sim if hasattr(env, "unwrapped") else env._episode.sim
    xy = sim.eve.position_xy[0]
    assert len({tuple(p) for p in xy.round(6)}) == 3


def test_bad_options_are_refused_by_name():
    with pytest.raises(ValueError, match="propagation"):
        SwarmConfig(propagation="near")
    with pytest.raises(ValueError, match="num_eavesdroppers"):
        SwarmConfig(num_eavesdroppers=0)
    with pytest.raises(ValueError, match="position_error_std_m"):
        SwarmConfig(position_error_std_m=-0.01)
    with pytest.raises(ValueError, match="phase_error_std_rad"):
        SwarmConfig(phase_error_std_rad=float("nan"))
    with pytest.raises(ValueError, match="eavesdropper_combining"):
        SwarmConfig(eavesdropper_combining="sum")


def test_target_view_is_the_one_eavesdropper_state_of_the_strongest():
    from swarm_env.flat import TargetEavesdropperView

    cfg = CFG.replace(num_eavesdroppers=3, observation="phase")
    env = TargetEavesdropperView(FlatSwarmEnv(cfg))
    obs, _ = env.reset(seed=3)
    sim = env.unwrapped._episode.sim
    obs, *_ = env.step(env.action_space.sample())
    eves = sim.eve_positions()[0]
    centre = sim.positions[0].mean(0)
    e = int(np.argmax(physics.channel_gain(np.broadcast_to(centre, eves.shape), eves, cfg)))
    # The same state built from scratch: a one-eavesdropper simulator holding that eavesdropper.
    single = SwarmSimulator(cfg.replace(num_eavesdroppers=1))
    single.positions, single.weights, single.slot = sim.positions.copy(), sim.weights.copy(), sim.slot.copy()
    single.eve = type(sim.eve)(*(f[:, e : e + 1].copy() for f in sim.eve))
    single.prev_eve_xy = sim.prev_eve_xy[:, e : e + 1].copy()
    assert obs.shape == env.observation_space.shape == (state_dim(4, "phase"),)
    assert np.array_equal(obs, single.states()[0])
    one = TargetEavesdropperView(FlatSwarmEnv(cfg.replace(num_eavesdroppers=1)))
    plain = FlatSwarmEnv(cfg.replace(num_eavesdroppers=1))
    assert np.array_equal(one.reset(seed=4)[0], plain.reset(seed=4)[0])


def test_render_draws_every_eavesdropper():
    env = FlatSwarmEnv(CFG.replace(num_eavesdroppers=3), render_mode="rgb_array")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    env.close()


def test_physics_is_the_far_field_model_and_links_dispatch_to_the_others():
    """physics.secrecy_metrics is the paper's far-field model (and says where the others are); the dispatch in
    swarm_env.links gives it back in the far field and propagation's figures otherwise."""
    rng = np.random.default_rng(11)
    pos, w, eve = rng.uniform(-20, 20, (4, 3)) + [0, 0, 100], rng.uniform(0.2, 1, 4), np.array([60.0, -40.0, 0.0])
    far = physics.secrecy_metrics(pos, w, eve, CFG)
    assert links.secrecy_metrics(pos, w, eve, CFG).secrecy_rate == far.secrecy_rate
    spherical = CFG.replace(propagation="spherical")
    with pytest.raises(ValueError, match="swarm_env.links.secrecy_metrics"):
        physics.secrecy_metrics(pos, w, eve, spherical)
    assert (
        links.secrecy_metrics(pos, w, eve, spherical).secrecy_rate == link_metrics(pos, w, eve, spherical).secrecy_rate
    )


def test_the_expected_secrecy_bound_holds_under_errors_and_is_the_ideal_one_without():
    """links.expected_secrecy_rate_upper_bound: the ideal bound at zero error; under sampled position and phase
    errors the mean BS rate of an equal-weight swarm (spacings >> lambda, the couplings negligible) stays
    below it and within 2 % of it (Jensen's gap is small), and the mean secrecy rate below it."""
    rng = np.random.default_rng(8)
    pos = np.array([[0.0, 0.0, 100.0], [7.0, 1.0, 101.0], [2.0, 9.0, 99.0], [11.0, 8.0, 100.0]])
    w = np.ones(4)
    assert links.expected_secrecy_rate_upper_bound(pos, w, CFG) == pytest.approx(
        physics.secrecy_rate_upper_bound(pos, w, CFG), rel=1e-12
    )
    n = 20_000
    for cfg in (CFG.replace(position_error_std_m=0.01), CFG.replace(phase_error_std_rad=0.5)):
        errors = dict(
            position_error=rng.normal(0.0, cfg.position_error_std_m, (n, 4, 3)),
            phase_error=rng.normal(0.0, cfg.phase_error_std_rad, (n, 4)),
        )
        m = links.secrecy_metrics(
            np.broadcast_to(pos, (n, 4, 3)), np.broadcast_to(w, (n, 4)), np.array([60.0, -30.0, 0.0]), cfg, **errors
        )
        bound = float(links.expected_secrecy_rate_upper_bound(pos, w, cfg))
        assert bound < float(physics.secrecy_rate_upper_bound(pos, w, cfg))  # the error costs coherence
        assert np.mean(m.secrecy_rate) <= np.mean(m.rate_bs) <= bound
        assert np.mean(m.rate_bs) >= 0.98 * bound
    low, high = (np.asarray(b) for b in CFG.uav_bounds)
    at_centre = links.expected_secrecy_rate_upper_bound(np.broadcast_to((low + high) / 2, (4, 3)), w, CFG)
    assert links.secrecy_bound_in_area(CFG) >= float(at_centre)
