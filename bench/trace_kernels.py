"""Which device operations an MJX env piece spends its time in, at several batch sizes: a
jax.profiler trace of each piece of bench/profile_mjx.py, summed per operation.

bench/profile_mjx.py times the pieces of the step as wholes. On the GPU the task math and the
auto-reset cost 3-4x as much per env-step at 65,536 envs as at 49,152 and below, and the timed
pieces cannot say which of their kernels grow. This script runs each chosen piece once more
under `jax.profiler.trace`, reads the trace the profiler writes (`*.trace.json.gz`, Chrome trace
format) and sums the device time of each operation: the "XLA Ops" line of the device where the
trace has one (HLO instruction names, e.g. `loop_select_fusion.12`), else the kernels of its
streams. Per batch size it prints each piece's operations by device time per env-step, then,
between the smallest and the largest size, the operations whose time per env-step grew most.

  python bench/trace_kernels.py --envs 49152 65536 --pieces task reset --out traces
  python bench/trace_kernels.py --envs 64 128 --steps 2 --pieces task --out /tmp/t   # a CPU check

--hlo also writes each piece's optimized HLO text (`<piece>.n<envs>.hlo.txt` in --out), where the
operation names of the trace are defined, and names beside each operation the source line it
came from (the innermost frame of its `stack_frame_id` in the HLO's stack-frame tables). Every
figure is also printed as one JSON line (bench/bench_json.py).
"""

from __future__ import annotations

import argparse
import gzip
import json
import re
from collections import defaultdict
from pathlib import Path

import jax

from bench_json import emit_figure, jax_device
from bench_mjx_env import versions
from mjquad.backends.mjx import make_env
from profile_mjx import compile_scanned, env_pieces

OPS_THREAD = "XLA Ops"
REPOSITORY = Path(__file__).resolve().parents[1]


def parse_args():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, nargs="+", default=[49152, 65536], help="batch sizes")
    parser.add_argument("--steps", type=int, default=20, help="iterations of each traced piece")
    parser.add_argument("--pieces", nargs="+", default=["task", "reset"],
                        choices=["physics", "depth", "task", "reset", "whole step"])
    parser.add_argument("--env-id", default="MjQuad-Forest-v0", help="environment ID")
    parser.add_argument("--track", default=None, help="track of the ID's scene (default: its _0)")
    parser.add_argument("--top", type=int, default=12, help="operations shown per piece and size")
    parser.add_argument("--out", type=Path, required=True, help="folder of the traces")
    parser.add_argument("--hlo", action="store_true", help="write each piece's optimized HLO text")
    parser.add_argument("--seed", type=int, default=0)
    return parser.parse_args()


def device_op_times_us(trace: dict) -> dict:
    """{operation name: summed duration in µs} of a Chrome-format trace's device lines: the
    events of each device process's "XLA Ops" thread where it has one, else of all its threads.
    A device process is one whose name starts with "/device:" (the host is "/host:CPU")."""
    process_names, thread_names = {}, {}
    for event in trace["traceEvents"]:
        if event.get("ph") != "M":
            continue
        if event.get("name") == "process_name":
            process_names[event["pid"]] = event["args"]["name"]
        elif event.get("name") == "thread_name":
            thread_names[(event["pid"], event["tid"])] = event["args"]["name"]
    devices = {pid for pid, name in process_names.items() if name.startswith("/device:")}
    with_ops = {pid for (pid, _), name in thread_names.items() if pid in devices and name == OPS_THREAD}
    totals = defaultdict(float)
    for event in trace["traceEvents"]:
        if event.get("ph") != "X" or event.get("pid") not in devices:
            continue
        if event["pid"] in with_ops and thread_names.get((event["pid"], event.get("tid"))) != OPS_THREAD:
            continue
        totals[event["name"]] += float(event.get("dur", 0.0))
    return dict(totals)


def read_trace(folder: Path) -> dict:
    """The newest `*.trace.json.gz` that jax.profiler.trace wrote under `folder`."""
    traces = sorted(folder.rglob("*.trace.json.gz"), key=lambda path: path.stat().st_mtime)
    if not traces:
        raise FileNotFoundError(f"{folder}: jax.profiler.trace wrote no *.trace.json.gz")
    with gzip.open(traces[-1], "rt") as stream:
        return json.load(stream)


def _table(hlo_text: str, title: str, pattern: str) -> dict:
    """{id: match groups} of one of the stack-frame tables that open an HLO module's text (a line
    `title`, then one row a line up to the next blank line)."""
    start = hlo_text.find(f"\n{title}\n")
    if start < 0:
        return {}
    block = hlo_text[start + len(title) + 2:].split("\n\n", 1)[0]
    return {int(match.group(1)): match.groups()[1:] for match in re.finditer(pattern, block, re.M)}


