"""The code is lint-clean: ``ruff check`` over the library, the tests, the benchmarks and the notebooks.

The rules are those of ``[tool.ruff]`` in ``pyproject.toml`` (pycodestyle errors and warnings,
pyflakes; lines of at most 110 characters). ruff comes with the ``test`` extra; without it the
test is skipped.
"""

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PATHS = ["beamjax", "tests", "benchmarks", "notebooks"]


@pytest.mark.skipif(importlib.util.find_spec("ruff") is None,
                    reason="ruff is not installed (pip install -e '.[test]' installs it)")
def test_ruff_check_is_clean():
    proc = subprocess.run(
        [sys.executable, "-m", "ruff", "check", "--no-cache", "--output-format", "concise", *PATHS],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )
    if proc.returncode != 0:
        report = (proc.stdout + proc.stderr).strip()
        pytest.fail(f"ruff check {' '.join(PATHS)} reported problems:\n{report}", pytrace=False)
