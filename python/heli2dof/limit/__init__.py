"""The physical limit: the least tracking error that any controller could reach on the rig,
with perfect knowledge of the plant and of the reference ahead. The voltages are optimised over
the rig model (eq. 1 with the amplifiers' limits, the motors' lag and dead band, the loop's
sampling and delay, the pitch stops) by direct multiple shooting with CasADi and IPOPT, for two
measures (the worst error after the move, and over the whole run), and each optimum is replayed
open loop through the plant FMU, which must reproduce its error."""
