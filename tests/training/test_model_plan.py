"""Which model a run trains: spec files, an emitted model.py (its SPEC), or hand-written code."""

from __future__ import annotations

import ast
import importlib.util
from pathlib import Path

import torch

from spdnn_compiler.runtime.model.plan import plan_from_file, plan_from_specs, resolve

ROOT = Path(__file__).resolve().parents[2]
MODEL = ROOT / "generated" / "model.py"


def _emitted_module() -> torch.nn.Module:
    spec = importlib.util.spec_from_file_location("generated_model", MODEL)
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.SPDNN()


def test_emitted_model_is_rebuilt_from_its_spec_with_the_same_weights_layout() -> None:
    plan = plan_from_file(MODEL)
    assert not plan.hand_written and "name: merged" in (plan.spec_yaml or "")
    from spdnn_compiler.runtime.model.build import instantiate

    canonical, emitted = instantiate(plan).eval(), _emitted_module().eval()
    shapes = {k: v.shape for k, v in emitted.state_dict().items()}
    assert {k: v.shape for k, v in canonical.state_dict().items()} == shapes
    canonical.load_state_dict(emitted.state_dict())
    x = torch.rand(2, 1, 80, 264)
    with torch.no_grad():
        assert torch.equal(canonical(x), emitted(x))


def test_spec_files_and_the_emitted_file_plan_the_same_code() -> None:
    specs = sorted(str(p) for p in (ROOT / "specs" / "paper").glob("*.yaml"))
    assert plan_from_specs(specs).source_sha256 == plan_from_file(MODEL).source_sha256


def test_the_spec_is_read_without_running_the_file(tmp_path: Path) -> None:
    text = MODEL.read_text().replace("import torch\n", "raise SystemExit('ran')\nimport torch\n", 1)
    path = tmp_path / "model.py"
    path.write_text(text)
    plan = plan_from_file(path)  # would raise SystemExit if the file were executed
    assert not plan.hand_written
    tree = ast.parse(MODEL.read_text())
    assert "SPEC" in {
        t.id
        for s in tree.body
        if isinstance(s, ast.Assign)
        for t in s.targets
        if isinstance(t, ast.Name)
    }


def test_a_file_without_spec_is_hand_written(tmp_path: Path) -> None:
    path = tmp_path / "net.py"
    path.write_text("import torch\n")
    plan = resolve([str(path)])
    assert plan.hand_written and plan.module_file == str(path)
