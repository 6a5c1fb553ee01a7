"""Where the device time of an MJX env step and of a JAX PPO update goes: timed jitted pieces.

Env step (per env-step, at each batch size): the physics substeps, the 144 depth rays, the task
math (observation, reward, termination, guidance, the checkpoint store and its pooled depths)
and the auto-reset (drawing a new episode start and selecting it into the finished
environments), each jitted alone in a lax.scan of --steps iterations over the same batch, beside
the whole step (env.step, as bench/bench_mjx_env.py times it). "rest" is the whole step minus the
four pieces: the random-number splits, the metrics and what XLA fuses differently when the
pieces run together (it can be negative when fusion makes the whole cheaper than its parts).

PPO update (per update of --ppo-envs environments x 32 steps, the README's PPO settings): the
rollout (env steps with policy inference), policy inference alone (the policy mean and two value
heads per step, as the rollout runs them), GAE, the SGD epochs (4 x 16 minibatches of loss,
gradient and Adam) and the whole update (the trainer's compiled update).

The state's bytes per environment are printed beside the figures: the auto-reset selects every
leaf of the state but the checkpoint store, which the task writes one row per env and the reset
reads one row of; the store is 7.6 of the 10.9 kB per env of the forest.

  python bench/profile_mjx.py --envs 16384 65536 --ppo-envs 16384      # the GPU profile
  python bench/profile_mjx.py --envs 64 --steps 3 --ppo-envs 64 --repeats 1   # a CPU check
  python bench/profile_mjx.py --envs 16384 65536 --ppo-envs 0 --fixed-checkpoints

--fixed-checkpoints profiles the same env with the checkpoint store taken out, as the procedural
IDs run (TaskWorld.fixed_checkpoints: starts from the initial hovers, nothing recorded): the
step without the store's 7.6 kB per env, its writes and its gathers. Beside the default profile
it tells whether the store is what the task math and the auto-reset pay for at large batches.

Every figure is also printed as one JSON line (bench/bench_json.py).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import jax
import jax.numpy as jnp

from bench_json import emit_figure, jax_device
from bench_mjx_env import repeat_keys, shown_tracks, state_bytes, versions
from mjquad.backends.mjx import MjxQuadEnv, make_env
from mjquad.backends.mjx_start_depths import record_checkpoint_depths
from mjquad.quad.controller import normalized_to_ctbr
from mjquad.task.step import task_step

ENV_PIECES = ("physics", "depth", "task", "reset")


def parse_args():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, nargs="+", default=[16384, 65536],
                        help="batch sizes of the env-step profile")
    parser.add_argument("--steps", type=int, default=100, help="timed iterations of each piece")
    parser.add_argument("--ppo-envs", type=int, default=16384,
                        help="environments of the PPO profile (0: skip it)")
    parser.add_argument("--env-id", default="MjQuad-Forest-v0", help="environment ID")
    parser.add_argument("--track", default=None, help="track of the ID's scene (default: its _0)")
    parser.add_argument("--repeats", type=int, default=2, help="timed runs (the best is kept)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--fixed-checkpoints", action="store_true",
                        help="take the checkpoint store out of the env (starts from the initial "
                             "hovers, nothing recorded), as the procedural IDs run")
    return parser.parse_args()


def compile_scanned(body, carry, key, num_steps: int):
    """The compiled lax.scan of `body(carry, key) -> carry` over num_steps keys split from `key`
    (called as compiled(carry, key))."""

    def run(carry, key):
        return jax.lax.scan(lambda c, k: (body(c, k), None), carry,
                            jax.random.split(key, num_steps))[0]

    return jax.jit(run).lower(carry, key).compile()


def time_scanned(body, carry, key, num_steps: int, repeats: int) -> float:
    """Best wall time (s) of a jitted lax.scan of `body(carry, key) -> carry` over num_steps
    keys, after one warm-up run (compilation excluded)."""
    compiled = compile_scanned(body, carry, key, num_steps)
    jax.block_until_ready(compiled(carry, key))
    best = float("inf")
    for repeat_key in repeat_keys(key, repeats):
        start = time.perf_counter()
        jax.block_until_ready(compiled(carry, repeat_key))
        best = min(best, time.perf_counter() - start)
    return best


def env_pieces(env):
    """{name: body(states, key) -> states} for the batched env pieces and the whole step. Each
    piece feeds what it computes back into the carried states, so that XLA can neither drop it
    nor hoist it out of the loop."""
    config = env.config

    def physics(state, key):
        action = jax.random.uniform(key, (env.action_size,), minval=-1.0, maxval=1.0)
        command = normalized_to_ctbr(action, env.platform, jnp)
        data, rotor = env._run_substeps(state.physics, command, state.rotor_speeds_radps,
                                        state.drag_coefficients, state.info.get("dynamics"))
        return state._replace(physics=data, rotor_speeds_radps=rotor)

    def depth(state, key):
        physics = env._read(state.physics, state.rotor_speeds_radps)
        jitter = 0.05 * jax.random.normal(key, (1, 3))
        physics = physics._replace(position_m=physics.position_m + jitter)
        depths, counts = env._depths(physics, state.task.track_id)
        used = depths.sum() + counts["depth_geoms_culled"]
        return state._replace(reward=state.reward + 1e-9 * used)

    def task(state, key):
        physics = env._read(state.physics, state.rotor_speeds_radps)
        depth_key, store_key = jax.random.split(key)
        depths = 10.0 * jax.random.uniform(depth_key, (1, 144))  # no cast: the task's own cost
        store_uniform = jax.random.uniform(store_key, (1,))
        result = task_step(config, env._context, state.task, physics, depths, state.checkpoints,
                           store_uniform, xp=jnp, physics_ok=jnp.ones((1,), bool))
        checkpoint_depths = state.checkpoint_depths_m
        if checkpoint_depths is not None:
            checkpoint_depths = record_checkpoint_depths(
                checkpoint_depths, state.task.track_id, result.info["checkpoint_passed"],
                store_uniform, config.checkpoint_store_probability,
                jnp.logical_not(result.termination.terminated), env.pooled_depths(depths))
        return state._replace(obs=result.observation[0], reward=result.reward[0],
                              task=result.state, checkpoints=result.checkpoints,
                              checkpoint_depths_m=checkpoint_depths)

    def reset(state, key):
        done_key, start_key = jax.random.split(key)
        done = jax.random.uniform(done_key) < 0.05
        store = env._initial_store if state.checkpoints is None else state.checkpoints
        store_depths = (env._initial_checkpoint_depths if state.checkpoint_depths_m is None
                        else state.checkpoint_depths_m)
        data, rotor, drag, task, obs, _ = env._start_episode(
            start_key, store, store_depths, state.info["train_progress"],
            state.info["track_mask"])

        def pick(new, old):
            return jax.tree.map(lambda a, b: jnp.where(done, a, b), new, old)

        return state._replace(physics=pick(data, state.physics),
                              rotor_speeds_radps=pick(rotor, state.rotor_speeds_radps),
                              drag_coefficients=pick(drag, state.drag_coefficients),
                              task=pick(task, state.task), obs=pick(obs, state.obs))

    def whole_step(state, key):
        action = jax.random.uniform(key, (env.action_size,), minval=-1.0, maxval=1.0)
        return env.step(state, action)

    pieces = {"physics": physics, "depth": depth, "task": task, "reset": reset,
              "whole step": whole_step}
    return {name: batched(body) for name, body in pieces.items()}


def batched(body):
    """A piece of one environment over the batch, one key per environment."""
    def run(states, key):
        keys = jax.random.split(key, states.reward.shape[0])
        return jax.vmap(body)(states, keys)
    return run


def profile_env(env, num_envs: int, num_steps: int, repeats: int, seed: int) -> dict:
    states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(seed), num_envs))
    key = jax.random.PRNGKey(seed + 1)
    per_step_ns = {}
    for name, body in env_pieces(env).items():
        seconds = time_scanned(body, states, key, num_steps, repeats)
        per_step_ns[name] = seconds / (num_envs * num_steps) * 1e9
    per_step_ns["rest"] = per_step_ns["whole step"] - sum(per_step_ns[n] for n in ENV_PIECES)
    return {"per_step_ns": per_step_ns, "state_bytes_per_env": state_bytes(states) / num_envs}


def profile_ppo(env, num_envs: int, repeats: int, seed: int) -> dict:
    """Seconds per update of each PPO piece at num_envs environments."""
    from mjquad_train import networks
    from mjquad_train.gae import compute_gae
    from mjquad_train.jax_ppo import PPOConfig, make_train

    config = PPOConfig(num_envs=num_envs, total_timesteps=num_envs * 32 * 10, updates_per_chunk=1,
                       reward_scale=0.01, seed=seed)
    trainer = make_train(config, env)
    state = trainer.init(jax.random.PRNGKey(seed))
    seconds = {}

    def best_of(compiled, *args):
        jax.block_until_ready(compiled(*args))
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            jax.block_until_ready(compiled(*args))
            times.append(time.perf_counter() - start)
        return min(times)

    rollout = trainer._parallel(lambda s: trainer._rollout(s)[1:])
    seconds["rollout"] = best_of(rollout.lower(state).compile(), state)

    obs = state.env_state.obs[0]  # (N, obs)
    params = jax.tree.map(lambda leaf: leaf[0], state.params)

    def inference(params, obs, key):
        def step(total, step_key):
            noisy = obs + 0.01 * jax.random.normal(step_key, obs.shape)
            mean = networks.policy_mean(params["policy"], noisy, config.activation)
            value = networks.value(params["value"], noisy, config.activation)
            terminal = networks.value(params["value"], noisy[::-1], config.activation)
            return total + mean.sum() + value.sum() + terminal.sum(), None
        return jax.lax.scan(step, jnp.zeros(()), jax.random.split(key, config.num_steps))[0]

    key = jax.random.PRNGKey(seed + 2)
    seconds["policy inference"] = best_of(
        jax.jit(inference).lower(params, obs, key).compile(), params, obs, key)

    shape = (config.num_steps, num_envs)
    rewards, values, successors = (jax.random.normal(k, shape) for k in jax.random.split(key, 3))
    flags = (jax.random.uniform(key, shape) < 0.01).astype(jnp.float32)
    gae = jax.jit(lambda r, v, s, d: compute_gae(r, v, s, d, d, config.gamma, config.gae_lambda))
    seconds["GAE"] = best_of(gae.lower(rewards, values, successors, flags).compile(),
                             rewards, values, successors, flags)

    seconds["SGD epochs"] = best_of(*sgd_epochs(trainer, state, key))
    counts = jnp.ones((config.num_shards,), jnp.int32)
    seconds["whole update"] = best_of(trainer._chunk(1).lower(state, counts).compile(), state,
                                      counts)
    return {"seconds_per_update": seconds, "steps_per_update": config.steps_per_update}


def sgd_epochs(trainer, state, key):
    """The compiled SGD epochs of one update (the trainer's own) on a random rollout, and its
    arguments (for best_of)."""
    from mjquad_train.jax_ppo import Transition

    samples = trainer.envs_per_shard * trainer.config.num_steps
    keys = jax.random.split(key, 4)
    batch = Transition(
        obs_norm=jax.random.normal(keys[0], (1, samples, trainer.obs_size)),
        action=jax.random.normal(keys[1], (1, samples, trainer.action_size)),
        log_prob=jnp.full((1, samples), -4.0), value=jax.random.normal(keys[2], (1, samples)),
        reward=jnp.zeros((1, samples)), terminated=jnp.zeros((1, samples)),
        done=jnp.zeros((1, samples)), terminal_value=jnp.zeros((1, samples)))
    advantages = jax.random.normal(keys[3], (1, samples))

    def epochs(params, opt_state, samples, key):
        (params, _), _ = trainer._sgd_epochs(params, opt_state, samples, key)
        return params

    args = (state.params, state.opt_state, (batch, advantages, advantages),
            trainer._broadcast(key))
    return trainer._parallel(epochs).lower(*args).compile(), *args


def main():
    args = parse_args()
    device = jax_device()
    print(f"device: {jax.devices()[0].device_kind} ({jax.default_backend()})")
    print(versions())
    env = make_env(args.env_id, track=args.track)
    name = args.env_id
    if args.fixed_checkpoints:
        env = MjxQuadEnv((), world=dataclasses.replace(env.world, fixed_checkpoints=True))
        name += ".fixed_checkpoints"
    print(f"env: {name}, tracks {shown_tracks(env.track_names)}, depth rays: {env.depth_caster}, "
          f"{env.config.physics_substeps} substeps; {args.steps} iterations a piece, best of "
          f"{args.repeats}")
    columns = ENV_PIECES + ("rest", "whole step")
    print(f"{'envs':>8}  " + "  ".join(f"{name:>12}" for name in columns)
          + f"  {'state B/env':>12}   (ns per env-step)", flush=True)
    for num_envs in args.envs:
        row = profile_env(env, num_envs, args.steps, args.repeats, args.seed)
        ns = row["per_step_ns"]
        print(f"{num_envs:>8d}  " + "  ".join(f"{ns[name]:>12.2f}" for name in columns)
              + f"  {row['state_bytes_per_env']:>12.0f}", flush=True)
        for piece in columns:
            emit_figure(f"profile.env.{name}.n{num_envs}.{piece.replace(' ', '_')}",
                        ns[piece], "ns/env-step", device)
        emit_figure(f"profile.env.{name}.n{num_envs}.state_bytes",
                    row["state_bytes_per_env"], "bytes/env", device)
    if args.ppo_envs:
        row = profile_ppo(env, args.ppo_envs, args.repeats, args.seed)
        seconds = row["seconds_per_update"]
        total = seconds["whole update"]
        print(f"PPO, {args.ppo_envs} envs x 32 steps = {row['steps_per_update']} env-steps "
              f"per update:")
        for piece, value in seconds.items():
            print(f"  {piece:>16}: {value * 1e3:9.2f} ms  ({value / total:6.1%} of the update)")
            emit_figure(f"profile.ppo.{name}.n{args.ppo_envs}.{piece.replace(' ', '_')}",
                        value * 1e3, "ms/update", device)
        print(f"  whole update: {row['steps_per_update'] / total:.4g} env-steps/s")


if __name__ == "__main__":
    main()
