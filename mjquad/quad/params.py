"""Quadrotor platform parameters: the one source of mass, geometry, rotor and controller constants.

The values live in `models/platform.yaml` (SI units, the unit is part of every key name) and are
loaded into the frozen dataclass `Platform`. Every field is validated on load; a bad file raises
`PlatformConfigError` naming the file, the field and the value.
"""

import dataclasses
import math
from pathlib import Path

import numpy as np
import yaml

from mjquad.paths import models_dir

# Relative tolerance of the thrust-range / rotor-speed-range consistency check.
_CONSISTENCY_RTOL = 1e-6


class PlatformConfigError(ValueError):
    """A platform parameter file is missing, malformed, or holds an invalid value."""


@dataclasses.dataclass(frozen=True)
class Platform:
    """Physical and controller constants of the quadrotor (SI units, see models/platform.yaml).

    Vectors are tuples of floats: `inertia_kgm2` (3,) is the diagonal of J; `body_rate_max_rad_s`,
    `drag_coeff_n_s_per_m` and `rate_gain_p_1_s` are (3,) per body axis x, y, z.
    """

    mass_kg: float
    arm_length_m: float
    inertia_kgm2: tuple
    thrust_min_n: float
    thrust_max_n: float
    rotor_speed_min_rad_s: float
    rotor_speed_max_rad_s: float
    thrust_coeff_n_s2: float
    yaw_torque_coeff_m: float
    motor_time_constant_s: float
    body_rate_max_rad_s: tuple
    drag_coeff_n_s_per_m: tuple
    drag_randomization_rel: float
    propeller_radius_m: float
    collision_radius_m: float
    rate_gain_p_1_s: tuple
    gravity_m_s2: float

    @property
    def collective_thrust_max_n(self) -> float:
        """Largest collective thrust, all four rotors at f_max (N)."""
        return 4.0 * self.thrust_max_n

    @property
    def collective_thrust_min_n(self) -> float:
        """Smallest collective thrust, all four rotors at f_min (N)."""
        return 4.0 * self.thrust_min_n

    @property
    def hover_thrust_n(self) -> float:
        """Collective thrust that balances gravity, m g (N)."""
        return self.mass_kg * self.gravity_m_s2

    @property
    def hover_rotor_speed_rad_s(self) -> float:
        """Rotor speed at which each rotor carries a quarter of the weight (rad/s)."""
        return math.sqrt(self.hover_thrust_n / 4.0 / self.thrust_coeff_n_s2)

    @property
    def rotor_lever_m(self) -> float:
        """Distance of each rotor axis from the body x and y axes, l / sqrt(2) (m)."""
        return self.arm_length_m / math.sqrt(2.0)

    def rotor_positions_m(self) -> np.ndarray:
        """Rotor positions in the body frame, (4, 3): 1 front-left, 2 front-right, 3 rear-right,
        4 rear-left, the order of the torque mixing of thesis eq. (3.9)."""
        lever = self.rotor_lever_m
        return np.array(
            [[lever, lever, 0.0], [lever, -lever, 0.0], [-lever, -lever, 0.0], [-lever, lever, 0.0]]
        )


# Field name -> expected shape: () scalar or (3,) vector.
_VECTOR_FIELDS = {"inertia_kgm2", "body_rate_max_rad_s", "drag_coeff_n_s_per_m", "rate_gain_p_1_s"}
# Fields that may be zero; every other field must be strictly positive.
_NONNEGATIVE_FIELDS = {"thrust_min_n", "rotor_speed_min_rad_s", "drag_randomization_rel"}
_FIELD_NAMES = tuple(field.name for field in dataclasses.fields(Platform))


def default_platform_path() -> Path:
    """The shipped platform file, models/platform.yaml."""
    return models_dir() / "platform.yaml"


def _error(path, field, value, why) -> PlatformConfigError:
    return PlatformConfigError(f"{path}: field '{field}' = {value!r}: {why}")


