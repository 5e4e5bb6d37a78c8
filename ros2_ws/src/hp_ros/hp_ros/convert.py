"""Conversions between hp_msgs messages and the typed configs / results of the cores.

One place for each mapping the nodes need:

* ``SuspensionParams`` <-> :class:`hp_sim.config.CornerDesign` (per corner) or
  :class:`hp_sim.config.SuspensionDesign` (the study's axle form), the simulator's parameter
  names ``fl.charge_pressure_pa`` ..., and the ``--params-file`` text that sets them;
* ``RunSettings`` -> :class:`hp_sim.config.TwinConfig` (defaults filled in from the
  simulator's configuration) and back;
* a :class:`hp_sim.metrics.RideMetrics` row -> ``RunMetrics`` with its
  ``ConstraintResult`` list, and ``RunMetrics`` messages -> ``RideMetrics`` again, exactly
  (every float64 travels unchanged, and the margins come back through
  :mod:`hp_sim.constraints`), so a fitness computed from messages equals the library's;
* the body attitude and rates of a ride sample -> ``sensor_msgs/Imu`` conventions.

The ``RideState`` <-> telemetry channel mapping is not here: it is
:mod:`hp_ros.telemetry.ride_codec`, shared with the log reader.

Nothing here computes physics; the small kinematic helpers only change frames.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from hp_msgs.msg import ConstraintResult, RunMetrics, RunSettings, StrutHealth, StrutParams, SuspensionParams
from hp_sim.config import (
    AXLE_CORNERS,
    AXLES,
    CORNER_KEYS,
    STRUT_FIELDS,
    AnyDesign,
    ConfigError,
    CornerDesign,
    RunConfig,
    StrutDesign,
    SuspensionDesign,
    TwinConfig,
    VehicleParams,
    as_corner_design,
    strut_design,
)
from hp_sim.constraints import ConstraintRow, constraint_rows, margins_from_rows, precharge_rows
from hp_sim.metrics import RideMetrics, validity_violations
from hp_sim.signals import ALL_CHANNELS

#: The simulator's design parameters: one strut set per corner, in CornerDesign.VECTOR_NAMES
#: order (``fl.charge_pressure_pa`` ... ``rr.orifice_diameter_m``).
DESIGN_PARAMETERS = CornerDesign.VECTOR_NAMES
_PITCH, _ROLL = ALL_CHANNELS.index("pitch_rad"), ALL_CHANNELS.index("roll_rad")
_HEAVE_ACC = ALL_CHANNELS.index("accel_cg_m_s2")
_ROLL_RATE, _PITCH_RATE = ALL_CHANNELS.index("roll_rate_rad_s"), ALL_CHANNELS.index("pitch_rate_rad_s")


# ----------------------------------------------------------------------------- designs


def _fill(strut: StrutParams, design: StrutDesign) -> None:
    for name in STRUT_FIELDS:
        setattr(strut, name, float(getattr(design, name)))


def design_to_msg(design: AnyDesign) -> SuspensionParams:
    """The message of a design: the corners always, the axle fields too when the design is
    axle-symmetric (else they stay zero)."""
    corners = as_corner_design(design)
    msg = SuspensionParams()
    for key, strut in zip(CORNER_KEYS, corners.struts):
        _fill(getattr(msg, key), strut)
    if corners.axle_symmetric():
        axles = corners.axles()
        _fill(msg.front, axles.front)
        _fill(msg.rear, axles.rear)
    return msg


def _set(strut: StrutParams) -> bool:
    return any(getattr(strut, name) != 0.0 for name in STRUT_FIELDS)


def design_from_msg(msg: SuspensionParams, prefix: str = "") -> AnyDesign:
    """The design of a message (see SuspensionParams.msg): a CornerDesign when its corners are
    set, else the axle form. ConfigError naming ``prefix + 'rl.gas_volume_m3'`` (or
    ``front. ...``) for a value that is NaN, infinite or not positive, and for axle fields
    that disagree with the corners."""

    def strut(where: str, values: StrutParams) -> StrutDesign:
        try:
            return strut_design(where, *(getattr(values, name) for name in STRUT_FIELDS))
        except ConfigError as err:
            raise ConfigError(prefix + err.field, err.value, err.allowed) from None

    if not any(_set(getattr(msg, key)) for key in CORNER_KEYS):
        return SuspensionDesign(*(strut(axle, getattr(msg, axle)) for axle in AXLES))
    corners = CornerDesign(*(strut(key, getattr(msg, key)) for key in CORNER_KEYS))
    for axle in AXLES:
        given = getattr(msg, axle)
        if not _set(given):
            continue
        for c in AXLE_CORNERS[axle]:
            for name in STRUT_FIELDS:
                if getattr(given, name) != getattr(corners.struts[c], name):
                    raise ConfigError(f"{prefix}{axle}.{name}", getattr(given, name),
                                      f"0 (unset) or equal to {CORNER_KEYS[c]}.{name} = "
                                      f"{getattr(corners.struts[c], name)!r}: the corners are set")
    return corners


def params_unset(msg: SuspensionParams) -> bool:
    """True for a default-constructed SuspensionParams (every value 0): "use the design in effect"."""
    return not any(_set(getattr(msg, part)) for part in (*AXLES, *CORNER_KEYS))


def with_seal_friction(design: AnyDesign, truck: AnyDesign) -> AnyDesign:
    """``design`` with the seal friction of ``truck``'s struts: a truck's property, which a
    message or the twelve parameters (the design variables) do not carry; ``design`` itself
    when that truck's seals are frictionless (the paper's strut)."""
    friction = [s.seal_friction_n for s in as_corner_design(truck).struts]
    if not any(friction):
        return design
    return CornerDesign(*(dataclasses.replace(s, seal_friction_n=f) for s, f in zip(as_corner_design(design).struts, friction)))


def design_from_parameters(values: dict[str, float], base: AnyDesign | None = None) -> CornerDesign:
    """Design from the twelve parameter values keyed by :data:`DESIGN_PARAMETERS`; each
    strut's seal friction is ``base``'s (default: none)."""
    design = CornerDesign.from_vector([values[name] for name in DESIGN_PARAMETERS])
    return design if base is None else as_corner_design(with_seal_friction(design, base))


def design_parameters(design: AnyDesign) -> dict[str, float]:
    """The twelve parameter values of a design, keyed by :data:`DESIGN_PARAMETERS`."""
    return dict(zip(DESIGN_PARAMETERS, (float(v) for v in as_corner_design(design).to_vector())))


# ----------------------------------------------------------------------------- run settings


def settings_to_config(settings: RunSettings, base: TwinConfig) -> TwinConfig:
    """The configuration of a run asked for by ``settings``: the message's zeros, empty
    strings and negative warm-up mean "the value of ``base``" (see RunSettings.msg).

    Raises ConfigError naming ``settings.<field>``.
    """
    def pick(value: float, default: float, unset: bool) -> float:
        return default if unset else float(value)

    try:
        vehicle = base.vehicle if settings.vehicle_preset == "" else VehicleParams.preset(settings.vehicle_preset)
    except ConfigError as err:
        raise ConfigError("settings.vehicle_preset", settings.vehicle_preset, err.allowed) from None
    run_values = {
        "duration_s": pick(settings.duration_s, base.run.duration_s, settings.duration_s == 0.0),
        "warmup_s": pick(settings.warmup_s, base.run.warmup_s, settings.warmup_s < 0.0),
        "step_s": pick(settings.step_s, base.run.step_s, settings.step_s == 0.0),
    }
    road_values: dict[str, Any] = {
        "road_class": settings.road_class or base.road.road_class,
        "speed_m_s": pick(settings.speed_m_s, base.road.speed_m_s, settings.speed_m_s == 0.0),
        "road_seed": int(settings.road_seed),
        "correlated_tracks": bool(settings.correlated_tracks),
    }
    try:
        run = RunConfig(**run_values)
        road = dataclasses.replace(base.road, **road_values)
    except ConfigError as err:  # the RunSettings fields carry the config fields' names
        raise ConfigError("settings." + err.field, err.value, err.allowed) from None
    return dataclasses.replace(base, vehicle=vehicle, run=run, road=road)


def config_to_settings(config: TwinConfig, vehicle_preset: str = "", publish_telemetry: bool = False) -> RunSettings:
    """RunSettings that ask for exactly ``config``'s run and road (``vehicle_preset`` ""
    leaves the vehicle to the receiver's default)."""
    msg = RunSettings()
    msg.duration_s = float(config.run.duration_s)
    msg.warmup_s = float(config.run.warmup_s)
    msg.step_s = float(config.run.step_s)
    msg.speed_m_s = float(config.road.speed_m_s)
    msg.road_class = config.road.road_class
    msg.road_seed = int(config.road.road_seed)
    msg.correlated_tracks = bool(config.road.correlated_tracks)
    msg.vehicle_preset = vehicle_preset
    msg.publish_telemetry = bool(publish_telemetry)
    return msg


