"""Write weights/NAME.md, the model card, from weights/NAME.json (tools/ship.py's record): a
depth model's (:func:`card`) or a segmenter's (:func:`segmenter_card`).

.venv/bin/python tools/model_card.py paper-gray
.venv/bin/python tools/model_card.py --check     # exit 1 if a committed card is not its record's
"""

from __future__ import annotations

import sys
from pathlib import Path

from spdnn_compiler.runtime.data.inputs import Inputs
from spdnn_compiler.runtime.model.shipped import NAME
from spdnn_compiler.runtime.model.shiprecord import (
    AnyRecord,
    Metrics,
    PhotoShortcut,
    SegmenterRecord,
    ShippedRecord,
    read_record,
)

ROOT = Path(__file__).resolve().parents[1]
HIGHER = {"psnr", "snr", "ssim", "uqi", "pcc", "a1", "a2", "a3"}
PAPER = ("psnr", "mse", "rmse", "snr", "mae", "ssim", "uqi", "pcc")
KITTI = ("abs_rel", "sq_rel", "rmse_m", "rmse_log", "a1", "a2", "a3")
LABEL = {"psnr": "PSNR", "mse": "MSE", "rmse": "RMSE", "snr": "SNR", "mae": "MAE",
         "ssim": "SSIM", "uqi": "UQI", "pcc": "PCC", "abs_rel": "Abs Rel", "sq_rel": "Sq Rel",
         "rmse_m": "RMSE (m)", "rmse_log": "RMSE log", "a1": "δ<1.25", "a2": "δ<1.25²",
         "a3": "δ<1.25³"}  # fmt: skip
PRIORS = ("Constant mean", "Row-mean prior", "Mean depth map")
CLASS_PRIOR = "Class-pixel mean"  # a gray+seg model's prior on its own labels: "... (KIND labels)"
SEG_KEYS = ("miou", "pixel_accuracy")  # a segmenter's headline scores
SEG_LABEL = {"miou": "mIoU", "pixel_accuracy": "pixel accuracy"}


def _fmt(value: float | None) -> str:
    return "–" if value is None else f"{value:#.4g}"  # 22.60, not 22.6


def table(
    rows: dict[str, Metrics], keys: tuple[str, ...], label: dict[str, str] = LABEL
) -> list[str]:
    """A Markdown table, the best value of each column in bold (a key not in LABEL: higher is
    better)."""
    lines = ["| | " + " | ".join(label[k] for k in keys) + " |", "|---" * (len(keys) + 1) + "|"]
    best = {}
    for k in keys:
        values = [v[k] for v in rows.values() if v.get(k) is not None]
        higher = k in HIGHER or k not in LABEL
        best[k] = (max if higher else min)(values) if values else None  # type: ignore[type-var]
    for name, metrics in rows.items():
        cells = [
            f"**{_fmt(metrics.get(k))}**"
            if metrics.get(k) == best[k] and metrics.get(k) is not None
            else _fmt(metrics.get(k))
            for k in keys
        ]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def margins(r: ShippedRecord) -> list[str]:
    """The model against the strongest prior, metric by metric."""
    model, test = r.model_test, r.baselines
    lines = ["| metric | model | strongest prior | margin |", "|---|---|---|---|"]
    wins = 0
    for k in PAPER + KITTI:
        named = [p for p in test if p in PRIORS or p.startswith(CLASS_PRIOR)]
        priors = {p: test[p][k] for p in named if test[p].get(k) is not None}
        if model.get(k) is None or not priors:
            continue
        pick = max if k in HIGHER else min
        name = pick(priors, key=lambda p: priors[p])  # type: ignore[arg-type,return-value]
        diff = float(model[k]) - float(priors[name])  # type: ignore[arg-type]
        better = diff > 0 if k in HIGHER else diff < 0
        wins += better
        lines.append(
            f"| {LABEL[k]} | {_fmt(model[k])} | {_fmt(priors[name])} ({name}) | "
            f"{diff:+.4g} {'✓' if better else '✗'} |"
        )
    lines.append("")
    lines.append(f"Better than the strongest prior on {wins} of {len(PAPER + KITTI)} metrics.")
    return lines


