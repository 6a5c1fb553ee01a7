"""Why an episode ends (thesis §4.1.4, §4.1.6), for NumPy and jax.numpy.

terminated = crash or success, where a crash is any of
  collision      the drone's sphere touches an obstacle: SDF(position) < collision radius (eq. 3.19)
  too_far        farther than d_gp_max from the guiding path
  out_of_bounds  outside the scene's flight box
  non_finite     a NaN/inf in the physics state, or the physics engine reported a failure
and success means the last waypoint has been passed. truncated = the time limit is reached
without termination. The two stay separate: a truncated episode's value is bootstrapped.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

# The flags that say why an episode ended, in the order reports list them (every Termination
# field but the derived crashed / terminated / truncated).
END_REASONS = ("success", "collision", "too_far", "out_of_bounds", "non_finite")


class Termination(NamedTuple):
    """Per-environment end-of-episode flags, each bool (...,)."""

    collision: object
    too_far: object
    out_of_bounds: object
    non_finite: object
    success: object
    crashed: object  # collision | too_far | out_of_bounds | non_finite
    terminated: object  # crashed | success
    truncated: object  # time limit reached and not terminated


def state_is_finite(arrays, xp=np):
    """True where every value of each (..., k) array in `arrays` is finite. Returns (...,)."""
    finite = None
    for array in arrays:
        ok = xp.all(xp.isfinite(array), axis=-1)
        finite = ok if finite is None else xp.logical_and(finite, ok)
    return finite


def termination_flags(
    *,
    position_m,
    sdf_at_position_m,
    collision_radius_m,
    distance_to_path_m,
    d_gp_max_m,
    bounds_lo_m,
    bounds_hi_m,
    finite,
    next_waypoint,
    waypoint_count,
    step_count,
    max_episode_steps: int,
    xp=np,
) -> Termination:
    """Evaluate every end condition.

    position_m: (..., 3); sdf_at_position_m, distance_to_path_m: (...,) m; bounds_*_m: (3,) m;
    finite: bool (...,) from `state_is_finite` (and the engine's own checks); next_waypoint,
    waypoint_count: int (...,) after this step's waypoint update; step_count: int (...,) steps
    taken including this one.
    """
    non_finite = xp.logical_not(finite)
    # Comparisons with NaN are False: a non-finite state is caught by non_finite alone.
    collision = xp.logical_and(sdf_at_position_m < collision_radius_m, finite)
    too_far = xp.logical_and(distance_to_path_m > d_gp_max_m, finite)
    outside = xp.logical_or(position_m < bounds_lo_m, position_m > bounds_hi_m)
    out_of_bounds = xp.logical_and(xp.any(outside, axis=-1), finite)
    crashed = collision | too_far | out_of_bounds | non_finite
    success = xp.logical_and(next_waypoint >= waypoint_count, xp.logical_not(crashed))
    terminated = crashed | success
    truncated = xp.logical_and(step_count >= max_episode_steps, xp.logical_not(terminated))
    return Termination(
        collision=collision,
        too_far=too_far,
        out_of_bounds=out_of_bounds,
        non_finite=non_finite,
        success=success,
        crashed=crashed,
        terminated=terminated,
        truncated=truncated,
    )
