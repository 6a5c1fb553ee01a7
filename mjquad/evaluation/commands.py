"""`mjquad speed`: the speed study of the README's "Speed" section (mjquad.evaluation.speed_study);
`mjquad robustness`: success, speed and clearance as perturbations grow (mjquad.evaluation.robustness).

  mjquad speed [--policy P ...] [--track T] [--runs 10] [--progress CSV --final-steps N
               [--version v0|v1] [--speed-column C]] [--gamma 0.99] [--out DIR]
  mjquad robustness --policy P --track T [--runs 10] [--points 3] [--axes mass,wind,...]
                    [--seed 0] [--nominal] [--out DIR]
"""

from __future__ import annotations

from pathlib import Path

TERM_COLUMNS = ["speed_mps", "progress/s", "traveled_distance/s", "velocity/s",
                "obstacle_avoidance/s", "total/s"]


def _add_speed(subparsers) -> None:
    parser = subparsers.add_parser(
        "speed", help="why flight does (not) follow the speed limit: reward per second, returns, "
                      "policy noise, training speed per stage, where a policy loses time")
    parser.add_argument("--policy", nargs="*", default=[], help="policy .npz files: their action noise "
                        "(and, with --track, where the first one loses time)")
    parser.add_argument("--track", help="track to fly the first --policy on")
    parser.add_argument("--runs", type=int, default=10, help="runs of that flight (default 10)")
    parser.add_argument("--progress", type=Path, help="a run's progress.csv: mean training speed per stage")
    parser.add_argument("--final-steps", type=int, help="the run's total env steps (sets each row's stage)")
    parser.add_argument("--version", default="v0", help="task version of that run (v0 or v1)")
    parser.add_argument("--speed-column", default="episode/mean_speed_mps",
                        help="speed column of progress.csv (default episode/mean_speed_mps)")
    parser.add_argument("--gamma", type=float, default=0.99, help="discount per control step (default 0.99)")
    parser.add_argument("--out", type=Path, help="folder for the CSV files and speed_terms.png")
    parser.set_defaults(func=run_speed)


def run_speed(args) -> int:
    from mjquad.evaluation import speed_study as study
    from mjquad.task.config import versioned_task_config

    sections = []
    term_rows, return_rows = [], []
    for version, v_max in (("v0", 5.0), ("v1", 5.0), ("v0", 20.0)):
        config = versioned_task_config(version)
        rows = study.reward_per_second(config, v_max)
        term_rows += rows
        returns = study.stretch_returns(config, v_max, args.gamma)
        return_rows += returns
        sections.append(f"Reward per second of clear straight flight, {version} "
                        f"(over_speed={config.over_speed}), v_max = {v_max:g} m/s:\n"
                        + study.markdown(rows, TERM_COLUMNS))
        sections.append(f"Discounted return (gamma {args.gamma:g} per step) of a "
                        f"{study.STRETCH_M:g} m stretch, {version}, v_max = {v_max:g} m/s:\n"
                        + study.markdown(returns, ["speed_mps", "time_s", "return", "ratio_to_5mps"]))
    noise_rows = []
    for path in args.policy:
        from mjquad.policy import Policy

        noise = study.policy_noise(Policy.load(path))
        noise_rows.append({"policy": str(path),
                           "std (thrust, rate x, y, z)": " ".join(f"{s:.3f}" for s in noise["std"]),
                           "mean step per update": " ".join(f"{s:.4f}" for s in noise["mean_step_per_update"])})
    if noise_rows:
        sections.append("Policy action noise and PPO's largest mean step per update (clip 0.2 x std):\n"
                        + study.markdown(noise_rows, list(noise_rows[0])))
    stage_rows = []
    if args.progress is not None:
        if args.final_steps is None:
            raise SystemExit("mjquad speed: --progress needs --final-steps (the run's total env steps)")
        schedule = versioned_task_config(args.version).speed_limit_schedule
        stage_rows = study.stage_speeds(args.progress, schedule, args.final_steps, args.speed_column)
        sections.append(f"Mean training speed per speed-limit stage ({args.progress}):\n"
                        + study.markdown(stage_rows, ["v_max_mps", "from", "rows", "mean_speed_mps"]))
    lost_rows, view_rows = [], []
    if args.track is not None and args.policy:
        from mjquad.evaluation import evaluate
        from mjquad.evaluation.pilots import load_pilot
        from mjquad.world.tracks import load_track

        pilot = load_pilot(str(args.policy[0]))
        evaluation = evaluate(pilot, args.track, runs=args.runs)
        waypoints = load_track(args.track).waypoint_positions
        lost_rows = study.where_time_is_lost(evaluation.log, waypoints)
        sections.append(f"Where {args.policy[0]} loses time on {args.track} ({args.runs} runs, "
                        f"success {evaluation.summary.success_rate:.0%}):\n"
                        + study.markdown(lost_rows, ["place", "time_share", "mean_speed_mps",
                                                     "time_lost_s_per_run", "v_ref_mps"]))
        view_rows = _camera_view_rows(pilot, evaluation.log)
        sections.append(f"Where the depth camera of {args.policy[0]} looks on {args.track} "
                        "(optical axis above the horizon, deg; image below the horizon: the "
                        "share in which every depth ray points below it):\n"
                        + study.markdown(view_rows, list(view_rows[0])))
    print("\n\n".join(sections))
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        for name, rows in (("reward_per_second", term_rows), ("stretch_returns", return_rows),
                           ("policy_noise", noise_rows), ("stage_speeds", stage_rows),
                           ("time_lost", lost_rows), ("camera_view", view_rows)):
            if rows:
                study.write_rows(args.out / f"{name}.csv", rows)
        from mjquad.evaluation.plots import speed_terms_figure

        speed_terms_figure(term_rows, args.out / "speed_terms.png")
        print(f"wrote {args.out}")
    return 0


