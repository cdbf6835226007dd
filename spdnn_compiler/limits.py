"""How large a model this machine can hold: the parameter ceiling and the memory estimate.

The ceiling on a spec's parameters is what the machine can hold as float32 weights (a quarter
of its physical memory's bytes), and never above :data:`ABSOLUTE_PARAMS` (400 GB), unless
``spdnnc --max-params N`` (or ``SPDNN_MAX_PARAMS=N``) sets another. A model whose training
(weights, gradients and two optimizer moments: 16 bytes a parameter) would take more than
:data:`WARN_SHARE` of the physical memory is merged with a warning. No torch here.
"""

from __future__ import annotations

import os

from .errors import Location, ModelError, SpecError

ABSOLUTE_PARAMS = 10**11  # 400 GB of float32 weights: the default ceiling on any machine
BYTES_PER_WEIGHT = 4  # float32
TRAINING_BYTES_PER_PARAM = 16  # weights, gradients, two AdamW moments
WARN_SHARE = 0.5
ENV = "SPDNN_MAX_PARAMS"


def physical_memory() -> int | None:
    """The machine's physical memory in bytes, or None where the system does not say."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, OSError, ValueError):  # pragma: no cover - not POSIX
        return None


def available_memory() -> int | None:
    """Bytes the kernel says can be allocated now (MemAvailable), else the physical memory."""
    try:
        with open("/proc/meminfo", encoding="ascii") as handle:
            for line in handle.read(8192).splitlines():
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return physical_memory()


def _override() -> int | None:
    text = os.environ.get(ENV, "").strip().replace("_", "")
    if not text:
        return None
    try:
        value = int(float(text)) if text.lower() != "inf" else 10**30
    except (ValueError, OverflowError):
        value = 0
    if value < 1:
        raise SpecError(f"{ENV} (--max-params) must be a positive number, not {text[:40]!r}")
    return value


def param_limit() -> tuple[int, str]:
    """The most parameters a spec may have here, and why (for the error message)."""
    given = _override()
    if given is not None:
        return given, f"the --max-params limit of {given:,}"
    memory = physical_memory()
    if memory is None or memory // BYTES_PER_WEIGHT >= ABSOLUTE_PARAMS:
        return ABSOLUTE_PARAMS, f"the {ABSOLUTE_PARAMS:,} that can be allocated"
    cap = memory // BYTES_PER_WEIGHT
    return cap, (
        f"the {cap:,} this machine's {memory / 1e9:,.1f} GB of memory can hold as float32 "
        "(--max-params N lifts the cap)"
    )


def memory_warning(params: int) -> str | None:
    """A note when training the model would take more than half of the physical memory."""
    memory = physical_memory()
    need = params * TRAINING_BYTES_PER_PARAM
    if memory is None or need <= WARN_SHARE * memory:
        return None
    return (
        f"training it needs about {need / 1e9:,.1f} GB (weights, gradients, optimizer state), "
        f"{need / memory:.0%} of this machine's {memory / 1e9:,.1f} GB"
    )


def check_model_memory(params: int, largest_values: int, origin: str) -> None:
    """Refuse, before any allocation, a model whose weights plus one sample's two largest
    tensors (float32) exceed the memory available now; the error names the estimate."""
    need = (params + 2 * largest_values) * BYTES_PER_WEIGHT
    free = available_memory()
    if free is None or need <= free or _override() is not None:
        return
    raise ModelError(
        f"the model needs about {need / 1e9:,.1f} GB to build and run one sample "
        f"({params:,} parameters, a largest tensor of {largest_values:,} values), more than "
        f"the {free / 1e9:,.1f} GB available",
        Location(origin),
        hint="use a smaller input or model, or a machine with more memory "
        "(spdnnc --max-params N skips this check)",
    )
