"""The compiled SDF helpers (libmjquad_sdf*.so: trilinear.c, line_of_sight.c, trunk_sight.c),
loaded once through ctypes; ctypes releases the GIL for the length of each call."""

from __future__ import annotations

import ctypes
from pathlib import Path

from mjquad.compiled import CompiledLibraryError, library_function, load_library

_LIBRARY_DIR = Path(__file__).resolve().parent
_LIBRARY_PATTERN = "libmjquad_sdf*.so"


class SdfLibraryError(CompiledLibraryError):
    """The compiled SDF library is missing, does not load, or lacks a function."""


_library = None
_functions: dict = {}


def sdf_library() -> ctypes.CDLL:
    """The built library; raises SdfLibraryError naming the folder searched when it is missing."""
    global _library
    if _library is None:
        try:
            _library = load_library(_LIBRARY_DIR, _LIBRARY_PATTERN)
        except CompiledLibraryError as error:
            raise SdfLibraryError(str(error)) from None
    return _library


def sdf_function(name: str, argtypes, restype=None):
    """Function `name` of the library with its signature declared (looked up once)."""
    function = _functions.get(name)
    if function is None:
        try:
            function = library_function(sdf_library(), name, argtypes, restype)
        except CompiledLibraryError as error:
            raise SdfLibraryError(str(error)) from None
        _functions[name] = function
    return function
