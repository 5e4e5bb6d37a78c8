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
# "WARN: low gas charge (-18 %)"; "STALE" while no fresh estimate exists.
string[4] verdict
# The same as diagnostic levels: 0 OK, 1 WARN, 2 ERROR, 3 STALE.
uint8[4] level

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
# Time since the newest telemetry sample the estimate used arrived [s].
float64 data_age_s
# True when every telemetry topic is live and the estimate is from this update.
bool fresh
# Why the estimate is not fresh ("" when it is): a silent topic, too little data, ...
string reason
