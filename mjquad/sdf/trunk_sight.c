// The signed distance to each environment's own trunks, and the furthest visible guiding-path
// point against them, on the CPU: the NumPy path of the task for MjQuad-ForestRandom-v0
// (mjquad.task.obstacles.trunks_sdf inside mjquad.track.geometry.furthest_visible_point).
//
// A track's trunks are vertical capsules whose axis runs from z = 0 to `height`, over the ground
// half-space z < 0; the distance of a point to a trunk is computed operation for operation as
// trunks_sdf does (in double, without FMA contraction: -ffp-contract=off), so a looked-up value
// equals the NumPy one bit for bit.
//
// The walk is sight_walk.h's (1-Lipschitz proofs skip most lookups), and per viewer only the
// trunks that can come within the clearance of a line of sight are kept: every sample lies in
// the convex hull of the viewer and the targets, so within `reach` (the furthest target) of the
// viewer; a trunk whose axis lies horizontally further than reach + radius + clearance (+ a
// margin far above rounding) from the viewer is at least the clearance away from every sample,
// and leaving it out of the minimum changes no comparison with the clearance. So the point
// equals the NumPy expression's. Viewers are split over POSIX threads; the caller (ctypes)
// releases the Python GIL.

#include <math.h>
#include <stddef.h>
#include <stdlib.h>

#include "sight_walk.h"
#include "thread_split.h"

#define CULL_MARGIN 1e-6

// Distance of point p to the ground half-space and to the given trunks (trunk_xy (n, 2),
// radius (n)), as trunks_sdf computes it; kept (n) indexes the trunks, or NULL for 0 .. n - 1.
// A NaN distance wins the minimum, as np.min lets it.
static double trunk_distance(const double* trunk_xy, const double* radius, const int* kept,
                             int nkept, double height, const double p[3]) {
  const double z = p[2];
  const double above = z - height > 0.0 ? z - height : 0.0;
  const double beyond = above + (z < 0.0 ? z : 0.0);
  const double beyond_sq = beyond * beyond;
  double best = INFINITY;
  int nan = isnan(z);
  for (int k = 0; k < nkept; k++) {
    const int m = kept ? kept[k] : k;
    const double dx = p[0] - trunk_xy[2 * m];
    const double dy = p[1] - trunk_xy[2 * m + 1];
    const double d = sqrt(dx * dx + dy * dy + beyond_sq) - radius[m];
    best = d < best ? d : best;
    nan |= isnan(d);
  }
  if (nan) {
    return NAN;
  }
  return z < best ? z : best;
}

// Signed distance (nenv, npoint) of each environment's points (nenv, npoint, 3) to the ground
// and the trunks of its track: trunk_xy (ntrack, mtrunk, 2), radius (ntrack, mtrunk).
void mjq_trunks_sdf(const double* trunk_xy, const double* radius, int mtrunk, double height,
                    const int* track_id, ptrdiff_t nenv, int npoint, const double* points,
                    double* out) {
  for (ptrdiff_t e = 0; e < nenv; e++) {
    const ptrdiff_t track = track_id[e];
    const double* xy = trunk_xy + 2 * (ptrdiff_t)mtrunk * track;
    const double* r = radius + (ptrdiff_t)mtrunk * track;
    for (int p = 0; p < npoint; p++) {
      const ptrdiff_t i = e * npoint + p;
      out[i] = trunk_distance(xy, r, NULL, mtrunk, height, points + 3 * i);
    }
  }
}

typedef struct {
  const double* trunk_xy;   // (ntrack, mtrunk, 2)
  const double* radius;     // (ntrack, mtrunk)
  int mtrunk;
  double height;
  const int* track_id;      // (nview) each viewer's track: its trunks and its path
  const double* viewers;    // (nview, 3)
  const double* arclength;  // (nview)
  const double* seg_start;  // (ntrack, nseg, 3)
  const double* seg_vec;    // (ntrack, nseg, 3)
  const double* seg_len;    // (ntrack, nseg)
  const double* cum_len;    // (ntrack, nseg + 1)
  int nseg;
  double step;
  int ntarget;
  int nsample;
  double clearance;
  double* out;              // (nview, 3)
  ptrdiff_t begin;          // this thread's viewers: [begin, end)
  ptrdiff_t end;
} TrunkSightJob;

