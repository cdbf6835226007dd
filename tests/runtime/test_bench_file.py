"""The whole ``spdnnc bench --json`` file, typed (infer/benchfile.py): the committed results read
back and written again byte for byte; a damaged one is a located ModelError naming the key."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from helpers import ROOT

from spdnn_compiler.errors import ModelError
from spdnn_compiler.runtime.infer.benchfile import BenchFile

COMMITTED = sorted((ROOT / "results/bench").glob("paper*.json"))


@pytest.mark.parametrize("path", COMMITTED, ids=[p.name for p in COMMITTED])
def test_committed_bench_files_round_trip(path: Path) -> None:
    record = BenchFile.read(path)
    assert record.records and record.meta.matmul.best_gflops > 0
    assert record.text() == path.read_text()


def test_a_damaged_file_names_its_key(tmp_path: Path) -> None:
    body = json.loads(COMMITTED[0].read_text())
    body["records"][0]["fps"] = "fast"
    bad = tmp_path / "b.json"
    bad.write_text(json.dumps(body))
    with pytest.raises(ModelError, match=r"'records\.0\.fps' is invalid") as error:
        BenchFile.read(bad)
    assert error.value.location is not None and error.value.location.file == str(bad)
