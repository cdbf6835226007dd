"""spdnnc inherit: the merged model's starting weights from its parts, element by element."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from click.testing import CliRunner

from spdnn_compiler.cli import main
from spdnn_compiler.errors import ModelError
from spdnn_compiler.runtime.model import checkpoint
from spdnn_compiler.runtime.model.build import instantiate
from spdnn_compiler.runtime.model.checkpoint import Checkpoint
from spdnn_compiler.runtime.model.config import TrainConfig
from spdnn_compiler.runtime.model.initfile import load_init
from spdnn_compiler.runtime.model.plan import plan_from_specs
from spdnn_compiler.runtime.train.inherit import inherit

SPEC = """\
name: {name}
input: {{channels: 1, height: 16, width: 48}}
defaults: {{filters: {filters}}}
layers: [3C, 3C{pool}P, 3C]
"""


def _spec(folder: Path, name: str, pool: int, filters: int = 4) -> str:
    path = folder / f"{name}.yaml"
    path.write_text(SPEC.format(name=name, pool=pool, filters=filters))
    return str(path)


def _part(spec: str, seed: int, out: Path) -> tuple[str, dict[str, torch.Tensor]]:
    """A 'trained' part: its canonical model with random weights and batch-norm statistics."""
    plan = plan_from_specs([spec])
    model = instantiate(plan)
    generator = torch.Generator().manual_seed(seed)
    state = {}
    for key, value in model.state_dict().items():
        if value.is_floating_point():
            value = torch.rand(value.shape, generator=generator) + (0.5 if "var" in key else 0)
        state[key] = value
    path = out / f"{Path(spec).stem}.pt"
    config = TrainConfig(data="data", out="run", model=[spec])
    part = Checkpoint(config, state, plan.source_sha256, spec_yaml=plan.spec_yaml)
    checkpoint.save(path, part)
    return str(path), state


@pytest.fixture
def parts(tmp_path: Path) -> dict[str, object]:
    a, b = _spec(tmp_path, "a", 2), _spec(tmp_path, "b", 4)
    (a_ckpt, a_state), (b_ckpt, b_state) = _part(a, 1, tmp_path), _part(b, 2, tmp_path)
    return {"specs": [a, b], "ckpts": {"a": a_ckpt, "b": b_ckpt}, "a": a_state, "b": b_state}


def test_mapping_element_by_element(parts: dict) -> None:
    # merged: A (3C,1) shared; B (3C2P,2) of a; C (3C4P,2) of b; D (3C,3) shared, fed by B and C
    # (4 + 4 channels, letter order); the output (3C,4) shared. In a alone, (3C,3) is C_3C.
    result = inherit(parts["specs"], parts["ckpts"])
    s, a, b = result.state, parts["a"], parts["b"]
    assert torch.allclose(s["A_3C.0.weight"], (a["A_3C.0.weight"] + b["A_3C.0.weight"]) / 2)
    for key in ("weight", "bias", "running_mean", "running_var"):
        expected = (a[f"A_3C.1.{key}"].double() + b[f"A_3C.1.{key}"].double()) / 2
        assert torch.allclose(s[f"A_3C.1.{key}"].double(), expected)
    assert torch.equal(s["B_3C2P.0.weight"], a["B_3C2P.0.weight"])  # one part: its own layer
    assert torch.equal(s["C_3C4P.0.weight"], b["B_3C4P.0.weight"])
    d = s["D_3C.0.weight"]
    assert d.shape == (4, 8, 3, 3)
    assert torch.allclose(d[:, :4], a["C_3C.0.weight"] / 2)  # a's input B, scaled by 1/2
    assert torch.allclose(d[:, 4:], b["C_3C.0.weight"] / 2)  # b's input C
    assert torch.allclose(
        s["output_3C.0.bias"], (a["output_3C.0.bias"] + b["output_3C.0.bias"]) / 2
    )
    assert result.random == [] and result.sources["D"] == ["a", "b"]


def test_pre_activation_is_the_mean_of_the_parts(parts: dict) -> None:
    """At node D, the merged conv of the concatenated inputs equals the mean of the parts' convs."""
    result = inherit(parts["specs"], parts["ckpts"])
    xb, xc = torch.rand(2, 4, 16, 48), torch.rand(2, 4, 16, 48)
    conv = torch.nn.functional.conv2d
    merged = conv(torch.cat([xb, xc], 1), result.state["D_3C.0.weight"], padding=1)
    mean = (conv(xb, parts["a"]["C_3C.0.weight"], padding=1)
            + conv(xc, parts["b"]["C_3C.0.weight"], padding=1)) / 2  # fmt: skip
    assert torch.allclose(merged, mean, atol=1e-5)


def test_one_network_reproduces_the_part_exactly(parts: dict) -> None:
    spec = parts["specs"][0]
    result = inherit([spec], {"a": parts["ckpts"]["a"]})
    merged = instantiate(plan_from_specs([spec])).eval()
    merged.load_state_dict(result.state)
    part = instantiate(plan_from_specs([spec])).eval()
    part.load_state_dict(parts["a"])
    x = torch.rand(3, 1, 16, 48)
    with torch.no_grad():
        assert torch.equal(merged(x), part(x))