def _as_number(path, field, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _error(path, field, value, "expected a number")
    number = float(value)
    if not math.isfinite(number):
        raise _error(path, field, value, "expected a finite number")
    return number


def _parse_field(path, field, value):
    if field in _VECTOR_FIELDS:
        if not isinstance(value, (list, tuple)) or len(value) != 3:
            raise _error(path, field, value, "expected a list of 3 numbers")
        numbers = tuple(_as_number(path, field, item) for item in value)
    else:
        numbers = (_as_number(path, field, value),)
    for number in numbers:
        if field in _NONNEGATIVE_FIELDS:
            if number < 0.0:
                raise _error(path, field, value, "must be >= 0")
        elif number <= 0.0:
            raise _error(path, field, value, "must be > 0")
    return numbers if field in _VECTOR_FIELDS else numbers[0]


def _check_consistency(path, platform: Platform) -> None:
    if platform.thrust_min_n >= platform.thrust_max_n:
        raise _error(path, "thrust_min_n", platform.thrust_min_n, "must be < thrust_max_n")
    if platform.rotor_speed_min_rad_s >= platform.rotor_speed_max_rad_s:
        raise _error(
            path, "rotor_speed_min_rad_s", platform.rotor_speed_min_rad_s,
            "must be < rotor_speed_max_rad_s",
        )
    c_f = platform.thrust_coeff_n_s2
    for thrust_field, speed_field in (
        ("thrust_min_n", "rotor_speed_min_rad_s"),
        ("thrust_max_n", "rotor_speed_max_rad_s"),
    ):
        thrust = getattr(platform, thrust_field)
        implied = c_f * getattr(platform, speed_field) ** 2
        if abs(implied - thrust) > _CONSISTENCY_RTOL * max(abs(thrust), platform.thrust_max_n):
            raise _error(
                path, "thrust_coeff_n_s2", c_f,
                f"inconsistent: c_f * {speed_field}^2 = {implied!r} N but {thrust_field} = {thrust!r} N",
            )
    if platform.hover_thrust_n >= platform.collective_thrust_max_n:
        raise _error(path, "mass_kg", platform.mass_kg, "the rotors cannot lift this mass")
    if platform.drag_randomization_rel >= 1.0:
        raise _error(
            path, "drag_randomization_rel", platform.drag_randomization_rel,
            "must be < 1 so randomized drag stays positive",
        )
    frame_radius_m = platform.arm_length_m + platform.propeller_radius_m
    if platform.collision_radius_m <= frame_radius_m:
        raise _error(
            path, "collision_radius_m", platform.collision_radius_m,
            f"must enclose the frame, > arm_length_m + propeller_radius_m = {frame_radius_m!r} m",
        )


def platform_from_dict(raw, path="<dict>") -> Platform:
    """Validate a mapping of field -> value and build a `Platform`; `path` names the source."""
    if not isinstance(raw, dict):
        raise PlatformConfigError(f"{path}: expected a mapping of platform fields, got {raw!r}")
    unknown = sorted(set(raw) - set(_FIELD_NAMES))
    if unknown:
        raise _error(path, unknown[0], raw[unknown[0]], f"unknown field; known: {', '.join(_FIELD_NAMES)}")
    missing = [name for name in _FIELD_NAMES if name not in raw]
    if missing:
        raise PlatformConfigError(f"{path}: missing field(s) {', '.join(missing)}")
    platform = Platform(**{name: _parse_field(path, name, raw[name]) for name in _FIELD_NAMES})
    _check_consistency(path, platform)
    return platform


def load_platform(path=None) -> Platform:
    """Load and validate a platform file (default: models/platform.yaml)."""
    path = Path(path) if path is not None else default_platform_path()
    try:
        text = path.read_text()
    except OSError as error:
        raise PlatformConfigError(f"{path}: cannot read platform file: {error}") from error
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise PlatformConfigError(f"{path}: not valid YAML: {error}") from error
    return platform_from_dict(raw, path)
