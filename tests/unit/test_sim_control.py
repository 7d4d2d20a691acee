"""The bundled vehicle's controller, sensors, estimator and their composition (sim.vehicle).

Closed-loop runs go through ``SimVehicle``: the controller flies the Kalman filter's estimate from noisy
sensors, not the truth. The tracking test plans a minimum-snap trajectory with ``gcs.planning`` and takes
its feed-forward from ``gcs.flatness`` — independent code — like the paper's figures 9-10.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gcs.flatness import FlatOutputs, flat_state, mix
from gcs.planning import Trajectory, Waypoints, plan_waypoints
from gcs.vehicle import default_vehicle
from sim.controller import Controller, attitude_from_thrust_axis, quat_from_matrix
from sim.dynamics import Wind, rotation_matrix
from sim.estimator import Estimator
from sim.interfaces import AttitudeTarget, MotorsOff, PositionTarget
from sim.params import ControllerGains, VehicleParams, default_params
from sim.sensors import SensorConfig
from sim.vehicle import SimVehicle


@pytest.fixture(scope="module")
def params() -> VehicleParams:
    return default_params()


def _vehicle(params: VehicleParams, seed: int = 7, **kw: object) -> SimVehicle:
    return SimVehicle(params, ControllerGains(), np.random.default_rng(seed), **kw)  # type: ignore[arg-type]


def _angle(q1: np.ndarray, q2: np.ndarray) -> float:
    return 2.0 * math.acos(min(1.0, abs(float(np.dot(q1, q2)))))


def _quat(roll: float, pitch: float, yaw: float) -> np.ndarray:
    x, y, z, w = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_quat()
    return np.array([w, x, y, z])


# -- pieces ----------------------------------------------------------------------------------------
def test_mixer_is_eq16_as_in_gcs_flatness(params: VehicleParams, rng: np.random.Generator) -> None:
    ctl = Controller(params)
    v = default_vehicle()
    for _ in range(200):
        thrust = rng.uniform(2.0, 9.0)
        tau = rng.uniform(-1, 1, 3) * [0.05, 0.05, 0.005]
        expected = mix(thrust, tau, v, frame="ned")
        if not np.all(
            (expected >= params.rotor_speed_min_radps**2) & (expected <= params.rotor_speed_max_radps**2)
        ):
            continue
        got = np.array(ctl.mix(thrust, tau)) ** 2
        assert got == pytest.approx(expected, rel=1e-12)
        assert not ctl.saturated


def test_mixer_saturation_keeps_roll_pitch_first(params: VehicleParams) -> None:
    ctl = Controller(params)
    lo, hi = params.rotor_speed_min_radps, params.rotor_speed_max_radps
    # full thrust plus a roll torque: collective gives way, the roll torque is kept exactly
    tau = (0.2, 0.0, 0.05)
    w = np.array(ctl.mix(params.max_thrust_n, tau))
    assert ctl.saturated
    assert np.all((w >= lo - 1e-9) & (w <= hi + 1e-9))
    b, arm = params.thrust_factor, params.arm_length_m
    assert arm * b * (w[3] ** 2 - w[1] ** 2) == pytest.approx(0.2, rel=1e-9)
    # an impossible torque is scaled down, never beyond the limits
    w = np.array(ctl.mix(5.0, (5.0, -5.0, 1.0)))
    assert np.all((w >= lo - 1e-9) & (w <= hi + 1e-9))


def test_quaternion_helpers_agree_with_scipy(rng: np.random.Generator) -> None:
    for _ in range(100):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        R = np.array(rotation_matrix(q))
        assert pytest.approx(Rotation.from_quat(q[[1, 2, 3, 0]]).as_matrix(), abs=1e-12) == R
        q2 = np.array(quat_from_matrix(R.tolist()))
        assert abs(q2 @ q) == pytest.approx(1.0, abs=1e-12)
        assert q2[0] >= 0


def test_desired_attitude_is_gcs_flatness_construction(rng: np.random.Generator) -> None:
    """R_d from thrust axis and yaw matches gcs.flatness's eq. 24 (NED), also near the heading singularity."""
    v = default_vehicle()
    for k in range(50):
        acc = rng.normal(size=3) * 4.0
        if k == 0:  # horizontal thrust along the heading: the alternate construction
            acc = np.array([20.0, 0.0, v.gravity_mps2])  # f = m(a − g·e_z) = (20, 0, 0)·m
        yaw = rng.uniform(-3, 3) if k else 0.0
        z = np.zeros((1, 3))
        flat = FlatOutputs(
            pos_m=z, vel_mps=z, acc_mps2=acc[None], jerk_mps3=z, snap_mps4=z,
            yaw_rad=np.array([yaw]), yaw_rate_radps=np.zeros(1), yaw_acc_radps2=np.zeros(1), frame="ned",
        )  # fmt: skip
        st = flat_state(flat, dataclasses.replace(v, linear_drag_coeff=0.0))
        f = acc - [0.0, 0.0, v.gravity_mps2]
        bx, by, bz = attitude_from_thrust_axis(-f / np.linalg.norm(f), yaw)
        assert np.column_stack([bx, by, bz]) == pytest.approx(st.rotation[0], abs=1e-9)


