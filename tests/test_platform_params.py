"""Platform parameter file: defaults, validation and its agreement with models/quadrotor.xml."""

import math

import mujoco
import pytest
import yaml

import mjquad  # noqa: F401  (loads the plugin)
from mjquad.quad.model import plugin_config, quadrotor_xml_path
from mjquad.quad.params import PlatformConfigError, default_platform_path, load_platform


def _write(tmp_path, **changes):
    raw = yaml.safe_load(default_platform_path().read_text())
    raw.update(changes)
    path = tmp_path / "platform.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def test_defaults_are_the_benchmark_platform():
    platform = load_platform()
    assert platform.mass_kg == 0.85
    assert platform.arm_length_m == 0.15
    assert platform.inertia_kgm2 == (0.001, 0.001, 0.0017)
    assert (platform.thrust_min_n, platform.thrust_max_n) == (0.0, 7.0)
    assert platform.yaw_torque_coeff_m == 0.05
    assert platform.body_rate_max_rad_s == (15.0, 15.0, 3.0)
    assert platform.motor_time_constant_s == 0.033
    # c_f maps the rotor-speed range onto the thrust range
    c_f = platform.thrust_coeff_n_s2
    assert c_f * platform.rotor_speed_max_rad_s**2 == pytest.approx(7.0, rel=1e-12)
    assert platform.hover_rotor_speed_rad_s == pytest.approx(math.sqrt(0.85 * 9.81 / 4 / c_f))
    assert platform.collision_radius_m > platform.arm_length_m + platform.propeller_radius_m


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("mass_kg", -1.0, "must be > 0"),
        ("mass_kg", "heavy", "expected a number"),
        ("inertia_kgm2", [0.001, 0.001], "list of 3"),
        ("inertia_kgm2", [0.001, float("nan"), 0.001], "finite"),
        ("thrust_coeff_n_s2", 1e-6, "inconsistent"),
        ("thrust_min_n", 8.0, "must be < thrust_max_n"),
        ("collision_radius_m", 0.2, "must enclose the frame"),
        ("drag_randomization_rel", 1.5, "must be < 1"),
        ("mass_kg", 3.0, "cannot lift"),
    ],
)
def test_bad_value_names_file_field_and_value(tmp_path, field, value, message):
    path = _write(tmp_path, **{field: value})
    with pytest.raises(PlatformConfigError) as error:
        load_platform(path)
    text = str(error.value)
    assert str(path) in text and f"'{field}'" in text and message in text


def test_unknown_and_missing_fields_are_errors(tmp_path):
    with pytest.raises(PlatformConfigError, match="'mass_lb'.*unknown field"):
        load_platform(_write(tmp_path, mass_lb=2.0))
    raw = yaml.safe_load(default_platform_path().read_text())
    del raw["arm_length_m"]
    path = tmp_path / "missing.yaml"
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(PlatformConfigError, match="missing field.*arm_length_m"):
        load_platform(path)
    with pytest.raises(PlatformConfigError, match="cannot read"):
        load_platform(tmp_path / "absent.yaml")


def test_quadrotor_xml_matches_platform_defaults():
    platform = load_platform()
    spec = mujoco.MjSpec.from_file(str(quadrotor_xml_path()))
    xml_config = spec.plugins[0].config
    for key, value in plugin_config(platform).items():
        xml_numbers = [float(v) for v in xml_config[key].split()]
        assert xml_numbers == pytest.approx([float(v) for v in value.split()], rel=1e-6), key
    body = spec.body("body")
    assert body.mass == platform.mass_kg
    assert list(body.inertia) == list(platform.inertia_kgm2)
