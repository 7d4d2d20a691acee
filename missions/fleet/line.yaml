# A 10 m line east at 2 m altitude, stopping at both ends: the fleet examples fly it side by side.
name: line
frame: enu
planner:
  method: min_snap
  speed: 2.0
  limits: {velocity: 4.0, acceleration: 3.0}
waypoints:
  - {x: 0, y: 0, z: 2.0, stop: true}
  - {x: 5, y: 0, z: 2.0}
  - {x: 10, y: 0, z: 2.0, stop: true}
