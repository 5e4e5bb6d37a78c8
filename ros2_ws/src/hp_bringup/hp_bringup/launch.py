"""``hp-launch``: start a named set of ROS 2 nodes as separate processes from a YAML file.

There is no ``ros2 launch`` in this environment (launch / launch_ros are not available as
wheels), so this is the project's launcher::

    hp-launch live_twin                      # a configuration shipped in share/hp_bringup/launch/
    hp-launch my_setup.yaml --log-dir runs/x # any description file; logs also written per node

Description (YAML)::

    description: what this configuration is
    nodes:
      - name: road                 # node name (``-r __node:=``); namespace/name is unique
        package: hp_ros            # executable = <prefix of package>/lib/<package>/<executable>
        executable: road
        namespace: /truck1         # optional (``-r __ns:=``)
        parameters:                # optional list: inline mappings and/or parameter files
          - {seed: 3, rate_factor: 1.0}
          - file: best.yaml        # relative to this description file
        remappings: {road: /truck1/road}   # optional, from: to
        args: []                   # optional, before --ros-args
        ros_args: []               # optional, appended after --ros-args
        env: {}                    # optional extra environment
        required: true             # default: a non-zero exit stops everything (launcher exits 1)
        exit_stops_all: false      # a clean exit (0) of this node ends the launch (e.g. an optimiser)
        nice: 0                    # scheduling priority, 0..19 (higher = yields the CPU to the others)
        stop_order: 0              # 0..9: stopped after every node of a lower order has exited
                                   # (a recorder: 1, so that it holds what the others sent)

Strings may use ``${VAR}`` environment variables. Every node runs in its own process
group, its output lines are prefixed ``[namespace/name]`` and collected on the launcher's stdout
(and in ``<log-dir>/<namespace>_<name>.log``). Ctrl-C (SIGINT) or SIGTERM stops every node, lowest ``stop_order`` first: SIGINT to
each process group, then SIGTERM after ``--sigint-timeout``, then SIGABRT after
``--sigterm-timeout`` to the node's process only (every node runs with ``PYTHONFAULTHANDLER=1``, so a Python node that hangs
prints the stack of each of its threads into its log first; no core file), then SIGKILL (to the group) after
2 s more; the launcher returns once every group is empty (no orphans).
Exit code: 0 when every node ended cleanly, 1 when one failed, 2 for a bad description.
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
from typing import TYPE_CHECKING, Any, TextIO

import yaml

from hp_bag.process import stop_signals

if TYPE_CHECKING:
    from .fleet import FleetOptions

#: Where shipped descriptions live, relative to a package's share directory.
SHARE_SUBDIR = "launch"


class LaunchConfigError(ValueError):
    """A launch description is invalid; names the field, the value and what is allowed."""

    def __init__(self, field_name: str, value: Any, allowed: str) -> None:
        self.field = field_name
        super().__init__(f"{field_name} = {value!r} is invalid; allowed: {allowed}")


@dataclass(frozen=True)
class NodeSpec:
    """One node process of a launch description."""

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
    """A launch description: its nodes, in start order."""

    nodes: tuple[NodeSpec, ...]
    description: str = ""
    source: Path | None = None


def _expand(value: Any) -> Any:
    if isinstance(value, str):
        return os.path.expandvars(value)
    if isinstance(value, list):
        return [_expand(v) for v in value]
    if isinstance(value, dict):
        return {k: _expand(v) for k, v in value.items()}
    return value


def _str_list(where: str, value: Any) -> tuple[str, ...]:
    if value is None:
        return ()
    if not isinstance(value, list) or not all(isinstance(v, (str, int, float)) for v in value):
        raise LaunchConfigError(where, value, "a list of strings")
    return tuple(str(v) for v in value)


def _node_spec(i: int, item: Any, base_dir: Path) -> NodeSpec:
    where = f"nodes[{i}]"
    if not isinstance(item, dict):
        raise LaunchConfigError(where, item, "a mapping with name, package, executable")
    known = {"name", "package", "executable", "namespace", "parameters", "remappings", "args", "ros_args", "env",
             "required", "exit_stops_all", "nice", "stop_order"}
    for key in item:
        if key not in known:
            raise LaunchConfigError(f"{where}.{key}", item[key], "one of " + ", ".join(sorted(known)))
    for key in ("name", "package", "executable"):
        if not isinstance(item.get(key), str) or not item[key]:
            raise LaunchConfigError(f"{where}.{key}", item.get(key), "a non-empty string")
    namespace = item.get("namespace", "") or ""
    if not isinstance(namespace, str):
        raise LaunchConfigError(f"{where}.namespace", namespace, "a string such as /truck1")
    parameters: list[Mapping[str, Any] | Path] = []
    raw = item.get("parameters") or []
    if not isinstance(raw, list):
        raise LaunchConfigError(f"{where}.parameters", raw, "a list of mappings and {file: path} entries")
    for j, entry in enumerate(raw):
        if isinstance(entry, dict) and set(entry) == {"file"} and isinstance(entry["file"], str):
            path = Path(entry["file"])
            path = path if path.is_absolute() else base_dir / path
            parameters.append(path)
        elif isinstance(entry, dict):
            parameters.append(dict(entry))
        else:
            raise LaunchConfigError(f"{where}.parameters[{j}]", entry, "a mapping of parameter values or {file: path}")
    remaps = item.get("remappings") or {}
    if isinstance(remaps, dict):
        remappings = tuple((str(k), str(v)) for k, v in remaps.items())
    elif isinstance(remaps, list) and all(isinstance(r, str) and ":=" in r for r in remaps):
        remappings = tuple((r.split(":=", 1)[0], r.split(":=", 1)[1]) for r in remaps)
    else:
        raise LaunchConfigError(f"{where}.remappings", remaps, "a mapping from: to, or a list of 'from:=to'")
    env = item.get("env") or {}
    if not isinstance(env, dict):
        raise LaunchConfigError(f"{where}.env", env, "a mapping of variable names to values")
    flags: dict[str, Any] = {}
    for key, default in (("required", True), ("exit_stops_all", False)):
        flags[key] = item.get(key, default)
        if not isinstance(flags[key], bool):
            raise LaunchConfigError(f"{where}.{key}", flags[key], "true or false")
    nice = item.get("nice", 0)
    if isinstance(nice, bool) or not isinstance(nice, int) or not 0 <= nice <= 19:
        raise LaunchConfigError(f"{where}.nice", nice, "an integer in [0, 19]")
    flags["nice"] = nice
    stop_order = item.get("stop_order", 0)
    if isinstance(stop_order, bool) or not isinstance(stop_order, int) or not 0 <= stop_order <= 9:
        raise LaunchConfigError(f"{where}.stop_order", stop_order, "an integer in [0, 9]")
    flags["stop_order"] = stop_order
    return NodeSpec(
        name=item["name"], package=item["package"], executable=item["executable"], namespace=namespace,
        parameters=tuple(parameters), remappings=remappings, args=_str_list(f"{where}.args", item.get("args")),
        ros_args=_str_list(f"{where}.ros_args", item.get("ros_args")),
        env={str(k): str(v) for k, v in env.items()}, **flags,
    )


def parse_launch(data: Any, base_dir: Path, source: Path | None = None) -> LaunchSpec:
    """A LaunchSpec from a loaded description; LaunchConfigError naming the bad field."""
    if not isinstance(data, dict):
        raise LaunchConfigError("description file", data, "a mapping with a 'nodes' list")
    for key in data:
        if key not in ("nodes", "description"):
            raise LaunchConfigError(key, data[key], "top-level keys 'nodes' and 'description'")
    nodes = data.get("nodes")
    if not isinstance(nodes, list) or not nodes:
        raise LaunchConfigError("nodes", nodes, "a non-empty list of node entries")
    specs = tuple(_node_spec(i, _expand(item), base_dir) for i, item in enumerate(nodes))
    seen: dict[str, int] = {}
    for i, spec in enumerate(specs):
        fqn = spec.fully_qualified_name
        if fqn in seen:
            raise LaunchConfigError(f"nodes[{i}]", fqn, f"a namespace/name not used before (nodes[{seen[fqn]}])")
        seen[fqn] = i
    return LaunchSpec(nodes=specs, description=str(data.get("description", "")), source=source)


def find_description(name_or_path: str) -> Path:
    """A description file: a path, or the name of one shipped with hp_bringup (share/hp_bringup/launch)."""
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") and path.exists():
        return path
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory("hp_bringup")) / SHARE_SUBDIR / f"{path.stem}.yaml")
    except (ImportError, LookupError, ValueError, OSError):  # OSError: AMENT_PREFIX_PATH unset
        pass
    candidates.append(Path(__file__).resolve().parents[1] / SHARE_SUBDIR / f"{path.stem}.yaml")  # source tree
    for candidate in candidates:
        if candidate.exists():
            return candidate
    shipped = sorted(p.stem for c in candidates if c.parent.is_dir() for p in c.parent.glob("*.yaml"))
    raise LaunchConfigError("description", name_or_path, "an existing .yaml file or a shipped name: " + ", ".join(shipped))


def load_launch(name_or_path: str, fleet: FleetOptions | None = None) -> LaunchSpec:
    """A description file's LaunchSpec, a ``fleet`` block expanded (see :mod:`hp_bringup.fleet`)."""
    from .fleet import expand_fleet

    path = find_description(name_or_path)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise LaunchConfigError(str(path), "unparsable YAML", f"valid YAML ({err})") from None
    if isinstance(data, dict):
        data = expand_fleet(data, fleet)
    return parse_launch(data, path.parent, path)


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


