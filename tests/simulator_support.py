"""Helpers of the harness tests of the simulator and road nodes (tests/harness/test_simulator_*.py):
requests to a simulator in the harness (services, the episode action, in-process parameter
changes), the messages they take, and comparisons with the library.

Every wait is in sim seconds of the harness's test clock (:class:`twin_harness.TwinHarness`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

#: Bound of a wait for a service, an answer or a stream [s of sim time].
SIM_WAIT_S = 30.0
#: How long a goal may go unanswered before it is sent again [s of sim time]
#: (:func:`hp_ros.actions.send_goal`; in one process an answer comes within a step).
GOAL_ANSWER_S = 5.0
STRUT_FIELDS = ("charge_pressure_pa", "gas_volume_m3", "orifice_diameter_m")


def settings(duration_s: float, warmup_s: float, **changes: Any) -> Any:
    """RunSettings of a class C road at 20 m/s, 1 ms steps, with ``changes``."""
    from hp_msgs.msg import RunSettings

    s = RunSettings(duration_s=duration_s, warmup_s=warmup_s, step_s=1.0e-3, speed_m_s=20.0, road_class="C")
    for k, v in changes.items():
        setattr(s, k, v)
    return s


def axle_design(pa: float, va: float, dd: float) -> Any:
    """SuspensionParams with the same strut on both axles."""
    from hp_msgs.msg import StrutParams, SuspensionParams

    strut = StrutParams(charge_pressure_pa=pa, gas_volume_m3=va, orifice_diameter_m=dd)
    return SuspensionParams(front=strut, rear=strut)


def design_msg(x: Any) -> Any:
    """SuspensionParams of a six-value axle vector (SuspensionDesign.VECTOR_NAMES)."""
    from hp_ros.convert import design_to_msg
    from hp_sim.config import SuspensionDesign

    return design_to_msg(SuspensionDesign.from_vector(x))


def vector(msg: Any) -> tuple[float, ...]:
    """The six axle values of a SuspensionParams."""
    return tuple(getattr(getattr(msg, a), f) for a in ("front", "rear") for f in STRUT_FIELDS)


def corners(msg: Any) -> list[tuple[float, float, float]]:
    """The four corners' struts of a SuspensionParams."""
    return [(s.charge_pressure_pa, s.gas_volume_m3, s.orifice_diameter_m) for s in (msg.fl, msg.fr, msg.rl, msg.rr)]


def assert_same_metrics(a: Any, b: Any, rel: float = 1e-9) -> None:
    """Two RunMetrics agree: every metric, the objective, the samples scored, the constraints."""
    from hp_ros.convert import METRIC_FIELDS

    for name in (*METRIC_FIELDS, "objective"):
        x, y = np.atleast_1d(getattr(a, name)), np.atleast_1d(getattr(b, name))
        np.testing.assert_allclose(x, y, rtol=rel, atol=0.0, err_msg=name)
    assert a.samples_scored == b.samples_scored
    assert a.feasible == b.feasible
    assert [(c.name, c.satisfied) for c in a.constraints] == [(c.name, c.satisfied) for c in b.constraints]


def stamp_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def statuses(arrays: list[Any], name: str) -> list[Any]:
    """Every DiagnosticStatus called ``name`` in the DiagnosticArrays ``arrays``, in order."""
    return [st for a in arrays for st in a.status if st.name == name]


def values(status: Any) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


# ----------------------------------------------------------------------------- requests


def done_within(twin: Any, future: Any, sim_s: float) -> bool:
    """Step the test clock until ``future`` is done or ``sim_s`` passed; whether it is done."""
    end = twin.now_s + sim_s
    twin.settle()
    while not future.done() and twin.now_s < end:
        twin.step(0.01)
    return bool(future.done())


