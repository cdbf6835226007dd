"""Where a training step's time goes on this CPU, and how close it comes to its kernels' ceiling.

    .venv/bin/python benchmarks/step_profile.py [--rounds 5] [--steps 2] [--threads 2]
        [--batch-size 8] [--fault-rounds 2] [--json FILE]

The paper's merged model and one fixed random batch, stepped as the trainer does (fp32,
channels-last, the default recipe): its phases, top ops, copies and conversions; the kernels'
ceiling (each convolution alone, forward and backward, summed); the levers (AdamW fused or
foreach, channels-last off, the SSIM term off) and page faults a step with and without glibc's
malloc thresholds, all in interleaved rounds with a 2048² fp32 matmul. docs/training.md says
how each is measured; bf16 rows only where the CPU is fast at bf16, else the record says why.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn
from torch.profiler import ProfilerActivity, profile
from torch.utils._python_dispatch import TorchDispatchMode

from spdnn_compiler.runtime.allocator import MALLOC_ENV
from spdnn_compiler.runtime.infer.bench_runners import MATMUL_SIZE as MATMUL
from spdnn_compiler.runtime.infer.bench_runners import matmul_runner, timed
from spdnn_compiler.runtime.infer.benchinfo import cpu_info
from spdnn_compiler.runtime.model import toolrecords as tr
from spdnn_compiler.runtime.model.build import instantiate, model_input_shape
from spdnn_compiler.runtime.model.config import Loss, TrainConfig
from spdnn_compiler.runtime.model.device import bf16_is_fast
from spdnn_compiler.runtime.model.plan import ModelPlan, plan_from_specs
from spdnn_compiler.runtime.train.losses import depth_loss, masked_dssim
from spdnn_compiler.runtime.train.recipe import make_optimizer

ROOT = Path(__file__).resolve().parents[1]
SPECS = sorted(str(p) for p in (ROOT / "specs/paper").glob("*.yaml"))
PHASES = ("forward", "loss", "zero_grad", "backward", "clip", "optimizer")
COPIES = {"aten::copy_", "aten::clone", "aten::contiguous", "aten::_to_copy", "aten::to"}
LEVERS: dict[str, dict[str, Any]] = {
    "AdamW fused": {"optimizer": {"fused": True}},
    "AdamW foreach": {"optimizer": {"foreach": True}},
    "channels-last off": {"channels_last": False},
    "SSIM term off": {"loss": Loss.MSE_REL},
}
CL, CPU = torch.channels_last, torch.device("cpu")
CPU_NAME = f"{cpu_info().model}, {torch.backends.cpu.get_cpu_capability()}"
Times = dict[str, float]
FOUND = ("matmul", "ssim", "ceiling", "forward")  # per round: GFLOP/s, then seconds
Found = dict[str, list[float]]
Conv = tuple[nn.Module, Tensor, Tensor]  # a convolution, its input and its output's gradient


@dataclass
class Setup:
    """One way to train: model, optimizer, a fixed batch; :meth:`step` is one training step."""

    name: str
    model: nn.Module
    opt: torch.optim.Optimizer
    batch: tuple[Tensor, Tensor, Tensor]
    loss: Loss
    clip: float
    forward: Any  # the model, under bf16 autocast for a bf16 setup
    rounds: list[Times] = field(default_factory=list)  # the fastest step of each timed round

    def step(self) -> Times:
        """One step in the trainer's order; the seconds of each phase and of the whole."""
        x, target, valid = self.batch
        done: list[Tensor] = []
        parts = (
            lambda: done.append(self.forward(x)),
            lambda: done.append(depth_loss(self.loss, done[0].float(), target, valid)),
            lambda: self.opt.zero_grad(set_to_none=True),
            lambda: done[1].backward(),
            lambda: torch.nn.utils.clip_grad_norm_(self.model.parameters(), self.clip),
            self.opt.step,
        )
        clock = [time.perf_counter()]
        for part in parts:
            part()
            clock.append(time.perf_counter())
        times = {name: b - a for name, a, b in zip(PHASES, clock[:-1], clock[1:], strict=True)}
        return {**times, "step": clock[-1] - clock[0]}


