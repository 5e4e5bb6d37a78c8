"""Four strut parameter sets through ROS: the simulator's twelve corner parameters, the axle
names of earlier releases (start-up only, each setting two corners), and per-corner designs
through set_suspension_params and batches, equal to the library's per-corner evaluation."""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import pytest
from nodes_support import Processes, call, wait_service

pytestmark = [pytest.mark.ros, pytest.mark.timeout(300)]


def _corners(msg: Any) -> list[tuple[float, float, float]]:
    return [(s.charge_pressure_pa, s.gas_volume_m3, s.orifice_diameter_m) for s in (msg.fl, msg.fr, msg.rl, msg.rr)]


def test_corner_parameters_axle_names_and_per_corner_designs(ros: Any, ros_domain_id: int) -> None:
    from rcl_interfaces.srv import GetParameters, SetParameters
    from rclpy.parameter import Parameter

    from hp_msgs.msg import RunSettings, StrutParams, SuspensionParams
    from hp_msgs.srv import EvaluateBatch, GetSuspensionParams, SetSuspensionParams
    from hp_sim.config import CornerDesign, RoadConfig, RunConfig, StrutDesign, TwinConfig
    from hp_sim.scoring import Scorer

    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    procs = Processes(env)
    try:
        # the axle name sets FL and FR; a corner name given too wins for its corner
        sim = procs.start("hp_ros", "simulator", "-r", "__ns:=/corners", "-p", "publish_clock:=false",
                          "-p", "front.charge_pressure_pa:=6000000.0", "-p", "fr.charge_pressure_pa:=5500000.0",
                          "-p", "rl.gas_volume_m3:=0.003")
        node = ros.node("corners")
        get = node.create_client(GetSuspensionParams, "/corners/get_suspension_params")
        put = node.create_client(SetSuspensionParams, "/corners/set_suspension_params")
        batch = node.create_client(EvaluateBatch, "/corners/evaluate_batch")
        set_params = node.create_client(SetParameters, "/corners/simulator/set_parameters")
        get_params = node.create_client(GetParameters, "/corners/simulator/get_parameters")
        for client in (get, put, batch, set_params, get_params):
            wait_service(ros, client, [sim], client.srv_name)
        design = call(ros, get, GetSuspensionParams.Request(), "get").params
        assert _corners(design) == [(6e6, 4.5e-3, 5e-3), (5.5e6, 4.5e-3, 5e-3), (5e6, 3e-3, 5e-3), (5e6, 4.5e-3, 5e-3)]
        assert design.front == StrutParams() and design.rear == StrutParams()  # no axle form: FL != FR
        assert "parameter front.charge_pressure_pa is deprecated" in sim.output

        def set_one(name: str, value: float) -> Any:
            request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
            return call(ros, set_params, request, f"set {name}").results[0]

        assert set_one("rr.orifice_diameter_m", 4e-3).successful  # a corner at run time
        refused = set_one("rear.orifice_diameter_m", 4e-3)  # an axle name at run time: says what to set
        assert not refused.successful and "rl.orifice_diameter_m and rr.orifice_diameter_m" in refused.reason
        values = call(ros, get_params, GetParameters.Request(names=["rr.orifice_diameter_m", "rl.orifice_diameter_m"]),
                      "get").values
        assert [v.double_value for v in values] == [4e-3, 5e-3]

        # one strut losing nitrogen, set per corner through the service
        leak = CornerDesign(StrutDesign(), StrutDesign(), StrutDesign(3.2e6, 4.5e-3, 5e-3), StrutDesign())
        msg = SuspensionParams()
        for key, strut in zip(("fl", "fr", "rl", "rr"), leak.struts):
            setattr(msg, key, StrutParams(charge_pressure_pa=strut.charge_pressure_pa, gas_volume_m3=strut.gas_volume_m3,
                                          orifice_diameter_m=strut.orifice_diameter_m))
        reply = call(ros, put, SetSuspensionParams.Request(params=msg), "set per corner")
        assert reply.success, reply.reason
        assert _corners(reply.params)[2] == (3.2e6, 4.5e-3, 5e-3) and reply.params.rear == StrutParams()
        # a batch of it (all zero = the design in effect) equals the library's per-corner run
        settings = RunSettings(duration_s=3.0, warmup_s=1.0, step_s=1e-3, speed_m_s=20.0, road_class="C", road_seed=5)
        scored = call(ros, batch, EvaluateBatch.Request(designs=[SuspensionParams(), msg], settings=settings), "batch")
        assert scored.success, scored.reason
        expected = Scorer().evaluate([leak], TwinConfig(run=RunConfig(duration_s=3.0, warmup_s=1.0),
                                                        road=RoadConfig(road_seed=5))).fitness
        np.testing.assert_allclose(scored.fitness, [expected[0], expected[0]], rtol=1e-12)
        assert _corners(scored.metrics[0].params)[2][0] == 3.2e6
    finally:
        procs.close()


def test_a_truck_from_a_config_file_is_simulated_as_the_library_does(ros: Any, ros_domain_id: int, tmp_path: Any) -> None:
    """The nodes used to offer the two presets only."""
    import dataclasses
    import subprocess

    from nodes_support import executable

    from hp_msgs.msg import RunSettings, SuspensionParams
    from hp_msgs.srv import EvaluateBatch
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
                       design=CornerDesign(StrutDesign(4.5e6), StrutDesign(4.5e6), StrutDesign(5.5e6), StrutDesign(5.5e6)))
    path = tmp_path / "truck.yaml"
    dump_yaml(truck, path)
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    for bad, text in ((["-p", f"config:={tmp_path / 'nope.yaml'}"], "config = "),
                      (["-p", f"config:={path}", "-p", "vehicle_preset:=paper"], "vehicle_preset = 'paper'")):
        proc = subprocess.run([executable("hp_ros", "simulator"), "--ros-args", *bad], env=env, capture_output=True,
                              text=True, timeout=60)
        assert proc.returncode == 2 and "cannot start" in proc.stderr + proc.stdout and text in proc.stderr + proc.stdout
    procs = Processes(env)
    try:
        sim = procs.start("hp_ros", "simulator", "-r", "__ns:=/truck", "-p", f"config:={path}", "-p", "publish_clock:=false")
        node = ros.node("truck_test")
        batch = node.create_client(EvaluateBatch, "/truck/evaluate_batch")
        wait_service(ros, batch, [sim], "evaluate_batch")
        settings = RunSettings(duration_s=3.0, warmup_s=1.0, step_s=1e-3, speed_m_s=20.0, road_class="D", road_seed=2)
        scored = call(ros, batch, EvaluateBatch.Request(designs=[SuspensionParams()], settings=settings), "batch")
        assert scored.success, scored.reason
        config = dataclasses.replace(load_yaml(path), run=RunConfig(duration_s=3.0, warmup_s=1.0),
                                     road=RoadConfig(road_class="D", road_seed=2))
        expected = Scorer().evaluate([config.design], config)
        np.testing.assert_allclose(scored.fitness, expected.fitness, rtol=1e-12)
        assert _corners(scored.metrics[0].params)[3][0] == 5.5e6  # the file's design is the default
        paper = Scorer().evaluate([config.design], dataclasses.replace(config, vehicle=VehicleParams.preset("paper")))
        assert abs(paper.fitness[0] - expected.fitness[0]) > 1e-3  # the file's truck, not the preset, was simulated
    finally:
        procs.close()
