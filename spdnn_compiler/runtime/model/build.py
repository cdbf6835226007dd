"""Building a planned model: its source run in a fresh module, its one class instantiated, its
input and output checked; the input size it declares, else :data:`DEFAULT_INPUT_SHAPE`."""

from __future__ import annotations

import sys
import traceback
import types

import torch
from torch import nn

from ...errors import Location, ModelError
from .plan import CANONICAL_FILE, ModelPlan

DEFAULT_INPUT_SHAPE = (1, 80, 264)  # (C, H, W) of a model that declares none: the paper's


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


def model_input_shape(model: nn.Module) -> tuple[int, int, int]:
    """The (C, H, W) the model takes: the one it declares, else :data:`DEFAULT_INPUT_SHAPE`."""
    return input_shape(model) or DEFAULT_INPUT_SHAPE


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
        hint = (
            "end the network with a 1-filter conv and a sigmoid (the spec's default output)"
            if outputs == 1
            else f"end the network with a {outputs}-filter conv, "
            "activation linear (one logit per class)"
        )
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
