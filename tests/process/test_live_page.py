"""The strut-health page in headless Chromium (Debian package ``chromium``, driven by
tests/js/browser.mjs: a process) against a twin that runs in this process (the harness, on
the test clock, stepped while the browser reads the page): a virtual truck whose RL strut
loses 40 % of its charge, the strut monitor on its telemetry, the page node in its namespace,
and ride states on its ``ride_state``. The page says the monitor's verdicts and estimates,
number for number those of one StrutHealth message, in words and units; the corners show the
numbers of a ride state of the topic; the 10 s plots span their width. The screenshot is kept
as a test artefact (``ros2_ws/log/test-artifacts/strut_health_page_monitor.png``). What the
page node sends without a browser is tested in tests/harness/test_page_node.py.
"""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import pytest
from foxglove_support import JS_DIR
from nodes_support import REPO
from twin_harness import made_up_ride_state

pytestmark = [pytest.mark.ros, pytest.mark.timeout(150)]

ARTEFACTS = REPO / "ros2_ws" / "log" / "test-artifacts"
CORNERS = ("FL", "FR", "RL", "RR")
NS = "/truck_01"


#: How the page says a check's state (page.js STATE_WORDS).
STATE_WORDS = {"ok": "OK", "warn": "low", "error": "low", "cannot tell": "cannot tell", "not assessed": "not assessed",
               "stale": "stale", "none": "no estimate yet"}


def chromium() -> str:
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None:
        pytest.skip("headless Chromium is not installed (Debian package 'chromium': ros2_ws/bootstrap.sh installs it "
                    "with apt-get when run as root with apt; else apt-get install chromium)")
    return path


