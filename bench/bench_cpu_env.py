"""Throughput of the MuJoCo CPU environment on the forest scene with depth (env-steps/s).

Measures the single Gymnasium env and the batched env (mujoco.batch) at several batch sizes and
thread counts, with actions around hover and autoreset, and splits one batched control step into
physics (5 RK4 substeps with the CTBR plugin), depth rays (144 per env) and task math (NumPy).

    python bench/bench_cpu_env.py [--seconds 5] [--num-envs 64 256] [--threads 1 2]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from mjquad.backends.mujoco_cpu import MjQuadEnv, MjQuadVectorEnv
from mjquad.quad.controller import normalized_to_ctbr
from mjquad.task.step import task_step


def hover_actions(rng, platform, shape):
    hover = 2.0 * platform.hover_thrust_n / platform.collective_thrust_max_n - 1.0
    actions = rng.normal(0.0, 0.05, size=shape + (4,))
    actions[..., 0] += hover
    return np.clip(actions, -1.0, 1.0)


def bench_single(seconds: float) -> float:
    env = MjQuadEnv(["forest_0"])
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        action = hover_actions(rng, env.world.platform, (1,))[0]
        _, _, terminated, truncated, _ = env.step(action)
        steps += 1
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def bench_batched(num_envs: int, nthread: int, seconds: float):
    env = MjQuadVectorEnv(["forest_0"], num_envs, nthread=nthread)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    actions = hover_actions(rng, env.world.platform, (num_envs,))
    for _ in range(3):
        env.step(actions)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        env.step(actions)
        steps += num_envs
    rate = steps / (time.perf_counter() - start)
    return rate, split_step(env, actions)


def split_step(env: MjQuadVectorEnv, actions, repeats: int = 5) -> dict:
    """Seconds per batched control step spent in physics, rays and task math."""
    runner = env.runner

    times = {"physics": 0.0, "rays": 0.0, "task": 0.0}
    for _ in range(repeats):
        t0 = time.perf_counter()
        ok = runner.physics.step(normalized_to_ctbr(actions, env.world.platform))
        physics = runner.physics.read()
        t1 = time.perf_counter()
        depths = runner._depths(physics)
        t2 = time.perf_counter()
        result = task_step(runner.config, env.world.context, runner.state, physics, depths,
                           runner.checkpoints, np.ones(env.num_envs), xp=np, physics_ok=ok)
        t3 = time.perf_counter()
        runner.state = result.state
        done = np.flatnonzero(result.termination.terminated | result.termination.truncated)
        if done.size:
            runner.reset(done)
        times["physics"] += t1 - t0
        times["rays"] += t2 - t1
        times["task"] += t3 - t2
    return {name: value / repeats for name, value in times.items()}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--num-envs", type=int, nargs="+", default=[64, 256])
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args()
    print(f"CPU cores visible: {os.cpu_count()}, load average: {os.getloadavg()[0]:.2f}")
    print(f"single env: {bench_single(args.seconds):8.0f} env-steps/s")
    for num_envs in args.num_envs:
        for nthread in args.threads:
            rate, split = bench_batched(num_envs, nthread, args.seconds)
            parts = ", ".join(f"{name} {1e3 * value:.1f} ms" for name, value in split.items())
            print(f"batched N={num_envs:5d} threads={nthread}: {rate:8.0f} env-steps/s "
                  f"(one step: {parts})")


if __name__ == "__main__":
    main()