def test_uncovered_nodes_keep_random_weights(parts: dict) -> None:
    result = inherit(parts["specs"], {"a": parts["ckpts"]["a"]})
    assert result.random == ["C"]
    assert torch.equal(result.state["D_3C.0.weight"][:, 4:], torch.zeros(4, 4, 3, 3))


def test_errors_name_the_network_and_layer(parts: dict, tmp_path: Path) -> None:
    with pytest.raises(ModelError, match="'z' is not one of the merged networks"):
        inherit(parts["specs"], {"z": parts["ckpts"]["a"]})
    with pytest.raises(ModelError, match="network 'a' has no layer 3C2P at distance 2"):
        inherit(parts["specs"], {"a": parts["ckpts"]["b"]})
    wide = tmp_path / "wide"
    wide.mkdir()
    ckpt, _ = _part(_spec(wide, "a", 2, filters=6), 3, wide)
    with pytest.raises(ModelError, match="network 'a', layer 3C at distance 1: weight of shape"):
        inherit(parts["specs"], {"a": ckpt})


def test_cli_inherit_then_train_from_it(parts: dict, tmp_path: Path, train_data: Path) -> None:
    init = tmp_path / "init.pt"
    args = ["inherit", *parts["specs"], "--from", f"a={parts['ckpts']['a']}", "-o", str(init)]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    assert "random initialisation (no part given covers them): C" in result.output
    plan = plan_from_specs(parts["specs"])
    assert torch.equal(load_init(str(init), plan.source_sha256)["B_3C2P.0.weight"],
                       parts["a"]["B_3C2P.0.weight"])  # fmt: skip
    run = tmp_path / "run"
    args = [
        "train",
        *parts["specs"],
        "--data",
        str(train_data),
        "--out",
        str(run),
        "--epochs",
        "1",
        "--workers",
        "0",
        "--init",
        str(init),
        "--lr",
        "1e-9",
        "--momentum",
        "0",
    ]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    trained = torch.load(run / "last.pt", weights_only=True)["model"]
    assert torch.allclose(trained["B_3C2P.0.weight"], parts["a"]["B_3C2P.0.weight"], atol=1e-6)
    bad = CliRunner().invoke(
        main,
        [
            "train",
            parts["specs"][0],
            "--data",
            str(train_data),
            "--out",
            str(tmp_path / "r2"),
            "--init",
            str(init),
        ],
    )
    assert bad.exit_code == 2 and "built for another merged model" in bad.output
    bad = CliRunner().invoke(main, ["inherit", *parts["specs"], "--from", "a", "-o", "x.pt"])
    assert bad.exit_code == 2 and "NAME=CKPT" in bad.output


def _tampered(parts: dict, tmp_path: Path, key: str, value: torch.Tensor) -> str:
    """Part a's checkpoint with one tensor replaced (still a valid checkpoint otherwise)."""
    ckpt = checkpoint.load(parts["ckpts"]["a"])
    ckpt.model[key] = value
    path = tmp_path / f"tampered-{key}.pt"
    checkpoint.save(path, ckpt)
    return str(path)


@pytest.mark.parametrize(
    ("key", "value", "shown"),
    [
        ("A_3C.1.running_mean", torch.zeros(5), "(5,) torch.float32, the model's (4,)"),
        ("A_3C.1.running_var", torch.ones(4, 1), "(4, 1) torch.float32, the model's (4,)"),
        ("B_3C2P.0.weight", torch.zeros(4, 3, 3, 3), "(4, 3, 3, 3) torch.float32"),
        ("A_3C.1.num_batches_tracked", torch.tensor(1.5), "() torch.float32, the model's () "),
        ("output_3C.0.bias", torch.zeros(1, dtype=torch.float64), "(1,) torch.float64"),
    ],
)
def test_cli_refuses_a_part_tensor_that_does_not_fit(
    parts: dict, tmp_path: Path, key: str, value: torch.Tensor, shown: str
) -> None:
    bad = _tampered(parts, tmp_path, key, value)
    init = tmp_path / "init.pt"
    for given in ({"a": bad}, {"a": bad, "b": parts["ckpts"]["b"]}):  # alone, and averaged
        args = ["inherit", *parts["specs"], "-o", str(init)]
        for name, path in given.items():
            args += ["--from", f"{name}={path}"]
        result = CliRunner().invoke(main, args)
        assert result.exit_code == 2, result.output
        assert f"network 'a': the checkpoint's {key} is {shown}" in result.output
        assert result.output.startswith(f"{bad}: ") and "Traceback" not in result.output
        assert not init.exists() and not list(tmp_path.glob(".init.pt*"))


def test_cli_refuses_to_overwrite_an_input(parts: dict, tmp_path: Path) -> None:
    link = tmp_path / "link.pt"
    link.symlink_to(parts["ckpts"]["a"])
    for output in (parts["ckpts"]["a"], str(link), parts["specs"][1]):
        before = Path(output).read_bytes()
        args = ["inherit", *parts["specs"], "--from", f"a={parts['ckpts']['a']}", "-o", output]
        result = CliRunner().invoke(main, args)
        assert result.exit_code == 2, result.output
        assert f"{output}: refusing to overwrite an input" in result.output
        assert Path(output).read_bytes() == before
