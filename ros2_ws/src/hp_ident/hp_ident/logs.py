"""Vehicle logs in: a rosbag2 directory, a bare ``.mcap`` file, or the CSV form.

Every signal of a :class:`~hp_ident.telemetry_map.TelemetryMap` becomes a :class:`RawSeries`
(stamps from ``header.stamp`` in s, values in SI) as recorded: no sorting, no dropping, so that
:mod:`hp_ident.align` can count what is wrong. A missing topic, a topic of another type, a
field the type does not have, a message that does not decode or a damaged file is a
:class:`LogError` naming the topic (and the message's log time).

The map's relative topic names (the default convention's are) match a log's topics under one
namespace: ``truck/imu`` is ``/truck/imu`` in a log of a truck at the root and
``/truck_01/truck/imu`` in one recorded in ``/truck_01``; the namespace that holds every
relative topic of the map is taken (``namespace`` names one instead, and must when several
do: a fleet's bag). Absolute names are looked up as they are.

CSV form (one row per sample, header line first, ``#`` comments): :data:`CSV_COLUMNS`, and
optionally the gas temperatures :data:`CSV_OPTIONAL_COLUMNS` (degrees Celsius); an empty field
or ``nan`` is a missing sample. A file without data rows, or with stamps too far apart for a
truck's telemetry (:data:`MIN_RATE_HZ`; a ``time_s`` in milliseconds), is refused.

Signals of the map that a log may lack (:data:`~hp_ident.telemetry_map.OPTIONAL_KINDS`: the
gas temperatures) are left out of what :func:`read_log` returns when their topic or column is
not in the log (or holds no sample); the identification says what it then assumed.

CAN logs (:mod:`hp_ident.can_logs`: ``.blf``, ``.asc``, ``.log`` candump, ``.mf4``, and bags
with ``can_msgs/msg/Frame`` topics) are decoded through a DBC (:mod:`hp_ident.can_decode`) with a
map's CAN entries (default: the project's strut ECU, ``maps/can_strut_ecu.yaml``); a signal's
stamps are its frames' receive times. :func:`read_log_report` also returns what the bus had
wrong; an error among it is a LogError.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from hp_bag.reader import BagError, BagReader
from hp_sim.config import CORNER_KEYS, ConfigError
from hp_sim.csvtable import read_csv_table

from .can_decode import BusIssue, CanDecoder, load_dbc
from .sensor_cdr import FAST_TYPES, CdrError, decode_columns
from .telemetry_map import CAN_DEFAULT_MAP, SignalSpec, TelemetryMap, check_namespace

__all__ = ["LogError", "RawSeries", "read_log", "read_log_report", "can_decoder", "CSV_COLUMNS", "CSV_OPTIONAL_COLUMNS",
           "csv_column", "field_value", "signal_columns", "resolve_topics", "MIN_RATE_HZ", "slow_log_error"]

#: A truck's telemetry is sampled at least this often [Hz]; a log whose samples lie further
#: apart is not one the methods can use (or its time column is in another unit).
MIN_RATE_HZ = 10.0


class LogError(ValueError):
    """A log that cannot be used: the message names the file or topic, the time and the value."""


@dataclass(frozen=True)
class RawSeries:
    """One signal as recorded: ``time_s`` (header stamps, s) and ``value`` (SI), same length."""

    spec: SignalSpec
    time_s: np.ndarray
    value: np.ndarray

    @property
    def where(self) -> str:
        return self.spec.topic if not self.spec.key else f"{self.spec.topic} ({self.spec.field}[{self.spec.key}])"


def csv_column(kind: str, corner: str | None) -> str:
    """The CSV form's column of a signal."""
    if kind == "pressure":
        return f"p_{corner}_pa"
    if kind == "stroke":
        return f"y_{corner}_m"
    if kind == "temperature":
        return f"temp_{corner}_c"
    return {"accel_z": "imu_az_m_s2", "roll_rate": "imu_wx_rad_s", "pitch_rate": "imu_wy_rad_s"}[kind]


