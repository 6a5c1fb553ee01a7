"""A live window on a flight: MuJoCo's passive viewer, paced to simulated time.

Used by `MjQuadEnv(render_mode="human")` and by `mjquad view`. The window needs a display; on a
machine without one (CI, a GPU server) `require_display` raises NoDisplayError with
NO_DISPLAY_MESSAGE before anything is loaded, instead of GLFW's error from deep inside the viewer.
"""

from __future__ import annotations

import os
import sys
import time

import mujoco
import numpy as np

NO_DISPLAY_MESSAGE = ("render_mode='human' needs a display, and this machine has none (DISPLAY "
                      "and WAYLAND_DISPLAY are unset): use render_mode='rgb_array' or "
                      "'depth_array', or `mjquad render` for a video file")


class NoDisplayError(RuntimeError):
    """A live window was asked for on a machine without a display."""


def has_display() -> bool:
    """Whether a window can be opened: on Linux, an X11 or Wayland display is set."""
    if not sys.platform.startswith("linux"):
        return True  # macOS and Windows always have a window system
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def require_display() -> None:
    """Raise NoDisplayError(NO_DISPLAY_MESSAGE) on a machine without a display."""
    if not has_display():
        raise NoDisplayError(NO_DISPLAY_MESSAGE)


class LiveViewer:
    """MuJoCo's passive viewer on (model, data), following body `body_id` from behind.

    sync() shows the current data and sleeps so that frames come at most `fps` per second of
    wall time, each one 1/fps s of simulated time apart: the flight plays at real speed.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, body_id: int, fps: float):
        require_display()
        import mujoco.viewer

        self.handle = mujoco.viewer.launch_passive(model, data, show_left_ui=False,
                                                   show_right_ui=False)
        self.handle.cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        self.handle.cam.trackbodyid = body_id
        self.handle.cam.distance = 3.0
        self.handle.cam.elevation = -20.0
        self.frame_s = 1.0 / float(fps)
        self._next_wall_s = None

    @property
    def scene(self) -> mujoco.MjvScene:
        """The viewer's user scene: geoms added here (track, markers) are drawn every frame."""
        return self.handle.user_scn

    def is_running(self) -> bool:
        return self.handle.is_running()

    def sync(self, heading_rad: float | None = None) -> bool:
        """Show the data now; returns False once the user closed the window."""
        if not self.handle.is_running():
            return False
        now = time.perf_counter()
        if self._next_wall_s is not None and now < self._next_wall_s:
            time.sleep(self._next_wall_s - now)
        self._next_wall_s = max(now, self._next_wall_s or now) + self.frame_s
        with self.handle.lock():
            if heading_rad is not None:
                self.handle.cam.azimuth = float(np.degrees(heading_rad))
        self.handle.sync()
        return True

    def close(self) -> None:
        self.handle.close()
