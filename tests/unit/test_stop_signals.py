"""One stop-signal mechanism for every process of the twin (hp_bag.process.stop_signals):
SIGINT and SIGTERM set the stop with the first signal's name and number, neither interrupts
the process, and the previous handlers come back afterwards."""

from __future__ import annotations

import os
import signal

import pytest

from hp_bag.process import stop_signals


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=lambda s: s.name)
def test_a_signal_sets_the_stop_with_its_name_and_number_and_the_handlers_come_back(sig: signal.Signals) -> None:
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    with stop_signals() as stop:
        assert not stop.is_set() and stop.signum is None
        os.kill(os.getpid(), sig)  # delivered to the main thread's handler at the next bytecode
        os.kill(os.getpid(), signal.SIGINT if sig == signal.SIGTERM else signal.SIGTERM)  # a second one
        assert stop.is_set()
        assert (stop.reason, stop.signum) == (sig.name, int(sig)), "the first signal is the one named"
    assert {s: signal.getsignal(s) for s in before} == before