#: The CSV form's columns.
CSV_COLUMNS = ("time_s", *(f"p_{c}_pa" for c in CORNER_KEYS), *(f"y_{c}_m" for c in CORNER_KEYS),
               "imu_az_m_s2", "imu_wx_rad_s", "imu_wy_rad_s")
#: The CSV form's optional columns: the gas temperatures [degrees Celsius].
CSV_OPTIONAL_COLUMNS = tuple(f"temp_{c}_c" for c in CORNER_KEYS)


def read_log(path: str | os.PathLike[str], telemetry: TelemetryMap | None = None,
             namespace: str | None = None, dbc: Sequence[str] = ()) -> dict[str, RawSeries]:
    """Every mapped signal of the log at ``path`` (bag directory, ``.mcap`` file, ``.csv`` or
    a CAN log with ``dbc``); ``namespace``: where the map's relative topics are (default:
    found in the log)."""
    return read_log_report(path, telemetry, namespace, dbc)[0]


def can_decoder(telemetry: TelemetryMap | None, dbc: Sequence[str] = ()) -> CanDecoder:
    """The decoder of a CAN log: ``telemetry`` if it has CAN entries, else the project's strut
    ECU map; the DBC files ``dbc``, else the map's. ConfigError when a signal the
    identification needs has no CAN entry."""
    if telemetry is None or not telemetry.is_can:
        telemetry = TelemetryMap.load(CAN_DEFAULT_MAP)
    files = list(dbc) or list(telemetry.dbc)
    missing = [sid for sid, spec in telemetry.specs.items() if not spec.is_can and spec.kind != "temperature"]
    if missing:
        raise ConfigError(f"{telemetry.source}: {missing[0]}", "no can entry",
                          "a CAN entry for every signal (a CAN log carries them all)"
                          + (f"; also without one: {', '.join(missing[1:])}" if missing[1:] else ""))
    return CanDecoder(load_dbc(files), telemetry)


def read_log_report(path: str | os.PathLike[str], telemetry: TelemetryMap | None = None, namespace: str | None = None,
                    dbc: Sequence[str] = ()) -> tuple[dict[str, RawSeries], list[BusIssue]]:
    """:func:`read_log`, and what a CAN bus had wrong (warnings; [] for other logs)."""
    p = Path(path)
    from .can_logs import is_can_log

    if is_can_log(p) or dbc or (telemetry is not None and telemetry.is_can):
        if not p.exists():
            raise LogError(f"{p}: no such log")
        return _read_can(p, can_decoder(telemetry, dbc))
    telemetry = telemetry or TelemetryMap.default()
    if namespace is not None:
        try:
            check_namespace("--namespace", namespace)
        except ConfigError as exc:
            raise LogError(str(exc)) from None
    p = Path(path)
    if not p.exists():
        raise LogError(f"{p}: no such log (a rosbag2 directory, an .mcap file or a .csv file)")
    if p.is_file() and p.suffix.lower() == ".csv":
        return _read_csv(p, telemetry), []
    try:
        with BagReader(p) as bag:
            return _read_bag(bag, telemetry, namespace), []
    except BagError as exc:
        raise LogError(str(exc)) from None


def _frames_of(path: Path) -> Any:
    """The frames of a CAN log file, or of a bag's can_msgs/msg/Frame topics, in chunks."""
    from .can_logs import FRAME_TYPE, decode_frame_cdr, is_can_log, iter_frames

    if is_can_log(path):
        yield from iter_frames(path)
        return
    try:
        with BagReader(path) as bag:
            topics = bag.topics_of_type(FRAME_TYPE)
            if not topics:
                raise LogError(f"{path}: no {FRAME_TYPE} topic for the DBC to decode (recorded: "
                               f"{', '.join(f'{t} ({i.type_name})' for t, i in sorted(bag.topics.items())) or 'none'})")
            pending: list[bytes] = []
            for msg in bag.messages(topics):
                pending.append(msg.data)
                if len(pending) >= 200_000:
                    yield _frame_batch(path, pending, decode_frame_cdr)
                    pending = []
            if pending:
                yield _frame_batch(path, pending, decode_frame_cdr)
    except BagError as exc:
        raise LogError(str(exc)) from None


