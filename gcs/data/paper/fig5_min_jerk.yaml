# Paper figure 5: the optimal minimum-jerk trajectory (5th-order polynomials):
# position, velocity, acceleration and jerk.
name: paper-fig5-min-jerk
planner:
  method: min_jerk
waypoints:
  - {x: 0, y: 0, z: 0, t: 0}
  - {x: 2, y: 3, z: 0, t: 2}
  - {x: 5, y: 2, z: 0, t: 4}
  - {x: 6, y: 6, z: 0, t: 6}
  - {x: 9, y: 5, z: 0, t: 8}
  - {x: 10, y: 1, z: 0, t: 10}
