"""The figures of README.md, docs/ and the model cards are the committed result files'
(never typed by hand)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from helpers import ROOT

from spdnn_compiler.runtime.model.shiprecord import ShippedRecord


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


def test_a_cards_goals_judge_the_single_and_the_flip_averaged_prediction() -> None:
    import importlib.util

    spec = importlib.util.spec_from_file_location("model_card", ROOT / "tools/model_card.py")
    assert spec is not None and spec.loader is not None
    card = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(card)
    single = {"psnr": 20.5, "ssim": 0.80, "a1": 0.74, "abs_rel": 0.16}
    shipped = ShippedRecord.read(ROOT / "weights" / "paper-gray.json")
    test = {"model": single, "Mean depth map": {"psnr": 17.0, "ssim": 0.76}}
    record = shipped.model_copy(update={"test": test, "test_flip_average": None})
    assert card.goals(record)[2:] == [
        "| PSNR ≥ mean map + 3 dB | +3.500 | yes |",
        "| SSIM ≥ mean map + 0.05 | +0.040 | no |",
        "| δ<1.25 ≥ 0.75 | 0.740 | no |",
        "| Abs Rel ≤ 0.15 | 0.160 | no |",
    ]
    flip = {"psnr": 20.9, "ssim": 0.82, "a1": 0.76, "abs_rel": 0.15}
    lines = card.goals(record.model_copy(update={"test_flip_average": flip}))
    assert lines[0] == "| goal | measured | met | flip-averaged | met |"
    assert lines[3] == "| SSIM ≥ mean map + 0.05 | +0.040 | no | +0.060 | yes |"
    assert lines[4] == "| δ<1.25 ≥ 0.75 | 0.740 | no | 0.760 | yes |"
    assert lines[5] == "| Abs Rel ≤ 0.15 | 0.160 | no | 0.150 | yes |"
    assert "--flip-average" in lines[-1]
