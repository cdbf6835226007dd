"""The ablation, run fairly: each spec alone with the same seeds as the merged model, the parts'
voting (the mean of their predictions) per seed, the merged model warm-started from each seed's
parts, the warm start's full cost (the parts' training included) and the step-time comparison.
"""

from __future__ import annotations

import statistics
from dataclasses import replace

from ..model.load import load_for_inference
from .ablation import VOTING, WARM
from .baselines import voting
from .claims import best_on_validation
from .measures import network_cost, step_times, train_flops
from .results import Ablation, Method, SeedResult, Training, WarmCost
from .runs import Job, job_for, method_of, parts_of, train_and_eval, warm_seed
from .studyfile import ComputeMatched, RunSpec


def _voting(job: Job, parts: dict[str, SeedResult], inputs: str) -> SeedResult:
    """One seed's voting: the mean of that seed's parts' predictions."""
    loaded = [
        load_for_inference([str(job.root / r.training.dir / "best.pt")])
        for r in parts.values()
        if r.training is not None
    ]
    return voting([m.model for m in loaded], job.data, loaded[0].size, inputs)


def _voting_method(specs: dict[str, str], run: RunSpec, votes: dict[str, SeedResult]) -> Method:
    """The voting over every seed, its cost the parts' together."""
    costs = [network_cost([s], run.input.channels) for s in specs.values()]
    return Method(
        label=VOTING,
        kind="voting",
        input=run.input.value,
        target=run.target.value,
        parameters=sum(c[0] for c in costs),
        flops=sum(c[1] for c in costs),
        seeds=votes,
    )


def _reached(warm: Training, scratch: Training | None) -> int | None:
    """The first epoch at which the warm start reached the scratch run's best validation loss."""
    losses = [r.val_loss for r in (scratch.history if scratch else []) if r.val_loss is not None]
    if not losses:
        return None
    best = min(losses)
    return next(
        (r.epoch for r in warm.history if r.val_loss is not None and r.val_loss <= best), None
    )


def _mean(values: list[float]) -> float:
    return statistics.fmean(values) if values else 0.0


def warm_cost(networks: dict[str, Method], warm: Method, scratch: Method) -> WarmCost:
    """The warm start's cost per seed (means over seeds), the parts' training included."""

    def flops(method: Method) -> float:
        return _mean(
            [train_flops(method.flops, t.samples, len(t.history)) for t in method.trainings()]
        )

    def seconds(method: Method) -> float:
        return _mean([t.train_seconds for t in method.trainings()])

    reached = {
        seed: _reached(s.training, scratch.seeds[seed].training if seed in scratch.seeds else None)
        for seed, s in warm.seeds.items()
        if s.training is not None
    }
    return WarmCost(
        parts_seconds=sum(seconds(m) for m in networks.values()),
        merged_seconds=seconds(warm),
        parts_train_flops=sum(flops(m) for m in networks.values()),
        merged_train_flops=flops(warm),
        scratch_train_flops=flops(scratch),
        scratch_seconds=seconds(scratch),
        epochs_to_scratch_best=reached,
    )


def matched_epochs(
    merged_flops: int | None, merged_epochs: int, part_flops: int | None, floor: int, cap: int
) -> int:
    """The epochs that give a part the merged model's training FLOPs (the same samples per
    epoch, 3x the forward FLOPs per sample either way): round(merged epochs x merged FLOPs /
    part FLOPs), at least ``floor`` (the epoch-matched epochs) and at most ``cap``."""
    if not merged_flops or not part_flops:
        return floor
    return max(floor, min(cap, round(merged_epochs * merged_flops / part_flops)))


Epochs = dict[str, dict[str, int]]  # spec name -> seed -> epochs


