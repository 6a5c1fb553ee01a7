// Two pieces of the task's per-step array math for NumPy batches, compiled: the closest point
// of each environment's guiding path (mjquad.track.geometry.closest_point_on_path with a search
// range) and the min-pooling of the depth rays with the pooled rays' directions
// (mjquad.task.observation.pool_depths and the world directions that mjquad.task.step._observe
// turns them into).
//
// Both compute what the NumPy expressions compute, operation for operation in double (sums over
// a last axis of 3 from the first component on, as np.sum and np.linalg.norm add them; np.clip,
// np.maximum and np.minimum with NumPy's NaN propagation; np.argmin's first NaN or first
// minimum), built without FMA contraction (-ffp-contract=off), so that the results equal
// NumPy's bit for bit (tests/test_cpu_speed_task.py compares them, NaN inputs included). As
// array expressions these steps cost ~10 small NumPy calls with (N, S, 3) temporaries each;
// here one pass per environment.

#include <math.h>
#include <stddef.h>

static inline double np_maximum(double a, double b) {
  return (isnan(a) || a > b) ? a : b;
}

static inline double np_minimum(double a, double b) {
  return (isnan(a) || a < b) ? a : b;
}

static inline double np_clip(double x, double lo, double hi) {
  return np_minimum(np_maximum(x, lo), hi);
}

// geometry._safe_divide: numerator / denominator, 0 where the denominator is not > 0.
static inline double safe_divide(double numerator, double denominator) {
  return denominator > 0 ? numerator / denominator : 0.0;
}

// For each of n points (n x 3) on path path_id[i] (PathArrays of npath paths with nseg
// segments: seg_start, seg_vec (npath, nseg, 3), seg_len (npath, nseg), cum_len (npath,
// nseg + 1)), the closest path point whose arclength lies in [range_lo[i], range_hi[i]]
// (range_lo NULL: the whole path): out_point (n x 3), out_arclength (n), out_distance (n).
// With velocities (n x 3) and direction_weight > 0, segments are ranked by distance plus
// direction_weight * max(0, -(seg_vec . v)) / (seg_len * max(|v|, 1)), as geometry.py ranks
// them; the distance returned is the plain one. Ties go to the earliest segment; a NaN rank wins
// (np.argmin); where no segment meets the range, segment 0's clipped point.
void mjq_closest_point_on_path(const double* seg_start, const double* seg_vec,
                               const double* seg_len, const double* cum_len, int nseg,
                               const int* path_id, ptrdiff_t n, const double* points,
                               const double* range_lo, const double* range_hi,
                               const double* velocities, double direction_weight,
                               double* out_point, double* out_arclength, double* out_distance) {
  for (ptrdiff_t i = 0; i < n; i++) {
    const ptrdiff_t path = path_id[i];
    const double* start = seg_start + 3 * (ptrdiff_t)nseg * path;
    const double* vec = seg_vec + 3 * (ptrdiff_t)nseg * path;
    const double* len = seg_len + (ptrdiff_t)nseg * path;
    const double* cum = cum_len + (ptrdiff_t)(nseg + 1) * path;
    const double* p = points + 3 * i;
    const int ranks_direction = velocities != NULL && direction_weight > 0;
    const double* velocity = ranks_direction ? velocities + 3 * i : NULL;
    double speed = 1.0;
    if (ranks_direction) {
      const double norm = sqrt(velocity[0] * velocity[0] + velocity[1] * velocity[1] +
                               velocity[2] * velocity[2]);
      speed = np_maximum(norm, 1.0);
    }
    int best = -1;
    double best_search = 0.0, best_arclength = 0.0, best_distance = 0.0;
    double best_foot[3] = {0.0, 0.0, 0.0};
    for (int s = 0; s < nseg; s++) {
      const double* a = start + 3 * s;
      const double* v = vec + 3 * s;
      const double offset[3] = {p[0] - a[0], p[1] - a[1], p[2] - a[2]};
      const double len_sq = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
      const double along = offset[0] * v[0] + offset[1] * v[1] + offset[2] * v[2];
      double t = np_clip(safe_divide(along, len_sq), 0.0, 1.0);
      const double first = cum[s];
      double arclength = first + t * len[s];
      int in_window = 1;
      if (range_lo != NULL) {
        const double lo = np_maximum(first, range_lo[i]);
        const double hi = np_minimum(cum[s + 1], range_hi[i]);
        in_window = lo <= hi;
        arclength = np_clip(arclength, lo, hi);
        t = safe_divide(arclength - first, len[s]);
      }
      const double foot[3] = {a[0] + t * v[0], a[1] + t * v[1], a[2] + t * v[2]};
      const double d[3] = {p[0] - foot[0], p[1] - foot[1], p[2] - foot[2]};
      const double distance = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
      double rank = distance;
      if (ranks_direction) {
        const double along_velocity =
            v[0] * velocity[0] + v[1] * velocity[1] + v[2] * velocity[2];
        const double against = safe_divide(np_maximum(-along_velocity, 0.0), len[s] * speed);
        rank = distance + direction_weight * against;
      }
      const double search = in_window ? rank : INFINITY;
      // np.argmin: the first NaN, else the first minimum.
      if (best < 0 || (!isnan(best_search) && (isnan(search) || search < best_search))) {
        best = s;
        best_search = search;
        best_arclength = arclength;
        best_distance = distance;
        best_foot[0] = foot[0];
        best_foot[1] = foot[1];
        best_foot[2] = foot[2];
      }
    }
    for (int c = 0; c < 3; c++) {
      out_point[3 * i + c] = best_foot[c];
    }
    out_arclength[i] = best_arclength;
    out_distance[i] = best_distance;
  }
}

