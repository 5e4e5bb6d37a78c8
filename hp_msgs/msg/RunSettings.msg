# Settings of one simulated run (an episode): how long, which road, which vehicle.
# A default-constructed RunSettings asks for the simulator's configured defaults: a zero
# number, an empty string, or (for warmup_s) a negative value means "default" as stated
# per field. Everything else about the road and vehicle is the simulator's configuration.

# Simulated duration [s], > 0; 0 = default (20 s).
float64 duration_s

# Initial part of the run left out of every RMS and maximum [s], 0 <= warmup_s < duration_s
# (0 = score the whole run); negative (the message default, -1) = default (2 s).
float64 warmup_s -1.0

# Integrator time step [s], > 0; 0 = the simulator's default step.
float64 step_s

# Forward vehicle speed u that maps the road profile to time [m/s], > 0; 0 = default (20 m/s).
float64 speed_m_s

# ISO 8608 road class, one of "A" .. "H"; "" = default ("C").
string road_class

# Seed of the road realisation. Runs with the same seed and settings see the same road
# (common random numbers), so designs are compared on identical excitation.
uint64 road_seed

# Left and right tracks: false = two independent realisations (the paper's reading),
# true = correlated tracks of one isotropic road surface.
bool correlated_tracks

# Vehicle preset: "paper" (the paper's Table 1) or "realistic" (larger body inertias);
# "" = default ("paper").
string vehicle_preset

# true: publish the run's full-rate telemetry (RoadExcitation, RideState) while it runs,
# e.g. so that a recorder logs it; false: compute the metrics only.
bool publish_telemetry
