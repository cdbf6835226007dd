"""Seeds and streams of ``data synth``: version 3 gives every (seed, sample) its own stream, so
no scene of one seed is a scene of another; version 2 (sample i from seed + i) still renders the
folders made with it byte for byte."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from helpers import check_golden

from spdnn_compiler.errors import DataError
from spdnn_compiler.runtime.data import camera, synth
from spdnn_compiler.runtime.data.cli import data_group
from spdnn_compiler.runtime.data.io import read_labels

TINY = (24, 80)  # renders in a few ms: the tests compare streams, not pictures


def _digests(root: Path) -> str:
    """``sha256 path`` of every file below ``root``, sorted by path."""
    lines = [
        f"{hashlib.sha256(p.read_bytes()).hexdigest()} {p.relative_to(root)}"
        for p in sorted(root.rglob("*"))
        if p.is_file()
    ]
    return "\n".join(lines) + "\n"


def test_version_2_reproduces_the_old_folders_byte_for_byte(tmp_path: Path) -> None:
    """The golden digests were written by the synthesiser of commit 5307c98 (before version 3):
    5 samples of seed 3 at 48x160 with scans. Never regenerate them: a change here means the
    folders of the shipped models and the committed study can no longer be rebuilt."""
    out = tmp_path / "v2"
    assert synth.generate(out, 5, 3, (48, 160), velodyne=True, version=2) == 5
    assert json.loads((out / "manifest.json").read_text())["version"] == 2
    check_golden("synth/legacy_v2_seed3.sha256", _digests(out))


def _image_hashes(seed: int, count: int, version: int) -> list[str]:
    rig = camera.Rig.kitti(*TINY)
    images = (synth.render_sample(i, seed, rig, version)["image_2"] for i in range(count))
    return [hashlib.sha256(image.tobytes()).hexdigest() for image in images]


def test_seeds_share_no_scene_from_version_3() -> None:
    """Seeds 0, 1, 3 and 7, 12 scenes each, by image hashes: version 2 repeats exactly the
    scenes its seed + i rule predicts (index i of seed s is index i + s - t of seed t); version
    3 repeats none, within its seeds or with any of version 2's."""
    seeds, count = (0, 1, 3, 7), 12
    old = {s: _image_hashes(s, count, 2) for s in seeds}
    new = {s: _image_hashes(s, count, 3) for s in seeds}
    pairs = [(a, b) for a in seeds for b in seeds if a < b]
    shared_old = {(a, b): len(set(old[a]) & set(old[b])) for a, b in pairs}
    assert shared_old == {(a, b): max(count - (b - a), 0) for a, b in pairs}
    assert old[1][0] == old[0][1] and old[7][0] == old[3][4]
    every_new = [h for s in seeds for h in new[s]]
    assert len(set(every_new)) == len(every_new) == len(seeds) * count
    assert not set(every_new) & {h for s in seeds for h in old[s]}


def test_streams_of_many_seeds_and_samples_are_distinct() -> None:
    """The first 128 bits of the streams of seeds 0-19 x samples 0-499 (and of seeds near the
    largest allowed): all distinct under version 3; version 2 has only 519 distinct of 10,000."""
    pairs = [(s, i) for s in range(20) for i in range(500)]
    pairs += [(2**63 - 1 - s, i) for s in range(3) for i in range(3)]

    def first(seed: int, index: int, version: int) -> bytes:
        return synth.sample_rng(seed, index, version).bytes(16)

    assert len({first(s, i, 3) for s, i in pairs}) == len(pairs)
    assert len({first(s, i, 2) for s, i in pairs[:10_000]}) == 500 + 19


def test_new_folders_default_to_version_3_and_keep_their_version(tmp_path: Path) -> None:
    old, new = tmp_path / "old", tmp_path / "new"
    synth.generate(old, 2, 5, TINY, version=2)
    synth.generate(new, 2, 5, TINY)
    assert json.loads((new / "manifest.json").read_text())["version"] == synth.VERSION
    assert (old / "image_2/000000_10.png").read_bytes() != (
        new / "image_2/000000_10.png"
    ).read_bytes()
    # Resuming without a version keeps the folder's own; asking for another is refused.
    (old / "image_2/000001_10.png").unlink()
    assert synth.generate(old, 2, 5, TINY) == 1
    again = tmp_path / "again"
    synth.generate(again, 2, 5, TINY, version=2)
    assert _digests(again) == _digests(old)
    with pytest.raises(DataError, match=r"different data set \(version 2"):
        synth.generate(old, 2, 5, TINY, version=3)


def test_cli_synth_version_option(tmp_path: Path) -> None:
    runner = CliRunner()
    args = ["synth", "--out", str(tmp_path / "a"), "--count", "1", "--size", "24x80"]
    result = runner.invoke(data_group, [*args, "--synth-version", "2"])
    assert result.exit_code == 0, result.output
    direct = synth.render_sample(0, 0, camera.Rig.kitti(*TINY), 2)["semantic"]
    np.testing.assert_array_equal(read_labels(tmp_path / "a/semantic/000000_10.png"), direct)
    result = runner.invoke(data_group, [*args, "--synth-version", "1"])
    assert result.exit_code == 2 and "'1' is not one of '2', '3', '4'" in result.output
