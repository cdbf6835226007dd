"""spdnnc data labels: a segmenter's labels for a data folder, in an overlay that links every
other entry of the data; reused when unchanged, rewritten for another model; a depth model and
an output that is the data, inside it or someone else's folder refused; the study's labels made
by the same code, in the same format. The segmenter is the tiny one of conftest (SEG_SPEC)
trained 1 epoch; the reference labels are its logits' argmax, computed here with OpenCV."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
import torch
from conftest import TINY_SPEC, cli

from spdnn_compiler.errors import DataError, OutputError
from spdnn_compiler.runtime.data import fingerprint
from spdnn_compiler.runtime.data.classes import NUM_CLASSES
from spdnn_compiler.runtime.data.dataset import DepthDataset
from spdnn_compiler.runtime.data.fingerprint import data_fingerprint
from spdnn_compiler.runtime.data.sources import DataSource, open_source
from spdnn_compiler.runtime.model import checkpoint
from spdnn_compiler.runtime.model.build import instantiate
from spdnn_compiler.runtime.model.checkpoint import Checkpoint
from spdnn_compiler.runtime.model.config import TrainConfig
from spdnn_compiler.runtime.model.load import load_for_inference
from spdnn_compiler.runtime.model.plan import plan_from_specs
from spdnn_compiler.runtime.study.runs import Job, StudyOptions
from spdnn_compiler.runtime.study.segmenter import FOLDER, write_labels
from spdnn_compiler.runtime.train import labels
from spdnn_compiler.runtime.train.labels import check_overlay, labels_key

SIZE = (32, 96)  # SEG_SPEC's input (H, W)


@pytest.fixture(scope="module")
def segmenter(tiny_segmenter: Path) -> Path:
    """The tiny segmenter trained 1 epoch on the session's data (conftest): its best.pt."""
    return tiny_segmenter


def _state(folder: Path) -> dict[str, tuple[int, int]]:
    """Every file below ``folder`` by its size and mtime (links not followed)."""
    found = {}
    for path in sorted(folder.rglob("*")):
        st = path.lstat()
        found[path.relative_to(folder).as_posix()] = (st.st_size, st.st_mtime_ns)
    return found


def _digest(folder: Path) -> str:
    digest = hashlib.sha256()
    for path in sorted(folder.glob("*.png")):
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


def _imread(path: Path, flags: int = cv2.IMREAD_UNCHANGED) -> np.ndarray:
    image = cv2.imread(str(path), flags)
    assert image is not None, path
    return image


def _reference(model: torch.nn.Module, image: Path) -> tuple[np.ndarray, np.ndarray]:
    """The segmenter's ids at its input size and at the image's (nearest), by hand."""
    gray = cv2.cvtColor(_imread(image, cv2.IMREAD_COLOR), cv2.COLOR_BGR2GRAY) / 255
    small = cv2.resize(gray.astype(np.float32), SIZE[::-1], interpolation=cv2.INTER_AREA)
    with torch.inference_mode():
        ids = model(torch.from_numpy(small)[None, None]).argmax(1)[0].numpy().astype(np.uint8)
    full = cv2.resize(ids, gray.shape[::-1], interpolation=cv2.INTER_NEAREST)
    return ids, full


def _miou(matrix: np.ndarray) -> float:
    union = matrix.sum(0) + matrix.sum(1) - np.diag(matrix)
    return float(np.mean([matrix[k, k] / union[k] for k in range(NUM_CLASSES) if union[k] > 0]))


def _labels(data: Path, model: Path, out: Path) -> tuple[int, str, str]:
    result = cli("data", "labels", str(data), "--model", str(model), "-o", str(out))
    return result.returncode, result.stdout, result.stderr


