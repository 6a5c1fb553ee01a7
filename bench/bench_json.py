"""One JSON line per benchmark figure, so that `grep '^{'` collects a run's figures and
bench/compare.py compares two runs.

    from bench_json import emit_figure
    emit_figure("cpu_env.batched.n1024.t2", 41457.0, "env-steps/s")

Each line: {"name", "value", "unit", "device", "versions", "commit"}; device is the CPU model
with its logical core count, or the accelerator's name where the script passes it (JAX's
device_kind); versions are the installed distributions' (read from their metadata, so that no
package, JAX included, is imported for it); commit is the short hash of the checkout whose
mjquad package is measured (the one on PYTHONPATH), or null.
"""

from __future__ import annotations

import functools
import importlib.metadata
import importlib.util
import json
import os
import platform
import subprocess
from pathlib import Path

_DISTRIBUTIONS = ("mujoco", "mujoco-mjx", "jax", "jaxlib", "numpy", "gymnasium", "onnxruntime",
                  "mjquad")


def cpu_device() -> str:
    """The CPU model and its logical core count, e.g. "Intel Xeon ... (2 logical cores)"."""
    name = None
    try:
        with open("/proc/cpuinfo") as cpuinfo:
            for line in cpuinfo:
                if line.startswith("model name"):
                    name = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{name or platform.processor() or 'unknown CPU'} ({os.cpu_count()} logical cores)"


@functools.lru_cache(maxsize=1)
def versions() -> dict:
    """Python's and the installed distributions' versions (None where one is not installed)."""
    found = {"python": platform.python_version()}
    for name in _DISTRIBUTIONS:
        try:
            found[name.replace("-", "_")] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            found[name.replace("-", "_")] = None
    return found


def _measured_checkout() -> Path:
    """The folder of the mjquad package that is measured (found without importing it), else
    this file's."""
    try:
        spec = importlib.util.find_spec("mjquad")
    except (ImportError, ValueError):
        spec = None
    if spec is not None and spec.origin:
        return Path(spec.origin).resolve().parent
    return Path(__file__).resolve().parent


@functools.lru_cache(maxsize=1)
def commit() -> str | None:
    """The short hash of the checkout holding the measured mjquad package, or None outside a
    git checkout."""
    try:
        result = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, timeout=10, cwd=_measured_checkout())
    except (OSError, subprocess.SubprocessError):
        return None
    return result.stdout.strip() or None if result.returncode == 0 else None


def figure(name: str, value: float, unit: str, device: str | None = None) -> dict:
    """The record of one figure; device: None for the CPU (cpu_device())."""
    return {"name": name, "value": float(value), "unit": unit,
            "device": device if device is not None else cpu_device(), "versions": versions(),
            "commit": commit()}


def emit_figure(name: str, value: float, unit: str, device: str | None = None) -> None:
    """Print the figure as one JSON line (flushed, so it survives a later crash)."""
    print(json.dumps(figure(name, value, unit, device), sort_keys=False), flush=True)


def jax_device() -> str:
    """JAX's first device as "<device_kind> (<backend>)", "<CPU> (cpu)" for JAX on the CPU."""
    import jax

    device = jax.devices()[0]
    if jax.default_backend() == "cpu":
        return f"{cpu_device()} (jax cpu)"
    return f"{device.device_kind} ({jax.default_backend()}, {len(jax.devices())} device(s))"
