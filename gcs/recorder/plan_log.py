"""Writing a plan into a flight log: trajectory, 3-D scene, sampled path, home, an event."""

from __future__ import annotations

from gcs.mission import Mission
from gcs.planning.trajectory import Trajectory
from gcs.recorder import messages as m
from gcs.recorder.scene import TOPIC_TF, frame_transforms
from gcs.recorder.writer import Recorder

TOPIC_TRAJECTORY = "/plan/trajectory"
TOPIC_SCENE = "/plan/scene"
TOPIC_PATH = "/plan/path"
TOPIC_EVENTS = "/events"
TOPIC_HOME = "/home"


def record_plan(rec: Recorder, traj: Trajectory, mission: Mission | None, summary: str = "") -> None:
    """Everything needed to see a plan in Foxglove before it is flown."""
    t = rec.clock.now_ns()
    rec.write(TOPIC_TF, "foxglove.FrameTransforms", frame_transforms(t), t)  # map → map_ned
    rec.write(TOPIC_TRAJECTORY, "gcs.Trajectory", traj.to_dict(), t)
    rec.write(TOPIC_SCENE, "foxglove.SceneUpdate", m.plan_scene(t, traj, mission), t)
    rec.write(TOPIC_PATH, "foxglove.PosesInFrame", m.planned_path(t, traj), t)
    if mission is not None and mission.home is not None:
        home = mission.home
        fix = m.location_fix(t, m.frame_of(traj), home.lat_deg, home.lon_deg, home.alt_m)
        rec.write(TOPIC_HOME, "foxglove.LocationFix", fix, t)
    text = summary or f"planned {traj.method}: {traj.segment_count} segments, {traj.duration:.2f} s"
    rec.write(TOPIC_EVENTS, "foxglove.Log", m.log(t, "info", text, name="gcs.plan"), t)
