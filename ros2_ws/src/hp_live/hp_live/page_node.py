"""Strut-health page node: a small web page of the live twin, for a tablet or a browser.

``hp-twin run hp_live strut_health_page [--ros-args -r __ns:=/twin -p http_port:=8080]``, then
open ``http://127.0.0.1:8080/``. The page (static HTML/JS/CSS in ``share/hp_live/web``, no build
step, no third-party JavaScript) shows each corner's ride state, the health monitor's verdicts
and estimates (with their uncertainty) once a monitor publishes on ``monitor_topic``
("no monitor" until then), the load on the struts, the road's ISO 8608 roughness class
estimated from ``road`` (:class:`hp_live.page_state.RoughnessEstimator`), the last run
metrics, and live plots.

Data: the node subscribes (relative names: ``ride_state``, ``road``, ``run_metrics``,
``monitor_topic``) and every ``publish_period_s`` sends a JSON snapshot
(:class:`hp_live.page_state.PageState`) on the channel ``/page/state`` of its own Foxglove
WebSocket server (port ``ws_port``); the page speaks that protocol itself. Ride states and road
samples are taken raw and only every ``decimation``-th is deserialised (cheap at 1 kHz), and
the newest ride state at each snapshot.
Both servers bind to ``address`` (127.0.0.1 by default; 0.0.0.0 for a tablet on the network).
"""

from __future__ import annotations

import functools
import json
import threading
from collections.abc import Callable, Sequence
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

from rclpy.serialization import deserialize_message

from hp_bag.messages import message_class
from hp_msgs.msg import RideState, RoadExcitation, RunMetrics
from hp_ros.params import ParameterSpec, declare, refuse_unknown
from hp_ros.qos import latched_qos, stream_qos
from hp_ros.runtime import run_node
from hp_ros.twin_node import TwinNode

from .page_state import PageState, json_safe
from .yamlmsg import message_to_dict

__all__ = ["PARAMETERS", "PageNode", "main", "web_dir"]

PARAMETERS = (
    ParameterSpec.local("http_port", 8080, "TCP port of the page (HTTP; 0: any free port)", "", 0, 65535, read_only=True),
    ParameterSpec.local("ws_port", 8766, "TCP port of the page's data (Foxglove WebSocket, JSON; 0: any free port)", "",
                        0, 65535, read_only=True),
    ParameterSpec.local("address", "127.0.0.1", "Address both servers bind to (0.0.0.0: the network)", read_only=True),
    ParameterSpec.local("monitor_topic", "strut_health", "Topic of the strut-health monitor (any type; shown when it "
                        "publishes)", read_only=True),
    ParameterSpec.local("publish_period_s", 0.1, "How often the page gets a snapshot", "s", 0.02, 10.0, read_only=True),
    ParameterSpec.local("decimation", 10, "Deserialise every N-th ride state and road sample", "", 1, 1000,
                        read_only=True),
)


def web_dir() -> Path:
    """The page's files (share/hp_live/web; the source folder when not installed)."""
    try:
        from ament_index_python.packages import get_package_share_directory

        installed = Path(get_package_share_directory("hp_live")) / "web"
        if installed.is_dir():
            return installed
    except (ImportError, LookupError, ValueError):
        pass
    return Path(__file__).resolve().parents[1] / "web"


