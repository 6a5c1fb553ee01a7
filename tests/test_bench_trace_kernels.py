"""bench/trace_kernels.py sums a jax.profiler trace's device time per operation: the device's
"XLA Ops" line where it has one (not its streams' kernels too, which would count the same work
twice), else all its lines; host events never count."""

import gzip
import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
import trace_kernels  # noqa: E402  (bench/ is not a package)


def meta(pid, name, tid=None):
    event = {"ph": "M", "pid": pid, "name": "process_name" if tid is None else "thread_name",
             "args": {"name": name}}
    return event if tid is None else {**event, "tid": tid}


def op(pid, tid, name, dur):
    return {"ph": "X", "pid": pid, "tid": tid, "ts": 0.0, "dur": dur, "name": name}


TRACE = {"traceEvents": [
    meta(1, "/host:CPU"), meta(1, "python", tid=10),
    meta(2, "/device:GPU:0 (NVIDIA H100)"), meta(2, "XLA Ops", tid=20), meta(2, "Stream #13", tid=21),
    meta(3, "/device:GPU:1"), meta(3, "Stream #7", tid=30),
    op(1, 10, "loop_fusion", 1000.0),  # host: not device time
    op(2, 20, "loop_fusion", 2.5), op(2, 20, "loop_fusion", 1.5), op(2, 20, "gather.3", 4.0),
    op(2, 21, "loop_fusion_kernel", 3.9),  # the same work as the ops line: not counted again
    op(3, 30, "loop_fusion", 0.25), op(3, 30, "scatter_kernel", 7.0),  # no ops line: its streams
]}


def test_device_time_per_operation_from_the_ops_line_or_the_streams():
    assert trace_kernels.device_op_times_us(TRACE) == {"loop_fusion": 4.25, "gather.3": 4.0,
                                                       "scatter_kernel": 7.0}


def test_the_newest_trace_is_read_and_growth_is_ranked(tmp_path):
    folder = tmp_path / "plugins" / "profile" / "run"
    folder.mkdir(parents=True)
    with gzip.open(folder / "host.trace.json.gz", "wt") as stream:
        json.dump(TRACE, stream)
    assert trace_kernels.device_op_times_us(trace_kernels.read_trace(tmp_path))["gather.3"] == 4.0
    with pytest.raises(FileNotFoundError, match="wrote no \\*.trace.json.gz"):
        trace_kernels.read_trace(tmp_path / "empty")
    times = {4: {"a": 1.0, "b": 2.0}, 8: {"a": 1.5, "b": 9.0, "c": 3.0}}
    assert trace_kernels.grown(times, 4, 8, top=2) == [("b", 2.0, 9.0), ("c", 0.0, 3.0)]


HLO = """HloModule jit_run, is_scheduled=true

FileNames
1 "/repo/mjquad/track/geometry.py"
2 "/repo/mjquad/sdf/grid.py"

FunctionNames
1 "furthest_visible_point"
2 "_corner_values"

FileLocations
1 {file_name_id=1 function_name_id=1 line=195 end_line=195 column=4 end_column=9}
2 {file_name_id=2 function_name_id=2 line=73 end_line=73 column=1 end_column=2}

StackFrames
1 {file_location_id=2 parent_frame_id=1}
2 {file_location_id=1 parent_frame_id=1}

ENTRY %main {
  %loop_and_fusion = pred[4,17]{1,0} fusion(%p0), kind=kLoop, metadata={op_name="and" stack_frame_id=2}
  %gather.3 = f32[4]{0} gather(%p1), metadata={op_name="gather" stack_frame_id=1}
  %copy.1 = f32[4]{0} copy(%p2)
  ROOT %tuple = (pred[4,17]) tuple(%loop_and_fusion), metadata={stack_frame_id=9}
}
"""


def test_each_operation_is_traced_to_its_innermost_source_line():
    assert trace_kernels.hlo_sources(HLO) == {
        "loop_and_fusion": "/repo/mjquad/track/geometry.py:195 furthest_visible_point",
        "gather.3": "/repo/mjquad/sdf/grid.py:73 _corner_values",
    }  # copy.1 has no frame, and frame 9 is not in the table
    assert trace_kernels.hlo_sources("HloModule m\nENTRY %main {\n}\n") == {}
