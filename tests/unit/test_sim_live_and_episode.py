"""The live run state machine and the episode chunk generator (no ROS): both give exactly what
one long simulate() call gives, and the live run reports what happened to its stream."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hp_sim.config import RunConfig, StrutDesign, StrutGeometry, SuspensionDesign, TwinConfig
from hp_sim.episode import Episode
from hp_sim.integrator import simulate
from hp_sim.live import LiveTwin
from hp_sim.metrics import evaluate_designs, objective
from hp_sim.road import iso8608_road
from hp_sim.scoring import Scorer
from hp_sim.status import ERROR, OK, WARN

CFG = TwinConfig(run=RunConfig(duration_s=2.0, warmup_s=0.5))
DESIGN = SuspensionDesign(StrutDesign(7e6, 2.85e-3, 3e-3), StrutDesign(7.2e6, 2.31e-3, 3.69e-3))


@pytest.fixture(scope="module")
def road():
    return iso8608_road(CFG.road, CFG.vehicle, CFG.run)


def _live(**kwargs) -> LiveTwin:
    return LiveTwin(CFG, DESIGN, Scorer(), **kwargs)


def _stream(live: LiveTwin, z: np.ndarray, step: float = CFG.run.step_s) -> list:
    return [live.feed(k, step, z[k]) for k in range(z.shape[0])]


def test_a_live_stream_gives_the_simulated_rows_and_the_episode_score_bit_for_bit(road) -> None:
    live = _live(decimation=7)
    steps = _stream(live, road.elevation_m)
    full = simulate(DESIGN, road.elevation_m, CFG.vehicle, CFG.strut, CFG.run, full=True)
    samples = [s.sample for s in steps if s.sample is not None]
    assert [s.sample_index for s in samples] == list(range(CFG.run.n_steps))
    np.testing.assert_array_equal(np.array([s.row for s in samples]), full.data[0])
    assert [s.sample_index for s in samples if s.publish] == list(range(0, CFG.run.n_steps, 7))
    assert [s.stamp_ns for s in samples[:3]] == [0, 1_000_000, 2_000_000]
    scores = [s.score for s in steps if s.score is not None]
    assert len(scores) == 1 and steps[-1].score is scores[0]  # scored on the last sample of the window
    metrics = evaluate_designs([DESIGN, SuspensionDesign()], road.elevation_m, CFG.vehicle, CFG.strut, CFG.run)
    for field in dataclasses.fields(metrics):
        np.testing.assert_array_equal(getattr(scores[0].metrics, field.name), getattr(metrics, field.name)[:1])
    assert scores[0].objective == objective(metrics.select([0]), metrics.select([1]))[0]


def test_a_lost_sample_stops_the_run_is_counted_and_the_next_stream_starts_afresh(road) -> None:
    live = _live()
    z = road.elevation_m
    _stream(live, z[:10])
    step = live.feed(12, CFG.run.step_s, z[12])  # 10 and 11 lost
    assert step.event is not None and step.event[0] == ERROR and "expected 10" in step.event[1]
    assert not live.running and live.total_lost == 1
    assert live.feed(13, CFG.run.step_s, z[13]).sample is None  # waiting for a new stream
    statuses = {s.name.removeprefix("hp_twin/twin/simulator/"): s for s in live.statuses("hp_twin/twin/simulator", 1.0)}
    assert statuses["live_run"].level == ERROR and statuses["live_run"].values["lost_or_reordered_total"] == 1
    assert live.statuses("/sim", 1.0)[0].values["lost_or_reordered_in_period"] == 0  # period counters reset
    restart = _stream(live, z)  # a new stream from sample 0: its clock continues after the old one
    first = next(s.sample for s in restart if s.sample is not None)
    assert first.sample_index == 0 and first.stamp_ns == 9 * 1_000_000
    assert restart[-1].score is not None


def test_bad_streams_are_refused_with_the_reason_and_the_twin_keeps_going(road) -> None:
    live = _live()
    bad = live.feed(0, 7e-4, road.elevation_m[0])  # 2 s is no whole number of 0.7 ms steps
    assert bad.event is not None and "cannot run this stream" in bad.event[1] and "duration_s" in bad.event[1]
    assert not live.running
    nan = road.elevation_m[:5].copy()
    nan[3, 2] = np.nan
    steps = _stream(live, nan)
    assert steps[3].event is not None and steps[3].event[0] == ERROR and "non-finite" in steps[3].event[1]
    live_run = live.statuses("/sim", 1.0)[0]  # the stopped stream is an ERROR on the diagnostics
    assert live_run.level == ERROR and "sample 3 has a non-finite elevation" in live_run.message
    refused = live.feed(0, CFG.run.step_s, np.array([np.nan, 0, 0, 0])).event
    assert refused is not None and refused[0] == ERROR
    assert live.statuses("/sim", 1.0)[0].level == ERROR  # latched until a stream starts
    assert _stream(live, road.elevation_m)[-1].score is not None  # a good stream still runs
    assert live.statuses("/sim", 1.0)[0].level == OK


def test_an_event_overtaken_by_a_new_stream_before_the_next_report_is_still_reported(road) -> None:
    """A refused stream start followed at once by a good stream: the status says "running"
    again by the next report, yet that report is an ERROR naming the refusal, and counts it."""
    live = _live()
    assert live.statuses("/sim", 1.0)[0].values["errors_total"] == 0
    live.feed(0, CFG.run.step_s, np.array([np.nan, 0, 0, 0]))
    live.feed(0, CFG.run.step_s, road.elevation_m[0])  # a new stream within the same period
    report = live.statuses("/sim", 1.0)[0]
    assert report.message.startswith("running")
    assert report.level == ERROR and report.values["errors_in_period"] == 1 and report.values["errors_total"] == 1
    assert report.values["last_event"].startswith("ERROR: cannot run this stream") and "finite elevations" in report.values["last_event"]
    quiet = live.statuses("/sim", 1.0)[0]  # the next period had no event: OK, the total and the last event kept
    assert quiet.level == OK and quiet.values["errors_in_period"] == 0 and quiet.values["errors_total"] == 1
    assert quiet.values["last_event"] == report.values["last_event"]
    live.feed(0, CFG.run.step_s, road.elevation_m[0])  # a stream replaced before it was scored: a warning
    warned = live.statuses("/sim", 1.0)[0]
    assert warned.level == WARN and warned.values["warnings_total"] == 1 and "unfinished run" in warned.values["last_event"]


def test_diagnostics_name_stop_contact_topped_out_struts_and_constraints(road) -> None:
    soft = dataclasses.replace(CFG, strut=StrutGeometry(limit_travel_m=0.005))  # 5 mm: the stops are hit
    live = LiveTwin(soft, DESIGN, Scorer())
    _stream(live, road.elevation_m * 4.0)
    by_name = {s.name.removeprefix("sim/"): s for s in live.statuses("sim", 2.0)}
    assert list(by_name) == ["live_run", "bump_stops", "struts/fl", "struts/fr", "struts/rl", "struts/rr", "constraints"]
    assert by_name["bump_stops"].level == WARN
    assert sum(v for k, v in by_name["bump_stops"].values.items() if k.startswith("bump_stop_samples_stream_")) > 0
    again = next(s for s in live.statuses("sim", 1.0) if s.name.endswith("bump_stops"))  # no contact since
    assert again.level == WARN and "in this stream" in again.message  # latched over the stream
    assert sum(v for k, v in again.values.items() if k.startswith("bump_stop_samples_") and "stream" not in k) == 0
    assert {by_name[f"struts/{c}"].level for c in ("fl", "fr", "rl", "rr")} == {OK}
    assert by_name["struts/rl"].hardware_id == "strut_rl"
    assert by_name["constraints"].level == WARN and "rms_deflection" in by_name["constraints"].message
    topped = LiveTwin(CFG, SuspensionDesign(StrutDesign(1.3e7), StrutDesign()), Scorer())
    struts = {s.name: s.level for s in topped.statuses("sim", 1.0) if "/struts/" in s.name}
    assert struts == {"sim/struts/fl": ERROR, "sim/struts/fr": ERROR, "sim/struts/rl": OK, "sim/struts/rr": OK}


def test_an_episode_in_chunks_equals_one_call_and_its_metrics(road) -> None:
    episode = Episode(DESIGN, CFG, road, chunk_steps=333, full=True)
    chunks = list(episode)
    assert [c.start for c in chunks] == list(range(0, CFG.run.n_steps, 333))
    assert chunks[-1].done == CFG.run.n_steps == episode.done
    full = simulate(DESIGN, road.elevation_m, CFG.vehicle, CFG.strut, CFG.run, full=True)
    np.testing.assert_array_equal(np.concatenate([c.rows for c in chunks]), full.data[0])
    m = evaluate_designs(DESIGN, road.elevation_m, CFG.vehicle, CFG.strut, CFG.run)
    np.testing.assert_array_equal(episode.metrics().accel_cg_rms_m_s2, m.accel_cg_rms_m_s2)
    with pytest.raises(ValueError, match="incomplete"):
        Episode(DESIGN, CFG, road, chunk_steps=10).metrics()
    with pytest.raises(ValueError, match="road shape"):
        Episode(DESIGN, dataclasses.replace(CFG, run=RunConfig(duration_s=3.0, warmup_s=0.5)), road, 10)
