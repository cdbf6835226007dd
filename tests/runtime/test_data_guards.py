"""Guards found in review: no data loss, no silent mixing of settings, no misleading reports."""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import numpy as np
import pytest
import torch
from click.testing import CliRunner

from spdnn_compiler.runtime.data.camera import denormalise_depth, normalise_depth
from spdnn_compiler.runtime.data.cli import data_group, stereo_command
from spdnn_compiler.runtime.data.dataset import DepthDataset


def test_synth_never_writes_into_a_foreign_folder(tmp_path: Path) -> None:
    kitti = tmp_path / "kitti"
    (kitti / "image_2").mkdir(parents=True)
    image = kitti / "image_2" / "000000_10.png"
    image.write_bytes(b"a real KITTI image")
    before = hashlib.sha256(image.read_bytes()).hexdigest()
    result = CliRunner().invoke(data_group, ["synth", "--out", str(kitti), "--count", "1"])
    assert result.exit_code == 2
    assert f"{kitti}: the folder is not empty and holds no synthetic data set" in result.output
    assert hashlib.sha256(image.read_bytes()).hexdigest() == before
    assert not (kitti / "manifest.json").exists()


def test_negative_seed_is_a_usage_error(tmp_path: Path) -> None:
    args = ["synth", "--out", str(tmp_path / "s"), "--count", "1", "--seed", "-1"]
    result = CliRunner().invoke(data_group, args)
    assert result.exit_code == 2 and "--seed" in result.output
    assert "Traceback" not in result.output


def test_targets_refuse_to_mix_disparity_ranges(synth_copy: Path) -> None:
    runner = CliRunner()
    assert runner.invoke(data_group, ["targets", str(synth_copy)]).exit_code == 0
    # The default range is stored resolved: 12 % of 212 px -> 32.
    assert json.loads((synth_copy / "targets.json").read_text()) == {"max_disp": 32}
    result = runner.invoke(data_group, ["targets", str(synth_copy), "--max-disp", "32"])
    assert result.exit_code == 0 and "0 written, 4 already there" in result.output
    result = runner.invoke(data_group, ["targets", str(synth_copy), "--max-disp", "16"])
    assert result.exit_code == 2
    assert "made with --max-disp 32, this run asks for 16" in result.output
    assert "targets.json" in result.output
    # The hint suggests an option value that the option accepts, and that resumes.
    suggested = re.search(r"pass (--max-disp \S+)", result.output)
    assert suggested is not None
    result = runner.invoke(data_group, ["targets", str(synth_copy), *suggested[1].split()])
    assert result.exit_code == 0, result.output


def test_targets_json_of_older_versions_means_the_default(synth_copy: Path) -> None:
    """Older versions wrote null for the default range: it resolves to this folder's default."""
    (synth_copy / "targets.json").write_text('{"max_disp": null}')
    runner = CliRunner()
    result = runner.invoke(data_group, ["targets", str(synth_copy), "--max-disp", "32"])
    assert result.exit_code == 0, result.output
    assert json.loads((synth_copy / "targets.json").read_text()) == {"max_disp": 32}
    result = runner.invoke(data_group, ["targets", str(synth_copy), "--max-disp", "48"])
    assert result.exit_code == 2 and "made with --max-disp 32" in result.output


def test_hostile_targets_json_is_a_data_error(synth_copy: Path) -> None:
    for text in ('{"max_disp": "64; rm"}', "[1, 2]", "\xff\xfe", '{"max_disp": true}'):
        (synth_copy / "targets.json").write_text(text, encoding="latin-1")
        result = CliRunner().invoke(data_group, ["targets", str(synth_copy)])
        assert result.exit_code == 2 and "target settings" in result.output, text
        assert "Traceback" not in result.output


def test_stats_with_nothing_usable_prints_no_table(synth_copy: Path, tmp_path: Path) -> None:
    for folder in ("disp_raw", "disp_post"):
        for path in (synth_copy / folder).iterdir():
            path.unlink()
    report = tmp_path / "q.json"
    args = ["stats", str(synth_copy), "--skip-bad", "--json", str(report)]
    result = CliRunner().invoke(data_group, args)
    assert result.exit_code == 2 and "no usable sample (4 skipped as bad input)" in result.output
    assert "coverage" not in result.output and not report.exists()


def test_stats_names_the_skipped_samples(synth_copy: Path) -> None:
    (synth_copy / "disp_post" / "000002_10.png").unlink()
    result = CliRunner().invoke(data_group, ["stats", str(synth_copy), "--skip-bad"])
    assert result.exit_code == 0
    assert "skipped as bad input: 000002_10" in result.output


def test_normalisation_works_on_tensors_with_grad() -> None:
    depth = torch.tensor([0.0, 20.0, 80.0, 120.0], requires_grad=True)
    target = normalise_depth(depth)
    assert isinstance(target, torch.Tensor) and target.requires_grad
    assert target.tolist() == [0.0, 0.25, 1.0, 1.0]
    assert denormalise_depth(target).tolist() == [0.0, 20.0, 80.0, 80.0]
    np.testing.assert_array_equal(normalise_depth(np.array([40.0])), np.array([0.5], np.float32))


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"target": "depth"}, "target must be one of"),
        ({"truth": "gt"}, "truth must be"),
        ({"size": (0, 10)}, "size must be"),
        ({"max_depth": 0.0}, "max_depth must be positive"),
    ],
)
def test_dataset_arguments_are_checked(
    synth_dir: Path, kwargs: dict[str, object], words: str
) -> None:
    with pytest.raises(ValueError, match=words):
        DepthDataset(synth_dir, **kwargs)  # type: ignore[arg-type]


def test_stereo_output_must_be_png(synth_dir: Path, tmp_path: Path) -> None:
    left = synth_dir / "image_2" / "000000_10.png"
    right = synth_dir / "image_3" / "000000_10.png"
    result = CliRunner().invoke(
        stereo_command, [str(left), str(right), "-o", str(tmp_path / "d.jpg")]
    )
    assert result.exit_code == 2 and "must end in .png" in result.output
