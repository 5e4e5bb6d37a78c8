"""``hp-twin bag``'s command lines (no ROS): ros2 bag's option names, meanings and units for what
is supported, a one-line refusal naming each option that is not, the storage presets as chunk
settings, QoS overrides, and ``bag info`` in the layout of ``ros2 bag info``."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import pytest

from hp_bag.cli import BagInfo, info_text
from hp_bag.cli import main as bag_main
from hp_bag.player import play_options
from hp_bag.qos import QosError, QosProfile, apply_override, parse_qos_overrides
from hp_bag.recorder import PRESET_PROFILES, record_settings
from hp_bag.writer import ZSTD_MIN_LEVEL, BagWriter


def test_record_takes_ros2_bag_record_s_options_in_its_units(tmp_path: Path) -> None:
    s = record_settings(["-o", str(tmp_path / "b"), "/a", "/b", "-e", "^/t", "-x", "imu$", "-b", "1000000", "-d", "10",
                         "--max-cache-size", "65536", "-p", "50", "--custom-data", "k=v", "x=1=2", "--use-sim-time",
                         "--node-name", "rec", "-s", "mcap"])
    assert s.selection.topics == ("/a", "/b") and s.selection.regex == "^/t" and s.selection.exclude == "imu$"
    assert s.writer_options["max_file_bytes"] == 1_000_000 and s.writer_options["max_file_duration_s"] == 10.0
    assert s.writer_options["chunk_size_bytes"] == 65536 and s.discovery_period_s == 0.05
    assert s.custom_data == {"k": "v", "x": "1=2"} and s.use_sim_time and s.node_name == "rec"
    both = record_settings(["--topics", "/c", "-a"])
    assert both.selection.topics == ("/c",) and both.selection.all_topics
    assert record_settings(["--all-topics"]).selection.all_topics
    default = record_settings([])
    assert default.writer_options["max_file_bytes"] == 0 and default.writer_options["max_file_duration_s"] == 0.0
    assert default.output.name.startswith("rosbag2_")


@pytest.mark.parametrize("profile, compression, level, chunk", [
    ("none", "zstd", 3, None), ("fastwrite", "", None, None), ("zstd_fast", "zstd", ZSTD_MIN_LEVEL, None),
    ("zstd_small", "zstd", 22, 4 * 2**20)])
def test_the_storage_preset_profiles_are_chunk_settings(tmp_path: Path, profile: str, compression: str,
                                                        level: int | None, chunk: int | None) -> None:
    from mcap.reader import make_reader

    s = record_settings(["--storage-preset-profile", profile, "-o", str(tmp_path / "bag")])
    assert s.writer_options["compression"] == compression
    assert s.writer_options.get("zstd_level") == level and s.writer_options["chunk_size_bytes"] == (chunk or 262144)
    with s.writer() as w:
        t = w.add_topic("/x", "std_msgs/msg/String", schema_text="string data\n", type_hash="")
        for k in range(50):
            w.write(t, b"\x00\x01\x00\x00\x05\x00\x00\x00hello\x00\x00\x00", 10**9 + k)
    with (tmp_path / "bag" / "bag_0.mcap").open("rb") as fh:
        reader = make_reader(fh)
        assert {c.compression for c in reader.get_summary().chunk_indexes} == {compression}
        assert sum(1 for _ in reader.iter_messages()) == 50
    assert set(PRESET_PROFILES) == {"none", "fastwrite", "zstd_fast", "zstd_small"}


@pytest.mark.parametrize("argv, message", [
    (["-d", "1.5"], "argument -d/--max-bag-duration: invalid int value: '1.5'"),
    (["-b", "-1"], "-b/--max-bag-size -1: expected bytes >= 0"),
    (["--max-cache-size", "0"], "--max-cache-size 0: expected bytes in [1024, 1073741824]"),
    (["-s", "sqlite3"], "argument -s/--storage: invalid choice: 'sqlite3'"),
    (["--storage-preset-profile", "fast"], "argument --storage-preset-profile: invalid choice: 'fast'"),
    (["-e", "("], "-e/--regex '(': not a regular expression"),
    (["-x", "["], "-x/--exclude-regex '[': not a regular expression"),
    (["--custom-data", "novalue"], "--custom-data 'novalue': expected KEY=VALUE"),
    (["-p", "5"], "-p/--polling-interval 5: expected milliseconds in [10, 60000]"),
    (["--services", "/s"], "--services (recording services) is not supported here"),
    (["--snapshot-mode"], "--snapshot-mode (snapshot mode) is not supported here"),
    (["--compression-mode", "file"], "--compression-mode (file or message compression"),
    (["-f", "cdr"], "-f/--serialization-format (another serialization than cdr) is not supported here"),
    (["--start-paused"], "--start-paused (starting paused) is not supported here"),
])
def test_record_refuses_a_bad_or_unsupported_option_in_one_line_naming_it(capsys: Any, argv: list[str],
                                                                            message: str) -> None:
    try:
        record_settings(argv)
    except ValueError as exc:
        assert message in str(exc)
        return
    except SystemExit as exc:
        assert exc.code == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and err.startswith("hp-record: error: ") and message in err, err
        return
    pytest.fail(f"{argv} was accepted")


def test_qos_overrides_set_the_policies_they_name(tmp_path: Path) -> None:
    text = "/a:\n  reliability: best_effort\n  depth: 5\n/b:\n  durability: transient_local\n  history: keep_all\n"
    overrides = parse_qos_overrides(text)
    assert overrides == {"/a": {"reliability": "best_effort", "depth": 5},
                         "/b": {"durability": "transient_local", "history": "keep_all"}}
    adapted = QosProfile(history="keep_all", depth=10, reliability="reliable", durability="volatile")
    assert apply_override(adapted, overrides["/a"]) == QosProfile(history="keep_all", depth=5,
                                                                  reliability="best_effort", durability="volatile")
    for bad, message in (("/a: {deadline: {sec: 1, nsec: 0}}", "/a: deadline = {'sec': 1, 'nsec': 0} is not supported"),
                         ("/a: {reliability: sometimes}", "QoS reliability = 'sometimes'"),
                         ("a: {depth: 1}", "topic 'a': expected an absolute topic name"),
                         ("/a: {depth: 0}", "/a: depth = 0: expected an integer >= 1")):
        with pytest.raises(QosError, match=message.replace("(", r"\(").replace(")", r"\)").replace("{", r"\{")
                           .replace("}", r"\}").replace("[", r"\[")):
            parse_qos_overrides(bad)
    path = tmp_path / "qos.yaml"
    path.write_text(text)
    assert record_settings(["--qos-profile-overrides-path", str(path)]).qos_overrides == overrides
    with pytest.raises(ValueError, match="--qos-profile-overrides-path .*cannot read it"):
        record_settings(["--qos-profile-overrides-path", str(tmp_path / "missing.yaml")])


def test_play_takes_ros2_bag_play_s_options_in_its_units() -> None:
    bag, o = play_options(["b", "-r", "2", "-l", "--clock", "--topics", "/a", "/b", "-m", "/a:=/c", "--start-offset",
                           "1.5", "-d", "0.5", "-p", "-e", "^/a", "-x", "x$", "--wait-for-all-acked", "2500"])
    assert bag == "b" and o.rate == 2.0 and o.loop and o.clock_hz == 40.0 and not o.clock
    assert o.topics == ("/a", "/b") and o.remap == (("/a", "/c"),) and o.start_offset_s == 1.5 and o.delay_s == 0.5
    assert o.start_paused and o.regex == "^/a" and o.exclude_regex == "x$" and o.ack_timeout_s == 2.5
    _, o = play_options(["b", "--clock", "100", "--clock-topics-all", "--fast", "--wait-for-subscribers", "2"])
    assert o.clock_hz == 100.0 and o.clock and o.fast and o.wait_for_subscribers == 2


@pytest.mark.parametrize("argv, message", [
    (["b", "-r", "0"], "-r/--rate 0.0: expected a factor in (0, 1000000]"),
    (["b", "--clock", "-1"], "--clock -1.0: expected a rate > 0 Hz"),
    (["b", "-d", "-1"], "-d/--delay -1.0: expected seconds >= 0"),
    (["b", "--start-offset", "-2"], "--start-offset -2.0: expected seconds >= 0"),
    (["b", "--remap", "a:=b"], "remap 'a:=b': expected /from:=/to"),
    (["b", "--clock-topics", "/a"], "--clock-topics (/clock updates before chosen topics"),
    (["b", "--playback-duration", "3"], "--playback-duration (a playback duration) is not supported here"),
    (["b", "--qos-profile-overrides-path", "q.yaml"], "--qos-profile-overrides-path (publisher QoS overrides"),
])
def test_play_refuses_a_bad_or_unsupported_option_naming_it(capsys: Any, argv: list[str], message: str) -> None:
    try:
        play_options(argv)
    except ValueError as exc:
        assert message in str(exc)
        return
    except SystemExit as exc:
        assert exc.code == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and message in err, err
        return
    pytest.fail(f"{argv} was accepted")


def test_bag_info_prints_the_layout_of_ros2_bag_info(monkeypatch: Any) -> None:
    monkeypatch.setenv("TZ", "UTC")
    time.tzset()
    try:
        info = BagInfo(files=("b_0.mcap", "b_1.mcap"), bag_size=1536, storage_identifier="mcap", ros_distro="kilted",
                       start_ns=1_700_000_000_250_000_000, duration_ns=12_500_000_001, message_count=30,
                       topics=(("/b", "std_msgs/msg/String", 10, "cdr"), ("/a", "sensor_msgs/msg/Imu", 20, "cdr")))
        assert info_text(info) == (
            "\n"
            "Files:             b_0.mcap\n"
            "                   b_1.mcap\n"
            "Bag size:          1.5 KiB\n"
            "Storage id:        mcap\n"
            "ROS Distro:        kilted\n"
            "Duration:          12.500000001s\n"
            "Start:             Nov 14 2023 22:13:20.250000000 (1700000000.250000000)\n"
            "End:               Nov 14 2023 22:13:32.750000001 (1700000012.750000001)\n"
            "Messages:          30\n"
            "Topic information: Topic: /a | Type: sensor_msgs/msg/Imu | Count: 20 | Serialization Format: cdr\n"
            "                   Topic: /b | Type: std_msgs/msg/String | Count: 10 | Serialization Format: cdr\n"
            "Service:           0\n"
            "Service information: \n")
        assert info_text(info, sort="count").index("/b") < info_text(info, sort="count").index("/a")
        assert info_text(info, topic_names_only=True) == "/a\n/b\n"
        sized = BagInfo(**{**info.__dict__, "sizes": {"/a": 2048, "/b": 10}})
        assert "Count: 20 | Size Contribution: 2.0 KiB | Serialization Format: cdr" in info_text(sized)
    finally:
        monkeypatch.delenv("TZ")
        time.tzset()


def test_bag_info_reads_a_bag_directory_or_a_file_and_reindex_rebuilds_its_metadata(tmp_path: Path, capsys: Any) -> None:
    with BagWriter(tmp_path / "bag", max_file_duration_s=1.0) as w:
        t = w.add_topic("/x", "std_msgs/msg/String", schema_text="string data\n", type_hash="")
        for k in range(30):
            w.write(t, b"\x00\x01\x00\x00\x02\x00\x00\x00a\x00", 10**9 + k * 10**8)
    assert bag_main(["info", str(tmp_path / "bag")]) == 0
    out = capsys.readouterr().out
    assert "Messages:          30\n" in out and "bag_2.mcap" in out and "Count: 30 |" in out
    assert bag_main(["info", str(tmp_path / "bag" / "bag_1.mcap"), "-t"]) == 0
    assert capsys.readouterr().out == "/x\n"
    (tmp_path / "bag" / "metadata.yaml").unlink()
    assert bag_main(["reindex", str(tmp_path / "bag")]) == 0
    assert "30 messages saved in 3 file(s)" in capsys.readouterr().out
    assert (tmp_path / "bag" / "metadata.yaml").is_file()
    assert bag_main(["info", str(tmp_path / "missing")]) == 2
    assert capsys.readouterr().err.startswith("hp-bag info: error: ")
    assert bag_main(["convert", "x"]) == 2
    assert "ros2 bag convert is not supported here (supported: record, play, info, reindex)" in capsys.readouterr().err
