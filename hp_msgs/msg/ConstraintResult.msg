# One constraint of a run and how far it is from its limit.
# Every constraint is of the form "value must stay at or below limit" (strictly below
# for the precharge constraint), so margin >= 0 means satisfied with that much room.

# Constraint name, one of:
#   "rms_deflection"          pooled RMS suspension deflection      <= limit travel / 3   [m]
#   "rms_wheel_dynamic_load"  pooled RMS wheel dynamic load         <= static load / 3    [N]
#   "max_abs_roll"            max |roll| over the run               <= 6 deg (0.1047 rad) [rad]
#   "max_abs_pitch"           max |pitch| over the run              <= 3 deg (0.0524 rad) [rad]
#   "precharge_fl", "precharge_fr", "precharge_rl", "precharge_rr"
#                             each strut's charge pressure < its static gas pressure
#                             (not topped out)                                          [Pa]
string name

# SI unit symbol of value, limit and margin: "m", "N", "rad" or "Pa".
string unit

# Value reached in the run, in unit.
float64 value

# The bound, in unit.
float64 limit

# limit - value, in unit: >= 0 (> 0 for a strict bound) when satisfied.
float64 margin

# true when the constraint holds.
bool satisfied
