"""Text reports: the merge summary and the ``explain`` letter table."""

from __future__ import annotations

from .ir import INPUT, edge_tag
from .pipeline import Compiled
from .shapes import graph_cost, node_cost, shape_text, size_warning

SHOWN_DROPPED = 20  # --on-conflict first: list this many dropped options, then count the rest


def _table(rows: list[list[str]], right: set[int]) -> str:
    """Align columns; columns in ``right`` are right-aligned (numbers)."""
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = []
    for row in rows:
        cells = [
            c.rjust(w) if i in right else c.ljust(w)
            for i, (c, w) in enumerate(zip(row, widths, strict=True))
        ]
        lines.append("  ".join(cells).rstrip())
    return "\n".join(lines)


def explain(compiled: Compiled) -> str:
    """The letter table: letter, label, distance, networks, inputs, output shape, params, FLOPs."""
    graph = compiled.merge.contracted
    rows = [["node", "label", "dist", "networks", "inputs", "output", "params", "FLOPs"]]
    for node in graph.nodes:
        if node.role == INPUT:
            continue
        inputs = []
        for e in graph.inputs_of(node.id):
            src = graph.node(e.source).name
            inputs.append(f"{src}({edge_tag(e)})" if edge_tag(e) else src)
        cost = node_cost(graph, node)
        nets = ",".join(node.networks) if len(node.networks) <= 4 else f"{len(node.networks)} nets"
        shape = shape_text(node.shape)
        rows.append(
            [
                node.name,
                node.label,
                str(node.distance),
                nets,
                " ".join(inputs),
                shape,
                f"{cost.params:,}",
                f"{cost.flops:,}",
            ]
        )
    return _table(rows, right={2, 6, 7}) + "\n"


def merge_summary(compiled: Compiled) -> str:
    """Networks, nodes before/after contraction, params and FLOPs merged vs separate."""
    merged = compiled.merge.contracted
    names = list(compiled.network_names)
    after = sum(1 for n in merged.nodes if n.role != INPUT)
    sep = compiled.separate_cost
    cost = graph_cost(merged)
    shown = ", ".join(names) if len(names) <= 8 else f"{names[0]}, …, {names[-1]}"
    params = f"{cost.params:,} merged vs {sep.params:,} separate"
    flops = f"{cost.flops:,} merged vs {sep.flops:,} separate"
    lines = [
        f"networks:   {len(names)} ({shown})",
        f"layers:     {compiled.separate_layers} in the separate networks -> {after} contracted",
        f"parameters: {params} ({_ratio(cost.params, sep.params)})",
        f"FLOPs:      {flops} ({_ratio(cost.flops, sep.flops)}) per sample",
    ]
    dropped = compiled.merge.dropped
    lines += [f"on-conflict first: {text}" for text in dropped[:SHOWN_DROPPED]]
    if len(dropped) > SHOWN_DROPPED:
        lines.append(f"on-conflict first: … and {len(dropped) - SHOWN_DROPPED} more dropped")
    warning = size_warning(cost.params)
    if warning:
        lines.append(f"warning: {warning}")
    return "\n".join(lines) + "\n"


def _ratio(a: int, b: int) -> str:
    return f"×{a / b:.2f}" if b else "n/a"
