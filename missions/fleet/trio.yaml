# Three vehicles in one ENU frame about one home: two fly the same line 3 m apart, half a second apart;
# the third, written inline, flies north past the lines' east ends as the others arrive there
# (gcs plan missions/fleet/trio.yaml; gcs fly missions/fleet/trio.yaml flies three bundled vehicles).
name: trio
separation_m: 1.0          # the least distance between any two vehicles, m
frame: enu
home: {lat: 47.3977, lon: 8.5456, alt: 488.0}
vehicles:
  - {id: v1, sysid: 1, mission: line.yaml, start_s: 0}
  - {id: v2, sysid: 2, mission: line.yaml, start_s: 0.5, offset: [0, 3, 0]}
  - id: v3
    sysid: 3                 # gcs fly: the bundled vehicle of instance 2; a real one: connect: "udpin:127.0.0.1:14542"
    start_s: 0
    planner: {method: min_snap, speed: 1.5, limits: {velocity: 3.0, acceleration: 3.0}}
    waypoints:
      - {x: 12, y: -4, z: 3.0, stop: true}
      - {x: 12, y: 7, z: 3.0, stop: true}
