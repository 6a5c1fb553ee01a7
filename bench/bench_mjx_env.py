"""Throughput of the MJX environment: env-steps/s of jit(vmap(step)) with random actions.

Every step includes the auto-reset of finished episodes (random actions crash often) and the 144
depth rays of the observation. The steps run inside one jitted lax.scan per batch size, so the
figure is the device's, without host round trips.

  python bench/bench_mjx_env.py --envs 1024 4096 16384 65536 --steps 200
  python bench/bench_mjx_env.py --envs 64 --steps 5            # a quick CPU check
  python bench/bench_mjx_env.py --observation no_depth         # the same without ray casts
  python bench/bench_mjx_env.py --env-id MjQuad-MixedRandom-v0 --num-variants 2048 --processes 16

Every figure is also printed as one JSON line (bench/bench_json.py; the device is JAX's device,
GPU or CPU).
"""

from __future__ import annotations

import argparse
import platform
import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from bench_json import emit_figure, jax_device
from mjquad.backends.mjx import make_env


def parse_args():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, nargs="+", default=[1024, 4096, 16384, 65536],
                        help="batch sizes to measure")
    parser.add_argument("--steps", type=int, default=200, help="timed control steps per batch size")
    parser.add_argument("--env-id", default="MjQuad-Forest-v0", help="environment ID")
    parser.add_argument("--track", default=None, help="track of the ID's scene (default: its _0)")
    parser.add_argument("--observation", default="depth",
                        choices=["depth", "depth_heading", "no_depth"],
                        help="observation variant; no_depth skips the ray casts (for comparison)")
    parser.add_argument("--num-variants", type=int, default=None,
                        help="procedural IDs (ForestRandom, MixedRandom, MixedTurns): variants in the bank")
    parser.add_argument("--processes", type=int, default=None,
                        help="procedural IDs: worker processes drawing the variants not cached")
    parser.add_argument("--repeats", type=int, default=2,
                        help="timed runs per batch size (the best is kept)")
    parser.add_argument("--seed", type=int, default=0)
    return parser.parse_args()


def versions() -> str:
    import importlib.metadata as metadata

    mjx_version = metadata.version("mujoco-mjx")
    return (f"python {platform.python_version()}, jax {jax.__version__}, "
            f"mujoco {mujoco.__version__}, mujoco-mjx {mjx_version}")


def make_rollout(env, num_steps: int):
    """A jitted function (states, key) -> (states, number of finished episodes) running
    num_steps control steps of every environment with uniform random actions in [-1, 1]."""
    step = jax.vmap(env.step)

    def rollout(states, key):
        def body(carry, step_key):
            states, finished = carry
            actions = jax.random.uniform(step_key, (states.obs.shape[0], env.action_size),
                                         minval=-1.0, maxval=1.0)
            states = step(states, actions)
            done = jnp.maximum(states.terminated, states.truncated)
            return (states, finished + done.sum()), None

        (states, finished), _ = jax.lax.scan(body, (states, jnp.zeros(())),
                                             jax.random.split(key, num_steps))
        return states, finished

    return jax.jit(rollout, donate_argnums=0)


def shown_tracks(names) -> str:
    """The track names, or the first three and the count of a procedural world's many."""
    return str(names) if len(names) <= 8 else f"{names[:3]} ... ({len(names)} tracks)"


def repeat_keys(key, repeats: int) -> list:
    """One key per timed repeat, made before any timer starts: the first eager fold_in compiles
    a small program of its own (≈0.3 s on the CPU), which a timed run must not include."""
    return jax.block_until_ready([jax.random.fold_in(key, repeat) for repeat in range(repeats)])


def state_bytes(states) -> int:
    return sum(leaf.size * leaf.dtype.itemsize for leaf in jax.tree.leaves(states))


def measure(env, num_envs: int, num_steps: int, repeats: int, seed: int) -> dict:
    keys = jax.random.split(jax.random.PRNGKey(seed), num_envs)
    start = time.perf_counter()
    states = jax.jit(jax.vmap(env.reset))(keys)
    jax.block_until_ready(states)
    reset_s = time.perf_counter() - start
    rollout = make_rollout(env, num_steps)
    key = jax.random.PRNGKey(seed + 1)
    start = time.perf_counter()
    compiled = rollout.lower(states, key).compile()
    compile_s = time.perf_counter() - start
    states, finished = compiled(states, key)  # warm-up run
    jax.block_until_ready(states)
    best_s = float("inf")
    for repeat_key in repeat_keys(key, repeats):
        start = time.perf_counter()
        states, finished = compiled(states, repeat_key)
        jax.block_until_ready(finished)
        best_s = min(best_s, time.perf_counter() - start)
    return {
        "envs": num_envs,
        "reset_compile_and_run_s": reset_s,
        "compile_s": compile_s,
        "run_s": best_s,
        "steps_per_s": num_envs * num_steps / best_s,
        "episodes_finished_per_step": float(finished) / (num_envs * num_steps),
        "state_mib": state_bytes(states) / 2**20,
    }


def main():
    args = parse_args()
    print(f"device: {jax.devices()[0].device_kind} ({jax.default_backend()}), "
          f"{len(jax.devices())} device(s)")
    print(versions())
    procedural = {name: value for name, value in
                  (("num_variants", args.num_variants), ("processes", args.processes))
                  if value is not None}
    env = make_env(args.env_id, track=args.track, observation=args.observation, **procedural)
    print(f"env: {args.env_id}, tracks {shown_tracks(env.track_names)}, depth rays: {env.depth_caster}, "
          f"observation {env.observation_size}, "
          f"depth {'on' if env.config.uses_depth else 'off'}, {env.config.physics_substeps} "
          f"substeps of {env.config.physics_dt_s * 1e3:.1f} ms, {env.model.ngeom} geoms")
    print(f"timed: {args.steps} steps per batch size, best of {args.repeats}")
    header = ("envs", "compile_s", "run_s", "steps/s", "done/step", "state MiB")
    print("  ".join(f"{name:>12}" for name in header), flush=True)
    for num_envs in args.envs:
        row = measure(env, num_envs, args.steps, args.repeats, args.seed)
        print(f"{row['envs']:>12d}  {row['compile_s']:>12.1f}  {row['run_s']:>12.3f}  "
              f"{row['steps_per_s']:>12.4g}  {row['episodes_finished_per_step']:>12.4f}  "
              f"{row['state_mib']:>12.1f}", flush=True)
        name = f"mjx_env.{args.env_id}.{args.observation}.n{num_envs}"
        emit_figure(name, row["steps_per_s"], "env-steps/s", jax_device())
        emit_figure(f"{name}.compile", row["compile_s"], "s", jax_device())


if __name__ == "__main__":
    np.set_printoptions(precision=4)
    main()
