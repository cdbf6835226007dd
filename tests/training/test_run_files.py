"""A run's files and checkpoints as hostile input (issue 18): special files named as what they
are before anything opens them, a pickle's refusal said in spdnnc's words, epoch rows checked
field by field, the step log read bounded. In-process, no training."""

from __future__ import annotations

import math
import os
import struct
import zipfile
from pathlib import Path

import pytest
import torch

from spdnn_compiler.errors import ModelError, OutputError
from spdnn_compiler.runtime.model import checkpoint, safefile
from spdnn_compiler.runtime.model.checkpoint import Checkpoint
from spdnn_compiler.runtime.model.config import TrainConfig
from spdnn_compiler.runtime.train.logs import StepLog
from spdnn_compiler.runtime.train.run import RUN_FILES, prepare_folder


def _ckpt(history: list[dict[str, object]] | None = None) -> Checkpoint:
    cfg = TrainConfig(data="d", out="o", model=["a.yaml"])
    return Checkpoint(cfg, {"w": torch.ones(2)}, "ab" * 32, spec_yaml="name: x\n", epoch=1,
                      history=history or [])  # fmt: skip


def _special(path: Path, kind: str) -> Path:
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "folder":
        path.mkdir()
    elif kind == "zero":
        path.symlink_to("/dev/zero")
    elif kind == "loop":
        path.symlink_to(path)
    elif kind == "dangling":
        path.symlink_to(path.parent / "nowhere.pt")
    return path


@pytest.mark.parametrize(
    ("kind", "words"),
    [
        ("fifo", "not a checkpoint: it is a FIFO (named pipe)"),  # never opened: it would block
        ("folder", "not a checkpoint: it is a folder"),
        ("zero", "not a checkpoint: it is a character device"),
        ("loop", "cannot read the checkpoint: a symlink loop"),
        ("dangling", "checkpoint not found (a dangling symlink)"),
        ("missing", "checkpoint not found"),
    ],
)
def test_a_checkpoint_that_is_no_regular_file_is_named(
    tmp_path: Path, kind: str, words: str
) -> None:
    path = _special(tmp_path / "x.pt", kind)
    with pytest.raises(ModelError) as info:
        checkpoint.load(path)
    assert info.value.message == words
    assert info.value.location is not None and info.value.location.file == str(path)


class _Hostile:
    def __reduce__(self) -> tuple[object, tuple[str]]:
        return (os.system, ("touch PWNED",))


