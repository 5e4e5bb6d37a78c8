"""hp-virtual-truck writes a log, hp-identify identifies it, and the simulator node started with
``--params-file identified.yaml`` runs the identified truck: its twelve corner parameters, its
design and its truck config are the identified ones (issue 13, part 3)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pytest
import yaml
from nodes_support import Processes, call, wait_service

pytestmark = [pytest.mark.ros, pytest.mark.timeout(300)]


def test_identified_params_file_starts_the_simulator_on_the_identified_truck(ros: Any, ros_domain_id: int,
                                                                           tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from rcl_interfaces.srv import GetParameters

    from hp_ident.cli import identify_main, virtual_truck_main
    from hp_msgs.srv import GetSuspensionParams
    from hp_sim.config import load_yaml

    log, road, out = tmp_path / "truck.mcap", tmp_path / "road.csv", tmp_path / "ident"
    # the command-line tools, in this process (the node below is the process under test)
    assert virtual_truck_main(["--duration-s", "6", "--charge-loss", "rl=0.35", "--orifice-mm", "fr=3.5",
                               "--sprung-mass-kg", "45000", "--mcap", str(log), "--road-csv", str(road)]) == 0
    assert identify_main([str(log), "--road", str(road), "--out", str(out), "--budget", "120", "--no-figures"]) == 0
    printed = capsys.readouterr().out
    assert "rl low gas charge: FAULT" in printed and "fr orifice out of spec: FAULT" in printed
    params = yaml.safe_load((out / "identified.yaml").read_text())["/**"]["ros__parameters"]
    summary = json.loads((out / "identification.json").read_text())
    assert params["rl"]["charge_pressure_pa"] * params["rl"]["gas_volume_m3"] == pytest.approx(
        summary["corners"]["rl"]["charge_pv_j"]["value"], rel=1e-12)
    truck = load_yaml(params["config"])
    assert truck.vehicle.sprung_mass_kg == pytest.approx(summary["vehicle"]["sprung_mass_kg"]["value"], rel=1e-12)
    assert truck.vehicle.sprung_mass_kg == pytest.approx(45_000.0, rel=0.02)

    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    procs = Processes(env)
    try:
        sim = procs.start("hp_ros", "simulator", "-r", "__ns:=/identified", "-p", "publish_clock:=false",
                          "--params-file", str(out / "identified.yaml"))
        node = ros.node("identified")
        get_params = node.create_client(GetParameters, "/identified/simulator/get_parameters")
        get = node.create_client(GetSuspensionParams, "/identified/get_suspension_params")
        for client in (get_params, get):
            wait_service(ros, client, [sim], client.srv_name)
        names = [f"{c}.{f}" for c in ("fl", "fr", "rl", "rr") for f in ("charge_pressure_pa", "gas_volume_m3", "orifice_diameter_m")]
        values = call(ros, get_params, GetParameters.Request(names=[*names, "config", "enforce_table2"]), "get").values
        assert [v.double_value for v in values[:12]] == [params[n.split(".")[0]][n.split(".")[1]] for n in names]
        assert values[12].string_value == params["config"] and values[13].bool_value is False
        design = call(ros, get, GetSuspensionParams.Request(), "get design").params
        assert design.rl.charge_pressure_pa == params["rl"]["charge_pressure_pa"]
        assert design.fr.orifice_diameter_m == params["fr"]["orifice_diameter_m"]
    finally:
        procs.close()