def setup(plan: ModelPlan, batch: int, name: str = "default", **how: Any) -> Setup:
    """The trainer's step on ``plan`` (seed 0, a seeded random batch); ``how``: ``optimizer``
    (AdamW keywords: fused, foreach), ``channels_last``, ``loss``, ``bf16`` (autocast)."""
    settings = TrainConfig(data=".", out=".").resolved()
    torch.manual_seed(0)
    model = instantiate(plan).train()
    layout = CL if how.get("channels_last", True) else torch.contiguous_format
    model.to(memory_format=layout)  # type: ignore[call-overload]
    opt = make_optimizer(model, settings)
    if how.get("optimizer"):  # the recipe's groups and rates, other kernels
        first, groups = opt.param_groups[0], opt.param_groups
        kept = [{"params": g["params"], "weight_decay": g["weight_decay"]} for g in groups]
        opt = torch.optim.AdamW(kept, lr=first["lr"], betas=first["betas"], **how["optimizer"])
    generator = torch.Generator().manual_seed(1)
    shape = (batch, *model_input_shape(model))
    x = torch.rand(shape, generator=generator).contiguous(memory_format=layout)
    target = torch.rand((batch, 1, *shape[2:]), generator=generator) * 0.9 + 0.05
    valid = torch.rand(target.shape, generator=generator) > 0.1
    forward = torch.autocast(CPU.type, torch.bfloat16)(model) if how.get("bf16") else model
    loss = how.get("loss", settings.loss)
    return Setup(name, model, opt, (x, target, valid), loss, settings.clip_grad, forward)


def levers(plan: ModelPlan, batch: int) -> tuple[list[Setup], str | None]:
    """The default setup first, then each lever; and why bf16 has no row (None: it has)."""
    found = [setup(plan, batch), *(setup(plan, batch, k, **how) for k, how in LEVERS.items())]
    if bf16_is_fast(CPU):
        return [*found, setup(plan, batch, "bf16 autocast", bf16=True)], None
    return found, f"bf16 is not fast on this CPU ({CPU_NAME}: no AMX, no AVX-512 BF16)"


def conv_seconds(case: Conv, train: bool) -> float:
    """Seconds of one convolution alone: its forward (no autograd), or forward and backward."""
    conv, x, grad = case
    x.grad = None
    conv.zero_grad(set_to_none=True)
    start = time.perf_counter()
    with torch.set_grad_enabled(train):
        out = conv(x)
        if train:
            out.backward(grad)
    return time.perf_counter() - start


def convs(default: Setup) -> list[Conv]:
    """Every convolution of the default setup's model (a copy), with an input and an output
    gradient of the shapes one step gives it, channels-last."""
    seen: list[tuple[nn.Module, Tensor, Tensor]] = []
    modules = [m for m in default.model.modules() if isinstance(m, nn.Conv2d)]
    hooks = [m.register_forward_hook(lambda m, i, o: seen.append((m, i[0], o))) for m in modules]
    default.model(default.batch[0])
    for hook in hooks:
        hook.remove()
    like = torch.randn_like
    return [
        (
            copy.deepcopy(m),
            like(x, memory_format=CL).requires_grad_(x.requires_grad),
            like(y, memory_format=CL),
        )
        for m, x, y in seen
    ]


def ssim_alone(default: Setup) -> float:
    """Seconds of the loss's SSIM term alone, forward and backward, on the model's output."""
    with torch.no_grad():
        pred = default.model(default.batch[0]).float()
    start, leaf = time.perf_counter(), pred.requires_grad_()
    masked_dssim(leaf, *default.batch[1:]).backward()
    return time.perf_counter() - start