# ----------------------------------------------------------------------------- metrics

#: RunMetrics field <- RideMetrics field (same values, SI units).
METRIC_FIELDS = {
    "rms_body_accel_cg_m_s2": "accel_cg_rms_m_s2",
    "rms_body_accel_front_m_s2": "accel_front_rms_m_s2",
    "rms_body_accel_rear_m_s2": "accel_rear_rms_m_s2",
    "rms_body_accel_cg_wk_m_s2": "accel_cg_wk_rms_m_s2",
    "rms_deflection_m": "deflection_rms_m",
    "rms_deflection_pooled_m": "deflection_rms_pooled_m",
    "rms_wheel_dynamic_load_n": "wheel_load_rms_n",
    "rms_wheel_dynamic_load_pooled_n": "wheel_load_rms_pooled_n",
    "max_abs_pitch_rad": "pitch_max_abs_rad",
    "max_abs_roll_rad": "roll_max_abs_rad",
    "bump_stop_contact_time_s": "stop_contact_time_s",
    "max_wheel_load_n": "wheel_load_max_n",
    "max_abs_deflection_m": "deflection_max_abs_m",
    "tyre_lift_off_fraction": "lift_off_fraction",
}


def _constraint_msg(row: ConstraintRow) -> ConstraintResult:
    msg = ConstraintResult()
    msg.name, msg.unit = row.name, row.unit
    msg.value, msg.limit, msg.margin = float(row.value), float(row.limit), float(row.margin)
    msg.satisfied = bool(row.satisfied)
    return msg


