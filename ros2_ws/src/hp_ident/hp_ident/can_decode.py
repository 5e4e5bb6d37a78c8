"""CAN frames into the telemetry's signals, and back: a DBC (cantools) and the CAN entries of a
telemetry map, decoded in bulk with numpy (no ROS, no bus: plain classes; the ``can_bridge``
node and the log readers feed them).

Frames come as a :class:`FrameBatch` (receive times [s], identifiers, DLCs, data bytes).
:class:`CanDecoder` compiles, for every CAN entry of the map, its DBC message and signal (start
bit, length, byte order, sign, scale, offset: cantools reads the DBC) and returns per signal
the frames' times and SI values. Matching:

* a J1939 message of the DBC (``ProtocolType "J1939"``, or any 29-bit frame of such a DBC)
  matches a 29-bit frame of the same PGN whatever its priority and source address: a DBC
  written with one source address decodes an ECU at another. The map's ``source_address``
  selects one ECU; without it, one PGN from two source addresses is refused naming them;
* any other message matches its identifier exactly (11 or 29 bits).

Telemetry from a bus is untrusted; :class:`BusReport` counts what is wrong, and nothing is
interpolated across it (dropped samples are missing samples, which
:func:`hp_ident.align.align` counts or refuses as gaps):

* frames of identifiers the DBC does not know (other ECUs share the bus: counted, listed);
* a DLC shorter than the message: the frame is dropped;
* J1939 "error" / "not available" raw values (top byte 0xFE / 0xFF for signals of 8 bits or
  more, all ones / all ones - 1 for shorter ones): that sample is dropped;
* a rolling counter (a signal named ``*Counter``) that does not step by +1: counted per message
  (frames lost or repeated); a CRC (a byte-aligned 8-bit signal named ``*Crc``:
  CRC-8/SAE-J1850 over the frame's other bytes) that does not match: the frame is dropped;
* values at the DBC range's ceiling or floor: saturated (a quantity the message cannot
  carry; ASC4's 0-6425.5 kPa bellow pressure against a 10-15 MPa strut);
* frames out of time order, error frames, and silences of the whole bus over ``silence_s``.

Each is a warning while it stays within ``max_bad_fraction`` of the frames (or samples)
concerned, beyond that a :class:`~hp_ident.logs.LogError`-style one-line error
(:meth:`BusReport.errors`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hp_sim.config import ConfigError

from .telemetry_map import UNIT_OFFSETS, UNITS, SignalSpec, TelemetryMap, check_unit

__all__ = ["FrameBatch", "BusIssue", "BusReport", "CanDecoder", "CanEncoder", "load_dbc", "crc8_j1850", "pgn_of",
           "DBC_UNITS", "SILENCE_S"]

#: DBC unit strings and the telemetry map's names for them.
DBC_UNITS = {"degC": "C", "°C": "C", "deg C": "C", "C": "C", "K": "K", "degF": "F", "°F": "F", "F": "F",
             "m/s²": "m/s^2", "m/s2": "m/s^2", "rad/s": "rad/s", "deg/s": "deg/s", "°/s": "deg/s"}
#: A bus with no frame at all for longer than this is silent [s].
SILENCE_S = 1.0
_COUNTER = re.compile(r"counter$|^counter|alivecounter|rolling", re.IGNORECASE)
_CRC = re.compile(r"crc$|^crc|checksum$", re.IGNORECASE)


def _crc_table() -> np.ndarray:
    table = np.zeros(256, dtype=np.uint8)
    for i in range(256):
        c = i
        for _ in range(8):
            c = ((c << 1) ^ 0x1D) & 0xFF if c & 0x80 else (c << 1) & 0xFF
        table[i] = c
    return table


_CRC_TABLE = _crc_table()


def crc8_j1850(data: np.ndarray, skip: int) -> np.ndarray:
    """CRC-8/SAE-J1850 (polynomial 0x1D, init 0xFF, final XOR 0xFF) of each row of ``data``
    ((n, 8) uint8) over its bytes other than ``skip`` (the CRC's own byte)."""
    crc = np.full(data.shape[0], 0xFF, dtype=np.uint8)
    for j in range(data.shape[1]):
        if j != skip:
            crc = _CRC_TABLE[crc ^ data[:, j]]
    return crc ^ np.uint8(0xFF)


def pgn_of(can_id: np.ndarray) -> np.ndarray:
    """J1939 parameter group numbers of 29-bit identifiers (PDU1: the destination byte is not
    part of the PGN)."""
    ids = can_id.astype(np.uint32)
    pf = (ids >> 16) & 0xFF
    ps = (ids >> 8) & 0xFF
    dp = (ids >> 24) & 0x3
    return (dp << 16) | (pf << 8) | np.where(pf >= 240, ps, 0)


@dataclass
class FrameBatch:
    """CAN frames: receive times [s], identifiers (without the extended flag), extended?,
    DLC, data ((n, 8) uint8, zero past the DLC), error frames, remote frames."""

    time_s: np.ndarray
    can_id: np.ndarray
    extended: np.ndarray
    dlc: np.ndarray
    data: np.ndarray
    error: np.ndarray
    remote: np.ndarray

    @property
    def size(self) -> int:
        return int(self.time_s.size)

    @staticmethod
    def empty() -> FrameBatch:
        return FrameBatch(np.zeros(0), np.zeros(0, np.uint32), np.zeros(0, bool), np.zeros(0, np.uint8),
                          np.zeros((0, 8), np.uint8), np.zeros(0, bool), np.zeros(0, bool))

    @staticmethod
    def from_messages(messages: Sequence[Any]) -> FrameBatch:
        """From python-can ``can.Message`` objects (or any with the same attributes)."""
        n = len(messages)
        data = np.zeros((n, 8), np.uint8)
        for i, m in enumerate(messages):
            raw = bytes(m.data)[:8]
            if raw:
                data[i, : len(raw)] = np.frombuffer(raw, np.uint8)
        return FrameBatch(np.array([m.timestamp for m in messages], float),
                          np.array([m.arbitration_id for m in messages], np.uint32),
                          np.array([m.is_extended_id for m in messages], bool),
                          np.array([min(m.dlc, 8) for m in messages], np.uint8), data,
                          np.array([m.is_error_frame for m in messages], bool),
                          np.array([m.is_remote_frame for m in messages], bool))

    def take(self, index: np.ndarray) -> FrameBatch:
        return FrameBatch(self.time_s[index], self.can_id[index], self.extended[index], self.dlc[index],
                          self.data[index], self.error[index], self.remote[index])

    @staticmethod
    def concat(batches: Sequence[FrameBatch]) -> FrameBatch:
        if not batches:
            return FrameBatch.empty()
        return FrameBatch(*(np.concatenate([getattr(b, f) for b in batches]) for f in
                            ("time_s", "can_id", "extended", "dlc", "data", "error", "remote")))

    def messages(self) -> list[Any]:
        """As python-can messages (for its writers and buses)."""
        import can

        return [can.Message(timestamp=float(t), arbitration_id=int(i), is_extended_id=bool(x), dlc=int(d),
                            data=bytes(row[: int(d)]), is_error_frame=bool(e), is_remote_frame=bool(r))
                for t, i, x, d, row, e, r in zip(self.time_s, self.can_id, self.extended, self.dlc, self.data,
                                                 self.error, self.remote)]


def load_dbc(paths: Sequence[str | Path]) -> Any:
    """One cantools database of the DBC files ``paths``; ConfigError naming a file that is
    missing or does not parse."""
    import cantools

    if not paths:
        raise ConfigError("--dbc", "none", "a DBC file describing the bus (e.g. maps/hp_strut_ecu.dbc)")
    db = None
    for p in paths:
        path = Path(p)
        if not path.is_file():
            raise ConfigError("--dbc", str(p), "an existing DBC file")
        try:
            if db is None:
                db = cantools.database.load_file(str(path), database_format="dbc", strict=False)
            else:
                db.add_dbc_file(str(path))  # type: ignore[union-attr]
        except Exception as exc:  # noqa: BLE001 (cantools' parser raises assorted types)
            raise ConfigError("--dbc", str(p), f"a DBC file that parses ({type(exc).__name__}: {exc})") from None
    return db


@dataclass(frozen=True)
class _Signal:
    """One DBC signal compiled for bulk decoding."""

    name: str
    lsb: int  # bit position of its least significant bit in the frame's u64 (little- or big-endian view)
    length: int
    big_endian: bool
    signed: bool
    scale: float
    offset: float
    minimum: float | None
    maximum: float | None
    unit: str

    @staticmethod
    def of(sig: Any) -> _Signal:
        if sig.conversion.is_float:
            raise ConfigError(f"DBC signal {sig.name}", "a float signal", "an integer signal with scale and offset")
        big = sig.byte_order == "big_endian"
        if big:  # DBC start bit of a Motorola signal: its most significant bit, bytes numbered from 0
            msb = (7 - sig.start // 8) * 8 + sig.start % 8
            lsb = msb - sig.length + 1
        else:
            lsb = sig.start
        return _Signal(sig.name, lsb, sig.length, big, sig.is_signed, float(sig.scale), float(sig.offset),
                       None if sig.minimum is None else float(sig.minimum),
                       None if sig.maximum is None else float(sig.maximum), str(sig.unit or ""))

    @property
    def mask(self) -> int:
        return (1 << self.length) - 1

    def raw(self, le: np.ndarray, be: np.ndarray | None) -> np.ndarray:
        words = be if self.big_endian else le
        assert words is not None
        return ((words >> np.uint64(self.lsb)) & np.uint64(self.mask)).astype(np.int64)

    def physical(self, raw: np.ndarray) -> np.ndarray:
        r = raw
        if self.signed:
            r = np.where(r >= (1 << (self.length - 1)), r - (1 << self.length), r)
        return r * self.scale + self.offset

    def j1939_flags(self, raw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(error, not available) masks of raw values by J1939's rule (see the module docstring)."""
        if self.length >= 8:
            top = raw >> (self.length - 8)
            return top == 0xFE, top == 0xFF
        if self.length >= 2:
            return raw == self.mask - 1, raw == self.mask
        return np.zeros(raw.shape, bool), np.zeros(raw.shape, bool)

    def to_raw(self, value: np.ndarray, j1939: bool) -> np.ndarray:
        """Physical values as raw ones, clipped to the range an ECU sends (the DBC's, and below
        J1939's error and not-available values)."""
        lo = self.minimum if self.minimum is not None else -math.inf
        hi = self.maximum if self.maximum is not None else math.inf
        raw = np.round((np.clip(value, lo, hi) - self.offset) / self.scale)
        rmin, rmax = (-(1 << (self.length - 1)), (1 << (self.length - 1)) - 1) if self.signed else (0, self.mask)
        if j1939 and not self.signed:
            rmax = min(rmax, j1939_valid_max(self.length))
        raw = np.clip(raw, rmin, rmax).astype(np.int64)
        return raw & self.mask


def j1939_valid_max(length: int) -> int:
    """The highest valid raw value of an unsigned J1939 parameter of ``length`` bits (top byte
    0xFA; below 8 bits all ones - 2)."""
    return (0xFA << (length - 8)) | ((1 << (length - 8)) - 1) if length >= 8 else (1 << length) - 3


@dataclass
class _Message:
    """One DBC message the map reads, compiled."""

    name: str
    frame_id: int
    extended: bool
    j1939: bool
    pgn: int
    length: int
    counter: _Signal | None
    crc: _Signal | None
    signals: list[tuple[str, _Signal, float, float]]  # (signal id, signal, SI factor, SI offset)
    source_address: int | None
    all_signals: list[_Signal] = field(default_factory=list)


def _dbc_unit(spec: SignalSpec, sig: _Signal, where: str) -> str:
    """The map unit of a CAN entry: its own, else the DBC signal's."""
    if spec.unit is not None:
        return spec.unit
    unit = DBC_UNITS.get(sig.unit, sig.unit)
    if unit not in UNITS:
        raise ConfigError(f"{where}: {spec.id} ({spec.can_message}.{spec.can_signal}) unit", sig.unit or "none",
                          "a unit the map knows; give the entry a unit (one of " + ", ".join(UNITS) + ")")
    check_unit(f"{where}: {spec.id} ({spec.can_message}.{spec.can_signal}) DBC unit", spec.kind, unit)
    return unit


def compile_messages(db: Any, telemetry: TelemetryMap) -> list[_Message]:
    """The map's CAN entries against the DBC (ConfigError naming an entry the DBC lacks)."""
    by_name: dict[tuple[str, int | None], _Message] = {}
    where = telemetry.source
    for spec in telemetry.specs.values():
        if not spec.is_can:
            continue
        try:
            msg = db.get_message_by_name(spec.can_message)
        except KeyError:
            names = ", ".join(sorted(m.name for m in db.messages)[:20])
            raise ConfigError(f"{where}: {spec.id} can.message", spec.can_message, f"a message of the DBC ({names})") from None
        try:
            sig = msg.get_signal_by_name(spec.can_signal)
        except KeyError:
            names = ", ".join(s.name for s in msg.signals)
            raise ConfigError(f"{where}: {spec.id} can.signal", spec.can_signal,
                              f"a signal of {msg.name} ({names})") from None
        if msg.is_multiplexed():
            raise ConfigError(f"{where}: {spec.id} can.message", msg.name, "a message that is not multiplexed")
        key = (msg.name, spec.source_address)
        m = by_name.get(key)
        if m is None:
            j1939 = bool(msg.is_extended_frame and (msg.protocol == "j1939" or msg.frame_id > 0x7FF))
            compiled = [_Signal.of(s) for s in msg.signals if not s.conversion.is_float]
            counter = next((s for s in compiled if _COUNTER.search(s.name)), None)
            crc = next((s for s in compiled if _CRC.search(s.name) and s.length == 8 and s.lsb % 8 == 0
                        and not s.big_endian), None)
            pgn = int(pgn_of(np.array([msg.frame_id]))[0]) if msg.is_extended_frame else -1
            m = by_name[key] = _Message(msg.name, int(msg.frame_id), bool(msg.is_extended_frame), j1939, pgn,
                                        int(msg.length), counter, crc, [], spec.source_address, compiled)
        s = _Signal.of(sig)
        unit = _dbc_unit(spec, s, where)
        factor = UNITS[unit] * spec.scale
        m.signals.append((spec.id, s, factor, UNIT_OFFSETS.get(unit, 0.0) * spec.scale + spec.offset))
    return list(by_name.values())


@dataclass
class BusIssue:
    """Something wrong on the bus: ``where`` (message.signal, message or 'bus'), ``kind``,
    count, the first occurrence's receive time [s] and value, the share it is of what it
    concerns, and whether it is an error."""

    where: str
    kind: str
    count: int
    of: int
    first_time_s: float
    first_value: float
    detail: str = ""
    severity: str = "warning"

    unit: str = "frames"

    def line(self, origin_s: float = 0.0) -> str:
        among = f" in {self.of} {self.unit}" if self.unit else ""
        first = "" if math.isnan(self.first_time_s) else \
            f" (first at t = {self.first_time_s - origin_s:.4f} s, value {self.first_value:.6g})"
        return f"{self.severity}: {self.where}: {self.count} {self.kind}{among}{first}{' ' + self.detail if self.detail else ''}"


@dataclass
class _Count:
    count: int = 0
    of: int = 0
    first_time_s: float = math.nan
    first_value: float = math.nan
    unit: str = "frames"

    def add(self, mask: np.ndarray, times: np.ndarray, values: np.ndarray | None = None) -> None:
        self.of += int(mask.size)
        k = int(np.count_nonzero(mask))
        if k and self.count == 0:
            i = int(np.flatnonzero(mask)[0])
            self.first_time_s = float(times[i])
            self.first_value = float(values[i]) if values is not None else math.nan
        self.count += k


@dataclass
class BusReport:
    """Counts of what was wrong on the bus (see the module docstring), kept over every batch."""

    max_bad_fraction: float = 0.05
    silence_s: float = SILENCE_S
    frames: int = 0
    counts: dict[tuple[str, str], _Count] = field(default_factory=dict)
    details: dict[tuple[str, str], str] = field(default_factory=dict)
    unknown_ids: dict[int, int] = field(default_factory=dict)
    source_addresses: dict[str, set[int]] = field(default_factory=dict)
    last_time_s: float = -math.inf
    first_time_s: float = math.inf
    longest_silence_s: float = 0.0

    def count(self, where: str, kind: str, unit: str = "frames") -> _Count:
        return self.counts.setdefault((where, kind), _Count(unit=unit))

    def issues(self) -> list[BusIssue]:
        out = []
        for (where, kind), c in self.counts.items():
            if not c.count:
                continue
            limit = c.of * self.max_bad_fraction
            error = kind in _FRACTION_ERRORS and c.count > limit
            detail = self.details.get((where, kind), "")
            if kind == "unknown identifier":
                top = sorted(self.unknown_ids.items(), key=lambda kv: -kv[1])[:4]
                detail = "(ids " + ", ".join(f"0x{i:X}: {n}" for i, n in top) + (", ..." if len(self.unknown_ids) > 4 else "") + \
                    "; not in the DBC, ignored)"
            elif error:
                detail = f"{detail}; at most {self.max_bad_fraction:.0%} can be skipped".lstrip("; ")
            out.append(BusIssue(where, kind, c.count, c.of, c.first_time_s, c.first_value, detail,
                                "error" if error else "warning", c.unit))
        for name, sas in self.source_addresses.items():
            if len(sas) > 1:
                out.append(BusIssue(name, "source addresses", len(sas), len(sas), math.nan, math.nan,
                                    f"({', '.join(f'0x{a:02X}' for a in sorted(sas))}: several ECUs send this PGN; "
                                    f"choose one with can.source_address in the map)", "error", ""))
        return out

    def errors(self) -> list[BusIssue]:
        return [i for i in self.issues() if i.severity == "error"]


#: Kinds that are an error beyond max_bad_fraction of what they concern.
_FRACTION_ERRORS = {"frames shorter than the message", "frames failing their CRC", "J1939 'error' values",
                    "J1939 'not available' values", "samples saturated", "counter jumps"}


class CanDecoder:
    """Decodes :class:`FrameBatch` es into the map's signals (see the module docstring)."""

    def __init__(self, db: Any, telemetry: TelemetryMap, *, max_bad_fraction: float = 0.05,
                 silence_s: float = SILENCE_S) -> None:
        self.telemetry = telemetry
        self.db = db
        self.messages = compile_messages(db, telemetry)
        if not self.messages:
            raise ConfigError(f"{telemetry.source}: signals", "no CAN entry", "CAN entries ({signal, can: {message, signal}})")
        self.report = BusReport(max_bad_fraction, silence_s)
        self._known_ids = {int(m.frame_id) for m in db.messages if not m.is_extended_frame}
        self._known_ext = {int(m.frame_id) for m in db.messages if m.is_extended_frame}
        self._known_pgns = {int(pgn_of(np.array([m.frame_id]))[0]) for m in db.messages
                            if m.is_extended_frame and (m.protocol == "j1939" or m.frame_id > 0x7FF)}
        self._last_counter: dict[tuple[str, int], int] = {}
        self._need_be = any(s.big_endian for m in self.messages for _, s, _, _ in m.signals)
        #: signal id -> "message.signal", to name a signal's origin
        self.where = {sid: f"{m.name}.{s.name}" for m in self.messages for sid, s, _, _ in m.signals}

    def decode(self, batch: FrameBatch) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Per signal id: (receive times [s], SI values) of its good samples in ``batch``."""
        rep = self.report
        out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        n = batch.size
        if not n:
            return out
        t = batch.time_s
        self._dlcs = batch.dlc.astype(np.int64)
        rep.frames += n
        self._bus_checks(batch)
        data = np.ascontiguousarray(batch.data, dtype=np.uint8)
        le = data.view("<u8").ravel()
        be = data[:, ::-1].copy().view("<u8").ravel() if self._need_be else None
        ok_frame = ~batch.error & ~batch.remote
        ext = batch.extended
        pgns = pgn_of(batch.can_id)
        sas = (batch.can_id & 0xFF).astype(np.int64)
        known = np.zeros(n, bool)
        if self._known_ids:
            known |= ~ext & np.isin(batch.can_id, list(self._known_ids))
        if self._known_ext:
            known |= ext & np.isin(batch.can_id, list(self._known_ext))
        if self._known_pgns:
            known |= ext & np.isin(pgns, list(self._known_pgns))
        unknown = ok_frame & ~known
        rep.count("bus", "unknown identifier").add(unknown, t, batch.can_id.astype(float))
        if unknown.any():
            ids, counts = np.unique(batch.can_id[unknown], return_counts=True)
            for i, c in zip(ids, counts):
                rep.unknown_ids[int(i)] = rep.unknown_ids.get(int(i), 0) + int(c)
        for m in self.messages:
            if m.j1939:
                match = ok_frame & ext & (pgns == m.pgn)
                if m.source_address is not None:
                    match &= sas == m.source_address
                elif match.any():
                    rep.source_addresses.setdefault(m.name, set()).update(int(a) for a in np.unique(sas[match]))
            else:
                match = ok_frame & (ext == m.extended) & (batch.can_id == m.frame_id)
            idx = np.flatnonzero(match)
            if not idx.size:
                continue
            self._decode_message(m, idx, t, data, le, be, sas, out)
        return out

    def _bus_checks(self, batch: FrameBatch) -> None:
        rep, t = self.report, batch.time_s
        rep.count("bus", "error frames").add(batch.error, t, batch.can_id.astype(float))
        seq = np.concatenate([[rep.last_time_s], t]) if math.isfinite(rep.last_time_s) else t
        steps = np.diff(seq)
        after = t[t.size - steps.size:]
        back = steps < 0
        rep.count("bus", "frames out of time order").add(back, after, after)
        if back.any():
            rep.details[("bus", "frames out of time order")] = "(their samples sorted by time)"
        silent = steps > rep.silence_s
        c = rep.count("bus", "silences", "")
        if silent.any():
            rep.longest_silence_s = max(rep.longest_silence_s, float(steps[silent].max()))
            first = int(np.flatnonzero(silent)[0])
            if c.count == 0:  # the silence's start, and its length
                c.first_time_s, c.first_value = float(after[first] - steps[first]), float(steps[first])
            c.count += int(silent.sum())
            rep.details[("bus", "silences")] = (f"(no frame at all for over {rep.silence_s:g} s, the longest "
                                                f"{rep.longest_silence_s:.3f} s: nothing interpolated across)")
        rep.first_time_s = min(rep.first_time_s, float(t.min()))
        rep.last_time_s = max(rep.last_time_s, float(t.max()))

    def _decode_message(self, m: _Message, idx: np.ndarray, t: np.ndarray, data: np.ndarray, le: np.ndarray,
                        be: np.ndarray | None, sas: np.ndarray, out: dict[str, tuple[np.ndarray, np.ndarray]]) -> None:
        rep = self.report
        tm = t[idx]
        good = np.ones(idx.size, bool)
        short = self._dlcs[idx] < m.length
        rep.count(m.name, "frames shorter than the message").add(short, tm, self._dlcs[idx].astype(float))
        if short.any():
            rep.details[(m.name, "frames shorter than the message")] = f"(the DBC says {m.length} bytes; dropped)"
        good &= ~short
        if m.crc is not None:
            bad = good & (crc8_j1850(data[idx], m.crc.lsb // 8) != data[idx, m.crc.lsb // 8])
            rep.count(m.name, "frames failing their CRC").add(bad, tm, m.crc.raw(le[idx], None).astype(float))
            if bad.any():
                rep.details[(m.name, "frames failing their CRC")] = f"({m.crc.name}: CRC-8/SAE-J1850; dropped)"
            good &= ~bad
        if m.counter is not None:
            self._counter(m, idx[good], tm[good], le, sas)
        li = le[idx]
        bi = be[idx] if be is not None else None
        for sid, s, factor, offset in m.signals:
            raw = s.raw(li, bi)
            keep = good.copy()
            where = f"{m.name}.{s.name}"
            if m.j1939:
                err, na = s.j1939_flags(raw)
                rep.count(where, "J1939 'error' values", "samples").add(err & good, tm, raw.astype(float))
                rep.count(where, "J1939 'not available' values", "samples").add(na & good, tm, raw.astype(float))
                if (err & good).any() or (na & good).any():
                    rep.details[(where, "J1939 'error' values")] = "(dropped)"
                    rep.details[(where, "J1939 'not available' values")] = "(dropped)"
                keep &= ~(err | na)
            phys = s.physical(raw)
            sat = np.zeros(raw.shape, bool)
            if s.maximum is not None and s.minimum is not None and s.maximum > s.minimum:
                half = 0.5 * abs(s.scale)
                sat = (phys >= s.maximum - half) | (phys <= s.minimum + half)
            if m.j1939 and not s.signed:  # J1939's highest valid raw value
                sat |= raw == j1939_valid_max(s.length)
            c = rep.count(where, "samples saturated", "samples")
            c.add(sat & keep, tm, phys)
            if c.count:
                rep.details[(where, "samples saturated")] = _saturation_detail(m, s, self.telemetry.specs[sid])
            keep &= ~sat
            value = phys[keep] * factor + offset
            prev = out.get(sid)
            out[sid] = (tm[keep], value) if prev is None else (np.concatenate([prev[0], tm[keep]]),
                                                                 np.concatenate([prev[1], value]))

    def _counter(self, m: _Message, idx: np.ndarray, tm: np.ndarray, le: np.ndarray, sas: np.ndarray) -> None:
        assert m.counter is not None
        c = m.counter
        raw = c.raw(le[idx], None)
        rep = self.report
        for sa in np.unique(sas[idx]):
            sel = sas[idx] == sa
            r = raw[sel]
            key = (m.name, int(sa))
            prev = self._last_counter.get(key)
            seq = np.concatenate([[prev], r]) if prev is not None else r
            jumps = (np.diff(seq) % (c.mask + 1)) != 1
            rep.count(m.name, "counter jumps").add(jumps, tm[sel][-jumps.size:] if jumps.size else tm[sel][:0],
                                                  r[-jumps.size:].astype(float) if jumps.size else None)
            if jumps.any():
                rep.details[(m.name, "counter jumps")] = f"({c.name} not +1: frames lost or repeated)"
            if r.size:
                self._last_counter[key] = int(r[-1])


def _saturation_detail(m: _Message, s: _Signal, spec: SignalSpec) -> str:
    text = (f"(at the DBC range's end, [{s.minimum:g}, {s.maximum:g}] {s.unit}: the {spec.kind} exceeds what "
            f"{m.name}.{s.name} can carry; dropped")
    if m.j1939 and m.pgn == 65112 and spec.kind == "pressure":
        text += ("; ASC4's bellow pressure spans 0-6425.5 kPa, made for air bellows: a hydro-pneumatic strut at "
                 "10-15 MPa saturates it. Map the strut pressure to a message that spans it (the ECU's proprietary one)")
    return text + ")"


class CanEncoder:
    """The inverse of :class:`CanDecoder`: signals' SI values as the frames an ECU sends
    (what ``hp-virtual-truck --can`` writes): per message of the map, one frame per sample
    of its signals, counter +1 per frame, CRC set, unused bits 1, J1939 identifiers with
    the DBC's priority and ``source_address`` (default the DBC's)."""

    def __init__(self, db: Any, telemetry: TelemetryMap, source_address: int | None = None) -> None:
        self.messages = compile_messages(db, telemetry)
        self.source_address = source_address

    def encode(self, times_s: dict[str, np.ndarray], values: dict[str, np.ndarray],
               index: dict[str, np.ndarray] | None = None) -> FrameBatch:
        """``times_s`` / ``values``: per signal id its sample times [s] and SI values (the
        signals of one message share their times); ``index``: each sample's number in the
        ECU's sequence (the counter counts it: samples missing from it are frames lost).
        Frames in time order."""
        batches = []
        for m in self.messages:
            sids = [sid for sid, *_ in m.signals if sid in values]
            if not sids:
                continue
            t = np.asarray(times_s[sids[0]], float)
            words = np.full(t.size, np.uint64(0xFFFFFFFFFFFFFFFF))
            for sid, s, factor, offset in m.signals:
                if sid not in values:
                    continue
                v = np.asarray(values[sid], float)
                same = index is None or np.array_equal(np.asarray(index.get(sid)), np.asarray(index.get(sids[0])))
                if v.size != t.size or not same:
                    if index is None or sid not in index or sids[0] not in index:
                        raise ValueError(f"{m.name}: its signals {sids[0]} and {sid} have different samples")
                    # signals sampled apart: the frame carries each one's latest sample
                    k = np.searchsorted(index[sid], index[sids[0]], side="right") - 1
                    v = v[np.clip(k, 0, v.size - 1)]
                phys = (v - offset) / factor
                raw = s.to_raw(phys, m.j1939).astype(np.uint64)
                shift = np.uint64(s.lsb)
                words = (words & ~np.uint64(s.mask << s.lsb)) | (raw << shift)
            if m.counter is not None:
                c = m.counter
                seq = index[sids[0]] if index is not None and sids[0] in index else np.arange(t.size)
                cnt = np.asarray(seq, dtype=np.uint64) % np.uint64(c.mask + 1)
                words = (words & ~np.uint64(c.mask << c.lsb)) | (cnt << np.uint64(c.lsb))
            data = words.astype("<u8").view(np.uint8).reshape(t.size, 8).copy()
            if m.crc is not None:
                data[:, m.crc.lsb // 8] = crc8_j1850(data, m.crc.lsb // 8)
            data[:, m.length:] = 0
            can_id = m.frame_id
            if m.j1939 and self.source_address is not None:
                can_id = (can_id & ~0xFF) | self.source_address
            n = t.size
            batches.append(FrameBatch(t, np.full(n, can_id, np.uint32), np.full(n, m.extended), np.full(n, m.length, np.uint8),
                                      data, np.zeros(n, bool), np.zeros(n, bool)))
        out = FrameBatch.concat(batches)
        return out.take(np.argsort(out.time_s, kind="stable"))


def merged(parts: Iterable[dict[str, tuple[np.ndarray, np.ndarray]]]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Decoded chunks joined per signal id."""
    acc: dict[str, tuple[list[np.ndarray], list[np.ndarray]]] = {}
    for part in parts:
        for sid, (t, v) in part.items():
            a = acc.setdefault(sid, ([], []))
            a[0].append(t)
            a[1].append(v)
    return {sid: (np.concatenate(ts), np.concatenate(vs)) for sid, (ts, vs) in acc.items()}
