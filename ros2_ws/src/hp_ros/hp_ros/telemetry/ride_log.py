"""The twin's ride telemetry in logs: ride-state and road topics as arrays, no ROS needed.

Over :class:`hp_bag.reader.BagReader` (generic) and :mod:`.ride_codec` (the one
RideState <-> telemetry-row mapping):

* :func:`read_ride_signals` turns the ride-state topic into
  :class:`hp_sim.signals.RideSignals` (all channels, in ``sample_index`` order) and reports
  missing, repeated and reordered samples; ``run=`` picks one of several successive runs
  (:func:`read_ride_runs`: several of them from one read);
* :func:`read_road_profile` turns the road topic into a :class:`hp_sim.road.RoadProfile`;
* :func:`read_run_config` reads the run-configuration record back (:mod:`.run_config`).

A log that does not hold what is asked raises :class:`hp_bag.reader.BagError` naming the
file, the topic and the problem, never a partial result.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hp_bag.cdr import decode_fixed, fixed_layout
from hp_bag.reader import BagError, BagReader
from hp_sim.config import ConfigError, VehicleParams
from hp_sim.signals import RideSignals

from .ride_codec import RIDE_STATE_TYPE, ROAD_EXCITATION_TYPE, ride_state_rows, road_sample, rows_from_fields
from .run_config import RUN_CONFIG_RECORD, RunConfigRecord, parse_run_config

if TYPE_CHECKING:  # hp_sim.road pulls in scipy: imported where a road is read
    from hp_sim.road import RoadProfile

__all__ = [
    "SampleGap",
    "RideLog",
    "count_ride_runs",
    "read_ride_signals",
    "read_ride_runs",
    "read_road_profile",
    "read_run_config",
]


@dataclass(frozen=True)
class SampleGap:
    """Samples ``first .. last`` (inclusive) of a run that are not in the log."""

    first: int
    last: int

    @property
    def count(self) -> int:
        return self.last - self.first + 1


@dataclass(frozen=True)
class RideLog:
    """The ride-state topic of a log as telemetry arrays, in ``sample_index`` order.

    ``signals``: one design, all channels (strut force absolute, as the integrator's);
    ``time_s = sample_index * step_s``. ``gaps``: missing samples (from 0 to the last
    seen); ``duplicates``: sample indices received more than once (first kept);
    ``reordered``: messages that arrived after a later sample.
    """

    topic: str
    signals: RideSignals
    sample_index: np.ndarray
    stamp_ns: np.ndarray
    log_time_ns: np.ndarray
    step_s: float
    gaps: tuple[SampleGap, ...]
    duplicates: tuple[int, ...]
    reordered: int

    @property
    def complete(self) -> bool:
        """No sample missing or repeated from 0 to the last one."""
        return not self.gaps and not self.duplicates

    def describe_problems(self) -> str:
        parts = []
        if self.gaps:
            missing = sum(g.count for g in self.gaps)
            first = self.gaps[0]
            parts.append(f"{missing} samples missing in {len(self.gaps)} gaps (first: {first.first}..{first.last})")
        if self.duplicates:
            parts.append(f"{len(self.duplicates)} samples repeated (first: {self.duplicates[0]})")
        if self.reordered:
            parts.append(f"{self.reordered} samples out of order")
        return "; ".join(parts) or "complete"


def _source(source: BagReader | str | os.PathLike[str]) -> tuple[BagReader, bool]:
    if isinstance(source, BagReader):
        return source, False
    return BagReader(source), True


def read_run_config(source: BagReader | str | os.PathLike[str]) -> RunConfigRecord:
    """The run configuration stored in a log (BagError when absent or malformed)."""
    reader, own = _source(source)
    try:
        record = reader.metadata.get(RUN_CONFIG_RECORD)
        if record is None:
            raise BagError(f"{reader.path}: no '{RUN_CONFIG_RECORD}' metadata record (the run configuration was not recorded)")
        try:
            return parse_run_config(record)
        except ConfigError as exc:
            raise BagError(f"{reader.path}: {exc}") from None
    finally:
        if own:
            reader.close()


def read_ride_signals(
    source: BagReader | str | os.PathLike[str],
    topic: str | None = None,
    *,
    vehicle: VehicleParams | None = None,
    step_s: float | None = None,
    run: int | None = None,
) -> RideLog:
    """The ride-state topic as :class:`RideLog`.

    ``topic``: default the one ``hp_msgs/msg/RideState`` topic of the log. ``vehicle``
    (static strut loads, to restore the absolute strut force) and ``step_s`` (sample
    period) default to the log's run configuration; BagError if neither is available.
    ``run``: when the topic holds several runs one after the other (each starting again
    at sample 0, e.g. successive episodes), read only run ``run`` (negative counts from the
    end; see :func:`count_ride_runs`); None reads the whole topic as one run.
    """
    return read_ride_runs(source, None if run is None else (run,), topic, vehicle=vehicle, step_s=step_s)[0]


def read_ride_runs(
    source: BagReader | str | os.PathLike[str],
    runs: Sequence[int] | None,
    topic: str | None = None,
    *,
    vehicle: VehicleParams | None = None,
    step_s: float | None = None,
) -> list[RideLog]:
    """Several runs of the ride-state topic from one read of the log, one :class:`RideLog`
    each, in the order of ``runs`` (indices as ``run`` of :func:`read_ride_signals`; None:
    the whole topic as one run)."""
    reader, own = _source(source)
    try:
        name = reader.single_topic(RIDE_STATE_TYPE, topic)
        if vehicle is None or step_s is None:
            try:
                cfg = read_run_config(reader).require(*(["vehicle"] if vehicle is None else []), *(["run"] if step_s is None else []))
            except (BagError, ConfigError) as exc:
                raise BagError(f"{exc}; pass vehicle= and step_s= to read the ride state without it") from None
            vehicle = vehicle or cfg.vehicle
            step_s = step_s if step_s is not None else cfg.run.step_s
        if not (isinstance(step_s, (int, float)) and step_s > 0):
            raise BagError(f"step_s = {step_s!r}: expected a sample period > 0 s")
        raw = list(reader.messages([name]))
        if not raw:
            raise BagError(f"{reader.path}: topic {name!r} has no messages")
        index, stamps, rows, log_times = _decode(reader, name, raw, vehicle)
        bounds = [(0, index.size)]
        if runs is not None:
            split = _run_bounds(index)
            for run in runs:
                if not -len(split) <= run < len(split):
                    raise BagError(f"{reader.path}: topic {name!r} holds {len(split)} runs; run = {run} is out of range")
            bounds = [split[run] for run in runs]
    finally:
        if own:
            reader.close()
    return [_ride_log(name, index[a:b], stamps[a:b], rows[a:b], log_times[a:b], float(step_s)) for a, b in bounds]


def _decode(reader: BagReader, name: str, raw: list, vehicle: VehicleParams
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(sample_index, stamp_ns, telemetry rows, log_time_ns) of ride-state messages, in log order."""
    log_times = np.array([m.log_time_ns for m in raw], dtype=np.int64)
    layout = fixed_layout(reader.topics[name].schema_text)
    columns = decode_fixed([m.data for m in raw], layout) if layout is not None else None
    try:
        if columns is not None:  # fast path: one numpy view per frame_id length
            index = columns["sample_index"].astype(np.uint64)
            stamps = columns["header.stamp_ns"]
            rows = rows_from_fields(columns, vehicle.static_strut_load_n())
        else:
            decode = reader.decoder(name)
            decoded = (decode(m.data) for m in raw)
            index, stamps, rows = ride_state_rows(decoded, vehicle.static_strut_load_n())
    except (ValueError, TypeError, AttributeError, KeyError) as exc:
        raise BagError(f"{reader.path}: topic {name!r}: {exc}") from None
    return index, stamps, rows, log_times


def _ride_log(name: str, index: np.ndarray, stamps: np.ndarray, rows: np.ndarray, log_times: np.ndarray,
              step_s: float) -> RideLog:
    """One run's samples (in log order) as a RideLog: sorted, repeats dropped, gaps found."""
    reordered = int(np.count_nonzero(index[1:] < np.maximum.accumulate(index)[:-1])) if index.size > 1 else 0
    order = np.argsort(index, kind="stable")
    index, stamps, rows, log_times = index[order], stamps[order], rows[order], log_times[order]
    repeated = np.flatnonzero(index[1:] == index[:-1]) + 1
    duplicates = tuple(int(i) for i in np.unique(index[repeated]))
    keep = np.ones(index.size, dtype=bool)
    keep[repeated] = False
    index, stamps, rows, log_times = index[keep], stamps[keep], rows[keep], log_times[keep]
    gaps = []
    if index[0] > 0:
        gaps.append(SampleGap(0, int(index[0]) - 1))
    jumps = np.flatnonzero(np.diff(index) > 1)
    gaps.extend(SampleGap(int(index[j]) + 1, int(index[j + 1]) - 1) for j in jumps)
    signals = RideSignals(index.astype(float) * step_s, rows[np.newaxis])
    return RideLog(name, signals, index, stamps, log_times, step_s, tuple(gaps), duplicates, reordered)


def _run_bounds(index: np.ndarray) -> list[tuple[int, int]]:
    """(start, end) positions of the successive runs of a ride-state topic in log order: a run
    starts wherever sample_index falls back to 0."""
    starts = [0] + [int(k) for k in np.flatnonzero((index[1:] == 0) & (index[:-1] != 0)) + 1]
    return list(zip(starts, starts[1:] + [index.size]))


def _sample_index(reader: BagReader, name: str, raw: list) -> np.ndarray:
    """The sample_index of each ride-state message, in log order (the other fields not converted)."""
    layout = fixed_layout(reader.topics[name].schema_text)
    columns = decode_fixed([m.data for m in raw], layout) if layout is not None else None
    if columns is not None:
        return columns["sample_index"].astype(np.int64)
    decode = reader.decoder(name)
    return np.array([int(decode(m.data).sample_index) for m in raw], dtype=np.int64)


def count_ride_runs(source: BagReader | str | os.PathLike[str], topic: str | None = None) -> int:
    """How many runs (each starting at sample 0) the ride-state topic holds, in log order."""
    reader, own = _source(source)
    try:
        name = reader.single_topic(RIDE_STATE_TYPE, topic)
        raw = list(reader.messages([name]))
        return len(_run_bounds(_sample_index(reader, name, raw))) if raw else 0
    finally:
        if own:
            reader.close()


def read_road_profile(source: BagReader | str | os.PathLike[str], topic: str | None = None) -> RoadProfile:
    """The road topic (``hp_msgs/msg/RoadExcitation``) as a RoadProfile on its sample grid.

    Samples must run 0, 1, 2, ... without a gap or a repeat (in any arrival order) and share
    one sample period; otherwise BagError names the problem.
    """
    reader, own = _source(source)
    try:
        name = reader.single_topic(ROAD_EXCITATION_TYPE, topic)
        samples = []
        for msg, obj in reader.decoded_messages([name]):
            try:
                samples.append(road_sample(obj))
            except (ValueError, TypeError, AttributeError) as exc:
                raise BagError(f"{reader.path}: topic {name!r} at log time {msg.log_time_ns} ns: {exc}") from None
    finally:
        if own:
            reader.close()
    if not samples:
        raise BagError(f"{reader.path}: road topic {name!r} has no messages")
    samples.sort(key=lambda s: s[0])
    index = np.array([s[0] for s in samples])
    periods = {s[1] for s in samples}
    if len(periods) != 1:
        raise BagError(f"{reader.path}: road topic {name!r} changes sample_period_s ({sorted(periods)[:4]} ...)")
    expected = np.arange(index.size)
    if not np.array_equal(index, expected):
        k = int(np.flatnonzero(index != expected)[0])
        raise BagError(
            f"{reader.path}: road topic {name!r} is not a complete sample sequence: "
            f"position {k} holds sample {int(index[k])} (missing or repeated samples)"
        )
    period = periods.pop()
    from hp_sim.road import RoadProfile

    return RoadProfile(index * period, np.stack([s[2] for s in samples]))
