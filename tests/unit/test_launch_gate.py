"""The start gate between a launching job and its node processes (hp_bringup.launch.LaunchGate
on the job's side, hp_bag.process.pass_start_gate on the node's): a node passes once per go,
ends (False) when the job closed the gate without one, and a bad gate is refused naming the
variable. The processes' side of it, end to end: tests/process/test_main_job.py."""

from __future__ import annotations

import os

import pytest

from hp_bag.process import START_GATE_ENV, pass_start_gate
from hp_bringup.launch import LaunchGate


def _behind(gate: LaunchGate, monkeypatch: pytest.MonkeyPatch) -> int:
    """Stand in for a node process started behind ``gate`` (its own copy of the read end)."""
    (fd,) = gate.child_fds()
    own = os.dup(fd)
    monkeypatch.setenv(START_GATE_ENV, str(own))
    return own


def test_each_go_lets_one_node_on_and_a_closed_gate_ends_the_rest(monkeypatch: pytest.MonkeyPatch) -> None:
    gate = LaunchGate()
    try:
        assert gate.child_env() == {START_GATE_ENV: str(gate.child_fds()[0])}
        gate.open(2)
        for expected in (True, True, False):  # two goes, then the pipe is closed: the third ends
            own = _behind(gate, monkeypatch)
            assert pass_start_gate() is expected
            assert START_GATE_ENV not in os.environ  # (not passed on to the node's own children)
            with pytest.raises(OSError):
                os.fstat(own)  # the node's end is closed after the wait
    finally:
        gate.close()
    gate.close()  # (twice is harmless: the job closes it on every exit path)


def test_a_gate_the_job_closes_without_a_go_ends_the_node(monkeypatch: pytest.MonkeyPatch) -> None:
    read, write = os.pipe()
    os.close(write)  # the job refused, or died: no go will come
    monkeypatch.setenv(START_GATE_ENV, str(read))
    assert pass_start_gate() is False


def test_no_gate_passes_at_once_and_a_bad_one_is_refused_naming_the_variable(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(START_GATE_ENV, raising=False)
    assert pass_start_gate() is True
    monkeypatch.setenv(START_GATE_ENV, "three")
    with pytest.raises(ValueError, match=f"{START_GATE_ENV} = 'three': expected the number of an inherited file"):
        pass_start_gate()
    unused = 999_999  # (a descriptor this process has not open: a freed one might be reused meanwhile)
    with pytest.raises(OSError):
        os.fstat(unused)
    monkeypatch.setenv(START_GATE_ENV, str(unused))
    with pytest.raises(ValueError, match=f"{START_GATE_ENV} = '{unused}': Bad file descriptor"):
        pass_start_gate()
