"""A user's own world: found by name from the user data folder and $MJQUAD_PATH; the import
reports what it skipped, finds the floor, stray objects, roofs and a doubtful up axis, keeps .mtl
colours, takes a given or padded flight volume and leaves nothing behind when it fails."""

import mujoco
import numpy as np
import pytest

from mjquad.cli import main as mjquad_main
from mjquad.paths import scene_dirs, user_data_dir, user_scenes_dir
from mjquad.scene.mjcf import CEILING_GROUP, OBSTACLE_GROUP
from mjquad.scene.obj_import import ObjImportError, describe_obj_scene, import_obj
from mjquad.scene.registry import SceneError, list_scenes, resolve_scene_path
from mjquad.scene.render import render_overview
from mjquad.sdf.bake import SDFMemoryError
from user_world import COLUMN_RGB, hall_meshes, write_hall, write_obj

CURVE = "o Curve.001\nv 0 0 1\nv 1 0 1\nl 13 14\n"


@pytest.fixture
def user_dir(tmp_path, monkeypatch):
    folder = tmp_path / "user"
    monkeypatch.setenv("MJQUAD_USER_DIR", str(folder))
    return folder


def test_import_goes_to_the_user_folder_and_is_found_by_name(tmp_path, user_dir, capsys):
    write_hall(tmp_path / "hall.obj")
    assert mjquad_main(["scene", "import", str(tmp_path / "hall.obj"), "--resolution", "0.2"]) == 0
    assert user_scenes_dir() == user_dir / "scenes"
    assert sorted(p.name for p in (user_dir / "scenes").iterdir()) == ["hall.sdf.npz", "hall.xml"]
    assert resolve_scene_path("hall") == user_dir / "scenes" / "hall.xml"
    assert "hall" in list_scenes() and "forest" in list_scenes()
    out = capsys.readouterr().out
    assert f"wrote {user_dir / 'scenes' / 'hall.xml'}; its tracks go into {user_dir / 'tracks'}" in out
    assert mjquad_main(["scene", "list"]) == 0
    assert f"({user_dir / 'scenes'})" in capsys.readouterr().out


def test_mjquad_path_folders_come_first(tmp_path, user_dir, monkeypatch):
    extra = tmp_path / "team"
    write_hall(tmp_path / "hall.obj")
    import_obj(tmp_path / "hall.obj", resolution_m=0.2)
    import_obj(tmp_path / "hall.obj", resolution_m=0.2, output_dir=extra / "scenes")
    monkeypatch.setenv("MJQUAD_PATH", f"{tmp_path / 'missing'}:{extra}")
    assert scene_dirs()[:2] == [tmp_path / "missing" / "scenes", extra / "scenes"]
    assert scene_dirs()[2] == user_data_dir() / "scenes"
    assert resolve_scene_path("hall") == extra / "scenes" / "hall.xml"
    with pytest.raises(SceneError, match=r"unknown scene 'moon'; available scenes: .*hall.* "
                                         r"\(searched .*team/scenes"):
        resolve_scene_path("moon")


def test_failed_and_refused_imports_leave_nothing(tmp_path, user_dir):
    bad = tmp_path / "bad.obj"
    bad.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n")
    with pytest.raises(ObjImportError, match="line 4: face 1 uses vertex 7"):
        import_obj(bad)
    write_hall(tmp_path / "hall.obj")
    with pytest.raises(SDFMemoryError, match="above the limit of 1 MB"):
        import_obj(tmp_path / "hall.obj", resolution_m=0.02, max_memory_mb=1.0)
    assert not (user_dir / "scenes").exists() or list((user_dir / "scenes").iterdir()) == []
    assert "hall" not in list_scenes()
    with pytest.raises(ObjImportError, match=r"scene name 'forest' is a shipped scene"):
        import_obj(tmp_path / "hall.obj", name="forest")


def test_notes_name_skipped_stray_and_roof_objects_and_the_volume(tmp_path):
    write_hall(tmp_path / "hall.obj", stray=True, extra=CURVE)
    curve_line = (tmp_path / "hall.obj").read_text().splitlines().index("o Curve.001") + 1
    notes = []
    description = describe_obj_scene(tmp_path / "hall.obj", "hall", notes=notes)
    assert notes == [
        f"skipped object 'Curve.001' (line {curve_line}): lines only (a curve?), no faces",
        "stray object 'Stray': below the floor at z = 0.00 m (its top is at z = -0.25 m); left "
        "out of the flight volume",
        "flight volume [-1.0, -3.0, 0.0] .. [9.0, 3.0, 3.2] m (bounding box of the objects from "
        "the floor at z = 0.00 m)",
        "roofs and ceilings (hidden in overview renders): Slab",
    ]
    groups = {geom.name: geom.group for geom in description.geoms}
    assert groups == {"Floor": OBSTACLE_GROUP, "Column_000": OBSTACLE_GROUP,
                      "Column_001": OBSTACLE_GROUP, "Column_002": OBSTACLE_GROUP,
                      "Slab": CEILING_GROUP, "Stray": OBSTACLE_GROUP}


