# Paper figures 9 and 10: a minimum-snap trajectory through waypoints, flown by a quadrotor and its
# controller; the path, the tracking error (figure 9) and the position and velocity profiles (figure 10)
# of the flight. The paper does not give its waypoints: this is the square of missions/square.yaml (4 m
# at 1.5–2 m, a stop at the third waypoint), gcs's tracking mission, flown by `gcs figures` on the bundled
# vehicle in lockstep with a fixed seed. Figure 10 is the same flight.
name: paper-fig9-tracking
frame: enu
home: {lat: 47.3977, lon: 8.5456, alt: 488.0}
planner:
  method: min_snap
  yaw_method: min_accel
  speed: 2.0
  limits: {velocity: 5.0, acceleration: 4.0}
fence: {cylinder: {radius: 8, z: [0, 4]}, margin: 0.3}
waypoints:
  - {x: 0, y: 0, z: 1.5, yaw_deg: 0, t: 0}
  - {x: 4, y: 0, z: 2.0, yaw_deg: 90, t: 3.0}
  - {x: 4, y: 4, z: 2.0, t: 6.0, stop: true}
  - {x: 0, y: 4, z: 1.5, t: 9.0}
  - {x: 0, y: 0, z: 1.5, yaw_deg: 0, t: 12.0}
