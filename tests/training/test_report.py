"""``write_report``: a self-contained, escaped, claims-first HTML page of a hand-written study.

The study's results.json is written by hand (study_fixture.py: two seeds, four runs, five
baselines, an ablation, four claims, two examples with 16-bit PNGs, hostile names), so every
number the page shows is known in advance.
"""

from __future__ import annotations

import base64
import datetime as dt
import html
import json
import shutil
import statistics
import subprocess
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import cv2
import markupsafe
import numpy as np
import pytest
from study_fixture import ATTR, EXAMPLE, MATH, SCRIPT, H, W, make_study

from spdnn_compiler.errors import DataError, OutputError
from spdnn_compiler.runtime.study import paper_numbers
from spdnn_compiler.runtime.study.report import PAPER_NOTE, write_report
from spdnn_compiler.runtime.study.resultsfile import read_results

NOW = dt.datetime(2026, 1, 2, 3, 4, 5, tzinfo=dt.UTC)
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def study(tmp_path: Path) -> Path:
    """A complete hand-written study folder."""
    root = tmp_path / "study"
    root.mkdir()
    make_study(root)
    return root


class Page(HTMLParser):
    """Tags, attributes, image sources and tables (cell text and bold) of an HTML page."""

    def __init__(self, text: str) -> None:
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, list[tuple[str, str | None]]]] = []
        self.tables: dict[str, list[list[tuple[str, bool]]]] = {}
        self.tones: dict[str, list[str]] = {}  # table id -> the classes of its cells, in order
        self._table: str | None = None
        self._cell: list[str] | None = None
        self._bold = False
        self.text: list[str] = []
        self.feed(text)

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append((tag, attrs))
        if tag == "table":
            self._table = dict(attrs).get("id") or f"table{len(self.tables)}"
            self.tables[self._table] = []
        elif tag == "tr" and self._table:
            self.tables[self._table].append([])
        elif tag in ("td", "th") and self._table:
            self._cell, self._bold = [], False
            self.tones.setdefault(self._table, []).append(dict(attrs).get("class") or "")
        elif tag == "strong":
            self._bold = True

    def handle_endtag(self, tag: str) -> None:
        if tag in ("td", "th") and self._table and self._cell is not None:
            self.tables[self._table][-1].append(("".join(self._cell).strip(), self._bold))
            self._cell = None
        elif tag == "table":
            self._table = None

    def handle_data(self, data: str) -> None:
        if self._cell is not None:
            self._cell.append(data)
        self.text.append(data)

    def row(self, table: str, name: str) -> list[tuple[str, bool]]:
        """The cells of the row called ``name`` (its first cell) in table ``table``."""
        rows = [r for r in self.tables[table] if r and r[0][0] == name]
        assert len(rows) == 1, (table, name, self.tables[table])
        return rows[0][1:]

    def header(self, table: str) -> list[str]:
        """The column names of a table (after the first)."""
        return [text for text, _ in self.tables[table][0][1:]]


def render(study: Path, name: str = "report.html") -> tuple[Path, str]:
    """Write the report and return its path and text."""
    out = write_report(study, study.parent / name, now=NOW)
    return out, out.read_text(encoding="utf-8")


def decoded_images(page: Page) -> list[tuple[str, bytes]]:
    """(MIME type, bytes) of every <img>; fails on any src that is not a base64 data: URI."""
    out = []
    for tag, attrs in page.tags:
        if tag == "img":
            src = dict(attrs)["src"] or ""
            head, _, data = src.partition(",")
            assert head in ("data:image/png;base64", "data:image/svg+xml;base64"), src[:80]
            out.append((head[5:].split(";")[0], base64.b64decode(data, validate=True)))
    return out


