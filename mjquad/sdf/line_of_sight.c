// The furthest visible guiding-path point on the CPU: the NumPy path of the task's search
// (mjquad.track.geometry.furthest_visible_point with samples_ahead, segment_is_free and
// mjquad.sdf.grid.sdf_value).
//
// As array operations the search places every path sample ahead, looks the SDF up at every
// sample of every line of sight to them (17 lines x 17 samples per environment and control
// step) and then picks the first blocked line. Here the walk stops at the first blocked line, a
// line at its first blocked sample, and a sample is not looked up at all when the field's
// Lipschitz bound already proves it clear: the trilinear interpolant changes by at most
// L_a = max |v[i+1] - v[i]| / spacing per metre along axis a (inside a cell its slope along a is
// a blend of the cell's differences along a; it is continuous across cells, and clamping onto
// the grid shortens distances), so a looked-up point q proves every point x with
//   sdf(q) - clearance > sum_a L_a |x_a - q_a| + slack
// clear, the slack covering the rounding of the lookups (mjq_sdf_proof_bounds). Most samples lie
// within a few decimetres of one looked up for the previous line (or of the viewer), so in free
// space a line costs one or two lookups instead of 17.
//
// The path samples are placed, and a sample that is looked up is computed, as geometry.py
// computes them (operation for operation, in double), and looked up with mjq_sdf_trilinear
// (bit-identical to grid.py's sdf_value); a proven sample would have passed the same test. So
// the point equals the NumPy expression's exactly; build without FMA contraction
// (-ffp-contract=off) to keep it so. tests/test_cpu_speed_line_of_sight.py checks the equality.
// Viewers are split over POSIX threads; the caller (ctypes) releases the Python GIL.

#include <math.h>
#include <stddef.h>
#include <stdlib.h>

#include "path_point.h"
#include "thread_split.h"

void mjq_sdf_trilinear(const float* values, int nx, int ny, int nz, const double origin[3],
                       double spacing, const double* points, ptrdiff_t npoint, double* out);

#define MAX_THREADS MJQ_MAX_THREADS

// What the proofs need to know about a grid (4): the largest change of the trilinear interpolant
// per metre along x, y and z, and the slack (m) a proof must leave. The change per metre is the
// largest difference of neighbouring voxel values along that axis (in double: exact differences
// of floats) over spacing, padded by a relative 1e-9 against the rounding of the division. The
// slack covers the rounding of two lookups: the interpolation subtracts corner values in float
// (as NumPy subtracts float32 arrays), a relative 2^-24 of at most the largest difference, and
// blends in double; 1e-6 of the largest difference and 1e-12 of the largest value are far above
// that, and 1e-6 m far below any clearance that matters. A non-finite value makes the changes
// infinite, so that nothing is proved.
void mjq_sdf_proof_bounds(const float* values, int nx, int ny, int nz, double spacing,
                          double out[4]) {
  const ptrdiff_t stride[3] = {(ptrdiff_t)ny * nz, nz, 1};
  const int size[3] = {nx, ny, nz};
  double largest_step[3] = {0.0, 0.0, 0.0};
  double largest_value = 0.0;
  for (ptrdiff_t i = 0; i < nx; i++) {
    for (ptrdiff_t j = 0; j < ny; j++) {
      for (ptrdiff_t k = 0; k < nz; k++) {
        const ptrdiff_t index[3] = {i, j, k};
        const float* v = values + i * stride[0] + j * stride[1] + k;
        const double magnitude = fabs((double)v[0]);
        largest_value = magnitude > largest_value ? magnitude : largest_value;
        for (int a = 0; a < 3; a++) {
          if (index[a] + 1 < size[a]) {
            const double step = fabs((double)v[stride[a]] - (double)v[0]);
            if (!(step <= largest_step[a])) {
              largest_step[a] = isnan(step) ? INFINITY : step;
            }
          }
        }
      }
    }
  }
  double largest = 0.0;
  for (int a = 0; a < 3; a++) {
    out[a] = largest_step[a] / spacing * (1.0 + 1e-9);
    largest = largest_step[a] > largest ? largest_step[a] : largest;
  }
  out[3] = 1e-6 + 1e-6 * largest + 1e-12 * largest_value;
}

typedef struct {
  const float* values;
  int nx, ny, nz;
  const double* origin;
  double spacing;
  const double* bounds;     // (4) from mjq_sdf_proof_bounds
  const double* viewers;    // (nview, 3)
  const double* arclength;  // (nview) where each viewer's walk starts along its path, m
  const int* path_id;       // (nview) each viewer's path
  const double* seg_start;  // (npath, nseg, 3) first vertex of each segment, m
  const double* seg_vec;    // (npath, nseg, 3) segment end minus start, m
  const double* seg_len;    // (npath, nseg) m
  const double* cum_len;    // (npath, nseg + 1) arclength of each vertex, m
  int nseg;
  double step;              // path distance between targets, m
  int ntarget;
  int nsample;
  double clearance;
  double* out;              // (nview, 3)
  ptrdiff_t begin;          // this thread's viewers: [begin, end)
  ptrdiff_t end;
} VisibilityJob;

// A looked-up point and its signed distance.
typedef struct {
  double point[3];
  double value;
  int known;
} Lookup;

static double sdf_at(const VisibilityJob* job, const double point[3]) {
  double value;
  mjq_sdf_trilinear(job->values, job->nx, job->ny, job->nz, job->origin, job->spacing, point, 1,
                    &value);
  return value;
}

