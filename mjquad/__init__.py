"""mjquad: learning high-speed, perception-aware quadrotor flight through clutter on MuJoCo and MJX.

Importing the package loads the compiled `mjquad.ctbr` MuJoCo plugin, so any MJCF that declares it
compiles afterwards, and registers the Gymnasium IDs (MjQuad-Forest-v0, ...).
"""

import os as _os
import sys as _sys

# MuJoCo picks its OpenGL backend when first imported: on a Linux machine without a display,
# offscreen rendering (videos, scene overviews) needs EGL. An explicit MUJOCO_GL always wins.
if (_sys.platform.startswith("linux") and "mujoco" not in _sys.modules
        and not (_os.environ.get("DISPLAY") or _os.environ.get("WAYLAND_DISPLAY"))):
    _os.environ.setdefault("MUJOCO_GL", "egl")

from mjquad.quad.plugin import load_plugin as _load_plugin  # noqa: E402

__version__ = "0.1.0"

_load_plugin()

from mjquad.envs import register_envs as _register_envs  # noqa: E402  (needs the plugin)

_register_envs()
