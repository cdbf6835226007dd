"""Shared fixtures: one tiny synthetic data set (with targets) per test session."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from synth_fixture import COUNT, SEED, SIZE


@pytest.fixture(scope="session")
def synth_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 4-sample synth folder with targets; tests must not modify it (use ``synth_copy``)."""
    from spdnn_compiler.runtime.data.synth import generate
    from spdnn_compiler.runtime.data.targets import make_dataset_targets

    root = tmp_path_factory.mktemp("synth") / "ds"
    generate(root, COUNT, SEED, SIZE, jobs=1)
    make_dataset_targets(root, jobs=1)
    return root


@pytest.fixture
def synth_copy(synth_dir: Path, tmp_path: Path) -> Path:
    """A private copy of the session data set that a test may damage."""
    dst = tmp_path / "ds"
    shutil.copytree(synth_dir, dst)
    return dst


TINY_SPEC = """\
name: tiny
input: {channels: 1, height: 16, width: 32}
defaults: {filters: 4}
layers:
  - 3C
  - 3C
"""


@pytest.fixture(scope="session")
def tiny_spec_path(tmp_path_factory: pytest.TempPathFactory) -> str:
    """A two-conv 1x16x32 spec file (the export and bench tests' model)."""
    spec = tmp_path_factory.mktemp("tiny") / "tiny.yaml"
    spec.write_text(TINY_SPEC, encoding="utf-8")
    return str(spec)
