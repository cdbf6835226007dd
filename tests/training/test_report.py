"""``write_report``: a self-contained, escaped HTML page of a hand-written study folder.

The study's results.json is written here by hand (two seeds, an ablation, two examples with
16-bit PNGs, hostile names), so every number the page shows is known in advance.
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

from spdnn_compiler.errors import DataError, OutputError
from spdnn_compiler.runtime.infer.metrics import METRIC_KEYS
from spdnn_compiler.runtime.study import paper_numbers
from spdnn_compiler.runtime.study.report import PAPER_NOTE, write_report

SCRIPT = "<script>alert(1)</script>"
ATTR = '"><img src=x onerror=alert(1)>'
EXAMPLE = "x<img src=y onerror=alert(2)>"  # a folder name too (no slash)
NOW = dt.datetime(2026, 1, 2, 3, 4, 5, tzinfo=dt.UTC)
RUNS = ("exp1", "exp2", "exp3", "exp4")
MATH = r"Exp. 4 $\frac{$"  # malformed mathtext: matplotlib raises unless it is escaped
LABELS = {"exp1": "Exp. 1", "exp2": "Exp. 2", "exp3": f"Exp. 3 {ATTR}", "exp4": MATH}
# Exact-truth RMSE of each run's two seeds: exp2 is best (mean 0.21), exp3 is worse than the
# row-mean baseline (0.25).
RMSE = {"exp1": (0.23, 0.25), "exp2": (0.20, 0.22), "exp3": (0.27, 0.29), "exp4": (0.24, 0.24)}
H, W = 16, 48
PNG = b"\x89PNG\r\n\x1a\n"


def metrics(rmse: float) -> dict[str, float | None]:
    """A full metrics dict whose values all follow from the RMSE (better RMSE, better all)."""
    m: dict[str, float | None] = {
        "psnr": 20 - 10 * rmse, "mse": rmse**2, "rmse": rmse, "snr": 10 - 10 * rmse,
        "mae": rmse * 0.8, "ssim": 0.9 - rmse, "uqi": 0.8 - rmse, "pcc": 0.7 - rmse,
        "abs_rel": rmse, "sq_rel": 2 * rmse, "rmse_m": 20 * rmse, "rmse_log": rmse,
        "a1": 1 - rmse, "a2": 1 - rmse / 2, "a3": 1 - rmse / 4,
    }  # fmt: skip
    assert set(m) == set(METRIC_KEYS)
    return m


def mean_std(values: list[dict[str, float | None]]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Mean and sample std per key, as the runner writes them."""
    mean = {k: statistics.fmean(v[k] for v in values) for k in METRIC_KEYS}  # type: ignore[misc]
    std = {k: statistics.stdev([v[k] for v in values]) for k in METRIC_KEYS}  # type: ignore[misc]
    return mean, std


def history(scale: float) -> list[dict[str, Any]]:
    """Three epochs of decreasing losses."""
    return [
        {"epoch": e, "step": 4 * e, "train_loss": scale / e, "val_loss": scale * 1.2 / e,
         "val_psnr": 10.0 + e, "val_rmse": 0.3, "lr": 0.01, "seconds": 1.0, "samples_per_s": 8.0}
        for e in (1, 2, 3)
    ]  # fmt: skip


def write_png16(path: Path, depth_m: np.ndarray, root: Path) -> str:
    """A KITTI 16-bit depth PNG; returns its name relative to the study folder ``root``."""
    assert cv2.imwrite(str(path), np.round(depth_m * 256).astype(np.uint16))
    return path.relative_to(root).as_posix()


