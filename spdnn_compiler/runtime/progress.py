"""The runtime's one progress display: a tqdm bar on a terminal, a plain line every
:data:`PLAIN_PROGRESS_S` seconds otherwise (a log file, CI, ``nohup``), so long work is never
silent in a log. Used by the worker pool (data synth, targets, lidar, caches) and the trainer.

It imports no numpy or torch (tqdm: ~20 ms).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any

from tqdm import tqdm

PLAIN_PROGRESS_S = 30.0  # seconds between progress lines when stderr is not a terminal


def _stderr(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


class Progress:
    """tqdm on a terminal; a plain line every :data:`PLAIN_PROGRESS_S` otherwise.

    ``total`` steps of ``unit`` (None: unknown); ``enabled`` False shows nothing (a rank that
    does not speak); ``echo`` writes a plain line (stderr by default); ``span`` ends the line's
    time left (``" in the epoch"``)."""

    def __init__(
        self,
        total: int | None,
        desc: str,
        enabled: bool = True,
        echo: Callable[[str], None] = _stderr,
        unit: str = "sample",
        span: str = "",
    ) -> None:
        self.plain = enabled and not sys.stderr.isatty()
        self.bar = tqdm(
            total=total,
            desc=desc,
            unit=unit,
            leave=False,
            disable=True if (self.plain or not enabled) else None,
        )
        self.total, self.done, self.desc, self.echo = total, 0, desc, echo
        self.unit, self.span = unit, span
        self.start = self.last = time.perf_counter()

    def update(self, n: int = 1) -> None:
        """``n`` more steps done."""
        self.bar.update(n)
        self.done += n
        now = time.perf_counter()
        if self.plain and now - self.last >= PLAIN_PROGRESS_S:
            self.echo(self.line(now))
            self.last = now

    def line(self, now: float) -> str:
        """The plain line: done of total, the rate and the time left."""
        rate = self.done / max(now - self.start, 1e-9)
        if self.total is None:
            return f"{self.desc}: {self.done} {self.unit}s, {rate:.1f}/s"
        eta = (self.total - self.done) / max(rate, 1e-9)
        return (
            f"{self.desc}: {self.done}/{self.total} {self.unit}s, {rate:.1f}/s, "
            f"{eta:.0f} s left{self.span}"
        )

    def set_postfix(self, **values: Any) -> None:
        """Values shown after the bar (a terminal only)."""
        self.bar.set_postfix(**values)

    def close(self) -> None:
        """Remove the bar."""
        self.bar.close()
