# Paper figure 8: guided polynomials. `gcs figures` sweeps the guide weight β (0, 1, 10, 100, 1000) on this
# corridor mission: the larger β, the closer the trajectory keeps to the straight path, away from the walls,
# with velocity and acceleration continuous for every β. A second panel shows Runge's phenomenon: one
# high-order polynomial through real and virtual waypoints oscillates; guided, it does not.
name: paper-fig8-guided
planner:
  method: min_snap
  corridor: {width: 0.25, samples: 10}
  guide: {weight: 10, samples: 10}
waypoints:
  - {x: 0, y: 0, z: 0, t: 0}
  - {x: 2, y: 3, z: 0, t: 2}
  - {x: 5, y: 2, z: 0, t: 4}
  - {x: 6, y: 6, z: 0, t: 6}
  - {x: 9, y: 5, z: 0, t: 8}
  - {x: 10, y: 1, z: 0, t: 10}