typedef struct {
  const double* xy;
  const double* radius;
  const int* kept;
  int nkept;
  double height;
} Trunks;

static double trunks_distance(const void* world, const double p[3]) {
  const Trunks* trunks = (const Trunks*)world;
  return trunk_distance(trunks->xy, trunks->radius, trunks->kept, trunks->nkept, trunks->height,
                        p);
}

static void* trunk_sight_of_job(void* arg) {
  const TrunkSightJob* job = (const TrunkSightJob*)arg;
  MjqLookup* by_sample = malloc(sizeof(MjqLookup) * (size_t)(job->nsample + 1));
  double* targets = malloc(sizeof(double) * 3 * (size_t)job->ntarget);
  int* kept = malloc(sizeof(int) * (size_t)(job->mtrunk > 0 ? job->mtrunk : 1));
  if (by_sample == NULL || targets == NULL || kept == NULL) {
    free(by_sample);
    free(targets);
    free(kept);
    return (void*)1;
  }
  for (ptrdiff_t i = job->begin; i < job->end; i++) {
    const double* viewer = job->viewers + 3 * i;
    const int track = job->track_id[i];
    const double reach = mjq_place_targets(job->seg_start, job->seg_vec, job->seg_len,
                                           job->cum_len, job->nseg, track, job->arclength[i],
                                           job->step, job->ntarget, viewer, targets);
    Trunks trunks = {job->trunk_xy + 2 * (ptrdiff_t)job->mtrunk * track,
                     job->radius + (ptrdiff_t)job->mtrunk * track, kept, 0, job->height};
    for (int m = 0; m < job->mtrunk; m++) {
      const double dx = viewer[0] - trunks.xy[2 * m], dy = viewer[1] - trunks.xy[2 * m + 1];
      const double far = sqrt(dx * dx + dy * dy) - trunks.radius[m] - reach;
      // NaN (a non-finite viewer) keeps the trunk: nothing is proved then.
      if (!(far >= job->clearance + CULL_MARGIN)) {
        kept[trunks.nkept++] = m;
      }
    }
    MjqSightWalk walk = {trunks_distance, &trunks, job->clearance, job->nsample, by_sample};
    const int last = mjq_last_visible(&walk, viewer, targets, job->ntarget);
    for (int c = 0; c < 3; c++) {
      job->out[3 * i + c] = targets[3 * last + c];
    }
  }
  free(by_sample);
  free(targets);
  free(kept);
  return NULL;
}

// For each of nview viewers (nview x 3) of track track_id[i], the furthest of its path's points
// at arclength[i] + k * step (k = 0 .. ntarget - 1, clipped to the path) before the first one
// k >= 1 whose line of sight, sampled at nsample points j / nsample (j = 1 .. nsample), comes
// closer than clearance to the ground or the track's trunks (the point at k = 0 when that is
// k = 1). Writes out (nview x 3). Runs on nthread threads (the caller's among them). Returns 0,
// or nonzero if memory ran out.
int mjq_trunks_furthest_visible_point(const double* trunk_xy, const double* radius, int mtrunk,
                                      double height, const int* track_id, const double* viewers,
                                      const double* arclength, const double* seg_start,
                                      const double* seg_vec, const double* seg_len,
                                      const double* cum_len, int nseg, ptrdiff_t nview,
                                      double step, int ntarget, int nsample, double clearance,
                                      double* out, int nthread) {
  if (nthread > nview) {
    nthread = (int)nview;
  }
  nthread = nthread < 1 ? 1 : (nthread > MJQ_MAX_THREADS ? MJQ_MAX_THREADS : nthread);
  TrunkSightJob jobs[MJQ_MAX_THREADS];
  for (int t = 0; t < nthread; t++) {
    jobs[t] = (TrunkSightJob){trunk_xy, radius, mtrunk, height, track_id, viewers, arclength,
                              seg_start, seg_vec, seg_len, cum_len, nseg, step, ntarget,
                              nsample, clearance, out, nview * t / nthread,
                              nview * (t + 1) / nthread};
  }
  return mjq_run_jobs(trunk_sight_of_job, jobs, sizeof(TrunkSightJob), nthread);
}
