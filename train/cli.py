"""`mjquad train`: train a policy with JAX PPO (MJX) or SB3 PPO (CPU VecEnv).

Configuration: the trainer's dataclass defaults, then a YAML file (--config), then --set key=value
overrides, then --seed/--total-steps. Each run gets runs/<env>-<trainer>-s<seed>-<time>/ holding
config.yaml (the resolved config), progress.csv and tb/ (logs), checkpoints/, policy.npz and
eval/step_<N>/ (an evaluation flight every --eval-every steps and one at the end: telemetry.csv,
trajectory.png; see mjquad_train.periodic_eval). `--resume RUN_DIR` continues a run from its
newest checkpoint.

The environment: --env picks the ID, --tracks the tracks of its scene (default: the ID's own) and
--env-set overrides task config fields (mjquad.task.config.TaskConfig), e.g. the minimum-time RL
baseline on one track:
  mjquad train --env MjQuad-Forest-v0 --tracks forest_1 --env-set observation=privileged
For a procedural ID, --env-set also sets the world keywords of its bank (num_variants, first_seed,
processes, waypoint_margin_m; mjquad.envs), e.g. a bank whose obstacles may stand nearer the
waypoints than the default lets them (0.25 m beyond the collision radius instead of 0.75 m):
  mjquad train --env MjQuad-MixedTurns-v1 --env-set waypoint_margin_m=0.25
JAX only: `--set num_runs=R` trains R independent runs side by side in one program, run r on the
r-th of --tracks (one policy per track, policies/<track>.npz in the run folder):
  mjquad train --env MjQuad-Racing-v0 --tracks racing_0 racing_1 racing_2 racing_3 --set num_runs=4

Multi-GPU / multi-host (JAX): `--data-parallel` puts one shard on each device. Across hosts, start
the same command on every host with --distributed and the coordinator's address in the standard
JAX variables, e.g.:
  JAX_COORDINATOR_ADDRESS=host0:1234 JAX_NUM_PROCESSES=2 JAX_PROCESS_ID=<0|1> \\
      mjquad train --trainer jax --env MjQuad-Forest-v0 --data-parallel --distributed
"""

from __future__ import annotations

import argparse
import dataclasses
import re
import shutil
import sys
import time
from pathlib import Path

import yaml

from mjquad_train.envs import TOY_ENV_ID, UnknownEnvError
from mjquad_train.run_folder import (
    RUN_SETTINGS, RunLock, StopSignals, read_run_config, truncate_progress, write_run_config,
)

DEFAULT_ENV_ID = "MjQuad-Forest-v0"

TRAINERS = ("jax", "sb3")
# Per-run scalars logged for each run of a population (--set num_runs=R), as "<track>/<name>".
POPULATION_SCALARS = ("episode/return", "episode/success", "track_start/success", "episode/waypoints_passed",
                      "episode/mean_speed_mps", "curriculum/speed_limit_mps")
# JAX PPO config fields newer than some checkpoints, at the defaults those were trained with.
JAX_FIELDS_ADDED_LATER = {"speed_gate_success": 0.0, "speed_gate_window": 8, "speed_gate_fallback": 0.0}
# Env steps between evaluation flights: about a dozen per run of each trainer's usual budget.
EVAL_EVERY_DEFAULT = {"jax": 50_000_000, "sb3": 5_000_000}
CHECKPOINT_EVERY_DEFAULT = 10_000_000
# Keywords of the env constructors other than task config fields.
ENV_KEYWORDS = ("tracks", "track", "num_variants", "first_seed", "processes", "waypoint_margin_m")
# Those of them that are floats: YAML reads `1` as an int and `1e-1` as text, and the procedural
# generators' cache key (the distribution's repr) would tell 1 from 1.0.
FLOAT_ENV_KEYWORDS = ("waypoint_margin_m",)
_EXPONENT_NUMBER = re.compile(r"^[-+]?\d+(\.\d*)?[eE][-+]?\d+$")


class ConfigError(ValueError):
    """A config file or override names an unknown field or gives a value of the wrong type."""