# -- closed loop ----------------------------------------------------------------------------------
def test_hover_with_noisy_sensors(params: VehicleParams) -> None:
    veh = _vehicle(params)
    veh.reset((0.0, 0.0, -2.0), 0.3, hovering=True)
    target = PositionTarget(pos_ned_m=np.array([0.0, 0.0, -2.0]), yaw_rad=0.3)
    errs = []
    for _ in range(10):
        veh.advance(0.5, target)
        errs.append(np.linalg.norm(veh.truth.pos_ned_m - [0.0, 0.0, -2.0]))
    print(f"hover, noisy sensors: max position error {max(errs) * 1e3:.1f} mm")
    assert max(errs) < 0.03


def test_position_step_response(params: VehicleParams) -> None:
    """1 m north step from hover: overshoot < 5 %, within 5 cm of the target from 3 s on, mean error over
    the 8th second < 2.5 cm (sensor noise, estimator bias); lateral and vertical < 3 cm."""
    veh = _vehicle(params)
    veh.reset((0.0, 0.0, -2.0), 0.0, hovering=True)
    target = PositionTarget(pos_ned_m=np.array([1.0, 0.0, -2.0]), yaw_rad=0.0)
    xs, other, ts = [], [], []
    for _ in range(8000):
        veh.step(target)
        s = veh.dynamics.s
        xs.append(s[0])
        other.append(max(abs(s[1]), abs(s[2] + 2.0)))
        ts.append(veh.t_s)
    x, t = np.array(xs), np.array(ts)
    overshoot = x.max() - 1.0
    outside = t[np.abs(x - 1.0) > 0.05]
    settle = outside.max() if outside.size else 0.0
    final = float(np.mean(x[-1000:]))
    print(f"1 m step: overshoot {overshoot * 100:.2f} %, 5 % settling {settle:.2f} s, final {final:.4f} m")
    assert overshoot < 0.05
    assert settle < 3.0
    assert abs(final - 1.0) < 0.025
    assert max(other) < 0.03


def test_vertical_step_and_yaw_step(params: VehicleParams) -> None:
    veh = _vehicle(params)
    veh.reset((0.0, 0.0, -2.0), 0.0, hovering=True)
    target = PositionTarget(pos_ned_m=np.array([0.0, 0.0, -3.0]), yaw_rad=1.5)
    zs = []
    for _ in range(5000):
        veh.step(target)
        zs.append(veh.dynamics.s[2])
    tr = veh.truth
    yaw = math.atan2(2 * (tr.q_wxyz[0] * tr.q_wxyz[3]), 1 - 2 * tr.q_wxyz[3] ** 2)
    print(f"1 m climb: overshoot {(-3.0 - min(zs)) * 100:.2f} %, final {zs[-1]:.4f}; yaw {yaw:.4f} rad")
    assert -3.0 - min(zs) < 0.05
    assert abs(zs[-1] + 3.0) < 0.02
    assert yaw == pytest.approx(1.5, abs=0.02)