def measure(setups: list[Setup], cases: list[Conv], rounds: int, steps: int) -> Found:
    """Interleaved rounds, the first untimed: per round the matmul's GFLOP/s and the seconds of
    the SSIM term alone, the ceiling (forward and backward) and its forward alone."""
    mm, found = matmul_runner(MATMUL), {k: list[float]() for k in FOUND}
    for index in range(rounds + 1):
        best = min(timed(mm, time.perf_counter) for _ in range(3))
        turn = setups[index % len(setups) :] + setups[: index % len(setups)]  # no first place
        fastest = {
            s.name: min((s.step() for _ in range(steps)), key=lambda t: t["step"]) for s in turn
        }
        ssim = min(ssim_alone(setups[0]) for _ in range(steps))
        train = [min(conv_seconds(c, True) for _ in range(steps)) for c in cases]
        forward = [min(conv_seconds(c, False) for _ in range(steps)) for c in cases]
        if index:
            for s in setups:
                s.rounds.append(fastest[s.name])
            got = (2 * MATMUL**3 / best / 1e9, ssim, sum(train), sum(forward))
            for key, value in zip(found, got, strict=True):
                found[key].append(value)
            print(f"round {index}/{rounds} done", file=sys.stderr)
    return found


class Census(TorchDispatchMode):
    """Counts over the ops autograd and Python issue (not those inside a kernel: the profiler's
    copies show those): dtype and layout conversions (copies of more than one element), host
    syncs, convolutions whose input or output gradient is not channels-last."""

    def __init__(self) -> None:
        super().__init__()
        self.counts = dict.fromkeys(("dtype", "layout", "host_syncs", "convs_not_cl"), 0)

    def __torch_dispatch__(self, func: Any, types: Any, args: Any = (), kwargs: Any = None) -> Any:
        out, name = func(*args, **(kwargs or {})), func._schema.name
        self.counts["host_syncs"] += name == "aten::_local_scalar_dense"
        if name in ("aten::_to_copy", "aten::clone", "aten::copy_") and args[0].numel() > 1:
            src, dst = (args[1], args[0]) if name == "aten::copy_" else (args[0], out)
            kinds = {layout(src), layout(dst)} if isinstance(src, Tensor) else {"any"}
            self.counts["dtype"] += isinstance(src, Tensor) and src.dtype != dst.dtype
            self.counts["layout"] += len(kinds) == 2 and "any" not in kinds
        if name in ("aten::convolution", "aten::convolution_backward"):
            seen = args[:2] if name == "aten::convolution_backward" else args[:1]
            self.counts["convs_not_cl"] += any(layout(t) in ("nchw", "strided") for t in seen)
        return out


def layout(t: Tensor) -> str:
    """channels-last, nchw, strided (neither), or any (both: one channel or pixel; not 4-D)."""
    cl, nchw = t.is_contiguous(memory_format=CL), t.is_contiguous()
    if t.ndim != 4 or cl and nchw:
        return "any"
    return "channels-last" if cl else "nchw" if nchw else "strided"


def profile_step(default: Setup, top: int = 12) -> tuple[list[tr.StepOp], list[tr.StepOp], Census]:
    """One profiled step's top ops by self CPU time, its copies (of more than one element) by
    the op that made them ("direct": a ``.to`` or ``.clone`` of Python's); another's census."""
    with profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
        default.step()
    ops = sorted(prof.key_averages(), key=lambda e: -e.self_cpu_time_total)
    total = sum(e.self_cpu_time_total for e in ops) or 1.0
    made, calls = Counter[str](), Counter[str]()
    for e in prof.events():
        shape = e.input_shapes[0] if e.input_shapes else []
        if e.name == "aten::copy_" and shape and torch.Size(shape).numel() > 1:
            parent = e.cpu_parent
            while parent is not None and parent.name in COPIES:
                parent = parent.cpu_parent
            made[parent.name if parent else "direct"] += e.self_cpu_time_total
            calls[parent.name if parent else "direct"] += 1
    with Census() as census:
        default.step()
    tops = [op(e.key, e.count, e.self_cpu_time_total, total) for e in ops[:top]]
    return tops, [op(k, calls[k], us, total) for k, us in made.most_common()], census