def add_subcommand(subparsers) -> None:
    """Add `mjquad train` to the mjquad command (the entry point mjquad.subcommands: train)."""
    parser = subparsers.add_parser("train", help="train a policy (JAX PPO on MJX or SB3 PPO)")
    add_arguments(parser)
    parser.set_defaults(func=run)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `mjquad train`."""
    parser.add_argument("--trainer", choices=TRAINERS, default="jax",
                        help="jax: JAX PPO on the functional MJX env; sb3: Stable-Baselines3 PPO on a CPU VecEnv (default: jax)")
    parser.add_argument("--env", default=DEFAULT_ENV_ID,
                        help=f"environment ID (default: {DEFAULT_ENV_ID}; {TOY_ENV_ID} is the trainers' smoke-test task)")
    parser.add_argument("--tracks", nargs="+", metavar="TRACK",
                        help="tracks of the env's scene to train on (names or .yaml paths; default: the ID's own); "
                             "with --set num_runs=R, run r trains on the r-th")
    parser.add_argument("--env-set", action="append", default=[], metavar="KEY=VALUE", dest="env_overrides",
                        help="override one task config field of the env (YAML value syntax, e.g. "
                             "--env-set observation=privileged), or set a world keyword of a procedural "
                             "ID (num_variants, first_seed, processes, waypoint_margin_m); repeatable")
    parser.add_argument("--config", type=Path, metavar="YAML", help="YAML mapping of trainer config fields to values")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                        help="override one config field (YAML value syntax, e.g. --set num_envs=4096 "
                             "--set policy_hidden=[64,64]); repeatable; see --show-config for the fields")
    parser.add_argument("--seed", type=int, help="random seed (overrides the config's seed)")
    parser.add_argument("--total-steps", type=int, metavar="N", help="environment steps of the whole run")
    parser.add_argument("--runs-dir", type=Path, default=Path("runs"), help="parent folder of run folders (default: runs)")
    parser.add_argument("--resume", type=Path, metavar="RUN_DIR", help="continue the run in RUN_DIR from its newest checkpoint")
    parser.add_argument("--init-policy", type=Path, nargs="+", metavar="POLICY",
                        help="JAX: start a new run's policy network, log std and observation normalizer from a "
                             "trained policy file of the same networks and observation (fine-tuning, e.g. a "
                             "-v0 policy on the -v1 task); the value network, optimizer and schedule start fresh. "
                             "One file for every run, or one per run of a population (--set num_runs)")
    parser.add_argument("--checkpoint-every", type=int, metavar="STEPS",
                        help="environment steps between checkpoints (default: 10,000,000; a resume keeps the run's)")
    parser.add_argument("--eval-every", type=int, metavar="STEPS",
                        help="environment steps between evaluation flights (one episode on the CPU env from the "
                             "track start, written to RUN_DIR/eval/step_<N>/ and logged as eval/*), plus one at "
                             f"the end; 0: none (default: {EVAL_EVERY_DEFAULT['jax']:,} for jax, "
                             f"{EVAL_EVERY_DEFAULT['sb3']:,} for sb3; a resume keeps the run's)")
    parser.add_argument("--eval-runs", type=int, metavar="K",
                        help="runs per evaluation: K > 1 flies K at once (seeds 10,000 + i, not those of "
                             "`mjquad eval`) and logs eval/success_rate; RUN_DIR/best_policy.npz keeps the "
                             "best policy flown, by success rate, then mean flight time (default: 1; a resume keeps the run's)")
    parser.add_argument("--export-every", type=int, metavar="STEPS",
                        help="environment steps between policy snapshots, RUN_DIR/policies/step_<N>.npz (a "
                             "population: <track>.step_<N>.npz), e.g. one per speed-curriculum stage; 0: none "
                             "(default; a resume keeps the run's)")
    parser.add_argument("--max-wall-s", type=float, metavar="SECONDS",
                        help="JAX: stop after the first chunk of updates that ends past this wall time, "
                             "then checkpoint and export as at the end of a run")
    parser.add_argument("--data-parallel", action="store_true",
                        help="JAX: one data-parallel shard per device of all hosts (num_shards = device count)")
    parser.add_argument("--distributed", action="store_true",
                        help="JAX: call jax.distributed.initialize() first (multi-host; see the module docs)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--no-tensorboard", action="store_true", help="CSV logs only")
    parser.add_argument("--show-config", action="store_true", help="print the resolved config as YAML and exit")


class _WallBudgetSpent(Exception):
    """Raised between chunks of JAX updates once --max-wall-s has passed."""


class _StopRequested(Exception):
    """Raised between chunks of JAX updates once SIGINT or SIGTERM arrived."""


def _stopped(stop, run_dir: Path, env_steps: int, logger, bar) -> int:
    """After the checkpoint that a signal asked for: close the logs, say how to go on."""
    if logger is not None:
        logger.close()
    if bar is not None:
        bar.close()
    print(f"mjquad train: stopped at {env_steps:,} env steps with a checkpoint; continue with "
          f"--resume {run_dir}", file=sys.stderr)
    return stop.exit_status


class _Snapshots:
    """--export-every: a policy file each time training passes another multiple of `every` env steps."""

    def __init__(self, folder: Path, every: int, start_steps: int):
        self.folder, self.every = folder, int(every)
        self.last_multiple = start_steps // every if every else 0

    def due(self, env_steps: int) -> bool:
        return self.every > 0 and env_steps // self.every > self.last_multiple

    def save(self, env_steps: int, policy, prefix: str = "") -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        policy.save(self.folder / f"{prefix}step_{env_steps}.npz")
        self.last_multiple = env_steps // self.every


def _config_class(trainer: str):
    if trainer == "jax":
        from mjquad_train.jax_ppo import PPOConfig

        return PPOConfig
    from mjquad_train.sb3_ppo import SB3Config

    return SB3Config


def _yaml_number(value):
    """A number written without a dot before its exponent (1e1, 5e-4): YAML 1.1, which PyYAML
    reads, takes it for text; here it is the number it looks like."""
    if isinstance(value, str) and _EXPONENT_NUMBER.match(value.strip()):
        number = float(value)
        return int(number) if number.is_integer() else number
    return value


def _coerce(cls, name: str, value, source: str):
    """Check `value` against the type of the field's default; lists become tuples."""
    fields = {field.name: field for field in dataclasses.fields(cls)}
    if name not in fields:
        raise ConfigError(f"{source}: unknown field '{name}' (fields: {', '.join(sorted(fields))})")
    default = fields[name].default
    expected = type(default)
    value = _yaml_number(value) if expected in (int, float) else value
    if expected is tuple and isinstance(value, (list, tuple)):
        return tuple(value)
    if expected is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if not isinstance(value, expected) or (expected is int and isinstance(value, bool)):
        raise ConfigError(f"{source}: field '{name}' = {value!r} should be of type {expected.__name__}")
    return value


