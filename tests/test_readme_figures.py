"""The figures of README.md, docs/ and the model cards are the committed result files'
(never typed by hand)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from helpers import ROOT


def _check(tool: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(tool), "--check"], capture_output=True, text=True)


def test_figure_sections_match_the_result_files() -> None:
    result = _check(ROOT / "tools/readme_figures.py")
    assert result.returncode == 0, result.stdout + result.stderr


def test_model_cards_match_their_records() -> None:
    result = _check(ROOT / "tools/model_card.py")
    assert result.returncode == 0, result.stdout + result.stderr


def test_a_stale_model_card_is_reported(tmp_path: Path) -> None:
    """The check fails, naming the card, when a card differs from its record's rendering."""
    tools = tmp_path / "tools"
    tools.mkdir()
    (tools / "model_card.py").write_text((ROOT / "tools/model_card.py").read_text())
    weights = tmp_path / "weights"
    weights.mkdir()
    for suffix in (".json", ".md"):
        text = (ROOT / "weights" / f"paper-gray{suffix}").read_text()
        (weights / f"paper-gray{suffix}").write_text(text)
    card = weights / "paper-gray.md"
    card.write_text(card.read_text() + "\nedited by hand\n")
    result = _check(tools / "model_card.py")
    assert result.returncode == 1
    assert "weights/paper-gray.json: its card is stale" in result.stdout