def goals(r: ShippedRecord) -> list[str]:
    """The shipped model's goals (issue: ≥ 3 dB and ≥ 0.05 SSIM over the mean map, ...), for the
    single prediction and, where the record has it, with eval --flip-average."""
    mean_map = r.test.get("Mean depth map", {})
    checks = [
        ("PSNR ≥ mean map + 3 dB", "psnr", 3.0, True, "+"),
        ("SSIM ≥ mean map + 0.05", "ssim", 0.05, True, "+"),
        ("δ<1.25 ≥ 0.75", "a1", 0.75, True, ""),
        ("Abs Rel ≤ 0.15", "abs_rel", 0.15, False, ""),
    ]
    runs = [r.model_test] + ([r.test_flip_average] if r.test_flip_average is not None else [])
    head = " | measured | met" + " | flip-averaged | met" * (len(runs) - 1)
    lines = [f"| goal{head} |", "|---" + "|---|---" * len(runs) + "|"]
    for label, key, bound, higher, sign in checks:
        cells = []
        for m in runs:
            got = m.get(key)
            if got is None:
                cells.append("– | no")
                continue
            value = got - (mean_map.get(key) or 0.0) if sign else got
            met = value >= bound if higher else value <= bound
            cells.append(f"{value:{sign}.3f} | {'yes' if met else 'no'}")
        lines.append(f"| {label} | {' | '.join(cells)} |")
    if len(runs) > 1:
        lines += [
            "",
            "Flip-averaged: each prediction averaged with the mirrored "
            "prediction of the mirrored image (`spdnnc eval --flip-average`, twice the "
            "cost); every other table, and `spdnnc predict`, gives the single "
            "prediction.",
        ]
    return lines


def _fine_tuned(r: ShippedRecord) -> list[str]:
    """The warm start of a fine-tuned model, or nothing."""
    init = r.init
    if init is None:
        return []
    made = (
        f"the `spdnnc train --out {Path(init.start).parent}` below"
        if not NAME.match(init.start)
        else "the commands below but the last training"  # a shipped model's name
    )
    return [
        "",
        f"Fine-tuned: the run started from `{init.start}` (its best epoch, {init.epochs}, "
        f"loss {init.loss}; made by {made}); the epochs and minutes above are the fine-tuning "
        "run's alone.",
    ]


def _photos(photos: dict[str, PhotoShortcut]) -> list[str]:
    """The brightness-shortcut table, or why there is none."""
    if not photos:
        return [
            "Not measured: a gray+seg model needs a label map for each photo, which "
            "scikit-image's samples do not have."
        ]
    return [
        "| photo | outdoor | Pearson | partial given row |",
        "|---|---|---|---|",
        *[
            f"| {k} | {'yes' if v.outdoor else 'no'} | {v.pearson:+.2f} | "
            f"{v.partial_given_row:+.2f} |"
            for k, v in photos.items()
        ],
    ]


def _before(r: ShippedRecord) -> list[str]:
    """The model this one replaced, beside it: headline metrics and photometric invariance."""
    old = r.previous
    if old is None:
        return []
    now, was = r.model_test, old.test
    keys = ("psnr", "ssim", "a1", "abs_rel", "rmse_m")
    lines = [
        f"### Against the model it replaced (commit {old.commit[:10]}, {old.epochs} "
        f"epochs, loss {old.loss})",
        *(
            [f"Both on this model's test split ({old.data}), the old one evaluated again.", ""]
            if old.data
            else []
        ),
        "| | " + " | ".join(LABEL[k] for k in keys) + " | photometric: worst change (dB) |",
        "|---" * (len(keys) + 2) + "|",
    ]
    for name, m, photo in (("before", was, old.photometric), ("now", now, r.photometric)):
        worst = min(v - photo["as is"] for v in photo.values())
        lines.append(
            f"| {name} | " + " | ".join(_fmt(m.get(k)) for k in keys) + f" | {worst:+.2f} |"
        )
    return [*lines, ""]