// pool_depths for n environments: depths (n, nray) (negative: a miss) ranged into
// [0, max_range], min-pooled over the nblock blocks of block_size rays block_rays
// (nblock, block_size): pooled (n, nblock) and the body-frame direction (ray_dirs (nray, 3)) of
// each block's first minimum, dirs_body (n, nblock, 3); with rotation (n, 3, 3) (body to world)
// also those directions in the world frame, dirs_world (n, nblock, 3), summed as
// np.sum(rotation[..., None, :, :] * dirs_body[..., None, :], axis=-1) does.
void mjq_pool_depths(const double* depths, int nray, const int* block_rays, int nblock,
                     int block_size, const double* ray_dirs, double max_range,
                     const double* rotation, ptrdiff_t n, double* pooled, double* dirs_body,
                     double* dirs_world) {
  for (ptrdiff_t i = 0; i < n; i++) {
    const double* depth = depths + (ptrdiff_t)nray * i;
    for (int b = 0; b < nblock; b++) {
      const int* rays = block_rays + (ptrdiff_t)block_size * b;
      int nearest = 0;
      double nearest_value = 0.0;
      int any_nan = 0;
      for (int k = 0; k < block_size; k++) {
        const double d = depth[rays[k]];
        const double ranged = d < 0 ? max_range : np_clip(d, 0.0, max_range);
        if (k == 0 || (!any_nan && (isnan(ranged) || ranged < nearest_value))) {
          nearest = k;
          nearest_value = ranged;
        }
        any_nan |= isnan(ranged);
      }
      const ptrdiff_t out = (ptrdiff_t)nblock * i + b;
      pooled[out] = nearest_value;  // np.min: NaN where any is, and then argmin's NaN is first
      const double* direction = ray_dirs + 3 * rays[nearest];
      for (int c = 0; c < 3; c++) {
        dirs_body[3 * out + c] = direction[c];
      }
      if (rotation != NULL) {
        const double* r = rotation + 9 * i;
        for (int row = 0; row < 3; row++) {
          dirs_world[3 * out + row] = r[3 * row] * direction[0] + r[3 * row + 1] * direction[1] +
                                      r[3 * row + 2] * direction[2];
        }
      }
    }
  }
}
