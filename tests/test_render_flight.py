"""Videos and plots of flights: frame count and size, and figures that are not blank.

MuJoCo picks its OpenGL backend when first imported, so rendering runs in a child process with
MUJOCO_GL=egl (headless, CPU).
"""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

RENDER_SCRIPT = textwrap.dedent("""
    import sys
    import numpy as np
    from mjquad.render import render_flight, write_video
    out = sys.argv[1]
    rendered = render_flight("polynomial", "office_0", out + "/flight.mp4", width=160,
                             height=120, fps=10, max_seconds=0.5, plot=out + "/traj.png")
    write_video(out + "/flight.gif", rendered.frames, fps=10)
    np.save(out + "/frames.npy", rendered.frames)
""")


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    folder = tmp_path_factory.mktemp("flight")
    subprocess.run([sys.executable, "-c", RENDER_SCRIPT, str(folder)], check=True,
                   env={**os.environ, "MUJOCO_GL": "egl"}, timeout=180)
    return folder


def test_video_has_the_requested_frame_count_and_size(rendered):
    import imageio_ffmpeg

    # 0.5 s at 10 fps: frames at t = 0, 0.1, ..., 0.5.
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(rendered / "flight.mp4"))
    assert frames == 6
    reader = imageio_ffmpeg.read_frames(str(rendered / "flight.mp4"))
    assert next(reader)["size"] == (320, 120)  # chase | onboard, each 160 x 120
    reader.close()
    stored = np.load(rendered / "frames.npy")
    assert stored.shape == (6, 120, 320, 3)
    assert stored.std() > 10  # a picture, not a flat colour


def test_gif_fallback_has_the_same_frames(rendered):
    from PIL import Image

    with Image.open(rendered / "flight.gif") as gif:
        assert gif.n_frames == 6 and gif.size == (320, 120)


def test_overlay_and_both_views_differ(rendered):
    frames = np.load(rendered / "frames.npy").astype(float)
    chase, onboard = frames[..., :160, :], frames[..., 160:, :]
    assert np.abs(chase - onboard).mean() > 10
    corner = frames[:, 4:20, 4:60]  # the black box behind the white text
    assert (corner < 30).mean() > 0.3 and (corner > 200).mean() > 0.02


def test_trajectory_plot_is_written_and_not_blank(rendered):
    from matplotlib.image import imread

    pixels = imread(rendered / "traj.png")
    assert pixels.shape[0] > 500 and pixels.shape[1] > 800
    assert pixels[..., :3].std() > 0.05  # not a blank canvas
    # Speed-coloured lines and curves: many distinct colours.
    colours = np.unique((pixels[..., :3] * 255).astype(np.uint8).reshape(-1, 3), axis=0)
    assert len(colours) > 200
