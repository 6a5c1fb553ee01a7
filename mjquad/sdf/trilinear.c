// Trilinear signed-distance lookups on the CPU: the NumPy path of mjquad.sdf.grid.sdf_value.
//
// The task samples the SDF at ~300 points per environment and control step (lines of sight to
// the guiding path); as NumPy array operations that costs ~80 ns per point, here ~15-25 ns. The
// arithmetic is grid.py's, operation for operation and in the same precisions (the coordinates
// in double, the corner differences in float as NumPy subtracts two float32 arrays, the blends in
// double), so the results are bit-identical to the NumPy expression; build without FMA
// contraction (-ffp-contract=off) to keep them so. tests/test_sdf_grid.py checks the equality.

#include <math.h>
#include <stddef.h>

// Signed distance at npoint points (npoint x 3, double) on a float32 grid (nx x ny x nz, C order)
// with voxel [0, 0, 0] centred at origin and voxel edge spacing; writes out (npoint).
// Points outside the grid read its border; a NaN coordinate gives NaN.
void mjq_sdf_trilinear(const float* values, int nx, int ny, int nz, const double origin[3],
                       double spacing, const double* points, ptrdiff_t npoint, double* out) {
  const double upper[3] = {(double)(nx - 1), (double)(ny - 1), (double)(nz - 1)};
  const ptrdiff_t stride_x = (ptrdiff_t)ny * nz;
  const ptrdiff_t stride_y = nz;
  for (ptrdiff_t p = 0; p < npoint; p++) {
    double t[3];
    ptrdiff_t index[3];
    int finite = 1;
    for (int k = 0; k < 3; k++) {
      // grid.py: continuous = clip((p - origin) / spacing, 0, n - 1);
      //          i0 = clip(floor(continuous), 0, n - 2); t = continuous - i0
      double c = (points[3 * p + k] - origin[k]) / spacing;
      if (isnan(c)) {
        finite = 0;
        break;
      }
      c = c < 0.0 ? 0.0 : (c > upper[k] ? upper[k] : c);
      double i0 = (double)(ptrdiff_t)c;  // floor, as c >= 0 (a cast is cheaper than floor())
      i0 = i0 > upper[k] - 1.0 ? upper[k] - 1.0 : i0;
      t[k] = c - i0;
      index[k] = (ptrdiff_t)i0;
    }
    if (!finite) {
      out[p] = NAN;
      continue;
    }
    const float* v = values + index[0] * stride_x + index[1] * stride_y + index[2];
    const float c000 = v[0], c001 = v[1];
    const float c010 = v[stride_y], c011 = v[stride_y + 1];
    const float c100 = v[stride_x], c101 = v[stride_x + 1];
    const float c110 = v[stride_x + stride_y], c111 = v[stride_x + stride_y + 1];
    // grid.py's _lerp(low, high, t) = low + t * (high - low), along x, then y, then z.
    const double x00 = (double)c000 + t[0] * (double)(c100 - c000);
    const double x01 = (double)c001 + t[0] * (double)(c101 - c001);
    const double x10 = (double)c010 + t[0] * (double)(c110 - c010);
    const double x11 = (double)c011 + t[0] * (double)(c111 - c011);
    const double y0 = x00 + t[1] * (x10 - x00);
    const double y1 = x01 + t[1] * (x11 - x01);
    out[p] = y0 + t[2] * (y1 - y0);
  }
}
