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
