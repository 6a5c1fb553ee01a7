"""Top-level subcommands: eval, compare, generalize, render, demo and train.

  mjquad eval    --policy P --track T [--runs 30] [--seed S] [--out DIR]
  mjquad compare [--tracks T ...] [--methods M ...] [--runs 30] [--out DIR]
  mjquad generalize --policy P [P ...] [--forests 100] [--family MixedRandom|MixedTurns|MixedIndoor|MixedHallways] [--tracks T ...]
                    [--by-feature] [--out DIR]
  mjquad render  --policy P --track T -o flight.mp4 [--plot traj.png]
  mjquad demo    [--out DIR]
  mjquad train   ...   (the trainer, mjquad_train.cli, through an entry point)
  mjquad view    --policy P --track T             (a live window; needs a display)
  mjquad export  --onnx P.npz -o policy.onnx

P is a policy .npz file or a baseline name ("polynomial"). Rendering needs an OpenGL context:
`import mjquad` selects headless EGL on Linux machines without a display (see mjquad/__init__.py).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

DEMO_TRACK = "forest_0"
DEMO_POLICY_NAMES = ("forest_0.npz", "forest.npz")


def _add_eval(subparsers) -> None:
    parser = subparsers.add_parser(
        "eval", help="fly a policy or baseline N times on a track and summarize",
        description="Episodes from the track start (eval mode: no checkpoint resets, drag "
                    "randomized per run; run i is seeded with seed + i, so a seed reproduces "
                    "the evaluation).")
    parser.add_argument("--policy", required=True, help="policy .npz file or baseline name (polynomial)")
    parser.add_argument("--track", required=True, help="track name or .yaml path")
    parser.add_argument("--runs", type=int, default=30, help="number of runs (default 30)")
    _add_seed_out_threads(parser, "folder for runs.csv, evaluation.json, summary.md")
    parser.set_defaults(func=run_eval)


def _add_seed_out_threads(parser, out_help: str) -> None:
    """The options every subcommand that flies runs shares."""
    parser.add_argument("--seed", type=int, default=0, help="seed of run 0 (default 0)")
    parser.add_argument("--out", type=Path, help=out_help)
    parser.add_argument("--threads", type=int, default=0, help="physics threads (0: all CPUs)")


def run_eval(args) -> int:
    from mjquad.evaluation import evaluate
    from mjquad.evaluation.report import crash_lines, markdown_summary, write_evaluation

    evaluation = evaluate(args.policy, args.track, runs=args.runs, seed=args.seed,
                          nthread=args.threads)
    print(markdown_summary([evaluation.summary]), end="")
    for line in crash_lines(evaluation.summary):
        print("  " + line)
    if args.out is not None:
        paths = write_evaluation(args.out, evaluation.summary, evaluation.runs)
        print("wrote " + ", ".join(str(p) for p in paths.values()))
    return 0


def _add_generalize(subparsers) -> None:
    from mjquad.world.specs import SPECS

    parser = subparsers.add_parser(
        "generalize", help="fly policies in unseen procedural forests and on other tracks",
        description="Each policy flies --forests held-out MjQuad-ForestRandom-v0 variants (seeds "
                    "1,000,000 on, never in a training bank) --forest-runs times each, then "
                    "--track-runs times on each of --tracks (e.g. the forest set's eval tracks "
                    "forest_gen_5 forest_gen_6, or office_0 as an unknown environment). One "
                    "table row per policy and set; with policy snapshots of one run "
                    "(mjquad train --export-every) the rows give success against the speed "
                    "limit each was trained with.")
    parser.add_argument("--policy", required=True, nargs="+",
                        help="policy .npz files or baseline names (polynomial)")
    parser.add_argument("--forests", type=int, default=100, help="held-out forests (default 100)")
    parser.add_argument("--forest-runs", type=int, default=1, help="runs per forest (default 1)")
    parser.add_argument("--family", default="ForestRandom",
                        choices=list(dict.fromkeys(spec.family for spec in SPECS.values()
                                                   if spec.is_procedural)),
                        help="procedural family of the held-out variants: ForestRandom "
                             "(default), MixedRandom (leaning trunks, ceilings, any heading), "
                             "MixedTurns (MixedRandom with sharply turning tracks), "
                             "MixedIndoor (MixedTurns inside buildings: doors, a ceiling) or "
                             "MixedHallways (MixedIndoor with hallways that the tracks turn "
                             "out of)")
    parser.add_argument("--tracks", nargs="*", default=[], help="further tracks to fly")
    parser.add_argument("--track-runs", type=int, default=10, help="runs per track (default 10)")
    parser.add_argument("--polynomial-speeds", type=float, nargs="*", default=[],
                        metavar="V", help="also fly the polynomial baseline slowed to each mean "
                                          "speed V m/s (polynomial@V) on the same worlds: the "
                                          "classical planner at the speeds the policies reach")
    parser.add_argument("--plot", type=Path, help="success rate against mean speed, one marker "
                                                  "per policy and a line for the polynomial "
                                                  "speeds, per evaluation set (PNG)")
    parser.add_argument("--by-feature", action="store_true",
                        help="also split the unseen variants' runs by what the worlds are like "
                             "(trunk density, obstacles, gates, ceiling, waypoints, sharpest "
                             "turn, height span, path length, start heading): where a policy "
                             "fails")
    _add_seed_out_threads(parser, "folder for generalization.md and .csv (and "
                                  "generalization_by_feature.md and .csv with --by-feature)")
    parser.set_defaults(func=run_generalize)


def run_generalize(args) -> int:
    from mjquad.evaluation.generalize import (generalization_tables, markdown_rows,
                                              write_generalization)
    from mjquad.evaluation.world_features import markdown_feature_rows

    if args.by_feature and args.forests < 1:
        raise ValueError(f"--by-feature splits the runs on the unseen variants: it needs "
                         f"--forests >= 1, got --forests {args.forests}")
    pilots = list(args.policy) + [f"polynomial@{speed:g}" for speed in args.polynomial_speeds]
    tables = generalization_tables(pilots, args.forests, args.forest_runs, args.tracks,
                                   args.track_runs, seed=args.seed, nthread=args.threads,
                                   processes=os.cpu_count(), family=args.family,
                                   by_feature=args.by_feature)
    rows = tables.rows
    print(markdown_rows(rows), end="")
    if tables.feature_rows:
        print("\nSuccess on the unseen variants by world feature (numeric features in terciles "
              "of the worlds' values):\n" + markdown_feature_rows(tables.feature_rows), end="")
    if args.out is not None:
        written = write_generalization(args.out, rows, tables.feature_rows)
        print("wrote " + ", ".join(str(path) for path in written))
    if args.plot is not None:
        from mjquad.evaluation.plots import success_against_speed_figure

        print(f"wrote {success_against_speed_figure(rows, args.plot)}")
    return 0


def _add_compare(subparsers) -> None:
    from mjquad.evaluation.compare import DEFAULT_METHODS, DEFAULT_TRACKS

    parser = subparsers.add_parser(
        "compare", help="Table 5.3: best of N and success rate per track and method",
        description="Methods: polynomial, min_time_rl (<track>.privileged.npz), no_depth "
                    "(<track>.no_depth.npz), ours (<track>.npz), looked up in --policy-dir and "
                    "the shipped policies folder, or NAME=PATTERN with {track}. Missing policy "
                    "files are reported as 'not trained'.")
    parser.add_argument("--tracks", nargs="+", default=list(DEFAULT_TRACKS), help="track names")
    parser.add_argument("--methods", nargs="+", default=list(DEFAULT_METHODS), help="methods")
    parser.add_argument("--runs", type=int, default=30, help="runs per track and method")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--policy-dir", type=Path, action="append", default=[],
                        help="folder with trained policy files (repeatable)")
    parser.add_argument("--out", type=Path, default=Path("comparison"),
                        help="folder for comparison.md, comparison.csv, comparison.png")
    parser.add_argument("--threads", type=int, default=0, help="physics threads (0: all CPUs)")
    parser.set_defaults(func=run_compare)


def run_compare(args) -> int:
    from mjquad.evaluation.compare import compare, markdown_table, write_csv
    from mjquad.evaluation.plots import comparison_figure

    def progress(track, method, summary):
        shown = "not trained" if summary is None else (
            f"success {summary.success_rate:.0%}, best "
            + ("–" if summary.best_time_s is None else f"{summary.best_time_s:.2f} s"))
        print(f"{track:>20} {method:>12}: {shown}", flush=True)

    comparison = compare(args.tracks, args.methods, runs=args.runs, seed=args.seed,
                         policy_dirs=args.policy_dir, nthread=args.threads, progress=progress)
    table = markdown_table(comparison, args.runs)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "comparison.md").write_text(table)
    write_csv(args.out / "comparison.csv", comparison)
    comparison_figure(comparison, args.out / "comparison.png")
    print(table)
    print(f"wrote {args.out / 'comparison.md'}, comparison.csv, comparison.png")
    return 0


def _add_render(subparsers) -> None:
    parser = subparsers.add_parser(
        "render", help="video of one flight (chase + onboard camera) and a trajectory plot")
    parser.add_argument("--policy", required=True, help="policy .npz file or baseline name")
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--track", help="track name or .yaml path")
    where.add_argument("--forest-seed", type=int,
                       help="a procedural forest of MjQuad-ForestRandom-v0 (its variant seed)")
    parser.add_argument("-o", "--output", type=Path, default=Path("flight.mp4"),
                        help="video file (.mp4, or .gif)")
    parser.add_argument("--plot", type=Path, help="also write the trajectory/telemetry figure")
    parser.add_argument("--width", type=int, default=480, help="pixels of each view")
    parser.add_argument("--height", type=int, default=360)
    parser.add_argument("--fps", type=float, default=30.0)
    parser.add_argument("--seconds", type=float, help="stop after this much flight time")
    parser.add_argument("--seed", type=int, default=0)
    parser.set_defaults(func=run_render)


def run_render(args) -> int:
    from mjquad.render import render_flight, render_forest_variant

    options = dict(width=args.width, height=args.height, fps=args.fps, max_seconds=args.seconds,
                   seed=args.seed, plot=args.plot)
    if args.forest_seed is not None:
        rendered = render_forest_variant(args.policy, args.forest_seed, args.output, **options)
    else:
        rendered = render_flight(args.policy, args.track, args.output, **options)
    log = rendered.log
    print(f"{log.pilot} on {log.track}: {log.outcome[0]} after {log.time_s[log.end_step[0]]:.2f} s;"
          f" wrote {rendered.video_path} ({len(rendered.frames)} frames)"
          + (f" and {args.plot}" if args.plot else ""))
    return 0


def _add_view(subparsers) -> None:
    parser = subparsers.add_parser(
        "view", help="watch a flight live in MuJoCo's viewer (needs a display)",
        description="One evaluation run (as in eval: track start, drag drawn from --seed) in "
                    "MuJoCo's passive viewer at real speed, the camera behind the drone.")
    parser.add_argument("--policy", required=True, help="policy .npz file or baseline name")
    parser.add_argument("--track", required=True, help="track name or .yaml path")
    parser.add_argument("--seconds", type=float, help="stop after this much flight time")
    parser.add_argument("--seed", type=int, default=0)
    parser.set_defaults(func=run_view)


def run_view(args) -> int:
    from mjquad.render import view_flight
    from mjquad.viewer import NoDisplayError

    try:
        log = view_flight(args.policy, args.track, seed=args.seed, max_seconds=args.seconds)
    except NoDisplayError as error:
        return _fail(str(error))
    print(f"{log.pilot} on {log.track}: {log.outcome[0]} after {log.time_s[log.end_step[0]]:.2f} s")
    return 0


def _add_demo(subparsers) -> None:
    parser = subparsers.add_parser(
        "demo", help="fly the shipped forest policy: evaluation row, video and plot")
    parser.add_argument("--out", type=Path, default=Path("demo"), help="output folder")
    parser.add_argument("--runs", type=int, default=10, help="evaluation runs (default 10)")
    parser.set_defaults(func=run_demo)


def shipped_demo_policy() -> Path | None:
    """The shipped forest policy file, or None when no trained policy ships."""
    from mjquad.paths import policies_dir

    try:
        folder = policies_dir()
    except FileNotFoundError:
        return None
    return next((folder / name for name in DEMO_POLICY_NAMES if (folder / name).is_file()), None)


def run_demo(args) -> int:
    from mjquad.evaluation import evaluate
    from mjquad.evaluation.report import markdown_summary
    from mjquad.render import render_flight

    policy = shipped_demo_policy()
    if policy is None:
        print("No trained forest policy ships with this installation yet (looked for "
              f"{' or '.join(DEMO_POLICY_NAMES)} in the policies folder). Flying the POLYNOMIAL "
              "BASELINE instead (minimum-snap + SE(3) controller, full state, no perception).")
        pilot_spec = "polynomial"
    else:
        print(f"Flying the shipped policy {policy}.")
        pilot_spec = str(policy)
    evaluation = evaluate(pilot_spec, DEMO_TRACK, runs=args.runs, seed=0)
    print(markdown_summary([evaluation.summary]), end="")
    args.out.mkdir(parents=True, exist_ok=True)
    rendered = render_flight(pilot_spec, DEMO_TRACK, args.out / "flight.mp4",
                             plot=args.out / "trajectory.png")
    print(f"wrote {rendered.video_path} and {args.out / 'trajectory.png'}")
    return 0


def _add_export(subparsers) -> None:
    parser = subparsers.add_parser(
        "export", help="write a policy file as an ONNX graph (normalization and clipping inside)",
        description="The graph maps the raw observation (batch, obs_size) float32 to the action "
                    "(batch, 4) exactly as the NumPy inference (mjquad.policy) does; see "
                    "mjquad/onnx_export.py.")
    parser.add_argument("--onnx", required=True, type=Path, metavar="POLICY.npz",
                        help="policy .npz file to export")
    parser.add_argument("-o", "--output", type=Path, help="ONNX file (default: POLICY.onnx)")
    parser.set_defaults(func=run_export)


def run_export(args) -> int:
    from mjquad.onnx_export import export_onnx

    output = args.output if args.output is not None else args.onnx.with_suffix(".onnx")
    print(f"wrote {export_onnx(args.onnx, output)}")
    return 0


# Subcommands that other installed packages add (the trainer adds `train`): the group's entry
# points are functions f(subparsers). The package never imports the trainer itself (the layering
# contract in pyproject.toml).
COMMAND_ENTRY_POINTS = "mjquad.subcommands"


def _add_installed_commands(subparsers) -> None:
    from importlib.metadata import entry_points

    added = set()
    for entry_point in entry_points(group=COMMAND_ENTRY_POINTS):
        entry_point.load()(subparsers)
        added.add(entry_point.name)
    if "train" not in added:
        parser = subparsers.add_parser("train", help="train a policy (the trainer is not installed)")
        message = ("the trainer is not installed (no 'train' entry point in the group "
                   f"{COMMAND_ENTRY_POINTS}); reinstall mjquad from a checkout (`pip install -e .`) "
                   "to get mjquad_train")
        parser.set_defaults(func=lambda args: _fail(message))


def _fail(message: str) -> int:
    print(f"mjquad: {message}", file=sys.stderr)
    return 2


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add eval, compare, generalize, render, view, demo, train and export to the `mjquad` command."""
    _add_eval(subparsers)
    _add_compare(subparsers)
    _add_generalize(subparsers)
    _add_render(subparsers)
    _add_view(subparsers)
    _add_demo(subparsers)
    _add_installed_commands(subparsers)
    _add_export(subparsers)