def test_a_hostile_or_damaged_pickle_is_refused_in_our_words(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    evil = tmp_path / "evil.pt"
    torch.save({"format": checkpoint.FORMAT, "x": _Hostile()}, evil)
    with pytest.raises(ModelError) as info:
        checkpoint.load(evil)
    assert info.value.message.endswith(
        "it holds objects other than tensors and plain data, which spdnnc never loads"
    )
    assert "weights_only" not in info.value.message and not (tmp_path / "PWNED").exists()
    damaged = tmp_path / "damaged.pt"
    checkpoint.save(damaged, _ckpt())
    with zipfile.ZipFile(damaged) as archive:
        header = next(i for i in archive.infolist() if i.filename.endswith("/data.pkl"))
    raw = bytearray(damaged.read_bytes())
    names, extra = struct.unpack("<HH", raw[header.header_offset + 26 : header.header_offset + 30])
    start = header.header_offset + 30 + names + extra  # the stored (not deflated) pickle
    raw[start : start + 2] = b"\xff\xff"
    damaged.write_bytes(bytes(raw))
    with pytest.raises(ModelError) as info:
        checkpoint.load(damaged)
    assert info.value.message.startswith("not a readable checkpoint (truncated, or not written")
    assert "weights_only" not in info.value.message


@pytest.mark.parametrize(
    ("rows", "words"),
    [
        ([{"epoch": 0}], "row 1 has no epoch"),
        ([{"epoch": 1}, {"epoch": "2"}], "row 2 has no epoch"),
        ([{"epoch": 10**60}], "row 1 has no epoch"),
        ([{"epoch": 1, "val_loss": math.nan}], "a val_loss that is not a finite number (row 1)"),
        ([{"epoch": 1, "train_loss": "0.1"}], "a train_loss that is not a finite number"),
        ([{"epoch": 1, "val_loss": math.inf}], "a val_loss that is not a finite number"),
        (["x"], "row 1 has no epoch"),
    ],
)
def test_epoch_rows_are_checked_field_by_field(rows: list[object], words: str) -> None:
    payload = _ckpt().to_payload() | {"history": rows}
    with pytest.raises(ModelError, match="the checkpoint's 'history' is") as info:
        Checkpoint.from_payload(payload, "c.pt")
    assert words in info.value.message
    good = [{"epoch": 1, "train_loss": 0.5, "val_loss": 1}]
    back = Checkpoint.from_payload(_ckpt().to_payload() | {"history": good}, "c.pt").history
    assert [row.model_dump() for row in back] == good and back[0].val_loss == 1.0


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"lr": -1.0}, "'config.lr' is invalid: Input should be greater than 0"),
        ({"lr": 0.1, "bogus": 1}, "'config.bogus' is invalid: Extra inputs are not permitted"),
    ],
)
def test_a_bad_config_is_named_by_its_field(change: dict[str, object], message: str) -> None:
    """The checkpoint's config is validated as TrainConfig; its first problem is named by its
    path in the checkpoint, in pydantic's words, at the checkpoint's file."""
    payload = _ckpt().to_payload()
    payload["config"] = {**payload["config"], **change}
    with pytest.raises(ModelError) as info:
        Checkpoint.from_payload(payload, "c.pt")
    assert info.value.message == f"the checkpoint's {message}"
    assert info.value.location is not None and info.value.location.file == "c.pt"


@pytest.mark.parametrize("kind", ["fifo", "folder", "zero", "loop"])
def test_a_run_file_that_is_no_regular_file_is_refused_before_training(
    tmp_path: Path, kind: str
) -> None:
    for name in RUN_FILES:
        run = tmp_path / f"{name}-{kind}"
        run.mkdir()
        (run / "config.json").write_text("{}")
        if name != "config.json":
            _special(run / name, kind)
        else:
            (run / name).unlink()
            _special(run / name, kind)
        for resume in (True, False):
            messages: list[str] = []
            with pytest.raises(OutputError, match="cannot write"):
                prepare_folder(run, resume, messages.append)
            assert messages == []  # refused before "starting it again"


def test_the_step_log_is_read_bounded(tmp_path: Path) -> None:
    for kind in ("fifo", "zero", "folder"):
        run = tmp_path / kind
        run.mkdir()
        _special(run / "steps.jsonl", kind)
        with pytest.raises(OutputError, match="cannot write: it is a"):
            StepLog(run, 20, tensorboard=False, enabled=True)
    run = tmp_path / "lines"
    run.mkdir()
    good = ['{"step": 20, "epoch": 1}\n', '{"step": 40, "epoch": 2}\n']
    hostile = ['{"step": 1e999}\n', '{"step": NaN}\n', "[" * 5000 + "\n", '{"step": "x"}\n',
               "[1]\n", '{"step": 60}\n', '{"step": 1, "pad": "' + "x" * 2000 + '"}\n']  # fmt: skip
    (run / "steps.jsonl").write_text(good[0] + "".join(hostile) + good[1])
    StepLog(run, 40, tensorboard=False, enabled=True).close()
    assert (run / "steps.jsonl").read_text() == "".join(good)  # past step 40 or not ours: dropped


