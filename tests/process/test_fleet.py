"""A fleet started by hp-launch, as processes: two trucks in their own namespaces, each with its
road (4 s, looping), simulator and recorder; after a SIGINT each truck's bag holds its own
truck's topics, whole (the recorder's accounting: nothing lost), and no topic crossed from one
truck to another. The fleet description's expansion is tests/unit/test_launch_descriptions.py;
the fleet's nodes in several namespaces, one bag for the fleet and the shadow fleet's
monitors are on the harness: tests/harness/test_fleet_namespaces.py."""

from __future__ import annotations

import re
import signal
import subprocess
import threading
import uuid
from pathlib import Path
from typing import Any

import pytest
from nodes_support import executable, marked_processes

from hp_bringup.launch import find_launch_file

pytestmark = [pytest.mark.ros, pytest.mark.timeout(120)]

TRUCKS = ("truck_01", "truck_02")
#: Bound of the waits for start-up and the shutdown on a loaded 2-core machine [s].
WAIT_S = 60.0
ROAD_S = 4.0


def _truck_of(name: str) -> str | None:
    match = re.match(r"^/(truck_\d{2})/", name)
    return match.group(1) if match else None


@pytest.mark.slow(seconds=12)
def test_two_trucks_started_by_hp_launch_each_record_their_own_topics_whole(ros: Any, tmp_path: Path) -> None:
    from hp_bag.accounting import read_summary
    from hp_bag.reader import BagReader
    from hp_msgs.msg import RideState
    from hp_ros.qos import stream_qos

    marker = uuid.uuid4().hex
    bags = tmp_path / "fleet"
    text = find_launch_file("hp_bringup", "fleet.launch.yaml").read_text()
    short = text.replace("{name: duration_s, value: 20.0}", f"{{name: duration_s, value: {ROAD_S}}}")
    assert short.count(f"value: {ROAD_S}}}") == 3  # road, simulator, optimiser: a short road (looping), scored as long
    description = tmp_path / "fleet.launch.yaml"
    description.write_text(short)
    process = subprocess.Popen([executable("hp_bringup", "hp-launch"), str(description), f"trucks:={len(TRUCKS)}",
                                "recording:=per_truck", f"bag_dir:={bags}", "--log-dir", str(tmp_path / "logs"),
                                "--sigint-timeout", "20"],
                               env=dict(ros.env, HP_LAUNCH_TEST=marker), stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True, start_new_session=True)
    lines: list[str] = []
    assert process.stdout is not None
    stdout = process.stdout
    reader = threading.Thread(target=lambda: lines.extend(stdout), daemon=True)
    reader.start()
    crossed: list[str] = []
    try:
        node = ros.node("fleet_watch")
        seen = dict.fromkeys(TRUCKS, 0)
        for truck in TRUCKS:
            node.create_subscription(RideState, f"/{truck}/ride_state",
                                     lambda _m, t=truck: seen.__setitem__(t, seen[t] + 1), stream_qos(100))

        def running() -> bool:
            if process.poll() is not None:
                logs = "".join(f"--- {f.name}\n{f.read_text()[-1500:]}" for f in sorted((tmp_path / "logs").glob("*.log")))
                pytest.fail(f"hp-launch exited {process.returncode} before every truck ran; seen {seen}\n{logs}")
            return min(seen.values()) >= 200  # 2 s of every simulator's ride states (100 Hz)

        ros.spin_until(running, WAIT_S, "every truck's simulator streaming ride_state")
        for topic, _types in node.get_topic_names_and_types():  # no topic crosses from one truck to another
            if topic in ("/rosout", "/parameter_events"):
                continue
            ends = [f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in node.get_publishers_info_by_topic(topic)]
            ends += [f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in node.get_subscriptions_info_by_topic(topic)]
            crossed += [f"{end} on {topic}" for end in ends
                        if not end.startswith("/fleet_watch") and _truck_of(end + "/") != _truck_of(topic)]
    finally:
        process.send_signal(signal.SIGINT)
        code = process.wait(timeout=WAIT_S)
        reader.join(timeout=10)
    text = "".join(lines)
    assert code == 0, text[-4000:]
    assert marked_processes("HP_LAUNCH_TEST", marker) == []
    assert not crossed, crossed
    for truck in TRUCKS:
        with BagReader(bags / truck / "bag") as bag:
            counts = {t: i.message_count for t, i in bag.topics.items()}
            summary = read_summary(bag.custom_data)
        assert all(_truck_of(t) == truck for t in counts), (truck, sorted(counts))
        for topic in ("ride_state", "imu", "road", "diagnostics", "clock"):
            assert counts.get(f"/{truck}/{topic}", 0) > 0, (truck, topic, counts)
        lost = {t: a.lost for t, a in summary.items() if a.lost}
        assert not lost, (truck, lost)
        reported = {t for t, a in summary.items() if a.published is not None}
        assert {f"/{truck}/road", f"/{truck}/ride_state"} <= reported, (truck, sorted(reported))  # counted, not only seen
