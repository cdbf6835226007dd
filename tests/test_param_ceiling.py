"""The parameter ceiling is what the machine can hold (issue 18, item 5, compiler side)."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from spdnn_compiler import limits
from spdnn_compiler.cli import main
from spdnn_compiler.errors import ModelError


def _dense(units: int, size: int = 80) -> str:
    return f"input: {{height: {size}, width: {size}}}\nlayers: [{units}F, {units}F]\noutput: 1F\n"


@pytest.fixture
def small_machine(monkeypatch: pytest.MonkeyPatch) -> None:
    """A machine of 8 GB: the cap is 2e9 float32 weights, the warning above 2.5e8 parameters."""
    monkeypatch.setenv(limits.ENV, "1")  # recorded, so that --max-params is undone afterwards
    monkeypatch.delenv(limits.ENV)
    monkeypatch.setattr(limits, "physical_memory", lambda: 8 * 10**9)
    monkeypatch.setattr(limits, "available_memory", lambda: 4 * 10**9)


@pytest.mark.usefixtures("small_machine")
def test_the_cap_is_the_machines_memory_and_the_flag_lifts_it(tmp_path: Path) -> None:
    spec = tmp_path / "big.yaml"
    spec.write_text(_dense(50_000))  # 6400·5e4 + 5e4² ≈ 2.8e9 parameters > 2e9
    refused = CliRunner().invoke(main, ["explain", str(spec)])
    assert refused.exit_code == 2, refused.output
    assert "more than the 2,000,000,000 this machine's 8.0 GB of memory can hold" in refused.output
    assert "--max-params" in refused.output
    lifted = CliRunner().invoke(main, ["--max-params", "1e10", "explain", str(spec)])
    assert lifted.exit_code == 0, lifted.output
    assert "training it needs about 45.1 GB" in lifted.output and "564%" in lifted.output
    bad = CliRunner().invoke(main, ["--max-params", "-3", "explain", str(spec)])
    assert bad.exit_code == 2 and "must be a positive number" in bad.output


@pytest.mark.usefixtures("small_machine")
def test_a_share_of_memory_warns_and_a_small_model_does_not(tmp_path: Path) -> None:
    (tmp_path / "mid.yaml").write_text(_dense(10_000))  # 1.64e8 params: 2.6 GB to train, 33 %
    (tmp_path / "warm.yaml").write_text(_dense(16_000))  # 3.58e8 params: 5.7 GB, 72 %
    mid = CliRunner().invoke(main, ["explain", str(tmp_path / "mid.yaml")])
    assert mid.exit_code == 0 and "warning" not in mid.output
    warm = CliRunner().invoke(main, ["explain", str(tmp_path / "warm.yaml")])
    assert warm.exit_code == 0 and "warning: the merged model has 358," in warm.output
    assert "72% of this machine's 8.0 GB" in warm.output


@pytest.mark.usefixtures("small_machine")
def test_a_checkpoints_spec_gets_a_memory_estimate_before_allocation() -> None:
    pytest.importorskip("torch")
    from spdnn_compiler.runtime.model.plan import plan_from_spec_yaml

    wide = (
        "name: wide\ninput: {channels: 3, height: 16384, width: 16384}\n"
        "layers: [{label: 1C, filters: 8}]\n"
    )
    with pytest.raises(ModelError) as info:
        plan_from_spec_yaml(wide + "output: 1C\n", "ckpt.pt")
    message = info.value.message
    assert (
        message.startswith("the model needs about ") and "more than the 4.0 GB available" in message
    )
    assert info.value.location is not None and info.value.location.file == "ckpt.pt"
