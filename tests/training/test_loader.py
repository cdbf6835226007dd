"""spdnn_compiler.load / predict: a shipped model by name to metres, as docs/api.md shows it.

The reference is the model called by hand on the one input rule's tensor, its output scaled to
metres and resized by OpenCV (predict's bilinear upsampling, computed independently here).
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from helpers import ROOT
from PIL import Image

import spdnn_compiler
from spdnn_compiler.errors import DataError, ModelError
from spdnn_compiler.runtime.data.inputs import model_input
from spdnn_compiler.runtime.infer.hub import InputSpec
from spdnn_compiler.runtime.model.shipped import shipped_path

pytestmark = pytest.mark.skipif(
    shipped_path("paper-gray") is None, reason="weights/paper-gray.pt not present"
)


def _photo(path: Path) -> np.ndarray:
    """A 90x300 RGB picture written to ``path``; its pixels (H,W,3) uint8."""
    rng = np.random.default_rng(1)
    rows = np.linspace(230, 40, 90)[:, None, None] * np.ones((1, 300, 3))
    pixels = np.clip(rows + rng.normal(0, 10, rows.shape), 0, 255).astype(np.uint8)
    Image.fromarray(pixels).save(path)
    return pixels


@pytest.fixture(scope="module")
def model() -> torch.nn.Module:
    return spdnn_compiler.load("paper-gray")


def test_the_docs_example_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    text = (ROOT / "docs" / "api.md").read_text(encoding="utf-8")
    section = text.split("## Trained depth models", 1)[1]
    (code,) = re.findall(r"```python\n(.*?)```", section, re.S)[:1]
    assert len(code.strip().splitlines()) == 5
    Image.fromarray(_photo(tmp_path / "p.png")).save(tmp_path / "photo.jpg", quality=95)
    monkeypatch.chdir(tmp_path)
    scope: dict[str, object] = {}
    exec(compile(code, "docs/api.md", "exec"), scope)  # noqa: S102 - the documented example
    depth = scope["depth"]
    assert isinstance(depth, np.ndarray) and depth.shape == (90, 300)
    assert depth.dtype == np.float32 and 0 < depth.min() <= depth.max() <= 80
    net = scope["model"]
    assert isinstance(net, torch.nn.Module) and not net.training


def test_predict_matches_the_model_called_by_hand(tmp_path: Path, model: torch.nn.Module) -> None:
    spec = model.input_spec
    assert isinstance(spec, InputSpec) and (spec.channels, spec.inputs) == (1, "gray")
    pixels = _photo(tmp_path / "p.png")
    gray = cv2.cvtColor(pixels, cv2.COLOR_RGB2GRAY).astype(np.float32) / 255
    x = torch.from_numpy(model_input(gray, None, (spec.height, spec.width))[None])
    with torch.no_grad():
        out = model(x)[0, 0].clamp(0, 1).numpy() * spec.max_depth
    reference = cv2.resize(out, (300, 90), interpolation=cv2.INTER_LINEAR)
    for image in (
        tmp_path / "p.png",
        str(tmp_path / "p.png"),
        pixels,
        Image.open(tmp_path / "p.png"),
    ):
        depth = spdnn_compiler.predict(model, image, upsample="bilinear")
        np.testing.assert_allclose(depth, np.clip(reference, 1 / 256, 80), atol=2e-3)
    gray16 = (gray * 65535).round().astype(np.uint16)
    np.testing.assert_allclose(
        spdnn_compiler.predict(model, gray16, upsample="bilinear"), reference, atol=2e-2
    )
    sharp = spdnn_compiler.predict(model, pixels)  # bilateral: the default, also metres
    assert sharp.shape == (90, 300) and abs(float(sharp.mean() - reference.mean())) < 1.0


def test_bad_arguments_are_the_products_errors(model: torch.nn.Module) -> None:
    with pytest.raises(ModelError, match="did you mean paper-gray"):
        spdnn_compiler.load("paper-grey")
    with pytest.raises(DataError, match="no seg="):
        spdnn_compiler.predict(model, np.zeros((20, 40), np.uint8), seg=np.zeros((20, 40)))
    with pytest.raises(DataError, match=r"\(H,W\) gray"):
        spdnn_compiler.predict(model, np.zeros((2, 20, 40), np.uint8))
    with pytest.raises(ModelError, match="no input_spec"):
        spdnn_compiler.predict(torch.nn.Identity(), np.zeros((20, 40), np.uint8))


def test_importing_the_package_loads_no_torch() -> None:
    probe = (
        "import sys, spdnn_compiler; assert callable(spdnn_compiler.load); "
        "print('torch' in sys.modules, 'numpy' in sys.modules)"
    )
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert run.stdout.split() == ["False", "False"]


def test_float64_rgb_and_gray_arrays_are_read_as_gray() -> None:
    """A float64 RGB array (cvtColor takes float32 only) and a float64 gray one give float32
    gray in [0, 1], the RGB one the luma of its channels."""
    from spdnn_compiler.runtime.infer.hub import gray_of

    rgb = np.zeros((6, 8, 3), np.float64)
    rgb[..., 0], rgb[..., 1], rgb[..., 2] = 0.2, 0.6, 1.0
    gray = gray_of(rgb)
    assert gray.dtype == np.float32 and gray.shape == (6, 8)
    assert np.allclose(gray, 0.299 * 0.2 + 0.587 * 0.6 + 0.114 * 1.0, atol=1e-6)
    assert np.allclose(gray_of(np.full((6, 8), 0.25)), 0.25)