def test_page_is_self_contained(study: Path) -> None:
    """No script, no handler, no external URL; every image is an inline PNG or SVG; every link
    is to an anchor of the page itself (a thumbnail opening at full size)."""
    out, text = render(study)
    assert out == study.parent / "report.html"
    page = Page(text)
    names = {tag for tag, _ in page.tags}
    assert not names & {"script", "link", "iframe", "object", "embed", "base", "form"}
    ids = {dict(attrs).get("id") for _, attrs in page.tags}
    links = 0
    for tag, attrs in page.tags:
        for key, value in attrs:
            assert not key.startswith("on"), (tag, key)
            if key == "href" and value and value.startswith("#"):
                links += 1
                assert value[1:] in ids, value  # an anchor of this page
            elif key in ("src", "href"):
                assert value and value.startswith("data:"), (tag, key, value)
                head = value.partition(",")[0]  # the rest is base64, checked when decoded
                assert not any(s in head for s in ("http:", "https:", "//")), (tag, value[:80])
    images = decoded_images(page)
    # colour bar + 2 examples x (input, truth, stereo, 4 runs with an error map each) + 4 loss
    # charts + ablation loss + ablation bars + speed + graph
    assert len(images) == 1 + 2 * (3 + 4 * 2) + 4 + 1 + 1 + 1 + 1
    assert links == 2 * 2 * (3 + 4 * 2)  # each example panel opens, and closes
    for mime, data in images:
        if mime == "image/png":
            assert data.startswith(PNG)
            decoded = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
            assert decoded is not None and decoded.size > 0
        else:
            assert b"<svg" in data and b"<rect" in data
    assert "default-src 'none'" in text  # the policy forbids anything but data: images


def test_the_claims_come_first_with_coloured_verdicts(study: Path) -> None:
    """The first section is "What this study found": each claim, the paper's words, the
    difference with its interval, the verdict as a coloured cell."""
    _, text = render(study)
    page = Page(text)
    body = html.unescape(text.split("<body>", 1)[1])
    first = body.index("<h2")
    assert body[first:].startswith("<h2>What this study found</h2>")
    others = [body.index(f'id="{t}"') for t in page.tables if t != "claims"]
    assert body.index('id="claims"') < min(others)
    held = page.row("claims", "The merged model beats its parts")
    assert held[0][0] == "“the paper says merged-vs-best-part”"
    assert held[1][0].startswith("no figure in the paper")  # the paper's figure beside ours
    assert held[3][0].startswith("+0.30 dB") and "[+0.10, +0.50]" in held[3][0]
    assert "2 seed(s) × 2 images" in held[3][0]
    post = page.row("claims", "Post beats raw")
    assert post[1][0].startswith("-0.05 dB (Table 2, Exp. 2 − Exp. 4)")  # 13.7677 - 13.8179
    assert "LIDAR" in post[1][0]  # the one-line reason for the difference
    verdicts = [r[-1][0] for r in page.tables["claims"][1:]]
    assert verdicts == ["held", "not established", "contradicted", "skipped"]
    tones = page.tones["claims"]
    for verdict in ("held", "not-established", "contradicted", "skipped"):
        assert verdict in tones
    assert (
        "no segmentation model" in page.row("claims", "Segmentation (predicted labels) helps")[3][0]
    )


def test_depth_maps_share_one_colour_scale(study: Path) -> None:
    """A depth panel has the size of its PNG; 0 m is gray, near red and far blue."""
    _, text = render(study)
    pngs = [d for mime, d in decoded_images(Page(text)) if mime == "image/png"]
    panels = [cv2.imdecode(np.frombuffer(d, np.uint8), cv2.IMREAD_COLOR) for d in pngs]
    truth = [p for p in panels if p.shape[:2] == (H, W) and (p[0] == 128).all()]
    assert len(truth) == 2 * (1 + 4)  # two ground truths and 4 error maps each: gray rows
    near, far = truth[0][2, 0], truth[0][-1, -1]  # BGR: 2.x m red, 79 m blue
    assert near[2] > 100 and near[0] < 50, near
    assert far[0] > 100 and far[2] < 50, far


def test_error_maps_follow_the_error() -> None:
    """|pred - truth|: 0 m black, 20 m and more the brightest; gray where there is no truth."""
    from spdnn_compiler.runtime.data.colour import INVALID_RGB
    from spdnn_compiler.runtime.study.figures import error_png

    truth = np.full((4, 6), 10.0)
    truth[0, 0] = 0.0
    pred = truth + np.array([0.0, 5.0, 10.0, 20.0, 30.0, 0.0])[None, :]
    rgb = cv2.imdecode(np.frombuffer(error_png(pred, truth), np.uint8), cv2.IMREAD_COLOR)[..., ::-1]
    assert tuple(rgb[0, 0]) == INVALID_RGB
    brightness = rgb[1].astype(int).sum(axis=1)
    assert brightness[0] < 20 and brightness[5] < 20  # no error: black
    assert brightness[0] < brightness[1] < brightness[2] < brightness[3]
    assert (rgb[1, 3] == rgb[1, 4]).all()  # beyond the scale: clipped


