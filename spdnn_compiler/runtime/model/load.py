"""Loading a model for inference: a checkpoint (its spec rebuilt and its code hash checked, its
weights loaded), a shipped model's name, spec files or a model file."""

from __future__ import annotations

from dataclasses import dataclass

from torch import nn

from ...errors import Location, ModelError
from ...shapes import graph_cost
from ..data.inputs import Inputs
from . import checkpoint, safefile
from .build import instantiate, model_input_shape
from .checkpoint import Checkpoint
from .plan import ModelPlan, plan_from_file, plan_from_spec_yaml, resolve
from .shipped import shipped_path, unknown_name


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
    check_stored(ckpt, plan, where)
    return plan


CHEAP_PARAMS = 50_000_000  # 200 MB of float32 weights: built in well under a second


def check_stored(ckpt: Checkpoint, plan: ModelPlan, where: str) -> None:
    """Refuse, before the model is built, a checkpoint holding fewer values than its spec has
    parameters when the spec is large (over :data:`CHEAP_PARAMS`): it cannot be the spec's
    trained weights (damaged or forged), and building the spec would allocate its whole size
    first. A smaller model is built, and loading its weights names the tensor that differs."""
    if plan.graph is None:  # a hand-written model: its size is known only once built
        return
    wanted = graph_cost(plan.graph).params
    held = sum(t.numel() for t in ckpt.model.values())
    if wanted > max(held, CHEAP_PARAMS):
        raise ModelError(
            f"the checkpoint holds {held:,} weight values, but the spec it carries has "
            f"{wanted:,} parameters",
            Location(where),
            hint="the file is damaged or was not written by spdnnc train; nothing was built",
        )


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


def read_checkpoint_arg(arg: str) -> Checkpoint | None:
    """The checkpoint a MODEL argument names, opened once, or None when it names none.

    A file is a checkpoint by content (a zip, whatever its name), or by a checkpoint's suffix
    (so a missing or damaged one is reported as a checkpoint)."""
    by_name = arg.lower().endswith(CHECKPOINT_SUFFIXES)
    if not by_name and not safefile.regular(arg):
        return None
    with safefile.opened(arg) as handle:
        if not by_name and not safefile.is_zip(handle):
            return None
        return checkpoint.from_handle(handle, arg)


def load_for_inference(
    model: list[str], model_file: str | None = None, input_channels: int | None = None
) -> Loaded:
    """A checkpoint (recognised by content and opened once; weights loaded), a shipped model's
    name (``paper-gray``, :mod:`.shipped`), spec files or a model file."""
    named = shipped_path(model[0]) if len(model) == 1 else None
    if named is not None:
        model = [str(named)]
    elif len(model) == 1 and (unknown := unknown_name(model[0])) is not None:
        raise unknown
    ckpt = read_checkpoint_arg(model[0]) if len(model) == 1 else None
    if ckpt is not None:
        plan = plan_from_checkpoint(ckpt, model[0], model_file)
    else:
        plan = resolve(model, input_channels)
    net = instantiate(plan)
    if ckpt is not None:
        load_weights(net, ckpt, model[0])
    shape = model_input_shape(net)
    net.eval()
    return Loaded(net, plan, ckpt, shape[0], (shape[1], shape[2]))
