# Design parameters of one hydro-pneumatic strut (the paper's Table 2 variables).
# SI units. The ranges below are the optimisation box of the study; a simulator rejects
# a value outside the range it enforces (NaN, inf, <= 0 always) with a reason naming the
# field, and never clips it silently.

# Gas precharge (inflation) pressure p_a of the accumulator, absolute [Pa].
# Study box 2.5e6 .. 7.5e6 Pa. Must stay below the strut's static gas pressure
# (about 12.7e6 Pa front, 13.7e6 Pa rear with the default geometry), else the strut is
# topped out at static load and the design is infeasible.
float64 charge_pressure_pa

# Gas volume V_a of the accumulator at precharge [m^3]. Study box 2.29e-3 .. 6.87e-3 m^3.
float64 gas_volume_m3

# Diameter D_d of the damping orifice [m]. Study box 2.5e-3 .. 7.5e-3 m.
float64 orifice_diameter_m
