"""CPU physics throughput of the quadrotor with the compiled CTBR plugin.

Control at 100 Hz with N physics substeps of 10/N ms (RK4; default N = 2, the task's default),
sensors off (the task casts depth rays once per control step itself). Reports control steps per
second for one environment (mj_step loop) and for mujoco.batch (nsim 256, 2 threads), with the
machine it ran on.

    python bench/bench_cpu_physics.py [--seconds 3] [--substeps 5]

Every figure is also printed as one JSON line (bench/bench_json.py; the device is the CPU).
"""

import argparse
import os
import platform as host
import time

import mujoco
import mujoco.batch
import numpy as np

import mjquad
from bench_json import emit_figure
from mjquad.quad.model import build_model, quad_index
from mjquad.quad.params import load_platform
from mjquad.task.config import default_task_config

CONTROL_DT_S = 0.01


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as cpuinfo:
            for line in cpuinfo:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return host.processor() or "unknown CPU"


def _commands(platform, n):
    """Varied CTBR commands (n, 4) so the controller does real work."""
    rng = np.random.default_rng(0)
    thrust = platform.hover_thrust_n * rng.uniform(0.8, 1.2, n)
    rates = rng.uniform(-1.0, 1.0, (n, 3)) * 0.3 * np.asarray(platform.body_rate_max_rad_s)
    return np.column_stack([thrust, rates])


def bench_single(model, platform, seconds, substeps):
    data = mujoco.MjData(model)
    index = quad_index(model)
    actuators = list(index.actuator_ids)
    commands = _commands(platform, 1000)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for command in commands:
            data.ctrl[actuators] = command
            for _ in range(substeps):
                mujoco.mj_step(model, data)
        steps += len(commands)
        mujoco.mj_resetData(model, data)
    return steps / (time.perf_counter() - start)


def bench_batch(model, platform, seconds, nsim, nthread, substeps):
    batch = mujoco.batch.Batch(model, nsim=nsim, nthread=nthread)
    batch.reset()
    ctrl = batch.bind("ctrl")
    commands = _commands(platform, nsim)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for _ in range(50):
            ctrl[:] = commands
            batch.step(nstep=substeps)
        steps += 50 * nsim
        batch.reset()
    return steps / (time.perf_counter() - start)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="time per measurement (s)")
    parser.add_argument("--nsim", type=int, default=256)
    parser.add_argument("--nthread", type=int, default=2)
    parser.add_argument("--substeps", type=int, default=default_task_config().physics_substeps,
                        help="physics substeps per 10 ms control step (default: the task's)")
    args = parser.parse_args(argv)
    substeps, timestep_s = args.substeps, CONTROL_DT_S / args.substeps

    platform = load_platform()
    model = build_model(platform=platform, timestep_s=timestep_s)
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR
    print(f"machine: {cpu_name()}, {os.cpu_count()} logical cores; Python {host.python_version()}, "
          f"mujoco {mujoco.__version__}, mjquad {mjquad.__version__}")
    print(f"control 100 Hz = {substeps} RK4 substeps of {timestep_s * 1000:g} ms, sensors off")
    single = bench_single(model, platform, args.seconds, substeps)
    print(f"one env (mj_step loop):        {single:12,.0f} control steps/s "
          f"({single * substeps:,.0f} mj_step/s)")
    emit_figure(f"cpu_physics.substeps{substeps}.single", single, "control-steps/s")
    batched = bench_batch(model, platform, args.seconds, args.nsim, args.nthread, substeps)
    print(f"mujoco.batch nsim {args.nsim}, {args.nthread} threads: {batched:12,.0f} control steps/s "
          f"({batched * substeps:,.0f} mj_step/s)")
    emit_figure(f"cpu_physics.substeps{substeps}.batch.nsim{args.nsim}.t{args.nthread}", batched,
                "control-steps/s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
