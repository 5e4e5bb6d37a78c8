"""ROS parameters generated from the configs' metadata: one range, one reason, start-up values checked."""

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


def test_start_up_values_are_checked_recorded_as_given_and_unknown_ones_refused(ros) -> None:
    """A twin node declares its start-up values as they come; declare() checks them against
    the specs (an int for a float is taken), records which were given, and refuse_unknown
    names a value that is no parameter of the node, with the nearest real name."""
    from rclpy.parameter import Parameter

    from hp_ros.params import ParameterSpec, check_parameters, declare, refuse_unknown
    from hp_ros.twin_node import TwinNode
    from hp_sim.config import RoadConfig

    specs = (ParameterSpec.of(RoadConfig, "road_seed"), ParameterSpec.of(RoadConfig, "speed_m_s"))

    def node(name: str, **values: object) -> TwinNode:
        made = TwinNode(name, context=ros.context, parameter_overrides=[Parameter(k, value=v) for k, v in values.items()])
        ros.nodes.append(made)
        return made

    given = node("params_test", speed_m_s=12)
    assert declare(given, specs) == {"road_seed": 0, "speed_m_s": 12.0}
    assert given.given_parameters == {"speed_m_s"} and given.declared_parameters == {"road_seed", "speed_m_s"}
    refuse_unknown(given)  # nothing unknown
    bad = check_parameters(specs, [Parameter("speed_m_s", value=-1.0)])
    assert not bad.successful and bad.reason.startswith("speed_m_s = -1.0 is invalid")
    with pytest.raises(ValueError, match="road_seed = -2 is invalid"):
        declare(node("params_bad", road_seed=-2), specs[:1])
    typo = node("params_typo", road_sed=3)
    declare(typo, specs)
    with pytest.raises(ValueError, match=r"parameter 'road_sed' is not a parameter of this node \(did you mean 'road_seed'\?\)"):
        refuse_unknown(typo)