def resolve_config(trainer: str, config_file: Path | None, overrides, seed=None, total_steps=None, base: dict | None = None):
    """The trainer config from defaults (or `base`), a YAML file, KEY=VALUE overrides and flags."""
    cls = _config_class(trainer)
    values = dict(base or {})
    if config_file is not None:
        try:
            loaded = yaml.safe_load(Path(config_file).read_text()) or {}
        except (OSError, yaml.YAMLError) as error:
            raise ConfigError(f"{config_file}: cannot read config ({error})") from None
        if not isinstance(loaded, dict):
            raise ConfigError(f"{config_file}: expected a mapping of field: value, got {type(loaded).__name__}")
        values.update({key: _coerce(cls, key, value, str(config_file)) for key, value in loaded.items()})
    for item in overrides:
        key, separator, text = item.partition("=")
        if not separator:
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE")
        values[key.strip()] = _coerce(cls, key.strip(), yaml.safe_load(text), f"--set {item}")
    if seed is not None:
        values["seed"] = seed
    if total_steps is not None:
        values["total_timesteps"] = total_steps
    values = {key: _coerce(cls, key, value, "config") for key, value in values.items()}
    return cls(**values)


def _as_tuples(value):
    """YAML lists as tuples, nested (task config fields such as speed_limit_schedule are tuples)."""
    if isinstance(value, (list, tuple)):
        return tuple(_as_tuples(item) for item in value)
    return value


def resolve_env_kwargs(tracks, env_overrides, base: dict | None = None) -> dict:
    """Keyword arguments of the env constructors: {"tracks": [...]} and task config overrides."""
    kwargs = dict(base or {})
    if tracks:
        from mjquad.envs import check_track_names

        # A name no track folder holds fails here, --show-config included, not at env creation.
        kwargs["tracks"] = check_track_names([str(track) for track in tracks])
    for item in env_overrides:
        key, separator, text = item.partition("=")
        if not separator or not key.strip():
            raise ConfigError(f"--env-set {item!r}: expected KEY=VALUE")
        kwargs[key.strip()] = yaml.safe_load(text)
    return kwargs


def _env_constructor_kwargs(env_kwargs: dict) -> dict:
    return {key: _as_tuples(value) if key != "tracks" else list(value) for key, value in env_kwargs.items()}


def _config_dict(config) -> dict:
    return {key: list(value) if isinstance(value, tuple) else value for key, value in dataclasses.asdict(config).items()}


def _progress_bar(args, total: int, initial: int):
    if args.no_progress:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="step", unit_scale=True, dynamic_ncols=True, smoothing=0.3)


def _show_progress(bar, env_steps: int, scalars: dict):
    if bar is None:
        return
    bar.update(env_steps - bar.n)
    postfix = {"steps/s": f"{scalars.get('steps_per_s', float('nan')):,.0f}"}
    for label, name in (("return", "episode/return"), ("success", "episode/success")):
        if name in scalars:
            postfix[label] = f"{scalars[name]:.3g}"
    bar.set_postfix(postfix, refresh=False)


