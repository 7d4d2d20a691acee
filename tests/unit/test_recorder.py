"""The MCAP recorder: every message kind round-trips, validates against its schema, and is epoch-stamped."""

from __future__ import annotations

import base64
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gcs.clock import ManualClock, ScaledClock, WallClock, stamp
from gcs.mission import load_mission
from gcs.planning import mission_waypoints, plan_mission, plan_waypoints
from gcs.recorder import Recorder, RecorderError, check, inspect, iter_records, known_schemas
from gcs.recorder import messages as m
from gcs.recorder.reader import export_csv, flatten, repair
from tests.mcap_independent import assert_counts_match

REPO = Path(__file__).resolve().parents[2]


def _mavlink_heartbeat() -> object:
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    msg = mavlink2.MAVLink_heartbeat_message(2, 12, 1 | 128, 6 << 16, 4, 3)
    msg.pack(mav)  # fills the wire bytes and header fields
    return msg


def _every_kind(t: int) -> list[tuple[str, str, dict[str, object]]]:
    mission = load_mission(REPO / "missions" / "warehouse.yaml")
    traj = plan_mission(mission)
    q = (0.9238795, 0.0, 0.0, 0.3826834)
    return [
        ("/vehicle/pose", "foxglove.PoseInFrame", m.pose_in_frame(t, "map", (1, 2, 3), q)),
        ("/plan/path", "foxglove.PosesInFrame", m.planned_path(t, traj)),
        ("/tf", "foxglove.FrameTransform", m.frame_transform(t, "map", "base_link", (1, 2, 3), q)),
        ("/tf", "foxglove.FrameTransform", m.ned_in_map(t)),
        ("/plan/scene", "foxglove.SceneUpdate", m.plan_scene(t, traj, mission)),
        ("/events", "foxglove.Log", m.log(t, "warning", "tracking error 0.4 m", name="gcs.fly")),
        ("/home", "foxglove.LocationFix", m.location_fix(t, "map", 47.3977, 8.5456, 488.0)),
        ("/mavlink/in", "gcs.MavlinkMessage", m.mavlink_record("in", _mavlink_heartbeat())),
        ("/plan/trajectory", "gcs.Trajectory", traj.to_dict()),
        ("/setpoint", "gcs.Setpoint", {
            "timestamp": stamp(t), "mode": "attitude", "t_traj_s": 1.25, "pos_ned_m": [1.0, 2.0, -3.0],
            "vel_ned_mps": [0.1, 0.2, 0.0], "acc_ned_mps2": [0.0, 0.0, 0.1], "yaw_rad": 0.3,
            "yaw_rate_radps": 0.0, "q_wxyz": list(q), "body_rate_radps": [0.0, 0.1, 0.0], "thrust_norm": 0.41,
        }),
        ("/telemetry", "gcs.Telemetry", {
            "timestamp": stamp(t), "pos_ned_m": [1.0, 2.0, -3.0], "vel_ned_mps": [0.0, 0.0, 0.0],
            "q_wxyz": list(q), "body_rate_radps": [0.0, 0.0, 0.0], "mode": "OFFBOARD", "armed": True,
        }),
        ("/estimate", "gcs.StateEstimate", {
            "timestamp": stamp(t), "pos_ned_m": [1.0, 2.0, -3.0], "vel_ned_mps": [0.0, 0.0, 0.0],
            "q_wxyz": list(q), "body_rate_radps": [0.0, 0.0, 0.0], "cov_diag": [0.01] * 6,
        }),
        ("/tracking_error", "gcs.TrackingError", {
            "timestamp": stamp(t), "pos_error_m": [0.1, 0.0, 0.0], "norm_m": 0.1,
            "vel_error_mps": [0.0, 0.0, 0.0], "phase": "trajectory",
        }),
        ("/estimate/disturbance", "gcs.Disturbance", {
            "timestamp": stamp(t), "disturbance_ned_mps2": [0.4, -0.1, 0.0], "thrust_scale": 0.97,
            "hover_thrust": 0.4, "drag_n_per_mps": 0.2, "disturbance_sd_mps2": [0.1, 0.1, 0.1],
            "thrust_scale_sd": 0.01,
        }),
        ("/sim/truth", "gcs.GroundTruth", {
            "timestamp": stamp(t), "pos_m": [1.0, 2.0, 3.0], "vel_mps": [0.0, 0.0, 0.0], "q_wxyz": list(q),
            "body_rate_radps": [0.0, 0.0, 0.0], "rotor_speed_radps": [620.0] * 4, "frame": "enu",
        }),
    ]  # fmt: skip


