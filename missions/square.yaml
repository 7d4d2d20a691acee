# A 4 m square at 1.5–2 m altitude, flown as one minimum-snap trajectory.
name: square
frame: enu                 # x east, y north, z up
home: {lat: 47.3977, lon: 8.5456, alt: 488.0}
planner:
  method: min_snap
  yaw_method: min_accel
  speed: 2.0
  limits: {velocity: 5.0, acceleration: 4.0}
fence: {cylinder: {radius: 8, z: [0, 4]}, margin: 0.3}   # gcs fly also sets it on the vehicle (PX4 GF_*)
waypoints:
  - {x: 0, y: 0, z: 1.5, yaw_deg: 0, t: 0}
  - {x: 4, y: 0, z: 2.0, yaw_deg: 90, t: 3.0}
  - {x: 4, y: 4, z: 2.0, t: 6.0, stop: true}
  - {x: 0, y: 4, z: 1.5, t: 9.0}
  - {x: 0, y: 0, z: 1.5, yaw_deg: 0, t: 12.0}