def _row_from_msg(msg: ConstraintResult) -> ConstraintRow:
    return ConstraintRow(msg.name, msg.unit, msg.value, msg.limit, msg.satisfied)


def metrics_to_msg(
    metrics: RideMetrics,
    i: int,
    design: AnyDesign,
    config: TwinConfig,
    objective: float,
    settings: RunSettings | None = None,
) -> RunMetrics:
    """RunMetrics of run ``i`` of ``metrics`` (``design`` run with ``config``).

    ``objective`` is eq. 19 against the baseline on the same road; ``settings`` is the
    RunSettings to report (default: those of ``config``). The header stamp is left for
    the caller.
    """
    msg = RunMetrics()
    msg.params = design_to_msg(design)
    msg.settings = settings if settings is not None else config_to_settings(config)
    msg.samples_scored = int(config.run.n_steps - config.run.warmup_steps)
    for msg_field, metric_field in METRIC_FIELDS.items():
        value = np.asarray(getattr(metrics, metric_field))[i]
        setattr(msg, msg_field, [float(v) for v in value] if np.ndim(value) else float(value))
    rows = constraint_rows(metrics, i, design, config.vehicle, config.strut)
    msg.constraints = [_constraint_msg(row) for row in rows]
    msg.feasible = bool(all(row.satisfied for row in rows))
    msg.objective = float(objective)
    msg.model_valid = bool(np.asarray(metrics.model_valid)[i])
    msg.validity_violations = validity_violations(metrics, i, config.vehicle, config.strut)
    return msg


