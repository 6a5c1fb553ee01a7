"""Compare two benchmark runs' JSON figures (bench/bench_json.py lines): per name in both, the
old value, the new one and new / old; then the names found in one run only.

    python bench/compare.py OLD NEW      # files holding a run's output (other lines are skipped)

A name that occurs more than once in a file keeps its last value.
"""

from __future__ import annotations

import argparse
import json
import sys


def read_figures(path: str) -> dict:
    """name -> (value, unit) of every JSON figure line of the file."""
    figures = {}
    with open(path) as lines:
        for number, line in enumerate(lines, start=1):
            line = line.strip()
            if not line.startswith("{"):
                continue
            try:
                record = json.loads(line)
                figures[str(record["name"])] = (float(record["value"]), str(record.get("unit", "")))
            except (ValueError, KeyError, TypeError) as error:
                raise SystemExit(f"{path}:{number}: not a benchmark figure ({error}): "
                                 f"{line[:120]}") from None
    return figures


def compare(old: dict, new: dict) -> list[str]:
    """The report's lines."""
    both = [name for name in old if name in new]
    width = max([len(name) for name in both] + [4])
    rows = [f"{'name':<{width}}  {'old':>14}  {'new':>14}  {'new/old':>8}  unit"]
    for name in both:
        (old_value, unit), (new_value, _) = old[name], new[name]
        ratio = f"{new_value / old_value:8.3f}" if old_value != 0 else f"{'inf':>8}"
        rows.append(f"{name:<{width}}  {old_value:14.6g}  {new_value:14.6g}  {ratio}  {unit}")
    for label, only in (("only in old", [n for n in old if n not in new]),
                        ("only in new", [n for n in new if n not in old])):
        if only:
            rows.append(f"{label}: {', '.join(only)}")
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old", help="file with the old run's output")
    parser.add_argument("new", help="file with the new run's output")
    args = parser.parse_args(argv)
    print("\n".join(compare(read_figures(args.old), read_figures(args.new))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
