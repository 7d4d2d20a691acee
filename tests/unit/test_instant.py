"""The setpoint hot path (gcs.offboard.instant) against the vectorised planner and flatness."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gcs import flatness
from gcs.flatness import FlatnessSingularity, FlatOutputs, flat_state
from gcs.frames import body_to_frd, rotation_to_ned_frd, vec_to_ned
from gcs.offboard import SetpointGenerator
from gcs.offboard.instant import InstantSampler, attitude, quaternion_wxyz
from gcs.planning import Trajectory, Waypoints, plan_waypoints
from gcs.vehicle import default_vehicle

VEHICLE = default_vehicle()


def _random_traj(rng: np.random.Generator, frame: str, method: str = "min_snap") -> Trajectory:
    n = int(rng.integers(2, 8))
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 4.0, n - 1))])
    pos = rng.uniform(-5, 5, (n, 3))
    wp = Waypoints(times=times, pos=pos, yaw=rng.uniform(-3, 3, n), stops=rng.random(n) < 0.2)
    return plan_waypoints(wp, method=method, yaw_method="min_jerk", frame=frame)


@pytest.mark.parametrize("frame", ["enu", "ned"])
@pytest.mark.parametrize("method", ["min_snap", "min_jerk", "cubic", "linear"])
def test_the_sampler_matches_the_piecewise_polynomials(frame: str, method: str) -> None:
    rng = np.random.default_rng(7)
    for _ in range(5):
        traj = _random_traj(rng, frame, method)
        ts = np.concatenate([rng.uniform(traj.start_time - 1, traj.end_time + 1, 60), traj.waypoint_times])
        sampler = InstantSampler(traj)
        for t in ts:
            got = sampler.at(float(t))
            for k, vec in enumerate((got.pos_m, got.vel_mps, got.acc_mps2, got.jerk_mps3)):
                want = traj.position(np.array([t]), k)[0]
                assert np.allclose(vec, want, rtol=1e-10, atol=1e-9), (k, t)
            assert got.yaw_rad == pytest.approx(float(traj.yaw(np.array([t]), 0)[0]), rel=1e-10, abs=1e-9)
            assert got.yaw_rate_radps == pytest.approx(
                float(traj.yaw(np.array([t]), 1)[0]), rel=1e-10, abs=1e-9
            )


def _flat_one(vel: np.ndarray, acc: np.ndarray, jerk: np.ndarray, yaw: float, rate: float, frame: str):  # type: ignore[no-untyped-def]
    flat = FlatOutputs(
        pos_m=np.zeros((1, 3)), vel_mps=vel[None], acc_mps2=acc[None], jerk_mps3=jerk[None],
        snap_mps4=np.zeros((1, 3)), yaw_rad=np.array([yaw]), yaw_rate_radps=np.array([rate]),
        yaw_acc_radps2=np.zeros(1), frame=frame,  # type: ignore[arg-type]
    )  # fmt: skip
    return flat_state(flat, VEHICLE, gyroscopic=False)


@pytest.mark.parametrize("frame", ["enu", "ned"])
def test_attitude_matches_flat_state_on_random_states(frame: str) -> None:
    rng = np.random.default_rng(11)
    for _ in range(400):
        vel, acc, jerk = rng.normal(0, 3, 3), rng.normal(0, 6, 3), rng.normal(0, 20, 3)
        yaw, rate = float(rng.uniform(-4, 4)), float(rng.normal(0, 2))
        want = _flat_one(vel, acc, jerk, yaw, rate, frame)
        got = attitude(tuple(vel), tuple(acc), tuple(jerk), yaw, rate, VEHICLE, frame)  # type: ignore[arg-type]
        assert np.allclose(np.array(got.rotation), want.rotation[0], atol=1e-12)
        assert got.thrust_n == pytest.approx(float(want.thrust_n[0]), rel=1e-13)
        assert np.allclose(got.body_rate_radps, want.body_rate_radps[0], rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("frame", ["enu", "ned"])
def test_attitude_takes_the_alternate_heading_where_flat_state_does(frame: str) -> None:
    # Thrust axis (almost) along the heading: eq. 24 is singular; both must switch to the alternate axes.
    rng = np.random.default_rng(5)
    s = 1.0 if frame == "enu" else -1.0
    g = VEHICLE.gravity_mps2
    for eps in (0.0, 1e-5, 3e-4):
        yaw = float(rng.uniform(-3, 3))
        # m(a + g·up) ∝ heading (+ a small vertical part): a = 9·heading − g·up + eps
        acc = 9.0 * np.array([np.cos(yaw), np.sin(yaw), 0.0]) + np.array([0, 0, -g * s + eps])
        vel, jerk = np.zeros(3), rng.normal(0, 1, 3)
        want = _flat_one(vel, acc, jerk, yaw, 0.3, frame)
        assert bool(want.heading_alternate[0])
        got = attitude(tuple(vel), tuple(acc), tuple(jerk), yaw, 0.3, VEHICLE, frame)  # type: ignore[arg-type]
        assert np.allclose(np.array(got.rotation), want.rotation[0], atol=1e-12)
        assert np.allclose(got.body_rate_radps, want.body_rate_radps[0], rtol=1e-9, atol=1e-9)


def test_free_fall_is_refused_like_flat_state() -> None:
    acc = (0.0, 0.0, -VEHICLE.gravity_mps2)
    with pytest.raises(FlatnessSingularity, match="free fall"):
        attitude((0.0, 0.0, 0.0), acc, (0.0, 0.0, 0.0), 0.0, 0.0, VEHICLE, "enu")


def test_quaternion_matches_the_vectorised_one_and_scipy() -> None:
    mats = Rotation.random(500, random_state=3).as_matrix()
    want = flatness.quaternion_wxyz(mats)
    for m, w in zip(mats, want, strict=True):
        q = np.array(quaternion_wxyz(m.tolist()))
        assert np.allclose(q, w, atol=1e-13)
        assert q[0] >= 0.0
        # and against scipy (x, y, z, w), up to sign
        sp = Rotation.from_matrix(m).as_quat()
        ref = np.array([sp[3], *sp[:3]])
        assert min(np.abs(q - ref).max(), np.abs(q + ref).max()) < 1e-12


@pytest.mark.parametrize("frame", ["enu", "ned"])
def test_setpoints_equal_the_vectorised_chain(frame: str) -> None:
    # The generator (hot path) against flatness computed by the vectorised library, with a correction on.
    rng = np.random.default_rng(2)
    traj = _random_traj(rng, frame)
    gen = SetpointGenerator(traj, VEHICLE)
    for t in rng.uniform(traj.start_time, traj.end_time, 50):
        est_p, est_v = rng.normal(0, 0.05, 3), rng.normal(0, 0.05, 3)
        sp = gen.setpoint(float(t), est_p, est_v)
        tt = np.array([t])
        flat = FlatOutputs.from_trajectory(traj, tt)
        p_ref, v_ref = vec_to_ned(flat.pos_m[0], frame), vec_to_ned(flat.vel_mps[0], frame)
        corr = gen.gains.kp * (p_ref - est_p) + gen.gains.kd * (v_ref - est_v)
        if np.linalg.norm(corr) > gen.gains.max_correction_mps2:
            corr *= gen.gains.max_correction_mps2 / np.linalg.norm(corr)
        a_cmd = vec_to_ned(flat.acc_mps2[0], frame) + corr
        state = flat_state(replace(flat, acc_mps2=vec_to_ned(a_cmd, frame)[None]), VEHICLE, gyroscopic=False)
        q = flatness.quaternion_wxyz(rotation_to_ned_frd(state.rotation, frame))[0]
        assert np.allclose(sp.q_wxyz, q, atol=1e-11)
        assert np.allclose(sp.body_rate_radps, body_to_frd(state.body_rate_radps[0], frame), atol=1e-9)
        assert sp.thrust_n == pytest.approx(float(state.thrust_n[0]), rel=1e-12)
        assert np.allclose(sp.acc_ned_mps2, a_cmd, atol=1e-12)