def make_study(root: Path) -> dict[str, Any]:
    """Write a complete study folder (results.json, graph, examples) and return its results."""
    runs: dict[str, Any] = {}
    for run in RUNS:
        seeds = {}
        for s, rmse in enumerate(RMSE[run]):
            ev = {"exact": metrics(rmse), "lidar": metrics(rmse + 0.01), "stereo": metrics(rmse)}
            seeds[str(s)] = {
                "dir": f"runs/{run}/seed{s}",
                "history": history(rmse + s / 10),
                "eval": ev,
                "train_seconds": 10.0 + s,
                "samples_per_s": 8.0,
            }
        mean, std = {}, {}
        for truth in ("exact", "lidar", "stereo"):
            mean[truth], std[truth] = mean_std([seeds[str(s)]["eval"][truth] for s in (0, 1)])
        runs[run] = {"label": LABELS[run], "input": "gray", "target": "post", "seeds": seeds,
                     "mean": mean, "std": std}  # fmt: skip
    baseline = {"exact": metrics(0.25), "lidar": metrics(0.26), "stereo": metrics(0.25)}
    baseline["exact"]["ssim"] = 0.99  # the row-mean prior wins SSIM (bold in a baseline column)
    constant = {"exact": metrics(0.30), "lidar": metrics(0.31), "stereo": metrics(0.30)}
    examples = []
    rng = np.random.default_rng(0)
    for name in ("000001_10", EXAMPLE):
        folder = root / "examples" / name
        folder.mkdir(parents=True)
        gray = rng.integers(0, 255, (H, W), dtype=np.uint8)
        assert cv2.imwrite(str(folder / "input.png"), gray)
        depth = np.linspace(2.0, 79.0, H * W).reshape(H, W)
        truth = depth.copy()
        truth[:2] = 0.0  # invalid rows: drawn gray
        entry = {
            "name": name,
            "input": f"examples/{name}/input.png",
            "truth": write_png16(folder / "truth.png", truth, root),
            "stereo": write_png16(folder / "stereo.png", depth * 1.05, root),
            "predictions": {
                r: write_png16(folder / f"{r}.png", depth * (1 + i / 10), root)
                for i, r in enumerate(RUNS)
            },  # fmt: skip
        }
        examples.append(entry)
    (root / "contracted.svg").write_text(
        '<?xml version="1.0"?>\n<svg xmlns="http://www.w3.org/2000/svg" width="40" '
        'height="20"><rect width="40" height="20" fill="blue"/></svg>\n'
    )
    networks = {}
    for i in range(1, 9):
        rmse = 0.22 + i / 100
        networks[f"net{i}"] = {
            "eval": {"exact": metrics(rmse), "lidar": metrics(rmse), "stereo": metrics(rmse)},
            "parameters": 1000 * i, "flops": 10**8 * i, "samples_per_s": 30.0 - i,
            "train_seconds": 5.0 + i, "history": history(rmse), "dir": f"ablation/net{i}/seed0",
        }  # fmt: skip
    results = {
        "format": "spdnnc-study",
        "version": 1,
        "study": f"paper {SCRIPT} {ATTR}",
        "study_file": "experiments/paper.yaml",
        "study_yaml": f"name: {SCRIPT}\nruns: [{ATTR}]\n",
        "settings": {
            "epochs": 3,
            "batch_size": 4,
            "lr": 0.01,
            "momentum": 0.9,
            "seeds": [0, 1],
            "limit": None,
            "augment": "none",
            "ablation": True,
        },  # fmt: skip
        "versions": {"spdnnc": "0.1.0", "python": "3.11", "torch": "2.x", "cpu_count": 2},
        "data": {"path": "/data", "train": 8, "val": 2, "test": 2, "size": [H, W]},
        "model": {"parameters": 380783, "flops": 1097015040, "contracted_svg": "contracted.svg"},
        "runs": runs,
        "baselines": {
            "row_mean": {"label": "Row-mean prior", "eval": baseline},
            "constant": {"label": "Constant mean", "eval": constant},
        },
        "stereo": {
            "raw": {
                "label": "SGBM raw",
                "eval": {"exact": metrics(0.18), "lidar": metrics(0.19)},
                "coverage": 0.84,
            },  # fmt: skip
            "post": {
                "label": "SGBM post",
                "eval": {"exact": metrics(0.19), "lidar": metrics(0.2)},
                "coverage": 1.0,
            },  # fmt: skip
            "seconds_per_megapixel": 0.35,
        },
        "best": "exp2",
        "speed": {"model_seconds_per_megapixel": 0.02, "model_fps": 50.0, "backend": "onnx"},
        "examples": examples,
        "ablation": {
            "setting": "exp2",
            "networks": networks,
            "merged": {
                "eval": runs["exp2"]["mean"],
                "parameters": 380783,
                "flops": 1097015040,
                "samples_per_s": 12.0,
                "train_seconds": 20.0,
            },  # fmt: skip
            "step_time": {
                "merged_seconds": 0.25,
                "separate_seconds": 0.55,
                "ratio": 0.25 / 0.55,
                "per_network": {f"net{i}": 0.06 for i in range(1, 9)},
                "batch": 4,
                "repeats": 10,
            },  # fmt: skip
        },
    }
    (root / "results.json").write_text(json.dumps(results, indent=1))
    return results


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
        self._table: str | None = None
        self._cell: list[str] | None = None
        self._bold = False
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
    """No script, no handler, no external URL; every image is an inline PNG or SVG."""
    out, text = render(study)
    assert out == study.parent / "report.html"
    page = Page(text)
    names = {tag for tag, _ in page.tags}
    assert not names & {"script", "link", "iframe", "object", "embed", "base", "form"}
    for tag, attrs in page.tags:
        for key, value in attrs:
            assert not key.startswith("on"), (tag, key)
            if key in ("src", "href"):
                assert value and value.startswith("data:"), (tag, key, value)
                head = value.partition(",")[0]  # the rest is base64, checked when decoded
                assert not any(s in head for s in ("http:", "https:", "//")), (tag, value[:80])
    images = decoded_images(page)
    # colour bar + 2 examples x (input, truth, stereo, 4 runs) + 4 loss charts + ablation loss
    # + ablation bars + speed + graph
    assert len(images) == 1 + 2 * 7 + 4 + 1 + 1 + 1 + 1
    for mime, data in images:
        if mime == "image/png":
            assert data.startswith(PNG)
            decoded = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
            assert decoded is not None and decoded.size > 0
        else:
            assert b"<svg" in data and b"<rect" in data
    assert "default-src 'none'" in text  # the policy forbids anything but data: images