class Launcher:
    """Runs a LaunchSpec: start, supervise, stop (see the module docstring)."""

    def __init__(self, spec: LaunchSpec, out: TextIO = sys.stdout, log_dir: Path | None = None,
                 sigint_timeout_s: float = 10.0, sigterm_timeout_s: float = 5.0,
                 stop: threading.Event | None = None) -> None:
        self.spec = spec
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
        nice = spec.nice

        def in_child() -> None:
            resource.setrlimit(resource.RLIMIT_CORE, (0, 0))  # a node aborted when stopping leaves no core file
            if nice:
                os.nice(nice)

        process = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                   preexec_fn=in_child,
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


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hp-launch", description=__doc__.splitlines()[0])
    parser.add_argument("description", help="a launch description .yaml, or a shipped name (live_twin, optimization, two_trucks, fleet)")
    parser.add_argument("--log-dir", type=Path, help="also write each node's output to LOG_DIR/<name>.log")
    parser.add_argument("--sigint-timeout", type=float, default=10.0, help="seconds to wait after SIGINT (default 10)")
    parser.add_argument("--sigterm-timeout", type=float, default=5.0, help="seconds to wait after SIGTERM (default 5)")
    parser.add_argument("--dry-run", action="store_true", help="print the command of every node and exit")
    fleet = parser.add_argument_group("fleets (descriptions with a 'fleet' block, e.g. 'fleet')")
    fleet.add_argument("--trucks", type=int, help="number of trucks, /truck_01 ... (default: the file's)")
    fleet.add_argument("--recording", choices=("per_truck", "fleet", "none"),
                       help="a bag per truck, one bag for the fleet, or none (default: the file's)")
    fleet.add_argument("--bag-dir", help="where the bags (and optimiser results) go (default: runs/fleet-<time>)")
    fleet.add_argument("--optimize", metavar="TRUCK", help="also start the optimiser for this truck (truck_NN)")
    args = parser.parse_args(argv)
    try:
        from .fleet import FleetOptions

        spec = load_launch(args.description, FleetOptions(args.trucks, args.recording, args.bag_dir, args.optimize))
        if args.dry_run:
            with tempfile.TemporaryDirectory() as tmp:
                for node in spec.nodes:
                    print(" ".join(node_command(node, Path(tmp))))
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
