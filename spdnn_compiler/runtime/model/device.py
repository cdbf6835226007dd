"""Where a model runs and in what arithmetic: the one device resolver and the one bf16 check,
shared by training (``spdnnc train``) and inference (``eval``, ``predict``, ``bench``)."""

from __future__ import annotations

import torch

from ...errors import ModelError
from .config import Device, Precision


def pick_device(name: Device | str, local_rank: int = 0) -> torch.device:
    """``cpu``, ``cuda`` (refused when absent) or ``auto`` (CUDA when available); one GPU per
    local rank under torchrun."""
    try:
        wanted = Device(name)
    except ValueError:
        choices = ", ".join(d.value for d in Device)
        raise ModelError(f"unknown device {str(name)[:40]!r}; choose {choices}") from None
    if wanted is Device.AUTO:
        wanted = Device.CUDA if torch.cuda.is_available() else Device.CPU
    if wanted is Device.CPU:
        return torch.device("cpu")
    if not torch.cuda.is_available():
        raise ModelError(
            "--device cuda: no CUDA device is available (this torch build or machine has none)",
            hint="use --device cpu or auto",
        )
    return torch.device("cuda", local_rank % torch.cuda.device_count())


def bf16_is_fast(device: torch.device) -> bool:
    """True where bf16 is fast: AMX or AVX-512 BF16 CPUs, bf16-capable GPUs."""
    if device.type == "cuda":
        return bool(torch.cuda.is_bf16_supported())
    probe = getattr(torch.cpu, "_is_amx_tile_supported", None)
    probe_avx = getattr(torch.cpu, "_is_avx512_bf16_supported", None)
    try:
        return bool((probe and probe()) or (probe_avx and probe_avx()))
    except RuntimeError:
        return False


def resolve_precision(wanted: Precision | str, device: torch.device) -> Precision:
    """fp32 or bf16: ``auto`` picks bf16 only where it is fast; ``bf16`` is refused where the
    device has no fast bf16 (a ModelError with the reason)."""
    try:
        precision = Precision(wanted)
    except ValueError:
        choices = ", ".join(p.value for p in Precision)
        raise ModelError(f"unknown precision {str(wanted)[:40]!r}; choose {choices}") from None
    if precision is Precision.FP32:
        return Precision.FP32
    fast = bf16_is_fast(device)
    if precision is Precision.BF16 and not fast:
        what = "CPU has neither AMX nor AVX-512 BF16" if device.type == "cpu" else "GPU has none"
        raise ModelError(
            f"--precision bf16 needs fast bf16 hardware; this {what}",
            hint="use --precision fp32",
        )
    return Precision.BF16 if fast else Precision.FP32
