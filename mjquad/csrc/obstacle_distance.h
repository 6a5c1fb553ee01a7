// Signed distances to the primitives of the mixed procedural worlds, computed operation for
// operation as mjquad.task.mixed_obstacles.capsule_distances and box_distances compute them (in
// double, without FMA contraction), so that a value equals the NumPy one bit for bit. Used by
// the task's SDF and line-of-sight walk (obstacle_sight.c) and by the rays' culling
// (obstacle_rays.c).
#ifndef MJQUAD_OBSTACLE_DISTANCE_H
#define MJQUAD_OBSTACLE_DISTANCE_H

#include <math.h>

// np.maximum / np.minimum: a NaN in either argument gives NaN.
static inline double mjq_np_maximum(double a, double b) {
  return (isnan(a) || a > b) ? a : b;
}

static inline double mjq_np_minimum(double a, double b) {
  return (isnan(a) || a < b) ? a : b;
}

// Capsule with axis start -> end and radius r.
static inline double mjq_capsule_distance(const double p[3], const double start[3],
                                          const double end[3], double r) {
  const double ax = end[0] - start[0], ay = end[1] - start[1], az = end[2] - start[2];
  const double dx = p[0] - start[0], dy = p[1] - start[1], dz = p[2] - start[2];
  const double length_sq = ax * ax + ay * ay + az * az;
  const double along = mjq_np_minimum(
      mjq_np_maximum((dx * ax + dy * ay + dz * az) / (length_sq > 0 ? length_sq : 1.0), 0.0),
      1.0);
  const double ox = dx - along * ax, oy = dy - along * ay, oz = dz - along * az;
  return sqrt(ox * ox + oy * oy + oz * oz) - r;
}

// Box with centre c, half sizes h and yaw cos/sin cs (its x axis is (cos, sin, 0)).
static inline double mjq_box_distance(const double p[3], const double c[3], const double h[3],
                                      const double cs[2]) {
  const double dx = p[0] - c[0], dy = p[1] - c[1], dz = p[2] - c[2];
  const double cos = cs[0], sin = cs[1];
  const double qx = fabs(cos * dx + sin * dy) - h[0];
  const double qy = fabs(-sin * dx + cos * dy) - h[1];
  const double qz = fabs(dz) - h[2];
  const double mx = mjq_np_maximum(qx, 0.0), my = mjq_np_maximum(qy, 0.0);
  const double mz = mjq_np_maximum(qz, 0.0);
  const double inside = mjq_np_minimum(mjq_np_maximum(mjq_np_maximum(qx, qy), qz), 0.0);
  return sqrt(mx * mx + my * my + mz * mz) + inside;
}

#endif  // MJQUAD_OBSTACLE_DISTANCE_H
