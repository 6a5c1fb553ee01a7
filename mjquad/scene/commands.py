"""The `mjquad scene` command group: list, generate, bake, import, render."""

from __future__ import annotations

import argparse
import time
from pathlib import Path


def register(subparsers) -> None:
    scene = subparsers.add_parser("scene", help="list, generate, bake, import and render scenes")
    commands = scene.add_subparsers(dest="scene_command", metavar="SUBCOMMAND")
    scene.set_defaults(func=lambda args: scene.print_help() or 2)

    listing = commands.add_parser("list", help="scenes found by name (the user's and the "
                                               "shipped) with SDF size and flight volume")
    listing.set_defaults(func=_list)

    generate = commands.add_parser("generate", help="write a generated scene's MJCF and bake it")
    generate.add_argument("family", nargs="?", help="forest, office, racing or obstacle_course")
    generate.add_argument("--seed", type=int, default=None)
    generate.add_argument("--name", default=None, help="scene name (default: the family)")
    generate.add_argument("-o", "--output-dir", default=None,
                          help="folder for <name>.xml (default: the user's scenes folder; with "
                               "--shipped the package's models/scenes)")
    generate.add_argument("--shipped", action="store_true",
                          help="rewrite all shipped scenes from their recorded parameters")
    generate.set_defaults(func=_generate)

    bake = commands.add_parser("bake", help="bake (or verify the cache of) a scene's SDF")
    bake.add_argument("scenes", nargs="*", help="scene names or .xml paths (default: all found "
                                                "by name)")
    bake.add_argument("--resolution", type=float, default=None, help="voxel size in m")
    bake.add_argument("--max-memory-mb", type=float, default=None)
    bake.add_argument("--force", action="store_true", help="rebake even if the cache is current")
    bake.set_defaults(func=_bake)

    importer = commands.add_parser(
        "import", help="turn an OBJ world (Blender export, Z-up metres) into a scene",
        description="Each OBJ object becomes a mesh geom (visible, ray-castable, .mtl colour). "
                    "The SDF sign comes from each object's generalized winding number (inside "
                    "when > 1/2), robust to meshes that are not watertight; open sheets count as "
                    "thin walls. The flight volume is the objects' bounding box from the floor "
                    "up, without stray objects, unless --bounds gives it. Skipped and stray "
                    "objects, roofs and a doubtful up axis are reported. The scene goes to the "
                    "user's scenes folder and is then found by name by every command.")
    importer.add_argument("obj", help="the .obj file")
    importer.add_argument("--name", default=None, help="scene name (default: the file's stem)")
    importer.add_argument("--resolution", type=float, default=0.1, help="SDF voxel size in m")
    importer.add_argument("--y-up", action="store_true", help="the file is Y-up (Blender default)")
    importer.add_argument("-o", "--output-dir", default=None,
                          help="folder for <name>.xml (default: the user's scenes folder, "
                               "$MJQUAD_USER_DIR/scenes or the platform's user-data folder)")
    importer.add_argument("--bounds", type=float, nargs=6, default=None,
                          metavar=("XMIN", "YMIN", "ZMIN", "XMAX", "YMAX", "ZMAX"),
                          help="flight volume in m (default: the objects' bounding box from "
                               "the floor up, without stray objects)")
    importer.add_argument("--pad", type=float, default=0.0,
                          help="grow the flight volume by this many m on every side "
                               "(negative: shrink)")
    importer.add_argument("--max-memory-mb", type=float, default=None)
    importer.set_defaults(func=_import)

    render = commands.add_parser("render", help="offscreen overview image of a scene")
    render.add_argument("scene", help="scene name or .xml path")
    render.add_argument("--track", default=None, help="draw this track's waypoints and path")
    render.add_argument("-o", "--output", default="scene.png")
    render.add_argument("--width", type=int, default=1280)
    render.add_argument("--height", type=int, default=960)
    render.add_argument("--azimuth", type=float, default=-60.0, help="camera azimuth in deg")
    render.add_argument("--elevation", type=float, default=-55.0, help="camera elevation in deg")
    render.add_argument("--cutaway", type=float, nargs="?", const=-1.0, default=None,
                        metavar="Z",
                        help="remove everything above height Z m (default Z: 90%% of the way "
                             "up the flight volume); roofs and ceilings are hidden anyway")
    render.set_defaults(func=_render)


