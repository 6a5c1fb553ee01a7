"""One uniform in [0, 1) from each environment's NumPy Generator per call, in C
(uniform_draws.c): the numbers and Generator states of [rng.random() for rng in rngs], without a
Python call per environment (~1 us per environment and control step at 1,024 environments)."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from mjquad.backends.cpu_library import cpu_library


class UniformDraws:
    """Draws from the Generators `rngs` (kept alive here). Not for Generators that another
    thread draws from at the same time: Generator.random's lock is not taken."""

    def __init__(self, rngs: Sequence[np.random.Generator]):
        self._rngs = list(rngs)
        self._bitgens = np.array([rng.bit_generator.ctypes.bit_generator.value
                                  for rng in self._rngs], dtype=np.uintp)  # bitgen_t*
        self._next_doubles = cpu_library().mjq_next_doubles

    def draw(self) -> np.ndarray:
        """(len(rngs),) float64: rngs[i].random() for each i, in order."""
        out = np.empty(len(self._rngs), dtype=np.float64)
        self._next_doubles(self._bitgens.ctypes.data, len(self._rngs), out.ctypes.data)
        return out
