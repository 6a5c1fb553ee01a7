// Depth rays against each environment's own obstacles of any pose, the ground and the ceiling,
// for many environments at once: the compiled counterpart of mjquad/backends/obstacle_rays.py
// (MjQuad-MixedRandom). Capsules with an arbitrary axis are hit as MuJoCo's ray_capsule (the
// side between the flat ends, in the capsule's frame, then the outer half of each end sphere),
// boxes turned about z by the slab method in their yaw frame (from inside: where the ray leaves),
// the ground z = 0 from above and the ceiling from below; every step is written as
// obstacle_rays.py computes it (in double, without FMA contraction), so that a distance equals
// the NumPy one bit for bit on the same world directions.
//
// Culling leaves the result unchanged:
// - An obstacle whose distance from the origin exceeds the range (less a margin) cannot be hit
//   within it; obstacle_rays.py drops the same ones.
// - Per ray and capsule, the exact test runs only where the ray's line passes within the radius
//   of the capsule's axis line (|offset . (u x v)| <= r |u x v|, squared, with a slack of 1e-9 of
//   the squared offset, far above the rounding of the exact test): both end spheres are centred
//   on that line. Per ray and box, only where the line passes within the box's bounding sphere.
// Environments are split over POSIX threads; the caller (ctypes) releases the Python GIL.

#include <math.h>
#include <stddef.h>
#include <stdlib.h>

#include "obstacle_distance.h"
#include "thread_split.h"

#define MIN_VALUE 1e-15      // mjMINVAL, as ray_geometry.MIN_VALUE
#define BOUND_MARGIN 1e-3    // as ray_geometry.BOUND_MARGIN_M
#define REJECT_SLACK 1e-9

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
  const int* track_id;      // (nenv)
  int nray;
  const double* origin;     // (nenv, 3)
  const double* direction;  // (nenv, nray, 3) world, or (nray, 3) body frame if rotation
  const double* rotation;   // (nenv, 3, 3) or NULL
  double range;
  double* dist;             // (nenv, nray) output
  int env_begin;
  int env_end;
} ObstacleRayJob;

// trunk_rays._roots for 3 components (the same function as in trunk_rays.c).
static inline void roots3(const double q[3], const double v[3], double radius, double* t0,
                          double* t1) {
  const double vec_sq = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
  const double a_safe = vec_sq > 0 ? vec_sq : 1.0;
  const double t_closest = -(q[0] * v[0] + q[1] * v[1] + q[2] * v[2]) / a_safe;
  const double c0 = q[0] + t_closest * v[0], c1 = q[1] + t_closest * v[1];
  const double c2 = q[2] + t_closest * v[2];
  const double half_chord_sq = radius * radius - (c0 * c0 + c1 * c1 + c2 * c2);
  if (!(vec_sq * half_chord_sq >= MIN_VALUE)) {
    *t0 = INFINITY;
    *t1 = INFINITY;
    return;
  }
  const double half_chord_t = sqrt((half_chord_sq > 0.0 ? half_chord_sq : 0.0) / a_safe);
  *t0 = t_closest - half_chord_t;
  *t1 = t_closest + half_chord_t;
}

// What obstacle_rays._capsule_hits computes per capsule, independent of the ray.
typedef struct {
  double unit[3], offset[3], cap_end[3];
  double length, along_o, radius;
  double across_o[3];
  double slack_sq;  // r^2 plus the rejection slack
} Capsule;

static void prepare_capsule(const double o[3], const double* start, const double* end,
                            double radius, Capsule* c) {
  const double axis[3] = {end[0] - start[0], end[1] - start[1], end[2] - start[2]};
  c->length = sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]);
  const double safe = c->length > 0 ? c->length : 1.0;
  for (int k = 0; k < 3; k++) {
    c->unit[k] = axis[k] / safe;
    c->offset[k] = o[k] - start[k];
  }
  c->along_o = c->offset[0] * c->unit[0] + c->offset[1] * c->unit[1] + c->offset[2] * c->unit[2];
  for (int k = 0; k < 3; k++) {
    c->across_o[k] = c->offset[k] - c->along_o * c->unit[k];
    c->cap_end[k] = c->offset[k] - c->unit[k] * c->length;
  }
  c->radius = radius;
  const double offset_sq = c->offset[0] * c->offset[0] + c->offset[1] * c->offset[1] +
                           c->offset[2] * c->offset[2];
  c->slack_sq = radius * radius + REJECT_SLACK * offset_sq;
}

