"""Shipped and user scenes: find an MJCF world, read its flight volume, load or bake its SDF.

Scenes are found by name in the user's data folders and the shipped models/scenes/ (search order
in mjquad.paths). A scene is an MJCF file (see mjquad.scene.mjcf for the conventions) with its baked SDF beside it
as `<stem>.sdf.npz`. The SDF's source hash covers the MJCF text, the mesh data it compiles to and
the bake parameters, so editing the scene rebuilds the SDF on the next load. When the scene's
folder is not writable the fresh bake is cached in ~/.cache/mjquad/sdf/ instead.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from mjquad.paths import find_named_files, models_dir, scene_dirs
from mjquad.scene.mjcf import FLIGHT_BOUNDS_KEY, SDF_RESOLUTION_KEY
from mjquad.sdf.analytic import analytic_sdf_from_model, static_geom_ids
from mjquad.sdf.bake import BAKE_ALGORITHM_VERSION, BakeParams, bake, load_or_bake
from mjquad.sdf.grid import FILE_FORMAT_VERSION, SDFGrid, source_hash

SDF_SUFFIX = ".sdf.npz"
SDF_STORE_DTYPE = np.float16


class SceneError(ValueError):
    """A scene cannot be found or its MJCF lacks what mjquad needs."""


@dataclass(frozen=True, eq=False)
class Scene:
    """A loaded scene.

    name: scene name (file stem); xml_path: its MJCF world; sdf: its baked SDF;
    flight_bounds_lo / flight_bounds_hi: (3,) corners (m) of the volume the drone may fly in
    (leaving it terminates an episode).
    """

    name: str
    xml_path: Path
    sdf: SDFGrid
    flight_bounds_lo: np.ndarray  # (3,)
    flight_bounds_hi: np.ndarray  # (3,)

    def model(self) -> mujoco.MjModel:
        """The compiled world model (no quadrotor)."""
        return mujoco.MjModel.from_xml_path(str(self.xml_path))


def scenes_dir() -> Path:
    """The shipped scenes' folder (models/scenes/)."""
    return models_dir() / "scenes"


def scene_files() -> dict[str, Path]:
    """name -> MJCF file of every scene found by name (user folders first, then shipped)."""
    return find_named_files(scene_dirs(), ".xml")


def shipped_scene_names() -> set[str]:
    """Names of the scenes that ship with the package (models/scenes/), the user's left out."""
    return set(find_named_files([scenes_dir()], ".xml"))


def list_scenes() -> list[str]:
    """Names of the scenes found by name: the user's and the shipped ones, sorted."""
    return list(scene_files())


def resolve_scene_path(name_or_path) -> Path:
    """MJCF path of a scene name (see list_scenes) or of an existing .xml path."""
    text = str(name_or_path)
    path = Path(text).expanduser()
    if text.endswith(".xml") or path.is_file():
        if not path.is_file():
            raise SceneError(f"scene file {path} does not exist")
        return path.resolve()
    found = scene_files().get(text)
    if found is not None:
        return found
    folders = ", ".join(str(folder) for folder in scene_dirs())
    raise SceneError(f"unknown scene '{text}'; available scenes: {', '.join(list_scenes())} "
                     f"(searched {folders})")


def read_custom_numeric(model: mujoco.MjModel, key: str, size: int, xml_path: Path):
    """The data of <custom><numeric name=key> as a float array of `size`, or None if absent."""
    index = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, key)
    if index < 0:
        return None
    start, count = model.numeric_adr[index], model.numeric_size[index]
    data = np.array(model.numeric_data[start:start + count], dtype=np.float64)
    if count != size or not np.all(np.isfinite(data)):
        raise SceneError(f"{xml_path}: custom numeric '{key}' must hold {size} finite numbers, "
                         f"got {data.tolist()}")
    return data


def flight_bounds(model: mujoco.MjModel, xml_path: Path) -> tuple[np.ndarray, np.ndarray]:
    data = read_custom_numeric(model, FLIGHT_BOUNDS_KEY, 6, xml_path)
    if data is None:
        raise SceneError(f"{xml_path}: missing <custom><numeric name=\"{FLIGHT_BOUNDS_KEY}\" "
                         "data=\"lo_x lo_y lo_z hi_x hi_y hi_z\"/>")
    lo, hi = data[:3], data[3:]
    if np.any(hi <= lo):
        raise SceneError(f"{xml_path}: field '{FLIGHT_BOUNDS_KEY}' has hi <= lo: {data.tolist()}")
    return lo, hi