def _frame_batch(path: Path, datas: list[bytes], decode: Callable[[list[bytes]], Any]) -> Any:
    try:
        return decode(datas)[1]
    except ValueError as exc:
        raise LogError(f"{path}: can_msgs/msg/Frame: {exc}") from None


def _read_can(path: Path, decoder: CanDecoder) -> tuple[dict[str, RawSeries], list[BusIssue]]:
    parts: dict[str, tuple[list[np.ndarray], list[np.ndarray]]] = {}
    try:
        for batch in _frames_of(path):
            for sid, (t, v) in decoder.decode(batch).items():
                acc = parts.setdefault(sid, ([], []))
                acc[0].append(t)
                acc[1].append(v)
    except LogError:
        raise
    except Exception as exc:
        if not _damage(exc):
            raise
        raise LogError(f"{path}: not a readable CAN log ({type(exc).__name__}: {exc})") from None
    report = decoder.report
    issues = report.issues()
    errors = [i for i in issues if i.severity == "error"]
    origin = report.first_time_s
    if errors:
        raise LogError(f"{path.name}: " + errors[0].line(origin).removeprefix("error: "))
    if not report.frames:
        raise LogError(f"{path}: no CAN frames")
    out = {}
    for sid, spec in decoder.telemetry.specs.items():
        if not spec.is_can:
            continue
        where = decoder.where[sid]
        got = parts.get(sid)
        if got is None:
            seen = ", ".join(f"0x{i:X}" for i in sorted(report.unknown_ids)[:6]) or "none"
            raise LogError(f"{path.name}: no samples of {sid} ({where}; {report.frames} frames read, identifiers "
                           f"the DBC does not know: {seen})")
        out[sid] = RawSeries(replace(spec, topic=where), np.concatenate(got[0]), np.concatenate(got[1]))
    return out, issues


def _damage(exc: Exception) -> bool:
    """Whether ``exc`` is what a damaged or foreign file makes the readers raise."""
    import struct
    import zlib

    module = type(exc).__module__.split(".")[0]
    return isinstance(exc, (OSError, ValueError, EOFError, struct.error, zlib.error)) or module in ("can", "asammdf")


def resolve_topics(telemetry: TelemetryMap, recorded: Sequence[str], namespace: str | None = None,
                   where: str = "log") -> tuple[TelemetryMap, str]:
    """(``telemetry`` with its relative topics resolved against the ``recorded`` topic names,
    the namespace taken): ``namespace`` if given; else the one namespace under which every
    relative topic was recorded; else the one holding most of them, so that the missing ones
    are named; '/' when none is. LogError when several namespaces hold them all."""
    relative = telemetry.relative_topics(required=True)
    if namespace is not None or not relative:
        return telemetry.in_namespace(namespace or "/"), namespace or "/"
    found: dict[str, set[str]] = {}  # namespace -> relative topics recorded under it
    for name in recorded:
        for rel in relative:
            if name.endswith("/" + rel):
                found.setdefault(name[: -len(rel) - 1] or "/", set()).add(rel)
    most = max((len(v) for v in found.values()), default=0)
    best = sorted(ns for ns, rels in found.items() if len(rels) == most)
    if len(best) > 1:
        held = "every one" if most == len(relative) else f"{most} of the {len(relative)}"
        raise LogError(f"{where}: the map's relative topics ({', '.join(relative)}) are recorded under "
                       f"{len(best)} namespaces, {held} in each: {', '.join(best)}; choose one with --namespace")
    ns = best[0] if best else "/"
    return telemetry.in_namespace(ns), ns


def slow_log_error(where: str, period_s: float, time_name: str | None = None) -> LogError:
    """The refusal of samples ``period_s`` apart (median), slower than :data:`MIN_RATE_HZ`;
    ``time_name``: the time column, named with a likely unit slip."""
    rate = 1.0 / period_s
    hint = (f"; is {time_name} in milliseconds?" if time_name and rate * 1e3 >= MIN_RATE_HZ else
            "; a log this slow cannot show the struts' motion")
    return LogError(f"{where}: median sample period {period_s:.4g} s ({rate:.4g} Hz): a truck's telemetry runs at "
                    f">= {MIN_RATE_HZ:g} Hz{hint}")


