"""Viewing the CPU env: the live window's headless error, the depth_array image, Gymnasium's
RecordVideo wrapper on the rgb_array mode, and the render modes declared in metadata."""

import gymnasium
import imageio_ffmpeg
import numpy as np
import pytest

import mjquad  # noqa: F401  (registers the IDs)
from mjquad.cli import main
from mjquad.viewer import NoDisplayError

HEADLESS_MESSAGE = ("render_mode='human' needs a display, and this machine has none (DISPLAY and "
                    "WAYLAND_DISPLAY are unset): use render_mode='rgb_array' or 'depth_array', "
                    "or `mjquad render` for a video file")


@pytest.fixture
def headless(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)


def test_human_mode_on_a_headless_machine_says_so_in_one_line(headless):
    with pytest.raises(NoDisplayError) as error:
        gymnasium.make("MjQuad-Forest-v0", render_mode="human")
    assert str(error.value) == HEADLESS_MESSAGE


def test_view_command_on_a_headless_machine_says_so_in_one_line(headless, capsys):
    assert main(["view", "--policy", "polynomial", "--track", "forest_0"]) == 2
    assert capsys.readouterr().err == f"mjquad: {HEADLESS_MESSAGE}\n"


def test_unknown_render_mode_lists_the_modes():
    with pytest.raises(ValueError, match=r"render_mode must be None or one of \('human', "
                                         r"'rgb_array', 'depth_array'\), got 'rgb'"):
        gymnasium.make("MjQuad-Forest-v0", render_mode="rgb")


def test_render_modes_and_fps_are_declared_in_metadata():
    env = gymnasium.make("MjQuad-Forest-v0", control_dt_s=0.02)
    assert env.metadata["render_modes"] == ["human", "rgb_array", "depth_array"]
    assert env.metadata["render_fps"] == 50  # 1 / control_dt_s
    assert gymnasium.make("MjQuad-Forest-v0").metadata["render_fps"] == 100
    env.close()


def test_depth_array_is_the_grid_the_observation_pools():
    env = gymnasium.make("MjQuad-Forest-v0", render_mode="depth_array", eval_mode=True)
    obs, _ = env.reset(seed=0)
    hover = np.array([-0.5, 0.0, 0.0, 0.0])
    for _ in range(20):
        obs, *_ = env.step(hover)
    image = env.render()
    assert image.shape == (12, 12) and image.dtype == np.float32
    assert image.min() >= 0.0 and image.max() <= 10.0
    assert np.sum(image < 10.0) >= 5  # trunks are in view at forest_0's start
    # 3 x 3 blocks, row-major, min-pooled: the 16 depth values of the observation.
    pooled = image.reshape(4, 3, 4, 3).min(axis=(1, 3)).ravel()
    np.testing.assert_array_equal(pooled, obs[18:34])
    env.close()


def test_record_video_wrapper_writes_one_frame_per_step(tmp_path):
    env = gymnasium.make("MjQuad-Forest-v0", render_mode="rgb_array", render_width=96,
                         render_height=64)
    env = gymnasium.wrappers.RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda episode: True,
                                         name_prefix="flight")
    env.reset(seed=0)
    for _ in range(29):
        env.step(np.array([-0.5, 0.0, 0.0, 0.0]))
    env.close()  # stops the recording and writes the file
    (video,) = (tmp_path / "videos").glob("flight-episode-0.mp4")
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(video))
    assert frames == 30  # the reset frame and one per step
    assert seconds == pytest.approx(0.3, abs=0.02)  # at render_fps = 100
    reader = imageio_ffmpeg.read_frames(str(video))
    meta = next(reader)
    assert tuple(meta["size"]) == (96, 64)
    first = np.frombuffer(next(reader), dtype=np.uint8)
    assert first.size == 96 * 64 * 3 and first.std() > 5.0  # a picture, not a blank frame
    reader.close()
