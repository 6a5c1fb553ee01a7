// Depth rays against the static geoms of a MuJoCo scene, for many environments at once.
//
// mj_ray tests every geom of the model for every ray; in the forest scene that is 148 geoms x 144
// rays per environment and control step. The obstacles never move, so their world poses and
// bounds can be computed once. Per environment, a geom stays a candidate only if its bounding
// sphere reaches within the ray range of the origin and overlaps the cone that holds all of that
// environment's rays; per ray, a candidate is intersected only if the ray's image on a plane
// across the cone falls in the image rectangle of the geom's world bounding box (a few compares)
// and the ray segment [0, range] meets that box; an upright capsule or cylinder (the forests'
// trunks) only if the ray's horizontal line passes within its radius of the axis (one line, no
// image rectangle to build). Candidates are intersected with MuJoCo's own functions
// (mju_rayGeom, mj_rayMesh, mj_rayHfield), and the nearest hit is kept with mj_ray's rule, so a
// distance within the range equals mj_ray's bit for bit. A ray whose mj_ray hit lies beyond the
// range, or that hits nothing, reports -1 and geom -1 (the task treats both as "max range").
//
// The bounds are conservative (a margin pads them), so culling never drops a geom that a ray
// hits within the range. Environments are split over POSIX threads; the caller (ctypes) releases
// the Python GIL for the whole call.

#include <math.h>
#include <stdlib.h>

#include <mujoco/mujoco.h>

#include "thread_split.h"
#include "upright_line.h"

// Padding of bounding spheres and boxes (m) and of the ray cone (radians): far above the
// rounding error of the intersection arithmetic, far below any obstacle size.
#define BOUND_MARGIN 1e-6
#define PI 3.14159265358979323846

typedef struct {
  const mjModel* m;
  const mjData* d;          // static scene: geom_xpos / geom_xmat of the geoms below
  int ngeom;                // number of geoms that rays may hit
  const int* geom_id;       // (ngeom,) their ids in the model
  const double* center;     // (ngeom, 3) bounding sphere centres, world, m
  const double* radius;     // (ngeom,) bounding sphere radii, m; INFINITY: never culled
  const double* box_lo;     // (ngeom, 3) world bounding box, m
  const double* box_hi;     // (ngeom, 3)
  const double* upright;    // (ngeom, 3) axis x, y and radius (m) of an upright capsule or
                            // cylinder; radius < 0: any other geom (upright_line.h)
  int nenv;
  int nray;
  const double* origin;     // (nenv, 3) ray origins, world, m
  const double* direction;  // (nenv, nray, 3) world, or (nray, 3) body frame if rotation
  const double* rotation;   // (nenv, 3, 3) body to world, or NULL: directions are world
  double range;             // maximum distance reported, m
  double* dist;             // (nenv, nray) output: distance or -1
  int* hit_geom;            // (nenv, nray) output: geom id or -1; may be NULL
  int env_begin;            // this thread's environments: [env_begin, env_end)
  int env_end;
} RayJob;

// Distance along dir to geom id (MuJoCo's per-type intersection, as mj_ray calls it), or -1.
static double ray_geom(const mjModel* m, const mjData* d, int id, const double o[3],
                       const double dir[3]) {
  int type = m->geom_type[id];
  if (type == mjGEOM_MESH) {
    return mj_rayMesh(m, d, id, o, dir, NULL);
  }
  if (type == mjGEOM_HFIELD) {
    return mj_rayHfield(m, d, id, o, dir, NULL);
  }
  return mju_rayGeom(d->geom_xpos + 3 * id, d->geom_xmat + 9 * id, m->geom_size + 3 * id, o, dir,
                     type, NULL);
}

// The cone around the mean ray direction that holds every ray of one environment.
typedef struct {
  double axis[3];    // unit axis
  double min_cos;    // smallest cosine between a ray and the axis
  double half_angle; // radians, padded; PI: no usable cone (no culling by direction)
  double cos_half;   // cos and sin of half_angle + BOUND_MARGIN (see environment_candidates)
  double sin_half;
  double reach;      // m: a hit within the range lies this close to the origin
} RayCone;

