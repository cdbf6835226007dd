"""``spdnnc report``: one self-contained HTML page from a study folder's ``results.json``.

The page opens with what the study found (each claim of the paper, our paired difference with
its interval and the verdict, coloured), then the margins over the strongest baselines, the
paper's tables on this study's data, the depth maps (each thumbnail opens at full size, an error
map beside each prediction), the training curves and convergence record, the ablation, speed,
the graph and the configuration. The tables are the very :class:`.tablemodel.Table` objects
``tables.txt`` prints. Every image is a ``data:`` URI and the page forbids any other source
(Content-Security-Policy), so it opens anywhere without a network; every text taken from
results.json is escaped by the template (jinja2 autoescape) and drawn without mathtext.
"""

from __future__ import annotations

import datetime as dt
import json
from pathlib import Path
from typing import Any

import jinja2

from ... import __version__
from ...errors import Location, OutputError, clip
from ...fileio import output_target, resolved, write_atomic
from .charts import ablation_chart, loss_charts, speed
from .figures import colour_bar
from .pictures import data_uri, example_rows, graph_image
from .results import RESULTS, StudyResults
from .resultsfile import read_results
from .tables import PAPER_NOTE, all_tables, paper_metric_tables

__all__ = ["PAPER_NOTE", "check_report_output", "render_report", "write_report"]

_ENV = jinja2.Environment(
    loader=jinja2.PackageLoader("spdnn_compiler", "templates"),
    autoescape=True,
    undefined=jinja2.StrictUndefined,
    trim_blocks=True,
    lstrip_blocks=True,
    keep_trailing_newline=True,
)


def _pairs(value: dict[str, Any]) -> list[tuple[str, str]]:
    """A mapping's items as (key, text) pairs; nested values as compact JSON."""
    out = []
    for key, item in value.items():
        text = json.dumps(item) if isinstance(item, dict | list) else json.dumps(item).strip('"')
        out.append((str(key), text))
    return out


def _sections(results: StudyResults) -> dict[str, Any]:
    """The tables by section of the page."""
    tables = {t.id: t for t in all_tables(results)}
    return {
        "claims": tables.pop("claims"),
        "margins": [tables.pop("margins-exact"), tables.pop("margins-lidar")],
        "ablation_table": tables.pop("ablation", None),
        "runs_table": tables.pop("runs"),
        "tables": list(tables.values()),
    }


def render_report(study_dir: Path, results: StudyResults, now: dt.datetime) -> str:
    """The HTML page of a loaded study."""
    speed_image, speed_lines = speed(results)
    context = {
        **_sections(results),
        "study": results.study,
        "study_file": results.study_file,
        "study_yaml": results.study_yaml,
        "date": now.astimezone(dt.UTC).strftime("%Y-%m-%d %H:%M:%S UTC"),
        "settings": _pairs(results.resolved_settings()),
        "versions": _pairs(results.versions.listing()),
        "data": _pairs(results.data.model_dump(mode="json")),
        "model": _pairs(results.model.model_dump(mode="json")),
        "best": results.runs[results.best].label,
        "graph": graph_image(study_dir, results),
        "loss_charts": loss_charts(results),
        "examples": example_rows(study_dir, results),
        "colour_bar": data_uri(colour_bar(), "image/png"),
        "paper_tables": paper_metric_tables(),
        "paper_note": PAPER_NOTE,
        "ablation_chart": ablation_chart(results) if results.ablation is not None else None,
        "speed_image": speed_image,
        "speed_lines": speed_lines,
        "generator": f"spdnnc {__version__}",
    }
    return _ENV.get_template("report.html.j2").render(**context)


REPORT_SUFFIXES = (".html", ".htm")
STUDY_RECORDS = ("results.json", "tables.txt")


def check_report_output(study_dir: Path, output: Path) -> None:
    """OutputError unless ``output`` may take the report of ``study_dir``: through the one gate
    (:func:`fileio.output_target`; a link loop, a folder, a FIFO refused) and, inside the study
    folder, only an HTML file at its top (``OUT/report.html``), never one of its records or a
    file of its runs, examples or ablation."""
    target = resolved(output_target(output))
    root = resolved(study_dir)
    if not target.is_relative_to(root):
        return
    if (
        target.parent != root
        or target.name in STUDY_RECORDS
        or target.suffix.lower() not in REPORT_SUFFIXES
    ):
        raise OutputError(
            "the report would replace a file of the study "
            f"({clip(target.relative_to(root).as_posix(), 120)})",
            Location(str(output)),
            hint="write it beside the study's records (OUT/report.html) or outside the folder",
        )


def write_report(study_dir: Path, output: Path, *, now: dt.datetime | None = None) -> Path:
    """Write the report of the study in ``study_dir`` to ``output`` (atomically); its path.

    DataError when ``study_dir`` holds no valid results.json; OutputError when ``output``
    cannot be written or is the results file itself. Apart from the date (``now``, default the
    current time) the same folder gives the same bytes.
    """
    study_dir, output = Path(study_dir), Path(output)
    results = read_results(study_dir)
    if output.resolve() == (study_dir / RESULTS).resolve():
        raise OutputError(
            "the report would overwrite the study's results.json",
            Location(str(output)),
            hint="write the report to another file",
        )
    html = render_report(study_dir, results, now or dt.datetime.now(dt.UTC))
    return write_atomic(output, html)
