# Paper figure 3: one segment, rest to rest, with every interpolation method of the family:
# linear, linear with parabolic blends (LSPB), cubic, quintic and septic — position, velocity, acceleration.
name: paper-fig3-single-segment
planner:
  method: septic             # the figure overlays every method; septic is the flyable one
waypoints:
  - {x: 0, y: 0, z: 0, t: 0}
  - {x: 10, y: 0, z: 0, t: 5}
