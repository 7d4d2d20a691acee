# Aisles of a warehouse: untimed waypoints flown at 1.5 m/s, kept inside a 0.3 m tube around every aisle,
# with a box over the loading bay, and the default vehicle's limits plus tilt and body-rate limits. The
# building's walls are the fence: gcs fly puts the polygon on the vehicle (the MAVLink fence protocol).
name: warehouse
frame: enu
vehicle: default
planner:
  method: min_snap
  yaw_method: min_jerk       # C⁴ yaw: continuous yaw torque
  speed: 1.5
  limits:
    velocity: 2.0
    acceleration: 3.0
    tilt_deg: 20
    body_rate_dps: 90
    thrust: {min: 0.2, max: 0.8}
  corridor: {width: 0.3, samples: 10}
fence:
  polygon:                   # the hall, its north-east corner cut off (counter-clockwise)
    vertices: [[-2, -2], [10, -2], [10, 4.5], [8.5, 8], [-2, 8]]
    z: [0, 3]                # a 3 m ceiling: the vehicle's GF_MAX_VER_DIST / FENCE_ALT_MAX
  margin: 0.5
waypoints:
  - {x: 0, y: 0, z: 1.2, yaw_deg: 0}
  - {x: 8, y: 0, z: 1.2}
  - {x: 8, y: 3, z: 1.8, yaw_deg: 90}
  - {x: 0, y: 3, z: 1.8, yaw_deg: 180}
  - {x: 0, y: 6, z: 1.2, yaw_deg: 90, corridor: {box: {x: [-0.5, 0.5], z: [1.0, 2.0]}}}
  - {x: 6, y: 6, z: 1.2, yaw_deg: 0, stop: true}