def _new_run_dir(args, config) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    run_dir = args.runs_dir / f"{args.env}-{args.trainer}-s{config.seed}-{stamp}"
    run_dir.mkdir(parents=True, exist_ok=False)
    return run_dir


def _write_resolved(run_dir: Path, args, config) -> None:
    """config.yaml: the resolved config, the run's settings and its first command (kept on resume)."""
    resolved = {"trainer": args.trainer, "env": args.env, "env_kwargs": args.env_kwargs,
                "config": _config_dict(config), "run": {name: getattr(args, name) for name in RUN_SETTINGS},
                "command": _command_line(args)}
    if args.started_from is not None:  # kept on resume, for the exported policies' metadata
        resolved["init_policy"] = args.started_from
    if args.resume is not None:
        resolved["command"] = args.saved_run.get("command", resolved["command"])
        resolved["resumed"] = list(args.saved_run.get("resumed") or []) + [_command_line(args)]
    write_run_config(run_dir, resolved)


def _command_line(args) -> list:
    """The command that started this training: main(argv)'s words, else the process's."""
    return list(getattr(args, "command_line", None) or sys.argv)


def _resolve_run_settings(args, saved_run: dict) -> None:
    """--checkpoint-every, --eval-every, --eval-runs, --export-every: given, else the resumed run's,
    else the default."""
    defaults = {"checkpoint_every": CHECKPOINT_EVERY_DEFAULT, "eval_every": EVAL_EVERY_DEFAULT[args.trainer],
                "eval_runs": 1, "export_every": 0}
    for name in RUN_SETTINGS:
        if getattr(args, name) is None:
            setattr(args, name, saved_run.get(name, defaults[name]))
        value = getattr(args, name)
        if not isinstance(value, int) or isinstance(value, bool) or value < 0:
            raise ConfigError(f"--{name.replace('_', '-')} must be >= 0, got {value!r}")
    for name in ("checkpoint_every", "eval_runs"):
        if getattr(args, name) == 0:
            raise ConfigError(f"--{name.replace('_', '-')} must be > 0, got 0")


def _check_env(args) -> None:
    """An unknown env ID or task config field is refused before anything is built or written."""
    if args.env == TOY_ENV_ID:
        if args.env_kwargs:
            raise ConfigError(f"--tracks/--env-set: {TOY_ENV_ID} takes no env options")
        return
    from mjquad.envs import env_ids
    from mjquad.task.config import TaskConfig

    if args.env not in env_ids():
        raise UnknownEnvError(f"--env '{args.env}': unknown env ID; available: {', '.join([TOY_ENV_ID] + env_ids())}")
    fields = {field.name: field for field in dataclasses.fields(TaskConfig)}
    for key, value in list(args.env_kwargs.items()):
        if key in FLOAT_ENV_KEYWORDS:
            args.env_kwargs[key] = _env_float(key, value)
        if key in ENV_KEYWORDS:
            continue
        if key not in fields:
            raise ConfigError(f"--env-set {key}={value}: unknown task config field '{key}' "
                              f"(fields: {', '.join(sorted(fields))})")
        default = fields[key].default
        if isinstance(default, (int, float)) and not isinstance(default, bool):
            args.env_kwargs[key] = _yaml_number(value)


def _env_float(key: str, value):
    """An --env-set value of FLOAT_ENV_KEYWORDS as a float (None stays: the env's default)."""
    value = _yaml_number(value)
    if isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if value is not None and not isinstance(value, float):
        raise ConfigError(f"--env-set {key}={value}: '{key}' = {value!r} should be of type float")
    return value


def _initial_policy(path: Path, env_config: dict):
    """An --init-policy file, refused before training if it observes another layout than the env."""
    from mjquad.policy import Policy

    policy = Policy.load(path)
    trained, wanted = policy.env_config.get("observation"), env_config.get("observation")
    if trained is not None and trained != wanted:
        raise ConfigError(f"--init-policy {path}: field 'env_config.observation' = {trained!r}, but this env "
                          f"observes {wanted!r} (--env-set observation=...)")
    return policy


def _check_initial_policy_count(paths, num_runs: int) -> None:
    """--init-policy takes one file for every run or one per run; refused before the run folder exists."""
    if len(paths) not in (1, num_runs):
        raise ConfigError(f"--init-policy: {len(paths)} files for num_runs = {num_runs}: give one file for "
                          f"every run, or {num_runs} (one per run, in --tracks order)")


