"""Reward of the perception-aware flight task, eq. 4.1–4.12 of the thesis, for NumPy and jax.numpy.

Each term r_* is computed unscaled; the reward is R = sum_i c_i * r_i (eq. 4.1) with the
coefficients of `RewardCoefficients` (Table 5.1). Eq. 4.1 lists the velocity term twice; its two
cases (too slow, too fast) exclude each other, so here it is one term holding either case.

Deviations that the equations leave open, and what is done here:
- Eq. 4.4 has no direction when a projection is (nearly) zero: the body x axis straight up or
  down, or the visible point straight above/below the drone or at the drone itself (nothing
  further visible). d_o is then 0: no orientation penalty and no progress scaling. The cut-off
  ORIENTATION_MIN_PROJECTION keeps float32 rounding noise from picking a random direction.
- The privileged variant has no yaw constraint: d_o = 0, so r_O = 0 and exp(-d_o) = 1 in r_P.
- Variants without depth have no depth measurements: r_OA = 0.
- Exponents of the speed terms are clipped to +-SPEED_EXPONENT_CAP so that no value (of either
  branch of a `where`) overflows float32; the cap is far beyond any speed the platform reaches.
- The too-fast branch of r_V (eq. 4.10) is bounded: its exponent |v|-v_max is capped at
  TaskConfig.velocity_penalty_max_excess_mps (1 m/s: r_V <= 10), the thesis's value up to there.
  Uncapped, early random flight at 3-4x the 5 m/s limit returned -1e9 per episode in training.
- Over-speed (TaskConfig.over_speed): "exponential" is eq. 4.3/4.10 as written (the -v0 task).
  "saturating" (the -v1 task) caps the *rate* of progress instead: above v_max, s_sp =
  v_max/|v|, so progress pays per second what flying at v_max pays, and r_V has no too-fast
  branch. Under the exponential cliff (progress x0.1 and r_V = 10 per m/s over) every
  exploratory excursion above the limit costs more than it can earn, so PPO learns to shrink
  its action noise in the 5 m/s stage; with the noise gone, later, higher limits cannot be
  found (README, "Speed").
- In the first `reduced_penalty_steps` steps of an episode the penalty terms (orientation,
  angular velocity, velocity, obstacle avoidance) are multiplied by `reduced_penalty_factor`.
- The closest guiding-path point behind p, d_t and d_gp (eq. 4.2, 4.6) is sought only from 1 m
  behind to 5 m ahead (TaskConfig.path_search_behind_m, _ahead_m) of the furthest arclength
  reached in the episode, and no further than the next waypoint not yet passed
  (mjquad.task.step). The thesis does not say; over the whole path, the closest point jumps
  between distant parts of a path that pass near each other, and a policy learns to hover there;
  without the waypoint cap it learns to skip a hairpin's waypoint for the way back beside it.
- p (progress_m) is the arclength gained beyond the furthest reached in the episode, >= 0
  (mjquad.task.step): with a signed step-to-step difference, the weights of eq. 4.2 can pay more
  for a step forward than they take back for the same step back, and swaying in place pays.
- r_C (eq. 4.12) is 1 on any crash: obstacle collision, too far from the guiding path, out of
  the scene bounds, or a non-finite state; a non-finite state zeroes every other term.
"""

from __future__ import annotations

import numpy as np

from mjquad.task.config import RewardCoefficients

REWARD_TERMS = (
    "progress",
    "traveled_distance",
    "waypoint",
    "orientation",
    "angular_velocity",
    "velocity",
    "obstacle_avoidance",
    "collision",
)
PENALTY_TERMS = ("orientation", "angular_velocity", "velocity", "obstacle_avoidance")
SPEED_EXPONENT_CAP = 25.0  # 20**25 = 3e32 < float32 max
ORIENTATION_MIN_PROJECTION = 1e-3  # m (or unit length for the body axis)


OVER_SPEED_SHAPES = ("exponential", "saturating")


