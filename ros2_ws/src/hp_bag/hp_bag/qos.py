"""QoS profiles as rosbag2 stores them: the ``offered_qos_profiles`` YAML, with no rclpy.

rosbag2 keeps, for every recorded topic, the QoS that each of its publishers offered: in an
MCAP file as the channel metadata entry ``offered_qos_profiles`` (a YAML *string* holding a
list), and in ``metadata.yaml`` (format version 9) as the same list written inline. Since
version 9 the policies are lower-case names (``keep_last``, ``reliable``, ``volatile``,
``automatic``); older files used the rmw enum integers, which :func:`parse_offered_qos`
still reads. Durations are ``{sec, nsec}``; "infinite" is ``2**63 - 1`` ns
(sec 9223372036, nsec 854775807), and the older per-vendor infinity encodings are read as it.

The recorder converts rclpy's profiles into :class:`QosProfile` and the player converts them
back; everything in between (writer, reader, metadata) is plain Python.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import yaml

__all__ = [
    "INFINITE_NS",
    "QosError",
    "QosProfile",
    "qos_to_dicts",
    "qos_to_yaml",
    "parse_offered_qos",
    "adapt_to_offers",
    "OVERRIDE_KEYS",
    "parse_qos_overrides",
    "apply_override",
]

#: rmw's "infinite duration" in nanoseconds (RMW_DURATION_INFINITE).
INFINITE_NS = 2**63 - 1

#: Policy names by their rmw enum value (the integer form of metadata versions <= 8).
_HISTORY = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
_RELIABILITY = {0: "system_default", 1: "reliable", 2: "best_effort", 3: "unknown", 4: "best_available"}
_DURABILITY = {0: "system_default", 1: "transient_local", 2: "volatile", 3: "unknown", 4: "best_available"}
_LIVELINESS = {
    0: "system_default", 1: "automatic", 2: "manual_by_node", 3: "manual_by_topic",
    4: "unknown", 5: "best_available",
}
#: (sec, nsec) pairs that older rmw implementations wrote for "infinite".
_LEGACY_INFINITY = {(0x7FFFFFFF, 0xFFFFFFFF), (0x7FFFFFFF, 0x7FFFFFFF), (9223372036, 854775807)}


class QosError(ValueError):
    """An ``offered_qos_profiles`` text or a QoS field that cannot be understood."""


def _policy(field: str, value: Any, names: Mapping[int, str]) -> str:
    if isinstance(value, bool):
        raise QosError(f"QoS {field} = {value!r}: expected one of {sorted(set(names.values()))}")
    if isinstance(value, int):
        if value not in names:
            raise QosError(f"QoS {field} = {value!r}: expected an enum value in {sorted(names)}")
        return names[value]
    text = str(value).strip().lower()
    if text not in names.values():
        raise QosError(f"QoS {field} = {value!r}: expected one of {sorted(set(names.values()))}")
    return text


def _duration_ns(field: str, value: Any) -> int:
    if not isinstance(value, Mapping) or "sec" not in value or "nsec" not in value:
        raise QosError(f"QoS {field} = {value!r}: expected a mapping with 'sec' and 'nsec'")
    sec, nsec = value["sec"], value["nsec"]
    if isinstance(sec, bool) or isinstance(nsec, bool) or not isinstance(sec, int) or not isinstance(nsec, int):
        raise QosError(f"QoS {field} = {value!r}: sec and nsec must be integers")
    if (sec, nsec) in _LEGACY_INFINITY:
        return INFINITE_NS
    if sec < 0 or nsec < 0:
        raise QosError(f"QoS {field} = {value!r}: sec and nsec must be >= 0")
    return min(INFINITE_NS, sec * 1_000_000_000 + nsec)


@dataclass(frozen=True)
class QosProfile:
    """One QoS profile; policy fields hold rosbag2's lower-case policy names, times are ns.

    ``deadline_ns`` / ``lifespan_ns`` / ``liveliness_lease_duration_ns``: 0 = unspecified
    (rmw default), :data:`INFINITE_NS` = infinite.
    """

    history: str = "keep_last"
    depth: int = 10
    reliability: str = "reliable"
    durability: str = "volatile"
    deadline_ns: int = 0
    lifespan_ns: int = 0
    liveliness: str = "system_default"
    liveliness_lease_duration_ns: int = 0
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self) -> None:
        _policy("history", self.history, _HISTORY)
        _policy("reliability", self.reliability, _RELIABILITY)
        _policy("durability", self.durability, _DURABILITY)
        _policy("liveliness", self.liveliness, _LIVELINESS)
        if isinstance(self.depth, bool) or not isinstance(self.depth, int) or self.depth < 0:
            raise QosError(f"QoS depth = {self.depth!r}: expected an integer >= 0")
        for name in ("deadline_ns", "lifespan_ns", "liveliness_lease_duration_ns"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= INFINITE_NS:
                raise QosError(f"QoS {name} = {v!r}: expected an integer in [0, 2**63 - 1]")

    def to_dict(self) -> dict[str, Any]:
        """The profile as rosbag2 writes it (version 9 field names and order)."""

        def t(ns: int) -> dict[str, int]:
            return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}

        return {
            "history": self.history,
            "depth": self.depth,
            "reliability": self.reliability,
            "durability": self.durability,
            "deadline": t(self.deadline_ns),
            "lifespan": t(self.lifespan_ns),
            "liveliness": self.liveliness,
            "liveliness_lease_duration": t(self.liveliness_lease_duration_ns),
            "avoid_ros_namespace_conventions": self.avoid_ros_namespace_conventions,
        }

    @staticmethod
    def from_dict(item: Mapping[str, Any]) -> QosProfile:
        """Parse one profile (policy names or legacy enum integers)."""
        if not isinstance(item, Mapping):
            raise QosError(f"QoS profile {item!r}: expected a mapping")
        missing = [k for k in ("history", "depth", "reliability", "durability") if k not in item]
        if missing:
            raise QosError(f"QoS profile {dict(item)!r}: missing {', '.join(missing)}")
        zero = {"sec": 0, "nsec": 0}
        depth = item["depth"]
        if isinstance(depth, bool) or not isinstance(depth, int):
            raise QosError(f"QoS depth = {depth!r}: expected an integer >= 0")
        return QosProfile(
            history=_policy("history", item["history"], _HISTORY),
            depth=depth,
            reliability=_policy("reliability", item["reliability"], _RELIABILITY),
            durability=_policy("durability", item["durability"], _DURABILITY),
            deadline_ns=_duration_ns("deadline", item.get("deadline", zero)),
            lifespan_ns=_duration_ns("lifespan", item.get("lifespan", zero)),
            liveliness=_policy("liveliness", item.get("liveliness", 0), _LIVELINESS),
            liveliness_lease_duration_ns=_duration_ns(
                "liveliness_lease_duration", item.get("liveliness_lease_duration", zero)
            ),
            avoid_ros_namespace_conventions=bool(item.get("avoid_ros_namespace_conventions", False)),
        )


def qos_to_dicts(profiles: Iterable[QosProfile]) -> list[dict[str, Any]]:
    """The profiles as the inline list of ``metadata.yaml`` version 9."""
    return [p.to_dict() for p in profiles]


def qos_to_yaml(profiles: Sequence[QosProfile]) -> str:
    """The ``offered_qos_profiles`` string of an MCAP channel (a YAML list; ``""`` if none)."""
    if not profiles:
        return ""
    return yaml.safe_dump(qos_to_dicts(profiles), default_flow_style=False, sort_keys=False).rstrip("\n")


def parse_offered_qos(value: str | Sequence[Mapping[str, Any]] | None) -> list[QosProfile]:
    """Profiles from an ``offered_qos_profiles`` value: the YAML string (MCAP channel metadata,
    metadata.yaml <= v8) or the already-parsed list (metadata.yaml v9). Empty -> []."""
    if value is None or value == "":
        return []
    items: Any = value
    if isinstance(value, str):
        try:
            items = yaml.safe_load(value)
        except yaml.YAMLError as exc:
            raise QosError(f"offered_qos_profiles is not valid YAML: {exc}") from None
        if items is None:
            return []
    if not isinstance(items, list):
        raise QosError(f"offered_qos_profiles = {value!r}: expected a list of profiles")
    return [QosProfile.from_dict(item) for item in items]


def adapt_to_offers(offers: Sequence[QosProfile], depth: int) -> QosProfile:
    """The subscription QoS that receives from every publisher offering ``offers``.

    rosbag2's rule: reliable only if every publisher is reliable (a reliable reader does not
    match a best-effort writer), transient-local only if every publisher is; otherwise the
    weaker policy. Reliable topics are read with ``keep_all`` so that a busy recorder exerts
    back-pressure instead of dropping; best-effort ones keep the last ``depth`` samples.
    """
    reliable = bool(offers) and all(p.reliability == "reliable" for p in offers)
    transient = bool(offers) and all(p.durability == "transient_local" for p in offers)
    return QosProfile(
        history="keep_all" if reliable else "keep_last",
        depth=depth,
        reliability="reliable" if reliable else "best_effort",
        durability="transient_local" if transient else "volatile",
    )


#: The policies a QoS override may set (``--qos-profile-overrides-path``): those the
#: subscriptions and publishers of the recorder and the player are made with.
OVERRIDE_KEYS = ("history", "depth", "reliability", "durability")


def parse_qos_overrides(text: str, source: str = "QoS overrides") -> dict[str, dict[str, Any]]:
    """A ``--qos-profile-overrides-path`` file (rosbag2's format: topic -> profile fields):
    topic -> the policies it sets (a subset of :data:`OVERRIDE_KEYS`, checked). Raises QosError
    naming the topic, the key and the value."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise QosError(f"{source}: not valid YAML ({' '.join(str(exc).split())})") from None
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise QosError(f"{source}: expected a mapping of topic names to QoS profiles, got {data!r}")
    out: dict[str, dict[str, Any]] = {}
    for topic, profile in data.items():
        if not isinstance(topic, str) or not topic.startswith("/"):
            raise QosError(f"{source}: topic {topic!r}: expected an absolute topic name")
        if not isinstance(profile, Mapping) or not profile:
            raise QosError(f"{source}: {topic}: expected a mapping of QoS policies, got {profile!r}")
        fields: dict[str, Any] = {}
        for key, value in profile.items():
            if key not in OVERRIDE_KEYS:
                raise QosError(f"{source}: {topic}: {key} = {value!r} is not supported here; allowed: "
                               + ", ".join(OVERRIDE_KEYS))
            if key == "depth":
                if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                    raise QosError(f"{source}: {topic}: depth = {value!r}: expected an integer >= 1")
                fields[key] = value
            else:
                names = {"history": _HISTORY, "reliability": _RELIABILITY, "durability": _DURABILITY}[key]
                allowed = {"history": ("keep_last", "keep_all"), "reliability": ("reliable", "best_effort"),
                           "durability": ("volatile", "transient_local")}[key]
                policy = _policy(key, value, names)
                if policy not in allowed:
                    raise QosError(f"{source}: {topic}: {key} = {value!r}: expected one of {', '.join(allowed)}")
                fields[key] = policy
        out[topic] = fields
    return out


def apply_override(profile: QosProfile, override: Mapping[str, Any] | None) -> QosProfile:
    """``profile`` with the policies an override sets."""
    if not override:
        return profile
    import dataclasses

    return dataclasses.replace(profile, **dict(override))
