// One uniform double from each of many NumPy Generators, in one call: what
// [rng.random() for rng in rngs] draws, without a Python call per environment.
//
// Generator.random() with no size draws bitgen->next_double(bitgen->state) once (numpy's
// random_standard_uniform_fill), so calling the same function of each Generator's bit generator
// gives the same numbers and leaves each Generator in the same state. The struct is NumPy's
// public bit-generator interface (numpy/random/bitgen.h, the one Cython and Numba users call).

#include <stddef.h>
#include <stdint.h>

typedef struct {
  void* state;
  uint64_t (*next_uint64)(void* st);
  uint32_t (*next_uint32)(void* st);
  double (*next_double)(void* st);
  uint64_t (*next_raw)(void* st);
} NumpyBitGenerator;

void mjq_next_doubles(NumpyBitGenerator* const* bitgens, ptrdiff_t n, double* out) {
  for (ptrdiff_t i = 0; i < n; i++) {
    out[i] = bitgens[i]->next_double(bitgens[i]->state);
  }
}