static double capsule_hit(const Capsule* c, const double v[3]) {
  const double* u = c->unit;
  const double n[3] = {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2],
                       u[0] * v[1] - u[1] * v[0]};
  const double num = c->offset[0] * n[0] + c->offset[1] * n[1] + c->offset[2] * n[2];
  if (num * num > (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]) * c->slack_sq) {
    return INFINITY;
  }
  const double along_v = v[0] * u[0] + v[1] * u[1] + v[2] * u[2];
  const double across_v[3] = {v[0] - along_v * u[0], v[1] - along_v * u[1],
                              v[2] - along_v * u[2]};
  double side0, side1;
  roots3(c->across_o, across_v, c->radius, &side0, &side1);
  const double side = side0 >= 0 ? side0 : (side1 >= 0 ? side1 : INFINITY);
  const double side_along = c->along_o + side * along_v;
  double best = (side_along >= 0.0 && side_along <= c->length) ? side : INFINITY;
  for (int at_end = 0; at_end < 2; at_end++) {
    double cap[2];
    roots3(at_end ? c->cap_end : c->offset, v, c->radius, &cap[0], &cap[1]);
    for (int i = 0; i < 2; i++) {
      const double root = cap[i];
      const double along = c->along_o + root * along_v;
      const int outer = at_end ? along >= c->length : along <= 0.0;
      if (root >= 0 && outer && root < best) {
        best = root;
      }
    }
  }
  return best;
}

// What obstacle_rays._box_hits computes per box, independent of the ray.
typedef struct {
  double cos, sin, point[3], half[3];
  double from_origin[3];  // centre - origin
  double slack_sq;        // squared bounding radius plus the rejection slack
} Box;

static void prepare_box(const double o[3], const double* centre, const double* half,
                        const double* cos_sin, Box* b) {
  b->cos = cos_sin[0];
  b->sin = cos_sin[1];
  const double dx = o[0] - centre[0], dy = o[1] - centre[1], dz = o[2] - centre[2];
  b->point[0] = b->cos * dx + b->sin * dy;
  b->point[1] = -b->sin * dx + b->cos * dy;
  b->point[2] = dz;
  double bound_sq = 0.0, centre_sq = 0.0;
  for (int k = 0; k < 3; k++) {
    b->half[k] = half[k];
    b->from_origin[k] = centre[k] - o[k];
    bound_sq += half[k] * half[k];
    centre_sq += b->from_origin[k] * b->from_origin[k];
  }
  b->slack_sq = bound_sq * (1.0 + REJECT_SLACK) + REJECT_SLACK * centre_sq + 1e-12;
}

static double box_hit(const Box* b, const double v[3]) {
  const double* c = b->from_origin;
  const double x[3] = {c[1] * v[2] - c[2] * v[1], c[2] * v[0] - c[0] * v[2],
                       c[0] * v[1] - c[1] * v[0]};
  if (x[0] * x[0] + x[1] * x[1] + x[2] * x[2] >
      (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) * b->slack_sq) {
    return INFINITY;
  }
  const double vec[3] = {b->cos * v[0] + b->sin * v[1], -b->sin * v[0] + b->cos * v[1], v[2]};
  double enter = -INFINITY, leave = INFINITY;
  for (int k = 0; k < 3; k++) {
    const double size = b->half[k];
    const int parallel = fabs(vec[k]) <= MIN_VALUE;
    const double inverse = 1.0 / (parallel ? 1.0 : vec[k]);
    const double t_low = (-size - b->point[k]) * inverse;
    const double t_high = (size - b->point[k]) * inverse;
    const int between = fabs(b->point[k]) <= size;
    enter = mjq_np_maximum(enter, parallel ? (between ? -INFINITY : INFINITY)
                                           : mjq_np_minimum(t_low, t_high));
    leave = mjq_np_minimum(leave, parallel ? (between ? INFINITY : -INFINITY)
                                           : mjq_np_maximum(t_low, t_high));
  }
  const int hit = enter <= leave && leave >= 0;
  return hit ? (enter >= 0 ? enter : leave) : INFINITY;
}

typedef struct {
  double* world;
  double* best;
  Capsule* capsules;
  Box* boxes;
} Buffers;

