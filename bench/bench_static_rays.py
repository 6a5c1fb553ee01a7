"""Time of the compiled static ray caster alone (mjquad.backends.static_rays), per environment.

The depth rays of N environments of a shipped scene, cast at drone states along one of its
tracks: positions on the guiding path with 0.3 m of noise, the heading along the path (with
0.2 rad of noise) and the nose 0.3-0.8 rad down, as in fast flight. The figure is the median
over --repeats casts of all N environments (us per env); the sum of the distances is printed
beside it, so two versions of the caster can be seen to cast the same rays to the same bits.

    python bench/bench_static_rays.py [--track forest_0] [--num-envs 1024] [--threads 1 2]
                                      [--repeats 40]

Besides the text, every figure is printed as one JSON line (bench/bench_json.py).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from bench_json import emit_figure
from mjquad.backends.static_rays import StaticRayCaster
from mjquad.quad.depth import ray_directions_body
from mjquad.quad.model import build_model, quad_index
from mjquad.scene.registry import resolve_scene_path
from mjquad.world.tracks import load_track


def flight_states(track_name: str, count: int, seed: int = 0):
    """Origins (count, 3) and body-to-world rotations (count, 3, 3) along the track's path."""
    path = np.asarray(load_track(track_name).guiding_path)
    rng = np.random.default_rng(seed)
    segment = rng.integers(0, len(path) - 1, count)
    fraction = rng.uniform(0.0, 1.0, count)[:, None]
    origins = path[segment] * (1 - fraction) + path[segment + 1] * fraction
    origins += rng.normal(0.0, 0.3, (count, 3))
    heading = path[segment + 1] - path[segment]
    yaw = np.arctan2(heading[:, 1], heading[:, 0]) + rng.normal(0.0, 0.2, count)
    pitch = rng.uniform(0.3, 0.8, count)  # nose down: about the body y axis
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    zero, one = np.zeros(count), np.ones(count)
    yawed = np.stack([np.stack([cy, -sy, zero], -1), np.stack([sy, cy, zero], -1),
                      np.stack([zero, zero, one], -1)], -2)
    pitched = np.stack([np.stack([cp, zero, sp], -1), np.stack([zero, one, zero], -1),
                        np.stack([-sp, zero, cp], -1)], -2)
    return origins, yawed @ pitched  # yaw about world z, then pitch about the turned y axis


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--track", default="forest_0")
    parser.add_argument("--num-envs", type=int, default=1024)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--repeats", type=int, default=40)
    parser.add_argument("--range-m", type=float, default=10.0)
    args = parser.parse_args()
    track = load_track(args.track)
    model = build_model(resolve_scene_path(track.scene), backend="cpu")
    origins, rotations = flight_states(args.track, args.num_envs)
    body = ray_directions_body()
    print(f"scene {track.scene}, track {args.track}: {args.num_envs} envs x {len(body)} rays")
    for threads in args.threads:
        caster = StaticRayCaster(model, quad_index(model).body_id, args.range_m, nthread=threads)
        dist = caster.cast_body(origins, rotations, body)  # warm-up
        times = []
        for _ in range(args.repeats):
            start = time.perf_counter()
            caster.cast_body(origins, rotations, body)
            times.append(time.perf_counter() - start)
        per_env_us = float(np.median(times)) / args.num_envs * 1e6
        print(f"threads={threads}: {per_env_us:.2f} us per env (median of {args.repeats}); "
              f"hits {np.mean(dist >= 0):.3f}, sum of distances {np.sum(dist[dist >= 0]):.9f} m")
        emit_figure(f"static_rays.{args.track}.n{args.num_envs}.t{threads}", per_env_us, "us/env")


if __name__ == "__main__":
    main()
