"""``hp-launch`` (``hp-twin launch``): run a ROS 2 YAML launch file, each node a process of its own.

There is no ``ros2 launch`` in this environment (launch / launch_ros have no wheels); this runs
the same files, with the same command line::

    hp-twin launch hp_bringup live_twin.launch.yaml                # a file of a package's share/
    hp-twin launch hp_bringup fleet.launch.yaml trucks:=5 recording:=fleet
    hp-twin launch my_setup.launch.yaml --log-dir runs/x           # any file; logs also per node
    hp-twin launch hp_bringup fleet.launch.yaml --show-args        # the arguments it takes

The subset of the format it reads, and the extension for what ros2 launch has no word for
(stop order, optional nodes, a fleet of trucks), are in :mod:`hp_bringup.launch_file`.

Every node runs in its own process group, its output lines are prefixed ``[namespace/name]``
and collected on the launcher's stdout (and in ``<log-dir>/<namespace>_<name>.log``). Ctrl-C
(SIGINT) or SIGTERM stops every node, lowest stop order first: SIGINT to each process group,
then SIGTERM after ``--sigint-timeout``, then SIGABRT after ``--sigterm-timeout`` to the node's
process only (every node runs with ``PYTHONFAULTHANDLER=1``, so a Python node that hangs prints
the stack of each of its threads into its log first; no core file), then SIGKILL (to the group)
after 2 s more; the launcher returns once every group is empty (no orphans). A node that exits
with an error stops every other node (unless the file names it optional); a node with
``on_exit: shutdown`` that ends stops them too.
Exit code: 0 when every node ended cleanly, 1 when one failed, 2 for a bad file or argument.
"""

from __future__ import annotations

import argparse
import os
import resource
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import yaml

from hp_bag.process import START_GATE_ENV, stop_signals

from .launch_file import LaunchConfigError, LaunchFile, parse_arguments, read_launch_file

#: Where shipped launch files live, relative to a package's share directory.
SHARE_SUBDIR = "launch"


@dataclass(frozen=True)
class NodeSpec:
    """One node process of a launch."""

    name: str
    package: str
    executable: str
    namespace: str = ""
    parameters: tuple[Mapping[str, Any] | Path, ...] = ()
    remappings: tuple[tuple[str, str], ...] = ()
    args: tuple[str, ...] = ()
    ros_args: tuple[str, ...] = ()
    env: Mapping[str, str] = field(default_factory=dict)
    required: bool = True
    exit_stops_all: bool = False
    nice: int = 0
    stop_order: int = 0

    @property
    def fully_qualified_name(self) -> str:
        ns = "/" + self.namespace.strip("/") if self.namespace.strip("/") else ""
        return f"{ns}/{self.name}"

    @property
    def label(self) -> str:
        """Log prefix and log-file stem: the fully qualified name without the leading '/'."""
        return self.fully_qualified_name.lstrip("/")


@dataclass(frozen=True)
class LaunchSpec:
    """A launch: its nodes, in start order."""

    nodes: tuple[NodeSpec, ...]
    description: str = ""
    source: Path | None = None


def spec_of(launch: LaunchFile) -> LaunchSpec:
    """The LaunchSpec of a read launch file (the extension's stop orders and optional nodes applied)."""
    nodes = []
    for entry in launch.nodes:
        fqn = entry.fully_qualified_name
        order = launch.stop_order.get(fqn, launch.stop_order.get(entry.name, 0))
        optional = fqn in launch.optional or entry.name in launch.optional
        nodes.append(NodeSpec(name=entry.name, package=entry.package, executable=entry.executable,
                              namespace=entry.namespace, parameters=tuple(entry.parameters),
                              remappings=tuple(entry.remappings), args=tuple(entry.args),
                              ros_args=tuple(entry.ros_args), env=dict(entry.env), required=not optional,
                              exit_stops_all=entry.exit_stops_all, nice=entry.nice, stop_order=order))
    if not nodes:
        raise LaunchConfigError(str(launch.path), "no node", "a launch file that starts at least one node")
    return LaunchSpec(nodes=tuple(nodes), description=launch.description, source=launch.path)