def op(name: str, calls: int, us: float, total: float) -> tr.StepOp:
    return tr.StepOp(name=name, calls=calls, self_s=us / 1e6, share=us / total)


def warm(setups: list[Setup], steps: int = 2) -> list[float]:
    """``steps`` untimed steps of every setup, each from the same RNG state (dropout); each
    one's largest weight difference from the default's afterwards (0.0: bit for bit)."""
    for s in setups:
        torch.manual_seed(1)
        for _ in range(steps):
            s.step()
    base = [p.detach() for p in setups[0].model.parameters()]
    pairs = [zip(base, s.model.parameters(), strict=True) for s in setups]
    return [max(float((a - b.detach()).abs().max()) for a, b in pair) for pair in pairs]


def fault_child(plan: ModelPlan, batch: int, steps: int) -> dict[str, Any]:
    """The default setup's minor page faults per step and step seconds, after two warm steps."""
    default = setup(plan, batch)
    warm([default])
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    seconds = [default.step()["step"] for _ in range(steps)]
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before
    return {"faults_per_step": faults / steps, "steps": seconds}


def faults(args: argparse.Namespace) -> dict[str, tr.FaultRow]:
    """Child processes (:func:`fault_child`), in turn as they are and with the malloc thresholds
    (the parent's own MALLOC_ settings are not passed on)."""
    envs: dict[str, dict[str, str]] = {"as started": {}, "malloc thresholds": MALLOC_ENV}
    base = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_")}
    cmd = [sys.executable, __file__, "--fault-child", "--steps", str(args.steps), "--threads"]
    cmd += [str(args.threads), "--batch-size", str(args.batch_size), "--model", *args.model]
    got: dict[str, tuple[list[float], list[float]]] = {name: ([], []) for name in envs}
    for _ in range(args.fault_rounds):
        for name, env in envs.items():
            done = subprocess.run(cmd, env={**base, **env}, capture_output=True, check=True)
            child = json.loads(done.stdout.splitlines()[-1])
            got[name][0].append(child["faults_per_step"])
            got[name][1].extend(child["steps"])
    return {
        name: tr.FaultRow(env=env, faults_per_step=statistics.median(f), step=timing(t))
        for (name, env), (f, t) in zip(envs.items(), got.values(), strict=True)
        if f
    }


def timing(values: list[float], whole: float | None = None) -> tr.StepTiming:
    """Best and median of ``values``; the median's share of ``whole`` where given."""
    median = statistics.median(values)
    return tr.StepTiming(best_s=min(values), median_s=median, share=whole and median / whole)


def lever(s: Setup, base: tr.StepTiming, diff: float, work: float, peak: float) -> tr.Lever:
    """A lever against the default's step of the same rounds; ``work``: a step's FLOPs."""
    own = timing([r["step"] for r in s.rounds])
    return tr.Lever(
        step=own,
        speedup_best=base.best_s / own.best_s,
        speedup_median=base.median_s / own.median_s,
        fraction_of_matmul=work / own.best_s / 1e9 / peak,
        identical_weights=diff == 0.0,
        max_weight_difference=diff,
    )