def test_looking_at_a_fifo_never_blocks(tmp_path: Path) -> None:
    """``spdnnc eval FIFO.pt`` hung in open() (is_checkpoint read the head of any path)."""
    import threading

    fifo = _special(tmp_path / "x.pt", "fifo")
    answers: list[bool] = []
    looker = threading.Thread(target=lambda: answers.append(safefile.is_checkpoint(fifo)))
    looker.start()
    looker.join(timeout=20)
    if looker.is_alive():  # blocked: open the other end so that the test can end
        os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
        looker.join()
    assert answers == [False] and not looker.is_alive()
    assert safefile.is_checkpoint(_special(tmp_path / "zero.pt", "zero")) is False


@pytest.mark.parametrize(
    ("kind", "words"),
    [("zero", "it is a character device"), ("loop", "a symlink loop"), ("file", "it is a file")],
)
def test_a_run_folder_that_cannot_be_one_is_named(tmp_path: Path, kind: str, words: str) -> None:
    run = tmp_path / "run"
    if kind == "file":
        run.write_text("")
    else:
        _special(run, kind)
    with pytest.raises(ModelError) as info:
        prepare_folder(run, False, lambda _text: None)
    assert info.value.message == f"cannot create the run folder: {words}"  # was "File exists"


def _many_entries(path: Path, count: int, zip64: bool) -> Path:
    """A zip of ``count`` empty stored entries (the end record's count in zip64 form or not)."""
    body, directory = bytearray(), bytearray()
    for index in range(count):
        name, offset = f"b/{index}".encode(), len(body)
        body += struct.pack("<IHHHHHIIIHH", 0x04034B50, 20, 0, 0, 0, 0x21, 0, 0, 0, len(name), 0)
        directory += struct.pack("<IHHHHHHIIIHHHHHII", 0x02014B50, 20, 20, 0, 0, 0, 0x21, 0, 0, 0,
                                 len(name), 0, 0, 0, 0, 0, offset)  # fmt: skip
        body += name
        directory += name
    sizes = (len(directory), len(body))
    if zip64:
        record = struct.pack("<IQHHIIQQQQ", 0x06064B50, 44, 45, 45, 0, 0, count, count, *sizes)
        locator = struct.pack("<IIQI", 0x07064B50, 0, len(body) + len(directory), 1)
        end = struct.pack("<IHHHHIIH", 0x06054B50, 0, 0, 0xFFFF, 0xFFFF, 2**32 - 1, 2**32 - 1, 0)
        tail = record + locator + end
    else:
        tail = struct.pack("<IHHHHIIH", 0x06054B50, 0, 0, count, count, *sizes, 0)
    path.write_bytes(bytes(body + directory + tail))
    return path


@pytest.mark.parametrize("zip64", [False, True])
def test_a_zip_of_very_many_entries_is_refused_before_it_is_listed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, zip64: bool
) -> None:
    """zipfile builds an object per entry (~350 bytes, ~12 us): 3 million entries, a 270 MB
    file, would take ~1 GB and half a minute before the size cap is even read."""
    monkeypatch.setattr(safefile, "MAX_ENTRIES", 50)
    path = _many_entries(tmp_path / "many.pt", 51, zip64)
    assert len(zipfile.ZipFile(path).infolist()) == 51  # a valid zip (independent reader)
    with pytest.raises(ModelError) as info:
        checkpoint.load(path)
    assert info.value.message == "the checkpoint's zip holds 51 entries (at most 50 are read)"
    few = _many_entries(tmp_path / "few.pt", 50, zip64)
    with pytest.raises(ModelError, match="not a readable checkpoint"):  # passes the count
        checkpoint.load(few)


def test_a_run_path_with_a_newline_is_printed_escaped(tmp_path: Path) -> None:
    run = tmp_path / "run\nx ü"
    run.mkdir()
    (run / "config.json").write_text("{}")
    said: list[str] = []
    assert prepare_folder(run, True, said.append) is False  # died before its first epoch
    assert said == [f"{tmp_path}/run\\nx ü: the run died before its first epoch; starting it again"]