def test_depth_maps_share_one_colour_scale(study: Path) -> None:
    """A depth panel has the size of its PNG; 0 m is gray, near red and far blue."""
    _, text = render(study)
    pngs = [d for mime, d in decoded_images(Page(text)) if mime == "image/png"]
    panels = [cv2.imdecode(np.frombuffer(d, np.uint8), cv2.IMREAD_COLOR) for d in pngs]
    truth = [p for p in panels if p.shape[:2] == (H, W) and (p[0] == 128).all()]
    assert len(truth) == 2  # the two ground truths: their first (invalid) rows are gray
    near, far = truth[0][2, 0], truth[0][-1, -1]  # BGR: 2.x m red, 79 m blue
    assert near[2] > 100 and near[0] < 50, near
    assert far[0] > 100 and far[2] < 50, far


def test_depth_colours_are_those_of_predict() -> None:
    """The page's colours are ``spdnnc predict``'s (one fixed 0-80 m scale); 0 m is gray."""
    from spdnn_compiler.runtime.infer.predict import colour_map
    from spdnn_compiler.runtime.study.figures import INVALID_RGB, colour_depth

    depth = np.linspace(0.5, 95.0, 40 * 60).reshape(40, 60)  # beyond 80 m too: clipped
    assert (colour_depth(depth) == colour_map(depth)[:, :60]).all()
    depth[3, 4] = 0.0
    assert tuple(colour_depth(depth)[3, 4]) == INVALID_RGB


