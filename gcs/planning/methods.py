"""The planning methods by name, and the derivative each one minimises or controls.

Shared by the planner and the time optimiser (:mod:`gcs.planning.timeopt`), which both need the orders:
here, below both, so that neither imports the other.
"""

from __future__ import annotations

# The derivative each method minimises (or, for the interpolation family, the one its order controls);
# it is also the derivative whose squared integral is reported as the cost.
COST_ORDER = {
    "linear": 1,
    "lspb": 2,
    "cubic": 2,
    "quintic": 3,
    "septic": 4,
    "global_poly": 4,
    "min_accel": 2,
    "min_jerk": 3,
    "min_snap": 4,
}
# The rest-to-rest interpolants and the derivative order they bring to rest at every waypoint.
REST_ORDER = {"cubic": 2, "quintic": 3, "septic": 4}
# The minimum-derivative (optimal) methods and the derivative whose squared integral each minimises.
OPTIMAL_ORDER = {"min_accel": 2, "min_jerk": 3, "min_snap": 4}
