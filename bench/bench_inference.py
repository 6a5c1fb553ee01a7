"""Time one policy action on one CPU core (target: <= 50 us per action).

Usage: python bench/bench_inference.py [POLICY.npz] [--obs-size 34] [--action-size 4] [--calls 20000]
Without a file it times a Table 5.2 policy ([256, 256, 128], ReLU) with random weights.

Every figure is also printed as one JSON line (bench/bench_json.py; the device is the CPU).
"""

import os

# One core, one BLAS thread: set before NumPy loads its BLAS.
for variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[variable] = "1"

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from bench_json import emit_figure  # noqa: E402
from mjquad.policy import Policy  # noqa: E402


def random_policy(obs_size: int, action_size: int, hidden=(256, 256, 128)) -> Policy:
    rng = np.random.default_rng(0)
    sizes = (obs_size, *hidden, action_size)
    layers = [(rng.normal(size=(a, b)) / np.sqrt(a), np.zeros(b)) for a, b in zip(sizes[:-1], sizes[1:])]
    return Policy(layers=layers, activation="relu", log_std=np.zeros(action_size),
                  obs_mean=np.zeros(obs_size), obs_var=np.ones(obs_size))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("policy", nargs="?", help="policy .npz file (default: random Table 5.2 policy)")
    parser.add_argument("--obs-size", type=int, default=34)
    parser.add_argument("--action-size", type=int, default=4)
    parser.add_argument("--calls", type=int, default=20000)
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    policy = Policy.load(args.policy) if args.policy else random_policy(args.obs_size, args.action_size)
    obs = np.random.default_rng(1).normal(size=(args.calls, policy.obs_size)).astype(np.float32)
    for row in obs[:500]:  # warm up caches
        policy.act(row)
    timings_s = np.empty(args.calls)
    for index, row in enumerate(obs):
        start = time.perf_counter()
        policy.act(row)
        timings_s[index] = time.perf_counter() - start
    median_us, p99_us = np.percentile(timings_s, [50, 99]) * 1e6
    print(f"policy act on 1 core: median {median_us:.1f} us, p99 {p99_us:.1f} us, mean {timings_s.mean() * 1e6:.1f} us "
          f"({args.calls} calls, obs {policy.obs_size}, action {policy.action_size})")
    emit_figure("inference.numpy.median", median_us, "us/action")
    emit_figure("inference.numpy.p99", p99_us, "us/action")


if __name__ == "__main__":
    main()
