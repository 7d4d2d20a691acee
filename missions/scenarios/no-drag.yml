# Scenario (docs/sim.md, "Scenarios"): a vehicle without linear air drag (k = 0 instead of 0.25 N·s/m).
vehicle: no-drag-vehicle.yml
