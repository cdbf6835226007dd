"""tools/ship_provenance.py: the commands a shipped model's record names, from each data
folder's own manifest and each stage's own config, and a run started from a shipped model's
name (``--init paper-gray``) read before the new model replaces it."""

from __future__ import annotations

import json
from pathlib import Path

import ship_provenance as prov
from conftest import cli

from spdnn_compiler.runtime.model import checkpoint
from spdnn_compiler.runtime.model.config import TrainConfig
from spdnn_compiler.runtime.model.shipped import shipped_path
from spdnn_compiler.runtime.model.shiprecord import read_record


def test_data_commands_come_from_the_manifest(train_data: Path, tmp_path: Path) -> None:
    # train_data: conftest's 12 scenes of seed 3, rendered by the current synthesiser.
    synth, targets = prov.data_commands(str(train_data))
    version = json.loads((train_data / "manifest.json").read_text())["version"]
    assert (
        synth
        == f"spdnnc data synth --out {train_data} --count 12 --seed 3 --synth-version {version}"
    )
    assert targets == f"spdnnc data targets {train_data}"
    missing = prov.data_commands(str(tmp_path / "nothing"))[0]
    assert missing.endswith(prov.LEGACY_DATA)


def test_each_stage_is_named_with_its_own_data(
    tiny_run: Path, tiny_spec: Path, train_data: Path, tmp_path: Path
) -> None:
    other = str(tmp_path / "other")
    config = TrainConfig(
        model=[str(tiny_spec)], data=other, out=str(tmp_path / "ft"), init=str(tiny_run / "best.pt")
    )
    start = prov.warm_start(config)
    assert start is not None
    lines = prov.commands(config, other, start)
    assert [line.split()[1] for line in lines] == ["data", "data", "train"] * 2
    assert lines[0].startswith(f"spdnnc data synth --out {start.config.data} ")
    assert f"--data {start.config.data} --out {start.config.out} " in lines[2]
    assert lines[3].startswith(f"spdnnc data synth --out {other} ")
    assert f"--data {other} --out {config.out} " in lines[5]
    assert f"--init {tiny_run / 'best.pt'}" in lines[5]


def test_a_shipped_name_as_init_takes_that_models_commands(tmp_path: Path) -> None:
    config = TrainConfig(data=str(tmp_path / "d"), out=str(tmp_path / "r"), init="paper-gray")
    began = prov.origin(config)
    named = shipped_path("paper-gray")
    assert named is not None
    shipped = read_record(named.with_suffix(".json"))
    assert began.base == list(shipped.commands)
    assert began.start is not None
    assert began.start.epoch == checkpoint.load(str(named)).epoch
    lines = prov.commands(config, config.data, began.start, began.base)
    assert lines[: len(began.base)] == began.base  # not followed back a second time
    assert len(lines) == len(began.base) + 3
    assert lines[-1].startswith("spdnnc train ") and "--init paper-gray" in lines[-1]
    record = prov.init_record(config, began.start)
    assert record is not None and record.start == "paper-gray"
    assert record.epochs == began.start.epoch


def test_a_folder_the_base_made_is_not_made_again(tmp_path: Path) -> None:
    base = [
        "spdnnc data synth --out build/wdata2 --count 4400 --seed 7",
        "spdnnc data targets build/wdata2",
        "spdnnc train a.yaml --data build/wdata2 --out r0",
    ]
    config = TrainConfig(data="build/wdata2", out=str(tmp_path / "r"), init="paper-gray")
    lines = prov.commands(config, "build/wdata2", None, base)
    assert lines[:3] == base and len(lines) == 4 and lines[3].startswith("spdnnc train ")


def test_a_labels_overlay_is_made_from_its_data_folder(
    train_data: Path, tiny_segmenter: Path, tmp_path: Path
) -> None:
    shipped = tmp_path / "shipped"
    got = cli("data", "labels", str(train_data), "--model", "paper-segmenter", "-o", str(shipped))
    assert got.returncode == 0, got.stderr
    *source, labels = prov.data_commands(str(shipped))
    assert source == prov.data_commands(str(train_data))  # the folder the links lead to
    assert labels == f"spdnnc data labels {train_data} --model paper-segmenter -o {shipped}"
    stamp = Path(f"{train_data}.commit")  # the commit the data folder was rendered at
    try:
        stamp.write_text("0123abc\n")
        assert prov.data_commit(str(shipped)) == "0123abc"  # the overlay's is its data's
    finally:
        stamp.unlink()
    own = tmp_path / "own"
    got = cli("data", "labels", str(train_data), "--model", str(tiny_segmenter), "-o", str(own))
    assert got.returncode == 0, got.stderr
    assert prov.data_commands(str(own))[-1].split()[5] == "SEGMENTER.pt"  # not the shipped one
    assert prov.labels_command(str(train_data), str(train_data)).endswith(
        "SEGMENTER.pt -o " + str(train_data)
    )
