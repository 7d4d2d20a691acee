# Around an L-shaped yard: out along the west arm, back, and along the south arm, inside a polygon fence.
name: polygon_fence
frame: enu                 # x east, y north, z up
home: {lat: 47.3977, lon: 8.5456, alt: 488.0}
planner:
  method: min_snap
  yaw_method: min_accel
  speed: 1.5
  limits: {velocity: 4.0, acceleration: 3.0}
fence:
  polygon:                 # counter-clockwise as written (a clockwise list is reversed on loading)
    vertices: [[-1, -1], [7, -1], [7, 2], [2, 2], [2, 7], [-1, 7]]
    z: [0, 4]
  margin: 0.3
waypoints:
  - {x: 0.5, y: 0.5, z: 1.5, yaw_deg: 90}
  - {x: 0.5, y: 5.5, z: 2.0, stop: true}
  - {x: 0.5, y: 1.0, z: 2.0}
  - {x: 5.5, y: 0.5, z: 1.5, yaw_deg: 0, stop: true}