class Clients:
    """The simulator's and the road node's services and the episode action of namespace
    ``ns``, as clients of the test node ``node``."""

    def __init__(self, twin: Any, node: Any, ns: str) -> None:
        from rclpy.action import ActionClient
        from std_srvs.srv import Trigger

        from hp_msgs.action import RunEpisode
        from hp_msgs.srv import EvaluateBatch, GetSuspensionParams, SetSuspensionParams

        self.twin, self.ns = twin, ns
        self.set = node.create_client(SetSuspensionParams, f"{ns}/set_suspension_params")
        self.get = node.create_client(GetSuspensionParams, f"{ns}/get_suspension_params")
        self.batch_client = node.create_client(EvaluateBatch, f"{ns}/evaluate_batch")
        self.restart = node.create_client(Trigger, f"{ns}/road/restart")
        self.episode_client: Any = ActionClient(node, RunEpisode, f"{ns}/run_episode")

    def call(self, client: Any, request: Any, what: str) -> Any:
        """The answer of a service to ``request`` (waits, in sim time, for the service first)."""
        self.twin.until(client.service_is_ready, SIM_WAIT_S, f"the service {client.srv_name}")
        return self.twin.wait_future(client.call_async(request), SIM_WAIT_S, what)

    def design(self) -> Any:
        """The design in effect (get_suspension_params)."""
        from hp_msgs.srv import GetSuspensionParams

        return self.call(self.get, GetSuspensionParams.Request(), "get_suspension_params").params

    def put(self, params: Any) -> Any:
        """The answer of set_suspension_params to ``params``."""
        from hp_msgs.srv import SetSuspensionParams

        return self.call(self.set, SetSuspensionParams.Request(params=params), "set_suspension_params")

    def batch(self, designs: list[Any], run: Any) -> Any:
        """The answer of evaluate_batch."""
        from hp_msgs.srv import EvaluateBatch

        return self.call(self.batch_client, EvaluateBatch.Request(designs=designs, settings=run), "evaluate_batch")

    def send_goal(self, params: Any, run: Any, feedback: Callable[[Any], None] | None = None) -> Any:
        """The goal handle of a RunEpisode goal (sent again while unanswered:
        :func:`hp_ros.actions.send_goal`)."""
        from hp_msgs.action import RunEpisode
        from hp_ros.actions import send_goal

        self.twin.until(self.episode_client.server_is_ready, SIM_WAIT_S, f"the action {self.ns}/run_episode")
        try:
            return send_goal(self.episode_client, RunEpisode.Goal(params=params, settings=run), f"{self.ns}/run_episode",
                             lambda future, t: done_within(self.twin, future, t), answer_within_s=GOAL_ANSWER_S,
                             feedback_callback=feedback, log=print)
        except TimeoutError as err:
            pytest.fail(str(err))

    def episode(self, params: Any, run: Any, feedback: list[Any] | None = None) -> tuple[Any, int]:
        """The result of an episode and its goal status; ``feedback`` collects its feedback."""
        handle = self.send_goal(params, run, None if feedback is None else (lambda m: feedback.append(m.feedback)))
        assert handle.accepted
        answer = self.twin.wait_future(handle.get_result_async(), SIM_WAIT_S, "the episode's result")
        return answer.result, answer.status


def set_parameter(node: Any, name: str, value: Any) -> Any:
    """The verdict (SetParametersResult) of setting one parameter of ``node`` in-process (its
    on-set callbacks run, as for ``ros2 param set``)."""
    from rclpy.parameter import Parameter

    return node.set_parameters([Parameter(name, value=value)])[0]


def the_library_fitness(x: tuple[float, ...], duration_s: float, warmup_s: float, road_seed: int) -> Any:
    """The library's assessment of the axle design ``x`` on the class C road ``road_seed``."""
    from hp_sim.config import RoadConfig, RunConfig, SuspensionDesign, TwinConfig
    from hp_sim.scoring import Scorer

    config = TwinConfig(run=RunConfig(duration_s=duration_s, warmup_s=warmup_s), road=RoadConfig(road_seed=road_seed))
    return Scorer().evaluate([SuspensionDesign.from_vector(x)], config)


def road_samples(n: int, period_s: float = 1.0e-3) -> list[Any]:
    """``n`` RoadExcitation samples of a smooth, distinct road per wheel (1 cm amplitude), from sample 0."""
    from hp_msgs.msg import RoadExcitation
    from hp_ros.telemetry.ride_codec import fill_road_excitation

    z = 0.01 * np.sin(np.arange(n)[:, None] * 0.05 + np.arange(4)[None, :])
    return [fill_road_excitation(RoadExcitation(), z[k], np.zeros(4), sample_index=k, stamp_ns=int(round(k * period_s * 1e9)),
                                 sample_period_s=period_s, speed_m_s=20.0) for k in range(n)]
