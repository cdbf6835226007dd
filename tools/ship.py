"""Ship a trained run as a named model: weights/NAME.pt, its record NAME.json and card NAME.md.

    .venv/bin/python tools/ship.py paper-gray --run build/weights/paper-gray --data build/wdata2
    .venv/bin/python tools/ship.py paper-segmenter --run build/weights/paper-segmenter \
        --data build/wseg4 [--out DIR]   # a segmentation run: tools/ship_segmenter.py

A depth run:

1. ``RUN/best.pt`` without its optimizer and RNG state becomes ``weights/NAME.pt``.
2. On the data folder's test split (exact truth, and the LIDAR-like truth): the model, the
   constant, row-mean and per-pixel mean priors of the training targets, and SGBM itself.
3. Photometric invariance (brightness x0.6/x1.4, gamma 0.7/1.4) and the brightness shortcut:
   the depth-brightness correlation of the data, and the partial correlation (given the row)
   of the predicted depth with brightness on scikit-image's photos.
4. A check set: CHECK_COUNT scenes rendered with CHECK_SEED at this commit, the model's metrics
   on them recorded, so tests/training/test_shipped.py can regenerate them and compare.
5. ``NAME.json`` (all of the above, the commands that made it) and ``NAME.md`` (the card).

A segmentation run (its config's task) is scored on the data's test split against the majority
class and the per-pixel class prior instead (:mod:`ship_segmenter`). ``--out`` writes into
another folder than ``weights/``.
"""

from __future__ import annotations

import argparse
import dataclasses
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import model_card
import numpy as np
import ship_segmenter
import torch
from ship_provenance import (
    Origin,
    commands,
    data_commit,
    head,
    init_record,
    origin,
    train_command,
)

from spdnn_compiler.runtime.data.camera import MAX_DEPTH
from spdnn_compiler.runtime.data.choices import Labels
from spdnn_compiler.runtime.data.colour import colour_depth
from spdnn_compiler.runtime.data.inputs import Inputs, model_input
from spdnn_compiler.runtime.data.io import encode_png
from spdnn_compiler.runtime.infer.evaluate import evaluate_model
from spdnn_compiler.runtime.infer.photometric import (
    OUTDOOR,
    brightness_shortcut,
    photometric_invariance,
    sample_photos,
)
from spdnn_compiler.runtime.model import checkpoint
from spdnn_compiler.runtime.model.checkpoint import Checkpoint
from spdnn_compiler.runtime.model.config import Task
from spdnn_compiler.runtime.model.load import Loaded, load_for_inference
from spdnn_compiler.runtime.model.records import EpochRow, RunRecord
from spdnn_compiler.runtime.model.shiprecord import (
    AnyRecord,
    CheckSet,
    Metrics,
    PhotoShortcut,
    Previous,
    SegmenterRecord,
    ShippedData,
    ShippedRecord,
    read_record,
)
from spdnn_compiler.runtime.study.baselines import (
    class_pixel_baselines,
    prior_baselines,
    stereo_baselines,
)
from spdnn_compiler.runtime.train.labels import overlay_source

ROOT = Path(__file__).resolve().parents[1]
CHECK_COUNT, CHECK_SEED = 24, 99
HISTORY = {"epoch", "train_loss", "val_loss", "val_psnr"}  # the record's columns of each epoch


def check_set(folder: Path) -> Path:
    """The CHECK_COUNT scenes of CHECK_SEED with their targets (rendered if missing)."""
    if not (folder / "disp_post").is_dir():
        cli = [sys.executable, "-m", "spdnn_compiler", "data"]
        # Version 2 (seed + i streams): the check metrics in weights/*.json were made with it.
        subprocess.run(
            [
                *cli,
                "synth",
                "--out",
                str(folder),
                "--count",
                str(CHECK_COUNT),
                "--seed",
                str(CHECK_SEED),
                "--synth-version",
                "2",
            ],
            check=True,
            capture_output=True,
        )
        subprocess.run([*cli, "targets", str(folder)], check=True, capture_output=True)
    return folder


def check_metrics(loaded: Loaded, folder: Path) -> dict[str, Metrics]:
    """The model's mean metrics on every split of the check set (exact truth); a segmenter's
    scores."""
    if _segmenter(loaded.checkpoint):
        return ship_segmenter.check_scores(loaded, folder)
    out = {}
    for split in ("train", "val", "test"):
        result = evaluate_model(
            loaded.model, str(folder), inputs=loaded.inputs.value, size=loaded.size, split=split
        )
        out[split] = result.metrics
    return out


