// Points of a guiding path (mjquad.track.geometry.PathArrays) at given arclengths, computed
// operation for operation as geometry.py's _point_at_clipped_arclength, so that the compiled
// line-of-sight walks (line_of_sight.c against a grid, trunk_sight.c against trunks) aim at the
// same targets as the NumPy search, bit for bit (built without FMA contraction).
#ifndef MJQUAD_PATH_POINT_H
#define MJQUAD_PATH_POINT_H

#include <stddef.h>

// np.clip(x, lo, hi) for lo <= hi: x itself when NaN or within, and -0.0 stays -0.0.
static inline double mjq_clip(double x, double lo, double hi) {
  return x < lo ? lo : (x > hi ? hi : x);
}

// The point at arclength s (already clipped to the path) of path `path`: the segment holds the
// inner vertices at or before s. seg_start, seg_vec (npath, nseg, 3), seg_len (npath, nseg),
// cum_len (npath, nseg + 1).
static inline void mjq_path_point(const double* seg_start, const double* seg_vec,
                                  const double* seg_len, const double* cum_len, int nseg,
                                  int path, double s, double point[3]) {
  const double* cum = cum_len + (ptrdiff_t)(nseg + 1) * path;
  int index = 0;
  for (int i = 1; i < nseg; i++) {
    index += s >= cum[i];
  }
  const ptrdiff_t segment = (ptrdiff_t)nseg * path + index;
  const double length = seg_len[segment];
  // _safe_divide: 0 where the segment has no length.
  const double t = mjq_clip(length > 0 ? (s - cum[index]) / length : 0.0, 0.0, 1.0);
  for (int c = 0; c < 3; c++) {
    point[c] = seg_start[3 * segment + c] + t * seg_vec[3 * segment + c];
  }
}

#endif  // MJQUAD_PATH_POINT_H
