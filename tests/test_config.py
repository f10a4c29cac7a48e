import math

import pytest

from swarm_env import SwarmConfig


def test_table_ii_defaults():
    c = SwarmConfig()
    assert c.carrier_frequency == 2.4e9 and c.los_c0 == 9.61 and c.los_c1 == 0.16
    assert c.excess_loss_los_db == 1.0 and c.excess_loss_nlos_db == 20.0
    assert c.uav_weight == 19.6 and c.rotor_induced_velocity == 4.03 and c.tip_speed == 120
    assert c.fuselage_drag_ratio == 0.6 and c.air_density == 1.225 and c.rotor_solidity == 0.05
    assert c.rotor_disc_area == 0.503 and c.induced_power_correction == 0.1
    assert c.profile_drag_coefficient == 0.012 and c.blade_angular_velocity == 300 and c.rotor_radius == 0.4
    assert c.num_uavs == 8 and c.max_transmit_power == 0.1
    assert c.eve_mean_speed == 5.0 and c.eve_memory == 0.1
    assert c.excess_loss_nlos == pytest.approx(100.0)
    assert c.noise_power == pytest.approx(10 ** (-9.7) / 1000)
    assert c.wavelength == pytest.approx(0.1249, abs=1e-4)
    assert c.free_space_factor == pytest.approx(4 * math.pi / c.wavelength)


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"max_transmit_power": -0.1}, "max_transmit_power"),
        ({"area_x": (10.0, 10.0)}, "area_x"),
        ({"altitude": (120.0, 100.0)}, "altitude"),
        ({"num_uavs": 0}, "num_uavs"),
        ({"num_uavs": 2.5}, "num_uavs"),
        ({"eve_memory": 1.5}, "eve_memory"),
        ({"carrier_frequency": float("nan")}, "carrier_frequency"),
        ({"action_mode": "teleport"}, "action_mode"),
        ({"episode_length": 0}, "episode_length"),
        ({"energy_weight": -1.0}, "energy_weight"),
        ({"num_uavs": 100, "area_x": (0, 1), "area_y": (0, 1), "altitude": (100, 101)}, "num_uavs"),
    ],
)
def test_bad_values_fail_at_construction_naming_the_field(changes, field):
    with pytest.raises(ValueError, match=field):
        SwarmConfig(**changes)


def test_from_dict_rejects_unknown_fields_and_round_trips():
    with pytest.raises(ValueError, match="num_uav"):
        SwarmConfig.from_dict({"num_uav": 3})
    c = SwarmConfig.from_dict({"num_uavs": 3, "area_x": [0, 10]})
    assert c.area_x == (0, 10)
    assert SwarmConfig.from_dict(c.to_dict()) == c