def test_every_message_kind_round_trips_and_validates(tmp_path: Path) -> None:
    path = tmp_path / "all.mcap"
    clock = ManualClock()
    kinds = _every_kind(clock.now_ns())
    with Recorder(path, clock=clock) as rec:
        for topic, schema, msg in kinds:
            clock.advance(0.01)
            rec.write(topic, schema, msg)
    back = list(iter_records(path))
    assert [(r.topic, r.schema) for r in back] == [(t, s) for t, s, _ in kinds]
    for r, (_, _, msg) in zip(back, kinds, strict=True):
        assert r.decoded() == json.loads(json.dumps(msg))
    assert {s for _, s, _ in kinds} <= set(known_schemas())
    result = check(path)
    assert result.ok, result.problems
    assert result.messages == len(kinds)
    assert sum(assert_counts_match(path).values()) == len(kinds)


def test_check_reports_a_message_that_breaks_its_schema(tmp_path: Path) -> None:
    path = tmp_path / "bad.mcap"
    t = time.time_ns()
    bad = m.pose_in_frame(t, "map", (0, 0, 0), (1, 0, 0, 0))
    bad["pose"]["orientation"] = {"x": 0.0, "y": 0.0, "z": 0.0, "w": "one"}
    with Recorder(path, clock=WallClock()) as rec:
        rec.write("/vehicle/pose", "foxglove.PoseInFrame", bad, t)
    result = check(path)
    assert not result.ok
    assert any("pose/orientation/w" in p for p in result.problems), result.problems


def test_log_times_are_unix_epoch_and_match_the_in_message_stamps(tmp_path: Path) -> None:
    path = tmp_path / "t.mcap"
    before = time.time_ns()
    clock = ScaledClock(speed=50.0)
    with Recorder(path, clock=clock) as rec:
        for _ in range(5):
            t = clock.now_ns()
            rec.write(
                "/vehicle/pose", "foxglove.PoseInFrame", m.pose_in_frame(t, "map", (0, 0, 1), (1, 0, 0, 0)), t
            )
    after = time.time_ns()
    records = list(iter_records(path))
    for r in records:
        # A 50x simulated clock starts at the wall time: dates are real, not 1970.
        assert before <= r.log_time_ns <= before + 50 * (after - before)
        ts = r.decoded()["timestamp"]
        assert ts["sec"] * 1_000_000_000 + ts["nsec"] == r.log_time_ns
    assert inspect(path).start_ns >= before


def test_raw_mavlink_bytes_replay_to_the_same_message(tmp_path: Path) -> None:
    path = tmp_path / "mav.mcap"
    msg = _mavlink_heartbeat()
    with Recorder(path, clock=WallClock()) as rec:
        rec.write("/mavlink/in", "gcs.MavlinkMessage", m.mavlink_record("in", msg))
    (rec_back,) = list(iter_records(path))
    raw = base64.b64decode(rec_back.decoded()["raw_b64"])
    parser = mavlink2.MAVLink(None)
    parsed = parser.parse_char(raw)
    assert parsed is not None
    assert parsed.get_type() == "HEARTBEAT"
    assert parsed.custom_mode == 6 << 16
    assert rec_back.decoded()["fields"]["base_mode"] == 1 | 128


def test_unwritable_path_is_a_recorder_error(tmp_path: Path) -> None:
    with pytest.raises(RecorderError, match="cannot write the flight log"):
        Recorder(tmp_path / "missing" / "x.mcap", clock=WallClock())


def test_repair_of_a_finished_file_keeps_every_message(tmp_path: Path) -> None:
    path, fixed = tmp_path / "a.mcap", tmp_path / "b.mcap"
    with Recorder(path, clock=WallClock()) as rec:
        for i in range(300):
            rec.write("/events", "foxglove.Log", m.log(time.time_ns(), "info", f"event {i}"))
    result = repair(path, fixed)
    assert result.messages == 300
    assert check(fixed).ok
    assert assert_counts_match(fixed) == assert_counts_match(path) == {("/events", "foxglove.Log"): 300}
    assert [r.decoded()["message"] for r in iter_records(fixed)] == [f"event {i}" for i in range(300)]


