"""mjquad: learning high-speed, perception-aware quadrotor flight through clutter on MuJoCo and MJX.

Importing the package loads the compiled `mjquad.ctbr` MuJoCo plugin, so any MJCF that declares it
compiles afterwards, and registers the Gymnasium IDs (MjQuad-Forest-v0, ...).
"""

from mjquad.quad.plugin import load_plugin as _load_plugin

__version__ = "0.1.0"

_load_plugin()

from mjquad.envs import register_envs as _register_envs  # noqa: E402  (needs the plugin)

_register_envs()
