"""hp-launch with real processes: the stop sequence (SIGINT, SIGTERM, SIGABRT with the stacks,
SIGKILL; stop order, a recorder last; no orphan left) and a node that fails to start failing the
launch, on toy node processes. The shipped launch files with the twin's own nodes (and their
per-node log files): test_launch_files.py; a node process whose ROS shutdown hangs, ended by its
own watchdog: test_node_signals.py."""

from __future__ import annotations

import io
import re
import sys
import textwrap
import threading
import time
import uuid
from pathlib import Path
from typing import Any

import pytest
from nodes_support import marked_processes

from hp_bringup.launch import LaunchConfigError, Launcher, LaunchSpec, NodeSpec
from hp_bringup.launch_file import read_launch_file

WAIT_S = 60.0


def _marked_processes(marker: str) -> list[int]:
    return marked_processes("HP_LAUNCH_TEST", marker)


# ------------------------------------------------------------------------------ escalation


def _every_executable_runs(monkeypatch: Any, script: Path) -> None:
    """Make every node's executable the Python ``script`` (its arguments passed on)."""
    wrapper = script.with_suffix("")
    wrapper.write_text(f"#!/bin/sh\nexec {sys.executable} {script} \"$@\"\n")
    wrapper.chmod(0o755)
    monkeypatch.setattr("hp_bringup.launch.executable_path", lambda package, executable: wrapper)


def _stop_when_ready(launcher: Launcher, out: io.StringIO, nodes: int) -> None:
    """Ask ``launcher`` to stop (from a thread) once ``nodes`` of its nodes printed "ready"."""
    def stop() -> None:
        deadline = time.monotonic() + WAIT_S
        while out.getvalue().count("] ready") < nodes and time.monotonic() < deadline:
            time.sleep(0.05)
        launcher.request_stop()

    threading.Thread(target=stop, daemon=True).start()


def test_the_stop_sequence_escalates_keeps_the_stop_order_and_leaves_no_orphans(monkeypatch: Any,
                                                                               tmp_path: Path) -> None:
    """Nodes that ignore SIGINT (and SIGTERM, and SIGABRT) are stopped by the next signal; the
    one stopped by SIGABRT printed where it hung first; a child they started in their process
    group does not survive them. A node of stop_order 1 is signalled only once every node of
    order 0 has exited."""
    marker = uuid.uuid4().hex
    script = tmp_path / "stubborn.py"
    script.write_text(textwrap.dedent("""
        import signal, subprocess, sys, time
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        if "--ignore-term" in sys.argv:
            signal.signal(signal.SIGTERM, signal.SIG_IGN)
        if "--ignore-abort" in sys.argv:
            signal.signal(signal.SIGABRT, signal.SIG_IGN)
        subprocess.Popen([sys.executable, "-c", "import time; time.sleep(300)"])  # a grandchild
        print("ready", flush=True)
        time.sleep(300)
    """))
    _every_executable_runs(monkeypatch, script)
    monkeypatch.setenv("HP_LAUNCH_TEST", marker)
    spec = LaunchSpec(nodes=(NodeSpec("soft", "x", "stubborn"), NodeSpec("hard", "x", "stubborn", args=("--ignore-term",)),
                             NodeSpec("harder", "x", "stubborn", args=("--ignore-term", "--ignore-abort"))))
    out = io.StringIO()
    launcher = Launcher(spec, out=out, sigint_timeout_s=0.5, sigterm_timeout_s=0.5)
    _stop_when_ready(launcher, out, 3)
    start = time.monotonic()
    code = launcher.run()
    log = out.getvalue()
    assert code == 1, log  # none stopped cleanly
    assert "still running after SIGINT + 0.5 s: soft, hard, harder; sending SIGTERM" in log, log
    assert "still running after SIGTERM + 0.5 s: hard, harder; sending SIGABRT" in log, log
    assert "still running after SIGABRT + 2 s: harder; sending SIGKILL" in log, log
    assert re.search(r"failed: soft \(exit -15 when stopped\), hard \(exit -6 when stopped\), "
                     r"harder \(exit -9 when stopped\)", log), log
    # the aborted node's stack, where it hung (faulthandler), is in its output
    assert re.search(r"\[hard\] Current thread .*most recent call first", log), log
    assert re.search(r"\[hard\]   File .*stubborn.py\", line \d+ in <module>", log), log
    assert time.monotonic() - start < WAIT_S
    assert _marked_processes(marker) == []  # grandchildren included

    stops = tmp_path / "stops.log"
    script = tmp_path / "logger.py"
    script.write_text(textwrap.dedent(f"""
        import signal, sys, time
        def stop(*_):
            time.sleep(0.3)  # a node that takes a moment to stop
            with open({str(stops)!r}, "a") as f:
                f.write(sys.argv[1] + "\\n")
            sys.exit(0)
        signal.signal(signal.SIGINT, stop)
        print("ready", flush=True)
        time.sleep(300)
    """))
    _every_executable_runs(monkeypatch, script)
    spec = LaunchSpec(nodes=(NodeSpec("recorder", "x", "logger", args=("recorder",), stop_order=1),
                             NodeSpec("a", "x", "logger", args=("a",)), NodeSpec("b", "x", "logger", args=("b",))))
    out = io.StringIO()
    launcher = Launcher(spec, out=out, sigint_timeout_s=5.0, sigterm_timeout_s=1.0)
    _stop_when_ready(launcher, out, 3)
    assert launcher.run() == 0, out.getvalue()
    order = stops.read_text().split()
    assert sorted(order[:2]) == ["a", "b"] and order[2] == "recorder", order

    # a node that cannot start (it exits 2 at once, as a node refusing a parameter does) fails the
    # launch, and every other node is stopped; each node's output is in its own log file
    stops.unlink()
    script.write_text(textwrap.dedent(f"""
        import os, signal, sys, time
        up = {str(tmp_path / "steady.up")!r}
        if sys.argv[1] == "broken":  # (once the other node can take its stop signal)
            for _ in range(600):
                if os.path.exists(up):
                    break
                time.sleep(0.05)
            print("cannot start: warmup_s = 3.0 ...", flush=True)
            sys.exit(2)
        def stop(*_):
            with open({str(stops)!r}, "a") as f:
                f.write(sys.argv[1] + "\\n")
            sys.exit(0)
        signal.signal(signal.SIGINT, stop)
        open(up, "w").close()
        time.sleep(300)
    """))
    spec = LaunchSpec(nodes=(NodeSpec("steady", "x", "logger", args=("steady",)),
                             NodeSpec("broken", "x", "logger", args=("broken",), namespace="/lf")))
    out = io.StringIO()
    launcher = Launcher(spec, out=out, log_dir=tmp_path / "logs", sigint_timeout_s=5.0, sigterm_timeout_s=1.0)
    assert launcher.run() == 1, out.getvalue()
    log = out.getvalue()
    assert re.search(r"\[lf/broken\] cannot start: warmup_s = 3\.0", log), log
    assert "lf/broken exited with 2: stopping every node" in log and "failed: lf/broken (exit 2)" in log, log
    assert stops.read_text().split() == ["steady"]  # stopped by its SIGINT, not left running
    assert "cannot start" in (tmp_path / "logs" / "lf_broken.log").read_text()
    bad = tmp_path / "bad.launch.yaml"
    bad.write_text("launch:\n  - let: {name: hp_launch, value: '{stop_order: {a: 10}}'}\n"
                   "  - node: {pkg: x, exec: y, name: a}\n")
    with pytest.raises(LaunchConfigError) as err:
        read_launch_file(bad)
    assert err.value.field == "let hp_launch.stop_order"
