"""A hauling truck's shift log for the windowed identification (tests and bench_identify).

The truck drives a class C road loaded (51.2 t sprung) and dumped (31.2 t) in turn, its RL
strut leaking at a known rate; its stroke sensors were zeroed once, on the nominal truck at its
nominal load (so a dumped truck reads extended, a leaking strut its sag). The load changes
between two samples, wherever that falls in a window. Written chunk by chunk as the telemetry
convention's MCAP and, optionally, as a BLF through the project's DBC (gas at 20 C).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hp_sim.config import CORNER_KEYS, TwinConfig

LOADED_KG = 51_200.0
DUMPED_KG = 31_200.0


def write_hauling_logs(duration_s: float, rate_hz: float, mcap: Path, blf: Path | None = None, *,
                       leak_per_h: float = 0.02, loaded_s: float = 240.0, dumped_s: float = 160.0) -> int:
    """The log of ``duration_s`` at ``rate_hz`` (RL losing ``leak_per_h`` of its charge an hour;
    loaded for ``loaded_s``, then dumped for ``dumped_s``, ...); the samples written."""
    import can

    from hp_bag.writer import BagWriter
    from hp_ident.can_decode import CanEncoder
    from hp_ident.logs import can_decoder
    from hp_ident.sensor_cdr import encode_fluid_pressure, encode_imu, encode_joint_state
    from hp_ident.synth import ORIGIN_NS, truck_config
    from hp_sim.faults import StrutFault
    from hp_sim.virtual_truck import SensorNoise, TruckStream

    dec = can_decoder(None)
    encoder = CanEncoder(dec.db, dec.telemetry)
    names = [f"strut_{c}" for c in CORNER_KEYS]
    leak = leak_per_h / 3600.0
    calibration = TwinConfig.default()  # the sensors' zero: the nominal truck at its nominal load
    written = 0
    with BagWriter(mcap.parent / f"{mcap.stem}_bag") as bag:
        tids = [bag.add_topic(f"/truck/suspension/{c}/pressure", "sensor_msgs/msg/FluidPressure") for c in CORNER_KEYS]
        tj = bag.add_topic("/truck/suspension/joint_states", "sensor_msgs/msg/JointState")
        ti = bag.add_topic("/truck/imu", "sensor_msgs/msg/Imu")
        blf_writer = can.BLFWriter(str(blf)) if blf is not None else None
        elapsed, k, seq = 0.0, 0, 0
        while elapsed < duration_s - 1e-9:
            loaded = k % 2 == 0
            seg = min(loaded_s if loaded else dumped_s, duration_s - elapsed)
            cfg = truck_config(TwinConfig.default(), duration_s=seg + 1.0, sprung_mass_kg=LOADED_KG if loaded else DUMPED_KG,
                               charge_loss={"rl": leak * elapsed}, road_class="C", road_seed=k)
            stream = TruckStream(cfg, [StrutFault("rl", "leak", 0.0, leak, 0.5)], SensorNoise(), rate_hz, seed=k,
                                 calibration=calibration)
            end = int(round(seg / cfg.run.step_s))
            while stream.sample < end:
                index, rows = stream.advance_to(min(stream.sample + 30_000, end))
                t_ns = ORIGIN_NS + np.round((elapsed + index * cfg.run.step_s) * 1e9).astype(np.int64)
                for stamp, row in zip(t_ns.tolist(), rows):
                    s = int(stamp)
                    for i, tid in enumerate(tids):
                        bag.write(tid, encode_fluid_pressure(s, "strut", float(row[i])), s)
                    bag.write(tj, encode_joint_state(s, "base_link", names, [float(v) for v in row[4:8]]), s)
                    bag.write(ti, encode_imu(s, "imu_link", [float(row[9]), float(row[10]), 0.0], [0.0, 0.0, float(row[8])]), s)
                if blf_writer is not None:
                    sids = ([f"pressure_{c}" for c in CORNER_KEYS] + [f"stroke_{c}" for c in CORNER_KEYS]
                            + ["accel_z", "roll_rate", "pitch_rate"])
                    t_s = t_ns * 1e-9
                    values = {sid: rows[:, j] for j, sid in enumerate(sids)}
                    values |= {f"temperature_{c}": np.full(t_s.size, 293.15) for c in CORNER_KEYS}
                    seqs = np.arange(seq, seq + t_s.size)
                    for msg in encoder.encode({sid: t_s for sid in values}, values, {sid: seqs for sid in values}).messages():
                        blf_writer.on_message_received(msg)
                    seq += t_s.size
                written += rows.size
            elapsed += seg
            k += 1
        if blf_writer is not None:
            blf_writer.stop()
    sorted((mcap.parent / f"{mcap.stem}_bag").glob("*.mcap"))[0].rename(mcap)
    return written
