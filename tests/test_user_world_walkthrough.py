"""README "Bringing your own world", step by step on a small hall exported to OBJ: import, write a
track, plan, validate, train (the CPU command, a tiny SB3 run), evaluate and render, all by name
from the user data folder."""

import numpy as np
import pytest
import yaml

from mjquad.cli import main as mjquad_main
from mjquad.quad.params import load_platform
from mjquad.track.planner import segment_distances
from mjquad.world.tracks import load_track, scene_for_track
from mjquad_train.cli import main as train_main
from user_world import write_hall

TRACK = """\
description: Through the hall, between the columns.
scene: hall
train: true
clearance_m: 0.2
start:
  position: [0.0, 0.0, 1.5]
waypoints:
  - position: [3.0, 0.0, 1.5]
    yaw_deg: 0
    tolerance: 0.6
  - position: [5.0, 0.0, 1.5]
    yaw_deg: 0
    tolerance: 0.6
  - position: [7.5, 0.0, 1.5]
    direction: [1, 0, 0]
    tolerance: 0.6
"""


def red_pixels(path) -> int:
    import mediapy

    pixels = mediapy.read_image(str(path)).astype(int)
    red, green, blue = pixels[..., 0], pixels[..., 1], pixels[..., 2]
    return int(np.sum((red > 2 * green + 20) & (red > 2 * blue + 20)))


def test_bring_your_own_world(tmp_path, monkeypatch, capsys):
    user = tmp_path / "user"
    monkeypatch.setenv("MJQUAD_USER_DIR", str(user))
    write_hall(tmp_path / "hall.obj")

    assert mjquad_main(["scene", "import", str(tmp_path / "hall.obj"), "--resolution", "0.1"]) == 0
    assert "roofs and ceilings (hidden in overview renders): Slab" in capsys.readouterr().out

    (user / "tracks").mkdir()
    (user / "tracks" / "hall_0.yaml").write_text(TRACK)
    assert mjquad_main(["track", "plan", "hall_0"]) == 0
    assert mjquad_main(["track", "validate", "hall_0"]) == 0
    out = capsys.readouterr().out
    assert "ok   hall_0 (hall, 3 waypoints, stored path)" in out
    track = load_track("hall_0")
    assert track.file == user / "tracks" / "hall_0.yaml"
    closest = segment_distances(scene_for_track(track).sdf, track.guiding_path[:-1],
                                track.guiding_path[1:], 0.02).min()
    assert closest >= load_platform().collision_radius_m + 0.2 - 0.01

    runs = tmp_path / "runs"
    assert train_main(["--trainer", "sb3", "--env", "MjQuad-Forest-v0", "--tracks", "hall_0",
                       "--set", "n_envs=2", "--set", "n_steps=32", "--set", "batch_size=32",
                       "--set", "n_epochs=1", "--total-steps", "64", "--eval-every", "0",
                       "--runs-dir", str(runs), "--no-progress", "--no-tensorboard"]) == 0
    run_dir, = runs.iterdir()
    assert yaml.safe_load((run_dir / "config.yaml").read_text())["env_kwargs"] == {
        "tracks": ["hall_0"]}

    capsys.readouterr()
    assert mjquad_main(["eval", "--policy", str(run_dir / "policy.npz"), "--track", "hall_0",
                        "--runs", "2", "--threads", "1"]) == 0
    assert "hall_0" in capsys.readouterr().out
    assert mjquad_main(["generalize", "--policy", str(run_dir / "policy.npz"), "--forests", "0",
                        "--tracks", "hall_0", "--track-runs", "1", "--threads", "1"]) == 0
    header, rule, row = capsys.readouterr().out.splitlines()  # --forests 0: the track's row only
    assert row.split(" | ")[2:4] == ["hall_0", "1"]

    image = tmp_path / "hall.png"
    assert mjquad_main(["scene", "render", "hall", "--track", "hall_0", "-o", str(image),
                        "--width", "160", "--height", "120"]) == 0
    assert red_pixels(image) > 50  # the red columns, seen through the hidden roof

    with pytest.raises(Exception, match="track 'hall_9': unknown track; available tracks: .*hall_0"):
        import gymnasium

        gymnasium.make("MjQuad-Forest-v0", track="hall_9")