def hlo_sources(hlo_text: str) -> dict:
    """{instruction name: "file:line function"} of the instructions of an optimized HLO text
    that carry a stack_frame_id: the innermost frame's location (the jax.numpy line that made it).
    Texts without the stack-frame tables give {}."""
    files = _table(hlo_text, "FileNames", r'^(\d+) "(.*)"$')
    functions = _table(hlo_text, "FunctionNames", r'^(\d+) "(.*)"$')
    locations = _table(hlo_text, "FileLocations", r"^(\d+) \{file_name_id=(\d+) function_name_id=(\d+) line=(\d+)")
    frames = _table(hlo_text, "StackFrames", r"^(\d+) \{file_location_id=(\d+)")
    sources = {}
    for match in re.finditer(r"^\s*(?:ROOT )?%(\S+) = .*stack_frame_id=(\d+)", hlo_text, re.M):
        frame = frames.get(int(match.group(2)))
        location = locations.get(int(frame[0])) if frame else None
        if location is None:
            continue
        file_id, function_id, line = (int(value) for value in location)
        sources[match.group(1)] = f"{files.get(file_id, ('?',))[0]}:{line} {functions.get(function_id, ('?',))[0]}"
    return sources


def trace_piece(body, states, key, num_steps: int, folder: Path, hlo_path: Path | None):
    """({operation: µs} of one traced run of `body` scanned over num_steps keys (compiled and run
    once before the trace, so that the trace holds the run alone), {operation: source line} of
    its HLO where `hlo_path` is given (the text is written there), else {})."""
    compiled = compile_scanned(body, states, key, num_steps)
    sources = {}
    if hlo_path is not None:
        text = compiled.as_text()
        hlo_path.write_text(text)
        sources = hlo_sources(text)
    jax.block_until_ready(compiled(states, key))
    with jax.profiler.trace(str(folder)):
        jax.block_until_ready(compiled(states, key))
    return device_op_times_us(read_trace(folder)), sources


def grown(times_ns: dict, small: int, large: int, top: int) -> list:
    """(name, ns at small, ns at large) of the operations whose ns per env-step grew most from
    batch size `small` to `large` (an operation missing at one size counts 0 there)."""
    names = set(times_ns[small]) | set(times_ns[large])
    rows = [(name, times_ns[small].get(name, 0.0), times_ns[large].get(name, 0.0)) for name in names]
    return sorted(rows, key=lambda row: row[2] - row[1], reverse=True)[:top]


def main():
    args = parse_args()
    device = jax_device()
    print(f"device: {jax.devices()[0].device_kind} ({jax.default_backend()})")
    print(versions())
    env = make_env(args.env_id, track=args.track)
    pieces = env_pieces(env)
    args.out.mkdir(parents=True, exist_ok=True)
    key = jax.random.PRNGKey(args.seed + 1)
    for piece in args.pieces:
        times_ns = {}
        for num_envs in args.envs:
            states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(args.seed), num_envs))
            tag = f"{piece.replace(' ', '_')}.n{num_envs}"
            hlo = args.out / f"{tag}.hlo.txt" if args.hlo else None
            times_us, sources = trace_piece(pieces[piece], states, key, args.steps, args.out / tag, hlo)
            scale = 1e3 / (num_envs * args.steps)  # µs of the run to ns per env-step
            times_ns[num_envs] = {name: us * scale for name, us in times_us.items()}
            total = sum(times_ns[num_envs].values())
            if not times_us:
                print(f"\n{piece}, {num_envs} envs: the trace has no device lines (JAX's "
                      f"{jax.default_backend()} backend records none)")
                continue
            print(f"\n{piece}, {num_envs} envs: {total:.2f} ns of device operations per env-step, "
                  f"{len(times_us)} operations; the largest:")
            for name, ns in sorted(times_ns[num_envs].items(), key=lambda item: -item[1])[: args.top]:
                print(f"  {ns:9.3f} ns  {ns / max(total, 1e-12):6.1%}  {name}  {sources.get(name, '').replace(f'{REPOSITORY}/', '')}".rstrip())
            emit_figure(f"trace.{args.env_id}.{tag}.device_ops", total, "ns/env-step", device)
        small, large = min(args.envs), max(args.envs)
        if small != large:
            print(f"\n{piece}: grown most from {small} to {large} envs (ns per env-step):")
            for name, before, after in grown(times_ns, small, large, args.top):
                print(f"  {before:9.3f} -> {after:9.3f}  (+{after - before:8.3f})  {name}")


if __name__ == "__main__":
    main()
