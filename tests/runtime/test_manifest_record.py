"""A synth folder's manifest.json is one typed Manifest: written with the same bytes, read back
equal, and a malformed one is a located DataError naming the bad key."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from spdnn_compiler.errors import DataError
from spdnn_compiler.runtime.data import camera, layout, synth
from spdnn_compiler.runtime.data.io import atomic_write_json


def _written(root: Path, velodyne: bool = False) -> layout.Manifest:
    made = synth.manifest(10, 3, camera.Rig.kitti(64, 212), velodyne)
    root.mkdir()
    atomic_write_json(root / layout.MANIFEST, made.body())
    return made


def test_a_manifest_reads_back_as_written(tmp_path: Path) -> None:
    made = _written(tmp_path / "a")
    back = layout.read_manifest(tmp_path / "a")
    assert back == made and back.version == synth.VERSION and back.size == [64, 212]
    assert sum(len(v) for v in back.split.values()) == 10 and not back.velodyne
    body = json.loads((tmp_path / "a" / layout.MANIFEST).read_text())
    assert "velodyne" not in body and body["format"] == layout.SYNTH_FORMAT


def test_velodyne_is_written_only_when_the_folder_has_scans(tmp_path: Path) -> None:
    _written(tmp_path / "v", velodyne=True)
    assert json.loads((tmp_path / "v" / layout.MANIFEST).read_text())["velodyne"] is True
    assert layout.read_manifest(tmp_path / "v").velodyne


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"calib": {}}, "'calib.focal' is invalid: Field required"),
        ({"size": [64]}, "'size' is invalid"),
        ({"version": "4"}, "'version' is invalid"),
        ({"split": {"train": [5]}}, "'split.train.0' is invalid"),
    ],
)
def test_a_malformed_manifest_names_the_key(
    tmp_path: Path, change: dict[str, object], words: str
) -> None:
    body = _written(tmp_path / "m").body() | change
    path = tmp_path / "m" / layout.MANIFEST
    path.write_text(json.dumps(body))
    with pytest.raises(DataError, match=f"malformed manifest \\({words}") as info:
        layout.read_manifest(tmp_path / "m")
    assert info.value.location is not None and info.value.location.file == str(path)
