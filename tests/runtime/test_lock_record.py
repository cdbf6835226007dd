"""The lock file's record (PID and command line) is one typed Holder: written and read back,
and any other content reads as an unknown holder, never an error."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from spdnn_compiler.runtime.lock import LOCK_NAME, Holder, folder_lock, holder


def test_the_holder_is_written_and_read_back(tmp_path: Path) -> None:
    with folder_lock(tmp_path / "run") as folder:
        pid, command = holder(folder)
        assert pid == os.getpid() and command
        text = (folder / LOCK_NAME).read_text()
        assert text == Holder(pid=pid, command=command).text()
        assert text.startswith(f'{{"pid": {pid}, "command": ')


@pytest.mark.parametrize(
    "body", [b"", b"\xff\xfe", b"[1, 2]", b'{"pid": "x", "command": "c"}', b'{"pid": 1e999}']
)
def test_a_lock_file_of_other_content_is_an_unknown_holder(tmp_path: Path, body: bytes) -> None:
    (tmp_path / LOCK_NAME).write_bytes(body)
    assert holder(tmp_path) == (None, "")
