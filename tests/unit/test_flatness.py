"""Differential flatness, checked against independent computation.

Finite differences of R(t) and ω(t), closed forms (hover, constant acceleration, steady drag), scipy's
rotations, the mirror image of a trajectory in the other frame, and a forward RK4 simulation of the full
nonlinear rigid-body model driven by the computed rotor speeds.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gcs.errors import PlanningError
from gcs.flatness import (
    FlatnessSingularity,
    FlatOutputs,
    FlatState,
    flat_state,
    quaternion_wxyz,
    trajectory_state,
)
from gcs.planning import Trajectory, Waypoints, plan_waypoints
from gcs.vehicle import Vehicle, default_vehicle

# ENU → NED world coordinates (x_ned = y_enu, y_ned = x_enu, z_ned = −z_enu) and FLU → FRD body
# coordinates: both proper rotations, so the same physical motion is described in both frames.
ENU_TO_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
FLU_TO_FRD = np.diag([1.0, -1.0, -1.0])


@pytest.fixture(scope="module")
def vehicle() -> Vehicle:
    return default_vehicle()


@pytest.fixture(scope="module")
def traj() -> Trajectory:
    wp = Waypoints(
        times=np.array([0.0, 2.0, 4.0]),
        pos=np.array([[0, 0, 1.0], [2, 1, 1.5], [3, 3, 1.0]]),
        yaw=np.array([0.0, 0.8, 1.2]),
        stops=np.zeros(3, bool),
    )
    return plan_waypoints(wp, method="min_snap", yaw_method="min_jerk")


@pytest.fixture(scope="module")
def fast_traj() -> Trajectory:
    """An aggressive one: up to 9 m/s², 2.8 rad/s, 49° tilt; rotors 440-860 rad/s, inside the limits."""
    wp = Waypoints(
        times=np.array([0.0, 1.2, 2.4, 3.6]),
        pos=np.array([[0, 0, 1.0], [2.0, 1.0, 2.0], [3.0, -1.0, 1.5], [1.0, 0.0, 1.0]]),
        yaw=np.array([0.0, 1.5, -0.5, 0.3]),
        stops=np.zeros(4, bool),
    )
    return plan_waypoints(wp, method="min_snap", yaw_method="min_snap")


# -- helpers (written from the definitions, not from gcs.flatness) -----------------------------------
def _skew(w: np.ndarray) -> np.ndarray:
    """(N, 3) → (N, 3, 3) S(ω) of the paper's eq. 6."""
    out = np.zeros((*w.shape[:-1], 3, 3))
    out[..., 0, 1], out[..., 0, 2] = -w[..., 2], w[..., 1]
    out[..., 1, 0], out[..., 1, 2] = w[..., 2], -w[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -w[..., 1], w[..., 0]
    return out


def _rz(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _constant(
    n: int = 5,
    *,
    acc: tuple[float, float, float] = (0.0, 0.0, 0.0),
    vel: tuple[float, float, float] = (0.0, 0.0, 0.0),
    jerk: tuple[float, float, float] = (0.0, 0.0, 0.0),
    yaw: float = 0.0,
    frame: str = "enu",
    t: np.ndarray | None = None,
) -> FlatOutputs:
    ones = np.ones((n, 1))
    return FlatOutputs(
        pos_m=np.zeros((n, 3)),
        vel_mps=ones * vel,
        acc_mps2=ones * acc,
        jerk_mps3=ones * jerk,
        snap_mps4=np.zeros((n, 3)),
        yaw_rad=np.full(n, yaw),
        yaw_rate_radps=np.zeros(n),
        yaw_acc_radps2=np.zeros(n),
        frame=frame,  # type: ignore[arg-type]
        t_s=t,
    )


def _mirror_to_ned(flat: FlatOutputs) -> FlatOutputs:
    """The same physical motion in NED: positions rotated, yaw clockwise from north = π/2 − yaw_enu."""
    m = ENU_TO_NED
    return FlatOutputs(
        pos_m=flat.pos_m @ m.T,
        vel_mps=flat.vel_mps @ m.T,
        acc_mps2=flat.acc_mps2 @ m.T,
        jerk_mps3=flat.jerk_mps3 @ m.T,
        snap_mps4=flat.snap_mps4 @ m.T,
        yaw_rad=math.pi / 2 - flat.yaw_rad,
        yaw_rate_radps=-flat.yaw_rate_radps,
        yaw_acc_radps2=-flat.yaw_acc_radps2,
        frame="ned",
        t_s=flat.t_s,
    )


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _eq7(rotor_sq: np.ndarray, v: Vehicle) -> tuple[np.ndarray, np.ndarray]:
    """Paper eq. 7: thrust U1 (N,) and FLU body torque (l·U2, l·U3, U4) (N, 3) from Ω² (N, 4)."""
    w1, w2, w3, w4 = rotor_sq.T
    b, d, arm = v.thrust_factor, v.drag_factor, v.arm_length_m
    u1 = b * (w1 + w2 + w3 + w4)
    tau = np.stack([arm * b * (w4 - w2), arm * b * (w3 - w1), d * (w4 + w2 - w3 - w1)], axis=-1)
    return u1, tau


def _assert_rotations(R: np.ndarray) -> None:
    assert np.all(np.isfinite(R))
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)


def _states(traj: Trajectory, t: np.ndarray, v: Vehicle, **kw: object) -> FlatState:
    return flat_state(FlatOutputs.from_trajectory(traj, t), v, **kw)  # type: ignore[arg-type]


# -- derivatives against finite differences --------------------------------------------------------
@pytest.mark.parametrize("heading", ["paper", "alternate", "auto"])
@pytest.mark.parametrize("which", ["traj", "fast_traj"])
def test_rotation_derivative_is_r_times_skew_of_body_rate(
    request: pytest.FixtureRequest, vehicle: Vehicle, which: str, heading: str
) -> None:
    tr: Trajectory = request.getfixturevalue(which)
    t = np.linspace(0.05, tr.duration - 0.05, 80)
    h = 1e-5
    mid = _states(tr, t, vehicle, heading=heading)
    plus = _states(tr, t + h, vehicle, heading=heading)
    minus = _states(tr, t - h, vehicle, heading=heading)
    r_dot = (plus.rotation - minus.rotation) / (2 * h)
    np.testing.assert_allclose(r_dot, mid.rotation @ _skew(mid.body_rate_radps), rtol=0, atol=1e-8)
    omega_dot = (plus.body_rate_radps - minus.body_rate_radps) / (2 * h)
    np.testing.assert_allclose(omega_dot, mid.body_accel_radps2, rtol=0, atol=1e-7)
    thrust_dot = (plus.thrust_n - minus.thrust_n) / (2 * h)
    np.testing.assert_allclose(thrust_dot, mid.thrust_rate_nps, rtol=0, atol=1e-7)
    assert np.max(np.abs(mid.body_rate_radps)) > 0.3  # the check has something to check


def test_thrust_axis_and_heading_follow_eqs_22_to_25(traj: Trajectory, vehicle: Vehicle) -> None:
    t = np.linspace(0, traj.duration, 101)
    st = _states(traj, t, vehicle, heading="paper")
    acc, vel, yaw = traj.position(t, 2), traj.position(t, 1), traj.yaw(t)
    force = vehicle.mass_kg * (acc + np.array([0, 0, vehicle.gravity_mps2])) + vehicle.linear_drag_coeff * vel
    np.testing.assert_allclose(st.thrust_n, np.linalg.norm(force, axis=1), rtol=1e-13)
    np.testing.assert_allclose(
        st.rotation[:, :, 2], force / np.linalg.norm(force, axis=1)[:, None], atol=1e-14
    )
    heading = np.stack([np.cos(yaw), np.sin(yaw), 0 * yaw], axis=1)
    # eq. 24: b_y ⊥ heading, and b_x leans towards it
    np.testing.assert_allclose(np.einsum("ij,ij->i", st.rotation[:, :, 1], heading), 0.0, atol=1e-14)
    assert np.all(np.einsum("ij,ij->i", st.rotation[:, :, 0], heading) > 0)
    _assert_rotations(st.rotation)


def test_alternate_heading_puts_the_nose_in_the_yaw_plane(traj: Trajectory, vehicle: Vehicle) -> None:
    t = np.linspace(0, traj.duration, 101)
    st = _states(traj, t, vehicle, heading="alternate")
    yaw = traj.yaw(t)
    across = np.stack([-np.sin(yaw), np.cos(yaw), 0 * yaw], axis=1)
    np.testing.assert_allclose(np.einsum("ij,ij->i", st.rotation[:, :, 0], across), 0.0, atol=1e-14)
    np.testing.assert_allclose(st.yaw_rad, _wrap(yaw), atol=1e-12)  # Z-Y-X yaw is the flat yaw
    assert np.all(st.heading_alternate)


# -- closed forms -----------------------------------------------------------------------------------
@pytest.mark.parametrize("frame", ["enu", "ned"])
@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.5, 4.0])
def test_hover_needs_weight_level_attitude_and_equal_rotors(vehicle: Vehicle, frame: str, yaw: float) -> None:
    st = flat_state(_constant(yaw=yaw, frame=frame), vehicle)
    mg = vehicle.mass_kg * vehicle.gravity_mps2
    np.testing.assert_allclose(st.thrust_n, mg, rtol=1e-15)
    np.testing.assert_allclose(st.tilt_rad, 0.0, atol=1e-15)
    np.testing.assert_allclose(st.body_rate_radps, 0.0, atol=1e-15)
    np.testing.assert_allclose(st.body_accel_radps2, 0.0, atol=1e-15)
    np.testing.assert_allclose(st.torque_nm, 0.0, atol=1e-15)
    np.testing.assert_allclose(st.rotor_speed_radps, math.sqrt(mg / (4 * vehicle.thrust_factor)), rtol=1e-14)
    assert math.sqrt(mg / (4 * vehicle.thrust_factor)) == pytest.approx(620.6, abs=0.1)
    # body z up (ENU, FLU) or down (NED, FRD) along world z, yawed by ψ about it in both frames
    np.testing.assert_allclose(st.rotation, np.broadcast_to(_rz(yaw), st.rotation.shape), atol=1e-15)
    np.testing.assert_allclose(st.yaw_rad, _wrap(np.array(yaw)), atol=1e-15)
    np.testing.assert_allclose(st.roll_rad, 0.0, atol=1e-15)
    np.testing.assert_allclose(st.pitch_rad, 0.0, atol=1e-15)
    q = np.array([math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)])
    q = q if q[0] >= 0 else -q
    np.testing.assert_allclose(st.quaternion, np.broadcast_to(q, (st.n, 4)), atol=1e-15)
    assert np.all(st.feasible)