@pytest.mark.slow(seconds=8)
def test_the_page_shows_the_monitors_verdicts_and_the_ride_state_in_words_and_units(twin: Any, tmp_path: Path) -> None:
    browser = chromium()
    from hp_live.page_node import PageNode
    from hp_msgs.msg import RideState, StrutHealth
    from hp_ros.nodes.strut_monitor_node import StrutMonitorNode
    from hp_ros.nodes.virtual_truck_node import VirtualTruckNode
    from hp_ros.qos import latched_qos, stream_qos

    page = twin.add(PageNode, namespace=NS, http_port=0, ws_port=0, publish_period_s=0.25, decimation=1)
    twin.add(StrutMonitorNode, namespace=NS, speed_m_s=20.0, roughness_period_s=5.0, roughness_window_s=5.0)
    twin.add(VirtualTruckNode, namespace=NS, duration_s=120.0, rate_hz=250.0, fault_corner="rl", fault_rate_per_s=1.0,
             fault_floor=0.6)
    seen = twin.collect(StrutHealth, f"{NS}/strut_health", latched_qos(10))
    node = twin.node("page_test")
    rides = node.create_publisher(RideState, f"{NS}/ride_state", stream_qos())
    sent: dict[int, Any] = {}

    def publish_ride_state() -> None:  # 50 Hz of the test clock
        stamp_ns = node.get_clock().now().nanoseconds
        sent[stamp_ns] = made_up_ride_state(len(sent), stamp_ns)
        rides.publish(sent[stamp_ns])

    node.create_timer(0.02, publish_ride_state)
    shot = tmp_path / "strut_health_page_monitor.png"
    # the monitor's ERROR on RL and its road estimate, and 10.5 s of snapshots (one every 0.25 s) since the
    # page opened: the plots' 10 s of history are full
    until = ("document.getElementById('corner-RL').dataset.verdict.startsWith('ERROR') && "
             "document.getElementById('road-class').textContent.startsWith('class') && "
             "Number(document.body.dataset.snapshots || 0) >= 42")
    # (the browser's temporary files in a directory of its own, short, in /tmp: Chromium's socket path there
    # must fit a Unix socket address)
    scratch = Path(tempfile.mkdtemp(prefix="hp-page-"))
    proc = subprocess.Popen(["node", str(JS_DIR / "browser.mjs"), browser, page.url, "--until", until, "--screenshot",
                             str(shot), "--timeout-s", "90"], cwd=JS_DIR, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=dict(os.environ, TMPDIR=str(scratch)))
    try:
        twin.until(lambda: proc.poll() is not None, sim_s=300.0, what="headless Chromium to show the monitor", step_s=0.02)
        out, err = proc.communicate()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        ARTEFACTS.mkdir(parents=True, exist_ok=True)
        if shot.exists():  # the screenshot as a test artefact, whatever the test's outcome
            shutil.copy(shot, ARTEFACTS / shot.name)
    assert proc.returncode in (0, 1) and out, err
    left = sorted(p.name for p in scratch.iterdir())
    shutil.rmtree(scratch)
    assert left == [], f"the browser left temporary files behind: {left}"
    result = json.loads(out)
    assert result["ok"], f"the page did not show the monitor's verdicts within 90 s; screenshot: {ARTEFACTS / shot.name}"
    assert (ARTEFACTS / shot.name).stat().st_size > 10_000  # a real picture was kept
    dom = html.unescape(result["dom"])
    shown, text = {}, {}
    for name in CORNERS:
        tag = re.search(rf'<div class="corner" id="corner-{name}"([^>]*)>(.*?)</div>', dom, re.S)
        assert tag, name
        shown[name] = dict(re.findall(r'data-([a-z0-9-]+)="([^"]*)"', tag.group(1)))
        text[name] = re.sub(r"<[^>]+>", " ", tag.group(2))

    # the monitor: one message of the topic, number for number, and said in words and units
    pv = [float(shown[n]["monitor-charge-pv-j"]) for n in CORNERS]
    match = [m for m in seen if list(m.charge_pv_j) == pv]
    assert match, f"no StrutHealth message had p_a V_a {pv}"
    msg = match[-1]
    assert [shown[n]["verdict"] for n in CORNERS] == list(msg.verdict)
    assert [int(shown[n]["level"]) for n in CORNERS] == list(msg.level)
    assert msg.verdict[2].startswith("ERROR: low gas charge") and list(msg.verdict[:2]) + [msg.verdict[3]] == ["OK"] * 3
    assert [float(shown[n]["monitor-orifice-diameter-m"]) for n in CORNERS] == list(msg.orifice_diameter_m)
    assert [float(shown[n]["monitor-static-pressure-pa"]) for n in CORNERS] == list(msg.static_pressure_pa)
    for i, name in enumerate(CORNERS):
        t = text[name]
        # the verdict's charge: at 20 C (the nominal charge's temperature), as measured beside the gas temperature
        charge = re.search(r"gas charge at 20 C\s+(\S+) ± (\S+) kJ \(nominal (\S+) kJ, ([-+]\S+) %\)\s+(\S.*?)\s{2}", t)
        assert charge, (name, t)
        kj, band, nominal, percent = (float(charge.group(k)) for k in range(1, 5))
        pv20, std20 = msg.charge_pv_20c_j[i], msg.charge_pv_20c_std_j[i]
        assert abs(kj - pv20 / 1000) <= 0.005 + 1e-9 and abs(nominal - msg.charge_pv_nominal_j[i] / 1000) <= 0.005
        assert abs(band - 1.96 * std20 / 1000) <= 0.005 + 1e-9
        assert abs(percent - 100 * (pv20 / msg.charge_pv_nominal_j[i] - 1)) <= 0.05 + 1e-9
        gas = re.search(r"gas temperature\s+(\S+) C; as measured (\S+) kJ", t)
        assert gas and abs(float(gas.group(1)) - (msg.gas_temperature_k[i] - 273.15)) <= 0.05 + 1e-9, (name, t)
        assert abs(float(gas.group(2)) - msg.charge_pv_j[i] / 1000) <= 0.005 + 1e-9
        assert charge.group(5) == STATE_WORDS[msg.charge_state[i]], (name, t)
        pressure = re.search(r"static gas pressure\s+(\S+) MPa \((\S+) bar\)", t)
        assert pressure, (name, t)
        assert abs(float(pressure.group(1)) - msg.static_pressure_pa[i] / 1e6) <= 0.005 + 1e-9
        assert abs(float(pressure.group(2)) - msg.static_pressure_pa[i] / 1e5) <= 0.05 + 1e-9
        orifice = re.search(r"damper orifice\s+(\S+) ± \S+ mm \(nominal (\S+) mm", t)
        if msg.orifice_state[i] != "not assessed":
            assert orifice and abs(float(orifice.group(1)) - msg.orifice_diameter_m[i] * 1000) <= 0.005 + 1e-9, (name, t)
            assert abs(float(orifice.group(2)) - msg.orifice_diameter_nominal_m[i] * 1000) <= 0.005 + 1e-9
        load = re.search(r"corner load\s+(\S+) kN", t)
        assert load and abs(float(load.group(1)) - msg.corner_load_n[i] / 1000) <= 0.05 + 1e-9, (name, t)
    assert msg.charge_state[2] in ("warn", "error") and msg.charge_state[0] == "ok"  # RL's charge is low, FL's is not
    payload = re.search(r'id="payload">(-?[0-9.]+) ± ([0-9.]+) t<', dom)
    assert payload and abs(float(payload.group(1)) - msg.payload_kg / 1000) <= 0.05 + 1e-9, "the monitor's payload"
    assert re.search(r'id="road-class">class [A-H] \(G_q\(n0\) [0-9.]+e-[0-9] m³\)', dom)
    assert 'id="monitor-status">live<' in dom and 'id="connection" class="badge on">live<' in dom

    # the corners: the very numbers of one ride state of the topic (the newest when the page was read)
    stamp = re.search(r'id="stamp" data-stamp-ns="(\d+)"', dom)
    assert stamp and int(stamp.group(1)) in sent, "the page does not show a ride state of the topic"
    state = sent[int(stamp.group(1))]
    for i, name in enumerate(CORNERS):
        assert float(shown[name]["deflection-m"]) == state.deflection_m[i]
        assert float(shown[name]["gas-pressure-pa"]) == state.gas_pressure_pa[i]
        assert float(shown[name]["wheel-dynamic-load-n"]) == state.wheel_dynamic_load_n[i]
        deflection = re.search(r"deflection\s+(\S+) mm", text[name])
        pressure = re.search(r"gas pressure\s+(\S+) MPa", text[name])
        assert deflection and abs(float(deflection.group(1)) - state.deflection_m[i] * 1000) <= 0.005 + 1e-9, text[name]
        assert pressure and abs(float(pressure.group(1)) - state.gas_pressure_pa[i] / 1e6) <= 0.0005 + 1e-9, text[name]