def test_depth_colours_are_those_of_predict() -> None:
    """The page's colours are ``spdnnc predict``'s (one fixed 0-80 m scale); 0 m is gray."""
    from spdnn_compiler.runtime.data.colour import INVALID_RGB
    from spdnn_compiler.runtime.infer.predict import colour_map
    from spdnn_compiler.runtime.study.figures import depth_png

    depth = np.linspace(0.5, 95.0, 40 * 60).reshape(40, 60)  # beyond 80 m too: clipped
    depth[3, 4] = 0.0
    page = cv2.imdecode(np.frombuffer(depth_png(depth), np.uint8), cv2.IMREAD_COLOR)[..., ::-1]
    assert (page == colour_map(depth)[:, :60]).all()
    assert tuple(page[3, 4]) == INVALID_RGB


def test_chart_text_disarms_mathtext() -> None:
    """Dollars are escaped, a leading underscore kept visible, control characters dropped."""
    from spdnn_compiler.runtime.study.figures import bar_chart, chart_text

    assert chart_text("a $x$ b") == r"a \$x\$ b"
    assert chart_text("_hidden") == " _hidden"
    assert chart_text("a\nb\x00") == "a b "
    assert len(chart_text("x" * 500)) <= 48
    assert bar_chart({MATH: 1.0, "_n": None}, xlabel=MATH, title=MATH).startswith(PNG)


def test_ablation_bars_are_psnr_with_labels_that_do_not_overlap() -> None:
    """Nineteen long names (the parts, compute-matched parts, voting, merged, warm start): one
    row each, no two labels' boxes overlap, every label inside the figure; the bar ends are the
    PSNR values."""
    from spdnn_compiler.runtime.study.figures import bar_figure

    names = [f"net{i} (compute-matched)" for i in range(1, 9)] + [f"net{i}" for i in range(1, 9)]
    names += ["Voting (mean of the parts)", "SPDNN (merged)", "SPDNN (warm start)"]
    values = {n: 15.0 + 0.2 * i for i, n in enumerate(names)}
    refs = [("Mean depth map", 14.5)]
    fig = bar_figure(values, xlabel="PSNR (dB)", highlight="SPDNN (merged)", references=refs)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    ax = fig.axes[0]
    boxes = [t.get_window_extent(renderer) for t in ax.get_yticklabels()]
    assert [t.get_text() for t in ax.get_yticklabels()] == names
    for a, b in zip(boxes, boxes[1:], strict=False):
        assert not a.overlaps(b), (a, b)
    width, height = fig.get_size_inches() * fig.dpi
    assert all(b.y0 >= 0 and b.y1 <= height and b.x1 <= width for b in boxes)
    ends = [p.get_x() + p.get_width() for p in ax.patches]
    assert ends == pytest.approx(list(values.values()))


def test_legends_sit_outside_the_axes() -> None:
    """The legend of a loss chart is right of the plot: the image is wider than the axes."""
    from spdnn_compiler.runtime.model.records import EpochRow
    from spdnn_compiler.runtime.plots import loss_curves

    rows = [EpochRow(epoch=e, train_loss=1.0 / e, val_loss=1.2 / e) for e in (1, 2, 3)]
    alone = cv2.imdecode(np.frombuffer(loss_curves({"": rows}), np.uint8), cv2.IMREAD_COLOR)
    named = {f"network number {i}": rows for i in range(6)}
    wide = cv2.imdecode(np.frombuffer(loss_curves(named), np.uint8), cv2.IMREAD_COLOR)
    assert wide.shape[1] > alone.shape[1] + 60  # the longer labels widen the figure, not cover