@pytest.mark.parametrize("frame", ["enu", "ned"])
def test_constant_horizontal_acceleration_tilts_by_atan_a_over_g(vehicle: Vehicle, frame: str) -> None:
    """Without drag (with it the growing speed turns the thrust: see the drag test)."""
    vehicle = dataclasses.replace(vehicle, linear_drag_coeff=0.0)
    g = vehicle.gravity_mps2
    a = 5.0
    st = flat_state(_constant(acc=(3.0, 4.0, 0.0), frame=frame, yaw=0.3), vehicle)
    np.testing.assert_allclose(st.tilt_rad, math.atan(a / g), rtol=1e-14)
    np.testing.assert_allclose(st.thrust_n, vehicle.mass_kg * math.hypot(a, g), rtol=1e-14)
    np.testing.assert_allclose(st.body_rate_radps, 0.0, atol=1e-14)
    np.testing.assert_allclose(st.body_accel_radps2, 0.0, atol=1e-14)


@pytest.mark.parametrize(("frame", "nose_down_sign"), [("enu", 1.0), ("ned", -1.0)])
def test_forward_acceleration_pitches_nose_down(vehicle: Vehicle, frame: str, nose_down_sign: float) -> None:
    """Accelerating along x with yaw 0: pitch atan(a/g), positive nose-down in FLU (paper eq. 14), not FRD."""
    g = vehicle.gravity_mps2
    st = flat_state(_constant(acc=(2.0, 0.0, 0.0), frame=frame), vehicle)
    np.testing.assert_allclose(st.pitch_rad, nose_down_sign * math.atan(2.0 / g), rtol=1e-14)
    np.testing.assert_allclose(st.roll_rad, 0.0, atol=1e-15)
    np.testing.assert_allclose(st.yaw_rad, 0.0, atol=1e-15)
    up = 1.0 if frame == "enu" else -1.0
    assert np.all(up * st.rotation[:, 2, 0] < 0)  # the nose (b_x) points below the horizon in both frames


