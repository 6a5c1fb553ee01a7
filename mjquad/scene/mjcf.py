"""Scene descriptions and their MJCF text.

A scene MJCF holds only the world: obstacles, ground and ceiling, a light and materials. The
quadrotor is attached later (mjquad.quad.model.build_model). Conventions every scene follows:
- metres, Z up;
- obstacle geoms are boxes, capsules, spheres, planes or meshes (never cylinders: mjx.ray
  ignores them), all with contype=0 conaffinity=0, since collisions come from the SDF;
- at least one <material> (MJX ray casting fails without one);
- geom group 3 holds ceilings and roofs: still ray-cast, hidden in overview renders;
- <custom> numerics `mjquad_flight_bounds` (lo xyz, hi xyz; m) give the volume the drone may fly
  in, and `mjquad_sdf_resolution` (m) the voxel size of the baked SDF.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from xml.sax.saxutils import quoteattr

import numpy as np

from mjquad.sdf.analytic import Primitives

OBSTACLE_GROUP = 0
GROUND_GROUP = 1
CEILING_GROUP = 3
FLIGHT_BOUNDS_KEY = "mjquad_flight_bounds"
SDF_RESOLUTION_KEY = "mjquad_sdf_resolution"

# name -> rgba; every scene declares all of them.
MATERIALS = {
    "ground": (0.42, 0.45, 0.38, 1.0),
    "trunk": (0.45, 0.32, 0.2, 1.0),
    "wall": (0.78, 0.78, 0.74, 1.0),
    "door_frame": (0.55, 0.45, 0.35, 1.0),
    "gate": (0.95, 0.45, 0.1, 1.0),
    "structure": (0.35, 0.45, 0.6, 1.0),
    "ceiling": (0.6, 0.6, 0.65, 1.0),
    "mesh": (0.55, 0.65, 0.8, 1.0),
}


def yaw_quat(yaw_rad: float) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z) of a rotation by yaw_rad about +z."""
    return (float(np.cos(yaw_rad / 2)), 0.0, 0.0, float(np.sin(yaw_rad / 2)))


def quat_to_matrix(quat) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion (w, x, y, z)."""
    w, x, y, z = np.asarray(quat, dtype=np.float64) / np.linalg.norm(quat)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


@dataclass(frozen=True)
class Geom:
    """One static world geom.

    kind: 'box' (size = half extents x, y, z), 'capsule' (size = radius, half length along the
    local z axis), 'sphere' (size = radius,), 'plane' (size = half extents x, y of the drawn
    rectangle, grid spacing; as an obstacle it is an infinite half-space behind its +z face).
    pos (m) and quat (w, x, y, z) place the geom's frame in the world.
    """

    kind: str
    name: str
    pos: tuple[float, float, float]
    size: tuple[float, ...]
    material: str
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    group: int = OBSTACLE_GROUP

    def to_xml(self) -> str:
        numbers = lambda values: " ".join(f"{v:.6g}" for v in values)  # noqa: E731
        quat = "" if self.quat == (1.0, 0.0, 0.0, 0.0) else f' quat="{numbers(self.quat)}"'
        # A mesh geom takes its shape from the mesh asset of the same name.
        shape = (f" mesh={quoteattr(self.name)}" if self.kind == "mesh"
                 else f' size="{numbers(self.size)}"')
        return (f'<geom name={quoteattr(self.name)} type="{self.kind}" pos="{numbers(self.pos)}"'
                f'{quat}{shape} material="{self.material}" '
                f'group="{self.group}" contype="0" conaffinity="0"/>')


def box(name, center, half_size, material, yaw_rad=0.0, group=OBSTACLE_GROUP) -> Geom:
    """Box centred at `center` (m) with half extents `half_size` (m), rotated by yaw about z."""
    return Geom("box", name, tuple(map(float, center)), tuple(map(float, half_size)), material,
                yaw_quat(yaw_rad), group)


def box_between(name, lo, hi, material, group=OBSTACLE_GROUP) -> Geom:
    """Axis-aligned box spanning corners lo (3,) and hi (3,) (m)."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    return box(name, (lo + hi) / 2, (hi - lo) / 2, material, group=group)


