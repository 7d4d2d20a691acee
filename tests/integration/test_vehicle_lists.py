"""The plan on the vehicle's own lists, as a second ground station sees them: a real ``gcs sim`` process,
a real ``gcs fly --upload-mission`` of a mission with a polygon fence (UDP on 127.0.0.1), and a ground
link of the test's own (rig GroundLink: its own upload and download, not gcs's) that puts a mission and a
fence of "its own" on the vehicle before, reads the vehicle's lists while gcs flies, and after.

Checked: while gcs flies, the vehicle holds the plan — take-off, every waypoint where the mission file puts
it about the vehicle's origin (WGS-84 radii of curvature, not pymap3d), landing — and the fence polygon
vertex by vertex; afterwards it holds its own mission and fence again, item for item."""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rig.ports import API_PORT as API
from rig.ports import free_instance
from rig.procs import gcs_command, start_sim, stop
from rig.watch import GroundLink

REPO = Path(__file__).resolve().parents[2]
WGS84_A, WGS84_E2 = 6378137.0, 6.69437999014e-3
VERTICES = [[-2.0, -2.0], [6.0, -2.0], [7.0, 2.0], [3.0, 5.0], [-2.0, 4.0]]  # ENU, counter-clockwise
WAYPOINTS = [(0.0, 0.0, 1.5, 0.0), (4.0, 0.0, 2.0, 90.0), (4.0, 2.5, 2.0, 180.0), (0.0, 2.0, 1.5, 270.0)]
MISSION = f"""name: lists
frame: enu
planner: {{method: min_snap, yaw_method: min_accel, speed: 1.5, limits: {{velocity: 3, acceleration: 3}}}}
fence:
  polygon: {{vertices: {VERTICES}, z: [0, 4]}}
  margin: 0.3
waypoints:
""" + "".join(f"  - {{x: {x}, y: {y}, z: {z}, yaw_deg: {yaw}}}\n" for x, y, z, yaw in WAYPOINTS)


def _ned_offset_m(lat0: float, lon0: float, lat: float, lon: float) -> np.ndarray:
    phi = math.radians(lat0)
    w = math.sqrt(1.0 - WGS84_E2 * math.sin(phi) ** 2)
    return np.array([math.radians(lat - lat0) * WGS84_A * (1.0 - WGS84_E2) / w**3,
                     math.radians(lon - lon0) * WGS84_A / w * math.cos(phi)])  # fmt: skip


def _item(command: int, lat_e7: int, lon_e7: int, z: float, param1: float = 0.0) -> Any:
    frame = mavlink.MAV_FRAME_GLOBAL_INT if command >= 5000 else mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    return mavlink.MAVLink_mission_item_int_message(0, 0, 0, frame, command, 0, 1, param1, 0, 0, 0,
                                                    lat_e7, lon_e7, z)  # fmt: skip


def _rows(items: list[Any]) -> list[tuple[int, int, int, int, float]]:
    return [(int(i.command), int(i.frame), int(i.x), int(i.y), round(float(i.z), 3)) for i in items]


def test_gcs_fly_puts_the_plan_and_its_fence_on_the_vehicle_and_the_vehicle_s_own_back(
    tmp_path: Path,
) -> None:
    mission = tmp_path / "lists.yaml"
    mission.write_text(MISSION)
    instance = free_instance(180)
    ground = GroundLink.bundled(instance)
    sim = start_sim(instance, speed=2)
    fly: subprocess.Popen[str] | None = None
    try:
        assert ground.wait(lambda: ground.mode != "", 30), "no heartbeat from the vehicle"
        # The vehicle's own lists: a survey somewhere and a wide circle about home (it stands inside).
        theirs = [_item(mavlink.MAV_CMD_NAV_WAYPOINT, 473980000, 85460000, 30.0),
                  _item(mavlink.MAV_CMD_NAV_WAYPOINT, 473981000, 85461000, 35.0)]  # fmt: skip
        circle = [_item(mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 473977420, 85455940, 0.0, 200.0)]
        assert ground.upload(mavlink.MAV_MISSION_TYPE_MISSION, theirs) == mavlink.MAV_MISSION_ACCEPTED
        assert ground.upload(mavlink.MAV_MISSION_TYPE_FENCE, circle) == mavlink.MAV_MISSION_ACCEPTED
        before = (_rows(ground.download(0)), _rows(ground.download(1)))
        assert len(before[0]) == 2
        assert len(before[1]) == 1
        fly = subprocess.Popen(
            gcs_command("fly", mission, "--connect", f"udpin:127.0.0.1:{API + instance}", "--sim-speed", "2",
                        "--upload-mission", "--log", tmp_path / "lists.mcap", "--json"),
            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        assert ground.wait(lambda: ground.mode == "OFFBOARD", 60), ground.history
        during = (ground.download(0), ground.download(1))
        assert ground.wait(lambda: fly.poll() is not None, 120), "gcs fly did not finish"
        out, err = fly.communicate(timeout=10)
        assert fly.returncode == 0, err[-2000:]
        after = (_rows(ground.download(0)), _rows(ground.download(1)))
    finally:
        stop(fly, sim)
        ground.close()
    summary = json.loads(out)
    assert summary["result"] == "completed", summary["result"]
    up, polygon = summary["vehicle_mission"], summary["vehicle_fence"]["polygon"]
    assert (up["before_items"], up["verified"], up["restored"]) == (2, True, True), up
    assert (polygon["before_items"], polygon["verified"], polygon["restored"]) == (1, True, True), polygon
    # While gcs flew: the plan, about the vehicle's origin (the summary's) and the mission origin in it.
    o = summary["vehicle_mission"]["origin"]
    off = np.array(summary["origin_ned_m"][:2])

    def where(item: Any) -> np.ndarray:
        return _ned_offset_m(o["lat_deg"], o["lon_deg"], item.x * 1e-7, item.y * 1e-7) - off

    plan, fence = during
    assert [i.command for i in plan] == [22, 16, 16, 16, 16, 21]  # take-off, the 4 waypoints, land
    for item, (x, y, z, yaw) in zip(plan[1:5], WAYPOINTS, strict=True):
        np.testing.assert_allclose(where(item), [y, x], atol=0.02)  # NED (north, east) from ENU (x, y)
        assert abs(item.z - z) < 1e-3
        turn = (item.param4 - (90.0 - yaw)) % 360.0  # the compass heading of the ENU yaw
        assert min(turn, 360.0 - turn) < 1e-3
    assert plan[0].z == WAYPOINTS[0][2]
    np.testing.assert_allclose(where(plan[-1]), [WAYPOINTS[-1][1], WAYPOINTS[-1][0]], atol=0.02)
    assert [int(i.param1) for i in fence] == [len(VERTICES)] * len(VERTICES)
    for item, (x, y) in zip(fence, VERTICES, strict=True):
        assert item.command == mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
        np.testing.assert_allclose(where(item), [y, x], atol=0.02)
    # Afterwards: the vehicle's own, item for item.
    assert after == before
