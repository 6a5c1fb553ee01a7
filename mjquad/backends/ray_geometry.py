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
# They work component by component: sums over a trailing axis of 3 and (..., 3) temporaries
# made XLA emit a small reduction per ray-geom pair instead of fused element-wise work, and the
# depth part of an MJX step 6-8x slower on JAX's CPU backend (README; not measured on a GPU).

def _split(a):
    """The components [a[..., 0], a[..., 1], ...] of a (..., C) array."""
    return [a[..., k] for k in range(a.shape[-1])]


def sphere_roots(offset, vec, radius, xp=np):
    """Both roots (t0 <= t1, each (...,)) of |offset + t vec| = radius, inf where MuJoCo's
    determinant b^2 - ac is below MIN_VALUE (miss or tangent). offset and vec: lists of 2 or 3
    components (...,) (offset: ray origin minus sphere centre); radius (...,).

    Solved about the closest approach t_c = -b/a: the squared half chord radius^2 - |q|^2 with
    q = offset + t_c vec has no cancellation of the large terms b^2 and ac.
    """
    a = sum(v * v for v in vec)
    a_safe = xp.where(a > 0, a, 1.0)  # a = 0 (no direction): det = 0 below, a miss
    t_closest = -sum(o * v for o, v in zip(offset, vec)) / a_safe
    half_chord_sq = radius * radius - sum((o + t_closest * v) ** 2 for o, v in zip(offset, vec))
    valid = a * half_chord_sq >= MIN_VALUE  # MuJoCo: det = b^2 - ac = a (r^2 - |q|^2)
    half_chord_t = xp.sqrt(xp.maximum(half_chord_sq, 0.0) / a_safe)
    t0 = xp.where(valid, t_closest - half_chord_t, xp.inf)
    t1 = xp.where(valid, t_closest + half_chord_t, xp.inf)
    return t0, t1


def first_nonnegative(t0, t1, xp=np):
    """MuJoCo's ray_quad choice: the smaller root if >= 0, else the larger if >= 0, else inf."""
    return xp.where(t0 >= 0, t0, xp.where(t1 >= 0, t1, xp.inf))


def ray_sphere(offset, vec, size, xp=np):
    """First hit of a sphere of radius size[..., 0]; offset = ray origin - centre (..., 3)."""
    t0, t1 = sphere_roots(_split(offset), _split(vec), size[..., 0], xp)
    return first_nonnegative(t0, t1, xp)


def ray_capsule(point, vec, size, xp=np):
    """First hit of a capsule along the geom z axis: radius size[..., 0], half length of the
    cylinder size[..., 1] (MuJoCo's ray_capsule: side between the flat ends, outer cap halves)."""
    radius, half_length = size[..., 0], size[..., 1]
    (px, py, pz), (vx, vy, vz) = _split(point), _split(vec)
    side0, side1 = sphere_roots([px, py], [vx, vy], radius, xp)
    side = first_nonnegative(side0, side1, xp)
    best = xp.where(xp.abs(pz + side * vz) <= half_length, side, xp.inf)
    for sign in (1.0, -1.0):  # top cap (z >= half_length), bottom cap (z <= -half_length)
        for root in sphere_roots([px, py, pz - sign * half_length], [vx, vy, vz], radius, xp):
            outer = sign * (pz + root * vz) >= half_length
            best = xp.where((root >= 0) & outer & (root < best), root, best)
    return best


def ray_box(point, vec, size, xp=np):
    """First hit of a box with half sizes size (..., 3), by the slab method in the box frame
    (slab_hit)."""
    return slab_hit(_split(point), _split(vec), _split(size), xp)


def slab_hit(point, vec, half, xp=np):
    """First hit of a box by the slab method, from the components (lists of 3 (...,)) of the
    ray origin and direction in the box frame and of its half sizes.

    An axis whose direction component is within MIN_VALUE of 0 has no faces to hit (as in
    MuJoCo's ray_box): its slab is all of t when the origin lies between its faces, else empty.
    From inside the box the hit is where the ray leaves it."""
    enter, leave = -xp.inf, xp.inf
    for p, v, size in zip(point, vec, half):
        parallel = xp.abs(v) <= MIN_VALUE
        inverse = 1.0 / xp.where(parallel, 1.0, v)
        t_low = (-size - p) * inverse
        t_high = (size - p) * inverse
        between = xp.abs(p) <= size
        enter = xp.maximum(enter, xp.where(parallel, xp.where(between, -xp.inf, xp.inf),
                                           xp.minimum(t_low, t_high)))
        leave = xp.minimum(leave, xp.where(parallel, xp.where(between, xp.inf, -xp.inf),
                                           xp.maximum(t_low, t_high)))
    hit = (enter <= leave) & (leave >= 0)
    return xp.where(hit, xp.where(enter >= 0, enter, leave), xp.inf)


def ray_plane(point, vec, size, xp=np):
    """Hit of a plane z = 0 from its front (+z) side, within the rendered rectangle
    |x| <= size[..., 0], |y| <= size[..., 1] (a size <= 0: unbounded along that axis)."""
    (px, py, pz), (vx, vy, vz) = _split(point), _split(vec)
    toward_front = vz <= -MIN_VALUE
    t = -pz / xp.where(toward_front, vz, -1.0)
    inside = toward_front & (t >= 0)
    for p, v, half in ((px, vx, size[..., 0]), (py, vy, size[..., 1])):
        inside = inside & ((half <= 0) | (xp.abs(p + t * v) <= half))
    return xp.where(inside, t, xp.inf)
