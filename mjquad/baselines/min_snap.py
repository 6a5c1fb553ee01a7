"""Minimum-snap piecewise polynomials through a sequence of points (Mellinger & Kumar, 2011).

Each of the K segments is a polynomial of degree 7 per axis in the normalised time
tau = (t - t_i) / T_i in [0, 1]. The coefficients minimise the integrated squared snap
sum_i int_0^T_i |d^4 p / dt^4|^2 dt subject to: the segment ends sit on the given points, the
derivatives 1..6 are continuous at the inner knots, and the start has the given velocity with
zero acceleration and jerk. The end derivatives are left free (the optimum sets them naturally),
so the trajectory flies through its last point instead of braking to it. The quadratic programme
with equality constraints is solved exactly through its KKT system.

Planning runs once per track on the CPU, so this module is NumPy only.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import factorial

import numpy as np

DEGREE = 7
NUM_COEFFS = DEGREE + 1
SNAP_ORDER = 4
CONTINUOUS_DERIVATIVES = 6  # 1..6 continuous at inner knots: C^6, what the min-snap optimum has


class TrajectoryPlanningError(ValueError):
    """The points or durations cannot define a trajectory."""


def _derivative_row(order: int, tau: float) -> np.ndarray:
    """d^order/dtau^order of [1, tau, ..., tau^7] at tau, (8,)."""
    row = np.zeros(NUM_COEFFS)
    for k in range(order, NUM_COEFFS):
        row[k] = factorial(k) / factorial(k - order) * tau ** (k - order)
    return row


def _snap_cost_matrix(duration_s: float) -> np.ndarray:
    """Q (8, 8) with c^T Q c = int_0^T |d^4 p/dt^4|^2 dt for one segment of duration T."""
    cost = np.zeros((NUM_COEFFS, NUM_COEFFS))
    for k in range(SNAP_ORDER, NUM_COEFFS):
        for m in range(SNAP_ORDER, NUM_COEFFS):
            gain = (factorial(k) / factorial(k - SNAP_ORDER)) * (factorial(m) / factorial(m - SNAP_ORDER))
            cost[k, m] = gain / (k + m - 2 * SNAP_ORDER + 1)
    # d/dt = (1/T) d/dtau and dt = T dtau: the cost scales with T^(1 - 2 * 4).
    return cost / duration_s ** (2 * SNAP_ORDER - 1)


@dataclass(frozen=True)
class PiecewisePolynomial:
    """A piecewise polynomial trajectory in 3D.

    coefficients: (K, 8, 3) per segment, in the normalised time tau; durations_s: (K,).
    """

    coefficients: np.ndarray
    durations_s: np.ndarray

    @property
    def knot_times_s(self) -> np.ndarray:
        """(K + 1,) start time of each segment and the end time."""
        return np.concatenate([[0.0], np.cumsum(self.durations_s)])

    @property
    def duration_s(self) -> float:
        return float(np.sum(self.durations_s))

    def time_scaled(self, factor: float) -> "PiecewisePolynomial":
        """The same path flown `factor` times slower (factor > 1) or faster (< 1)."""
        return PiecewisePolynomial(self.coefficients, self.durations_s * float(factor))

    def evaluate(self, time_s, order: int = 0) -> np.ndarray:
        """The order-th time derivative at times (...,) s, clamped to [0, duration]. (..., 3).

        Past the end the trajectory holds its end point (derivatives 0).
        """
        time_s = np.asarray(time_s, dtype=np.float64)
        knots = self.knot_times_s
        clamped = np.clip(time_s, 0.0, knots[-1])
        segment = np.clip(np.searchsorted(knots, clamped, side="right") - 1, 0,
                          len(self.durations_s) - 1)  # (...,)
        duration = self.durations_s[segment]
        tau = (clamped - knots[segment]) / duration  # (...,)
        powers = np.arange(NUM_COEFFS)
        gains = np.array([factorial(k) / factorial(k - order) if k >= order else 0.0
                          for k in powers])  # (8,)
        exponents = np.maximum(powers - order, 0)
        basis = gains * tau[..., None] ** exponents  # (..., 8)
        value = np.einsum("...k,...kd->...d", basis, self.coefficients[segment])
        value = value / duration[..., None] ** order
        if order > 0:
            value = np.where((time_s > knots[-1])[..., None], 0.0, value)
        return value


def minimum_snap(points_m, durations_s, start_velocity_mps=None) -> PiecewisePolynomial:
    """The minimum-snap trajectory through points (K + 1, 3) m with segment durations (K,) s.

    start_velocity_mps: (3,) velocity at the first point (default at rest).
    """
    points = np.asarray(points_m, dtype=np.float64)
    durations = np.asarray(durations_s, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) < 2:
        raise TrajectoryPlanningError(f"points must have shape (K+1 >= 2, 3), got {points.shape}")
    if durations.shape != (len(points) - 1,) or not np.all(durations > 0):
        raise TrajectoryPlanningError(
            f"durations must be {len(points) - 1} positive values, got {durations.tolist()}")
    start_velocity = np.zeros(3) if start_velocity_mps is None else np.asarray(start_velocity_mps,
                                                                               dtype=np.float64)
    num_segments = len(durations)
    num_unknowns = NUM_COEFFS * num_segments
    rows, rhs = [], []

    def constraint(entries, value):
        row = np.zeros(num_unknowns)
        for segment, coeff_row in entries:
            row[segment * NUM_COEFFS:(segment + 1) * NUM_COEFFS] += coeff_row
        rows.append(row)
        rhs.append(value)

    for i in range(num_segments):
        constraint([(i, _derivative_row(0, 0.0))], points[i])
        constraint([(i, _derivative_row(0, 1.0))], points[i + 1])
    for order, value in ((1, start_velocity), (2, np.zeros(3)), (3, np.zeros(3))):
        constraint([(0, _derivative_row(order, 0.0) / durations[0] ** order)], value)
    for i in range(num_segments - 1):
        for order in range(1, CONTINUOUS_DERIVATIVES + 1):
            constraint([(i, _derivative_row(order, 1.0) / durations[i] ** order),
                        (i + 1, -_derivative_row(order, 0.0) / durations[i + 1] ** order)],
                       np.zeros(3))

    equality = np.stack(rows)  # (E, 8K)
    values = np.stack(rhs)  # (E, 3)
    cost = np.zeros((num_unknowns, num_unknowns))
    for i, duration in enumerate(durations):
        block = slice(i * NUM_COEFFS, (i + 1) * NUM_COEFFS)
        cost[block, block] = _snap_cost_matrix(duration)
    num_constraints = len(rows)
    kkt = np.zeros((num_unknowns + num_constraints,) * 2)
    kkt[:num_unknowns, :num_unknowns] = 2.0 * cost
    kkt[:num_unknowns, num_unknowns:] = equality.T
    kkt[num_unknowns:, :num_unknowns] = equality
    right = np.concatenate([np.zeros((num_unknowns, 3)), values])
    solution = np.linalg.solve(kkt, right)
    coefficients = solution[:num_unknowns].reshape(num_segments, NUM_COEFFS, 3)
    return PiecewisePolynomial(coefficients, durations)