def test_chart_text_disarms_mathtext() -> None:
    """Dollars are escaped, a leading underscore kept visible, control characters dropped."""
    from spdnn_compiler.runtime.study.figures import bar_chart, chart_text

    assert chart_text("a $x$ b") == r"a \$x\$ b"
    assert chart_text("_hidden") == " _hidden"
    assert chart_text("a\nb\x00") == "a b "
    assert len(chart_text("x" * 500)) <= 48
    assert bar_chart({MATH: 1.0, "_n": None}, ylabel=MATH, title=MATH).startswith(PNG)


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
    """RMSE against the exact truth: exp2 has the lowest mean (0.21), bold; SSIM: a baseline."""
    _, text = render(study)
    page = Page(text)
    header = page.header("table2-exact")
    assert header == [*LABELS.values(), "Row-mean prior", "Constant mean"]
    rmse = page.row("table2-exact", "RMSE")
    std = statistics.stdev([0.20, 0.22])
    assert rmse[1] == (f"0.2100 ± {std:.4f}", True)
    assert [bold for _, bold in rmse] == [False, True, False, False, False, False]
    assert rmse[3] == ("0.2400 ± 0.0000", False)
    assert rmse[4] == ("0.2500", False)  # a baseline has one value: no ±
    ssim = page.row("table2-exact", "SSIM")
    assert [bold for _, bold in ssim] == [False, False, False, False, True, False]
    psnr = page.row("table2-exact", "PSNR (dB)")  # higher is better: exp2's 17.90 dB
    assert [bold for _, bold in psnr] == [False, True, False, False, False, False]
    assert psnr[1][0].startswith("17.90 ± ")
    # Table 4: SGBM raw (RMSE 0.18) beats the best mono model and the baselines.
    assert page.header("table4-exact")[:3] == ["SGBM raw", "SGBM post", "Exp. 2 (best mono model)"]
    assert [b for _, b in page.row("table4-exact", "RMSE")] == [True, False, False, False, False]


def test_baselines_and_notes(study: Path) -> None:
    """A model that does not beat a baseline is named; the mean ± std note is there."""
    _, text = render(study)
    plain = html.unescape(text)
    assert "Cells are mean ± standard deviation over the seeds." in plain
    assert f"Exp. 3 {ATTR} does not beat the baseline Row-mean prior against the exact" in plain
    assert "Exp. 2 does not beat the baseline Row-mean prior against the exact ground truth on " \
           "SSIM (1 of 8)." in plain  # fmt: skip
    assert "Exp. 2 does not beat the baseline Constant mean" not in plain


def test_kitti_table_and_paper_rows(study: Path) -> None:
    """Table 5: the best model and the baselines per truth, the paper's rows marked apart."""
    _, text = render(study)
    page = Page(text)
    rows = page.tables["table5"]
    names = [r[0][0] for r in rows]
    paper = paper_numbers.TABLE5
    assert "Exp. 2 (best model)" in names and set(paper) <= set(names)
    assert names.index("Exp. 2 (best model)") < min(names.index(n) for n in paper)
    assert any(PAPER_NOTE in n for n in names)
    first = next(iter(paper))
    assert page.row("table5", first)[0][0] == f"{paper[first]['abs_rel']:.3f}"
    assert PAPER_NOTE in html.unescape(text)


