"""What the strut-health page shows, computed without ROS (plain numpy).

* :class:`PageState`: the latest ride state per corner, the body acceleration RMS over the
  last second, the roughness of the road under the front-left wheel
  (:class:`hp_sim.roughness.ProfileRoughness`), the last run metrics and the health monitor's last message
  (or none; the payload is the monitor's estimate), as one JSON-ready snapshot, plus the
  samples for the page's plots since the previous snapshot.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hp_sim.roughness import ProfileRoughness

__all__ = ["CORNERS", "json_safe", "PageState"]

CORNERS = ("FL", "FR", "RL", "RR")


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
class PageState:
    """The page's data (see the module docstring). Times in s of the ride states' stamps."""

    rms_window_s: float = 1.0
    _rows: deque[tuple[float, float]] = field(default_factory=deque, init=False, repr=False)
    _series: list[list[float]] = field(default_factory=list, init=False, repr=False)
    latest: dict[str, Any] | None = field(default=None, init=False)
    metrics: dict[str, Any] | None = field(default=None, init=False)
    monitor: dict[str, Any] | None = field(default=None, init=False)
    monitor_topic: str = ""
    roughness: ProfileRoughness = field(default_factory=ProfileRoughness)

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
            out["road"] = {"roughness_m3": rough[0], "road_class": rough[1]}
        out["series"], self._series = self._series, []
        return out
