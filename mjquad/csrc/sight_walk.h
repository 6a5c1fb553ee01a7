// The furthest-visible-point walk of the task (mjquad.track.geometry.furthest_visible_point with
// segment_is_free) against an exact signed distance given as a callback, for worlds whose
// obstacles are primitives (trunk_sight.c, obstacle_sight.c). line_of_sight.c walks a grid the
// same way, with a grid's Lipschitz bounds instead of 1.
//
// The exact distance to a union of primitives and half-spaces is 1-Lipschitz, so a looked-up
// point q proves every x with sdf(q) - clearance > |x - q| + MJQ_PROOF_SLACK clear (the slack,
// 1e-9 m, covers the rounding of the lookups, far below any clearance that matters). Samples are
// visited from the far end of each line, so most are proven by an earlier lookup. A sample that
// is looked up is compared with the clearance as segment_is_free does (NaN counts as blocked),
// and the targets are placed as samples_ahead places them, so the point equals the NumPy one.
#ifndef MJQUAD_SIGHT_WALK_H
#define MJQUAD_SIGHT_WALK_H

#include <math.h>
#include <stddef.h>

#include "path_point.h"

#define MJQ_PROOF_SLACK 1e-9

typedef struct {
  double point[3];
  double value;
  int known;
} MjqLookup;

// The signed distance (m) at p of the world a walk looks through (NaN propagates).
typedef double (*MjqDistance)(const void* world, const double p[3]);

typedef struct {
  MjqDistance distance;
  const void* world;
  double clearance;
  int nsample;
  MjqLookup* by_sample;  // (nsample + 1) scratch
} MjqSightWalk;

static inline int mjq_proves_clear(const MjqSightWalk* walk, const MjqLookup* lookup,
                                   const double x[3]) {
  if (!lookup->known) {
    return 0;
  }
  const double dx = x[0] - lookup->point[0];
  const double dy = x[1] - lookup->point[1];
  const double dz = x[2] - lookup->point[2];
  return lookup->value - walk->clearance > sqrt(dx * dx + dy * dy + dz * dz) + MJQ_PROOF_SLACK;
}

static inline int mjq_line_is_free(const MjqSightWalk* walk, const double start[3],
                                   const double end[3], const MjqLookup* viewer) {
  const int nsample = walk->nsample;
  const double delta[3] = {end[0] - start[0], end[1] - start[1], end[2] - start[2]};
  MjqLookup on_line = {{0.0, 0.0, 0.0}, 0.0, 0};
  for (int j = nsample; j >= 1; j--) {
    const double u = (double)j / (double)nsample;
    const double sample[3] = {start[0] + u * delta[0], start[1] + u * delta[1],
                              start[2] + u * delta[2]};
    if (mjq_proves_clear(walk, &walk->by_sample[j], sample) ||
        mjq_proves_clear(walk, &on_line, sample) || mjq_proves_clear(walk, viewer, sample)) {
      continue;
    }
    const double value = walk->distance(walk->world, sample);
    if (!(value >= walk->clearance)) {
      return 0;
    }
    MjqLookup lookup = {{sample[0], sample[1], sample[2]}, value, 1};
    walk->by_sample[j] = lookup;
    on_line = lookup;
  }
  return 1;
}

// The targets (ntarget x 3) of a viewer on path `path` from arclength s0: samples_ahead's
// points at s0 + k * step, clipped to the path. Returns the largest 3-D distance from the viewer
// to a target (every sample of every line lies within it).
static inline double mjq_place_targets(const double* seg_start, const double* seg_vec,
                                       const double* seg_len, const double* cum_len, int nseg,
                                       int path, double s0, double step, int ntarget,
                                       const double viewer[3], double* targets) {
  const double path_length = cum_len[(ptrdiff_t)(nseg + 1) * path + nseg];
  double reach_sq = 0.0;
  for (int k = 0; k < ntarget; k++) {
    const double s = mjq_clip(s0 + step * (double)k, 0.0, path_length);
    double* target = targets + 3 * k;
    mjq_path_point(seg_start, seg_vec, seg_len, cum_len, nseg, path, s, target);
    const double dx = target[0] - viewer[0], dy = target[1] - viewer[1];
    const double dz = target[2] - viewer[2];
    const double d_sq = dx * dx + dy * dy + dz * dz;
    reach_sq = d_sq > reach_sq ? d_sq : reach_sq;
  }
  return sqrt(reach_sq);
}

// The index of the furthest visible target: the one before the first target k >= 1 whose line
// of sight from the viewer is blocked (ntarget - 1 when none is).
static inline int mjq_last_visible(MjqSightWalk* walk, const double viewer[3],
                                   const double* targets, int ntarget) {
  for (int j = 0; j <= walk->nsample; j++) {
    walk->by_sample[j].known = 0;
  }
  const MjqLookup at_viewer = {{viewer[0], viewer[1], viewer[2]},
                               walk->distance(walk->world, viewer), 1};
  for (int k = 1; k < ntarget; k++) {
    if (!mjq_line_is_free(walk, viewer, targets + 3 * k, &at_viewer)) {
      return k - 1;
    }
  }
  return ntarget - 1;
}

#endif  // MJQUAD_SIGHT_WALK_H