def _started_from_of_run(started_from, run: int):
    """The --init-policy file that run `run` started from: config.yaml's `init_policy` is one path
    (one file for every run) or a list of one per run."""
    if started_from is None or isinstance(started_from, str):
        return started_from
    return started_from[run] if len(started_from) > 1 else started_from[0]


def _policy_metadata(args, of_run: int = 0, **fields) -> dict:
    """What every exported policy of the run records, snapshots and the final one alike: the env,
    the --tracks names (evaluation warns on another track), the policy file that run `of_run`
    of a population started from, the command, plus `fields`."""
    tracks = args.env_kwargs.get("tracks")
    names = {"tracks": [Path(str(name)).stem for name in tracks]} if tracks else {}
    started_from = _started_from_of_run(args.started_from, of_run)
    initial = {"init_policy": started_from} if started_from is not None else {}
    return {"env_id": args.env, **names, **initial, **fields, "command": " ".join(_command_line(args))}


def _evaluator(args, run_dir: Path, logger, final_steps: int, start_steps: int, enabled: bool = True):
    from mjquad_train.periodic_eval import PeriodicEvaluator

    every = EVAL_EVERY_DEFAULT[args.trainer] if args.eval_every is None else args.eval_every
    tracks = args.env_kwargs.get("tracks")
    return PeriodicEvaluator(run_dir, args.env, every if enabled else 0, final_steps, logger, start_steps,
                             track=tracks[0] if tracks else None, runs=args.eval_runs)


def run(args) -> int:
    """Carry out `mjquad train` with parsed args. Returns the exit status; raises the package's
    errors (ValueError, OSError), which `mjquad` prints as one line. A start that fails leaves no
    run folder behind."""
    created = None
    if args.init_policy is not None and args.resume is not None:
        raise ConfigError("--init-policy starts a new run; --resume continues one from its checkpoint: give one of them")
    if args.init_policy is not None and args.trainer != "jax":
        raise ConfigError(f"--init-policy is for --trainer jax, not {args.trainer!r}")
    if args.resume is not None:
        saved = read_run_config(args.resume)
        args.trainer, args.env = saved["trainer"], saved["env"]
        args.saved_run = saved
        args.started_from = saved.get("init_policy")
        config = resolve_config(args.trainer, args.config, args.overrides, args.seed, args.total_steps, saved["config"])
        args.env_kwargs = resolve_env_kwargs(args.tracks, args.env_overrides, saved.get("env_kwargs"))
        _resolve_run_settings(args, saved.get("run") or {})
        run_dir = args.resume
    else:
        config = resolve_config(args.trainer, args.config, args.overrides, args.seed, args.total_steps)
        args.started_from = None
        if args.init_policy is not None:
            _check_initial_policy_count(args.init_policy, config.num_runs)
            paths = [str(path) for path in args.init_policy]
            args.started_from = paths[0] if len(paths) == 1 else paths
        args.env_kwargs = resolve_env_kwargs(args.tracks, args.env_overrides)
        _resolve_run_settings(args, {})
        run_dir = None
    _check_env(args)
    if args.show_config:
        print(yaml.safe_dump({"trainer": args.trainer, "env": args.env, "env_kwargs": args.env_kwargs,
                              "config": _config_dict(config)}, sort_keys=False))
        return 0
    if run_dir is None:
        run_dir = created = _new_run_dir(args, config)
    try:
        with RunLock(run_dir) as lock, StopSignals() as stop:
            if lock.took_over_from is not None:
                print(f"mjquad train: {lock.path}: process {lock.took_over_from} no longer runs; "
                      "taking over its lock", file=sys.stderr)
            if args.trainer == "jax":
                return _run_jax(args, config, run_dir, stop)
            return _run_sb3(args, config, run_dir, stop)
    except BaseException:
        if created is not None and not (created / "checkpoints").exists():
            shutil.rmtree(created, ignore_errors=True)
        raise


def _resume_from(paths_newest_first, load, folder: Path):
    """load(path) of the newest checkpoint that loads; a damaged one is named and skipped.

    Raises CheckpointError when none loads: --resume never starts a run again from step 0.
    """
    from mjquad_train.checkpoint import CheckpointError

    errors = []
    for path in paths_newest_first:
        try:
            loaded = load(path)
        except CheckpointError as error:
            errors.append(str(error))
            print(f"mjquad train: warning: {error}; trying the previous checkpoint", file=sys.stderr)
            continue
        if errors:
            print(f"mjquad train: resuming from the older checkpoint {path}", file=sys.stderr)
        return loaded
    if not errors:
        raise CheckpointError(f"{folder}: no checkpoint to resume from; start a new run without --resume")
    raise CheckpointError(f"{folder}: no usable checkpoint to resume from (newest: {errors[0]})")