def _camera_view_rows(pilot, log) -> list[dict]:
    """camera_view_by_speed of the pilot's flight log, with the camera of its own task."""
    from mjquad.evaluation.camera_view import camera_view_by_speed
    from mjquad.evaluation.pilots import evaluation_config
    from mjquad.world.task_world import depth_camera

    return camera_view_by_speed(log, depth_camera(evaluation_config(pilot)))


def _add_robustness(subparsers) -> None:
    from mjquad.evaluation.robustness import AXIS_NAMES

    parser = subparsers.add_parser(
        "robustness", help="success rate, mean speed and min clearance of a policy as each "
                           "perturbation (mass, latency, depth noise, velocity noise, wind) grows")
    parser.add_argument("--policy", required=True, help="policy .npz file (or a baseline name)")
    parser.add_argument("--track", required=True, help="track to fly (a shipped name or a .yaml path)")
    parser.add_argument("--runs", type=int, default=10, help="runs per point (default 10)")
    parser.add_argument("--points", type=int, default=3,
                        help="values per axis from 0 to its largest (default 3)")
    parser.add_argument("--axes", default=",".join(AXIS_NAMES),
                        help=f"comma-separated axes (default all: {','.join(AXIS_NAMES)})")
    parser.add_argument("--seed", type=int, default=0, help="run i is seeded seed + i (default 0)")
    parser.add_argument("--nominal", action="store_true",
                        help="sweep each axis from the nominal task (every axis at 0), not from "
                             "the policy's own: flies a policy trained with randomization in the "
                             "same conditions as one trained without")
    parser.add_argument("--out", type=Path, help="folder for robustness.csv, robustness.md and "
                                                 "robustness.png")
    parser.set_defaults(func=run_robustness)


def run_robustness(args) -> int:
    from mjquad.evaluation import robustness
    from mjquad.evaluation.report import write_csv

    by_name = {axis.name: axis for axis in robustness.AXES}
    names = [name.strip() for name in args.axes.split(",") if name.strip()]
    unknown = [name for name in names if name not in by_name]
    if unknown or not names:
        raise ValueError(f"--axes = {args.axes!r}: unknown axis {unknown[0] if unknown else '(none)'}; "
                         f"known: {', '.join(robustness.AXIS_NAMES)}")
    if args.runs < 1:
        raise ValueError(f"--runs = {args.runs}: must be >= 1")
    rows = robustness.robustness_rows(args.policy, args.track, runs=args.runs, seed=args.seed,
                                      points=args.points, axes=[by_name[n] for n in names],
                                      nominal=args.nominal)
    table = robustness.markdown_table(rows)
    print(f"Robustness of {args.policy} on {args.track} ({args.runs} runs per point, CPU):\n{table}")
    if args.out is not None:
        from mjquad.evaluation.plots import robustness_figure

        write_csv(args.out / "robustness.csv", rows)
        (args.out / "robustness.md").write_text(table + "\n")
        robustness_figure(rows, args.out / "robustness.png")
        print(f"wrote {args.out}")
    return 0


def register(subparsers) -> None:
    """Add `speed` and `robustness` to the `mjquad` command."""
    _add_speed(subparsers)
    _add_robustness(subparsers)
