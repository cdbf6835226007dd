"""The whole ``spdnnc bench --json`` file, typed: the run's :class:`.BenchMeta`, its
:class:`.BenchRecord` list and its warnings, read back by :meth:`BenchFile.read` (the committed
``results/bench/paper*.json`` are such files; ``tools/readme_figures.py`` renders them).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ..model.records import read_json_record
from .benchrecords import BenchMeta, BenchRecord, Frozen

MAX_BENCH_JSON_BYTES = 16 << 20


class BenchFile(Frozen):
    """A benchmark's ``--json`` document: what it ran on, one record per timed thing, and the
    warnings it printed."""

    meta: BenchMeta
    records: list[BenchRecord]
    warnings: list[str]

    def body(self) -> dict[str, Any]:
        """The document as ``spdnnc bench --json`` writes it (records without their unset
        fields)."""
        records = [r.to_json() for r in self.records]
        return {"meta": self.meta.model_dump(), "records": records, "warnings": self.warnings}

    def text(self) -> str:
        """The file's text (two-space indent, the keys in their declared order)."""
        return json.dumps(self.body(), indent=2) + "\n"

    @classmethod
    def read(cls, path: Path) -> BenchFile:
        """A ``--json`` file, read bounded and validated (a located ModelError if not)."""
        return read_json_record(cls, path, "bench --json file", MAX_BENCH_JSON_BYTES)