static RayCone ray_cone(const RayJob* job, const double* dirs) {
  RayCone cone = {.axis = {0.0, 0.0, 0.0}, .min_cos = -1.0, .half_angle = PI, .cos_half = -1.0,
                  .sin_half = 0.0, .reach = 0.0};
  double max_norm = 0.0;
  for (int r = 0; r < job->nray; r++) {
    const double* v = dirs + 3 * r;
    cone.axis[0] += v[0];
    cone.axis[1] += v[1];
    cone.axis[2] += v[2];
    double norm = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    max_norm = norm > max_norm ? norm : max_norm;
  }
  // A hit at ray parameter t <= range lies within range * |dir| of the origin.
  cone.reach = job->range * max_norm + BOUND_MARGIN;
  double axis_norm = sqrt(cone.axis[0] * cone.axis[0] + cone.axis[1] * cone.axis[1] +
                          cone.axis[2] * cone.axis[2]);
  if (!(axis_norm > 0.0)) {  // rays in opposite directions (or NaN): no cone
    return cone;
  }
  for (int k = 0; k < 3; k++) {
    cone.axis[k] /= axis_norm;
  }
  double min_cos = 1.0;
  for (int r = 0; r < job->nray; r++) {
    const double* v = dirs + 3 * r;
    double norm = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    double c = norm > 0.0 ? (cone.axis[0] * v[0] + cone.axis[1] * v[1] + cone.axis[2] * v[2]) / norm
                          : -1.0;
    min_cos = c < min_cos ? c : min_cos;
  }
  cone.min_cos = min_cos;
  cone.half_angle = acos(fmax(-1.0, fmin(1.0, min_cos))) + BOUND_MARGIN;
  cone.cos_half = cos(cone.half_angle + BOUND_MARGIN);
  cone.sin_half = sin(cone.half_angle + BOUND_MARGIN);
  return cone;
}

// Indices (into the job's geom list) of the geoms whose bounding sphere reaches within range of
// the origin and overlaps the rays' cone: the only ones this environment's rays may hit.
static int environment_candidates(const RayJob* job, const double o[3], const RayCone* cone,
                                  int* candidate) {
  int count = 0;
  for (int g = 0; g < job->ngeom; g++) {
    double radius = job->radius[g];
    if (isinf(radius)) {
      candidate[count++] = g;
      continue;
    }
    const double* c = job->center + 3 * g;
    double v[3] = {c[0] - o[0], c[1] - o[1], c[2] - o[2]};
    double distance_sq = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
    double limit = cone->reach + radius;
    if (distance_sq > limit * limit) {  // farther than range + radius (the sqrt spared)
      continue;
    }
    double distance = sqrt(distance_sq);
    if (distance > radius && cone->half_angle < PI) {
      // The sphere seen from the origin spans beta = asin(radius / distance) around v; it
      // misses the cone where the angle of v from the axis exceeds half_angle + beta (padded).
      const double* a = cone->axis;
      double cos_v = (a[0] * v[0] + a[1] * v[1] + a[2] * v[2]) / distance;
      double sin_beta = radius / distance;
      if (cone->half_angle < 0.5 * PI) {
        // Both angles below pi / 2, so their sum below pi, where cos falls: compare cosines,
        // cos(half + beta) = cos(half) cos(beta) - sin(half) sin(beta), no inverse trig.
        double cos_beta = sqrt(1.0 - sin_beta * sin_beta);
        if (cos_v < cone->cos_half * cos_beta - cone->sin_half * sin_beta - BOUND_MARGIN) {
          continue;
        }
      } else {
        double angle_v = acos(fmax(-1.0, fmin(1.0, cos_v)));
        if (angle_v > cone->half_angle + asin(sin_beta) + BOUND_MARGIN) {
          continue;
        }
      }
    }
    candidate[count++] = g;
  }
  return count;
}

