"""Telemetry over CAN: the virtual truck's ECU (a leaking RL strut, a clogged FR orifice) written
as BLF, ASC, candump -L, MF4 and an MCAP of can_msgs/msg/Frame, through the project's DBC and
through the J1939 map, gives the estimates of the same truck's ROS MCAP within their intervals
and the same verdicts; a DBC written with another source address still decodes; every bad-bus
case has its warning or one-line error; the bulk decoders equal cantools and python-can."""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hp_ident.can_decode import CanDecoder, FrameBatch, crc8_j1850, load_dbc
from hp_ident.can_logs import decode_frame_cdr, encode_frame_cdr, iter_frames, write_frames
from hp_ident.cli import identify_main, virtual_truck_main
from hp_ident.identify import Identification, IdentifyOptions, identify
from hp_ident.logs import LogError, can_decoder, read_log_report
from hp_ident.synth import SensorModel, TruckLog, VirtualTruck, can_frames, truck_config, write_mcap
from hp_ident.telemetry_map import MAPS_DIR, TelemetryMap
from hp_sim.config import CORNER_KEYS, ConfigError, TwinConfig

PROJECT = MAPS_DIR / "can_strut_ecu.yaml"
J1939 = MAPS_DIR / "can_j1939.yaml"
FORMATS = ("blf", "asc", "log", "mf4", "mcap")


@pytest.fixture(scope="module")
def truck() -> TruckLog:
    cfg = truck_config(TwinConfig.default(), duration_s=12.0, charge_loss={"rl": 0.35}, orifice_m={"fr": 3.5e-3})
    # the ROS log's gas temperatures as often as the ECU sends them (with each pressure)
    return VirtualTruck(cfg, SensorModel(rate_hz=250.0, seed=3, temperature_rate_hz=250.0)).log()


@pytest.fixture(scope="module")
def reference(truck: TruckLog, tmp_path_factory: pytest.TempPathFactory) -> Identification:
    return identify(write_mcap(truck, tmp_path_factory.mktemp("ros") / "truck.mcap"))


def _frames(log: TruckLog, map_path: Path = PROJECT, source_address: int | None = None) -> FrameBatch:
    dec = can_decoder(TelemetryMap.load(map_path))
    return can_frames(log, dec.db, dec.telemetry, source_address)


def _estimates(ident: Identification) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    assert ident.damping is not None
    pv = np.array([[s.charge_pv_j.value, s.charge_pv_j.std] for s in ident.struts])
    d = np.array([[e.value, e.std] for e in ident.damping.orifice_m])
    return pv[:, 0], pv[:, 1], d[:, 0], d[:, 1]


def _verdicts(ident: Identification) -> set[tuple[str, str, bool]]:
    return {(v.corner, v.check, v.fault) for v in ident.verdicts}


@pytest.mark.parametrize("map_path", [PROJECT, J1939], ids=["project_dbc", "j1939_map"])
def test_every_format_gives_the_ros_logs_estimates_within_noise_and_its_verdicts(
        truck: TruckLog, reference: Identification, map_path: Path, tmp_path: Path) -> None:
    frames = _frames(truck, map_path)
    ref_pv, ref_pv_std, ref_d, ref_d_std = _estimates(reference)
    assert _verdicts(reference) >= {("rl", "low gas charge", True), ("fr", "orifice out of spec", True)}
    dbc = TelemetryMap.load(map_path).dbc
    for fmt in FORMATS:
        path = write_frames(frames, tmp_path / f"truck.{fmt}")
        ident = identify(path, telemetry=TelemetryMap.load(map_path), options=IdentifyOptions(dbc=dbc))
        pv, pv_std, d, d_std = _estimates(ident)
        # the CAN path only adds the DBC's quantisation (0.5 kPa, 0.1 mm, ...): far inside the intervals
        assert np.all(np.abs(pv - ref_pv) < 0.25 * 1.96 * ref_pv_std), (fmt, pv - ref_pv, ref_pv_std)
        assert np.all(np.abs(d - ref_d) < 0.25 * 1.96 * ref_d_std), (fmt, d - ref_d, ref_d_std)
        assert np.allclose(pv_std, ref_pv_std, rtol=0.05) and np.allclose(d_std, ref_d_std, rtol=0.25)
        assert _verdicts(ident) == _verdicts(reference), fmt
        kinds = {(i.where, i.kind.split(" in ")[0]) for i in ident.aligned.issues if i.signal == "can"}
        assert ("HPS_StrutRL", "counter jumps") in kinds, kinds  # the truck's dropped frames, counted


