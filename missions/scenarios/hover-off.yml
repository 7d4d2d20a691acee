# Scenario (docs/sim.md, "Scenarios"): MPC_THR_HOVER mis-set, served 15 % above the true hover thrust
# (0.443 instead of 0.385). The vehicle flies with its true thrust; a ground station that converts its
# thrust with the served value commands too much.
hover_thrust_error: 0.15
