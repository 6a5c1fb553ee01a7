"""Where the depth camera looks in flight: the elevation of its optical axis above the horizon.

A quadrotor tilts its thrust, and with it its body, towards where it accelerates; at speed, drag
holds it tilted. A camera fixed along body x (TaskConfig.depth_pitch_deg 0, the thesis's) then
looks down at the ground ahead. `camera_view_by_speed` measures this on a flight log
(mjquad.evaluation.rollout.FlightLog): per band of speed, the axis's mean elevation and its 10th
and 90th percentiles, and the share of the time in which every ray of the depth grid points
below the horizon, i.e. the camera sees nothing at or above its own height. The camera is the
task's own (mjquad.quad.depth: its rotation in the body and its ray directions).
"""

from __future__ import annotations

import math

import numpy as np

from mjquad.quad.controller import quat_to_rotation
from mjquad.quad.depth import camera_rotation_body, ray_directions_body
from mjquad.quad.model import DepthCameraConfig

SPEED_BANDS_MPS = (0.0, 4.0, 8.0, 10.0, 12.0, 15.0, math.inf)


def _elevation_deg(rotation, directions_body) -> np.ndarray:
    """Elevation (deg, + up) above the horizontal plane of body-frame unit directions (D, 3)
    under body-to-world rotations (..., 3, 3): (..., D)."""
    world_z = rotation[..., 2, :] @ np.asarray(directions_body).T
    return np.degrees(np.arcsin(np.clip(world_z, -1.0, 1.0)))


def camera_axis_elevation_deg(quaternion, camera: DepthCameraConfig) -> np.ndarray:
    """Elevation (deg, + up) of the camera's optical axis (camera -z) for body attitudes
    quaternion (..., 4) [w, x, y, z]: (...,)."""
    axis_body = -camera_rotation_body(camera)[:, 2]
    rotation = quat_to_rotation(np.asarray(quaternion, dtype=float), np)
    return _elevation_deg(rotation, axis_body[None])[..., 0]


def camera_view_by_speed(log, camera: DepthCameraConfig, bands=SPEED_BANDS_MPS) -> list[dict]:
    """Rows per speed band [low, high) of the valid samples of `log` (samples after the start):
    time share, mean, 10th and 90th percentile of the camera axis's elevation (deg), and the
    share of the band's samples in which every ray of the depth grid points below the horizon."""
    valid = log.valid()[:, 1:]
    speed = np.linalg.norm(log.velocity_mps[:, 1:], axis=-1)[valid]
    quaternion = log.quaternion[:, 1:][valid]
    elevation = camera_axis_elevation_deg(quaternion, camera)
    rotation = quat_to_rotation(np.asarray(quaternion, dtype=float), np)
    highest_ray = _elevation_deg(rotation, ray_directions_body(camera)).max(axis=-1)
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
                     "image_below_horizon": float(np.mean(highest_ray[chosen] < 0.0))})
    return rows