def static_mesh_objects(model: mujoco.MjModel) -> list[tuple[np.ndarray, np.ndarray]]:
    """World-frame triangles of each static mesh geom: [(vertices (V, 3) m, faces (F, 3))]."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    objects = []
    for geom in static_geom_ids(model):
        if model.geom_type[geom] != mujoco.mjtGeom.mjGEOM_MESH:
            continue
        mesh = model.geom_dataid[geom]
        v0, nv = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        f0, nf = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
        local = model.mesh_vert[v0:v0 + nv].astype(np.float64)  # (nv, 3) mesh frame
        world = local @ data.geom_xmat[geom].reshape(3, 3).T + data.geom_xpos[geom]
        objects.append((world, model.mesh_face[f0:f0 + nf].astype(np.int64)))
    return objects


def bake_params_for(model: mujoco.MjModel, xml_path: Path, resolution_m=None) -> BakeParams:
    if resolution_m is None:
        stored = read_custom_numeric(model, SDF_RESOLUTION_KEY, 1, xml_path)
        resolution_m = float(stored[0]) if stored is not None else BakeParams().resolution_m
    return BakeParams(resolution_m=float(resolution_m))


def scene_source_hash(xml_path: Path, model: mujoco.MjModel, params: BakeParams) -> str:
    return source_hash(
        xml_path.read_text(),
        hashlib.sha256(np.asarray(model.mesh_vert).tobytes()).hexdigest() if model.nmesh else "",
        {"bake": params.as_dict(), "store_dtype": np.dtype(SDF_STORE_DTYPE).name,
         "format_version": FILE_FORMAT_VERSION, "algorithm": BAKE_ALGORITHM_VERSION},
    )


def sdf_path_for(xml_path: Path, expected_hash: str) -> Path:
    """Beside the scene if that folder is writable, else in the user cache."""
    beside = xml_path.with_name(xml_path.stem + SDF_SUFFIX)
    if os.access(xml_path.parent, os.W_OK):
        return beside
    cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "mjquad" / "sdf"
    if beside.is_file():
        try:
            if SDFGrid.load(beside).source_hash == expected_hash:
                return beside
        except ValueError:
            pass
    cache.mkdir(parents=True, exist_ok=True)
    return cache / f"{xml_path.stem}-{expected_hash[:16]}{SDF_SUFFIX}"


def bake_scene_sdf(xml_path, resolution_m=None, max_memory_mb=None, force=False,
                   verbose=False) -> tuple[SDFGrid, bool]:
    """Load the cached SDF of a scene MJCF or bake it; returns (grid, rebaked)."""
    xml_path = Path(xml_path)
    model = mujoco.MjModel.from_xml_path(str(xml_path))
    params = bake_params_for(model, xml_path, resolution_m)
    if max_memory_mb is not None:
        params = BakeParams(resolution_m=params.resolution_m, padding_m=params.padding_m,
                            max_memory_mb=float(max_memory_mb))
    lo, hi = flight_bounds(model, xml_path)
    expected_hash = scene_source_hash(xml_path, model, params)
    path = sdf_path_for(xml_path, expected_hash)

    def run_bake() -> SDFGrid:
        primitives = analytic_sdf_from_model(model, where=str(xml_path), skip_meshes=True)
        return bake(lo, hi, params, expected_hash, primitives=primitives,
                    meshes=static_mesh_objects(model), where=str(xml_path))

    return load_or_bake(path, expected_hash, run_bake, store_dtype=SDF_STORE_DTYPE,
                        verbose=verbose, force=force)


def load_scene(name_or_path, resolution_m=None, verbose=False) -> Scene:
    """A scene by name (see list_scenes()) or any scene MJCF by path, with its SDF."""
    xml_path = resolve_scene_path(name_or_path)
    model = mujoco.MjModel.from_xml_path(str(xml_path))
    lo, hi = flight_bounds(model, xml_path)
    grid, _ = bake_scene_sdf(xml_path, resolution_m=resolution_m, verbose=verbose)
    return Scene(name=xml_path.stem, xml_path=xml_path, sdf=grid, flight_bounds_lo=lo,
                 flight_bounds_hi=hi)