def test_attitude_step_small_and_large(params: VehicleParams) -> None:
    """AttitudeTarget steps: 30° roll settles within 1° in 0.4 s; 150° roll (upside-down-ish) and back
    does not break the quaternion error: within 2° in 1 s."""
    for roll, bound_s, tol_deg in ((math.radians(30.0), 0.4, 1.0), (math.radians(150.0), 1.0, 2.0)):
        veh = _vehicle(params)
        veh.reset((0.0, 0.0, -100.0), 0.4, hovering=True)
        qd = _quat(roll, 0.1, 0.4)
        target = AttitudeTarget(q_wxyz=qd, thrust_norm=params.hover_thrust_norm)
        errs = []
        for _ in range(round(bound_s / veh.dt)):
            veh.step(target)
            errs.append(_angle(veh.truth.q_wxyz, qd))
        print(
            f"attitude step {math.degrees(roll):.0f}°: error after {bound_s} s {math.degrees(errs[-1]):.3f}°"
        )
        assert math.degrees(errs[-1]) < tol_deg
        assert max(errs) < _angle(np.array([1.0, 0, 0, 0]), qd) + 0.2  # no wild overshoot


def test_velocity_only_target_holds_velocity(params: VehicleParams) -> None:
    veh = _vehicle(params)
    veh.reset((0.0, 0.0, -5.0), 0.0, hovering=True)
    veh.advance(3.0, PositionTarget(vel_ned_mps=np.array([1.5, -0.5, -0.2])))
    assert veh.truth.vel_ned_mps == pytest.approx([1.5, -0.5, -0.2], abs=0.05)
    veh.advance(3.0, PositionTarget())  # nothing commanded: brake
    assert np.linalg.norm(veh.truth.vel_ned_mps) < 0.05


def _paper_trajectory() -> Trajectory:
    """A figure-9-like 3-D minimum-snap trajectory through five waypoints (NED), yaw varying."""
    wp = Waypoints(
        times=np.array([0.0, 2.5, 5.0, 7.5, 10.0]),
        pos=np.array([[0, 0, -1], [2, 1, -2], [4, -1, -1.5], [2, -3, -2.5], [0, 0, -1.0]]),
        yaw=np.array([0.0, 0.5, 1.0, 0.5, 0.0]),
        stops=np.array([True, False, False, False, True]),
    )
    return plan_waypoints(wp, method="min_snap", yaw_method="min_snap", frame="ned")


@pytest.mark.parametrize("decimation", [2, 1])
def test_tracks_min_snap_trajectory_with_feed_forward(params: VehicleParams, decimation: int) -> None:
    """Position targets with velocity and acceleration feed-forward along the planned trajectory, the
    controller at 500 Hz (default) and at the 1 kHz physics rate."""
    traj = _paper_trajectory()
    veh = _vehicle(params, control_decimation=decimation)
    dt = veh.dt
    t = np.arange(0.0, traj.duration + 1.0, dt)
    tc = np.minimum(t, traj.end_time)
    P, V, A = traj.position(tc, 0), traj.position(tc, 1), traj.position(tc, 2)
    Y, YR = traj.yaw(tc, 0), traj.yaw(tc, 1)
    veh.reset(P[0], float(Y[0]), hovering=True)
    errs = []
    for i in range(t.size - 1):
        veh.step(
            PositionTarget(
                pos_ned_m=P[i], vel_ned_mps=V[i], acc_ned_mps2=A[i], yaw_rad=Y[i], yaw_rate_radps=YR[i]
            )
        )
        errs.append(np.linalg.norm(veh.truth.pos_ned_m - P[i + 1]))
    e = np.array(errs)
    rms, worst = float(np.sqrt(np.mean(e**2))), float(e.max())
    speed = np.linalg.norm(V, axis=1).max()
    rate = 1 / (decimation * dt)
    print(f"min-snap tracking, control at {rate:.0f} Hz (max {speed:.2f} m/s): RMS {rms * 100:.2f} cm, "
          f"max {worst * 100:.2f} cm")  # fmt: skip
    assert rms < 0.1
    assert worst < 0.2