def unsimulated_metrics_msg(design: AnyDesign, config: TwinConfig, settings: RunSettings | None = None) -> RunMetrics:
    """RunMetrics of a design that was not simulated because a strut is topped out
    (p_a >= p_b): samples_scored 0, every RMS / maximum / objective NaN (there is no
    telemetry to score), the precharge rows only, feasible false."""
    msg = RunMetrics()
    msg.params = design_to_msg(design)
    msg.settings = settings if settings is not None else config_to_settings(config)
    msg.samples_scored = 0
    nan = math.nan
    for msg_field in METRIC_FIELDS:
        setattr(msg, msg_field, [nan] * 4 if isinstance(getattr(msg, msg_field), (list, np.ndarray)) else nan)
    msg.constraints = [_constraint_msg(row) for row in precharge_rows(design, config.vehicle, config.strut)]
    msg.feasible = False
    msg.objective = nan
    msg.model_valid = False
    msg.validity_violations = ["not simulated: a strut is topped out (p_a >= p_b)"]
    return msg


def is_simulated(msg: RunMetrics) -> bool:
    """False for a design that was not simulated (see :func:`unsimulated_metrics_msg`)."""
    return msg.samples_scored > 0


def metrics_from_msgs(msgs: Sequence[RunMetrics]) -> RideMetrics:
    """RideMetrics (one row per message) equal, field for field, to the metrics that
    produced the messages. Raises ValueError for a message of a design not simulated."""
    if not msgs:
        raise ValueError("metrics_from_msgs: no RunMetrics messages")
    columns: dict[str, list[Any]] = {f.name: [] for f in dataclasses.fields(RideMetrics)}
    for k, msg in enumerate(msgs):
        if not is_simulated(msg):
            raise ValueError(f"metrics[{k}]: design was not simulated (samples_scored = 0); it has no metrics")
        for msg_field, metric_field in METRIC_FIELDS.items():
            value = getattr(msg, msg_field)
            columns[metric_field].append(np.array(value, dtype=float) if np.ndim(value) else float(value))
        for name, value in margins_from_rows([_row_from_msg(c) for c in msg.constraints]).items():
            columns[name].append(value)
        columns["feasible"].append(all(c.satisfied for c in msg.constraints if c.name in (
            "rms_deflection", "rms_wheel_dynamic_load", "max_abs_roll", "max_abs_pitch")))
        columns["model_valid"].append(bool(msg.model_valid))
    arrays = {name: np.array(values, dtype=bool if name in ("feasible", "model_valid") else float)
              for name, values in columns.items()}
    return RideMetrics(**arrays)


def metrics_to_dict(msg: RunMetrics) -> dict[str, Any]:
    """JSON-ready view of a RunMetrics message (SI values, constraint table)."""
    out: dict[str, Any] = {"samples_scored": int(msg.samples_scored)}
    for msg_field in METRIC_FIELDS:
        value = getattr(msg, msg_field)
        out[msg_field] = [float(v) for v in value] if np.ndim(value) else float(value)
    out["constraints"] = [
        {"name": c.name, "unit": c.unit, "value": c.value, "limit": c.limit, "margin": c.margin, "satisfied": c.satisfied}
        for c in msg.constraints
    ]
    out["feasible"] = bool(msg.feasible)
    out["objective"] = float(msg.objective)
    out["model_valid"] = bool(msg.model_valid)
    out["validity_violations"] = list(msg.validity_violations)
    return out


# ----------------------------------------------------------------------------- Imu frames


def rep103_attitude(pitch_paper_rad: float, roll_paper_rad: float) -> tuple[float, float]:
    """(roll, pitch) in REP-103 (x forward, y left, z up; right-hand angles) from the
    paper's angles.

    The paper's pitch is positive nose down (eq. 17: the front body points move by
    -a sin(theta)); a right-hand rotation about +y (y pointing left) by +theta moves a
    point ahead of the CG, (a, 0, 0), to z = -a sin(theta): nose down too. The paper's
    roll is positive left side up (+d sin(phi) at FL, RL); a right-hand rotation about
    +x by +phi moves (0, d, 0) to z = +d sin(phi). So both signs already agree and the
    conversion is the identity; it is kept as a function so that the convention is
    stated, tested and applied in one place.
    """
    return float(roll_paper_rad), float(pitch_paper_rad)