// Whether the lookup proves sdf(x) >= clearance. False for NaN or infinite values or points.
static int proves_clear(const VisibilityJob* job, const Lookup* lookup, const double x[3]) {
  if (!lookup->known) {
    return 0;
  }
  const double* q = lookup->point;
  const double* bounds = job->bounds;
  const double change = bounds[0] * fabs(x[0] - q[0]) + bounds[1] * fabs(x[1] - q[1]) +
                        bounds[2] * fabs(x[2] - q[2]);
  return lookup->value - job->clearance > change + bounds[3];
}

// Whether the line start -> end keeps clearance at its nsample points j / nsample, j = 1..M
// (the start itself excluded), as geometry.py's segment_is_free decides with NumPy (a NaN
// distance counts as blocked, as NaN >= clearance is false). by_sample (nsample + 1) holds the
// latest lookup at each j (of this or an earlier line), viewer the lookup at the start.
static int line_is_free(const VisibilityJob* job, const double start[3], const double end[3],
                        const Lookup* viewer, Lookup* by_sample) {
  const int nsample = job->nsample;
  const double delta[3] = {end[0] - start[0], end[1] - start[1], end[2] - start[2]};
  Lookup on_line = {{0.0, 0.0, 0.0}, 0.0, 0};
  // From the far end: those samples pass closest to what blocks a line (the near ones were free
  // for the previous path point), and each lookup proves the samples nearer to the start.
  for (int j = nsample; j >= 1; j--) {
    const double u = (double)j / (double)nsample;
    const double sample[3] = {start[0] + u * delta[0], start[1] + u * delta[1],
                              start[2] + u * delta[2]};
    if (proves_clear(job, &by_sample[j], sample) || proves_clear(job, &on_line, sample) ||
        proves_clear(job, viewer, sample)) {
      continue;
    }
    const double value = sdf_at(job, sample);
    if (!(value >= job->clearance)) {
      return 0;
    }
    Lookup lookup = {{sample[0], sample[1], sample[2]}, value, 1};
    by_sample[j] = lookup;
    on_line = lookup;
  }
  return 1;
}

static void* furthest_visible_of_job(void* arg) {
  const VisibilityJob* job = (const VisibilityJob*)arg;
  Lookup* by_sample = malloc(sizeof(Lookup) * (size_t)(job->nsample + 1));
  double* targets = malloc(sizeof(double) * 3 * (size_t)job->ntarget);
  if (by_sample == NULL || targets == NULL) {
    free(by_sample);
    free(targets);
    return (void*)1;
  }
  for (ptrdiff_t i = job->begin; i < job->end; i++) {
    const double* start = job->viewers + 3 * i;
    const int path = job->path_id[i];
    // samples_ahead: arclength + k * step, clipped to [0, path length].
    const double path_length = job->cum_len[(ptrdiff_t)(job->nseg + 1) * path + job->nseg];
    for (int k = 0; k < job->ntarget; k++) {
      const double s = mjq_clip(job->arclength[i] + job->step * (double)k, 0.0, path_length);
      mjq_path_point(job->seg_start, job->seg_vec, job->seg_len, job->cum_len, job->nseg, path,
                     s, targets + 3 * k);
    }
    for (int j = 0; j <= job->nsample; j++) {
      by_sample[j].known = 0;
    }
    Lookup viewer = {{start[0], start[1], start[2]}, sdf_at(job, start), 1};
    int last = job->ntarget - 1;
    for (int k = 1; k < job->ntarget; k++) {
      if (!line_is_free(job, start, targets + 3 * k, &viewer, by_sample)) {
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
  return NULL;
}

// For each of nview viewers (nview x 3) on its path (path_id), the furthest of the path points
// at arclength[i] + k * step (k = 0 .. ntarget - 1, clipped to the path) before the first one
// k >= 1 whose line of sight from the viewer, sampled at nsample points, comes closer than
// clearance to an obstacle (the point at k = 0 when that is k = 1). Writes out (nview x 3).
// The paths are given as geometry.py's PathArrays (nseg segments each); bounds: (4) from
// mjq_sdf_proof_bounds for this grid. Runs on nthread threads (the caller's among them; one
// where a thread cannot be started). Returns 0, or nonzero if memory ran out.
int mjq_furthest_visible_point(const float* values, int nx, int ny, int nz,
                               const double origin[3], double spacing, const double bounds[4],
                               const double* viewers, const double* arclength,
                               const int* path_id, const double* seg_start,
                               const double* seg_vec, const double* seg_len,
                               const double* cum_len, int nseg, ptrdiff_t nview, double step,
                               int ntarget, int nsample, double clearance, double* out,
                               int nthread) {
  if (nthread > nview) {
    nthread = (int)nview;
  }
  nthread = nthread < 1 ? 1 : (nthread > MAX_THREADS ? MAX_THREADS : nthread);
  VisibilityJob jobs[MAX_THREADS];
  for (int t = 0; t < nthread; t++) {
    jobs[t] = (VisibilityJob){values, nx, ny, nz, origin, spacing, bounds, viewers, arclength,
                              path_id, seg_start, seg_vec, seg_len, cum_len, nseg, step, ntarget,
                              nsample, clearance, out, nview * t / nthread,
                              nview * (t + 1) / nthread};
  }
  return mjq_run_jobs(furthest_visible_of_job, jobs, sizeof(VisibilityJob), nthread);
}
