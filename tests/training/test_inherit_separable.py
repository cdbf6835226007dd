"""spdnnc inherit for depthwise-separable convs (``kD``): the depthwise filters of each input
come from the parts that have that input, the pointwise weights are shared by input as a
conv's are, so a merged node computes the mean of its parts' pre-activations."""

from __future__ import annotations

from pathlib import Path

import torch

from spdnn_compiler.runtime.model import checkpoint
from spdnn_compiler.runtime.model.build import instantiate
from spdnn_compiler.runtime.model.checkpoint import Checkpoint
from spdnn_compiler.runtime.model.config import TrainConfig
from spdnn_compiler.runtime.model.plan import plan_from_specs
from spdnn_compiler.runtime.train.inherit import inherit

SPEC = """\
name: {name}
input: {{channels: 1, height: 16, width: 48}}
defaults: {{filters: 4}}
layers: {layers}
"""


def _part(folder: Path, name: str, layers: str, seed: int) -> tuple[str, str, dict]:
    """A part's spec and a 'trained' checkpoint of it: random weights and statistics."""
    spec = folder / f"{name}.yaml"
    spec.write_text(SPEC.format(name=name, layers=layers))
    plan = plan_from_specs([str(spec)])
    generator = torch.Generator().manual_seed(seed)
    state = {}
    for key, value in instantiate(plan).state_dict().items():
        if value.is_floating_point():
            value = torch.rand(value.shape, generator=generator) + (0.5 if "var" in key else 0)
        state[key] = value
    path = folder / f"{name}.pt"
    config = TrainConfig(data="data", out="run", model=[str(spec)])
    checkpoint.save(path, Checkpoint(config, state, plan.source_sha256, spec_yaml=plan.spec_yaml))
    return str(spec), str(path), state


def test_separable_weights_are_sliced_by_input(tmp_path: Path) -> None:
    # merged: A (3C,1) shared; B (3D2P,2) of a; C (3D4P,2) of b; D (3D,3) shared, fed by B and C
    # (4 + 4 channels, letter order). In each part alone, (3D,3) is C_3D.
    a_spec, a_ckpt, a = _part(tmp_path, "a", "[3C, 3D2P, 3D]", seed=1)
    b_spec, b_ckpt, b = _part(tmp_path, "b", "[3C, 3D4P, 3D]", seed=2)
    s = inherit([a_spec, b_spec], {"a": a_ckpt, "b": b_ckpt}).state
    for key in ("0.weight", "1.weight", "2.weight", "2.running_var"):  # one part: its own layer
        assert torch.equal(s[f"B_3D2P.{key}"], a[f"B_3D2P.{key}"])
        assert torch.equal(s[f"C_3D4P.{key}"], b[f"B_3D4P.{key}"])
    depthwise, pointwise = s["D_3D.0.weight"], s["D_3D.1.weight"]
    assert depthwise.shape == (8, 1, 3, 3) and pointwise.shape == (4, 8, 1, 1)
    # Only a has input B, only b has input C: each depthwise filter is that part's own.
    assert torch.equal(depthwise[:4], a["C_3D.0.weight"])
    assert torch.equal(depthwise[4:], b["C_3D.0.weight"])
    # The pointwise weights mix the inputs: each part's share is halved (two parts cover D).
    assert torch.allclose(pointwise[:, :4], a["C_3D.1.weight"] / 2)
    assert torch.allclose(pointwise[:, 4:], b["C_3D.1.weight"] / 2)
    bn = (a["C_3D.2.running_mean"].double() + b["C_3D.2.running_mean"].double()) / 2
    assert torch.allclose(s["D_3D.2.running_mean"].double(), bn)
    # So D's convolutions give the mean of the parts' (same inputs B and C to both).
    x_b, x_c = torch.rand(2, 4, 16, 48), torch.rand(2, 4, 16, 48)

    def separable(dw: torch.Tensor, pw: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        depth = torch.nn.functional.conv2d(x, dw, padding=1, groups=x.shape[1])
        return torch.nn.functional.conv2d(depth, pw)

    merged = separable(depthwise, pointwise, torch.cat([x_b, x_c], 1))
    part_a = separable(a["C_3D.0.weight"], a["C_3D.1.weight"], x_b)
    part_b = separable(b["C_3D.0.weight"], b["C_3D.1.weight"], x_c)
    assert torch.allclose(merged, (part_a + part_b) / 2, atol=1e-6)


def test_a_separable_layer_two_parts_share_is_their_mean(tmp_path: Path) -> None:
    # Both parts' (3D2P, 2) layers take A alone: the merged B is the mean of the two.
    a_spec, a_ckpt, a = _part(tmp_path, "a", "[3C, 3D2P, 3D]", seed=3)
    b_spec, b_ckpt, b = _part(tmp_path, "b", "[3C, 3D2P, 3C]", seed=4)
    s = inherit([a_spec, b_spec], {"a": a_ckpt, "b": b_ckpt}).state
    for key in ("0.weight", "1.weight", "2.bias"):
        assert torch.allclose(s[f"B_3D2P.{key}"], (a[f"B_3D2P.{key}"] + b[f"B_3D2P.{key}"]) / 2)
