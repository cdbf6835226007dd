"""Faults round three (issue 30), the study's and training's derived files: the segmenter's label
folder never writes through a link into the user's data, warm-start init files are keyed by what
they derive from, and a resume compares the data by content (not by the path's spelling)."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from types import SimpleNamespace

import pytest
import torch
from click.testing import CliRunner

from spdnn_compiler.cli import main
from spdnn_compiler.errors import ModelError
from spdnn_compiler.runtime.data.classes import NUM_CLASSES
from spdnn_compiler.runtime.data.fingerprint import data_fingerprint
from spdnn_compiler.runtime.data.inputs import Inputs
from spdnn_compiler.runtime.model import checkpoint
from spdnn_compiler.runtime.model.build import instantiate
from spdnn_compiler.runtime.model.checkpoint import Checkpoint
from spdnn_compiler.runtime.model.config import TrainConfig
from spdnn_compiler.runtime.model.initfile import load_init
from spdnn_compiler.runtime.model.plan import plan_from_specs
from spdnn_compiler.runtime.study.runs import Job, StudyOptions, check_reuse, inherit_init
from spdnn_compiler.runtime.study.segmenter import FOLDER, write_labels
from spdnn_compiler.runtime.study.stamp import stamp_changes, stamp_of
from spdnn_compiler.runtime.train.inherit import inherit, write_init


def _run(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(main, list(args))
    assert "Traceback" not in result.output, result.output
    return result.exit_code, result.output


def _job(data: Path, root: Path, messages: list[str]) -> Job:
    study = SimpleNamespace(name="s")  # write_labels and check_reuse read no more of it
    return Job(study, StudyOptions(), str(data), root, data_fingerprint(data), messages.append)  # type: ignore[arg-type]


class _Zeros(torch.nn.Module):
    """A 'segmenter' that predicts class 0 everywhere."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.zeros(x.shape[0], NUM_CLASSES, *x.shape[2:])


def test_the_label_folder_never_writes_through_a_link_into_the_users_data(
    synth_copy: Path, tmp_path: Path
) -> None:
    mine = synth_copy / "labels.json"
    mine.write_text('{"the user": "keeps this"}\n')
    messages: list[str] = []
    job = _job(synth_copy, tmp_path / "O", messages)
    labels, _ = write_labels(job, _Zeros(), (16, 32), "key-1")
    overlay = Path(labels.data)
    assert (overlay / "labels.json").is_symlink()  # the user's entry is linked, as every other
    assert mine.read_text() == '{"the user": "keeps this"}\n'  # was: replaced by our record
    record = json.loads((tmp_path / "O" / FOLDER / "labels.json").read_text())
    assert record["key"] == "key-1" and len(list((overlay / "semantic").glob("*.png"))) == 4
    write_labels(job, _Zeros(), (16, 32), "key-1")  # reused: nothing written again
    assert sum("writing the segmenter's labels" in m for m in messages) == 1
    assert mine.read_text() == '{"the user": "keeps this"}\n'


# -- warm-start init files keyed by content ----------------------------------------------------

SPEC = """\
name: {name}
input: {{channels: 1, height: 16, width: 48}}
defaults: {{filters: {filters}}}
layers: [3C, 3C{pool}P, 3C{extra}]
"""


def _spec(folder: Path, name: str, pool: int, extra: str = "") -> str:
    path = folder / f"{name}.yaml"
    path.write_text(SPEC.format(name=name, pool=pool, filters=4, extra=extra))
    return str(path)


def _part(spec: str, seed: int, path: Path) -> str:
    """A 'trained' part: its model with seeded random weights, as a checkpoint."""
    plan = plan_from_specs([spec])
    generator = torch.Generator().manual_seed(seed)
    state = {
        k: torch.rand(v.shape, generator=generator) + (0.5 if "var" in k else 0)
        if v.is_floating_point()
        else v
        for k, v in instantiate(plan).state_dict().items()
    }
    config = TrainConfig(data="data", out="run", model=[spec])
    checkpoint.save(path, Checkpoint(config, state, plan.source_sha256, spec_yaml=plan.spec_yaml))
    return str(path)


def _weights(init: Path, specs: list[str]) -> dict[str, torch.Tensor]:
    return load_init(str(init), plan_from_specs(specs).source_sha256)


def _expected(specs: list[str], parts: dict[str, str], tmp_path: Path) -> dict[str, torch.Tensor]:
    """The init a fresh ``spdnnc inherit`` makes of these parts (the reference)."""
    path = tmp_path / "fresh.pt"
    write_init(inherit(specs, parts), parts, str(path))
    return _weights(path, specs)


