"""The report's charts from the results: loss curves, the ablation's bars, the speed chart."""

from __future__ import annotations

from .. import plots
from ..model.records import EpochRow
from . import paper_numbers as paper
from .ablation import MERGED, ablation_methods
from .figures import bar_chart, chart_text, speed_chart
from .pictures import Image, data_uri
from .results import Method, StudyResults
from .tables import margin_baselines


def _curves(method: Method) -> dict[str, list[EpochRow]]:
    """Each seed's training history, by its label in the chart."""
    out = {}
    for seed, s in method.seeds.items():
        if s.training is not None and s.training.history:
            out[chart_text(f"seed {seed}")] = s.training.history
    return out


def _loss(method: Method) -> str:
    """The loss its seeds trained with, from their stamps ("" when not recorded or not one)."""
    found = {s.training.setting("loss") for s in method.seeds.values() if s.training is not None}
    loss = found.pop() if len(found) == 1 else None
    return chart_text(loss) if loss else ""


def loss_charts(results: StudyResults) -> list[Image]:
    """One loss chart per experiment (a curve pair per seed) and one for the ablation."""
    charts = []
    for run in results.runs.values():
        curves = _curves(run)
        if curves:
            png = plots.loss_curves(curves, title=chart_text(run.label), loss=_loss(run))
            caption = f"{run.label}: training (solid) and validation (dashed) loss"
            charts.append(Image(caption, data_uri(png, "image/png")))
        else:
            charts.append(Image(run.label, note=f"{run.label} has no training history."))
    if results.ablation is not None:
        curves = {}
        parts = results.ablation.networks
        for key, part in parts.items():
            first = next(iter(_curves(part).values()), None)
            if first:
                curves[chart_text(key)] = first
        if curves:
            loss = next(filter(None, map(_loss, parts.values())), "")  # the first recorded
            png = plots.loss_curves(
                curves, title="Ablation: each network alone (first seed)", loss=loss
            )
            caption = "Ablation: each network alone, training (solid) and validation (dashed)"
            charts.append(Image(caption, data_uri(png, "image/png")))
    return charts


def ablation_chart(results: StudyResults) -> Image:
    """Exact-truth PSNR of each row of the ablation (mean ± std over seeds), the merged model
    in red, the baselines as lines: the measure the claims test."""
    methods = ablation_methods(results)
    values = {name: m.mean("exact")["psnr"] for name, m in methods.items()}
    errors = {name: (m.std("exact") or {}).get("psnr") for name, m in methods.items()}
    caption = (
        "Exact-truth PSNR of each network alone, their voting and the merged model (red), "
        "mean ± standard deviation over the seeds"
    )
    if all(v is None for v in values.values()):
        return Image(caption, note="No PSNR to draw.")
    bases = margin_baselines(results, "exact")
    refs = [(b.name, v) for b in bases if (v := b.mean["psnr"]) is not None]
    png = bar_chart(
        values,
        xlabel="PSNR (dB, exact truth, higher is better)",
        highlight=MERGED,
        references=refs,
        errors=errors,
    )
    return Image(caption, data_uri(png, "image/png"))


def speed(results: StudyResults) -> tuple[Image, list[str]]:
    """The speed chart (the paper's Fig 12) and its sentences."""
    entries = [
        (f"{name} (paper's Table 1)", float(s), "paper")
        for name, s in paper.STEREO_SECONDS_PER_MP.items()
        if s > 0
    ]
    entries.append(
        ("SPDNN, the paper (i7-2600 CPU)", paper.PAPER_MODEL_SECONDS_PER_MP, "paper model")
    )
    lines = []
    model = results.speed
    if model is not None and model.model_seconds_per_megapixel > 0:
        seconds = model.model_seconds_per_megapixel
        entries.append((f"SPDNN here ({model.backend})", seconds, "here"))
        lines.append(
            f"SPDNN here ({model.backend}, batch 1): {seconds:.4g} s/MP, "
            f"{model.model_fps:.1f} images/s."
        )
    else:
        lines.append("The model's speed was not measured.")
    sgbm = model.sgbm_seconds_per_megapixel if model is not None else None
    if sgbm is not None and sgbm > 0:
        entries.append(("SGBM here (raw + post)", sgbm, "here"))
        lines.append(f"SGBM here (matching and post-processing one pair): {sgbm:.4g} s/MP.")
    else:
        lines.append("The stereo matcher's speed was not measured.")
    caption = (
        "Seconds per megapixel, log scale (the paper's Fig 12): red measured here, blue the "
        "paper's model, gray the stereo methods of the paper's Table 1"
    )
    return Image(caption, data_uri(speed_chart(entries), "image/png")), lines
