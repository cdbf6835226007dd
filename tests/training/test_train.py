"""spdnnc train: the files of a run, checkpoints as data, exact resume, errors before step 1."""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from conftest import cli, kill_once_written, spdnnc

from spdnn_compiler.runtime.model.plan import code_sha256, plan_from_spec_yaml

TRAIN = (
    "--batch-size",
    "2",
    "--workers",
    "0",
    "--threads",
    "1",
    "--seed",
    "5",
    "--recipe",
    "paper",
)


def _train(model: Path, data: Path, out: Path, *extra: str, check: bool = True):
    """The run as a user starts it; one expected to be refused (``check=False``) in-process."""
    args = ["train", str(model), "--data", str(data), "--out", str(out), *TRAIN, *extra]
    return spdnnc(*args) if check else cli(*args)


def _weights(run: Path) -> dict[str, torch.Tensor]:
    return torch.load(run / "last.pt", weights_only=True)["model"]


def _same(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


@pytest.fixture(scope="module")
def run2(tiny_spec: Path, train_data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished 2-epoch run of the tiny spec (never modified by the tests)."""
    out = tmp_path_factory.mktemp("runs") / "two"
    result = _train(tiny_spec, train_data, out, "--epochs", "2")
    assert "epoch 2/2" in result.stdout and "samples/s" in result.stdout
    return out


def test_run_folder_holds_log_plot_config_and_checkpoints(run2: Path, tiny_spec: Path) -> None:
    rows = list(csv.DictReader((run2 / "log.csv").open()))
    assert [r["epoch"] for r in rows] == ["1", "2"]
    assert list(rows[0]) == [
        "epoch",
        "step",
        "train_loss",
        "val_loss",
        "val_psnr",
        "val_rmse",
        "lr",
        "seconds",
        "converged",
    ]
    assert [int(r["step"]) for r in rows] == [4, 8]  # 8 training samples, batch 2
    assert all(0 < float(r["train_loss"]) < 1 and float(r["val_psnr"]) > 0 for r in rows)
    assert (run2 / "loss.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    config = json.loads((run2 / "config.json").read_text())
    resolved = config["resolved"]
    assert resolved["lr"] == 0.01 and resolved["momentum"] == 0.9 and config["seed"] == 5
    assert resolved["optimizer"] == "sgd" and resolved["schedule"] == "constant"
    assert config["model"] == [str(tiny_spec)]
    assert config["precision_used"] in ("fp32", "bf16") and config["device_used"] == "cpu"
    assert config["status"]["epochs_trained"] == 2 and config["status"]["converged"] is False
    assert (run2 / "best.pt").is_file()


def test_plateau_schedule_divides_the_lr_and_stops_converged(
    tiny_spec: Path, train_data: Path, tmp_path: Path
) -> None:
    """At a tiny lr every epoch is a plateau (window 1): lr / 10 after epoch 2, lr / 100 after
    epoch 3, and the plateau at that level ends the run as converged."""
    out = tmp_path / "plateau"
    _train(tiny_spec, train_data, out, "--epochs", "10", "--schedule", "plateau",
           "--patience", "1", "--lr", "1e-7")  # fmt: skip
    rows = list(csv.DictReader((out / "log.csv").open()))
    assert [float(r["lr"]) for r in rows] == pytest.approx([1e-7, 1e-7, 1e-8, 1e-9])
    assert [r["converged"] for r in rows] == ["no", "no", "no", "yes"]
    config = json.loads((out / "config.json").read_text())
    assert config["status"]["converged"] is True and config["resolved"]["schedule"] == "plateau"


def test_checkpoint_is_data_with_spec_hash_and_rng_states(run2: Path) -> None:
    ckpt = torch.load(run2 / "last.pt", weights_only=True)  # never unpickles code
    assert ckpt["epoch"] == 2 and ckpt["step"] == 8
    assert set(ckpt["rng"]) == {"python", "numpy", "torch", "cuda"}
    assert ckpt["optimizer"]["param_groups"][0]["nesterov"] is True
    plan = plan_from_spec_yaml(ckpt["spec_yaml"], "x")
    assert ckpt["source_sha256"] == plan.source_sha256 == code_sha256(plan.source)
    assert code_sha256("# a comment\n" + plan.source) == plan.source_sha256
    assert code_sha256(plan.source.replace("nn.ReLU()", "nn.Tanh()", 1)) != plan.source_sha256
    assert ckpt["config"]["batch_size"] == 2
    assert not list(run2.glob(".*.tmp")), "no temporary file is left behind"


def test_resume_after_sigkill_is_bit_identical(
    run2: Path, tiny_spec: Path, train_data: Path, tmp_path: Path
) -> None:
    out = tmp_path / "killed"
    args = ["train", str(tiny_spec), "--data", str(train_data), "--out", str(out), *TRAIN]
    kill_once_written([*args, "--epochs", "2"], out / "last.pt")
    assert torch.load(out / "last.pt", weights_only=True)["epoch"] == 1
    result = _train(tiny_spec, train_data, out, "--epochs", "2", "--resume")
    assert "resuming after epoch 1" in result.stdout
    assert _same(_weights(out), _weights(run2))
    rows = list(csv.DictReader((out / "log.csv").open()))
    assert [r["epoch"] for r in rows] == ["1", "2"]  # no duplicated epoch after the crash


def test_larger_epochs_extends_a_finished_run(
    run2: Path, tiny_spec: Path, train_data: Path, tmp_path: Path
) -> None:
    out = tmp_path / "short"
    _train(tiny_spec, train_data, out, "--epochs", "1")
    again = _train(tiny_spec, train_data, out, "--epochs", "1", "--resume")
    assert "has trained 1 epoch already; pass a larger --epochs" in again.stdout  # paper: constant
    _train(tiny_spec, train_data, out, "--epochs", "2", "--resume")
    assert _same(_weights(out), _weights(run2))


def test_resume_refuses_other_data_model_or_settings(
    run2: Path, tiny_spec: Path, train_data: Path, tmp_path: Path, synth_other: Path
) -> None:
    out = tmp_path / "copy"
    _train(tiny_spec, train_data, out, "--epochs", "1")
    other = _train(tiny_spec, synth_other, out, "--epochs", "2", "--resume", check=False)
    assert other.returncode == 2 and "was trained on" in other.stderr
    changed = tmp_path / "other.yaml"
    changed.write_text(tiny_spec.read_text().replace("filters: 4", "filters: 6"))
    model = _train(changed, train_data, out, "--epochs", "2", "--resume", check=False)
    assert model.returncode == 2 and "another model" in model.stderr
    lr = _train(tiny_spec, train_data, out, "--epochs", "2", "--resume", "--lr", "0.1", check=False)
    assert lr.returncode == 2 and "--lr 0.01" in lr.stderr
    fresh = _train(tiny_spec, train_data, out, "--epochs", "2", check=False)
    assert fresh.returncode == 2 and "already holds a training run" in fresh.stderr
    missing = _train(tiny_spec, train_data, tmp_path / "none", "--resume", check=False)
    assert missing.returncode == 2 and "no run to resume" in missing.stderr


@pytest.fixture
def synth_other(train_data: Path, tmp_path: Path) -> Path:
    import shutil

    return Path(shutil.copytree(train_data, tmp_path / "other_data"))


def test_ctrl_c_keeps_the_checkpoint_and_says_how_to_resume(
    tiny_spec: Path, train_data: Path, tmp_path: Path
) -> None:
    out = tmp_path / "interrupted"
    cmd = [sys.executable, "-m", "spdnn_compiler", "train", str(tiny_spec), "--data",
           str(train_data), "--out", str(out), *TRAIN, "--epochs", "100000",
           "--patience", "0"]  # fmt: skip
    # Ctrl-C as a terminal sends it: the default SIGINT disposition in the child, whatever the
    # test runner's workers inherited (an ignored SIGINT is inherited across exec).
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 300  # a loaded CI machine: the first epoch may take minutes
    while not (out / "last.pt").exists() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.01)
    started = (out / "last.pt").exists()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert started, f"no epoch finished in 300 s: {err[-2000:]}"
    assert proc.returncode == 130, (proc.returncode, err[-2000:])
    assert "last.pt is intact" in err and "--resume" in err and "Traceback" not in err
    assert torch.load(out / "last.pt", weights_only=True)["epoch"] >= 1