// Two unit vectors u, w that complete the unit axis a to an orthonormal frame.
static void complete_frame(const double a[3], double u[3], double w[3]) {
  // Cross with the coordinate axis least aligned with a (well conditioned).
  int k = fabs(a[0]) <= fabs(a[1]) ? (fabs(a[0]) <= fabs(a[2]) ? 0 : 2)
                                   : (fabs(a[1]) <= fabs(a[2]) ? 1 : 2);
  double e[3] = {0.0, 0.0, 0.0};
  e[k] = 1.0;
  u[0] = a[1] * e[2] - a[2] * e[1];
  u[1] = a[2] * e[0] - a[0] * e[2];
  u[2] = a[0] * e[1] - a[1] * e[0];
  double norm = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
  u[0] /= norm;
  u[1] /= norm;
  u[2] /= norm;
  w[0] = a[1] * u[2] - a[2] * u[1];
  w[1] = a[2] * u[0] - a[0] * u[2];
  w[2] = a[0] * u[1] - a[1] * u[0];
}

// Image of the box [lo, hi] on the plane one unit from o along a (coordinates along u, w), as a
// rectangle (x0, x1, y0, y1) that holds the image of every point of the box. A ray from o meets
// the box only where its own image lies in it. Returns 0 (no rectangle) when a corner of the
// box is not strictly in front of o along a: then the image is unbounded.
static int box_image(const double o[3], const double a[3], const double u[3], const double w[3],
                     const double lo[3], const double hi[3], double rect[4]) {
  double x0 = INFINITY, x1 = -INFINITY, y0 = INFINITY, y1 = -INFINITY;
  for (int corner = 0; corner < 8; corner++) {
    double v[3] = {(corner & 1 ? hi[0] : lo[0]) - o[0], (corner & 2 ? hi[1] : lo[1]) - o[1],
                   (corner & 4 ? hi[2] : lo[2]) - o[2]};
    double depth = a[0] * v[0] + a[1] * v[1] + a[2] * v[2];
    double size = fabs(v[0]) + fabs(v[1]) + fabs(v[2]);
    if (!(depth > 1e-6 * size)) {  // also rejects infinite boxes (NaN) and NaN origins
      return 0;
    }
    double x = (u[0] * v[0] + u[1] * v[1] + u[2] * v[2]) / depth;
    double y = (w[0] * v[0] + w[1] * v[1] + w[2] * v[2]) / depth;
    x0 = x < x0 ? x : x0;
    x1 = x > x1 ? x : x1;
    y0 = y < y0 ? y : y0;
    y1 = y > y1 ? y : y1;
  }
  // Pad for rounding in these ratios and in the rays' own image coordinates.
  double pad_x = BOUND_MARGIN * (1.0 + fabs(x0) + fabs(x1));
  double pad_y = BOUND_MARGIN * (1.0 + fabs(y0) + fabs(y1));
  rect[0] = x0 - pad_x;
  rect[1] = x1 + pad_x;
  rect[2] = y0 - pad_y;
  rect[3] = y1 + pad_y;
  return 1;
}

// Per-ray buffers of one thread.
typedef struct {
  double* world;    // (nray, 3) world directions of the current environment (if rotated)
  double* inv;      // (3, nray) 1 / direction, components apart (vectorizable loops)
  double* image;    // (2, nray) image coordinates of the directions (see box_image)
  double* best;     // (nray,) nearest distance so far, -1: none
  int* best_geom;   // (nray,)
  double* zeros;    // (nray,) image coordinates for boxes without an image rectangle
  int* candidate;   // (ngeom,)
} RayBuffers;

// mj_ray's rule for ray r's hit x of geom id (x < 0: none): the nearest non-negative distance
// wins; geoms come in increasing id order, so a tie keeps the lower id.
static inline void keep_nearest(RayBuffers* buf, int r, double x, int id) {
  if (x >= 0 && (x < buf->best[r] || buf->best[r] < 0)) {
    buf->best[r] = x;
    buf->best_geom[r] = id;
  }
}

