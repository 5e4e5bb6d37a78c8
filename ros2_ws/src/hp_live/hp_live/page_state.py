"""What the strut-health page shows, computed without ROS (plain numpy).

* :class:`RoughnessEstimator`: the ISO 8608 roughness of the road under the front-left wheel
  from its elevation samples: the displacement PSD Gd(n) over the distance travelled (Hann
  windowed segments of ``segment_m``, averaged), fitted with the standard waviness 2 as
  Gd(n0) (n / n0)^-2 over ``band`` (cycles/m), n0 = 0.1 cycle/m; the class is the ISO 8608
  band that holds Gd(n0) (A: < 32e-6 m^3, each class 4 x the one before).
* :class:`PageState`: the latest ride state per corner, the body acceleration RMS over the
  last second, the roughness, the last run metrics and the health monitor's last message
  (or none; the payload is the monitor's estimate), as one JSON-ready snapshot, plus the
  samples for the page's plots since the previous snapshot.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["CORNERS", "ISO_CLASSES", "iso_class", "json_safe", "RoughnessEstimator", "PageState"]

CORNERS = ("FL", "FR", "RL", "RR")
#: ISO 8608 classes and the upper bound of Gd(n0) of each [m^3] (H: above G's bound).
ISO_CLASSES = "ABCDEFGH"
CLASS_UPPER_M3 = tuple(32e-6 * 4.0**k for k in range(7))
N0_CYCLES_M = 0.1


def iso_class(gd_n0_m3: float) -> str:
    """The ISO 8608 class whose band holds ``gd_n0_m3``."""
    for letter, upper in zip(ISO_CLASSES, CLASS_UPPER_M3):
        if gd_n0_m3 < upper:
            return letter
    return "H"


def json_safe(value: Any) -> Any:
    """``value`` with every non-finite float replaced by None (JSON has no NaN)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value


@dataclass
class RoughnessEstimator:
    """Gd(n0) of a road from elevation samples at a fixed spacing (see the module docstring)."""

    window_m: float = 400.0
    segment_m: float = 50.0
    band: tuple[float, float] = (0.05, 1.0)
    _z: deque[float] = field(default_factory=deque, init=False, repr=False)
    _dx: float = field(default=0.0, init=False)

    def add(self, elevation_m: float, spacing_m: float) -> None:
        """One sample, ``spacing_m`` after the previous one (a change of spacing restarts)."""
        if not (math.isfinite(elevation_m) and math.isfinite(spacing_m) and spacing_m > 0):
            return
        if self._dx and abs(spacing_m - self._dx) > 1e-9 * self._dx:
            self._z.clear()
        self._dx = spacing_m
        self._z.append(elevation_m)
        while len(self._z) * spacing_m > self.window_m:
            self._z.popleft()

    def estimate(self) -> tuple[float, str] | None:
        """(Gd(n0) [m^3], class) once two segments of road are in, else None."""
        n_seg = int(round(self.segment_m / self._dx)) if self._dx else 0
        if n_seg < 16 or len(self._z) < 2 * n_seg:
            return None
        z = np.asarray(self._z)
        window = np.hanning(n_seg)
        scale = 2.0 * self._dx / float(np.sum(window**2))  # one-sided PSD [m^2 / (cycle/m)]
        step = n_seg // 2
        psd = np.mean([np.abs(np.fft.rfft((z[i:i + n_seg] - z[i:i + n_seg].mean()) * window)) ** 2 * scale
                       for i in range(0, len(z) - n_seg + 1, step)], axis=0)
        n = np.fft.rfftfreq(n_seg, self._dx)
        sel = (n >= self.band[0]) & (n <= self.band[1])
        if not np.any(sel):
            return None
        gd_n0 = float(np.exp(np.mean(np.log(psd[sel] * (n[sel] / N0_CYCLES_M) ** 2))))  # log-mean: robust to the scatter
        return gd_n0, iso_class(gd_n0)


@dataclass
class PageState:
    """The page's data (see the module docstring). Times in s of the ride states' stamps."""

    rms_window_s: float = 1.0
    _rows: deque[tuple[float, float]] = field(default_factory=deque, init=False, repr=False)
    _series: list[list[float]] = field(default_factory=list, init=False, repr=False)
    latest: dict[str, Any] | None = field(default=None, init=False)
    metrics: dict[str, Any] | None = field(default=None, init=False)
    monitor: dict[str, Any] | None = field(default=None, init=False)
    monitor_topic: str = ""
    roughness: RoughnessEstimator = field(default_factory=RoughnessEstimator)

    def add_ride_state(self, state: dict[str, Any], history: bool = True) -> None:
        """One ride state as a dict of the RideState fields (header.stamp as sec/nanosec);
        ``history=False``: only the latest (shown), not the RMS and plot samples."""
        stamp = state["header"]["stamp"]
        t = stamp["sec"] + stamp["nanosec"] * 1e-9
        self.latest = dict(state, time_s=t, stamp_ns=stamp["sec"] * 1_000_000_000 + stamp["nanosec"])
        if not history:
            return
        self._rows.append((t, float(state["body_accel_cg_m_s2"])))
        while self._rows and self._rows[0][0] < t - self.rms_window_s:
            self._rows.popleft()
        self._series.append([round(t, 4), float(state["body_accel_cg_m_s2"]), *map(float, state["deflection_m"])])

    def add_road(self, elevation_fl_m: float, spacing_m: float) -> None:
        self.roughness.add(elevation_fl_m, spacing_m)

    def snapshot(self) -> dict[str, Any]:
        """The JSON-ready state, and the plot samples since the last snapshot (then cleared)."""
        out: dict[str, Any] = {"ride": None, "corners": [], "road": None,
                               "metrics": self.metrics, "monitor": self.monitor, "monitor_topic": self.monitor_topic}
        s = self.latest
        if s is not None:
            accel = np.array([r[1] for r in self._rows])
            out["ride"] = {"time_s": s["time_s"], "stamp_ns": s["stamp_ns"], "sample_index": s["sample_index"],
                           "body_accel_cg_m_s2": s["body_accel_cg_m_s2"],
                           "rms_body_accel_cg_m_s2": float(np.sqrt(np.mean(accel**2))) if accel.size else None,
                           "pitch_rad": s["pitch_rad"], "roll_rad": s["roll_rad"], "heave_m": s["heave_m"]}
            out["corners"] = [{"corner": c, "deflection_m": s["deflection_m"][i], "gas_pressure_pa": s["gas_pressure_pa"][i],
                               "strut_force_n": s["strut_force_n"][i], "wheel_dynamic_load_n": s["wheel_dynamic_load_n"][i],
                               "bump_stop_contact": bool(s["bump_stop_contact"][i])} for i, c in enumerate(CORNERS)]
        rough = self.roughness.estimate()
        if rough is not None:
            out["road"] = {"gd_n0_m3": rough[0], "iso_class": rough[1]}
        out["series"], self._series = self._series, []
        return out
