"""Small jobs start quickly: ``auto`` is torch for a few images, a torch engine built for at most
FEW_IMAGES images skips the concat split (and agrees with the full rewrite), no path imports
sympy, eval names its split before torch loads (a terminal or not), and eval --pred reports its
progress in a log."""

from __future__ import annotations

import json
import os
import pty
import select
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from click.testing import CliRunner
from torch import nn

from spdnn_compiler.cli import main
from spdnn_compiler.runtime.infer.engines import CACHED_WORK, SMALL_WORK, by_work
from spdnn_compiler.runtime.infer.engines.factory import make_engine
from spdnn_compiler.runtime.infer.engines.torch_engine import FEW_IMAGES
from spdnn_compiler.runtime.infer.sources import Source, Work, job_images, job_work
from spdnn_compiler.runtime.infer.split import SplitConv
from spdnn_compiler.runtime.model.load import Loaded, load_for_inference

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def paper() -> Loaded:
    """The paper model (two 64-channel concatenations) with trained-looking batch norms."""
    loaded = load_for_inference([str(ROOT / "generated" / "model.py")])
    g = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for m in loaded.model.modules():
            if isinstance(m, nn.BatchNorm2d):
                assert m.running_mean is not None and m.running_var is not None
                m.running_mean.copy_(torch.randn(m.num_features, generator=g) * 0.5)
                m.running_var.copy_(torch.rand(m.num_features, generator=g) * 2 + 0.1)
                m.weight.copy_(torch.randn(m.num_features, generator=g))
    return loaded


def _splits(engine: object) -> int:
    return sum(isinstance(m, SplitConv) for m in engine.model.modules())  # type: ignore[attr-defined]


def test_a_few_images_skip_the_split_and_agree_with_the_full_rewrite(paper: Loaded) -> None:
    quick = make_engine(paper.model, 1, paper.size, "torch", images=1)
    full = make_engine(paper.model, 1, paper.size, "torch", images=None)
    assert quick.settings()["rewrite"] == "folded" and _splits(quick) == 0
    assert full.settings()["rewrite"] == "split" and _splits(full) == 2
    x = torch.rand(2, 1, *paper.size, generator=torch.Generator().manual_seed(3)).numpy()
    with torch.inference_mode():
        eager = paper.model.eval()(torch.from_numpy(x)).numpy()
    assert float(np.std(eager)) > 1e-3  # the output varies, so agreement means something
    assert np.abs(quick(x) - full(x)).max() <= 1e-5
    assert np.abs(quick(x) - eager).max() <= 1e-5


def test_the_split_starts_at_more_than_few_images(paper: Loaded) -> None:
    at = make_engine(paper.model, 1, paper.size, "torch", images=FEW_IMAGES)
    above = make_engine(paper.model, 1, paper.size, "torch", images=FEW_IMAGES + 1)
    assert (at.settings()["rewrite"], above.settings()["rewrite"]) == ("folded", "split")


def test_auto_is_torch_up_to_small_work_and_a_named_engine_is_kept() -> None:
    assert by_work("auto", 1) == "torch"
    assert by_work("auto", SMALL_WORK) == "torch"
    assert by_work("auto", SMALL_WORK + 1) == "auto"
    assert by_work("auto", None) == "auto"  # unknown or many (a video)
    assert by_work("openvino", 1) == "openvino"
    photo, clip = Source(Path("a.png"), "a", False), Source(Path("c.mp4"), "c", True)
    assert job_images([photo, photo]) == 2 and job_images([photo, clip]) is None
    # predict's one count of its sources: the engine and the images it is built for
    assert job_work("auto", [photo, photo]) == Work("torch", 2)
    assert job_work("auto", [photo, clip]) == Work("auto", None)
    assert job_work("openvino", [photo]) == Work("openvino", 1)
    assert job_work("auto", [photo] * (CACHED_WORK + 1), exported=True).engine == "auto"


FRESH = """
import sys
from spdnn_compiler.cli import main
try:
    main(sys.argv[1:-1], standalone_mode=False)  # the last argument: the model, for below
finally:
    print("sympy" in sys.modules, "torch.fx.experimental.symbolic_shapes" in sys.modules)
from spdnn_compiler.runtime.infer.engines.common import rewrite
from spdnn_compiler.runtime.model.load import load_for_inference
paper = load_for_inference([sys.argv[-1]])
rewrite(paper.model, 1, paper.size)  # the full rewrite, for many images
print("sympy" in sys.modules, "torch.fx.experimental.symbolic_shapes" in sys.modules)
"""


