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
import sys
import traceback
import types
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import torch
from torch import nn

from ...errors import Location, ModelError, SpecError
from ...pipeline import compile_paths, compile_specs
from ...spec import parse_spec
from ..data.inputs import Inputs

if TYPE_CHECKING:
    from ...ir import Graph
    from .checkpoint import Checkpoint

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
        from ...shapes import graph_cost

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
    from ...emit import emit_model
    from ...shapes import check_graph_memory

    compiled = compile_specs([parse_spec(spec_yaml, CANONICAL_FILE)])
    graph = compiled.merge.contracted
    check_graph_memory(graph, origin)  # the memory estimate, before anything is allocated
    source = emit_model(graph, list(compiled.specs), output_path="model.py")
    return ModelPlan(source, code_sha256(source), spec_yaml, origin, graph=graph)


def plan_from_specs(paths: list[str], input_channels: int | None = None) -> ModelPlan:
    """Merge spec files in-process and plan their canonical model."""
    from ...writeback import spec_yaml as write_spec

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


def _model_classes(module: types.ModuleType) -> list[type[nn.Module]]:
    """The nn.Module subclasses a module defines itself (not the ones it imports)."""
    return [
        obj
        for obj in vars(module).values()
        if isinstance(obj, type)
        and issubclass(obj, nn.Module)
        and getattr(obj, "__module__", None) == module.__name__
    ]


def _import_failure(exc: BaseException, file: str) -> ModelError:
    """An exception raised while running a model file, located at its deepest line in that file."""
    frames = [f for f in traceback.extract_tb(exc.__traceback__) if f.filename == file]
    line = frames[-1].lineno if frames else None
    text = frames[-1].line if frames else None
    return ModelError(
        f"running the model file failed: {type(exc).__name__}: {exc}", Location(file, line, 1, text)
    )


def input_shape(model: nn.Module) -> tuple[int, int, int] | None:
    """The (C, H, W) an emitted model declares (its module's ``INPUT_SHAPE``), if any."""
    shape = getattr(model, "spdnn_input_shape", None)
    return shape if isinstance(shape, tuple) else None


def instantiate(plan: ModelPlan) -> nn.Module:
    """Run the plan's source in a fresh module and build its one model class.

    The instance gets ``spdnn_input_shape``, the module's ``INPUT_SHAPE`` when it declares one.
    """
    file = plan.module_file or CANONICAL_FILE
    module = types.ModuleType("spdnn_user_model" if plan.module_file else "spdnn_canonical_model")
    module.__file__ = file
    try:
        code = compile(plan.source, file, "exec")
    except SyntaxError as exc:
        where = Location(file, exc.lineno, exc.offset, exc.text)
        raise ModelError(f"the model file is not valid Python: {exc.msg}", where) from None
    sys.modules[module.__name__] = module  # dataclasses and pickling look their module up
    try:
        exec(code, module.__dict__)  # noqa: S102 - the user's own model file, or our emission
        classes = _model_classes(module)
        if len(classes) != 1:
            found = ", ".join(c.__name__ for c in classes) or "none"
            raise ModelError(
                f"the model file must define exactly one nn.Module class (found: {found})",
                Location(file),
                hint="keep helper modules in another file, or merge specs with spdnnc merge",
            )
        model = classes[0]()
        shape = module.__dict__.get("INPUT_SHAPE")
        if isinstance(shape, tuple) and len(shape) == 3 and all(isinstance(v, int) for v in shape):
            model.spdnn_input_shape = shape  # type: ignore[assignment]
        return model
    except ModelError:
        raise
    except Exception as exc:  # the user's code: any failure is reported, located
        raise _import_failure(exc, file) from None
    finally:
        sys.modules.pop(module.__name__, None)


def check_io(
    model: nn.Module, channels: int, size: tuple[int, int], where: str, outputs: int = 1
) -> None:
    """Refuse a model that does not map (N, channels, H, W) to (N, 1, H, W) in [0, 1], or,
    for a segmentation model (``outputs`` classes), to (N, outputs, H, W) logits."""
    h, w = size
    was_training = model.training
    model.eval()
    try:
        with torch.no_grad():
            out = model(torch.zeros(2, channels, h, w))
    except Exception as exc:  # a shape mismatch inside the user's forward
        first = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
        raise ModelError(
            f"the model does not accept input of shape (N, {channels}, {h}, {w}): {first}",
            Location(where),
            hint="--input gray needs 1 input channel, gray+seg 2 (spdnnc merge --input-channels 2)",
        ) from None
    finally:
        model.train(was_training)
    if not isinstance(out, torch.Tensor) or tuple(out.shape) != (2, outputs, h, w):
        shape = tuple(out.shape) if isinstance(out, torch.Tensor) else type(out).__name__
        what = "depth in [0, 1]" if outputs == 1 else f"logits of {outputs} classes"
        hint = ("end the network with a 1-filter conv and a sigmoid (the spec's default output)"
                if outputs == 1 else f"end the network with a {outputs}-filter conv, "
                "activation linear (one logit per class)")  # fmt: skip
        raise ModelError(
            f"the model must output (N, {outputs}, {h}, {w}) {what}, got {shape}",
            Location(where),
            hint=hint,
        )
    if outputs == 1 and (out.min() < 0 or out.max() > 1):
        raise ModelError(
            "the model's output is not in [0, 1]",
            Location(where),
            hint="the output layer needs a sigmoid activation",
        )


