"""Ctrl-C during training is remembered, so a KeyboardInterrupt that lands where Python swallows
it (a garbage-collection or import-lock callback) is raised again between steps."""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator

import pytest

from spdnn_compiler.runtime.train import interrupt


@pytest.fixture
def default_sigint() -> Iterator[None]:
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def test_a_swallowed_ctrl_c_is_raised_again_by_check(default_sigint: None) -> None:
    with interrupt.catching():
        interrupt.check()  # nothing requested yet
        with pytest.raises(KeyboardInterrupt):  # raised as usual ... then swallowed here,
            os.kill(os.getpid(), signal.SIGINT)  # as a GC or import-lock callback does
        with pytest.raises(KeyboardInterrupt):
            interrupt.check()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
    interrupt.check()  # the request ends with the block


def test_an_ignored_sigint_stays_ignored(default_sigint: None) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with interrupt.catching():
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        os.kill(os.getpid(), signal.SIGINT)  # ignored: no exception, nothing requested
        interrupt.check()


def test_a_nested_block_keeps_the_outer_request(default_sigint: None) -> None:
    with interrupt.catching():
        with interrupt.catching():  # the handler is already ours: nothing reinstalled
            with pytest.raises(KeyboardInterrupt):
                os.kill(os.getpid(), signal.SIGINT)
        with pytest.raises(KeyboardInterrupt):  # still requested after the inner block
            interrupt.check()
