// Depth rays against each environment's own trunks and the ground, for many environments at
// once: the compiled counterpart of mjquad/backends/trunk_rays.py (MjQuad-ForestRandom-v0).
//
// A trunk is a vertical capsule whose axis runs from z = 0 to `height`; the ground the plane
// z = 0, hit from above. The intersections are MuJoCo's (engine_ray.c), written out exactly as
// trunk_rays.py computes them (the side between the axis ends, then the outer half of the top
// cap sphere, the quadratics solved about the closest approach), in double and without FMA
// contraction, so that a distance equals the NumPy one bit for bit on the same world directions.
//
// Two cullings leave the result unchanged:
// - A trunk whose surface lies horizontally further than the range from the origin cannot be hit
//   within it (every hit point lies within the radius of the axis, horizontally, and within the
//   ray parameter of the origin for unit directions); trunk_rays.py drops the same ones.
// - Per ray and trunk, the exact test runs only where the ray's horizontal line passes within
//   the radius of the axis: squared, cross^2 <= a (r^2 + slack) with cross the 2-D cross product
//   of the origin's offset and the direction, a = |v_xy|^2. The top cap's sphere lies within the
//   radius of the axis as well, and the distance of a line to a point does not grow when both
//   are projected on the ground plane, so a ray failing the test misses both the side and the
//   cap. The slack, 1e-9 of the squared offset, is far above the rounding of the exact test.
// Environments are split over POSIX threads; the caller (ctypes) releases the Python GIL.

#include <math.h>
#include <stddef.h>
#include <stdlib.h>

#include "thread_split.h"
#include "upright_line.h"

#define MIN_VALUE 1e-15      // mjMINVAL, as ray_geometry.MIN_VALUE
#define BOUND_MARGIN 1e-3    // as ray_geometry.BOUND_MARGIN_M
#define REJECT_SLACK 1e-9

typedef struct {
  const double* trunk_xy;   // (ntrack, mtrunk, 2) axis positions, m
  const double* radius;     // (ntrack, mtrunk) m
  int mtrunk;
  double height;            // top of every axis, m
  const int* track_id;      // (nenv) each environment's track
  int nray;
  const double* origin;     // (nenv, 3) world, m
  const double* direction;  // (nenv, nray, 3) world, or (nray, 3) body frame if rotation
  const double* rotation;   // (nenv, 3, 3) body to world, or NULL
  double range;             // m: hits beyond read -1
  double* dist;             // (nenv, nray) output
  int env_begin;
  int env_end;
} TrunkRayJob;

// Both roots of |offset + t vec| = radius (2 or 3 components), INFINITY where MuJoCo's
// determinant test fails: trunk_rays._roots, term for term.
static inline void roots(const double* q, const double* v, int n, double radius, double* t0,
                         double* t1) {
  double vec_sq = 0.0, dot = 0.0;
  for (int k = 0; k < n; k++) {
    vec_sq += v[k] * v[k];
  }
  const double a_safe = vec_sq > 0 ? vec_sq : 1.0;
  for (int k = 0; k < n; k++) {
    dot += q[k] * v[k];
  }
  const double t_closest = -dot / a_safe;
  double closest_sq = 0.0;
  for (int k = 0; k < n; k++) {
    const double c = q[k] + t_closest * v[k];
    closest_sq += c * c;
  }
  const double half_chord_sq = radius * radius - closest_sq;
  if (!(vec_sq * half_chord_sq >= MIN_VALUE)) {
    *t0 = INFINITY;
    *t1 = INFINITY;
    return;
  }
  const double half_chord_t = sqrt((half_chord_sq > 0.0 ? half_chord_sq : 0.0) / a_safe);
  *t0 = t_closest - half_chord_t;
  *t1 = t_closest + half_chord_t;
}

// trunk_rays._trunk_hits for one ray and one trunk: q (2) the origin minus the axis point, oz
// the origin's height, v (3) the direction. INFINITY: no hit.
static double trunk_hit(const double q[2], double oz, const double v[3], double radius,
                        double height) {
  double side0, side1;
  roots(q, v, 2, radius, &side0, &side1);
  const double side = side0 >= 0 ? side0 : (side1 >= 0 ? side1 : INFINITY);
  const double side_z = oz + side * v[2];
  double best = (side_z >= 0.0 && side_z <= height) ? side : INFINITY;
  const double cap_q[3] = {q[0], q[1], oz - height};
  double cap[2];
  roots(cap_q, v, 3, radius, &cap[0], &cap[1]);
  for (int i = 0; i < 2; i++) {
    const double root = cap[i];
    if (root >= 0 && oz + root * v[2] >= height && root < best) {
      best = root;
    }
  }
  return best;
}

