# One suspension design: a strut parameter set per corner (FL, FR, RL, RR).
#
# Two forms, one message:
# * per corner: fl, fr, rl, rr set, front and rear all zero: four strut sets (a real truck,
#   where one strut can leak while the other three are fine);
# * per axle (the study's six design variables):
#   front and rear set, fl .. rr all zero: front on FL and FR, rear on RL and RR.
# Both forms set is refused unless they agree. Everything zero means "the design in effect".
# Replies carry both forms: the corners always, the axles when FL = FR and RL = RR (else the
# axle fields are all zero).

# Front struts, corners FL and FR (axle form).
StrutParams front

# Rear struts, corners RL and RR (axle form).
StrutParams rear

# Front left strut.
StrutParams fl

# Front right strut.
StrutParams fr

# Rear left strut.
StrutParams rl

# Rear right strut.
StrutParams rr
