# Scenario (docs/sim.md, "Scenarios"): a 3 m/s wind from the west with Dryden turbulence and gusts.
wind:
  mean_ned_mps: [0.0, 3.0, 0.0]   # air moving towards the east (NED), m/s
  turbulence_mps: 0.8             # Dryden horizontal intensity σ_u = σ_v, m/s (σ_w = 0.41 m/s at 5 m)
  turbulence_model: dryden
  turbulence_height_m: 5.0        # reference height of the length scales (L_u = L_v = 36.6 m, L_w = 5 m)
  gusts_mps: 2.0                  # 1-cosine gusts of 2 m/s ...
  gust_duration_s: 2.0            # ... lasting 2 s ...
  gust_interval_s: 8.0            # ... starting every 8 s on average (Poisson), random horizontal direction