def test_hostile_names_are_only_escaped(study: Path) -> None:
    """The study name, a run label, an example name and the YAML appear only escaped."""
    _, text = render(study)
    for hostile in (SCRIPT, ATTR, EXAMPLE, "<img src=x", "<img src=y"):
        assert hostile not in text
    for hostile in (SCRIPT, ATTR, EXAMPLE):
        assert str(markupsafe.escape(hostile)) in text
    page = Page(text)
    assert html.unescape(html.escape(ATTR)) in page.header("table2-exact")[2]
    assert f"Study report: paper {SCRIPT} {ATTR}" in html.unescape(text)


def test_best_value_of_a_row_is_bold(study: Path) -> None:
    """RMSE against the exact truth: SGBM post (0.19) is best; among the runs exp2 (0.21) has
    the lowest mean, with its std over the seeds; SSIM: the row-mean prior."""
    _, text = render(study)
    page = Page(text)
    header = page.header("table2-exact")
    baselines = ["Constant mean", "Row-mean prior", "Mean depth map", "SGBM post"]
    assert header == ["Exp. 1", "Exp. 2", f"Exp. 3 {ATTR}", MATH, *baselines]
    rmse = page.row("table2-exact", "RMSE")
    std = statistics.stdev([0.20, 0.22])
    assert rmse[1] == (f"0.2100 ± {std:.4f}", False)
    assert [bold for _, bold in rmse] == [False] * 7 + [True]
    assert rmse[3] == ("0.2400 ± 0.0000", False)
    assert rmse[4] == ("0.3000", False)  # a baseline has one value: no ±
    ssim = page.row("table2-exact", "SSIM")
    assert [bold for _, bold in ssim] == [False] * 5 + [True, False, False]
    assert page.header("table4-exact")[:3] == ["SGBM raw", "SGBM post", "Exp. 2 (best mono model)"]
    assert [b for _, b in page.row("table4-exact", "RMSE")] == [True] + [False] * 5


def test_margins_over_the_strongest_baseline_in_one_row(study: Path) -> None:
    """One row per model: its margin over the strongest prior per metric, named, and one row
    over stereo matching; no sentence per loss."""
    _, text = render(study)
    page = Page(text)
    rows = [r for r in page.tables["margins-exact"] if r and r[0][0] == "Exp. 2"]
    assert len(rows) == 2  # over the priors, over SGBM post
    over_priors, over_stereo = rows[0][1:], rows[1][1:]
    assert over_priors[2][0] == "+0.0400Row-mean prior"  # RMSE 0.21 vs the row mean's 0.25
    assert over_priors[5][0] == "−0.3000Row-mean prior"  # SSIM 0.69 vs its 0.99
    assert over_stereo[2][0] == "−0.0200SGBM post"
    tones = page.tones["margins-exact"]
    assert "good" in tones and "bad" in tones
    assert "does not beat" not in text


def test_kitti_table_and_paper_rows(study: Path) -> None:
    """Table 5: the best model and the baselines per truth, the paper's rows marked apart."""
    _, text = render(study)
    page = Page(text)
    names = [r[0][0] for r in page.tables["table5"]]
    paper = paper_numbers.TABLE5
    assert "Exp. 2 (best model)" in names and {f"{n} [paper]" for n in paper} <= set(names)
    assert names.index("Exp. 2 (best model)") < min(names.index(f"{n} [paper]") for n in paper)
    assert any(PAPER_NOTE in n for n in names)
    first = next(iter(paper))
    assert page.row("table5", f"{first} [paper]")[0][0] == f"{paper[first]['abs_rel']:.3f}"


def test_ablation_and_speed(study: Path) -> None:
    """The ablation table (parts, voting, merged, warm start), step time, full warm cost."""
    _, text = render(study)
    page = Page(text)
    names = [r[0][0] for r in page.tables["ablation"][1:]]
    assert names == [
        *(f"net{i}" for i in range(1, 9)),
        "Voting (mean of the parts)",
        "SPDNN (merged)",
        "SPDNN (warm start)",
    ]
    merged = page.row("ablation", "SPDNN (merged)")
    assert merged[2][0].startswith("0.2100 ± ") and not merged[2][1]
    assert page.row("ablation", "SPDNN (warm start)")[2] == ("0.1950 ± 0.0071", True)
    assert merged[8][0] == "380,783"
    plain = html.unescape(text)
    assert (
        "merged 0.2500 s, the 8 networks one after another 0.5500 s; ratio 0.455 "
        "(goal ≤ 0.5: met)" in plain
    )
    assert "full cost per seed (the parts' training included): 120.0 s and 6e+12 FLOPs" in plain
    assert "seed 0: epoch 2, seed 1: never" in plain
    assert "SPDNN here (onnx, batch 1): 0.02 s/MP, 50.0 images/s." in plain
    assert "SGBM here (matching and post-processing one pair): 0.35 s/MP." in plain


