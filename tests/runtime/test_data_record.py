"""A run's data record (RUN/data.json) is one typed DataRecord: written and read back, a
resume on other data is refused with the recorded path, and a record that is not one means
no check (a run of an older version), never an error."""

from __future__ import annotations

from pathlib import Path

import pytest

from spdnn_compiler.errors import DataError
from spdnn_compiler.runtime.data import fingerprint
from spdnn_compiler.runtime.data.fingerprint import (
    RECORD,
    DataRecord,
    check_data,
    record_data,
    recorded,
)


@pytest.fixture(autouse=True)
def _by_name(monkeypatch: pytest.MonkeyPatch) -> None:
    """A folder's fingerprint is its name here (no data set needed)."""
    monkeypatch.setattr(fingerprint, "data_fingerprint", lambda data: f"of {Path(data).name}")


def _data(root: Path) -> Path:
    root.mkdir()
    return root


def test_the_record_is_written_read_back_and_checked(tmp_path: Path) -> None:
    run, data = tmp_path / "run", _data(tmp_path / "data")
    run.mkdir()
    value = record_data(run, data)
    assert recorded(run) == value
    text = (run / RECORD).read_text()
    assert text == DataRecord(fingerprint=value, path=str(data.resolve())).text()
    assert text.startswith('{"fingerprint": ')
    check_data(run, data)  # the same data: no error
    other = _data(tmp_path / "other")
    with pytest.raises(DataError, match=f"it started on {data.resolve()}"):
        check_data(run, other)


@pytest.mark.parametrize("body", ["", "[]", '{"fingerprint": 5}', '{"path": "p"}', "{"])
def test_a_record_that_is_not_one_means_no_check(tmp_path: Path, body: str) -> None:
    (tmp_path / RECORD).write_text(body)
    assert recorded(tmp_path) is None
    check_data(tmp_path, _data(tmp_path / "data"))
