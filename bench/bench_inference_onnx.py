"""Time one ONNX policy action on one CPU core with ONNX Runtime, beside the NumPy figure.

Usage: python bench/bench_inference_onnx.py [POLICY.npz] [--calls 20000]
The policy (default: the shipped policies/forest_0.npz) is exported with mjquad.onnx_export into
a temporary file; both the NumPy inference (mjquad.policy) and ONNX Runtime (one intra-op and
one inter-op thread) then act on the same single observations. Prints the CPU it ran on.

Every figure is also printed as one JSON line (bench/bench_json.py; the device is the CPU).
"""

import os

# One core, one BLAS thread: set before NumPy loads its BLAS.
for variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[variable] = "1"

import argparse  # noqa: E402
import platform  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import onnxruntime  # noqa: E402

from bench_json import emit_figure  # noqa: E402
from mjquad.onnx_export import export_onnx  # noqa: E402
from mjquad.paths import policies_dir  # noqa: E402
from mjquad.policy import Policy  # noqa: E402


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def time_calls(act, observations) -> np.ndarray:
    """Seconds of each call act(obs (1, obs_size)), after 500 warm-up calls."""
    for row in observations[:500]:
        act(row)
    timings_s = np.empty(len(observations))
    for index, row in enumerate(observations):
        start = time.perf_counter()
        act(row)
        timings_s[index] = time.perf_counter() - start
    return timings_s


def report(name: str, timings_s: np.ndarray) -> None:
    median_us, p99_us = np.percentile(timings_s, [50, 99]) * 1e6
    print(f"{name:>12} on 1 core: median {median_us:.1f} us, p99 {p99_us:.1f} us, "
          f"mean {timings_s.mean() * 1e6:.1f} us ({len(timings_s)} calls)")
    emit_figure(f"inference_onnx.{name}.median", median_us, "us/action")
    emit_figure(f"inference_onnx.{name}.p99", p99_us, "us/action")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("policy", nargs="?", type=Path, help="policy .npz (default: forest_0)")
    parser.add_argument("--calls", type=int, default=20000)
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    source = args.policy or policies_dir() / "forest_0.npz"
    policy = Policy.load(source)
    with tempfile.TemporaryDirectory() as folder:
        onnx_path = export_onnx(source, Path(folder) / "policy.onnx")
        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = 1
        options.inter_op_num_threads = 1
        session = onnxruntime.InferenceSession(str(onnx_path), options,
                                               providers=["CPUExecutionProvider"])
    observations = np.random.default_rng(1).normal(
        size=(args.calls, 1, policy.obs_size)).astype(np.float32)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{source}: obs {policy.obs_size}, action {policy.action_size}, hidden "
          f"{[w.shape[1] for w, _ in policy.layers[:-1]]} {policy.activation}")
    print(f"CPU: {cpu_name()} ({os.cpu_count()} logical cores, load average {load:.2f}); "
          f"onnxruntime {onnxruntime.__version__}, numpy {np.__version__}")
    report("numpy", time_calls(policy.act, observations))
    report("onnxruntime", time_calls(lambda obs: session.run(None, {"obs": obs}), observations))


if __name__ == "__main__":
    main()
