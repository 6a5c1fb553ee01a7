// The signed distance to each environment's own obstacles of any pose, and the furthest visible
// guiding-path point past them, on the CPU: the NumPy path of the task for MjQuad-MixedRandom
// (mjquad.task.mixed_obstacles.obstacles_sdf inside mjquad.track.geometry.
// furthest_visible_point). A track's world is the union of its capsules, its yaw-turned boxes,
// the ground half-space z < 0 and the ceiling half-space z > ceiling (obstacle_distance.h
// computes the primitives' distances as the NumPy code does, so a value equals it bit for bit).
//
// The walk is sight_walk.h's; per viewer only the obstacles that can come within the clearance
// of a line of sight are kept: every sample lies within `reach` (the furthest target) of the
// viewer and the distances are 1-Lipschitz, so an obstacle whose distance from the viewer
// exceeds reach + clearance (+ a margin far above rounding) is at least the clearance away from
// every sample, and leaving it out changes no comparison with the clearance. Viewers are split
// over POSIX threads; the caller (ctypes) releases the Python GIL.

#include <math.h>
#include <stddef.h>
#include <stdlib.h>

#include "obstacle_distance.h"
#include "sight_walk.h"
#include "thread_split.h"

#define CULL_MARGIN 1e-6

// The obstacle arrays of an ObstacleSet (ntrack tracks, ncap capsules and nbox boxes each).
typedef struct {
  const double* start;    // (ntrack, ncap, 3)
  const double* end;      // (ntrack, ncap, 3)
  const double* radius;   // (ntrack, ncap)
  const double* centre;   // (ntrack, nbox, 3)
  const double* half;     // (ntrack, nbox, 3)
  const double* cos_sin;  // (ntrack, nbox, 2)
  const double* ceiling;  // (ntrack)
  int ncap;
  int nbox;
} ObstacleArrays;

// One track's obstacles, or those of them listed in cap_kept / box_kept (NULL: all).
typedef struct {
  const ObstacleArrays* all;
  int track;
  const int* cap_kept;
  int ncap_kept;
  const int* box_kept;
  int nbox_kept;
} TrackWorld;

// obstacles_sdf at p: NaN wins every minimum, as np.min and np.minimum let it.
static double world_distance(const void* arg, const double p[3]) {
  const TrackWorld* w = (const TrackWorld*)arg;
  const ObstacleArrays* a = w->all;
  const ptrdiff_t t = w->track;
  double capsules = INFINITY, boxes = INFINITY;
  for (int k = 0; k < w->ncap_kept; k++) {
    const ptrdiff_t i = (ptrdiff_t)a->ncap * t + (w->cap_kept ? w->cap_kept[k] : k);
    capsules = mjq_np_minimum(capsules, mjq_capsule_distance(p, a->start + 3 * i,
                                                             a->end + 3 * i, a->radius[i]));
  }
  for (int k = 0; k < w->nbox_kept; k++) {
    const ptrdiff_t i = (ptrdiff_t)a->nbox * t + (w->box_kept ? w->box_kept[k] : k);
    boxes = mjq_np_minimum(boxes, mjq_box_distance(p, a->centre + 3 * i, a->half + 3 * i,
                                                   a->cos_sin + 2 * i));
  }
  const double planes = mjq_np_minimum(p[2], a->ceiling[t] - p[2]);
  return mjq_np_minimum(mjq_np_minimum(capsules, boxes), planes);
}

// Signed distance (nenv, npoint) of each environment's points (nenv, npoint, 3) to its track's
// obstacles, ground and ceiling.
void mjq_obstacles_sdf(const double* start, const double* end, const double* radius, int ncap,
                       const double* centre, const double* half, const double* cos_sin, int nbox,
                       const double* ceiling, const int* track_id, ptrdiff_t nenv, int npoint,
                       const double* points, double* out) {
  const ObstacleArrays all = {start, end, radius, centre, half, cos_sin, ceiling, ncap, nbox};
  for (ptrdiff_t e = 0; e < nenv; e++) {
    const TrackWorld world = {&all, track_id[e], NULL, ncap, NULL, nbox};
    for (int p = 0; p < npoint; p++) {
      const ptrdiff_t i = e * npoint + p;
      out[i] = world_distance(&world, points + 3 * i);
    }
  }
}

