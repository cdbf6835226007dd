"""The Python API: ``spdnn_compiler.compile(paths)`` returns a :class:`Merged` (no torch).

Late imports: networkx, an optional dependency (the graph extra), when a graph is asked for.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .contract import Policy
from .emit import class_name_problem, emit_model
from .errors import ToolError
from .graphjson import graph_dict, graph_json
from .pipeline import Compiled, compile_paths, options_text
from .spec import NAME_PATTERN, NAME_RULE
from .summary import explain, merge_summary
from .writeback import spec_yaml

if TYPE_CHECKING:
    import networkx

NETWORKX_MISSING = (
    "networkx is not installed; it is needed for graphs as networkx objects and GraphML: "
    "pip install networkx"
)


@dataclass(frozen=True)
class Merged:
    """A merge of spec files: the model source, the graph (JSON or networkx), the written-back
    spec and the summary, each made when asked for."""

    compiled: Compiled
    input_channels: int | None = None
    on_conflict: Policy = "error"

    @property
    def networks(self) -> tuple[str, ...]:
        """The merged networks, in the order given (the original ones of written-back specs)."""
        return self.compiled.network_names

    def model_source(self, class_name: str = "SPDNN", output_path: str = "model.py") -> str:
        """The PyTorch source of the merged model (what ``spdnnc merge -o`` writes); its header's
        regenerate line names ``output_path``."""
        problem = class_name_problem(class_name)
        if problem:
            raise ValueError(f"class name {class_name!r} {problem}")
        return emit_model(
            self.compiled.merge.contracted,
            list(self.compiled.specs),
            class_name=class_name,
            output_path=output_path,
            options=options_text(class_name, self.input_channels, self.on_conflict),
            separate_count=self.compiled.separate_layers,
        )

    def graph_dict(self) -> dict[str, Any]:
        """The contracted graph as ``graph.json``'s data (input_shape, nodes, edges)."""
        return graph_dict(self.compiled.merge.contracted)

    def graph_json(self) -> str:
        """The text of ``graph.json`` (``spdnnc merge --graph``)."""
        return graph_json(self.compiled.merge.contracted)

    def spec_yaml(self, name: str = "merged") -> str:
        """The merged graph written back as one spec (``--emit-spec``), named ``name``."""
        if not re.fullmatch(NAME_PATTERN, name) or len(name) > 100:
            raise ValueError(f"spec name {name!r} must be a name of {NAME_RULE}")
        return spec_yaml(self.compiled.merge.contracted, name=name)

    def summary(self) -> str:
        """The summary ``spdnnc merge`` prints: networks, layers, parameters and FLOPs."""
        return merge_summary(self.compiled)

    def explain(self) -> str:
        """The letter table of ``spdnnc explain``."""
        return explain(self.compiled)

    def to_networkx(self) -> networkx.DiGraph:
        """The contracted graph as a ``networkx.DiGraph`` keyed by node name (letter, ``input``,
        ``output``): nodes carry label, distance, networks, shape and provenance, edges op,
        factor, mode and networks, as in ``graph.json``; the graph carries input_shape."""
        try:
            import networkx as nx
        except ImportError:
            raise ToolError(NETWORKX_MISSING) from None
        data = self.graph_dict()
        graph = nx.DiGraph(input_shape=data["input_shape"])
        for node in data["nodes"]:
            graph.add_node(node["id"], **{k: v for k, v in node.items() if k != "id"})
        for edge in data["edges"]:
            attrs = {k: v for k, v in edge.items() if k not in ("source", "target")}
            graph.add_edge(edge["source"], edge["target"], **attrs)
        return graph

    def graphml(self) -> str:
        """The graph as GraphML text for graph tools (Gephi, yEd, Cytoscape): the attributes of
        :meth:`to_networkx`, with lists written as JSON text (GraphML has scalars only) and
        a mode of None left out."""
        graph = self.to_networkx()  # first: it raises ToolError when networkx is missing
        import networkx as nx

        flat = nx.DiGraph()
        flat.graph.update({k: _scalar(v) for k, v in graph.graph.items()})
        for node, attrs in graph.nodes(data=True):
            flat.add_node(node, **{k: _scalar(v) for k, v in attrs.items() if v is not None})
        for source, target, attrs in graph.edges(data=True):
            scalars = {k: _scalar(v) for k, v in attrs.items() if v is not None}
            flat.add_edge(source, target, **scalars)
        return "\n".join(nx.generate_graphml(flat)) + "\n"


def _scalar(value: Any) -> str | int | float | bool:
    """A GraphML attribute value: numbers and text as they are, anything else as JSON text."""
    if isinstance(value, bool | int | float | str):
        return value
    return json.dumps(value)


def merge_files(
    paths: str | Path | Sequence[str | Path],
    input_channels: int | None = None,
    on_conflict: str = "error",
) -> Merged:
    """Load and merge spec files: what :func:`spdnn_compiler.compile` does."""
    if on_conflict not in ("error", "first"):
        raise ValueError(f"on_conflict must be 'error' or 'first', not {on_conflict!r}")
    if input_channels is not None and (
        not isinstance(input_channels, int)
        or isinstance(input_channels, bool)
        or input_channels < 1
    ):
        raise ValueError(
            f"input_channels must be a whole number of at least 1, not {input_channels!r}"
        )
    files = [paths] if isinstance(paths, str | Path) else list(paths)
    policy: Policy = "first" if on_conflict == "first" else "error"
    return Merged(compile_paths(files, input_channels, policy), input_channels, policy)
