# Scenario (docs/sim.md, "Scenarios"): three times the model's linear air drag (k = 0.75 N·s/m).
vehicle: drag3x-vehicle.yml
