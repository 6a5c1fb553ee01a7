"""Import a Wavefront OBJ world (e.g. a Blender export) as an mjquad scene.

The OBJ is read with trimesh; every object/group in it becomes one MJCF mesh asset (inline
vertices and faces) and one static mesh geom: visible, ray-castable, contacts off. The SDF is
baked from the compiled model's triangles; inside/outside is decided by the generalized winding
number of all triangles together (inside when above 1/2), so meshes that are not watertight
(holes, duplicate or flipped faces, objects touching or crossing each other) still get the right
sign, and open sheets such as a one-quad ground plane act as thin surfaces with an unsigned
distance. See mjquad.sdf.bake.

Units and axes: metres, Z up (Blender's exporter must be set to "Up: Z, Forward: Y"); pass
`y_up=True` for files exported with the default Y-up convention.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from mjquad.scene.mjcf import Geom, SceneDescription

MAX_EXTENT_M = 2000.0  # a larger world is almost surely in millimetres or corrupt
NAME_PATTERN = re.compile(r"[^A-Za-z0-9_]+")


class ObjImportError(ValueError):
    """The OBJ file cannot become a scene."""


def read_obj_objects(obj_path, y_up: bool = False) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """Objects of an OBJ file as (name, vertices (V, 3) m Z-up, faces (F, 3) int).

    Raises ObjImportError naming the file for an empty file, no faces, non-finite vertices or
    extents above MAX_EXTENT_M.
    """
    import trimesh  # imported here: only importing needs it

    obj_path = Path(obj_path)
    if not obj_path.is_file():
        raise ObjImportError(f"{obj_path}: file does not exist")
    text = obj_path.read_text(errors="replace")
    if not text.strip():
        raise ObjImportError(f"{obj_path}: file is empty")
    if not re.search(r"^\s*f\s", text, flags=re.MULTILINE):
        raise ObjImportError(f"{obj_path}: no faces ('f' lines) in the file")
    vertex_values = re.findall(r"^\s*v\s+(\S+)\s+(\S+)\s+(\S+)", text, flags=re.MULTILINE)
    try:
        raw = np.asarray(vertex_values, dtype=np.float64).reshape(-1, 3)
    except ValueError as error:
        raise ObjImportError(f"{obj_path}: a vertex ('v' line) is not numeric: {error}") from error
    bad = np.flatnonzero(~np.all(np.isfinite(raw), axis=1))
    if len(bad):
        raise ObjImportError(f"{obj_path}: vertex {bad[0] + 1} is not finite: {raw[bad[0]].tolist()}"
                             f" ({len(bad)} such vertices)")

    loaded = trimesh.load(obj_path, file_type="obj", force="scene", process=False,
                          group_material=False, split_objects=True, split_groups=True)
    objects = []
    for geometry_name, mesh in loaded.geometry.items():
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            continue
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        if y_up:  # Y-up (x, y, z) -> Z-up (x, -z, y)
            vertices = np.stack([vertices[:, 0], -vertices[:, 2], vertices[:, 1]], axis=1)
        objects.append((geometry_name, vertices, np.asarray(mesh.faces, dtype=np.int64)))
    if not objects:
        raise ObjImportError(f"{obj_path}: no faces found in any object")
    all_vertices = np.concatenate([v for _, v, _ in objects])
    extent = all_vertices.max(axis=0) - all_vertices.min(axis=0)
    if extent.max() > MAX_EXTENT_M:
        raise ObjImportError(f"{obj_path}: extent {extent.round(3).tolist()} m exceeds "
                             f"{MAX_EXTENT_M:.0f} m; is the file in millimetres?")
    if extent.max() <= 0.0:
        raise ObjImportError(f"{obj_path}: all vertices coincide, extent {extent.tolist()} m")
    return objects


def _numbers(values) -> str:
    return " ".join(f"{v:.7g}" for v in np.asarray(values).ravel())


def describe_obj_scene(obj_path, name: str, resolution_m: float = 0.1,
                       y_up: bool = False) -> SceneDescription:
    """A scene description of an OBJ world; flight bounds are the mesh's bounding box."""
    objects = read_obj_objects(obj_path, y_up=y_up)
    assets, geoms, used = [], [], set()
    for index, (object_name, vertices, faces) in enumerate(objects):
        base = NAME_PATTERN.sub("_", object_name).strip("_") or "object"
        mesh_name = f"{base}_{index}" if base in used else base
        used.add(mesh_name)
        # inertia="shell": open meshes have no volume; static world geoms need no inertia anyway.
        assets.append(f'<mesh name="{mesh_name}" inertia="shell" vertex="{_numbers(vertices)}" '
                      f'face="{_numbers(faces)}"/>')
        geoms.append(Geom("mesh", mesh_name, (0.0, 0.0, 0.0), (), "mesh"))
    all_vertices = np.concatenate([v for _, v, _ in objects])
    return SceneDescription(
        name=name,
        geoms=tuple(geoms),
        flight_bounds_lo=tuple(all_vertices.min(axis=0)),
        flight_bounds_hi=tuple(all_vertices.max(axis=0)),
        sdf_resolution_m=resolution_m,
        comment=f"imported by mjquad.scene.obj_import from {Path(obj_path).name}",
        extra_assets=tuple(assets),
    )


def import_obj(obj_path, name: str | None = None, resolution_m: float = 0.1,
               output_dir=None, y_up: bool = False, max_memory_mb: float | None = None,
               verbose: bool = False) -> Path:
    """Write output_dir/<name>.xml for an OBJ world and bake its SDF beside it; returns the path.

    output_dir defaults to the package's models/scenes/; name defaults to the file's stem.
    """
    from mjquad.scene.registry import bake_scene_sdf, scenes_dir

    obj_path = Path(obj_path)
    name = name or NAME_PATTERN.sub("_", obj_path.stem)
    if not (resolution_m > 0.0):
        raise ObjImportError(f"{obj_path}: resolution must be > 0 m, got {resolution_m}")
    description = describe_obj_scene(obj_path, name, resolution_m=resolution_m, y_up=y_up)
    output_dir = Path(output_dir) if output_dir is not None else scenes_dir()
    output_dir.mkdir(parents=True, exist_ok=True)
    xml_path = output_dir / f"{name}.xml"
    xml_path.write_text(description.to_mjcf())
    bake_scene_sdf(xml_path, max_memory_mb=max_memory_mb, verbose=verbose)
    return xml_path