def test_ablation_and_speed(study: Path) -> None:
    """The ablation table with the merged row, the step-time line, the speed sentences."""
    _, text = render(study)
    page = Page(text)
    merged = page.row("ablation", "SPDNN (merged)")
    assert merged[2] == ("0.2100", True)  # RMSE: merged 0.21 beats net1's 0.23
    assert merged[8][0] == "380,783"
    plain = html.unescape(text)
    assert "lower exact-truth RMSE (0.2100) than 8 of the 8 networks alone" in plain
    assert "merged 0.2500 s, the 8 networks one after another 0.5500 s; ratio 0.455 " \
           "(goal ≤ 0.5: met)" in plain  # fmt: skip
    assert "SPDNN here (onnx, batch 1): 0.02 s/MP, 50.0 images/s." in plain
    assert "SGBM here (matching and post-processing one pair): 0.35 s/MP." in plain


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
    results["model"]["contracted_svg"] = "../secret.svg"
    (study.parent / "secret.svg").write_text("<svg>secret</svg>")
    del results["speed"]
    (study / "results.json").write_text(json.dumps(results))
    _, text = render(study)
    plain = html.unescape(text)
    assert "The study ran no ablation" in plain
    assert "examples/nope.png is missing" in plain
    assert "no prediction for this example" in plain
    assert "../secret.svg is outside the study folder" in plain
    assert base64.b64encode(b"<svg>secret</svg>").decode() not in text
    assert "The model's speed was not measured." in plain
    results["examples"] = []
    results["runs"]["exp1"]["seeds"]["0"]["history"] = "garbage"
    results["baselines"] = 7
    (study / "results.json").write_text(json.dumps(results))
    _, text = render(study)
    assert "The study holds no example images." in text


def test_mean_and_std_from_the_seeds_when_absent(study: Path) -> None:
    """Without the runner's mean and std, the page computes them from the seeds."""
    results = json.loads((study / "results.json").read_text())
    for run in results["runs"].values():
        del run["mean"], run["std"]
    (study / "results.json").write_text(json.dumps(results))
    _, text = render(study)
    std = statistics.stdev([0.20, 0.22])
    assert Page(text).row("table2-exact", "RMSE")[1] == (f"0.2100 ± {std:.4f}", True)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (None, "holds no results.json of a study"),
        ('{"format": "other"}', "not the results of a study"),
        ("[1, 2]", "not the results of a study"),
        ('{"format": "spdnnc-study", "version": 9, "runs": {}}', "version 9 of the study"),
        ('{"format": "spdnnc-study", "version": 1, "runs": []}', "have no runs"),
        ('{"format": "spdnnc-study",\n "version": 1,', "not valid JSON"),
    ],
)
def test_bad_results_are_data_errors(tmp_path: Path, content: str | None, message: str) -> None:
    """A folder without a study's results.json is a DataError with a hint."""
    if content is not None:
        (tmp_path / "results.json").write_text(content)
    with pytest.raises(DataError) as info:
        write_report(tmp_path, tmp_path / "r.html")
    assert message in info.value.message
    assert info.value.hint
    assert not (tmp_path / "r.html").exists()
    if "JSON" in message:
        assert info.value.location is not None and info.value.location.line == 2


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
  document.title = (bad.length ? "bad " + bad.join(",") : "ok") + " " + imgs.length;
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
    cmd = [binary, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
           f"--user-data-dir={profile}", "--enable-logging=stderr", "--v=1", *args]  # fmt: skip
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
    dom = run_chromium(binary, tmp_path / "profile1", "--allow-file-access-from-files",
                       "--virtual-time-budget=10000", "--dump-dom",
                       (study.parent / "wrapper.html").as_uri())  # fmt: skip
    assert dom.returncode == 0, dom.stderr[-2000:]
    assert f"<title>ok {count}</title>" in dom.stdout, dom.stdout[:300]
    assert console_errors(dom.stderr) == []
    shot = tmp_path / "screenshot.png"
    res = run_chromium(binary, tmp_path / "profile2", f"--screenshot={shot}",
                       "--window-size=1400,3000", "--hide-scrollbars", report.as_uri())  # fmt: skip
    assert res.returncode == 0, res.stderr[-2000:]
    assert console_errors(res.stderr) == []
    image = cv2.imread(str(shot), cv2.IMREAD_COLOR)
    assert image is not None and image.shape[:2] == (3000, 1400)
    assert image.std() > 20  # not blank: text, tables and charts
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 200  # colour maps and charts