def rpy_quaternion(roll_rad: float, pitch_rad: float, yaw_rad: float = 0.0) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of the REP-103 fixed-axis roll-pitch-yaw rotation
    R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(0.5 * roll_rad), math.sin(0.5 * roll_rad)
    cp, sp = math.cos(0.5 * pitch_rad), math.sin(0.5 * pitch_rad)
    cy, sy = math.cos(0.5 * yaw_rad), math.sin(0.5 * yaw_rad)
    return (
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    )


def body_angular_velocity(roll_rad: float, roll_rate_rad_s: float, pitch_rate_rad_s: float) -> tuple[float, float, float]:
    """Body-frame angular velocity (x, y, z) [rad/s] for roll-pitch angles with zero yaw:
    omega = R^T-mapped Euler rates, (roll_rate, cos(roll) pitch_rate, -sin(roll) pitch_rate)."""
    return (float(roll_rate_rad_s), math.cos(roll_rad) * pitch_rate_rad_s, -math.sin(roll_rad) * pitch_rate_rad_s)


def body_specific_force(roll_rad: float, pitch_rad: float, vertical_accel_m_s2: float, gravity_m_s2: float) -> tuple[float, float, float]:
    """What an accelerometer at the CG reads, in the body frame [m/s^2]: the world
    vector (0, 0, a + g) (the model has no horizontal motion) rotated by R^T."""
    f = vertical_accel_m_s2 + gravity_m_s2
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    # third row of R = Rz(0) Ry(pitch) Rx(roll), i.e. R^T (0, 0, 1)
    return (-sp * f, sr * cp * f, cr * cp * f)


def fill_imu(imu: Any, row: np.ndarray, header: Any, gravity_m_s2: float) -> Any:
    """Set a sensor_msgs/Imu ``imu`` from a full telemetry row (REP-103 body frame: what an
    IMU at the CG reads); returns it. Covariances stay unknown (zeros)."""
    roll, pitch = rep103_attitude(row[_PITCH], row[_ROLL])
    imu.header = header
    q = imu.orientation
    q.x, q.y, q.z, q.w = rpy_quaternion(roll, pitch)
    w = imu.angular_velocity
    w.x, w.y, w.z = body_angular_velocity(roll, row[_ROLL_RATE], row[_PITCH_RATE])
    a = imu.linear_acceleration
    a.x, a.y, a.z = body_specific_force(roll, pitch, row[_HEAVE_ACC], gravity_m_s2)
    return imu


#: StrutHealth's per-corner arrays, filled by :func:`_corner_health_row`.
_HEALTH_ARRAYS = ("verdict", "level", "charge_state", "orifice_state", "corner_reason", "static_pressure_pa",
                  "static_pressure_std_pa", "corner_load_n", "corner_load_std_n", "charge_pv_j", "charge_pv_std_j",
                  "charge_pv_low_j", "charge_pv_high_j", "charge_pv_nominal_j", "orifice_diameter_m",
                  "orifice_diameter_std_m", "orifice_diameter_nominal_m", "samples", "pressure_fit_rms_pa",
                  "pressure_noise_pa", "pressure_fit_limit_pa", "corner_data_age_s", "charge_pv_20c_j",
                  "charge_pv_20c_std_j", "charge_pv_20c_low_j", "charge_pv_20c_high_j", "gas_temperature_k",
                  "temperature_corrected", "static_stroke_m", "static_stroke_std_m", "seal_friction_n",
                  "seal_friction_std_n")