def compute_matched(
    job: Job, specs: dict[str, str], merged: Method, run: RunSpec, seeds: tuple[int, ...]
) -> tuple[dict[str, Method], Epochs]:
    """Each part trained again with the merged model's training FLOPs of the same seed (the
    epochs it actually trained, early stopping included), under ``OUT/ablation/compute/``."""
    settings = job.study.ablation.compute_matched if job.study.ablation else None
    assert settings is not None
    floor = job.opts.epochs or job.study.train.epochs
    train = settings.settings(job.study.train)  # the schedule that anneals within the budget
    job = replace(job, study=job.study.model_copy(update={"train": train}))
    results: dict[str, dict[str, SeedResult]] = {name: {} for name in specs}
    epochs: Epochs = {name: {} for name in specs}
    for seed in settings.seeds if settings.seeds is not None else seeds:
        training = merged.seeds[str(seed)].training if str(seed) in merged.seeds else None
        if training is None:
            continue
        for name, spec in specs.items():
            _, part_flops = network_cost([spec], run.input.channels)
            n = matched_epochs(
                merged.flops, len(training.history), part_flops, floor, settings.max_epochs
            )
            folder = job.root / "ablation" / "compute" / name / f"seed{seed}"
            results[name][str(seed)] = train_and_eval(job, [spec], run, folder, seed, epochs=n)
            epochs[name][str(seed)] = n
    methods = {
        name: method_of(
            job.study,
            run,
            "compute",
            results[name],
            [specs[name]],
            label=f"{name} (compute-matched)",
        )
        for name in specs
        if results[name]
    }
    return methods, {k: v for k, v in epochs.items() if v}


def compute_parts(
    matched: ComputeMatched, networks: dict[str, Method], specs: dict[str, str]
) -> dict[str, str]:
    """The parts to train again with the merged model's FLOPs: all, or (``parts: best``) the
    one with the lowest validation loss among the epoch-matched ``networks``."""
    if matched.parts == "all":
        return dict(specs)
    best, _ = best_on_validation(networks)
    return {best: specs[best]}


def run_ablation(
    job: Job,
    specs: dict[str, str],
    runs: dict[str, Method],
    seeds: tuple[int, ...],
    wide: tuple[str, str] | None = None,
) -> Ablation | None:
    """Each spec alone in the ablation run's setting beside the merged model, every seed; with
    ``wide`` (name, spec path) also one network widened to the merged model's size."""
    if job.study.ablation is None:
        job.echo("the study file has no ablation: block; --ablation ignored")
        return None
    run = next(r for r in job.study.runs if r.name == job.study.ablation.run)
    per_part: dict[str, dict[str, SeedResult]] = {name: {} for name in specs}
    votes, warms, wides = {}, {}, {}
    for seed in seeds:
        parts = parts_of(job, specs, run, job.root / "ablation" / "parts", seed)
        for name, result in parts.items():
            per_part[name][str(seed)] = result
        votes[str(seed)] = _voting(job_for(job, run), parts, run.input.value)
        warms[str(seed)] = warm_seed(job, specs, run, parts, job.root / "ablation" / "warm", seed)
        wide_seeds = job.study.ablation.wide_seeds
        if wide is not None and (wide_seeds is None or seed in wide_seeds):
            folder = job.root / "ablation" / "wide" / wide[0] / f"seed{seed}"
            wides[str(seed)] = train_and_eval(job, [wide[1]], run, folder, seed)
    networks = {
        name: method_of(job.study, run, "part", per_part[name], [specs[name]], label=name)
        for name in specs
    }
    voting = _voting_method(specs, run, votes)
    warm = method_of(job.study, run, "warm", warms, list(specs.values()), label=WARM)
    widened = None
    if wide is not None and wides:
        widened = method_of(
            job.study, run, "wide", wides, [wide[1]], label=f"{wide[0]} (one wide network)"
        )
    compute: dict[str, Method] = {}
    compute_epochs: Epochs = {}
    matched = job.study.ablation.compute_matched
    if matched is not None:
        chosen = compute_parts(matched, networks, specs)
        compute, compute_epochs = compute_matched(job, chosen, runs[run.name], run, seeds)
    return Ablation(
        setting=run.name,
        networks=networks,
        wide=widened,
        voting=voting,
        warm=warm,
        compute=compute,
        compute_epochs=compute_epochs,
        warm_cost=warm_cost(networks, warm, runs[run.name]),
        step_time=step_times(specs, run, job_for(job, run).data, job.study.train.batch_size),
    )
