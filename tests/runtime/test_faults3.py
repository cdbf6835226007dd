"""Faults and hostile files, round three (issue 30): one writer per folder, outputs that are
inputs, every output through one gate, honest counts. Each test reproduces one attack."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from spdnn_compiler.cli import main
from spdnn_compiler.errors import OutputError
from spdnn_compiler.runtime.lock import LOCK_NAME, folder_lock

HOLDER = """
import sys, time
sys.argv = ["spdnnc", "train", "--out", sys.argv[1], "(the first writer)"]
from spdnn_compiler.runtime.lock import folder_lock
with folder_lock(sys.argv[3]):
    print("locked", flush=True)
    time.sleep(120)
"""


def _run(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(main, list(args))
    assert "Traceback" not in result.output, result.output
    return result.exit_code, result.output


@contextmanager
def _held(folder: Path) -> Iterator[subprocess.Popen[str]]:
    """Another process holding ``folder``'s lock (as a first ``spdnnc train`` would)."""
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(folder)], text=True, stdout=subprocess.PIPE
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
        yield holder
    finally:
        holder.kill()
        holder.wait()


def _photo(path: Path, shape: tuple[int, ...], seed: int = 0) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    cv2.imwrite(str(path), (rng.random(shape) * 255).astype(np.uint8))
    return path


def _predict(spec: str, *args: str) -> tuple[int, str]:
    return _run("predict", spec, *args, "--random-weights", "--engine", "torch")


# -- one writer per folder ---------------------------------------------------------------------


def test_a_second_train_into_a_held_run_folder_is_refused(
    tiny_spec_path: str, tmp_path: Path
) -> None:
    run = tmp_path / "R"
    (tmp_path / "data").mkdir()
    with _held(run) as first:
        code, out = _run(
            "train",
            tiny_spec_path,
            "--data",
            str(tmp_path / "data"),
            "--out",
            str(run),
            "--epochs",
            "1",
        )
    assert code == 2, out  # was: both trained; the second claimed the first's best.pt
    assert f"another spdnnc is writing this run folder (PID {first.pid}: spdnnc train" in out
    assert not (run / "config.json").exists()


def test_the_lock_dies_with_its_holder(tmp_path: Path) -> None:
    folder = tmp_path / "R"
    with _held(folder) as first:
        with pytest.raises(OutputError, match=f"PID {first.pid}"):
            with folder_lock(folder):
                pass
        first.send_signal(signal.SIGKILL)
        first.wait()
        assert (folder / LOCK_NAME).is_file()  # left behind by kill -9, and not stale:
        with folder_lock(folder, "run folder"):
            assert (folder / LOCK_NAME).read_text().startswith('{"pid": ' + str(os.getpid()))
    assert not (folder / LOCK_NAME).exists()


def test_a_second_study_into_a_held_study_folder_is_refused(tmp_path: Path) -> None:
    study = Path("experiments/demo.yaml")
    if not study.is_file():
        pytest.skip("the demo study is not in this checkout")
    out = tmp_path / "O"
    with _held(out) as first:
        code, text = _run(
            "experiment", "run", str(study), "--data", str(tmp_path / "none"), "--out", str(out)
        )
    assert code == 2 and f"this study folder (PID {first.pid}" in text, text


def test_a_second_predict_into_a_held_folder_is_refused(
    tiny_spec_path: str, tmp_path: Path
) -> None:
    photo = _photo(tmp_path / "a.png", (20, 40))
    with _held(tmp_path / "out") as first:
        code, text = _predict(tiny_spec_path, str(photo), "-o", str(tmp_path / "out"))
    assert code == 2 and f"output folder (PID {first.pid}" in text, text
    assert not (tmp_path / "out" / "a_depth.png").exists()


# -- outputs never alias inputs ------------------------------------------------------------------


def test_predict_into_its_input_folder_never_reads_or_replaces_what_it_wrote(
    tiny_spec_path: str, tmp_path: Path
) -> None:
    folder = tmp_path / "kc"
    photo = _photo(folder / "000000.png", (20, 40))
    before = photo.read_bytes()
    for _ in range(2):  # was: the second run read 000000_depth.png as a photo
        code, text = _predict(tiny_spec_path, str(folder), "-o", str(folder))
        assert code == 0, text
    names = sorted(p.name for p in folder.iterdir())
    assert names == ["000000.png", "000000_color.png", "000000_depth.png"]
    assert photo.read_bytes() == before
    code, text = _predict(tiny_spec_path, str(folder / "*_depth.png"), "-o", str(tmp_path / "o"))
    assert code == 2 and "1 file(s) named as predict's own outputs" in text, text


