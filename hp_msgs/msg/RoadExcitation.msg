# Road elevation under the four wheels at one integrator sample.
# Corner order of every [4] array: FL, FR, RL, RR (index 0, 1, 2, 3).

# stamp: time of this sample (simulation time when the run uses /clock).
# frame_id: the frame the elevations are measured in (vertical axis up), e.g. "road".
std_msgs/Header header

# Index of this sample in its road stream, starting at 0 and increasing by exactly 1 per
# sample, so a receiver can detect a lost, repeated or reordered sample.
uint64 sample_index

# Nominal time between consecutive samples [s], > 0.
float64 sample_period_s

# Vehicle forward speed used to turn the spatial profile into time [m/s], >= 0.
float64 speed_m_s

# Road elevation x_g under each wheel, from the mean road level, positive up [m].
# Typical range for an ISO class C road: about -0.06 .. 0.06 m (sigma about 0.02 m).
float64[4] elevation_m

# Time derivative of elevation_m, positive up [m/s].
float64[4] elevation_rate_m_s
