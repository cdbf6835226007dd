"""``spdnnc data labels``: a segmenter's predicted labels for a data folder (wiring only).

The command is the training wing's (it scores with the segmentation task's IoU, and the data
wing imports no model); :mod:`..cli` adds it to the ``data`` group.

Late imports: the command imports :mod:`.labels` (torch, OpenCV) when it runs: the CLI loads
this module on start-up, and ``spdnnc --help`` must not pay torch's ~4.6 s.
"""

from __future__ import annotations

from pathlib import Path

import click

from ...clitools import reports_errors
from ..model.shipped import SEGMENTER
from ..options import echo, set_threads, threads_option


@click.command("labels", context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("data", metavar="DATA", type=click.Path(file_okay=False, path_type=Path))
@click.option(
    "--model",
    "model",
    default=SEGMENTER,
    show_default=True,
    help="The segmenter: a shipped model's name or a segmentation checkpoint (RUN/best.pt).",
)
@click.option(
    "-o",
    "--out",
    "out",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="The labels folder: new, empty, or one this command wrote (then reused or rewritten).",
)
@threads_option
@reports_errors
def labels_command(data: Path, model: str, out: Path, threads: int | None) -> None:
    """Write a segmenter's labels for DATA into the folder --out, to train a gray+seg model
    on what a segmenter sees.

    \b
      spdnnc data labels data/synth -o data/predicted
      spdnnc train SPEC --data data/predicted --input gray+seg --out runs/seg

    OUT/semantic/NAME.png holds the segmenter's class ids for every sample (at the image's
    own size, nearest neighbour); every other entry of DATA is linked into OUT, so a run on
    OUT reads DATA with the predicted labels. OUT/labels.json records the model and data they
    came from: run again, unchanged labels are reused, a changed model or data rewrites them.
    DATA is never written. Printed: mIoU and pixel accuracy per split against DATA's own
    semantic/ (the renderer's), if it has one.
    """
    from .labels import label_folder, score_lines

    set_threads(threads)
    done = label_folder(data, model, out, echo)
    if not done.written:
        echo(f"{out}: the labels of {model} for this data are unchanged, reused")
    else:
        echo(f"{out}: labels written for {sum(done.counts.values())} images")
    echo("\n".join(score_lines(done)))