def _run_names(track_names) -> tuple:
    """Names of a population's runs: the track names, with ".run<r>" where a track is trained
    by several runs (seeds of one track side by side: `--tracks forest_0 forest_0`)."""
    return tuple(name if track_names.count(name) == 1 else f"{name}.run{run}"
                 for run, name in enumerate(track_names))


def _run_jax(args, config, run_dir: Path, stop) -> int:
    import jax

    if args.distributed:
        jax.distributed.initialize()
    from mjquad_train.checkpoint import CheckpointFolder, load_checkpoint
    from mjquad_train.envs import at_progress, env_descriptions, make_functional_env
    from mjquad_train.jax_ppo import make_train
    from mjquad_train.logging import RunLogger, chunk_scalars

    devices = None
    if args.data_parallel:
        devices = jax.devices()
        config = dataclasses.replace(config, num_shards=len(devices))
    env = make_functional_env(args.env, **_env_constructor_kwargs(args.env_kwargs))
    env_config, platform_params = env_descriptions(env)
    trainer = make_train(config, env, devices, speed_schedule=env_config.get("speed_limit_schedule"))
    population = config.num_runs > 1
    is_writer = jax.process_index() == 0
    checkpoints = CheckpointFolder(run_dir / "checkpoints")
    meta = {"trainer": "jax_ppo", "env_id": args.env, "obs_size": trainer.obs_size, "action_size": trainer.action_size}
    config_dict = _config_dict(config)
    if args.resume is not None:
        restored, _ = _resume_from(reversed(checkpoints.all()), lambda path: load_checkpoint(
            path, trainer.checkpoint_template(), config_dict, meta,
            config_may_differ=("total_timesteps", "updates_per_chunk", "num_shards"),
            config_defaults=JAX_FIELDS_ADDED_LATER,
        ), checkpoints.folder)
        state = trainer.init(None, restored=restored)
    else:
        initial = None
        if args.init_policy is not None:
            initial = [_initial_policy(path, env_config) for path in args.init_policy]
        state = trainer.init(jax.random.PRNGKey(config.seed), initial_policy=initial)
    if is_writer:  # only once the checkpoint (if any) matched, so a refused resume leaves the run as it was
        _write_resolved(run_dir, args, config)
        truncate_progress(run_dir, trainer.env_steps(state))

    logger = RunLogger(run_dir, tensorboard=not args.no_tensorboard) if is_writer else None
    final_steps = config.num_updates * config.steps_per_update
    bar = _progress_bar(args, final_steps, trainer.env_steps(state)) if is_writer else None
    # One run's flights are the periodic evaluation; a population's policies are evaluated after training.
    evaluator = _evaluator(args, run_dir, logger, final_steps, trainer.env_steps(state),
                           enabled=is_writer and not population)
    clock = {"time": time.perf_counter(), "steps": trainer.env_steps(state), "checkpoint_steps": trainer.env_steps(state)}
    snapshots = _Snapshots(run_dir / "policies", args.export_every, trainer.env_steps(state))

    def save_checkpoint(state):
        if is_writer:
            host = trainer.shard0(state)
            update_step = trainer.env_steps(state) // config.steps_per_update
            checkpoints.save(update_step, host, config_dict, {**meta, "env_steps": trainer.env_steps(state)})

    def config_of_run(state, run):
        """The task config run `run` trains at now (its speed limit, held by its gate if any)."""
        return at_progress(env_config, trainer.progress(state, run))

    def on_chunk(state, log):
        latest_state["state"] = state
        env_steps = trainer.env_steps(state)
        now = time.perf_counter()
        scalars = chunk_scalars(log)
        if population:  # the aggregate above, and each run's own episodes
            for run, name in enumerate(variant_names):
                run_scalars = chunk_scalars({key: value[run] for key, value in log.items()})
                scalars.update({f"{name}/{key}": run_scalars[key] for key in POPULATION_SCALARS if key in run_scalars})
        # steps/s counts the environments of all runs: the device's throughput
        scalars["steps_per_s"] = config.num_runs * (env_steps - clock["steps"]) / max(now - clock["time"], 1e-9)
        clock.update(time=now, steps=env_steps)
        if logger is not None:
            logger.write(env_steps, scalars)
        _show_progress(bar, env_steps, scalars)
        if env_steps - clock["checkpoint_steps"] >= args.checkpoint_every:
            save_checkpoint(state)
            clock["checkpoint_steps"] = env_steps
        if is_writer and snapshots.due(env_steps):
            if population:
                for run, name in enumerate(variant_names):
                    snapshots.save(env_steps, trainer.export_policy(
                        state, config_of_run(state, run), platform_params,
                        _policy_metadata(args, run, env_steps=env_steps, track=run_tracks[run], run=run),
                        run=run), prefix=f"{name}.")
            else:
                snapshots.save(env_steps, trainer.export_policy(state, config_of_run(state, 0), platform_params,
                                                                _policy_metadata(args, env_steps=env_steps)))
        evaluator.maybe_evaluate(env_steps, lambda: trainer.export_policy(
            state, config_of_run(state, 0), platform_params, _policy_metadata(args, env_steps=env_steps)))
        if args.max_wall_s is not None and now - started > args.max_wall_s:
            raise _WallBudgetSpent
        if stop():
            raise _StopRequested

    # Track names (a .yaml path's stem) name each run's scalars and policy file; the metadata keeps
    # the track itself, so `mjquad eval` of a seed (forest_0.run1) on forest_0 does not warn.
    run_tracks = tuple(Path(name).stem for name in getattr(env, "variant_names", ()))[: config.num_runs]
    variant_names = _run_names(run_tracks)
    latest_state = {"state": state}
    started = time.perf_counter()
    try:
        state = trainer(None, on_chunk, state)
    except _WallBudgetSpent:
        state = latest_state["state"]
        print(f"stopped after --max-wall-s {args.max_wall_s:g} s at {trainer.env_steps(state):,} env steps",
              file=sys.stderr)
    except _StopRequested:
        save_checkpoint(latest_state["state"])
        return _stopped(stop, run_dir, trainer.env_steps(latest_state["state"]), logger, bar)
    wall_s = time.perf_counter() - started
    save_checkpoint(state)
    if is_writer:
        run_fields = {"env_steps": trainer.env_steps(state), "wall_s": wall_s,
                      "device": str(jax.devices()[0].device_kind)}
        if population:
            (run_dir / "policies").mkdir(exist_ok=True)
            for run, name in enumerate(variant_names):
                run_metadata = _policy_metadata(args, run, **run_fields, track=run_tracks[run], run=run,
                                                num_runs=config.num_runs)
                trainer.export_policy(state, config_of_run(state, run), platform_params, run_metadata,
                                      run=run).save(
                    run_dir / "policies" / f"{name}.npz")
        else:
            policy = trainer.export_policy(state, config_of_run(state, 0), platform_params,
                                           _policy_metadata(args, **run_fields))
            policy.save(run_dir / "policy.npz")
            evaluator.finish(trainer.env_steps(state), policy)
        logger.close()
        if bar is not None:
            bar.close()
        print(f"run folder: {run_dir}")
    return 0


