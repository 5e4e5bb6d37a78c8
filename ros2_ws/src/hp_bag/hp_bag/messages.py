"""Generated rclpy message classes by their ROS 2 type name.

``message_class("sensor_msgs/msg/Imu")`` imports ``sensor_msgs.msg`` and returns ``Imu``;
a service or action part (``hp_msgs/srv/EvaluateBatch_Request``,
``hp_msgs/action/RunEpisode_Goal``) resolves to the nested class (``EvaluateBatch.Request``).
Needs the ROS environment (the generated packages); raises ImportError, AttributeError or
ValueError naming the type otherwise.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["message_class"]


def message_class(type_name: str) -> Any:
    """The rclpy class of ``pkg/msg/Type`` or of a part ``pkg/srv/Name_Request`` etc."""
    parts = type_name.split("/")
    if len(parts) != 3 or not all(parts):
        raise ValueError(f"type name {type_name!r}: expected 'pkg/msg/Type' (or pkg/srv/..., pkg/action/...)")
    package, namespace, name = parts
    module = importlib.import_module(f"{package}.{namespace}")
    if namespace == "msg":
        return getattr(module, name)
    stem, _, part = name.rpartition("_")
    return getattr(getattr(module, stem), part)