def _source_share(package: str) -> Path | None:
    """The source tree's stand-in for share/<package> (hp_bringup only: its launch/ folder)."""
    here = Path(__file__).resolve().parents[1]
    return here if package == "hp_bringup" else None


def find_launch_file(package_or_path: str, file_name: str | None = None) -> Path:
    """The launch file ``ros2 launch PACKAGE FILE`` (or ``ros2 launch PATH``) runs: FILE found
    anywhere under the package's share directory (the source tree without an ament index)."""
    if file_name is None:
        path = Path(package_or_path)
        if path.is_file():
            return path
        raise LaunchConfigError("launch file", package_or_path, "an existing file, or PACKAGE FILE")
    shares: list[Path] = []
    try:
        from ament_index_python.packages import get_package_share_directory

        shares.append(Path(get_package_share_directory(package_or_path)))
    except (ImportError, LookupError, ValueError, OSError):  # OSError: AMENT_PREFIX_PATH unset
        pass
    source = _source_share(package_or_path)
    if source is not None:
        shares.append(source)
    if not shares:
        raise LaunchConfigError("package", package_or_path, "a package in AMENT_PREFIX_PATH")
    for share in shares:
        found = sorted(p for p in share.rglob(file_name) if p.is_file() and ".venv" not in p.parts)
        if len(found) > 1:
            raise LaunchConfigError("launch file", file_name, f"a name found once in {share} (found: "
                                    + ", ".join(str(p) for p in found) + ")")
        if found:
            return found[0]
    shipped = sorted({p.name for s in shares for p in (s / SHARE_SUBDIR).glob("*.launch.yaml")})
    raise LaunchConfigError("launch file", file_name, f"a launch file of {package_or_path}: " + ", ".join(shipped))


def load_launch(package_or_path: str, file_name: str | None = None,
                arguments: Mapping[str, str] | None = None) -> LaunchSpec:
    """The LaunchSpec of a launch file with the given launch arguments."""
    return spec_of(read_launch_file(find_launch_file(package_or_path, file_name), arguments))