// Whether the segment o + t dir, t in [0, tmax], meets the box (slab test), from the box
// corners relative to the origin (lo_o = lo - o, hi_o = hi - o) and 1 / dir. A zero direction
// component was replaced by a tiny one (see cast_environment), so no 0 * inf arises; NaN input
// gives "no".
static inline int slab_hit(const double lo_o[3], const double hi_o[3], double ix, double iy,
                           double iz, double tmax) {
  double x1 = lo_o[0] * ix, x2 = hi_o[0] * ix;
  double y1 = lo_o[1] * iy, y2 = hi_o[1] * iy;
  double z1 = lo_o[2] * iz, z2 = hi_o[2] * iz;
  double near_x = x1 < x2 ? x1 : x2, far_x = x1 < x2 ? x2 : x1;
  double near_y = y1 < y2 ? y1 : y2, far_y = y1 < y2 ? y2 : y1;
  double near_z = z1 < z2 ? z1 : z2, far_z = z1 < z2 ? z2 : z1;
  double t_near = near_x > near_y ? near_x : near_y;
  t_near = t_near > near_z ? t_near : near_z;
  t_near = t_near > 0.0 ? t_near : 0.0;
  double t_far = far_x < far_y ? far_x : far_y;
  t_far = t_far < far_z ? t_far : far_z;
  t_far = t_far < tmax ? t_far : tmax;
  return t_near <= t_far;
}

static void cast_environment(const RayJob* job, int e, RayBuffers* buf) {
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
  for (int r = 0; r < nray; r++) {
    for (int k = 0; k < 3; k++) {
      // A ray parallel to a slab gets a tiny component instead of 0: its slab interval is then
      // all of t (origin inside) or lies astronomically far (origin outside), as it should.
      double v = dirs[3 * r + k];
      buf->inv[k * nray + r] = 1.0 / (v != 0.0 ? v : 1e-300);
    }
    buf->best[r] = -1.0;
    buf->best_geom[r] = -1;
  }
  RayCone cone = ray_cone(job, dirs);
  int ncandidate = environment_candidates(job, o, &cone, buf->candidate);

  // Image coordinates need every ray well in front of o along the axis (within ~78 degrees).
  int use_images = cone.min_cos > 0.2;
  double u[3] = {0.0, 0.0, 0.0}, w[3] = {0.0, 0.0, 0.0};
  if (use_images) {
    complete_frame(cone.axis, u, w);
    const double* a = cone.axis;
    for (int r = 0; r < nray; r++) {
      const double* v = dirs + 3 * r;
      double inv_depth = 1.0 / (a[0] * v[0] + a[1] * v[1] + a[2] * v[2]);
      buf->image[r] = (u[0] * v[0] + u[1] * v[1] + u[2] * v[2]) * inv_depth;
      buf->image[nray + r] = (w[0] * v[0] + w[1] * v[1] + w[2] * v[2]) * inv_depth;
    }
  }

  const double tmax = job->range + BOUND_MARGIN;
  // Geoms in increasing id order, so ties between geoms go to the lower id, as in mj_ray.
  for (int k = 0; k < ncandidate; k++) {
    int g = buf->candidate[k];
    const int id = job->geom_id[g];
    const double* up = job->upright + 3 * g;
    if (up[2] >= 0.0) {
      // An upright capsule or cylinder (the forests' trunks): the ray's horizontal line against
      // its axis (upright_line.h) instead of an image rectangle of eight corners and slab tests.
      const double q[2] = {o[0] - up[0], o[1] - up[1]};
      // The slack, 1e-9 of the squared offset, is far above the rounding of the test.
      const double reach = up[2] + BOUND_MARGIN;
      const double reach_sq = reach * reach + 1e-9 * (q[0] * q[0] + q[1] * q[1]);
      for (int r = 0; r < nray; r++) {
        if (!upright_line_misses(q, dirs + 3 * r, reach_sq)) {
          keep_nearest(buf, r, ray_geom(job->m, job->d, id, o, dirs + 3 * r), id);
        }
      }
      continue;
    }
    const double* lo = job->box_lo + 3 * g;
    const double* hi = job->box_hi + 3 * g;
    const double lo_o[3] = {lo[0] - o[0], lo[1] - o[1], lo[2] - o[2]};
    const double hi_o[3] = {hi[0] - o[0], hi[1] - o[1], hi[2] - o[2]};
    // Without an image rectangle, every ray goes to the slab test.
    double rect[4] = {-INFINITY, INFINITY, -INFINITY, INFINITY};
    const double* image_x = buf->zeros;
    const double* image_y = buf->zeros;
    if (use_images && box_image(o, cone.axis, u, w, lo, hi, rect)) {
      image_x = buf->image;
      image_y = buf->image + nray;
    }
    for (int r = 0; r < nray; r++) {
      // Most rays fail the image test, in runs along the grid: the branches predict well.
      if (image_x[r] < rect[0] || image_x[r] > rect[1] || image_y[r] < rect[2] ||
          image_y[r] > rect[3] ||
          !slab_hit(lo_o, hi_o, buf->inv[r], buf->inv[nray + r], buf->inv[2 * nray + r], tmax)) {
        continue;
      }
      keep_nearest(buf, r, ray_geom(job->m, job->d, id, o, dirs + 3 * r), id);
    }
  }
  for (int r = 0; r < nray; r++) {
    int beyond = buf->best[r] > job->range;
    size_t out = (size_t)nray * e + r;
    job->dist[out] = beyond ? -1.0 : buf->best[r];
    if (job->hit_geom) {
      job->hit_geom[out] = beyond ? -1 : buf->best_geom[r];
    }
  }
}

