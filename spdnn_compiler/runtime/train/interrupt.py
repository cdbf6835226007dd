"""Ctrl-C during ``spdnnc train``, made reliable.

Python raises a signal's KeyboardInterrupt in whatever frame is running; when that is a
garbage-collection or import-lock callback, the exception is printed as "ignored" and the run
goes on. :func:`catching` records the request as well, and :func:`check`, called between steps,
raises it again there. A SIGINT that was ignored when the run started (a background job of a
shell without job control, e.g. ``cmd &`` in a script) stays ignored.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType


class _State:
    requested = False


def _handle(signum: int, frame: FrameType | None) -> None:
    _State.requested = True
    raise KeyboardInterrupt


@contextmanager
def catching() -> Iterator[None]:
    """Within the block, SIGINT raises KeyboardInterrupt and is remembered for :func:`check`."""
    main = threading.current_thread() is threading.main_thread()
    previous = signal.getsignal(signal.SIGINT) if main else None
    install = previous is signal.default_int_handler  # not ours already, nor ignored
    if install:
        _State.requested = False
        signal.signal(signal.SIGINT, _handle)
    try:
        yield
    finally:
        if install:
            signal.signal(signal.SIGINT, previous)
            _State.requested = False


def check() -> None:
    """Raise KeyboardInterrupt if a Ctrl-C arrived (and was swallowed) since :func:`catching`."""
    if _State.requested:
        raise KeyboardInterrupt
