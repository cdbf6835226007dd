"""The measured sweep behind the default training recipe (docs/training.md).

    .venv/bin/python tools/recipe_sweep.py --data build/wdata --out results/sweep [--limit 800]

Trains the merged paper model (gray -> post) once per recipe below with ``spdnnc train`` on the
first ``--limit`` training samples (the same samples, seed and epochs for every recipe),
evaluates each best checkpoint on the test split against the exact truth with ``spdnnc eval``,
and writes ``OUT/sweep.json`` and the Markdown table ``OUT/sweep.md``. A run already finished
is reused (its folder is kept), so an interrupted sweep continues where it stopped.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from spdnn_compiler.runtime.infer.evalrecords import read_eval_json
from spdnn_compiler.runtime.model import checkpoint
from spdnn_compiler.runtime.model.records import RunRecord
from spdnn_compiler.runtime.model.toolrecords import SweepRecord, SweepResult

ROOT = Path(__file__).resolve().parents[1]
SPECS = sorted(str(p) for p in (ROOT / "specs/paper").glob("*.yaml"))
RECIPES: dict[str, list[str]] = {
    "paper (SGD 0.01, constant, no aug.)": ["--recipe", "paper"],
    "SGD 0.05 nesterov, cosine, photometric": [
        "--recipe", "paper", "--lr", "0.05", "--schedule", "cosine", "--warmup-epochs", "1",
        "--augment", "photometric", "--clip-grad", "1",
    ],
    "AdamW 1e-3, cosine, photometric": ["--recipe", "default", "--lr", "0.001"],
    "AdamW 2e-3, cosine, photometric (default)": ["--recipe", "default"],
    "AdamW 3e-3, one-cycle, photometric": [
        "--recipe", "default", "--lr", "0.003", "--schedule", "onecycle",
    ],
}  # fmt: skip

# The second sweep: the default recipe with each depth loss (train/losses.py).
LOSSES: dict[str, list[str]] = {
    "default recipe, loss mse": ["--recipe", "default", "--loss", "mse"],
    "default recipe, loss mse+rel+ssim": ["--recipe", "default", "--loss", "mse+rel+ssim"],
    "default recipe, loss mse+log+ssim": ["--recipe", "default", "--loss", "mse+log+ssim"],
}
SETS = {"recipes": RECIPES, "losses": LOSSES}


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() else "-" for c in name.split(" (")[0].lower()).strip("-")


def _parallel(jobs: list[tuple[str, list[str]]], args: argparse.Namespace) -> list[SweepResult]:
    """Run the candidates ``args.jobs`` at a time (each on one thread), in their order."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        return list(pool.map(lambda job: run(job[0], job[1], args), jobs))


def run(name: str, extra: list[str], args: argparse.Namespace) -> SweepResult:
    """Train one recipe (or reuse the finished run) and evaluate its best checkpoint."""
    out = args.out / "runs" / _slug(name)
    spdnnc = [sys.executable, "-m", "spdnn_compiler"]
    common = ["--data", str(args.data), "--out", str(out), "--epochs", str(args.epochs),
              "--limit", str(args.limit), "--seed", "0", "--patience", "0", "--threads", "1",
              *extra]  # fmt: skip
    resume = ["--resume"] if (out / "last.pt").is_file() else []
    subprocess.run([*spdnnc, "train", *SPECS, *common, *resume], check=True)
    metrics = out / "test.json"
    subprocess.run([*spdnnc, "eval", str(out / "best.pt"), "--data", str(args.data),
                    "--json", str(metrics)], check=True)  # fmt: skip
    config = RunRecord.read(out)
    rows = checkpoint.load(out / "last.pt").history  # what log.csv is written from
    steps = (out / "steps.jsonl").read_text().splitlines()
    return SweepResult(
        recipe=name,
        arguments=extra,
        best_epoch=config.status.best_epoch,
        converged_at=next((r.epoch for r in rows if r.converged), None),
        seconds=sum(r.seconds for r in rows),
        test=read_eval_json(metrics).metrics,  # spdnnc eval --json
        steps_logged=len(steps),
        precision=config.precision_used,
    )


def table(results: list[SweepResult]) -> str:
    """The Markdown table of docs/training.md."""
    lines = [
        "| recipe | best epoch | converged at | train time (s) | test PSNR | SSIM | δ<1.25 "
        "| Abs Rel |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        conv = r.converged_at if r.converged_at is not None else "not yet"
        lines.append(f"| {r.recipe} | {r.best_epoch} | {conv} | {r.seconds:.0f} | {r.cells()} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--out", type=Path, default=ROOT / "results/sweep")
    parser.add_argument("--limit", type=int, default=800)
    parser.add_argument("--epochs", type=int, default=8)
    parser.add_argument("--only", help="run just the recipes whose name contains this")
    parser.add_argument("--set", choices=sorted(SETS), default="recipes",
                        help="the candidates: recipes (sweep.*) or losses (losses.*)")  # fmt: skip
    parser.add_argument("--jobs", type=int, default=1, help="candidates trained at once")
    args = parser.parse_args()
    chosen = [(n, e) for n, e in SETS[args.set].items() if not args.only or args.only in n]
    results = _parallel(chosen, args)
    args.out.mkdir(parents=True, exist_ok=True)
    stem = "sweep" if args.set == "recipes" else "losses"
    command = " ".join(["python", "tools/recipe_sweep.py", *sys.argv[1:]])
    record = SweepRecord(
        data=str(args.data), limit=args.limit, epochs=args.epochs, command=command, results=results
    )
    (args.out / f"{stem}.json").write_text(record.text())
    (args.out / f"{stem}.md").write_text(table(results))
    print(table(results))


if __name__ == "__main__":
    main()
