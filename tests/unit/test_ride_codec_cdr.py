"""The bulk CDR encoders of hp_ros.telemetry.ride_codec give, message for message, the bytes
rclpy's own serializer gives for the messages the fill functions build, whatever the values
(random rows, contacts on and off, frame ids of every length modulo the alignment), but for
the alignment padding (ours is zero, rclpy's is whatever its buffer held), and rclpy
deserializes them to the same message."""

from __future__ import annotations

import numpy as np
import pytest

from hp_sim.config import VehicleParams
from hp_sim.signals import N_ALL, group_start

pytestmark = pytest.mark.ros


def _same_but_padding(ours: bytes, theirs: bytes, dtype: np.dtype) -> bool:
    """Equal lengths, and equal bytes wherever a field of ``dtype`` lies (after the 4-byte header)."""
    if len(ours) != len(theirs) or ours[:4] != theirs[:4]:
        return False
    covered = np.zeros(len(ours) - 4, dtype=bool)
    assert dtype.names is not None and dtype.fields is not None
    for name in dtype.names:
        kind, offset = dtype.fields[name][:2]
        covered[offset:offset + kind.itemsize] = True
    a, b = np.frombuffer(ours[4:], np.uint8), np.frombuffer(theirs[4:], np.uint8)
    return bool(np.array_equal(a[covered], b[covered]))


@pytest.mark.parametrize("frame_id", ["", "b", "base_link", "base_link_1", "a_frame_of_sixteen"])
def test_ride_states_serialize_to_rclpys_bytes(frame_id: str) -> None:
    from rclpy.serialization import deserialize_message, serialize_message

    from hp_msgs.msg import RideState
    from hp_ros.telemetry.ride_codec import _RIDE_FIELDS, _stream_dtype, fill_ride_state, ride_state_cdr

    rng = np.random.default_rng(len(frame_id))
    rows = rng.normal(0.0, 1e3, (40, N_ALL))
    contact = group_start("contact")
    rows[:, contact:contact + 4] = rng.integers(0, 2, (40, 4))
    index = np.arange(40, dtype=np.uint64) + 123456789
    stamps = rng.integers(0, 2 * 10**18, 40)  # (int32 seconds)
    load = VehicleParams().static_strut_load_n()
    raw = ride_state_cdr(rows, index, stamps, load, frame_id)
    dtype = _stream_dtype(frame_id, _RIDE_FIELDS)[0]
    for k in range(40):
        msg = fill_ride_state(RideState(), rows[k], sample_index=int(index[k]), stamp_ns=int(stamps[k]),
                              static_strut_load_n=load, frame_id=frame_id)
        assert _same_but_padding(raw[k], serialize_message(msg), dtype), k
        assert deserialize_message(raw[k], RideState) == msg, k


@pytest.mark.parametrize("frame_id", ["road", "", "road_0123"])
def test_road_samples_serialize_to_rclpys_bytes(frame_id: str) -> None:
    from rclpy.serialization import deserialize_message, serialize_message

    from hp_msgs.msg import RoadExcitation
    from hp_ros.telemetry.ride_codec import _ROAD_FIELDS, _stream_dtype, fill_road_excitation, road_excitation_cdr

    rng = np.random.default_rng(3)
    z, dz = rng.normal(0, 0.1, (25, 4)), rng.normal(0, 2.0, (25, 4))
    index = np.arange(25, dtype=np.uint64)
    stamps = index.astype(np.int64) * 1_000_000 + 5 * 10**17
    raw = road_excitation_cdr(z, dz, index, stamps, 1e-3, 20.0, frame_id)
    dtype = _stream_dtype(frame_id, _ROAD_FIELDS)[0]
    for k in range(25):
        msg = fill_road_excitation(RoadExcitation(), z[k], dz[k], sample_index=k, stamp_ns=int(stamps[k]),
                                   sample_period_s=1e-3, speed_m_s=20.0, frame_id=frame_id)
        assert _same_but_padding(raw[k], serialize_message(msg), dtype), k
        assert deserialize_message(raw[k], RoadExcitation) == msg, k
