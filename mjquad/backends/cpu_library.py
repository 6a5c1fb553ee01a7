"""The compiled helpers of the MuJoCo CPU backend, loaded through ctypes.

The package build compiles static_rays.c, trunk_rays.c, obstacle_rays.c, uniform_draws.c and
zero_clock.c into libmjquad_cpu*.so next to this module (a plain shared library against the wheel's libmujoco, like
the CTBR plugin). ctypes releases the GIL for the length of each call.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import mujoco  # noqa: F401  (loads libmujoco, which the library links against by soname)

from mjquad.compiled import CompiledLibraryError, library_function, load_library

_LIBRARY_DIR = Path(__file__).resolve().parent
_LIBRARY_PATTERN = "libmjquad_cpu*.so"


class CpuLibraryError(CompiledLibraryError):
    """The compiled CPU backend library is missing or does not load."""


_libraries: dict = {}


def cpu_library(search_dir=None) -> ctypes.CDLL:
    """The library with its functions' signatures declared (loaded once per folder).

    search_dir: folder holding libmjquad_cpu*.so (default: this module's folder).
    Raises CpuLibraryError naming the folder searched, or the file, when it is missing or stale.
    """
    folder = Path(search_dir) if search_dir is not None else _LIBRARY_DIR
    if folder in _libraries:
        return _libraries[folder]
    try:
        library = load_library(folder, _LIBRARY_PATTERN)
        pointer, integer, double = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
        library_function(library, "mjq_cast_static_rays",
                         [pointer, pointer, integer, pointer, pointer, pointer, pointer, pointer,
                          pointer, integer, integer, pointer, pointer, pointer, double, pointer,
                          pointer, integer], integer)
        library_function(library, "mjq_cast_trunk_rays",
                         [pointer, pointer, integer, double, pointer, integer, integer, pointer,
                          pointer, pointer, double, pointer, integer], integer)
        library_function(library, "mjq_cast_obstacle_rays",
                         [pointer, pointer, pointer, integer, pointer, pointer, pointer, integer,
                          pointer, pointer, integer, integer, pointer, pointer, pointer, double,
                          pointer, integer], integer)
        library_function(library, "mjq_next_doubles", [pointer, ctypes.c_ssize_t, pointer], None)
        library_function(library, "mjq_zero_clock", [], double)
    except CompiledLibraryError as error:
        raise CpuLibraryError(str(error)) from None
    _libraries[folder] = library
    return library
