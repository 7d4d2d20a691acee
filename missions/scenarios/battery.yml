# Scenario (docs/sim.md, "Scenarios"): the thrust for a given command falls by 10 % over the first 30 s
# of armed time, then stays there. The vehicle's controller is not told.
battery_sag: 0.10
battery_sag_over_s: 30.0