def _predict(loaded: Loaded) -> Any:
    def predict(gray: np.ndarray) -> np.ndarray:
        x = torch.from_numpy(model_input(gray, None, loaded.size)[None])
        with torch.inference_mode():
            depth = loaded.model(x)[0, 0].float().numpy() * MAX_DEPTH
        import cv2

        return cv2.resize(depth, (gray.shape[1], gray.shape[0]), interpolation=cv2.INTER_LINEAR)

    return predict


def example(loaded: Loaded, data: str, out: Path) -> None:
    """input | prediction | truth of the first test image, as a PNG."""
    from spdnn_compiler.runtime.data.dataset import DepthDataset

    batch = DepthDataset(data, "test", loaded.inputs.value, "post", loaded.size).batch([0])
    with torch.inference_mode():
        pred = loaded.model(batch["input"])[0, 0].float().numpy() * MAX_DEPTH
    gray = (batch["input"][0, 0].numpy() * 255).astype(np.uint8)
    panels = [np.stack([gray] * 3, -1), colour_depth(pred), colour_depth(batch["depth"][0, 0])]
    out.write_bytes(encode_png(np.concatenate(panels, axis=0)))


def evaluate(loaded: Loaded, data: str) -> tuple[dict[str, Metrics], dict[str, Metrics], Metrics]:
    """Test metrics of the model and of every baseline, against exact and LIDAR-like truth, and
    the model's with eval --flip-average (exact truth)."""
    test: dict[str, Metrics] = {}
    lidar: dict[str, Metrics] = {}
    for truth, table in (("exact", test), ("lidar", lidar)):
        result = evaluate_model(
            loaded.model, data, inputs=loaded.inputs.value, size=loaded.size, truth=truth
        )
        table["model"] = result.metrics
    flip = evaluate_model(
        loaded.model, data, inputs=loaded.inputs.value, size=loaded.size, flip_average=True
    )
    methods = {**prior_baselines(data, loaded.size), **stereo_baselines(data, loaded.size)}
    if loaded.inputs is Inputs.GRAY_SEG:  # the prior that sees the labels the model sees
        methods |= class_pixel_baselines({labels_kind(data): data}, data, loaded.size)
    for method in methods.values():
        test[method.label] = method.mean("exact")
        lidar[method.label] = method.mean("lidar")
    return test, lidar, flip.metrics


def shortcut_data(loaded: Loaded, data: str) -> tuple[dict[str, float], dict[str, PhotoShortcut]]:
    """Photometric invariance (test PSNR by input change) and the brightness shortcut on
    photos (gray-input models only: photos carry no class-id map)."""
    gray = loaded.channels == 1
    shortcut = brightness_shortcut(_predict(loaded), sample_photos()) if gray else {}
    photos = {
        k: PhotoShortcut(pearson=p, partial_given_row=q, outdoor=k in OUTDOOR)
        for k, (p, q) in shortcut.items()
    }
    return photometric(loaded, data), photos


def photometric(loaded: Loaded, data: str) -> dict[str, float]:
    """Test PSNR by input change (brightness, gamma)."""
    invariance = photometric_invariance(loaded.model, data, loaded.inputs.value, loaded.size)
    return {k: v for k, m in invariance.items() if (v := m["psnr"]) is not None}


def labels_kind(data: str) -> Labels:
    """Whose class ids a gray+seg model reads from ``data``: a labels overlay's segmenter's
    (predicted), or the renderer's (exact)."""
    return "exact" if overlay_source(Path(data)) is None else "predicted"


def data_summary(data: str, size: Any, inputs: Inputs) -> ShippedData:
    """The data folder's split sizes and its depth-brightness correlation (test split)."""
    from spdnn_compiler.runtime.data.dataset import DepthDataset
    from spdnn_compiler.runtime.data.stats import depth_brightness_correlation

    test = DepthDataset(data, "test", "gray", "post", size)
    arrays = test.batch(range(len(test)))
    pearson, partial = depth_brightness_correlation(
        arrays["depth"][:, 0].numpy(), arrays["input"][:, 0].numpy(), arrays["valid"][:, 0].numpy()
    )
    return ShippedData(
        folder=data,
        train=len(test.source.names("train")),
        val=len(test.source.names("val")),
        test=len(test),
        depth_brightness_pearson=pearson,
        depth_brightness_partial_given_row=partial,
        labels=labels_kind(data) if inputs is Inputs.GRAY_SEG else None,
    )


