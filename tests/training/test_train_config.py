"""spdnnc train --config run.yaml (command-line options win, errors at file:line), the resume
hint that names --init into a new --out, and no folder left behind by a train that failed."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from conftest import cli, spdnnc

from spdnn_compiler.errors import SpecError
from spdnn_compiler.runtime.lock import folder_lock
from spdnn_compiler.runtime.train.configfile import config_with


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def test_the_file_gives_the_settings_and_the_command_line_wins(tmp_path: Path) -> None:
    file = _write(
        tmp_path / "run.yaml",
        "model: net.yaml\ndata: d\nout: o\nepochs: 7\nlr: 0.001\nbatch_size: 16\ncache: false\n",
    )
    cfg = config_with(file, {"lr": 0.01, "out": "other"})
    assert cfg.model == ["net.yaml"] and (cfg.data, cfg.out) == ("d", "other")
    assert (cfg.epochs, cfg.lr, cfg.batch_size, cfg.cache) == (7, 0.01, 16, False)
    assert config_with(file, {"model": ["a.yaml", "b.yaml"]}).model == ["a.yaml", "b.yaml"]


@pytest.mark.parametrize(
    ("text", "line", "words"),
    [
        ("data: d\nout: o\nmodel: [m.yaml]\nepoch: 3\n", 4, "unknown key 'epoch'"),
        ("data: d\nout: o\nmodel: [m.yaml]\n\nlr: -1\n", 5, "lr: "),
        ("data: d\nout: o\nmodel: [m.yaml]\nschedule: sine\n", 4, "schedule: "),
        ("data: d\ndata: e\nout: o\nmodel: m.yaml\n", 2, "duplicate"),
        ("data: !!python/object:os.system d\nout: o\nmodel: m.yaml\n", 1, ""),
        ("a: &x [1]\nb: *x\n", 1, "anchor"),
        ("- data\n- out\n", 1, "a train config is a mapping"),
        ("out: o\nmodel: m.yaml\n", 1, "gives no 'data'"),
    ],
)
def test_a_bad_file_is_reported_at_its_line(
    tmp_path: Path, text: str, line: int, words: str
) -> None:
    file = _write(tmp_path / "run.yaml", text)
    with pytest.raises(SpecError) as caught:
        config_with(file, {})
    assert caught.value.location is not None and caught.value.location.file == str(file)
    assert caught.value.location.line == line, str(caught.value)
    assert words in caught.value.message
    if words.startswith("unknown"):
        assert "did you mean 'epochs'?" in (caught.value.hint or "")


def test_a_file_too_large_or_not_a_file_is_refused(tmp_path: Path) -> None:
    big = _write(tmp_path / "big.yaml", "x: 1\n" * 300_000)
    with pytest.raises(SpecError, match="larger|too large|bytes"):
        config_with(big, {})
    with pytest.raises(SpecError):
        config_with(tmp_path, {})


def test_a_bad_command_line_value_over_a_good_file_names_the_option(tmp_path: Path) -> None:
    file = _write(tmp_path / "run.yaml", "data: d\nout: o\nmodel: m.yaml\n")
    with pytest.raises(
        SpecError, match="command line: Invalid value for '--lr': Input should be greater than 0"
    ):
        config_with(file, {"lr": -1.0})


def test_the_cli_reports_the_file_line_and_needs_data_without_a_file(tmp_path: Path) -> None:
    file = _write(tmp_path / "run.yaml", "data: d\nout: o\nmodel: m.yaml\nbatchsize: 4\n")
    bad = cli("train", "--config", str(file))
    assert bad.returncode == 2 and f"{file}:4:" in bad.stderr + bad.stdout
    assert "did you mean 'batch_size'" in bad.stderr + bad.stdout
    bare = cli("train", "m.yaml", "--out", str(tmp_path / "o"))
    assert bare.returncode == 2 and "Missing option '--data'" in bare.stderr
    assert not (tmp_path / "o").exists()


def test_a_failed_train_removes_only_the_folders_it_made(tmp_path: Path, train_data: Path) -> None:
    kept = tmp_path / "kept"
    kept.mkdir()
    out = kept / "a" / "b" / "run"
    failed = cli("train", str(tmp_path / "none.yaml"), "--data", str(train_data), "--out", str(out))
    assert failed.returncode == 2 and "none.yaml" in failed.stderr
    assert kept.is_dir() and list(kept.iterdir()) == []
    existing = tmp_path / "existing"
    existing.mkdir()
    cli("train", "none.yaml", "--data", str(train_data), "--out", str(existing))
    assert existing.is_dir()


def test_the_lock_removes_the_chain_it_made_and_stops_at_a_file(tmp_path: Path) -> None:
    with pytest.raises(RuntimeError), folder_lock(tmp_path / "x" / "y" / "z"):
        raise RuntimeError("failed before its first file")
    assert list(tmp_path.iterdir()) == []
    with folder_lock(tmp_path / "x" / "y" / "z"):
        (tmp_path / "x" / "note").write_text("someone else's file")
    assert sorted(p.name for p in (tmp_path / "x").iterdir()) == ["note"]


def test_more_epochs_under_cosine_is_told_to_init_a_new_run(
    tmp_path: Path, tiny_run: Path, tiny_spec: Path, train_data: Path
) -> None:
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    longer = cli(
        "train",
        str(tiny_spec),
        "--data",
        str(train_data),
        "--out",
        str(run),
        "--epochs",
        "3",
        "--batch-size",
        "4",
        "--resume",
    )
    assert longer.returncode == 2, longer.stderr
    assert "the run was started with --epochs 1" in longer.stderr
    hint = f"--init {run / 'best.pt'} --out NEW_RUN --epochs 3"
    assert hint in longer.stderr.replace("\n", " ")
    # The hint works, given through a config file (and the command line's --out over it).
    file = _write(
        tmp_path / "next.yaml",
        f"model: {tiny_spec}\ndata: {train_data}\nout: {tmp_path / 'unused'}\n"
        f"init: {run / 'best.pt'}\nepochs: 1\nbatch_size: 4\nworkers: 0\n",
    )
    new = tmp_path / "new"
    spdnnc("train", "--config", str(file), "--out", str(new), "--lr", "0.0005")
    config = json.loads((new / "config.json").read_text())
    assert config["init"] == str(run / "best.pt") and config["lr"] == 0.0005
    assert config["epochs"] == 1 and config["batch_size"] == 4
    assert (new / "last.pt").is_file() and not (tmp_path / "unused").exists()