def test_tracks_flatness_attitude_targets(params: VehicleParams) -> None:
    """Attitude targets (quaternion, body rates, normalised thrust) from gcs.flatness: the attitude tracks
    within 1° RMS and the open-loop position (no position feedback at all) stays within 0.3 m over 4 s."""
    traj = _paper_trajectory()
    veh = _vehicle(params, sensors=SensorConfig.ideal())
    dt = veh.dt
    t = np.arange(0.0, 4.0, dt)
    st = flat_state(FlatOutputs.from_trajectory(traj, t), default_vehicle())
    P = traj.position(t, 0)
    veh.reset(P[0], float(st.yaw_rad[0]), hovering=True)
    att, pos = [], []
    for i in range(t.size - 1):
        veh.step(
            AttitudeTarget(
                q_wxyz=st.quaternion[i],
                body_rate_frd_radps=st.body_rate_radps[i],
                thrust_norm=float(st.thrust_n[i] / params.max_thrust_n),
            )
        )
        tr = veh.truth
        att.append(_angle(tr.q_wxyz, st.quaternion[i + 1]))
        pos.append(np.linalg.norm(tr.pos_ned_m - P[i + 1]))
    rms_att = math.degrees(math.sqrt(np.mean(np.square(att))))
    print(
        f"flatness attitude targets: attitude RMS {rms_att:.3f}°, open-loop position drift {max(pos):.3f} m"
    )
    assert rms_att < 1.0
    assert max(pos) < 0.3


def test_takeoff_and_land(params: VehicleParams) -> None:
    veh = _vehicle(params)
    veh.reset((0.0, 0.0, 0.0), 0.0)
    assert veh.landed
    veh.advance(0.5, MotorsOff())
    assert veh.truth.rotor_speed_radps.tolist() == [0.0] * 4
    assert veh.landed
    veh.advance(4.0, PositionTarget(pos_ned_m=np.array([0.0, 0.0, -1.5])))
    assert not veh.landed
    assert veh.truth.pos_ned_m == pytest.approx([0.0, 0.0, -1.5], abs=0.05)
    veh.advance(6.0, PositionTarget(vel_ned_mps=np.array([0.0, 0.0, 0.5])))  # descend into the ground
    assert veh.landed
    assert veh.truth.pos_ned_m[2] == 0.0
    veh.advance(0.1, MotorsOff())
    assert veh.landed
    assert veh.truth.rotor_speed_radps.tolist() == [0.0] * 4


def test_wind_is_rejected(params: VehicleParams) -> None:
    """3.6 m/s steady wind (0.9 N of drag) plus 0.5 m/s gusts: within 15 cm after 10 s."""
    wind = Wind((3.0, -2.0, 0.0), gust_sd_mps=0.5, gust_time_constant_s=1.0, rng=np.random.default_rng(5))
    veh = _vehicle(params, wind=wind)
    veh.reset((0.0, 0.0, -3.0), 0.0, hovering=True)
    target = PositionTarget(pos_ned_m=np.array([0.0, 0.0, -3.0]), yaw_rad=0.0)
    veh.advance(10.0, target)  # the integrator takes the steady part of the drag
    errs = []
    for _ in range(50):
        veh.advance(0.1, target)
        errs.append(np.linalg.norm(veh.truth.pos_ned_m - [0.0, 0.0, -3.0]))
    print(f"3.6 m/s wind with 0.5 m/s gusts: RMS {math.sqrt(np.mean(np.square(errs))) * 100:.1f} cm")
    assert max(errs) < 0.15


