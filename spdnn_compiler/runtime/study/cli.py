"""Commands of the study wing: ``spdnnc experiment run`` and ``spdnnc report`` (wiring only).

Late imports: each command imports the modules that do its work (the runner, the report, the
analysis: torch, numpy, OpenCV, matplotlib, scipy) when it runs: the CLI loads this module on
start-up, and ``spdnnc --help`` must not pay their ~5 s.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import click

from ...clitools import reports_errors
from ...errors import ModelError, printable
from ..options import device_option, echo, parse_seeds, set_threads, threads_option
from ..train import interrupt
from .studyfile import CLUSTER_PATTERN


def _seeds(ctx: click.Context, param: click.Parameter, value: str | None) -> tuple[int, ...] | None:
    """``--seeds 0,1,2`` or ``0-9``, as ``spdnnc train --seeds`` reads them; at most 16."""
    if value is None:
        return None
    try:
        seeds = parse_seeds(value)
    except ModelError as exc:
        raise click.BadParameter(f"{exc.message} ({exc.hint})", ctx, param) from None
    if len(seeds) > 16:
        raise click.BadParameter("a study takes at most 16 seeds", ctx, param)
    return tuple(seeds)


def _cluster(ctx: click.Context, param: click.Parameter, value: str | None) -> str | None:
    """``--cluster ADDRESS``: printable ASCII without spaces, at most 200 characters."""
    if value is not None and not re.fullmatch(CLUSTER_PATTERN, value):
        raise click.BadParameter("expected tcp://HOST:PORT, local:N or none", ctx, param)
    return value


@click.group("experiment")
def experiment_group() -> None:
    """Run a study described in a file (the paper's four experiments, an ablation)."""


@experiment_group.command("run")
@click.argument("study", type=click.Path(dir_okay=False))
@click.option(
    "--data",
    required=True,
    type=click.Path(file_okay=False),
    help="Data folder with targets (spdnnc data synth + spdnnc data targets).",
)
@click.option(
    "--out",
    required=True,
    type=click.Path(file_okay=False),
    help="Study folder: runs/, examples/, results.json, tables.txt.",
)
@click.option("--epochs", type=click.IntRange(1, 100_000), help="Override the study's epochs.")
@click.option("--seeds", callback=_seeds, help="Override the study's seeds, e.g. 0,1,2 or 0-9.")
@click.option("--limit", type=click.IntRange(1), help="Use only the first N training samples.")
@click.option(
    "--ablation",
    is_flag=True,
    help="Also train each spec alone (the study's "
    "ablation setting) and time merged against separate training steps.",
)
@click.option(
    "--seg-data",
    type=click.Path(file_okay=False),
    help="seg: predicted: the segmenter's data folder (spdnnc data synth with another --seed; "
    "scenes disjoint from --data).",
)
@click.option(
    "--rerun-changed",
    is_flag=True,
    help="Train again a finished run whose settings, data or model differ from what the study "
    "asks now (without it, such a run is refused).",
)
@click.option(
    "--quick",
    is_flag=True,
    help="The same study sized to minutes, to try it out: its first seed, at most 2 epochs "
    "per run and 64 training samples (--limit, --seeds and --epochs still apply).",
)
@click.option(
    "--cluster",
    callback=_cluster,
    metavar="ADDRESS",
    help="Train the runs as tasks on a Dask cluster: tcp://HOST:8786 (dask scheduler), local:N "
    "(N worker processes here) or none; wins over the study file's cluster:. The data and "
    "study folders must be at the same paths on every worker (docs/study.md).",
)
@device_option
@threads_option
@reports_errors
def experiment_run_command(
    study: str,
    data: str,
    out: str,
    epochs: int | None,
    seeds: tuple[int, ...] | None,
    limit: int | None,
    ablation: bool,
    seg_data: str | None,
    rerun_changed: bool,
    quick: bool,
    cluster: str | None,
    device: str,
    threads: int | None,
) -> None:
    """Train and evaluate every run of STUDY, then print and write the paper's tables.

    Finished runs are reused when unchanged and an interrupted one resumes, so the same command
    continues a study after a crash. Then: spdnnc report OUT -o report.html
    """
    from .runner import run_study
    from .runs import StudyOptions

    set_threads(threads)
    options = StudyOptions(
        epochs, seeds, limit, ablation, device, threads, rerun_changed, seg_data, quick, cluster
    )
    try:
        with interrupt.catching():
            run_study(study, data, out, options, echo)
    except KeyboardInterrupt:
        click.echo("\ninterrupted: finished runs are kept; the same command continues", err=True)
        sys.exit(130)


@click.command("report")
@click.argument("study_dir", type=click.Path(file_okay=False))
@click.option(
    "-o",
    "--output",
    required=True,
    type=click.Path(dir_okay=False),
    help="HTML file to write (self-contained: images inline).",
)
@reports_errors
def report_command(study_dir: str, output: str) -> None:
    """Write one self-contained HTML page with the results of a study folder."""
    from .report import check_report_output, write_report

    check_report_output(Path(study_dir), Path(output))
    click.echo(f"wrote: {printable(str(write_report(Path(study_dir), Path(output))))}")


def commands() -> list[click.Command]:
    """The wing's commands, for the top-level CLI."""
    return [experiment_group, report_command]


@experiment_group.command("analyse")
@click.argument("study_dir", type=click.Path(file_okay=False))
@click.option(
    "--study",
    "study_file",
    type=click.Path(dir_okay=False),
    help="Take the pre-registered family of claims from this study file (default: the family "
    "results.json records, else the one of the study file it holds).",
)
@reports_errors
def experiment_analyse_command(study_dir: str, study_file: str | None) -> None:
    """Decide the claims of a finished study again from its results.json (no training);
    rewrites results.json (with the family the claims were decided within) and tables.txt."""
    from .analyse import reanalyse

    results = reanalyse(study_dir, study_file)
    for claim in results.claims:
        click.echo(f"{claim.verdict:>16}  {claim.id}")