def _speed_gate(config, env_config: dict, follows_progress: bool):
    """The run's SuccessGatedCurriculum, or None where config.speed_gate_success is 0 (off)."""
    from mjquad_train.speed_gate import SuccessGatedCurriculum

    if not config.speed_gate_success:
        return None
    if not follows_progress or "speed_limit_schedule" not in env_config:
        raise ValueError(f"SB3Config field 'speed_gate_success' = {config.speed_gate_success!r}: "
                         "this env has no speed curriculum to gate")
    return SuccessGatedCurriculum(env_config["speed_limit_schedule"], config.speed_gate_success,
                                  config.speed_gate_window, config.speed_gate_fallback)


def _restored_gate(gate, checkpoints, run_dir: Path, env_steps: int, total_steps: int) -> float:
    """Set `gate` to its state at the resumed checkpoint; returns the progress for the next rollout.
    A checkpoint written before the gate was stored in it has the gate rebuilt from progress.csv,
    as though the whole log had been trained towards `total_steps` (exact where that is unchanged)."""
    from mjquad.task.curriculum import training_progress
    from mjquad_train.checkpoint import CheckpointError
    from mjquad_train.speed_gate import GATE_FILE

    saved = checkpoints.folder_of(env_steps) / GATE_FILE
    if not saved.is_file():
        print(f"mjquad train: note: {saved} is missing (a checkpoint from before the gate was stored): "
              f"rebuilding the speed gate from progress.csv against --total-steps {total_steps}",
              file=sys.stderr)
        return gate.replay_progress_csv(run_dir / "progress.csv", total_steps, env_steps)
    try:
        return gate.restore(saved, float(training_progress(env_steps, total_steps)))
    except ValueError as error:
        raise CheckpointError(str(error)) from None