def executable_path(package: str, executable: str) -> Path:
    """<package prefix>/lib/<package>/<executable>, as ``ros2 run`` finds it."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        prefix = Path(get_package_prefix(package))
    except (PackageNotFoundError, LookupError, ValueError) as err:
        raise LaunchConfigError("package", package, f"a package in AMENT_PREFIX_PATH ({err})") from None
    path = prefix / "lib" / package / executable
    if not os.access(path, os.X_OK):
        raise LaunchConfigError(f"{package}.executable", executable, f"an executable in {path.parent}")
    return path


def node_command(spec: NodeSpec, params_dir: Path) -> list[str]:
    """The command line of one node: executable, args, then --ros-args (name, namespace,
    parameter files -- inline values written to ``params_dir`` -- remappings, ros_args)."""
    cmd = [str(executable_path(spec.package, spec.executable)), *spec.args, "--ros-args", "-r", f"__node:={spec.name}"]
    if spec.namespace.strip("/"):
        cmd += ["-r", f"__ns:=/{spec.namespace.strip('/')}"]
    for j, entry in enumerate(spec.parameters):
        if isinstance(entry, Path):
            if not entry.exists():
                raise LaunchConfigError(f"{spec.name}.parameters[{j}].file", str(entry), "an existing parameter file")
            path = entry
        else:
            path = params_dir / f"{spec.label.replace('/', '_')}_{j}.yaml"
            path.write_text(yaml.safe_dump({spec.fully_qualified_name: {"ros__parameters": dict(entry)}}))
        cmd += ["--params-file", str(path)]
    for src, dst in spec.remappings:
        cmd += ["-r", f"{src}:={dst}"]
    return cmd + list(spec.ros_args)


@dataclass
class _Running:
    spec: NodeSpec
    process: subprocess.Popen
    reader: threading.Thread
    returncode: int | None = None


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _signal_group(pgid: int, sig: int) -> None:
    try:
        os.killpg(pgid, sig)
    except ProcessLookupError:
        pass


class LaunchGate:
    """Holds the node processes of one or more launches before they join ROS
    (:func:`hp_bag.process.pass_start_gate`): they start, load Python and their libraries,
    and wait until :meth:`open` lets them on; one stopped meanwhile (SIGINT), or whose
    holder dies, ends with 0 without having joined ROS. :meth:`close` once those launches
    have stopped."""

    def __init__(self) -> None:
        self._read, self._write = os.pipe()  # (neither end is inherited unless passed)

    def child_env(self) -> dict[str, str]:
        return {START_GATE_ENV: str(self._read)}

    def child_fds(self) -> tuple[int, ...]:
        return (self._read,)

    def open(self, nodes: int) -> None:
        """Let ``nodes`` node processes (started already or still to start) on, once each."""
        os.write(self._write, b"g" * nodes)
        os.close(self._write)
        self._write = -1

    def close(self) -> None:
        for fd in (self._read, self._write):
            if fd >= 0:
                os.close(fd)
        self._read = self._write = -1


class Launcher:
    """Runs a LaunchSpec: start, supervise, stop (see the module docstring). ``gate``: every
    node process starts behind it (:class:`LaunchGate`)."""

    def __init__(self, spec: LaunchSpec, out: TextIO = sys.stdout, log_dir: Path | None = None,
                 sigint_timeout_s: float = 10.0, sigterm_timeout_s: float = 8.0,
                 stop: threading.Event | None = None, gate: LaunchGate | None = None) -> None:
        self.spec = spec
        self.gate = gate
        self.out = out
        self.log_dir = log_dir
        self.sigint_timeout_s = sigint_timeout_s
        self.sigterm_timeout_s = sigterm_timeout_s
        self._running: list[_Running] = []
        self._out_lock = threading.Lock()
        self._stop = stop if stop is not None else threading.Event()  # set: stop every node
        self.failed: list[str] = []

    def say(self, text: str) -> None:
        with self._out_lock:
            self.out.write(f"[hp-launch] {text}\n")
            self.out.flush()

    def _pump(self, name: str, stream: TextIO, log: TextIO | None) -> None:
        prefix = f"[{name}] "
        for line in stream:
            with self._out_lock:
                self.out.write(prefix + line if line.endswith("\n") else prefix + line + "\n")
                self.out.flush()
            if log is not None:
                log.write(line)
                log.flush()
        if log is not None:
            log.close()

    def request_stop(self) -> None:
        """Ask the supervision loop to stop every node."""
        self._stop.set()

    def run(self) -> int:
        with tempfile.TemporaryDirectory(prefix="hp-launch-") as tmp:
            try:
                commands = [node_command(spec, Path(tmp)) for spec in self.spec.nodes]
            except LaunchConfigError as err:
                self.say(f"error: {err}")
                return 2
            if self.log_dir is not None:
                self.log_dir.mkdir(parents=True, exist_ok=True)
            try:
                for spec, cmd in zip(self.spec.nodes, commands):
                    if self._stop.is_set():
                        break
                    self._start(spec, cmd)
                self._supervise()
            finally:
                self._stop_all()
        if self.failed:
            self.say("failed: " + ", ".join(self.failed))
            return 1
        self.say("all nodes stopped cleanly")
        return 0

    def _start(self, spec: NodeSpec, cmd: list[str]) -> None:
        env = dict(os.environ, **spec.env, PYTHONUNBUFFERED="1", PYTHONFAULTHANDLER="1")
        fds: tuple[int, ...] = ()
        if self.gate is not None:
            env.update(self.gate.child_env())
            fds = self.gate.child_fds()
        nice = spec.nice

        def in_child() -> None:
            resource.setrlimit(resource.RLIMIT_CORE, (0, 0))  # a node aborted when stopping leaves no core file
            if nice:
                os.nice(nice)

        process = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                   preexec_fn=in_child, pass_fds=fds,
                                   text=True, bufsize=1, env=env, start_new_session=True)
        log_path = self.log_dir / f"{spec.label.replace('/', '_')}.log" if self.log_dir is not None else None
        log = log_path.open("w") if log_path is not None else None
        reader = threading.Thread(target=self._pump, args=(spec.label, process.stdout, log), daemon=True)
        reader.start()
        self._running.append(_Running(spec, process, reader))
        self.say(f"started {spec.fully_qualified_name} (pid {process.pid}): {' '.join(cmd)}")

    def _supervise(self) -> None:
        while not self._stop.is_set():
            alive = 0
            for r in self._running:
                if r.returncode is not None:
                    continue
                code = r.process.poll()
                if code is None:
                    alive += 1
                    continue
                r.returncode = code
                _signal_group(r.process.pid, signal.SIGKILL)  # anything the node left in its group
                if code != 0 and r.spec.required:
                    self.failed.append(f"{r.spec.label} (exit {code})")
                    self.say(f"{r.spec.label} exited with {code}: stopping every node")
                    return
                self.say(f"{r.spec.label} exited with {code}")
                if code == 0 and r.spec.exit_stops_all:
                    self.say(f"{r.spec.label} finished: stopping every node")
                    return
            if alive == 0:
                return
            self._stop.wait(0.1)
        self.say("stop requested: stopping every node")

    def _stop_all(self) -> None:
        for order in sorted({r.spec.stop_order for r in self._running}):
            self._stop_group([r for r in self._running if r.spec.stop_order == order])

    def _stop_group(self, group: list[_Running]) -> None:
        live = [r for r in group if r.returncode is None]
        for sig, timeout in ((signal.SIGINT, self.sigint_timeout_s), (signal.SIGTERM, self.sigterm_timeout_s),
                             (signal.SIGABRT, 2.0), (signal.SIGKILL, 5.0)):
            live = [r for r in live if r.process.poll() is None]
            if not live:
                break
            for r in live:
                if sig == signal.SIGABRT:  # the node only: its stack, not those of its children
                    try:
                        os.kill(r.process.pid, sig)
                    except ProcessLookupError:
                        pass
                else:
                    _signal_group(r.process.pid, sig)
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline and any(r.process.poll() is None for r in live):
                time.sleep(0.05)
            if sig != signal.SIGKILL and any(r.process.poll() is None for r in live):
                then = {signal.SIGINT: "SIGTERM", signal.SIGTERM: "SIGABRT (its threads' stacks follow in its log)",
                        signal.SIGABRT: "SIGKILL"}[sig]
                self.say(f"still running after {signal.Signals(sig).name} + {timeout:g} s: "
                         + ", ".join(r.spec.label for r in live if r.process.poll() is None) + f"; sending {then}")
        for r in group:
            code = r.process.wait()
            if r.returncode is None:
                r.returncode = code
                # stopped by us: a clean exit is 0 (or death by the SIGINT we sent)
                if code not in (0, -signal.SIGINT) and r.spec.required:
                    self.failed.append(f"{r.spec.label} (exit {code} when stopped)")
            if _group_alive(r.process.pid):
                _signal_group(r.process.pid, signal.SIGKILL)
            r.reader.join(timeout=5.0)


#: ros2 launch's options that hp-launch does not run: refused naming them.
REFUSED_OPTIONS: dict[tuple[str, ...], str] = {
    ("-d", "--debug"): "the launch system's debug output",
    ("--launch-prefix",): "a prefix command before every executable",
    ("--launch-prefix-filter",): "which executables get the prefix",
}


def _parser() -> argparse.ArgumentParser:
    from hp_bag.cli_support import ArgumentParser, refuse_options

    ap = ArgumentParser(prog="hp-launch", description=__doc__.splitlines()[0],
                                 epilog="Exit codes: 0 every node ended cleanly, 1 a node failed, 2 a bad file or "
                                        "argument.")
    ap.add_argument("-n", "--noninteractive", action="store_true",
                    help="run without a terminal (always so here; accepted for ros2 launch's command lines)")
    shown = ap.add_mutually_exclusive_group()
    shown.add_argument("-p", "--print", "--print-description", action="store_true",
                       help="print the command line of every node the file starts, and exit")
    shown.add_argument("-s", "--show-args", "--show-arguments", action="store_true",
                       help="show the arguments the launch file takes, and exit")
    ap.add_argument("-a", "--show-all-subprocesses-output", action="store_true",
                    help="show every node's output (always so here: prefixed [namespace/name])")
    refuse_options(ap, REFUSED_OPTIONS, "hp-launch")
    ap.add_argument("--log-dir", type=Path, help="hp-launch: also write each node's output to LOG_DIR/<name>.log")
    ap.add_argument("--sigint-timeout", type=float, default=10.0,
                    help="hp-launch: seconds to wait after SIGINT before SIGTERM (default 10)")
    ap.add_argument("--sigterm-timeout", type=float, default=8.0,
                    help="hp-launch: seconds to wait after SIGTERM before SIGABRT (default 8: a node's own "
                         "watchdog ends a hung node 14 s after the first signal, before it)")
    ap.add_argument("package_name", help="the package whose share directory holds the file, or a launch file's path")
    ap.add_argument("launch_file_name", nargs="?", help="the launch file (e.g. live_twin.launch.yaml)")
    ap.add_argument("launch_arguments", nargs="*", help="arguments to the launch file: <name>:=<value>")
    return ap


def show_arguments(launch: LaunchFile) -> str:
    """The arguments of a launch file, as ``ros2 launch --show-args`` prints them."""
    lines = ["Arguments (pass arguments as '<name>:=<value>'):"]
    for arg in launch.arguments:
        text = f"\n    '{arg.name}':\n        {arg.description}"
        if arg.choices:
            text += "\n        Valid choices are: " + str(list(arg.choices))
        if arg.default is not None:
            text += f"\n        (default: '{arg.default}')"
        lines.append(text)
    if not launch.arguments:
        lines.append("\n  No arguments.")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_intermixed_args(argv)
    given = list(args.launch_arguments)
    file_name = args.launch_file_name
    if file_name is not None and ":=" in file_name:  # `hp-launch PATH name:=value ...`
        given.insert(0, file_name)
        file_name = None
    try:
        launch = read_launch_file(find_launch_file(args.package_name, file_name), parse_arguments(given))
        if args.show_args:
            print(show_arguments(launch))
            return 0
        spec = spec_of(launch)
        if args.print:
            with tempfile.TemporaryDirectory() as tmp:
                for node in spec.nodes:
                    extra = [f"(nice {node.nice})"] if node.nice else []
                    extra += [f"(stop order {node.stop_order})"] if node.stop_order else []
                    print(" ".join(node_command(node, Path(tmp)) + extra))
            return 0
    except LaunchConfigError as err:
        print(f"hp-launch: error: {err}", file=sys.stderr)
        return 2
    with stop_signals() as stop:
        launcher = Launcher(spec, log_dir=args.log_dir, sigint_timeout_s=args.sigint_timeout,
                            sigterm_timeout_s=args.sigterm_timeout, stop=stop)
        launcher.say(f"{spec.source}: {spec.description}".rstrip(": "))
        return launcher.run()


if __name__ == "__main__":
    sys.exit(main())