def test_predict_skips_its_output_folder_inside_a_folder_it_reads(
    tiny_spec_path: str, tmp_path: Path
) -> None:
    photos = tmp_path / "photos"
    _photo(photos / "a.png", (20, 40))
    for _ in range(2):
        code, text = _predict(tiny_spec_path, str(photos), "-o", str(photos / "preds"), "-r")
        assert code == 0, text
    assert sorted(p.name for p in (photos / "preds").iterdir()) == ["a_color.png", "a_depth.png"]


def test_an_output_that_is_an_input_is_refused_before_anything_runs(
    tiny_spec_path: str, tmp_path: Path
) -> None:
    a = _photo(tmp_path / "d" / "a.png", (20, 40))
    b = _photo(tmp_path / "d" / "a_depth.png", (20, 40), seed=1)  # named explicitly: an input
    before = b.read_bytes()
    code, text = _predict(tiny_spec_path, str(a), str(b), "-o", str(tmp_path / "d"))
    assert code == 2 and "the output would replace the input" in text, text
    assert b.read_bytes() == before  # was: replaced before it was read


def test_a_run_folder_inside_the_data_folder_is_refused(
    tiny_spec_path: str, tmp_path: Path
) -> None:
    data = tmp_path / "data"
    data.mkdir()
    (tmp_path / "link").symlink_to(data)
    code, out = _run(
        "train",
        tiny_spec_path,
        "--data",
        str(data),
        "--out",
        str(tmp_path / "link" / "run"),
        "--epochs",
        "1",
    )
    assert code == 2 and "the run folder lies inside one of the command's inputs" in out, out
    assert list(data.iterdir()) == []  # was: the run's files written into the data folder


def test_an_over_long_output_name_is_found_before_the_batch_starts(
    tiny_spec_path: str, tmp_path: Path
) -> None:
    first = _photo(tmp_path / "in" / "a.png", (20, 40))
    long = _photo(tmp_path / "in" / ("x" * 250 + ".png"), (20, 40))  # + _depth.png: 260 bytes
    code, text = _predict(tiny_spec_path, str(first), str(long), "-o", str(tmp_path / "out"))
    assert code == 2 and "longer than the file system allows (255 bytes)" in text, text
    assert not (tmp_path / "out").exists()  # was: a.png's files written, then the abort


def test_control_characters_in_file_names_are_escaped_in_every_echo(
    tiny_spec_path: str, tmp_path: Path
) -> None:
    photo = _photo(tmp_path / "a\x1b]0;pwned\x07.png", (20, 40))
    code, text = _predict(tiny_spec_path, str(photo), "-o", str(tmp_path / "out"))
    assert code == 0, text
    assert "\x1b" not in text and "\x07" not in text and "\\x1b]0;pwned\\x07" in text


# -- eval --pred counts, report -o --------------------------------------------------------------


def test_eval_pred_warns_of_missing_predictions_and_strict_refuses(tmp_path: Path) -> None:
    from spdnn_compiler.runtime.data.io import write_png16

    rng = np.random.default_rng(0)
    for name in "abcd":
        write_png16(tmp_path / "gt" / f"{name}.png", rng.uniform(2, 60, (8, 12)))
    write_png16(tmp_path / "pred" / "b_depth.png", rng.uniform(2, 60, (8, 12)))
    code, text = _run("eval", "--pred", str(tmp_path / "pred"), "--gt-dir", str(tmp_path / "gt"))
    assert code == 0 and "1 images" in text, text
    assert "warning: 3 of 4 ground-truth images have no prediction (first: a.png)" in text
    code, text = _run(
        "eval", "--pred", str(tmp_path / "pred"), "--gt-dir", str(tmp_path / "gt"), "--strict"
    )
    assert code == 2 and "3 of 4 ground-truth images have no prediction" in text, text


def _study_folder(tmp_path: Path) -> Path:
    study = tmp_path / "O"
    (study / "runs" / "a" / "seed0").mkdir(parents=True)
    (study / "results.json").write_bytes(Path("results/paper/results.json").read_bytes())
    (study / "runs" / "a" / "seed0" / "best.pt").write_bytes(b"weights")
    return study