def speed_scale(speed_mps, v_min_mps, v_max_mps, xp=np, over_speed: str = "exponential"):
    """s_sp of eq. 4.3: 1 inside [v_min, v_max], 20^(|v|-v_min) below; above v_max
    10^(v_max-|v|) ("exponential", eq. 4.3) or v_max/|v| ("saturating": progress per second
    stays that of v_max)."""
    above = xp.clip(speed_mps - v_max_mps, -SPEED_EXPONENT_CAP, SPEED_EXPONENT_CAP)
    below = xp.clip(v_min_mps - speed_mps, -SPEED_EXPONENT_CAP, SPEED_EXPONENT_CAP)
    if over_speed == "saturating":
        too_fast = v_max_mps / xp.maximum(speed_mps, v_max_mps)
    else:
        too_fast = 10.0 ** (-above)
    return xp.where(
        speed_mps > v_max_mps,
        too_fast,
        xp.where(speed_mps < v_min_mps, 20.0 ** (-below), 1.0),
    )


def velocity_penalty(speed_mps, v_min_mps, v_max_mps, xp=np, max_excess_mps=SPEED_EXPONENT_CAP,
                     over_speed: str = "exponential"):
    """r_V of eq. 4.10: 20^(v_min-|v|) below v_min, 0 inside; above v_max 10^(|v|-v_max)
    ("exponential") or 0 ("saturating": s_sp alone removes the gain of flying faster).

    The excess |v|-v_max in the exponent is capped at max_excess_mps (TaskConfig.
    velocity_penalty_max_excess_mps): uncapped, a random early policy reaching 20 m/s under a
    5 m/s limit earns 10^15 per step, which swamps every other return and the value function.
    """
    above = xp.clip(speed_mps - v_max_mps, -SPEED_EXPONENT_CAP, max_excess_mps)
    below = xp.clip(v_min_mps - speed_mps, -SPEED_EXPONENT_CAP, SPEED_EXPONENT_CAP)
    too_fast = 0.0 if over_speed == "saturating" else 10.0**above
    return xp.where(
        speed_mps > v_max_mps,
        too_fast,
        xp.where(speed_mps < v_min_mps, 20.0**below, 0.0),
    )


def _horizontal(vector, xp):
    """Projection of (..., 3) onto the world xy plane (eq. 4.5) and its length."""
    flat = vector * xp.asarray([1.0, 1.0, 0.0], dtype=vector.dtype)
    return flat, xp.linalg.norm(flat, axis=-1, keepdims=True)


def orientation_distance(body_x_world, visible_point_rel_m, xp=np):
    """d_o of eq. 4.4: distance between the horizontal unit directions of x_b and p_gp, in [0, 2].

    0 where either projection is shorter than ORIENTATION_MIN_PROJECTION (no direction).
    """
    x_flat, x_norm = _horizontal(body_x_world, xp)
    p_flat, p_norm = _horizontal(visible_point_rel_m, xp)
    defined = (x_norm > ORIENTATION_MIN_PROJECTION) & (p_norm > ORIENTATION_MIN_PROJECTION)
    safe_x = xp.where(defined, x_norm, 1.0)
    safe_p = xp.where(defined, p_norm, 1.0)
    distance = xp.linalg.norm(x_flat / safe_x - p_flat / safe_p, axis=-1, keepdims=True)
    return xp.where(defined, distance, 0.0)[..., 0]


def obstacle_avoidance(velocity_mps, pooled_depths_m, pooled_directions_world, xp=np):
    """r_OA of eq. 4.11: mean over the B measurements of min(0, -v.d / (1 + m^2)), <= 0
    (the thesis's 16; 36 with depth_heading_fine's finer image).

    velocity_mps: (..., 3); pooled_depths_m: (..., B); pooled_directions_world: (..., B, 3).
    """
    along = xp.sum(pooled_directions_world * velocity_mps[..., None, :], axis=-1)  # (..., B)
    per_measurement = xp.minimum(0.0, -along / (1.0 + pooled_depths_m**2))
    return xp.mean(per_measurement, axis=-1)


