"""Physics against independent truths: closed forms, paper equations, quadrature."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from truths import P_0, P_I, level_power_by_hand

from swarm_env import SwarmConfig
from swarm_env import physics as P

CFG = SwarmConfig()


def random_directions(rng, n):
    return P.unit_vector(rng.normal(size=(n, 3)))


@pytest.mark.parametrize("span", [2.0, 5.0])
def test_closed_form_integral_matches_quadrature(span):
    rng = np.random.default_rng(7)
    pos = rng.uniform(0.0, span, (6, 8, 3))
    w = rng.uniform(0.0, 1.0, (6, 8))
    steer = random_directions(rng, 6)
    closed = P.radiation_integral(pos, w, steer, CFG)
    grid = P.radiation_integral_quadrature(pos, w, steer, CFG, n_theta=180, n_phi=360)
    assert np.max(np.abs(grid / closed - 1.0)) <= 1e-4


def test_quadrature_is_not_trivially_equal_on_a_coarse_grid():
    # The reference must be a real quadrature: too coarse a grid misses a 5 m swarm.
    rng = np.random.default_rng(0)
    pos = rng.uniform(0.0, 5.0, (4, 6, 3))
    w = rng.uniform(0.2, 1.0, (4, 6))
    steer = random_directions(rng, 4)
    closed = P.radiation_integral(pos, w, steer, CFG)
    coarse = P.radiation_integral_quadrature(pos, w, steer, CFG, n_theta=20, n_phi=40)
    assert np.max(np.abs(coarse / closed - 1.0)) > 1e-3


def test_single_element_is_isotropic():
    rng = np.random.default_rng(1)
    pos = rng.uniform(0, 40, (1, 3))
    for d in random_directions(rng, 10):
        g = P.antenna_gain(pos, [0.7], random_directions(rng, 1)[0], d, CFG)
        assert g == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("k", [2, 3, 5, 8])
def test_half_wavelength_ula_has_gain_k_in_every_steering_direction(k):
    lam = CFG.wavelength
    pos = np.zeros((k, 3))
    pos[:, 0] = np.arange(k) * lam / 2.0
    pos += [12.0, 7.0, 110.0]
    rng = np.random.default_rng(k)
    for steer in random_directions(rng, 12):
        g = P.antenna_gain(pos, np.ones(k), steer, steer, CFG)
        assert g == pytest.approx(float(k), rel=1e-9)


def test_gain_towards_bs_bounded_by_k_for_widely_spaced_elements():
    # Spacing >= 10 m (80 wavelengths): off-diagonal sinc terms are <= 1/(c_p d) ~ 0.002,
    # so G <= (sum I)^2 / sum I^2 / (1 - eps) <= K / (1 - eps) (Cauchy-Schwarz).
    rng = np.random.default_rng(3)
    k = 4
    base = np.array([[0, 0, 0], [10, 0, 0], [0, 10, 0], [10, 10, 10.0]])
    eps = (k - 1) / (CFG.phase_constant * 10.0)
    for _ in range(50):
        pos = base + rng.uniform(0, 0.5, base.shape) + [0, 0, 100]
        w = rng.uniform(0.05, 1.0, k)
        steer = random_directions(rng, 1)[0]
        g = P.antenna_gain(pos, w, steer, steer, CFG)
        assert g <= (w.sum() ** 2 / (w**2).sum()) / (1 - eps) + 1e-12
        assert g <= k / (1 - eps)
        assert g >= (w.sum() ** 2 / (w**2).sum()) / (1 + eps) - 1e-12


def test_coincident_uavs_act_as_one_element():
    pos = np.tile([[20.0, 20.0, 110.0]], (5, 1))
    m = P.secrecy_metrics(pos, np.full(5, 0.8), [0.0, 0.0, 0.0], CFG)
    assert m.gain_bs == pytest.approx(1.0) and m.gain_eve == pytest.approx(1.0)


def test_all_zero_weights_radiate_nothing():
    rng = np.random.default_rng(4)
    pos = rng.uniform(0, 40, (8, 3)) + [0, 0, 100]
    m = P.secrecy_metrics(pos, np.zeros(8), [10.0, -50.0, 0.0], CFG)
    for name in ("gain_bs", "gain_eve", "rate_bs", "rate_eve", "secrecy_rate", "transmit_power"):
        assert getattr(m, name) == 0.0, name


def test_eve_exactly_below_the_array_centre_is_finite():
    pos = np.array([[19.0, 20.0, 110.0], [21.0, 20.0, 110.0], [20.0, 21.0, 112.0]])
    eve = np.append(P.array_centre(pos)[:2], 0.0)
    m = P.secrecy_metrics(pos, np.ones(3), eve, CFG)
    for value in vars(m).values():
        assert np.all(np.isfinite(value))


def test_single_uav_rates_follow_eq_7_and_13():
    pos = np.array([[20.0, 20.0, 110.0]])
    eve = np.array([100.0, -30.0, 0.0])
    m = P.secrecy_metrics(pos, [0.5], eve, CFG)

    # Independent evaluation of eqs. (3)-(7) for one isotropic element.
    def gain(tx, rx):
        d = math.dist(tx, rx)
        xi = math.degrees(math.asin((tx[2] - rx[2]) / d))
        p = 1 / (1 + 9.61 * math.exp(-0.16 * (xi - 9.61)))
        mu = p * 10**0.1 + (1 - p) * 10**2.0
        return 1 / (mu * (4 * math.pi * 2.4e9 / 299_792_458.0 * d) ** 2)

    noise = 10 ** (-9.7) * 1e-3
    r_bs = math.log2(1 + 0.05 * gain(pos[0], CFG.bs_position) / noise)
    r_e = math.log2(1 + 0.05 * gain(pos[0], eve) / noise)
    assert m.rate_bs == pytest.approx(r_bs, rel=1e-10)
    assert m.rate_eve == pytest.approx(r_e, rel=1e-10)
    assert m.secrecy_rate == pytest.approx(max(r_bs - r_e, 0.0), abs=1e-10)


def test_rates_monotone_in_noise():
    rng = np.random.default_rng(5)
    pos = rng.uniform(0, 40, (8, 3)) + [0, 0, 100]
    w = rng.uniform(0, 1, 8)
    eve = [-100.0, 30.0, 0.0]
    rates = [P.secrecy_metrics(pos, w, eve, CFG.replace(noise_power_dbm=n)) for n in (-110, -100, -97, -90, -80)]
    bs = [float(r.rate_bs) for r in rates]
    ev = [float(r.rate_eve) for r in rates]
    assert all(a > b for a, b in zip(bs, bs[1:])) and all(a > b for a, b in zip(ev, ev[1:]))


def test_batched_equals_one_by_one():
    rng = np.random.default_rng(6)
    pos = rng.uniform(0, 40, (5, 3, 8, 3)) + [0, 0, 100]
    w = rng.uniform(0, 1, (5, 3, 8))
    eve = np.concatenate([rng.uniform(-200, 240, (5, 3, 2)), np.zeros((5, 3, 1))], -1)
    batch = P.secrecy_metrics(pos, w, eve, CFG)
    assert batch.secrecy_rate.shape == (5, 3)
    for i in range(5):
        for j in range(3):
            one = P.secrecy_metrics(pos[i, j], w[i, j], eve[i, j], CFG)
            assert one.secrecy_rate == pytest.approx(batch.secrecy_rate[i, j], rel=1e-12, abs=1e-12)
            assert one.gain_eve == pytest.approx(batch.gain_eve[i, j], rel=1e-12)


def test_one_swarm_many_eavesdroppers_broadcasts():
    rng = np.random.default_rng(2)
    pos = rng.uniform(0, 40, (8, 3)) + [0, 0, 100]
    eve = np.concatenate([rng.uniform(-200, 240, (7, 2)), np.zeros((7, 1))], -1)
    m = P.secrecy_metrics(pos, np.ones(8), eve, CFG)
    assert m.rate_bs.shape == (7,) and np.allclose(m.rate_bs, m.rate_bs[0])


def test_hover_power_and_level_flight_minimum():
    assert CFG.induced_power == pytest.approx(85.98, abs=0.01)
    assert CFG.profile_power == pytest.approx(79.86, abs=0.01)
    hover = P.flight_power(np.zeros((1, 3)), CFG)
    assert hover[0] == pytest.approx(165.84, abs=0.01)
    v = np.linspace(0.0, 30.0, 3001)
    vel = np.stack([v / math.sqrt(2), v / math.sqrt(2), 0 * v], -1)[:, None, :]
    power = P.flight_power(vel, CFG)[:, 0]
    assert 9.0 <= v[np.argmin(power)] <= 11.0
    assert power.min() == pytest.approx(125.0, abs=1.0)


def test_vertical_power_eq_16_and_energy_eq_17():
    cfg = CFG.replace(slot_duration=2.0)
    up = P.flight_power(np.array([[0.0, 0.0, 3.0]]), cfg)[0]
    down = P.flight_power(np.array([[0.0, 0.0, -3.0]]), cfg)[0]
    assert up - down == pytest.approx(19.6 * 3.0)
    assert down == pytest.approx(P_I + P_0)
    vel = np.array([[[1.0, 2.0, 0.5], [0.0, -4.0, -1.0]]])
    # eq. (17) with eq. (14) worked by hand (tests/truths.py), not with flight_power itself
    by_hand = level_power_by_hand(math.sqrt(5.0)) + 19.6 * 0.5 + level_power_by_hand(4.0)
    assert P.flight_energy(vel, cfg)[0] == pytest.approx(2.0 * by_hand, rel=1e-10)


def test_upper_bound_is_the_closed_form():
    pos = np.array([[20.0, 20.0, 110.0], [20.5, 20.0, 110.0]])
    bound = P.secrecy_rate_upper_bound(pos, [1.0, 1.0], CFG)
    g = P.channel_gain(P.array_centre(pos), np.array(CFG.bs_position), CFG)
    assert bound == pytest.approx(math.log2(1 + 0.2 * g * 2 / CFG.noise_power))


@pytest.mark.parametrize(
    "positions, weights, eve, match",
    [
        (np.zeros((3, 2)), np.ones(3), np.zeros(3), "positions"),
        (np.zeros((3, 3)), np.ones(2), np.zeros(3), "weights"),
        (np.zeros((3, 3)), [0.5, 1.2, 0.0], np.zeros(3), r"\[0, 1\]"),
        (np.zeros((3, 3)), [0.5, np.nan, 0.0], np.zeros(3), "NaN"),
        (np.full((3, 3), np.inf), np.ones(3), np.zeros(3), "positions"),
        (np.zeros((3, 3)), np.ones(3), [0.0, 1.0], "eve_position"),
    ],
)
def test_bad_inputs_raise_clear_errors(positions, weights, eve, match):
    with pytest.raises(ValueError, match=match):
        P.secrecy_metrics(positions, weights, eve, CFG)


coords = st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False)


@settings(max_examples=150, deadline=None)
@given(
    pos=arrays(np.float64, st.tuples(st.integers(1, 6), st.just(3)), elements=coords),
    data=st.data(),
)
def test_secrecy_metrics_never_nan(pos, data):
    k = pos.shape[0]
    w = data.draw(arrays(np.float64, (k,), elements=st.floats(0.0, 1.0)))
    eve = data.draw(arrays(np.float64, (3,), elements=coords))
    m = P.secrecy_metrics(pos, w, eve, CFG)
    for name, value in vars(m).items():
        assert np.all(np.isfinite(value)), name
        assert np.all(value >= 0.0), name
    assert m.secrecy_rate <= m.rate_bs + 1e-12


@settings(max_examples=100, deadline=None)
@given(vel=arrays(np.float64, (4, 3), elements=st.floats(-1e3, 1e3)))
def test_flight_power_finite_and_at_least_the_cruise_minimum(vel):
    p = P.flight_power(vel, CFG)
    assert np.all(np.isfinite(p)) and np.all(p > 120.0)
