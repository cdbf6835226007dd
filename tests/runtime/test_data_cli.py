"""The click commands through CliRunner: outputs, resume, error messages, --skip-bad, --help."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from spdnn_compiler.runtime.data import io
from spdnn_compiler.runtime.data.cli import data_group, stereo_command


def test_synth_targets_stats_end_to_end(tmp_path: Path) -> None:
    runner = CliRunner()
    out = tmp_path / "ds"
    args = ["synth", "--out", str(out), "--count", "3", "--seed", "5", "--size", "48x160"]
    result = runner.invoke(data_group, [*args, "--jobs", "1"])
    assert result.exit_code == 0, result.output
    assert "3 samples written" in result.output
    assert io.read_rgb(out / "image_2" / "000002_10.png").shape == (48, 160, 3)
    again = runner.invoke(data_group, [*args, "--jobs", "1"])
    assert "0 samples written, 3 already there" in again.output
    result = runner.invoke(data_group, ["targets", str(out), "--jobs", "1"])
    assert result.exit_code == 0, result.output
    assert "3 written" in result.output
    assert io.read_png16_raw(out / "disp_post" / "000000_10.png").dtype == np.uint16
    result = runner.invoke(data_group, ["stats", str(out), "--json", str(tmp_path / "q.json")])
    assert result.exit_code == 0, result.output
    assert "3 samples (0 skipped)" in result.output
    assert '"coverage_pct"' in (tmp_path / "q.json").read_text()


def test_targets_corrupt_image_names_the_file_or_is_skipped(synth_copy: Path) -> None:
    runner = CliRunner()
    for folder in ("disp_raw", "disp_post", "lidar"):
        for path in (synth_copy / folder).iterdir():
            path.unlink()
    bad = synth_copy / "image_3" / "000001_10.png"
    bad.write_bytes(bad.read_bytes()[:100])  # truncated
    for jobs in ("1", "2"):  # the error names the file also when it comes from a worker
        result = runner.invoke(data_group, ["targets", str(synth_copy), "--jobs", jobs])
        assert result.exit_code == 2
        assert str(bad) in result.output and "corrupt" in result.output
    result = runner.invoke(data_group, ["targets", str(synth_copy), "--skip-bad", "--jobs", "2"])
    assert result.exit_code == 0, result.output
    assert "1 skipped" in result.output
    assert not (synth_copy / "disp_post" / "000001_10.png").exists()
    assert not list(synth_copy.rglob(".*.tmp*"))  # no half-written file left behind
    result = runner.invoke(data_group, ["stats", str(synth_copy), "--skip-bad"])
    assert result.exit_code == 0 and "(1 skipped)" in result.output


def test_stats_rejects_an_8bit_disparity(synth_copy: Path) -> None:
    path = synth_copy / "disp_raw" / "000003_10.png"
    Image.fromarray(np.zeros((64, 212), dtype=np.uint8)).save(path)
    result = CliRunner().invoke(data_group, ["stats", str(synth_copy)])
    assert result.exit_code == 2
    assert str(path) in result.output and "16-bit" in result.output


def test_missing_manifest(tmp_path: Path) -> None:
    result = CliRunner().invoke(data_group, ["targets", str(tmp_path)])
    assert result.exit_code == 2 and "manifest.json" in result.output


def test_stereo_command(synth_dir: Path, tmp_path: Path) -> None:
    left = synth_dir / "image_2" / "000000_10.png"
    right = synth_dir / "image_3" / "000000_10.png"
    runner = CliRunner()
    raw, post = tmp_path / "raw.png", tmp_path / "post.png"
    assert runner.invoke(stereo_command, [str(left), str(right), "-o", str(raw)]).exit_code == 0
    result = runner.invoke(stereo_command, [str(left), str(right), "-o", str(post), "--post"])
    assert result.exit_code == 0 and "100.0% covered" in result.output
    # Same numbers as `data targets` wrote for this sample.
    for path, folder in ((raw, "disp_raw"), (post, "disp_post")):
        expected = io.read_png16(synth_dir / folder / "000000_10.png")
        assert np.array_equal(io.read_png16(path), expected)
    result = runner.invoke(
        stereo_command, [str(left), str(right), "-o", str(raw), "--max-disp", "20"]
    )
    assert result.exit_code == 2 and "multiple of 16" in result.output
    small = tmp_path / "small.png"
    Image.fromarray(np.zeros((10, 20, 3), dtype=np.uint8)).save(small)
    result = runner.invoke(stereo_command, [str(left), str(small), "-o", str(raw)])
    assert result.exit_code == 2 and str(small) in result.output and "differ" in result.output


def test_help_explains_every_option() -> None:
    runner = CliRunner()
    for command, args in (
        (data_group, ["synth", "--help"]),
        (data_group, ["targets", "--help"]),
        (data_group, ["stats", "--help"]),
        (stereo_command, ["--help"]),
    ):
        text = runner.invoke(command, args).output
        options = [line.split()[0] for line in text.splitlines() if line.strip().startswith("-")]
        assert options, text
        for line in text.splitlines():
            if line.strip().startswith("--") and not line.strip().startswith("--help"):
                assert len(line.split()) > 2, f"undocumented option: {line}"


def test_cli_module_imports_nothing_heavy() -> None:
    code = (
        "import sys; import spdnn_compiler.runtime.data.cli; "
        "print(sorted(m for m in ('numpy', 'torch', 'cv2', 'skimage') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_unwritable_output_is_a_data_error(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    args = ["synth", "--out", str(blocker / "ds"), "--count", "1", "--size", "32x96"]
    result = CliRunner().invoke(data_group, args)
    assert result.exit_code == 2 and str(blocker) in result.output


def test_installed_spdnnc_runs_the_data_commands(tmp_path: Path) -> None:
    exe = Path(sys.executable).parent / "spdnnc"
    if not exe.exists():
        pytest.skip("spdnnc is not installed next to this interpreter")
    out = tmp_path / "ds"
    args = ["data", "synth", "--out", str(out), "--count", "2", "--size", "32x96", "--jobs", "1"]
    done = subprocess.run([str(exe), *args], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert (out / "image_3" / "000001_10.png").exists()
    left = out / "image_2" / "000000_10.png"
    missing = tmp_path / "nope.png"
    done = subprocess.run(
        [str(exe), "stereo", str(left), str(missing), "-o", str(tmp_path / "d.png")],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 2
    assert f"{missing}: file not found" in done.stderr and "Traceback" not in done.stderr