def show(r: tr.StepProfile) -> None:
    """The record's figures as text."""
    print(
        f"{r.cpu}; {r.threads} threads, batch {r.batch_size}; load {r.load_before:.2f}, "
        f"then {r.load_after:.2f}; matmul {max(r.matmul_gflops):.0f} GFLOP/s; census {r.census}"
    )
    rows = {**r.phases, "step": r.step, "SSIM alone": r.ssim_term, "ceiling": r.ceiling}
    for k, t in {**rows, "ceiling forward": r.ceiling_forward}.items():
        print(f"  {k:16s} {t.best_s * 1e3:7.1f} ms {t.median_s * 1e3:7.1f} {t.share or 0:6.1%}")
    for o in [*r.top_ops, *(o.model_copy(update={"name": f"copies: {o.name}"}) for o in r.copies)]:
        print(f"  {o.name:44s} {o.calls:4d} {o.self_s * 1e3:8.1f} ms {o.share:6.1%}")
    print(
        f"{r.samples_per_s:.1f} samples/s, {r.fraction_of_matmul:.2f} of matmul, "
        f"{r.fraction_of_ceiling:.2f} of the ceiling; {r.bf16_skipped or 'bf16 measured'}"
    )
    for k, v in r.levers.items():
        same = v.identical_weights and "same weights" or f"{v.max_weight_difference:.0e} off"
        print(f"  {k:18s} {v.speedup_best:5.2f}x best {v.speedup_median:5.2f}x median, {same}")
    for k, f in r.faults.items():
        print(f"  {k:18s} {f.faults_per_step:6.0f} faults/step, step {f.step.best_s * 1e3:.0f} ms")


def run(args: argparse.Namespace, plan: ModelPlan) -> tr.StepProfile:
    """Everything the record holds, measured on ``plan``."""
    load, batch, flops = os.getloadavg()[0], args.batch_size, plan.flops or 0
    setups, why = levers(plan, batch)
    differences, cases = warm(setups), convs(setups[0])
    found = measure(setups, cases, args.rounds, args.steps)
    tops, copies, census = profile_step(setups[0])
    steps, ceiling, work = setups[0].rounds, timing(found["ceiling"]), 3 * flops * batch
    step, peak = timing([r["step"] for r in steps]), max(found["matmul"])
    pairs = zip(setups[1:], differences[1:], strict=True)
    return tr.StepProfile(
        phases={p: timing([r[p] for r in steps], step.median_s) for p in PHASES},
        step=step,
        ssim_term=timing(found["ssim"], step.median_s),
        samples_per_s=batch / step.best_s,
        gflops=work / step.best_s / 1e9,
        fraction_of_matmul=work / step.best_s / 1e9 / peak,
        top_ops=tops,
        copies=copies,
        census=census.counts,
        convs=len(cases),
        ceiling=ceiling,
        ceiling_forward=timing(found["forward"]),
        fraction_of_ceiling=ceiling.best_s / step.best_s,
        levers={s.name: lever(s, step, d, work, peak) for s, d in pairs},
        faults=faults(args),
        bf16_skipped=why,
        matmul_gflops=found["matmul"],
        forward_flops_per_sample=flops,
        threads=torch.get_num_threads(),
        batch_size=batch,
        rounds=args.rounds,
        load_before=load,
        load_after=os.getloadavg()[0],  # after the children of faults()
        command=args.command,
        cpu=CPU_NAME,
    )


def main(argv: list[str] | None = None) -> tr.StepProfile | None:
    """The command line; the record made (None for a child's run)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5, help="timed rounds")
    parser.add_argument("--steps", type=int, default=2, help="steps of each setup a round")
    parser.add_argument("--batch-size", type=int, default=8)
    parser.add_argument("--threads", type=int, default=2, help="torch threads")
    parser.add_argument("--fault-rounds", type=int, default=2, help="child pairs (0: none)")
    parser.add_argument("--model", nargs="+", default=SPECS, help="spec files (the paper's)")
    parser.add_argument("--json", type=Path, help="also write the record as JSON")
    parser.add_argument("--fault-child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    plan = plan_from_specs(args.model)
    if args.fault_child:
        print(json.dumps(fault_child(plan, args.batch_size, 2 * args.steps)))
        return None
    args.command = " ".join(["python benchmarks/step_profile.py", *(argv or sys.argv[1:])])
    show(record := run(args, plan))
    if args.json:
        args.json.write_text(record.text())
    return record


if __name__ == "__main__":
    main()
