"""Heartbeat node: proves the ROS graph is up before the simulator nodes exist.

Publishes ``std_msgs/msg/Header`` on ``heartbeat`` (stamp = the node clock's now, frame_id =
the node's fully qualified name) at ``rate_hz``. Console script ``heartbeat`` of hp_sim:
``ros2 run hp_sim heartbeat --ros-args -p rate_hz:=5.0``. Stops cleanly on SIGINT/SIGTERM.
"""

from __future__ import annotations

import sys
from typing import Sequence

import rclpy
import rclpy.logging
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Header

RATE_MIN_HZ = 0.1
RATE_MAX_HZ = 100.0


class HeartbeatNode(Node):
    """Publishes a stamped heartbeat at a parameterised rate [Hz]."""

    def __init__(self) -> None:
        super().__init__("heartbeat")
        descriptor = ParameterDescriptor(
            description="Heartbeat publish rate [Hz]",
            floating_point_range=[FloatingPointRange(from_value=RATE_MIN_HZ, to_value=RATE_MAX_HZ, step=0.0)],
        )
        rate_hz = float(self.declare_parameter("rate_hz", 2.0, descriptor).value)
        self._publisher = self.create_publisher(Header, "heartbeat", 10)
        self._timer = self.create_timer(1.0 / rate_hz, self._beat)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.beats = 0
        self.get_logger().info(f"publishing {self._publisher.topic_name} at {rate_hz:g} Hz")

    def _beat(self) -> None:
        msg = Header()
        msg.stamp = self.get_clock().now().to_msg()
        msg.frame_id = self.get_fully_qualified_name()
        self._publisher.publish(msg)
        self.beats += 1

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        for parameter in parameters:
            if parameter.name == "rate_hz":
                # The descriptor's range was checked by rclpy; restart the timer at the new rate.
                self._timer.cancel()
                self.destroy_timer(self._timer)
                self._timer = self.create_timer(1.0 / float(parameter.value), self._beat)
        return SetParametersResult(successful=True)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run hp_sim heartbeat``; returns the process exit code."""
    rclpy.init(args=list(sys.argv if argv is None else argv))
    node = HeartbeatNode()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        beats = node.beats
        node.destroy_node()
        # After a signal the context is already shut down: log without the node (no /rosout).
        rclpy.logging.get_logger("heartbeat").info(f"stopped after {beats} beats")
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
