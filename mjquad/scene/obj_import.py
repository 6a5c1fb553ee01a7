"""Import a Wavefront OBJ world (e.g. a Blender export) as an mjquad scene.

The OBJ is read with trimesh; every object/group in it becomes one MJCF mesh asset (inline
vertices and faces) and one static mesh geom: visible, ray-castable, contacts off, coloured by
its .mtl diffuse colour when the file has one. The SDF is baked from the compiled model's
triangles; inside/outside is decided by the generalized winding number of all triangles together
(inside when above 1/2), so meshes that are not watertight (holes, duplicate or flipped faces,
objects touching or crossing each other) still get the right sign, and open sheets such as a
one-quad ground plane act as thin surfaces with an unsigned distance. See mjquad.sdf.bake.

The flight volume is the bounding box of the world's objects, starting at its floor and leaving
out stray objects (below the floor or far from the rest; mjquad.scene.world_layout), unless
given; a pad grows it (or, negative, shrinks it) on every side. Roofs and ceilings go into the
geom group overview renders hide. Objects without faces (curves, points) are skipped. Every such
decision is reported as a note.

Scenes are written to the user's scenes folder (mjquad.paths.user_scenes_dir) unless another is
given, never into the package. A failed or refused import leaves no file behind.

Units and axes: metres, Z up (Blender's exporter must be set to "Up: Z, Forward: Y"); pass
`y_up=True` for files exported with the default Y-up convention.
"""

from __future__ import annotations

import contextlib
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from mjquad.scene import world_layout
from mjquad.scene.mjcf import CEILING_GROUP, OBSTACLE_GROUP, Geom, SceneDescription

MAX_EXTENT_M = 2000.0  # a larger world is almost surely in millimetres or corrupt
NAME_PATTERN = re.compile(r"[^A-Za-z0-9_]+")


class ObjImportError(ValueError):
    """The OBJ file cannot become a scene."""


class ObjObject(NamedTuple):
    """One object of an OBJ file: vertices (V, 3) m Z-up, faces (F, 3) int, and its .mtl
    diffuse colour rgba (4,) in [0, 1], or None without one."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    rgba: tuple[float, float, float, float] | None


@dataclass(frozen=True)
class _Block:
    """An object ('o') or group ('g') of the file as written: where it starts and what it has."""

    name: str
    line: int
    faces: int = 0
    lines: int = 0
    points: int = 0


def _face_vertex(token: str) -> int:
    return int(token.split("/", 1)[0])


def scan_obj_text(obj_path, text: str) -> list[_Block]:
    """The objects of an OBJ text with their face/line/point counts; checks every face's vertex
    indices (1-based, negative relative) and raises ObjImportError naming the line and face."""
    total_vertices = len(re.findall(r"^\s*v\s", text, flags=re.MULTILINE))
    blocks: list[dict] = []
    vertices_so_far = 0
    face_number = 0
    for number, raw in enumerate(text.splitlines(), start=1):
        tokens = raw.split()
        if not tokens:
            continue
        key = tokens[0]
        if key == "v":
            vertices_so_far += 1
        elif key in ("o", "g") and len(tokens) > 1:
            name = " ".join(tokens[1:])
            if key == "g" and blocks and blocks[-1]["key"] == "o" and not any(
                    blocks[-1][k] for k in ("faces", "lines", "points")):
                continue  # Blender writes "o Name" then "g Name_Material": one object
            blocks.append({"key": key, "name": name, "line": number, "faces": 0, "lines": 0,
                           "points": 0})
        elif key in ("f", "l", "p"):
            if not blocks:
                blocks.append({"key": "o", "name": "object", "line": number, "faces": 0,
                               "lines": 0, "points": 0})
            blocks[-1]["faces" if key == "f" else "lines" if key == "l" else "points"] += 1
            if key != "f":
                continue
            face_number += 1
            for token in tokens[1:]:
                try:
                    index = _face_vertex(token)
                except ValueError:
                    raise ObjImportError(f"{obj_path}: line {number}: face {face_number} has a "
                                         f"vertex reference {token!r} that is not an integer"
                                         ) from None
                resolved = vertices_so_far + index + 1 if index < 0 else index
                if index == 0 or not 1 <= resolved <= total_vertices:
                    raise ObjImportError(
                        f"{obj_path}: line {number}: face {face_number} uses vertex {index}, but "
                        f"the file has {total_vertices} vertices ('v' lines)")
    return [_Block(b["name"], b["line"], b["faces"], b["lines"], b["points"]) for b in blocks]


def _skip_reason(block: _Block) -> str:
    if block.lines and block.points:
        return "lines and points only (a curve?), no faces"
    if block.lines:
        return "lines only (a curve?), no faces"
    if block.points:
        return "points only, no faces"
    return "empty, no faces"


def _mtl_rgba(mesh) -> tuple[float, float, float, float] | None:
    """The diffuse colour of a trimesh mesh's .mtl material, or None when it has none."""
    material = getattr(getattr(mesh, "visual", None), "material", None)
    if material is None or getattr(mesh.visual, "kind", None) != "texture":
        return None
    color = np.asarray(material.main_color, dtype=np.float64) / 255.0
    return tuple(float(c) for c in color[:4])