def _read_csv(path: Path, telemetry: TelemetryMap) -> dict[str, RawSeries]:
    try:
        table = read_csv_table(path, CSV_COLUMNS, "LOG", allow_missing=True, optional=CSV_OPTIONAL_COLUMNS)
    except ConfigError as exc:
        raise LogError(str(exc)) from None
    t = table.columns["time_s"]
    if t.size < 2:
        raise LogError(f"{path}: no data rows, only the header line" if t.size == 0 else
                       f"{path}: 1 data row (a log needs samples over at least 2 s)")
    steps = np.diff(t[np.isfinite(t)])
    period = float(np.median(steps)) if steps.size else 0.0
    if period > 1.0 / MIN_RATE_HZ:
        raise slow_log_error(f"{path.name}: time_s", period, "time_s")
    out = {}
    for sid, spec in telemetry.specs.items():
        column = csv_column(spec.kind, spec.corner)
        if spec.optional and (column not in table.columns or not np.isfinite(table.columns[column]).any()):
            continue
        csv_spec = SignalSpec(spec.kind, spec.corner, f"{path.name}:{column}", "csv", column,
                              unit="C" if spec.kind == "temperature" else None)
        values = table.columns[column] * csv_spec.factor + csv_spec.si_offset
        if spec.optional:  # a slow signal on the table's clock: its empty fields are the rows between its samples
            rows = np.isfinite(values)
            out[sid] = RawSeries(csv_spec, t[rows], values[rows])
            continue
        out[sid] = RawSeries(csv_spec, t.copy(), values)
    return out


_STEP = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?")


def _get_path(obj: Any, path: str) -> Any:
    for part in path.split("."):
        m = _STEP.fullmatch(part)
        assert m is not None  # the map checked the syntax
        obj = getattr(obj, m.group(1))
        if m.group(2) is not None:
            obj = obj[int(m.group(2))]
    return obj


def field_value(obj: Any, spec: SignalSpec) -> float:
    """The raw value of ``spec``'s field in a decoded message (NaN when a keyed array lacks the
    key); AttributeError, IndexError, TypeError or ValueError when the message has no such field."""
    if spec.key is None:
        return float(_get_path(obj, spec.field))
    keys = list(_get_path(obj, spec.key_field))
    arr = _get_path(obj, spec.field)
    return float(arr[keys.index(spec.key)]) if spec.key in keys and keys.index(spec.key) < len(arr) else float("nan")


def signal_columns(type_name: str, datas: Sequence[bytes], specs: Sequence[SignalSpec],
                   deserialize: Callable[[bytes], Any]) -> tuple[np.ndarray, dict[str, np.ndarray], int]:
    """Live messages of one topic: (header stamps [s], SI values per signal id of ``specs``,
    messages that did not decode or lack a field: dropped). Sensor types use the fast
    decoders, others ``deserialize`` (bytes -> message object)."""
    if type_name in FAST_TYPES:
        try:
            cols = decode_columns(type_name, datas)
        except CdrError:  # one bad message: decode them one by one, dropping the bad
            good = []
            for d in datas:
                try:
                    decode_columns(type_name, [d])
                    good.append(d)
                except CdrError:
                    pass
            return (*signal_columns(type_name, good, specs, deserialize)[:2], len(datas) - len(good))
        n = cols["header.stamp_ns"].size
        values = {s.id: cols[s.column] * s.factor + s.si_offset if s.column in cols else np.full(n, np.nan) for s in specs}
        return cols["header.stamp_ns"] * 1e-9, values, 0
    stamps: list[float] = []
    rows: dict[str, list[float]] = {s.id: [] for s in specs}
    bad = 0
    for d in datas:
        try:
            obj = deserialize(d)
            stamp = obj.header.stamp
            vals = [field_value(obj, s) * s.factor + s.si_offset for s in specs]
        except Exception:  # noqa: BLE001 (untrusted bytes: whatever fails to decode is dropped and counted)
            bad += 1
            continue
        stamps.append(int(stamp.sec) + int(stamp.nanosec) * 1e-9)
        for s, v in zip(specs, vals):
            rows[s.id].append(v)
    return np.asarray(stamps, float), {k: np.asarray(v, float) for k, v in rows.items()}, bad