def test_steady_flight_against_linear_drag(vehicle: Vehicle) -> None:
    k, m, g = vehicle.linear_drag_coeff, vehicle.mass_kg, vehicle.gravity_mps2
    st = flat_state(_constant(vel=(4.0, 0.0, 0.0)), vehicle)
    np.testing.assert_allclose(st.thrust_n, math.hypot(m * g, k * 4.0), rtol=1e-14)
    np.testing.assert_allclose(st.tilt_rad, math.atan2(k * 4.0, m * g), rtol=1e-14)


# -- quaternions ------------------------------------------------------------------------------------
def test_quaternion_is_unit_wxyz_and_matches_scipy(fast_traj: Trajectory, vehicle: Vehicle) -> None:
    t = np.linspace(0, fast_traj.duration, 301)
    st = _states(fast_traj, t, vehicle)
    q = st.quaternion
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-15)
    from_q = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()  # scipy wants x, y, z, w
    np.testing.assert_allclose(from_q, st.rotation, atol=1e-14)
    scipy_q = Rotation.from_matrix(st.rotation).as_quat()[:, [3, 0, 1, 2]]
    np.testing.assert_allclose(np.abs(np.sum(scipy_q * q, axis=1)), 1.0, atol=1e-14)
    assert q[0, 0] >= 0
    assert np.all(np.sum(q[1:] * q[:-1], axis=1) > 0)  # continuous along the samples