static void* cast_environments(void* arg) {
  const RayJob* job = (const RayJob*)arg;
  size_t nray = job->nray > 0 ? (size_t)job->nray : 1;
  size_t ngeom = job->ngeom > 0 ? (size_t)job->ngeom : 1;
  RayBuffers buf = {malloc(sizeof(double) * 3 * nray), malloc(sizeof(double) * 3 * nray),
                    malloc(sizeof(double) * 2 * nray), malloc(sizeof(double) * nray),
                    malloc(sizeof(int) * nray), calloc(nray, sizeof(double)),
                    malloc(sizeof(int) * ngeom)};
  int ok = buf.world && buf.inv && buf.image && buf.best && buf.best_geom && buf.zeros &&
           buf.candidate;
  if (ok) {
    for (int e = job->env_begin; e < job->env_end; e++) {
      cast_environment(job, e, &buf);
    }
  }
  free(buf.world);
  free(buf.inv);
  free(buf.image);
  free(buf.best);
  free(buf.best_geom);
  free(buf.zeros);
  free(buf.candidate);
  return ok ? NULL : (void*)1;
}

// Cast nray rays per environment for nenv environments over nthread threads (>= 1).
// direction: (nenv, nray, 3) world if rotation is NULL, else (nray, 3) in the body frame, turned
// by each environment's rotation (nenv, 3, 3). Returns 0 on success, nonzero if a thread could
// not be started or memory ran out.
int mjq_cast_static_rays(const mjModel* m, const mjData* d, int ngeom, const int* geom_id,
                         const double* center, const double* radius, const double* box_lo,
                         const double* box_hi, const double* upright, int nenv, int nray,
                         const double* origin, const double* direction, const double* rotation, double range,
                         double* dist, int* hit_geom, int nthread) {
  if (nthread < 1) {
    nthread = 1;
  }
  if (nthread > nenv) {
    nthread = nenv > 0 ? nenv : 1;
  }
  RayJob jobs[MJQ_MAX_THREADS];
  if (nthread > MJQ_MAX_THREADS) {
    nthread = MJQ_MAX_THREADS;
  }
  RayJob base = {m, d, ngeom, geom_id, center, radius, box_lo, box_hi, upright, nenv, nray,
                 origin, direction, rotation, range, dist, hit_geom, 0, 0};
  for (int t = 0; t < nthread; t++) {
    jobs[t] = base;
    jobs[t].env_begin = (int)((long long)nenv * t / nthread);
    jobs[t].env_end = (int)((long long)nenv * (t + 1) / nthread);
  }
  return mjq_run_jobs(cast_environments, jobs, sizeof(RayJob), nthread);
}
