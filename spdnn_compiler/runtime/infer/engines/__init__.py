"""Inference engines: one interface over torch, ONNX Runtime and OpenVINO, and their registry.

An :class:`Engine` maps a float32 batch (N,C,H,W) in [0, 1] to the model's output (N,1,H,W),
depth / 80 m, as a float32 numpy array. ``torch`` runs the model with batch norm folded into the
convs, convs over a concatenation split into a sum of convs (:func:`rewrite`), in channels-last
(on the CPU or a CUDA device); ``onnxruntime`` and ``openvino`` run that rewritten model
exported to ONNX (CPU only). ``auto`` (:func:`pick`) takes the first engine in the registry's
order (OpenVINO, then ONNX Runtime, then torch) that is installed and runs the device and the
precision: torch on CUDA, and OpenVINO or torch for bf16 (ONNX Runtime is fp32 only).
``spdnnc predict`` and ``spdnnc eval`` run a job of at most :data:`SMALL_WORK` images (no
video) on torch instead (:func:`by_work`): its start-up is the shortest, and the ONNX export
the other two need costs seconds that only thousands of images win back. When the model's
export is in the disk cache (:mod:`.cache`) the export is free, and only a job of at most
:data:`CACHED_WORK` images stays on torch. A torch engine built for at most
:data:`.torch_engine.FEW_IMAGES` images skips the concat split, as well.

Precision: ``fp32`` everywhere (OpenVINO is told ``INFERENCE_PRECISION_HINT=f32``, since its
default on a CPU with AMX or AVX-512 BF16 is bf16); ``bf16`` only where the device has fast bf16
(:func:`...model.device.bf16_is_fast`) and with an engine that has it (ONNX Runtime's CPU
kernels are fp32). Every engine built by :func:`make_engine` is checked against eager torch in
fp32 (1e-4).

A new engine is one module of this package (a ``build(model, target)`` function returning a
:class:`.base.Engine`, ``target`` a :class:`.common.Target`) and one line of :data:`ENGINES`.
This module is the registry only and imports no torch (the command line builds its
``--engine`` choices from it: torch takes ~4.6 s to import); :func:`.factory.make_engine`
builds an engine, :mod:`.common` holds what engines share.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ....errors import ModelError

if TYPE_CHECKING:
    import torch


@dataclass(frozen=True)
class EngineKind:
    """One registered engine NAME: its module ``NAME_engine`` here (a ``build`` function), the
    package NAME it needs, what it runs on, and the backends ``spdnnc bench`` times for it."""

    label: str  # its name in messages
    extra: str  # pip install 'spdnn-compiler[EXTRA]' installs the package
    cuda: bool  # runs on a CUDA device too (else on the CPU only)
    bf16: bool  # has bf16 kernels
    backends: tuple[str, ...]  # spdnnc bench's backends for --engine NAME


# The registry, in auto's order of preference (the first installed engine that can run wins).
ENGINES: dict[str, EngineKind] = {
    "openvino": EngineKind("OpenVINO", "openvino", False, True, ("openvino",)),
    "onnxruntime": EngineKind("ONNX Runtime", "onnx", False, False, ("onnxruntime",)),
    "torch": EngineKind("torch", "", True, True, ("eager", "folded")),
}
AUTO = "auto"
CHOICES = (*ENGINES, AUTO)
# Images: a job of at most this many runs ``auto`` on torch (:func:`by_work`). Measured on the
# 2-core AMD EPYC (AVX2), fp32, 2 threads, paper-gray, background runs paused: building the
# engine (export, compile, check) takes 7.1 s for OpenVINO, 6.7 s for ONNX Runtime, 0.12 s for
# torch; a batch-1 pass 7.0-7.4 ms, 8.1-8.2 ms and 10.6-11.5 ms (streams: 9.8, 8.3-8.5 and
# 11.3 ms per image; batches of 8: 6.9, 8.5 and 8.8 ms). The export is won back after
# 2,300-5,000 images.
SMALL_WORK = 3000
# Images: the same with the model's ONNX export in the disk cache (no export to win back).
# Measured end to end on the same machine, warm cache, background runs paused (wall s, torch /
# OpenVINO / ONNX Runtime): predict paper-gray of copies of a KITTI photo, 1: 2.8-3.0 / 3.2 /
# 2.9-3.0, 10: 3.9-4.0 / 4.0-4.2 / 3.6-3.7, 25: 5.7 / 5.8 / 5.4-5.5, 50: 8.6-8.9 / 8.4-8.5 /
# 8.4, 200: 26.8 / 25.8 / 26.2; eval paper-gray of synth splits, 30: 3.6 / 3.9-4.1 / 3.6,
# 210: 7.2-7.4 / 7.1-7.4 / 6.9-7.4. OpenVINO (auto's first) wins from ~30-40 photos in
# predict and ~200 images in eval, by ~2 ms an image in eval.
CACHED_WORK = 100


def installed(name: str) -> bool:
    """Whether an engine's package can be imported (torch always can)."""
    return name == "torch" or importlib.util.find_spec(name) is not None


def _runs(name: str, device: torch.device, precision: str) -> bool:
    kind = ENGINES[name]
    return (kind.cuda or device.type == "cpu") and (kind.bf16 or precision != "bf16")


def by_work(engine: str, images: int | None, exported: bool = False) -> str:
    """``auto`` by the amount of work: torch for a job of at most :data:`SMALL_WORK` images, or
    :data:`CACHED_WORK` when the model's export is ``exported`` to the disk cache (``images``
    None: unknown or many, a video); a named engine is kept."""
    small = images is not None and images <= (CACHED_WORK if exported else SMALL_WORK)
    return "torch" if engine == AUTO and small else engine


def pick(engine: str, device: torch.device, precision: str = "fp32") -> str:
    """The engine to use: ``auto`` resolved, an uninstalled or impossible choice refused."""
    if engine == AUTO:
        return next(n for n in ENGINES if _runs(n, device, precision) and installed(n))
    if engine not in ENGINES:
        raise ModelError(f"unknown engine {engine[:40]!r}; choose from {', '.join(CHOICES)}")
    if not installed(engine):
        raise ModelError(
            f"--engine {engine}: {engine} is not installed",
            hint=f"pip install 'spdnn-compiler[{ENGINES[engine].extra}]' (or pip install {engine})",
        )
    if not _runs(engine, device, "fp32"):
        raise ModelError(
            f"--engine {engine} runs on the CPU only", hint="use --engine torch for --device cuda"
        )
    if not _runs(engine, device, precision):
        others = " or ".join(n for n in ENGINES if ENGINES[n].bf16)
        raise ModelError(
            f"{ENGINES[engine].label} runs this model in fp32 only",
            hint=f"use --engine {others} for --precision bf16",
        )
    return engine