def _head(r: ShippedRecord) -> list[str]:
    """The title, the one-line summary, the example and the data."""
    d = r.data
    seg = r.input is Inputs.GRAY_SEG
    return [
        f"# {r.name}: the merged paper model, {r.input} → {r.target}",
        "",
        f"`spdnnc predict {r.name} photo.jpg"
        + (" --seg labels.png" if seg and d.labels is None else "")
        + f" -o out/` · {r.parameters:,} parameters · "
        f"trained {r.epochs} epochs (best {r.best_epoch}, converged: "
        f"{'yes' if r.converged else 'no'}) in {r.train_seconds / 60:.0f} min on the CPU "
        f"({r.precision}) · commit {r.commit[:10]}",
        "",
        "![input, prediction, truth](" + r.name + "-example.png)",
        "",
        "## Data",
        f"Synthetic road scenes (`spdnnc data synth`, rendered at commit "
        f"{(r.data_commit or r.commit)[:10]}): {d.train} training, {d.val} "
        f"validation, {d.test} test scenes. Depth-brightness correlation of the test split: "
        f"Pearson {d.depth_brightness_pearson:+.3f}, partial given the row "
        f"{d.depth_brightness_partial_given_row:+.3f}." + (_labels_line(d.labels) if seg else ""),
        "",
    ]


def _labels_line(labels: str | None) -> str:
    """What a gray+seg model's second channel held in training and test."""
    if labels == "predicted":
        return (
            " The second input channel, in training and test alike, is the class-id map "
            "the shipped segmenter predicts (`spdnnc data labels`): what `spdnnc predict` "
            "gives it on a photo when no `--seg` is given."
        )
    return (
        " The second input channel, in training and test alike, is the renderer's exact "
        "class-id map: an upper bound on what a segmenter's predicted labels give."
    )


def card(r: ShippedRecord) -> str:
    """The model card's Markdown."""
    d, rec = r.data, r.recipe
    photo = r.photometric
    base = photo["as is"]
    lines = [
        *_head(r),
        "## Recipe",
        f"{rec.optimizer} lr {rec.lr:g}, {rec.schedule} schedule, warm-up "
        f"{rec.warmup_epochs:g} epoch, weight decay {rec.weight_decay:g}, clip "
        f"{rec.clip_grad:g}, augment {rec.augment}, batch {rec.batch_size}, "
        f"patience {rec.patience}, loss {rec.loss}.",
        *_fine_tuned(r),
        "",
        "## Test metrics (exact truth), against every baseline",
        *table(r.test, PAPER),
        "",
        *table(r.test, KITTI),
        "",
        *margins(r),
        "",
        "### Goals",
        *goals(r),
        "",
        *_before(r),
        "## Photometric invariance (test PSNR)",
        "| input | PSNR (dB) | change |",
        "|---|---|---|",
        *[f"| {k} | {v:.2f} | {v - base:+.2f} |" for k, v in photo.items()],
        "",
        "## Brightness shortcut on photos (scikit-image's samples)",
        "Predicted depth against image brightness: Pearson, and partial correlation given the "
        "image row (a model reading geometry keeps the partial near 0).",
        "",
        *_photos(r.photos),
        "",
        "## How it was made",
        "```",
        *r.commands,
        f"python tools/ship.py {r.name} --run {rec.out} --data {d.folder}",
        "```",
        f"Check set: {r.check.count} scenes of seed {r.check.seed}; "
        "tests/training/test_shipped.py renders them again and compares the metrics.",
    ]
    return "\n".join(lines) + "\n"


def _colours(classes: list[str]) -> str:
    """The example's class colours, by name."""
    from ship_segmenter import PALETTE

    return ", ".join(
        f"{name} #{bytes(PALETTE[i].tolist()).hex()}" for i, name in enumerate(classes)
    )


def _seg_head(r: SegmenterRecord) -> list[str]:
    """The segmenter card's title, summary line, example and data."""
    d = r.data
    return [
        f"# {r.name}: the shipped segmenter, {r.input} → {len(r.classes)} classes",
        "",
        "`spdnnc predict paper-gray-seg photo.jpg -o out/` (no `--seg`) runs it on each photo "
        "first and feeds its class map to the gray+seg depth model · "
        f"{r.parameters:,} parameters · trained {r.epochs} epochs (best {r.best_epoch}, "
        f"converged: {'yes' if r.converged else 'no'}) in {r.train_seconds / 60:.0f} min on "
        f"the CPU ({r.precision}) · commit {r.commit[:10]}",
        "",
        "![input, predicted classes, true classes](" + r.name + "-example.png)",
        "",
        f"Colours (CamVid's): {_colours(r.classes)}.",
        "",
        "## Data",
        f"Synthetic road scenes (`spdnnc data synth`, rendered at commit "
        f"{(r.data_commit or r.commit)[:10]}): {d.train} training, {d.val} validation, "
        f"{d.test} test scenes. The truth is the renderer's class-id map (`semantic/`) at the "
        "model's input size (nearest neighbour).",
        "",
    ]