def test_tables_txt_and_the_page_show_the_same_tables(study: Path) -> None:
    """One table model: every row of the page's tables is in tables.txt, the warm start too."""
    from spdnn_compiler.runtime.study.resultsfile import read_results
    from spdnn_compiler.runtime.study.tables import render_tables

    _, text = render(study)
    txt = render_tables(read_results(study))
    page = Page(text)
    for table in ("claims", "margins-exact", "table2-exact", "table5", "ablation", "runs"):
        for row in page.tables[table][1:]:
            assert row[0][0] in txt, (table, row[0][0])
    assert "SPDNN (warm start)" in txt and "SPDNN (warm start)" in html.unescape(text)


def test_convergence_record(study: Path) -> None:
    """Every trained (method, seed) has a row: epochs of those asked, best epoch, convergence."""
    _, text = render(study)
    rows = Page(text).tables["runs"][1:]
    assert len(rows) == 4 * 2 + 8 * 2 + 2
    first = rows[0]
    assert first[0][0] == "Exp. 1" and first[4][0] == "3 of 3" and first[6][0].startswith("conv")


def test_deterministic_apart_from_the_date(study: Path) -> None:
    """The same folder and date give the same bytes; another date changes only the date."""
    _, first = render(study, "a.html")
    _, second = render(study, "b.html")
    assert first == second
    later = write_report(study, study.parent / "c.html", now=NOW + dt.timedelta(days=1))
    diff = [
        (a, b)
        for a, b in zip(first.splitlines(), later.read_text().splitlines(), strict=True)
        if a != b
    ]
    assert len(diff) == 1 and "2026-01-02 03:04:05 UTC" in diff[0][0]


def test_missing_pieces_are_notes(study: Path) -> None:
    """No ablation, no examples, a missing image, an SVG outside the folder: notes, no crash."""
    results = json.loads((study / "results.json").read_text())
    results["ablation"] = None
    results["examples"][0]["truth"] = "examples/nope.png"
    results["examples"][1]["predictions"] = {}
    (study / "examples" / "escape").symlink_to(study.parent)
    results["model"]["contracted_svg"] = "examples/escape/secret.svg"
    (study.parent / "secret.svg").write_text("<svg>secret</svg>")
    del results["speed"]
    (study / "results.json").write_text(json.dumps(results))
    _, text = render(study)
    plain = html.unescape(text)
    assert "The study ran no ablation" in plain
    assert "examples/nope.png is missing" in plain
    assert "no prediction for this example" in plain
    assert "examples/escape/secret.svg is outside the study folder" in plain
    assert base64.b64encode(b"<svg>secret</svg>").decode() not in text
    assert "The model's speed was not measured." in plain
    results["examples"] = []
    (study / "results.json").write_text(json.dumps(results))
    _, text = render(study)
    assert "The study holds no example images." in text


