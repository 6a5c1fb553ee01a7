"""The layering contract (pyproject.toml [tool.importlinter]) and the lint rules hold."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(*command):
    return subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)


def test_imports_point_down_the_layers():
    lint_imports = shutil.which("lint-imports")
    if lint_imports is None:
        pytest.fail("lint-imports not found: install the test extras (pip install -e '.[test]')")
    result = _run(lint_imports, "--no-cache")
    assert result.returncode == 0, result.stdout + result.stderr
    assert "Contracts: 2 kept, 0 broken." in result.stdout


def test_ruff_finds_nothing():
    result = _run(sys.executable, "-m", "ruff", "check", "--no-cache", "mjquad", "train", "tests",
                  "bench", "tools")
    assert result.returncode == 0, result.stdout + result.stderr


def test_the_import_graph_has_no_cycle():
    result = _run(sys.executable, "tools/import_graph.py")
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines()[-1] == "cycles: none", result.stdout
