"""A small network of "hosts" on this machine: Linux network namespaces joined by a bridge.

Each host is a network namespace with its own loopback and one interface ``eth0``
(10.213.7.<n>/24, a private range that exists only inside the lab), the far end of its
veth pair plugged into a bridge that lives in a namespace of its own (the "switch"), so
nothing is added to the machine's own network stack. Multicast is on and routed to eth0,
so DDS discovery finds peers with ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` exactly as
between computers on one LAN (``multicast=False``: a network without it, where a discovery
server is needed); ``UDP_ONLY`` keeps Fast DDS off shared memory, so every byte
really crosses the interfaces (readable with :meth:`NetLab.bytes`).

The lab is a context manager: on every exit path its processes are killed and its
namespaces deleted (which deletes their interfaces). Namespaces left by a killed test
run (their owner process is gone) are removed when the next lab starts.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import time
import uuid
from collections.abc import Sequence
from pathlib import Path

SUBNET = "10.213.7"
PREFIX = "hplab"
#: Fast DDS without its shared-memory transport: discovery and data over UDP only.
UDP_ONLY = {"FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}


class LabUnavailable(RuntimeError):
    """This machine does not let us create network namespaces (the test skips, saying why)."""


def _ip(*args: str, ns: str | None = None, check: bool = True) -> subprocess.CompletedProcess:
    cmd = ["ip", *(("-n", ns) if ns else ()), *args]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if check and proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: {proc.stderr.strip()}")
    return proc


def _run(ns: str, *cmd: str) -> None:
    proc = subprocess.run(["ip", "netns", "exec", ns, *cmd], capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} in {ns}: {proc.stderr.strip()}")


def _sweep_stale() -> None:
    """Delete lab namespaces whose owning process no longer exists."""
    proc = _ip("netns", "list", check=False)
    for line in proc.stdout.splitlines():
        name = line.split()[0] if line.strip() else ""
        m = re.fullmatch(rf"{PREFIX}(\d+)-\w+-\w+", name)
        if m and not Path(f"/proc/{m.group(1)}").exists():
            _ip("netns", "delete", name, check=False)


class NetLab:
    """``hosts`` network namespaces on one bridge (see the module docstring)."""

    def __init__(self, hosts: int, multicast: bool = True) -> None:
        if shutil.which("ip") is None:
            raise LabUnavailable("no `ip` command (Debian: apt-get install iproute2)")
        self.tag = f"{PREFIX}{os.getpid()}-{uuid.uuid4().hex[:6]}"
        self.switch = f"{self.tag}-sw"
        self.hosts = [f"{self.tag}-h{i + 1}" for i in range(hosts)]
        self.marker = uuid.uuid4().hex
        self.multicast = multicast
        self._procs: list[subprocess.Popen] = []

    def address(self, host: int) -> str:
        """The IPv4 address of host ``host`` (0-based)."""
        return f"{SUBNET}.{host + 1}"

    def __enter__(self) -> NetLab:
        _sweep_stale()
        probe = _ip("netns", "add", self.switch, check=False)
        if probe.returncode != 0:
            raise LabUnavailable(f"cannot create a network namespace: {probe.stderr.strip()}")
        try:
            _ip("link", "add", "br0", "type", "bridge", ns=self.switch)
            _ip("link", "set", "br0", "up", ns=self.switch)
            for i, ns in enumerate(self.hosts):
                _ip("netns", "add", ns)
                _ip("link", "add", "eth0", "netns", ns, "type", "veth", "peer", "name", f"port{i}", "netns", self.switch)
                _ip("link", "set", f"port{i}", "master", "br0", "up", ns=self.switch)
                _ip("link", "set", "lo", "up", ns=ns)
                _ip("addr", "add", f"{self.address(i)}/24", "dev", "eth0", ns=ns)
                _ip("link", "set", "eth0", "multicast", "on", "up", ns=ns)
                if self.multicast:
                    _ip("route", "add", "224.0.0.0/4", "dev", "eth0", ns=ns)
                else:  # no socket may join a multicast group: nothing sent to one is ever received
                    _run(ns, "sysctl", "-qw", "net.ipv4.igmp_max_memberships=0")
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def start(self, host: int, cmd: Sequence[str], env: dict[str, str], log: Path) -> subprocess.Popen:
        """Run ``cmd`` on host ``host`` (its output to ``log``); killed when the lab closes."""
        env = dict(env, HP_NETLAB=self.marker, PYTHONUNBUFFERED="1")
        out = log.open("w")
        proc = subprocess.Popen(["ip", "netns", "exec", self.hosts[host], *cmd], env=env, stdout=out,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)
        out.close()
        self._procs.append(proc)
        return proc

    def bytes(self, host: int) -> tuple[int, int]:
        """(received, sent) bytes on host ``host``'s eth0 so far."""
        base = Path("/sys/class/net/eth0/statistics")
        proc = subprocess.run(["ip", "netns", "exec", self.hosts[host], "cat", str(base / "rx_bytes"), str(base / "tx_bytes")],
                              capture_output=True, text=True, check=True)
        rx, tx = proc.stdout.split()
        return int(rx), int(tx)

    def close_processes(self) -> None:
        """Kill every process started in the lab (the network stays)."""
        for proc in self._procs:
            if proc.poll() is None:
                try:
                    os.killpg(proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
        for proc in self._procs:
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pass
        self._procs.clear()
        _kill_marked(self.marker)

    def close(self) -> None:
        """Kill the lab's processes and delete its namespaces (and so its interfaces)."""
        self.close_processes()
        for ns in [*self.hosts, self.switch]:
            _ip("netns", "delete", ns, check=False)


def _kill_marked(marker: str) -> None:
    """SIGKILL every process whose environment carries this lab's marker (its whole tree)."""
    needle = f"HP_NETLAB={marker}".encode()
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        found = []
        for entry in Path("/proc").iterdir():
            if entry.name.isdigit():
                try:
                    if needle in (entry / "environ").read_bytes().split(b"\0"):
                        found.append(int(entry.name))
                except OSError:
                    continue
        if not found:
            return
        for pid in found:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        time.sleep(0.1)
