"""OBJ import: an exported primitive scene comes back with the same SDF; bad files are named."""

import igl
import mujoco
import numpy as np
import pytest
import trimesh

from mjquad.cli import main as mjquad_main
from mjquad.scene.mjcf import SceneDescription, box, ground_plane, vertical_capsule
from mjquad.scene.obj_import import ObjImportError, import_obj, read_obj_objects
from mjquad.scene.registry import load_scene

RESOLUTION_M = 0.1
HALF_VOXEL_DIAGONAL_M = RESOLUTION_M * np.sqrt(3) / 2
TESSELLATION_ERROR_M = 0.005  # capsule facets (64 segments) against the true capsule


def primitive_scene() -> SceneDescription:
    return SceneDescription(
        name="blocks",
        geoms=(ground_plane(4, 4),
               box("crate", (1.0, 0.5, 0.6), (0.5, 0.4, 0.6), "wall", yaw_rad=0.4),
               box("beam", (-1.0, 1.0, 1.6), (0.8, 0.15, 0.15), "wall"),
               vertical_capsule("pole", -1.0, -1.0, 0.0, 2.0, 0.3, "trunk")),
        flight_bounds_lo=(-2.0, -2.0, 0.0), flight_bounds_hi=(2.0, 2.0, 2.5))


def export_obj(path, drop_faces: bool = False):
    """The primitive scene as a Blender-like OBJ: one object per obstacle, a ground quad.

    Returns the dropped triangles as (vertices (V, 3), faces (F, 3)), or None.
    """
    crate = trimesh.creation.box((1.0, 0.8, 1.2))
    crate.apply_transform(trimesh.transformations.rotation_matrix(0.4, (0, 0, 1)))
    crate.apply_translation((1.0, 0.5, 0.6))
    beam = trimesh.creation.box((1.6, 0.3, 0.3))
    beam.apply_translation((-1.0, 1.0, 1.6))
    pole = trimesh.creation.capsule(height=2.0, radius=0.3, count=(64, 64))
    pole.apply_translation((-1.0, -1.0, 1.0))
    ground = trimesh.Trimesh(vertices=[[-2.5, -2.5, 0], [2.5, -2.5, 0], [2.5, 2.5, 0],
                                       [-2.5, 2.5, 0]], faces=[[0, 1, 2], [0, 2, 3]])
    dropped = None
    if drop_faces:  # not watertight: a triangle missing from the crate, two from the beam
        holes = [trimesh.Trimesh(crate.vertices, crate.faces[:1], process=False),
                 trimesh.Trimesh(beam.vertices, beam.faces[:2], process=False)]
        dropped = trimesh.util.concatenate(holes)
        crate.update_faces(np.arange(1, len(crate.faces)))
        beam.update_faces(np.arange(2, len(beam.faces)))
    trimesh.Scene({"crate": crate, "beam": beam, "pole": pole, "ground": ground}).export(path)
    return None if dropped is None else (np.asarray(dropped.vertices), np.asarray(dropped.faces))


@pytest.mark.parametrize("drop_faces", [False, True])
def test_imported_mesh_scene_matches_the_primitive_scene(tmp_path, drop_faces):
    dropped = export_obj(tmp_path / "blocks.obj", drop_faces)
    xml_path = import_obj(tmp_path / "blocks.obj", name="blocks", resolution_m=RESOLUTION_M,
                          output_dir=tmp_path)
    scene = load_scene(xml_path)
    model = mujoco.MjModel.from_xml_path(str(xml_path))
    assert model.nmesh == 4 and model.nmat >= 1
    assert np.all(model.geom_type == mujoco.mjtGeom.mjGEOM_MESH)
    assert np.all(model.geom_contype == 0) and np.all(model.geom_conaffinity == 0)

    points = np.random.default_rng(0).uniform((-1.9, -1.9, 0.05), (1.9, 1.9, 2.4), (20000, 3))
    exact = primitive_scene().primitives().sdf(points)
    query = scene.sdf.query(points)
    # Outside the obstacles both are the distance to the nearest surface, except where that
    # surface is a dropped face: there the mesh only has the hole's rim.
    away_from_holes = np.ones(len(points), dtype=bool)
    if dropped is not None:
        to_hole_m = np.sqrt(igl.point_mesh_squared_distance(points, *dropped)[0])
        away_from_holes = to_hole_m > np.abs(exact) + 0.05
    outside = (exact >= 0.0) & away_from_holes
    assert np.abs(query - exact)[outside].max() <= HALF_VOXEL_DIAGONAL_M + TESSELLATION_ERROR_M
    # Inside, depths differ where objects overlap (the pole stands through the ground sheet),
    # but the sign agrees (the winding number blurs only right at a hole).
    deep = (exact < -(HALF_VOXEL_DIAGONAL_M + TESSELLATION_ERROR_M)) & away_from_holes
    assert deep.sum() > 100 and np.all(query[deep] < 0.0)
    inside = np.array([[1.0, 0.5, 0.6], [-1.0, 1.0, 1.6], [-1.0, -1.0, 1.0]])
    assert np.all(scene.sdf.query(inside) < -0.1)


def test_cli_import_writes_the_scene(tmp_path):
    export_obj(tmp_path / "world.obj")
    code = mjquad_main(["scene", "import", str(tmp_path / "world.obj"), "--name", "mine",
                        "--resolution", "0.2", "-o", str(tmp_path)])
    assert code == 0
    scene = load_scene(tmp_path / "mine.xml")
    assert scene.sdf.spacing_m == 0.2
    # The volume starts at the ground quad, not at the pole's bottom cap 0.3 m below it.
    np.testing.assert_allclose(scene.flight_bounds_lo, [-2.5, -2.5, 0.0], atol=1e-6)
    np.testing.assert_allclose(scene.flight_bounds_hi, [2.5, 2.5, 2.3], atol=1e-6)


def test_y_up_files_are_turned_z_up(tmp_path):
    path = tmp_path / "yup.obj"
    path.write_text("o tri\nv 0 0 0\nv 1 0 0\nv 0 5 -2\nf 1 2 3\n")
    (_, vertices, _, rgba), = read_obj_objects(path, y_up=True)
    assert rgba is None
    np.testing.assert_allclose(vertices[2], [0.0, 2.0, 5.0])


@pytest.mark.parametrize("text, message", [
    ("", r"bad\.obj: file is empty"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\n", r"bad\.obj: no faces"),
    ("v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n", r"bad\.obj: vertex 2 is not finite: \[nan, 0.0, 0.0\]"),
    ("v 0 0 0\nv 5000 0 0\nv 0 1 0\nf 1 2 3\n", r"bad\.obj: extent \[5000.0, 1.0, 0.0\] m exceeds"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\no b\nf 1 2 9\n",
     r"bad\.obj: line 6: face 2 uses vertex 9, but the file has 3 vertices \('v' lines\)$"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -4\n", r"bad\.obj: line 4: face 1 uses vertex -4, but"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x/1\n",
     r"bad\.obj: line 4: face 1 has a vertex reference 'x/1' that is not an integer$"),
])
def test_bad_files_are_named_with_the_value(tmp_path, text, message):
    path = tmp_path / "bad.obj"
    path.write_text(text)
    with pytest.raises(ObjImportError, match=message):
        import_obj(path, output_dir=tmp_path)