def _list(args: argparse.Namespace) -> int:
    from mjquad.scene.registry import load_scene, scene_files

    failures = 0
    for name, path in scene_files().items():
        try:
            scene = load_scene(path)
        except (ValueError, OSError) as error:  # one broken file must not hide the others
            failures += 1
            print(f"{name:18s} FAIL {error}")
            continue
        lo, hi = scene.flight_bounds_lo, scene.flight_bounds_hi
        print(f"{name:18s} sdf {scene.sdf.shape} at {scene.sdf.spacing_m} m, "
              f"{scene.sdf.nbytes / 2**20:.1f} MB; flight volume {lo.tolist()} .. {hi.tolist()}"
              f"  ({path.parent})")
    return 1 if failures else 0


def _generate(args: argparse.Namespace) -> int:
    from mjquad.scene.families import SHIPPED, generate, shipped_description, write_scene
    from mjquad.paths import user_scenes_dir
    from mjquad.scene.registry import bake_scene_sdf, scenes_dir

    output_dir = (Path(args.output_dir) if args.output_dir else
                  scenes_dir() if args.shipped else user_scenes_dir())
    if args.shipped:
        descriptions = [shipped_description(name) for name in SHIPPED]
    elif args.family:
        descriptions = [generate(args.family, name=args.name, seed=args.seed)]
        shipped = scenes_dir() / f"{descriptions[0].name}.xml"
        if args.output_dir is None and shipped.is_file():
            # In the user's folder it would hide the shipped scene of that name from every command.
            raise SystemExit(f"mjquad scene generate: '{descriptions[0].name}' is a shipped scene "
                             f"({shipped}); give another --name")
    else:
        raise SystemExit("mjquad scene generate: give a family or --shipped")
    for description in descriptions:
        path = write_scene(description, output_dir)
        bake_scene_sdf(path, verbose=True)
        print(f"wrote {path}")
    return 0


def _bake(args: argparse.Namespace) -> int:
    from mjquad.scene.registry import bake_scene_sdf, list_scenes, resolve_scene_path

    for name in args.scenes or list_scenes():
        path = resolve_scene_path(name)
        start_s = time.perf_counter()
        grid, rebaked = bake_scene_sdf(path, resolution_m=args.resolution,
                                       max_memory_mb=args.max_memory_mb, force=args.force)
        state = f"baked in {time.perf_counter() - start_s:.2f} s" if rebaked else "cache current"
        print(f"{path.stem}: {state}; {grid.shape} voxels at {grid.spacing_m} m, "
              f"{grid.nbytes / 2**20:.1f} MB in memory")
    return 0


def _import(args: argparse.Namespace) -> int:
    from mjquad.paths import user_tracks_dir
    from mjquad.scene.obj_import import import_obj

    notes: list[str] = []
    try:
        path = import_obj(args.obj, name=args.name, resolution_m=args.resolution,
                          output_dir=args.output_dir, y_up=args.y_up,
                          max_memory_mb=args.max_memory_mb, bounds=args.bounds, pad_m=args.pad,
                          notes=notes)
    finally:
        for note in notes:
            print(note)
    print(f"wrote {path}; its tracks go into {user_tracks_dir()} (found by name)")
    return 0


def _render(args: argparse.Namespace) -> int:
    from mjquad.scene.registry import load_scene
    from mjquad.scene.render import overview_camera, render_overview

    scene = load_scene(args.scene)
    track = None
    if args.track:
        from mjquad.world.tracks import load_track  # imported here: rendering a bare scene needs no track

        track = load_track(args.track)
    camera = overview_camera(scene.flight_bounds_lo, scene.flight_bounds_hi, args.azimuth,
                             args.elevation)
    cutaway_m = None
    if args.cutaway is not None:
        cutaway_m = (args.cutaway if args.cutaway >= 0.0 else
                     float(scene.flight_bounds_lo[2]
                           + 0.9 * (scene.flight_bounds_hi[2] - scene.flight_bounds_lo[2])))
    render_overview(scene.xml_path, args.output, track=track, width=args.width,
                    height=args.height, camera=camera, cutaway_m=cutaway_m)
    print(f"wrote {args.output}")
    return 0