def parameter_count(model: nn.Module) -> int:
    """Trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)


def plan_from_checkpoint(ckpt: Checkpoint, where: str, model_file: str | None) -> ModelPlan:
    """Rebuild a checkpoint's model plan from the spec it carries (or ``--model FILE``)."""
    if ckpt.spec_yaml is not None:
        plan = plan_from_spec_yaml(ckpt.spec_yaml, where)
    elif model_file is None:
        raise ModelError(
            "this checkpoint is of a hand-written model, which is never stored as code",
            Location(where),
            hint="pass the model file it was trained with: --model "
            + (ckpt.model_file or "MODEL.py"),
        )
    else:
        plan = plan_from_file(model_file)
    if plan.source_sha256 != ckpt.source_sha256:
        raise ModelError(
            "the model rebuilt for this checkpoint differs from the one it was trained with "
            f"(source sha256 {plan.source_sha256[:12]} vs {ckpt.source_sha256[:12]})",
            Location(where),
            hint="use the spdnnc version and model file that trained it",
        )
    return plan


@dataclass
class Loaded:
    """A model ready for inference, with where it came from."""

    model: nn.Module
    plan: ModelPlan
    checkpoint: Checkpoint | None  # None when built from specs or a model file
    channels: int
    size: tuple[int, int]

    @property
    def trained(self) -> bool:
        """True when the weights come from a checkpoint."""
        return self.checkpoint is not None

    @property
    def inputs(self) -> Inputs:
        """What the model sees: the checkpoint's --input, else what its channels say."""
        if self.checkpoint is not None:
            return self.checkpoint.config.input
        return Inputs.GRAY_SEG if self.channels == 2 else Inputs.GRAY


def load_weights(net: nn.Module, ckpt: Checkpoint, where: str) -> None:
    """Load a checkpoint's weights into its model; every tensor's shape and dtype checked."""
    own = net.state_dict()
    for key, tensor in ckpt.model.items():
        mine = own.get(key)
        if mine is not None and (mine.shape != tensor.shape or mine.dtype != tensor.dtype):
            raise ModelError(
                f"the checkpoint's weight {key[:80]} is {tuple(tensor.shape)} {tensor.dtype}, "
                f"the model's {tuple(mine.shape)} {mine.dtype}",
                Location(where),
            )
    try:
        net.load_state_dict(ckpt.model)
    except (RuntimeError, TypeError) as exc:
        raise ModelError(
            f"the checkpoint's weights do not fit its model: {exc}"[:400], Location(where)
        ) from None


CHECKPOINT_SUFFIXES = (".pt", ".pth", ".ckpt")


def _names_checkpoint(arg: str) -> bool:
    """A checkpoint by content (a zip, whatever its name), or by a checkpoint's suffix (so a
    missing or damaged one is reported as a checkpoint)."""
    from .checkpoint import is_checkpoint

    return is_checkpoint(arg) or arg.lower().endswith(CHECKPOINT_SUFFIXES)


def load_for_inference(
    model: list[str], model_file: str | None = None, input_channels: int | None = None
) -> Loaded:
    """A checkpoint (recognised by content; weights loaded), a shipped model's name
    (``paper-gray``, :mod:`shipped`), spec files or a model file."""
    from . import checkpoint
    from .shipped import shipped_path

    ckpt: Checkpoint | None = None
    named = shipped_path(model[0]) if len(model) == 1 else None
    if named is not None:
        model = [str(named)]
    if len(model) == 1 and _names_checkpoint(model[0]):
        ckpt = checkpoint.load(model[0])
        plan = plan_from_checkpoint(ckpt, model[0], model_file)
    else:
        plan = resolve(model, input_channels)
    net = instantiate(plan)
    if ckpt is not None:
        load_weights(net, ckpt, model[0])
    shape = input_shape(net) or (1, 80, 264)
    net.eval()
    return Loaded(net, plan, ckpt, shape[0], (shape[1], shape[2]))
