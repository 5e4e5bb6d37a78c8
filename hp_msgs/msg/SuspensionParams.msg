# One suspension design: the two front struts (FL, FR) share one parameter set and the
# two rear struts (RL, RR) another, as in the study (six design variables in all).

# Front struts, corners FL and FR.
StrutParams front

# Rear struts, corners RL and RR.
StrutParams rear
