"""The equations that matter against truths worked by hand, not against the code's own output.

Each test names the paper equation it checks (the numbering of the package's docstrings: eq. (1) the array factor,
(2) the open-loop sync phase, (3)-(6) the channel, (7)/(13) the rates, (10)-(11) the gains, (14) level flight,
(15) hover powers, (16) climb, (17) slot energy, (20) the reward, (25) target policy smoothing).  The constants
are Table II's, written out here as numbers rather than read from :class:`SwarmConfig`'s derived properties, so a
slip in a formula of the package cannot cancel out of a test.  Every test runs in well under a second or two and
was checked against a planted mutation it must catch (docs/development.md, mutation testing).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch import nn
from truths import (
    BS,
    C_P,
    LAMBDA,
    P_0,
    P_I,
    P_MAX,
    SIGMA2,
    W_N,
    channel_by_hand,
    level_power_by_hand,
    rate_by_hand,
)

from agents import TD3Config, make_ddpg, make_gdmtd3, make_td3
from agents.diffusion import (
    DiffusionActor,
    NoisePredictor,
    SinusoidalTimeEmbedding,
    diffusion_coefficients,
    make_beta_schedule,
)
from agents.multi_agent import make_multi_agent
from agents.td3 import normalised_q_loss, smoothed_target_action
from swarm_env import SwarmConfig, links, propagation
from swarm_env import physics as P
from swarm_env.eavesdropper import EveState, gauss_markov_step
from swarm_env.slot import (
    commanded_velocity,
    formation_actions,
    formation_move,
    limit_speed,
    move_actions,
    slot_metrics,
    slot_outcome,
    team_reward,
    velocity_move,
)

CFG = SwarmConfig()


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def test_table_ii_hover_powers_eq_15():
    assert P_I == pytest.approx(85.98, abs=0.01) and P_0 == pytest.approx(79.86, abs=0.01)
    assert CFG.induced_power == pytest.approx(P_I, rel=1e-12)
    assert CFG.profile_power == pytest.approx(P_0, rel=1e-12)
    assert CFG.noise_power == pytest.approx(SIGMA2, rel=1e-12) and CFG.phase_constant == pytest.approx(C_P)


# ------------------------------------------------------------------ eq. (14)-(17): energy
@pytest.mark.parametrize("speed", [0.5, 3.0, 7.5, 10.0, 15.0, 20.0, 28.0])
def test_flight_power_at_speed_is_eq_14_worked_by_hand(speed):
    """The level-flight power at V > 0 in any horizontal direction (the profile term 3 V^2 / U_tip^2 is 2 W of
    ~150 at 20 m/s: a relative tolerance of 1e-10 sees a 2 for the 3)."""
    angles = np.array([0.0, 0.7, 2.0, -2.6])
    vel = np.stack([speed * np.cos(angles), speed * np.sin(angles), np.zeros(4)], axis=-1)
    assert P.flight_power(vel, CFG) == pytest.approx(np.full(4, level_power_by_hand(speed)), rel=1e-10)


def test_climb_descent_and_slot_energy_are_eqs_16_and_17_by_hand():
    cfg = CFG.replace(slot_duration=2.0)
    vel = np.array([[[3.0, 4.0, 2.5], [0.0, -12.0, -4.0], [0.0, 0.0, 0.0]]])
    expected_power = [
        level_power_by_hand(5.0) + W_N * 2.5,  # climbing: W v_z (eq. (16))
        level_power_by_hand(12.0),  # descending: unpowered
        P_I + P_0,  # hover: 165.84 W
    ]
    assert P.flight_power(vel, cfg)[0] == pytest.approx(expected_power, rel=1e-10)
    assert expected_power[2] == pytest.approx(165.84, abs=0.01)
    # eq. (17): E = sum_k delta_t P_k, delta_t = 2 s
    assert P.flight_energy(vel, cfg)[0] == pytest.approx(2.0 * sum(expected_power), rel=1e-10)


# ---------------------------------------------------------------------- eq. (20): reward
TEAM = SwarmConfig(num_uavs=4, secrecy_weight=0.7, energy_weight=0.3, collision_penalty=2.5, out_of_area_penalty=1.7)


def _reward_scene():
    """K = 4 in the velocity mode: UAV 0 has two neighbours within D_min = 0.5 m (0.3 m each side), UAVs 1 and 2
    one each (0.6 m apart), UAV 3 is alone.  UAVs 0-2 fly (5, 6, 1) m/s from the y = 40 m edge, so their y is
    clipped (flown (5, 0, 1) m/s, out of area); UAV 3 flies (0, 10, 0) m/s.  Only UAV 0 radiates (weight 1), so
    the array is one isotropic element: G = 1 towards the BS and the eavesdropper."""
    positions = np.array([[20.0, 40.0, 110.0], [20.3, 40.0, 110.0], [19.7, 40.0, 110.0], [5.0, 5.0, 105.0]])
    actions = np.array([[0.25, 0.3, 0.1, 1.0], [0.25, 0.3, 0.1, -1.0], [0.25, 0.3, 0.1, -1.0], [0.0, 0.5, 0.0, -1.0]])
    eve = np.array([-600.0, -600.0, 0.0])
    return positions, actions, eve


def _reward_by_hand():
    new = np.array([[25.0, 40.0, 111.0], [25.3, 40.0, 111.0], [24.7, 40.0, 111.0], [5.0, 15.0, 105.0]])
    centre = new.mean(axis=0)
    r_bs = rate_by_hand(P_MAX, channel_by_hand(centre, BS), 1.0)
    r_eve = rate_by_hand(P_MAX, channel_by_hand(centre, np.array([-600.0, -600.0, 0.0])), 1.0)
    secrecy = max(r_bs - r_eve, 0.0)
    energy = np.array([level_power_by_hand(math.hypot(5.0, 0.0)) + W_N * 1.0] * 3 + [level_power_by_hand(10.0)])
    collisions = np.array([2.0, 1.0, 1.0, 0.0])  # one count per neighbour closer than D_min
    out = np.array([1.0, 1.0, 1.0, 0.0])
    energy_scale = 4 * (P_I + P_0) * 1.0  # K UAVs hovering for one slot
    own = -0.3 * energy / energy_scale - (2.5 * collisions + 1.7 * out)
    return new, secrecy, energy, collisions, own


def test_team_reward_is_eq_20_by_hand_with_distinct_weights_and_two_close_neighbours():
    """r = w1 R_SE + sum_k (-w2 E_k / E_scale - r_P,k), w1 = 0.7 != w2 = 0.3, r_P = 2.5 per close neighbour +
    1.7 per clipped move: R_SE from eqs. (3)-(7), (13) of one isotropic element, E_k from eqs. (14)-(17)."""
    positions, actions, eve = _reward_scene()
    new, secrecy, energy, collisions, own = _reward_by_hand()
    assert secrecy > 1.0  # the eavesdropper is far: R_SE matters in the sum
    flown, weights, out = slot_outcome(positions, actions, eve, TEAM, difference_rewards=True)
    np.testing.assert_allclose(flown, new, atol=1e-12)
    np.testing.assert_array_equal(weights, [1.0, 0.0, 0.0, 0.0])
    assert out.metrics.secrecy_rate == pytest.approx(secrecy, rel=1e-10)
    np.testing.assert_allclose(out.uav_energy, energy, rtol=1e-10)
    np.testing.assert_array_equal(out.collisions, collisions)
    np.testing.assert_array_equal(out.out_of_area, [1.0, 1.0, 1.0, 0.0])
    np.testing.assert_allclose(out.rewards, own, rtol=1e-10)
    assert out.team_reward == pytest.approx(0.7 * secrecy + own.sum(), rel=1e-10)
    # Difference rewards: w1 (R_SE - R_SE without k) + r_k; silencing UAV 0 silences the array (R_SE 0),
    # silencing any other changes nothing.
    np.testing.assert_allclose(out.difference_rewards, own + np.array([0.7 * secrecy, 0.0, 0.0, 0.0]), rtol=1e-10)
    # team_reward alone: eq. (20) on given terms
    assert team_reward(np.array(2.0), np.array([-0.5, -0.25, 1.0]), TEAM) == pytest.approx(0.7 * 2.0 + 0.25)


@pytest.mark.parametrize("dt", [1.0, 2.0])
def test_position_mode_speed_penalty_is_the_relative_excess_by_hand(dt):
    """The position mode's r_P: speed_penalty per unit of relative excess of the flown speed (the move over delta_t)
    over V_max = 20 m/s horizontally and V_z = 10 m/s vertically; a batch of two slots (the second all holding)."""
    cfg = SwarmConfig(
        num_uavs=3, action_mode="position", speed_penalty=0.9, energy_weight=0.4, secrecy_weight=2.0, slot_duration=dt
    )
    old = np.array([[10.0, 10.0, 110.0], [30.0, 30.0, 110.0], [10.0, 25.0, 100.0]])
    new = np.array([[40.0, 10.0, 110.0], [30.0, 30.0, 110.0], [10.0, 40.0, 115.0]])  # 30 m; hold; 15 + 15 m
    low, high = np.array([0.0, 0.0, 100.0]), np.array([40.0, 40.0, 120.0])
    actions = np.concatenate([2.0 * (new - low) / (high - low) - 1.0, -np.ones((3, 1))], axis=-1)
    hold = np.concatenate([2.0 * (old - low) / (high - low) - 1.0, -np.ones((3, 1))], axis=-1)
    _, _, out = slot_outcome(np.stack([old, old]), np.stack([actions, hold]), np.zeros((2, 3)), cfg)
    v = np.array([[30.0, 0.0], [0.0, 0.0], [15.0, 15.0]]) / dt  # (horizontal, vertical) m/s
    excess = np.maximum(v[:, 0] / 20.0 - 1.0, 0.0) + np.maximum(v[:, 1] / 10.0 - 1.0, 0.0)
    np.testing.assert_allclose(out.speed_excess, [excess, np.zeros(3)], atol=1e-12)
    assert out.out_of_area.shape == (2, 3) and not out.out_of_area.any()
    energy = dt * np.array([level_power_by_hand(h) + W_N * z for h, z in v])
    hover = dt * (P_I + P_0)
    own = -0.4 * energy / (3 * hover) - 0.9 * excess
    np.testing.assert_allclose(out.rewards[0], own, rtol=1e-10)
    np.testing.assert_allclose(out.rewards[1], np.full(3, -0.4 / 3), rtol=1e-10)
    assert out.team_reward[0] == pytest.approx(own.sum(), rel=1e-10)  # nothing radiates: R_SE = 0
    assert out.difference_rewards is None  # only on request


@pytest.mark.parametrize("dt", [1.0, 2.0])
def test_velocity_mode_moves_clip_the_horizontal_speed_only_and_flag_each_clipped_axis(dt):
    """Velocity channels times (V_max, V_max, V_z) = (20, 20, 10) m/s, the horizontal norm clipped to V_max (not the
    3-D one), the move velocity x delta_t clipped to the area: any axis clipped, by any amount, flags the UAV."""
    cfg = SwarmConfig(num_uavs=4, slot_duration=dt)
    old = np.array([[5.0, 2.0, 100.0], [5.0, 5.0, 105.0], [40.0 - 0.5 * dt, 30.0, 105.0], [30.0, 10.0, 105.0]])
    channels = np.array([[0.6, 0.8, 1.0], [1.0, 1.0, 0.0], [0.05, 0.0, 0.0], [0.0, 0.0, 0.0]])
    actions = np.concatenate([channels, np.ones((4, 1))], axis=-1)
    new, clipped = velocity_move(old, actions, cfg)
    r = math.sqrt(0.5) * 20.0
    velocity = np.array([[12.0, 16.0, 10.0], [r, r, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    want = np.minimum(old + velocity * dt, [40.0, 40.0, 120.0])
    np.testing.assert_allclose(new, want, atol=1e-12)
    np.testing.assert_array_equal(clipped, [False, False, True, False])  # UAV 2: 0.5 dt m beyond x = 40


# -------------------------------------------------- eqs. (1)-(2), (10)-(11), (13): two elements
D_PAIR = 0.4 * LAMBDA
W1, W2 = 0.9, 0.6
CENTRE = np.array([20.0, 20.0, 110.0])
EVE = np.array([-150.0, 100.0, 0.0])


def _pair():
    return CENTRE + np.array([[-D_PAIR / 2, 0.0, 0.0], [D_PAIR / 2, 0.0, 0.0]])


def _pair_by_hand():
    """Offsets -+ D/2 along x, steered at the BS: AF(u) = w1 e^{-jx} + w2 e^{jx}, x = c_p D/2 (u - u_B)_x (eqs. (1)
    and (2)); the radiation integral 4 pi (w1^2 + w2^2 + 2 w1 w2 cos(c_p D u_Bx) sin(c_p D) / (c_p D))."""
    u_b, u_e = unit(BS - CENTRE), unit(EVE - CENTRE)
    x = C_P * D_PAIR / 2.0 * (u_e[0] - u_b[0])
    af_eve = W1 * np.exp(-1j * x) + W2 * np.exp(1j * x)
    coupling = math.cos(C_P * D_PAIR * u_b[0]) * math.sin(C_P * D_PAIR) / (C_P * D_PAIR)
    integral = 4.0 * math.pi * (W1**2 + W2**2 + 2.0 * W1 * W2 * coupling)
    gain_eve = 4.0 * math.pi * abs(af_eve) ** 2 / integral
    gain_bs = 4.0 * math.pi * (W1 + W2) ** 2 / integral
    return af_eve, integral, gain_bs, gain_eve


def test_two_element_array_factor_away_from_the_steering_direction_is_eq_1_in_closed_form():
    af_eve, integral, _, _ = _pair_by_hand()
    got = P.array_factor(_pair(), [W1, W2], BS - CENTRE, EVE - CENTRE, CFG)
    assert abs(got - af_eve) < 1e-12  # the complex value: its phase too
    x = C_P * D_PAIR / 2.0 * (unit(EVE - CENTRE)[0] - unit(BS - CENTRE)[0])
    assert abs(got) ** 2 == pytest.approx(W1**2 + W2**2 + 2 * W1 * W2 * math.cos(2 * x), rel=1e-12)
    assert P.radiation_integral(_pair(), [W1, W2], BS - CENTRE, CFG) == pytest.approx(integral, rel=1e-12)
    # towards the steering direction every phase cancels
    assert P.array_factor(_pair(), [W1, W2], BS - CENTRE, BS - CENTRE, CFG) == pytest.approx(W1 + W2)


@pytest.mark.parametrize("route", ["physics", "links, zero phase error"])
def test_two_element_gain_and_rates_at_the_eavesdropper_are_eqs_10_11_13_in_closed_form(route):
    _, _, gain_bs, gain_eve = _pair_by_hand()
    assert 0.05 < gain_eve < 1.0 < gain_bs  # off the beam: a real test of the eavesdropper's direction
    if route == "physics":
        m = P.secrecy_metrics(_pair(), [W1, W2], EVE, CFG)
    else:  # through swarm_env.propagation's far-field field (any error routes there)
        m = links.secrecy_metrics(_pair(), [W1, W2], EVE, CFG, phase_error=np.zeros(2))
    power = P_MAX * (W1 + W2)
    r_bs = rate_by_hand(power, channel_by_hand(CENTRE, BS), gain_bs)
    r_eve = rate_by_hand(power, channel_by_hand(CENTRE, EVE), gain_eve)
    assert m.gain_bs == pytest.approx(gain_bs, rel=1e-10) and m.gain_eve == pytest.approx(gain_eve, rel=1e-10)
    assert m.channel_eve == pytest.approx(channel_by_hand(CENTRE, EVE), rel=1e-12)
    assert m.rate_bs == pytest.approx(r_bs, rel=1e-10) and m.rate_eve == pytest.approx(r_eve, rel=1e-10)
    assert m.secrecy_rate == pytest.approx(max(r_bs - r_eve, 0.0), rel=1e-10, abs=1e-12)
    assert m.transmit_power == pytest.approx(power)


def test_two_uavs_at_one_point_radiate_as_one_element_in_the_torch_twin():
    """Two UAVs at one point are one isotropic element of weight w1 + w2: AF = w1 + w2 in every direction and
    the integral 4 pi (w1 + w2)^2 (sinc 0 = 1), so both gains are 1 (eq. (10)) and the rates those of eq. (13)
    with G = 1; the torch twin's rates and their gradient stay finite (the sinc kernel's 0 / 0)."""
    from swarm_env import torch_physics

    pos = torch.tensor(np.stack([CENTRE, CENTRE]), dtype=torch.float64, requires_grad=True)
    weights = torch.tensor([W1, W2], dtype=torch.float64)
    r_bs, r_eve = torch_physics.rates(pos, weights, torch.tensor(EVE, dtype=torch.float64), CFG)
    power = P_MAX * (W1 + W2)
    assert r_bs.item() == pytest.approx(rate_by_hand(power, channel_by_hand(CENTRE, BS), 1.0), rel=1e-10)
    assert r_eve.item() == pytest.approx(rate_by_hand(power, channel_by_hand(CENTRE, EVE), 1.0), rel=1e-10)
    (r_bs - r_eve).backward()
    assert torch.isfinite(pos.grad).all()


def test_two_element_spherical_field_is_the_exact_path_sum_by_hand():
    """Spherical propagation (swarm_env.propagation): each UAV syncs on its exact path to the BS, psi_k = c_p (r_kB -
    d_B), so at the BS F = sum_k w_k d_B / r_kB (alpha = 2) and at the eavesdropper F = sum_k w_k (d_E / r_kE)
    exp(j c_p [(r_kB - d_B) - (r_kE - d_E)]); P_rad = 4 pi sum_kl w_k w_l cos(psi_k - psi_l) sinc(c_p d_kl)."""
    cfg = CFG.replace(propagation="spherical")
    pos, w = _pair(), np.array([W1, W2])
    r_b, r_e = np.linalg.norm(pos - BS, axis=1), np.linalg.norm(pos - EVE, axis=1)
    d_b, d_e = np.linalg.norm(CENTRE - BS), np.linalg.norm(CENTRE - EVE)
    psi = C_P * (r_b - d_b)
    f_bs = np.sum(w * d_b / r_b)
    f_eve = np.sum(w * d_e / r_e * np.exp(1j * (psi - C_P * (r_e - d_e))))
    p_rad = (
        4.0
        * math.pi
        * (W1**2 + W2**2 + 2 * W1 * W2 * math.cos(psi[0] - psi[1]) * math.sin(C_P * D_PAIR) / (C_P * D_PAIR))
    )
    m = links.secrecy_metrics(pos, w, EVE, cfg)
    assert m.gain_bs == pytest.approx(4 * math.pi * f_bs**2 / p_rad, rel=1e-9)
    assert m.gain_eve == pytest.approx(4 * math.pi * abs(f_eve) ** 2 / p_rad, rel=1e-9)
    power = P_MAX * (W1 + W2)
    assert m.rate_eve == pytest.approx(
        rate_by_hand(power, channel_by_hand(CENTRE, EVE), 4 * math.pi * abs(f_eve) ** 2 / p_rad), rel=1e-9
    )


# --------------------------------------------------------------- Gauss-Markov (paper VI-A)
def _stationary_run(a: float, steps: int = 30, n: int = 20000, seed: int = 0):
    """n eavesdroppers started in the stationary law (speed N(5, 1), heading N(mean, 1)) in an area too large to
    reach a wall, ``steps`` slots."""
    cfg = CFG.replace(eve_memory=a, eve_area_x=(-1e7, 1e7), eve_area_y=(-1e7, 1e7))
    rng = np.random.default_rng(seed)
    mean = rng.uniform(-np.pi, np.pi, n)
    state = EveState(np.zeros((n, 2)), 5.0 + rng.standard_normal(n), mean + rng.standard_normal(n), mean.copy())
    speeds, deviations = [state.speed], [state.heading - state.mean_heading]
    for _ in range(steps):
        state = gauss_markov_step(state, rng.standard_normal((n, 2)), cfg)
        speeds.append(state.speed)
        deviations.append(state.heading - state.mean_heading)
    return np.array(speeds), np.array(deviations)


@pytest.mark.parametrize("a", [0.1, 0.9])
def test_gauss_markov_stationary_spread_and_lag_one_autocorrelation_equal_a(a):
    """s_n = a s_{n-1} + (1 - a) s_mean + sqrt(1 - a^2) sigma w: the stationary law N(s_mean, sigma^2) is kept
    (sigma = 1 for speed and heading), and corr(s_n, s_{n+1}) = a.  With sqrt(1 - a) in place of sqrt(1 - a^2) the
    spread is 1 / sqrt(1 + a): 0.953 at a = 0.1, 0.725 at a = 0.9.  Standard errors here: ~0.002."""
    speeds, deviations = _stationary_run(a)
    for series, mean in ((speeds, 5.0), (deviations, 0.0)):
        x = series - mean
        assert x.mean() == pytest.approx(0.0, abs=0.01)
        assert x.std() == pytest.approx(1.0, abs=0.012)
        lag1 = np.mean(x[1:] * x[:-1]) / np.mean(x * x)
        assert lag1 == pytest.approx(a, abs=0.012)


def _wall_cases():
    """(start xy, heading, mean heading, the expected mirrored heading and mean, the reflected coordinate) for each
    wall of the [-200, 240]^2 area; a = 0.5, zero noise, speed 5 m/s: the heading is h = (h0 + m) / 2 and the
    step of 5 m crosses the wall by ~3.9 m."""
    h = math.pi / 2
    return {
        "x_hi": ((239.0, 0.0), 0.0, 0.4, (math.pi - 0.2, math.pi - 0.4), ("x", 480.0 - (239.0 + 5 * math.cos(0.2)))),
        "x_lo": (
            (-199.0, 0.0),
            math.pi,
            math.pi - 0.4,
            (0.2, 0.4),
            ("x", -400.0 - (-199.0 + 5 * math.cos(math.pi - 0.2))),
        ),
        "y_hi": ((0.0, 239.0), h, h + 0.4, (-(h + 0.2), -(h + 0.4)), ("y", 480.0 - (239.0 + 5 * math.sin(h + 0.2)))),
        "y_lo": ((0.0, -199.0), -h, -h - 0.4, (h + 0.2, h + 0.4), ("y", -400.0 - (-199.0 + 5 * math.sin(-h - 0.2)))),
    }


@pytest.mark.parametrize("wall", ["x_hi", "x_lo", "y_hi", "y_lo"])
def test_gauss_markov_mirrors_the_heading_and_its_mean_at_each_wall(wall):
    """x-walls map h -> pi - h, y-walls h -> -h, the mean heading too (else the mean drives her back into the wall)."""
    xy, heading, mean, (want_h, want_m), (axis, want_coord) = _wall_cases()[wall]
    cfg = CFG.replace(eve_memory=0.5)
    state = EveState(np.array([xy]), np.array([5.0]), np.array([heading]), np.array([mean]))
    new = gauss_markov_step(state, np.zeros((1, 2)), cfg)
    assert new.speed[0] == pytest.approx(5.0)
    assert new.heading[0] == pytest.approx(want_h, abs=1e-12)
    assert new.mean_heading[0] == pytest.approx(want_m, abs=1e-12)
    coord = new.position_xy[0, 0 if axis == "x" else 1]
    assert coord == pytest.approx(want_coord, abs=1e-9)
    other = new.position_xy[0, 1 if axis == "x" else 0]
    h = (heading + mean) / 2
    start_other = xy[1] if axis == "x" else xy[0]
    assert other == pytest.approx(start_other + 5 * (math.sin(h) if axis == "x" else math.cos(h)), abs=1e-9)
    # and the next slot heads away from the wall: its mean no longer points at it
    after = gauss_markov_step(new, np.zeros((1, 2)), cfg)
    step = after.position_xy[0] - new.position_xy[0]
    outward = {"x_hi": step[0], "x_lo": -step[0], "y_hi": step[1], "y_lo": -step[1]}[wall]
    assert outward < 0.0


def test_gauss_markov_speed_is_floored_at_zero():
    cfg = CFG.replace(eve_memory=0.5)
    state = EveState(np.array([[0.0, 0.0]]), np.array([1.0]), np.array([0.3]), np.array([0.3]))
    new = gauss_markov_step(state, np.array([[-20.0, 0.0]]), cfg)  # 0.5 + 2.5 - sqrt(0.75) 20 < 0
    assert new.speed[0] == 0.0 and np.array_equal(new.position_xy, [[0.0, 0.0]])


# --------------------------------------------------------- eq. (25): target policy smoothing
def _clipped_normal_std(sigma: float, c: float) -> float:
    """std of clip(N(0, sigma^2), -c, c): E[Y^2] = sigma^2 [(2 Phi(z) - 1) - 2 z phi(z)] + 2 c^2 (1 - Phi(z)), z = c / sigma."""
    z = c / sigma
    phi = math.exp(-0.5 * z * z) / math.sqrt(2 * math.pi)
    big_phi = 0.5 * (1.0 + math.erf(z / math.sqrt(2.0)))
    return math.sqrt(sigma**2 * ((2 * big_phi - 1) - 2 * z * phi) + 2 * c**2 * (1 - big_phi))


def test_clipped_normal_std_formula_against_its_limits():
    assert _clipped_normal_std(0.2, 100.0) == pytest.approx(0.2)  # no clipping
    assert _clipped_normal_std(100.0, 0.5) == pytest.approx(0.5, rel=1e-2)  # all clipped: +-c


def test_smoothed_target_action_is_clipped_gaussian_noise_eq_25():
    """sa = mu'(s) + eps, eps ~ clip(N(0, sigma^2), -c, c), then clipped to the action box [-1, 1]; sigma = 0.4,
    c = 0.5: 21.1 % of the noise sits on +-c (2 (1 - Phi(1.25))) and its std is 0.3215."""
    cfg = TD3Config(policy_noise=0.4, noise_clip=0.5)
    gen = torch.Generator().manual_seed(0)
    eps = smoothed_target_action(torch.zeros(100_000, 4), cfg, gen).numpy().ravel()
    assert np.abs(eps).max() <= 0.5 + 1e-7
    z = 0.5 / 0.4
    on_bounds = 2.0 * (1.0 - 0.5 * (1.0 + math.erf(z / math.sqrt(2.0))))
    assert np.mean(np.abs(eps) >= 0.5 - 1e-7) == pytest.approx(on_bounds, abs=0.004)
    assert eps.std() == pytest.approx(_clipped_normal_std(0.4, 0.5), abs=0.002)
    assert eps.mean() == pytest.approx(0.0, abs=0.003)
    # near the box's edge: mu' = 0.9, so sa = min(0.9 + eps, 1): P(sa = 1) = P(eps >= 0.1)
    near = smoothed_target_action(torch.full((100_000,), 0.9), cfg, gen).numpy()
    assert near.max() <= 1.0 and near.min() >= 0.4 - 1e-6
    p_edge = 1.0 - 0.5 * (1.0 + math.erf(0.1 / 0.4 / math.sqrt(2.0)))
    assert np.mean(near >= 1.0 - 1e-7) == pytest.approx(p_edge, abs=0.005)
    # off: the target action itself
    off = TD3Config(target_smoothing=False, policy_noise=0.4)
    x = torch.linspace(-1, 1, 11)
    assert torch.equal(smoothed_target_action(x, off, gen), x)


class _RecordingCritic(nn.Module):
    """A target critic that records the target actions it is asked about and values each at 0."""

    def __init__(self) -> None:
        super().__init__()
        self.seen: list[torch.Tensor] = []

    def forward(self, obs: torch.Tensor, act: torch.Tensor):
        self.seen.append(act.detach().clone())
        zero = torch.zeros(act.shape[0])
        return zero, zero


def _batch(obs_dim: int, act_dim: int, n: int = 4096, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {
        "obs": torch.randn(n, obs_dim, generator=g),
        "action": torch.rand(n, act_dim, generator=g) * 2 - 1,
        "reward": torch.randn(n, generator=g),
        "next_obs": torch.randn(n, obs_dim, generator=g),
        "done": torch.zeros(n),
    }


@pytest.mark.parametrize("smoothing", [True, False])
def test_td3_update_bootstraps_on_the_smoothed_target_action_eq_25(smoothing):
    """The Bellman target of TD3.update (eq. 24) asks the target critics about mu'(s') + clip(N(0, 0.3^2), -0.5, 0.5):
    the noise it added has the clipped normal's std (0.2934) and bounds; without smoothing, mu'(s') itself."""
    cfg = TD3Config(policy_noise=0.3, noise_clip=0.5, target_smoothing=smoothing, policy_delay=2)
    agent = make_td3(5, 3, cfg, seed=0)
    agent.critic_target = _RecordingCritic()
    batch = _batch(5, 3)
    agent.update(batch)
    with torch.no_grad():
        target_action = agent.actor_target(batch["next_obs"])
    (seen,) = agent.critic_target.seen
    inside = (target_action.abs() < 0.45).all(dim=1)  # the box clip [-1, 1] cannot touch these
    assert inside.float().mean() > 0.9
    eps = (seen - target_action)[inside].numpy()
    if smoothing:
        assert np.abs(eps).max() <= 0.5 + 1e-6
        assert eps.std() == pytest.approx(_clipped_normal_std(0.3, 0.5), abs=0.006)
        assert np.corrcoef(eps[:, 0], eps[:, 1])[0, 1] == pytest.approx(0.0, abs=0.05)  # per dimension
    else:
        np.testing.assert_array_equal(eps, 0.0)


def test_ctde_update_smooths_every_agents_target_action_eq_25():
    k, obs_dim, state_dim, act_dim = 3, 4, 5, 2
    agent = make_multi_agent(
        "ctde", "td3", k, obs_dim, state_dim, act_dim, seed=0, overrides={"policy_noise": 0.3, "noise_clip": 0.5}
    )
    agent.critic_target = _RecordingCritic()
    batch = _batch(state_dim + k * obs_dim, k * act_dim, n=2048)
    agent.update(batch)
    with torch.no_grad():
        target = agent.actors_target(batch["next_obs"][:, state_dim:].reshape(-1, k, obs_dim)).reshape(-1, k * act_dim)
    (seen,) = agent.critic_target.seen
    inside = (target.abs() < 0.45).all(dim=1)
    eps = (seen - target)[inside].numpy()
    assert np.abs(eps).max() <= 0.5 + 1e-6
    # every agent's channels carry the noise
    np.testing.assert_allclose(eps.std(axis=0), _clipped_normal_std(0.3, 0.5), atol=0.02)


# ------------------------------------------------------------ formation mode: absolute phases
FORM = SwarmConfig(num_uavs=8, action_mode="formation")
FORM_EVE = np.array([60.0, -120.0, 0.0])


def _psi_by_hand(positions: np.ndarray, eve: np.ndarray) -> np.ndarray:
    """psi_k = c_p (q_k - q_c) . (u_E - u_B): UAV k's phase at the eavesdropper relative to the BS-steered beam, the
    exponent of eq. (1) with eq. (2)'s sync."""
    centre = positions.mean(axis=0)
    return C_P * (positions - centre) @ (unit(eve - centre) - unit(BS - centre))


def _wrap(x):
    return np.angle(np.exp(1j * np.asarray(x)))


def test_formation_inverse_reports_each_uavs_absolute_phase():
    """formation_actions' phase channel is psi_k / pi (wrapped), absolutely: no common offset is free there."""
    rng = np.random.default_rng(3)
    old = np.array([20.0, 20.0, 110.0]) + rng.uniform(-2, 2, (8, 3))
    new = old + rng.uniform(-0.3, 0.3, (8, 3))
    action = formation_actions(old, new, np.ones(8), FORM_EVE, FORM)
    np.testing.assert_allclose(action[:, 9], _wrap(_psi_by_hand(new, FORM_EVE)) / np.pi, atol=1e-9)


@pytest.mark.parametrize("phases", [(0.8, 0.2), (-0.9, 0.7), (0.1, 0.95), (0.3, -0.3)])
def test_formation_two_uavs_take_the_least_move_to_the_asked_phase_difference(phases):
    """K = 2, centre fixed: psi_1 = -psi_2 (the offsets are opposite), and the channel asks psi_1 - psi_2 =
    pi (a_1 - a_2) mod 2 pi.  The least move from psi_1 = p gives psi_1 = p + delta, delta = [pi (a_1 - a_2) / 2 - p]
    reduced mod pi into [-pi/2, pi/2): the absolute phases, not only their difference."""
    cfg = SwarmConfig(num_uavs=2, action_mode="formation")
    old = np.array([[20.0, 20.0, 110.0], [20.7, 20.2, 110.0]])
    action = formation_actions(old, old, np.ones(2), FORM_EVE, cfg)
    action[:, 9] = phases
    flown, _ = formation_move(old, action, FORM_EVE, cfg)
    p = _psi_by_hand(old, FORM_EVE)[0]
    half = np.pi * (phases[0] - phases[1]) / 2.0
    delta = (half - p + np.pi / 2) % np.pi - np.pi / 2
    psi = _psi_by_hand(flown, FORM_EVE)
    np.testing.assert_allclose(psi, [p + delta, -(p + delta)], atol=1e-7)
    np.testing.assert_allclose(flown.mean(axis=0), old.mean(axis=0), atol=1e-12)


def test_formation_phase_channel_sets_the_absolute_phases_of_its_definition():
    """K = 8, phases asked at random: psi_k' = psi_k + wrap(e_k - theta) - mean_j wrap(e_j - theta), e_k = pi a_k
    - psi_k, theta the circular mean of e (slot.formation_targets' docstring), checked as numbers (not mod 2 pi)."""
    rng = np.random.default_rng(5)
    old = np.array([20.0, 20.0, 110.0]) + (np.arange(8) - 3.5)[:, None] * np.array([0.7, 0.2, 0.1])
    for _ in range(5):
        action = formation_actions(old, old, np.ones(8), FORM_EVE, FORM)
        asked = rng.uniform(-1, 1, 8)
        action[:, 9] = asked
        flown, _ = formation_move(old, action, FORM_EVE, FORM)
        psi = _psi_by_hand(old, FORM_EVE)
        e = np.pi * asked - psi
        theta = np.angle(np.exp(1j * e).sum())
        correction = _wrap(e - theta)
        np.testing.assert_allclose(_psi_by_hand(flown, FORM_EVE), psi + correction - correction.mean(), atol=1e-7)
        # and the relative phases are the asked ones
        rel = _wrap(_psi_by_hand(flown, FORM_EVE) - np.pi * asked)
        assert np.ptp(np.unwrap(rel)) < 1e-6


# ------------------------------------------- propagation and links: absolute values, batches, errors
def test_sync_phases_are_eq_2_and_the_exact_path_absolutely_plus_the_phase_error():
    """Far field (eq. (2)): psi_k = -c_p (q_k - q_c) . u_B; spherical: psi_k = c_p (|q_k - w_B| - |q_c - w_B|);
    a phase error is added to each UAV's own phase.  Absolute values: a common phase would pass any gain test."""
    pos = np.array([[20.0, 20.0, 110.0], [21.0, 19.5, 111.0], [19.2, 20.4, 109.5]])
    centre = pos.mean(axis=0)
    eps = np.array([0.1, -0.25, 0.4])
    far = -C_P * (pos - centre) @ unit(BS - centre)
    np.testing.assert_allclose(propagation.sync_phases(pos, CFG), far, atol=1e-9)
    np.testing.assert_allclose(propagation.sync_phases(pos, CFG, eps), far + eps, atol=1e-9)
    exact = C_P * (np.linalg.norm(pos - BS, axis=1) - np.linalg.norm(centre - BS))
    spherical = CFG.replace(propagation="spherical")
    np.testing.assert_allclose(propagation.sync_phases(pos, spherical, eps), exact + eps, atol=1e-7)


@pytest.mark.parametrize("alpha", [2.0, 3.0])
def test_received_field_is_the_documented_sum_as_a_complex_number_for_a_batch(alpha):
    """swarm_env.propagation's F(x): far field sum_k a_k exp(j c_p (p_k - q_c) . u_x), spherical sum_k a_k
    (d_x / r_kx)^(alpha / 2) exp(-j c_p (r_kx - d_x)); a batch of two swarms, alpha = 3 to see the amplitude's power."""
    rng = np.random.default_rng(2)
    nominal = np.array([20.0, 20.0, 110.0]) + rng.uniform(-1, 1, (2, 3, 3))
    radiating = nominal + rng.normal(0, 0.05, nominal.shape)
    centre = nominal.mean(axis=1)
    w = rng.uniform(0.2, 1.0, (2, 3))
    psi = rng.uniform(-np.pi, np.pi, (2, 3))
    rx = np.array([[-150.0, 100.0, 0.0], [200.0, -180.0, 0.0]])
    a = w * np.exp(1j * psi)
    for model in ("far_field", "spherical"):
        cfg = CFG.replace(propagation=model, path_loss_exponent=alpha)
        got = propagation.received_field(centre, radiating, w, psi, rx, cfg)
        for b in range(2):
            if model == "far_field":
                want = np.sum(a[b] * np.exp(1j * C_P * (radiating[b] - centre[b]) @ unit(rx[b] - centre[b])))
            else:
                d_x = np.linalg.norm(centre[b] - rx[b])
                r = np.linalg.norm(radiating[b] - rx[b], axis=1)
                want = np.sum(a[b] * (d_x / r) ** (alpha / 2) * np.exp(-1j * C_P * (r - d_x)))
            assert abs(got[b] - want) < 1e-9 * abs(want) + 1e-12, (model, b)


@pytest.mark.parametrize("route", ["links", "slot"])
def test_a_position_and_phase_error_in_closed_form(route):
    """Two UAVs at -+D/2 along x, UAV 2 radiating from D/2 + e (its sync from its nominal place) with a sync phase
    error eps: at the BS F = w1 + w2 exp(j (c_p e u_Bx + eps)), at the eavesdropper w1 e^{-jx} + w2 e^{j(x + c_p e u_Ex
    + eps)}; P_rad from the radiating distance D + e and the sync phases' difference c_p D u_Bx - eps."""
    e, eps = 0.03, 0.4
    error = np.array([[0.0, 0.0, 0.0], [e, 0.0, 0.0]])
    u_b, u_e = unit(BS - CENTRE), unit(EVE - CENTRE)
    x = C_P * D_PAIR / 2.0 * (u_e[0] - u_b[0])
    f_bs = W1 + W2 * np.exp(1j * (C_P * e * u_b[0] + eps))
    f_eve = W1 * np.exp(-1j * x) + W2 * np.exp(1j * (x + C_P * e * u_e[0] + eps))
    s = math.sin(C_P * (D_PAIR + e)) / (C_P * (D_PAIR + e))
    p_rad = 4 * math.pi * (W1**2 + W2**2 + 2 * W1 * W2 * math.cos(C_P * D_PAIR * u_b[0] - eps) * s)
    w, phase_error = np.array([W1, W2]), np.array([0.0, eps])
    if route == "links":
        m = links.secrecy_metrics(_pair(), w, EVE, CFG, position_error=error, phase_error=phase_error)
    else:
        m = slot_metrics(_pair(), w, EVE, CFG.replace(num_uavs=2), None, error, phase_error)
    assert m.gain_bs == pytest.approx(4 * math.pi * abs(f_bs) ** 2 / p_rad, rel=1e-9)
    assert m.gain_eve == pytest.approx(4 * math.pi * abs(f_eve) ** 2 / p_rad, rel=1e-9)


@pytest.mark.parametrize("model", ["far_field", "spherical"])
def test_link_figures_broadcast_a_batch_of_swarms_and_many_eavesdroppers(model):
    """B swarms with one weight vector and one eavesdropper give (B,) figures, each its own swarm's; one swarm and
    E eavesdroppers give (E,), each its own eavesdropper's."""
    cfg = CFG.replace(propagation=model)
    rng = np.random.default_rng(4)
    swarms = np.array([20.0, 20.0, 110.0]) + rng.uniform(-2, 2, (3, 4, 3))
    w = np.array([1.0, 0.5, 0.8, 0.3])
    eves = np.array([[-150.0, 100.0, 0.0], [200.0, -180.0, 0.0]])
    error = np.zeros(4)
    batch = links.secrecy_metrics(swarms, w, eves[0], cfg, phase_error=error)
    many = links.secrecy_metrics(swarms[0], w, eves, cfg, phase_error=error)
    assert batch.rate_eve.shape == (3,) and many.rate_eve.shape == (2,)
    for b in range(3):
        one = links.secrecy_metrics(swarms[b], w, eves[0], cfg, phase_error=error)
        assert batch.rate_eve[b] == pytest.approx(float(one.rate_eve), rel=1e-12)
        assert batch.gain_bs[b] == pytest.approx(float(one.gain_bs), rel=1e-12)
    for e in range(2):
        one = links.secrecy_metrics(swarms[0], w, eves[e], cfg, phase_error=error)
        assert many.rate_eve[e] == pytest.approx(float(one.rate_eve), rel=1e-12)


def test_fraunhofer_distance_is_2_d_squared_over_lambda_per_swarm():
    line = np.array([[0.0, 0.0, 100.0], [0.3, 0.0, 100.0], [1.0, 0.0, 100.0]])  # D = 1 m
    square = np.array([[0.0, 0.0, 100.0], [2.0, 0.0, 100.0], [0.0, 2.0, 100.0]])  # D = 2 sqrt(2) m
    got = propagation.fraunhofer_distance(np.stack([line, square]), CFG)
    np.testing.assert_allclose(got, [2.0 * 1.0 / LAMBDA, 2.0 * 8.0 / LAMBDA], rtol=1e-12)


def test_target_index_is_the_eavesdropper_with_the_best_channel_from_the_centre():
    """From the centre (20, 20, 110) the eavesdropper below it is both closer and higher in elevation than the
    one at (60, 60, 0): eqs. (3)-(6) by hand pick it (a wrong centre, e.g. (50, 50, 50), picks the other)."""
    pos = np.array([[19.0, 20.0, 110.0], [21.0, 20.0, 110.0], [20.0, 19.0, 109.0], [20.0, 21.0, 111.0]])
    eves = np.array([[60.0, 60.0, 0.0], [20.0, 20.0, 0.0]])
    centre = pos.mean(axis=0)
    by_hand = int(np.argmax([channel_by_hand(centre, e) for e in eves]))
    assert by_hand == 1 and links.target_index(pos, eves, CFG) == 1


def test_secrecy_bounds_by_hand_per_swarm_and_in_the_area():
    """physics.secrecy_rate_upper_bound = log2(1 + P_max sum_k I_k g_B K / sigma^2); with errors of variance s^2 the
    directivity is K e^{-s^2} + 1 - e^{-s^2} (links.expected_secrecy_rate_upper_bound); secrecy_bound_in_area the
    best of these over the area's 9^3 grid with every weight 1.  A batch of two swarms: each its own bound."""
    k = 3
    offsets = np.array([[-0.5, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.5, 0.0]])
    centres = np.array([[10.0, 10.0, 105.0], [35.0, 30.0, 118.0]])
    swarms = centres[:, None, :] + offsets
    w = np.array([[1.0, 0.5, 0.25], [0.2, 0.9, 1.0]])
    for b in range(2):
        g = channel_by_hand(swarms[b].mean(axis=0), BS)
        want = rate_by_hand(P_MAX * w[b].sum(), g, float(k))
        assert P.secrecy_rate_upper_bound(swarms, w, CFG)[b] == pytest.approx(want, rel=1e-10)
    noisy = CFG.replace(num_uavs=k, phase_error_std_rad=0.3, position_error_std_m=0.01)
    s2 = 0.3**2 + (C_P * 0.01) ** 2
    directivity = k * math.exp(-s2) + 1 - math.exp(-s2)
    for b in range(2):
        g = channel_by_hand(swarms[b].mean(axis=0), BS)
        want = rate_by_hand(P_MAX * w[b].sum(), g, directivity)
        assert links.expected_secrecy_rate_upper_bound(swarms, w, noisy)[b] == pytest.approx(want, rel=1e-10)
    grid = [np.linspace(0, 40, 9), np.linspace(0, 40, 9), np.linspace(100, 120, 9)]
    best = max(
        rate_by_hand(P_MAX * k, channel_by_hand(np.array([x, y, z]), BS), directivity)
        for x in grid[0]
        for y in grid[1]
        for z in grid[2]
    )
    assert links.secrecy_bound_in_area(noisy) == pytest.approx(best, rel=1e-10)


def test_slot_energy_of_a_batch_sums_over_the_uavs_only_eq_17():
    vel = np.zeros((2, 3, 4, 3))
    vel[..., 0] = np.arange(24).reshape(2, 3, 4) * 0.5  # 0 .. 11.5 m/s along x
    got = P.flight_energy(vel, CFG)
    assert got.shape == (2, 3)
    for i in range(2):
        for j in range(3):
            want = sum(level_power_by_hand(v) for v in vel[i, j, :, 0])
            assert got[i, j] == pytest.approx(want, rel=1e-10)


# ------------------------------------------------------------ speed limits and slot durations
def test_speed_limit_scales_with_the_slot_duration():
    """A move of one slot is at most V_max delta_t horizontally and V_z delta_t vertically, the horizontal part
    shortened along its direction: delta_t = 2 s allows 40 m and 20 m; delta_t = 0.02 s, 0.4 m and 0.2 m."""
    old = np.array([[10.0, 10.0, 110.0]])
    long = CFG.replace(slot_duration=2.0)
    np.testing.assert_allclose(limit_speed(old, old + [[60.0, 80.0, 30.0]], long), old + [[24.0, 32.0, 20.0]])
    np.testing.assert_allclose(limit_speed(old, old + [[30.0, 0.0, -5.0]], long), old + [[30.0, 0.0, -5.0]])
    short = CFG.replace(slot_duration=0.02)
    np.testing.assert_allclose(limit_speed(old, old + [[0.3, 0.4, 0.5]], short), old + [[0.24, 0.32, 0.2]])


def test_formation_translation_is_velocity_times_the_slot_duration():
    """delta_t = 2 s: votes of (0.25, -0.1, 0.2) move the centre by (5, -2, 2) m/s x 2 s, and the inverse reads
    that move back as the same votes."""
    cfg = FORM.replace(slot_duration=2.0)
    old = np.array([20.0, 20.0, 110.0]) + (np.arange(8) - 3.5)[:, None] * np.array([0.7, 0.2, 0.0])
    hold = formation_actions(old, old, np.ones(8), FORM_EVE, cfg)
    moved = hold.copy()
    moved[:, 0:3] = [0.25, -0.1, 0.2]
    flown, outside = formation_move(old, moved, FORM_EVE, cfg)
    np.testing.assert_allclose(flown.mean(axis=0), old.mean(axis=0) + [10.0, -4.0, 4.0], atol=1e-6)
    assert not outside.any()
    back = formation_actions(old, old + [10.0, -4.0, 4.0], np.ones(8), FORM_EVE, cfg)
    np.testing.assert_allclose(back[:, 0:3], np.broadcast_to([0.25, -0.1, 0.2], (8, 3)), atol=1e-12)


def test_formation_edge_flags_exactly_the_uavs_commanded_outside_for_each_swarm_of_a_batch():
    """Swarm 0 holds a formation whose lowest UAV sits exactly on the floor z = 100 m (inside: not flagged); swarm 1
    is commanded 0.5 m below it (its lowest UAV flagged, the others not)."""
    cfg = FORM.replace(num_uavs=3)
    base = np.array([[20.0, 20.0, 100.0], [20.7, 20.0, 100.6], [19.3, 20.0, 101.2]])
    batch = np.stack([base, base])
    actions = formation_actions(batch, batch, np.ones((2, 3)), np.broadcast_to(FORM_EVE, (2, 3)), cfg)
    actions[1, :, 2] = -0.05  # vote -0.5 m/s down for one second: the lowest UAV's target is z = 99.5 m
    _, outside = formation_move(batch, actions, np.broadcast_to(FORM_EVE, (2, 3)), cfg)
    np.testing.assert_array_equal(outside, [[False, False, False], [True, False, False]])
    # the same at the ceiling z = 120 m: exactly on it is inside, 0.5 m above it is outside
    top = base + [0.0, 0.0, 18.8]  # the highest UAV at 120 m
    batch = np.stack([top, top])
    actions = formation_actions(batch, batch, np.ones((2, 3)), np.broadcast_to(FORM_EVE, (2, 3)), cfg)
    actions[1, :, 2] = 0.05
    _, outside = formation_move(batch, actions, np.broadcast_to(FORM_EVE, (2, 3)), cfg)
    np.testing.assert_array_equal(outside, [[False, False, False], [False, False, True]])


def test_formation_slot_refers_its_phase_channel_to_the_first_observed_eavesdropper():
    """With E = 2 eavesdroppers the formation mode's phase channel is the first one's (where the policy saw her):
    the slot flies exactly formation_move with her; with one eavesdropper, with her."""
    for e in (1, 2):
        cfg = FORM.replace(num_uavs=3, num_eavesdroppers=e)
        old = np.array([[20.0, 20.0, 110.0], [20.7, 20.2, 110.0], [19.4, 19.6, 110.3]])
        observed = np.array([[60.0, -120.0, 0.0], [-150.0, 100.0, 0.0]])[:e]
        first = observed[0]
        actions = formation_actions(old, old, np.ones(3), first, cfg)
        actions[:, 9] = [0.3, -0.6, 0.9]
        want, _ = formation_move(old, actions, first, cfg)
        new, _, _ = slot_outcome(
            old, actions, observed if e > 1 else first, cfg, observed_eve=observed if e > 1 else first
        )
        np.testing.assert_allclose(new, want, atol=1e-12)
        other = formation_move(old, actions, np.array([-150.0, 100.0, 0.0]), cfg)[0]
        assert np.abs(other - want).max() > 1e-3  # the channel does depend on which eavesdropper


# ---------------------------------------------------------------- acting: exploration and seeds
def test_exploration_adds_gaussian_noise_from_the_seeded_training_generator():
    """act(explore=True) = clip(mu(s) + sigma N(0, 1), -1, 1) per dimension, the noise drawn from the learner's
    training generator seeded with its seed (so a run is reproducible); float64 observations are accepted."""
    cfg = TD3Config(exploration_noise=0.3)
    agent = make_td3(5, 3, cfg, seed=7)
    obs = np.random.default_rng(0).standard_normal((4000, 5))  # float64
    mean = agent.act(obs, explore=False)
    noisy = agent.act(obs, explore=True)
    draw = torch.randn((4000, 3), generator=torch.Generator().manual_seed(7)).numpy()
    np.testing.assert_allclose(noisy, np.clip(mean + 0.3 * draw, -1, 1), atol=1e-6)
    inside = np.abs(mean) < 0.1
    assert (noisy - mean)[inside].std() == pytest.approx(0.3, abs=0.015)


def test_diffusion_evaluation_draws_from_its_own_generator_not_the_training_one():
    """A diffusion actor samples its chain in both modes: evaluation from the evaluation generator (restarted by
    seed_evaluation, so it repeats), never from the training generator (whose state it leaves as it was)."""
    agent = make_gdmtd3(5, 3, seed=0)
    obs = np.random.default_rng(1).standard_normal((16, 5)).astype(np.float32)
    before = agent.generator.get_state()
    agent.seed_evaluation()
    first = agent.act(obs, explore=False)
    assert torch.equal(agent.generator.get_state(), before)
    agent.seed_evaluation()
    np.testing.assert_array_equal(agent.act(obs, explore=False), first)
    agent.act(obs, explore=True)
    assert not torch.equal(agent.generator.get_state(), before)


def test_gdmtd3_and_ddpg_factories_follow_the_paper_and_the_config():
    """Table III: T = 4 denoising steps; DDPG's MLP actor takes the config's hidden sizes, one critic, no smoothing."""
    assert make_gdmtd3(5, 3).actor.T == 4
    ddpg = make_ddpg(5, 3, TD3Config(actor_hidden=(32, 16)))
    widths = [m.out_features for m in ddpg.actor.modules() if isinstance(m, nn.Linear)]
    assert widths == [32, 16, 3]
    assert ddpg.cfg.twin is False and ddpg.cfg.target_smoothing is False and ddpg.cfg.policy_delay == 1


def test_gauss_markov_spreads_scale_with_their_own_stds():
    """sigma_s = 2 m/s and sigma_h = 0.5 rad at a = 0.5: the stationary spreads are those stds themselves."""
    cfg = CFG.replace(eve_memory=0.5, eve_speed_std=2.0, eve_heading_std=0.5, eve_mean_speed=12.0)
    cfg = cfg.replace(eve_area_x=(-1e7, 1e7), eve_area_y=(-1e7, 1e7))
    rng = np.random.default_rng(3)
    n = 20000
    state = EveState(np.zeros((n, 2)), 12.0 + 2.0 * rng.standard_normal(n), 0.5 * rng.standard_normal(n), np.zeros(n))
    speeds, headings = [], []
    for _ in range(20):
        state = gauss_markov_step(state, rng.standard_normal((n, 2)), cfg)
        speeds.append(state.speed)
        headings.append(state.heading - state.mean_heading)
    assert np.std(speeds) == pytest.approx(2.0, abs=0.03) and np.mean(speeds) == pytest.approx(12.0, abs=0.03)
    assert np.std(headings) == pytest.approx(0.5, abs=0.008)


@pytest.mark.parametrize("axis", [0, 1])
def test_gauss_markov_ending_exactly_on_a_wall_is_inside_and_a_long_step_is_clipped(axis):
    """The area is closed: a step ending exactly on x = 240 (or y = 240) is no wall hit (nothing is mirrored); a step
    of 1000 m from 239 m reflects to -759 m, beyond the far wall, and is clipped onto it (-200 m)."""
    cfg = CFG.replace(eve_memory=1.0)  # the speed and heading stay as they are
    heading = 0.0 if axis == 0 else math.pi / 2
    start = np.zeros((1, 2))
    start[0, axis] = 235.0
    state = EveState(start, np.array([5.0]), np.array([heading]), np.array([heading]))
    new = gauss_markov_step(state, np.zeros((1, 2)), cfg)
    assert new.position_xy[0, axis] == pytest.approx(240.0, abs=1e-9)
    assert new.heading[0] == heading and new.mean_heading[0] == heading
    start[0, axis] = 239.0
    far = gauss_markov_step(state._replace(position_xy=start, speed=np.array([1000.0])), np.zeros((1, 2)), cfg)
    assert far.position_xy[0, axis] == pytest.approx(-200.0)
    start[0, axis] = -199.0
    back = np.pi - heading if axis == 0 else -heading
    low = gauss_markov_step(
        EveState(start, np.array([1000.0]), np.array([back]), np.array([back])), np.zeros((1, 2)), cfg
    )
    assert low.position_xy[0, axis] == pytest.approx(240.0)
    # ... and the low wall likewise: a 5 m step from -195 m towards it ends on -200 m, inside, heading kept.
    start[0, axis] = -195.0
    on_low = gauss_markov_step(
        EveState(start, np.array([5.0]), np.array([back]), np.array([back])), np.zeros((1, 2)), cfg
    )
    assert on_low.position_xy[0, axis] == -200.0
    assert on_low.heading[0] == back and on_low.mean_heading[0] == back


# ----------------------------------------------------- physics: edges of the inputs and of the batch
def test_negative_or_too_large_weights_are_refused():
    for bad in ([0.5, -0.1], [1.2, 0.5]):
        with pytest.raises(ValueError, match=r"\[0, 1\]"):
            P.secrecy_metrics(_pair(), bad, EVE, CFG)


def test_a_silent_array_has_zero_gain_everywhere():
    """All weights 0: nothing radiates, G = 0 in every direction (eqs. (10)-(11) would be 0/0)."""
    assert P.antenna_gain(_pair(), [0.0, 0.0], BS - CENTRE, EVE - CENTRE, CFG) == 0.0
    assert P.antenna_gain(_pair(), [0.0, 0.0], BS - CENTRE, BS - CENTRE, CFG) == 0.0


def test_radiation_integral_of_a_large_four_dimensional_batch_is_each_swarms_closed_form():
    """A (4, 300, 2, 3) batch of two-element arrays (large enough for the triangle-only sinc kernel): each integral
    is 4 pi (w1^2 + w2^2 + 2 w1 w2 cos(c_p D u_x) sin(c_p D) / (c_p D)) for its own spacing D and steering u."""
    rng = np.random.default_rng(6)
    spacing = rng.uniform(0.05, 1.0, (4, 300))
    pos = np.zeros((4, 300, 2, 3))
    pos[..., 1, 0] = spacing
    steer = P.unit_vector(rng.normal(size=(4, 300, 3)))
    w = np.array([W1, W2])
    got = P.radiation_integral(pos, np.broadcast_to(w, (4, 300, 2)), steer, CFG)
    x = C_P * spacing
    want = 4 * np.pi * (W1**2 + W2**2 + 2 * W1 * W2 * np.cos(x * steer[..., 0]) * np.sin(x) / x)
    np.testing.assert_allclose(got, want, rtol=1e-10)


def test_quadrature_reference_of_one_swarm_matches_the_two_element_closed_form():
    _, integral, _, _ = _pair_by_hand()
    assert P.radiation_integral_quadrature(_pair(), [W1, W2], BS - CENTRE, CFG) == pytest.approx(integral, rel=1e-6)


def test_far_field_figures_broadcast_swarms_weights_and_eavesdroppers():
    """Far field without errors: B swarms with one weight vector, one swarm with B weight vectors, each (B,)."""
    rng = np.random.default_rng(8)
    swarms = np.array([20.0, 20.0, 110.0]) + rng.uniform(-2, 2, (3, 4, 3))
    weights = rng.uniform(0.1, 1.0, (3, 4))
    by_swarm = P.secrecy_metrics(swarms, weights[0], EVE, CFG)
    by_weight = P.secrecy_metrics(swarms[0], weights, EVE, CFG)
    assert by_swarm.gain_eve.shape == by_weight.gain_eve.shape == (3,)
    for b in range(3):
        assert by_swarm.gain_eve[b] == pytest.approx(float(P.secrecy_metrics(swarms[b], weights[0], EVE, CFG).gain_eve))
        assert by_weight.gain_eve[b] == pytest.approx(
            float(P.secrecy_metrics(swarms[0], weights[b], EVE, CFG).gain_eve)
        )


@pytest.mark.parametrize("combining", ["strongest", "colluding"])
def test_several_eavesdroppers_combine_each_ones_own_figures_under_the_slots_errors(combining):
    """E = 2 eavesdroppers, a batch of two swarms, with a position and a phase error: each eavesdropper's rate is the
    single-eavesdropper rate under the same errors; 'strongest' leaks max_e R_e, 'colluding' log2(1 + sum_e (2^R_e - 1));
    the channels are eqs. (3)-(6) by hand (the BS's, and the loudest eavesdropper's)."""
    cfg = CFG.replace(num_uavs=3, num_eavesdroppers=2, eavesdropper_combining=combining)
    rng = np.random.default_rng(9)
    swarms = np.array([20.0, 20.0, 110.0]) + rng.uniform(-1, 1, (2, 3, 3))
    w = rng.uniform(0.3, 1.0, (2, 3))
    eves = np.array([[-150.0, 100.0, 0.0], [60.0, 30.0, 0.0]])
    position_error = rng.normal(0, 0.02, (2, 3, 3))
    phase_error = rng.normal(0, 0.2, (2, 3))
    m = slot_metrics(swarms, w, np.broadcast_to(eves, (2, 2, 3)), cfg, None, position_error, phase_error)
    single = CFG.replace(num_uavs=3)
    for b in range(2):
        each = [
            links.secrecy_metrics(swarms[b], w[b], e, single, None, position_error[b], phase_error[b]) for e in eves
        ]
        rates = np.array([float(x.rate_eve) for x in each])
        leak = rates.max() if combining == "strongest" else math.log2(1 + np.sum(2.0**rates - 1))
        assert m.rate_eve[b] == pytest.approx(leak, rel=1e-10)
        np.testing.assert_allclose(m.rate_eve_each[b], rates, rtol=1e-10)
        assert m.rate_bs[b] == pytest.approx(float(each[0].rate_bs), rel=1e-12)
        assert m.secrecy_rate[b] == pytest.approx(max(float(each[0].rate_bs) - leak, 0.0), rel=1e-10, abs=1e-12)
        centre = swarms[b].mean(axis=0)
        loudest = int(np.argmax(rates))
        assert m.channel_bs[b] == pytest.approx(channel_by_hand(centre, BS), rel=1e-12)
        assert m.channel_eve[b] == pytest.approx(channel_by_hand(centre, eves[loudest]), rel=1e-12)
        assert m.gain_eve[b] == pytest.approx(float(each[loudest].gain_eve), rel=1e-10)
        assert m.transmit_power[b] == pytest.approx(P_MAX * w[b].sum())


@pytest.mark.parametrize("model", ["far_field", "spherical"])
def test_one_swarm_with_a_batch_of_weights_under_errors(model):
    cfg = CFG.replace(propagation=model)
    rng = np.random.default_rng(10)
    swarm = np.array([20.0, 20.0, 110.0]) + rng.uniform(-2, 2, (4, 3))
    weights = rng.uniform(0.1, 1.0, (3, 4))
    m = links.secrecy_metrics(swarm, weights, EVE, cfg, phase_error=np.zeros(4))
    assert m.gain_eve.shape == (3,)
    for b in range(3):
        one = links.secrecy_metrics(swarm, weights[b], EVE, cfg, phase_error=np.zeros(4))
        assert m.gain_eve[b] == pytest.approx(float(one.gain_eve), rel=1e-12)


def test_difference_rewards_silence_each_uav_under_the_same_errors_and_eavesdroppers():
    """w1 (R_SE - R_SE^{-k}) + r_k with E = 2 eavesdroppers and a position and phase error: silencing a UAV that was
    silent already changes nothing (so its difference reward is its own r_k: the counterfactual keeps the slot's
    errors); silencing one of the two radiating UAVs leaves one isotropic element (G = 1 whatever the errors), whose
    R_SE^{-k} = [R_bs - max_e R_e]^+ is worked by hand."""
    cfg = TEAM.replace(num_eavesdroppers=2)
    positions, actions, _ = _reward_scene()
    actions = actions.copy()
    actions[1, 3] = 0.0  # UAV 1 radiates too, weight 0.5
    eves = np.array([[-600.0, -600.0, 0.0], [-500.0, 100.0, 0.0]])
    rng = np.random.default_rng(11)
    position_error, phase_error = rng.normal(0, 0.02, (4, 3)), rng.normal(0, 0.3, 4)
    new, weights, out = slot_outcome(
        positions, actions, eves, cfg, True, position_error=position_error, phase_error=phase_error
    )
    np.testing.assert_array_equal(weights, [1.0, 0.5, 0.0, 0.0])
    centre = new.mean(axis=0)

    def alone(weight):
        r_bs = rate_by_hand(P_MAX * weight, channel_by_hand(centre, BS), 1.0)
        r_eve = max(rate_by_hand(P_MAX * weight, channel_by_hand(centre, e), 1.0) for e in eves)
        return max(r_bs - r_eve, 0.0)

    secrecy = float(out.metrics.secrecy_rate)
    want = out.rewards + 0.7 * np.array([secrecy - alone(0.5), secrecy - alone(1.0), 0.0, 0.0])
    np.testing.assert_allclose(out.difference_rewards, want, rtol=1e-9, atol=1e-12)


def test_smoothed_target_action_stays_in_the_box_at_both_edges_and_zero_noise_draws_nothing():
    """sa = clip(mu' + eps, -1, 1) at mu' = -0.9 too (P(sa = -1) = P(eps <= -0.1)); sigma = 0 returns mu' itself
    without drawing from the generator (the training stream is not shifted)."""
    cfg = TD3Config(policy_noise=0.4, noise_clip=0.5)
    gen = torch.Generator().manual_seed(1)
    low = smoothed_target_action(torch.full((100_000,), -0.9), cfg, gen).numpy()
    assert low.min() >= -1.0 and low.max() <= -0.4 + 1e-6
    p_edge = 0.5 * (1.0 + math.erf(-0.1 / 0.4 / math.sqrt(2.0)))
    assert np.mean(low <= -1.0 + 1e-7) == pytest.approx(p_edge, abs=0.005)
    state = gen.get_state()
    x = torch.linspace(-1, 1, 5)
    assert torch.equal(smoothed_target_action(x, TD3Config(policy_noise=0.0), gen), x)
    assert torch.equal(gen.get_state(), state)


def test_ddpg_critic_loss_is_the_single_critics_td_error_by_hand():
    """One critic (DDPG): loss = mean (Q(s, a) - y)^2, y = r + gamma (1 - done) Q'(s', mu'(s')) (eq. 24), nothing
    added for the absent second critic."""
    agent = make_ddpg(4, 2, TD3Config(gamma=0.5), seed=0)
    batch = _batch(4, 2, n=64)
    batch["done"] = (torch.arange(64) % 3 == 0).float()
    with torch.no_grad():
        q_next, _ = agent.critic_target(batch["next_obs"], agent.actor_target(batch["next_obs"]))
        y = batch["reward"] + 0.5 * (1 - batch["done"]) * q_next
        q, _ = agent.critic(batch["obs"], batch["action"])
        expected = ((q - y) ** 2).mean().item()
    assert agent.update(batch)["critic_loss"] == pytest.approx(expected, rel=1e-5)


def test_critics_take_the_configs_hidden_sizes():
    agent = make_td3(5, 3, TD3Config(critic_hidden=(24, 12)), seed=0)
    for net in (agent.critic.q1_net, agent.critic.q2_net, agent.critic_target.q1_net):
        widths = [m.out_features for m in net.modules() if isinstance(m, nn.Linear)]
        assert widths == [24, 12, 1]


def test_normalised_q_loss_is_minus_mean_q_over_mean_abs_q_with_the_scale_detached():
    """TD3+BC's Q term: -mean Q / mean |Q|, its gradient -1 / (n mean |Q|) per entry (the scale is a constant)."""
    q = torch.tensor([1.0, -3.0, 2.0, 4.0], requires_grad=True)
    loss = normalised_q_loss(q)
    assert loss.item() == pytest.approx(-1.0 / 2.5)
    loss.backward()
    np.testing.assert_allclose(q.grad.numpy(), np.full(4, -1.0 / (4 * 2.5)), rtol=1e-6)
    assert normalised_q_loss(torch.zeros(3)).item() == 0.0  # the scale is floored, no 0 / 0
    # The floor is 1e-6 and no more: a batch with mean |Q| < 1 keeps its own scale.
    assert normalised_q_loss(torch.tensor([0.5, -0.1])).item() == pytest.approx(-0.2 / 0.3)
    assert normalised_q_loss(torch.full((3,), 1e-8)).item() == pytest.approx(-1e-8 / 1e-6)


def test_td3_checkpoint_without_an_evaluation_seed_keeps_the_learners_own():
    """Checkpoints written before the evaluation seed was saved load, and evaluate with this learner's seed."""
    from agents.base import evaluation_seed

    old = make_td3(5, 3, TD3Config(), seed=7).state_dict()
    del old["eval_seed"]
    agent = make_td3(5, 3, TD3Config(), seed=3)
    agent.load_state_dict(old)
    assert agent.eval_generator.initial_seed() == evaluation_seed(3) != evaluation_seed(7)


# ------------------------------------------------------------------ the diffusion actor's pieces
def test_noise_schedules_by_hand():
    """'vp' (eq. (32)): beta_t = 1 - exp(-b_min / T - (2t - 1) / (2 T^2) (b_max - b_min)); 'cosine' (Nichol &
    Dhariwal, s = 0.008): abar_t = f(t) / f(0), f(t) = cos^2((t / T + s) / (1 + s) pi / 2), beta_t = 1 - abar_t /
    abar_{t-1} (at most 0.999); 'linear' at T = 4: linspace(1e-4, 2e-2) x min(1000 / T, 0.999 / 2e-2)."""
    T = 4
    vp = [1 - math.exp(-0.1 / T - (2 * t - 1) / (2 * T**2) * 9.9) for t in range(1, T + 1)]
    np.testing.assert_allclose(make_beta_schedule("vp", T), vp, rtol=1e-12)
    np.testing.assert_allclose(make_beta_schedule("vp", T, 0.0, 0.0), np.zeros(T), atol=0)  # b_min = b_max = 0 allowed
    f = [math.cos((t / T + 0.008) / 1.008 * math.pi / 2) ** 2 for t in range(T + 1)]
    abar = [x / f[0] for x in f]
    cosine = [min(1 - abar[t] / abar[t - 1], 0.999) for t in range(1, T + 1)]
    np.testing.assert_allclose(make_beta_schedule("cosine", T), cosine, rtol=1e-12)
    scale = min(1000.0 / T, 0.999 / 2e-2)
    np.testing.assert_allclose(make_beta_schedule("linear", T), np.linspace(scale * 1e-4, scale * 2e-2, T), rtol=1e-12)
    for bad in (0, True, 2.0):
        with pytest.raises(ValueError, match="denoising_steps"):
            make_beta_schedule("vp", bad)
    with pytest.raises(ValueError, match="beta_min"):
        make_beta_schedule("vp", T, 2.0, 1.0)
    for betas in ([0.1, 1.0], [0.0, 0.5], [[0.1, 0.2]]):
        with pytest.raises(ValueError, match="betas"):
            diffusion_coefficients(np.array(betas))


def test_sinusoidal_time_embedding_by_hand():
    """emb(t) = [sin(t f_i), cos(t f_i)], f_i = 10000^(-i / (half - 1)), i < half = dim / 2 (default dim 16)."""
    emb = SinusoidalTimeEmbedding()
    t = torch.tensor([0, 1, 3])
    freqs = [10000.0 ** (-i / 7) for i in range(8)]
    want = [[math.sin(s * f) for f in freqs] + [math.cos(s * f) for f in freqs] for s in (0, 1, 3)]
    np.testing.assert_allclose(emb(t).numpy(), want, atol=1e-6)
    assert "freqs" not in emb.state_dict()  # derived, not saved
    small = SinusoidalTimeEmbedding(4)  # half = 2: f = (1, 10000^-1)
    want = [[math.sin(s), math.sin(s * 1e-4), math.cos(s), math.cos(s * 1e-4)] for s in (0, 1, 3)]
    np.testing.assert_allclose(small(t).numpy(), want, atol=1e-6)
    with pytest.raises(ValueError, match="even"):
        SinusoidalTimeEmbedding(15)


def test_noise_predictor_layers_are_the_papers_fig_3():
    """time: 16 -> 32 -> Mish -> 16; state: 256 -> Mish -> 256 -> Mish (Fig. 3)."""
    net = NoisePredictor(5, 3)
    assert [type(m).__name__ for m in net.time_mlp] == ["Linear", "Mish", "Linear"]
    assert [m.out_features for m in net.time_mlp if isinstance(m, nn.Linear)] == [32, 16]
    assert [type(m).__name__ for m in net.state_mlp] == ["Linear", "Mish", "Linear", "Mish"]
    assert [m.out_features for m in net.state_mlp if isinstance(m, nn.Linear)] == [256, 256]


def test_the_reverse_chain_adds_no_noise_at_its_last_step():
    """T = 1: the chain draws x_T and no z (the reverse step adds sigma_t z only for t > 1), so it advances the generator by
    exactly one (B, A) normal draw."""
    actor = DiffusionActor(5, 3, 1)
    gen, ref = torch.Generator().manual_seed(3), torch.Generator().manual_seed(3)
    actor(torch.zeros(4, 5), generator=gen)
    torch.randn(4, 3, generator=ref)
    assert torch.equal(gen.get_state(), ref.get_state())


def test_diffusion_actor_defaults_validation_and_action_box():
    """Table III's T = 4 and Fig. 3's 256 hidden units by default; T must be an integer >= 1 (not a bool) and the box
    non-empty; every sample lies in the box [low, high], reached at both ends when the box is narrow."""
    actor = DiffusionActor(5, 3)
    assert actor.T == 4 and actor.eps_net.mid_in.out_features == 256
    for bad in (True, 0):
        with pytest.raises(ValueError, match="denoising_steps"):
            DiffusionActor(5, 3, bad)
    with pytest.raises(ValueError, match="action_low < action_high"):
        DiffusionActor(5, 3, action_low=0.5, action_high=0.5)
    narrow = DiffusionActor(5, 3, action_low=-0.05, action_high=0.05)
    with torch.no_grad():
        a = narrow(torch.randn(2000, 5, generator=torch.Generator().manual_seed(0)), generator=torch.Generator())
    assert a.min().item() == pytest.approx(-0.05) and a.max().item() == pytest.approx(0.05)


def test_commanded_velocity_clips_the_horizontal_part_and_keeps_the_vertical():
    """(1, 1, 0.5): horizontal (20, 20) m/s clipped to norm 20 along the diagonal, vertical 0.5 x 10 = 5 m/s kept."""
    cfg = SwarmConfig(num_uavs=1)
    got = commanded_velocity(np.array([1.0, 1.0, 0.5]), cfg)
    r = 20.0 / math.sqrt(2.0)
    np.testing.assert_allclose(got, [r, r, 5.0], atol=1e-12)
    slow = SwarmConfig(num_uavs=1, max_speed_horizontal=0.5)  # a V_max below 1 m/s: 0.3 m/s asked, 0.3 m/s flown
    np.testing.assert_allclose(commanded_velocity(np.array([0.6, 0.0, 0.0]), slow), [0.3, 0.0, 0.0], atol=1e-12)


def test_velocity_mode_action_of_a_move_is_the_move_over_the_slot_in_speed_units_clipped():
    """move_actions in the velocity mode: ((new - old) / T) / (V_max, V_max, V_z) clipped to [-1, 1], weight 2 I - 1.
    T = 2 s, V_max = 10 m/s, V_z = 2 m/s: a (10, -50, 2) m move is (0.5, -2.5 -> -1, 0.5); (-3, 60, -10) m is
    (-0.15, 3 -> 1, -2.5 -> -1)."""
    cfg = SwarmConfig(num_uavs=2, slot_duration=2.0, max_speed_horizontal=10.0, max_speed_vertical=2.0)
    old = np.array([[0.0, 0.0, 100.0], [5.0, 5.0, 100.0]])
    new = old + np.array([[10.0, -50.0, 2.0], [-3.0, 60.0, -10.0]])
    got = move_actions(old, new, np.array([0.25, 1.0]), np.zeros(3), cfg)
    np.testing.assert_allclose(got, [[0.5, -1.0, 0.5, -0.5], [-0.15, 1.0, -1.0, 1.0]], atol=1e-12)


def test_factories_pass_the_config_the_schedule_and_the_default_seed_through():
    """make_gdmtd3 keeps the given config and eq. (32)'s schedule with b_min = 0.1, b_max = 10 by default; a factory's
    default seed is 0 (the same networks as seed=0)."""
    cfg = TD3Config(gamma=0.5, tau=0.01)
    agent = make_gdmtd3(5, 3, cfg)
    assert agent.cfg.gamma == 0.5 and agent.cfg.tau == 0.01
    vp = [1 - math.exp(-0.1 / 4 - (2 * t - 1) / (2 * 4**2) * 9.9) for t in range(1, 5)]
    np.testing.assert_allclose(agent.actor.betas.numpy(), vp, rtol=1e-6)
    for factory in (make_td3, make_gdmtd3, make_ddpg):
        default, zero = factory(5, 3), factory(5, 3, seed=0)
        for p, q in zip(default.actor.parameters(), zero.actor.parameters()):
            assert torch.equal(p, q)
    assert agent.actor.eps_net.state_mlp[0].out_features == 256  # Fig. 3's width by default
    narrow = make_gdmtd3(5, 3, beta_max=5.0, diffusion_hidden=24)
    vp5 = [1 - math.exp(-0.1 / 4 - (2 * t - 1) / (2 * 4**2) * 4.9) for t in range(1, 5)]
    np.testing.assert_allclose(narrow.actor.betas.numpy(), vp5, rtol=1e-6)
    assert narrow.actor.eps_net.state_mlp[0].out_features == 24
    mlp = make_td3(5, 3, TD3Config(actor_hidden=(12,)))
    assert [m.out_features for m in mlp.actor.modules() if isinstance(m, nn.Linear)] == [12, 3]


def _pre_update(agent):
    """The actor as it is before an update (its step comes after the critic's, on the stepped critic)."""
    import copy

    return copy.deepcopy(agent.actor)


def test_td3_update_is_eqs_24_27_30_and_td3_bc_worked_by_hand():
    """critic loss = sum_i mean (Q_i(s, a) - y)^2 with y = r + gamma (1 - d) min_i Q'_i(s', clip(pi'(s') + clip(sigma
    eps, -c, c) scale, -1, 1)) (eqs. (24), (25), (27)); actor loss -mean Q1(s, pi(s)) (eq. (30)), with demonstrations
    -mean Q1 / mean |Q1| + w(t) mean(((pi(s_d) - a_d) / reach)^2), w(t) = bc_weight (1 - t / bc_decay_updates), and
    within critic_warmup updates the cloning term alone."""
    cfg = TD3Config(
        policy_delay=1,
        policy_noise=0.4,
        noise_clip=0.5,
        noise_scale=(0.5, 2.0),
        gamma=0.9,
        critic_hidden=(8,),
        actor_hidden=(8,),
        bc_weight=0.5,
        bc_decay_updates=10,
        critic_warmup=2,
        bc_in_reach=True,
        residual_scale=(0.5, 0.25),
    )
    agent = make_td3(5, 2, cfg, seed=0)
    rng = np.random.default_rng(11)
    f = lambda x: torch.as_tensor(np.asarray(x, dtype=np.float32))  # noqa: E731
    batch = {
        "obs": f(rng.normal(size=(6, 5))),
        "action": f(rng.uniform(-1, 1, (6, 2))),
        "reward": f(rng.normal(size=6)),
        "next_obs": f(rng.normal(size=(6, 5))),
        "done": f([0, 1, 0, 0, 1, 0]),
    }
    demo = {"obs": f(rng.normal(size=(6, 5))), "action": f(rng.uniform(-1, 1, (6, 2)))}
    reach = torch.tensor([0.5, 0.25])
    for t, with_demo in ((1, True), (2, True), (3, True), (4, False)):
        g = torch.Generator()
        g.set_state(agent.generator.get_state())
        with torch.no_grad():
            nxt = agent.actor_target(batch["next_obs"])
            nxt = (nxt + (torch.randn(nxt.shape, generator=g) * 0.4).clamp(-0.5, 0.5) * torch.tensor([0.5, 2.0])).clamp(
                -1, 1
            )
            y = batch["reward"] + 0.9 * (1 - batch["done"]) * torch.minimum(
                *agent.critic_target(batch["next_obs"], nxt)
            )
            q1, q2 = agent.critic(batch["obs"], batch["action"])
            critic_loss = ((q1 - y) ** 2).mean() + ((q2 - y) ** 2).mean()
        actor = _pre_update(agent)
        info = agent.update(batch, demo if with_demo else None)
        assert agent.num_updates == t and info["critic_loss"] == pytest.approx(critic_loss.item(), rel=1e-5)
        with torch.no_grad():
            q = agent.critic.q1(batch["obs"], actor(batch["obs"]))
            bc = (((actor(demo["obs"]) - demo["action"]) / reach) ** 2).mean().item()
        w = 0.5 * (1 - t / 10)
        want = {1: w * bc, 2: w * bc, 3: (-q.mean() / q.abs().mean()).item() + w * bc, 4: -q.mean().item()}[t]
        assert info["actor_loss"] == pytest.approx(want, rel=1e-5), t
        assert ("bc_loss" in info) == with_demo


def test_td3_exploring_draws_the_chain_and_its_noise_from_the_training_stream_only():
    """A diffusion actor's chain when exploring comes from the training generator (the evaluation stream is left
    alone); with no exploration noise nothing more is drawn than the chain."""
    agent = make_gdmtd3(5, 2, TD3Config(exploration_noise=0.0, learning_starts=0), diffusion_hidden=8)
    obs = np.random.default_rng(12).normal(size=(3, 5))
    train, evaluation = agent.generator.get_state().clone(), agent.eval_generator.get_state().clone()
    agent.act(obs, explore=True)
    assert not torch.equal(agent.generator.get_state(), train)
    assert torch.equal(agent.eval_generator.get_state(), evaluation)
    mlp = make_td3(5, 2, TD3Config(exploration_noise=0.0))
    before = mlp.generator.get_state().clone()
    np.testing.assert_array_equal(mlp.act(obs, explore=True), mlp.act(obs, explore=False))
    assert torch.equal(mlp.generator.get_state(), before)


def test_td3_residual_ramps_in_over_its_updates_and_resumes_at_its_share():
    from agents.residual import ResidualActor

    base = nn.Linear(5, 2)
    cfg = TD3Config(residual_scale=(0.1,), residual_ramp_updates=10, policy_delay=1, batch_size=4)
    agent = make_td3(5, 2, cfg, seed=0, base=base)
    assert isinstance(agent.actor, ResidualActor) and agent.actor.ramp.item() == 0.0
    rng = np.random.default_rng(13)
    f = lambda x: torch.as_tensor(np.asarray(x, dtype=np.float32))  # noqa: E731
    batch = {
        "obs": f(rng.normal(size=(4, 5))),
        "action": f(rng.uniform(-1, 1, (4, 2))),
        "reward": f(np.ones(4)),
        "next_obs": f(rng.normal(size=(4, 5))),
        "done": f(np.zeros(4)),
    }
    for _ in range(3):
        agent.update(batch)
    assert agent.actor.ramp.item() == pytest.approx(0.3) and agent.actor_target.ramp.item() == pytest.approx(0.3)
    resumed = make_td3(5, 2, cfg, seed=1, base=base)
    resumed.load_state_dict(agent.state_dict())
    assert resumed.actor.ramp.item() == pytest.approx(0.3) and resumed.actor_target.ramp.item() == pytest.approx(0.3)


def test_a_pair_exactly_at_the_minimum_separation_is_no_collision():
    """Constraint (18g) allows d = D_min: two UAVs 0.5 m apart do not collide, 0.45 m apart they do (one each)."""
    cfg = SwarmConfig(num_uavs=2)
    hover = np.array([[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0]])
    for gap, want in ((0.5, [0.0, 0.0]), (0.45, [1.0, 1.0])):
        pos = np.array([[20.0, 20.0, 110.0], [20.0 + gap, 20.0, 110.0]])
        _, _, out = slot_outcome(pos, hover, np.array([-150.0, 100.0, 0.0]), cfg)
        np.testing.assert_array_equal(out.collisions, want)