def test_the_labels_are_the_segmenters_and_scored(
    train_data: Path, segmenter: Path, tmp_path: Path
) -> None:
    before = _state(train_data)
    out = tmp_path / "new" / "predicted"
    code, stdout, stderr = _labels(train_data, segmenter, out)
    assert code == 0, stderr
    assert "writing the segmenter's labels for 12 images" in stdout
    entries = set(os.listdir(train_data)) - {"semantic", ".cache", "labels.json", ".spdnnc.lock"}
    assert set(os.listdir(out)) == entries | {"semantic", "labels.json"}
    for name in entries:  # every other entry of the data, linked
        assert (out / name).is_symlink() and (out / name).resolve() == (train_data / name).resolve()
    model = load_for_inference([str(segmenter)]).model
    manifest = json.loads((train_data / "manifest.json").read_text())
    pngs = sorted((out / "semantic").glob("*.png"))
    assert [p.stem for p in pngs] == sorted(n for part in manifest["split"].values() for n in part)
    matrix = np.zeros((NUM_CLASSES, NUM_CLASSES), np.int64)
    mismatched = pixels = 0
    for path in pngs:
        ids, full = _reference(model, train_data / "image_2" / path.name)
        ours = _imread(path)
        assert ours.dtype == np.uint8 and ours.shape == full.shape  # the image's own size
        mismatched, pixels = mismatched + int((ours != full).sum()), pixels + ours.size
        if path.stem in manifest["split"]["test"]:
            truth = _imread(train_data / "semantic" / path.name)
            small = cv2.resize(truth, SIZE[::-1], interpolation=cv2.INTER_NEAREST)
            np.add.at(matrix, (small.astype(np.int64).ravel(), ids.astype(np.int64).ravel()), 1)
    assert mismatched <= pixels // 1000  # 8, 2 and 2 at a time there, one at a time here
    record = json.loads((out / "labels.json").read_text())
    sha = hashlib.sha256(segmenter.read_bytes()).hexdigest()
    assert record["key"] == f"{sha} {data_fingerprint(train_data)} {train_data.resolve()}"
    assert record["digest"] == _digest(out / "semantic")
    test = record["scores"]["test"]
    assert test["miou"] == pytest.approx(_miou(matrix), abs=0.01)
    assert f"test  (2 images): mIoU {test['miou']:.3f}" in stdout
    assert f"pixel accuracy {test['pixel_accuracy']:.3f}" in stdout
    assert _state(train_data) == before  # nothing written into the data


