"""The polynomial baseline: a minimum-snap trajectory along the guiding path, time-scaled to the
platform's limits and tracked by the geometric SE(3) controller. Full state, no perception.

Planning (once per track):
1. knots: the track start, then points of the guiding path every ~`knot_spacing_m` of arclength,
   with every waypoint an exact knot (the path points keep the polynomial in the planner's
   obstacle-free corridor);
2. segment durations from a speed profile along the knots (accelerating from the start, slower
   at sharp turns), minimum snap through the knots (mjquad.baselines.min_snap);
3. one time-scale factor for the whole trajectory, the smallest for which the required collective
   thrust (m |a + g e_z| plus nominal drag) stays within `thrust_margin` of the maximum and the
   body rates implied by the jerk (|j_perp| / |a + g e_z|) within `rate_margin` of the roll/pitch
   limit. The margins leave room for the feedback loop.
4. where the polynomial cuts a corner too close to an obstacle, knots are added (see
   plan_polynomial).
Heading follows the reference velocity (the yaw rate is not part of the scaling: the platform's
yaw limit only delays the heading, which the position loop does not need).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjquad.baselines.min_snap import PiecewisePolynomial, TrajectoryPlanningError, minimum_snap
from mjquad.baselines.se3_controller import Reference, SE3Gains, ctbr_to_normalized, se3_ctbr
from mjquad.quad.params import Platform
from mjquad.task.step import context_sdf
from mjquad.track import Track, clearances, geometry

HEADING_MIN_SPEED_MPS = 0.5  # below this horizontal speed the heading is held


@dataclass(frozen=True)
class PolynomialSettings:
    """Planning settings of the polynomial baseline."""

    knot_spacing_m: float = 2.5  # longest arclength between consecutive knots
    # First time allocation (before the scaling): a speed profile along the knots, at most
    # nominal_speed_mps, reached with nominal_acceleration_mps2 from the start, and lowered at
    # turns so the centripetal acceleration stays near nominal_acceleration_mps2.
    nominal_speed_mps: float = 10.0
    nominal_acceleration_mps2: float = 10.0
    thrust_margin: float = 0.75  # share of the maximum collective thrust the plan may use
    rate_margin: float = 0.6  # share of the roll/pitch rate limit the plan may use
    check_dt_s: float = 0.005  # sampling step of the feasibility check (unscaled time)
    min_knot_gap_m: float = 0.05  # knots closer than this are merged
    # Wanted clearance of the plan beyond the collision radius, for tracks without clearance_m
    # (mjquad.track.clearances says why this value).
    clearance_margin_m: float = clearances.TRAJECTORY_MARGIN_M
    refinements: int = 6  # knot-insertion rounds where the plan comes too close to obstacles
    # At most this mean speed (m/s) along the plan: the fastest feasible plan is slowed by one
    # more time-scale factor where it is faster. The baseline of a speed sweep flies the same
    # path at each mean speed the policies reach (mjquad generalize --polynomial-speeds).
    mean_speed_cap_mps: float | None = None


@dataclass(frozen=True)
class PlannedTrajectory:
    """A time-scaled minimum-snap trajectory with its heading profile."""

    polynomial: PiecewisePolynomial
    heading_times_s: np.ndarray  # (S,)
    heading_rad: np.ndarray  # (S,) unwrapped
    heading_rate_radps: np.ndarray  # (S,)
    knots_m: np.ndarray  # (K + 1, 3)
    time_scale: float  # factor applied to the nominal allocation

    @property
    def duration_s(self) -> float:
        return self.polynomial.duration_s

    def reference(self, time_s: float) -> Reference:
        """Reference state at time_s (s since the start)."""
        poly = self.polynomial
        return Reference(
            position_m=poly.evaluate(time_s, 0),
            velocity_mps=poly.evaluate(time_s, 1),
            acceleration_mps2=poly.evaluate(time_s, 2),
            jerk_mps3=poly.evaluate(time_s, 3),
            yaw_rad=np.asarray(np.interp(time_s, self.heading_times_s, self.heading_rad)),
            yaw_rate_radps=np.asarray(np.interp(time_s, self.heading_times_s,
                                                self.heading_rate_radps)),
        )


def knot_arclengths(track: Track, path, settings: PolynomialSettings):
    """Guiding-path arclengths (K + 1,) m of the knots: the start's, then every ~knot_spacing_m
    with each waypoint's as an exact knot; and the waypoints' arclengths (W,) m.

    Sampling the path by arclength rather than at its vertices keeps the trajectory in the
    planner's corridor without forcing it through the short, kinked vertex pairs that the planner
    puts around each waypoint to fix its passing direction.
    """
    length_m = float(geometry.path_length(path))
    _, start_s, _ = geometry.closest_point_on_path(path, track.start_position)
    _, waypoint_s, _ = geometry.closest_point_on_path(path, track.waypoint_positions)  # (W,)
    fixed = np.concatenate([[float(start_s)], waypoint_s, [length_m]])
    fixed = fixed[fixed >= float(start_s)]
    arclengths = [fixed[:1]]
    for low, high in zip(fixed[:-1], fixed[1:]):  # fill each stretch between fixed knots evenly
        pieces = max(int(np.ceil((high - low) / settings.knot_spacing_m)), 1)
        arclengths.append(low + (high - low) * np.arange(1, pieces + 1) / pieces)
    arclengths = np.concatenate(arclengths)
    keep = np.concatenate([[True], np.diff(arclengths) > settings.min_knot_gap_m])
    return arclengths[keep], waypoint_s


def knots_at(track: Track, path, arclengths, waypoint_s) -> np.ndarray:
    """Path points (K + 1, 3) m at the arclengths, with the start and each waypoint exact."""
    knots = geometry.point_at_arclength(path, arclengths)
    nearest = np.abs(arclengths[:, None] - waypoint_s[None, :]).argmin(axis=0)  # (W,)
    knots[nearest] = track.waypoint_positions
    knots[0] = track.start_position
    return knots


def unsafe_segments(polynomial: PiecewisePolynomial, sdf_fn, clearance_m: float,
                    samples_per_segment: int = 20) -> np.ndarray:
    """(K,) bool: segments whose trajectory comes closer than clearance_m to an obstacle."""
    tau = np.arange(samples_per_segment) / samples_per_segment  # (M,)
    times = polynomial.knot_times_s[:-1, None] + tau[None, :] * polynomial.durations_s[:, None]
    return np.min(sdf_fn(polynomial.evaluate(times)), axis=-1) < clearance_m  # (K,)


def allocate_durations(knots_m, start_speed_mps: float,
                       settings: PolynomialSettings) -> np.ndarray:
    """Segment durations (K,) s from a speed profile at the knots (K + 1, 3).

    Speeds: at most nominal_speed_mps; sqrt(v0^2 + 2 a s) along the arclength s from the start;
    sqrt(a / kappa) at a knot whose turn angle over its neighbouring chords gives curvature kappa.
    A segment lasts its length over the mean of its end speeds (exact for constant acceleration).
    """
    chords = np.diff(knots_m, axis=0)  # (K, 3)
    lengths = np.linalg.norm(chords, axis=-1)  # (K,)
    arclength = np.concatenate([[0.0], np.cumsum(lengths)])  # (K + 1,)
    accel = settings.nominal_acceleration_mps2
    speed = np.minimum(settings.nominal_speed_mps, np.sqrt(start_speed_mps**2 + 2 * accel * arclength))
    curvature = geometry.turn_angles_rad(knots_m) / (0.5 * (lengths[:-1] + lengths[1:]))  # inner knots
    speed[1:-1] = np.minimum(speed[1:-1], np.sqrt(accel / np.maximum(curvature, 1e-9)))
    speed = np.maximum(speed, 1e-3)
    return 2.0 * lengths / (speed[:-1] + speed[1:])


def required_limits(polynomial: PiecewisePolynomial, platform: Platform, check_dt_s: float):
    """Samples of (acceleration (S, 3), jerk (S, 3), velocity (S, 3)) at unscaled times."""
    times = np.arange(0.0, polynomial.duration_s, check_dt_s)
    return (polynomial.evaluate(times, 2), polynomial.evaluate(times, 3),
            polynomial.evaluate(times, 1))


def is_feasible(scale: float, samples, platform: Platform, settings: PolynomialSettings) -> bool:
    """Whether the trajectory flown `scale` times slower stays within the margins."""
    acceleration, jerk, velocity = samples
    acceleration = acceleration / scale**2
    jerk = jerk / scale**3
    velocity = velocity / scale
    specific = acceleration + np.array([0.0, 0.0, platform.gravity_m_s2])  # (S, 3)
    specific_norm = np.linalg.norm(specific, axis=-1)
    drag_n = np.linalg.norm(np.asarray(platform.drag_coeff_n_s_per_m) * velocity, axis=-1)
    thrust_n = platform.mass_kg * specific_norm + drag_n
    direction = specific / specific_norm[:, None]
    jerk_perp = jerk - np.sum(jerk * direction, axis=-1, keepdims=True) * direction
    rate_radps = np.linalg.norm(jerk_perp, axis=-1) / specific_norm
    rate_limit = min(platform.body_rate_max_rad_s[0], platform.body_rate_max_rad_s[1])
    return bool(np.all(thrust_n <= settings.thrust_margin * platform.collective_thrust_max_n)
                and np.all(rate_radps <= settings.rate_margin * rate_limit))


def fastest_feasible_scale(polynomial: PiecewisePolynomial, platform: Platform,
                           settings: PolynomialSettings) -> float:
    """Smallest time-scale factor (within 1 %) that keeps the trajectory feasible (bisection)."""
    samples = required_limits(polynomial, platform, settings.check_dt_s)
    low, high = 1e-2, 1.0
    while not is_feasible(high, samples, platform, settings):
        high *= 2.0
        if high > 1e4:
            raise TrajectoryPlanningError("no time scaling makes the trajectory feasible")
    while high / low > 1.01:
        middle = np.sqrt(low * high)
        if is_feasible(middle, samples, platform, settings):
            high = middle
        else:
            low = middle
    return float(high)


def mean_speed_scale(polynomial: PiecewisePolynomial, settings: PolynomialSettings) -> float:
    """The time-scale factor at which the trajectory's mean speed (the mean of |v| over time,
    i.e. its length over its duration) is settings.mean_speed_cap_mps."""
    if not settings.mean_speed_cap_mps > 0:
        raise ValueError(f"PolynomialSettings field 'mean_speed_cap_mps' = "
                         f"{settings.mean_speed_cap_mps!r}: must be a speed > 0 m/s")
    times = np.arange(0.0, polynomial.duration_s, settings.check_dt_s)
    speed = np.linalg.norm(polynomial.evaluate(times, 1), axis=-1)
    return float(np.mean(speed)) / settings.mean_speed_cap_mps


def heading_profile(polynomial: PiecewisePolynomial, start_yaw_rad: float, dt_s: float):
    """Heading along the horizontal velocity (held while slow). Returns (times, yaw, yaw rate)."""
    times = np.arange(0.0, polynomial.duration_s + dt_s, dt_s)
    velocity = polynomial.evaluate(times, 1)
    moving = np.linalg.norm(velocity[:, :2], axis=-1) > HEADING_MIN_SPEED_MPS
    raw = np.where(moving, np.arctan2(velocity[:, 1], velocity[:, 0]), np.nan)
    # Hold the last heading through slow stretches (the start yaw before the first motion).
    last_moving = np.maximum.accumulate(np.where(moving, np.arange(len(times)), -1))  # (S,)
    held = np.where(last_moving >= 0, raw[np.maximum(last_moving, 0)], start_yaw_rad)
    yaw = np.unwrap(np.concatenate([[start_yaw_rad], held]))[1:]
    return times, yaw, np.gradient(yaw, times)


def plan_polynomial(track: Track, platform: Platform,
                    settings: PolynomialSettings = PolynomialSettings(),
                    sdf_fn=None) -> PlannedTrajectory:
    """Plan the baseline's trajectory for a track.

    sdf_fn: optional points (..., 3) -> signed distance (...,) m of the scene. With it, segments
    whose polynomial comes closer than collision radius + the track's clearance_m (or
    settings.clearance_margin_m for a track without one) to an obstacle get
    an extra knot at their middle (on the guiding path), and the plan is redone, up to
    `refinements` times (the knot-insertion scheme of Richter, Bry & Roy, 2013).
    """
    path = geometry.path_arrays(np.asarray(track.guiding_path, dtype=np.float64))
    arclengths, waypoint_s = knot_arclengths(track, path, settings)
    start_speed = float(np.linalg.norm(track.start_velocity))
    clearance_m = clearances.clearance_m(platform.collision_radius_m, track.clearance_m,
                                         settings.clearance_margin_m)
    for _ in range(settings.refinements + 1):
        knots = knots_at(track, path, arclengths, waypoint_s)
        nominal = minimum_snap(knots, allocate_durations(knots, start_speed, settings),
                               track.start_velocity)
        if sdf_fn is None:
            break
        unsafe = unsafe_segments(nominal, sdf_fn, clearance_m)
        if not unsafe.any():
            break
        middles = 0.5 * (arclengths[:-1] + arclengths[1:])[unsafe]
        arclengths = np.sort(np.concatenate([arclengths, middles]))
    scale = fastest_feasible_scale(nominal, platform, settings)
    if settings.mean_speed_cap_mps is not None:
        scale = max(scale, mean_speed_scale(nominal, settings))
    polynomial = nominal.time_scaled(scale)
    if start_speed > 0:
        # A moving start fixes the start velocity, which a rescaled plan would change: replan.
        polynomial = minimum_snap(knots, polynomial.durations_s, track.start_velocity)
    times, yaw, yaw_rate = heading_profile(polynomial, track.start_yaw_rad, 0.01)
    return PlannedTrajectory(polynomial, times, yaw, yaw_rate, knots, scale)


class PolynomialPilot:
    """Flies a planned minimum-snap trajectory with the SE(3) controller (full state)."""

    observation = "privileged"  # cheapest observation; the pilot reads the physics state

    def __init__(self, settings: PolynomialSettings = PolynomialSettings(),
                 gains: SE3Gains = SE3Gains()):
        cap = settings.mean_speed_cap_mps
        self.name = "polynomial" if cap is None else f"polynomial@{cap:g}"
        self.settings = settings
        self.gains = gains
        self.plan: PlannedTrajectory | None = None
        self.platform: Platform | None = None

    def start(self, world, track: Track, num_envs: int) -> None:
        """Plan for the track flown in `world` (a mjquad.world.task_world.TaskWorld)."""
        self.platform = world.platform
        context = world.context
        track_id = np.array([world.track_names.index(track.name)])  # its own obstacles, if any

        def sdf_fn(points):
            points = np.asarray(points)
            return context_sdf(context, track_id, points[None], np)[0]

        self.plan = plan_polynomial(track, world.platform, self.settings, sdf_fn)

    def act(self, observation, physics, time_s: float) -> np.ndarray:
        """Normalized actions (N, 4) for the physics state (PhysicsState, (N, ...))."""
        reference = self.plan.reference(time_s)
        command = se3_ctbr(reference, physics.position_m, physics.quaternion,
                           physics.velocity_mps, self.platform, self.gains)
        return ctbr_to_normalized(command, self.platform)
