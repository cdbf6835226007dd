"""spdnnc train's command line, in process (no training): what --help says is required, and the
refusals made before any run starts."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from spdnn_compiler.cli import main


def _train(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(main, ["train", *args])
    return result.exit_code, result.output


def test_help_says_data_and_out_may_come_from_the_config_file() -> None:
    code, text = _train("--help")
    flat = " ".join(text.split())
    assert code == 0
    assert "[required unless --config gives data:]" in flat
    assert "[required unless --config gives out:]" in flat
    assert "[required]" not in flat


@pytest.mark.parametrize(
    ("args", "missing"),
    [
        (("m.yaml", "--out", "o"), "Missing option '--data' (or give --config FILE)."),
        (("m.yaml", "--data", "d"), "Missing option '--out' (or give --config FILE)."),
        (("--data", "d", "--out", "o"), "Missing argument 'MODEL...' (or give --config FILE)."),
    ],
)
def test_without_a_config_file_model_data_and_out_are_required(
    args: tuple[str, ...], missing: str
) -> None:
    code, text = _train(*args)
    assert code == 2 and missing in text


def test_a_config_file_without_them_names_the_missing_key(tmp_path: Path) -> None:
    file = tmp_path / "run.yaml"
    file.write_text("model: m.yaml\nout: o\n", encoding="utf-8")
    code, text = _train("--config", str(file))
    assert code == 2 and "gives no 'data'" in text and "Traceback" not in text