def _by_class(r: SegmenterRecord) -> list[str]:
    """Each class's IoU, the model's beside each baseline's."""
    names = list(r.test)
    lines = ["| class | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for cls in r.classes:
        cells = [_fmt(r.test[n].get(f"iou_{cls}")) for n in names]
        lines.append(f"| {cls} | " + " | ".join(cells) + " |")
    return lines


def _seg_margin(r: SegmenterRecord) -> list[str]:
    """The model's mIoU against the strongest baseline's, and the segmenter it replaced."""
    model = r.model_test.get("miou")
    base = {k: v["miou"] for k, v in r.baselines.items() if v.get("miou") is not None}
    lines = []
    if model is not None and base:
        name = max(base, key=lambda k: base[k])  # type: ignore[arg-type,return-value]
        diff = model - float(base[name])  # type: ignore[arg-type]
        lines += [f"mIoU {diff:+.4g} over the strongest baseline ({name}).", ""]
    old = r.previous
    if old is not None:
        lines += [
            f"### Against the segmenter it replaced (commit {old.commit[:10]}, {old.epochs} "
            "epochs)",
            *table({"before": old.test, "now": r.model_test}, SEG_KEYS, SEG_LABEL),
            "",
        ]
    return lines


def segmenter_card(r: SegmenterRecord) -> str:
    """A segmenter's model card."""
    rec = r.recipe
    lines = [
        *_seg_head(r),
        "## Recipe",
        f"{rec.optimizer} lr {rec.lr:g}, {rec.schedule} schedule, warm-up "
        f"{rec.warmup_epochs:g} epoch, weight decay {rec.weight_decay:g}, clip "
        f"{rec.clip_grad:g}, augment {rec.augment}, batch {rec.batch_size}, "
        f"patience {rec.patience}, loss: cross-entropy over the pixels.",
        "",
        "## Test metrics (the data's test split), against the baselines",
        *table(r.test, SEG_KEYS, SEG_LABEL),
        "",
        "Majority class: every pixel the class most frequent over the training split's "
        "pixels. Per-pixel class prior: each pixel the class most frequent at that pixel over "
        "the training split. mIoU is the mean IoU over the classes present in the truth or the "
        "prediction; pixel accuracy the share of pixels given their true class.",
        "",
        *_seg_margin(r),
        "### IoU by class",
        *_by_class(r),
        "",
        "– : the class is in neither the truth nor the prediction.",
        "",
        "## How it was made",
        "```",
        *r.commands,
        f"python tools/ship.py {r.name} --run {rec.out} --data {r.data.folder}",
        "```",
        f"Check set: {r.check.count} scenes of seed {r.check.seed}; "
        "tests/training/test_shipped.py renders them again and compares the scores.",
    ]
    return "\n".join(lines) + "\n"


def any_card(r: AnyRecord) -> str:
    """The card of either kind of record."""
    return segmenter_card(r) if isinstance(r, SegmenterRecord) else card(r)


def write_card(folder: Path, name: str) -> None:
    """``folder/NAME.md`` from ``folder/NAME.json``."""
    (folder / f"{name}.md").write_text(any_card(read_record(folder / f"{name}.json")))


def main() -> int:
    if sys.argv[1:] == ["--check"]:
        stale = [
            path.name
            for path in sorted((ROOT / "weights").glob("*.json"))
            if not path.with_suffix(".md").is_file()
            or path.with_suffix(".md").read_text() != any_card(read_record(path))
        ]
        for name in stale:
            print(f"weights/{name}: its card is stale; run tools/model_card.py {name[:-5]}")
        return 1 if stale else 0
    for name in sys.argv[1:]:
        write_card(ROOT / "weights", name)
    return 0


if __name__ == "__main__":
    sys.exit(main())