def test_bounds_and_pad(tmp_path):
    write_hall(tmp_path / "hall.obj")
    padded = describe_obj_scene(tmp_path / "hall.obj", "hall", pad_m=-0.5)
    assert padded.flight_bounds_lo == pytest.approx((-0.5, -2.5, 0.5))
    assert padded.flight_bounds_hi == pytest.approx((8.5, 2.5, 2.7))
    notes = []
    given = describe_obj_scene(tmp_path / "hall.obj", "hall", bounds=(0, -2, 0.2, 8, 2, 2.8),
                               pad_m=0.1, notes=notes)
    assert given.flight_bounds_lo == pytest.approx((-0.1, -2.1, 0.1))
    assert given.flight_bounds_hi == pytest.approx((8.1, 2.1, 2.9))
    assert notes[-2] == "flight volume [-0.1, -2.1, 0.1] .. [8.1, 2.1, 2.9] m (given bounds, pad 0.1 m)"
    with pytest.raises(ObjImportError, match=r"hall\.obj: flight volume \[-1.0, -3.0, 0.0\] \.\. "
                                             r"\[-2.0, 3.0, 2.0\] m \(given bounds, pad 0.0 m\) "
                                             r"is empty$"):
        describe_obj_scene(tmp_path / "hall.obj", "hall", bounds=(-1, -3, 0, -2, 3, 2))


def test_up_axis_warning(tmp_path):
    write_hall(tmp_path / "hall.obj")
    notes = []
    describe_obj_scene(tmp_path / "hall.obj", "hall", y_up=True, notes=notes)
    # The floor (60 m²) and the columns' feet (0.8 m²) against the slab's 10 m x 0.2 m side.
    assert notes[0] == ("warning: the up axis looks wrong: the largest flat surface level "
                        "(60.8 m²) faces along y, the largest facing along z has 2.0 m²; the "
                        "file may be Z-up after all: try without --y-up")
    notes = []
    describe_obj_scene(tmp_path / "hall.obj", "hall", notes=notes)
    assert not any(note.startswith("warning") for note in notes)


def test_mtl_colours_become_geom_materials(tmp_path):
    write_hall(tmp_path / "hall.obj")
    xml_path = import_obj(tmp_path / "hall.obj", resolution_m=0.2, output_dir=tmp_path / "out")
    model = mujoco.MjModel.from_xml_path(str(xml_path))
    column = model.geom("Column_000")
    np.testing.assert_allclose(model.mat_rgba[column.matid[0]], [*COLUMN_RGB, 1.0], atol=0.003)
    floor = model.geom("Floor")
    np.testing.assert_allclose(model.mat_rgba[floor.matid[0]], [0.5, 0.5, 0.5, 1.0], atol=0.003)


def _red_pixels(pixels) -> int:
    red, green, blue = (pixels[..., i].astype(int) for i in range(3))
    return int(np.sum((red > 2 * green + 20) & (red > 2 * blue + 20)))


def test_cutaway_shows_what_a_one_mesh_roof_hides(tmp_path):
    meshes = hall_meshes(roof=True)
    # The roof and the floor as one object, as a building often comes out of Blender.
    import trimesh

    building = trimesh.util.concatenate([meshes.pop("Floor"), meshes.pop("Slab")])
    meshes["Building"] = building
    materials = {name: "Column" if name.startswith("Column") else "Concrete" for name in meshes}
    write_obj(tmp_path / "shed.obj", meshes, materials)
    xml_path = import_obj(tmp_path / "shed.obj", resolution_m=0.2, output_dir=tmp_path / "out")
    lo, hi = (-1.0, -3.0, 0.0), (9.0, 3.0, 3.2)
    closed = render_overview(xml_path, tmp_path / "closed.png", width=160, height=120,
                             flight_bounds=(lo, hi))
    opened = render_overview(xml_path, tmp_path / "open.png", width=160, height=120,
                             flight_bounds=(lo, hi), cutaway_m=3.05)
    assert _red_pixels(closed) == 0
    assert _red_pixels(opened) > 100