def test_the_summary_is_derived_never_read(study: Path) -> None:
    """Mean and std are computed once, from the seeds: a tampered summary changes nothing."""
    from spdnn_compiler.runtime.study.resultsfile import read_results

    _, before = render(study)
    results = json.loads((study / "results.json").read_text())
    written = read_results(study).model_dump(mode="json")
    assert written["runs"]["exp2"]["summary"]["exact"]["mean"]["rmse"] == pytest.approx(0.21)
    results["runs"]["exp2"]["summary"] = {"exact": {"mean": {"rmse": 9.0}}}
    (study / "results.json").write_text(json.dumps(results))
    _, after = render(study)
    assert after == before


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda r: r.update(baselines=7), "results.json: 'baselines' is invalid: Input should be"),
        (
            lambda r: r["runs"]["exp1"]["seeds"]["0"]["training"].update(history="x"),
            "runs.exp1.seeds.0.training.history",
        ),
        (lambda r: r["examples"][0].update(truth="/etc/passwd"), "'examples.0.truth' is invalid: "),
        (lambda r: r["examples"][0].update(truth="../../x.png"), "must be a path relative"),
        (lambda r: r["model"].update(parameters=10**60), "model.parameters"),
        (
            lambda r: r.update(best="exp9"),
            "'the file' is invalid: best: 'exp9' is not one of the runs",
        ),
        (
            lambda r: r["runs"]["exp1"]["seeds"]["0"]["eval"]["exact"].update(psnrr=1.0),
            "unknown metric 'psnrr'",
        ),
    ],
)
def test_malformed_results_name_the_field(study: Path, change: object, message: str) -> None:
    """Validated once, field by field: a wrong field is a DataError naming it."""
    results = json.loads((study / "results.json").read_text())
    change(results)  # type: ignore[operator]
    (study / "results.json").write_text(json.dumps(results))
    with pytest.raises(DataError) as info:
        write_report(study, study / "r.html")
    assert message in info.value.message, info.value.message
    assert not (study / "r.html").exists()


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (None, "holds no results.json of a study"),
        ('{"format": "other"}', "not the results of a study"),
        ("[1, 2]", "not the results of a study"),
        ('{"format": "spdnnc-study", "version": 1, "runs": {}}', "version 1 of the study"),
        ('{"format": "spdnnc-study", "version": 2, "runs": []}', "results.json: "),
        ('{"format": "spdnnc-study",\n "version": 2,', "not valid JSON"),
        ("[" * 100_000 + "]" * 100_000, "nests too deeply"),
    ],
)
def test_bad_results_are_data_errors(tmp_path: Path, content: str | None, message: str) -> None:
    """A folder without a study's results.json is a DataError with a hint."""
    if content is not None:
        (tmp_path / "results.json").write_text(content)
    with pytest.raises(DataError) as info:
        write_report(tmp_path, tmp_path / "r.html")
    assert message in info.value.message
    assert info.value.hint or "nests" in message
    assert not (tmp_path / "r.html").exists()
    if "JSON" in message:
        assert info.value.location is not None and info.value.location.line == 2


@pytest.mark.parametrize(
    ("where", "value", "message"),
    [
        (
            ("ablation", "warm_cost", "epochs_to_scratch_best", "0"),
            str(10**60),
            "ablation.warm_cost.epochs_to_scratch_best.0: an integer of 61 digits is out of range",
        ),
        (
            ("runs", "exp1", "seeds", "0", "training", "history", 0, "step"),
            str(-(10**60)),
            "runs.exp1.seeds.0.training.history.0.step: an integer of 61 digits",
        ),
        (("settings", "epochs"), str(10**400), "settings.epochs: an integer of 401 digits"),
        (
            ("runs", "exp1", "seeds", "0", "eval", "exact", "psnr"),
            str(10**60),
            "runs.exp1.seeds.0.eval.exact.psnr: an integer of 61 digits",
        ),
        (("speed", "model_fps"), "1e999", "speed.model_fps: inf is not a finite number"),
        (("data", "train"), "1" * 5000, "a number in the file is too long to be read"),
    ],
)
def test_huge_numbers_are_a_clean_error(
    study: Path, where: tuple[Any, ...], value: str, message: str
) -> None:
    """spdnnc report on a results.json holding 10**60 (or 10**400, 1e999, a 5000-digit
    integer) where any number stands: exit status 2, the file and the field named, no
    traceback; 2**53 itself is still read."""
    from click.testing import CliRunner

    from spdnn_compiler.cli import main

    results = json.loads((study / "results.json").read_text())
    holder = results
    for key in where[:-1]:
        holder = holder[key]
    holder[where[-1]] = "@NUMBER@"
    (study / "results.json").write_text(json.dumps(results).replace('"@NUMBER@"', value))
    result = CliRunner().invoke(main, ["report", str(study), "-o", str(study / "r.html")])
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output and not isinstance(result.exception, OverflowError)
    assert f"{study / 'results.json'}: " in result.output and message in result.output
    assert not (study / "r.html").exists()
    if where[0] == "ablation":  # the bound itself is a valid integer
        holder[where[-1]] = 2**53
        (study / "results.json").write_text(json.dumps(results))
        cost = read_results(study).ablation.warm_cost  # type: ignore[union-attr]
        assert cost is not None and cost.epochs_to_scratch_best["0"] == 2**53


