"""The one model-input rule (training == prediction), the Inputs and Augment enums."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from spdnn_compiler.errors import DataError
from spdnn_compiler.runtime.data.classes import NUM_CLASSES
from spdnn_compiler.runtime.data.dataset import DepthDataset
from spdnn_compiler.runtime.data.inputs import (
    Augment,
    Inputs,
    model_input,
    read_gray_unit,
    to_unit,
)
from spdnn_compiler.runtime.data.io import read_labels


@pytest.mark.parametrize("size", [(80, 264), (64, 212), (32, 96)])
def test_dataset_and_predict_give_the_same_input(synth_dir: Path, size: tuple[int, int]) -> None:
    from spdnn_compiler.runtime.infer.predict import model_input as predict_input
    from spdnn_compiler.runtime.infer.predict import read_image

    data = DepthDataset(synth_dir, split="train", inputs="gray+seg", size=size)
    item = data[0]
    image = data.source.samples[item["name"]].left
    labels = read_labels(synth_dir / "semantic" / f"{item['name']}.png")
    predicted = predict_input(read_image(image), labels, size)  # (1,C,H,W)
    assert predicted.shape == (1, 2, *size)
    assert np.array_equal(predicted[0].numpy(), item["input"].numpy())


def test_the_rule_is_float_first_then_area(synth_dir: Path) -> None:
    bgr = cv2.imread(str(synth_dir / "image_2" / "000000_10.png"), cv2.IMREAD_COLOR)
    assert bgr is not None
    gray8 = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)  # (64,212) uint8
    expected = cv2.resize(gray8.astype(np.float32) / 255, (264, 80), interpolation=cv2.INTER_AREA)
    out = model_input(gray8, None, (80, 264))
    assert out.shape == (1, 80, 264) and out.dtype == np.float32
    np.testing.assert_allclose(out[0], expected, atol=1e-7)
    # uint8 and the same image already in [0,1] give the very same input
    assert np.array_equal(model_input(gray8.astype(np.float32) / 255, None, (80, 264)), out)
    assert np.array_equal(read_gray_unit(synth_dir / "image_2" / "000000_10.png"), to_unit(gray8))
    # the old dataset rule (resize the uint8, then divide) differs: rounded to 1/255 steps
    old = cv2.resize(gray8, (264, 80), interpolation=cv2.INTER_AREA).astype(np.float32) / 255
    assert 0 < np.abs(old - out[0]).max() < 1 / 255


def test_sixteen_bit_images_and_class_ids(tmp_path: Path) -> None:
    gray16 = (np.arange(40 * 60, dtype=np.uint32).reshape(40, 60) * 27).astype(np.uint16)
    path = tmp_path / "g16.png"
    cv2.imwrite(str(path), gray16)
    unit = read_gray_unit(path)
    np.testing.assert_array_equal(unit, gray16.astype(np.float32) / 65535)
    with pytest.raises(DataError, match="16-bit single-channel"):
        read_gray_unit(path, photo_only=True)  # in a data folder: a depth map, not a photo
    labels = (np.arange(40 * 60).reshape(40, 60) % NUM_CLASSES).astype(np.uint8)
    out = model_input(gray16, labels, (20, 30))
    assert out.shape == (2, 20, 30) and 0 <= out.min() and out.max() <= 1
    near = cv2.resize(labels, (30, 20), interpolation=cv2.INTER_NEAREST)
    np.testing.assert_array_equal(out[1], near.astype(np.float32) / (NUM_CLASSES - 1))
    with pytest.raises(ValueError, match="gray"):
        model_input(np.zeros((4, 4, 3), np.uint8), None, (2, 2))


def test_enums_are_their_strings() -> None:
    assert Inputs("gray").channels == 1 and Inputs("gray+seg").channels == 2
    assert Inputs.GRAY_SEG == "gray+seg" and json.dumps(Inputs.GRAY) == '"gray"'
    assert [a.value for a in Augment] == ["none", "random", "expand", "photometric"]
    assert Augment("expand") is Augment.EXPAND and Augment.NONE == "none"
    with pytest.raises(ValueError, match="inputs must be 'gray' or 'gray\\+seg'"):
        Inputs.parse("rgb")
    with pytest.raises(ValueError, match="augment must be one of none, random, expand"):
        Augment.parse("mixup")


def test_dataset_takes_enums_and_strings(synth_dir: Path) -> None:
    a = DepthDataset(synth_dir, inputs=Inputs.GRAY_SEG, augment=Augment.RANDOM)
    b = DepthDataset(synth_dir, inputs="gray+seg", augment="random")
    assert a.channels == b.channels == 2 and a.inputs == "gray+seg"
    assert np.array_equal(a[1]["input"].numpy(), b[1]["input"].numpy())
