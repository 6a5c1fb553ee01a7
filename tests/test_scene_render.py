"""Overview rendering: obstacles, waypoints and the guiding path show up in the image.

MuJoCo picks its OpenGL backend when it is first imported, so the renders run in a child
process with MUJOCO_GL=egl (headless, CPU), whatever the test process imported before.
"""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from mjquad.scene.mjcf import MATERIALS, SceneDescription, box, ground_plane
from mjquad.scene.render import WAYPOINT_RGBA

RENDER_SCRIPT = textwrap.dedent("""
    import sys
    from types import SimpleNamespace
    import numpy as np
    from mjquad.scene.render import overview_camera, render_overview
    xml, out = sys.argv[1], sys.argv[2]
    track = SimpleNamespace(start_position=np.array([-2.0, -2.0, 1.0]),
                            waypoint_positions=np.array([[2.0, 2.0, 1.5]]),
                            waypoint_directions=np.array([[0.0, 0.0, 1.0]]),
                            waypoint_tolerances_m=np.array([0.8]),
                            guiding_path=np.array([[-2.0, -2.0, 1.0], [2.0, 2.0, 1.5]]))
    camera = overview_camera((-3, -3, 0), (3, 3, 2))
    bare = render_overview(xml, out + "/bare.png", width=160, height=120, camera=camera)
    drawn = render_overview(xml, out + "/drawn.png", track=track, width=160, height=120,
                            camera=camera)
    np.savez(out + "/pixels.npz", bare=bare, drawn=drawn)
""")


def headless_env() -> dict:
    return {**os.environ, "MUJOCO_GL": "egl"}


def colour_fraction(pixels, rgba, tolerance=60) -> float:
    """Share of pixels whose hue is close to rgba (brightness varies with lighting)."""
    target = np.asarray(rgba[:3]) / max(rgba[:3])
    colour = pixels.astype(float) / np.maximum(pixels.max(axis=-1, keepdims=True), 1)
    return float(np.mean(np.linalg.norm(colour - target, axis=-1) < tolerance / 255))


@pytest.fixture(scope="module")
def renders(tmp_path_factory):
    folder = tmp_path_factory.mktemp("render")
    description = SceneDescription("crates", (ground_plane(5, 5),
                                              box("a", (0, 0, 0.5), (1, 1, 0.5), "gate")),
                                   (-3, -3, 0), (3, 3, 2))
    (folder / "crates.xml").write_text(description.to_mjcf())
    subprocess.run([sys.executable, "-c", RENDER_SCRIPT, str(folder / "crates.xml"), str(folder)],
                   check=True, env=headless_env(), timeout=120)
    with np.load(folder / "pixels.npz") as data:
        return folder, data["bare"], data["drawn"]


def test_render_shows_the_obstacles(renders):
    folder, bare, _ = renders
    assert bare.shape == (120, 160, 3) and (folder / "bare.png").stat().st_size > 1000
    assert colour_fraction(bare, MATERIALS["gate"]) > 0.05  # the orange crate is in view


def test_render_draws_waypoints_and_path(renders):
    _, bare, drawn = renders
    assert colour_fraction(drawn, WAYPOINT_RGBA) > colour_fraction(bare, WAYPOINT_RGBA) + 0.005
    assert np.mean(drawn.max(axis=-1) < 40) > np.mean(bare.max(axis=-1) < 40)  # black path


def test_cli_render_writes_a_png(tmp_path):
    output = tmp_path / "office.png"
    subprocess.run([sys.executable, "-m", "mjquad.cli", "scene", "render", "office", "-o",
                    str(output), "--width", "200", "--height", "150"],
                   check=True, env=headless_env(), timeout=120)
    assert output.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
