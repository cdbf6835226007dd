"""Faults round three (issue 30), the unclear messages: each attack is a clear ``spdnnc``
error or correct behaviour, never a traceback."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from click.testing import CliRunner

from spdnn_compiler.cli import main
from spdnn_compiler.runtime.model import checkpoint
from spdnn_compiler.runtime.model.initfile import load_init
from spdnn_compiler.runtime.model.shipped import shipped_path
from spdnn_compiler.runtime.train.warmstart import initial_weights

SHIPPED = shipped_path("paper-gray")
needs_shipped = pytest.mark.skipif(SHIPPED is None, reason="weights/paper-gray.pt not present")


def _run(*args: str, env: dict[str, str] | None = None) -> tuple[int, str]:
    result = CliRunner().invoke(main, list(args), env=env)
    assert "Traceback" not in result.output, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    return result.exit_code, result.output


def test_a_tensorboard_path_that_is_a_file_is_named(
    synth_copy: Path, tiny_spec_path: str, tmp_path: Path
) -> None:
    run = tmp_path / "R"
    run.mkdir()
    (run / "tensorboard").write_text("not a folder")
    code, out = _run(
        "train",
        tiny_spec_path,
        "--data",
        str(synth_copy),
        "--out",
        str(run),
        "--epochs",
        "1",
        "--workers",
        "0",
        "--tensorboard",
    )
    assert code == 2, out  # was: FileExistsError from SummaryWriter, a traceback
    assert "tensorboard: cannot write the TensorBoard folder here: it is a file" in out
    assert (run / "tensorboard").read_text() == "not a folder"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into any folder")
def test_a_tensorboard_folder_that_is_not_writable_is_named(tmp_path: Path) -> None:
    from spdnn_compiler.errors import OutputError
    from spdnn_compiler.fileio import output_folder

    folder = tmp_path / "tensorboard"
    folder.mkdir(mode=0o500)
    with pytest.raises(OutputError, match="permission denied"):
        output_folder(folder, "TensorBoard folder")


def test_a_malformed_weights_record_reads_as_no_test_record(tmp_path: Path) -> None:
    (tmp_path / "mine.pt").write_bytes(b"not read by the listing")
    (tmp_path / "mine.json").write_text('{"test": "oops"}')
    (tmp_path / "other.pt").write_bytes(b"")
    (tmp_path / "other.json").write_text('{"test": {"model": {"psnr": "x", "a1": [1]}}}')
    code, out = _run("weights", env={"SPDNNC_WEIGHTS": str(tmp_path)})
    assert code == 0, out  # was: AttributeError: 'str' object has no attribute 'get'
    assert "mine: ? -> ?, ? epochs; no test record" in out
    assert "other: ? -> ?, ? epochs; no test record" in out


@needs_shipped
def test_a_folder_named_like_a_shipped_model_does_not_hide_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    Path("paper-gray").mkdir()  # e.g. the output of an earlier predict ... -o paper-gray
    rng = np.random.default_rng(0)
    cv2.imwrite("photo.png", (rng.random((40, 132)) * 255).astype(np.uint8))
    code, out = _run("predict", "paper-gray", "photo.png", "-o", "paper-gray", "--engine", "torch")
    assert code == 0, out  # was: "MODEL must be spec files (*.yaml) or exactly one model file"
    assert Path("paper-gray/photo_depth.png").is_file()


@needs_shipped
def test_a_shipped_name_works_as_init_and_as_an_inherit_part(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    assert SHIPPED is not None
    ckpt = checkpoint.load(SHIPPED)
    monkeypatch.chdir(tmp_path)
    Path("paper-gray").mkdir()
    weights = initial_weights("paper-gray", ckpt.source_sha256)  # was: "checkpoint not found"
    assert weights.keys() == ckpt.model.keys()
    assert all(torch.equal(weights[k], ckpt.model[k]) for k in weights)
    specs = sorted(str(p) for p in (Path(__file__).parents[2] / "specs" / "paper").glob("*.yaml"))
    code, out = _run("inherit", *specs, "--from", "net1=paper-gray", "-o", "init.pt")
    assert code == 0, out  # was: "checkpoint not found"
    init = load_init("init.pt", ckpt.source_sha256)  # the merged model of the paper's specs
    assert init.keys() == ckpt.model.keys()


def test_a_study_spec_that_is_no_yaml_file_is_never_parsed_or_echoed(tmp_path: Path) -> None:
    secret = tmp_path / "elsewhere" / "secret.txt"
    secret.parent.mkdir()
    secret.write_text("root:x:0:0:the secret line:/root:/bin/bash\n")
    study = tmp_path / "s" / "study.yaml"
    study.parent.mkdir()
    study.write_text(
        "name: s\nspecs: [../elsewhere/secret.txt]\nruns:\n"
        "  - {name: r, label: r, input: gray, target: exact}\n"
    )
    code, out = _run(
        "experiment", "run", str(study), "--data", str(tmp_path / "d"), "--out", str(tmp_path / "o")
    )
    assert code == 2 and "not a spec file (*.yaml): ../elsewhere/secret.txt" in out, out
    assert "the secret line" not in out  # was: the line shown under the parse error