def reward_terms(
    *,
    progress_m,
    arclength_m,
    distance_to_path_m,
    d_gp_max_m,
    speed_mps,
    v_min_mps,
    v_max_mps,
    body_x_world,
    visible_point_rel_m,
    waypoint_passed,
    waypoint_distance_m,
    waypoint_tolerance_m,
    body_rates_radps,
    velocity_mps,
    pooled_depths_m,
    pooled_directions_world,
    crashed,
    non_finite,
    constrains_yaw: bool,
    uses_depth: bool,
    velocity_max_excess_mps: float = SPEED_EXPONENT_CAP,
    over_speed: str = "exponential",
    xp=np,
):
    """Unscaled terms r_* of eq. 4.2–4.12, each (...,), keyed by REWARD_TERMS.

    progress_m: arclength gained along the guiding path this step (p, m); arclength_m: distance
    along the path from its start (d_t, m); distance_to_path_m: d_gp (m); body_x_world: body x
    axis in the world frame (..., 3); visible_point_rel_m: p_gp (..., 3); waypoint_*: whether a
    waypoint was passed, the crossing point's distance to its centre and its tolerance (m);
    crashed, non_finite: bool (...,). constrains_yaw, uses_depth: static flags of the variant;
    over_speed: the shape above v_max (OVER_SPEED_SHAPES, static).
    """
    s_sp = speed_scale(speed_mps, v_min_mps, v_max_mps, xp, over_speed)
    if constrains_yaw:
        d_o = orientation_distance(body_x_world, visible_point_rel_m, xp)
    else:
        d_o = xp.zeros_like(speed_mps)
    path_factor = 1.0 - distance_to_path_m / d_gp_max_m
    safe_tolerance = xp.where(waypoint_tolerance_m > 0, waypoint_tolerance_m, 1.0)
    waypoint = xp.where(waypoint_passed, 1.0 - waypoint_distance_m / safe_tolerance, 0.0)
    if uses_depth:
        avoidance = obstacle_avoidance(velocity_mps, pooled_depths_m, pooled_directions_world, xp)
    else:
        avoidance = xp.zeros_like(speed_mps)
    terms = {
        "progress": progress_m * s_sp * xp.exp(-d_o) * path_factor,  # eq. 4.2
        "traveled_distance": arclength_m * s_sp,  # eq. 4.6
        "waypoint": waypoint,  # eq. 4.7
        "orientation": xp.exp(d_o) - 1.0,  # eq. 4.8
        "angular_velocity": xp.linalg.norm(body_rates_radps, axis=-1),  # eq. 4.9
        "velocity": velocity_penalty(speed_mps, v_min_mps, v_max_mps, xp,
                                     velocity_max_excess_mps, over_speed),  # eq. 4.10, bounded
        "obstacle_avoidance": avoidance,  # eq. 4.11
    }
    # A non-finite state makes every term meaningless: keep only the crash penalty.
    terms = {name: xp.where(non_finite, 0.0, value) for name, value in terms.items()}
    terms["collision"] = xp.where(crashed, 1.0, 0.0)  # eq. 4.12
    return terms


def scale_terms(
    terms,
    coefficients: RewardCoefficients,
    path_length_m,
    step_count,
    reduced_penalty_steps: int,
    reduced_penalty_factor: float,
    xp=np,
):
    """c_i * r_i for each term, and their sum R (eq. 4.1).

    path_length_m: l_GP (...,) m, which sets c_TD; step_count: (...,) steps taken before this
    one, for the reduced penalties of the episode's first steps.
    Returns (reward (...,), scaled terms dict).
    """
    penalty_scale = xp.where(step_count < reduced_penalty_steps, reduced_penalty_factor, 1.0)
    c = {
        "progress": coefficients.progress,
        "traveled_distance": coefficients.traveled_distance_per_path_length / path_length_m,
        "waypoint": coefficients.waypoint,
        "orientation": coefficients.orientation * penalty_scale,
        "angular_velocity": coefficients.angular_velocity * penalty_scale,
        "velocity": coefficients.velocity * penalty_scale,
        "obstacle_avoidance": coefficients.obstacle_avoidance * penalty_scale,
        "collision": coefficients.collision,
    }
    scaled = {name: c[name] * terms[name] for name in REWARD_TERMS}
    reward = sum(scaled[name] for name in REWARD_TERMS)
    return reward, scaled