typedef struct {
  ObstacleArrays all;
  const int* track_id;      // (nview) each viewer's track: its obstacles and its path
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
} ObstacleSightJob;

static void* obstacle_sight_of_job(void* arg) {
  const ObstacleSightJob* job = (const ObstacleSightJob*)arg;
  const ObstacleArrays* a = &job->all;
  MjqLookup* by_sample = malloc(sizeof(MjqLookup) * (size_t)(job->nsample + 1));
  double* targets = malloc(sizeof(double) * 3 * (size_t)job->ntarget);
  int* cap_kept = malloc(sizeof(int) * (size_t)(a->ncap > 0 ? a->ncap : 1));
  int* box_kept = malloc(sizeof(int) * (size_t)(a->nbox > 0 ? a->nbox : 1));
  int ok = by_sample && targets && cap_kept && box_kept;
  for (ptrdiff_t i = job->begin; ok && i < job->end; i++) {
    const double* viewer = job->viewers + 3 * i;
    const int track = job->track_id[i];
    const double reach = mjq_place_targets(job->seg_start, job->seg_vec, job->seg_len,
                                           job->cum_len, job->nseg, track, job->arclength[i],
                                           job->step, job->ntarget, viewer, targets);
    const double keep_below = reach + job->clearance + CULL_MARGIN;
    TrackWorld world = {a, track, cap_kept, 0, box_kept, 0};
    for (int k = 0; k < a->ncap; k++) {
      const ptrdiff_t c = (ptrdiff_t)a->ncap * track + k;
      // NaN (a non-finite viewer) keeps the obstacle: nothing is proved then.
      if (!(mjq_capsule_distance(viewer, a->start + 3 * c, a->end + 3 * c, a->radius[c]) >=
            keep_below)) {
        cap_kept[world.ncap_kept++] = k;
      }
    }
    for (int k = 0; k < a->nbox; k++) {
      const ptrdiff_t b = (ptrdiff_t)a->nbox * track + k;
      if (!(mjq_box_distance(viewer, a->centre + 3 * b, a->half + 3 * b, a->cos_sin + 2 * b) >=
            keep_below)) {
        box_kept[world.nbox_kept++] = k;
      }
    }
    MjqSightWalk walk = {world_distance, &world, job->clearance, job->nsample, by_sample};
    const int last = mjq_last_visible(&walk, viewer, targets, job->ntarget);
    for (int c = 0; c < 3; c++) {
      job->out[3 * i + c] = targets[3 * last + c];
    }
  }
  free(by_sample);
  free(targets);
  free(cap_kept);
  free(box_kept);
  return ok ? NULL : (void*)1;
}

// As mjq_trunks_furthest_visible_point (trunk_sight.c), against each track's capsules, boxes,
// ground and ceiling. Returns 0, or nonzero if memory ran out.
int mjq_obstacles_furthest_visible_point(
    const double* start, const double* end, const double* radius, int ncap, const double* centre,
    const double* half, const double* cos_sin, int nbox, const double* ceiling,
    const int* track_id, const double* viewers, const double* arclength, const double* seg_start,
    const double* seg_vec, const double* seg_len, const double* cum_len, int nseg,
    ptrdiff_t nview, double step, int ntarget, int nsample, double clearance, double* out,
    int nthread) {
  if (nthread > nview) {
    nthread = (int)nview;
  }
  nthread = nthread < 1 ? 1 : (nthread > MJQ_MAX_THREADS ? MJQ_MAX_THREADS : nthread);
  const ObstacleArrays all = {start, end, radius, centre, half, cos_sin, ceiling, ncap, nbox};
  ObstacleSightJob jobs[MJQ_MAX_THREADS];
  for (int t = 0; t < nthread; t++) {
    jobs[t] = (ObstacleSightJob){all, track_id, viewers, arclength, seg_start, seg_vec, seg_len,
                                 cum_len, nseg, step, ntarget, nsample, clearance, out,
                                 nview * t / nthread, nview * (t + 1) / nthread};
  }
  return mjq_run_jobs(obstacle_sight_of_job, jobs, sizeof(ObstacleSightJob), nthread);
}
