"""spdnnc predict as users run it: folders, globs, videos, --fit, colour maps, untrained weights,
non-finite outputs, bounded time on large images; eval reading predict's output as it is."""

from __future__ import annotations

import json
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from spdnn_compiler.cli import main
from spdnn_compiler.errors import ModelError
from spdnn_compiler.runtime.data.colour import colour_depth, depth_range, lut
from spdnn_compiler.runtime.data.io import read_png16
from spdnn_compiler.runtime.infer import predict
from spdnn_compiler.runtime.infer.engines.base import Engine
from spdnn_compiler.runtime.infer.engines.factory import make_engine
from spdnn_compiler.runtime.model.load import load_for_inference


def _run(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(main, list(args))
    assert "Traceback" not in result.output
    return result.exit_code, result.output


def _photo(path: Path, shape: tuple[int, ...], seed: int = 0) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    cv2.imwrite(str(path), (rng.random(shape) * 255).astype(np.uint8))
    return path


def test_folders_globs_and_a_video(tiny_run: Path, tmp_path: Path) -> None:
    photos = tmp_path / "photos"
    _photo(photos / "a.png", (40, 120))
    _photo(photos / "b.jpg", (64, 192, 3), seed=1)  # colour
    _photo(photos / "trip" / "c.png", (32, 96), seed=2)
    _photo(tmp_path / "shots" / "s1.png", (32, 96), seed=3)
    _photo(tmp_path / "shots" / "s2.png", (32, 96), seed=4)
    (tmp_path / "shots" / "notes.txt").write_text("not an image")
    clip = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(clip), cv2.VideoWriter.fourcc(*"MJPG"), 5, (96, 48))
    for i in range(4):
        writer.write(np.full((48, 96, 3), 40 * i + 20, np.uint8))
    writer.release()
    out = tmp_path / "out"
    code, text = _run(
        "predict", str(tiny_run / "last.pt"), str(photos), str(tmp_path / "shots" / "s*.png"),
        str(clip), "-o", str(out), "--recursive", "--frames", "--engine", "torch",
    )  # fmt: skip
    assert code == 0, text
    for name in ("a", "b", "trip/c", "s1", "s2"):
        assert read_png16(out / f"{name}_depth.png").min() > 0
        assert (out / f"{name}_color.png").is_file()
    assert read_png16(out / "b_depth.png").shape == (64, 192)
    frames = sorted((out / "clip_frames").iterdir())
    assert [f.name for f in frames] == [f"{i:06d}_depth.png" for i in range(4)]
    assert read_png16(frames[0]).shape == (48, 96)
    video = cv2.VideoCapture(str(out / "clip_depth.mp4"))
    assert int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == 4
    ok, frame = video.read()
    assert ok and frame.shape == (48, 96 + predict.BAR_WIDTH, 3)
    # Without --recursive the subfolder is not searched.
    code, text = _run("predict", str(tiny_run / "last.pt"), str(photos / "trip"), str(photos),
                      "-o", str(tmp_path / "o2"), "--engine", "torch")  # fmt: skip
    assert code == 0 and not (tmp_path / "o2" / "trip").exists()
    assert (tmp_path / "o2" / "c_depth.png").is_file()


