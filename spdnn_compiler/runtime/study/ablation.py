"""The ablation's table and sentences: each part alone (same seeds as the merged model), the
parts' voting (the mean of their predictions), the merged model and its warm start, with their
cost; built once as a neutral :class:`Table` for ``tables.txt`` and the report alike.
"""

from __future__ import annotations

import statistics

from ..infer.metrics import LABELS, PAPER_KEYS
from .results import Method, StudyResults
from .tablemodel import Cell, Column, Group, Row, Table, best_flags, column, count_text, metric_text

MERGED = "SPDNN (merged)"
WARM = "SPDNN (warm start)"
VOTING = "Voting (mean of the parts)"


def _mean(values: list[float]) -> float | None:
    return statistics.fmean(values) if values else None


def ablation_methods(results: StudyResults) -> dict[str, Method]:
    """The rows of the ablation by name: the parts, voting, merged, warm start."""
    ablation = results.ablation
    assert ablation is not None
    rows: dict[str, Method] = dict(ablation.networks)
    rows.update({m.label: m for m in ablation.compute.values()})
    if ablation.wide is not None:
        rows[ablation.wide.label] = ablation.wide
    if ablation.voting is not None:
        rows[VOTING] = ablation.voting
    rows[MERGED] = results.runs[ablation.setting]
    if ablation.warm is not None:
        rows[WARM] = ablation.warm
    return rows


def _cost_cells(method: Method, step: float | None) -> list[Cell]:
    trainings = method.trainings()
    return [
        Cell(count_text(method.parameters)),
        Cell(count_text(method.flops, 1e9, 3)),
        Cell(count_text(_mean([t.samples_per_s for t in trainings]), 1.0, 1)),
        Cell(count_text(_mean([t.train_seconds for t in trainings]), 1.0, 1)),
        Cell(count_text(step, 1.0, 4)),
    ]


def ablation_table(results: StudyResults) -> Table:
    """Each network alone against the merged model: metrics (mean ± std over seeds) and cost."""
    ablation = results.ablation
    assert ablation is not None
    methods = ablation_methods(results)
    columns: list[Column] = [column(m, "exact", name) for name, m in methods.items()]
    flags = {k: best_flags([c.mean.get(k) for c in columns], k) for k in PAPER_KEYS}
    step = ablation.step_time
    rows = []
    for i, (name, method) in enumerate(methods.items()):
        seconds = None
        if step is not None:
            seconds = step.per_network.get(name) if name in ablation.networks else None
            seconds = step.merged_seconds if name == MERGED else seconds
        col = columns[i]
        cells = [
            Cell(metric_text(k, col.mean.get(k), (col.std or {}).get(k)), flags[k][i])
            for k in PAPER_KEYS
        ]
        rows.append(Row(name, cells + _cost_cells(method, seconds)))
    label = results.runs[ablation.setting].label
    header = [
        "Network",
        *(LABELS[k] for k in PAPER_KEYS),
        "Parameters",
        "GFLOPs",
        "Samples/s",
        "Train time (s)",
        "Step (s)",
    ]
    return Table(
        "ablation",
        f"SPDNN against its parts, in the setting of {label}, against the exact ground truth",
        header,
        [Group("", rows)],
        ablation_lines(results),
    )


def ablation_lines(results: StudyResults) -> list[str]:
    """The step-time comparison, the warm start's full cost and what was not run."""
    ablation = results.ablation
    assert ablation is not None
    lines = []
    t = ablation.step_time
    if t is not None:
        verdict = "met" if t.ratio <= 0.5 else "not met"
        lines.append(
            f"One training step on the same batch of {t.batch} (median of {t.repeats}, warm-up "
            f"excluded): merged {t.merged_seconds:.4f} s, the {len(t.per_network)} networks one "
            f"after another {t.separate_seconds:.4f} s; ratio {t.ratio:.3f} (goal ≤ 0.5: "
            f"{verdict})."
        )
    cost = ablation.warm_cost
    if cost is not None:
        total = cost.parts_seconds + cost.merged_seconds
        flops = cost.parts_train_flops + cost.merged_train_flops
        reached = ", ".join(
            f"seed {s}: {'epoch ' + str(e) if e else 'never'}"
            for s, e in cost.epochs_to_scratch_best.items()
        )
        lines.append(
            f"Warm start, full cost per seed (the parts' training included): {total:,.1f} s and "
            f"{flops:.3g} FLOPs of training (parts {cost.parts_seconds:,.1f} s, "
            f"{cost.parts_train_flops:.3g} FLOPs; merged {cost.merged_seconds:,.1f} s), "
            f"against {cost.scratch_seconds:,.1f} s and {cost.scratch_train_flops:.3g} "
            f"FLOPs from scratch; reached the scratch model's best validation loss: {reached}."
        )
    lines.append(compute_line(results))
    if ablation.wide is None:
        lines.append("No widened single network was given (ablation: wide: in the study file).")
    return lines


def compute_line(results: StudyResults) -> str:
    """The two comparisons' rules, and the epochs the compute-matched parts were given."""
    ablation = results.ablation
    assert ablation is not None
    text = (
        "Epoch-matched: the parts, the voting, the widened network and the merged model "
        "trained the same epochs (early stopping may end a run sooner)."
    )
    if not ablation.compute:
        return text + (
            " Not run: the compute-matched comparison (ablation: compute_matched: "
            "in the study file)."
        )
    given = "; ".join(
        f"{name} " + ", ".join(f"seed {s}: {e}" for s, e in seeds.items())
        for name, seeds in ablation.compute_epochs.items()
    )
    return text + (
        " Compute-matched ('(compute-matched)' rows): each part trained again with the merged "
        "model's training FLOPs of the same seed, i.e. round(the epochs the merged run trained "
        "× its FLOPs per sample / the part's), at least the epoch-matched epochs and at most "
        f"the cap; the same recipe, samples and patience. Epochs given: {given}."
    )
