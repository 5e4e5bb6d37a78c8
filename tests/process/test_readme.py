"""Every command the README and the pages of docs/ give runs as written.

The commands are those of ``docs_support.readme_commands`` (the fenced ``bash`` blocks and the
inline ``ros2_ws/hp-twin ...`` commands of README.md and docs/*.md), each distinct command once,
in the order of the README, then the pages by name. They run from a scratch folder that links
``ros2_ws`` and ``tests`` of this checkout (so the files they write land there), in this
module's ROS domain, the main jobs first (so that ``runs/latest`` exists for the commands that
read its bag). How each is run, when running it in full would not fit a test:

* ``hp-twin main`` with the README's options plus a short budget (4 s runs, no robustness
  seeds; 6 x 3 generations unless the README gives a budget);
* ``hp-twin test`` with ``--collect-only -q -n 0`` (the suite does not run itself; one
  collection in this process rather than one in each of the two workers);
* benchmarks and soak scripts with ``--help`` (they print figures over minutes);
* nodes, the launcher, ``hp-twin live`` and the recorder until they say they are up (a node's first
  log line; every node of a launch; the recorder's "recording into"), then SIGINT: they must stop
  cleanly (with ``--help``, to their end).

A command fails the test on a non-zero exit code, "not found", "No such file" or a traceback.
The one block for a full ROS 2 install (``source /opt/ros/...``, in docs/full-ros2-install.md)
cannot run here (tests/unit/test_docs.py checks that it is the only one).
"""

from __future__ import annotations

import os
import re
import shlex
import signal
import subprocess
import time
from pathlib import Path

import pytest
from docs_support import readme_commands
from nodes_support import REPO

pytestmark = pytest.mark.ros

SHORT_JOB = ["--duration-s", "4", "--robustness-seeds", "0"]
TINY_BUDGET = ["--population-size", "6", "--generations", "3"]
#: Longest wait for a long-running command to say it is up [s].
UP_WITHIN_S = 60.0
FAILURE_SIGNS = ("not found", "No such file", "Traceback (most recent call last)")


def _how(command: str) -> tuple[str, list[str]]:
    """(mode, argv) for one README command (see the module docstring)."""
    argv = shlex.split(command)
    if argv[:2] == ["ros2_ws/hp-twin", "main"]:
        if "--help" in argv:
            return "run", argv
        return "job", argv + SHORT_JOB + ([] if "--generations" in argv else TINY_BUDGET)
    if argv[:2] == ["ros2_ws/hp-twin", "test"]:
        return "run", argv + ["--collect-only", "-q", "-n", "0"]
    if any(re.search(r"tests/benchmarks/\w+\.py$", a) for a in argv):
        return "run", argv if "--help" in argv else argv + ["--help"]
    if "--help" in argv or "--print" in argv or "--show-args" in argv:
        return "run", argv
    if any(a in ("hp-launch", "hp-record") for a in argv) or argv[1:3] in (["run", "hp_ros"], ["run", "hp_live"]) \
            or argv[1:2] in (["live"], ["launch"]) or argv[1:3] == ["bag", "record"]:
        return "for_a_while", argv
    return "run", argv


@pytest.fixture(scope="module")
def scratch(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("readme")
    for name in ("ros2_ws", "tests"):
        (root / name).symlink_to(REPO / name)
    (root / "runs").mkdir()
    return root


def _run(argv: list[str], mode: str, cwd: Path, env: dict[str, str], n: int) -> tuple[int, str]:
    if mode == "job":
        argv = [*argv, "--out", str(cwd / "runs" / f"twin-readme-{n}")]
    if mode == "for_a_while":
        log = cwd / f"command-{n}.log"
        with open(log, "w") as sink:
            p = subprocess.Popen(argv, cwd=cwd, env=env, stdout=sink, stderr=subprocess.STDOUT, text=True,
                                 start_new_session=True)
        deadline = time.monotonic() + UP_WITHIN_S
        while p.poll() is None and not _is_up(log.read_text()) and time.monotonic() < deadline:
            time.sleep(0.1)
        still_running = p.poll() is None
        if still_running:
            os.killpg(p.pid, signal.SIGINT)
        try:
            p.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
            return -9, log.read_text() + "\n(did not stop within 60 s of SIGINT)"
        return (p.returncode if still_running else -1000 - p.returncode), log.read_text()
    proc = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    return proc.returncode, proc.stdout + proc.stderr


def _is_up(output: str) -> bool:
    """Whether a long-running command's output says it is up: every node a launch started
    logged a line, a single node logged its first, the recorder records."""
    started = re.findall(r"\[hp-launch\] started (\S+) \(pid", output)
    if started:
        return all(f"[{name.lstrip('/')}] " in output for name in started)
    return "recording into" in output or re.search(r"^\[(INFO|WARN)\] \[\d", output, re.M) is not None


@pytest.mark.slow(seconds=180)
def test_every_readme_command_runs(scratch: Path, ros_env: dict[str, str]) -> None:
    env = dict(ros_env)
    commands = readme_commands()
    ordered = sorted(commands, key=lambda c: _how(c)[0] != "job")  # the main jobs first: runs/latest
    failures = []
    for n, command in enumerate(ordered):
        mode, argv = _how(command)
        began = time.monotonic()
        code, out = _run(argv, mode, scratch, env, n)
        print(f"{time.monotonic() - began:6.1f} s  {command}")
        bad_sign = next((s for s in FAILURE_SIGNS if s in out), None)
        if code != 0 or bad_sign:
            why = f"exit {code}" if code > -1000 else f"ended by itself with {-1000 - code} before SIGINT"
            failures.append(f"{command}\n  ({mode}: {' '.join(argv)}): {why}"
                            + (f", printed {bad_sign!r}" if bad_sign else "") + "\n" + out[-1500:])
    assert not failures, "\n\n".join(failures)
    assert (scratch / "runs" / "latest" / "bag" / "metadata.yaml").is_file()