def test_a_dbc_with_another_source_address_decodes_and_the_map_selects_among_ecus(truck: TruckLog, tmp_path: Path) -> None:
    dec = can_decoder(TelemetryMap.load(PROJECT))
    base = dec.decode(_frames(truck))
    other = can_frames(truck, dec.db, dec.telemetry, source_address=0x47)  # the DBC says 0x2F
    assert (other.can_id & 0xFF == 0x47).all() and (other.can_id >> 26 == 3).all()
    dec2 = can_decoder(TelemetryMap.load(PROJECT))
    got = dec2.decode(other)
    for sid in base:
        assert np.array_equal(got[sid][1], base[sid][1]), sid
    # two ECUs sending the same PGNs: refused without a source address, selected with one
    both = FrameBatch.concat([_frames(truck), other])
    both = both.take(np.argsort(both.time_s, kind="stable"))
    path = write_frames(both, tmp_path / "two.blf")
    with pytest.raises(LogError, match=r"HPS_Strut\w+: 2 source addresses \(0x2F, 0x47: several ECUs send this PGN; "
                                       r"choose one with can.source_address in the map\)"):
        read_log_report(path, dbc=dec.telemetry.dbc)
    text = PROJECT.read_text().replace("can: {message:", "can: {source_address: 0x47, message:")
    (tmp_path / "hp_strut_ecu.dbc").write_text((MAPS_DIR / "hp_strut_ecu.dbc").read_text())
    (tmp_path / "sa.yaml").write_text(text)
    raw, _ = read_log_report(path, TelemetryMap.load(tmp_path / "sa.yaml"))
    assert np.array_equal(raw["pressure_fl"].value, base["pressure_fl"][1])


def _run(path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], *extra: str) -> tuple[int, str, str]:
    code = identify_main([str(path), "--dbc", str(MAPS_DIR / "hp_strut_ecu.dbc"), "--out", str(tmp_path / "out"),
                          "--no-figures", *extra])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _with(frames: FrameBatch, mask: np.ndarray, **changes: np.ndarray) -> FrameBatch:
    out = replace(frames, **{k: getattr(frames, k).copy() for k in ("time_s", "can_id", "dlc", "data", "error")})
    for name, value in changes.items():
        getattr(out, name)[mask] = value
    return out


def _strut_fl(frames: FrameBatch) -> np.ndarray:
    return (frames.can_id >> 8 & 0x3FFFF) == 0xFF40


