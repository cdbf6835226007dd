"""spdnnc stereo --colour: a colour-coded disparity beside the 16-bit map (one colour map)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from click.testing import CliRunner

from spdnn_compiler.cli import main
from spdnn_compiler.runtime.data.colour import BAR_WIDTH, INVALID_RGB, colour_disparity
from spdnn_compiler.runtime.data.io import read_png16


def test_stereo_colour_writes_the_coded_map(synth_dir: Path, tmp_path: Path) -> None:
    left = sorted((synth_dir / "image_2").glob("*.png"))[0]
    right = synth_dir / "image_3" / left.name
    out = tmp_path / "disp.png"
    result = CliRunner().invoke(main, ["stereo", str(left), str(right), "-o", str(out), "--colour"])
    assert result.exit_code == 0, result.output
    disparity = read_png16(out)
    bgr = cv2.imread(str(tmp_path / "disp_color.png"))
    assert bgr is not None
    rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    assert rgb.shape == (disparity.shape[0], disparity.shape[1] + BAR_WIDTH, 3)
    invalid = disparity == 0
    assert invalid.any() and (rgb[:, : disparity.shape[1]][invalid] == INVALID_RGB).all()


def test_colour_disparity_is_red_near() -> None:
    disparity = np.array([[60.0, 2.0, 0.0]], np.float32).repeat(12, axis=0)
    rgb = colour_disparity(disparity, 64)
    near, far, hole = rgb[5, 0].astype(int), rgb[5, 1].astype(int), rgb[5, 2]
    assert near[0] > near[2] and far[2] > far[0] and tuple(hole) == INVALID_RGB
