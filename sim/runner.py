"""The simulation loop: physics at 1 kHz in simulated time, the autopilot, the MAVLink endpoint.

:func:`run` is the one entry point (``python -m sim``, tests in a thread, ``gcs sim``). Simulated time
advances with a clock: real time by default, ``speed`` times faster, or as fast as the CPU allows
(``speed=math.inf``); ``time_boot_ms`` in every message is simulated time. Recording hooks:
``on_mavlink(direction, link, frame_bytes)`` for every frame received ("rx") or sent ("tx"),
``on_truth(truth)`` at ``truth_rate_hz`` of simulated time. Nothing here imports ``gcs``.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, fields, is_dataclass, replace
from typing import TYPE_CHECKING, Any, Protocol, TextIO

import numpy as np

from sim import autopilot as ap
from sim.endpoint import Endpoint, EndpointConfig, MavlinkHook
from sim.interfaces import AttitudeTarget, Estimate, MotorsOff, Target, TruthState
from wire.clock import Clock, ScaledClock

if TYPE_CHECKING:
    from sim.scenario import Scenario


class Vehicle(Protocol):
    """What the runner needs of a vehicle: fixed-step physics, its truth and its onboard estimate."""

    @property
    def t_s(self) -> float: ...

    def step(self, target: Target) -> None: ...

    @property
    def truth(self) -> TruthState: ...

    @property
    def estimate(self) -> Estimate: ...


@dataclass(frozen=True)
class SimConfig:
    """Everything ``python -m sim`` takes on its command line.

    ``scenario`` (``sim.scenario.Scenario``, e.g. ``load_scenario(path)``): how the flown vehicle differs
    from its model; None (the default) is exactly the vehicle without scenarios. ``vehicle_file``, when
    set, wins over the scenario's ``vehicle``.
    """

    instance: int = 0
    bind: str = "127.0.0.1"
    remote_host: str = "127.0.0.1"
    duration_s: float | None = None  # simulated seconds; None = until stopped
    signing_key: bytes | None = None
    require_signing: bool = False
    vehicle_file: str | None = None
    seed: int = 0
    dt_s: float = 0.001
    home_lat_deg: float = 47.397742
    home_lon_deg: float = 8.545594
    home_alt_m: float = 488.0
    truth_rate_hz: float = 50.0
    status_interval_s: float = 1.0  # real seconds between status lines (0 = none)
    params: dict[str, float] = field(default_factory=dict)  # initial parameter overrides by name
    scenario: Scenario | None = None
    # Lockstep: simulated time advances only to the time a ground station grants (SYSTEM_TIME's
    # time_boot_ms); released to the clock after ``lockstep_release_s`` real seconds without a grant.
    lockstep: bool = False
    lockstep_release_s: float = 5.0

    def endpoint_config(self) -> EndpointConfig:
        return EndpointConfig(
            instance=self.instance,
            bind=self.bind,
            remote_host=self.remote_host,
            signing_key=self.signing_key,
            require_signing=self.require_signing,
            home_lat_deg=self.home_lat_deg,
            home_lon_deg=self.home_lon_deg,
            home_alt_m=self.home_alt_m,
            lockstep=self.lockstep,
        )


# ----- the fallback vehicle ---------------------------------------------------------------------------------
class KinematicVehicle:
    """A point mass that follows targets with first-order lags (tests, and when ``sim.vehicle`` is missing).

    Position targets: velocity command = feed-forward + ``k_pos``·error, limited to ``v_max``; NaN axes
    are not controlled. Attitude targets: the attitude is taken at once, thrust accelerates along body −z
    (``hover_thrust`` hovers). Ground at z = 0 (NED): landed when on it and not climbing.
    ``pos_valid_after_s`` models an estimator converging after boot.
    """

    def __init__(
        self,
        *,
        dt: float = 0.001,
        pos_valid_after_s: float = 0.0,
        hover_thrust: float = 0.5,
        k_pos: float = 2.0,
        v_max: float = 5.0,
        g: float = 9.81,
    ) -> None:
        self.dt = dt
        self._t = 0.0
        self.pos = np.zeros(3)
        self.vel = np.zeros(3)
        self.q = np.array([1.0, 0.0, 0.0, 0.0])
        self.omega = np.zeros(3)
        self.pos_valid_after_s = pos_valid_after_s
        self.hover_thrust = hover_thrust
        self.k_pos = k_pos
        self.v_max = v_max
        self.g = g
        self.rotor = np.zeros(4)

    @property
    def t_s(self) -> float:
        return self._t

    @property
    def landed(self) -> bool:
        return bool(self.pos[2] >= -1e-3 and self.vel[2] >= -1e-3)

    def step(self, target: Target) -> None:
        dt = self.dt
        if isinstance(target, MotorsOff):
            acc = np.array([0.0, 0.0, self.g])
            self.rotor[:] = 0.0
            self.vel += acc * dt
        elif isinstance(target, AttitudeTarget):
            if target.q_wxyz is not None:
                self.q = np.array(target.q_wxyz, dtype=float)
            thrust = self.hover_thrust if target.thrust_norm is None else target.thrust_norm
            w, x, y, z = self.q
            body_z = np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
            acc = -body_z * self.g * thrust / self.hover_thrust + np.array([0.0, 0.0, self.g])
            self.vel += acc * dt
            self.rotor[:] = 400.0
        else:
            v_cmd = np.zeros(3) if target.vel_ned_mps is None else np.nan_to_num(target.vel_ned_mps)
            if target.pos_ned_m is not None:
                err = np.nan_to_num(np.asarray(target.pos_ned_m) - self.pos)
                v_cmd = v_cmd + self.k_pos * err
            speed = float(np.linalg.norm(v_cmd))
            if speed > self.v_max:
                v_cmd *= self.v_max / speed
            self.vel += (v_cmd - self.vel) * min(1.0, dt / 0.1)
            if target.yaw_rad is not None and math.isfinite(target.yaw_rad):
                self.q = ap.quat_from_yaw(target.yaw_rad)
            self.rotor[:] = 600.0
        self.pos += self.vel * dt
        if self.pos[2] > 0.0:  # the ground
            self.pos[2] = 0.0
            self.vel[:] = 0.0
        self._t = round(self._t + dt, 9)

    @property
    def truth(self) -> TruthState:
        return TruthState(
            t_s=self._t,
            pos_ned_m=self.pos.copy(),
            vel_ned_mps=self.vel.copy(),
            q_wxyz=self.q.copy(),
            omega_frd_radps=self.omega.copy(),
            rotor_speed_radps=self.rotor.copy(),
            landed=self.landed,
        )

    @property
    def estimate(self) -> Estimate:
        return Estimate(
            t_s=self._t,
            pos_ned_m=self.pos.copy(),
            vel_ned_mps=self.vel.copy(),
            q_wxyz=self.q.copy(),
            omega_frd_radps=self.omega.copy(),
            pos_valid=self._t >= self.pos_valid_after_s,
        )


# ----- building the simulation ------------------------------------------------------------------------------
def _vehicle_params_and_gains(config: SimConfig) -> tuple[Any, Any]:
    """The parameters the physics flies (the vehicle file, the scenario's motor lag) and the gains."""
    from sim import params as sp

    scenario = config.scenario
    path = config.vehicle_file or (scenario.vehicle if scenario is not None else None)
    vp = sp.load_params(path) if path else sp.default_params()
    if scenario is not None and scenario.motor_time_constant_s is not None:
        vp = replace(vp, motor_time_constant_s=scenario.motor_time_constant_s)
    return vp, sp.ControllerGains()


def make_vehicle(config: SimConfig) -> tuple[Vehicle, str]:
    """The physics vehicle ``sim.vehicle.SimVehicle`` and a description; the kinematic stand-in only
    when ``sim.vehicle`` does not exist yet."""
    try:
        from sim.vehicle import SimVehicle  # type: ignore[import-not-found,unused-ignore]
    except ModuleNotFoundError as exc:
        if exc.name != "sim.vehicle":
            raise
        return KinematicVehicle(dt=config.dt_s), "kinematic stand-in (sim.vehicle missing)"
    vp, gains = _vehicle_params_and_gains(config)
    rng = np.random.default_rng(config.seed)  # the sensors'; a scenario's parts have their own
    desc = f"SimVehicle {getattr(vp, 'name', '')}".strip()
    sc = config.scenario
    if sc is None:
        return SimVehicle(vp, gains, rng, wind=None, dt=config.dt_s), desc
    vehicle: Vehicle = SimVehicle(
        vp,
        gains,
        rng,
        wind=sc.make_wind(config.seed),
        dt=config.dt_s,
        battery=sc.battery,
        sensor_latency_s=sc.sensor_latency_s,
    )
    what = sc.describe()
    return vehicle, f"{desc}; {what}" if what else desc


def vehicle_params(config: SimConfig) -> dict[str, ap.Param]:
    """Parameters describing the vehicle and its controller, served over MAVLink (read-only in effect:
    the physics reads its file and gains once at start). A scenario's ``hover_thrust_error`` serves
    ``MPC_THR_HOVER`` as true × (1 + error); nothing else of a scenario is served."""
    out: dict[str, ap.Param] = {}
    try:
        vp, gains = _vehicle_params_and_gains(config)
    except ImportError:
        return {"MPC_THR_HOVER": ap.Param(0.5, ap.REAL32, "hover thrust, normalised")}
    hover = getattr(vp, "hover_thrust_norm", None)
    if hover is None:
        hover = vp.mass_kg * vp.gravity_mps2 / vp.max_thrust_n
    if config.scenario is not None:
        hover *= 1.0 + config.scenario.hover_thrust_error
    out["MPC_THR_HOVER"] = ap.Param(float(hover), ap.REAL32, "hover thrust, normalised 0..1")
    out["SIM_MASS_KG"] = ap.Param(float(vp.mass_kg), ap.REAL32, "vehicle mass, kg")
    out["SIM_THRUST_MAX_N"] = ap.Param(float(vp.max_thrust_n), ap.REAL32, "collective thrust at 1.0, N")
    out["SIM_THRUST_MIN_N"] = ap.Param(float(vp.min_thrust_n), ap.REAL32, "collective thrust at idle, N")
    out["SIM_THRUST_FACT"] = ap.Param(float(vp.thrust_factor), ap.REAL32, "rotor thrust factor b, N s^2")
    out["SIM_OMEGA_MAX"] = ap.Param(float(vp.rotor_speed_max_radps), ap.REAL32, "max rotor speed, rad/s")
    out["SIM_OMEGA_MIN"] = ap.Param(float(vp.rotor_speed_min_radps), ap.REAL32, "min rotor speed, rad/s")
    out["SIM_GRAVITY"] = ap.Param(float(vp.gravity_mps2), ap.REAL32, "gravity, m/s^2")
    if is_dataclass(gains):
        for f in fields(gains):
            name = ("CTL_" + f.name.upper())[:16]
            if name in out:  # two fields cut to the same 16 characters: serve the first only
                continue
            out[name] = ap.Param(float(getattr(gains, f.name)), ap.REAL32, f"controller gain {f.name}")
    return out


class Simulation:
    """One vehicle, its autopilot and its endpoint; :meth:`run` drives them with a clock."""

    def __init__(
        self,
        config: SimConfig | None = None,
        *,
        vehicle: Vehicle | None = None,
        on_mavlink: MavlinkHook | None = None,
        on_truth: Callable[[TruthState], None] | None = None,
        wall_time: Callable[[], float] = time.time,
    ) -> None:
        self.config = config or SimConfig()
        if vehicle is None:
            vehicle, self.vehicle_desc = make_vehicle(self.config)
        else:
            self.vehicle_desc = type(vehicle).__name__
        self.vehicle = vehicle
        params = vehicle_params(self.config)
        self.autopilot = ap.Autopilot(params)
        for name, value in self.config.params.items():
            if name not in self.autopilot.params:
                raise ValueError(f"unknown parameter {name!r}")
            self.autopilot.params[name].value = float(value)
        self.endpoint = Endpoint(
            self.autopilot,
            self.config.endpoint_config(),
            wall_time=wall_time,
            on_mavlink=on_mavlink,
            attitude_setpoint=self._controller_setpoint,
        )
        self.on_truth = on_truth
        self._next_truth = 0.0
        self.steps = 0
        self.ready = threading.Event()  # set once the sockets are bound and the loop runs

    @property
    def t_s(self) -> float:
        return self.vehicle.t_s

    def _controller_setpoint(self) -> tuple[tuple[float, ...], float] | None:
        """The vehicle controller's last attitude setpoint and its thrust normalised by the vehicle's full
        thrust (what PX4's ATTITUDE_TARGET says in HOLD); None for a vehicle without one."""
        ctrl = getattr(self.vehicle, "controller", None)
        params = getattr(self.vehicle, "params", None)
        if ctrl is None or params is None or ctrl.rotor_cmd is None:
            return None
        return tuple(ctrl.q_sp), float(ctrl.thrust_sp_n) / float(params.max_thrust_n)

    def close(self) -> None:
        self.endpoint.close()

    def step(self) -> None:
        """One physics step with the autopilot's target."""
        v = self.vehicle
        truth, est = v.truth, v.estimate
        target = self.autopilot.step(v.t_s, truth, est)
        v.step(target)
        self.steps += 1
        if self.on_truth is not None and v.t_s + 1e-9 >= self._next_truth:
            self._next_truth = v.t_s + 1.0 / self.config.truth_rate_hz
            self.on_truth(v.truth)

    def advance_to(self, t_s: float, *, max_steps: int = 10) -> None:
        """Physics up to ``t_s`` (at most ``max_steps`` steps), then telemetry for the new time."""
        dt = self.config.dt_s
        n = 0
        while self.vehicle.t_s + 0.5 * dt <= t_s and n < max_steps:
            self.step()
            n += 1
        self.endpoint.tick(self.vehicle.t_s, self.vehicle.truth, self.vehicle.estimate)

    def status_line(self) -> str:
        a = self.autopilot
        c = self.endpoint.counters
        p = self.vehicle.estimate.pos_ned_m
        return (
            f"sim#{self.config.instance} t={self.t_s:8.2f}s {a.mode.label:8s} "
            f"{'ARMED' if a.armed else 'disarmed'}{' FAILSAFE' if a.failsafe else ''} "
            f"ned=({p[0]:+.2f},{p[1]:+.2f},{p[2]:+.2f}) rx={c.rx_messages} tx={c.tx_messages} "
            f"bad={c.rx_malformed} sig_rej={c.rx_signing_rejected} [{self.vehicle_desc}]"
        )

    def run(
        self,
        clock: Clock,
        stop_event: threading.Event | None = None,
        *,
        status: TextIO | None = None,
    ) -> None:
        """Run until ``stop_event`` is set or ``config.duration_s`` of simulated time has passed; in
        lockstep first (:meth:`run_lockstep`), then, once released, on ``clock``."""
        if self.config.lockstep and not self.run_lockstep(stop_event, status=status):
            return
        dt = self.config.dt_s
        speed = getattr(clock, "speed", None)
        duration = self.config.duration_s
        next_status = time.monotonic() + self.config.status_interval_s
        t_start = self.vehicle.t_s
        c0 = clock.monotonic()  # the clock counts from here (after a lockstep, from its release)
        c0 = 0.0 if math.isinf(c0) else c0
        if not self.ready.is_set():
            self.endpoint.tick(t_start, self.vehicle.truth, self.vehicle.estimate)
            self.ready.set()
        while stop_event is None or not stop_event.is_set():
            t = self.vehicle.t_s
            if duration is not None and t - t_start >= duration - 0.5 * dt:
                break
            now = clock.monotonic() - c0 + t_start
            if duration is not None:
                now = min(now, t_start + duration)
            if now >= t + 0.5 * dt:
                self.advance_to(now, max_steps=10)
                self.endpoint.poll(0.0)
            elif isinstance(speed, int | float) and speed > 0:
                # ahead of the clock: wait for datagrams until the next step is due
                wait = min(0.02, (t + dt - now) / float(speed))
                self.endpoint.poll(max(0.0, wait))
            else:
                clock.sleep_until(t + dt - t_start + c0)
                self.endpoint.poll(0.0)
            if status is not None and self.config.status_interval_s > 0 and time.monotonic() >= next_status:
                next_status = time.monotonic() + self.config.status_interval_s
                print("\r" + self.status_line(), end="", file=status, flush=True)
        if status is not None and self.config.status_interval_s > 0:
            print("\r" + self.status_line(), file=status, flush=True)

    def run_lockstep(
        self, stop_event: threading.Event | None = None, *, status: TextIO | None = None
    ) -> bool:
        """Lockstep: physics advances to each time the partner grants (one telemetry tick per step), then
        says so (SYSTEM_TIME); what the partner sends is handled when its next grant arrives, so the
        flight does not depend on how fast either side runs. Returns True when released (no grant for
        ``lockstep_release_s`` real seconds after the partner has spoken: e.g. it died), False when
        stopped or at ``duration_s``."""
        dt = self.config.dt_s
        ep = self.endpoint
        v = self.vehicle
        t_start = v.t_s
        duration = self.config.duration_s
        ep.tick(t_start, v.truth, v.estimate)
        self.ready.set()
        last_grant = time.monotonic()
        next_status = last_grant + self.config.status_interval_s
        while stop_event is None or not stop_event.is_set():
            target_s = ep.grant_ms / 1000.0
            if duration is not None:
                target_s = min(target_s, t_start + duration)
            if v.t_s + 0.5 * dt <= target_s:
                while v.t_s + 0.5 * dt <= target_s:
                    self.step()
                    ep.tick(v.t_s, v.truth, v.estimate)
                ep.lockstep_ack()
                last_grant = time.monotonic()
            elif duration is not None and v.t_s - t_start >= duration - 0.5 * dt:
                return False
            else:
                before = ep.grant_ms
                ep.poll(0.05)
                if ep.grant_ms != before:
                    last_grant = time.monotonic()
                elif ep.lockstep_partner and time.monotonic() - last_grant > self.config.lockstep_release_s:
                    self.autopilot.event(ap.WARNING, "lockstep partner silent: running on the clock")
                    ep.send_events()
                    ep.release_lockstep()
                    return True
            if status is not None and self.config.status_interval_s > 0 and time.monotonic() >= next_status:
                next_status = time.monotonic() + self.config.status_interval_s
                print("\r" + self.status_line(), end="", file=status, flush=True)
        return False


def run(
    config: SimConfig | None = None,
    *,
    clock_or_speed: Clock | float = 1.0,
    stop_event: threading.Event | None = None,
    vehicle: Vehicle | None = None,
    on_mavlink: MavlinkHook | None = None,
    on_truth: Callable[[TruthState], None] | None = None,
    on_ready: Callable[[Simulation], None] | None = None,
    status: TextIO | None = None,
) -> Simulation:
    """Build the simulation, run it until stopped or ``duration_s``, close its sockets, return it.

    ``clock_or_speed``: a clock giving simulated seconds, or a speed factor (1.0 real time, ``math.inf``
    as fast as possible). ``on_ready(sim)`` is called once the sockets are bound, before the loop."""
    clock: Clock = ScaledClock(clock_or_speed) if isinstance(clock_or_speed, int | float) else clock_or_speed
    sim = Simulation(config, vehicle=vehicle, on_mavlink=on_mavlink, on_truth=on_truth)
    try:
        if on_ready is not None:
            on_ready(sim)
        sim.run(clock, stop_event, status=status)
    finally:
        sim.close()
    return sim


def default_status_stream() -> TextIO:
    return sys.stderr
