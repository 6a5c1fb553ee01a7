"""Loading of the compiled `mjquad.ctbr` MuJoCo plugin (C source: ctbr_plugin.c).

The package build compiles ctbr_plugin.c into libmjquad_ctbr*.so next to this module; importing
`mjquad` loads it once, after which any MJCF declaring the plugin compiles.
"""

from pathlib import Path

import mujoco

PLUGIN_NAME = "mjquad.ctbr"
_LIBRARY_DIR = Path(__file__).resolve().parent
_LIBRARY_PATTERN = "libmjquad_ctbr*.so"


class PluginLibraryError(ImportError):
    """The compiled CTBR plugin library is missing or could not be loaded."""


def plugin_library_path(search_dir=None) -> Path:
    """Path of the built plugin library in `search_dir` (default: this module's folder)."""
    search_dir = Path(search_dir) if search_dir is not None else _LIBRARY_DIR
    candidates = sorted(search_dir.glob(_LIBRARY_PATTERN))
    if not candidates:
        raise PluginLibraryError(
            f"compiled plugin '{PLUGIN_NAME}' not found: no {_LIBRARY_PATTERN} in {search_dir}; "
            "build it with `pip install -e .` (or reinstall mjquad)"
        )
    return candidates[-1]


def _is_registered() -> bool:
    # The probe model compiles only if the plugin is registered with MuJoCo.
    probe = f'<mujoco><extension><plugin plugin="{PLUGIN_NAME}"/></extension></mujoco>'
    try:
        mujoco.MjSpec.from_string(probe).compile()
    except ValueError:
        return False
    return True


_loaded_path = None


def load_plugin(search_dir=None) -> Path:
    """Load the plugin library once per process and return its path.

    Raises PluginLibraryError naming the folder searched when the library is missing.
    """
    global _loaded_path
    if _loaded_path is not None:
        return _loaded_path
    path = plugin_library_path(search_dir)
    if not _is_registered():
        mujoco.mj_loadPluginLibrary(str(path))
        if not _is_registered():
            raise PluginLibraryError(f"{path} loaded but did not register plugin '{PLUGIN_NAME}'")
    _loaded_path = path
    return path