def test_a_one_photo_predict_and_the_full_rewrite_import_no_sympy(tmp_path: Path) -> None:
    photo = tmp_path / "photo.png"
    rng = np.random.default_rng(0)
    cv2.imwrite(str(photo), (rng.random((60, 200)) * 255).astype(np.uint8))
    model = str(ROOT / "generated" / "model.py")
    args = ["predict", model, str(photo), "-o", str(tmp_path / "out"), "--random-weights"]
    done = subprocess.run(
        [sys.executable, "-c", FRESH, *args, model], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "out" / "photo_depth.png").is_file()
    assert done.stdout.splitlines()[-2:] == ["False False", "False False"]


def _terminal_stderr(cmd: list[str]) -> str:
    """What ``cmd`` writes to stderr when that is a terminal (a pseudo-terminal here)."""
    main_fd, child_fd = pty.openpty()
    try:
        subprocess.run(cmd, stdin=subprocess.DEVNULL, stderr=child_fd, timeout=120, check=False)
    finally:
        os.close(child_fd)
    chunks = []
    while select.select([main_fd], [], [], 1.0)[0]:
        try:
            chunk = os.read(main_fd, 65536)
        except OSError:  # EIO: the terminal's other end is closed and drained
            break
        if not chunk:
            break
        chunks.append(chunk)
    os.close(main_fd)
    return b"".join(chunks).decode()


def test_eval_names_its_split_before_loading_the_model_on_a_terminal_or_not(
    synth_dir: Path, tmp_path: Path
) -> None:
    train = json.loads((synth_dir / "manifest.json").read_text())["split"]["train"]
    broken = tmp_path / "broken.pt"
    broken.write_bytes(b"not a checkpoint")
    args = ["eval", str(broken), "--data", str(synth_dir), "--split", "train"]
    first, *rest = _terminal_stderr([sys.executable, "-m", "spdnn_compiler", *args]).splitlines()
    assert first == f"eval: {len(train)} image(s), train split of {synth_dir}; loading {broken} ..."
    assert str(broken) in "\n".join(rest)  # the model's error, after the first line
    cmd = [sys.executable, "-m", "spdnn_compiler", *args]
    plain = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    head, tail = plain.stderr.split("\n", 1)
    assert head == first and str(broken) in tail  # a log, too, shows that eval started


START = """
import sys
from spdnn_compiler.runtime.infer.cli import eval_start_line
from spdnn_compiler.runtime.infer.options import EvalOptions
print(eval_start_line(EvalOptions(checkpoint=sys.argv[1], data=sys.argv[2], split="train")))
print(eval_start_line(EvalOptions(checkpoint=sys.argv[1], data=sys.argv[1], split="train")))
print("torch" in sys.modules)
"""


def test_the_first_line_loads_no_torch_and_leaves_a_bad_folder_to_its_turn(
    synth_dir: Path, tmp_path: Path
) -> None:
    model = tmp_path / "model.pt"
    model.write_bytes(b"x")
    cmd = [sys.executable, "-c", START, str(model), str(synth_dir)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=True)
    counted, uncounted, torch_loaded = done.stdout.splitlines()
    assert counted.startswith("eval: ") and " image(s), train split of " in counted
    assert uncounted == f"eval: train split of {model}; loading {model} ..."  # not a data folder
    assert torch_loaded == "False"


def test_eval_of_a_small_split_runs_on_torch(
    synth_dir: Path, tiny_spec_path: str, tmp_path: Path
) -> None:
    out = tmp_path / "eval.json"
    args = ["eval", tiny_spec_path, "--data", str(synth_dir), "--split", "train"]
    result = CliRunner().invoke(main, [*args, "--random-weights", "--json", str(out)])
    assert result.exit_code == 0, result.output
    assert json.loads(out.read_text())["engine"]["engine"] == "torch"


def test_eval_of_prediction_files_reports_progress_in_a_log(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from spdnn_compiler.runtime import progress
    from spdnn_compiler.runtime.data.io import write_png16
    from spdnn_compiler.runtime.infer.lidar_eval import evaluate_folders

    rng = np.random.default_rng(0)
    for name in "abc":
        write_png16(tmp_path / "gt" / f"{name}.png", rng.uniform(2, 60, (8, 12)))
        write_png16(tmp_path / "pred" / f"{name}_depth.png", rng.uniform(2, 60, (8, 12)))
    monkeypatch.setattr(progress, "PLAIN_PROGRESS_S", 0.0)  # a line at every image
    result = evaluate_folders(str(tmp_path / "pred"), str(tmp_path / "gt"))
    lines = capsys.readouterr().err.splitlines()  # stderr is not a terminal here
    assert result.images == 3
    assert [line.split(",")[0] for line in lines] == [f"eval: {i}/3 images" for i in (1, 2, 3)]
