// The signed distance to each environment's own trunks, and the furthest visible guiding-path
// point against them, on the CPU: the NumPy path of the task for MjQuad-ForestRandom-v0
// (mjquad.task.obstacles.trunks_sdf inside mjquad.track.geometry.furthest_visible_point).
//
// A track's trunks are vertical capsules whose axis runs from z = 0 to `height`, over the ground
// half-space z < 0; the distance of a point to a trunk is computed operation for operation as
// trunks_sdf does (in double, without FMA contraction: -ffp-contract=off), so a looked-up value
// equals the NumPy one bit for bit.
//
// The walk is line_of_sight.c's, with two savings that keep its result exact:
// - Per viewer, only the trunks that can come within the clearance of a line of sight are kept.
//   Every sample lies in the convex hull of the viewer and the targets, so horizontally within
//   `reach` (the furthest target) of the viewer; a trunk whose axis lies further than
//   reach + radius + clearance (+ a margin far above rounding) from the viewer is at least the
//   clearance away from every sample, and leaving it out of the minimum changes no comparison
//   with the clearance.
// - The distance to a union of capsules and a half-space is 1-Lipschitz, so a looked-up point q
//   proves every x with sdf(q) - clearance > |x - q| + slack clear (the slack, 1e-9 m, covers the
//   rounding of the lookups, far below any clearance that matters). Samples are visited from the
//   far end of each line, as in line_of_sight.c, so most are proven by an earlier lookup.
// A sample that is looked up is compared with the clearance as segment_is_free does (NaN counts
// as blocked), so the point equals the NumPy expression's. Viewers are split over POSIX threads;
// the caller (ctypes) releases the Python GIL.

#include <math.h>
#include <stddef.h>
#include <stdlib.h>

#include "path_point.h"
#include "thread_split.h"

#define PROOF_SLACK 1e-9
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
  double point[3];
  double value;
  int known;
} Lookup;

typedef struct {
  const double* xy;
  const double* radius;
  const int* kept;
  int nkept;
} Trunks;

static int proves_clear(const TrunkSightJob* job, const Lookup* lookup, const double x[3]) {
  if (!lookup->known) {
    return 0;
  }
  const double dx = x[0] - lookup->point[0];
  const double dy = x[1] - lookup->point[1];
  const double dz = x[2] - lookup->point[2];
  return lookup->value - job->clearance > sqrt(dx * dx + dy * dy + dz * dz) + PROOF_SLACK;
}

static int line_is_free(const TrunkSightJob* job, const Trunks* trunks, const double start[3],
                        const double end[3], const Lookup* viewer, Lookup* by_sample) {
  const int nsample = job->nsample;
  const double delta[3] = {end[0] - start[0], end[1] - start[1], end[2] - start[2]};
  Lookup on_line = {{0.0, 0.0, 0.0}, 0.0, 0};
  for (int j = nsample; j >= 1; j--) {
    const double u = (double)j / (double)nsample;
    const double sample[3] = {start[0] + u * delta[0], start[1] + u * delta[1],
                              start[2] + u * delta[2]};
    if (proves_clear(job, &by_sample[j], sample) || proves_clear(job, &on_line, sample) ||
        proves_clear(job, viewer, sample)) {
      continue;
    }
    const double value = trunk_distance(trunks->xy, trunks->radius, trunks->kept, trunks->nkept,
                                        job->height, sample);
    if (!(value >= job->clearance)) {
      return 0;
    }
    Lookup lookup = {{sample[0], sample[1], sample[2]}, value, 1};
    by_sample[j] = lookup;
    on_line = lookup;
  }
  return 1;
}

static void* trunk_sight_of_job(void* arg) {
  const TrunkSightJob* job = (const TrunkSightJob*)arg;
  Lookup* by_sample = malloc(sizeof(Lookup) * (size_t)(job->nsample + 1));
  double* targets = malloc(sizeof(double) * 3 * (size_t)job->ntarget);
  int* kept = malloc(sizeof(int) * (size_t)(job->mtrunk > 0 ? job->mtrunk : 1));
  if (by_sample == NULL || targets == NULL || kept == NULL) {
    free(by_sample);
    free(targets);
    free(kept);
    return (void*)1;
  }
  for (ptrdiff_t i = job->begin; i < job->end; i++) {
    const double* start = job->viewers + 3 * i;
    const int track = job->track_id[i];
    const double path_length = job->cum_len[(ptrdiff_t)(job->nseg + 1) * track + job->nseg];
    double reach_sq = 0.0;
    for (int k = 0; k < job->ntarget; k++) {
      const double s = mjq_clip(job->arclength[i] + job->step * (double)k, 0.0, path_length);
      double* target = targets + 3 * k;
      mjq_path_point(job->seg_start, job->seg_vec, job->seg_len, job->cum_len, job->nseg, track,
                     s, target);
      const double dx = target[0] - start[0], dy = target[1] - start[1];
      const double d_sq = dx * dx + dy * dy;
      reach_sq = d_sq > reach_sq ? d_sq : reach_sq;
    }
    const double reach = sqrt(reach_sq);
    Trunks trunks = {job->trunk_xy + 2 * (ptrdiff_t)job->mtrunk * track,
                     job->radius + (ptrdiff_t)job->mtrunk * track, kept, 0};
    for (int m = 0; m < job->mtrunk; m++) {
      const double dx = start[0] - trunks.xy[2 * m], dy = start[1] - trunks.xy[2 * m + 1];
      const double far = sqrt(dx * dx + dy * dy) - trunks.radius[m] - reach;
      // NaN (a non-finite viewer) keeps the trunk: nothing is proved then.
      if (!(far >= job->clearance + CULL_MARGIN)) {
        kept[trunks.nkept++] = m;
      }
    }
    for (int j = 0; j <= job->nsample; j++) {
      by_sample[j].known = 0;
    }
    Lookup viewer = {{start[0], start[1], start[2]},
                     trunk_distance(trunks.xy, trunks.radius, kept, trunks.nkept, job->height,
                                    start),
                     1};
    int last = job->ntarget - 1;
    for (int k = 1; k < job->ntarget; k++) {
      if (!line_is_free(job, &trunks, start, targets + 3 * k, &viewer, by_sample)) {
        last = k - 1;
        break;
      }
    }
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
