"""Where the depth camera looks in flight: the elevation of its optical axis above the horizon.

A quadrotor tilts its thrust, and with it its body, towards where it accelerates; at speed, drag
holds it tilted. A camera fixed along body x (TaskConfig.depth_pitch_deg 0, the thesis's) then
looks down at the ground ahead. `camera_view_by_speed` measures this on a flight log
(mjquad.evaluation.rollout.FlightLog): per band of speed, the axis's mean elevation and its 10th
and 90th percentiles, and the share of the time in which even the top of the image looks below
the horizon (axis elevation + half the vertical field of view < 0), i.e. the camera sees nothing
at or above its own height.
"""

from __future__ import annotations

import math

import numpy as np

from mjquad.quad.controller import quat_to_rotation

SPEED_BANDS_MPS = (0.0, 4.0, 8.0, 10.0, 12.0, 15.0, math.inf)


def camera_axis_elevation_deg(quaternion, pitch_deg: float) -> np.ndarray:
    """Elevation (deg, + up) above the horizontal plane of the optical axis of a camera that
    looks along body x tilted up by pitch_deg, for body attitudes quaternion (..., 4) [w, x, y, z]."""
    pitch = math.radians(pitch_deg)
    axis_body = np.array([math.cos(pitch), 0.0, math.sin(pitch)])
    axis_world = quat_to_rotation(np.asarray(quaternion, dtype=float), np) @ axis_body
    return np.degrees(np.arcsin(np.clip(axis_world[..., 2], -1.0, 1.0)))


def camera_view_by_speed(log, pitch_deg: float, fov_deg: float,
                         bands=SPEED_BANDS_MPS) -> list[dict]:
    """Rows per speed band [low, high) of the valid samples of `log` (samples after the start):
    time share, mean, 10th and 90th percentile of the camera axis's elevation (deg), and the
    share of the band's samples in which the top of the image looks below the horizon."""
    valid = log.valid()[:, 1:]
    speed = np.linalg.norm(log.velocity_mps[:, 1:], axis=-1)[valid]
    elevation = camera_axis_elevation_deg(log.quaternion[:, 1:], pitch_deg)[valid]
    rows = []
    for low, high in zip(bands[:-1], bands[1:]):
        chosen = (speed >= low) & (speed < high)
        if not chosen.any():
            continue
        band = elevation[chosen]
        rows.append({"speed_mps": f"{low:g}-{high:g}" if math.isfinite(high) else f">= {low:g}",
                     "time_share": float(chosen.mean()),
                     "axis_elevation_deg": float(band.mean()),
                     "p10_deg": float(np.percentile(band, 10)),
                     "p90_deg": float(np.percentile(band, 90)),
                     "image_below_horizon": float(np.mean(band + 0.5 * fov_deg < 0.0))})
    return rows