@pytest.mark.parametrize("name", ["runs/a/seed0/best.pt", "tables.txt", "results.json"])
def test_report_may_not_replace_a_file_of_the_study(tmp_path: Path, name: str) -> None:
    study = _study_folder(tmp_path)
    (study / "tables.txt").write_text("tables")
    before = (study / name).read_bytes()
    code, text = _run("report", str(study), "-o", str(study / name))
    assert code == 2 and "the report would replace a file of the study" in text, text
    assert (study / name).read_bytes() == before  # was: the checkpoint replaced by HTML


def test_report_and_study_outputs_that_are_symlink_loops_are_named(tmp_path: Path) -> None:
    study = _study_folder(tmp_path)
    loop = tmp_path / "loop.html"
    loop.symlink_to(loop)
    code, text = _run("report", str(study), "-o", str(loop))
    assert code == 2 and "loop.html: cannot write: Too many levels of symbolic links" in text, text
    out = tmp_path / "loop"
    out.symlink_to(out)
    code, text = _run(
        "experiment",
        "run",
        "experiments/demo.yaml",
        "--data",
        str(tmp_path / "d"),
        "--out",
        str(out),
    )
    assert code == 2 and "cannot create the study folder: a symlink loop" in text, text
    code, text = _run(
        "experiment",
        "run",
        "experiments/demo.yaml",
        "--data",
        str(tmp_path),
        "--out",
        str(tmp_path / "inside"),
    )
    assert code == 2 and "the study folder lies inside one of the command's inputs" in text


def test_eval_json_and_export_never_replace_an_input(tiny_spec_path: str, tmp_path: Path) -> None:
    from spdnn_compiler.runtime.data.io import write_png16

    write_png16(tmp_path / "gt" / "a.png", np.full((8, 12), 10.0))
    write_png16(tmp_path / "pred" / "a_depth.png", np.full((8, 12), 11.0))
    before = (tmp_path / "gt" / "a.png").read_bytes()
    code, text = _run(
        "eval",
        "--pred",
        str(tmp_path / "pred"),
        "--gt-dir",
        str(tmp_path / "gt"),
        "--json",
        str(tmp_path / "gt" / "a.png"),
    )
    assert code == 2 and "the --json file lies inside one of the command's inputs" in text, text
    assert (tmp_path / "gt" / "a.png").read_bytes() == before
    spec = Path(tiny_spec_path).read_bytes()
    code, text = _run("export", tiny_spec_path, "-o", tiny_spec_path)
    assert code == 2 and "the ONNX file is one of the command's inputs" in text, text
    assert Path(tiny_spec_path).read_bytes() == spec


def test_predicts_first_line_comes_before_torch_is_imported(tmp_path: Path) -> None:
    """The first progress line is printed after the inputs are listed, before the ~4 s import of
    torch that loading a model needs (issue 29: one photo printed nothing for 9 s)."""
    _photo(tmp_path / "a.png", (20, 40))
    code = (
        "import sys\n"
        "from spdnn_compiler.runtime.infer.sources import expand\n"
        "from spdnn_compiler.runtime.infer import video\n"
        f"assert len(expand([{str(tmp_path)!r}])) == 1\n"
        "assert 'torch' not in sys.modules, 'torch imported before the first line'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_the_study_and_train_echo_escapes_control_characters(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from spdnn_compiler.runtime.options import echo

    echo("runs/a\x1b]0;pwned\x07/seed0: training\ntable line\tcell")
    out = capsys.readouterr().out
    assert out == "runs/a\\x1b]0;pwned\\x07/seed0: training\ntable line\\tcell\n"


def test_auto_picks_torch_for_a_few_images_and_keeps_a_named_engine() -> None:
    from spdnn_compiler.runtime.infer.sources import SMALL_WORK, Source, engine_for_work

    photos = [Source(Path(f"{i}.png"), str(i), False) for i in range(SMALL_WORK + 1)]
    clip = Source(Path("clip.mp4"), "clip", True)
    assert engine_for_work("auto", photos[:1]) == "torch"  # was: OpenVINO built for one photo
    assert engine_for_work("auto", photos[:SMALL_WORK]) == "torch"
    assert engine_for_work("auto", photos) == "auto"
    assert engine_for_work("auto", [photos[0], clip]) == "auto"
    assert engine_for_work("onnxruntime", photos[:1]) == "onnxruntime"
