"""The bundled vehicle's autopilot state machine and MAVLink helpers, without sockets or clocks."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from sim import autopilot as ap
from sim import mavlink as mh
from sim.fence import FenceCircle, FencePolygon
from sim.interfaces import AttitudeTarget, Estimate, MotorsOff, PositionTarget, TruthState
from sim.runner import KinematicVehicle

DT = 0.01


class Flight:
    """An autopilot flying the kinematic vehicle, stepped by hand in simulated time."""

    def __init__(self, *, pos_valid_after_s: float = 0.0, **params: float) -> None:
        self.vehicle = KinematicVehicle(dt=DT, pos_valid_after_s=pos_valid_after_s)
        self.ap = ap.Autopilot()
        for name, value in params.items():
            self.ap.params[name].value = value
        self.events: list[tuple[int, str]] = []
        self.step()

    @property
    def t(self) -> float:
        return self.vehicle.t_s

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            v = self.vehicle
            v.step(self.ap.step(v.t_s, v.truth, v.estimate))
        self.events += list(self.ap.events())

    def run_for(self, seconds: float) -> None:
        self.step(round(seconds / DT))

    def run_until(self, cond: object, limit_s: float) -> float:
        """Step until ``cond()`` holds; returns the simulated time it took (fails after ``limit_s``)."""
        t0 = self.t
        for _ in range(round(limit_s / DT)):
            if cond():  # type: ignore[operator]
                return self.t - t0
            self.step()
        raise AssertionError(f"condition not met within {limit_s} s; events {self.events}")

    def cmd(self, command: int, *params: float) -> int:
        r = self.ap.command(command, params, self.t)
        self.events += list(self.ap.events())
        return r

    def stream(self, target: PositionTarget | AttitudeTarget, seconds: float) -> None:
        for _ in range(round(seconds / DT)):
            self.ap.offboard_setpoint(target, self.t)
            self.step()

    def texts(self) -> list[str]:
        return [t for _, t in self.events]


HOVER = PositionTarget(pos_ned_m=np.array([0.0, 0.0, -2.0]), yaw_rad=0.0)


def _airborne(f: Flight) -> None:
    assert f.cmd(ap.CMD_COMPONENT_ARM_DISARM, 1) == ap.ACCEPTED
    assert f.cmd(ap.CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, math.nan) == ap.ACCEPTED
    f.run_until(lambda: f.ap.mode is ap.Mode.HOLD, 10.0)


def test_px4_custom_mode_encoding() -> None:
    assert ap.Mode.OFFBOARD.custom_mode == 0x00060000
    assert ap.Mode.HOLD.custom_mode == 0x03040000
    assert ap.Mode.TAKEOFF.custom_mode == 0x02040000
    assert ap.Mode.LAND.custom_mode == 0x06040000
    for mode in ap.Mode:
        main, sub = mode.value
        assert ap.mode_from_px4(main, sub) is mode
    assert ap.mode_from_px4(4, 0) is ap.Mode.HOLD
    assert ap.mode_from_px4(2, 0) is None


def test_boots_disarmed_in_hold_with_motors_off() -> None:
    f = Flight()
    assert not f.ap.armed
    assert f.ap.mode is ap.Mode.HOLD
    assert isinstance(f.ap.last_target, MotorsOff)
    assert f.ap.armable
    assert f.ap.landed_state == ap.LANDED_ON_GROUND


def test_arming_rejected_without_position_estimate_then_accepted() -> None:
    f = Flight(pos_valid_after_s=1.0)
    assert f.ap.arming_problems() == ["no valid position estimate"]
    assert f.cmd(ap.CMD_COMPONENT_ARM_DISARM, 1) == ap.TEMPORARILY_REJECTED
    assert not f.ap.armed
    assert any("Arming denied: no valid position" in t for t in f.texts())
    f.run_for(1.0)
    assert f.cmd(ap.CMD_COMPONENT_ARM_DISARM, 1) == ap.ACCEPTED
    assert f.ap.armed


def test_forced_arming_skips_the_checks() -> None:
    f = Flight(pos_valid_after_s=1e9)
    assert f.cmd(ap.CMD_COMPONENT_ARM_DISARM, 1, ap.FORCE_MAGIC) == ap.ACCEPTED
    assert f.ap.armed
    assert "Armed (forced)" in f.texts()


def test_disarm_in_air_denied_unless_forced() -> None:
    f = Flight()
    _airborne(f)
    assert f.cmd(ap.CMD_COMPONENT_ARM_DISARM, 0) == ap.TEMPORARILY_REJECTED
    assert f.ap.armed
    assert f.cmd(ap.CMD_COMPONENT_ARM_DISARM, 0, ap.FORCE_MAGIC) == ap.ACCEPTED
    assert not f.ap.armed


def test_takeoff_climbs_to_mis_takeoff_alt_then_holds() -> None:
    f = Flight(MIS_TAKEOFF_ALT=3.0)
    assert f.cmd(ap.CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, math.nan) == ap.TEMPORARILY_REJECTED  # disarmed
    _airborne(f)
    assert "Takeoff complete" in f.texts()
    f.run_for(3.0)
    assert f.vehicle.pos[2] == pytest.approx(-3.0, abs=0.02)
    assert f.ap.landed_state == ap.LANDED_IN_AIR


def test_takeoff_param7_is_amsl_relative_to_home() -> None:
    f = Flight()
    f.ap.home_alt_m = 488.0
    f.cmd(ap.CMD_COMPONENT_ARM_DISARM, 1)
    assert f.cmd(ap.CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 489.5) == ap.ACCEPTED
    f.run_until(lambda: f.ap.mode is ap.Mode.HOLD, 10.0)
    f.run_for(2.0)
    assert f.vehicle.pos[2] == pytest.approx(-1.5, abs=0.02)
    assert f.cmd(ap.CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 400.0) == ap.DENIED


def test_land_touches_down_and_disarms_after_com_disarm_land() -> None:
    f = Flight(COM_DISARM_LAND=2.0)
    _airborne(f)
    assert f.cmd(ap.CMD_NAV_LAND) == ap.ACCEPTED
    assert f.ap.landed_state == ap.LANDED_LANDING
    f.run_until(lambda: f.vehicle.landed, 10.0)
    touchdown = f.t
    f.run_until(lambda: not f.ap.armed, 5.0)
    assert f.t - touchdown == pytest.approx(2.0, abs=2 * DT)
    assert "Disarmed (landed)" in f.texts()
    assert f.ap.mode is ap.Mode.HOLD


def test_armed_on_the_ground_without_takeoff_disarms_after_com_disarm_prflt() -> None:
    f = Flight(COM_DISARM_PRFLT=3.0)
    f.cmd(ap.CMD_COMPONENT_ARM_DISARM, 1)
    assert isinstance(f.ap.last_target, MotorsOff)
    f.step()
    assert isinstance(f.ap.last_target, AttitudeTarget)  # idle on the ground
    took = f.run_until(lambda: not f.ap.armed, 5.0)
    assert took == pytest.approx(3.0, abs=2 * DT)


def test_offboard_rejected_without_setpoint_stream() -> None:
    f = Flight()
    assert f.cmd(ap.CMD_DO_SET_MODE, 1, 6, 0) == ap.TEMPORARILY_REJECTED
    assert f.ap.mode is ap.Mode.HOLD
    assert "Offboard rejected: no setpoint stream" in f.texts()


def test_offboard_accepted_with_stream_and_follows_the_setpoint() -> None:
    f = Flight()
    _airborne(f)
    f.stream(HOVER, 0.2)
    assert f.cmd(ap.CMD_DO_SET_MODE, 1, 6, 0) == ap.ACCEPTED
    assert f.ap.mode is ap.Mode.OFFBOARD
    target = PositionTarget(pos_ned_m=np.array([1.0, 2.0, -2.0]), yaw_rad=0.5)
    f.stream(target, 5.0)
    assert f.ap.last_target is target
    np.testing.assert_allclose(f.vehicle.pos, [1.0, 2.0, -2.0], atol=0.01)


def test_a_stale_stream_does_not_allow_offboard() -> None:
    f = Flight(COM_OF_LOSS_T=1.0)
    f.stream(HOVER, 0.1)
    f.run_for(1.1)
    assert f.cmd(ap.CMD_DO_SET_MODE, 1, 6, 0) == ap.TEMPORARILY_REJECTED


@pytest.mark.parametrize(
    ("action", "mode"),
    [
        (0, ap.Mode.HOLD),
        (1, ap.Mode.HOLD),
        (2, ap.Mode.HOLD),
        (5, ap.Mode.HOLD),
        (3, ap.Mode.LAND),
        (4, ap.Mode.LAND),
    ],
)
def test_offboard_loss_fails_safe_after_com_of_loss_t(action: int, mode: ap.Mode) -> None:
    f = Flight(COM_OF_LOSS_T=0.5, COM_OBL_RC_ACT=action)
    _airborne(f)
    f.stream(HOVER, 0.5)
    f.cmd(ap.CMD_DO_SET_MODE, 1, 6, 0)
    f.stream(HOVER, 1.0)
    last = f.t - DT
    took = f.run_until(lambda: f.ap.mode is not ap.Mode.OFFBOARD, 2.0)
    assert f.t - last == pytest.approx(0.5, abs=3 * DT)  # detected within one step of going stale
    assert took <= 0.5 + 3 * DT
    assert f.ap.mode is mode
    assert f.ap.failsafe
    assert any(t.startswith("Failsafe: offboard lost") for t in f.texts())
    assert f.ap.arming_problems()  # no re-arming in failsafe


def test_offboard_loss_with_terminate_or_disarm_stops_the_motors() -> None:
    f = Flight(COM_OBL_RC_ACT=7)
    _airborne(f)
    f.stream(HOVER, 0.5)
    f.cmd(ap.CMD_DO_SET_MODE, 1, 6, 0)
    f.run_for(1.2)
    assert not f.ap.armed
    assert isinstance(f.ap.last_target, MotorsOff)


def test_failsafe_hold_lands_after_sim_fs_hold_t_and_a_user_mode_clears_it() -> None:
    f = Flight(SIM_FS_HOLD_T=2.0)
    _airborne(f)
    f.stream(HOVER, 0.5)
    f.cmd(ap.CMD_DO_SET_MODE, 1, 6, 0)
    f.run_until(lambda: f.ap.failsafe, 2.0)
    assert f.ap.mode is ap.Mode.HOLD
    took = f.run_until(lambda: f.ap.mode is ap.Mode.LAND, 3.0)
    assert took == pytest.approx(2.0, abs=2 * DT)
    assert f.cmd(ap.CMD_DO_SET_MODE, 1, 4, 3) == ap.ACCEPTED
    assert not f.ap.failsafe
    assert "Failsafe cleared" in f.texts()


def test_geofence_breach_lands() -> None:
    f = Flight(GF_MAX_HOR_DIST=3.0)
    _airborne(f)
    f.stream(HOVER, 0.2)
    f.cmd(ap.CMD_DO_SET_MODE, 1, 6, 0)
    f.stream(PositionTarget(pos_ned_m=np.array([5.0, 0.0, -2.0])), 3.0)
    assert f.ap.failsafe
    assert f.ap.failsafe_reason == "geofence breach"
    assert f.ap.mode is ap.Mode.LAND
    assert f.vehicle.pos[0] == pytest.approx(3.0, abs=0.1)


def test_geofence_box_and_ceiling() -> None:
    box = ap.GeofenceBox(-1, 1, -1, 1, -5)
    assert box.contains(np.array([0.0, 0.0, -2.0]))
    assert not box.contains(np.array([0.0, 2.0, -2.0]))
    f = Flight(GF_MAX_VER_DIST=1.0)
    f.cmd(ap.CMD_COMPONENT_ARM_DISARM, 1)
    f.cmd(ap.CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, math.nan)
    f.run_until(lambda: f.ap.failsafe, 5.0)
    assert f.ap.mode is ap.Mode.LAND


def _square(inclusion: bool, half_m: float, north_m: float = 0.0) -> FencePolygon:
    return FencePolygon(inclusion, ((north_m - half_m, -half_m), (north_m - half_m, half_m),
                                    (north_m + half_m, half_m), (north_m + half_m, -half_m)))  # fmt: skip


def test_an_uploaded_fence_refuses_arming_outside_and_lands_on_a_breach() -> None:
    f = Flight()
    f.ap.set_fence([_square(True, 4.0, north_m=20.0)], [])  # home is outside
    assert "outside geofence" in f.ap.arming_problems()
    assert f.cmd(ap.CMD_COMPONENT_ARM_DISARM, 1) == ap.TEMPORARILY_REJECTED
    assert "Arming denied: outside geofence" in f.texts()
    f.ap.set_fence([_square(True, 4.0)], [FenceCircle(False, (0.0, 10.0), 1.0)])
    assert f.ap.arming_problems() == []
    _airborne(f)
    f.stream(HOVER, 0.2)
    f.cmd(ap.CMD_DO_SET_MODE, 1, 6, 0)
    f.stream(PositionTarget(pos_ned_m=np.array([0.0, 8.0, -2.0])), 3.0)
    assert f.ap.failsafe_reason == "geofence breach"
    assert f.ap.mode is ap.Mode.LAND
    assert "Failsafe: geofence breach, land" in f.texts()
    assert f.vehicle.pos[1] == pytest.approx(4.0, abs=0.1)


def test_an_uploaded_fence_with_gf_action_0_does_not_act_and_an_empty_one_clears() -> None:
    f = Flight(GF_ACTION=0)
    _airborne(f)
    f.ap.set_fence([_square(False, 3.0)], [])  # the vehicle is in an exclusion area
    assert f.ap.geofence_breached(f.vehicle.estimate.pos_ned_m)
    f.run_for(1.0)
    assert not f.ap.failsafe
    f.ap.set_fence([], [])
    assert not f.ap.geofence_breached(f.vehicle.estimate.pos_ned_m)


def test_unknown_commands_and_modes_are_unsupported() -> None:
    f = Flight()
    assert f.cmd(31000) == ap.UNSUPPORTED
    assert f.cmd(ap.CMD_DO_SET_MODE, 1, 2, 0) == ap.UNSUPPORTED
    assert f.cmd(ap.CMD_DO_SET_MODE, 1, math.nan, 0) == ap.DENIED


# ----- MAVLink helpers --------------------------------------------------------------------------------
def _sp(mask: int, frame: int = mh.FRAME_LOCAL_NED, **kw: float) -> object:
    vals = {k: 0.0 for k in ("x", "y", "z", "vx", "vy", "vz", "afx", "afy", "afz", "yaw", "yaw_rate")}
    vals.update(kw)
    return mavlink2.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, **vals)


def test_position_setpoint_type_masks() -> None:
    here, yaw = np.array([1.0, 1.0, -2.0]), 0.0
    mavsdk = mh.position_target(_sp(0x09F8, x=1, y=2, z=-3, yaw=0.5), here, yaw)  # position + yaw
    assert isinstance(mavsdk, PositionTarget)
    assert mavsdk.pos_ned_m.tolist() == [1, 2, -3]
    assert mavsdk.vel_ned_mps is None
    assert mavsdk.acc_ned_mps2 is None
    assert mavsdk.yaw_rate_radps is None
    assert mavsdk.yaw_rad == 0.5
    no_yaw = mh.position_target(_sp(0x0DF8, x=1, y=2, z=-3, yaw=0.5), here, yaw)  # bit 1024: yaw ignored
    assert isinstance(no_yaw, PositionTarget)
    assert no_yaw.yaw_rad is None
    vel = mh.position_target(_sp(0x0DC7, vx=1, vy=2, vz=0), here, yaw)
    assert isinstance(vel, PositionTarget)
    assert vel.pos_ned_m is None
    assert vel.vel_ned_mps.tolist() == [1, 2, 0]
    assert vel.yaw_rad is None
    partial = mh.position_target(_sp(0x0DF8 | mh.POS_IGNORE_Z, x=1, y=2), here, yaw)
    assert isinstance(partial, PositionTarget)
    assert partial.pos_ned_m[:2].tolist() == [1, 2]
    assert math.isnan(partial.pos_ned_m[2])
    assert mh.position_target(_sp(mh.POS_FORCE), here, yaw) == "force setpoints are not supported"
    assert mh.position_target(_sp(0xFFF & ~mh.POS_FORCE), here, yaw) == "every field ignored"
    assert "not supported" in mh.position_target(_sp(0x0DF8, frame=6), here, yaw)
    body = mh.position_target(_sp(0x0DC7, frame=mh.FRAME_BODY_NED, vx=1.0), here, math.pi / 2)
    assert isinstance(body, PositionTarget)
    np.testing.assert_allclose(body.vel_ned_mps, [0, 1, 0], atol=1e-12)
    offset = mh.position_target(_sp(0x0DF8, frame=mh.FRAME_LOCAL_OFFSET_NED, x=1.0), here, yaw)
    assert isinstance(offset, PositionTarget)
    assert offset.pos_ned_m.tolist() == [2, 1, -2]


def test_attitude_setpoint_type_masks() -> None:
    q = [math.cos(0.1), math.sin(0.1), 0.0, 0.0]
    msg = mavlink2.MAVLink_set_attitude_target_message(0, 1, 1, 0x07, q, 0, 0, 0, 0.6)
    t = mh.attitude_target(msg)
    assert isinstance(t, AttitudeTarget)
    np.testing.assert_allclose(t.q_wxyz, q, atol=1e-7)
    assert t.body_rate_frd_radps is None
    assert t.thrust_norm == pytest.approx(0.6)
    rates = mh.attitude_target(
        mavlink2.MAVLink_set_attitude_target_message(0, 1, 1, 0x80 | 0x04, q, 1, 2, 3, 2.0)
    )
    assert isinstance(rates, AttitudeTarget)
    assert rates.q_wxyz is None
    assert rates.body_rate_frd_radps.tolist() == [1, 2, 0]
    assert rates.thrust_norm == 1.0
    bad = mavlink2.MAVLink_set_attitude_target_message(0, 1, 1, 0x07, [0, 0, 0, 0], 0, 0, 0, 0.5)
    assert mh.attitude_target(bad) == "invalid quaternion"
    every = mavlink2.MAVLink_set_attitude_target_message(0, 1, 1, 0xC7, q, 0, 0, 0, 0.5)
    assert mh.attitude_target(every) == "every field ignored"


def test_int32_params_travel_bytewise_in_the_float() -> None:
    value, ptype = mh.encode_param_value(4, ap.INT32)
    assert ptype == mavlink2.MAV_PARAM_TYPE_INT32
    assert struct.pack("<f", value) == struct.pack("<i", 4)
    assert mh.decode_param_value(value, ptype) == 4.0
    neg, _ = mh.encode_param_value(-7, ap.INT32)
    assert mh.decode_param_value(neg, mavlink2.MAV_PARAM_TYPE_INT32) == -7.0
    assert mh.encode_param_value(2.5, ap.REAL32) == (2.5, mavlink2.MAV_PARAM_TYPE_REAL32)
    assert mh.decode_param_value(2.5, mavlink2.MAV_PARAM_TYPE_REAL32) == 2.5


def test_split_frames_finds_frames_among_garbage() -> None:
    mav = mh.new_mav(1, 1)
    hb = mav.heartbeat_encode(2, 12, 1, 0, 3).pack(mav)
    parts = list(mh.split_frames(b"\x00\x01" + hb + hb[:5]))
    assert parts == [None, hb, None]
    assert list(mh.split_frames(hb + hb)) == [hb, hb]


def test_signature_checker_accepts_authentic_rejects_forged_and_replayed() -> None:
    key = bytes(range(32))
    sender = mh.new_mav(255, 190)
    sender.signing.secret_key = key
    sender.signing.sign_outgoing = True
    now = mh.signing_timestamp(1_800_000_000.0)
    sender.signing.timestamp = now
    first = sender.heartbeat_encode(6, 8, 0, 0, 0).pack(sender)
    second = sender.heartbeat_encode(6, 8, 0, 0, 0).pack(sender)
    checker = mh.SignatureChecker(key)
    assert checker.check(first, now) is None
    assert checker.check(second, now) is None
    assert checker.check(first, now) == "replay"
    forged = bytearray(sender.heartbeat_encode(6, 8, 0, 0, 0).pack(sender))
    forged[-1] ^= 0xFF
    assert checker.check(bytes(forged), now) == "bad signature"
    plain = mh.new_mav(255, 190).heartbeat_encode(6, 8, 0, 0, 0).pack(mh.new_mav(255, 190))
    assert checker.check(plain, now) == "unsigned"
    old = mh.new_mav(254, 190)
    old.signing.secret_key, old.signing.sign_outgoing, old.signing.timestamp = key, True, now - 7_000_000
    assert checker.check(old.heartbeat_encode(6, 8, 0, 0, 0).pack(old), now) == "stale timestamp"


def test_kinematic_vehicle_satisfies_the_contract() -> None:
    v = KinematicVehicle()
    assert isinstance(v.truth, TruthState)
    assert isinstance(v.estimate, Estimate)
    assert v.truth.landed
    for _ in range(100):
        v.step(MotorsOff())
    assert v.t_s == pytest.approx(0.1)
    assert v.truth.landed


def test_offboard_axes_ignored_singly_are_flown_by_velocity() -> None:
    f = Flight()
    _airborne(f)
    z_climb = PositionTarget(
        pos_ned_m=np.array([1.0, 0.0, math.nan]), vel_ned_mps=np.array([math.nan, math.nan, -0.5])
    )
    f.stream(z_climb, 0.2)
    f.cmd(ap.CMD_DO_SET_MODE, 1, 6, 0)
    z0 = f.vehicle.pos[2]
    f.stream(z_climb, 2.0)
    t = f.ap.last_target
    assert isinstance(t, PositionTarget)
    assert not np.isnan(t.pos_ned_m).any()
    assert not np.isnan(t.vel_ned_mps).any()
    assert f.vehicle.pos[0] == pytest.approx(1.0, abs=0.05)
    assert f.vehicle.pos[2] - z0 == pytest.approx(-1.0, abs=0.15)  # climbing at 0.5 m/s


def test_nan_in_unused_command_params_is_fine() -> None:
    f = Flight()
    nan = math.nan
    assert f.cmd(ap.CMD_COMPONENT_ARM_DISARM, 1, nan, nan, nan, nan, nan, nan) == ap.ACCEPTED  # MAVSDK's arm
    assert f.cmd(ap.CMD_COMPONENT_ARM_DISARM, nan) == ap.DENIED
    assert f.cmd(ap.CMD_NAV_TAKEOFF, nan, nan, nan, nan, nan, nan, nan) == ap.ACCEPTED
    assert f.cmd(ap.CMD_NAV_LAND, nan, nan, nan, nan, nan, nan, nan) == ap.ACCEPTED
    assert f.cmd(ap.CMD_DO_SET_MODE, 1, 4, 3, nan, nan, nan, nan) == ap.ACCEPTED


def test_offboard_while_disarmed_then_arm_needs_the_stream() -> None:
    f = Flight()
    f.stream(HOVER, 0.2)
    assert f.cmd(ap.CMD_DO_SET_MODE, 1, 6, 0) == ap.ACCEPTED  # allowed disarmed, like PX4
    f.run_for(1.5)
    assert f.ap.mode is ap.Mode.OFFBOARD
    assert f.cmd(ap.CMD_COMPONENT_ARM_DISARM, 1) == ap.TEMPORARILY_REJECTED
    f.stream(HOVER, 0.1)
    assert f.cmd(ap.CMD_COMPONENT_ARM_DISARM, 1) == ap.ACCEPTED
    f.stream(HOVER, 3.0)
    assert f.vehicle.pos[2] == pytest.approx(-2.0, abs=0.05)
