"""The whole compiler as functions: paths → specs → network graphs → merge. No torch here."""

from __future__ import annotations

import gc
import re
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path

from .build import build_network
from .contract import Merge, Policy, merge
from .emit import emit_model
from .errors import SpecError
from .graphjson import graph_json
from .layer_kinds import Cost
from .shapes import graph_cost
from .spec import InputShape, SpecFile, load_spec
from .writeback import spec_yaml


@dataclass(frozen=True)
class Compiled:
    """The loaded specs and every stage of their merge."""

    specs: tuple[SpecFile, ...]
    merge: Merge

    @property
    def separate_cost(self) -> Cost:
        """Parameters and FLOPs of the networks trained separately."""
        total = Cost()
        for net in self.merge.networks:
            total = total + graph_cost(net)
        return total

    @property
    def separate_layers(self) -> int:
        """Layer count of the separate networks (each one's output layer included): a node
        counts once for each layer it came from."""
        layers = (n for net in self.merge.networks for n in net.nodes if n.role != "input")
        return sum(max(1, len(n.provenance)) for n in layers)

    @property
    def network_names(self) -> tuple[str, ...]:
        """The original networks, in the order they were given."""
        return tuple(net.node("input").networks[0] for net in self.merge.networks)


def with_channels(spec_file: SpecFile, channels: int | None) -> SpecFile:
    """The spec with its input channels replaced (``--input-channels``)."""
    if channels is None:
        return spec_file
    shape = InputShape(**{**spec_file.spec.input.model_dump(), "channels": channels})
    spec = spec_file.spec.model_copy(update={"input": shape})
    return SpecFile(spec_file.path, spec_file.source, spec, spec_file.name)


@contextmanager
def _no_gc() -> Iterator[None]:
    """Pause the cyclic garbage collector: the IR makes no cycles, and with tens of thousands of
    live nodes its full collections would make compile time grow faster than linearly."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def distinct(specs: Sequence[SpecFile]) -> tuple[SpecFile, ...]:
    """Drop repeats of the same spec (merging is idempotent); two different specs may not share
    a network name."""
    seen: dict[str, SpecFile] = {}
    for spec in specs:
        first = seen.setdefault(spec.name, spec)
        if first is not spec and first.spec != spec.spec:
            raise SpecError(
                f"two different specs are both named '{spec.name}' ({first.path} and {spec.path})",
                spec.locate("name"),
                hint="network names come from 'name:' or else the file stem; make them unique",
                related=(first.locate("name"),),
            )
    return tuple(seen.values())


def compile_specs(
    specs: Sequence[SpecFile], input_channels: int | None = None, policy: Policy = "error"
) -> Compiled:
    """Build each network and merge them all."""
    with _no_gc():
        loaded = distinct([with_channels(s, input_channels) for s in specs])
        return Compiled(loaded, merge(tuple(build_network(s) for s in loaded), policy))


def compile_paths(
    paths: Sequence[str | Path], input_channels: int | None = None, policy: Policy = "error"
) -> Compiled:
    """Load spec files in the given order and merge them."""
    with _no_gc():
        return compile_specs([load_spec(p) for p in paths], input_channels, policy)


@dataclass(frozen=True)
class MergeOutputs:
    """The texts ``spdnnc merge`` writes: model source, graph JSON, written-back spec and, when
    a figure function was given, the DOT source of the contracted graph."""

    model: str
    graph_json: str
    spec_yaml: str
    dot: str | None = None


def options_text(class_name: str, input_channels: int | None, on_conflict: str) -> str:
    """The non-default options, for the regenerate line in the emitted header."""
    text = "" if class_name == "SPDNN" else f" --class-name {class_name}"
    text += "" if input_channels is None else f" --input-channels {input_channels}"
    return text + ("" if on_conflict == "error" else f" --on-conflict {on_conflict}")


def spec_name_for(path: str | Path) -> str:
    """Network name for a written-back spec: its file stem, made a valid name."""
    stem = re.sub(r"[^A-Za-z0-9_\-]", "_", Path(path).stem)
    return stem if stem[:1].isalpha() or stem[:1] == "_" else f"merged_{stem}"


def merge_outputs(
    compiled: Compiled,
    *,
    model_path: str = "model.py",
    class_name: str = "SPDNN",
    options: str = "",
    spec_name: str = "merged",
    shown_paths: Sequence[str] | None = None,
    figure: Callable[[Merge], str] | None = None,
) -> MergeOutputs:
    """Everything a merge writes, as texts (nothing is written here).

    ``shown_paths`` replaces the spec paths named in the model's header (e.g. repo-relative
    paths); ``figure`` draws the contracted graph as DOT (``render.contracted_dot``: the
    compiler core never imports the figures).
    """
    specs = list(compiled.specs)
    if shown_paths is not None:
        specs = [replace(s, path=p) for s, p in zip(specs, shown_paths, strict=True)]
    graph = compiled.merge.contracted
    model = emit_model(
        graph,
        specs,
        class_name=class_name,
        output_path=model_path,
        options=options,
        separate_count=compiled.separate_layers,
    )
    dot = figure(compiled.merge) if figure is not None else None
    return MergeOutputs(model, graph_json(graph), spec_yaml(graph, name=spec_name), dot)
