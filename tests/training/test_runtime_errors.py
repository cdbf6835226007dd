"""Bad input to train/eval/predict: one located message and exit status 2, never a traceback."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from spdnn_compiler.cli import main

GOOD_MODEL = """\
import torch
from torch import nn

INPUT_SHAPE = (1, 32, 96)


class Net(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self.conv = nn.Conv2d(1, 1, 3, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.conv(x))
"""


def _run(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(main, list(args))
    assert not isinstance(result.exception, Exception) or isinstance(
        result.exception, SystemExit
    ), f"traceback: {result.exception!r}"
    return result.exit_code, result.output


def _model(tmp_path: Path, text: str, name: str = "net.py") -> str:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return str(path)


def _train(model: str, data: Path, out: Path, *extra: str) -> tuple[int, str]:
    return _run(
        "train",
        model,
        "--data",
        str(data),
        "--out",
        str(out),
        "--epochs",
        "1",
        "--workers",
        "0",
        *extra,
    )


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("import torch\n", "exactly one nn.Module class (found: none)"),
        (
            GOOD_MODEL + "\n\nclass Other(nn.Module):\n    pass\n",
            "exactly one nn.Module class (found: Net, Other)",
        ),
        ("def f(:\n", "net.py:1: the model file is not valid Python"),
        (
            "import torch\nraise RuntimeError('boom')\n",
            "net.py:2: running the model file failed: RuntimeError: boom",
        ),
        (
            GOOD_MODEL.replace("nn.Conv2d(1, 1", "nn.Conv2d(1, 3"),
            "must output (N, 1, 32, 96) depth in [0, 1], got (2, 3, 32, 96)",
        ),
        (
            GOOD_MODEL.replace("torch.sigmoid(self.conv(x))", "self.conv(x) - 5"),
            "output is not in [0, 1]",
        ),
    ],
)
def test_bad_model_files(text: str, message: str, train_data: Path, tmp_path: Path) -> None:
    code, out = _train(_model(tmp_path, text), train_data, tmp_path / "run")
    assert code == 2 and message in out, out


def test_input_channels_must_match(train_data: Path, tmp_path: Path) -> None:
    code, out = _train(
        _model(tmp_path, GOOD_MODEL), train_data, tmp_path / "run", "--input", "gray+seg"
    )
    assert code == 2
    assert "takes 1 input channel(s) but --input gray+seg gives 2" in out


def test_nan_loss_stops_with_the_step(train_data: Path, tmp_path: Path) -> None:
    nan = GOOD_MODEL.replace(
        "padding=1)", "padding=1)\n        nn.init.constant_(self.conv.bias, float('nan'))"
    )
    code, out = _train(_model(tmp_path, nan), train_data, tmp_path / "run")
    assert code == 2 and "the training loss became nan at step 1 (epoch 1)" in out


def test_data_without_target_or_folder(train_data: Path, tmp_path: Path) -> None:
    import shutil

    data = Path(shutil.copytree(train_data, tmp_path / "data"))
    shutil.rmtree(data / "disp_raw")
    code, out = _train(_model(tmp_path, GOOD_MODEL), data, tmp_path / "run", "--target", "raw")
    assert code == 2 and "disp_raw" in out and "spdnnc data targets" in out
    code, out = _train(_model(tmp_path, GOOD_MODEL), tmp_path / "nowhere", tmp_path / "run2")
    assert code == 2 and "data folder not found" in out


def test_usage_errors(train_data: Path, tmp_path: Path) -> None:
    code, out = _train(
        _model(tmp_path, GOOD_MODEL), train_data, tmp_path / "r", "--batch-size", "0"
    )
    assert code == 2 and "--batch-size" in out
    blocker = tmp_path / "file"
    blocker.write_text("")
    code, out = _train(_model(tmp_path, GOOD_MODEL), train_data, blocker / "run")
    assert code == 2 and "cannot create the run folder" in out
    code, out = _run("train", "a.txt", "--data", str(train_data), "--out", str(tmp_path / "x"))
    assert code == 2 and "spec files (*.yaml) or exactly one model file" in out


def test_bad_checkpoints(tmp_path: Path, train_data: Path) -> None:
    missing = tmp_path / "none.pt"
    code, out = _run("eval", str(missing), "--data", str(train_data))
    assert code == 2 and "checkpoint not found" in out
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint at all")
    code, out = _run("eval", str(junk), "--data", str(train_data))
    assert code == 2 and "not a readable checkpoint" in out
    import torch

    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(2)}, other)
    photo = tmp_path / "x.png"
    photo.write_bytes((train_data / "image_2" / "000000_10.png").read_bytes())
    code, out = _run("predict", str(other), str(photo), "-o", str(tmp_path / "p"))
    assert code == 2 and "not an spdnnc checkpoint" in out


def test_truncated_and_foreign_checkpoint(tiny_run: Path, tmp_path: Path, train_data: Path) -> None:
    data = (tiny_run / "last.pt").read_bytes()
    cut = tmp_path / "cut.pt"
    cut.write_bytes(data[: len(data) // 2])
    code, out = _run("eval", str(cut), "--data", str(train_data))
    assert code == 2 and "not a readable checkpoint" in out
    import torch

    ckpt = torch.load(tiny_run / "last.pt", weights_only=True)
    ckpt["spec_yaml"] = ckpt["spec_yaml"].replace("filters: 4", "filters: 5", 1)
    forged = tmp_path / "forged.pt"
    torch.save(ckpt, forged)
    code, out = _run("eval", str(forged), "--data", str(train_data))
    assert code == 2 and "differs from the one it was trained with" in out


def test_predict_unreadable_image(tiny_run: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"\x89PNG\r\n\x1a\n garbage")
    code, out = _run("predict", str(tiny_run / "last.pt"), str(bad), "-o", str(tmp_path / "o"))
    assert code == 2 and "bad.png" in out and "cannot decode" in out
    code, out = _run(
        "predict", str(tiny_run / "last.pt"), str(tmp_path / "gone.png"), "-o", str(tmp_path / "o")
    )
    assert code == 2 and "file not found" in out
