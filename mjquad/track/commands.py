"""`mjquad track list|show|plan|validate`."""

from __future__ import annotations

import sys
import time

import numpy as np

from mjquad.quad.params import load_platform
from mjquad.track import geometry
from mjquad.track.clearances import PLANNING_MARGIN_M
from mjquad.track.planner import PlannerSettings
from mjquad.track.schema import TrackError, list_tracks, parse_track_file
from mjquad.track.store import write_guiding_path
from mjquad.track import validate as checks
from mjquad.world.tracks import load_track, scene_for_track


def register(subparsers) -> None:
    parser = subparsers.add_parser("track", help="list, inspect, plan and validate tracks")
    actions = parser.add_subparsers(dest="track_command", metavar="ACTION", required=True)

    listing = actions.add_parser("list", help="list the tracks found by name (the user's and "
                                              "the shipped)")
    listing.add_argument("--scene", help="only tracks of this scene")
    listing.add_argument("--train", action="store_true", help="only tracks flagged train")
    listing.add_argument("--eval", action="store_true", help="only tracks flagged eval")
    listing.set_defaults(func=_list)

    show = actions.add_parser("show", help="print a track's start, waypoints and guiding path")
    show.add_argument("track", help="track name or .yaml path")
    show.set_defaults(func=_show)

    plan = actions.add_parser("plan", help="plan guiding paths and store them in the track files")
    plan.add_argument("tracks", nargs="*", help="track names or paths (default: all found by name)")
    plan.add_argument("--resolution", type=float, default=PlannerSettings.resolution_m,
                      help="planning grid cell size in metres (default %(default)s)")
    plan.add_argument("--dry-run", action="store_true", help="plan and print, write nothing")
    plan.set_defaults(func=_plan)

    check = actions.add_parser("validate", help="check tracks against their scenes")
    check.add_argument("tracks", nargs="*",
                       help="track names or paths (default: all found by name)")
    check.set_defaults(func=_validate)


def _list(args) -> int:
    names = list_tracks(scene=args.scene, train=True if args.train else None,
                        eval=True if args.eval else None)
    print(f"{'track':<20} {'scene':<16} {'wps':>3}  {'flags':<10} {'path m':>7}  description")
    for name in names:
        track = parse_track_file(name)
        flags = " ".join(f for f, on in (("train", track.train), ("eval", track.eval)) if on)
        length = (f"{float(geometry.path_length(geometry.path_arrays(track.guiding_path))):7.1f}"
                  if track.has_guiding_path else "      -")
        print(f"{name:<20} {track.scene:<16} {track.num_waypoints:>3}  {flags:<10} {length}  "
              f"{track.description}")
    return 0


def _fmt(vector) -> str:
    return "[" + ", ".join(f"{v:7.2f}" for v in vector) + "]"


def _show(args) -> int:
    track = load_track(args.track)
    scene = scene_for_track(track)
    path = geometry.path_arrays(track.guiding_path)
    radius_m = float(load_platform().collision_radius_m)
    planning_m = checks.planning_clearance_m(track, radius_m)
    clearance, closest, segment, tight_m = checks.path_clearance(scene.sdf, track.guiding_path,
                                                                 planning_m)
    print(f"track {track.name}  ({track.file})")
    print(f"  scene {track.scene}   train {track.train}   eval {track.eval}")
    if track.description:
        print(f"  {track.description}")
    print(f"  start {_fmt(track.start_position)}  yaw {np.degrees(track.start_yaw_rad):.1f} deg  "
          f"velocity {_fmt(track.start_velocity)}")
    for k in range(track.num_waypoints):
        print(f"  waypoint {k}: {_fmt(track.waypoint_positions[k])}  direction "
              f"{_fmt(track.waypoint_directions[k])}  "
              f"tolerance {track.waypoint_tolerances_m[k]:.2f} m")
    print(f"  guiding path: {len(track.guiding_path)} points, "
          f"{float(geometry.path_length(path)):.1f} m, closest obstacle {clearance:.2f} m")
    # Where the path is tight is where a policy has the least room to stray: the drone's
    # surface clears the obstacle by the distance minus its collision radius.
    print(f"  closest at {_fmt(closest)} (segment {segment} of {len(track.guiding_path) - 1}), "
          f"{clearance - radius_m:.2f} m beyond the collision radius {radius_m:.2f} m; "
          f"{tight_m:.2f} m of the path within the planning clearance {planning_m:.2f} m")
    turn_backs = geometry.path_turn_backs(track.guiding_path)
    if turn_backs:
        places = ", ".join(f"{angle:.0f} deg at {_fmt(track.guiding_path[vertex])}"
                           for vertex, angle in turn_backs)
        # office_3's policies, trained with the plain closest point, were paid for the way in and
        # out of its doors at once and never learned to turn back (README, "Where we depart").
        print(f"  turns back: {places}; the plain closest point may take the way out for the way "
              "in there (office_3 learned only with --env-set path_direction_weight_m=0.5)")
    return 0


def _plan(args) -> int:
    names = args.tracks or list_tracks()
    settings = PlannerSettings(resolution_m=args.resolution)
    radius_m = float(load_platform().collision_radius_m)
    failures = 0
    for name in names:
        try:
            track = parse_track_file(name)
            scene = scene_for_track(track)
            began = time.perf_counter()
            points = checks.plan_track_path(track, scene, radius_m, settings)
            seconds = time.perf_counter() - began
            checks.validate_track(checks.with_guiding_path(track, points), scene, radius_m)
        except TrackError as error:
            failures += 1
            print(f"FAIL {name}: {error}", file=sys.stderr)
            continue
        length = float(geometry.path_length(geometry.path_arrays(points)))
        print(f"{track.name}: {len(points)} points, {length:.1f} m, planned in {seconds:.2f} s")
        if not args.dry_run:
            margin = (f"the track's clearance_m {track.clearance_m}" if track.clearance_m is not None
                      else f"margin {PLANNING_MARGIN_M}")
            header = (f"Planned by `mjquad track plan`: clearance = collision radius {radius_m} m "
                      f"+ {margin} m, grid {args.resolution} m.")
            write_guiding_path(track.file, points, header)
    return 1 if failures else 0


def _validate(args) -> int:
    names = args.tracks or list_tracks()
    failures = 0
    for name in names:
        try:
            track = load_track(name)
        except TrackError as error:
            failures += 1
            print(f"FAIL {name}: {error}", file=sys.stderr)
            continue
        source = "stored" if parse_track_file(name).has_guiding_path else "planned"
        print(f"ok   {track.name} ({track.scene}, {track.num_waypoints} waypoints, {source} path)")
    return 1 if failures else 0
