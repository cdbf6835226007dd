"""spdnnc train --seeds: one process, one ordinary run folder per seed, each member == solo."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import torch
from conftest import cli, kill_once_written, spdnnc

from spdnn_compiler.errors import ModelError
from spdnn_compiler.runtime.options import MAX_MEMBERS, parse_seeds

# The paper recipe's dense layer has dropout, so a member that drew from another's RNG stream
# would differ from its solo run after the first step.
TRAIN = (
    "--batch-size",
    "2",
    "--workers",
    "0",
    "--threads",
    "1",
    "--recipe",
    "paper",
    "--epochs",
    "2",
)
TIMED = {"seconds", "samples_per_s"}


def _train(spec: Path, data: Path, out: Path, *extra: str, check: bool = True):
    args = ["train", str(spec), "--data", str(data), "--out", str(out), *TRAIN, *extra]
    return spdnnc(*args) if check else cli(*args)  # a refusal: in-process


def _ckpt(path: Path) -> dict[str, Any]:
    return torch.load(path, weights_only=True)


def _same_run(a: Path, b: Path) -> None:
    """Two run folders' last.pt: the same weights bit for bit and the same history."""
    one, two = _ckpt(a / "last.pt"), _ckpt(b / "last.pt")
    assert one["model"].keys() == two["model"].keys()
    assert all(torch.equal(one["model"][k], two["model"][k]) for k in one["model"])
    strip = [{k: v for k, v in row.items() if k not in TIMED} for row in one["history"]]
    assert strip == [{k: v for k, v in row.items() if k not in TIMED} for row in two["history"]]


@pytest.mark.parametrize(
    ("text", "seeds"),
    [
        ("0-9", list(range(10))),
        ("0,3,7", [0, 3, 7]),
        ("0-3, 8", [0, 1, 2, 3, 8]),
        ("5,5,4-6", [5, 4, 6]),
        ("12", [12]),
    ],
)
def test_seed_lists_read_as_written(text: str, seeds: list[int]) -> None:
    assert parse_seeds(text) == seeds


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("a", "is not a seed"),
        ("3-1", "smaller seed first"),
        ("", "is not a seed"),
        ("-1", "is not a seed"),
        (f"0-{MAX_MEMBERS}", "more than"),
        ("0-99999999999", "not a seed"),
        ("1,,2", "is not a seed"),
    ],
)
def test_bad_seed_lists_are_refused(text: str, message: str) -> None:
    with pytest.raises(ModelError) as caught:
        parse_seeds(text)
    assert message in str(caught.value) + (caught.value.hint or "")


@pytest.fixture(scope="module")
def multi(tiny_spec: Path, train_data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("seeds") / "multi"
    result = _train(tiny_spec, train_data, out, "--seeds", "0,1")
    assert "seed 1: epoch 2/2" in result.stdout and "seed 0: done:" in result.stdout
    return out


def test_each_member_is_the_solo_run_of_its_seed(
    multi: Path, tiny_spec: Path, train_data: Path, tmp_path: Path
) -> None:
    for seed in (0, 1):
        solo = tmp_path / f"solo{seed}"
        _train(tiny_spec, train_data, solo, "--seed", str(seed))
        _same_run(multi / f"seed{seed}", solo)
    zero, one = (_ckpt(multi / f"seed{k}" / "last.pt")["model"] for k in (0, 1))
    assert any(not torch.equal(zero[k], one[k]) for k in zero)  # the seeds differ


def test_member_folders_are_ordinary_runs(multi: Path, train_data: Path) -> None:
    result = spdnnc("eval", str(multi / "seed1" / "best.pt"), "--data", str(train_data))
    assert "Abs Rel" in result.stdout or "abs_rel" in result.stdout.lower()
    config = (multi / "seed1" / "config.json").read_text()
    assert '"seed": 1' in config


def test_resume_after_sigkill_of_a_multi_seed_run_is_bit_identical(
    multi: Path, tiny_spec: Path, train_data: Path, tmp_path: Path
) -> None:
    out = tmp_path / "killed"
    args = ["train", str(tiny_spec), "--data", str(train_data), "--out", str(out), *TRAIN]
    # seed 1's first epoch: seed 0 is one epoch in, too
    kill_once_written([*args, "--seeds", "0,1"], out / "seed1" / "last.pt")
    result = _train(tiny_spec, train_data, out, "--seeds", "0,1", "--resume")
    assert "seed 0: " in result.stdout and "resuming after epoch 1" in result.stdout
    for seed in (0, 1):
        _same_run(out / f"seed{seed}", multi / f"seed{seed}")


def test_seed_and_seeds_together_or_a_run_folder_as_out_are_refused(
    multi: Path, tiny_spec: Path, train_data: Path
) -> None:
    both = _train(
        tiny_spec, train_data, multi.parent / "x", "--seeds", "0,1", "--seed", "3", check=False
    )
    assert both.returncode == 2 and "--seed or --seeds" in both.stderr
    into = _train(tiny_spec, train_data, multi / "seed0", "--seeds", "0", check=False)
    assert into.returncode == 2 and "single-seed run" in into.stderr
    assert "Traceback" not in both.stderr + into.stderr
