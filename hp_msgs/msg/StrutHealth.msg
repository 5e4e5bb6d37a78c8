# A truck's struts as the strut monitor sees them from its telemetry: a rolling estimate per
# corner over the newest window, with standard errors, and the health verdict.
# Corner order of every [4] array: FL, FR, RL, RR (index 0, 1, 2, 3).
# An estimate X comes with X_std (its standard error, same unit); NaN only where the data
# cannot give it (orifice diameters without an IMU; everything before the first estimate).

# stamp: when the estimate was made (the monitor's clock). frame_id: unused ("").
std_msgs/Header header

# Corner names "fl", "fr", "rl", "rr".
string[4] corner
# Health per corner: "OK", or "<LEVEL>: <finding> (<change> %)" joined by "; ", e.g.
# "WARN: low gas charge (-18 %)"; "CANNOT TELL: <why>" when the corner's inputs are
# inconsistent; "...; orifice not assessed: <why>" when a check could not run;
# "STALE (last: ...)" while the corner has no fresh estimate.
string[4] verdict
# The same as diagnostic levels: 0 OK, 1 WARN, 2 ERROR, 3 STALE. A corner with a check that
# cannot tell or was not assessed is at least WARN: it is not vouched for.
uint8[4] level
# What each check found, per corner: "ok", "warn", "error", "cannot tell" (its inputs are
# inconsistent or fit badly), "not assessed" (an input it needs is missing), "stale" (no
# fresh estimate: the numbers are the corner's last ones), "none" (no estimate yet).
string[4] charge_state
string[4] orifice_state
# Why a check cannot tell or was not assessed, and what else the estimate rests on ("" if nothing).
string[4] corner_reason
# What each corner's estimate rests on: the samples of its window, the strut-level pressure
# fit's RMS residual, the pressure sensor noise it is compared with (the residual's white
# part), and the largest residual that still counts as a good fit [Pa].
uint32[4] samples
float64[4] pressure_fit_rms_pa
float64[4] pressure_noise_pa
float64[4] pressure_fit_limit_pa
# Age of the newest sample each corner's estimate used [s] (it grows while the corner is
# stale; infinite before its first estimate).
float64[4] corner_data_age_s

# Static gas pressure p_b (absolute) at the static ride height [Pa].
float64[4] static_pressure_pa
float64[4] static_pressure_std_pa
# Static corner load p_b * piston area [N].
float64[4] corner_load_n
float64[4] corner_load_std_n
# Gas charge p_a * V_a, the identifiable product of precharge and gas volume [J].
float64[4] charge_pv_j
float64[4] charge_pv_std_j
# Its 95 % interval (estimate -/+ 1.96 standard errors) [J], for plots with bands.
float64[4] charge_pv_low_j
float64[4] charge_pv_high_j
# The nominal design's p_a * V_a the verdict compares with [J].
float64[4] charge_pv_nominal_j
# Damping orifice diameter D_d from the body's heave equation (needs the IMU) [m].
float64[4] orifice_diameter_m
float64[4] orifice_diameter_std_m
# The nominal design's orifice diameter the verdict compares with [m].
float64[4] orifice_diameter_nominal_m

# Sprung mass (sum of the static corner loads / g) [kg].
float64 sprung_mass_kg
float64 sprung_mass_std_kg
# Payload: sprung mass minus the empty truck's (the monitor's empty_sprung_mass_kg; by
# default the configured truck's sprung mass, so this is then the change from it) [kg].
float64 payload_kg
float64 payload_std_kg

# Haul road roughness ISO 8608 G_q(n0) at n0 = 0.1 cycles/m from the strokes, with its 90 %
# interval [m^3]; NaN until the first road estimate (it needs the truck's speed).
float64 roughness_m3
float64 roughness_low_m3
float64 roughness_high_m3
# ISO 8608 class of roughness_m3 ("A" ... "H"; "" until estimated).
string road_class
# Age of the road estimate's newest stroke sample [s] (infinite until estimated).
float64 roughness_age_s

# Stamps (the telemetry's header time) of the window the corner estimates come from [s].
float64 window_start_s
float64 window_end_s
# Age of the oldest corner's newest sample [s] (see corner_data_age_s).
float64 data_age_s
# True when every corner's estimate is from this update's window (every pressure and stroke
# topic live).
bool fresh
# Why the estimate is not fresh ("" when it is): a silent topic, too little data, ...
string reason

# Real struts: the gas temperature, the stroke sensors' fixed zero, the seals.
# Gas charge p_a V_a referred to the reference temperature (reference_temperature_k, 20 C): what
# the verdict compares with the nominal design's [J]; charge_pv_j above is the charge as
# measured, at gas_temperature_k. Its standard error and 95 % interval.
float64[4] charge_pv_20c_j
float64[4] charge_pv_20c_std_j
float64[4] charge_pv_20c_low_j
float64[4] charge_pv_20c_high_j
# The gas temperature the charge was referred from: the window's mean of the corner's
# temperature topic, or the reference temperature when it has none (temperature_corrected
# false: the charge is then not temperature-corrected, as the verdict says) [K].
float64[4] gas_temperature_k
bool[4] temperature_corrected
# The temperature the charges are referred to [K] (293.15: 20 C, as the nominal charge is).
float64 reference_temperature_k
# With the stroke sensors' zero at the calibration ride height (the telemetry map's
# stroke_zero): each strut's static point on its sensor, its sag from there [m]; NaN with the
# zero at each strut's own static point.
float64[4] static_stroke_m
float64[4] static_stroke_std_m
# Seal friction of each strut from the body's heave equation (needs the IMU; NaN without) [N].
float64[4] seal_friction_n
float64[4] seal_friction_std_n
# Diagonal load skew of the static loads, (L_FL + L_RR - L_FR - L_RL) / their sum, with its
# standard error, and the skew the identified charges give (a soft strut sheds load off its
# diagonal); NaN until an estimate with all four corners.
float64 diagonal_load_skew
float64 diagonal_load_skew_std
float64 diagonal_load_skew_predicted
