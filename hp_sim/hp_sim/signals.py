"""Ride telemetry as arrays: what the simulator produces, what a log decodes to.

One channel layout serves the integrator output, the ROS ride-state message and the
offline log reader, so every metric is computed by the same code from the same arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Channels the metrics need (always recorded).
METRIC_CHANNELS = (
    "accel_cg_m_s2",
    "accel_front_m_s2",
    "accel_rear_m_s2",
    "pitch_rad",
    "roll_rad",
    "deflection_fl_m", "deflection_fr_m", "deflection_rl_m", "deflection_rr_m",
    "wheel_load_fl_n", "wheel_load_fr_n", "wheel_load_rl_n", "wheel_load_rr_n",
    "contact_fl", "contact_fr", "contact_rl", "contact_rr",
)
#: Extra channels of full telemetry (ride-state messages, Figures 7-9).
EXTRA_CHANNELS = (
    "heave_m",
    "heave_rate_m_s",
    "pitch_rate_rad_s",
    "roll_rate_rad_s",
    "deflection_rate_fl_m_s", "deflection_rate_fr_m_s", "deflection_rate_rl_m_s", "deflection_rate_rr_m_s",
    "strut_force_fl_n", "strut_force_fr_n", "strut_force_rl_n", "strut_force_rr_n",
    "gas_pressure_fl_pa", "gas_pressure_fr_pa", "gas_pressure_rl_pa", "gas_pressure_rr_pa",
)
ALL_CHANNELS = METRIC_CHANNELS + EXTRA_CHANNELS
N_METRIC = len(METRIC_CHANNELS)
N_ALL = len(ALL_CHANNELS)


def group_start(prefix: str) -> int:
    """Index of the FL channel of a per-corner group (FR, RL, RR follow)."""
    for k, name in enumerate(ALL_CHANNELS):
        if name == f"{prefix}_fl" or name.startswith(f"{prefix}_fl_"):
            return k
    raise KeyError(f"no per-corner channel group {prefix!r}")



#: Column of each single channel and of the FL channel of each per-corner group (FR, RL, RR
#: follow): what the integrator writes where.
COL_ACCEL_CG = ALL_CHANNELS.index("accel_cg_m_s2")
COL_ACCEL_FRONT = ALL_CHANNELS.index("accel_front_m_s2")
COL_ACCEL_REAR = ALL_CHANNELS.index("accel_rear_m_s2")
COL_PITCH = ALL_CHANNELS.index("pitch_rad")
COL_ROLL = ALL_CHANNELS.index("roll_rad")
COL_DEFLECTION = group_start("deflection")
COL_WHEEL_LOAD = group_start("wheel_load")
COL_CONTACT = group_start("contact")
COL_HEAVE = ALL_CHANNELS.index("heave_m")
COL_HEAVE_RATE = ALL_CHANNELS.index("heave_rate_m_s")
COL_PITCH_RATE = ALL_CHANNELS.index("pitch_rate_rad_s")
COL_ROLL_RATE = ALL_CHANNELS.index("roll_rate_rad_s")
COL_DEFLECTION_RATE = group_start("deflection_rate")
COL_STRUT_FORCE = group_start("strut_force")
COL_GAS_PRESSURE = group_start("gas_pressure")

@dataclass(frozen=True)
class RideSignals:
    """Telemetry of N designs over n samples: ``data[design, sample, channel]``.

    ``time_s`` (n,) is the sample time from the start of the run; ``data`` has
    :data:`N_METRIC` channels (metrics only) or :data:`N_ALL` (full telemetry).
    Strut force is absolute (static load included); wheel load is the dynamic part.
    """

    time_s: np.ndarray
    data: np.ndarray

    def __post_init__(self) -> None:
        if self.data.ndim != 3 or self.data.shape[2] not in (N_METRIC, N_ALL):
            raise ValueError(f"RideSignals.data shape {self.data.shape}: expected (N, n, {N_METRIC} or {N_ALL})")
        if self.time_s.shape != (self.data.shape[1],):
            raise ValueError(f"RideSignals.time_s shape {self.time_s.shape}: expected ({self.data.shape[1]},)")

    @property
    def full(self) -> bool:
        return self.data.shape[2] == N_ALL

    @property
    def n_designs(self) -> int:
        return self.data.shape[0]

    def channel(self, name: str) -> np.ndarray:
        """(N, n) array of one channel by name."""
        k = ALL_CHANNELS.index(name)
        if k >= self.data.shape[2]:
            raise KeyError(f"channel {name!r} is only in full telemetry")
        return self.data[:, :, k]

    def group(self, prefix: str) -> np.ndarray:
        """(N, n, 4) per-corner channels, e.g. ``group('deflection')`` -> FL FR RL RR."""
        k = group_start(prefix)
        if k + 4 > self.data.shape[2]:
            raise KeyError(f"channel group {prefix!r} is only in full telemetry")
        return self.data[:, :, k : k + 4]

    def select(self, rows) -> RideSignals:
        return RideSignals(self.time_s, self.data[rows].reshape((-1,) + self.data.shape[1:]))
