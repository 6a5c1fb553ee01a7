"""Track YAML parsing, error messages, storing planned paths, the shipped tracks and commands."""

import math

import numpy as np
import pytest
import yaml

from mjquad.cli import main
from mjquad.track import geometry
from mjquad.track.schema import (TrackError, list_tracks, parse_track_file,
                                 track_from_dict)
from mjquad.track.store import replace_guiding_path
from mjquad.world.tracks import load_track, scene_for_track
from mjquad.quad.params import load_platform
from mjquad.track.planner import segment_distances

VALID = """\
# a comment that must survive
description: "test track: two waypoints"
scene: office
train: true
start:
  position: [-14.2, 0, 1.5]
  yaw_deg: 90
waypoints:
  - position: [-9, 0, 1.5]
    direction: [2, 0, 0]
    tolerance: 0.6
  - position: [-3.56, 0, 1.5]
    direction: [1, 0, 0]
    tolerance: 0.6
"""


def write(tmp_path, text, name="t.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_parse_valid_track(tmp_path):
    track = parse_track_file(write(tmp_path, VALID))
    assert track.name == "t" and track.scene == "office"
    assert track.train is True and track.eval is False
    assert track.start_yaw_rad == pytest.approx(math.pi / 2)
    np.testing.assert_allclose(track.start_velocity, 0.0)
    np.testing.assert_allclose(track.waypoint_directions, [[1, 0, 0], [1, 0, 0]])
    np.testing.assert_allclose(track.waypoint_tolerances_m, [0.6, 0.6])
    assert track.guiding_path.shape == (0, 3) and not track.has_guiding_path


@pytest.mark.parametrize(
    "old, new, field, words",
    [
        ("tolerance: 0.6\n  - position", "tolerance: 0\n  - position", "waypoints[0].tolerance", ["> 0"]),
        ("    tolerance: 0.6\n", "    tolerance: -1\n", "waypoints[0].tolerance", ["> 0"]),
        ("direction: [2, 0, 0]", "direction: [0, 0, 0]", "waypoints[0].direction", ["zero"]),
        ("direction: [2, 0, 0]", "direction: [2, 0]", "waypoints[0].direction", ["3 numbers"]),
        ("  yaw_deg: 90", "  yaw_deg: ninety", "start.yaw_deg", ["number"]),
        ("scene: office\n", "", "scene", ["missing"]),
        ("train: true", "train: yes please", "train", ["true or false"]),
        ("train: true", "trian: true", None, ["unknown key", "trian"]),
        ("    direction: [1, 0, 0]\n", "", "waypoints[1]",
         ["needs exactly one of 'direction' (a vector) and 'yaw_deg' (a heading in degrees)"]),
        ("    direction: [1, 0, 0]\n", "    direction: [1, 0, 0]\n    yaw_deg: 0\n", "waypoints[1]",
         ["needs exactly one of"]),
        ("    direction: [1, 0, 0]\n", "    yaw_deg: east\n", "waypoints[1].yaw_deg",
         ["'east': must be a finite number"]),
        ("train: true", "train: true\nclearance_m: -0.1", "clearance_m",
         ["= -0.1: must be >= 0 (metres beyond the collision radius)"]),
    ],
)
def test_structural_errors_name_file_field_and_value(tmp_path, old, new, field, words):
    text = VALID.replace(old, new, 1)
    assert text != VALID
    with pytest.raises(TrackError) as error:
        parse_track_file(write(tmp_path, text))
    assert error.value.field == field
    message = str(error.value)
    assert "t.yaml" in message
    for word in words:
        assert word in message


def test_gate_directions_as_yaw_and_the_clearance(tmp_path):
    text = (VALID.replace("    direction: [1, 0, 0]\n", "    yaw_deg: 30\n")
            .replace("    direction: [2, 0, 0]\n", "    yaw_deg: -90\n")
            .replace("train: true", "train: true\nclearance_m: 0.3"))
    track = parse_track_file(write(tmp_path, text))
    np.testing.assert_allclose(track.waypoint_directions,
                               [[0.0, -1.0, 0.0], [math.sqrt(3) / 2, 0.5, 0.0]], atol=1e-15)
    assert track.clearance_m == 0.3
    assert parse_track_file(write(tmp_path, VALID)).clearance_m is None


def test_malformed_yaml_names_the_line(tmp_path):
    with pytest.raises(TrackError) as error:
        parse_track_file(write(tmp_path, VALID + "waypoints: [unclosed\n"))
    assert "malformed YAML" in str(error.value) and "line 16" in str(error.value)  # 14 lines + 1, error at its end
    with pytest.raises(TrackError, match="mapping"):
        parse_track_file(write(tmp_path, "- just a list\n"))


def test_unknown_track_lists_the_available_ones():
    with pytest.raises(TrackError) as error:
        load_track("no_such_track")
    assert "forest_0" in str(error.value) and "office_0" in str(error.value)


def test_unknown_scene_lists_the_available_ones(tmp_path):
    track = parse_track_file(write(tmp_path, VALID.replace("scene: office", "scene: moon")))
    with pytest.raises(TrackError) as error:
        scene_for_track(track)
    assert error.value.field == "scene"
    assert "forest" in str(error.value) and "racing" in str(error.value)


def test_store_replaces_only_the_guiding_path_block():
    points = np.array([[0.0, 0.0, 1.0], [1.23456, -2.0, 1.5]])
    text = replace_guiding_path(VALID, points, header="planned")
    assert text.startswith(VALID)
    parsed = track_from_dict(yaml.safe_load(text))
    np.testing.assert_allclose(parsed.guiding_path, [[0, 0, 1], [1.235, -2, 1.5]])
    again = replace_guiding_path(text + "eval: true\n", points[::-1], header="replanned")
    assert again.count("guiding_path:") == 1 and "# planned" not in again
    assert again.endswith("eval: true\n")
    reparsed = track_from_dict(yaml.safe_load(again))
    np.testing.assert_allclose(reparsed.guiding_path, [[1.235, -2, 1.5], [0, 0, 1]])
    assert reparsed.eval is True


def test_load_plans_a_missing_path_and_plan_command_stores_it(tmp_path):
    path = write(tmp_path, VALID)
    track = load_track(path)
    radius = load_platform().collision_radius_m
    scene = scene_for_track(track)
    assert segment_distances(scene.sdf, track.guiding_path[:-1], track.guiding_path[1:], 0.02).min() >= radius - 0.01
    assert main(["track", "plan", str(path)]) == 0
    stored = path.read_text()
    assert stored.startswith(VALID) and "guiding_path:" in stored
    np.testing.assert_allclose(parse_track_file(path).guiding_path, track.guiding_path, atol=1e-3)
    assert main(["track", "validate", str(path)]) == 0


def test_validate_command_fails_on_a_bad_track(tmp_path, capsys):
    path = write(tmp_path, VALID.replace("[-9, 0, 1.5]", "[-9, 0, 0.1]"))  # 0.1 m above the floor
    assert main(["track", "validate", str(path)]) == 1
    assert "waypoints[0].position" in capsys.readouterr().err


# ---------------------------------------------------------------- shipped tracks

SCENES = ("forest", "office", "racing", "obstacle_course")


def test_shipped_track_set():
    names = list_tracks()
    assert len(names) >= 21
    for scene in SCENES:
        assert f"{scene}_0" in names
        assert len(list_tracks(scene=scene)) >= 4
    generalization = [f"forest_gen_{i}" for i in range(7)]
    assert set(generalization) <= set(names)
    assert set(list_tracks(train=True)) == set(generalization) - set(list_tracks(eval=True))
    assert len(list_tracks(train=True)) == 5 and len(list_tracks(eval=True)) == 2
    tracks = [parse_track_file(n) for n in generalization]
    assert all(t.num_waypoints == 4 for t in tracks)
    # Little overlap: no two generalization paths come within 1.5 m of each other over more
    # than 10 % of their length.
    for i, a in enumerate(tracks):
        dense = geometry.point_at_arclength(
            geometry.path_arrays(a.guiding_path),
            np.linspace(0, float(geometry.path_length(geometry.path_arrays(a.guiding_path))), 300))
        for b in tracks[i + 1:]:
            _, _, distance = geometry.closest_point_on_path(geometry.path_arrays(b.guiding_path), dense)
            assert np.mean(distance < 1.5) <= 0.10, (a.name, b.name)


@pytest.mark.parametrize("name", sorted(list_tracks()))
def test_shipped_track_loads_validates_and_has_a_stored_path(name):
    track = load_track(name)  # validates against its scene
    assert parse_track_file(name).has_guiding_path
    scene = scene_for_track(track)
    closest = segment_distances(scene.sdf, track.guiding_path[:-1], track.guiding_path[1:], 0.05)
    assert closest.min() >= load_platform().collision_radius_m
