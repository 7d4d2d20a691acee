# A small campaign (docs/campaigns.md): the square under four scenarios, three seeds each = 12 lockstep
# flights of the bundled vehicle.
#   gcs campaign missions/campaigns/sweep.yaml --out sweep.parquet
#   gcs campaign-report sweep.parquet
name: sweep
missions: [../square.yaml]                        # relative to this file
seeds: [1, 2, 3]                                  # or {from: 1, count: 100}
scenarios:
  - {name: calm}                                  # the vehicle as modelled (sensor noise only)
  - {name: heavy, vehicle: ../scenarios/heavy-vehicle.yml}
  - {name: windy, wind: {mean_ned_mps: [2, 0, 0], gusts_mps: 1.0}}
  - {name: gusty, scenario: ../scenarios/windy.yml, hover_thrust_error: 0.05}
flight: {mode: attitude, rate_hz: 50}             # gcs fly's options for every run
