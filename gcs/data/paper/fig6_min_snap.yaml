# Paper figure 6: the optimal minimum-snap trajectory (7th-order polynomials):
# position, velocity, acceleration, jerk and snap.
name: paper-fig6-min-snap
planner:
  method: min_snap
waypoints:
  - {x: 0, y: 0, z: 0, t: 0}
  - {x: 2, y: 3, z: 0, t: 2}
  - {x: 5, y: 2, z: 0, t: 4}
  - {x: 6, y: 6, z: 0, t: 6}
  - {x: 9, y: 5, z: 0, t: 8}
  - {x: 10, y: 1, z: 0, t: 10}
