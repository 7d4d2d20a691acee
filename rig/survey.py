"""The 14-waypoint timed survey that needs time scaling (issue 17's case), for the tests and the benchmark."""

from __future__ import annotations

from gcs.mission import Mission, parse_mission

_SURVEY = """
name: survey14
frame: enu
planner:
  method: min_snap
  yaw_method: min_jerk
  limits: LIMITS
waypoints:
  - {x: 0, y: 0, z: 2, yaw_deg: 0, t: 0}
  - {x: 5, y: 0, z: 3, yaw_deg: 0, t: 2}
  - {x: 10, y: 1, z: 3, yaw_deg: 30, t: 4}
  - {x: 15, y: 0, z: 4, yaw_deg: 60, t: 6}
  - {x: 15, y: 5, z: 4, yaw_deg: 90, t: 8, stop: true}
  - {x: 10, y: 6, z: 3, yaw_deg: 180, t: 10}
  - {x: 5, y: 5, z: 3, yaw_deg: 180, t: 12}
  - {x: 0, y: 5, z: 2, yaw_deg: 200, t: 14}
  - {x: 0, y: 10, z: 2, yaw_deg: 270, t: 16}
  - {x: 5, y: 11, z: 3, yaw_deg: 360, t: 18}
  - {x: 10, y: 10, z: 4, yaw_deg: 360, t: 20}
  - {x: 15, y: 10, z: 4, yaw_deg: 390, t: 22, stop: true}
  - {x: 15, y: 15, z: 3, yaw_deg: 450, t: 24}
  - {x: 8, y: 15, z: 2, yaw_deg: 540, t: 26}
"""


def survey(limits: str) -> Mission:
    """The survey with ``limits`` (a YAML flow mapping, e.g. ``"{velocity: 3, tilt_deg: 20}"``)."""
    return parse_mission(_SURVEY.replace("LIMITS", limits), source="survey14.yaml")