def _generic_columns(bag: BagReader, topic: str, specs: list[SignalSpec]) -> dict[str, np.ndarray]:
    stamps: list[int] = []
    cols: dict[str, list[float]] = {s.column: [] for s in specs}
    for msg, obj in bag.decoded_messages([topic]):
        try:
            stamp = obj.header.stamp
            stamps.append(int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec))
        except AttributeError:
            raise LogError(f"{topic}: type {msg.type_name} has no header.stamp (the convention times samples by it)") from None
        for s in specs:
            try:
                cols[s.column].append(field_value(obj, s))
            except (AttributeError, IndexError, TypeError, ValueError):
                raise LogError(f"{topic}: field {s.column!r} not in {msg.type_name} (message at log time "
                               f"{msg.log_time_ns * 1e-9:.6f} s)") from None
    out = {k: np.asarray(v, dtype=float) for k, v in cols.items()}
    out["header.stamp_ns"] = np.asarray(stamps, dtype=np.int64)
    return out


def _read_bag(bag: BagReader, mapped: TelemetryMap, namespace: str | None) -> dict[str, RawSeries]:
    telemetry, ns = resolve_topics(mapped, sorted(bag.topics), namespace, str(bag.path))
    by_topic: dict[str, list[SignalSpec]] = {}
    for spec in telemetry.specs.values():
        info = bag.topics.get(spec.topic)
        if info is None and spec.optional:
            continue
        if info is None:
            recorded = ", ".join(sorted(bag.topics)) or "none"
            given = mapped.specs[spec.id].topic
            resolved = "" if given.startswith("/") else f", {given!r} in namespace {ns}"
            raise LogError(f"{bag.path}: no topic {spec.topic!r} for signal {spec.id} ({telemetry.source}{resolved}; "
                           f"recorded: {recorded})")
        if info.type_name != spec.type_name:
            raise LogError(f"{bag.path}: topic {spec.topic!r} has type {info.type_name}, expected {spec.type_name} "
                           f"for signal {spec.id} ({telemetry.source})")
        by_topic.setdefault(spec.topic, []).append(spec)
    fast = [t for t, specs in by_topic.items() if specs[0].type_name in FAST_TYPES]
    datas: dict[str, list[bytes]] = {t: [] for t in fast}
    if fast:  # one pass over the chunks for every fast topic
        for msg in bag.messages(fast):
            datas[msg.topic].append(msg.data)
    out: dict[str, RawSeries] = {}
    for topic, specs in by_topic.items():
        type_name = specs[0].type_name
        if type_name in FAST_TYPES:
            try:
                cols = decode_columns(type_name, datas.pop(topic))
            except CdrError as exc:
                raise LogError(f"{bag.path}: topic {topic!r}: {exc}") from None
            missing = [s for s in specs if s.column not in cols]
            if missing and type_name != "sensor_msgs/msg/JointState":
                raise LogError(f"{bag.path}: topic {topic!r}: field {missing[0].field!r} not in {type_name}")
            for s in missing:  # a joint that no message names
                raise LogError(f"{bag.path}: topic {topic!r}: no message names {s.key_field} {s.key!r} "
                               f"(signal {s.id}; names seen: {_names(cols)})")
        else:
            cols = _generic_columns(bag, topic, specs)
        t = cols["header.stamp_ns"].astype(np.int64)
        t_s = t * 1e-9
        for s in specs:
            if s.optional and t_s.size < 2:  # a topic of an optional signal that holds (almost) nothing
                continue
            out[s.id] = RawSeries(s, t_s, cols[s.column] * s.factor + s.si_offset)
    return out


def _names(cols: dict[str, np.ndarray]) -> str:
    names = sorted({k.split("=", 1)[1].rstrip("]") for k in cols if "=" in k})
    return ", ".join(names) or "none"