def _same(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_a_warm_start_init_file_is_made_again_when_its_parts_or_specs_change(
    tmp_path: Path,
) -> None:
    specs = [_spec(tmp_path, "a", 2), _spec(tmp_path, "b", 4)]
    parts = {"a": _part(specs[0], 1, tmp_path / "a.pt"), "b": _part(specs[1], 2, tmp_path / "b.pt")}
    run = SimpleNamespace(input=Inputs.GRAY)
    init = tmp_path / "warm" / "init-seed0.pt"
    inherit_init(specs, run, parts, init)  # type: ignore[arg-type]
    first = _weights(init, specs)
    assert _same(first, _expected(specs, parts, tmp_path))
    _part(specs[0], 3, tmp_path / "a.pt")  # --rerun-changed trained part a again
    inherit_init(specs, run, parts, init)  # type: ignore[arg-type]
    assert _same(_weights(init, specs), _expected(specs, parts, tmp_path))  # was: the old parts
    assert not _same(_weights(init, specs), first)
    specs[1] = _spec(tmp_path, "b", 4, extra=", 3C")  # a spec change, its part retrained
    _part(specs[1], 4, tmp_path / "b.pt")
    inherit_init(specs, run, parts, init)  # type: ignore[arg-type]  # was: an init of the old model
    assert _same(_weights(init, specs), _expected(specs, parts, tmp_path))


def test_a_warm_runs_stamp_names_a_change_of_its_init() -> None:
    cfg = TrainConfig(data="d", out="o", model=["m.yaml"])
    old = stamp_of(cfg, "m", "d", "1" * 64)
    assert stamp_changes(old, stamp_of(cfg, "m", "d", "2" * 64)) == [
        "the warm start's parts (its init file)"
    ]
    assert stamp_changes(stamp_of(cfg, "m", "d"), stamp_of(cfg, "m", "d", "2" * 64)) == []


# -- a resume compares the data by content -----------------------------------------------------


def test_a_resume_on_other_data_of_the_same_path_or_changed_data_is_refused(
    synth_dir: Path, tiny_spec_path: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    first, second = tmp_path / "A", tmp_path / "B"
    for home in (first, second):
        shutil.copytree(synth_dir, home / "data")  # copy2: the same sizes and times
    os.utime(sorted((second / "data").rglob("*.png"))[0], ns=(1, 1))  # one sample file differs
    run = tmp_path / "run"
    train = (
        "train",
        tiny_spec_path,
        "--data",
        "data",
        "--out",
        str(run),
        "--epochs",
        "1",
        "--batch-size",
        "2",
        "--workers",
        "0",
    )
    monkeypatch.chdir(first)
    code, out = _run(*train)
    assert code == 0, out
    monkeypatch.chdir(second)  # the same relative path from another directory
    code, out = _run(*train, "--resume")  # was: accepted (the path strings are equal)
    assert code == 2 and "the data folder is not the one this run started on" in out, out
    assert f"it started on {first / 'data'}; its files differ" in out  # both named
    monkeypatch.chdir(first)
    code, out = _run(*train, "--resume")
    assert code == 0 and "trained 1 epoch already" in out, out
    assert "--init " in out and "the cosine schedule is fixed" in out  # the default recipe
    # the study: an interrupted run (last.pt, no eval.json) on other data is a changed run
    ckpt = checkpoint.load(run / "last.pt")
    job = _job(second / "data", tmp_path / "O", [])
    with pytest.raises(ModelError, match="the data folder's content"):
        check_reuse(job, run, stamp_of(ckpt.config, ckpt.source_sha256, job.fingerprint))
    same = _job(first / "data", tmp_path / "O", [])
    check_reuse(same, run, stamp_of(ckpt.config, ckpt.source_sha256, same.fingerprint))
    # the segmenter trains on --seg-data, not the study's data: the folder given is compared
    stamp = stamp_of(ckpt.config, ckpt.source_sha256, same.fingerprint)
    check_reuse(job, run, stamp, str(first / "data"))
    with pytest.raises(ModelError, match="the data folder's content"):
        check_reuse(same, run, stamp, str(second / "data"))
    os.utime(sorted((first / "data").rglob("*.png"))[0], ns=(2, 2))  # changed while stopped
    code, out = _run(*train, "--resume")  # was: resumed, later "finished, unchanged, reused"
    assert code == 2 and "(this folder changed since; its files differ)" in out, out
