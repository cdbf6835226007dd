"""The figures of README.md and docs/ are the committed result files' (never typed by hand)."""

from __future__ import annotations

import subprocess
import sys

from helpers import ROOT


def test_figure_sections_match_the_result_files() -> None:
    result = subprocess.run(
        [sys.executable, str(ROOT / "tools/readme_figures.py"), "--check"],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stdout + result.stderr
