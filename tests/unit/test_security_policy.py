"""The shipped SROS2 policy (untested with security here: the wheels have none) at least says
what the README says: only the maintenance enclave may request the writes."""

from __future__ import annotations

import xml.etree.ElementTree as ET

from nodes_support import REPO

POLICY = REPO / "ros2_ws/src/hp_bringup/security/hp_twin_policy.xml"
WRITES = ("set_suspension_params", "set_parameters")


def test_only_the_maintenance_enclave_may_request_writes() -> None:
    root = ET.parse(POLICY).getroot()
    assert root.tag == "policy" and root.get("version") == "0.2.0"
    enclaves = {e.get("path"): e for e in root.iter("enclave")}
    assert {"/hp_twin/simulator", "/hp_twin/road", "/hp_twin/optimizer", "/hp_twin/recorder",
            "/hp_twin/strut_monitor", "/hp_twin/virtual_truck", "/hp_twin/maintenance"} <= set(enclaves)
    for path, enclave in enclaves.items():
        requested = [s.text or "" for group in enclave.iter("services") if group.get("request") == "ALLOW"
                     for s in group.iter("service")]
        writes = [s for s in requested if s.rsplit("/", 1)[-1] in WRITES]
        assert bool(writes) == (path == "/hp_twin/maintenance"), (path, writes)
    served = [s.text for e in enclaves.values() for g in e.iter("services") if g.get("reply") == "ALLOW"
              for s in g.iter("service")]
    assert "set_suspension_params" in served and "evaluate_batch" in served
