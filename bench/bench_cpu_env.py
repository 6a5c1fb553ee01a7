"""Throughput of the MuJoCo CPU environment on the forest scene with depth (env-steps/s).

Measures the single Gymnasium env and the batched env (mujoco.batch) at several batch sizes and
thread counts, with actions around hover and autoreset. Each figure is the median of several
short windows, so that a burst of load from other processes on a shared machine moves it less;
the CPU time the process used per env-step is given beside it (core-us: on an idle machine,
wall time x threads busy), and the load average before and after.

One batched control step is also split into its parts (medians over many steps, us per env):
physics (the RK4 substeps with the CTBR plugin, on the mujoco.batch threads), rays (144 per env,
the compiled ray caster on as many threads), task (the task math: NumPy on one thread for the
observation, reward, termination and checkpoints, with its heavy steps compiled: the closest
path point, the depth pooling, the SDF lookups, and the line-of-sight walk to the visible path
point on as many threads as the physics) and env (the rest of VectorEnv.step: action checks,
CTBR scaling, state reads, infos, and the autoresets, whose first-observation task math runs
once per step that ends an episode; their rays count as rays).

    python bench/bench_cpu_env.py [--seconds 1] [--repeats 5] [--num-envs 256 1024]
                                  [--threads 1 2] [--forest-random 256 | --mixed-random 256]

--forest-random N measures MjQuad-ForestRandom-v0 over N procedural variants instead of
forest_0, --mixed-random N MjQuad-MixedRandom-v0: the same physics, with the rays, the SDF and
the lines of sight computed in C from each environment's own obstacles
(mjquad.backends.procedural_rays, mjquad.task.procedural_sight; the numbers of the NumPy
references mjquad.backends.trunk_rays / obstacle_rays and mjquad.task.obstacles /
mixed_obstacles).

Besides the text, every figure is printed as one JSON line (bench/bench_json.py: name, value,
unit, device, versions, commit); `grep '^{'` collects them and bench/compare.py compares two
runs."""

from __future__ import annotations

import argparse
import os
import sys
import time
import types

import numpy as np

from bench_json import emit_figure
from mjquad.backends.mujoco_cpu import MjQuadEnv, MjQuadVectorEnv


def hover_actions(rng, platform, shape):
    hover = 2.0 * platform.hover_thrust_n / platform.collective_thrust_max_n - 1.0
    actions = rng.normal(0.0, 0.05, size=shape + (4,))
    actions[..., 0] += hover
    return np.clip(actions, -1.0, 1.0)


def _windows(step, steps_per_call: int, seconds: float, repeats: int):
    """Median env-steps/s and median CPU core-us per env-step over `repeats` windows."""
    rates, core_us = [], []
    for _ in range(repeats):
        steps, wall0, cpu0 = 0, time.perf_counter(), time.process_time()
        while time.perf_counter() - wall0 < seconds:
            step()
            steps += steps_per_call
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
        rates.append(steps / wall)
        core_us.append(1e6 * cpu / steps)
    return float(np.median(rates)), float(np.median(core_us))


def _world(args):
    """None (forest_0), or the procedural world of --forest-random / --mixed-random N variants."""
    if args.forest_random:
        from mjquad.world.forest_random import random_forest_world

        return random_forest_world(args.forest_random)
    if args.mixed_random:
        from mjquad.world.mixed_random import random_mixed_world

        return random_mixed_world(args.mixed_random)
    return None


def bench_single(seconds: float, repeats: int, world=None):
    env = MjQuadEnv(["forest_0"], world=world)
    rng = np.random.default_rng(0)
    env.reset(seed=0)

    def step():
        action = hover_actions(rng, env.world.platform, (1,))[0]
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()

    return _windows(step, 1, seconds, repeats)


