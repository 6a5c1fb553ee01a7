"""Mesh depth against its primitive twin: env-steps/s of the MJX env on an imported OBJ forest
(the shipped forest's capsules as `--sections`-sided columns, ~12k triangles at the default 21)
and on the shipped capsule forest (MjQuad-Forest-v0, forest_0), with build and compile times.

The OBJ world is written and imported (`mjquad scene import`) into a temporary user folder; its
track is forest_0 with the scene renamed. The mesh env casts depth with mjquad.backends.mesh_rays
(printed as its depth_caster). The target: the mesh world at >= 0.5x the twin's steps/s at
16,384 envs.

  python bench/bench_mesh_depth.py --envs 1024 4096 16384 --steps 200   # the GPU target
  python bench/bench_mesh_depth.py --envs 4 --steps 5 --repeats 1        # a quick CPU check
  python bench/bench_mesh_depth.py --user-dir DIR --import-only          # import once, measure
                                                                         # later with --user-dir DIR

Every figure is also printed as one JSON line (bench/bench_json.py; the device is JAX's device,
GPU or CPU).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import jax
import mujoco
import numpy as np

from bench_mjx_env import measure, versions  # bench/ is the script's folder
from bench_json import emit_figure, jax_device


def parse_args():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, nargs="+", default=[1024, 4096, 16384],
                        help="batch sizes to measure")
    parser.add_argument("--steps", type=int, default=200, help="timed control steps per batch size")
    parser.add_argument("--repeats", type=int, default=2, help="timed runs (the best is kept)")
    parser.add_argument("--sections", type=int, default=21,
                        help="sides of each mesh column (4 x sections triangles a column)")
    parser.add_argument("--resolution", type=float, default=0.2,
                        help="SDF cell of the imported world (m); collisions only, not depth")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--user-dir", type=Path, default=None,
                        help="user data folder of the imported world (default: a new temporary "
                             "one); a folder that already holds it is reused without importing, "
                             "so a machine without libigl can measure a world imported elsewhere")
    parser.add_argument("--import-only", action="store_true",
                        help="import the world into --user-dir and stop")
    args = parser.parse_args()
    if args.import_only and args.user_dir is None:
        parser.error("--import-only needs --user-dir (where the imported world is kept)")
    return args


def forest_as_obj(path: Path, sections: int) -> int:
    """Write the shipped forest's static geoms as OBJ (capsules as closed columns of their full
    height, planes as quads); returns the number of triangles."""
    import trimesh

    from mjquad.scene.registry import resolve_scene_path

    model = mujoco.MjModel.from_xml_path(str(resolve_scene_path("forest")))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    lines, offset, triangles = [], 0, 0
    for geom in range(model.ngeom):
        kind, size = model.geom_type[geom], model.geom_size[geom]
        if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            mesh = trimesh.creation.cylinder(radius=size[0], height=2 * (size[1] + size[0]),
                                             sections=sections)
        elif kind == mujoco.mjtGeom.mjGEOM_PLANE:
            x, y = (size[0] or 50.0), (size[1] or 50.0)
            mesh = trimesh.Trimesh(vertices=[[-x, -y, 0], [x, -y, 0], [x, y, 0], [-x, y, 0]],
                                   faces=[[0, 1, 2], [0, 2, 3]])
        elif kind == mujoco.mjtGeom.mjGEOM_BOX:
            mesh = trimesh.creation.box(2 * size)
        else:
            continue
        rotation = data.geom_xmat[geom].reshape(3, 3)
        vertices = mesh.vertices @ rotation.T + data.geom_xpos[geom]
        lines.append(f"o geom_{geom}")
        lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
        lines += [f"f {a + offset + 1} {b + offset + 1} {c + offset + 1}" for a, b, c in mesh.faces]
        offset += len(vertices)
        triangles += len(mesh.faces)
    path.write_text("\n".join(lines) + "\n")
    return triangles


def report(name, env, build_s, rows):
    print(f"{name}: depth rays {env.depth_caster}, {env.model.ngeom} geoms, "
          f"{int(env.model.mesh_facenum.sum())} mesh triangles, built in {build_s:.1f} s")
    for row in rows:
        print(f"  envs {row['envs']:>7d}  compile {row['compile_s']:7.1f} s  run "
              f"{row['run_s']:8.3f} s  {row['steps_per_s']:10.4g} steps/s", flush=True)
        emit_figure(f"mesh_depth.{name}.n{row['envs']}", row["steps_per_s"], "env-steps/s",
                    jax_device())


def main():
    args = parse_args()
    print(f"device: {jax.devices()[0].device_kind} ({jax.default_backend()})")
    print(versions())
    folder = Path(tempfile.mkdtemp(prefix="mjquad_mesh_bench_"))
    user_dir = (args.user_dir or folder / "user").resolve()
    os.environ["MJQUAD_USER_DIR"] = str(user_dir)
    from mjquad.backends.mjx import MjxQuadEnv, make_env
    from mjquad.world.tracks import load_track

    track = user_dir / "tracks" / "forest_mesh_0.yaml"
    if track.exists():
        print(f"OBJ forest: reusing the world imported in {user_dir}")
    else:
        from mjquad.scene.obj_import import import_obj

        triangles = forest_as_obj(folder / "forest_mesh.obj", args.sections)
        start = time.perf_counter()
        import_obj(folder / "forest_mesh.obj", name="forest_mesh", resolution_m=args.resolution)
        print(f"OBJ forest: {triangles} triangles, imported (SDF at {args.resolution} m) in "
              f"{time.perf_counter() - start:.1f} s")
        track.parent.mkdir(parents=True, exist_ok=True)
        text = load_track("forest_0").file.read_text()
        track.write_text(text.replace("scene: forest\n", "scene: forest_mesh\n", 1))
    if args.import_only:
        return

    results = {}
    for name, build in (("mesh", lambda: MjxQuadEnv([str(track)])),
                        ("capsules", lambda: make_env("MjQuad-Forest-v0", track="forest_0"))):
        start = time.perf_counter()
        env = build()
        build_s = time.perf_counter() - start
        rows = [measure(env, n, args.steps, args.repeats, args.seed) for n in args.envs]
        report(name, env, build_s, rows)
        results[name] = rows
    for mesh, twin in zip(results["mesh"], results["capsules"]):
        print(f"envs {mesh['envs']:>7d}: mesh / capsules = "
              f"{mesh['steps_per_s'] / twin['steps_per_s']:.2f} x (target >= 0.5 at 16,384)")
        emit_figure(f"mesh_depth.mesh_over_capsules.n{mesh['envs']}",
                    mesh["steps_per_s"] / twin["steps_per_s"], "ratio", jax_device())


if __name__ == "__main__":
    np.set_printoptions(precision=4)
    main()
