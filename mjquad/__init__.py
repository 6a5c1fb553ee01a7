"""mjquad: learning high-speed, perception-aware quadrotor flight through clutter on MuJoCo and MJX.

Importing the package loads the compiled `mjquad.ctbr` MuJoCo plugin, so any MJCF that declares it
compiles afterwards.
"""

from mjquad.quad.plugin import load_plugin as _load_plugin

__version__ = "0.1.0"

_load_plugin()