def read_obj_objects(obj_path, y_up: bool = False, notes: list | None = None) -> list[ObjObject]:
    """Objects of an OBJ file that have faces, Z-up.

    Raises ObjImportError naming the file for an empty file, no faces, non-finite vertices, a
    face index out of range (with its line) or extents above MAX_EXTENT_M. notes: a list that
    gets one line per skipped object (name, line and why).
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
    for block in scan_obj_text(obj_path, text):
        if block.faces == 0 and notes is not None:
            notes.append(f"skipped object '{block.name}' (line {block.line}): "
                         f"{_skip_reason(block)}")

    loaded = trimesh.load(obj_path, file_type="obj", force="scene", process=False,
                          group_material=False, split_objects=True, split_groups=True)
    objects = []
    for geometry_name, mesh in loaded.geometry.items():
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            if notes is not None:
                notes.append(f"skipped object '{geometry_name}': no faces")
            continue
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        if y_up:  # Y-up (x, y, z) -> Z-up (x, -z, y)
            vertices = np.stack([vertices[:, 0], -vertices[:, 2], vertices[:, 1]], axis=1)
        objects.append(ObjObject(geometry_name, vertices, np.asarray(mesh.faces, dtype=np.int64),
                                 _mtl_rgba(mesh)))
    if not objects:
        raise ObjImportError(f"{obj_path}: no faces found in any object")
    all_vertices = np.concatenate([o.vertices for o in objects])
    extent = all_vertices.max(axis=0) - all_vertices.min(axis=0)
    if extent.max() > MAX_EXTENT_M:
        raise ObjImportError(f"{obj_path}: extent {extent.round(3).tolist()} m exceeds "
                             f"{MAX_EXTENT_M:.0f} m; is the file in millimetres?")
    if extent.max() <= 0.0:
        raise ObjImportError(f"{obj_path}: all vertices coincide, extent {extent.tolist()} m")
    return objects


def _numbers(values) -> str:
    return " ".join(f"{v:.7g}" for v in np.asarray(values).ravel())


def flight_volume(obj_path, objects, bounds=None, pad_m: float = 0.0,
                  notes: list | None = None) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """Flight volume (lo (3,), hi (3,)) m of the objects and the indices of roofs/ceilings.

    bounds: (xmin, ymin, zmin, xmax, ymax, zmax) m, or None for the default of the module
    docstring; pad_m grows it on every side. notes gets the stray objects and the volume.
    """
    layout_objects = [(o.name, o.vertices, o.faces) for o in objects]
    floor_z = world_layout.find_floor(layout_objects)
    stray = world_layout.stray_objects(layout_objects, floor_z)
    keep = np.array([i not in stray for i in range(len(objects))])
    if not keep.any():
        keep[:] = True
    for index, why in stray.items():
        if notes is not None:
            notes.append(f"stray object '{objects[index].name}': {why}; left out of the flight "
                         "volume")
    if bounds is None:
        lo, hi = world_layout.default_flight_volume(layout_objects, keep, floor_z)
        source = ("bounding box of the objects" + ("" if floor_z is None else
                                                   f" from the floor at z = {floor_z:.2f} m"))
    else:
        values = np.asarray(bounds, dtype=np.float64).reshape(-1)
        if values.shape != (6,) or not np.all(np.isfinite(values)):
            raise ObjImportError(f"{obj_path}: bounds must be 6 finite numbers xmin ymin zmin "
                                 f"xmax ymax zmax, got {np.asarray(bounds).tolist()}")
        lo, hi = values[:3], values[3:]
        source = "given bounds"
    if not np.isfinite(pad_m):
        raise ObjImportError(f"{obj_path}: pad must be a finite number of metres, got {pad_m}")
    lo, hi = lo - pad_m, hi + pad_m
    if np.any(hi <= lo):
        raise ObjImportError(f"{obj_path}: flight volume {lo.round(3).tolist()} .. "
                             f"{hi.round(3).tolist()} m ({source}, pad {pad_m} m) is empty")
    if notes is not None:
        notes.append(f"flight volume {lo.round(3).tolist()} .. {hi.round(3).tolist()} m "
                     f"({source}" + (f", pad {pad_m} m" if pad_m else "") + ")")
    return lo, hi, world_layout.roof_objects(layout_objects, floor_z, keep)


def describe_obj_scene(obj_path, name: str, resolution_m: float = 0.1, y_up: bool = False,
                       bounds=None, pad_m: float = 0.0,
                       notes: list | None = None) -> SceneDescription:
    """A scene description of an OBJ world (module docstring); notes gets one line per skipped
    or stray object, roof, up-axis doubt and the flight volume."""
    objects = read_obj_objects(obj_path, y_up=y_up, notes=notes)
    warning = world_layout.up_axis_warning([(o.name, o.vertices, o.faces) for o in objects], y_up)
    if warning and notes is not None:
        notes.append(f"warning: {warning}")
    lo, hi, roofs = flight_volume(obj_path, objects, bounds, pad_m, notes)
    if roofs and notes is not None:
        notes.append("roofs and ceilings (hidden in overview renders): "
                     + ", ".join(objects[i].name for i in roofs))
    assets, geoms, used = [], [], set()
    for index, obj in enumerate(objects):
        base = NAME_PATTERN.sub("_", obj.name).strip("_") or "object"
        mesh_name = f"{base}_{index}" if base in used else base
        used.add(mesh_name)
        # inertia="shell": open meshes have no volume; static world geoms need no inertia anyway.
        assets.append(f'<mesh name="{mesh_name}" inertia="shell" vertex="{_numbers(obj.vertices)}" '
                      f'face="{_numbers(obj.faces)}"/>')
        material = "mesh"
        if obj.rgba is not None:
            material = f"mtl_{mesh_name}"
            assets.append(f'<material name="{material}" rgba="{_numbers(obj.rgba)}" '
                          'specular="0.1" shininess="0.1"/>')
        group = CEILING_GROUP if index in roofs else OBSTACLE_GROUP
        geoms.append(Geom("mesh", mesh_name, (0.0, 0.0, 0.0), (), material, group=group))
    return SceneDescription(
        name=name,
        geoms=tuple(geoms),
        flight_bounds_lo=tuple(lo),
        flight_bounds_hi=tuple(hi),
        sdf_resolution_m=resolution_m,
        comment=f"imported by mjquad.scene.obj_import from {Path(obj_path).name}",
        extra_assets=tuple(assets),
    )


def import_obj(obj_path, name: str | None = None, resolution_m: float = 0.1,
               output_dir=None, y_up: bool = False, max_memory_mb: float | None = None,
               bounds=None, pad_m: float = 0.0, notes: list | None = None) -> Path:
    """Write output_dir/<name>.xml for an OBJ world and bake its SDF beside it; returns the path.

    output_dir defaults to the user's scenes folder (mjquad.paths.user_scenes_dir); name
    defaults to the file's stem and must not be a shipped scene's. bounds, pad_m: the flight
    volume (flight_volume). notes: a list that gets the import's notes (describe_obj_scene).
    When anything fails (a bad file, an SDF above max_memory_mb) nothing is left behind.
    """
    from mjquad.fileio import atomic_write_text
    from mjquad.paths import user_scenes_dir
    from mjquad.scene.registry import SDF_SUFFIX, bake_scene_sdf, scenes_dir

    obj_path = Path(obj_path)
    name = name or NAME_PATTERN.sub("_", obj_path.stem)
    if not (resolution_m > 0.0):
        raise ObjImportError(f"{obj_path}: resolution must be > 0 m, got {resolution_m}")
    shipped = scenes_dir() / f"{name}.xml"
    if shipped.is_file():
        raise ObjImportError(f"{obj_path}: scene name '{name}' is a shipped scene ({shipped}); "
                             "choose another name")
    description = describe_obj_scene(obj_path, name, resolution_m=resolution_m, y_up=y_up,
                                     bounds=bounds, pad_m=pad_m, notes=notes)
    output_dir = Path(output_dir) if output_dir is not None else user_scenes_dir()
    xml_path = output_dir / f"{name}.xml"
    # Written and baked under a hidden name, renamed when the bake succeeded: a failed, refused
    # or killed import leaves no scene that `scene list` or `scene bake` would trip over, and an
    # earlier import of the same name stays as it was. The SDF's hash does not depend on the name.
    staged_xml = output_dir / f".{name}.importing.xml"
    staged_sdf = staged_xml.with_name(staged_xml.stem + SDF_SUFFIX)
    try:
        atomic_write_text(staged_xml, description.to_mjcf())
        began = time.perf_counter()
        grid, _ = bake_scene_sdf(staged_xml, max_memory_mb=max_memory_mb)
        if notes is not None:
            notes.append(f"baked the SDF: {grid.shape} voxels at {grid.spacing_m} m, "
                         f"{grid.nbytes / 2**20:.1f} MB, {time.perf_counter() - began:.2f} s")
        if staged_sdf.is_file():
            staged_sdf.replace(xml_path.with_name(xml_path.stem + SDF_SUFFIX))
        staged_xml.replace(xml_path)
    finally:
        for path in (staged_xml, staged_sdf):
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
    return xml_path
