# State of the truck body, wheels and struts at one simulator sample (7-DOF model).
# Corner order of every [4] array: FL, FR, RL, RR (index 0, 1, 2, 3).
# Positions are measured from static equilibrium, vertical axis positive up.
# Attitude: pitch_rad positive = nose down (the paper's eq. 17: the front body points
# move down by a*sin(pitch)); roll_rad positive = left side (FL, RL) up. With x forward,
# y left, z up these are right-hand rotations about +y and +x, so the signs agree
# with REP-103 pitch and roll.

# stamp: simulation time of this state. frame_id: body frame, e.g. "base_link".
std_msgs/Header header

# Index of this sample in the run, starting at 0 and increasing by exactly 1 per sample;
# equals the sample_index of the RoadExcitation sample that drove this step.
uint64 sample_index

# Vertical acceleration of the sprung body at its centre of gravity, positive up [m/s^2].
float64 body_accel_cg_m_s2

# Vertical acceleration of the body at the front axle (a ahead of the CG), positive up [m/s^2].
float64 body_accel_front_m_s2

# Vertical acceleration of the body at the rear axle (b behind the CG), positive up [m/s^2].
float64 body_accel_rear_m_s2

# Heave x_s: vertical displacement of the body CG from static equilibrium, positive up [m].
float64 heave_m

# Vertical velocity of the body CG, positive up [m/s].
float64 heave_rate_m_s

# Pitch angle theta, positive = nose down [rad]. Constraint of the study: |pitch| <= 3 deg.
float64 pitch_rad

# Pitch rate, positive = nose moving down [rad/s].
float64 pitch_rate_rad_s

# Roll angle phi, positive = left side up [rad]. Constraint of the study: |roll| <= 6 deg.
float64 roll_rad

# Roll rate, positive = left side moving up [rad/s].
float64 roll_rate_rad_s

# Suspension deflection y = x_wheel - x_body at each corner, positive = compression
# (wheel moving up towards the body) [m]. The bump and rebound stops act beyond about
# +/-0.10 m (default limit travel).
float64[4] deflection_m

# Time derivative of deflection_m, positive = compressing [m/s].
float64[4] deflection_rate_m_s

# Wheel dynamic load: tyre force minus the static wheel load, positive = more load on the
# ground [N]. Typical RMS about 1e4 N; static wheel load about 1.2e5 .. 1.3e5 N.
float64[4] wheel_dynamic_load_n

# Strut force on the body minus the strut's static share m_i*g (gas spring + damper +
# stops), positive = pushing the body up (and the wheel down) [N].
float64[4] strut_force_n

# Absolute gas pressure in each strut's accumulator [Pa]; about 1.27e7 .. 1.37e7 Pa at
# static load with the default geometry.
float64[4] gas_pressure_pa

# true while the strut is on its bump (compression) or rebound (extension) stop.
bool[4] bump_stop_contact
