"""Loading the package's compiled helpers (shared libraries built by setup.py, used via ctypes).

The CPU fast paths (static and trunk rays, SDF lookups, lines of sight) have no silent NumPy
fallback: a missing or stale library raises CompiledLibraryError naming the file, and a caller
that wants the NumPy reference asks for it explicitly (e.g. `compiled=False`).
"""

from __future__ import annotations

import ctypes
from pathlib import Path

_BUILD_HINT = "build it with `pip install -e .` or `python setup.py build_ext --inplace`"


class CompiledLibraryError(ImportError):
    """A compiled helper library of the package is missing, does not load, or lacks a function."""


def load_library(folder: Path, pattern: str) -> ctypes.CDLL:
    """The newest library matching `pattern` (e.g. "libmjquad_sdf*.so") in `folder`."""
    folder = Path(folder)
    candidates = sorted(folder.glob(pattern))
    if not candidates:
        raise CompiledLibraryError(f"compiled library not found: no {pattern} in {folder}; "
                                   f"{_BUILD_HINT}")
    try:
        return ctypes.CDLL(str(candidates[-1]))
    except OSError as error:
        raise CompiledLibraryError(f"{candidates[-1]} does not load: {error}") from error


def library_function(library: ctypes.CDLL, name: str, argtypes, restype):
    """Function `name` of `library` with its signature declared; raises CompiledLibraryError
    naming the library file when it lacks the function (a library built from older sources)."""
    try:
        function = getattr(library, name)
    except AttributeError:
        raise CompiledLibraryError(f"{library._name} has no function {name}: it was built from "
                                   f"older sources; {_BUILD_HINT}") from None
    function.argtypes = list(argtypes)
    function.restype = restype
    return function
