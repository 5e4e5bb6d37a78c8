"""Helpers of the tests/test_nodes_*.py modules: node processes and bounded waits.

A :class:`NodeProcess` is one console script of the workspace (what ``ros2 run`` starts),
in its own process group, with its output collected; :class:`Processes` stops every one
it started (SIGINT, then after a bound SIGABRT, which makes a Python node print the stacks
of its threads into its output (``PYTHONFAULTHANDLER=1``), then SIGKILL) however the test ends.
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
import tomllib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import pytest

#: Bound of every wait for discovery, start-up and replies on a loaded 2-core machine [s].
WAIT_S = 60.0
REPO = Path(__file__).resolve().parents[1]


def source_roots() -> list[Path]:
    """The source roots of the workspace's Python packages: pyproject.toml's pytest pythonpath."""
    config = tomllib.loads((REPO / "pyproject.toml").read_text())
    return [REPO / p for p in config["tool"]["pytest"]["ini_options"]["pythonpath"]]


def source_env(env: dict[str, str]) -> dict[str, str]:
    """A copy of ``env`` whose PYTHONPATH puts the source tree first (child processes then
    import the code under test, as pytest does)."""
    out = dict(env)
    out["PYTHONPATH"] = os.pathsep.join([*map(str, source_roots()), env.get("PYTHONPATH", "")])
    return out


def executable(package: str, name: str) -> str:
    """<prefix>/lib/<package>/<name>, as ``ros2 run`` finds it."""
    from ament_index_python.packages import get_package_prefix

    path = Path(get_package_prefix(package)) / "lib" / package / name
    assert os.access(path, os.X_OK), f"{path} is not built: run ros2_ws/bootstrap.sh"
    return str(path)


class NodeProcess:
    """One node process (console script + ``--ros-args``) with its output collected."""

    def __init__(self, package: str, name: str, ros_args: Sequence[str], env: dict[str, str], args: Sequence[str] = ()):
        self.label = f"{package}/{name} {' '.join(ros_args)}"
        cmd = [executable(package, name), *args]
        if ros_args:
            cmd += ["--ros-args", *ros_args]
        env = dict(env, PYTHONFAULTHANDLER="1")  # SIGABRT prints the stacks (see kill_hung)
        self.process = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                        stderr=subprocess.STDOUT, text=True, start_new_session=True)
        self._lines: list[str] = []
        self._reader = threading.Thread(target=self._pump, daemon=True)
        self._reader.start()

    def _pump(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            self._lines.append(line)

    @property
    def output(self) -> str:
        return "".join(self._lines)

    @property
    def pid(self) -> int:
        return self.process.pid

    def check_alive(self) -> bool:
        """True while running; fails the test (with the node's output) once it has exited."""
        code = self.process.poll()
        if code is not None:
            pytest.fail(f"{self.label} exited with {code}:\n{self.output}")
        return True

    def stop(self, sig: int = signal.SIGINT, timeout_s: float = 20.0) -> int:
        """Send ``sig``, wait (bounded) for the exit; SIGKILL the group if it does not come."""
        if self.process.poll() is None:
            self.process.send_signal(sig)
        try:
            code = self.process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.kill_hung()
            pytest.fail(f"{self.label} did not stop within {timeout_s} s of signal {sig}:\n{self.output}")
        self._reader.join(timeout=5)
        return code

    def kill_hung(self) -> None:
        """A node that did not stop: SIGABRT (its stacks go to its output), then SIGKILL its group."""
        try:
            os.kill(self.process.pid, signal.SIGABRT)
            self.process.wait(timeout=3)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            pass
        self.kill()
        self._reader.join(timeout=5)

    def kill(self) -> None:
        """SIGKILL the whole process group (a crash) and reap it."""
        try:
            os.killpg(self.process.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.process.wait(timeout=10)


class Processes:
    """Starts node processes; :meth:`close` stops all of them (bounded)."""

    def __init__(self, env: dict[str, str]) -> None:
        self.env = env
        self.started: list[NodeProcess] = []

    def start(self, package: str, name: str, *ros_args: str, args: Sequence[str] = ()) -> NodeProcess:
        node = NodeProcess(package, name, list(ros_args), self.env, args)
        self.started.append(node)
        return node

    def close(self) -> None:
        for node in self.started:
            if node.process.poll() is None:
                node.process.send_signal(signal.SIGINT)
        deadline = time.monotonic() + 20.0
        for node in self.started:
            try:
                node.process.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                node.kill_hung()
            try:
                os.killpg(node.process.pid, signal.SIGKILL)  # anything left in its group
            except ProcessLookupError:
                pass


def hang_forever_in(directory: Path, function: str) -> Path:
    """Write ``directory``/sitecustomize.py, which replaces ``function`` (a dotted name such as
    ``rclpy.node.Node.destroy_node``) by one that never returns (``hang_for_good`` in a stack);
    put ``directory`` first on a process's PYTHONPATH to make that process hang there."""
    module, _, _ = function.rpartition(".")
    while module and module[module.rfind(".") + 1:][:1].isupper():  # a class: import its module
        module = module.rpartition(".")[0]
    (directory / "sitecustomize.py").write_text(
        f"import threading\nimport {module}\n"
        "def hang_for_good(*args, **kwargs):\n"
        "    threading.Event().wait()\n"
        f"{function} = hang_for_good\n")
    return directory


def marked_processes(variable: str, marker: str) -> list[int]:
    """PIDs of every process on the machine whose environment holds ``variable=marker``
    (children and grandchildren inherit it, whatever process group they run in)."""
    found = []
    needle = f"{variable}={marker}".encode()
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            env = Path(f"/proc/{entry}/environ").read_bytes()
        except OSError:
            continue
        if needle in env.split(b"\0"):
            found.append(int(entry))
    return found


def all_alive(*nodes: NodeProcess) -> Callable[[], bool]:
    """A predicate that fails the test as soon as one of ``nodes`` has exited."""
    return lambda: all(n.check_alive() for n in nodes)


def wait_service(ros: Any, client: Any, nodes: Sequence[NodeProcess], what: str) -> None:
    alive = all_alive(*nodes)
    ros.spin_until(lambda: alive() and client.service_is_ready(), WAIT_S, what)


def call(ros: Any, client: Any, request: Any, what: str, timeout_s: float = WAIT_S) -> Any:
    return ros.wait_future(client.call_async(request), timeout_s, what)


def send_goal(ros: Any, client: Any, goal: Any, name: str, feedback_callback: Callable[[Any], None] | None = None) -> Any:
    """The goal handle of ``goal`` sent on the ActionClient ``client`` (sent again while
    unanswered: :func:`hp_ros.actions.send_goal`); fails the test if no attempt is answered."""
    from hp_ros.actions import send_goal as send

    try:
        return send(client, goal, name, lambda future, t: ros.spin_for(future.done, t),
                    feedback_callback=feedback_callback, log=print)
    except TimeoutError as err:
        pytest.fail(str(err))