def test_quaternion_of_arbitrary_rotations_matches_scipy(rng: np.random.Generator) -> None:
    rots = Rotation.random(500, random_state=rng)
    rots = Rotation.concatenate([rots, Rotation.from_rotvec([[np.pi, 0, 0], [0, np.pi, 0], [0, 0, np.pi]])])
    q = quaternion_wxyz(rots.as_matrix())
    expected = rots.as_quat()[:, [3, 0, 1, 2]]
    expected = np.where(expected[:, :1] < 0, -expected, expected)
    dots = np.abs(np.sum(q * expected, axis=1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-14)
    assert np.all(q[:, 0] >= 0)


# -- ENU and NED --------------------------------------------------------------------------------------
@pytest.mark.parametrize("which", ["traj", "fast_traj"])
def test_ned_mirror_is_the_same_physical_flight(
    request: pytest.FixtureRequest, vehicle: Vehicle, which: str
) -> None:
    tr: Trajectory = request.getfixturevalue(which)
    t = np.linspace(0, tr.duration, 201)
    flat_enu = FlatOutputs.from_trajectory(tr, t)
    enu = flat_state(flat_enu, vehicle)
    ned = flat_state(_mirror_to_ned(flat_enu), vehicle)
    d = FLU_TO_FRD
    np.testing.assert_allclose(ned.thrust_n, enu.thrust_n, rtol=1e-13)
    np.testing.assert_allclose(ned.rotation, ENU_TO_NED @ enu.rotation @ d, atol=1e-13)
    np.testing.assert_allclose(ned.body_rate_radps, enu.body_rate_radps @ d, atol=1e-12)
    np.testing.assert_allclose(ned.body_accel_radps2, enu.body_accel_radps2 @ d, atol=1e-11)
    np.testing.assert_allclose(ned.torque_nm, enu.torque_nm @ d, atol=1e-13)
    np.testing.assert_allclose(ned.rotor_speed_radps, enu.rotor_speed_radps, rtol=1e-12)  # same rotors
    np.testing.assert_allclose(ned.tilt_rad, enu.tilt_rad, atol=1e-13)
    np.testing.assert_allclose(ned.roll_rad, enu.roll_rad, atol=1e-12)
    np.testing.assert_allclose(ned.pitch_rad, -enu.pitch_rad, atol=1e-12)
    np.testing.assert_allclose(_wrap(ned.yaw_rad - (np.pi / 2 - enu.yaw_rad)), 0.0, atol=1e-12)
    # NED thrust pushes along −b_z (body FRD up)
    force = vehicle.mass_kg * (flat_enu.acc_mps2 @ ENU_TO_NED.T - np.array([0, 0, vehicle.gravity_mps2]))
    force += vehicle.linear_drag_coeff * flat_enu.vel_mps @ ENU_TO_NED.T
    np.testing.assert_allclose(-ned.rotation[:, :, 2] * ned.thrust_n[:, None], force, atol=1e-13)


def test_from_trajectory_samples_in_the_trajectory_frame(traj: Trajectory) -> None:
    ned = dataclasses.replace(traj, frame="ned")
    t = np.array([0.0, 1.0, 3.5])
    flat = FlatOutputs.from_trajectory(ned, t)
    assert flat.frame == "ned"
    np.testing.assert_array_equal(flat.t_s, t)
    np.testing.assert_array_equal(flat.snap_mps4, traj.position(t, 4))
    np.testing.assert_array_equal(flat.yaw_acc_radps2, traj.yaw(t, 2))
    assert FlatOutputs.from_trajectory(traj, 1.0).n == 1


# -- inputs: mixer and forward simulation -------------------------------------------------------------
def test_rotor_speeds_reproduce_thrust_and_torque_through_eq_7(
    fast_traj: Trajectory, vehicle: Vehicle
) -> None:
    t = np.linspace(0, fast_traj.duration, 201)
    st = _states(fast_traj, t, vehicle)
    u1, tau_flu = _eq7(st.rotor_speed_sq, vehicle)
    np.testing.assert_allclose(u1, st.thrust_n, rtol=1e-13)
    np.testing.assert_allclose(tau_flu, st.torque_nm, atol=1e-15)
    # Euler's equation with the rotors' gyroscopic term, written out
    inertia = np.array(vehicle.inertia_kgm2)
    w = st.body_rate_radps
    spin = np.sqrt(st.rotor_speed_sq) @ np.array([1.0, -1.0, 1.0, -1.0])
    gyro = vehicle.rotor_inertia_kgm2 * spin[:, None] * np.stack([w[:, 1], -w[:, 0], 0 * w[:, 0]], axis=1)
    expected = inertia * st.body_accel_radps2 + np.cross(w, inertia * w) + gyro
    np.testing.assert_allclose(st.torque_nm, expected, atol=1e-14)
    assert np.max(np.abs(gyro)) > 1e-5  # the term is there, and not negligible against 1e-15


def _simulate(
    st: FlatState,
    pos0: np.ndarray,
    vel0: np.ndarray,
    v: Vehicle,
    dt: float,
    rotor_speed_at: Callable[[int, int], np.ndarray],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """RK4 of the paper's nonlinear model (eqs. 3-7, 9) with world linear drag, from the flat state at t0.

    ``rotor_speed_at(i, stage)`` gives Ω (4,) at step i, stage 0 (t_i), 1 (t_i + dt/2) or 2 (t_i + dt).
    Returns positions (n+1, 3), rotations (n+1, 3, 3), body rates (n+1, 3).
    """
    s = 1.0 if st.frame == "enu" else -1.0
    m, g, k = v.mass_kg, v.gravity_mps2, v.linear_drag_coeff
    inertia = np.array(v.inertia_kgm2)
    up = np.array([0.0, 0.0, s])
    body_up = np.array([0.0, 0.0, s])
    to_body = np.diag([1.0, s, s])  # FLU torque → this frame's body axes

    State = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # x, v (world), R, ω (body)

    def deriv(state: State, rotor: np.ndarray) -> State:
        _, vel, R, w = state
        w1, w2, w3, w4 = rotor**2
        thrust = v.thrust_factor * (w1 + w2 + w3 + w4)
        tau_flu = np.array(
            [
                v.arm_length_m * v.thrust_factor * (w4 - w2),
                v.arm_length_m * v.thrust_factor * (w3 - w1),
                v.drag_factor * (w4 + w2 - w3 - w1),
            ]
        )
        h_rotor = v.rotor_inertia_kgm2 * (rotor[0] - rotor[1] + rotor[2] - rotor[3]) * body_up
        acc = thrust / m * (R @ body_up) - g * up - k / m * vel
        w_dot = (to_body @ tau_flu - np.cross(w, inertia * w + h_rotor)) / inertia
        return vel, acc, R @ _skew(w), w_dot

    def add(state: State, rate: State, h: float) -> State:
        x, vel, R, w = (a + h * b for a, b in zip(state, rate, strict=True))
        return x, vel, R, w

    state: State = (pos0.copy(), vel0.copy(), st.rotation[0].copy(), st.body_rate_radps[0].copy())
    states = [state]
    for i in range(st.n // 2):
        r0, r1, r2 = (rotor_speed_at(i, j) for j in range(3))
        k1 = deriv(state, r0)
        k2 = deriv(add(state, k1, dt / 2), r1)
        k3 = deriv(add(state, k2, dt / 2), r1)
        k4 = deriv(add(state, k3, dt), r2)
        state = add(add(add(add(state, k1, dt / 6), k2, dt / 3), k3, dt / 3), k4, dt / 6)
        states.append(state)
    xs, Rs, ws = (np.array([sv[j] for sv in states]) for j in (0, 2, 3))
    return xs, Rs, ws


@pytest.mark.parametrize("frame", ["enu", "ned"])
def test_forward_simulation_on_computed_rotor_speeds_flies_the_plan(
    fast_traj: Trajectory, vehicle: Vehicle, frame: str
) -> None:
    t0, horizon, dt = 0.6, 2.0, 2e-3
    steps = round(horizon / dt)
    t = t0 + np.arange(2 * steps + 1) * (dt / 2)  # every RK4 stage time
    flat = FlatOutputs.from_trajectory(fast_traj, t)
    flat = _mirror_to_ned(flat) if frame == "ned" else flat
    st = flat_state(flat, vehicle)
    assert np.all(st.feasible)
    rotor = st.rotor_speed_radps
    xs, Rs, ws = _simulate(st, flat.pos_m[0], flat.vel_mps[0], vehicle, dt, lambda i, j: rotor[2 * i + j])
    planned = flat.pos_m[::2]
    err = np.max(np.linalg.norm(xs - planned, axis=1))
    assert err < 1e-7, err  # measured 4.6e-10 m over 2 s and 6.5 m of path
    np.testing.assert_allclose(Rs, st.rotation[::2], rtol=0, atol=1e-8)
    np.testing.assert_allclose(ws, st.body_rate_radps[::2], rtol=0, atol=1e-8)
    assert np.max(np.linalg.norm(planned - planned[0], axis=1)) > 2.0  # it went somewhere
    # the simulated gyroscopic torque is real: feedforward without it drifts off open loop
    rotor_no_gyro = flat_state(flat, vehicle, gyroscopic=False).rotor_speed_radps
    xs_no_gyro, _, _ = _simulate(
        st, flat.pos_m[0], flat.vel_mps[0], vehicle, dt, lambda i, j: rotor_no_gyro[2 * i + j]
    )
    assert np.max(np.linalg.norm(xs_no_gyro - planned, axis=1)) > 0.1


def test_forward_simulation_on_interpolated_200hz_rotor_speeds_stays_within_millimetres(
    fast_traj: Trajectory, vehicle: Vehicle
) -> None:
    t0, horizon, dt = 0.6, 2.0, 2e-3
    samples = np.arange(t0, t0 + horizon + 0.01, 0.005)
    st_samples = trajectory_state(fast_traj, samples, vehicle)
    steps = round(horizon / dt)
    t = t0 + np.arange(2 * steps + 1) * (dt / 2)
    rotor = np.stack([np.interp(t, samples, st_samples.rotor_speed_radps[:, i]) for i in range(4)], axis=1)
    st = trajectory_state(fast_traj, t, vehicle)
    xs, _, _ = _simulate(
        st, fast_traj.position(t0), fast_traj.position(t0, 1), vehicle, dt, lambda i, j: rotor[2 * i + j]
    )
    err = np.max(np.linalg.norm(xs - fast_traj.position(t[::2]), axis=1))
    assert err < 1e-3, err  # measured 3.2e-4 m


# -- feasibility ---------------------------------------------------------------------------------------
def test_rotor_speeds_outside_the_limits_are_flagged_not_clipped(vehicle: Vehicle) -> None:
    n = 3
    flat = dataclasses.replace(_constant(n), yaw_acc_radps2=np.array([0.0, 100.0, 0.0]))
    flat_high = _constant(n, acc=(0.0, 0.0, 20.0))
    st = flat_state(flat, vehicle)
    torque_z = vehicle.inertia_kgm2[2] * 100.0
    # independent: eq. 16 for a pure yaw torque
    expected = st.thrust_n[1] / (4 * vehicle.thrust_factor) + np.array([-1, 1, -1, 1]) * torque_z / (
        4 * vehicle.drag_factor
    )
    np.testing.assert_allclose(st.rotor_speed_sq[1], expected, rtol=1e-12)
    assert np.all(st.rotor_speed_sq[1, [0, 2]] < 0)
    assert np.all(np.isnan(st.rotor_speed_radps[1, [0, 2]]))
    np.testing.assert_array_equal(st.rotor_feasible[1], [False, False, False, False])  # 2, 4 too fast
    np.testing.assert_array_equal(st.feasible, [True, False, True])
    high = flat_state(flat_high, vehicle)
    assert np.all(high.rotor_speed_sq > vehicle.rotor_speed_max_radps**2)
    assert not np.any(high.feasible)
    np.testing.assert_allclose(high.thrust_n, vehicle.mass_kg * (20.0 + vehicle.gravity_mps2), rtol=1e-14)


@pytest.mark.parametrize(
    ("yaw_method", "jumps"), [("cubic", True), ("min_accel", False), ("min_jerk", False)]
)
def test_yaw_torque_is_continuous_exactly_when_yaw_is_c2(
    traj: Trajectory, vehicle: Vehicle, yaw_method: str, jumps: bool
) -> None:
    """Rest-to-rest cubic yaw is only C¹ (yaw acceleration jumps at waypoints); min_accel is a C² spline."""
    wp = Waypoints(
        times=traj.waypoint_times,
        pos=traj.position(traj.waypoint_times),
        yaw=traj.yaw(traj.waypoint_times),
        stops=np.zeros(3, bool),
    )
    t = np.array([2.0 - 1e-9, 2.0 + 1e-9])
    st = trajectory_state(plan_waypoints(wp, method="min_snap", yaw_method=yaw_method), t, vehicle)
    jump = abs(np.diff(st.torque_nm[:, 2])[0])
    assert (jump > 1e-3) if jumps else (jump < 1e-9), jump


# -- singular cases ------------------------------------------------------------------------------------
@pytest.mark.parametrize("frame", ["enu", "ned"])
def test_free_fall_raises_naming_the_first_time(vehicle: Vehicle, frame: str) -> None:
    g = vehicle.gravity_mps2
    t = np.linspace(0.0, 0.8, 9)
    flat = _constant(9, t=t, frame=frame)
    acc = np.zeros((9, 3))
    acc[3:6, 2] = -g if frame == "enu" else g
    with pytest.raises(FlatnessSingularity, match=r"free fall at t = 0\.3 s \(sample 3\)") as info:
        flat_state(dataclasses.replace(flat, acc_mps2=acc), vehicle)
    assert isinstance(info.value, PlanningError)
    assert (info.value.index, info.value.time_s, info.value.kind) == (3, pytest.approx(0.3), "free_fall")
    with pytest.raises(FlatnessSingularity, match="at sample 3"):
        flat_state(dataclasses.replace(flat, acc_mps2=acc, t_s=None), vehicle)


def test_free_fall_includes_drag(vehicle: Vehicle) -> None:
    """Falling at −g − k·v/m while moving: the air already decelerates it, so the rotors push nothing."""
    k, m, g = vehicle.linear_drag_coeff, vehicle.mass_kg, vehicle.gravity_mps2
    flat = _constant(2, vel=(2.0, 0.0, 0.0), acc=(-k * 2.0 / m, 0.0, -g))
    with pytest.raises(FlatnessSingularity, match="free fall at sample 0"):
        flat_state(flat, vehicle)


@pytest.mark.parametrize("frame", ["enu", "ned"])
@pytest.mark.parametrize("yaw", [0.0, 0.4, -2.0])
def test_thrust_along_the_heading_gives_a_finite_orthonormal_attitude(
    vehicle: Vehicle, frame: str, yaw: float
) -> None:
    """90° pitch: a + g·up horizontal and along the heading, so eq. 24's b_z × b_n vanishes."""
    g = vehicle.gravity_mps2
    heading = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    vertical = -g if frame == "enu" else g
    acc = 5.0 * heading + [0.0, 0.0, vertical]
    flat = _constant(3, acc=tuple(acc), jerk=(0.3, -0.2, 0.5), yaw=yaw, frame=frame)
    st = flat_state(flat, vehicle)
    _assert_rotations(st.rotation)
    assert np.all(st.heading_alternate)
    for arr in (st.body_rate_radps, st.body_accel_radps2, st.torque_nm, st.quaternion):
        assert np.all(np.isfinite(arr))
    s = 1.0 if frame == "enu" else -1.0
    np.testing.assert_allclose(st.rotation[:, :, 2], np.broadcast_to(s * heading, (3, 3)), atol=1e-15)
    # nose straight down, body y across the heading (pitched forward by 90°, not rolled)
    np.testing.assert_allclose(st.rotation[:, :, 0], np.broadcast_to([0, 0, -s], (3, 3)), atol=1e-15)
    np.testing.assert_allclose(st.tilt_rad, math.pi / 2, atol=1e-15)
    np.testing.assert_allclose(st.thrust_n, vehicle.mass_kg * 5.0, rtol=1e-14)
    with pytest.raises(FlatnessSingularity, match="heading undefined at sample 0") as info:
        flat_state(flat, vehicle, heading="paper")
    assert info.value.kind == "heading"


def test_auto_heading_matches_the_paper_just_before_90_degree_pitch(vehicle: Vehicle) -> None:
    """Pitching forward without roll, the two constructions agree, so the switch costs no jump."""
    g = vehicle.gravity_mps2
    eps = np.array([2e-3, 5e-4])  # either side of the switch at ‖b_z × b_n‖ = 1e-3
    acc = np.stack([np.full(2, 5.0), np.zeros(2), -g + 5.0 * eps], axis=1)
    flat = dataclasses.replace(_constant(2), acc_mps2=acc)
    auto = flat_state(flat, vehicle)
    paper = flat_state(flat, vehicle, heading="paper")
    np.testing.assert_array_equal(auto.heading_alternate, [False, True])
    np.testing.assert_allclose(auto.rotation, paper.rotation, atol=1e-14)


# -- input checks ---------------------------------------------------------------------------------------
def test_flat_outputs_reject_bad_shapes_and_values() -> None:
    good = _constant(4)
    with pytest.raises(ValueError, match=r"vel_mps must have shape \(N, 3\)"):
        dataclasses.replace(good, vel_mps=np.zeros((4, 2)))
    with pytest.raises(ValueError, match="jerk_mps3 has 3 samples"):
        dataclasses.replace(good, jerk_mps3=np.zeros((3, 3)))
    with pytest.raises(ValueError, match="yaw_rad must have shape"):
        dataclasses.replace(good, yaw_rad=np.zeros(5))
    with pytest.raises(ValueError, match="snap_mps4 is not finite"):
        dataclasses.replace(good, snap_mps4=np.full((4, 3), np.nan))
    with pytest.raises(ValueError, match="frame must be"):
        dataclasses.replace(good, frame="nwu")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="heading_tol"):
        flat_state(good, default_vehicle(), heading_tol=0.9)