static void cast_environment(const TrunkRayJob* job, int e, double* world, double* best) {
  const int nray = job->nray;
  const double* o = job->origin + 3 * e;
  const double* dirs = job->direction + 3 * (size_t)nray * e;
  if (job->rotation) {
    const double* rot = job->rotation + 9 * e;
    for (int r = 0; r < nray; r++) {
      const double* b = job->direction + 3 * r;
      for (int i = 0; i < 3; i++) {
        world[3 * r + i] = rot[3 * i] * b[0] + rot[3 * i + 1] * b[1] + rot[3 * i + 2] * b[2];
      }
    }
    dirs = world;
  }
  for (int r = 0; r < nray; r++) {  // ray_geometry.ray_plane for the unbounded ground
    const double vz = dirs[3 * r + 2];
    const int toward_front = vz <= -MIN_VALUE;
    const double t = -o[2] / (toward_front ? vz : -1.0);
    best[r] = (toward_front && t >= 0) ? t : INFINITY;
  }
  const int track = job->track_id[e];
  const double* xy = job->trunk_xy + 2 * (ptrdiff_t)job->mtrunk * track;
  const double* radius = job->radius + (ptrdiff_t)job->mtrunk * track;
  for (int m = 0; m < job->mtrunk; m++) {
    const double q[2] = {o[0] - xy[2 * m], o[1] - xy[2 * m + 1]};
    const double r = radius[m];
    const double gap = sqrt(q[0] * q[0] + q[1] * q[1]) - r - BOUND_MARGIN;
    if (gap > job->range) {
      continue;
    }
    const double cap_z = o[2] - job->height;
    const double slack = REJECT_SLACK * (q[0] * q[0] + q[1] * q[1] + cap_z * cap_z);
    const double reach_sq = r * r + slack;
    for (int k = 0; k < nray; k++) {
      const double* v = dirs + 3 * k;
      if (upright_line_misses(q, v, reach_sq)) {
        continue;
      }
      const double hit = trunk_hit(q, o[2], v, r, job->height);
      best[k] = hit < best[k] ? hit : best[k];
    }
  }
  double* out = job->dist + (size_t)nray * e;
  for (int k = 0; k < nray; k++) {
    out[k] = best[k] <= job->range ? best[k] : -1.0;
  }
}

static void* cast_environments(void* arg) {
  const TrunkRayJob* job = (const TrunkRayJob*)arg;
  size_t nray = job->nray > 0 ? (size_t)job->nray : 1;
  double* world = malloc(sizeof(double) * 3 * nray);
  double* best = malloc(sizeof(double) * nray);
  int ok = world && best;
  if (ok) {
    for (int e = job->env_begin; e < job->env_end; e++) {
      cast_environment(job, e, world, best);
    }
  }
  free(world);
  free(best);
  return ok ? NULL : (void*)1;
}

// Cast nray rays per environment for nenv environments over nthread threads (>= 1) against the
// trunks of each environment's track (trunk_xy (ntrack, mtrunk, 2), radius (ntrack, mtrunk),
// axes from z = 0 to height) and the ground. direction: (nenv, nray, 3) world if rotation is
// NULL, else (nray, 3) body frame turned by each environment's rotation (nenv, 3, 3). Writes
// dist (nenv, nray): the distance of the first hit, or -1 beyond range or for no hit. Returns 0,
// or nonzero if memory ran out.
int mjq_cast_trunk_rays(const double* trunk_xy, const double* radius, int mtrunk, double height,
                        const int* track_id, int nenv, int nray, const double* origin,
                        const double* direction, const double* rotation, double range,
                        double* dist, int nthread) {
  if (nthread > nenv) {
    nthread = nenv;
  }
  nthread = nthread < 1 ? 1 : (nthread > MJQ_MAX_THREADS ? MJQ_MAX_THREADS : nthread);
  TrunkRayJob jobs[MJQ_MAX_THREADS];
  for (int t = 0; t < nthread; t++) {
    jobs[t] = (TrunkRayJob){trunk_xy, radius, mtrunk, height, track_id, nray, origin, direction,
                            rotation, range, dist, (int)((long long)nenv * t / nthread),
                            (int)((long long)nenv * (t + 1) / nthread)};
  }
  return mjq_run_jobs(cast_environments, jobs, sizeof(TrunkRayJob), nthread);
}
