"""Hypothesis strategies: random valid specs (chains with optional skip connections)."""

from __future__ import annotations

from hypothesis import strategies as st

from spdnn_compiler.spec import SpecFile, parse_spec

HEIGHT, WIDTH = 32, 64  # divisible by every pooling factor used (1, 2, 4, 8)
POOLS = (1, 2, 4, 8)


@st.composite
def layer_lists(draw: st.DrawFn, max_layers: int = 8) -> list[dict[str, object]]:
    """A chain of conv (kC), depthwise-separable conv (kD) and dense layers; dense layers get
    units the next layer can view."""
    count = draw(st.integers(1, max_layers))
    kinds = draw(st.lists(st.sampled_from("CCCF"), min_size=count, max_size=count))
    layers: list[dict[str, object]] = []
    for i, kind in enumerate(kinds):
        if kind == "C" or i == count - 1:  # the last layer feeds the output conv: keep it a conv
            pool = draw(st.sampled_from(POOLS))
            kernel = draw(st.sampled_from((1, 3)))
            letter = draw(st.sampled_from("CCD"))
            suffix = f"{pool}P" if pool > 1 else ""
            layers.append({"label": f"{kernel}{letter}{suffix}"})
        else:
            layers.append({"label": "F"})  # units fixed once the next layer is known
    for i, layer in enumerate(layers):
        if layer["label"] == "F":
            nxt = layers[i + 1]["label"]
            assert isinstance(nxt, str)
            if nxt == "F":
                units = draw(st.sampled_from((8, 12)))
            else:
                pool = int(nxt[2:].rstrip("P") or 1)  # nxt: 1C, 3D4P, ... (one-digit kernels)
                units = draw(st.sampled_from((1, 2))) * (HEIGHT // pool) * (WIDTH // pool)
            layer["label"] = f"{units}F"
    # Optional skip connections between conv layers (they make DAGs and concatenations).
    for i, layer in enumerate(layers):
        convs = [j for j in range(i - 1) if not str(layers[j]["label"]).endswith("F")]
        if not str(layer["label"]).endswith("F") and convs and draw(st.booleans()):
            skip = draw(st.sampled_from(convs))
            layer["from"] = [f"l{i - 1}" if i > 0 else "input", f"l{skip}"]
        layer["id"] = f"l{i}"
    return layers


def spec_text(name: str, layers: list[dict[str, object]]) -> str:
    """YAML text of a spec (flow style, one layer per line)."""
    lines = [f"name: {name}", f"input: {{channels: 1, height: {HEIGHT}, width: {WIDTH}}}"]
    lines += ["defaults: {filters: 4}", "layers:"]
    for layer in layers:
        parts = [f"label: {layer['label']}", f"id: {layer['id']}"]
        if "from" in layer:
            parts.append(f"from: [{', '.join(layer['from'])}]")  # type: ignore[arg-type]
        lines.append("  - {" + ", ".join(parts) + "}")
    return "\n".join(lines) + "\n"


@st.composite
def specs(draw: st.DrawFn, name: str = "n", max_layers: int = 8) -> SpecFile:
    """One random valid spec file."""
    return parse_spec(spec_text(name, draw(layer_lists(max_layers))), f"{name}.yaml")