def test_label_folder_opens_the_data_once(
    train_data: Path, segmenter: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The source label_folder opens is the one its labels are written from and fingerprinted
    (write_labels, then data_fingerprint, opened the folder again)."""
    opened: list[object] = []

    def counted(root: Path | DataSource) -> DataSource:
        if not isinstance(root, DataSource):  # a source handed on is returned as it is
            opened.append(root)
        return open_source(root)

    monkeypatch.setattr(labels, "open_source", counted)
    monkeypatch.setattr(fingerprint, "open_source", counted)
    out = tmp_path / "predicted"
    done = labels.label_folder(train_data, str(segmenter), out, lambda line: None)
    assert opened == [train_data]
    assert done.written and sum(done.counts.values()) == 12 and done.size == SIZE
    sha = hashlib.sha256(segmenter.read_bytes()).hexdigest()
    assert done.record.key == f"{sha} {data_fingerprint(train_data)} {train_data.resolve()}"
    assert done.record.digest == _digest(out / "semantic")
    assert len(list((out / "semantic").glob("*.png"))) == 12


def test_the_fingerprint_of_an_opened_source_is_the_folders(
    train_data: Path, tmp_path: Path
) -> None:
    """data_fingerprint of a folder (str or Path) and of its source already opened are one
    value; a source is not opened again (its folder's manifest broken, it is still
    fingerprinted, while the folder no longer opens)."""
    value = data_fingerprint(train_data)
    assert data_fingerprint(str(train_data)) == value
    assert data_fingerprint(open_source(train_data)) == value
    copy = tmp_path / "copy"
    shutil.copytree(train_data, copy)  # the same names, sizes and mtimes: the same data
    source = open_source(copy)
    assert data_fingerprint(source) == data_fingerprint(copy) == value
    (copy / "manifest.json").write_text("{")  # the folder no longer opens
    assert data_fingerprint(source) == value
    with pytest.raises(DataError, match="malformed manifest"):
        data_fingerprint(copy)


def test_unchanged_labels_are_reused_and_another_model_rewrites_them(
    train_data: Path, segmenter: Path, tmp_path: Path
) -> None:
    out = tmp_path / "predicted"
    out.mkdir()  # an empty folder is taken
    assert _labels(train_data, segmenter, out)[0] == 0
    written = _state(out / "semantic")
    code, stdout, _ = _labels(train_data, segmenter, out)
    assert code == 0 and "unchanged, reused" in stdout and "writing" not in stdout
    assert "mIoU" in stdout and _state(out / "semantic") == written
    ckpt = checkpoint.load(segmenter)  # another model: the weights negated
    negated = {k: -v if v.is_floating_point() else v for k, v in ckpt.model.items()}
    other = tmp_path / "other.pt"
    checkpoint.save(other, dataclasses.replace(ckpt, model=negated))
    code, stdout, _ = _labels(train_data, other, out)
    assert code == 0 and "writing the segmenter's labels" in stdout
    record = json.loads((out / "labels.json").read_text())
    assert record["key"].split()[0] == hashlib.sha256(other.read_bytes()).hexdigest()
    assert record["digest"] == _digest(out / "semantic")


def _depth_checkpoint(folder: Path) -> Path:
    spec = folder / "tiny.yaml"
    spec.write_text(TINY_SPEC, encoding="utf-8")
    plan = plan_from_specs([str(spec)])
    state = instantiate(plan).state_dict()
    config = TrainConfig(data="data", out="run", model=[str(spec)])
    path = folder / "depth.pt"
    checkpoint.save(path, Checkpoint(config, state, plan.source_sha256, spec_yaml=plan.spec_yaml))
    return path


def test_a_depth_model_or_a_spec_is_refused(train_data: Path, tmp_path: Path) -> None:
    depth = _depth_checkpoint(tmp_path)
    code, _, stderr = _labels(train_data, depth, tmp_path / "out")
    assert code == 2 and stderr.startswith(f"{depth}: this checkpoint is a depth model")
    assert "hint: give a segmentation checkpoint" in stderr
    code, _, stderr = _labels(train_data, tmp_path / "tiny.yaml", tmp_path / "out")
    assert code == 2 and "is not a checkpoint" in stderr
    cases = [("", "no such file"), (str(tmp_path / "none.pt"), "no such file")]
    for given, what in [*cases, (str(tmp_path), "not a checkpoint file")]:
        result = cli(
            "data", "labels", str(train_data), "--model", given, "-o", str(tmp_path / "out")
        )
        assert result.returncode == 2 and f"this is not a checkpoint ({what})" in result.stderr
        assert "hint: give a segmentation checkpoint" in result.stderr
    result = cli(
        "data", "labels", str(train_data), "--model", "paper-segmentr", "-o", str(tmp_path / "out")
    )
    assert result.returncode == 2 and "did you mean paper-segmenter?" in result.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "case", ["data", "inside", "foreign", "extra file", "file", "semantic link", "tmp link"]
)
def test_the_output_must_be_new_empty_or_a_labels_folder(
    case: str, train_data: Path, segmenter: Path, tmp_path: Path
) -> None:
    before = _state(train_data)
    out = {"data": train_data, "inside": train_data / "predicted"}.get(case, tmp_path / "out")
    if case == "foreign":
        out.mkdir()
        (out / "notes.txt").write_text("mine\n")
    elif case == "extra file":  # a labels folder someone put a real folder into
        assert _labels(train_data, segmenter, out)[0] == 0
        (out / "image_2").unlink()
        (out / "image_2").mkdir()
    elif case == "file":
        out.write_text("mine\n")
    elif case.endswith("link"):  # its own folder planted as a link to someone else's
        assert _labels(train_data, segmenter, out)[0] == 0
        victim = tmp_path / "victim"
        victim.mkdir()
        (victim / "keep.txt").write_text("mine\n")
        own = out / ("semantic" if case == "semantic link" else ".tmp-semantic")
        shutil.rmtree(own, ignore_errors=True)
        own.symlink_to(victim, target_is_directory=True)
    mine = _state(out) if out.is_dir() and case != "data" else None
    code, _, stderr = _labels(train_data, segmenter, out)
    assert code == 2, stderr
    message = {
        "data": "the labels folder is one of the command's inputs",
        "inside": "the labels folder lies inside one of the command's inputs",
        "foreign": "this folder is not a labels folder of 'spdnnc data labels'",
        "extra file": "image_2: this labels folder holds a file this command did not make",
        "file": "is a file",  # click's usage error
        "semantic link": "semantic: this labels folder holds a file this command did not make",
        "tmp link": ".tmp-semantic: this labels folder holds a file this command did not make",
    }[case]
    assert message in stderr and ("hint:" in stderr or case == "file")
    assert _state(train_data) == before and not (train_data / "predicted").exists()
    assert mine is None or _state(out) == mine
    if case.endswith("link"):
        assert (tmp_path / "victim" / "keep.txt").read_text() == "mine\n"


def test_links_of_other_data_are_removed(train_data: Path, segmenter: Path, tmp_path: Path) -> None:
    """Labelling another data folder into the same labels folder leaves no link into the
    first: a run on it must not read one data set's maps beside another's images."""
    other = tmp_path / "other"
    shutil.copytree(train_data, other, symlinks=True)
    (other / "extra").mkdir()  # an entry train_data lacks
    out = tmp_path / "predicted"
    assert _labels(other, segmenter, out)[0] == 0
    assert os.readlink(out / "extra") == str((other / "extra").resolve())
    assert _labels(train_data, segmenter, out)[0] == 0
    assert not (out / "extra").is_symlink() and not (out / "extra").exists()
    assert os.readlink(out / "image_2") == str((train_data / "image_2").resolve())


def test_check_overlay_refuses_the_data_inside_the_output(train_data: Path) -> None:
    with pytest.raises(OutputError, match="lies inside the labels folder"):
        check_overlay(train_data.parent, train_data)


def test_training_on_the_overlay_reads_the_predicted_labels(
    train_data: Path, segmenter: Path, tmp_path: Path
) -> None:
    """What 'spdnnc train --data OUT --input gray+seg' reads: the predicted ids (its cache in
    OUT, not in the data), not the renderer's."""
    out = tmp_path / "predicted"
    assert _labels(train_data, segmenter, out)[0] == 0
    before = _state(train_data)
    ours = DepthDataset(out, "train", "gray+seg", "exact", SIZE, cache=True, jobs=1)
    renderer = DepthDataset(train_data, "train", "gray+seg", "exact", SIZE)
    assert (out / ".cache").is_dir() and _state(train_data) == before
    differs = 0
    for i, name in enumerate(ours.names):
        ids = np.rint(ours[i]["input"][1].numpy() * (NUM_CLASSES - 1)).astype(np.uint8)
        png = _imread(out / "semantic" / f"{name}.png")
        assert np.array_equal(ids, cv2.resize(png, SIZE[::-1], interpolation=cv2.INTER_NEAREST))
        differs += int(not torch.equal(ours[i]["input"][1], renderer[i]["input"][1]))
    assert differs > 0
    assert _labels(train_data, segmenter, out)[0] == 0  # its cache is the overlay's own


class _Zeros(torch.nn.Module):
    """A 'segmenter' that predicts class 0 everywhere."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.zeros(x.shape[0], NUM_CLASSES, *x.shape[2:])


def test_the_studys_labels_keep_their_format(train_data: Path, tmp_path: Path) -> None:
    """The study's overlay and record (a study resumed under newer code reuses its labels):
    one sorted JSON line beside the overlay, key as given, digest over names and bytes; every
    entry of the data but semantic/ and .cache linked."""
    fingerprint = data_fingerprint(train_data)
    study = SimpleNamespace(name="s")
    job = Job(study, StudyOptions(), str(train_data), tmp_path, fingerprint, print)  # type: ignore[arg-type]
    model = tmp_path / "m.pt"
    model.write_bytes(b"weights")
    key = labels_key(model, fingerprint)
    assert key == f"{hashlib.sha256(b'weights').hexdigest()} {fingerprint}"
    labels, scores = write_labels(job, _Zeros(), SIZE, key)
    overlay = tmp_path / FOLDER / "data"
    text = (tmp_path / FOLDER / "labels.json").read_text()
    record = json.loads(text)
    assert text == json.dumps(record, sort_keys=True) + "\n" and set(record) == {
        "key",
        "digest",
        "scores",
    }
    assert record["key"] == key and record["digest"] == _digest(overlay / "semantic")
    assert record["scores"] == scores and set(scores) == {"train", "val", "test"}
    both = f"{fingerprint} {record['digest']}"
    assert labels.fingerprint == hashlib.sha256(both.encode()).hexdigest()
    linked = set(os.listdir(train_data)) - {"semantic", ".cache"}
    assert set(os.listdir(overlay)) == linked | {"semantic"}
    assert all((overlay / n).is_symlink() for n in linked)
