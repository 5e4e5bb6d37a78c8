"""Status names on /diagnostics are stable paths: ``hp_twin/<truck>/<node>/<check>``, the truck
the node's namespace without its slashes (``truck`` at the root); a publisher's count report
ends with ``/published_messages`` and the recorder's accounting reads exactly those; the
shipped aggregator analyzers are the generated ones, and group names as the aggregator does;
the health layout's diagnostics panels show one strut each."""

from __future__ import annotations

import json
from types import SimpleNamespace

import pytest
import yaml
from aggregator_support import Aggregator, remove_leading_chaff
from nodes_support import REPO

from hp_bag.accounting import PUBLISHED_SUFFIX, Accounting, node_status_path, truck_name
from hp_bringup.diagnostics_config import SHIPPED, analyzers, analyzers_yaml
from hp_bringup.diagnostics_config import main as config_main


@pytest.mark.parametrize("namespace, truck", [("/truck_01", "truck_01"), ("", "truck"), ("/", "truck"),
                                              ("/twin", "twin"), ("/site/truck_02", "site_truck_02")])
def test_the_truck_is_the_namespace_without_slashes(namespace: str, truck: str) -> None:
    assert truck_name(namespace) == truck
    assert node_status_path(namespace, "simulator") == f"hp_twin/{truck}/simulator"


def test_count_reports_are_what_the_accounting_reads() -> None:
    from builtin_interfaces.msg import Time

    from hp_ros.diagnostics import PublishCounter, diagnostic_array, status_path, strut_hardware_id, truck_path

    node = SimpleNamespace(get_namespace=lambda: "/truck_01", get_name=lambda: "road")
    assert status_path(node) == "hp_twin/truck_01/road" and truck_path(node) == "hp_twin/truck_01"
    assert strut_hardware_id("rl") == "strut_rl"
    counter = PublishCounter()
    counter.counts.update({"/truck_01/road": 7})
    report = counter.status(status_path(node), {"/truck_01/diagnostics": 1})
    assert report.name == "hp_twin/truck_01/road/published_messages" and report.name.endswith(PUBLISHED_SUFFIX)
    assert report.values == {"/truck_01/diagnostics": 1, "/truck_01/road": 7}
    array = diagnostic_array([report], stamp=Time(), hardware_id="truck_01")
    assert array.status[0].hardware_id == "truck_01"
    accounting = Accounting()
    assert Accounting.is_report(report.name) and not Accounting.is_report("hp_twin/truck_01/recorder/recorded_messages")
    accounting.report(report.name, report.text_values())
    assert accounting.published() == {"/truck_01/diagnostics": 1, "/truck_01/road": 7}


def test_the_shipped_analyzers_are_the_generated_ones_with_three_groups_per_truck(tmp_path: object) -> None:
    assert SHIPPED.read_text() == analyzers_yaml()
    setup = (REPO / "ros2_ws/src/hp_bringup/setup.py").read_text()
    assert '(f"share/{PACKAGE}/config", sorted(glob("config/*.yaml")))' in setup
    params = analyzers()["analyzers"]["ros__parameters"]
    assert params["path"] == "hp_twin"
    for truck in ("twin", "truck", "truck_01", "truck_02", "truck_03"):
        group = params[truck]
        assert group["type"] == "diagnostic_aggregator/AnalyzerGroup"
        assert sorted(group["analyzers"]) == ["struts", "telemetry", "twin"]
        assert {a["type"] for a in group["analyzers"].values()} == {"diagnostic_aggregator/GenericAnalyzer"}
    assert config_main(["--trucks", "truck_07", "--out", str(tmp_path) + "/a.yaml"]) == 0
    assert config_main(["--trucks", "/truck_07"]) == 2


def test_names_group_as_the_aggregator_shows_them() -> None:
    aggregator = Aggregator(yaml.safe_load(analyzers_yaml(["truck_01"])))

    def status(name: str, level: int = 0, hw: str = "truck_01") -> SimpleNamespace:
        return SimpleNamespace(name=name, level=level, message="m", hardware_id=hw, values=[])

    assert aggregator.add(status("hp_twin/truck_01/struts/rl", 1, "strut_rl")) == ["/hp_twin/truck_01/struts"]
    assert aggregator.add(status("hp_twin/truck_01/telemetry/signals")) == ["/hp_twin/truck_01/telemetry"]
    assert aggregator.add(status("hp_twin/truck_01/simulator/live_run")) == ["/hp_twin/truck_01/twin"]
    assert aggregator.add(status("hp_twin/truck_02/simulator/live_run")) == [] and len(aggregator.other) == 1
    report = aggregator.report()
    struts = report["/hp_twin/truck_01/struts"]
    assert struts[0].name == "/hp_twin/truck_01/struts" and struts[0].level == 3  # three struts expected, not seen
    assert [(g.name, g.level, g.hardware_id) for g in struts[1:]] == [
        ("/hp_twin/truck_01/struts/fl", 3, ""), ("/hp_twin/truck_01/struts/fr", 3, ""),
        ("/hp_twin/truck_01/struts/rl", 1, "strut_rl"), ("/hp_twin/truck_01/struts/rr", 3, "")]
    assert [g.name for g in report["/hp_twin/truck_01/twin"][1:]] == ["/hp_twin/truck_01/twin/simulator live_run"]
    assert remove_leading_chaff("/base/hokuyo: Connection Status", "hokuyo") == "/base/Connection Status"


def test_the_health_layout_shows_each_strut_s_status() -> None:
    layout = json.loads((REPO / "ros2_ws/src/hp_live/layouts/health_monitor.json").read_text())
    configs = layout["configById"]
    corners = ("fl", "fr", "rl", "rr")
    for c in corners:
        panel = configs[f"DiagnosticStatusPanel!{c}"]
        assert panel["selectedHardwareId"] == f"strut_{c}" and panel["selectedName"] == f"hp_twin/twin/struts/{c}"
    assert configs["DiagnosticSummary!diag"]["pinnedIds"] == [f"|strut_{c}|hp_twin/twin/struts/{c}|" for c in corners]
