"""Shared fixtures: the repo root, the paper specs, golden files, loading emitted models."""

from __future__ import annotations

import importlib.util
import os
import sys
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parent.parent
GOLDEN = Path(__file__).resolve().parent / "golden"
PAPER_SPECS = sorted((ROOT / "specs" / "paper").glob("*.yaml"))
UPDATE_GOLDEN = os.environ.get("SPDNN_UPDATE_GOLDEN") == "1"
sys.path.insert(0, str(ROOT / "tools"))


def check_golden(name: str, actual: str) -> None:
    """Compare with tests/golden/<name>; SPDNN_UPDATE_GOLDEN=1 rewrites it instead."""
    path = GOLDEN / name
    if UPDATE_GOLDEN:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(actual, encoding="utf-8")
        return
    assert path.exists(), f"missing golden {name}; run SPDNN_UPDATE_GOLDEN=1 pytest"
    assert actual == path.read_text(encoding="utf-8"), f"{name} differs from its golden file"


def import_source(source: str, directory: Path, name: str = "emitted_model") -> ModuleType:
    """Import emitted model source as a module (written to ``directory``)."""
    path = directory / f"{name}.py"
    path.write_text(source, encoding="utf-8")
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # torch.jit.script and inspect need the module registered
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def write_specs(tmp_path: Path) -> Callable[..., list[Path]]:
    """Write YAML texts as files named by keyword (``a="layers: [3C]"`` → a.yaml)."""

    def write(**texts: str) -> list[Path]:
        paths = []
        for stem, text in texts.items():
            path = tmp_path / f"{stem}.yaml"
            path.write_text(text, encoding="utf-8")
            paths.append(path)
        return paths

    return write
