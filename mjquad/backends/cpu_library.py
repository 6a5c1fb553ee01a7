"""The compiled helpers of the MuJoCo CPU backend, loaded through ctypes.

The package build compiles static_rays.c and zero_clock.c into libmjquad_cpu*.so next to this
module (a plain shared library against the wheel's libmujoco, like the CTBR plugin). ctypes
releases the GIL for the length of each call.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import mujoco  # noqa: F401  (loads libmujoco, which the library links against by soname)

_LIBRARY_DIR = Path(__file__).resolve().parent
_LIBRARY_PATTERN = "libmjquad_cpu*.so"


class CpuLibraryError(ImportError):
    """The compiled CPU backend library is missing or does not load."""


_libraries: dict = {}


def cpu_library(search_dir=None) -> ctypes.CDLL:
    """The library with its functions' signatures declared (loaded once per folder).

    search_dir: folder holding libmjquad_cpu*.so (default: this module's folder).
    Raises CpuLibraryError naming the folder searched when it is missing.
    """
    folder = Path(search_dir) if search_dir is not None else _LIBRARY_DIR
    if folder in _libraries:
        return _libraries[folder]
    candidates = sorted(folder.glob(_LIBRARY_PATTERN))
    if not candidates:
        raise CpuLibraryError(f"compiled CPU backend library not found: no {_LIBRARY_PATTERN} in "
                              f"{folder}; build it with `pip install -e .` (or reinstall mjquad)")
    try:
        library = ctypes.CDLL(str(candidates[-1]))
    except OSError as error:
        raise CpuLibraryError(f"{candidates[-1]} does not load: {error}") from error
    pointer, integer = ctypes.c_void_p, ctypes.c_int
    cast = library.mjq_cast_static_rays
    cast.argtypes = [pointer, pointer, integer, pointer, pointer, pointer, pointer, pointer,
                     integer, integer, pointer, pointer, pointer, ctypes.c_double, pointer,
                     pointer, integer]
    cast.restype = integer
    library.mjq_zero_clock.argtypes = []
    library.mjq_zero_clock.restype = ctypes.c_double
    _libraries[folder] = library
    return library