static void cast_environment(const ObstacleRayJob* job, int e, Buffers* buf) {
  const int nray = job->nray;
  const double* o = job->origin + 3 * e;
  const double* dirs = job->direction + 3 * (size_t)nray * e;
  if (job->rotation) {
    const double* rot = job->rotation + 9 * e;
    for (int r = 0; r < nray; r++) {
      const double* b = job->direction + 3 * r;
      for (int i = 0; i < 3; i++) {
        buf->world[3 * r + i] = rot[3 * i] * b[0] + rot[3 * i + 1] * b[1] + rot[3 * i + 2] * b[2];
      }
    }
    dirs = buf->world;
  }
  const ptrdiff_t track = job->track_id[e];
  const double ceiling = job->ceiling[track];
  for (int r = 0; r < nray; r++) {
    const double vz = dirs[3 * r + 2];
    const int toward_ground = vz <= -MIN_VALUE;  // ray_geometry.ray_plane, unbounded
    const double t = -o[2] / (toward_ground ? vz : -1.0);
    const double ground = (toward_ground && t >= 0) ? t : INFINITY;
    const int rising = vz >= MIN_VALUE;
    const double to_ceiling = (ceiling - o[2]) / (rising ? vz : 1.0);
    const double up = (rising && to_ceiling >= 0) ? to_ceiling : INFINITY;
    buf->best[r] = ground < up ? ground : up;
  }
  int ncap = 0, nbox = 0;
  for (int k = 0; k < job->ncap; k++) {
    const ptrdiff_t i = (ptrdiff_t)job->ncap * track + k;
    const double* start = job->start + 3 * i;
    const double* end = job->end + 3 * i;
    if (mjq_capsule_distance(o, start, end, job->radius[i]) - BOUND_MARGIN > job->range) {
      continue;
    }
    prepare_capsule(o, start, end, job->radius[i], &buf->capsules[ncap++]);
  }
  for (int k = 0; k < job->nbox; k++) {
    const ptrdiff_t i = (ptrdiff_t)job->nbox * track + k;
    const double* centre = job->centre + 3 * i;
    const double* half = job->half + 3 * i;
    const double* cos_sin = job->cos_sin + 2 * i;
    if (mjq_box_distance(o, centre, half, cos_sin) - BOUND_MARGIN > job->range) {
      continue;
    }
    prepare_box(o, centre, half, cos_sin, &buf->boxes[nbox++]);
  }
  for (int r = 0; r < nray; r++) {
    const double* v = dirs + 3 * r;
    double best = buf->best[r];
    for (int k = 0; k < ncap; k++) {
      const double hit = capsule_hit(&buf->capsules[k], v);
      best = hit < best ? hit : best;
    }
    for (int k = 0; k < nbox; k++) {
      const double hit = box_hit(&buf->boxes[k], v);
      best = hit < best ? hit : best;
    }
    job->dist[(size_t)nray * e + r] = best <= job->range ? best : -1.0;
  }
}

static void* cast_environments(void* arg) {
  const ObstacleRayJob* job = (const ObstacleRayJob*)arg;
  size_t nray = job->nray > 0 ? (size_t)job->nray : 1;
  Buffers buf = {malloc(sizeof(double) * 3 * nray), malloc(sizeof(double) * nray),
                 malloc(sizeof(Capsule) * (size_t)(job->ncap > 0 ? job->ncap : 1)),
                 malloc(sizeof(Box) * (size_t)(job->nbox > 0 ? job->nbox : 1))};
  int ok = buf.world && buf.best && buf.capsules && buf.boxes;
  if (ok) {
    for (int e = job->env_begin; e < job->env_end; e++) {
      cast_environment(job, e, &buf);
    }
  }
  free(buf.world);
  free(buf.best);
  free(buf.capsules);
  free(buf.boxes);
  return ok ? NULL : (void*)1;
}

// Cast nray rays per environment for nenv environments over nthread threads against the
// obstacles of each environment's track (an ObstacleSet's arrays: capsules start, end (ntrack,
// ncap, 3), radius (ntrack, ncap); boxes centre, half (ntrack, nbox, 3), cos_sin (ntrack, nbox,
// 2); ceiling (ntrack)), the ground and the ceiling. direction, rotation, dist: as
// mjq_cast_trunk_rays. Returns 0, or nonzero if memory ran out.
int mjq_cast_obstacle_rays(const double* start, const double* end, const double* radius,
                           int ncap, const double* centre, const double* half,
                           const double* cos_sin, int nbox, const double* ceiling,
                           const int* track_id, int nenv, int nray, const double* origin,
                           const double* direction, const double* rotation, double range,
                           double* dist, int nthread) {
  if (nthread > nenv) {
    nthread = nenv;
  }
  nthread = nthread < 1 ? 1 : (nthread > MJQ_MAX_THREADS ? MJQ_MAX_THREADS : nthread);
  ObstacleRayJob jobs[MJQ_MAX_THREADS];
  for (int t = 0; t < nthread; t++) {
    jobs[t] = (ObstacleRayJob){start, end, radius, centre, half, cos_sin, ceiling, ncap, nbox,
                               track_id, nray, origin, direction, rotation, range, dist,
                               (int)((long long)nenv * t / nthread),
                               (int)((long long)nenv * (t + 1) / nthread)};
  }
  return mjq_run_jobs(cast_environments, jobs, sizeof(ObstacleRayJob), nthread);
}
