# Scenario (docs/sim.md, "Scenarios"): the bundled vehicle flies 30 % heavier than the model gcs plans
# with (gcs's default vehicle). Its own controller and MPC_THR_HOVER (0.501) know the true mass.
#   gcs sim --scenario missions/scenarios/heavy.yml
vehicle: heavy-vehicle.yml        # relative to this file's folder
