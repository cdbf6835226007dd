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


@pytest.fixture
def calls(monkeypatch: pytest.MonkeyPatch) -> list[tuple[str, int, list[int] | None]]:
    """Each train_run / train_seeds the command would start: (which, seed, seeds)."""
    from spdnn_compiler.runtime.train import run, seeds

    made: list[tuple[str, int, list[int] | None]] = []
    monkeypatch.setattr(run, "train_run", lambda cfg, *_: made.append(("run", cfg.seed, None)))
    monkeypatch.setattr(
        seeds, "train_seeds", lambda cfg, members, *_: made.append(("seeds", cfg.seed, members))
    )
    return made


def _config(tmp_path: Path, extra: str) -> str:
    file = tmp_path / "run.yaml"
    file.write_text(f"model: m.yaml\ndata: d\nout: {tmp_path / 'o'}\n{extra}", encoding="utf-8")
    return str(file)


@pytest.mark.parametrize(
    ("extra", "args", "started"),
    [
        ("seeds: 0-2\n", (), ("seeds", 0, [0, 1, 2])),
        ("seeds: '0,3,7'\n", (), ("seeds", 0, [0, 3, 7])),
        ("seeds: [4, 1, 4]\n", (), ("seeds", 0, [4, 1])),
        ("seeds: 5\n", (), ("seeds", 0, [5])),
        ("seeds: 0-2\n", ("--seeds", "8,9"), ("seeds", 0, [8, 9])),  # the command line wins
        ("seeds: 0-2\n", ("--seed", "3"), ("run", 3, None)),
        ("seed: 3\n", ("--seeds", "1"), ("seeds", 3, [1])),  # each member's seed is its own
        ("seed: 3\n", (), ("run", 3, None)),
    ],
)
def test_seeds_in_the_config_file_work_as_the_option_does(
    tmp_path: Path,
    calls: list[tuple[str, int, list[int] | None]],
    extra: str,
    args: tuple[str, ...],
    started: tuple[str, int, list[int] | None],
) -> None:
    code, text = _train("--config", _config(tmp_path, extra), *args)
    assert code == 0, text
    assert calls == [started]


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        ("seed: 1\nseeds: 0-2\n", "give seed: or seeds:, not both"),
        ("seeds: 3-1\n", "seeds: 3-1 is not a range of seeds"),
        ("seeds: 0-64\n", "seeds: asks for more than 64 models"),
        ("seeds: [0, -1]\n", "'-1' is not a seed"),
        ("seeds: [0, x]\n", "seeds: is a list of seeds"),
        ("seeds: []\n", "seeds: is a list of seeds"),
        ("seeds: {a: 1}\n", "seeds: is a list of seeds"),
    ],
)
def test_bad_seeds_in_the_config_file_are_reported_at_their_line(
    tmp_path: Path, calls: list[tuple[str, int, list[int] | None]], extra: str, words: str
) -> None:
    file = _config(tmp_path, extra)
    code, text = _train("--config", file)
    line = 4 + extra.count("\n") - 1
    assert code == 2 and f"{file}:{line}:" in text and words in text, text
    assert calls == [] and "Traceback" not in text


def test_seed_and_seeds_on_the_command_line_are_refused_before_the_file_is_read(
    tmp_path: Path, calls: list[tuple[str, int, list[int] | None]]
) -> None:
    code, text = _train("--config", _config(tmp_path, ""), "--seed", "1", "--seeds", "0-2")
    assert code == 2 and "give --seed or --seeds, not both" in text and calls == []