def vertical_capsule(name, x_m, y_m, z_low_m, z_high_m, radius_m, material) -> Geom:
    """Vertical capsule whose axis runs from z_low_m to z_high_m at (x_m, y_m)."""
    return Geom("capsule", name, (float(x_m), float(y_m), (z_low_m + z_high_m) / 2),
                (float(radius_m), (z_high_m - z_low_m) / 2), material)


def ground_plane(half_x_m, half_y_m, center_xy=(0.0, 0.0), height_m=0.0) -> Geom:
    return Geom("plane", "ground", (center_xy[0], center_xy[1], height_m),
                (half_x_m, half_y_m, 1.0), "ground", group=GROUND_GROUP)


def ceiling_plane(half_x_m, half_y_m, height_m, center_xy=(0.0, 0.0)) -> Geom:
    """A plane facing down (rotated 180 degrees about x): solid above height_m."""
    return Geom("plane", "ceiling", (center_xy[0], center_xy[1], height_m),
                (half_x_m, half_y_m, 1.0), "ceiling", (0.0, 1.0, 0.0, 0.0), CEILING_GROUP)


@dataclass(frozen=True)
class SceneDescription:
    """A generated world: its geoms, the flight volume and the SDF voxel size."""

    name: str
    geoms: tuple[Geom, ...]
    flight_bounds_lo: tuple[float, float, float]  # m
    flight_bounds_hi: tuple[float, float, float]  # m
    sdf_resolution_m: float = 0.1
    comment: str = ""
    extra_assets: tuple[str, ...] = field(default=())  # raw <asset> children (meshes)

    def to_mjcf(self) -> str:
        return world_mjcf(self)

    def primitives(self) -> Primitives:
        """Analytic primitive union of the geoms (same as parsing the compiled MJCF)."""
        boxes, capsules, spheres, planes = [], [], [], []
        for geom in self.geoms:
            rotation = quat_to_matrix(geom.quat)
            pos = np.asarray(geom.pos, dtype=float)
            if geom.kind == "box":
                boxes.append((pos, rotation, np.asarray(geom.size, dtype=float)))
            elif geom.kind == "capsule":
                axis = rotation[:, 2] * geom.size[1]
                capsules.append((pos - axis, pos + axis, geom.size[0]))
            elif geom.kind == "sphere":
                spheres.append((pos, geom.size[0]))
            elif geom.kind == "plane":
                planes.append((pos, rotation[:, 2]))
            else:
                raise ValueError(f"scene '{self.name}': geom '{geom.name}' has no analytic SDF "
                                 f"(kind '{geom.kind}')")
        return Primitives.build(boxes, capsules, spheres, planes)


def world_mjcf(scene: SceneDescription) -> str:
    """MJCF text of a scene (world only)."""
    lo, hi = np.asarray(scene.flight_bounds_lo), np.asarray(scene.flight_bounds_hi)
    centre = (lo + hi) / 2
    extent_m = float(np.max(hi - lo))
    materials = "\n".join(
        f'    <material name="{name}" rgba="{" ".join(f"{c:g}" for c in rgba)}" '
        f'specular="0.1" shininess="0.1"/>' for name, rgba in MATERIALS.items())
    assets = "\n".join(f"    {asset}" for asset in scene.extra_assets)
    geoms = "\n".join(f"    {geom.to_xml()}" for geom in scene.geoms)
    bounds = " ".join(f"{v:.6g}" for v in (*lo, *hi))
    comment = f"  <!-- {scene.comment} -->\n" if scene.comment else ""
    return f"""<mujoco model="{scene.name}">
{comment}  <compiler angle="radian"/>
  <statistic center="{centre[0]:.6g} {centre[1]:.6g} {centre[2]:.6g}" extent="{extent_m:.6g}"/>
  <visual>
    <global offwidth="1600" offheight="1200"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5"/>
    <map zfar="{max(200.0, 4 * extent_m):.6g}"/>
  </visual>
  <custom>
    <numeric name="{FLIGHT_BOUNDS_KEY}" data="{bounds}"/>
    <numeric name="{SDF_RESOLUTION_KEY}" data="{scene.sdf_resolution_m:.6g}"/>
  </custom>
  <asset>
{materials}
{assets}
  </asset>
  <worldbody>
    <light name="sun" directional="true" pos="{centre[0]:.6g} {centre[1]:.6g} {hi[2] + 20:.6g}" dir="0.3 0.2 -1" castshadow="false"/>
{geoms}
  </worldbody>
</mujoco>
"""
