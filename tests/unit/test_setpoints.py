"""Offboard setpoints: flatness feed-forward in MAVLink frames, the outer-loop correction, the messages."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from gcs.offboard import OuterLoopGains, SetpointGenerator, attitude_target_message, position_target_message
from gcs.planning import Trajectory, Waypoints, plan_waypoints
from gcs.vehicle import default_vehicle

VEHICLE = default_vehicle()
G = VEHICLE.gravity_mps2


def _traj(frame: str = "enu") -> Trajectory:
    wp = Waypoints(
        times=np.array([0.0, 3.0, 6.0]),
        pos=np.array([[0.0, 0.0, 2.0], [4.0, 2.0, 2.5], [6.0, 6.0, 2.0]]),
        yaw=np.array([0.0, 0.7, 1.2]),
        stops=np.zeros(3, dtype=bool),
    )
    return plan_waypoints(wp, method="min_snap", yaw_method="min_jerk", frame=frame)


def test_hover_at_the_start_is_level_facing_the_mission_yaw() -> None:
    gen = SetpointGenerator(_traj(), VEHICLE)
    sp = gen.setpoint(0.0)  # at rest at the first waypoint, ENU yaw 0 = facing east
    np.testing.assert_allclose(sp.pos_ned_m, [0.0, 0.0, -2.0], atol=1e-12)  # north 0, east 0, 2 m up
    assert sp.yaw_rad == pytest.approx(math.pi / 2)
    s = math.sqrt(0.5)
    np.testing.assert_allclose(sp.q_wxyz, [s, 0.0, 0.0, s], atol=1e-9)  # heading 90°, level
    assert sp.thrust_n == pytest.approx(VEHICLE.mass_kg * G, rel=1e-9)
    assert sp.thrust_norm == pytest.approx(VEHICLE.mass_kg * G / VEHICLE.max_thrust_n, rel=1e-9)
    np.testing.assert_allclose(sp.body_rate_radps, 0.0, atol=1e-9)


@pytest.mark.parametrize("frame", ["enu", "ned"])
def test_thrust_axis_points_along_the_required_force(frame: str) -> None:
    traj = _traj(frame)
    gen = SetpointGenerator(traj, VEHICLE)
    for t in np.linspace(0.3, 5.7, 7):
        sp = gen.setpoint(float(t))
        # Independent: in NED the rotor force must be f = m (a - g e_down) + k v.
        f = (
            VEHICLE.mass_kg * (sp.acc_ned_mps2 - np.array([0.0, 0.0, G]))
            + VEHICLE.linear_drag_coeff * sp.vel_ned_mps
        )
        w, x, y, z = sp.q_wxyz
        r = np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ])  # fmt: skip
        thrust_dir = -r[:, 2]  # body FRD −z is "up" for the rotors
        np.testing.assert_allclose(thrust_dir * sp.thrust_n, f, atol=1e-9 * max(1.0, np.linalg.norm(f)))


def test_outer_loop_pulls_toward_the_reference() -> None:
    gains = OuterLoopGains(kp=4.0, kd=3.0, max_correction_mps2=50.0)
    gen = SetpointGenerator(_traj(), VEHICLE, gains)
    ref = gen.setpoint(1.5)
    est_pos = ref.pos_ned_m + np.array([0.5, 0.0, 0.0])  # 0.5 m north of where it should be
    est_vel = ref.vel_ned_mps + np.array([0.0, 0.2, 0.0])
    sp = gen.setpoint(1.5, est_pos, est_vel)
    np.testing.assert_allclose(sp.acc_ned_mps2 - ref.acc_ned_mps2, [-2.0, -0.6, 0.0], atol=1e-12)
    capped = SetpointGenerator(_traj(), VEHICLE, OuterLoopGains(kp=4.0, kd=3.0, max_correction_mps2=1.0))
    sp = capped.setpoint(1.5, est_pos, est_vel)
    assert np.linalg.norm(sp.acc_ned_mps2 - ref.acc_ned_mps2) == pytest.approx(1.0)


def test_messages_round_trip_through_the_wire() -> None:
    sp = SetpointGenerator(_traj(), VEHICLE).setpoint(2.0)
    codec = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    parser = mavlink.MAVLink(None)
    att = parser.parse_char(bytes(attitude_target_message(sp, 1234, 1, 1).pack(codec)))
    assert att.get_type() == "SET_ATTITUDE_TARGET"
    assert att.type_mask == 0
    np.testing.assert_allclose(att.q, sp.q_wxyz, atol=1e-6)
    assert att.thrust == pytest.approx(sp.thrust_norm, abs=1e-6)
    pos = parser.parse_char(bytes(position_target_message(sp, 1234, 1, 1).pack(codec)))
    assert pos.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
    assert pos.coordinate_frame == mavlink.MAV_FRAME_LOCAL_NED
    assert pos.type_mask & 512 == 0  # "force" would make PX4 reject the setpoint
    np.testing.assert_allclose([pos.x, pos.y, pos.z], sp.pos_ned_m, atol=1e-5)
    np.testing.assert_allclose([pos.afx, pos.afy, pos.afz], sp.acc_ned_mps2, atol=1e-5)
    assert pos.yaw == pytest.approx(sp.yaw_rad, abs=1e-6)
