"""Morphology -> talent model ``f_M`` and morphology constraints ``g`` (paper eq. 2 and 1).

The authors' analysis model of their H-frame / blended-wing-body (BWB) quadcopter is not public, so this
module is a first-principles multirotor sizing model, vectorized over a batch of designs. Every equation
below names its physical basis; every constant lives in :class:`UAVConstants`. ``docs/uav_model.md``
walks through the model and its calibration.

Design vector (one row per design, columns in :data:`MORPHOLOGY_COLUMNS`):

=====================  =====  ======================================================================
column                 unit   meaning
=====================  =====  ======================================================================
arm_length_m           m      length of each of the two side rails of the H-frame; the front and rear
                              motor of a rail are this far apart
arm_width_m            m      frame width = span of the BWB centre body = lateral motor spacing
motor_power_w          W      maximum electrical input power of one motor (4 motors)
battery_energy_wh      Wh     nominal battery energy
propeller_diameter_m   m      propeller diameter
packages               -      payload capacity, whole packages of ``package_mass_kg`` (0.4 kg)
=====================  =====  ======================================================================

Talents (columns in :data:`codesign_core.vocabulary.TALENT_COLUMNS`), all "greater is better" (paper principle 2):

* ``range_km``   -- guaranteed still-battery range flying into the design headwind at the nominal speed;
* ``speed_kmh``  -- nominal ground speed: the ground speed at the best-range airspeed into the design
                    headwind (the textbook "speed to fly" for range in a headwind);
* ``capacity``   -- packages carried per sortie.

Why a design headwind: a flood-response fleet has to keep its promises in the storm that caused the flood,
so mission planning uses a headwind margin on every leg. It is also what brings the nominal ground speeds
of this class of vehicle (still-air best-range airspeed ~40-55 km/h) into the band of the authors'
published front (20-42 km/h). Set ``design_headwind_ms=0`` for still air.

Constraints ``g(X) <= 0`` (paper eq. 1), one column each, see :data:`CONSTRAINT_NAMES`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import NamedTuple

import numpy as np

MORPHOLOGY_COLUMNS: tuple[str, ...] = (
    "arm_length_m",
    "arm_width_m",
    "motor_power_w",
    "battery_energy_wh",
    "propeller_diameter_m",
    "packages",
)
CONSTRAINT_NAMES: tuple[str, ...] = (
    "thrust_to_weight",
    "rail_clearance",
    "width_clearance",
    "cruise_throttle",
)
#: index of the integer design variable in the design vector
PACKAGES_INDEX = MORPHOLOGY_COLUMNS.index("packages")

GRAVITY_MS2 = 9.81
SECONDS_PER_HOUR = 3600.0


@dataclass(frozen=True)
class UAVConstants:
    """Every physical constant of the model, with its unit and where the value comes from.

    Component values are typical of 2020s commercial multirotor parts (order-of-magnitude survey values,
    not a specific catalogue); ``docs/uav_model.md`` discusses each choice and the calibration.
    """

    air_density_kgm3: float = 1.225  # ISA sea level
    package_mass_kg: float = 0.4  # paper section 4.A: 400 g of emergency supplies per package
    # --- mass build-up ---
    rail_linear_density_kgm: float = 0.12  # carbon rail incl. motor mounts and wiring, kg per metre
    body_areal_density_kgm2: float = 2.0  # BWB centre body shell (foam-core composite), kg per m^2 planform
    motor_specific_power_wkg: float = 5000.0  # outrunner brushless motor, W of max power per kg
    motor_fixed_mass_kg: float = 0.015  # mount, bearings, bell: mass of a motor at zero power
    esc_specific_power_wkg: float = 15000.0  # electronic speed controller, W per kg
    propeller_mass_per_d2_kgm2: float = 0.25  # carbon propeller, kg per m^2 of diameter squared
    battery_specific_energy_whkg: float = 220.0  # high-energy Li-ion pack level (cells ~260 Wh/kg)
    avionics_mass_kg: float = 0.2  # flight controller, GNSS, radio, harness
    package_slot_mass_kg: float = 0.02  # release mechanism per package slot
    # --- aerodynamics ---
    airframe_drag_area_m2: float = 0.06  # equivalent flat-plate area of arms, motors, gear, avionics
    body_drag_coefficient: float = 0.1  # per m^2 of BWB planform
    package_drag_area_m2: float = 0.005  # per package (carried in an internal bay)
    body_lift_coefficient: float = 0.4  # BWB at its fixed cruise incidence
    body_oswald_efficiency: float = 0.8  # span efficiency of the low-aspect-ratio body
    # --- propulsion ---
    figure_of_merit: float = 0.75  # rotor efficiency (hover figure of merit, used in forward flight too)
    drive_efficiency: float = 0.85  # motor x ESC electrical-to-shaft efficiency
    avionics_power_w: float = 15.0  # constant electrical load
    # --- mission and margins ---
    usable_battery_fraction: float = 0.8  # depth of discharge incl. landing reserve
    design_headwind_ms: float = 6.5  # planning headwind on every leg (23.4 km/h, Beaufort 4)
    min_thrust_to_weight: float = 1.5  # control-authority margin at maximum motor power
    max_cruise_throttle: float = 0.7  # cruise power / installed maximum power
    propeller_clearance_m: float = 0.01  # gap between neighbouring propeller tips
    # --- numerics ---
    airspeed_max_ms: float = 40.0  # upper end of the power-curve grid
    airspeed_step_ms: float = 0.25  # power-curve grid spacing (the optimum is refined below it)

    def as_dict(self) -> dict[str, float]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


class TalentEvaluation(NamedTuple):
    """Result of :func:`evaluate` for ``n`` designs."""

    talents: np.ndarray  # (n, 3): range_km, speed_kmh, capacity
    constraints: np.ndarray  # (n, 4): g <= 0 means satisfied, columns as CONSTRAINT_NAMES
    mass_kg: np.ndarray  # (n,) take-off mass


@dataclass(frozen=True)
class MorphologyBounds:
    """Box bounds on the design vector, in the units of :data:`MORPHOLOGY_COLUMNS`."""

    lower: tuple[float, ...]
    upper: tuple[float, ...]
    names: tuple[str, ...] = field(default=MORPHOLOGY_COLUMNS)

    def __post_init__(self) -> None:
        if len(self.lower) != len(self.names) or len(self.upper) != len(self.names):
            raise ValueError(f"bounds need {len(self.names)} values each: {', '.join(self.names)}")
        for name, lo, hi in zip(self.names, self.lower, self.upper):
            if not (np.isfinite(lo) and np.isfinite(hi)):
                raise ValueError(f"bound of {name} is not a finite number")
            if lo <= 0:
                raise ValueError(f"lower bound of {name} must be > 0, got {lo}")
            if lo > hi:
                raise ValueError(f"lower bound of {name} ({lo}) is above its upper bound ({hi})")

    @property
    def xl(self) -> np.ndarray:
        return np.asarray(self.lower, dtype=float)

    @property
    def xu(self) -> np.ndarray:
        return np.asarray(self.upper, dtype=float)


#: MRTA bounds (docs/design.md §3). Battery 50-180 Wh: the reference front's "battery_capacity" column
#: (175,691-180,000) reads as mWh. Payload 2-7 packages = the reference's 0.8-2.8 kg.
MRTA_BOUNDS = MorphologyBounds(
    lower=(0.20, 0.26, 100.0, 50.0, 0.15, 2.0),
    upper=(0.32, 0.50, 300.0, 180.0, 0.30, 7.0),
)


def srta_bounds(upper_scale: float = 3.5, base: MorphologyBounds = MRTA_BOUNDS) -> MorphologyBounds:
    """Single-robot bounds: the MRTA upper bounds multiplied by ``upper_scale`` (paper: 3-4x).

    The package count stays whole: its scaled upper bound is rounded down.
    """
    if not 1.0 <= upper_scale <= 10.0:
        raise ValueError(f"upper_scale must lie in [1, 10], got {upper_scale}")
    upper = np.asarray(base.upper) * upper_scale
    upper[PACKAGES_INDEX] = np.floor(upper[PACKAGES_INDEX])
    return MorphologyBounds(lower=base.lower, upper=tuple(float(u) for u in upper))


# ----------------------------------------------------------------------------------------------------
# Mass build-up
# ----------------------------------------------------------------------------------------------------
def body_planform_m2(arm_length_m: np.ndarray, arm_width_m: np.ndarray) -> np.ndarray:
    """BWB centre body planform area, m^2: the body spans the frame width and fills the rail length."""
    return arm_width_m * arm_length_m


def takeoff_mass_kg(designs: np.ndarray, c: UAVConstants = UAVConstants()) -> np.ndarray:
    """Take-off mass, kg, shape (n,): sum of the component masses (classic sizing mass build-up).

    m = rails + body + 4 (motor + ESC + propeller) + battery + avionics + packages (payload + slot)
    with motor = P/p_motor + m0, ESC = P/p_esc, propeller = k D^2, battery = E / e_battery.
    """
    length, width, power, energy, diameter, packages = _columns(designs)
    rails = (2.0 * length + width) * c.rail_linear_density_kgm
    body = body_planform_m2(length, width) * c.body_areal_density_kgm2
    per_rotor = (
        power / c.motor_specific_power_wkg
        + c.motor_fixed_mass_kg
        + power / c.esc_specific_power_wkg
        + c.propeller_mass_per_d2_kgm2 * diameter**2
    )
    battery = energy / c.battery_specific_energy_whkg
    payload = packages * (c.package_mass_kg + c.package_slot_mass_kg)
    return rails + body + 4.0 * per_rotor + battery + c.avionics_mass_kg + payload


# ----------------------------------------------------------------------------------------------------
# Propulsion and aerodynamics
# ----------------------------------------------------------------------------------------------------
def disk_area_m2(diameter_m: np.ndarray) -> np.ndarray:
    """Area of one rotor disk, m^2."""
    return np.pi * diameter_m**2 / 4.0


def hover_power_w(mass_kg, diameter_m, c: UAVConstants = UAVConstants()) -> np.ndarray:
    """Electrical power to hover, W (momentum theory with a figure of merit, Leishman ch. 2).

    P = 4 T_r^{3/2} / (FM eta sqrt(2 rho A)) + P_avionics,  T_r = m g / 4.
    """
    mass_kg, diameter_m = np.asarray(mass_kg, float), np.asarray(diameter_m, float)
    thrust_per_rotor = mass_kg * GRAVITY_MS2 / 4.0
    ideal = thrust_per_rotor**1.5 / np.sqrt(2.0 * c.air_density_kgm3 * disk_area_m2(diameter_m))
    return 4.0 * ideal / (c.figure_of_merit * c.drive_efficiency) + c.avionics_power_w


def max_thrust_n(motor_power_w, diameter_m, c: UAVConstants = UAVConstants()) -> np.ndarray:
    """Static thrust of all 4 rotors at maximum motor power, N (momentum theory inverted).

    T_r,max = (FM eta P_max sqrt(2 rho A))^{2/3}.
    """
    shaft = c.figure_of_merit * c.drive_efficiency * np.asarray(motor_power_w, float)
    per_rotor = (shaft * np.sqrt(2.0 * c.air_density_kgm3 * disk_area_m2(np.asarray(diameter_m))))
    return 4.0 * per_rotor ** (2.0 / 3.0)


def induced_velocity_ms(thrust_per_rotor_n, disk_area, airspeed_ms, disk_tilt_rad, rho) -> np.ndarray:
    """Induced velocity of a rotor in forward flight, m/s (Glauert's momentum theory).

    Solves v_i = v_h^2 / sqrt((V cos a)^2 + (V sin a + v_i)^2), v_h^2 = T / (2 rho A), with a damped
    fixed-point iteration (the map's slope lies in (-1, 0], so the damped iteration converges).
    """
    vh2 = thrust_per_rotor_n / (2.0 * rho * disk_area)
    v_parallel = airspeed_ms * np.cos(disk_tilt_rad)
    v_normal = airspeed_ms * np.sin(disk_tilt_rad)
    vi = np.sqrt(vh2)
    for _ in range(40):
        vi = 0.5 * vi + 0.5 * vh2 / np.sqrt(v_parallel**2 + (v_normal + vi) ** 2)
    return vi


def cruise_power_w(designs: np.ndarray, airspeed_ms: np.ndarray, c: UAVConstants = UAVConstants(),
                   mass_kg: np.ndarray | None = None) -> np.ndarray:
    """Electrical power in steady level flight, W, shape (n, k) for ``airspeed_ms`` of shape (n, k).

    Force balance: the BWB body lifts L = q S C_L (at most the weight) with induced drag
    L^2 / (q S pi e AR); the rotors supply the rest of the lift and all the drag,
    T = sqrt((m g - L)^2 + (q f + D_i)^2), tilted forward by a = atan(drag / lift deficit).
    Power: P = 4 T_r (V sin a + v_i) / (FM eta) + P_avionics (the parasite work T V sin a = D V is
    delivered through the rotors, hence also divided by the rotor and drive efficiencies).
    """
    length, width, _, _, diameter, packages = (col[:, None] for col in _columns(designs))
    mass = takeoff_mass_kg(designs, c)[:, None] if mass_kg is None else np.asarray(mass_kg)[:, None]
    airspeed_ms = np.asarray(airspeed_ms, float)
    rho = c.air_density_kgm3
    dynamic_pressure = 0.5 * rho * airspeed_ms**2
    planform = body_planform_m2(length, width)
    aspect_ratio = width / length
    weight = mass * GRAVITY_MS2
    body_lift = np.minimum(dynamic_pressure * planform * c.body_lift_coefficient, weight)
    body_induced_drag = body_lift**2 / np.maximum(
        dynamic_pressure * planform * np.pi * c.body_oswald_efficiency * aspect_ratio, 1e-12
    )
    drag_area = c.airframe_drag_area_m2 + c.body_drag_coefficient * planform + c.package_drag_area_m2 * packages
    drag = dynamic_pressure * drag_area + body_induced_drag
    lift_deficit = weight - body_lift
    thrust_per_rotor = np.sqrt(drag**2 + lift_deficit**2) / 4.0
    tilt = np.arctan2(drag, lift_deficit)
    area = disk_area_m2(diameter)
    vi = induced_velocity_ms(thrust_per_rotor, area, airspeed_ms, tilt, rho)
    shaft_per_rotor = thrust_per_rotor * (airspeed_ms * np.sin(tilt) + vi) / c.figure_of_merit
    return 4.0 * shaft_per_rotor / c.drive_efficiency + c.avionics_power_w


def best_range_airspeed_ms(designs: np.ndarray, c: UAVConstants = UAVConstants(),
                           mass_kg: np.ndarray | None = None) -> np.ndarray:
    """Airspeed that maximizes ground distance per joule into the design headwind, m/s, shape (n,).

    Maximizes (V - w) / P(V) on a grid, then refines by a parabola through the best grid point and its
    neighbours, so the result varies smoothly with the design (what the PSO finalization needs).
    """
    w = c.design_headwind_ms
    grid = np.arange(w + c.airspeed_step_ms, c.airspeed_max_ms + 1e-9, c.airspeed_step_ms)
    n = designs.shape[0]
    airspeeds = np.broadcast_to(grid, (n, grid.size))
    merit = (airspeeds - w) / cruise_power_w(designs, airspeeds, c, mass_kg)
    best = np.clip(np.argmax(merit, axis=1), 1, grid.size - 2)
    rows = np.arange(n)
    y0, y1, y2 = merit[rows, best - 1], merit[rows, best], merit[rows, best + 1]
    curvature = y0 - 2.0 * y1 + y2
    offset = np.where(curvature < 0, 0.5 * (y0 - y2) / np.where(curvature < 0, curvature, -1.0), 0.0)
    return grid[best] + np.clip(offset, -1.0, 1.0) * c.airspeed_step_ms


# ----------------------------------------------------------------------------------------------------
# f_M and g
# ----------------------------------------------------------------------------------------------------
def evaluate(designs: np.ndarray, c: UAVConstants = UAVConstants()) -> TalentEvaluation:
    """Talents ``f_M(X)`` and constraints ``g(X)`` of ``n`` designs.

    Args:
        designs: (n, 6) array, columns :data:`MORPHOLOGY_COLUMNS`; ``packages`` must be whole numbers.
        c: model constants.

    Returns:
        :class:`TalentEvaluation` with talents (n, 3) = (range km, nominal ground speed km/h,
        capacity packages), constraints (n, 4) (<= 0 feasible) and take-off mass (n,) kg.
    """
    designs = np.atleast_2d(np.asarray(designs, dtype=float))
    if designs.shape[1] != len(MORPHOLOGY_COLUMNS):
        raise ValueError(f"designs need {len(MORPHOLOGY_COLUMNS)} columns, got {designs.shape[1]}")
    length, width, power, energy, diameter, packages = _columns(designs)
    mass = takeoff_mass_kg(designs, c)
    airspeed = best_range_airspeed_ms(designs, c, mass)
    power_cruise = cruise_power_w(designs, airspeed[:, None], c, mass)[:, 0]
    ground_speed = airspeed - c.design_headwind_ms
    usable_energy_j = energy * c.usable_battery_fraction * SECONDS_PER_HOUR
    range_km = usable_energy_j / power_cruise * ground_speed / 1000.0
    talents = np.stack([range_km, ground_speed * 3.6, packages], axis=1)

    weight = mass * GRAVITY_MS2
    constraints = np.stack(
        [
            # installed thrust must exceed the weight by the control margin (normalized by weight)
            (c.min_thrust_to_weight * weight - max_thrust_n(power, diameter, c)) / weight,
            # neighbouring propellers on a rail and across the body must not overlap (m)
            diameter + c.propeller_clearance_m - length,
            diameter + c.propeller_clearance_m - width,
            # cruise must not need more than the allowed share of installed power
            power_cruise / (4.0 * power) - c.max_cruise_throttle,
        ],
        axis=1,
    )
    return TalentEvaluation(talents=talents, constraints=constraints, mass_kg=mass)


def _columns(designs: np.ndarray) -> tuple[np.ndarray, ...]:
    return tuple(designs[:, i] for i in range(len(MORPHOLOGY_COLUMNS)))
