"""Offscreen overview image of a scene, optionally with a track's waypoints and guiding path.

Uses mujoco.Renderer (set MUJOCO_GL=egl for headless machines; it works on CPU through llvmpipe).
Ceilings and roofs (geom group 3) are hidden so the camera sees inside; a cutaway height also
removes every triangle and geom above it, for worlds whose roof is part of one mesh.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from mjquad.scene.mjcf import CEILING_GROUP

WAYPOINT_RGBA = np.array([0.1, 0.4, 1.0, 0.8], dtype=np.float32)
START_RGBA = np.array([0.1, 0.9, 0.2, 1.0], dtype=np.float32)
PATH_RGBA = np.array([0.05, 0.05, 0.05, 1.0], dtype=np.float32)


def overview_camera(lo, hi, azimuth_deg=-60.0, elevation_deg=-55.0) -> mujoco.MjvCamera:
    """A free camera looking at the centre of the box [lo, hi] (m) from far enough to see it."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.lookat[:] = (lo + hi) / 2
    camera.distance = 0.95 * float(np.linalg.norm(hi - lo))
    camera.azimuth = azimuth_deg
    camera.elevation = elevation_deg
    return camera


def _add_geom(scene: mujoco.MjvScene, kind, size, pos, mat, rgba) -> mujoco.MjvGeom | None:
    if scene.ngeom >= scene.maxgeom:
        return None
    geom = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(geom, kind, np.asarray(size, dtype=np.float64),
                        np.asarray(pos, dtype=np.float64), np.asarray(mat, dtype=np.float64),
                        np.asarray(rgba, dtype=np.float32))
    scene.ngeom += 1
    return geom


def add_polyline(scene: mujoco.MjvScene, points, width_m: float, rgba) -> None:
    """Draw consecutive points (N, 3) (m) as capsules of radius width_m."""
    for a, b in zip(points[:-1], points[1:]):
        geom = _add_geom(scene, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3),
                         np.eye(3).ravel(), rgba)
        if geom is None:
            return
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, width_m,
                             np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))


def add_waypoint(scene: mujoco.MjvScene, position, direction, tolerance_m: float) -> None:
    """A waypoint as a flat disc of radius tolerance_m facing its passing direction."""
    direction = np.asarray(direction, dtype=np.float64)
    direction = direction / max(np.linalg.norm(direction), 1e-9)
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, _quat_z_to(direction))
    _add_geom(scene, mujoco.mjtGeom.mjGEOM_CYLINDER, (tolerance_m, tolerance_m, 0.03), position,
              mat, WAYPOINT_RGBA)


def _quat_z_to(direction) -> np.ndarray:
    """Quaternion rotating +z onto the unit vector `direction`."""
    quat = np.zeros(4)
    mujoco.mju_quatZ2Vec(quat, direction)
    return quat


def cut_away(model: mujoco.MjModel, data: mujoco.MjData, height_m: float) -> int:
    """Remove from the model's drawing everything entirely above height_m (world z, m).

    Mesh geoms lose the triangles whose three corners lie above it (their faces are reordered
    in place, kept ones first); other geoms whose bounding sphere lies above it, and meshes left
    without triangles, move to the hidden group. Edits the model (draw it, do not simulate it)
    after mj_forward(model, data); returns the number of triangles removed.
    """
    removed = 0
    for geom in range(model.ngeom):
        centre_z = float(data.geom_xpos[geom, 2])
        if model.geom_type[geom] != mujoco.mjtGeom.mjGEOM_MESH:
            if centre_z - float(model.geom_rbound[geom]) > height_m:
                model.geom_group[geom] = CEILING_GROUP
            continue
        mesh = model.geom_dataid[geom]
        v0, f0, nf = model.mesh_vertadr[mesh], model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
        faces = model.mesh_face[f0:f0 + nf]  # (nf, 3) vertex indices of this mesh
        rotation = data.geom_xmat[geom].reshape(3, 3)
        corner_z = (model.mesh_vert[v0 + faces] @ rotation[2]) + centre_z  # (nf, 3)
        keep = ~np.all(corner_z > height_m, axis=1)
        if keep.all():
            continue
        removed += int((~keep).sum())
        if not keep.any():
            model.geom_group[geom] = CEILING_GROUP
            continue
        order = np.concatenate([np.flatnonzero(keep), np.flatnonzero(~keep)])
        for field in (model.mesh_face, model.mesh_facenormal, model.mesh_facetexcoord):
            if len(field) >= f0 + nf:
                field[f0:f0 + nf] = field[f0:f0 + nf][order]
        model.mesh_facenum[mesh] = int(keep.sum())
    return removed


def render_overview(xml_path, output_path, track=None, width=1280, height=960,
                    camera: mujoco.MjvCamera | None = None, flight_bounds=None,
                    cutaway_m: float | None = None) -> np.ndarray:
    """Render the scene at xml_path to an image file (PNG); returns the (H, W, 3) uint8 pixels.

    track: optional mjquad.track.Track (start_position (3,), waypoint_positions (K, 3),
    waypoint_directions (K, 3), waypoint_tolerances_m (K,), guiding_path (P, 3)).
    cutaway_m: remove everything above this height (cut_away).
    """
    model = mujoco.MjModel.from_xml_path(str(xml_path))
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    if cutaway_m is not None:
        cut_away(model, data, cutaway_m)
    if camera is None:
        lo, hi = flight_bounds if flight_bounds is not None else _model_extent(model)
        camera = overview_camera(lo, hi)
    option = mujoco.MjvOption()
    option.geomgroup[CEILING_GROUP] = 0
    with mujoco.Renderer(model, height=height, width=width) as renderer:
        renderer.update_scene(data, camera=camera, scene_option=option)
        if track is not None:
            _draw_track(renderer.scene, track)
        pixels = renderer.render()
    _write_png(output_path, pixels)
    return pixels


def _model_extent(model):
    centre = np.asarray(model.stat.center)
    return centre - model.stat.extent / 2, centre + model.stat.extent / 2


def _draw_track(scene: mujoco.MjvScene, track) -> None:
    _add_geom(scene, mujoco.mjtGeom.mjGEOM_SPHERE, (0.25, 0, 0), track.start_position,
              np.eye(3).ravel(), START_RGBA)
    for position, direction, tolerance_m in zip(track.waypoint_positions,
                                                track.waypoint_directions,
                                                track.waypoint_tolerances_m):
        add_waypoint(scene, position, direction, float(tolerance_m))
    path = np.asarray(track.guiding_path, dtype=np.float64)
    if len(path) > 1:
        add_polyline(scene, path, 0.05, PATH_RGBA)


def _write_png(path, pixels) -> None:
    import mediapy  # imported here: only writing images needs it

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    mediapy.write_image(str(path), pixels)