class _PhaseTimer:
    """Wraps the vector env's physics and task calls to time them inside real steps."""

    def __init__(self, env: MjQuadVectorEnv):
        backend = sys.modules[type(env).__module__]  # whose task_step the runner calls
        self.times = {"physics": 0.0, "rays": 0.0, "task": 0.0}
        runner, physics = env.runner, env.physics
        self._restore = [(physics, "step", physics.step), (runner, "_depths", runner._depths),
                         (backend, "task_step", backend.task_step)]
        physics.step = self._timed("physics", physics.step)
        runner._depths = self._timed("rays", runner._depths)
        backend.task_step = self._timed("task", backend.task_step)

    def _timed(self, name, function):
        def timed(*args, **kwargs):
            start = time.perf_counter()
            try:
                return function(*args, **kwargs)
            finally:
                self.times[name] += time.perf_counter() - start
        return timed

    def close(self):
        for owner, name, function in self._restore:
            if isinstance(owner, types.ModuleType):
                setattr(owner, name, function)
            else:
                delattr(owner, name)  # back to the class's method


def split_step(env: MjQuadVectorEnv, actions, steps: int = 30) -> dict:
    """Median us per env of each part of one batched step (see the module docstring)."""
    timer = _PhaseTimer(env)
    samples = {name: [] for name in ("physics", "rays", "task", "env", "total")}
    try:
        for _ in range(steps):
            for name in timer.times:
                timer.times[name] = 0.0
            start = time.perf_counter()
            env.step(actions)
            total = time.perf_counter() - start
            for name, value in timer.times.items():
                samples[name].append(value)
            samples["env"].append(total - sum(timer.times.values()))
            samples["total"].append(total)
    finally:
        timer.close()
    return {name: 1e6 * float(np.median(values)) / env.num_envs
            for name, values in samples.items()}


def bench_batched(num_envs: int, nthread: int, seconds: float, repeats: int, world=None):
    env = MjQuadVectorEnv(["forest_0"], num_envs, nthread=nthread, world=world)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    actions = hover_actions(rng, env.world.platform, (num_envs,))
    for _ in range(3):
        env.step(actions)
    rate, core_us = _windows(lambda: env.step(actions), num_envs, seconds, repeats)
    split = split_step(env, actions)
    env.close()
    return rate, core_us, split


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1.0, help="length of one window (s)")
    parser.add_argument("--repeats", type=int, default=5, help="windows per figure (median)")
    parser.add_argument("--num-envs", type=int, nargs="+", default=[256, 1024])
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--skip-single", action="store_true")
    procedural = parser.add_mutually_exclusive_group()
    procedural.add_argument("--forest-random", type=int, default=0, metavar="N",
                            help="measure MjQuad-ForestRandom-v0 over N variants, not forest_0")
    procedural.add_argument("--mixed-random", type=int, default=0, metavar="N",
                            help="measure MjQuad-MixedRandom-v0 over N variants, not forest_0")
    args = parser.parse_args()
    world = _world(args)
    if args.forest_random:
        env_name, scene = f"MjQuad-ForestRandom-v0, {args.forest_random} variants", \
            f"forest_random{args.forest_random}"
    elif args.mixed_random:
        env_name, scene = f"MjQuad-MixedRandom-v0, {args.mixed_random} variants", \
            f"mixed_random{args.mixed_random}"
    else:
        env_name, scene = "forest_0", "forest_0"
    print(f"env: {env_name}")
    print(f"CPU cores visible: {os.cpu_count()}, load average (1 min) before: "
          f"{os.getloadavg()[0]:.2f}")
    if not args.skip_single:
        rate, core_us = bench_single(args.seconds, args.repeats, world)
        print(f"single env:                 {rate:8.0f} env-steps/s  ({core_us:6.1f} core-us/step)")
        emit_figure(f"cpu_env.{scene}.single", rate, "env-steps/s")
    for num_envs in args.num_envs:
        for nthread in args.threads:
            rate, core_us, split = bench_batched(num_envs, nthread, args.seconds, args.repeats,
                                                 world)
            parts = ", ".join(f"{name} {value:.1f}" for name, value in split.items())
            print(f"batched N={num_envs:5d} threads={nthread}: {rate:8.0f} env-steps/s  "
                  f"({core_us:6.1f} core-us/step; us per env: {parts})")
            name = f"cpu_env.{scene}.batched.n{num_envs}.t{nthread}"
            emit_figure(name, rate, "env-steps/s")
            for part, value in split.items():
                emit_figure(f"{name}.{part}", value, "us/env")
    print(f"load average (1 min) after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
