"""The truck a simulator models, on the harness: its twelve corner parameters (start-up and run
time), per-corner designs through set_suspension_params and batches, a truck from a config
file, and an identified truck's ``--params-file``; each run equals the library's.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from simulator_support import Clients, corners, set_parameter

pytestmark = pytest.mark.ros

CORNER_NAMES = ("fl", "fr", "rl", "rr")


def _settings(**fields: Any) -> Any:
    from hp_msgs.msg import RunSettings

    run = {"duration_s": 3.0, "warmup_s": 1.0, "step_s": 1e-3, "speed_m_s": 20.0, "road_class": "C", "road_seed": 5, **fields}
    return RunSettings(**run)


def test_corner_parameters_and_per_corner_designs(twin: Any) -> None:
    from hp_msgs.msg import StrutParams, SuspensionParams
    from hp_ros.nodes.simulator_node import SimulatorNode
    from hp_sim.config import CornerDesign, RoadConfig, RunConfig, StrutDesign, TwinConfig
    from hp_sim.scoring import Scorer

    sim = twin.add(SimulatorNode, namespace="/corners", **{"fl.charge_pressure_pa": 6.0e6, "fr.charge_pressure_pa": 5.5e6,
                                                          "rl.gas_volume_m3": 0.003})
    c = Clients(twin, twin.node("client"), "/corners")
    design = c.design()
    assert corners(design) == [(6e6, 4.5e-3, 5e-3), (5.5e6, 4.5e-3, 5e-3), (5e6, 3e-3, 5e-3), (5e6, 4.5e-3, 5e-3)]
    assert design.front == StrutParams() and design.rear == StrutParams()  # no axle form: FL != FR

    assert set_parameter(sim, "rr.orifice_diameter_m", 4e-3).successful  # a corner at run time
    assert [p.value for p in sim.get_parameters(["rr.orifice_diameter_m", "rl.orifice_diameter_m"])] == [4e-3, 5e-3]
    assert corners(c.design())[3] == (5e6, 4.5e-3, 4e-3)

    # one strut losing nitrogen, set per corner through the service
    leak = CornerDesign(StrutDesign(), StrutDesign(), StrutDesign(3.2e6, 4.5e-3, 5e-3), StrutDesign())
    msg = SuspensionParams()
    for key, strut in zip(CORNER_NAMES, leak.struts):
        setattr(msg, key, StrutParams(charge_pressure_pa=strut.charge_pressure_pa, gas_volume_m3=strut.gas_volume_m3,
                                      orifice_diameter_m=strut.orifice_diameter_m))
    reply = c.put(msg)
    assert reply.success, reply.reason
    assert corners(reply.params)[2] == (3.2e6, 4.5e-3, 5e-3) and reply.params.rear == StrutParams()
    assert sim.get_parameter("rl.charge_pressure_pa").value == 3.2e6 and sim.get_parameter("rr.orifice_diameter_m").value == 5e-3
    # a batch of it (all zero = the design in effect) equals the library's per-corner run
    scored = c.batch([SuspensionParams(), msg], _settings())
    assert scored.success, scored.reason
    expected = Scorer().evaluate([leak], TwinConfig(run=RunConfig(duration_s=3.0, warmup_s=1.0),
                                                    road=RoadConfig(road_seed=5))).fitness
    np.testing.assert_allclose(scored.fitness, [expected[0], expected[0]], rtol=1e-12)
    assert corners(scored.metrics[0].params)[2][0] == 3.2e6


def test_an_axle_name_at_start_up_is_refused_naming_the_nearest_corner_parameter(twin: Any) -> None:
    """The axle form (``front.charge_pressure_pa``) is a message field, not a parameter: given
    at start-up it is an unknown parameter (the process exits 2 with this line)."""
    from hp_ros.nodes.simulator_node import SimulatorNode

    with pytest.raises(ValueError) as refused:
        twin.add(SimulatorNode, namespace="/axles", **{"front.charge_pressure_pa": 6.0e6})
    assert str(refused.value) == ("parameter 'front.charge_pressure_pa' is not a parameter of this node (did you mean "
                                  "'fr.charge_pressure_pa'?); `simulator --help` lists them")
    with pytest.raises(ValueError) as refused:
        twin.add(SimulatorNode, namespace="/axles", **{"rear.orifice_diameter_m": 4e-3, "fl.gas_volume_m3": 3e-3})
    assert str(refused.value).startswith("parameter 'rear.orifice_diameter_m' is not a parameter of this node (did you "
                                         "mean 'rr.orifice_diameter_m'?)")  # the corner parameter given is known
    # the corner names start the node
    sim = twin.add(SimulatorNode, namespace="/corners", **{"fr.charge_pressure_pa": 6.0e6})
    assert sim.get_parameter("fr.charge_pressure_pa").value == 6.0e6 and sim.get_parameter("fl.charge_pressure_pa").value == 5e6


def test_a_truck_from_a_config_file_is_simulated_as_the_library_does(twin: Any, tmp_path: Path) -> None:
    import dataclasses

    from hp_msgs.msg import SuspensionParams
    from hp_ros.convert import design_to_msg
    from hp_ros.nodes.simulator_node import SimulatorNode
    from hp_sim.config import (
        CornerDesign,
        RoadConfig,
        RunConfig,
        StrutDesign,
        StrutGeometry,
        TwinConfig,
        VehicleParams,
        dump_yaml,
        load_yaml,
    )
    from hp_sim.scoring import Scorer

    truck = TwinConfig(vehicle=dataclasses.replace(VehicleParams.preset("paper"), sprung_mass_kg=38_000.0,
                                                   cg_to_front_axle_m=2.4, tyre_stiffness_rear_n_m=2.4e6),
                       strut=dataclasses.replace(StrutGeometry(), piston_area_m2=0.0095, discharge_coefficient=0.65),
                       design=CornerDesign(StrutDesign(4.5e6), StrutDesign(4.5e6), StrutDesign(5.5e6, seal_friction_n=4000.0),
                                          StrutDesign(5.5e6, seal_friction_n=4000.0)))
    path = tmp_path / "truck.yaml"
    dump_yaml(truck, path)
    for bad, text in (({"config": str(tmp_path / "nope.yaml")}, "config = "),
                      ({"config": str(path), "vehicle_preset": "paper"}, "vehicle_preset = 'paper'")):
        with pytest.raises(ValueError) as refused:  # the process says "cannot start: <this>" and exits 2
            twin.add(SimulatorNode, namespace="/truck", **bad)
        assert text in str(refused.value), str(refused.value)
    twin.add(SimulatorNode, namespace="/truck", config=str(path))
    # the simulator's own design, and the same design variables sent in the request: both on
    # this truck's seals (a message carries no friction; the truck's struts have it)
    sent = design_to_msg(CornerDesign(*(dataclasses.replace(s, seal_friction_n=0.0) for s in truck.design.struts)))
    scored = Clients(twin, twin.node("client"), "/truck").batch([SuspensionParams(), sent],
                                                                _settings(road_class="D", road_seed=2))
    assert scored.success, scored.reason
    assert scored.fitness[1] == scored.fitness[0]
    config = dataclasses.replace(load_yaml(path), run=RunConfig(duration_s=3.0, warmup_s=1.0),
                                 road=RoadConfig(road_class="D", road_seed=2))
    expected = Scorer().evaluate([config.design], config)
    np.testing.assert_allclose(scored.fitness[:1], expected.fitness, rtol=1e-12)
    assert corners(scored.metrics[0].params)[3][0] == 5.5e6  # the file's design is the default
    paper = Scorer().evaluate([config.design], dataclasses.replace(config, vehicle=VehicleParams.preset("paper")))
    assert abs(paper.fitness[0] - expected.fitness[0]) > 1e-3  # the file's truck, not the preset, was simulated
    smooth = CornerDesign(*(dataclasses.replace(s, seal_friction_n=0.0) for s in config.design.struts))
    frictionless = Scorer().evaluate([smooth], config)
    assert abs(frictionless.fitness[0] - expected.fitness[0]) > 1e-3  # the file's seal friction was simulated too


def test_identified_params_file_starts_the_simulator_on_the_identified_truck(
        twin: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """hp-virtual-truck writes a log, hp-identify identifies it, and the simulator started with
    ``--params-file identified.yaml`` runs the identified truck: its twelve corner parameters,
    its design and its truck config are the identified ones."""
    from hp_ident.cli import identify_main, virtual_truck_main
    from hp_ros.nodes.simulator_node import SimulatorNode
    from hp_sim.config import load_yaml

    log, road, out = tmp_path / "truck.mcap", tmp_path / "road.csv", tmp_path / "ident"
    assert virtual_truck_main(["--duration-s", "6", "--charge-loss", "rl=0.35", "--orifice-mm", "fr=3.5",
                               "--sprung-mass-kg", "45000", "--mcap", str(log), "--road-csv", str(road)]) == 0
    assert identify_main([str(log), "--road", str(road), "--out", str(out), "--budget", "120", "--no-figures"]) == 0
    printed = capsys.readouterr().out
    assert "rl low gas charge: FAULT" in printed and "fr orifice out of spec: FAULT" in printed
    params = yaml.safe_load((out / "identified.yaml").read_text())["/**"]["ros__parameters"]
    summary = json.loads((out / "identification.json").read_text())
    assert params["rl"]["charge_pressure_pa"] * params["rl"]["gas_volume_m3"] == pytest.approx(
        summary["corners"]["rl"]["charge_pv_20c_j"]["value"], rel=1e-12)  # the truck at 20 C
    truck = load_yaml(params["config"])
    assert truck.vehicle.sprung_mass_kg == pytest.approx(summary["vehicle"]["sprung_mass_kg"]["value"], rel=1e-12)
    assert truck.vehicle.sprung_mass_kg == pytest.approx(45_000.0, rel=0.02)

    class StartedWithTheParamsFile(SimulatorNode):
        """The simulator as its process starts with ``--ros-args --params-file identified.yaml``."""

        def __init__(self, **options: Any) -> None:
            ros_args = [*(options.pop("cli_args", None) or ["--ros-args"]), "--params-file", str(out / "identified.yaml")]
            super().__init__(cli_args=ros_args, **options)

    sim = twin.add(StartedWithTheParamsFile, namespace="/identified", publish_clock=False)
    names = [f"{c}.{f}" for c in CORNER_NAMES for f in ("charge_pressure_pa", "gas_volume_m3", "orifice_diameter_m")]
    got = [p.value for p in sim.get_parameters([*names, "config", "enforce_table2"])]
    assert got[:12] == [params[n.split(".")[0]][n.split(".")[1]] for n in names]
    assert got[12] == params["config"] and got[13] is False
    design = Clients(twin, twin.node("client"), "/identified").design()
    assert design.rl.charge_pressure_pa == params["rl"]["charge_pressure_pa"]
    assert design.fr.orifice_diameter_m == params["fr"]["orifice_diameter_m"]
    assert sim.truck.vehicle.sprung_mass_kg == truck.vehicle.sprung_mass_kg  # the identified truck is simulated
