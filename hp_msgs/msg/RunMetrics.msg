# Metrics of one simulated run: the RMS values and constraint results of the study
# (paper eqs. 19-20), computed over the run after the warm-up.
# Corner order of every [4] array: FL, FR, RL, RR (index 0, 1, 2, 3).
# "Pooled" = root of the mean over the four corners of the squared per-corner RMS.

# stamp: time the run's metrics were computed. frame_id: unused ("").
std_msgs/Header header

# The design that was run and the run's settings (as applied, defaults filled in).
SuspensionParams params
RunSettings settings

# Number of integrator samples scored (after the warm-up), >= 1.
uint64 samples_scored

# RMS vertical body acceleration at the CG, front axle and rear axle points [m/s^2].
float64 rms_body_accel_cg_m_s2
float64 rms_body_accel_front_m_s2
float64 rms_body_accel_rear_m_s2

# ISO 2631-1 Wk frequency-weighted RMS of the vertical body acceleration at the CG
# [m/s^2] (secondary figure, reported, not optimised).
float64 rms_body_accel_cg_wk_m_s2

# RMS suspension deflection per corner and pooled [m].
float64[4] rms_deflection_m
float64 rms_deflection_pooled_m

# RMS wheel dynamic load per wheel and pooled [N].
float64[4] rms_wheel_dynamic_load_n
float64 rms_wheel_dynamic_load_pooled_n

# Largest |pitch| and |roll| over the scored part of the run [rad].
float64 max_abs_pitch_rad
float64 max_abs_roll_rad

# Time each strut spent on its bump or rebound stop during the scored part [s], >= 0.
float64[4] bump_stop_contact_time_s

# Every constraint of the study with its value, limit and margin.
ConstraintResult[] constraints

# true when every entry of constraints is satisfied.
bool feasible

# Objective J of eq. (19): 0.5*rms(a)/rms(a_0) + 0.3*rms(f)/rms(f_0) + 0.2*rms(F)/rms(F_0),
# dimensionless, lower is better, 1.0 for the baseline design on the same road
# (rms(f), rms(F) pooled over the corners).
float64 objective

# Where the model holds (hp_sim/MODEL.md, "Where the model holds"): |pitch| and |roll| at most
# 0.3 rad, every total wheel load at most 4 x its static load, every tyre in tension (total
# load < 0, lifted off: the model's tyre pulls) at most 1 % of the scored samples, every strut
# at most 5 cm into its stops. A run beyond any of them is reported with these fields; its
# numbers are not a truck's, and it never ranks as feasible (its fitness is infeasible).
# Largest total (static + dynamic) wheel load per wheel over the scored part [N].
float64[4] max_wheel_load_n
# Largest |suspension deflection| per corner over the scored part [m].
float64[4] max_abs_deflection_m
# Fraction of the scored samples with the wheel's total load below zero, per wheel, in [0, 1].
float64[4] tyre_lift_off_fraction
# true when the run stayed within every limit above.
bool model_valid
# One line per limit exceeded (value, limit, why it matters); empty when model_valid.
string[] validity_violations
