"""`mjquad hover`: a hover rollout at the analytic thrust through the compiled plugin, with figures
and an optional plot."""

import math

import mujoco
import numpy as np

from mjquad.quad.model import build_model, quad_index
from mjquad.quad.params import load_platform


def hover_rollout(seconds: float, platform_path=None):
    """Hover at f_T = m g from rest for `seconds`; return (time_s (n,), position_m (n, 3),
    rotor_thrust_n (n, 4), platform)."""
    if not (math.isfinite(seconds) and seconds > 0.0):
        raise ValueError(f"--seconds = {seconds!r}: must be a finite number of seconds > 0")
    platform = load_platform(platform_path)
    model = build_model(platform=platform)
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR
    data = mujoco.MjData(model)
    index = quad_index(model)
    data.ctrl[list(index.actuator_ids)] = [platform.hover_thrust_n, 0.0, 0.0, 0.0]
    steps = max(1, round(seconds / model.opt.timestep))
    time_s, position_m, rotor_thrust_n = [], [], []
    for _ in range(steps):
        mujoco.mj_step(model, data)
        time_s.append(data.time)
        position_m.append(data.qpos[index.qpos_slice][:3].copy())
        speed = data.plugin_state[index.rotor_speed_slice]
        rotor_thrust_n.append(platform.thrust_coeff_n_s2 * speed**2)
    return np.array(time_s), np.array(position_m), np.array(rotor_thrust_n), platform


def _plot(path, time_s, position_m, rotor_thrust_n):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    drift_mm = (position_m - position_m[0]) * 1000.0
    for axis, label in enumerate("xyz"):
        top.plot(time_s, drift_mm[:, axis], label=label)
    top.set_ylabel("position drift (mm)")
    top.legend()
    for rotor in range(4):
        bottom.plot(time_s, rotor_thrust_n[:, rotor], label=f"rotor {rotor + 1}")
    bottom.set_ylabel("rotor thrust (N)")
    bottom.set_xlabel("time (s)")
    bottom.legend()
    figure.suptitle("mjquad hover at f_T = m g (mjquad.ctbr plugin, RK4, 2 ms)")
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def _run_hover(args) -> int:
    time_s, position_m, rotor_thrust_n, platform = hover_rollout(args.seconds, args.platform)
    drift_m = np.linalg.norm(position_m[-1] - position_m[0])
    max_drift_m = np.linalg.norm(position_m - position_m[0], axis=-1).max()
    print(f"hover {args.seconds:g} s at f_T = m g = {platform.hover_thrust_n:.4f} N "
          f"(mass {platform.mass_kg} kg)")
    print(f"  final position drift   {drift_m * 1000:.4f} mm (max {max_drift_m * 1000:.4f} mm)")
    print(f"  collective thrust      {rotor_thrust_n[-1].sum():.4f} N")
    print(f"  rotor thrusts          {np.array2string(rotor_thrust_n[-1], precision=4)} N")
    print(f"  hover rotor speed      {platform.hover_rotor_speed_rad_s:.2f} rad/s")
    if args.plot:
        _plot(args.plot, time_s, position_m, rotor_thrust_n)
        print(f"  plot written to        {args.plot}")
    return 0


def register(subparsers) -> None:
    """Add the `hover` subcommand."""
    parser = subparsers.add_parser("hover", help="hover rollout with the CTBR plugin: figures and a plot")
    parser.add_argument("--seconds", type=float, default=2.0, help="rollout length (s)")
    parser.add_argument("--plot", default=None, help="write a plot to this PNG file")
    parser.add_argument("--platform", default=None, help="platform YAML (default models/platform.yaml)")
    parser.set_defaults(func=_run_hover)