def record(
    name: str,
    run: Path,
    data: str,
    loaded: Loaded,
    ckpt: Any,
    previous: Previous | None,
    began: Origin,
) -> ShippedRecord:
    """Everything the card says, as the typed record."""
    cfg = ckpt.config
    config = RunRecord.read(run)
    start = began.start  # the checkpoint --init named, read before shipping
    last = checkpoint.load(run / "last.pt")  # the whole run (best.pt stops at the best epoch)
    rows = last.history
    photometric, photos = shortcut_data(loaded, data)
    test, lidar, flip = evaluate(loaded, data)
    with tempfile.TemporaryDirectory() as tmp:
        check = check_metrics(loaded, check_set(Path(tmp) / "check"))
    return ShippedRecord(
        name=name,
        input=cfg.input,
        target=cfg.target,
        **ship_segmenter.run_fields(ckpt, last, config),
        data=data_summary(data, loaded.size, loaded.inputs),
        test=test,
        test_lidar=lidar,
        test_flip_average=flip,
        photometric=photometric,
        photos=photos,
        check=CheckSet(count=CHECK_COUNT, seed=CHECK_SEED, metrics=check),
        history=[EpochRow.model_validate(r.model_dump(include=HISTORY)) for r in rows],
        commands=commands(config, data, start, began.base),
        init=init_record(config, start),
        data_commit=data_commit(data),
        commit=head(),
        previous=previous,
    )


def previous_on(old: ShippedRecord, model: Loaded | None, data: str) -> Previous:
    """The replaced model's headline figures; with its weights (``model``, loaded when its
    record's figures are on another data folder), measured again on ``data``'s test split
    (exact truth, photometric invariance)."""
    previous = old.replaced()
    if model is None:
        return previous
    test = evaluate_model(model.model, data, inputs=model.inputs.value, size=model.size)
    return previous.model_copy(
        update={"test": test.metrics, "photometric": photometric(model, data), "data": data}
    )


def _segmenter(ckpt: Checkpoint | None) -> bool:
    """Whether a checkpoint is a segmentation run's."""
    return ckpt is not None and ckpt.config.task is Task.SEGMENTATION


def ship_segmenter_run(
    name: str, run: Path, data: str, loaded: Loaded, old: AnyRecord | None
) -> SegmenterRecord:
    """A segmentation run's record (:mod:`ship_segmenter`), with what any run's has."""
    assert loaded.checkpoint is not None
    with tempfile.TemporaryDirectory() as tmp:
        check = check_metrics(loaded, check_set(Path(tmp) / "check"))
    made = ship_segmenter.Made(
        commit=head(),
        data_commit=data_commit(data),
        train=train_command(RunRecord.read(run).config, data),
        check=CheckSet(count=CHECK_COUNT, seed=CHECK_SEED, metrics=check),
    )
    previous = old.replaced() if isinstance(old, SegmenterRecord) else None
    return ship_segmenter.record(name, run, data, loaded, loaded.checkpoint, made, previous)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("name")
    parser.add_argument("--run", type=Path, required=True)
    parser.add_argument("--data", required=True)
    parser.add_argument("--out", type=Path, default=ROOT / "weights", help="default: weights/")
    args = parser.parse_args(argv)
    ckpt = checkpoint.load(args.run / "best.pt")
    target = args.out / f"{args.name}.pt"
    record_path = target.with_suffix(".json")
    old = read_record(record_path) if record_path.is_file() else None  # the model it replaces
    began = origin(RunRecord.read(args.run).config)  # before the new model is written
    replaced = old if isinstance(old, ShippedRecord) else None
    # The old weights, to evaluate again on this model's data when it was tested on other data.
    again = replaced is not None and replaced.data.folder != args.data and target.is_file()
    old_model = load_for_inference([str(target)]) if again else None
    target.parent.mkdir(parents=True, exist_ok=True)
    checkpoint.save(target, dataclasses.replace(ckpt, optimizer=None, rng=None))
    loaded = load_for_inference([str(target)])
    picture = target.with_name(f"{args.name}-example.png")
    body: ShippedRecord | SegmenterRecord
    if _segmenter(ckpt):
        body = ship_segmenter_run(args.name, args.run, args.data, loaded, old)
        ship_segmenter.example(loaded, args.data, picture)
    else:
        previous = None if replaced is None else previous_on(replaced, old_model, args.data)
        body = record(args.name, args.run, args.data, loaded, ckpt, previous, began)
        example(loaded, args.data, picture)
    record_path.write_text(body.text())
    model_card.write_card(args.out, args.name)
    print(f"wrote {target} and its record and card")


if __name__ == "__main__":
    main()
