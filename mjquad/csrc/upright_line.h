// The reject test of rays against upright solids (a vertical axis), shared by the static ray
// caster (its upright capsules and cylinders) and the procedural forests' trunk caster.
#ifndef MJQUAD_UPRIGHT_LINE_H
#define MJQUAD_UPRIGHT_LINE_H

// Whether the horizontal line of a ray passes further than the reach from a vertical axis: q is
// the ray's origin minus the axis point (x, y), v the direction (3), reach_sq the squared reach
// with the caller's rounding slack. Squared, cross^2 > |v_xy|^2 reach_sq with cross the 2-D cross
// product of q and v, so no square root. Every point of a solid that lies within the reach of
// its axis horizontally is missed by such a ray: projecting on the ground does not lengthen a
// line's distance to a point. A vertical ray (v_xy = 0) never passes the test.
static inline int upright_line_misses(const double q[2], const double* v, double reach_sq) {
  const double cross = q[0] * v[1] - q[1] * v[0];
  return cross * cross > (v[0] * v[0] + v[1] * v[1]) * reach_sq;
}

#endif