def test_bad_inputs_fail_before_the_model_loads(tiny_run: Path, tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    cases = {
        str(tmp_path / "empty"): "no images or videos in the folder",
        str(tmp_path / "none*.png"): "no file matches the pattern",
        str(tmp_path / "missing.png"): "file not found",
    }
    for argument, message in cases.items():
        code, text = _run("predict", str(tiny_run / "last.pt"), argument, "-o", str(tmp_path))
        assert code == 2 and message in text, text
    _photo(tmp_path / "x" / "a.png", (32, 96))
    _photo(tmp_path / "y" / "a.png", (32, 96))
    code, text = _run("predict", str(tiny_run / "last.pt"), str(tmp_path / "x" / "a.png"),
                      str(tmp_path / "y" / "a.png"), "-o", str(tmp_path / "o"))  # fmt: skip
    assert code == 2 and "the same output name 'a'" in text
    code, text = _run("predict", str(tiny_run / "last.pt"), str(tmp_path / "x"), "-o",
                      str(tmp_path / "o"), "--cmap", "nonsense")  # fmt: skip
    assert code == 2 and "unknown colour map 'nonsense'" in text


def test_a_model_without_trained_weights_is_refused(tiny_spec: Path, tmp_path: Path) -> None:
    image = _photo(tmp_path / "a.png", (32, 96))
    code, text = _run("predict", str(tiny_spec), str(image), "-o", str(tmp_path / "o"))
    assert code == 2 and "has no trained weights" in text and "--random-weights" in text
    assert not (tmp_path / "o").exists()
    code, text = _run("predict", str(tiny_spec), str(image), "-o", str(tmp_path / "o"),
                      "--random-weights", "--engine", "torch")  # fmt: skip
    assert code == 0 and (tmp_path / "o" / "a_depth.png").is_file()


def test_a_checkpoint_is_recognised_by_content(tiny_run: Path, tmp_path: Path) -> None:
    renamed = tmp_path / "best.ckpt"
    renamed.write_bytes((tiny_run / "last.pt").read_bytes())
    image = _photo(tmp_path / "a.png", (32, 96))
    code, text = _run("predict", str(renamed), str(image), "-o", str(tmp_path / "o"),
                      "--engine", "torch")  # fmt: skip
    assert code == 0, text


def test_eval_reads_predicts_output_as_it_is(
    tiny_run: Path, train_data: Path, tmp_path: Path
) -> None:
    preds = tmp_path / "preds"
    code, text = _run("predict", str(tiny_run / "last.pt"), str(train_data / "image_2"), "-o",
                      str(preds), "--engine", "torch", "--fit", "stretch")  # fmt: skip
    assert code == 0, text
    report = tmp_path / "m.json"
    code, text = _run("eval", "--pred", str(preds), "--gt-dir", str(train_data / "depth"),
                      "--json", str(report))  # fmt: skip
    assert code == 0, text
    body = json.loads(report.read_text())
    names = sorted(p.name for p in (train_data / "depth").glob("*.png"))
    assert body["images"] == len(names) == 12 and body["missing_predictions"] == []
    assert sorted(body["per_image"]) == names  # NAME_depth.png answered NAME.png
    assert 0 < body["metrics"]["abs_rel"] < 10


def test_fit_crop_and_pad_keep_the_geometry(tiny_run: Path, tmp_path: Path) -> None:
    image = _photo(tmp_path / "sq.png", (90, 90))  # square; the model is 32x96 (3:1)
    for fit, shape in (("crop", (30, 90)), ("pad", (90, 90)), ("stretch", (90, 90))):
        out = tmp_path / fit
        code, text = _run("predict", str(tiny_run / "last.pt"), str(image), "-o", str(out),
                          "--fit", fit, "--engine", "torch")  # fmt: skip
        assert code == 0, text
        assert read_png16(out / "sq_depth.png").shape == shape
        assert ("were stretched" in text) == (fit == "stretch")


def test_fit_geometry_by_hand() -> None:
    gray = np.zeros((100, 400), np.float32)
    cropped, geometry = predict.fit_image(gray, (50, 100), "crop")  # 2:1 from 4:1
    assert cropped.shape == (100, 200) and geometry.region == (0, 100, 100, 300)
    padded, geometry = predict.fit_image(gray, (50, 100), "pad")
    assert padded.shape == (200, 400) and geometry.pad == (50, 50, 0, 0)
    pred = np.arange(50 * 100, dtype=np.float32).reshape(50, 100)
    assert predict.unpad(pred, geometry, padded.shape).shape == (26, 100)  # rows 12..38
    assert predict.aspect_differs((100, 400), (50, 100)) and not predict.aspect_differs(
        (100, 210), (50, 100)
    )


def test_colour_ranges_and_maps() -> None:
    indoor = np.linspace(2.0, 5.0, 200, dtype=np.float32).reshape(10, 20)
    near, far = depth_range(indoor, "auto")
    assert near == pytest.approx(np.percentile(indoor, 5)) and far == pytest.approx(
        np.percentile(indoor, 95)
    )
    fixed = colour_depth(indoor, "jet", depth_range(indoor, "fixed"))
    auto = colour_depth(indoor, "jet", (near, far))
    assert fixed[..., 2].max() < 60  # 2-5 m on a 0-80 m scale: no blue at all
    assert auto[0, 0, 0] > 100 and auto[-1, -1, 2] > 100  # near end red, far end blue
    magma = colour_depth(indoor, "magma", (near, far))
    assert magma[0, 0].sum() > magma[-1, -1].sum()  # magma: bright near
    assert tuple(colour_depth(np.zeros((1, 1), np.float32))[0, 0]) == (128, 128, 128)
    assert lut("jet").shape == (256, 3)


class _Broken(Engine):
    name = "broken"

    def run(self, x: np.ndarray) -> np.ndarray:
        return np.full((x.shape[0], 1, *x.shape[2:]), np.nan, np.float32)


def test_a_non_finite_output_is_a_clear_error(tmp_path: Path) -> None:
    image = _photo(tmp_path / "a.png", (32, 96))
    predictor = predict.Predictor(_Broken("fp32", 1), (32, 96), 1)
    with pytest.raises(ModelError, match="non-finite value"):
        predict.predict_image(predictor, image, None, tmp_path / "a")
    assert not (tmp_path / "a_depth.png").exists()


def test_bilateral_upsampling_is_bounded_on_a_2_megapixel_image(
    tiny_spec: Path, tmp_path: Path
) -> None:
    assert predict.diameter(1.0) == 3 and predict.diameter(50.0) == predict.MAX_DIAMETER
    loaded = load_for_inference([str(tiny_spec)])
    engine = make_engine(loaded.model, 1, loaded.size, "torch", "fp32", "cpu", 1)
    predictor = predict.Predictor(engine, loaded.size, 1, predict.PredictOptions(colour=False))
    seconds = {}
    for name, shape in (("small", (600, 850)), ("big", (1200, 1700))):  # 0.5 and 2 MP
        image = _photo(tmp_path / f"{name}.png", shape)
        start = time.process_time()
        predict.predict_image(predictor, image, None, tmp_path / name)
        seconds[name] = time.process_time() - start
    assert read_png16(tmp_path / "big_depth.png").shape == (1200, 1700)
    assert seconds["big"] < 10.0  # uncapped (diameter 107 at 53x) this took ~50 s
    assert seconds["big"] < 8 * seconds["small"] + 0.5  # linear: ~4x the pixels, ~4x the time
