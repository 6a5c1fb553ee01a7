"""Print which subpackages of mjquad import which, and the cycles between them.

    python tools/import_graph.py [--package mjquad]

One line per subpackage (or top-level module): the ones it imports directly, function-level
imports included. A subpackage's `commands` module (its `mjquad <name> ...` subcommands) counts
as part of the CLI, with mjquad.cli and mjquad.commands. A pair that import each other is listed under "cycles". The layering contract
that keeps the arrows pointing one way is in pyproject.toml ([tool.importlinter], `lint-imports`).
"""

from __future__ import annotations

import argparse
from collections import defaultdict

import grimp


def subpackage_edges(package: str) -> dict[str, set[str]]:
    graph = grimp.build_graph(package, cache_dir=None)

    def part(module: str) -> str:
        pieces = module.split(".")
        if pieces[-1] in ("cli", "commands"):
            return "cli"
        return pieces[1] if len(pieces) > 1 else "(root)"

    edges: dict[str, set[str]] = defaultdict(set)
    for module in graph.modules:
        for imported in graph.find_modules_directly_imported_by(module):
            if part(module) != part(imported):
                edges[part(module)].add(part(imported))
    return edges


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--package", default="mjquad")
    args = parser.parse_args()
    edges = subpackage_edges(args.package)
    for name in sorted(edges):
        print(f"{name:12s} -> {', '.join(sorted(edges[name]))}")
    cycles = sorted({tuple(sorted((a, b))) for a in edges for b in edges[a] if a in edges.get(b, ())})
    print("cycles:", ", ".join(f"{a} <-> {b}" for a, b in cycles) or "none")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
