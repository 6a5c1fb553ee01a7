"""`mjquad track show`'s clearance report: where the guiding path comes closest to the scene, and
how much of it runs closer than the planning clearance."""

import numpy as np
import pytest

from mjquad.cli import main as mjquad_main
from mjquad.track.geometry import path_turn_backs
from mjquad.track.validate import path_clearance


class PointSDF:
    """Distance to the origin: the SDF of an obstacle shrunk to a point."""

    def query(self, points, xp=np):
        return xp.linalg.norm(xp.asarray(points), axis=-1)


def test_path_clearance_of_a_path_past_a_point():
    # Segment 0 passes the origin at 0.3 m, closest at (0, 0.3, 0); segment 1 keeps >= 2 m.
    path = [[-2.0, 0.3, 0.0], [2.0, 0.3, 0.0], [2.0, 3.0, 0.0]]
    distance, closest, segment, tight_m = path_clearance(PointSDF(), path, clearance_m=0.5)
    assert distance == pytest.approx(0.3, abs=1e-3)
    np.testing.assert_allclose(closest, [0.0, 0.3, 0.0], atol=0.03)
    assert segment == 0
    # Within 0.5 m of the origin the line y = 0.3 runs for 2 * sqrt(0.5^2 - 0.3^2) = 0.8 m;
    # the samples are 0.05 m apart at most.
    assert tight_m == pytest.approx(0.8, abs=0.05)
    assert path_clearance(PointSDF(), path, clearance_m=0.29)[3] == 0.0


def test_track_show_reports_the_window_of_obstacle_course_2(capsys):
    # The window of the first divider, beside the low barrier behind it (README, "Speed"): the
    # path clears the drone's radius there by 4 cm.
    assert mjquad_main(["track", "show", "obstacle_course_2"]) == 0
    out = capsys.readouterr().out
    assert "closest obstacle 0.29 m" in out
    assert ("closest at [  -4.90,   -0.58,    1.29] (segment 8 of 21), 0.04 m beyond the "
            "collision radius 0.25 m; 1.58 m of the path within the planning clearance "
            "0.40 m") in out


def test_path_turn_backs_finds_where_a_path_doubles_back():
    # Out 1 m along +x, the turning vertex repeated (vertices 1 and 2; the last copy is named),
    # back to (0, 0.1): the turn there is 180 deg - atan(0.1) = 174.29 deg; the one of 84.3 deg
    # at vertex 3 is below the 135 deg default.
    path = [[0, 0, 0], [1, 0, 0], [1, 0, 0], [0, 0.1, 0], [0, 1.1, 0]]
    turns = path_turn_backs(path)
    assert [vertex for vertex, _ in turns] == [2]  # the segment after the turn starts there
    assert turns[0][1] == pytest.approx(180.0 - np.degrees(np.arctan(0.1)))
    assert [v for v, _ in path_turn_backs(path, min_turn_deg=80.0)] == [2, 3]


def test_track_show_names_office_3s_two_doorway_turns(capsys):
    # office_3's path goes 0.6 m past each door and turns back (README, "Speed").
    assert mjquad_main(["track", "show", "office_3"]) == 0
    out = capsys.readouterr().out
    assert ("turns back: 172 deg at [  -7.26,   -1.68,    1.10], 173 deg at [ -12.91,   -1.68,"
            "    1.10]") in out
    assert "path_direction_weight_m=0.5" in out
    assert mjquad_main(["track", "show", "forest_0"]) == 0
    assert "turns back" not in capsys.readouterr().out
