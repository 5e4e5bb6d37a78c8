"""ROS parameters generated from the configs' metadata: one range, one reason, old names."""

from __future__ import annotations

import math

import pytest

pytestmark = pytest.mark.ros


def test_a_parameter_takes_its_range_unit_and_checks_from_the_config_field() -> None:
    from hp_ros.params import ParameterSpec
    from hp_sim.config import RunConfig, StrutDesign

    spec = ParameterSpec.of(RunConfig, "duration_s")
    assert spec.default == 20.0 and spec.quantity.unit == "s"
    d = spec.descriptor()
    assert d.dynamic_typing and d.floating_point_range[0].to_value == 1.0e5
    assert "Run length" in d.description and "[s]" in d.description and "(0, 100000]" in d.description
    assert spec.convert(20) == 20.0 and isinstance(spec.convert(20), float)  # an int where a float is meant
    assert spec.check(0.0) == "duration_s = 0.0 is invalid; allowed: a finite number in (0, 100000] s"
    assert "a finite number" in spec.check("20") and "inf" in spec.check(math.inf)
    narrowed = ParameterSpec.of(StrutDesign, "charge_pressure_pa", name="front.charge_pressure_pa", lo=2.5e6, hi=7.5e6)
    assert "[2.5e+06, 7.5e+06] Pa" in narrowed.check(8e6)
    assert "did you mean 5 MPa" in ParameterSpec.of(StrutDesign, "charge_pressure_pa").check(5.0)


def test_old_names_are_start_up_aliases_and_refused_at_run_time(ros) -> None:
    from rclpy.parameter import Parameter

    from hp_ros.params import ParameterSpec, check_parameters, declare
    from hp_sim.config import RoadConfig

    specs = (ParameterSpec.of(RoadConfig, "road_seed", aliases=("seed",)),
             ParameterSpec.of(RoadConfig, "speed_m_s"))
    node = ros.node("params_test", parameter_overrides=[Parameter("seed", value=7), Parameter("speed_m_s", value=12)])
    values = declare(node, specs)
    assert values == {"road_seed": 7, "speed_m_s": 12.0}
    assert node.get_parameter("road_seed").value == 7  # the new name shows the value given by the old one
    refused = check_parameters(specs, [Parameter("seed", value=3)])
    assert not refused.successful and "set road_seed" in refused.reason
    bad = check_parameters(specs, [Parameter("speed_m_s", value=-1.0)])
    assert not bad.successful and bad.reason.startswith("speed_m_s = -1.0 is invalid")
    with pytest.raises(ValueError, match="road_seed = -2 is invalid"):
        declare(ros.node("params_bad", parameter_overrides=[Parameter("road_seed", value=-2)]), specs[:1])
