"""`mjquad track show`'s clearance report: where the guiding path comes closest to the scene, and
how much of it runs closer than the planning clearance."""

import numpy as np
import pytest

from mjquad.cli import main as mjquad_main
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