def _corner_health_row(c: Any, reference_temperature_k: float) -> dict[str, Any]:
    """One corner's StrutHealth entries from a :class:`hp_ident.monitor.CornerHealth` (None:
    no estimate yet); a corner that is not fresh is STALE with its last numbers."""
    nan = math.nan
    if c is None or c.charge_state == "none":
        return dict.fromkeys(_HEALTH_ARRAYS, nan) | {
            "verdict": "STALE: no estimate yet", "level": 3, "charge_state": "none", "orifice_state": "none",
            "corner_reason": "", "samples": 0, "corner_data_age_s": math.inf, "temperature_corrected": False}
    stale = not c.fresh
    d, fit = c.orifice_diameter_m, c.fit
    ref, sag, friction = c.charge_ref, c.stroke_offset_m, c.seal_friction_n
    return {
        "verdict": f"STALE (last: {c.verdict})" if stale else c.verdict, "level": 3 if stale else c.level,
        "charge_state": "stale" if stale else c.charge_state, "orifice_state": "stale" if stale else c.orifice_state,
        "corner_reason": c.reason, "static_pressure_pa": c.static_pressure_pa.value,
        "static_pressure_std_pa": c.static_pressure_pa.std, "corner_load_n": c.corner_load_n.value,
        "corner_load_std_n": c.corner_load_n.std, "charge_pv_j": c.charge_pv_j.value, "charge_pv_std_j": c.charge_pv_j.std,
        "charge_pv_low_j": c.charge_pv_j.ci95[0], "charge_pv_high_j": c.charge_pv_j.ci95[1],
        "charge_pv_nominal_j": c.charge_pv_nominal_j, "orifice_diameter_m": nan if d is None else d.value,
        "orifice_diameter_std_m": nan if d is None else d.std, "orifice_diameter_nominal_m": c.orifice_diameter_nominal_m,
        "samples": 0 if fit is None else fit.samples,
        "pressure_fit_rms_pa": nan if fit is None else fit.residual_pa,
        "pressure_noise_pa": nan if fit is None else fit.noise_pa,
        "pressure_fit_limit_pa": nan if fit is None else fit.limit_pa, "corner_data_age_s": float(c.data_age_s),
        "charge_pv_20c_j": ref.value, "charge_pv_20c_std_j": ref.std, "charge_pv_20c_low_j": ref.ci95[0],
        "charge_pv_20c_high_j": ref.ci95[1],
        "gas_temperature_k": c.gas_temperature_k if c.temperature_corrected else reference_temperature_k,
        "temperature_corrected": bool(c.temperature_corrected),
        "static_stroke_m": nan if sag is None else sag.value, "static_stroke_std_m": nan if sag is None else sag.std,
        "seal_friction_n": nan if friction is None else friction.value,
        "seal_friction_std_n": nan if friction is None else friction.std}


def strut_health_msg(est: Any, corner_names: Sequence[str], road: Any, road_age_s: float, stamp: Any) -> StrutHealth:
    """``StrutHealth`` of a :class:`hp_ident.monitor.MonitorEstimate` and the last road estimate
    (:class:`hp_sim.roughness.RoughnessEstimate` or None): NaN where nothing is estimated."""
    nan = math.nan
    msg = StrutHealth()
    msg.header.stamp = stamp
    msg.corner = list(corner_names)
    corners = est.corners if est.corners is not None else (None,) * len(corner_names)
    values: dict[str, list[Any]] = {name: [] for name in _HEALTH_ARRAYS}
    reference = float(getattr(est, "reference_temperature_k", 293.15))
    for c in corners:
        row = _corner_health_row(c, reference)
        for name in _HEALTH_ARRAYS:
            values[name].append(row[name])
    for name, column in values.items():
        setattr(msg, name, column)
    mass, payload = est.sprung_mass_kg, est.payload_kg
    msg.sprung_mass_kg, msg.sprung_mass_std_kg = (mass.value, mass.std) if mass is not None else (nan, nan)
    msg.payload_kg, msg.payload_std_kg = (payload.value, payload.std) if payload is not None else (nan, nan)
    if road is not None:
        msg.roughness_m3, (msg.roughness_low_m3, msg.roughness_high_m3) = road.roughness_m3, road.interval_m3
        msg.road_class, msg.roughness_age_s = road.road_class, float(road_age_s)
    else:
        msg.roughness_m3 = msg.roughness_low_m3 = msg.roughness_high_m3 = nan
        msg.road_class, msg.roughness_age_s = "", math.inf
    msg.reference_temperature_k = reference
    skew, given = getattr(est, "load_skew", None), getattr(est, "predicted_skew", None)
    msg.diagonal_load_skew, msg.diagonal_load_skew_std = (skew.value, skew.std) if skew is not None else (nan, nan)
    msg.diagonal_load_skew_predicted = float(given) if given is not None else nan
    msg.window_start_s, msg.window_end_s = float(est.window_start_s), float(est.window_end_s)
    msg.data_age_s, msg.fresh, msg.reason = float(est.data_age_s), bool(est.fresh), est.reason
    return msg