def test_report_never_overwrites_the_results(study: Path) -> None:
    """The results file itself is refused as the output."""
    before = (study / "results.json").read_bytes()
    with pytest.raises(OutputError):
        write_report(study, study / "results.json")
    assert (study / "results.json").read_bytes() == before


# --- headless Chromium -----------------------------------------------------------------------

WRAPPER = """<!DOCTYPE html>
<html><head><title>pending</title></head><body>
<iframe id="r" src="report.html" style="width:1400px;height:3000px"></iframe>
<script>
document.getElementById("r").addEventListener("load", function () {
  var doc = this.contentDocument, imgs = doc.images, bad = [];
  for (var i = 0; i < imgs.length; i++) {
    if (!imgs[i].complete || imgs[i].naturalWidth === 0) bad.push(i);
  }
  var tops = Array.prototype.map.call(doc.querySelectorAll("h2, table"), function (e) {
    return e.getBoundingClientRect().top; });
  var first = doc.querySelector("h2").textContent;
  var claimsFirst = tops.slice(2).every(function (t) {
    return t > doc.getElementById("claims").getBoundingClientRect().top; });
  document.title = (bad.length ? "bad " + bad.join(",") : "ok") + " " + imgs.length + " | " +
    first + " | " + (claimsFirst ? "claims first" : "claims not first");
});
</script></body></html>
"""


def chromium() -> str:
    """The Chromium binary, or skip naming the install command."""
    for name in ("chromium", "chromium-browser"):
        if found := shutil.which(name):
            return found
    pytest.skip("headless Chromium is not installed; install it with: apt-get install -y chromium")


def run_chromium(binary: str, profile: Path, *args: str) -> subprocess.CompletedProcess[str]:
    """Run headless Chromium with a private profile (no sandbox: tests may run as root)."""
    cmd = [
        binary,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--no-first-run",
        f"--user-data-dir={profile}",
        "--enable-logging=stderr",
        "--v=1",
        *args,
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)


def console_errors(stderr: str) -> list[str]:
    """The lines of Chromium's log that report a page error (console or policy)."""
    marks = ("Uncaught", "ERROR:CONSOLE", "Refused to", "Content Security Policy")
    return [line for line in stderr.splitlines() if any(m in line for m in marks)]


def test_chromium_renders_every_image(study: Path, tmp_path: Path) -> None:
    """Headless Chromium loads every image of the page, logs no error, and draws the page."""
    binary = chromium()
    report, text = render(study)
    (study.parent / "wrapper.html").write_text(WRAPPER)
    count = sum(1 for tag, _ in Page(text).tags if tag == "img")
    dom = run_chromium(
        binary,
        tmp_path / "profile1",
        "--allow-file-access-from-files",
        "--virtual-time-budget=10000",
        "--dump-dom",
        (study.parent / "wrapper.html").as_uri(),
    )
    assert dom.returncode == 0, dom.stderr[-2000:]
    title = f"<title>ok {count} | What this study found | claims first</title>"
    assert title in dom.stdout, dom.stdout[:300]
    assert console_errors(dom.stderr) == []
    shot = tmp_path / "screenshot.png"
    res = run_chromium(
        binary,
        tmp_path / "profile2",
        f"--screenshot={shot}",
        "--window-size=1400,3000",
        "--hide-scrollbars",
        report.as_uri(),
    )
    assert res.returncode == 0, res.stderr[-2000:]
    assert console_errors(res.stderr) == []
    image = cv2.imread(str(shot), cv2.IMREAD_COLOR)
    assert image is not None and image.shape[:2] == (3000, 1400)
    assert image.std() > 20  # not blank: text, tables and charts
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 200  # colour maps and charts
