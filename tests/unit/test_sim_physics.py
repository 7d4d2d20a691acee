"""The bundled vehicle's physics (sim.params, sim.dynamics), against independent computation.

Closed forms (hover, free fall with and without drag, first-order motor lag), conservation laws (free
rotation of an asymmetric body, mechanical energy), and an open-loop flight driven by ``gcs.flatness``'s
rotor speeds (the same vehicle model and rotor conventions, derived independently).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import yaml

from gcs.flatness import FlatOutputs, flat_state
from gcs.planning import Waypoints, plan_waypoints
from gcs.vehicle import default_vehicle
from sim.dynamics import Dynamics, Wind, rotation_matrix
from sim.params import DEFAULT_VEHICLE_FILE, VehicleParams, default_params, params_from_mapping

GCS_DEFAULT = DEFAULT_VEHICLE_FILE.parents[2] / "gcs" / "data" / "vehicles" / "default.yaml"


@pytest.fixture(scope="module")
def params() -> VehicleParams:
    return default_params()


def _no_drag(p: VehicleParams) -> VehicleParams:
    return dataclasses.replace(p, linear_drag_coeff=0.0)


# -- parameters ----------------------------------------------------------------------------------
def test_default_vehicle_file_is_a_copy_of_gcs() -> None:
    assert DEFAULT_VEHICLE_FILE.read_bytes() == GCS_DEFAULT.read_bytes()


def test_params_agree_with_gcs_vehicle(params: VehicleParams) -> None:
    v = default_vehicle()
    for f in dataclasses.fields(VehicleParams):
        assert getattr(params, f.name) == getattr(v, f.name), f.name
    assert params.max_thrust_n == pytest.approx(v.max_thrust_n, rel=1e-15)
    assert params.hover_rotor_speed_radps == pytest.approx(v.hover_rotor_speed_radps, rel=1e-15)


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("mass_kg", 0.0),
        ("mass_kg", -1.0),
        ("arm_length_m", 0.0),
        ("thrust_factor", -2.0e-6),
        ("drag_factor", 0.0),
        ("rotor_inertia_kgm2", -1.0),
        ("motor_time_constant_s", -0.1),
        ("linear_drag_coeff", -0.1),
        ("gravity_mps2", 0.0),
        ("rotor_speed_min_radps", 2000.0),  # >= max
        ("rotor_speed_max_radps", 300.0),  # cannot hover
        ("rotor_speed_min_radps", 700.0),  # idle thrust above weight... and >= hover
        ("mass_kg", float("nan")),
        ("mass_kg", "heavy"),
        ("thrust_factor", "3e-6"),  # YAML 1.1 string
        ("inertia_kgm2", [1.0e-3, 1.0e-3]),
        ("inertia_kgm2", [1.0e-3, 0.0, 1.0e-3]),
        ("inertia_kgm2", [1.0e-3, 1.0e-3, 5.0e-3]),  # triangle inequality
    ],
)
def test_validation_names_the_key(key: str, value: object) -> None:
    data = yaml.safe_load(GCS_DEFAULT.read_text())
    data[key] = value
    with pytest.raises(ValueError, match=key):
        params_from_mapping(data, source="bad.yaml")


def test_unknown_and_missing_keys() -> None:
    data = yaml.safe_load(GCS_DEFAULT.read_text())
    with pytest.raises(ValueError, match="mass_kgg"):
        params_from_mapping({**data, "mass_kgg": 1.0})
    del data["drag_factor"]
    with pytest.raises(ValueError, match="drag_factor"):
        params_from_mapping(data)


# -- closed forms ----------------------------------------------------------------------------------
def test_hover_equilibrium(params: VehicleParams) -> None:
    """Rotors at sqrt(mg/4b) hold the vehicle still: < 1 mm over 5 s (yaw torque and rates stay 0)."""
    h = math.sqrt(params.mass_kg * params.gravity_mps2 / (4 * params.thrust_factor))
    dyn = Dynamics(params)
    dyn.reset(pos_ned_m=(1.0, 2.0, -10.0), rotor_speed_radps=(h,) * 4)
    for _ in range(5000):
        dyn.step((h, h, h, h))
    tr = dyn.truth()
    assert np.linalg.norm(tr.pos_ned_m - [1.0, 2.0, -10.0]) < 1e-3
    assert np.linalg.norm(tr.pos_ned_m - [1.0, 2.0, -10.0]) < 1e-9  # in fact exact to rounding
    assert np.allclose(tr.q_wxyz, [1, 0, 0, 0], atol=1e-12)
    assert tr.t_s == pytest.approx(5.0)


def test_free_fall_matches_half_g_t_squared(params: VehicleParams) -> None:
    p = _no_drag(params)
    dyn = Dynamics(p)
    z0, v0 = -1000.0, -3.0
    dyn.reset(pos_ned_m=(0.0, 0.0, z0), vel_ned_mps=(0.5, 0.0, v0))
    for _ in range(3000):
        dyn.step(None)
    t, g = 3.0, p.gravity_mps2
    z = dyn.s[2]
    assert abs((z - z0) - (v0 * t + 0.5 * g * t * t)) <= 1e-9 * abs(v0 * t + 0.5 * g * t * t)
    assert dyn.s[5] == pytest.approx(v0 + g * t, rel=1e-12)
    assert dyn.s[0] == pytest.approx(0.5 * t, rel=1e-12)  # horizontal momentum conserved
    assert not dyn.armed
    assert dyn.truth().rotor_speed_radps.tolist() == [0.0] * 4


def test_free_fall_with_drag_matches_exponential(params: VehicleParams) -> None:
    """m·v̇ = m·g − k·v  ⇒  v = (mg/k)(1 − e^{−kt/m}); with a steady air velocity w, horizontal v → w."""
    w = (2.0, -1.0, 0.0)
    dyn = Dynamics(params, wind=Wind(steady_ned_mps=w))
    dyn.reset(pos_ned_m=(0.0, 0.0, -1.0e4))
    for _ in range(2000):
        dyn.step(None)
    m, k, g, t = params.mass_kg, params.linear_drag_coeff, params.gravity_mps2, 2.0
    decay = math.exp(-k * t / m)
    assert dyn.s[5] == pytest.approx(m * g / k * (1 - decay), rel=1e-10)
    assert dyn.s[3] == pytest.approx(w[0] * (1 - decay), rel=1e-10)
    assert dyn.s[4] == pytest.approx(w[1] * (1 - decay), rel=1e-10)
    z = -1.0e4 + m * g / k * (t - m / k * (1 - decay))
    assert dyn.s[2] == pytest.approx(z, rel=1e-12)


def test_free_rotation_conserves_energy_and_angular_momentum(params: VehicleParams) -> None:
    """Motors off, no drag, asymmetric inertia: ½ωᵀIω, world I·ω and ½mv² − m·g·z are constant."""
    p = dataclasses.replace(_no_drag(params), inertia_kgm2=(1.0e-3, 2.0e-3, 2.6e-3))
    inertia = np.array(p.inertia_kgm2)
    dyn = Dynamics(p)
    w0 = (3.0, 0.7, -2.0)  # near the intermediate axis too: a tumbling body
    q0 = np.array([0.9, 0.1, -0.3, 0.2])
    dyn.reset(pos_ned_m=(0, 0, -1.0e4), vel_ned_mps=(1.0, -2.0, -5.0), q_wxyz=q0, omega_frd_radps=w0)

    def invariants() -> tuple[float, np.ndarray, float]:
        tr = dyn.truth()
        w = tr.omega_frd_radps
        R = np.array(rotation_matrix(tr.q_wxyz))
        energy = (
            0.5 * p.mass_kg * tr.vel_ned_mps @ tr.vel_ned_mps - p.mass_kg * p.gravity_mps2 * tr.pos_ned_m[2]
        )
        return 0.5 * w @ (inertia * w), R @ (inertia * w), energy

    e0, h0, m0 = invariants()
    spread = []
    for _ in range(5000):
        dyn.step(None)
        spread.append(dyn.s[10:13])
    e1, h1, m1 = invariants()
    assert np.ptp(np.array(spread), axis=0).max() > 1.0  # the body really tumbles
    assert abs(e1 - e0) < 1e-9 * e0
    assert np.linalg.norm(h1 - h0) < 1e-9 * np.linalg.norm(h0)
    assert abs(m1 - m0) < 1e-9 * abs(m0)
    assert math.isclose(sum(v * v for v in dyn.s[6:10]), 1.0, rel_tol=1e-14)


def test_motor_lag_and_limits(params: VehicleParams) -> None:
    """First-order lag: 63.2 % of a step after τ; commands clipped to [Ω_min, Ω_max]; off means 0."""
    tau = params.motor_time_constant_s
    n_tau = round(tau / 0.001)
    dyn = Dynamics(params)
    dyn.reset(pos_ned_m=(0, 0, -1.0e4), rotor_speed_radps=(300.0,) * 4)
    for _ in range(n_tau):
        dyn.step((800.0,) * 4)
    expected = 300.0 + 500.0 * (1 - math.exp(-1.0))  # 616.06 rad/s
    assert dyn.s[13:17] == pytest.approx([expected] * 4, rel=1e-7)  # RK4 of the lag: 1.6e-8
    assert (dyn.s[13] - 300.0) / 500.0 == pytest.approx(0.632, abs=1e-3)
    top = []
    for _ in range(500):
        dyn.step((5000.0, 5000.0, 5000.0, 5000.0))
        top.append(max(dyn.s[13:17]))
    assert max(top) <= params.rotor_speed_max_radps
    assert top[-1] == pytest.approx(params.rotor_speed_max_radps, rel=1e-9)
    for _ in range(500):
        dyn.step((0.0, 20.0, -5.0, 50.0))
    assert dyn.s[13:17] == pytest.approx([params.rotor_speed_min_radps] * 4, rel=1e-9)
    dyn.step(None)
    assert dyn.s[13:17] == [0.0] * 4


# -- ground ----------------------------------------------------------------------------------------
def test_resting_on_the_ground(params: VehicleParams) -> None:
    dyn = Dynamics(params)
    dyn.reset(pos_ned_m=(1.0, 1.0, 0.0), q_wxyz=(math.cos(0.4), 0, 0, math.sin(0.4)))
    assert dyn.landed
    idle = params.rotor_speed_min_radps
    for _ in range(2000):
        dyn.step((idle,) * 4)  # armed at idle: thrust < weight
    tr = dyn.truth()
    assert tr.landed
    assert tr.pos_ned_m.tolist() == [1.0, 1.0, 0.0]
    assert tr.vel_ned_mps.tolist() == [0.0] * 3
    assert tr.q_wxyz == pytest.approx([math.cos(0.4), 0, 0, math.sin(0.4)])


def test_drop_lands_levels_and_takes_off(params: VehicleParams) -> None:
    dyn = Dynamics(params)
    q = np.array([0.95, 0.2, -0.1, 0.2])
    q /= np.linalg.norm(q)
    yaw = math.atan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] ** 2 + q[3] ** 2))
    dyn.reset(pos_ned_m=(0, 0, -2.0), vel_ned_mps=(1.0, 0.0, 0.0), q_wxyz=q, omega_frd_radps=(1.0, -1.0, 0.5))
    zs = []
    for _ in range(3000):
        dyn.step(None)
        zs.append(dyn.s[2])
    assert max(zs) <= 0.0  # never below the ground
    tr = dyn.truth()
    assert tr.landed
    assert tr.vel_ned_mps.tolist() == [0.0] * 3
    assert tr.omega_frd_radps.tolist() == [0.0] * 3
    assert abs(tr.q_wxyz[1]) < 1e-15
    assert abs(tr.q_wxyz[2]) < 1e-15
    # the yaw at touchdown is kept; it was changing in flight, so only check the quaternion is pure yaw
    assert tr.q_wxyz[0] ** 2 + tr.q_wxyz[3] ** 2 == pytest.approx(1.0)
    assert math.isfinite(yaw)
    # thrust above the weight lifts it off
    h = params.hover_rotor_speed_radps * 1.1
    for _ in range(500):
        dyn.step((h,) * 4)
    assert not dyn.landed
    assert dyn.s[2] < -0.01


# -- the model and its conventions, against gcs.flatness -------------------------------------------
def test_open_loop_flight_with_flatness_rotor_speeds(params: VehicleParams) -> None:
    """gcs.flatness (NED) computes the rotor speeds that fly a trajectory; played back open loop through
    ``Dynamics`` (ideal motors, speeds at each step's midpoint) they fly it: eq. 7 torque mapping, rotor
    numbering and spin, gyroscopic term and drag all agree."""
    p = dataclasses.replace(params, motor_time_constant_s=0.0)
    wp = Waypoints(
        times=np.array([0.0, 1.5, 3.0]),
        pos=np.array([[0.0, 0.0, -2.0], [1.5, 1.0, -3.0], [2.5, -0.5, -2.0]]),
        yaw=np.array([0.0, 0.8, 1.5]),
        stops=np.array([True, False, True]),
    )
    traj = plan_waypoints(wp, method="min_snap", yaw_method="min_snap", frame="ned")
    dt = 0.001
    n = 2000
    mid = (np.arange(n) + 0.5) * dt
    st = flat_state(FlatOutputs.from_trajectory(traj, mid), default_vehicle())
    start = flat_state(FlatOutputs.from_trajectory(traj, [0.0]), default_vehicle())
    assert st.feasible.all()  # within [Ω_min, Ω_max]: the limits do not clip
    assert np.abs(st.body_rate_radps).max() > 1.0  # a real manoeuvre
    dyn = Dynamics(p, dt=dt)
    dyn.reset(
        traj.position([0.0], 0)[0], traj.position([0.0], 1)[0], start.quaternion[0], start.body_rate_radps[0]
    )
    speeds = st.rotor_speed_radps.tolist()
    for i in range(n):
        dyn.step(speeds[i])
    end = flat_state(FlatOutputs.from_trajectory(traj, [n * dt]), default_vehicle())
    tr = dyn.truth()
    err = np.linalg.norm(tr.pos_ned_m - traj.position([n * dt], 0)[0])
    print(f"open-loop position error after {n * dt} s: {err:.2e} m")
    assert err < 1e-4
    assert np.linalg.norm(tr.omega_frd_radps - end.body_rate_radps[0]) < 1e-3
    assert abs(tr.q_wxyz @ end.quaternion[0]) == pytest.approx(1.0, abs=1e-8)


def test_wind_gusts_are_seeded_and_have_the_stated_spread() -> None:
    def run(seed: int) -> np.ndarray:
        wind = Wind(
            (1.0, 0.0, 0.0), gust_sd_mps=0.8, gust_time_constant_s=0.5, rng=np.random.default_rng(seed)
        )
        return np.array([wind.advance(0.001) for _ in range(200_000)])

    a, b, c = run(1), run(1), run(2)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    assert a.mean(axis=0) == pytest.approx([1.0, 0.0, 0.0], abs=0.15)
    assert a.std(axis=0) == pytest.approx([0.8] * 3, rel=0.15)  # 200 s = 400 correlation times
    with pytest.raises(ValueError, match="rng"):
        Wind(gust_sd_mps=1.0)
