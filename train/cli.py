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
import sys
import time
from pathlib import Path

import yaml

from mjquad_train.envs import TOY_ENV_ID

TRAINERS = ("jax", "sb3")
# Per-run scalars logged for each run of a population (--set num_runs=R), as "<track>/<name>".
POPULATION_SCALARS = ("episode/return", "episode/success", "episode/waypoints_passed")
# Env steps between evaluation flights: about a dozen per run of each trainer's usual budget.
EVAL_EVERY_DEFAULT = {"jax": 50_000_000, "sb3": 5_000_000}


class ConfigError(ValueError):
    """A config file or override names an unknown field or gives a value of the wrong type."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `mjquad train`."""
    parser.add_argument("--trainer", choices=TRAINERS, default="jax",
                        help="jax: JAX PPO on the functional MJX env; sb3: Stable-Baselines3 PPO on a CPU VecEnv (default: jax)")
    parser.add_argument("--env", default=TOY_ENV_ID, help=f"environment ID (default: {TOY_ENV_ID}, the smoke-test task)")
    parser.add_argument("--tracks", nargs="+", metavar="TRACK",
                        help="tracks of the env's scene to train on (names or .yaml paths; default: the ID's own); "
                             "with --set num_runs=R, run r trains on the r-th")
    parser.add_argument("--env-set", action="append", default=[], metavar="KEY=VALUE", dest="env_overrides",
                        help="override one task config field of the env (YAML value syntax, e.g. "
                             "--env-set observation=privileged); repeatable")
    parser.add_argument("--config", type=Path, metavar="YAML", help="YAML mapping of trainer config fields to values")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                        help="override one config field (YAML value syntax, e.g. --set num_envs=4096 "
                             "--set policy_hidden=[64,64]); repeatable; see --show-config for the fields")
    parser.add_argument("--seed", type=int, help="random seed (overrides the config's seed)")
    parser.add_argument("--total-steps", type=int, metavar="N", help="environment steps of the whole run")
    parser.add_argument("--runs-dir", type=Path, default=Path("runs"), help="parent folder of run folders (default: runs)")
    parser.add_argument("--resume", type=Path, metavar="RUN_DIR", help="continue the run in RUN_DIR from its newest checkpoint")
    parser.add_argument("--checkpoint-every", type=int, default=10_000_000, metavar="STEPS",
                        help="environment steps between checkpoints (default: 10,000,000)")
    parser.add_argument("--eval-every", type=int, metavar="STEPS",
                        help="environment steps between evaluation flights (one episode on the CPU env from the "
                             "track start, written to RUN_DIR/eval/step_<N>/ and logged as eval/*), plus one at "
                             f"the end; 0: none (default: {EVAL_EVERY_DEFAULT['jax']:,} for jax, "
                             f"{EVAL_EVERY_DEFAULT['sb3']:,} for sb3)")
    parser.add_argument("--export-every", type=int, default=0, metavar="STEPS",
                        help="environment steps between policy snapshots, RUN_DIR/policies/step_<N>.npz (a "
                             "population: <track>.step_<N>.npz), e.g. one per speed-curriculum stage; 0: none "
                             "(default)")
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


def _coerce(cls, name: str, value, source: str):
    """Check `value` against the type of the field's default; lists become tuples."""
    fields = {field.name: field for field in dataclasses.fields(cls)}
    if name not in fields:
        raise ConfigError(f"{source}: unknown field '{name}' (fields: {', '.join(sorted(fields))})")
    default = fields[name].default
    expected = type(default)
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
        kwargs["tracks"] = [str(track) for track in tracks]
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
    resolved = {"trainer": args.trainer, "env": args.env, "env_kwargs": args.env_kwargs,
                "config": _config_dict(config), "command": sys.argv}
    (run_dir / "config.yaml").write_text(yaml.safe_dump(resolved, sort_keys=False))


def _evaluator(args, run_dir: Path, logger, final_steps: int, start_steps: int, enabled: bool = True):
    from mjquad_train.periodic_eval import PeriodicEvaluator

    every = EVAL_EVERY_DEFAULT[args.trainer] if args.eval_every is None else args.eval_every
    tracks = args.env_kwargs.get("tracks")
    return PeriodicEvaluator(run_dir, args.env, every if enabled else 0, final_steps, logger, start_steps,
                             track=tracks[0] if tracks else None)


