# Paper figure 7: a minimum-snap trajectory with corridor constraints. `gcs figures` draws the unconstrained
# optimum, which swings far from the straight path, and the corridor-constrained one, which stays inside a
# 0.25 m tube around every segment (verified in continuous time) but runs along the corridor walls.
name: paper-fig7-corridor
planner:
  method: min_snap
  corridor: {width: 0.25, samples: 10}
waypoints:
  - {x: 0, y: 0, z: 0, t: 0}
  - {x: 2, y: 3, z: 0, t: 2}
  - {x: 5, y: 2, z: 0, t: 4}
  - {x: 6, y: 6, z: 0, t: 6}
  - {x: 9, y: 5, z: 0, t: 8}
  - {x: 10, y: 1, z: 0, t: 10}
