"""The convergence record of every training run of a study, as one neutral :class:`Table`."""

from __future__ import annotations

from collections.abc import Iterator

from ..infer.metrics import format_value
from .results import Method, StudyResults, Training
from .tablemodel import Cell, Group, Row, Table, count_text


def trained_methods(results: StudyResults) -> Iterator[tuple[str, Method]]:
    """Every trained method: the runs, then the ablation's parts (epoch-, then compute-matched),
    the widened network and the warm start."""
    yield from ((m.label, m) for m in results.runs.values())
    if results.ablation is not None:
        yield from ((f"{k} (alone)", m) for k, m in results.ablation.networks.items())
        yield from ((f"{k} (compute-matched)", m) for k, m in results.ablation.compute.items())
        if results.ablation.wide is not None:
            yield results.ablation.wide.label, results.ablation.wide
        if results.ablation.warm is not None:
            yield "SPDNN (warm start)", results.ablation.warm


ANNEALED = 0.10  # an arm's lr at stop must be at most this share of its peak


def lr_share(t: Training) -> float | None:
    """The run's lr at stop as a share of its peak lr (None: no lr recorded)."""
    rates = t.lr_at_stop()
    return rates[0] / rates[1] if rates and rates[1] > 0 else None


def unannealed(method: Method) -> list[tuple[str, float]]:
    """The seeds of a method whose lr at stop is above ANNEALED of its peak, with the share."""
    out = []
    for seed, s in method.seeds.items():
        share = lr_share(s.training) if s.training is not None else None
        if share is not None and share > ANNEALED:
            out.append((seed, share))
    return out


def _lr_cell(t: Training) -> Cell:
    rates, share = t.lr_at_stop(), lr_share(t)
    if rates is None or share is None:
        return Cell("-")
    tone = "bad" if share > ANNEALED else "good"
    return Cell(f"{rates[0]:.2g} ({share:.0%})", tone=tone)


def _cells(method: Method, seed: str, t: Training) -> list[Cell]:
    last = t.history[-1] if t.history else None
    ran_all = len(t.history) >= t.epochs
    if t.converged:
        stopped = "converged at the last epoch" if ran_all else "converged (early stop)"
    else:
        stopped = "ran all epochs" if ran_all else "stopped early"
    return [
        Cell(method.input or "-"),
        Cell(method.target or "-"),
        Cell(seed),
        Cell(f"{len(t.history)} of {t.epochs}" if t.epochs else str(len(t.history))),
        Cell(str(t.best_epoch or "-")),
        Cell(stopped, tone="good" if t.converged else ""),
        _lr_cell(t),
        Cell(count_text(t.train_seconds, 1.0, 1)),
        Cell(count_text(t.samples_per_s, 1.0, 1)),
        Cell(format_value("mse", last.train_loss if last else None)),
        Cell(format_value("mse", last.val_loss if last else None)),
    ]


def runs_table(results: StudyResults) -> Table:
    """One row per (method, seed): epochs run, best epoch, whether it converged, time, losses."""
    rows = [
        Row(label, _cells(method, seed, s.training))
        for label, method in trained_methods(results)
        for seed, s in method.seeds.items()
        if s.training is not None
    ]
    header = [
        "Run",
        "Input",
        "Target",
        "Seed",
        "Epochs",
        "Best epoch",
        "Convergence",
        "lr at stop (of peak)",
        "Train time (s)",
        "Samples/s",
        "Last train loss",
        "Last val. loss",
    ]
    flagged = [
        (label, seed, share)
        for label, method in trained_methods(results)
        for seed, share in unannealed(method)
    ]
    notes = [
        "Converged: validation improved < 1 % over the patience window (early stop); 'at the "
        "last epoch' when that was only so at the epoch cap, where the schedule's lr had come "
        "down.",
        f"Annealed: the lr at stop at most {ANNEALED:.0%} of the run's peak; "
        + (
            f"{len(flagged)} of {len(rows)} runs were not (in red): "
            + "; ".join(sorted({label for label, _, _ in flagged}))
            if flagged
            else "every run was."
        ),
    ]
    return Table(
        "runs", "Convergence record of every training run", header, [Group("", rows)], notes
    )
