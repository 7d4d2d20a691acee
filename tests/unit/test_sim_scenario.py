"""Scenarios (sim.scenario): the file and its errors, the options, and each difference seen in the physics.

Every effect is checked against an independent expectation: the hover rotor speed a sagging battery needs
(sqrt(mg/4b)/sqrt(1 − sag)), the thrust at a fixed command, the first-order motor step response at the
overridden τ, the estimate lagging the truth by the latency at constant velocity, the served hover
thrust from the vehicle file's own numbers and the climb rate (1 + error)·g − g it produces.
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rig.ports import free_instance
from sim.dynamics import BatterySag, Dynamics
from sim.interfaces import AttitudeTarget, PositionTarget
from sim.params import ControllerGains, VehicleParams, default_params, load_params
from sim.runner import SimConfig, make_vehicle, vehicle_params
from sim.scenario import (
    Scenario,
    ScenarioError,
    WindScenario,
    add_scenario_arguments,
    apply_overrides,
    load_scenario,
    scenario_from_args,
)
from sim.sensors import SensorConfig
from sim.vehicle import SimVehicle

REPO = Path(__file__).resolve().parents[2]
EXAMPLES = REPO / "missions" / "scenarios"

FULL = """\
vehicle: v.yaml
wind:
  mean_ned_mps: [1.0, -2.0, 0.5]
  turbulence_mps: 0.7
  turbulence_model: dryden
  turbulence_height_m: 10.0
  gusts_mps: 1.5
  gust_duration_s: 3.0
  gust_interval_s: 5.0