def run(args) -> int:
    """Carry out `mjquad train` with parsed args. Returns the exit status."""
    try:
        if args.resume is not None:
            saved = yaml.safe_load((args.resume / "config.yaml").read_text())
            args.trainer, args.env = saved["trainer"], saved["env"]
            config = resolve_config(args.trainer, args.config, args.overrides, args.seed, args.total_steps, saved["config"])
            args.env_kwargs = resolve_env_kwargs(args.tracks, args.env_overrides, saved.get("env_kwargs"))
            run_dir = args.resume
        else:
            config = resolve_config(args.trainer, args.config, args.overrides, args.seed, args.total_steps)
            args.env_kwargs = resolve_env_kwargs(args.tracks, args.env_overrides)
            run_dir = None
        if args.show_config:
            print(yaml.safe_dump({"trainer": args.trainer, "env": args.env, "env_kwargs": args.env_kwargs,
                                  "config": _config_dict(config)}, sort_keys=False))
            return 0
        if args.env_kwargs and args.env == TOY_ENV_ID:
            raise ConfigError(f"--tracks/--env-set: {TOY_ENV_ID} takes no env options")
        if args.export_every < 0:
            raise ConfigError(f"--export-every must be >= 0, got {args.export_every}")
        if run_dir is None:
            run_dir = _new_run_dir(args, config)
        if args.trainer == "jax":
            return _run_jax(args, config, run_dir)
        return _run_sb3(args, config, run_dir)
    except (ValueError, OSError) as error:  # ConfigError, CheckpointError, UnknownEnvError, missing files
        print(f"mjquad train: error: {error}", file=sys.stderr)
        return 2


def _run_jax(args, config, run_dir: Path) -> int:
    import jax

    if args.distributed:
        jax.distributed.initialize()
    from mjquad_train.checkpoint import CheckpointFolder, load_checkpoint
    from mjquad_train.envs import env_descriptions, make_functional_env
    from mjquad_train.jax_ppo import make_train
    from mjquad_train.logging import RunLogger, chunk_scalars

    devices = None
    if args.data_parallel:
        devices = jax.devices()
        config = dataclasses.replace(config, num_shards=len(devices))
    env = make_functional_env(args.env, **_env_constructor_kwargs(args.env_kwargs))
    trainer = make_train(config, env, devices)
    population = config.num_runs > 1
    is_writer = jax.process_index() == 0
    checkpoints = CheckpointFolder(run_dir / "checkpoints")
    meta = {"trainer": "jax_ppo", "env_id": args.env, "obs_size": trainer.obs_size, "action_size": trainer.action_size}
    config_dict = _config_dict(config)
    latest = checkpoints.latest() if args.resume is not None else None
    if latest is not None:
        restored, _ = load_checkpoint(
            latest, trainer.checkpoint_template(), config_dict, meta,
            config_may_differ=("total_timesteps", "updates_per_chunk", "num_shards"),
        )
        state = trainer.init(None, restored=restored)
    else:
        state = trainer.init(jax.random.PRNGKey(config.seed))
    if is_writer:  # only once the checkpoint (if any) matched, so a refused resume leaves the run as it was
        _write_resolved(run_dir, args, config)

    logger = RunLogger(run_dir, tensorboard=not args.no_tensorboard) if is_writer else None
    final_steps = config.num_updates * config.steps_per_update
    bar = _progress_bar(args, final_steps, trainer.env_steps(state)) if is_writer else None
    # One run's flights are the periodic evaluation; a population's policies are evaluated after training.
    evaluator = _evaluator(args, run_dir, logger, final_steps, trainer.env_steps(state),
                           enabled=is_writer and not population)
    env_config, platform_params = env_descriptions(env)
    clock = {"time": time.perf_counter(), "steps": trainer.env_steps(state), "checkpoint_steps": trainer.env_steps(state)}
    snapshots = _Snapshots(run_dir / "policies", args.export_every, trainer.env_steps(state))

    def save_checkpoint(state):
        if is_writer:
            host = trainer.shard0(state)
            update_step = trainer.env_steps(state) // config.steps_per_update
            checkpoints.save(update_step, host, config_dict, {**meta, "env_steps": trainer.env_steps(state)})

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
            snapshot_metadata = {"env_id": args.env, "env_steps": env_steps, "command": " ".join(sys.argv),
                                 "training_progress": min(env_steps / final_steps, 1.0)}
            if population:
                for run, name in enumerate(variant_names):
                    snapshots.save(env_steps, trainer.export_policy(
                        state, env_config, platform_params, {**snapshot_metadata, "track": name, "run": run}, run=run),
                        prefix=f"{name}.")
            else:
                snapshots.save(env_steps, trainer.export_policy(state, env_config, platform_params, snapshot_metadata))
        evaluator.maybe_evaluate(env_steps, lambda: trainer.export_policy(state, env_config, platform_params))
        if args.max_wall_s is not None and now - started > args.max_wall_s:
            raise _WallBudgetSpent

    # Track names (a .yaml path's stem) name each run's scalars and policy file.
    variant_names = tuple(Path(name).stem for name in getattr(env, "variant_names", ()))[: config.num_runs]
    latest_state = {"state": state}
    started = time.perf_counter()
    try:
        state = trainer(None, on_chunk, state)
    except _WallBudgetSpent:
        state = latest_state["state"]
        print(f"stopped after --max-wall-s {args.max_wall_s:g} s at {trainer.env_steps(state):,} env steps",
              file=sys.stderr)
    wall_s = time.perf_counter() - started
    save_checkpoint(state)
    if is_writer:
        metadata = {"env_id": args.env, "env_steps": trainer.env_steps(state), "wall_s": wall_s,
                    "training_progress": min(trainer.env_steps(state) / final_steps, 1.0),
                    "device": str(jax.devices()[0].device_kind), "command": " ".join(sys.argv)}
        if population:
            (run_dir / "policies").mkdir(exist_ok=True)
            for run, name in enumerate(variant_names):
                run_metadata = {**metadata, "track": name, "run": run, "num_runs": config.num_runs}
                trainer.export_policy(state, env_config, platform_params, run_metadata, run=run).save(
                    run_dir / "policies" / f"{name}.npz")
        else:
            policy = trainer.export_policy(state, env_config, platform_params, metadata)
            policy.save(run_dir / "policy.npz")
            evaluator.finish(trainer.env_steps(state), policy)
        logger.close()
        if bar is not None:
            bar.close()
        print(f"run folder: {run_dir}")
    return 0


