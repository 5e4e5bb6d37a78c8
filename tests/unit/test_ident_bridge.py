"""The telemetry bridge: the sensor messages hp_ident writes and reads are standard CDR (the
generic ROS 2 decoder of mcap_ros2 reads the same values as the fast decoders), a map's units
and scales are applied, its relative topic names resolve in a namespace (offline: the one the
bag recorded them under), and the polytropic index, when asked for, is recovered."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hp_bag.reader import BagError, BagReader
from hp_ident.align import align
from hp_ident.cli import identify_main
from hp_ident.fits import fit_strut
from hp_ident.logs import LogError, _generic_columns, read_log, resolve_topics
from hp_ident.synth import SensorModel, VirtualTruck, raw_series, truck_config, write_mcap
from hp_ident.telemetry_map import TelemetryMap
from hp_sim.config import CORNER_KEYS, ConfigError, TwinConfig

OTHER_MAP = Path(__file__).resolve().parents[2] / "ros2_ws/src/hp_ident/maps/other_stack.yaml"


@pytest.fixture(scope="module")
def small_log():
    cfg = truck_config(TwinConfig.default(), duration_s=3.0)
    return VirtualTruck(cfg, SensorModel(rate_hz=250.0, seed=2)).log()


def test_messages_decode_alike_through_the_generic_ros2_decoder(small_log, tmp_path: Path) -> None:
    path = write_mcap(small_log, tmp_path / "log.mcap")
    fast = read_log(path)
    with BagReader(path) as bag:
        assert bag.topics["/truck/imu"].type_name == "sensor_msgs/msg/Imu"
        msg, imu = next(bag.decoded_messages(["/truck/imu"]))
        assert imu.orientation_covariance[0] == -1.0 and imu.header.frame_id == "imu_link"  # orientation absent (REP-145)
        _, js = next(bag.decoded_messages(["/truck/suspension/joint_states"]))
        assert list(js.name) == [f"strut_{c}" for c in CORNER_KEYS] and len(js.velocity) == 0
        for sid, spec in TelemetryMap.default().in_namespace("/").specs.items():
            generic = _generic_columns(bag, spec.topic, [spec])
            np.testing.assert_array_equal(generic[spec.column] * spec.factor + spec.si_offset, fast[sid].value)
            np.testing.assert_array_equal(generic["header.stamp_ns"] * 1e-9, fast[sid].time_s)
    # and what was written is what the truck measured
    np.testing.assert_array_equal(fast["pressure_rl"].value, small_log.value["pressure_rl"])
    np.testing.assert_array_equal(fast["stroke_fr"].value, small_log.value["stroke_fr"])


def test_a_map_converts_units_signs_and_offsets(small_log, tmp_path: Path) -> None:
    telemetry = TelemetryMap.load(OTHER_MAP)
    path = write_mcap(small_log, tmp_path / "other.mcap", telemetry)
    with BagReader(path) as bag:
        assert "/hyd/strut_fl/pressure" in bag.topics and "/truck/imu" not in bag.topics
        _, p = next(bag.decoded_messages(["/hyd/strut_fl/pressure"]))
        assert p.fluid_pressure == pytest.approx((small_log.value["pressure_fl"][0] - 101325.0) / 1e5, rel=1e-12)  # bar gauge
        _, js = next(bag.decoded_messages(["/chassis/joint_states"]))
        assert js.position[0] == pytest.approx(-small_log.value["stroke_fl"][0] * 1e3, rel=1e-12)  # mm, extension positive
    raw = read_log(path, telemetry)
    for sid in ("pressure_fl", "stroke_rr", "accel_z"):
        np.testing.assert_allclose(raw[sid].value, small_log.value[sid], rtol=1e-12)


def test_relative_map_topics_resolve_in_a_namespace_absolute_ones_stay(tmp_path: Path) -> None:
    assert TelemetryMap.default().specs["accel_z"].topic == "truck/imu"  # the convention's names are relative
    stack = tmp_path / "stack.yaml"
    stack.write_text("signals:\n  - {signal: pressure, corner: fl, topic: hyd/fl, type: sensor_msgs/msg/FluidPressure, "
                     "field: fluid_pressure}\n  - {signal: accel_z, topic: /ins/imu, type: sensor_msgs/msg/Imu, "
                     "field: linear_acceleration.z}\n")
    specs = TelemetryMap.load(stack).in_namespace("/truck_07").specs
    assert (specs["pressure_fl"].topic, specs["accel_z"].topic) == ("/truck_07/hyd/fl", "/ins/imu")
    assert (specs["stroke_rr"].topic, specs["pitch_rate"].topic) == ("/truck_07/truck/suspension/joint_states",
                                                                     "/truck_07/truck/imu")  # left out: the convention's
    assert TelemetryMap.load(stack).in_namespace("/").specs["pressure_fl"].topic == "/hyd/fl"
    for bad in ("~/imu", "hyd fl", "hyd//fl", "hyd/fl/", "3d/imu"):
        stack.write_text(f"signals:\n  - {{signal: accel_z, topic: '{bad}'}}\n")
        with pytest.raises(ConfigError, match=r"signals\[0\]\.topic = .* allowed: a ROS topic name, absolute \('/ins/imu'\) "
                                              r"or relative to the truck's namespace \('truck/imu'\)"):
            TelemetryMap.load(stack)
    with pytest.raises(ConfigError, match=r"namespace = 'truck_07' is invalid; allowed: a ROS namespace"):
        TelemetryMap.default().in_namespace("truck_07")


def test_offline_a_relative_topic_matches_the_bag_topic_under_one_namespace(small_log, tmp_path: Path,
                                                                           capsys: pytest.CaptureFixture[str]) -> None:
    root = read_log(write_mcap(small_log, tmp_path / "root.mcap"))
    assert root["accel_z"].spec.topic == "/truck/imu"
    path = write_mcap(small_log, tmp_path / "ns.mcap", TelemetryMap.default().in_namespace("/site/truck_01"))
    with BagReader(path) as bag:
        assert "/site/truck_01/truck/imu" in bag.topics and "/truck/imu" not in bag.topics
    found = read_log(path)  # the namespace is found
    assert found["stroke_rl"].spec.topic == "/site/truck_01/truck/suspension/joint_states"
    np.testing.assert_array_equal(found["pressure_rr"].value, root["pressure_rr"].value)
    assert read_log(path, namespace="/site/truck_01")["accel_z"].spec.topic == "/site/truck_01/truck/imu"
    with pytest.raises(LogError, match=r"ns\.mcap: no topic '/truck_02/truck/suspension/fl/pressure' for signal pressure_fl "
                                       r"\(default convention, 'truck/suspension/fl/pressure' in namespace /truck_02; "
                                       r"recorded: /site/truck_01/truck/imu, "):
        read_log(path, namespace="/truck_02")
    # a fleet's bag: every relative topic under two namespaces is ambiguous, a part of them under another is not
    topics = TelemetryMap.default().relative_topics()
    fleet = [f"/truck_{k}/{t}" for k in ("01", "02") for t in topics] + ["/truck_03/truck/imu"]
    with pytest.raises(LogError, match=r"^fleet\.mcap: the map's relative topics \(truck/imu, .*\) are recorded under "
                                       r"2 namespaces, every one in each: /truck_01, /truck_02; choose one with --namespace$"):
        resolve_topics(TelemetryMap.default(), fleet, where="fleet.mcap")
    resolved, ns = resolve_topics(TelemetryMap.default(), fleet[len(topics):])
    assert ns == "/truck_02" and resolved.specs["accel_z"].topic == "/truck_02/truck/imu"
    # and hp-identify says which namespace to choose in one line, exit 2
    assert identify_main([str(path), "--namespace", "truck_01", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err == "hp-identify: error: --namespace = 'truck_01' is invalid; allowed: a ROS namespace such as '/' or " \
                  "'/truck_01'\n", err


def test_the_polytropic_index_is_recovered_when_fitted() -> None:
    base = TwinConfig.default()
    cfg = truck_config(replace(base, strut=replace(base.strut, polytropic_index=1.3)), duration_s=10.0,
                       road_class="D", road_seed=4)
    al = align(raw_series(VirtualTruck(cfg, SensorModel(seed=4)).log()))
    for c in CORNER_KEYS:
        ok = al.valid[f"pressure_{c}"] & al.valid[f"stroke_{c}"]
        fit = fit_strut(c, al.values[f"stroke_{c}"][ok], al.values[f"pressure_{c}"][ok], base.strut, fit_index=True)
        fixed = fit_strut(c, al.values[f"stroke_{c}"][ok], al.values[f"pressure_{c}"][ok], base.strut)
        print(f"\n{c}: r = {fit.polytropic_index.value:.4f} ± {1.96 * fit.polytropic_index.std:.4f} (true 1.3); "
              f"with r fixed at 1.4 the pressure RMS is {fixed.rms_pa / fit.rms_pa:.2f} x the fitted one's")
        assert abs(fit.polytropic_index.value - 1.3) < max(0.02, 3 * fit.polytropic_index.std)
        assert fit.rms_pa < fixed.rms_pa


def test_the_direct_chunk_parse_equals_mcaps_own_and_still_checks_crcs(small_log, tmp_path: Path) -> None:
    from mcap.reader import make_reader

    path = write_mcap(small_log, tmp_path / "log.mcap")
    with path.open("rb") as fh:
        theirs = [(c.topic, m.log_time, m.publish_time, m.sequence, bytes(m.data)) for _, c, m in make_reader(fh).iter_messages()]
    with BagReader(path) as bag:
        ours = [(m.topic, m.log_time_ns, m.publish_time_ns, m.sequence, m.data) for m in bag.messages()]
    assert sorted(ours) == sorted(theirs) and len(ours) == sum(v.size for k, v in small_log.time_ns.items()
                                                             if k in ("pressure_fl", "pressure_fr", "pressure_rl",
                                                                      "pressure_rr", "stroke_fl", "accel_z", "temperature_fl",
                                                                      "temperature_fr", "temperature_rl", "temperature_rr"))
    with path.open("rb") as fh:
        first = min(make_reader(fh).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    data = bytearray(path.read_bytes())
    data[first.chunk_start_offset + first.chunk_length // 2] ^= 0x40  # inside the first chunk's records
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with BagReader(bad, validate=False) as bag, pytest.raises(BagError, match="damaged chunk at byte"):
        list(bag.messages())
