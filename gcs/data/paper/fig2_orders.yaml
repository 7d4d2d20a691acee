# Paper figure 2: one axis through six waypoints with polynomials of growing order.
# `gcs figures` overlays linear, cubic, quintic and septic interpolation (at rest at every waypoint, and as
# continuous optimal splines) and one global polynomial: the swing away from the straight-line path grows
# with the order — Runge's phenomenon.
name: paper-fig2-orders
planner:
  method: min_snap
waypoints:
  - {x: 0, y: 0, z: 0, t: 0}
  - {x: 2, y: 0, z: 0, t: 1}
  - {x: 1, y: 0, z: 0, t: 2}
  - {x: 3, y: 0, z: 0, t: 3}
  - {x: 2, y: 0, z: 0, t: 4}
  - {x: 4, y: 0, z: 0, t: 5}
