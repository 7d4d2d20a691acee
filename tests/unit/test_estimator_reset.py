"""Estimator resets: the vehicle's local frame jumps under it; the mission origin follows the frame."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from gcs.clock import ManualClock
from gcs.link.session import VehicleInfo
from gcs.offboard.flight import RESET_JUMP_M, Flight, FlightOptions
from gcs.planning import Waypoints, plan_waypoints
from gcs.vehicle import default_vehicle


class _Position:
    """A LOCAL_POSITION_NED as the session hands it over (from system 1)."""

    def __init__(self, t_s: float, pos: np.ndarray, vel: np.ndarray) -> None:
        self.time_boot_ms = round(t_s * 1000)
        self.x, self.y, self.z = (float(c) for c in pos)
        self.vx, self.vy, self.vz = (float(c) for c in vel)

    def get_type(self) -> str:
        return "LOCAL_POSITION_NED"

    def get_srcSystem(self) -> int:  # noqa: N802 (pymavlink's name)
        return 1


class _Session:
    def __init__(self) -> None:
        self.vehicle = VehicleInfo(sysid=1, compid=1, autopilot=12, vehicle_type=2)
        self.latest: dict[str, Any] = {}


def _flight() -> tuple[Flight, list[dict[str, Any]]]:
    wp = Waypoints(times=np.array([0.0, 2.0]), pos=np.array([[0.0, 0.0, 2.0], [1.0, 0.0, 2.0]]),
                   yaw=np.zeros(2), stops=np.zeros(2, dtype=bool))  # fmt: skip
    traj = plan_waypoints(wp, method="min_snap", yaw_method="min_jerk", frame="enu")
    events: list[dict[str, Any]] = []

    def record(topic: str, schema: str, msg: dict[str, Any]) -> None:
        if topic == "/events":
            events.append(msg)

    flight = Flight(_Session(), traj, default_vehicle(), FlightOptions(), ManualClock(), record=record)  # type: ignore[arg-type]
    return flight, events


def _fly_past(
    flight: Flight, start: np.ndarray, vel: np.ndarray, jump_at: int | None, jump: np.ndarray
) -> None:
    """50 reports at 50 Hz of a vehicle moving at ``vel``; from report ``jump_at`` on its frame is moved."""
    for k in range(50):
        t = 10.0 + k * 0.02
        pos = start + vel * (t - 10.0) + (jump if jump_at is not None and k >= jump_at else 0.0)
        flight._on_message(_Position(t, pos, vel))


def test_a_jump_without_motion_moves_the_origin_and_the_mission_position_stays_continuous() -> None:
    flight, events = _flight()
    jump = np.array([0.1, -0.2, 0.9])  # a height reset of 0.9 m, a little horizontal
    vel = np.array([1.0, 0.5, 0.0])
    _fly_past(flight, np.array([0.0, 0.0, -2.0]), vel, 25, jump)
    np.testing.assert_allclose(flight.origin_ned, jump, atol=1e-3)  # float32 positions, ms times
    # where the vehicle is in the mission frame: on its straight line, as if nothing had happened
    np.testing.assert_allclose(flight.last_pos_ned, np.array([0.0, 0.0, -2.0]) + vel * 0.98, atol=1e-3)
    assert len(flight.summary.estimator_resets) == 1
    assert any("estimator reset" in e["message"] for e in events)


def test_fast_real_motion_is_not_a_reset() -> None:
    flight, events = _flight()
    # 8 m/s: 0.16 m between reports, all of it explained by the reported velocity
    _fly_past(flight, np.zeros(3), np.array([8.0, 0.0, -1.0]), None, np.zeros(3))
    np.testing.assert_array_equal(flight.origin_ned, np.zeros(3))
    assert flight.summary.estimator_resets == []
    assert not events


@pytest.mark.parametrize("size_m", [0.5 * RESET_JUMP_M, 2.0 * RESET_JUMP_M])
def test_only_jumps_beyond_the_threshold_count(size_m: float) -> None:
    flight, _ = _flight()
    _fly_past(flight, np.zeros(3), np.zeros(3), 10, np.array([0.0, 0.0, size_m]))
    assert (len(flight.summary.estimator_resets) == 1) == (size_m > RESET_JUMP_M)


def test_a_gap_in_the_reports_is_not_taken_for_a_reset() -> None:
    flight, _ = _flight()
    flight._on_message(_Position(1.0, np.zeros(3), np.zeros(3)))
    flight._on_message(_Position(3.0, np.array([0.0, 0.0, -1.0]), np.zeros(3)))  # 2 s later: unknown motion
    assert flight.summary.estimator_resets == []