def test_export_flattens_nested_fields(tmp_path: Path) -> None:
    path, out = tmp_path / "p.mcap", tmp_path / "p.csv"
    with Recorder(path, clock=WallClock()) as rec:
        for k in range(3):
            t = time.time_ns()
            rec.write(
                "/vehicle/pose", "foxglove.PoseInFrame", m.pose_in_frame(t, "map", (k, 0, 1), (1, 0, 0, 0)), t
            )
    assert export_csv(path, "/vehicle/pose", out) == 3
    lines = out.read_text().splitlines()
    header = lines[0].split(",")
    assert header[0] == "log_time_ns"
    assert "pose.position.x" in header
    xs = [float(line.split(",")[header.index("pose.position.x")]) for line in lines[1:]]
    assert xs == [0.0, 1.0, 2.0]
    assert flatten({"a": [1, {"b": 2}]}) == {"a.0": 1, "a.1.b": 2}


def test_scene_has_the_path_waypoints_and_corridors() -> None:
    mission = load_mission(REPO / "missions" / "warehouse.yaml")
    traj = plan_mission(mission)
    scene = m.plan_scene(0, traj, mission)
    ids = [e["id"] for e in scene["entities"]]
    assert ids == ["plan/path", "plan/waypoints", "plan/corridors", "plan/fence"]  # the hall's walls
    cubes = scene["entities"][2]["cubes"]
    assert len(cubes) == 5
    # The tube of the first (8 m, x-aligned) segment: 8 + 2·0.3 long, 0.6 wide, centred on the segment.
    assert cubes[0]["size"] == pytest.approx({"x": 8.6, "y": 0.6, "z": 0.6})
    assert cubes[0]["pose"]["position"] == pytest.approx({"x": 4.0, "y": 0.0, "z": 1.2})
    assert np.isclose(cubes[0]["color"]["a"], 0.15)


def test_planned_path_is_every_tenth_second_up_to_a_cap() -> None:
    mission = load_mission(REPO / "missions" / "warehouse.yaml")
    traj = plan_mission(mission)
    path = m.planned_path(0, traj)
    xs = np.array([p["position"]["x"] for p in path["poses"]])
    assert len(xs) == int(np.ceil(traj.duration / 0.1)) + 1
    assert xs[0] == pytest.approx(traj.position(traj.start_time)[0])
    assert xs[-1] == pytest.approx(traj.position(traj.end_time)[0])
    # A long plan (the waypoints, 2,000× slower: ~17 h) stays at the cap, still from start to end.
    wp = mission_waypoints(mission)
    long = plan_waypoints(replace(wp, times=wp.times * 2000.0), method="min_snap", yaw_method="min_jerk")
    capped = m.planned_path(0, long, max_poses=500)
    assert len(capped["poses"]) == 500
    end = capped["poses"][-1]["position"]
    assert [end["x"], end["y"], end["z"]] == pytest.approx(list(long.position(long.end_time)))


def test_scene_draws_a_polygon_fence_as_walls_and_outlines() -> None:
    import jsonschema

    mission = load_mission(REPO / "missions" / "polygon_fence.yaml")
    assert mission.fence is not None
    assert mission.fence.polygon is not None
    scene = m.plan_scene(0, plan_mission(mission), mission)
    schema = json.loads((REPO / "gcs" / "recorder" / "schemas" / "foxglove.SceneUpdate.json").read_text())
    jsonschema.validate(scene, schema)
    (fence,) = [e for e in scene["entities"] if e["id"] == "plan/fence"]
    n = len(mission.fence.polygon)
    (walls,) = fence["triangles"]
    assert len(walls["points"]) == 6 * n  # two triangles per edge
    assert {p["z"] for p in walls["points"]} == {0.0, 4.0}  # the fence's z bounds
    assert walls["color"]["a"] < 0.2  # translucent
    bottom, top, uprights = fence["lines"]
    assert [(p["x"], p["y"]) for p in bottom["points"]] == list(mission.fence.polygon)
    assert {p["z"] for p in top["points"]} == {4.0}
    assert len(uprights["points"]) == 2 * n
    assert fence["cubes"] == []
    assert fence["cylinders"] == []
