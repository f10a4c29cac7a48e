"""Model parameters of the UAV-swarm collaborative-beamforming scenario.

Every default is either a value of the paper's Table II / Section VI-A or a
documented choice for what the paper leaves open (see the README's parameter
table).  ``SwarmConfig`` is the single source of truth: the envs, wrappers and
physics read it, the CLI and TOML files only override it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields
from typing import Any, Mapping

Bounds = tuple[float, float]

ACTION_MODES = ("velocity", "position", "formation")
FORMATION_PHASES = ("first", "every", "factored")
FORMATION_OFFSETS = ("absolute", "relative")
OUT_OF_AREA_SHAPES = ("count", "excursion")
OBSERVATIONS = ("paper", "phase")
PROPAGATIONS = ("far_field", "spherical")
PAIR_KERNELS = ("numpy", "numba")
EAVESDROPPER_COMBININGS = ("strongest", "colluding")


@dataclass(frozen=True)
class SwarmConfig:
    """Frozen, validated parameters of the system model (Section III) and MDP (V-A).

    Units: metres, seconds, watts, hertz, newtons unless a name says otherwise.
    """

    # --- swarm and geometry -------------------------------------------------
    num_uavs: int = 8
    """K, number of UAVs forming the virtual antenna array (paper: 8)."""
    area_x: Bounds = (0.0, 40.0)
    """[X_min, X_max] m, UAV flight area along x (paper VI-A: 40 m x 40 m)."""
    area_y: Bounds = (0.0, 40.0)
    """[Y_min, Y_max] m, UAV flight area along y."""
    altitude: Bounds = (100.0, 120.0)
    """[Z_min, Z_max] m, UAV altitude bounds."""
    start_altitude_band: float = 0.0
    """m, where an episode's UAVs start in height: 0 (the paper, default) draws each one's altitude uniformly over
    ``altitude``; > 0 draws one floor per episode uniformly in ``[Z_min, Z_max - band]`` and each UAV's altitude
    uniformly within ``band`` above it.  A training start distribution: a swarm that holds its lowest UAV's height
    (the end-fire demonstrator does, since climbing costs ``W v_z``) starts, and so stays, within a few metres of
    ``Z_min`` under the paper's draw; evaluations fly the paper's (:meth:`train.config.TrainConfig.evaluation_swarm_config`)."""
    min_separation: float = 0.5
    """D_min^U m, minimum distance between two UAVs (constraint 18g)."""
    slot_duration: float = 1.0
    """delta_t s, duration of one time slot."""
    max_speed_horizontal: float = 20.0
    """V_max m/s for the horizontal speed ||(v_x, v_y)||."""
    max_speed_vertical: float = 10.0
    """m/s bound on ``|v_z|``."""
    episode_length: int = 100
    """N, number of time slots per episode (our choice)."""
    action_mode: str = "velocity"
    """'velocity' (actions are velocities, default), 'position' (the paper's
    literal action: target positions, speed limit enforced by the penalty r_P) or 'formation' (8 channels
    per UAV: a vote for the rigid swarm translation, its offset in the formation, its phase at the
    eavesdropper and its weight, an action a network can place to a millimetre:
    :func:`swarm_env.slot.formation_targets`)."""
    observation: str = "paper"
    """'paper' (the paper's state s = (q, q_E^xy), default) or 'phase': the same plus what makes the
    array's phase structure visible (per UAV the cos and sin of its phase at the eavesdropper relative to
    the BS-steered beam, the normalised array factor there, the eavesdropper's last displacement); see
    :meth:`swarm_env.simulator.SwarmSimulator.states`."""

    # --- radio and channel ------------------------------------------------------
    carrier_frequency: float = 2.4e9
    """f_c Hz (Table II)."""
    speed_of_light: float = 299_792_458.0
    """c m/s."""
    los_c0: float = 9.61
    """c_0 of the Al-Hourani LoS probability (Table II)."""
    los_c1: float = 0.16
    """c_1 of the Al-Hourani LoS probability (Table II)."""
    excess_loss_los_db: float = 1.0
    """mu_1 dB, excessive path loss of LoS links (Table II)."""
    excess_loss_nlos_db: float = 20.0
    """mu_2 dB, excessive path loss of NLoS links (Table II)."""
    path_loss_exponent: float = 2.0
    """alpha, path-loss exponent."""
    noise_power_dbm: float = -97.0
    """sigma^2 dBm (-157 dBm/Hz over 1 MHz)."""
    max_transmit_power: float = 0.1
    """P_max W per UAV; the array transmits P_U = P_max * sum_k I_k."""
    bs_position: tuple[float, float, float] = (250.0, 250.0, 10.0)
    """w_B = (x_S, y_S, H_S) m, remote base station."""
    propagation: str = "far_field"
    """'far_field' (the paper's array factor, eq. (1), default) or 'spherical': every UAV's open-loop sync
    compensates its own exact path length to the BS and each receiver sums every UAV's contribution with
    its exact distance, phase and amplitude (:mod:`swarm_env.propagation`)."""
    position_error_std_m: float = 0.0
    """m, std of a per-slot, per-axis Gaussian error between where a UAV believes it is (observations,
    energy, penalties, its sync phase) and where it radiates from (GPS/RTK and hover jitter). 0: exact."""
    phase_error_std_rad: float = 0.0
    """rad, std of a per-slot, per-UAV Gaussian error on the synchronisation phase. 0: perfect sync."""
    pair_kernel: str = "numpy"
    """How the slot's arithmetic runs: 'numpy' (the reference, default) or 'numba' (compiled loops; needs ``pip
    install 'swarmcb[fast]'``): the O(K^2) pair terms (:mod:`swarm_env.pair_kernels`: the radiation integral's
    double sum, the collision distances), the velocity and formation moves (:mod:`swarm_env.move_kernels`) and, in
    the paper's world, the rest of the slot and the 'paper' observations (:mod:`swarm_env.fused_slot`).  The same
    figures to 1e-12 relative; faster at large K, and at K = 8 and one env by its dispatch saved."""

    # --- eavesdropper (Gauss-Markov mobility, VI-A) -------------------------------
    eve_area_x: Bounds = (-200.0, 240.0)
    """m, region of the ground eavesdropper along x (start uniform, reflected)."""
    eve_area_y: Bounds = (-200.0, 240.0)
    """m, region of the ground eavesdropper along y."""
    eve_mean_speed: float = 5.0
    """m/s, asymptotic mean speed of the Gauss-Markov model."""
    eve_memory: float = 0.1
    """Gauss-Markov memory (correlation) parameter in [0, 1]."""
    eve_speed_std: float = 1.0
    """m/s, std of the speed's random component (variance 1.0)."""
    eve_heading_std: float = 1.0
    """rad, std of the heading's random component (variance 1.0)."""
    num_eavesdroppers: int = 1
    """E, ground eavesdroppers, each on its own Gauss-Markov path (the paper: 1)."""
    eavesdropper_counts: tuple[int, ...] = ()
    """How many of the E eavesdropper slots are present, drawn per episode from these counts (each in 1..E);
    empty: all E, always (default).  An episode with E' present is the E'-eavesdropper world's episode draw for
    draw (the same start and walks); each absent slot e is a copy of present eavesdropper ``e mod E'`` (where she
    is, as she moves), so the swarm's secrecy is unchanged by it, and the observation and state end with a mask
    of the present slots (1) and the copies (0).  One policy can then train on a mix of E and fly at each
    (the 'strongest' combining only: a copy would count twice in a colluding sum)."""
    eavesdropper_combining: str = "strongest"
    """How E > 1 eavesdroppers leak: 'strongest' (each decodes alone, R_eve = max_e R_e, default) or
    'colluding' (they combine their signals, maximal-ratio: R_eve = log2(1 + sum_e SNR_e))."""
    formation_phases: str = "first"
    """The formation mode's phase channels with E > 1 eavesdroppers: 'first' (one, each UAV's phase at the first
    eavesdropper, default) or 'every' (E of them, its phase at each: the env moves each UAV by the least
    distance that gives it all E, so a policy's zeros on every eavesdropper are set to a fraction of a
    millimetre; :func:`swarm_env.slot.formation_targets`) or 'factored' (E of them, as 'every', with K a power
    of 2 and far-field waves: the offsets are made the nearest product array, and each of its log2 K factors
    whose phase step between the UAVs that differ in its bit is nearer pi than 0 at an eavesdropper moves the
    least distance that zeros her, so every zero is the product's own, :func:`swarm_env.phase_snap.factored_offsets`)."""
    formation_offsets: str = "absolute"
    """The formation mode's offset channels: 'absolute' (``a[3:6]``, the UAV's offset from the centre times the
    area's span, snapping to the current one within 0.5 m, default) or 'relative' (``a[3:6]``, the offset's
    change this slot times :attr:`formation_offset_step`, plus the fine change ``a[6:9]``: the zero action holds
    the formation, so a policy that starts near zero starts by holding the one it finds)."""
    formation_offset_step: float = 2.0
    """m per axis per slot: the reach of the relative offset channel (``formation_offsets='relative'``)."""

    # --- rotary-wing energy model (eqs. 14-17, Table II) -------------------------
    uav_weight: float = 19.6
    """W N, aircraft weight m*g."""
    rotor_induced_velocity: float = 4.03
    """v_0 m/s, mean rotor induced velocity in hover."""
    tip_speed: float = 120.0
    """U_tip m/s, rotor blade tip speed."""
    fuselage_drag_ratio: float = 0.6
    """d_0, fuselage drag ratio."""
    air_density: float = 1.225
    """rho kg/m^3."""
    rotor_solidity: float = 0.05
    """s, rotor solidity."""
    rotor_disc_area: float = 0.503
    """A m^2, rotor disc area."""
    induced_power_correction: float = 0.1
    """M, incremental correction factor to induced power."""
    profile_drag_coefficient: float = 0.012
    """kappa, profile drag coefficient."""
    blade_angular_velocity: float = 300.0
    """Omega rad/s."""
    rotor_radius: float = 0.4
    """Lambda m."""

    # --- reward (eq. 20) ------------------------------------------------------------
    secrecy_weight: float = 1.0
    """omega_1, per bps/Hz of secrecy rate."""
    energy_weight: float = 1.0
    """omega_2, per unit of normalised energy E / (K * hover power * delta_t):
    1.0 means 'the whole swarm hovered for one slot'."""
    collision_penalty: float = 1.0
    """r_P per UAV per neighbour closer than D_min."""
    out_of_area_penalty: float = 1.0
    """r_P per UAV whose move was clipped at the area boundary."""
    out_of_area_shape: str = "count"
    """How that penalty grows: 'count' (the paper: ``out_of_area_penalty`` per UAV whose commanded position lay
    outside the area, default) or 'excursion' (the count plus ``out_of_area_penalty`` times the distance it lay
    outside, m summed over the axes, over one slot's horizontal reach ``V_max delta_t``: the paper's penalty with a
    slope that says how far out, a shaped reward for training; ``info['out_of_area']`` still counts the UAVs)."""
    speed_penalty: float = 1.0
    """r_P per UAV per unit of relative speed excess (position mode)."""

    # -------------------------------------------------------------------------------
    def __post_init__(self) -> None:
        _validate(self)

    # Derived quantities (not fields, so they can never disagree with the fields).
    @property
    def wavelength(self) -> float:
        """lambda = c / f_c, m."""
        return self.speed_of_light / self.carrier_frequency

    @property
    def phase_constant(self) -> float:
        """c_p = 2 pi / lambda, rad/m."""
        return 2.0 * math.pi / self.wavelength

    @property
    def free_space_factor(self) -> float:
        """K_o = 4 pi f_c / c, 1/m."""
        return 4.0 * math.pi * self.carrier_frequency / self.speed_of_light

    @property
    def noise_power(self) -> float:
        """sigma^2 W."""
        return 10.0 ** ((self.noise_power_dbm - 30.0) / 10.0)

    @property
    def excess_loss_los(self) -> float:
        """mu_1, linear."""
        return 10.0 ** (self.excess_loss_los_db / 10.0)

    @property
    def excess_loss_nlos(self) -> float:
        """mu_2, linear."""
        return 10.0 ** (self.excess_loss_nlos_db / 10.0)

    @property
    def induced_power(self) -> float:
        """P_i W, eq. (15): induced power in hover."""
        return (
            (1.0 + self.induced_power_correction)
            * self.uav_weight**1.5
            / math.sqrt(2.0 * self.air_density * self.rotor_disc_area)
        )

    @property
    def profile_power(self) -> float:
        """P_0 W, eq. (15): blade profile power in hover."""
        return (
            self.profile_drag_coefficient
            / 8.0
            * self.air_density
            * self.rotor_solidity
            * self.rotor_disc_area
            * (self.blade_angular_velocity * self.rotor_radius) ** 3
        )

    @property
    def hover_power(self) -> float:
        """P_i + P_0 W, power of one hovering UAV (165.84 W with Table II)."""
        return self.induced_power + self.profile_power

    @property
    def energy_scale(self) -> float:
        """J, the reward's energy unit: K UAVs hovering for one slot."""
        return self.num_uavs * self.hover_power * self.slot_duration

    @property
    def uav_bounds(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """((x_min, y_min, z_min), (x_max, y_max, z_max)) m."""
        return (
            (self.area_x[0], self.area_y[0], self.altitude[0]),
            (self.area_x[1], self.area_y[1], self.altitude[1]),
        )

    def replace(self, **changes: Any) -> "SwarmConfig":
        """A copy with ``changes`` applied (validated again)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> "SwarmConfig":
        """Build from a mapping (e.g. a TOML table); unknown keys raise ``ValueError``."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"SwarmConfig: unknown field(s) {unknown}; known fields: {sorted(known)}")
        converted = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
        return cls(**converted)

    def to_dict(self) -> dict[str, Any]:
        """Plain-python mapping of every field."""
        return dataclasses.asdict(self)

    def with_overrides(self, overrides: Mapping[str, Any], owner: str) -> "SwarmConfig":
        """A copy with the keyword arguments ``overrides`` of ``owner`` (e.g. ``"FlatSwarmEnv.__init__"``)
        applied: an unknown name raises ``TypeError`` in Python's own wording (what callers such as
        TorchRL's ``GymEnv`` expect of a constructor), a bad value ``ValueError``."""
        known = {f.name for f in fields(self)}
        for name in overrides:
            if name not in known:
                raise TypeError(f"{owner}() got an unexpected keyword argument {name!r}")
        return self.from_dict({**self.to_dict(), **overrides}) if overrides else self


_POSITIVE = (
    "slot_duration",
    "formation_offset_step",
    "max_speed_horizontal",
    "max_speed_vertical",
    "carrier_frequency",
    "speed_of_light",
    "max_transmit_power",
    "eve_mean_speed",
    "uav_weight",
    "rotor_induced_velocity",
    "tip_speed",
    "air_density",
    "rotor_solidity",
    "rotor_disc_area",
    "blade_angular_velocity",
    "rotor_radius",
    "path_loss_exponent",
    "los_c0",
    "los_c1",
)
_NON_NEGATIVE = (
    "min_separation",
    "eve_speed_std",
    "eve_heading_std",
    "fuselage_drag_ratio",
    "induced_power_correction",
    "profile_drag_coefficient",
    "secrecy_weight",
    "position_error_std_m",
    "phase_error_std_rad",
    "energy_weight",
    "collision_penalty",
    "out_of_area_penalty",
    "speed_penalty",
)
_BOUNDS = ("area_x", "area_y", "altitude", "eve_area_x", "eve_area_y")


def _finite_number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"SwarmConfig.{name} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"SwarmConfig.{name} must be finite, got {value!r}")
    return float(value)


def _validate(cfg: SwarmConfig) -> None:
    if isinstance(cfg.num_uavs, bool) or not isinstance(cfg.num_uavs, int) or cfg.num_uavs < 1:
        raise ValueError(f"SwarmConfig.num_uavs must be an integer >= 1, got {cfg.num_uavs!r}")
    if isinstance(cfg.episode_length, bool) or not isinstance(cfg.episode_length, int) or cfg.episode_length < 1:
        raise ValueError(f"SwarmConfig.episode_length must be an integer >= 1, got {cfg.episode_length!r}")
    if cfg.action_mode not in ACTION_MODES:
        raise ValueError(f"SwarmConfig.action_mode must be one of {ACTION_MODES}, got {cfg.action_mode!r}")
    if cfg.propagation not in PROPAGATIONS:
        raise ValueError(f"SwarmConfig.propagation must be one of {PROPAGATIONS}, got {cfg.propagation!r}")
    if cfg.pair_kernel not in PAIR_KERNELS:
        raise ValueError(f"SwarmConfig.pair_kernel must be one of {PAIR_KERNELS}, got {cfg.pair_kernel!r}")
    if cfg.pair_kernel == "numba":
        from swarm_env import pair_kernels

        if not pair_kernels.available():
            raise ValueError("SwarmConfig.pair_kernel='numba' needs numba: pip install 'swarmcb[fast]' (numba==0.68.1)")
    if cfg.formation_phases not in FORMATION_PHASES:
        raise ValueError(
            f"SwarmConfig.formation_phases must be one of {FORMATION_PHASES}, got {cfg.formation_phases!r}"
        )
    if cfg.formation_phases == "factored":
        k = cfg.num_uavs
        if k < 2 or k & (k - 1):
            raise ValueError(f"SwarmConfig.formation_phases='factored' needs num_uavs a power of 2, got {k}")
        if cfg.propagation != "far_field":
            raise ValueError(
                "SwarmConfig.formation_phases='factored' plans its factors' phases in the far field, got "
                f"propagation={cfg.propagation!r}"
            )
    if cfg.formation_offsets not in FORMATION_OFFSETS:
        raise ValueError(
            f"SwarmConfig.formation_offsets must be one of {FORMATION_OFFSETS}, got {cfg.formation_offsets!r}"
        )
    band = _finite_number("start_altitude_band", cfg.start_altitude_band)
    if not 0.0 <= band < cfg.altitude[1] - cfg.altitude[0]:
        raise ValueError(
            f"SwarmConfig.start_altitude_band must be in [0, {cfg.altitude[1] - cfg.altitude[0]:g}) m (the altitude "
            f"span), got {cfg.start_altitude_band!r}"
        )
    if cfg.out_of_area_shape not in OUT_OF_AREA_SHAPES:
        raise ValueError(
            f"SwarmConfig.out_of_area_shape must be one of {OUT_OF_AREA_SHAPES}, got {cfg.out_of_area_shape!r}"
        )
    if cfg.eavesdropper_combining not in EAVESDROPPER_COMBININGS:
        raise ValueError(
            f"SwarmConfig.eavesdropper_combining must be one of {EAVESDROPPER_COMBININGS}, "
            f"got {cfg.eavesdropper_combining!r}"
        )
    if (
        isinstance(cfg.num_eavesdroppers, bool)
        or not isinstance(cfg.num_eavesdroppers, int)
        or cfg.num_eavesdroppers < 1
    ):
        raise ValueError(f"SwarmConfig.num_eavesdroppers must be an integer >= 1, got {cfg.num_eavesdroppers!r}")
    counts = cfg.eavesdropper_counts
    if not isinstance(counts, tuple) or any(
        isinstance(c, bool) or not isinstance(c, int) or not 1 <= c <= cfg.num_eavesdroppers for c in counts
    ):
        raise ValueError(
            "SwarmConfig.eavesdropper_counts must be a tuple of integers in 1..num_eavesdroppers "
            f"({cfg.num_eavesdroppers}), got {counts!r}"
        )
    if counts and cfg.eavesdropper_combining != "strongest":
        raise ValueError(
            "SwarmConfig.eavesdropper_counts needs eavesdropper_combining='strongest' (a copy of an eavesdropper "
            f"would count twice in a colluding sum), got {cfg.eavesdropper_combining!r}"
        )
    if cfg.observation not in OBSERVATIONS:
        raise ValueError(f"SwarmConfig.observation must be one of {OBSERVATIONS}, got {cfg.observation!r}")
    for name in _POSITIVE:
        if _finite_number(name, getattr(cfg, name)) <= 0.0:
            raise ValueError(f"SwarmConfig.{name} must be > 0, got {getattr(cfg, name)!r}")
    for name in _NON_NEGATIVE:
        if _finite_number(name, getattr(cfg, name)) < 0.0:
            raise ValueError(f"SwarmConfig.{name} must be >= 0, got {getattr(cfg, name)!r}")
    for name in ("excess_loss_los_db", "excess_loss_nlos_db", "noise_power_dbm"):
        _finite_number(name, getattr(cfg, name))
    if not 0.0 <= _finite_number("eve_memory", cfg.eve_memory) <= 1.0:
        raise ValueError(f"SwarmConfig.eve_memory must be in [0, 1], got {cfg.eve_memory!r}")
    for name in _BOUNDS:
        bounds = getattr(cfg, name)
        if not isinstance(bounds, (tuple, list)) or len(bounds) != 2:
            raise ValueError(f"SwarmConfig.{name} must be a pair (min, max), got {bounds!r}")
        lo = _finite_number(f"{name}[0]", bounds[0])
        hi = _finite_number(f"{name}[1]", bounds[1])
        if not lo < hi:
            raise ValueError(f"SwarmConfig.{name} must have min < max (a non-empty range), got {bounds!r}")
    if not isinstance(cfg.bs_position, (tuple, list)) or len(cfg.bs_position) != 3:
        raise ValueError(f"SwarmConfig.bs_position must be (x, y, z), got {cfg.bs_position!r}")
    for i, v in enumerate(cfg.bs_position):
        _finite_number(f"bs_position[{i}]", v)
    # The area must hold K UAVs D_min apart (a cubic packing bound), else reset cannot place them.
    spans = [b[1] - b[0] for b in (cfg.area_x, cfg.area_y, cfg.altitude)]
    if cfg.min_separation > 0:
        capacity = math.prod(math.floor(s / cfg.min_separation) + 1 for s in spans)
        if capacity < cfg.num_uavs:
            raise ValueError(
                f"SwarmConfig.num_uavs={cfg.num_uavs} UAVs cannot be placed min_separation="
                f"{cfg.min_separation} m apart in the area {spans} m"
            )


def config_field_names() -> list[str]:
    """Names of every ``SwarmConfig`` field, in declaration order."""
    return [f.name for f in fields(SwarmConfig)]


__all__ = [
    "SwarmConfig",
    "ACTION_MODES",
    "EAVESDROPPER_COMBININGS",
    "FORMATION_OFFSETS",
    "FORMATION_PHASES",
    "OUT_OF_AREA_SHAPES",
    "OBSERVATIONS",
    "PAIR_KERNELS",
    "PROPAGATIONS",
    "config_field_names",
]
