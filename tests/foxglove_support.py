"""Open bags the way Foxglove and Lichtblick do, with their own TypeScript libraries.

:func:`decode_with_foxglove` runs tests/js/decode_mcap.mjs (``@mcap/core`` indexed reader
with ``@mcap/support``'s decompressors, ``@foxglove/rosmsg`` ``parse(text, {ros2: true})``
and ``@foxglove/rosmsg2-serialization`` ``MessageReader``, as Foxglove's ``parseChannel``
does) on an MCAP file or a bag directory and returns its JSON report (the keys are listed
at the top of decode_mcap.mjs). The libraries are pinned in tests/js/package-lock.json and
installed by ros2_ws/bootstrap.sh (``npm ci``); Node.js >= 20 must be on PATH.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parents[1]
JS_DIR = REPO / "tests" / "js"
HARNESS = JS_DIR / "decode_mcap.mjs"
#: Bound of one decode run [s] (a few thousand messages take about a second).
DECODE_TIMEOUT_S = 120.0


def decode_with_foxglove(
    path: str | os.PathLike[str], dump_topics: Iterable[str] = (), timeout_s: float = DECODE_TIMEOUT_S
) -> dict[str, Any]:
    """Decode ``path`` (an .mcap file or a bag directory) with Foxglove's libraries.

    ``dump_topics``: topics whose decoded messages the report includes (``files[].dump``).
    Fails the test (with the harness's stderr) when node or the libraries are missing, the
    harness does not finish within ``timeout_s``, or a file cannot be read at all; schema and
    message errors are in the report (``topics[...].first_error``), for the caller to assert.
    """
    node = shutil.which("node")
    if node is None:
        pytest.fail("node is not on PATH: install Node.js >= 20 with npm (Debian: apt-get install nodejs npm), "
                    "then run ros2_ws/bootstrap.sh (it installs tests/js)")
    if not (JS_DIR / "node_modules" / "@foxglove" / "rosmsg2-serialization").is_dir():
        pytest.fail(f"Foxglove's libraries are not installed in {JS_DIR / 'node_modules'}: run ros2_ws/bootstrap.sh")
    topics = list(dump_topics)
    cmd = [node, str(HARNESS), str(path), *(["--dump", *topics] if topics else [])]
    try:
        proc = subprocess.run(cmd, cwd=JS_DIR, capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired as exc:
        stderr = exc.stderr.decode(errors="replace") if isinstance(exc.stderr, bytes) else exc.stderr or ""
        pytest.fail(f"decode_mcap.mjs {path} did not finish within {timeout_s} s; stderr:\n{stderr}")
    try:
        report: dict[str, Any] = json.loads(proc.stdout)
    except ValueError:
        pytest.fail(f"decode_mcap.mjs {path} exited {proc.returncode} without a JSON report; stderr:\n{proc.stderr}"
                    f"\nstdout (start):\n{proc.stdout[:2000]}")
    if proc.returncode != 0:
        errors = [report.get("read_error")] + [f"{f['path']}: {f['read_error']}" for f in report.get("files", [])
                                               if f.get("read_error")]
        pytest.fail(f"decode_mcap.mjs {path} exited {proc.returncode}: {[e for e in errors if e]}; "
                    f"stderr:\n{proc.stderr}")
    return report


def topic_counts(report: dict[str, Any]) -> dict[str, tuple[int, int]]:
    """(messages decoded, messages) per topic, summed over the files of the report."""
    out: dict[str, tuple[int, int]] = {}
    for f in report["files"]:
        for topic, t in f["topics"].items():
            ok, total = out.get(topic, (0, 0))
            out[topic] = (ok + t["decoded_ok"], total + t["message_count"])
    return out


def topic_errors(report: dict[str, Any]) -> dict[str, str]:
    """The first schema or decode error per topic (topics without one are left out)."""
    return {topic: t["first_error"] for f in report["files"] for topic, t in f["topics"].items() if t["first_error"]}


def dumped_messages(report: dict[str, Any]) -> dict[str, list[Any]]:
    """The decoded messages of the dumped topics, in file order (None for one that failed)."""
    out: dict[str, list[Any]] = {}
    for f in report["files"]:
        for topic, entries in f.get("dump", {}).items():
            out.setdefault(topic, []).extend(e.get("message") for e in entries)
    return out


def differences(expected: Any, decoded: Any, where: str = "msg") -> list[str]:
    """Where ``decoded`` (from the report) differs from ``expected`` (plain values, e.g.
    msgs_support.to_plain of what was published): field names and their order, list
    lengths, bool vs number, and numbers exactly (a float64 that JSON wrote as an integer
    is compared as a float)."""
    if isinstance(expected, dict):
        if not isinstance(decoded, dict) or list(decoded) != list(expected):
            keys = list(decoded) if isinstance(decoded, dict) else decoded
            return [f"{where}: fields {keys!r}, expected {list(expected)!r}"]
        return [d for key in expected for d in differences(expected[key], decoded[key], f"{where}.{key}")]
    if isinstance(expected, list):
        if not isinstance(decoded, list) or len(decoded) != len(expected):
            return [f"{where}: {decoded!r}, expected {expected!r}"]
        return [d for i, (e, g) in enumerate(zip(expected, decoded)) for d in differences(e, g, f"{where}[{i}]")]
    if isinstance(expected, bool) or isinstance(decoded, bool):
        same = type(decoded) is type(expected) and decoded == expected
    elif isinstance(expected, float):
        same = isinstance(decoded, (int, float)) and float(decoded) == expected
    elif isinstance(expected, int):
        same = type(decoded) is int and decoded == expected
    else:
        same = type(decoded) is type(expected) and decoded == expected
    return [] if same else [f"{where}: {decoded!r}, expected {expected!r}"]


CLIENT = JS_DIR / "ws_client.mjs"


def _node_and_libraries() -> str:
    node = shutil.which("node")
    if node is None:
        pytest.fail("node is not on PATH: install Node.js >= 20 with npm (Debian: apt-get install nodejs npm), "
                    "then run ros2_ws/bootstrap.sh (it installs tests/js)")
    for lib in ("@foxglove/ws-protocol", "ws"):
        if not (JS_DIR / "node_modules" / lib).is_dir():
            pytest.fail(f"{lib} is not installed in {JS_DIR / 'node_modules'}: run ros2_ws/bootstrap.sh")
    return node


def bridge_client_command(url: str, *options: str) -> list[str]:
    """The command line of tests/js/ws_client.mjs (an independent Foxglove WebSocket client)
    on ``url`` with ``options`` (listed at the top of ws_client.mjs)."""
    return [_node_and_libraries(), str(CLIENT), url, *options]


def watch_bridge(url: str, *options: str, timeout_s: float = 120.0) -> dict[str, Any]:
    """Run tests/js/ws_client.mjs against a Foxglove WebSocket server and return its JSON
    report: the channels advertised, per subscribed topic the messages received and decoded
    with Foxglove's libraries (``--dump TOPIC``: the decoded messages), the time broadcasts.
    Fails the test when the client cannot connect or gives no report."""
    cmd = bridge_client_command(url, *options)
    try:
        proc = subprocess.run(cmd, cwd=JS_DIR, capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"ws_client.mjs {url} did not finish within {timeout_s} s; stderr:\n{exc.stderr!r}")
    return parse_client_report(proc.returncode, proc.stdout, proc.stderr)


def parse_client_report(code: int | None, stdout: str, stderr: str) -> dict[str, Any]:
    """The JSON report of a finished ws_client.mjs run (fails the test without one)."""
    if code != 0:
        pytest.fail(f"ws_client.mjs exited {code}; stderr:\n{stderr}")
    try:
        report: dict[str, Any] = json.loads(stdout)
    except ValueError:
        pytest.fail(f"ws_client.mjs gave no JSON report; stderr:\n{stderr}\nstdout (start):\n{stdout[:2000]}")
    return report