battery_sag: 0.2
battery_sag_over_s: 40.0
motor_time_constant_s: 0.05
sensor_latency_s: 0.08
hover_thrust_error: -0.1
"""


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    (tmp_path / "v.yaml").write_bytes((REPO / "sim" / "data" / "default.yaml").read_bytes())
    return tmp_path


def _write(folder: Path, text: str, name: str = "s.yaml") -> Path:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser()
    p.add_argument("--vehicle")
    add_scenario_arguments(p)
    return p


def _args(*argv: str) -> argparse.Namespace:
    return _parser().parse_args(list(argv))


# -- the file -----------------------------------------------------------------------------------------------
def test_every_key_is_read(folder: Path) -> None:
    s = load_scenario(_write(folder, FULL))
    assert s.vehicle == str(folder / "v.yaml")  # resolved against the scenario's folder
    assert s.wind == WindScenario((1.0, -2.0, 0.5), 0.7, "dryden", 10.0, 1.5, 3.0, 5.0)
    assert (s.battery_sag, s.battery_sag_over_s, s.motor_time_constant_s) == (0.2, 40.0, 0.05)
    assert (s.sensor_latency_s, s.hover_thrust_error) == (0.08, -0.1)
    assert s.battery == BatterySag(0.2, 40.0)


def test_empty_file_and_defaults_are_no_scenario(folder: Path) -> None:
    assert load_scenario(_write(folder, "# nothing\n")) == Scenario()
    w = Scenario().wind
    assert (w.turbulence_height_m, w.gust_duration_s, w.gust_interval_s, Scenario().battery_sag_over_s) == (
        5.0,
        2.0,
        8.0,
        60.0,
    )
    assert Scenario().describe() == ""
    assert Scenario().battery is None


@pytest.mark.parametrize(
    ("text", "where", "words"),
    [
        ("battery_sagg: 0.1\n", ":1:1: battery_sagg", "unknown key"),
        ("wind:\n  gust_mps: 2\n", ":2:3: wind.gust_mps", "unknown key"),
        ("battery_sag: lots\n", ":1:1: battery_sag", "expected a number"),
        ("battery_sag: 3e-6\n", ":1:1: battery_sag", "YAML 1.1"),
        ("battery_sag: true\n", ":1:1: battery_sag", "expected a number"),
        ("battery_sag: 1.0\n", ":1:1: battery_sag", "must be >= 0 and < 1"),
        ("sensor_latency_s: -0.1\n", ":1:1: sensor_latency_s", "must be >= 0"),
        ("motor_time_constant_s: -0.02\n", ":1:1: motor_time_constant_s", "must be >= 0"),
        ("battery_sag_over_s: .nan\n", ":1:1: battery_sag_over_s", "finite"),
        ("hover_thrust_error: -1.0\n", ":1:1: hover_thrust_error", "must be > -1"),
        ("\nwind:\n  turbulence_mps: -1\n", ":3:3: wind.turbulence_mps", "must be >= 0"),
        ("wind:\n  gusts_mps: -2\n", ":2:3: wind.gusts_mps", "must be >= 0"),
        ("wind:\n  gust_interval_s: 0\n", ":2:3: wind.gust_interval_s", "must be > 0"),
        ("wind:\n  gust_duration_s: 0\n", ":2:3: wind.gust_duration_s", "must be > 0"),
        ("wind:\n  turbulence_height_m: 500\n", ":2:3: wind.turbulence_height_m", "<= 304.8"),
        ("wind:\n  mean_ned_mps: [1, 2]\n", ":2:3: wind.mean_ned_mps", "three numbers"),
        ("wind:\n  mean_ned_mps: [1, 2, 3, 4]\n", ":2:3: wind.mean_ned_mps", "three numbers"),
        ("wind:\n  mean_ned_mps: [1, x, 3]\n", ":2:3: wind.mean_ned_mps", "expected a number"),
        ("wind:\n  mean_ned_mps: 3\n", ":2:3: wind.mean_ned_mps", "three numbers"),
        ("wind:\n  turbulence_model: von_karman\n", ":2:3: wind.turbulence_model", "dryden"),
        ("wind: 3\n", ":1:1: wind", "mapping"),
        ("vehicle: 7\n", ":1:1: vehicle", "file name"),
        ("vehicle: missing.yaml\n", ":1:1: vehicle", "no such vehicle file"),
        ("vehicle: bad.yaml\n", ":1:1: vehicle", "invalid vehicle file"),
        ("battery_sag: 0.1\nbattery_sag: 0.2\n", ":2:1: battery_sag", "given twice"),
        ("battery_sag: [0.1\n", ":2:1", "not valid YAML"),
        ("- 1\n- 2\n", "", "one mapping"),
    ],
)
def test_errors_name_file_line_column_and_key(folder: Path, text: str, where: str, words: str) -> None:
    (folder / "bad.yaml").write_text("mass_kg: -1\n", encoding="utf-8")
    path = _write(folder, text)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    message = str(err.value)
    assert message.startswith(f"{path}{where}"), message
    assert words in message, message
    assert isinstance(err.value, ValueError)


def test_unreadable_file_is_a_scenario_error(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="cannot read the scenario"):
        load_scenario(tmp_path / "nope.yaml")


def test_dataclasses_check_their_values_too() -> None:
    with pytest.raises(ScenarioError, match="battery_sag"):
        Scenario(battery_sag=-0.1)
    with pytest.raises(ScenarioError, match=r"wind\.mean_ned_mps"):
        WindScenario(mean_ned_mps=(1.0, 2.0))  # type: ignore[arg-type]


def test_example_scenarios_load_and_their_vehicles_load_in_gcs_and_sim() -> None:
    from gcs.vehicle import load_vehicle

    names = {p.stem for p in EXAMPLES.glob("*.yml") if not p.stem.endswith("-vehicle")}
    assert names == {"heavy", "no-drag", "drag3x", "hover-off", "windy", "battery"}
    for name in sorted(names):
        s = load_scenario(EXAMPLES / f"{name}.yml")
        print(f"{name}: {s.describe()}")
    default = default_params()
    for p in EXAMPLES.glob("*-vehicle.yml"):
        assert load_vehicle(p).mass_kg == load_params(p).mass_kg
    heavy = load_params(load_scenario(EXAMPLES / "heavy.yml").vehicle or "")
    assert heavy.mass_kg == pytest.approx(1.3 * default.mass_kg, rel=1e-12)
    assert load_params(EXAMPLES / "no-drag-vehicle.yml").linear_drag_coeff == 0.0
    assert load_params(EXAMPLES / "drag3x-vehicle.yml").linear_drag_coeff == 0.75
    assert load_scenario(EXAMPLES / "hover-off.yml").hover_thrust_error == 0.15
    windy = load_scenario(EXAMPLES / "windy.yml").wind
    assert math.hypot(*windy.mean_ned_mps) == 3.0
    assert 0.5 <= windy.turbulence_mps <= 1.0
    assert windy.gusts_mps == 2.0
    battery = load_scenario(EXAMPLES / "battery.yml")
    assert (battery.battery_sag, battery.battery_sag_over_s) == (0.10, 30.0)


# -- the options ------------------------------------------------------------------------------------------
def test_no_option_is_no_scenario() -> None:
    assert scenario_from_args(_args()) is None


def test_options_override_the_file_key_by_key(folder: Path) -> None:
    path = _write(folder, FULL)
    argv = ["--scenario", str(path), "--battery-sag", "0.05", "--wind=-3,0,0", "--motor-tau", "0"]
    s = scenario_from_args(_args(*argv))
    assert s is not None
    assert s.battery_sag == 0.05
    assert s.battery_sag_over_s == 40.0  # from the file
    assert s.wind.mean_ned_mps == (-3.0, 0.0, 0.0)
    assert s.wind.turbulence_mps == 0.7  # from the file
    assert s.motor_time_constant_s == 0.0
    only = scenario_from_args(_args("--turbulence", "0.5", "--gusts", "1", "--sensor-latency", "0.02"))
    assert only == Scenario(wind=WindScenario(turbulence_mps=0.5, gusts_mps=1.0), sensor_latency_s=0.02)
    assert scenario_from_args(_args("--vehicle", str(folder / "v.yaml"))) == Scenario(
        vehicle=str(folder / "v.yaml")
    )


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["--battery-sag", "1.5"], "--battery-sag: must be >= 0 and < 1, got 1.5"),
        (["--turbulence", "-1"], "--turbulence: must be >= 0"),
        (["--gusts", "nan"], "--gusts: expected a finite number"),
        (["--sensor-latency", "-0.01"], "--sensor-latency: must be >= 0"),
        (["--motor-tau", "-1"], "--motor-tau: must be >= 0"),
        (["--hover-thrust-error", "-2"], "--hover-thrust-error: must be > -1"),
        (["--vehicle", "nowhere.yaml"], "--vehicle: no such vehicle file nowhere.yaml"),
    ],
)
def test_option_errors_name_the_option(argv: list[str], words: str) -> None:
    with pytest.raises(ScenarioError) as err:
        scenario_from_args(_args(*argv))
    assert str(err.value) == words or str(err.value).startswith(words), str(err.value)


def test_apply_overrides_refuses_unknown_keys() -> None:
    with pytest.raises(ScenarioError, match="not a scenario key"):
        apply_overrides(Scenario(), {"wind.speed": 3.0})


# -- no scenario: exactly as before ------------------------------------------------------------------------
def _fly(vehicle: SimVehicle) -> np.ndarray:
    vehicle.reset((0.0, 0.0, 0.0), 0.0)
    out = []
    for _ in range(4):
        vehicle.advance(0.5, PositionTarget(pos_ned_m=np.array([1.0, 0.5, -1.5]), yaw_rad=0.3))
        t, e = vehicle.truth, vehicle.estimate
        out.append(np.concatenate([t.pos_ned_m, t.vel_ned_mps, t.q_wxyz, t.rotor_speed_radps, e.pos_ned_m]))
    return np.array(out)


@pytest.mark.parametrize("scenario", [None, Scenario()])
def test_no_scenario_is_bit_identical_to_the_vehicle_built_the_old_way(scenario: Scenario | None) -> None:
    old = SimVehicle(default_params(), ControllerGains(), np.random.default_rng(5), wind=None, dt=0.001)
    new, desc = make_vehicle(SimConfig(seed=5, scenario=scenario))
    assert isinstance(new, SimVehicle)
    assert desc == "SimVehicle default"
    assert np.array_equal(_fly(old), _fly(new))
    assert {k: p.value for k, p in vehicle_params(SimConfig(scenario=scenario)).items()} == {
        k: p.value for k, p in vehicle_params(SimConfig()).items()
    }


def test_a_scenario_leaves_the_sensor_noise_draws_alone() -> None:
    """Wind, gusts and latency change the flight, not the sensors' Generator: the same biases, and the
    same Generator state after the same number of steps (the draws are the same calls)."""
    windy = Scenario(wind=WindScenario((0.0, 3.0, 0.0), 0.8, gusts_mps=2.0), sensor_latency_s=0.05)
    a, _ = make_vehicle(SimConfig(seed=9))
    b, desc = make_vehicle(SimConfig(seed=9, scenario=windy))
    assert isinstance(a, SimVehicle)
    assert isinstance(b, SimVehicle)
    assert "Dryden" in desc
    assert a.sensors.gyro_bias == b.sensors.gyro_bias
    assert a.sensors.accel_bias == b.sensors.accel_bias
    ta, tb = _fly(a), _fly(b)
    assert not np.array_equal(ta, tb)
    assert a.sensors.rng.bit_generator.state == b.sensors.rng.bit_generator.state
    assert a.sensors.gyro_bias == b.sensors.gyro_bias  # the random walks too


# -- battery sag --------------------------------------------------------------------------------------------
def test_battery_sag_scales_the_thrust_at_a_fixed_command_over_armed_time() -> None:
    """Rotors commanded at 700 rad/s: after settling, thrust = 4b·700²·(1 − 0.2·t/10) at armed time t,
    and 0.8 of it from t = 10 s on; disarmed time does not count."""
    p = default_params()
    dyn = Dynamics(p, dt=0.001, battery=BatterySag(0.2, 10.0))
    dyn.reset((0.0, 0.0, -100.0))
    for _ in range(1000):  # disarmed 1 s: falls, the battery does not sag
        dyn.step(None)
    assert dyn.armed_s == 0.0
    full = 4 * p.thrust_factor * 700.0**2
    seen = {}
    for k in range(1, 15_001):
        dyn.s[0:6] = [0.0, 0.0, -100.0, 0.0, 0.0, 0.0]  # keep it in the air; only the rotors matter
        dyn.step([700.0] * 4)
        if k in (2000, 5000, 10_000, 10_500, 15_000):
            seen[k] = dyn.thrust_n / full
    print(
        "thrust / unsagged at 2, 5, 10, 10.5, 15 s armed:", {k / 1000: round(v, 6) for k, v in seen.items()}
    )
    # on the ramp the motors (a first-order lag, τ = 20 ms) follow it τ late; the command of each 1 ms
    # step uses the armed time at its start (1 ms more): 3e-5 covers that and the ramp's √ curvature
    tau = p.motor_time_constant_s
    assert seen[2000] == pytest.approx(1 - 0.2 * (2.0 - tau) / 10.0, rel=3e-5)
    assert seen[5000] == pytest.approx(1 - 0.2 * (5.0 - tau) / 10.0, rel=3e-5)
    assert seen[10_500] == pytest.approx(0.8, rel=1e-9)  # settled after the ramp (e^(−25))
    assert seen[15_000] == pytest.approx(0.8, rel=1e-12)
    assert dyn.armed_s == pytest.approx(15.0, abs=1e-9)


def test_battery_sag_raises_the_hover_command_as_one_over_sqrt_scale() -> None:
    """Hovering on its own controller (which does not know), the mean rotor command after a 10 % sag is
    sqrt(mg/4b)/sqrt(0.9), while the true rotor speeds stay at sqrt(mg/4b)."""
    p = default_params()
    veh = SimVehicle(
        p,
        ControllerGains(),
        np.random.default_rng(1),
        sensors=SensorConfig.ideal(),
        battery=BatterySag(0.1, 5.0),
    )
    veh.reset((0.0, 0.0, -2.0), 0.0, hovering=True)
    target = PositionTarget(pos_ned_m=np.array([0.0, 0.0, -2.0]), yaw_rad=0.0)
    veh.advance(10.0, target)
    commands, rotors = [], []
    for _ in range(2000):
        veh.step(target)
        commands.append(np.mean(veh.rotor_command_radps or [0.0]))
        rotors.append(np.mean(veh.truth.rotor_speed_radps))
    want = p.hover_rotor_speed_radps / math.sqrt(0.9)
    print(f"hover command {np.mean(commands):.2f} rad/s (theory {want:.2f}), rotors {np.mean(rotors):.2f} "
          f"({p.hover_rotor_speed_radps:.2f})")  # fmt: skip
    assert np.mean(commands) == pytest.approx(want, rel=1e-4)
    assert np.mean(rotors) == pytest.approx(p.hover_rotor_speed_radps, rel=1e-4)


def test_battery_from_the_scenario_reaches_the_physics() -> None:
    vehicle, desc = make_vehicle(SimConfig(scenario=Scenario(battery_sag=0.1, battery_sag_over_s=30.0)))
    assert isinstance(vehicle, SimVehicle)
    assert vehicle.dynamics.battery == BatterySag(0.1, 30.0)
    assert "battery sag 10% over 30 s" in desc
    assert vehicle.controller.p == default_params()  # the controller flies the file's model


# -- motor lag ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("tau", [0.01, 0.06])
def test_motor_time_constant_override_shows_in_the_step_response(tau: float) -> None:
    """300 → 800 rad/s: 1 − e^(−t/τ) of the way at t = τ and 3τ with the overridden τ — exactly RK4's
    amplification 1 − R(h/τ)ⁿ, R(x) = 1 − x + x²/2 − x³/6 + x⁴/24, and within 2e-5 of the exponential."""
    vehicle, _ = make_vehicle(SimConfig(scenario=Scenario(motor_time_constant_s=tau)))
    assert isinstance(vehicle, SimVehicle)
    dyn = vehicle.dynamics
    assert dyn.params.motor_time_constant_s == tau
    assert load_params(REPO / "sim" / "data" / "default.yaml").motor_time_constant_s == 0.02
    dyn.reset((0.0, 0.0, -50.0), rotor_speed_radps=(300.0,) * 4)
    fractions = {}
    for k in range(1, round(3 * tau / dyn.dt) + 1):
        dyn.step([800.0] * 4)
        t = k * dyn.dt
        for mult in (1, 3):
            if abs(t - mult * tau) < 1e-9:
                fractions[mult] = (dyn.s[13] - 300.0) / 500.0
    print(f"τ = {tau}: {fractions}")
    x = dyn.dt / tau
    R = 1 - x + x**2 / 2 - x**3 / 6 + x**4 / 24
    for mult in (1, 3):
        assert fractions[mult] == pytest.approx(1 - R ** round(mult * tau / dyn.dt), rel=1e-12)
        assert fractions[mult] == pytest.approx(1 - math.exp(-mult), rel=2e-5)


# -- sensor latency ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("latency", [0.0, 0.04, 0.1])
def test_sensor_latency_makes_the_estimate_lag_the_truth(latency: float) -> None:
    """At a steady 1 m/s north the estimate trails the truth by 1 m/s × latency (ideal sensors: the
    filter follows its fixes; the estimate runs up to one 1 ms physics step ahead of the truth)."""
    veh = SimVehicle(
        default_params(), ControllerGains(), np.random.default_rng(1), sensors=SensorConfig.ideal(),
        sensor_latency_s=latency,
    )  # fmt: skip
    veh.reset((0.0, 0.0, -2.0), 0.0, hovering=True)
    target = PositionTarget(vel_ned_mps=np.array([1.0, 0.0, 0.0]), yaw_rad=0.0)
    veh.advance(5.0, target)
    lags = []
    for _ in range(2000):
        veh.step(target)
        lags.append((veh.truth.pos_ned_m[0] - veh.estimate.pos_ned_m[0]) / veh.truth.vel_ned_mps[0])
    print(f"latency {latency} s: estimate behind the truth by {np.mean(lags) * 1000:.2f} ms "
          f"({min(lags) * 1000:.2f}-{max(lags) * 1000:.2f})")  # fmt: skip
    assert np.mean(lags) == pytest.approx(latency, abs=0.001)
    assert max(lags) - min(lags) < 0.0015


def _mean_lag_s(latency_s: float, seed: int) -> float:
    vehicle, _ = make_vehicle(SimConfig(seed=seed, scenario=Scenario(sensor_latency_s=latency_s)))
    assert isinstance(vehicle, SimVehicle)
    assert vehicle.sensor_latency_s == pytest.approx(latency_s)
    vehicle.reset((0.0, 0.0, -2.0), 0.0, hovering=True)
    target = PositionTarget(vel_ned_mps=np.array([1.0, 0.0, 0.0]), yaw_rad=0.0)
    vehicle.advance(5.0, target)
    lags = []
    for _ in range(200):
        vehicle.advance(0.05, target)
        lags.append(
            (vehicle.truth.pos_ned_m[0] - vehicle.estimate.pos_ned_m[0]) / vehicle.truth.vel_ned_mps[0]
        )
    return float(np.mean(lags))


def test_latency_from_the_scenario_with_noisy_sensors() -> None:
    """The scenario's latency reaches the vehicle (default, noisy sensors; 10 s at 1 m/s). The noise draw
    is the same with and without it, so the difference of the mean lags is the latency (within 2 ms;
    measured 0.1001-0.1002 s over six seeds); the lag itself within 5 ms (0.4-2 ms of filter error)."""
    with_latency, without = _mean_lag_s(0.1, 2), _mean_lag_s(0.0, 2)
    print(
        f"noisy sensors: lag {with_latency * 1000:.1f} ms with 0.1 s latency, {without * 1000:.1f} ms without"
    )
    assert with_latency - without == pytest.approx(0.1, abs=0.002)
    assert with_latency == pytest.approx(0.1, abs=0.005)


# -- hover thrust error ------------------------------------------------------------------------------------
def test_hover_thrust_error_is_in_the_served_parameter_only() -> None:
    """MPC_THR_HOVER = m·g/(4·b·Ω_max²)·1.15 from the file's numbers; the vehicle flies its true thrust:
    commanded the served hover thrust (through SET_ATTITUDE_TARGET's normalised thrust, newtons from the
    real 4·b·Ω_max²) it accelerates upwards at 0.15·g."""
    p = default_params()
    true_hover = p.mass_kg * p.gravity_mps2 / (4 * p.thrust_factor * p.rotor_speed_max_radps**2)
    config = SimConfig(scenario=Scenario(hover_thrust_error=0.15))
    served = vehicle_params(config)
    assert served["MPC_THR_HOVER"].value == pytest.approx(true_hover * 1.15, rel=1e-12)
    assert served["SIM_THRUST_MAX_N"].value == pytest.approx(4 * p.thrust_factor * p.rotor_speed_max_radps**2)
    vehicle, _ = make_vehicle(config)
    assert isinstance(vehicle, SimVehicle)
    assert vehicle.dynamics.params == p  # the physics is the file's
    climb = _hover_climb(served["MPC_THR_HOVER"].value)
    print(f"climb acceleration at the served hover thrust: {climb:.5f} m/s² (0.15 g = {0.15 * 9.81:.5f})")
    assert climb == pytest.approx(0.15 * p.gravity_mps2, rel=1e-4)


def _hover_climb(thrust_norm: float) -> float:
    """Upward acceleration at ``thrust_norm``, level, from a hover, of a drag-free default vehicle: the
    velocity change from 0.2 s (motors settled: 10τ, e^(−10)) to 0.4 s."""
    import dataclasses

    p: VehicleParams = dataclasses.replace(default_params(), linear_drag_coeff=0.0)
    veh = SimVehicle(p, ControllerGains(), np.random.default_rng(1), sensors=SensorConfig.ideal())
    veh.reset((0.0, 0.0, -5.0), 0.0, hovering=True)
    target = AttitudeTarget(q_wxyz=np.array([1.0, 0.0, 0.0, 0.0]), thrust_norm=thrust_norm)
    veh.advance(0.2, target)
    v0 = veh.truth.vel_ned_mps[2]
    veh.advance(0.2, target)
    return -(veh.truth.vel_ned_mps[2] - v0) / 0.2


# -- the command lines --------------------------------------------------------------------------------------
@pytest.mark.parametrize("command", [["-m", "gcs.cli.main", "sim"], ["-m", "sim"]])
def test_a_bad_scenario_exits_2_with_a_message(tmp_path: Path, command: list[str]) -> None:
    bad = _write(tmp_path, "wind:\n  turbulence_mps: -1\n", "bad.yaml")
    cmd = [sys.executable, *command, "--scenario", str(bad), "--duration", "0.1", "--instance", "150"]
    res = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=60, check=False)
    prog = "gcs sim" if "gcs.cli.main" in command else "python -m sim"
    assert res.returncode == 2, res.stderr
    assert res.stderr == f"{prog}: {bad}:2:3: wind.turbulence_mps: must be >= 0, got -1\n"
    assert "Traceback" not in res.stderr
    again = [sys.executable, *command, "--battery-sag", "2", "--duration", "0.1", "--instance", "150"]
    res = subprocess.run(again, cwd=REPO, capture_output=True, text=True, timeout=60, check=False)
    assert res.returncode == 2
    assert res.stderr == f"{prog}: --battery-sag: must be >= 0 and < 1, got 2\n"


def test_gcs_sim_records_the_wind(tmp_path: Path) -> None:
    """``gcs sim --scenario windy.yml --record``: /sim/wind at the truth rate, valid against gcs.Wind,
    its parts adding up to the air velocity, the mean as in the file."""
    from gcs.recorder import check, iter_records

    log = tmp_path / "v.mcap"
    instance = str(free_instance(150))
    cmd = [sys.executable, "-m", "gcs.cli.main", "sim", "--scenario", str(EXAMPLES / "windy.yml"),
           "--duration", "2", "--speed", "20", "--record", str(log), "--instance", instance]  # fmt: skip
    res = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=120, check=False)
    assert res.returncode == 0, res.stderr
    result = check(log)
    assert result.ok, result.problems
    winds = [r.decoded() for r in iter_records(log) if r.topic == "/sim/wind"]
    assert len(winds) >= 90  # 50 Hz for 2 s
    for w in winds:
        assert w["mean_mps"] == [0.0, 3.0, 0.0]
        parts = np.add(np.add(w["mean_mps"], w["turbulence_mps"]), w["gust_mps"])
        assert np.allclose(parts, w["air_vel_mps"], atol=1e-12)
    assert np.std([w["turbulence_mps"][1] for w in winds]) > 0.0


def test_gcs_wind_schema_accepts_and_refuses() -> None:
    """The gcs.Wind schema (what tests/unit/test_recorder_schemas.py checks for every schema)."""
    import json

    from jsonschema.validators import validator_for

    schema = json.loads((REPO / "gcs" / "recorder" / "schemas" / "gcs.Wind.json").read_text())
    validator = validator_for(schema)(schema)
    validator.check_schema(schema)
    good = {"timestamp": {"sec": 1, "nsec": 2}, "air_vel_mps": [1.0, 2.0, 0.0], "mean_mps": [1.0, 2.0, 0.0],
            "turbulence_mps": [0.0, 0.0, 0.0], "gust_mps": [0.0, 0.0, 0.0], "frame": "ned"}  # fmt: skip
    assert validator.is_valid(good)
    assert schema["title"] == "gcs.Wind"
    assert set(schema["required"]) == set(schema["properties"])
    for bad in ({**good, "frame": "flu"}, {**good, "gust_mps": [0.0, 0.0]}, {**good, "extra": 1},
                {k: v for k, v in good.items() if k != "mean_mps"}):  # fmt: skip
        assert not validator.is_valid(bad)
