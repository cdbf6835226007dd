"""Kills injected between one epoch's writes (best.pt, last.pt, log.csv, loss.png, config.json,
in that order): ``--resume`` completes the run with the files of a run never interrupted, the
weights bit for bit (CPU).

Each run is a subprocess started through a small driver that wraps the writers and ends the
process with ``os._exit`` (no cleanup, no flush, like kill -9) just before the k-th write of
one file. The kills form one chain: each resume is itself killed at the next point, so every
point is reached from the state the one before left (five kills, one per point, then a resume
that finishes), and the result is compared with one uninterrupted run.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import torch
from conftest import spdnnc

DRIVER = """\
import os
import sys
from pathlib import Path

from spdnn_compiler.cli import main
from spdnn_compiler.runtime.model import checkpoint, records
from spdnn_compiler.runtime.train import logs

NAME, KILL_AT = sys.argv[1], int(sys.argv[2])
seen = 0


def wrap(module, attr):
    real = getattr(module, attr)

    def dies_before(path, *args, **kwargs):
        global seen
        if Path(path).name == NAME:
            seen += 1
            if seen == KILL_AT:
                os._exit(137)
        return real(path, *args, **kwargs)

    setattr(module, attr, dies_before)


wrap(checkpoint, "save")  # best.pt, last.pt
wrap(logs, "write_atomic")  # log.csv, loss.png
wrap(records, "write_atomic")  # config.json (written once before the first epoch too)
main(args=sys.argv[3:], prog_name="spdnnc")
"""

EPOCHS = 4
TRAIN = ("--batch-size", "2", "--workers", "0", "--threads", "1", "--seed", "5",
         "--recipe", "paper", "--patience", "0", "--epochs", str(EPOCHS))  # fmt: skip
TIMED = ("seconds", "samples_per_s")  # the only fields that differ between two runs


def _args(spec: Path, data: Path, out: Path, *extra: str) -> list[str]:
    return ["train", str(spec), "--data", str(data), "--out", str(out), *TRAIN, *extra]


def _killed(driver: Path, name: str, at: int, args: list[str]) -> None:
    cmd = [sys.executable, str(driver), name, str(at), *args]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert result.returncode == 137, f"not killed before {name} #{at}:\n{result.stderr[-2000:]}"


def _ckpt(path: Path) -> dict[str, Any]:
    return torch.load(path, weights_only=True)


def _untimed(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in row.items() if k not in TIMED} for row in rows]


def _rows(run: Path) -> list[dict[str, Any]]:
    return _untimed(list(csv.DictReader((run / "log.csv").open())))


def _status(run: Path) -> dict[str, Any]:
    return json.loads((run / "config.json").read_text())["status"]


@pytest.fixture(scope="module")
def whole(tiny_spec: Path, train_data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The run never interrupted (the plain CLI)."""
    out = tmp_path_factory.mktemp("whole") / "run"
    spdnnc(*_args(tiny_spec, train_data, out))
    losses = [float(r["val_loss"]) for r in _rows(out)]
    assert losses[1] < losses[0], "epoch 2 must write best.pt (the second kill needs it)"
    return out


# The chain: (file, k, the last epoch begun, epochs in last.pt, log.csv rows, config.json's
# epochs) -- the process dies just before the k-th write of the file in that process (a resume
# first rewrites log.csv, loss.png and, when its status is behind last.pt, config.json), then
# what is on disk.
CHAIN = [
    ("last.pt", 1, 1, None, 0, 0),  # epoch 1: after best.pt, before last.pt (no last.pt yet)
    ("last.pt", 2, 2, 1, 1, 1),  # restarted; epoch 2: after best.pt, before last.pt
    ("log.csv", 2, 2, 2, 1, 1),  # resumed at 1; epoch 2: after last.pt, before log.csv
    ("loss.png", 2, 3, 3, 3, 2),  # resumed at 2; epoch 3: after log.csv, before loss.png
    ("config.json", 2, 4, 4, 4, 3),  # resumed at 3; epoch 4: after loss.png, before config.json
]


def _equal(a: object, b: object) -> bool:
    """Nested checkpoint content equal, tensors bit for bit."""
    if isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor):
        return a.dtype == b.dtype and torch.equal(a, b)
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b, strict=True))
    return type(a) is type(b) and a == b


def test_resume_after_kills_between_the_epoch_writes_is_exact(
    whole: Path, tiny_spec: Path, train_data: Path, tmp_path: Path
) -> None:
    driver = tmp_path / "kill_driver.py"
    driver.write_text(DRIVER, encoding="utf-8")
    out = tmp_path / "run"
    losses = [float(r["val_loss"]) for r in _rows(whole)]
    for index, (name, at, begun, last, rows, status) in enumerate(CHAIN):
        extra = ("--resume",) if index else ()
        _killed(driver, name, at, _args(tiny_spec, train_data, out, *extra))
        best = max(e for e in range(1, begun + 1) if losses[e - 1] == min(losses[:e]))
        assert _ckpt(out / "best.pt")["epoch"] == best, (name, at)
        assert (_ckpt(out / "last.pt")["epoch"] if last else None) == last, (name, at)
        assert (len(_rows(out)) if rows else 0) == rows, (name, at)
        assert _status(out)["epochs_trained"] == status, (name, at)
    resumed = spdnnc(*_args(tiny_spec, train_data, out, "--resume"))
    assert f"has trained {EPOCHS} epochs already" in resumed.stdout
    for file in ("last.pt", "best.pt"):
        mine, reference = _ckpt(out / file), _ckpt(whole / file)
        assert _untimed(mine.pop("history")) == _untimed(reference.pop("history"))
        assert mine["config"].pop("out") == str(out)
        reference["config"].pop("out")
        for rng in (mine["rng"], reference["rng"]):  # unseeded and unused by a run: two runs
            del rng["python"], rng["numpy"]  # never interrupted differ there too
        assert _equal(mine, reference), file  # weights, optimizer, torch RNG, epoch, config
    assert _rows(out) == _rows(whole)  # no row lost or repeated
    assert (out / "loss.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    config, reference = (json.loads((run / "config.json").read_text()) for run in (out, whole))
    for body in (config, config["resolved"]):
        assert body.pop("out") == str(out)
    for body in (reference, reference["resolved"]):
        body.pop("out")
    assert config == reference  # settings and status (epochs trained, best epoch)
    assert not list(out.glob(".*.tmp")), "no temporary file is left behind"
