"""Random and extreme input thrown at a road node and a simulator on the harness (hypothesis).

Every example is one request to the nodes: a batch (EvaluateBatch), an episode (RunEpisode),
a design (SetSuspensionParams), a parameter change (rclpy's SetParameters service: any name
of the node, any type of value) or a burst of road samples (RoadExcitation, published on the
simulator's road topic). Values are drawn from what a careless or hostile client could send:
NaN, +-inf, zero, negative, huge, tiny, wrong-unit numbers, junk strings, and sane values
near them. After every example:

* the request was answered within the bound (a refusal has a non-empty reason);
* a refused design or parameter change left the node's state as it was;
* no callback of the nodes raised (on the harness that fails the example at once: in a
  process, it would have lost the request or killed a thread).

At the end the simulator serves a normal batch and its result equals the library's. The
number of requests of each kind is printed (``-s`` shows it). The examples are the same in
every run (``derandomize``), a bounded number per kind.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from simulator_support import SIM_WAIT_S

pytestmark = pytest.mark.ros

NS = "/fuzz"
EXAMPLES = 120  # per kind of request (a third of it for episodes)

#: floats a hostile or careless client sends
NASTY = st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, -1.0, 1e-300, 5e-324, 1e300, 1.7976931348623157e308,
                         -1e9, 1.0, 5.0, 1e-3, 1e5, 1e6, 5e6, 4.5e-3, 5e-3, 4.5, 1e-12])
ANY_FLOAT = st.one_of(NASTY, st.floats(allow_nan=True, allow_infinity=True), st.floats(-1e7, 1e7))
DURATION = st.one_of(NASTY, st.floats(0.0, 4.0), st.sampled_from([1.0, 2.0, 3.0]))
STEP = st.one_of(NASTY, st.sampled_from([1e-3, 5e-4, 2e-3, 3e-3, 7e-4, 1e-6, 5e-3, 0.1]))
JUNK = st.one_of(st.sampled_from(["", "A", "C", "H", "Z", "c", "paper", "realistic", "truck", "A" * 5000, "\x00", "é"]),
                 st.text(max_size=20))


#: a request is sane, sane but for one field, or wild in every field (about a third each)
MODES = st.sampled_from(["sane", "one_bad", "wild"])


def _strut(draw: Any, sane: bool) -> Any:
    from hp_msgs.msg import StrutParams

    if sane:
        return StrutParams(charge_pressure_pa=draw(st.floats(2.5e6, 7.5e6)), gas_volume_m3=draw(st.floats(2.29e-3, 6.87e-3)),
                           orifice_diameter_m=draw(st.floats(2.5e-3, 7.5e-3)))
    return StrutParams(charge_pressure_pa=draw(ANY_FLOAT), gas_volume_m3=draw(ANY_FLOAT), orifice_diameter_m=draw(ANY_FLOAT))


@st.composite
def designs(draw: Any) -> Any:
    from hp_msgs.msg import SuspensionParams

    mode = draw(MODES)
    msg = SuspensionParams(front=_strut(draw, mode != "wild"), rear=_strut(draw, mode != "wild"))
    if mode == "one_bad":
        axle = getattr(msg, draw(st.sampled_from(["front", "rear"])))
        setattr(axle, draw(st.sampled_from(["charge_pressure_pa", "gas_volume_m3", "orifice_diameter_m"])), draw(NASTY))
    return msg


@st.composite
def sane_designs(draw: Any) -> Any:
    from hp_msgs.msg import SuspensionParams

    return SuspensionParams(front=_strut(draw, True), rear=_strut(draw, True))


#: the designs of a batch: all sane (the settings decide), or any (a bad one refuses the batch)
BATCH_DESIGNS = st.one_of(st.lists(sane_designs(), min_size=1, max_size=3), st.lists(designs(), min_size=1, max_size=3),
                          st.just([]))


@st.composite
def run_settings(draw: Any) -> Any:
    from hp_msgs.msg import RunSettings

    mode = draw(MODES)
    sane = RunSettings(duration_s=draw(st.sampled_from([1.0, 2.0, 3.0])), warmup_s=draw(st.sampled_from([-1.0, 0.0, 0.5])),
                       step_s=draw(st.sampled_from([0.0, 1e-3, 5e-4, 2e-3])), speed_m_s=draw(st.floats(5.0, 40.0)),
                       road_class=draw(st.sampled_from(list("ABCDEFGH") + [""])), road_seed=draw(st.integers(0, 2**32)),
                       correlated_tracks=draw(st.booleans()), vehicle_preset=draw(st.sampled_from(["", "paper", "realistic"])),
                       publish_telemetry=draw(st.booleans()))
    wild = {"duration_s": DURATION, "warmup_s": st.one_of(NASTY, st.floats(-1.0, 3.0)), "step_s": STEP,
            "speed_m_s": st.one_of(NASTY, st.floats(0.0, 120.0)), "road_class": JUNK,
            "road_seed": st.integers(0, 2**64 - 1), "vehicle_preset": JUNK}
    fields = list(wild) if mode == "wild" else [draw(st.sampled_from(list(wild)))] if mode == "one_bad" else []
    for name in fields:
        setattr(sane, name, draw(wild[name]))
    return sane


def _parameter_values() -> Any:
    from rcl_interfaces.msg import ParameterType, ParameterValue

    return st.one_of(
        ANY_FLOAT.map(lambda v: ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=v)),
        st.integers(-(2**63), 2**63 - 1).map(lambda v: ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=v)),
        JUNK.map(lambda v: ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=v)),
        st.booleans().map(lambda v: ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=v)),
        st.lists(ANY_FLOAT, max_size=3).map(
            lambda v: ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=v)),
        st.just(ParameterValue(type=ParameterType.PARAMETER_NOT_SET)),
    )


@pytest.fixture(scope="module")
def fuzz(ros_domain_id: int) -> Iterator[dict[str, Any]]:
    """A simulator and a road node (with rclpy's parameter services) on one harness for the
    whole module, the fuzzer's clients, and the counts of requests and refusals."""
    import os

    from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
    from rclpy.action import ActionClient
    from twin_harness import twin_harness

    from hp_msgs.action import RunEpisode
    from hp_msgs.msg import RoadExcitation
    from hp_msgs.srv import EvaluateBatch, GetSuspensionParams, SetSuspensionParams
    from hp_ros.nodes.road_node import RoadNode
    from hp_ros.nodes.simulator_node import SimulatorNode
    from hp_ros.qos import stream_qos

    with pytest.MonkeyPatch.context() as env:  # as the ros_env fixture, for the module
        env.setenv("ROS_DOMAIN_ID", str(ros_domain_id))
        env.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        env.delenv("ROS_STATIC_PEERS", raising=False)
        env.delenv("ROS_LOCALHOST_ONLY", raising=False)
        env.setenv("RMW_IMPLEMENTATION", os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp"))
        with twin_harness(ros_domain_id) as twin:
            twin.add(SimulatorNode, namespace=NS, parameter_services=True, duration_s=2.0, warmup_s=0.5, num_threads=1)
            twin.add(RoadNode, namespace=NS, parameter_services=True, duration_s=2.0, autostart=False)
            node = twin.node("fuzzer")
            c = {
                "batch": node.create_client(EvaluateBatch, f"{NS}/evaluate_batch"),
                "set": node.create_client(SetSuspensionParams, f"{NS}/set_suspension_params"),
                "get": node.create_client(GetSuspensionParams, f"{NS}/get_suspension_params"),
                "episode": ActionClient(node, RunEpisode, f"{NS}/run_episode"),
                "road_pub": node.create_publisher(RoadExcitation, f"{NS}/road", stream_qos()),
            }
            for target in ("simulator", "road"):
                for kind, srv in (("set_params", SetParameters), ("get_params", GetParameters),
                                  ("list_params", ListParameters)):
                    c[f"{target}.{kind}"] = node.create_client(srv, f"{NS}/{target}/{kind.replace('_params', '_parameters')}")
            clients = [v for k, v in c.items() if k not in ("episode", "road_pub")]
            twin.until(lambda: all(client.service_is_ready() for client in clients) and c["episode"].server_is_ready()
                       and c["road_pub"].get_subscription_count() >= 1, SIM_WAIT_S, "the nodes' services and topics")
            names = {}
            for target in ("simulator", "road"):
                reply = twin.wait_future(c[f"{target}.list_params"].call_async(ListParameters.Request()), SIM_WAIT_S,
                                         "list_parameters")
                names[target] = sorted(reply.result.names)
            yield {"twin": twin, "c": c, "names": names, "count": Counter(), "refused": Counter()}


def _answered(fz: Any, future: Any, what: str) -> Any:
    """The answer to a request (a callback of the nodes that raised fails the test here)."""
    return fz["twin"].wait_future(future, SIM_WAIT_S, f"an answer to {what}")


def _design(fz: Any) -> tuple:
    from hp_msgs.srv import GetSuspensionParams

    p = _answered(fz, fz["c"]["get"].call_async(GetSuspensionParams.Request()), "get_suspension_params").params
    return tuple(getattr(getattr(p, a), f) for a in ("front", "rear")
                 for f in ("charge_pressure_pa", "gas_volume_m3", "orifice_diameter_m"))


def _parameters(fz: Any, target: str) -> list:
    from rcl_interfaces.srv import GetParameters

    reply = _answered(fz, fz["c"][f"{target}.get_params"].call_async(GetParameters.Request(names=fz["names"][target])),
                      "get_parameters")
    return [(v.type, v.bool_value, v.integer_value, v.double_value, v.string_value, list(v.double_array_value))
            for v in reply.values]


HEALTH = [HealthCheck.function_scoped_fixture, HealthCheck.too_slow, HealthCheck.data_too_large]
FUZZ = settings(deadline=None, suppress_health_check=HEALTH, database=None, derandomize=True)


@settings(FUZZ, max_examples=EXAMPLES)
@given(data=st.data())
def test_random_batches_are_all_answered(fuzz: Any, data: Any) -> None:
    from hp_msgs.srv import EvaluateBatch

    request = EvaluateBatch.Request(designs=data.draw(BATCH_DESIGNS), settings=data.draw(run_settings()))
    reply = _answered(fuzz, fuzz["c"]["batch"].call_async(request), "evaluate_batch")
    fuzz["count"]["evaluate_batch"] += 1
    if not reply.success:
        fuzz["refused"]["evaluate_batch"] += 1
        assert reply.reason.strip(), "a refusal without a reason"
    else:
        assert len(reply.metrics) == len(request.designs) and len(reply.fitness) == len(request.designs)
        assert not any(math.isnan(f) for f in reply.fitness), reply.fitness  # infeasible is +inf, never NaN


@settings(FUZZ, max_examples=EXAMPLES // 3)
@given(data=st.data())
def test_random_episodes_are_all_answered(fuzz: Any, data: Any) -> None:
    from hp_msgs.action import RunEpisode

    goal = RunEpisode.Goal(params=data.draw(designs()), settings=data.draw(run_settings()))
    handle = _answered(fuzz, fuzz["c"]["episode"].send_goal_async(goal), "run_episode goal")
    fuzz["count"]["run_episode"] += 1
    if not handle.accepted:
        fuzz["refused"]["run_episode"] += 1
        return
    result = _answered(fuzz, handle.get_result_async(), "run_episode result").result
    if not result.success:
        fuzz["refused"]["run_episode"] += 1
        assert result.reason.strip(), "an aborted episode without a reason"


@settings(FUZZ, max_examples=EXAMPLES)
@given(params=designs())
def test_random_designs_are_refused_or_taken_and_a_refusal_changes_nothing(fuzz: Any, params: Any) -> None:
    from hp_msgs.srv import SetSuspensionParams

    before = _design(fuzz)
    reply = _answered(fuzz, fuzz["c"]["set"].call_async(SetSuspensionParams.Request(params=params)), "set_suspension_params")
    fuzz["count"]["set_suspension_params"] += 1
    if not reply.success:
        fuzz["refused"]["set_suspension_params"] += 1
        assert reply.reason.strip()
        assert _design(fuzz) == before, "a refused design changed the state"
    else:
        assert all(math.isfinite(v) and v > 0 for v in _design(fuzz))


@settings(FUZZ, max_examples=EXAMPLES)
@given(data=st.data())
def test_random_parameter_changes_are_answered_and_a_refusal_changes_nothing(fuzz: Any, data: Any) -> None:
    from rcl_interfaces.msg import Parameter
    from rcl_interfaces.srv import SetParameters

    target = data.draw(st.sampled_from(["simulator", "road"]))
    name = data.draw(st.one_of(st.sampled_from(fuzz["names"][target]), JUNK))
    value = data.draw(_parameter_values())
    before = _parameters(fuzz, target)
    reply = _answered(fuzz, fuzz["c"][f"{target}.set_params"].call_async(
        SetParameters.Request(parameters=[Parameter(name=name, value=value)])), "set_parameters")
    fuzz["count"][f"{target} set_parameters"] += 1
    result = reply.results[0]
    if not result.successful:
        fuzz["refused"][f"{target} set_parameters"] += 1
        assert result.reason.strip(), (name, value)
        assert _parameters(fuzz, target) == before, f"a refused change of {name} changed the parameters"


@pytest.mark.slow(seconds=6)
@settings(FUZZ, max_examples=EXAMPLES)
@given(data=st.data())
def test_random_road_samples_never_kill_the_simulator(fuzz: Any, data: Any) -> None:
    from hp_msgs.msg import RoadExcitation

    n = data.draw(st.integers(1, 30))
    start = data.draw(st.sampled_from([0, 0, 1, 5, 2**63]))
    period = data.draw(STEP)
    for k in range(n):
        msg = RoadExcitation(sample_index=data.draw(st.sampled_from([start + k, start + k, 0, 2**64 - 1])),
                             sample_period_s=period, speed_m_s=data.draw(ANY_FLOAT))
        msg.elevation_m = [data.draw(st.one_of(ANY_FLOAT, st.floats(-0.05, 0.05))) for _ in range(4)]
        msg.elevation_rate_m_s = [data.draw(ANY_FLOAT) for _ in range(4)]
        fuzz["c"]["road_pub"].publish(msg)
    fuzz["count"]["road samples"] += n
    fuzz["twin"].settle()  # the simulator's road callbacks ran (one that raised fails here) ...
    _design(fuzz)  # ... and it still answers


def test_after_the_fuzzing_a_normal_batch_equals_the_library(fuzz: Any) -> None:
    from hp_msgs.msg import RunSettings, StrutParams, SuspensionParams
    from hp_msgs.srv import EvaluateBatch, SetSuspensionParams
    from hp_sim.config import RoadConfig, RunConfig, SuspensionDesign, TwinConfig
    from hp_sim.scoring import Scorer

    base = SuspensionParams(front=StrutParams(charge_pressure_pa=5e6, gas_volume_m3=4.5e-3, orifice_diameter_m=5e-3),
                            rear=StrutParams(charge_pressure_pa=5e6, gas_volume_m3=4.5e-3, orifice_diameter_m=5e-3))
    assert _answered(fuzz, fuzz["c"]["set"].call_async(SetSuspensionParams.Request(params=base)), "reset").success
    design = SuspensionParams(front=StrutParams(charge_pressure_pa=6.5e6, gas_volume_m3=3e-3, orifice_diameter_m=3.5e-3),
                              rear=StrutParams(charge_pressure_pa=6e6, gas_volume_m3=2.6e-3, orifice_diameter_m=4e-3))
    settings_msg = RunSettings(duration_s=3.0, warmup_s=1.0, step_s=1e-3, speed_m_s=20.0, road_class="C", road_seed=3)
    reply = _answered(fuzz, fuzz["c"]["batch"].call_async(EvaluateBatch.Request(designs=[design], settings=settings_msg)),
                      "the normal batch")
    assert reply.success, reply.reason
    config = TwinConfig(run=RunConfig(duration_s=3.0, warmup_s=1.0), road=RoadConfig(road_seed=3))
    x = SuspensionDesign.from_vector((6.5e6, 3e-3, 3.5e-3, 6e6, 2.6e-3, 4e-3))
    expected = Scorer().evaluate([x], config).fitness
    np.testing.assert_allclose(reply.fitness, expected, rtol=1e-12)
    total = sum(fuzz["count"].values())
    print(f"\nfuzz: {total} requests and road samples; per kind (refused): "
          + ", ".join(f"{k} {v} ({fuzz['refused'][k]})" for k, v in sorted(fuzz["count"].items())))
    assert total > 0
