"""CAN bridge node: a truck's CAN bus as the telemetry convention's topics.

``ros2 run hp_ros can_bridge --ros-args -p interface:=socketcan -p channel:=can0 [-p dbc:=a.dbc,b.dbc] [-p map:=m.yaml]``

Opens a python-can bus (``interface``: socketcan, virtual or any python-can interface;
``channel``), drains it every ``poll_period_s`` of the node's clock and decodes the frames with
:class:`hp_ident.can_decode.CanDecoder` (the ``dbc`` files and the ``map``'s CAN entries; default
the project's strut ECU, ``maps/can_strut_ecu.yaml``). It publishes the convention's topics
(relative names: ``-r __ns:=/truck_01`` puts them in that truck's namespace; a map entry's
``topic`` names another): ``truck/suspension/<corner>/pressure`` (FluidPressure [Pa]),
``truck/suspension/<corner>/temperature`` (Temperature [degrees C]),
``truck/suspension/joint_states`` (JointState, one per stroke frame) and ``truck/imu`` (Imu:
vertical specific force, roll and pitch rates; no orientation).

Header stamps are the frames' receive times (python-can ``Message.timestamp``: the kernel's
receive time on socketcan, the logger's on a replay), mapped onto the node's ROS clock by one
offset, taken at the first frame (ROS now minus its receive time) and taken anew when a frame's
mapped time is off the ROS clock by more than ``resync_s`` (a bus clock reset, a replay
restarted: counted). So the spacing of the samples is the bus's own, not the executor's, and
the stamps are on the clock the monitor ages samples by (sim time under ``use_sim_time``).

``/diagnostics``: status ``<node>: can bus`` with frames/s, frames in all, each bad-bus count of
the decoder (unknown identifiers, short DLCs, CRC failures, counter jumps, J1939 error and
not-available values, saturated samples, frames out of order), the seconds since the last
frame and the bus state; WARN while the bus is silent for over ``silence_s`` or when any count
grew since the last report, ERROR when the bus reports an error state or cannot be read.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import FluidPressure, Imu, JointState, Temperature

from hp_ident.can_decode import FrameBatch
from hp_ident.logs import can_decoder
from hp_ident.telemetry_map import TelemetryMap
from hp_sim.config import CORNER_KEYS
from hp_sim.csvtable import check_readable_file
from hp_sim.status import ERROR, OK, WARN, Status

from ..diagnostics import PublishCounter
from ..params import ParameterSpec, declare, refuse_unknown
from ..qos import stream_qos
from ..runtime import run_node
from ..twin_node import TwinNode

PARAMETERS = (
    ParameterSpec.local("interface", "socketcan", "python-can interface (socketcan, virtual, pcan, ...)", read_only=True),
    ParameterSpec.local("channel", "can0", "python-can channel (can0, vcan0, a virtual bus's name)", read_only=True),
    ParameterSpec.local("dbc", "", "DBC files, comma-separated ('' = the map's dbc list)", read_only=True),
    ParameterSpec.local("map", "", "CAN telemetry map YAML ('' = the project's strut ECU, maps/can_strut_ecu.yaml)",
                        read_only=True),
    ParameterSpec.local("poll_period_s", 0.01, "How often the bus is drained", "s", 0.001, 1.0, read_only=True),
    ParameterSpec.local("max_frames_per_poll", 5000, "Most frames one poll decodes (the rest wait for the next)", "",
                        1, 1_000_000, read_only=True),
    ParameterSpec.local("silence_s", 1.0, "A bus without frames for longer is reported silent", "s", 0.01, 600.0,
                        read_only=True),
    ParameterSpec.local("resync_s", 1.0, "Receive times off the ROS clock by more are mapped anew", "s", 0.01, 3600.0,
                        read_only=True),
)


class CanBridgeNode(TwinNode):
    """python-can bus -> :class:`~hp_ident.can_decode.CanDecoder` -> the convention's topics."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__("can_bridge", **node_options)
        p = self._p = declare(self, PARAMETERS)
        refuse_unknown(self)
        telemetry = None
        if p["map"]:
            check_readable_file("map", p["map"], "CAN telemetry map YAML file")
            telemetry = TelemetryMap.load(p["map"])
        self.decoder = can_decoder(telemetry, [d.strip() for d in p["dbc"].split(",") if d.strip()])
        specs = self.decoder.telemetry.specs
        c = self.counter = PublishCounter()
        qos = stream_qos()
        self._pubs: dict[str, Any] = {}
        for spec in specs.values():
            if not spec.is_can:
                continue
            topic = _topic(spec.topic)
            kind = {"pressure": FluidPressure, "temperature": Temperature, "stroke": JointState}.get(spec.kind, Imu)
            if topic not in self._pubs:
                self._pubs[topic] = c.create(self, kind, topic, qos)
        imu_messages = {m.name for m in self.decoder.messages for sid, *_ in m.signals
                        if sid in ("accel_z", "roll_rate", "pitch_rate")}
        if len(imu_messages) > 1:
            raise ValueError(f"map: the IMU's signals come from {len(imu_messages)} messages ({', '.join(sorted(imu_messages))}); "
                             "one Imu message per frame needs them in one")
        self._diag_pub = c.create(self, DiagnosticArray, "/diagnostics", 10)
        import can

        try:
            self.bus = can.Bus(interface=p["interface"], channel=p["channel"])
        except (can.CanError, OSError, ValueError, ImportError, NotImplementedError) as exc:
            raise ValueError(f"cannot open the CAN bus (interface {p['interface']!r}, channel {p['channel']!r}): "
                             f"{type(exc).__name__}: {exc}") from None
        self._offset_s: float | None = None
        self.resyncs = 0
        self.frames = 0
        self._frames_at_report = 0
        self._report_at = self.now_s()
        self._last_frame_ros = -math.inf
        self._read_errors = 0
        self._last_issue_counts: dict[str, int] = {}
        self.create_timer(p["poll_period_s"], self._poll)
        self.create_timer(1.0, self._on_diagnostics_timer)
        self.get_logger().info(f"CAN bridge on {p['interface']}:{p['channel']} ({self.decoder.telemetry.source}, "
                               f"{len(self.decoder.messages)} messages) to {len(self._pubs)} topics")

    def _poll(self) -> None:
        import can

        got: list[Any] = []
        try:
            while len(got) < self._p["max_frames_per_poll"]:
                msg = self.bus.recv(timeout=0.0)
                if msg is None:
                    break
                got.append(msg)
        except (can.CanError, OSError) as exc:
            self._read_errors += 1
            if self._read_errors == 1:
                self.get_logger().error(f"reading the CAN bus failed: {type(exc).__name__}: {exc}")
        if not got:
            return
        now = self.now_s()
        batch = FrameBatch.from_messages([m for m in got if not m.is_fd])
        self.frames += batch.size
        self._last_frame_ros = now
        last = float(batch.time_s.max())
        if self._offset_s is None or abs(last + self._offset_s - now) > self._p["resync_s"]:
            if self._offset_s is not None:
                self.resyncs += 1
            self._offset_s = now - last
        decoded = self.decoder.decode(batch)
        self._publish(decoded, self._offset_s)

    def _publish(self, decoded: dict[str, tuple[np.ndarray, np.ndarray]], offset: float) -> None:
        specs = self.decoder.telemetry.specs
        for c in CORNER_KEYS:
            for kind in ("pressure", "temperature"):
                sid = f"{kind}_{c}"
                if sid not in decoded:
                    continue
                pub = self._pubs[_topic(specs[sid].topic)]
                for t, v in zip(*decoded[sid]):
                    if kind == "pressure":
                        msg: Any = FluidPressure(fluid_pressure=float(v))
                    else:
                        msg = Temperature(temperature=float(v) - 273.15)
                    msg.header.stamp = _stamp(t + offset)
                    msg.header.frame_id = f"strut_{c}"
                    pub.publish(msg)
        for m in self.decoder.messages:
            strokes = [(sid, specs[sid]) for sid, *_ in m.signals if sid.startswith("stroke_") and sid in decoded]
            if strokes:
                self._joint_states(strokes, decoded, offset)
        if "accel_z" in decoded:
            self._imu(decoded, offset)

    def _joint_states(self, strokes: list[tuple[str, Any]], decoded: dict[str, tuple[np.ndarray, np.ndarray]],
                      offset: float) -> None:
        rows: dict[float, list[tuple[str, float]]] = {}
        for sid, _ in strokes:
            for t, v in zip(*decoded[sid]):
                rows.setdefault(float(t), []).append((f"strut_{sid.split('_')[1]}", float(v)))
        pub = self._pubs[_topic(strokes[0][1].topic)]
        for t in sorted(rows):
            msg = JointState()
            msg.header.stamp = _stamp(t + offset)
            msg.name = [n for n, _ in rows[t]]
            msg.position = [v for _, v in rows[t]]
            pub.publish(msg)

    def _imu(self, decoded: dict[str, tuple[np.ndarray, np.ndarray]], offset: float) -> None:
        t_az, az = decoded["accel_z"]
        rates = {k: dict(zip(*decoded[k])) if k in decoded else {} for k in ("roll_rate", "pitch_rate")}
        pub = self._pubs[_topic(self.decoder.telemetry.specs["accel_z"].topic)]
        for t, a in zip(t_az, az):
            msg = Imu()
            msg.header.stamp = _stamp(t + offset)
            msg.header.frame_id = "base_link"
            msg.orientation_covariance[0] = -1.0  # no orientation estimate
            msg.linear_acceleration.z = float(a)
            msg.angular_velocity.x = float(rates["roll_rate"].get(t, math.nan))
            msg.angular_velocity.y = float(rates["pitch_rate"].get(t, math.nan))
            pub.publish(msg)

    def bus_status(self, now: float) -> Status:
        """The bus's diagnostic status at ROS time ``now``."""
        span = max(now - self._report_at, 1e-9)
        rate = (self.frames - self._frames_at_report) / span
        self._frames_at_report, self._report_at = self.frames, now
        counts = {f"{i.where}: {i.kind}": i.count for i in self.decoder.report.issues()}
        # frames of other ECUs are no fault; the rest is, once more than 1 % of the period's frames
        grew = sorted(k for k, n in counts.items() if n > self._last_issue_counts.get(k, 0) and "unknown identifier" not in k)
        new = sum(counts[k] - self._last_issue_counts.get(k, 0) for k in grew)
        frames = rate * span
        self._last_issue_counts = counts
        silent_s = now - self._last_frame_ros
        state = getattr(getattr(self.bus, "state", None), "name", "UNKNOWN")
        values = {"frames_per_s": f"{rate:.1f}", "period_s": f"{span:.2f}", "frames": str(self.frames), "bus_state": state,
                  "seconds_since_last_frame": f"{silent_s:.2f}" if math.isfinite(silent_s) else "never",
                  "stamp_resyncs": str(self.resyncs), "read_errors": str(self._read_errors)}
        values |= {k: str(n) for k, n in sorted(counts.items())}
        errors = self.decoder.report.errors()
        if state == "ERROR" or self._read_errors:
            level, text = ERROR, f"bus state {state}" + (f", {self._read_errors} read errors" if self._read_errors else "")
        elif errors:
            level, text = ERROR, errors[0].line().removeprefix("error: ")
        elif silent_s > self._p["silence_s"]:
            level, text = WARN, ("silent: no frame yet" if not math.isfinite(silent_s) else f"silent for {silent_s:.1f} s")
        elif grew and new > 0.01 * max(frames, 1.0):
            level, text = WARN, f"{rate:.0f} frames/s; bad frames or samples: " + ", ".join(grew[:3])
        else:
            level, text = OK, f"{rate:.0f} frames/s"
        return Status(f"{self.get_fully_qualified_name()}: can bus", level, text, values)

    def _on_diagnostics_timer(self) -> None:
        self.counter.report(self, self._diag_pub, [self.bus_status(self.now_s())])

    def final_report(self) -> None:
        self.counter.final_report(self, self._diag_pub)

    def close(self) -> None:
        bus = getattr(self, "bus", None)
        if bus is not None:
            bus.shutdown()


def _topic(topic: str) -> str:
    return topic if topic.startswith("/") else topic.lstrip("/")


def _stamp(t_s: float) -> Any:
    from builtin_interfaces.msg import Time

    ns = int(round(t_s * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``can_bridge`` (``ros2 run hp_ros can_bridge``)."""
    return run_node(CanBridgeNode, args, "can_bridge", parameters=PARAMETERS)


if __name__ == "__main__":
    raise SystemExit(main())