class _Handler(SimpleHTTPRequestHandler):
    """Static files, and /config.json (the data port)."""

    config: bytes = b"{}"

    def do_GET(self) -> None:  # noqa: N802 (http.server's name)
        if self.path.split("?")[0] == "/config.json":
            self.send_response(200)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(self.config)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(self.config)
            return
        super().do_GET()

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 (http.server's signature)
        return  # quiet: one line per file fetched would drown the node's log


class PageNode(TwinNode):
    """Serves the page and feeds it snapshots (see the module docstring)."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__("strut_health_page", **node_options)
        self._p = declare(self, PARAMETERS)
        refuse_unknown(self)
        import foxglove

        self.state = PageState(monitor_topic=self.resolve_topic_name(self._p["monitor_topic"]))
        self._fox_context = foxglove.Context()
        address = self._p["address"]
        try:
            self._ws = foxglove.start_server(name="hp-twin strut-health page", host=address, port=self._p["ws_port"],
                                             context=self._fox_context)
            handler = type("Handler", (_Handler,), {"config": json.dumps({"ws_port": self._ws.port}).encode()})
            self._http = ThreadingHTTPServer((address, self._p["http_port"]),
                                             functools.partial(handler, directory=str(web_dir())))
        except Exception as exc:  # a port in use, an address not on this machine
            raise ValueError(f"http_port = {self._p['http_port']}, ws_port = {self._p['ws_port']}, address = "
                             f"{address!r}: cannot listen there ({exc})") from None
        self._channel = foxglove.Channel("/page/state", message_encoding="json", context=self._fox_context)
        self._thread = threading.Thread(target=self._http.serve_forever, name="page-http", daemon=True)
        self._thread.start()
        self.url = f"http://{address}:{self._http.server_address[1]}/"
        self._n = {"ride": 0, "road": 0}
        self._unread: dict[str, bytes | None] = {"ride": None, "road": None}
        self.create_subscription(RideState, "ride_state", self._every("ride", RideState, self._on_ride), stream_qos(1000),
                                 raw=True)
        self.create_subscription(RoadExcitation, "road", self._every("road", RoadExcitation, self._on_road),
                                 stream_qos(1000), raw=True)
        self.create_subscription(RunMetrics, "run_metrics", self._on_metrics, latched_qos())
        self._monitor_sub: Any = None
        self.create_timer(self._p["publish_period_s"], self._publish)
        self.create_timer(1.0, self._find_monitor)
        self.get_logger().info(f"strut-health page on {self.url} (data: ws://{address}:{self._ws.port})")

    def _every(self, key: str, cls: Any, handle: Callable[[Any], None]) -> Callable[[bytes], None]:
        decimation = self._p["decimation"]

        def on_raw(data: bytes) -> None:
            self._n[key] += 1
            if self._n[key] % decimation == 1 or decimation == 1:
                handle(deserialize_message(data, cls))
                self._unread[key] = None
            else:
                self._unread[key] = data  # shown at the next snapshot if nothing newer comes

        return on_raw

    def _on_ride(self, msg: Any) -> None:
        self.state.add_ride_state(message_to_dict(msg, None))

    def _on_road(self, msg: Any) -> None:
        self.state.add_road(float(msg.elevation_m[0]), msg.speed_m_s * msg.sample_period_s * self._p["decimation"])

    def _on_metrics(self, msg: Any) -> None:
        self.state.metrics = {k: v for k, v in message_to_dict(msg, None).items() if not isinstance(v, (dict, list))
                              or k in ("rms_deflection_m", "rms_wheel_dynamic_load_n")}

    def _find_monitor(self) -> None:
        if self._monitor_sub is not None:
            return
        types = dict(self.get_topic_names_and_types()).get(self.state.monitor_topic)
        if types and len(types) == 1:
            self._monitor_sub = self.create_subscription(
                message_class(types[0]), self.state.monitor_topic,
                lambda m: setattr(self.state, "monitor", message_to_dict(m, None)), latched_qos())
            self.get_logger().info(f"showing the monitor {self.state.monitor_topic} [{types[0]}]")

    def _publish(self) -> None:
        unread = self._unread["ride"]
        if unread is not None:  # the page shows the newest ride state, whatever the decimation
            self.state.add_ride_state(message_to_dict(deserialize_message(unread, RideState), None), history=False)
            self._unread["ride"] = None
        if self._channel.has_sinks():
            self._channel.log(json.dumps(json_safe(self.state.snapshot()), allow_nan=False, default=str))
        else:
            self.state.snapshot()  # nobody watches: drop the plot samples

    def close(self) -> None:
        self._http.shutdown()
        self._http.server_close()
        self._ws.stop()


#: Every parameter of the node (its --help; the generated reference, docs/reference/parameters.md).
NODE_PARAMETERS = PARAMETERS


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``strut_health_page``."""
    return run_node(PageNode, args, "strut_health_page", parameters=NODE_PARAMETERS)


if __name__ == "__main__":
    raise SystemExit(main())
