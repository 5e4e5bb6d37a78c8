"""MCAP bag writer, reader, recovery and offline scoring without ROS (hp_bag).

Message bytes come from an independent CDR serialiser (rosbags) over the repository's own
hp_msgs definitions, so nothing here needs rclpy or a built workspace. Checked: the files
open in rosbags (directory and file) and in the mcap ros2 decoder with every payload byte
as written; splitting; the RideState codec; the vectorised decoder against the generic
one; gap reporting; recovery of completed chunks; damaged and truncated files refused (also
by the ``hp-score`` command line); scores equal to the simulator's own metrics.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from bag_support import complete_chunk_messages
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from nodes_support import source_env
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from hp_bag.qos import INFINITE_NS, QosError, QosProfile, adapt_to_offers, parse_offered_qos, qos_to_yaml
from hp_bag.reader import BagError, BagReader, check_mcap_file
from hp_bag.recover import recover_bag, recover_file
from hp_bag.writer import BagWriter, BagWriterError
from hp_ros.telemetry import ride_log as ride_log_module
from hp_ros.telemetry.ride_codec import (
    RIDE_STATE_CORNER_ARRAYS,
    RIDE_STATE_SCALARS,
    fill_ride_state,
    fill_road_excitation,
    ride_state_row,
)
from hp_ros.telemetry.ride_log import count_ride_runs, read_ride_runs, read_ride_signals, read_road_profile, read_run_config
from hp_ros.telemetry.run_config import RUN_CONFIG_RECORD, parse_run_config, run_config_metadata
from hp_ros.telemetry.score import score_bag
from hp_sim.config import ConfigError, RoadConfig, RunConfig, SuspensionDesign, TwinConfig, VehicleParams
from hp_sim.integrator import simulate
from hp_sim.metrics import objective, ride_metrics
from hp_sim.road import iso8608_road
from hp_sim.signals import ALL_CHANNELS, N_ALL

REPO = Path(__file__).resolve().parents[2]
HP_MSGS = REPO / "hp_msgs" / "msg"
DELIM = "=" * 80
TIME_MSG = "int32 sec\nuint32 nanosec\n"
HEADER_MSG = "builtin_interfaces/Time stamp\nstring frame_id\n"


def schema_text(name: str) -> str:
    """ros2msg text of an hp_msgs type from the repository (Header and Time spelled out, as
    rosbag2 writes them; comments left out)."""
    own = (HP_MSGS / f"{name}.msg").read_text()
    return own + f"\n{DELIM}\nMSG: std_msgs/Header\n{HEADER_MSG}\n{DELIM}\nMSG: builtin_interfaces/Time\n{TIME_MSG}"


class Cdr:
    """An independent CDR serialiser (rosbags) for the hp_msgs types used here."""

    def __init__(self) -> None:
        self.store = get_typestore(Stores.EMPTY)
        for name in ("RideState", "RoadExcitation"):
            self.store.register(get_types_from_msg(schema_text(name), f"hp_msgs/msg/{name}"))
        self.store.register(get_types_from_msg("string data\n", "std_msgs/msg/String"))

    def blank(self, type_name: str):
        cls = self.store.types[type_name]
        kwargs = {f.name: None for f in dataclasses.fields(cls)}
        if "header" in kwargs:
            time_cls = self.store.types["builtin_interfaces/msg/Time"]
            kwargs["header"] = self.store.types["std_msgs/msg/Header"](stamp=time_cls(sec=0, nanosec=0), frame_id="")
        return cls(**kwargs)

    def serialize(self, msg, type_name: str) -> bytes:
        for f in dataclasses.fields(msg):
            if isinstance(getattr(msg, f.name), list):
                setattr(msg, f.name, np.asarray(getattr(msg, f.name)))
        return bytes(self.store.serialize_cdr(msg, type_name))

    def ride_state(self, row, k: int, stamp_ns: int, sl, frame_id: str = "base_link") -> bytes:
        msg = fill_ride_state(self.blank("hp_msgs/msg/RideState"), row, sample_index=k, stamp_ns=stamp_ns,
                              static_strut_load_n=sl, frame_id=frame_id)
        return self.serialize(msg, "hp_msgs/msg/RideState")

    def road(self, z, dz, k: int, period: float) -> bytes:
        msg = fill_road_excitation(self.blank("hp_msgs/msg/RoadExcitation"), z, dz, sample_index=k,
                                   stamp_ns=int(round(k * period * 1e9)), sample_period_s=period, speed_m_s=20.0)
        return self.serialize(msg, "hp_msgs/msg/RoadExcitation")

    def string(self, text: str) -> bytes:
        return self.serialize(self.store.types["std_msgs/msg/String"](data=text), "std_msgs/msg/String")


@pytest.fixture(scope="module")
def cdr() -> Cdr:
    return Cdr()


def add_ride_topic(w: BagWriter, name: str = "/ride_state", qos: tuple[QosProfile, ...] | None = None) -> int:
    offers = list(qos) if qos is not None else [QosProfile()]
    return w.add_topic(name, "hp_msgs/msg/RideState", offers, schema_text=schema_text("RideState"), type_hash="")


def random_rows(n: int, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    rows = rng.normal(size=(n, N_ALL)) * 10.0 ** rng.integers(-3, 6, size=N_ALL)
    rows[:, 13:17] = rng.integers(0, 2, size=(n, 4))
    return rows


SL = VehicleParams().static_strut_load_n()


# ------------------------------------------------------------------------------ QoS, config
def test_qos_yaml_round_trip_and_legacy_forms() -> None:
    p = QosProfile("keep_last", 7, "best_effort", "transient_local", 5, INFINITE_NS, "automatic", 123, True)
    text = qos_to_yaml([p, QosProfile()])
    assert text.startswith("- history: keep_last\n  depth: 7\n  reliability: best_effort\n")
    assert parse_offered_qos(text) == [p, QosProfile()]
    assert parse_offered_qos(yaml.safe_load(text)) == [p, QosProfile()]  # metadata.yaml v9 inline list
    # rosbag2 <= v8 wrote enum integers and vendor-specific "infinite" durations
    legacy = ("- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline:\n    sec: 2147483647\n"
              "    nsec: 4294967295\n  lifespan:\n    sec: 10\n    nsec: 0\n  liveliness: 1\n"
              "  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n  avoid_ros_namespace_conventions: false")
    (q,) = parse_offered_qos(legacy)
    assert (q.history, q.depth, q.reliability, q.durability, q.liveliness) == ("unknown", 0, "reliable", "volatile", "automatic")
    assert (q.deadline_ns, q.lifespan_ns) == (INFINITE_NS, 10_000_000_000)
    assert parse_offered_qos("") == []
    with pytest.raises(QosError, match="reliability"):
        parse_offered_qos("- {history: keep_last, depth: 1, reliability: sometimes, durability: volatile}")


def test_subscription_qos_adapts_to_every_offer() -> None:
    rel, be = QosProfile(reliability="reliable"), QosProfile(reliability="best_effort")
    tl = QosProfile(durability="transient_local")
    assert adapt_to_offers([rel, rel], 50).reliability == "reliable"
    assert adapt_to_offers([rel, rel], 50).history == "keep_all"
    mixed = adapt_to_offers([rel, be], 50)
    assert (mixed.reliability, mixed.history, mixed.depth) == ("best_effort", "keep_last", 50)
    assert adapt_to_offers([tl, tl], 5).durability == "transient_local"
    assert adapt_to_offers([tl, QosProfile()], 5).durability == "volatile"


def test_run_config_record_round_trips_exactly() -> None:
    cfg = TwinConfig(
        vehicle=VehicleParams.preset("realistic"),
        design=SuspensionDesign.from_vector([7.0e6, 2.85e-3, 3.0e-3, 7.2e6, 2.31e-3, 3.69e-3]).corners(),
        road=RoadConfig(road_class="D", road_seed=17, correlated_tracks=True),
        run=RunConfig(step_s=5e-4, duration_s=4.0, warmup_s=0.5),
    )
    record = run_config_metadata(cfg, optimizer={"algorithm": "koa", "population_size": 20}, seed=42, extra={"note": "x"})
    assert all(isinstance(k, str) and isinstance(v, str) for k, v in record.items())
    back = parse_run_config(record)
    assert back.twin == cfg and back.seed == 42 and back.optimizer == {"algorithm": "koa", "population_size": 20}
    assert back.raw["note"] == "x" and back.sections == {"vehicle", "strut", "design", "road", "run"}
    partial = parse_run_config({"vehicle": record["vehicle"]})
    with pytest.raises(ConfigError, match="missing: run"):
        partial.require("vehicle", "run")
    with pytest.raises(ConfigError, match="run_config.seed"):
        parse_run_config({"seed": "-3"})
    with pytest.raises(ConfigError, match="run.step_s"):
        parse_run_config({"run": json.dumps({"step_s": 1.0})})


# ------------------------------------------------------------------------------ codec
def test_codec_maps_every_ride_state_field_once() -> None:
    text = (HP_MSGS / "RideState.msg").read_text()
    fields = [line.split()[1] for line in text.splitlines() if line.strip() and not line.startswith("#")]
    mapped = [f for f, _ in RIDE_STATE_SCALARS] + [f for f, _ in RIDE_STATE_CORNER_ARRAYS]
    assert sorted(mapped + ["header", "sample_index"]) == sorted(fields)
    channels = [ALL_CHANNELS[k] for _, k in RIDE_STATE_SCALARS]
    assert channels[:3] == ["accel_cg_m_s2", "accel_front_m_s2", "accel_rear_m_s2"]


def test_codec_round_trip_through_cdr_and_the_mcap_decoder(cdr: Cdr, tmp_path: Path) -> None:
    rows = random_rows(50)
    with BagWriter(tmp_path / "b") as w:
        tid = add_ride_topic(w)
        for k, row in enumerate(rows):
            w.write(tid, cdr.ride_state(row, k, 1000 * k, SL), 1000 * k)
    with BagReader(tmp_path / "b") as r:
        decoded = [obj for _, obj in r.decoded_messages()]
    back = np.array([ride_state_row(m, SL) for m in decoded])
    force = slice(25, 29)
    others = np.r_[0:25, 29:N_ALL]
    assert np.array_equal(back[:, others], rows[:, others])  # exact: same float64 bits
    # strut force goes through (F - m_i g) + m_i g: equal to within one rounding of m_i g
    assert np.max(np.abs(back[:, force] - rows[:, force])) <= 4 * np.spacing(max(SL))
    assert [m.bump_stop_contact for m in decoded[:3]] == [[bool(v) for v in rows[k, 13:17]] for k in range(3)]
    assert [m.header.frame_id for m in decoded[:2]] == ["base_link"] * 2
    with pytest.raises(ValueError, match="full=True"):
        fill_ride_state(cdr.blank("hp_msgs/msg/RideState"), rows[0, :17], sample_index=0, stamp_ns=0, static_strut_load_n=SL)


# ------------------------------------------------------------------------------ writer / readers
def test_bag_opens_in_rosbags_and_mcap_decoder_with_exact_payloads(cdr: Cdr, tmp_path: Path) -> None:
    bag = tmp_path / "run1"
    rows = random_rows(300)
    offered = QosProfile("keep_last", 25, "best_effort", "transient_local")
    written: list[tuple[str, int, bytes]] = []
    with BagWriter(bag, metadata={RUN_CONFIG_RECORD: {"seed": "5"}}) as w:
        ride = add_ride_topic(w, qos=(offered,))
        chat = w.add_topic("/chatter", "std_msgs/msg/String", [QosProfile()], schema_text="string data\n", type_hash="")
        for k, row in enumerate(rows):
            data = cdr.ride_state(row, k, 10_000_000 * k, SL)
            w.write(ride, data, 5_000_000_000 + 10_000_000 * k, 10_000_000 * k)
            written.append(("/ride_state", 5_000_000_000 + 10_000_000 * k, data))
            if k % 3 == 0:
                text = cdr.string(f"message {k} " + "x" * (k % 7))
                w.write(chat, text, 5_000_000_000 + 10_000_000 * k + 1)
                written.append(("/chatter", 5_000_000_000 + 10_000_000 * k + 1, text))
    files = sorted(p.name for p in bag.iterdir())
    assert files == ["metadata.yaml", "run1_0.mcap"]
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap" and meta["message_count"] == len(written)
    assert meta["relative_file_paths"] == ["run1_0.mcap"] and meta["files"][0]["message_count"] == len(written)
    assert meta["starting_time"]["nanoseconds_since_epoch"] == written[0][1]
    assert meta["duration"]["nanoseconds"] == written[-1][1] - written[0][1]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert counts == {"/ride_state": 300, "/chatter": 100}

    for path in (bag, bag / "run1_0.mcap"):  # rosbags: as a bag directory and as a file
        with AnyReader([path]) as r:
            assert {c.topic: (c.msgtype, c.msgcount) for c in r.connections} == {
                "/ride_state": ("hp_msgs/msg/RideState", 300), "/chatter": ("std_msgs/msg/String", 100)}
            got = [(c.topic, t, bytes(raw)) for c, t, raw in r.messages()]
            assert got == written
            (ride_conn,) = [c for c in r.connections if c.topic == "/ride_state"]
            assert ride_conn.ext.offered_qos_profiles[0].depth == 25
            first = r.deserialize(got[0][2], "hp_msgs/msg/RideState")
            assert first.sample_index == 0 and first.body_accel_cg_m_s2 == rows[0, 0]

    with (bag / "run1_0.mcap").open("rb") as fh:  # the mcap library and its ROS 2 decoder
        mr = make_reader(fh, decoder_factories=[DecoderFactory()])
        assert mr.get_header().profile == "ros2"
        summary = mr.get_summary()
        assert {s.name: s.encoding for s in summary.schemas.values()} == {
            "hp_msgs/msg/RideState": "ros2msg", "std_msgs/msg/String": "ros2msg"}
        assert all(c.message_encoding == "cdr" for c in summary.channels.values())
        ch = next(c for c in summary.channels.values() if c.topic == "/ride_state")
        assert parse_offered_qos(ch.metadata["offered_qos_profiles"]) == [offered]
        assert next(m for m in mr.iter_metadata() if m.name == RUN_CONFIG_RECORD).metadata == {"seed": "5"}
        decoded = list(mr.iter_decoded_messages(log_time_order=False))
        assert [(c.topic, m.log_time, bytes(m.data)) for _, c, m, _ in decoded] == written
        ride_msgs = [d for _, c, _, d in decoded if c.topic == "/ride_state"]
        assert [d.sample_index for d in ride_msgs] == list(range(300))
        assert [d.roll_rad for d in ride_msgs] == list(rows[:, ALL_CHANNELS.index("roll_rad")])
    with BagReader(bag) as r:  # and our own reader
        assert [(m.topic, m.log_time_ns, m.data) for m in r.messages()] == written
        assert r.start_ns == written[0][1] and r.end_ns == written[-1][1]
        assert read_run_config(r).seed == 5


def test_split_by_size_and_by_duration(cdr: Cdr, tmp_path: Path) -> None:
    rows = random_rows(2000, seed=3)
    msgs = [cdr.ride_state(row, k, k * 1_000_000, SL) for k, row in enumerate(rows)]
    for name, kwargs in (("by_size", {"max_file_bytes": 30_000}), ("by_time", {"max_file_duration_s": 0.5})):
        bag = tmp_path / name
        with BagWriter(bag, chunk_size_bytes=16 * 1024, metadata={RUN_CONFIG_RECORD: {"seed": "1"}}, **kwargs) as w:
            tid = add_ride_topic(w)
            for k, data in enumerate(msgs):
                w.write(tid, data, k * 1_000_000)
        meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        names = meta["relative_file_paths"]
        assert len(names) >= 3 and names == [f"{name}_{i}.mcap" for i in range(len(names))]
        assert sum(f["message_count"] for f in meta["files"]) == 2000 == meta["message_count"]
        for i, f in enumerate(meta["files"]):
            check_mcap_file(bag / f["path"])
            with BagReader(bag / f["path"]) as r:  # every file stands alone, with the run config
                assert r.message_count == f["message_count"] and read_run_config(r).seed == 1
            if name == "by_time":
                assert f["duration"]["nanoseconds"] < 500_000_000
            else:  # a file is closed at the first chunk boundary past the limit
                size = (bag / f["path"]).stat().st_size
                assert size < 2 * 30_000 and (size >= 30_000 or i == len(names) - 1)
        with AnyReader([bag]) as r:
            assert [bytes(raw) for _, _, raw in r.messages()] == msgs


def test_vectorised_ride_state_decode_equals_generic_decoder(cdr: Cdr, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    rows = random_rows(400, seed=7)
    cfg = TwinConfig()
    with BagWriter(tmp_path / "b", metadata={RUN_CONFIG_RECORD: run_config_metadata(cfg)}) as w:
        tid = add_ride_topic(w)
        for k, row in enumerate(rows):  # frame ids of several lengths -> several CDR layouts
            w.write(tid, cdr.ride_state(row, k, 7 * k + 3, SL, frame_id="base_link" + "x" * (k % 5)), k)
    fast = read_ride_signals(tmp_path / "b")
    monkeypatch.setattr(ride_log_module, "decode_fixed", lambda *a: None)
    slow = read_ride_signals(tmp_path / "b")
    assert np.array_equal(fast.signals.data, slow.signals.data)
    assert np.array_equal(fast.stamp_ns, slow.stamp_ns) and np.array_equal(fast.stamp_ns, 7 * np.arange(400) + 3)
    assert np.array_equal(fast.sample_index, np.arange(400))
    assert np.array_equal(fast.signals.time_s, np.arange(400) * cfg.run.step_s)


def test_missing_repeated_and_reordered_samples_are_reported(cdr: Cdr, tmp_path: Path) -> None:
    order = [1, 2, 3, 5, 4, 6, 6, 9, 10]  # 0, 7, 8 missing; 6 twice; 5/4 swapped
    rows = random_rows(11)
    cfg = TwinConfig(run=RunConfig(duration_s=0.011, warmup_s=0.0))
    with BagWriter(tmp_path / "b", metadata={RUN_CONFIG_RECORD: run_config_metadata(cfg)}) as w:
        tid = add_ride_topic(w)
        for t, k in enumerate(order):
            w.write(tid, cdr.ride_state(rows[k], k, k * 1_000_000, SL), t)
    log = read_ride_signals(tmp_path / "b")
    assert [(g.first, g.last) for g in log.gaps] == [(0, 0), (7, 8)]
    assert log.duplicates == (6,) and log.reordered == 1 and not log.complete
    assert log.sample_index.tolist() == [1, 2, 3, 4, 5, 6, 9, 10]
    assert np.array_equal(log.signals.data[0, :, 0], rows[[1, 2, 3, 4, 5, 6, 9, 10], 0])
    with pytest.raises(BagError, match="3 samples missing in 2 gaps .*refusing to score a partial run"):
        score_bag(tmp_path / "b")


def test_successive_runs_on_one_topic_are_read_one_by_one(cdr: Cdr, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    rows = random_rows(30, seed=5)
    cfg = TwinConfig(run=RunConfig(duration_s=0.01, warmup_s=0.0))
    lengths = (10, 10, 7)  # three episodes recorded one after the other, each from sample 0
    with BagWriter(tmp_path / "b", metadata={RUN_CONFIG_RECORD: run_config_metadata(cfg)}) as w:
        tid = add_ride_topic(w)
        t = 0
        for r, n in enumerate(lengths):
            for k in range(n):
                w.write(tid, cdr.ride_state(rows[10 * r + k], k, k * 1_000_000, SL), t)
                t += 1
    for fast in (True, False):
        if not fast:
            monkeypatch.setattr(ride_log_module, "decode_fixed", lambda *a: None)
        assert count_ride_runs(tmp_path / "b") == 3
        for r, n in enumerate(lengths):
            log = read_ride_signals(tmp_path / "b", run=r)
            assert log.complete and log.sample_index.tolist() == list(range(n))
            assert np.allclose(log.signals.data[0], rows[10 * r : 10 * r + n], rtol=1e-15, atol=4 * np.spacing(max(SL)))
        assert np.array_equal(read_ride_signals(tmp_path / "b", run=-1).signals.data[0, :, :5], rows[20:27, :5])
        whole = read_ride_signals(tmp_path / "b")  # all runs as one: repeats reported
        assert whole.duplicates == tuple(range(10)) and not whole.complete
        with pytest.raises(BagError, match="holds 3 runs; run = 3"):
            read_ride_signals(tmp_path / "b", run=3)
        # several runs from one read: each equal to its own read, in the order asked
        together = read_ride_runs(tmp_path / "b", (2, 0, -2))
        for log, r in zip(together, (2, 0, 1)):
            alone = read_ride_signals(tmp_path / "b", run=r)
            assert np.array_equal(log.signals.data, alone.signals.data) and np.array_equal(log.stamp_ns, alone.stamp_ns)
            assert log.sample_index.tolist() == alone.sample_index.tolist() and log.complete
        with pytest.raises(BagError, match="holds 3 runs; run = -4"):
            read_ride_runs(tmp_path / "b", (0, -4))


def test_road_topic_round_trip_and_gap(cdr: Cdr, tmp_path: Path) -> None:
    cfg = TwinConfig(run=RunConfig(duration_s=0.5, warmup_s=0.0))
    road = iso8608_road(cfg.road, cfg.vehicle, cfg.run)
    rate = road.elevation_rate_m_s
    order = np.random.default_rng(0).permutation(road.time_s.size)  # arrival order does not matter
    with BagWriter(tmp_path / "road") as w:
        tid = w.add_topic("/road", "hp_msgs/msg/RoadExcitation", [QosProfile()], schema_text=schema_text("RoadExcitation"), type_hash="")
        for t, k in enumerate(order):
            w.write(tid, cdr.road(road.elevation_m[k], rate[k], int(k), cfg.run.step_s), t)
    back = read_road_profile(tmp_path / "road")
    assert np.array_equal(back.elevation_m, road.elevation_m) and np.array_equal(back.time_s, road.time_s)
    with BagWriter(tmp_path / "gap") as w:
        tid = w.add_topic("/road", "hp_msgs/msg/RoadExcitation", [QosProfile()], schema_text=schema_text("RoadExcitation"), type_hash="")
        for k in (0, 1, 3):
            w.write(tid, cdr.road(road.elevation_m[k], rate[k], k, cfg.run.step_s), k)
    with pytest.raises(BagError, match="position 2 holds sample 3"):
        read_road_profile(tmp_path / "gap")


def test_writer_rejects_bad_arguments(tmp_path: Path) -> None:
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("")
    with pytest.raises(BagWriterError, match="already exists"):
        BagWriter(tmp_path / "full")
    with pytest.raises(BagWriterError, match="chunk_size_bytes"):
        BagWriter(tmp_path / "a", chunk_size_bytes=10)
    with BagWriter(tmp_path / "b") as w:
        with pytest.raises(BagWriterError, match="absolute ROS name"):
            w.add_topic("ride_state", "hp_msgs/msg/RideState", schema_text="x", type_hash="")
        tid = add_ride_topic(w)
        with pytest.raises(BagWriterError, match="already recorded with type"):
            w.add_topic("/ride_state", "std_msgs/msg/String", schema_text="string data\n", type_hash="")
        with pytest.raises(BagWriterError, match="log_time_ns"):
            w.write(tid, b"\x00\x01\x00\x00", -1)
    with pytest.raises(BagWriterError, match="finished"):
        w.write(tid, b"\x00\x01\x00\x00", 1)


# ------------------------------------------------------------------------------ recovery, damage
def test_recover_saves_every_completed_chunk(cdr: Cdr, tmp_path: Path) -> None:
    rows = random_rows(1500, seed=11)
    msgs = [cdr.ride_state(row, k, k, SL) for k, row in enumerate(rows)]
    w = BagWriter(tmp_path / "live", chunk_size_bytes=32 * 1024, metadata={RUN_CONFIG_RECORD: {"seed": "9"}})
    tid = add_ride_topic(w)
    for k, data in enumerate(msgs[:1000]):
        w.write(tid, data, k)
    w.flush()  # the first 1000 messages are in completed chunks on disk
    for k, data in enumerate(msgs[1000:], start=1000):
        w.write(tid, data, k)
    live = tmp_path / "live" / "live_0.mcap"
    died = tmp_path / "died.mcap"
    shutil.copyfile(live, died)  # the file as a killed writer leaves it (writes are unbuffered)
    w.finish()
    expected = complete_chunk_messages(died)
    assert len(expected) >= 1000 and expected == msgs[: len(expected)]
    with pytest.raises(BagError, match="hp-recover"):
        BagReader(died)

    result = recover_file(died, tmp_path / "saved.mcap")
    assert (result.messages, result.finished) == (len(expected), False)
    with BagReader(tmp_path / "saved.mcap") as r:
        assert [m.data for m in r.messages()] == expected
        assert read_run_config(r).seed == 9
    with AnyReader([tmp_path / "saved.mcap"]) as r:
        assert [bytes(raw) for _, _, raw in r.messages()] == expected

    cut = tmp_path / "cut.mcap"  # cut inside the last complete chunk: it is lost, the rest kept
    data = died.read_bytes()
    cut.write_bytes(data[: len(data) - 2000])
    fewer = recover_file(cut, tmp_path / "cut_saved.mcap")
    assert 0 < fewer.messages < len(expected) and fewer.dropped_bytes > 0
    with BagReader(tmp_path / "cut_saved.mcap") as r:
        assert [m.data for m in r.messages()] == msgs[: fewer.messages]

    bag = tmp_path / "bagdir"  # a bag directory: repaired in place, metadata.yaml rewritten
    bag.mkdir()
    shutil.copyfile(died, bag / "bagdir_0.mcap")
    (result_dir,) = recover_bag(bag)
    assert result_dir.messages == len(expected) and (bag / "bagdir_0.mcap.unfinished").exists()
    with AnyReader([bag]) as r:
        assert [bytes(raw) for _, _, raw in r.messages()] == expected


@pytest.fixture(scope="module")
def scored_bag(tmp_path_factory: pytest.TempPathFactory, cdr: Cdr) -> tuple[Path, TwinConfig, object, object]:
    """A 3 s run of the baseline and of another design, written as the simulator would publish them."""
    cfg = TwinConfig(run=RunConfig(duration_s=3.0, warmup_s=1.0))
    road = iso8608_road(cfg.road, cfg.vehicle, cfg.run)
    other = SuspensionDesign.from_vector([7.0e6, 2.85e-3, 3.0e-3, 7.2e6, 2.31e-3, 3.69e-3])
    sig = simulate([other, cfg.design], road.elevation_m, cfg.vehicle, cfg.strut, cfg.run, full=True)
    metrics = ride_metrics(sig, cfg.vehicle, cfg.strut, cfg.run)
    bag = tmp_path_factory.mktemp("score") / "run"
    sl = cfg.vehicle.static_strut_load_n()
    with BagWriter(bag, metadata={RUN_CONFIG_RECORD: run_config_metadata(cfg, seed=0)}) as w:
        run = add_ride_topic(w, "/ride_state")
        base = add_ride_topic(w, "/baseline/ride_state")
        for k in range(sig.data.shape[1]):
            t = k * 1_000_000
            w.write(run, cdr.ride_state(sig.data[0, k], k, t, sl), t)
            w.write(base, cdr.ride_state(sig.data[1, k], k, t, sl), t)
    return bag, cfg, metrics.select([0]), metrics.select([1])


def assert_rel(got, want, rel: float = 1e-9) -> None:
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    assert np.all(np.abs(got - want) <= rel * np.abs(want) + 1e-300), (got, want)


def test_score_equals_the_simulator_metrics(scored_bag) -> None:
    bag, cfg, run_m, base_m = scored_bag
    result = score_bag(bag, topic="/ride_state", baseline_topic="/baseline/ride_state")
    assert result["samples"] == cfg.run.n_steps
    for name, value in run_m.row(0).items():
        assert_rel(result["metrics"][name], value)
    for name, value in base_m.row(0).items():
        assert_rel(result["baseline"]["metrics"][name], value)
    assert_rel(result["objective"], objective(run_m, base_m)[0])
    from hp_sim.scoring import fitness

    assert_rel(result["fitness"], fitness(run_m, base_m)[0])
    with pytest.raises(BagError, match="2 topics .* name the topic"):
        score_bag(bag)


def _run_cli(module: str, *args: str) -> subprocess.CompletedProcess:
    env = source_env(dict(os.environ))
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, env=env, timeout=60)


def damaged_copies(src: Path, out: Path) -> dict[str, Path]:
    data = src.read_bytes()
    out.mkdir()
    cases = {
        "truncated": data[: len(data) // 2],
        "no footer": data[:-30],
        "flipped chunk byte": data[:200] + bytes([data[200] ^ 0x40]) + data[201:],
        "flipped summary byte": data[:-200] + bytes([data[-200] ^ 0x01]) + data[-199:],
        "empty": b"",
        "not mcap": b"hello world, this is not an MCAP file" * 10,
    }
    paths = {}
    for name, content in cases.items():
        p = out / (name.replace(" ", "_") + ".mcap")
        p.write_bytes(content)
        paths[name] = p
    return paths


@pytest.mark.slow(seconds=6)
def test_damaged_or_truncated_logs_are_refused_with_one_line(scored_bag, tmp_path: Path) -> None:
    bag = scored_bag[0]
    cases = damaged_copies(bag / "run_0.mcap", tmp_path / "bad")
    for path in cases.values():
        with pytest.raises(BagError):
            BagReader(path)
    for name in ("truncated", "flipped chunk byte", "flipped summary byte", "not mcap"):  # the command line
        res = _run_cli("hp_ros.telemetry.score", str(cases[name]), "--topic", "/ride_state")
        lines = res.stderr.strip().splitlines()
        assert res.returncode == 2 and res.stdout == "", name
        assert len(lines) == 1 and lines[0].startswith("hp-score: error: ") and "Traceback" not in res.stderr, (name, res.stderr)
    # a bag directory whose metadata.yaml names a damaged file, and a missing file
    bad_dir = tmp_path / "bad_dir"
    shutil.copytree(bag, bad_dir)
    (bad_dir / "run_0.mcap").write_bytes(cases["flipped chunk byte"].read_bytes())
    res = _run_cli("hp_ros.telemetry.score", str(bad_dir), "--topic", "/ride_state")
    assert res.returncode == 2 and "damaged" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    (bad_dir / "run_0.mcap").unlink()
    res = _run_cli("hp_ros.telemetry.score", str(bad_dir))
    assert res.returncode == 2 and "do not exist" in res.stderr
    ok = _run_cli("hp_ros.telemetry.score", str(bag), "--topic", "/ride_state", "--baseline-topic", "/baseline/ride_state")
    assert ok.returncode == 0, ok.stderr
    assert_rel(json.loads(ok.stdout)["objective"], objective(scored_bag[2], scored_bag[3])[0])


def test_topic_selection_defaults_names_regex_and_exclude() -> None:
    from hp_bag.recorder import TopicSelection

    imu, ride, diag = "sensor_msgs/msg/Imu", "hp_msgs/msg/RideState", "diagnostic_msgs/msg/DiagnosticArray"
    default = TopicSelection()
    assert default.wants("/truck_01/ride_state", ride) and default.wants("/clock", "rosgraph_msgs/msg/Clock")
    assert not default.wants("/chatter", "std_msgs/msg/String")
    assert not default.wants("/a/_action/status", ride)  # hidden unless named
    one_truck = TopicSelection(regex=r"^/truck_01/")
    assert one_truck.wants("/truck_01/ride_state", ride) and one_truck.wants("/truck_01/diagnostics", diag)
    assert not one_truck.wants("/truck_02/ride_state", ride) and not one_truck.wants("/truck_011/imu", imu)
    assert not one_truck.wants("/clock", "rosgraph_msgs/msg/Clock")  # the regex applies to the defaults too
    assert one_truck.wants("/truck_01/clock", "rosgraph_msgs/msg/Clock")  # a truck's own clock (a fleet)
    assert not one_truck.wants("/truck_01/chatter", "std_msgs/msg/String")  # ... and keeps their type rule
    both = TopicSelection(all_topics=True, regex=r"^/truck_01/", exclude=r"/imu$")
    assert both.wants("/truck_01/chatter", "std_msgs/msg/String") and not both.wants("/truck_01/imu", imu)
    for bad in ({"regex": "("}, {"exclude": "[a"}):
        with pytest.raises(ValueError, match=f"{next(iter(bad))} = .*not a regular expression"):
            TopicSelection(**bad)  # type: ignore[arg-type]
