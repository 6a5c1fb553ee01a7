"""bench/compare.py reads two runs' JSON figure lines and prints old, new and new / old per
name in both, and the names found in one run only; bench/bench_json.py writes such lines."""

import json
import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "bench"


def line(name, value, unit="env-steps/s"):
    return json.dumps({"name": name, "value": value, "unit": unit, "device": "test CPU (2 "
                       "logical cores)", "versions": {"python": "3.11"}, "commit": None})


def run(*args):
    result = subprocess.run([sys.executable, *map(str, args)], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stderr
    return result.stdout


def test_compare_prints_ratios_and_lone_names(tmp_path):
    old, new = tmp_path / "old.txt", tmp_path / "new.txt"
    old.write_text("\n".join(["env: forest_0", line("cpu_env.n1024", 40000.0),
                              line("cpu_env.n256", 20000.0), line("gone", 1.0)]) + "\n")
    new.write_text("\n".join([line("cpu_env.n1024", 50000.0), line("cpu_env.n256", 5000.0),
                              "load average 1.0", line("added", 2.0, "us")]) + "\n")
    rows = {row.split()[0]: row.split() for row in run(BENCH / "compare.py", old, new).splitlines()}
    assert rows["cpu_env.n1024"][1:4] == ["40000", "50000", "1.250"]
    assert rows["cpu_env.n256"][1:4] == ["20000", "5000", "0.250"]
    assert rows["only"] in (["only", "in", "old:", "gone"], ["only", "in", "new:", "added"])
    text = run(BENCH / "compare.py", old, new)
    assert "only in old: gone" in text and "only in new: added" in text


def test_bench_json_writes_the_fields(tmp_path):
    code = ("import sys; sys.path.insert(0, %r); import bench_json; "
            "bench_json.emit_figure('x', 3, 'us')" % str(BENCH))
    record = json.loads(run("-c", code).strip())
    assert record["name"] == "x" and record["value"] == 3.0 and record["unit"] == "us"
    assert "logical cores" in record["device"]
    assert record["versions"]["python"].count(".") == 2 and "mujoco" in record["versions"]
    assert record["commit"] is None or len(record["commit"]) >= 4
    assert run("-c", code + "; print('jax' in sys.modules)").splitlines()[-1] == "False"
