"""A small world as a Blender user would export it: a hall of columns under a roof, as OBJ."""

import numpy as np
import trimesh

COLUMNS_XY = ((2.0, 0.8), (4.0, -0.8), (6.0, 0.8))  # m
COLUMN_RADIUS_M = 0.3
HALL_HEIGHT_M = 3.0
COLUMN_RGB = (0.9, 0.1, 0.1)
MTL = f"""newmtl Column
Kd {COLUMN_RGB[0]} {COLUMN_RGB[1]} {COLUMN_RGB[2]}
newmtl Concrete
Kd 0.5 0.5 0.5
"""


def hall_meshes(roof: bool = True, stray: bool = False) -> dict:
    """name -> trimesh of the hall: a floor quad 10 m x 6 m at z = 0, three columns, a roof slab
    (0.2 m thick) on top, and optionally a small stray box below the floor."""
    meshes = {"Floor": trimesh.Trimesh(
        vertices=[[-1, -3, 0], [9, -3, 0], [9, 3, 0], [-1, 3, 0]], faces=[[0, 1, 2], [0, 2, 3]])}
    for i, (x, y) in enumerate(COLUMNS_XY):
        column = trimesh.creation.cylinder(radius=COLUMN_RADIUS_M, height=HALL_HEIGHT_M,
                                           sections=16)
        column.apply_translation((x, y, HALL_HEIGHT_M / 2))
        meshes[f"Column.{i:03d}"] = column
    if roof:
        slab = trimesh.creation.box((10.0, 6.0, 0.2))
        slab.apply_translation((4.0, 0.0, HALL_HEIGHT_M + 0.1))
        meshes["Slab"] = slab
    if stray:
        box = trimesh.creation.box((0.2, 0.2, 0.1))
        box.apply_translation((0.0, 0.0, -0.3))
        meshes["Stray"] = box
    return meshes


def write_obj(path, meshes: dict, materials: dict | None = None, extra: str = "") -> None:
    """Write meshes as one OBJ with an 'o' block per mesh; materials: name -> .mtl material
    (written to <stem>.mtl beside it); extra: raw OBJ text appended (e.g. a curve)."""
    lines, offset = [], 0
    if materials is not None:
        path.with_suffix(".mtl").write_text(MTL)
        lines.append(f"mtllib {path.with_suffix('.mtl').name}")
    for name, mesh in meshes.items():
        lines.append(f"o {name}")
        lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in mesh.vertices]
        if materials is not None and name in materials:
            lines.append(f"usemtl {materials[name]}")
        lines += [f"f {a + offset + 1} {b + offset + 1} {c + offset + 1}" for a, b, c in mesh.faces]
        offset += len(mesh.vertices)
    path.write_text("\n".join(lines) + "\n" + extra)


def write_hall(path, roof: bool = True, stray: bool = False, extra: str = "") -> None:
    """The hall as OBJ with its .mtl: columns red, the rest concrete grey."""
    meshes = hall_meshes(roof, stray)
    materials = {name: "Column" if name.startswith("Column") else "Concrete" for name in meshes}
    write_obj(path, meshes, materials, extra)


# A columns forest as a user would model it: a floor, a roof and rows of cylinders between them,
# its long side along +y (the direction no generalizing policy was trained to assume).
COLUMNS_HALL_SIZE_M = (8.0, 20.0)  # x, y extent of floor and roof
COLUMNS_ROOF_M = 4.5
COLUMNS_PITCH_M = (2.6, 3.0)  # column spacing across (x) and along (y) the hall
COLUMNS_RADIUS_M = 0.25


def columns_meshes() -> dict:
    """name -> trimesh: a floor quad at z = 0 spanning x in [-4, 4] and y in [-2, 18], a roof slab
    under z = COLUMNS_ROOF_M + 0.2, and staggered columns from floor to roof, leaving the
    corridor x = 0 at y < 1 (the start) free."""
    half_x = COLUMNS_HALL_SIZE_M[0] / 2
    y0, y1 = -2.0, COLUMNS_HALL_SIZE_M[1] - 2.0
    meshes = {"Floor": trimesh.Trimesh(
        vertices=[[-half_x, y0, 0], [half_x, y0, 0], [half_x, y1, 0], [-half_x, y1, 0]],
        faces=[[0, 1, 2], [0, 2, 3]])}
    pitch_x, pitch_y = COLUMNS_PITCH_M
    count = 0
    for row, y in enumerate(np.arange(2.5, y1 - 1.0, pitch_y)):
        offset = 0.0 if row % 2 == 0 else pitch_x / 2
        for x in np.arange(-half_x + 0.8 + offset, half_x - 0.5, pitch_x):
            column = trimesh.creation.cylinder(radius=COLUMNS_RADIUS_M, height=COLUMNS_ROOF_M,
                                               sections=16)
            column.apply_translation((x, y, COLUMNS_ROOF_M / 2))
            meshes[f"Column.{count:03d}"] = column
            count += 1
    roof = trimesh.creation.box((COLUMNS_HALL_SIZE_M[0], COLUMNS_HALL_SIZE_M[1], 0.2))
    roof.apply_translation((0.0, (y0 + y1) / 2, COLUMNS_ROOF_M + 0.1))
    meshes["Roof"] = roof
    return meshes