# -- estimator --------------------------------------------------------------------------------------
def test_estimator_converges_and_is_consistent(params: VehicleParams) -> None:
    """pos_valid is false until the filter converges; then, flying the trajectory twice (20 s), its error
    matches its covariance: the normalised squared error of each state averages 0.3-2 (1 is ideal; errors
    are correlated over ~1 s, so the bound is loose) and < 1 % of samples exceed 3σ (0.27 % if Gaussian)."""
    veh = _vehicle(params, seed=12)
    veh.reset((0.0, 0.0, -1.0), 0.0, hovering=True)
    veh.estimator.kf.x[:3, 0] = [3.0, -2.0, 1.0]  # a wrong start, with its large initial covariance
    assert not veh.estimate.pos_valid
    traj = _paper_trajectory()
    t = np.arange(0.0, 20.0, veh.dt)
    tc = np.mod(t, traj.duration)
    P, V, A = traj.position(tc, 0), traj.position(tc, 1), traj.position(tc, 2)
    nees, valid_at = [], None
    for i in range(t.size):
        veh.step(PositionTarget(pos_ned_m=P[i], vel_ned_mps=V[i], acc_ned_mps2=A[i]))
        est = veh.estimate
        if est.pos_valid and valid_at is None:
            valid_at = veh.t_s
        if veh.t_s > 2.0 and i % 10 == 0:
            tr = veh.truth
            e = np.concatenate([est.pos_ned_m - tr.pos_ned_m, est.vel_ned_mps - tr.vel_ned_mps])
            nees.append(e**2 / est.cov_diag)
    z = np.array(nees)
    print(f"estimator: valid after {valid_at} s; mean normalised squared error {z.mean(axis=0).round(2)}")
    assert valid_at is not None
    assert valid_at < 0.1
    assert np.all(z.mean(axis=0) > 0.3)
    assert np.all(z.mean(axis=0) < 2.0)
    assert np.mean(z > 9.0) < 0.01
    assert np.abs(veh.estimate.pos_ned_m - veh.truth.pos_ned_m).max() < 0.05


def test_gnss_fixes_take_longer_to_validate(params: VehicleParams) -> None:
    """With 0.5 m GNSS fixes at 10 Hz the position is valid (σ < 0.3 m) only after a few fixes."""
    veh = _vehicle(params, sensors=SensorConfig.gnss())
    veh.reset((0.0, 0.0, 0.0), 0.0)
    valid_at = None
    for _ in range(3000):
        veh.step(MotorsOff())
        if valid_at is None and veh.estimate.pos_valid:
            valid_at = veh.t_s
    print(f"GNSS: pos_valid after {valid_at} s")
    assert valid_at is not None
    assert 0.1 < valid_at < 2.0
    assert np.abs(veh.estimate.pos_ned_m).max() < 1.0


def test_estimator_alone_with_known_acceleration() -> None:
    """Constant true acceleration, ideal accelerometer: the filter reproduces p = ½at² between fixes."""
    cfg = SensorConfig.ideal()
    est = Estimator(cfg, 0.001)
    est.reset((0.0, 0.0, 0.0))
    R = [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]
    a = (0.5, -0.2, 0.0)
    for _ in range(1000):
        est.predict((a[0], a[1], a[2] - 9.81), R)
    assert est.pos == pytest.approx([0.25, -0.1, 0.0], abs=1e-9)
    assert est.vel == pytest.approx([0.5, -0.2, 0.0], abs=1e-9)


# -- determinism ------------------------------------------------------------------------------------
def test_same_seed_same_run(params: VehicleParams) -> None:
    def run(seed: int) -> tuple[np.ndarray, np.ndarray]:
        wind = Wind((1.0, 0.0, 0.0), gust_sd_mps=0.5, rng=np.random.default_rng(seed + 100))
        veh = _vehicle(params, seed=seed, wind=wind)
        veh.reset((0.0, 0.0, 0.0), 0.0)
        veh.advance(2.0, PositionTarget(pos_ned_m=np.array([1.0, 0.5, -1.0]), yaw_rad=0.5))
        return np.concatenate([veh.truth.pos_ned_m, veh.truth.q_wxyz]), veh.estimate.pos_ned_m

    a, b, c = run(1), run(1), run(2)
    assert np.array_equal(a[0], b[0])
    assert np.array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])