def _run_sb3(args, config, run_dir: Path) -> int:
    from mjquad_train.envs import env_descriptions, make_vec_env
    from mjquad_train.logging import RunLogger
    from mjquad_train.sb3_ppo import (
        export_sb3_policy, load_sb3_checkpoint, make_sb3_ppo, save_sb3_checkpoint, train_sb3, wrap_env,
    )

    venv = make_vec_env(args.env, config.n_envs, config.seed, **_env_constructor_kwargs(args.env_kwargs))
    checkpoint_dir = run_dir / "checkpoints"
    if args.resume is not None and (checkpoint_dir / "sb3_model.zip").exists():
        model = load_sb3_checkpoint(checkpoint_dir, venv, config)
    else:
        model = make_sb3_ppo(wrap_env(venv, config), config)
    _write_resolved(run_dir, args, config)
    logger = RunLogger(run_dir, tensorboard=not args.no_tensorboard)
    bar = _progress_bar(args, config.total_timesteps, model.num_timesteps)
    evaluator = _evaluator(args, run_dir, logger, config.total_timesteps, model.num_timesteps)

    # The speed curriculum (§4.3) follows the fraction of training done, as in the JAX trainer.
    follows_progress = hasattr(getattr(venv, "vector_env", None), "set_training_progress")

    # The SB3 adapter wraps our vector env, which knows the task config and the platform.
    env_config, platform_params = env_descriptions(getattr(venv, "vector_env", venv))
    snapshots = _Snapshots(run_dir / "policies", args.export_every, model.num_timesteps)

    def on_update(env_steps, scalars):
        if follows_progress:
            venv.env_method("set_training_progress", min(env_steps / config.total_timesteps, 1.0))
        logger.write(env_steps, scalars)
        _show_progress(bar, env_steps, scalars)
        evaluator.maybe_evaluate(env_steps, lambda: export_sb3_policy(model))
        if snapshots.due(env_steps):
            snapshots.save(env_steps, export_sb3_policy(model, env_config, platform_params, metadata={
                "env_id": args.env, "env_steps": env_steps, "command": " ".join(sys.argv),
                "training_progress": min(env_steps / config.total_timesteps, 1.0)}))

    started = time.perf_counter()
    train_sb3(model, config, on_update, lambda m: save_sb3_checkpoint(checkpoint_dir, m, config), args.checkpoint_every)
    wall_s = time.perf_counter() - started
    save_sb3_checkpoint(checkpoint_dir, model, config)
    metadata = {"env_id": args.env, "wall_s": wall_s, "device": config.device, "command": " ".join(sys.argv)}
    policy = export_sb3_policy(model, env_config, platform_params, metadata=metadata)
    policy.save(run_dir / "policy.npz")
    evaluator.finish(model.num_timesteps, policy)
    logger.close()
    if bar is not None:
        bar.close()
    print(f"run folder: {run_dir}")
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="mjquad train", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
