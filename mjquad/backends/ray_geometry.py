"""Ray-geom intersections and the constants they share, generic over the array module.

The functions take `xp` (numpy or jax.numpy) and follow MuJoCo's engine_ray.c (see
mjquad.backends.mjx_rays for the semantics). They live apart from the JAX caster so that the CPU
backend's NumPy code (trunk_rays, obstacle_rays) can use them without importing JAX.
"""

from __future__ import annotations

import numpy as np

# mjMINVAL: MuJoCo's threshold for a vanishing determinant or direction component.
MIN_VALUE = 1e-15
# Distances used for culling are lowered by this much (m), far above float32 rounding of the
# scene's coordinates (~4e-6 m at 35 m), so rounding never culls a geom in range.
BOUND_MARGIN_M = 1e-3


# ----- ray-geom intersections (xp-generic, geom frame) -----
# Each takes the ray origin `point` (..., 3) and direction `vec` (..., 3) in the geom's frame
# (sphere: origin relative to the centre, any orientation) and the geom size (..., 3) (m), and
# returns the ray parameter t (...,) of the first hit with t >= 0 (m for unit vec), inf: no hit.

def _dot(a, b, xp):
    return xp.sum(a * b, axis=-1)


def _sphere_roots(offset, vec, radius, xp):
    """Both roots (t0 <= t1, each (...,)) of |offset + t vec| = radius, inf where MuJoCo's
    determinant b^2 - ac is below MIN_VALUE (miss or tangent). offset (..., 3): ray origin minus
    sphere centre; radius (...,).

    Solved about the closest approach t_c = -b/a: the squared half chord radius^2 - |q|^2 with
    q = offset + t_c vec has no cancellation of the large terms b^2 and ac.
    """
    a = _dot(vec, vec, xp)
    a_safe = xp.where(a > 0, a, 1.0)  # a = 0 (no direction): det = 0 below, a miss
    t_closest = -_dot(vec, offset, xp) / a_safe
    closest = offset + t_closest[..., None] * vec
    half_chord_sq = radius * radius - _dot(closest, closest, xp)  # (...,) m^2
    valid = a * half_chord_sq >= MIN_VALUE  # MuJoCo: det = b^2 - ac = a (r^2 - |q|^2)
    half_chord_t = xp.sqrt(xp.maximum(half_chord_sq, 0.0) / a_safe)
    t0 = xp.where(valid, t_closest - half_chord_t, xp.inf)
    t1 = xp.where(valid, t_closest + half_chord_t, xp.inf)
    return t0, t1


def _first_nonnegative(t0, t1, xp):
    """MuJoCo's ray_quad choice: the smaller root if >= 0, else the larger if >= 0, else inf."""
    return xp.where(t0 >= 0, t0, xp.where(t1 >= 0, t1, xp.inf))


def ray_sphere(offset, vec, size, xp=np):
    """First hit of a sphere of radius size[..., 0]; offset = ray origin - centre (..., 3)."""
    t0, t1 = _sphere_roots(offset, vec, size[..., 0], xp)
    return _first_nonnegative(t0, t1, xp)


def ray_capsule(point, vec, size, xp=np):
    """First hit of a capsule along the geom z axis: radius size[..., 0], half length of the
    cylinder size[..., 1] (MuJoCo's ray_capsule: side between the flat ends, outer cap halves)."""
    radius, half_length = size[..., 0], size[..., 1]
    flat = xp.asarray([1.0, 1.0, 0.0], dtype=point.dtype)
    side0, side1 = _sphere_roots(point * flat, vec * flat, radius, xp)
    side = _first_nonnegative(side0, side1, xp)
    side_ok = xp.abs(point[..., 2] + side * vec[..., 2]) <= half_length
    best = xp.where(side_ok, side, xp.inf)
    axis = xp.asarray([0.0, 0.0, 1.0], dtype=point.dtype)
    for sign in (1.0, -1.0):  # top cap (z >= half_length), bottom cap (z <= -half_length)
        cap_offset = point - sign * half_length[..., None] * axis
        for root in _sphere_roots(cap_offset, vec, radius, xp):
            z = point[..., 2] + root * vec[..., 2]
            outer = sign * z >= half_length
            best = xp.where((root >= 0) & outer & (root < best), root, best)
    return best


def ray_box(point, vec, size, xp=np):
    """First hit of a box with half sizes size (..., 3), by the slab method in the box frame.

    An axis whose direction component is within MIN_VALUE of 0 has no faces to hit (as in
    MuJoCo's ray_box): its slab is all of t when the origin lies between its faces, else empty.
    From inside the box the hit is where the ray leaves it."""
    parallel = xp.abs(vec) <= MIN_VALUE  # (..., 3)
    inverse = 1.0 / xp.where(parallel, 1.0, vec)
    t_low = (-size - point) * inverse
    t_high = (size - point) * inverse
    between = xp.abs(point) <= size
    t_enter = xp.where(parallel, xp.where(between, -xp.inf, xp.inf), xp.minimum(t_low, t_high))
    t_leave = xp.where(parallel, xp.where(between, xp.inf, -xp.inf), xp.maximum(t_low, t_high))
    enter = xp.max(t_enter, axis=-1)
    leave = xp.min(t_leave, axis=-1)
    hit = (enter <= leave) & (leave >= 0)
    return xp.where(hit, xp.where(enter >= 0, enter, leave), xp.inf)


def ray_plane(point, vec, size, xp=np):
    """Hit of a plane z = 0 from its front (+z) side, within the rendered rectangle
    |x| <= size[..., 0], |y| <= size[..., 1] (a size <= 0: unbounded along that axis)."""
    toward_front = vec[..., 2] <= -MIN_VALUE
    t = -point[..., 2] / xp.where(toward_front, vec[..., 2], -1.0)
    crossing = point[..., :2] + t[..., None] * vec[..., :2]
    half = size[..., :2]
    inside = xp.all((half <= 0) | (xp.abs(crossing) <= half), axis=-1)
    return xp.where(toward_front & (t >= 0) & inside, t, xp.inf)
