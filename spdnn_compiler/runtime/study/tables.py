"""The paper's tables as text, from a study's results.json (the report draws the same ones)."""

from __future__ import annotations

from typing import Any

from ..infer.metrics import PAPER_KEYS, Metrics, format_kitti_table, format_table
from .paper_numbers import TABLE5


def columns(results: dict[str, Any], truth: str, stereo: bool = False) -> dict[str, Metrics]:
    """Experiments (mean over seeds) and the baselines, for one ground truth."""
    cols = {run["label"]: run["mean"][truth] for run in results["runs"].values()}
    for base in results["baselines"].values():
        cols[base["label"]] = base["eval"][truth]
    if stereo:
        for key in ("raw", "post"):
            cols[results["stereo"][key]["label"]] = results["stereo"][key]["eval"][truth]
    return cols


def beaten(results: dict[str, Any], truth: str = "exact") -> list[str]:
    """Sentences for the runs that do not beat a baseline on MSE."""
    notes = []
    for run in results["runs"].values():
        mse = run["mean"][truth]["mse"]
        for base in results["baselines"].values():
            if (
                mse is not None
                and base["eval"][truth]["mse"] is not None
                and mse >= base["eval"][truth]["mse"]
            ):
                notes.append(
                    f"{run['label']} does not beat the {base['label']} "
                    f"(MSE {mse:.5f} vs {base['eval'][truth]['mse']:.5f}, {truth} truth)"
                )
    return notes


def ablation_table(ablation: dict[str, Any]) -> str:
    """Each network alone against the merged model: metrics, cost, speed."""
    rows = dict(ablation["networks"])
    rows["SPDNN (merged)"] = ablation["merged"]
    if ablation.get("warm"):
        rows["SPDNN (warm start)"] = ablation["warm"]
    head = (
        f"{'network':16} {'PSNR':>7} {'RMSE':>7} {'PCC':>7} {'params':>10} {'GFLOPs':>7} "
        f"{'samples/s':>9} {'train s':>8}"
    )
    lines = [head, "-" * len(head)]
    for name, row in rows.items():
        m = row["eval"]["exact"]
        pcc = "-" if m["pcc"] is None else f"{m['pcc']:.4f}"
        lines.append(
            f"{name:16} {m['psnr']:7.2f} {m['rmse']:7.4f} {pcc:>7} "
            f"{row['parameters']:10,} {row['flops'] / 1e9:7.3f} "
            f"{row['samples_per_s']:9.1f} {row['train_seconds']:8.0f}"
        )
    warm = ablation.get("warm")
    if warm:
        best, reached = warm["scratch_best_val_loss"], warm["epochs_to_scratch_best"]
        after = f"after {reached} epoch(s)" if reached else "never, within the same epochs"
        lines.append(
            f"warm start from the trained parts: reached the scratch model's best "
            f"validation loss ({best:.5f}) {after}"
        )
    t = ablation["step_time"]
    lines.append(
        f"training step, batch {t['batch']}: merged {t['merged_seconds'] * 1e3:.1f} ms, "
        f"the {len(t['per_network'])} networks one after another "
        f"{t['separate_seconds'] * 1e3:.1f} ms: ratio {t['ratio']:.2f}"
    )
    return "\n".join(lines)


def render_tables(results: dict[str, Any]) -> str:
    """Tables 2-5 (and the ablation) in the paper's layout, * marking the best per row."""
    seeds = len(results["settings"]["seeds"])
    note = f" (mean over {seeds} seeds; +/- std in results.json)" if seeds > 1 else ""
    best = results["runs"][results["best"]]
    parts = [
        f"Table 2: the experiments against the exact ground truth{note}",
        format_table(columns(results, "exact")),
        f"\nTable 2 (LIDAR-like sparse ground truth, the paper's setting){note}",
        format_table(columns(results, "lidar")),
        f"\nTable 3: the experiments against the post-processed stereo target{note}",
        format_table(columns(results, "stereo")),
        "\nTable 4: stereo matching against the best mono model (exact ground truth)",
        format_table(
            {
                results["stereo"]["raw"]["label"]: results["stereo"]["raw"]["eval"]["exact"],
                results["stereo"]["post"]["label"]: results["stereo"]["post"]["eval"]["exact"],
                best["label"]: best["mean"]["exact"],
            }
        ),
        f"SGBM raw covers {results['stereo']['raw']['coverage']:.1%} of the pixels (scored on "
        "those only); post covers all",
        "\nTable 5: KITTI metrics of the best model (exact ground truth); the other rows are the "
        "paper's, on real KITTI: not comparable, for orientation only",
        format_kitti_table(
            {
                f"{best['label']} (this run)": best["mean"]["exact"],
                **{f"{k} [paper]": v for k, v in TABLE5.items()},
            }
        ),
    ]
    notes = beaten(results)
    parts.append(
        "\n"
        + (
            "\n".join(notes)
            if notes
            else "every experiment beats both baselines (exact truth, MSE)"
        )
    )
    if results.get("ablation"):
        parts += [
            "\nAblation: each network alone in the setting of "
            f"{results['ablation']['setting']} (exact truth)",
            ablation_table(results["ablation"]),
        ]
    return "\n".join(parts) + "\n"


__all__ = ["PAPER_KEYS", "ablation_table", "beaten", "columns", "render_tables"]