def test_bad_bus_warnings_each_counted_and_the_estimates_unharmed(truck: TruckLog, reference: Identification,
                                                                  tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    frames = _frames(truck)
    fl = np.flatnonzero(_strut_fl(frames))
    few = np.zeros(frames.size, bool)
    few[fl[100:120:5]] = True  # 4 frames
    bad = _with(frames, few)
    bad.dlc[few] = 4  # a DLC shorter than the message
    crc = np.zeros(frames.size, bool)
    crc[fl[300:340:10]] = True
    bad.data[crc, 0] ^= 0x5A  # a damaged payload: the CRC no longer matches
    na = np.zeros(frames.size, bool)
    na[fl[600:603]] = True
    bad.data[na, 0:2] = 0xFF  # StrutPressFL "not available" (and the CRC of those frames fixed up)
    bad.data[na, 7] = crc8_j1850(bad.data[na], 7)
    unknown = FrameBatch(np.linspace(frames.time_s[0], frames.time_s[-1], 50), np.full(50, 0x18FEF100, np.uint32),
                         np.ones(50, bool), np.full(50, 8, np.uint8), np.zeros((50, 8), np.uint8), np.zeros(50, bool),
                         np.zeros(50, bool))
    allf = FrameBatch.concat([bad, unknown])
    order = np.argsort(allf.time_s, kind="stable")
    k = int(np.flatnonzero(order == fl[900])[0])
    order[k], order[k + 1] = order[k + 1], order[k]  # one frame logged after the one that followed it
    path = write_frames(allf.take(order), tmp_path / "bad.blf")
    code, out, err = _run(path, tmp_path, capsys)
    assert code == 0 and err == "", err
    lines = out.splitlines()

    def line(text: str) -> str:
        found = [ln for ln in lines if text in ln]
        assert found, f"no line with {text!r} in:\n{out}"
        return found[0]

    assert line("unknown identifier").startswith("warning: bus [can]: 50 unknown identifier in ")
    assert "(ids 0x18FEF100: 50; not in the DBC, ignored)" in line("unknown identifier")
    assert line("shorter than the message").startswith("warning: HPS_StrutFL [can]: 4 frames shorter than the message")
    assert "(the DBC says 8 bytes; dropped)" in line("shorter than the message")
    assert line("failing their CRC").startswith("warning: HPS_StrutFL [can]: 4 frames failing their CRC")
    assert line("'not available'").startswith("warning: HPS_StrutFL.StrutPressFL [can]: 3 J1939 'not available' values")
    assert "frames out of time order" in line("out of time order")
    assert line("counter jumps").startswith("warning: ")
    ident = identify(path, options=IdentifyOptions(dbc=(str(MAPS_DIR / "hp_strut_ecu.dbc"),)))
    pv, _, _, _ = _estimates(ident)
    ref_pv, ref_std, _, _ = _estimates(reference)
    assert np.all(np.abs(pv - ref_pv) < 0.25 * 1.96 * ref_std)
    assert _verdicts(ident) == _verdicts(reference)


@pytest.mark.parametrize("case", ["short_dlc", "crc", "not_available", "error_value", "silence", "counter"])
def test_bad_bus_data_beyond_the_limit_is_one_error_line_and_exit_2(case: str, truck: TruckLog, tmp_path: Path,
                                                                    capsys: pytest.CaptureFixture[str]) -> None:
    frames = _frames(truck)
    fl = _strut_fl(frames)
    many = fl & (np.arange(frames.size) % 7 == 0)  # 1 in 7 of the FL frames
    bad = _with(frames, many)
    if case == "short_dlc":
        bad.dlc[many] = 6
        want = r"HPS_StrutFL: \d+ frames shorter than the message in \d+ frames .*at most 5% can be skipped"
    elif case == "crc":
        bad.data[many, 3] ^= 0x01
        want = r"HPS_StrutFL: \d+ frames failing their CRC in \d+ frames .*at most 5% can be skipped"
    elif case in ("not_available", "error_value"):
        bad.data[many, 1] = 0xFF if case == "not_available" else 0xFE
        bad.data[many, 7] = crc8_j1850(bad.data[many], 7)
        kind = "not available" if case == "not_available" else "error"
        want = rf"HPS_StrutFL.StrutPressFL: \d+ J1939 '{kind}' values in \d+ samples .*at most 5% can be skipped"
    elif case == "silence":
        t = frames.time_s - frames.time_s[0]
        bad = frames.take(np.flatnonzero((t < 5.0) | (t >= 8.0)))  # 3 s without a frame
        want = r"StrutPressFL: pressure_fl has 1 gaps, 3\.0\d+ s of .*at most 5% can be skipped"
    else:
        keep = ~(fl & (np.arange(frames.size) % 3 == 0))  # a third of the FL frames lost
        bad = frames.take(np.flatnonzero(keep))
        want = r"HPS_StrutFL: \d+ counter jumps in \d+ frames .*at most 5% can be skipped"
    code, out, err = _run(write_frames(bad, tmp_path / f"{case}.blf"), tmp_path, capsys)
    assert code == 2 and out == "", out
    assert len(err.splitlines()) == 1 and err.startswith("hp-identify: error: "), err
    assert re.search(want, err), err
    if case == "silence":  # the bus's own account of it
        dec = can_decoder(TelemetryMap.load(PROJECT))
        for batch in iter_frames(tmp_path / "silence.blf"):
            dec.decode(batch)
        (issue,) = [i for i in dec.report.issues() if i.kind == "silences"]
        assert issue.count == 1 and 2.99 < issue.first_value < 3.01
        assert "(no frame at all for over 1 s, the longest 3.0" in issue.line()


def test_pressures_squeezed_into_asc4_saturate_and_are_refused_saying_so(truck: TruckLog, tmp_path: Path,
                                                                         capsys: pytest.CaptureFixture[str]) -> None:
    side = {"fl": "FrontAxleLeft", "fr": "FrontAxleRight", "rl": "RearAxleLeft", "rr": "RearAxleRight"}
    text = J1939.read_text()
    for c in CORNER_KEYS:
        text = text.replace(f"can: {{message: HPS_Strut{c.upper()}, signal: StrutPress{c.upper()}}}",
                            f"can: {{message: ASC4, signal: BellowPress{side[c]}}}")
    for name in ("hp_strut_ecu.dbc", "j1939_suspension.dbc"):
        (tmp_path / name).write_text((MAPS_DIR / name).read_text())
    asc4 = tmp_path / "asc4.yaml"
    asc4.write_text(text)
    frames = _frames(truck, asc4)  # the ECU clips 10-15 MPa to ASC4's 6425.5 kPa
    path = write_frames(frames, tmp_path / "asc4.blf")
    code = identify_main([str(path), "--map", str(asc4), "--out", str(tmp_path / "out"), "--no-figures"])
    err = capsys.readouterr().err
    assert code == 2 and len(err.splitlines()) == 1, err
    assert re.search(r"ASC4.BellowPressFrontAxleLeft: (\d+) samples saturated in \1 samples", err), err
    assert "ASC4's bellow pressure spans 0-6425.5 kPa, made for air bellows: a hydro-pneumatic strut at 10-15 MPa " \
           "saturates it" in err


def test_the_bulk_decoder_equals_cantools_also_for_motorola_and_signed_signals(tmp_path: Path) -> None:
    import cantools

    dbc = tmp_path / "oem.dbc"
    dbc.write_text((MAPS_DIR / "hp_strut_ecu.dbc").read_text().replace(
        'BO_ 2365539631 HPS_Imu: 8 HPS_ECU', 'BO_ 1280 OEM_Strut: 8 HPS_ECU\n'
        ' SG_ OemPress : 7|16@0+ (0.01,0) [0|655.35] "bar" Vector__XXX\n'
        ' SG_ OemStroke : 23|12@0- (0.1,0) [-204.8|204.7] "mm" Vector__XXX\n'
        ' SG_ OemTemp : 40|8@1- (1,20) [-108|147] "degC" Vector__XXX\n\n'
        'BO_ 2365539631 HPS_Imu: 8 HPS_ECU'))
    mp = tmp_path / "oem.yaml"
    mp.write_text(PROJECT.read_text().replace("dbc: [hp_strut_ecu.dbc]", "dbc: [oem.dbc]")
                  .replace("{message: HPS_StrutFL, signal: StrutPressFL}", "{message: OEM_Strut, signal: OemPress}")
                  .replace("{message: HPS_Strokes, signal: StrokeFL}", "{message: OEM_Strut, signal: OemStroke}")
                  .replace("{message: HPS_StrutFL, signal: GasTempFL}", "{message: OEM_Strut, signal: OemTemp}"))
    db: Any = cantools.database.load_file(str(dbc))
    rng = np.random.default_rng(1)
    n = 400
    data = rng.integers(0, 256, (n, 8), dtype=np.uint8)
    batch = FrameBatch(np.arange(n) * 0.004, np.full(n, 1280, np.uint32), np.zeros(n, bool), np.full(n, 8, np.uint8),
                       data, np.zeros(n, bool), np.zeros(n, bool))
    dec = CanDecoder(load_dbc([dbc]), TelemetryMap.load(mp))
    got = dec.decode(batch)
    ref: list[Any] = [db.decode_message(1280, bytes(row), decode_choices=False) for row in data]
    for sid, name, si in (("pressure_fl", "OemPress", lambda x: x * 1e5), ("stroke_fl", "OemStroke", lambda x: x * 1e-3),
                          ("temperature_fl", "OemTemp", lambda x: x + 273.15)):
        t, v = got[sid]
        rows = np.round(t / 0.004).astype(int)  # the frames kept (those at the DBC range's ends are saturated: dropped)
        assert rows.size > 0.95 * n and np.allclose(v, [si(ref[i][name]) for i in rows], rtol=1e-12, atol=1e-12), sid
        lo, hi = (db.get_message_by_name("OEM_Strut").get_signal_by_name(name).minimum,
                  db.get_message_by_name("OEM_Strut").get_signal_by_name(name).maximum)
        dropped = sorted(set(range(n)) - set(rows.tolist()))
        assert all(ref[i][name] <= lo + 0.5 or ref[i][name] >= hi - 0.5 for i in dropped), sid


def test_the_bulk_blf_reader_equals_python_can_and_frames_survive_cdr(truck: TruckLog, tmp_path: Path) -> None:
    import can

    frames = _frames(truck)
    extra = FrameBatch(frames.time_s[[10, 20]] + 1e-6, np.array([0x123, 0x18FEF100], np.uint32), np.array([False, True]),
                       np.array([3, 0], np.uint8), np.zeros((2, 8), np.uint8), np.array([False, True]),
                       np.array([True, False]))
    mixed = FrameBatch.concat([frames, extra])
    mixed = mixed.take(np.argsort(mixed.time_s, kind="stable"))
    path = write_frames(mixed, tmp_path / "mixed.blf")
    fast = FrameBatch.concat(list(iter_frames(path, chunk=5000)))
    ref = FrameBatch.from_messages(list(can.BLFReader(str(path))))
    assert fast.size == ref.size == mixed.size
    assert np.max(np.abs(fast.time_s - ref.time_s)) < 1e-6
    for name in ("can_id", "extended", "dlc", "data", "error", "remote"):
        assert np.array_equal(getattr(fast, name), getattr(ref, name)), name
    cdr = [encode_frame_cdr(int(t * 1e9), "can0", int(i), bool(x), int(d), r.tobytes())
           for t, i, x, d, r in zip(frames.time_s[:50], frames.can_id, frames.extended, frames.dlc, frames.data)]
    stamps, back = decode_frame_cdr(cdr)
    assert np.array_equal(back.can_id, frames.can_id[:50]) and np.array_equal(back.data, frames.data[:50])


def test_can_map_entries_are_checked_against_the_map_rules_and_the_dbc(tmp_path: Path) -> None:
    bad = tmp_path / "m.yaml"
    bad.write_text("signals:\n  - {signal: pressure, corner: fl, can: {message: HPS_StrutFL, signal: StrutPressFL, "
                   "source_address: 300}}\n")
    with pytest.raises(ConfigError, match=r"signals\[0\]\.can\.source_address = 300 is invalid; allowed: a J1939 source"):
        TelemetryMap.load(bad)
    bad.write_text("signals:\n  - {signal: pressure, corner: fl, can: {message: HPS_StrutFL}, field: x}\n")
    with pytest.raises(ConfigError, match=r"can\.signal = None"):
        TelemetryMap.load(bad)
    bad.write_text(PROJECT.read_text().replace("message: HPS_StrutFR, signal: StrutPressFR", "message: NoSuch, signal: X")
                   .replace("dbc: [hp_strut_ecu.dbc]", f"dbc: [{MAPS_DIR / 'hp_strut_ecu.dbc'}]"))
    with pytest.raises(ConfigError, match=r"pressure_fr can\.message = 'NoSuch' is invalid; allowed: a message of the DBC "
                                          r"\(HPS_Imu, HPS_Strokes"):
        can_decoder(TelemetryMap.load(bad))
    bad.write_text("signals:\n  - {signal: pressure, corner: fl, can: {message: HPS_StrutFL, signal: StrutPressFL}}\n")
    with pytest.raises(ConfigError, match=r"stroke_fl = 'no can entry'.*a CAN entry for every signal.*also without one: pressure_fr"):
        can_decoder(TelemetryMap.load(bad), [str(MAPS_DIR / "hp_strut_ecu.dbc")])
    temp = tmp_path / "t.yaml"
    temp.write_text("signals:\n" + "".join(f"  - {{signal: temperature, corner: fl, unit: {u}}}\n" for u in ("F",)))
    spec = TelemetryMap.load(temp).specs["temperature_fl"]
    assert spec.topic == "truck/suspension/fl/temperature" and spec.type_name == "sensor_msgs/msg/Temperature"
    assert 68.0 * spec.factor + spec.si_offset == pytest.approx(293.15)
    spec_c = TelemetryMap.load(PROJECT).specs["temperature_fl"]
    assert spec_c.is_can and spec_c.unit is None  # (the DBC's degC)


def test_virtual_truck_writes_can_and_hp_identify_reads_it_through_the_j1939_map(tmp_path: Path,
                                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    blf = tmp_path / "truck.log"
    assert virtual_truck_main(["--duration-s", "6", "--rate-hz", "250", "--charge-loss", "rl=0.35", "--can", str(blf),
                               "--map", str(J1939), "--source-address", "0x30"]) == 0
    assert "wrote" in capsys.readouterr().out
    first = blf.read_text().splitlines()[0]
    assert first.startswith("(") and " can0 " in first and "30#" in first  # candump -L, the ECU at 0x30
    code = identify_main([str(blf), "--map", str(J1939), "--out", str(tmp_path / "out"), "--no-figures"])
    out = capsys.readouterr()
    assert code == 0, out.err
    assert any(ln.startswith("rl low gas charge: FAULT") for ln in out.out.splitlines()), out.out
    assert virtual_truck_main(["--can", str(tmp_path / "x.txt")]) == 2
    assert capsys.readouterr().err == ("hp-virtual-truck: error: --can = '" + str(tmp_path / "x.txt") +
                                       "' is invalid; allowed: a file ending in .blf, .asc, .log, .mf4 or .mcap\n")
