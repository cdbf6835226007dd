"""The whole compiler as functions: paths → specs → network graphs → merge. No torch here."""

from __future__ import annotations

import gc
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from .build import build_network
from .contract import Merge, Policy, merge
from .errors import SpecError
from .shapes import Cost, graph_cost
from .spec import InputShape, SpecFile, load_spec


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
        """Layer count of the separate networks (each one's output layer included)."""
        return sum(1 for net in self.merge.networks for n in net.nodes if n.role != "input")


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