def _run_sb3(args, config, run_dir: Path, stop) -> int:
    from mjquad.task.curriculum import training_progress
    from mjquad_train.envs import at_progress, env_descriptions, make_vec_env
    from mjquad_train.logging import RunLogger
    from mjquad_train.sb3_ppo import (
        MODEL_FILE, SB3CheckpointFolder, export_sb3_policy, load_sb3_checkpoint, make_sb3_ppo, train_sb3, wrap_env,
    )

    venv = make_vec_env(args.env, config.n_envs, config.seed, **_env_constructor_kwargs(args.env_kwargs))
    checkpoints = SB3CheckpointFolder(run_dir / "checkpoints")
    if args.resume is not None:
        # A folder of the single-checkpoint layout (files directly in checkpoints/) is the oldest candidate.
        legacy = [checkpoints.folder] if (checkpoints.folder / MODEL_FILE).exists() else []
        model = _resume_from(list(reversed(checkpoints.all())) + legacy,
                             lambda folder: load_sb3_checkpoint(folder, venv, config), checkpoints.folder)
    else:
        model = make_sb3_ppo(wrap_env(venv, config), config)
    _write_resolved(run_dir, args, config)
    truncate_progress(run_dir, model.num_timesteps)
    logger = RunLogger(run_dir, tensorboard=not args.no_tensorboard)
    bar = _progress_bar(args, config.total_timesteps, model.num_timesteps)
    evaluator = _evaluator(args, run_dir, logger, config.total_timesteps, model.num_timesteps)

    # The speed curriculum (§4.3) follows the fraction of training done, as in the JAX trainer.
    follows_progress = hasattr(getattr(venv, "vector_env", None), "set_training_progress")

    # The SB3 adapter wraps our vector env, which knows the task config and the platform.
    env_config, platform_params = env_descriptions(getattr(venv, "vector_env", venv))
    snapshots = _Snapshots(run_dir / "policies", args.export_every, model.num_timesteps)
    gate = _speed_gate(config, env_config, follows_progress)
    if gate is not None and model.num_timesteps > 0:  # a resume: the gate as it was at the checkpoint
        progress = _restored_gate(gate, checkpoints, run_dir, model.num_timesteps, config.total_timesteps)
        venv.env_method("set_training_progress", progress)

    def on_update(env_steps, scalars):
        if gate is None:
            progress = float(training_progress(env_steps, config.total_timesteps))
        else:
            progress = gate.update_from_scalars(env_steps, config.total_timesteps, scalars)
            scalars = {**scalars, "curriculum/progress": progress, "curriculum/speed_limit_mps": gate.speed_limit_mps}
        if follows_progress:
            venv.env_method("set_training_progress", progress)
        logger.write(env_steps, scalars)
        _show_progress(bar, env_steps, scalars)
        exported_config = at_progress(env_config, progress)
        # With the run's metadata: a flight's policy may be kept as best_policy.npz and shipped.
        evaluator.maybe_evaluate(env_steps, lambda: export_sb3_policy(
            model, exported_config, platform_params, metadata=_policy_metadata(args, env_steps=env_steps)))
        if snapshots.due(env_steps):
            snapshots.save(env_steps, export_sb3_policy(model, exported_config, platform_params,
                                                        metadata=_policy_metadata(args, env_steps=env_steps)))

    started = time.perf_counter()
    train_sb3(model, config, on_update, lambda m: checkpoints.save(m, config, gate), args.checkpoint_every, stop)
    wall_s = time.perf_counter() - started
    checkpoints.save(model, config, gate)
    if stop():
        return _stopped(stop, run_dir, model.num_timesteps, logger, bar)
    metadata = _policy_metadata(args, wall_s=wall_s, device=config.device)
    final_progress = float(training_progress(model.num_timesteps, config.total_timesteps))
    if gate is not None:
        final_progress = gate.progress(final_progress)  # a run that ended held: its stage's start
    exported_config = at_progress(env_config, final_progress)
    policy = export_sb3_policy(model, exported_config, platform_params, metadata=metadata)
    policy.save(run_dir / "policy.npz")
    evaluator.finish(model.num_timesteps, policy)
    logger.close()
    if bar is not None:
        bar.close()
    print(f"run folder: {run_dir}")
    return 0


def main(argv=None) -> int:
    """`mjquad train` on its own (python -m mjquad_train.cli): the same one-line errors as `mjquad`."""
    from mjquad.cli import run_command

    parser = argparse.ArgumentParser(prog="mjquad train", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(parser)
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error")
    args = parser.parse_args(argv)
    # This is `mjquad train` on its own (python -m mjquad_train.cli ...): record it so.
    args.command_line = ["mjquad", "train", *(sys.argv[1:] if argv is None else argv)]
    return run_command("mjquad train", run, args, debug=args.debug)


if __name__ == "__main__":
    sys.exit(main())
