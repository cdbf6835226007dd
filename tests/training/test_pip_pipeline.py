"""The shipped models work from a plain wheel: no make, no editable install, no checkout.

A wheel is built from a copy of the package's sources (so the build leaves nothing in the
checkout) and installed with ``--no-deps`` into a fresh venv. The heavy dependencies (torch,
OpenCV) come from the project venv's site-packages through ``PYTHONPATH``, which holds no
``spdnn_compiler`` of its own (that is an editable install, activated by a ``.pth`` file that
``PYTHONPATH`` entries never run). The commands run from another folder, so the package, and the
weights inside it, can only come from the new venv.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import numpy as np
import pytest
from helpers import ROOT
from PIL import Image

from spdnn_compiler.errors import ModelError
from spdnn_compiler.runtime.model.load import load_for_inference
from spdnn_compiler.runtime.model.shipped import shipped_path, weights_dir

needs_shipped = pytest.mark.skipif(
    shipped_path("paper-gray") is None, reason="weights/paper-gray.pt not present"
)


def _run(args: list[str], cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        args, cwd=cwd, env=env, capture_output=True, text=True, timeout=300, check=False
    )


def _sources(tmp: Path) -> Path:
    """A copy of what a wheel is built from: pyproject, README, the package (the weights link
    followed into a real folder, as a source archive would carry it)."""
    src = tmp / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    shutil.copytree(ROOT / "spdnn_compiler", src / "spdnn_compiler", ignore=ignore)
    return src


def _photo(path: Path) -> None:
    """A small road-like JPEG: bright sky over a darker ground, with noise."""
    rng = np.random.default_rng(0)
    rows = np.linspace(220, 60, 120)[:, None] * np.ones((1, 400))
    pixels = np.clip(rows + rng.normal(0, 8, rows.shape), 0, 255).astype(np.uint8)
    Image.fromarray(np.stack([pixels] * 3, axis=-1)).save(path, quality=90)


@needs_shipped
def test_a_wheel_in_a_fresh_venv_lists_and_runs_the_shipped_model(tmp_path: Path) -> None:
    wheels = tmp_path / "wheels"
    build = [sys.executable, "-m", "pip", "wheel", str(_sources(tmp_path)), "--no-deps"]
    built = _run(
        [*build, "--no-build-isolation", "-q", "-w", str(wheels)], tmp_path, {**os.environ}
    )
    assert built.returncode == 0, built.stderr[-2000:]
    (wheel,) = wheels.glob("*.whl")
    venv = tmp_path / "venv"
    made = _run(
        [sys.executable, "-m", "venv", "--without-pip", str(venv)], tmp_path, {**os.environ}
    )
    assert made.returncode == 0, made.stderr
    python = venv / "bin" / "python"
    pip = [sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "-q"]
    installed = _run([*pip, str(wheel)], tmp_path, {**os.environ})
    assert installed.returncode == 0, installed.stderr[-2000:]

    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("SPDNNC_WEIGHTS", "PYTHONPATH")}
    env["PYTHONPATH"] = sysconfig.get_paths()["purelib"]  # torch & co., no spdnn_compiler
    probe = (
        "import spdnn_compiler; from spdnn_compiler.runtime.model.shipped import weights_dir; "
        "print(spdnn_compiler.__file__); print(weights_dir())"
    )
    where = _run([str(python), "-c", probe], work, env)
    assert where.returncode == 0, where.stderr
    package, folder = where.stdout.split()
    site = venv / "lib"
    assert Path(package).is_relative_to(site) and Path(folder).is_relative_to(site)
    assert (Path(folder) / "paper-gray.pt").is_file()

    spdnnc = str(venv / "bin" / "spdnnc")
    listing = _run([spdnnc, "weights"], work, env)
    assert listing.returncode == 0, listing.stderr
    assert "paper-gray:" in listing.stdout and "paper-gray-seg:" in listing.stdout
    _photo(work / "photo.jpg")
    predicted = _run([spdnnc, "predict", "paper-gray", "photo.jpg", "-o", "out"], work, env)
    assert predicted.returncode == 0, predicted.stderr[-2000:]
    depth = np.asarray(Image.open(work / "out" / "photo_depth.png"))
    assert depth.shape == (120, 400) and depth.dtype == np.uint16
    assert depth.min() > 0  # every pixel a depth (metres x 256)
    if "paper-segmenter:" not in listing.stdout:
        return  # no segmenter shipped: paper-gray-seg then needs --seg (test_seg_pipeline)
    both = _run([spdnnc, "predict", "paper-gray-seg", "photo.jpg", "-o", "seg"], work, env)
    assert both.returncode == 0, both.stderr[-2000:]
    assert "segmenting with paper-segmenter first" in both.stderr
    assert np.asarray(Image.open(work / "seg" / "photo_depth.png")).shape == (120, 400)


def test_the_weights_env_variable_names_another_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("SPDNNC_WEIGHTS", str(tmp_path))
    assert weights_dir() == tmp_path
    monkeypatch.delenv("SPDNNC_WEIGHTS")
    assert (weights_dir() / "paper-gray.json").is_file() or shipped_path("paper-gray") is None


@needs_shipped
def test_an_unknown_name_says_which_model_was_meant(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)  # no file of that name beside it
    with pytest.raises(ModelError) as caught:
        load_for_inference(["paper-grey"])
    expected = "unknown model 'paper-grey'; did you mean paper-gray? (`spdnnc weights` lists them)"
    assert str(caught.value.message) == expected
    with pytest.raises(ModelError) as far:
        load_for_inference(["zzzz"])
    assert far.value.message == "unknown model 'zzzz' (`spdnnc weights` lists them)"
