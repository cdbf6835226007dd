"""Which model a run trains, and how it is rebuilt later without executing anything stored.

A model comes from one of three places:

- spec files (``*.yaml``): merged in-process by the compiler;
- an emitted ``model.py`` that carries its merged spec (the ``SPEC`` constant): rebuilt from it;
- a hand-written ``model.py``: imported as the user's own code (checkpoints of it record the
  sha256 of its code, and ``eval``/``predict``/``export`` need ``--model FILE`` to rebuild it).

For the first two the model is built from the *canonical source*: the compiler's emission of the
merged spec, whose code's sha256 (:func:`code_sha256`) goes into every checkpoint and is
checked when the model is rebuilt.
"""

from __future__ import annotations

import ast
import hashlib
from dataclasses import dataclass, field
from pathlib import Path

from ...emit import emit_model
from ...errors import Location, ModelError, SpecError
from ...ir import Graph
from ...pipeline import compile_paths, compile_specs
from ...shapes import check_graph_memory, graph_cost
from ...spec import parse_spec
from ...writeback import spec_yaml as write_spec

CANONICAL_FILE = "<spec in checkpoint>"


@dataclass(frozen=True)
class ModelPlan:
    """How to build a model: the Python source to run and where it came from."""

    source: str  # executed to define the model class
    source_sha256: str
    spec_yaml: str | None  # the merged spec; None for a hand-written model
    origin: str  # what the user named (spec paths or the model file)
    module_file: str | None = None  # the hand-written model file, if any
    graph: Graph | None = field(default=None, compare=False)  # the contracted graph built from

    @property
    def flops(self) -> int | None:
        """FLOPs per sample at the spec's input size, as the compiler counts them."""
        return graph_cost(self.graph).flops if self.graph is not None else None

    @property
    def hand_written(self) -> bool:
        """True when the model is user code rather than a compiled spec."""
        return self.spec_yaml is None


def code_sha256(source: str) -> str:
    """sha256 of a Python source's code: comments, docstrings and layout do not count.

    So a checkpoint stays loadable when the emitter only rewords a comment or the header, and
    any change to what the model computes (or is named) is caught. Unparsable text is hashed as
    it is (it fails later with a located error).
    """
    try:
        tree = ast.parse(source)
    except SyntaxError:
        return hashlib.sha256(source.encode("utf-8")).hexdigest()
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (
            isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef)
            and isinstance(body, list)
            and body
            and isinstance(body[0], ast.Expr)
            and isinstance(body[0].value, ast.Constant)
            and isinstance(body[0].value.value, str)
        ):
            body[0] = ast.Pass()  # a docstring says nothing about the computation
    return hashlib.sha256(ast.dump(tree).encode("utf-8")).hexdigest()


def plan_from_spec_yaml(spec_yaml: str, origin: str) -> ModelPlan:
    """The canonical model of a merged spec: the same source for the same text, byte for byte."""
    compiled = compile_specs([parse_spec(spec_yaml, CANONICAL_FILE)])
    graph = compiled.merge.contracted
    check_graph_memory(graph, origin)  # the memory estimate, before anything is allocated
    source = emit_model(graph, list(compiled.specs), output_path="model.py")
    return ModelPlan(source, code_sha256(source), spec_yaml, origin, graph=graph)


def plan_from_specs(paths: list[str], input_channels: int | None = None) -> ModelPlan:
    """Merge spec files in-process and plan their canonical model."""
    compiled = compile_paths(paths, input_channels)
    # The canonical source is emitted from the written-back spec, as a checkpoint rebuilds it.
    return plan_from_spec_yaml(write_spec(compiled.merge.contracted, name="merged"), _short(paths))


def _short(paths: list[str]) -> str:
    """Spec paths as the networks they name: ``8 specs (net1 ... net8)``."""
    if len(paths) < 3:
        return ", ".join(paths)
    return f"{len(paths)} specs ({Path(paths[0]).stem} ... {Path(paths[-1]).stem})"


def embedded_spec(path: Path, source: str) -> str | None:
    """The ``SPEC`` string constant of an emitted model file, read without running the file."""
    try:
        tree = ast.parse(source, filename=str(path))
    except SyntaxError as exc:
        where = Location(str(path), exc.lineno, exc.offset, exc.text)
        raise ModelError(f"the model file is not valid Python: {exc.msg}", where) from None
    for stmt in tree.body:
        if (
            isinstance(stmt, ast.Assign)
            and [getattr(t, "id", None) for t in stmt.targets] == ["SPEC"]
            and isinstance(stmt.value, ast.Constant)
            and isinstance(stmt.value.value, str)
        ):
            return stmt.value.value
    return None


def plan_from_file(path: str | Path) -> ModelPlan:
    """Plan a ``model.py``: from its embedded spec if it has one, else as hand-written code."""
    file = Path(path)
    try:
        source = file.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelError(f"cannot read the model file: {exc}", Location(str(file))) from None
    spec = embedded_spec(file, source)
    if spec is not None:
        try:
            return plan_from_spec_yaml(spec, str(file))
        except SpecError as exc:
            raise ModelError(
                f"the spec inside the model file is invalid: {exc.message}", Location(str(file))
            ) from None
    return ModelPlan(source, code_sha256(source), None, str(file), module_file=str(file))


def resolve(model: list[str], input_channels: int | None = None) -> ModelPlan:
    """MODEL arguments: spec files (merged) or one model file."""
    if not model:
        raise ModelError("give a model: spec files (specs/paper/*.yaml) or a model.py")
    if all(p.endswith((".yaml", ".yml")) for p in model):
        return plan_from_specs(model, input_channels)
    if len(model) == 1 and model[0].endswith(".py"):
        if input_channels is not None:
            raise ModelError(
                "--input-channels applies to spec files, not to a model.py",
                hint="regenerate the model with spdnnc merge --input-channels N",
            )
        return plan_from_file(model[0])
    raise ModelError(
        "MODEL must be spec files (*.yaml) or exactly one model file (*.py)",
        hint="e.g. spdnnc train specs/paper/*.yaml ... or spdnnc train generated/model.py ...",
    )
