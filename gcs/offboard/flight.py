"""The flight executor: streams → readiness → parameters → arm → take off → transfer → OFFBOARD → stream →
hold the final frame → land (or hold and confirm it).

It composes the plan (gcs.planning), the setpoints (flatness feed-forward plus an outer loop on the filtered
telemetry) and the link (gcs.link): what the autopilot does its own way — modes, arming, take-off, hold,
landing, telemetry requests, readiness, parameters, the fence — is its procedures' (gcs.link.autopilot,
chosen from the heartbeat), so this module knows no MAVLink number. The mission frame's origin is the
vehicle's LOCAL_POSITION_NED origin horizontally and the ground where it arms vertically (an estimator's
origin is not the ground: PX4 reads z = +1…+2 m on it), so mission heights are heights above the arming
point, as the vehicle's fence is.
Abort rules, each with its own exit code: tracking error beyond ``max_error_m`` (hold, then land),
heartbeat lost for more than ``heartbeat_timeout_s``, the vehicle leaving OFFBOARD (failsafe or pilot: stop
streaming and do not fight it), Ctrl-C (hold, then land).
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gcs.clock import Clock, stamp
from gcs.errors import GcsError
from gcs.exitcode import ExitCode
from gcs.frames import vec_from_ned, vec_to_ned
from gcs.link import MavlinkSession, messages, procedures, telemetry
from gcs.link.autopilot import Autopilot, autopilot_for
from gcs.link.errors import ArmRefused, CommandRejected, LinkTimeout, ParamNotSet, UnsupportedAutopilot
from gcs.link.flight_params import FlightParams
from gcs.link.missions import MissionClient
from gcs.link.procedures import Step
from gcs.link.streams import StreamMonitor, flight_streams
from gcs.link.vehicle_fence import FenceUpload
from gcs.link.vehicle_mission import GeoOrigin, ListUpload
from gcs.mission.model import Fence, Home
from gcs.offboard import onboard, preflight
from gcs.offboard.aborted import FlightAborted
from gcs.offboard.disturbance import Correction, DisturbanceConfig, DisturbanceFilter
from gcs.offboard.estimator import TelemetryFilter
from gcs.offboard.fleet_hooks import FleetHooks
from gcs.offboard.judge import FlightJudge
from gcs.offboard.setpoints import (
    OuterLoopGains,
    Setpoint,
    SetpointGenerator,
    attitude_target_message,
    position_hold_message,
    position_target_message,
)
from gcs.offboard.thrust import ThrustModel
from gcs.offboard.vclock import VehicleClock
from gcs.planning import Waypoints, plan_waypoints
from gcs.planning.fence import FenceViolation, check_fence
from gcs.planning.trajectory import Trajectory
from gcs.progress import phase_line
from gcs.recorder import messages as m
from gcs.recorder.scene import FlightScene
from gcs.vehicle import Vehicle

MAX_FENCE_HEIGHT_M = 1e9  # an unbounded side of the vehicle's held fence, for the check
TELEMETRY_STALE_S = 0.5
TIMESYNC_PERIOD_S = 0.2
RTT_SAMPLES = 25  # the last 5 s of round trips
MAX_LEAD_S = 0.5  # beyond this the link is too slow to fly on anyway; never predict further
HOLD_TOLERANCE_M = 0.5  # --no-land: how far from the final frame a confirmed hold may be
# An estimator reset: the reported position jumps this far from where its own velocity puts it within one
# report (at most RESET_MAX_GAP_S apart) — 0.25 m in 20 ms would take 1,250 m/s² of real motion.
STREAM_CHECK_PERIOD_S = 0.5  # the setpoint loop's look at the telemetry rates
RESET_JUMP_M = 0.25
RESET_MAX_GAP_S = 0.2
STEP_POLL_S = 0.05  # a link step outside the stream loop (arming) is polled this often
DRAIN_BUDGET_S = 0.05  # one _drain's reading time outside the stream loop (inside: half a period)
COMMAND_TIMEOUT_S = 5.0  # a mode switch or land command streamed through must show in the heartbeat by then
# A disturbance the model cannot explain: beyond max_disturbance_mps2 (OuterLoopGains) for this long, the
# flight is a tracking abort (a broken propeller, a wrong vehicle, a storm), not a fight with the vehicle.
# Longer than a heartbeat period (1 s on PX4, ArduPilot and the bundled vehicle): when the autopilot takes
# over by itself (a fence breach, a failsafe) it flies before its heartbeat says so, and that is "left
# OFFBOARD", not a disturbance (measured: 0.5 s turned the fence test's breach into a tracking abort).
DISTURBANCE_ABORT_S = 1.5


@dataclass(frozen=True)
class FlightOptions:
    mode: str = "attitude"  # "attitude" | "position"
    rate_hz: float = 100.0
    prestream_s: float = 1.0
    max_error_m: float = 1.0
    heartbeat_timeout_s: float = 3.0
    discovery_timeout_s: float = 10.0  # the first heartbeat, in the flight clock's seconds
    hold_final_s: float = 1.0
    land: bool = True
    takeoff_timeout_s: float = 60.0
    land_timeout_s: float = 90.0
    transfer_speed_mps: float = 1.0
    gains: OuterLoopGains = field(default_factory=OuterLoopGains)
    vehicle_fence: Fence | None = None  # the mission's fence, put on the vehicle for the flight
    upload_mission: str | None = None  # "waypoints" | "path": the plan as the vehicle's mission (onboard)
    # (lat, lon, alt) of the mission origin: placed about the vehicle's own GPS origin (a fleet's shared
    # frame) instead of at its local origin
    mission_origin_geo: tuple[float, float, float] | None = None
    ready_timeout_s: float = 120.0  # readiness to arm (a SITL needs about 40 s after boot)
    failsafe: bool = True  # set the loss failsafes to land for the flight (gcs.link.flight_params)
    hold_confirm_s: float = 2.0  # --no-land: the hover is watched this long before success is reported
    calibrate_hover_s: float = 2.0  # attitude mode: the hover thrust measured in the autopilot's hold
    estimate_disturbance: bool = True  # attitude mode: fly the observer's disturbance, thrust scale, drag
    drag_known: bool = False  # the vehicle file describes the vehicle's air drag (else none is assumed)
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)


@dataclass
class FlightSummary:
    """What the flight did. ``rms_error_m`` / ``max_error_m``: the vehicle's reported position against the
    plan over every phase gcs streamed (``phases`` has each); ``*_filtered_m``: gcs's filtered estimate
    against the setpoints on the trajectory alone; ``landing_error_m``: the horizontal distance from the
    final waypoint where the vehicle disarmed (``hold_error_m``, 3-D, after a confirmed ``--no-land``
    hold)."""

    result: str = "not flown"
    rms_error_m: float = math.nan
    max_error_m: float = math.nan
    landing_error_m: float = math.nan
    hold_error_m: float = math.nan
    rms_error_filtered_m: float = math.nan
    max_error_filtered_m: float = math.nan
    phases: dict[str, dict[str, Any]] = field(default_factory=dict)
    duration_s: float = 0.0
    rate_hz: float = 0.0
    period_p99_ms: float = 0.0
    period_p50_ms: float = 0.0
    setpoints: int = 0
    modes: list[str] = field(default_factory=list)
    log: str | None = None
    autopilot: str = "?"
    params: dict[str, float] = field(default_factory=dict)
    thrust_model: str = ""
    realtime: str = "not asked"
    ticks_skipped: int = 0
    vehicle_fence: dict[str, Any] | None = None
    vehicle_mission: dict[str, Any] | None = None  # --upload-mission: items, read back, restored
    flight_params: dict[str, Any] | None = None  # failsafes and options set for the flight, restored after
    streams_hz: dict[str, float] = field(default_factory=dict)  # telemetry rates measured before arming
    hover_thrust: float | None = None  # attitude mode: the normalised hover thrust flown with
    vehicle_model: str = ""  # which model the setpoints used (gcs.fly_api.vehicle_model)
    origin_ned_m: list[float] = field(default_factory=list)  # the mission origin in the vehicle's frame
    vehicle_messages: list[str] = field(default_factory=list)  # its warnings and errors (STATUSTEXT, CLI)
    estimator_resets: list[list[float]] = field(default_factory=list)  # local-frame jumps followed, NED m
    disturbance: dict[str, Any] | None = None  # attitude mode: what the observer found (Flight._estimated)
    link: dict[str, int] = field(default_factory=dict)  # what gcs received and dropped (session.counters)
    log_error: str | None = None  # the flight log's failure (None: written)

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


Status = Callable[[str], None]


@dataclass
class PhaseResult:
    """What a phase of the flight did, for its progress line (``Flight.phase`` yields it)."""

    detail: str = ""


class Flight:
    """One flight of ``traj`` (mission frame) with ``session``'s vehicle."""

    def __init__(
        self,
        session: MavlinkSession,
        traj: Trajectory,
        vehicle: Vehicle,
        options: FlightOptions,
        clock: Clock,
        *,
        record: Callable[[str, str, dict[str, Any]], None] | None = None,
        status: Status | None = None,
        home: Home | None = None,
        progress: Status | None = None,
        fleet: FleetHooks | None = None,
    ) -> None:
        self.s = session
        self.fleet = fleet  # one vehicle of a fleet: its start, its and the others' faults (offboard.fleet)
        self.traj = traj
        self.vehicle = vehicle
        self.o = options
        self.clock = clock
        self.record = record or (lambda topic, schema, msg: None)
        self.status = status or (lambda line: None)
        self.progress = progress or (lambda line: None)  # a line per phase as it ends (gcs.progress)
        self._phase_name = ""  # the phase now running, for the status line outside the stream loop
        self._next_status_s = -math.inf
        # PX4: its tilt lags an attitude setpoint by about 1/MC_ROLL_P with no roll/pitch rate feed-forward
        # (gcs.link.px4); the observer's model takes the commands that late (without, it fed that lag back
        # as a disturbance: d̂ oscillated and grew to 6 m/s² on the square, an abort)
        self.attitude_lag_s = 0.0
        self.filter = self.new_filter()
        self._beyond_since_s: float | None = None  # vehicle time the disturbance went beyond its bound
        self._last_correction: Correction | None = None  # the observer's, when released (see _release)
        self.hover_disturbance_ned_mps2 = np.zeros(3)  # what the autopilot leaned against in its hover
        self._estimates: list[tuple[float, float, float, float]] = []  # (t, |d|, s, c) while commanding
        self.vclock = VehicleClock()  # trajectory time and the estimate follow the vehicle's clock
        self.rtts_s: deque[float] = deque(maxlen=RTT_SAMPLES)  # TIMESYNC round trips, newest last
        self._next_timesync_s = -math.inf
        self.last_vehicle_msg_s = -math.inf
        self.thrust_model = ThrustModel.from_vehicle(vehicle)  # until the autopilot's parameters say better
        self.summary = FlightSummary()
        self.fence_upload: FenceUpload | None = None  # once the autopilot is known (_upload_fence)
        self.fence_list: ListUpload | None = None  # a box or polygon fence as the vehicle's fence list
        self.mission_list: ListUpload | None = None  # --upload-mission
        self.geo_origin: GeoOrigin | None = None  # the vehicle's local origin, geodetic (onboard)
        self.mission_client: MissionClient | None = None
        self.errors: list[float] = []
        self.ticks: list[float] = []
        self._boot0 = clock.monotonic()
        self.last_telemetry_s = -math.inf
        self.judge = FlightJudge()
        self.origin_ned = np.zeros(3)  # the mission origin in the vehicle's local frame (see _set_origin)
        self.raw_positions: deque[np.ndarray] = deque(maxlen=50)  # the last reported positions, vehicle frame
        self.last_pos_ned = np.full(3, math.nan)  # the last reported position, mission origin
        self._last_report: tuple[float, np.ndarray, np.ndarray] | None = None  # (t, raw pos, vel), vehicle
        self.streams = StreamMonitor(flight_streams(), clock.monotonic)
        self.flight_params = FlightParams()
        self._next_stream_check_s = -math.inf
        # the vehicle's mode before the flight, disarmed, as its heartbeat says (for Autopilot.restore_mode)
        self.mode_before: int | None = None
        self._autopilot: tuple[int, Autopilot] | None = None  # (heartbeat's autopilot, its procedures)
        # the flight as a Foxglove scene: frame tree, vehicle model, flown path, setpoint, GPS track
        self.scene = FlightScene(self.record, clock, arm_length_m=vehicle.arm_length_m,
                                 mass_kg=vehicle.mass_kg, home=home, event=self.event)  # fmt: skip
        self._armed_seen: bool | None = None  # the armed state the last heartbeat showed (for its events)
        self._beyond: FlightAborted | None = None  # a reported position beyond the bound (_judge)

    # -- the estimate ------------------------------------------------------------------------------
    @property
    def observing(self) -> bool:
        """Attitude mode with the disturbance observer (position mode: the vehicle closes its loops)."""
        return self.o.mode == "attitude" and self.o.estimate_disturbance

    def new_filter(self) -> TelemetryFilter | DisturbanceFilter:
        """The telemetry filter: the disturbance observer in attitude mode (its drag prior the vehicle
        file's when that describes the vehicle, else none), the constant-acceleration filter otherwise."""
        if not self.observing:
            return TelemetryFilter(self.o.disturbance.pos_sigma_m, self.o.disturbance.vel_sigma_mps)
        drag = self.vehicle.linear_drag_coeff / self.vehicle.mass_kg if self.o.drag_known else 0.0
        cfg = self.o.disturbance
        if self.attitude_lag_s > cfg.input_delay_s:
            cfg = dataclasses.replace(cfg, input_delay_s=self.attitude_lag_s)
        return DisturbanceFilter(cfg, drag_prior_per_s=drag,
                                 gravity_mps2=self.vehicle.gravity_mps2)  # fmt: skip

    @property
    def feedforward_drag_n_per_mps(self) -> float:
        """The drag the setpoints assume before the observer has an estimate (or without one)."""
        return self.vehicle.linear_drag_coeff if self.o.drag_known else 0.0

    def _release(self) -> None:
        """gcs stops commanding (the autopilot holds or lands): the observer returns to its free model.
        Its last estimate stays in the setpoints streamed until the vehicle's heartbeat shows the switch
        (up to a second: the autopilot flies meanwhile, and what it does is not our command's result)."""
        f = self.filter
        if isinstance(f, DisturbanceFilter) and f.engaged:
            self._estimated()
            self._last_correction = f.correction()
            f.release(self.vehicle_time_s())

    def _observe_disturbance(self, t_v: float) -> None:
        """After each report while commanding: log the estimate, and abort beyond the documented bound."""
        f = self.filter
        if not isinstance(f, DisturbanceFilter) or not f.engaged:
            return
        d = f.disturbance_ned_mps2
        d_norm = float(np.linalg.norm(d))
        self._estimates.append((t_v, d_norm, f.thrust_scale, f.drag_per_mass_per_s))
        self.record("/estimate/disturbance", "gcs.Disturbance", {
            "timestamp": stamp(self.clock.now_ns()), "disturbance_ned_mps2": d.tolist(),
            "thrust_scale": f.thrust_scale, "hover_thrust": self.thrust_model.hover_norm / f.thrust_scale,
            "drag_n_per_mps": f.drag_per_mass_per_s * self.vehicle.mass_kg,
            "disturbance_sd_mps2": f.std["disturbance_mps2"], "thrust_scale_sd": f.std["thrust_scale"],
        })  # fmt: skip
        bound = self.o.gains.max_disturbance_mps2
        lo, hi = f.cfg.scale_range
        if d_norm <= bound and lo < f.thrust_scale < hi:
            self._beyond_since_s = None
            return
        if self._beyond_since_s is None:
            self._beyond_since_s = t_v
        elif t_v - self._beyond_since_s >= DISTURBANCE_ABORT_S:
            raise FlightAborted(f"a disturbance the model cannot explain: {d_norm:.2f} m/s² (bound "
                                f"{bound:g}), thrust scale {f.thrust_scale:.2f} (bound {lo:g}–{hi:g}) for "
                                f"{DISTURBANCE_ABORT_S:g} s", ExitCode.TRACKING)  # fmt: skip

    def _estimated(self) -> None:
        """The observer's findings into the summary: the last estimate, the largest disturbance, the hover
        thrust it implies and how long the thrust scale took to settle (within 2 % of its final value)."""
        f = self.filter
        if not isinstance(f, DisturbanceFilter) or not self._estimates:
            return
        est = np.asarray(self._estimates)
        final_s = float(est[-1, 2])
        off = np.nonzero(np.abs(est[:, 2] - final_s) > 0.02 * final_s)[0]
        t0 = f.engaged_at_s if f.engaged_at_s is not None else float(est[0, 0])
        settled = float(est[off[-1] + 1, 0] - t0) if off.size and off[-1] + 1 < len(est) else 0.0
        self.summary.disturbance = {
            "disturbance_ned_mps2": f.disturbance_ned_mps2.tolist(),
            "max_disturbance_mps2": float(np.max(est[:, 1])),
            "thrust_scale": final_s,
            "hover_thrust": self.thrust_model.hover_norm / final_s,
            "drag_n_per_mps": f.drag_per_mass_per_s * self.vehicle.mass_kg,
            "drag_prior_n_per_mps": self.feedforward_drag_n_per_mps,
            "thrust_scale_settling_s": settled if off.size else 0.0,
            "commanded_s": float(est[-1, 0] - t0),
        }

    # -- telemetry ---------------------------------------------------------------------------------
    def _drain(self, wait_s: float = 0.0, budget_s: float = DRAIN_BUDGET_S) -> None:
        """Read what is waiting (the first read waits up to ``wait_s``) and handle it, for at most 200 reads
        and ``budget_s`` of our clock after the first: what is left waits for the next call. Without the
        time bound a vehicle that sends faster than a starved gcs handles (ArduCopter SITL over TCP on a
        busy machine: 2,000 messages backlogged) kept the setpoint loop reading for 23 s without sending a
        setpoint, and the autopilot's GUIDED timeout let the vehicle drift 6 m. In lockstep the clock does
        not move while gcs works: the count bounds it there."""
        start = None
        for i in range(200):
            msgs = self.s.poll(wait_s if i == 0 else 0.0)
            if not msgs and i > 0:
                return
            for msg in msgs:
                self._on_message(msg)
            now = self.clock.monotonic()
            if start is None:
                start = now
            elif now - start > budget_s:
                return

    def _on_message(self, msg: Any) -> None:
        kind = msg.get_type()
        now = self.clock.monotonic()
        v = self.s.vehicle
        self.streams.observe(kind)
        if v is not None and msg.get_srcSystem() == v.sysid:
            self.last_vehicle_msg_s = now
            if hasattr(msg, "time_boot_ms"):
                self.vclock.observe(msg.time_boot_ms / 1000.0, now)
            rtt = telemetry.timesync_rtt_s(msg, now) if kind == "TIMESYNC" else None
            if rtt is not None:
                self.rtts_s.append(rtt)
        if kind == "LOCAL_POSITION_NED":
            report = telemetry.local_position(msg)
            t_v, raw, vel = report.t_boot_s, report.pos_ned_m, report.vel_ned_mps
            self.last_telemetry_s = now
            self._follow_reset(t_v, raw, vel)
            self.raw_positions.append(raw)
            pos = raw - self.origin_ned
            self.last_pos_ned = pos
            self.filter.update(t_v, pos, vel)
            self._judge(t_v, pos, vel)
            self._observe_disturbance(t_v)
            q = self._q()
            self.scene.telemetry(pos, q)
            row = {
                "timestamp": stamp(self.clock.now_ns()),
                "pos_ned_m": pos.tolist(),
                "vel_ned_mps": vel.tolist(),
                "q_wxyz": q.tolist(),
                "body_rate_radps": [0.0, 0.0, 0.0],
                "mode": self.mode,
                "armed": self.armed,
            }
            self.record("/telemetry", "gcs.Telemetry", row)
            self.record("/vehicle/pose", "foxglove.PoseInFrame", {
                "timestamp": row["timestamp"], "frame_id": "map_ned",
                "pose": {"position": {"x": float(pos[0]), "y": float(pos[1]), "z": float(pos[2])},
                         "orientation": dict(zip("wxyz", (float(x) for x in q), strict=True))},
            })  # fmt: skip
            if self._beyond is not None:
                beyond, self._beyond = self._beyond, None
                raise beyond
        elif kind == "GLOBAL_POSITION_INT" and v is not None and msg.get_srcSystem() == v.sysid:
            self.scene.global_position(*telemetry.global_position(msg))
        elif kind == "HOME_POSITION" and v is not None and msg.get_srcSystem() == v.sysid:
            self.scene.vehicle_home(*telemetry.home_position(msg))
        elif kind == "STATUSTEXT" and (text := telemetry.warning_text(msg)) is not None:
            self.event("warning", f"vehicle: {text}")
        elif kind == "HEARTBEAT" and v is not None and msg.get_srcSystem() == v.sysid:
            self._heartbeat_events()

    def _heartbeat_events(self) -> None:
        """The vehicle's modes (in the summary) and its mode changes, arming and disarming as events."""
        if not self.summary.modes or self.summary.modes[-1] != self.mode:
            if self.summary.modes:
                self.event("info", f"mode {self.summary.modes[-1]} → {self.mode}", "gcs.vehicle")
            else:
                self.event("info", f"mode {self.mode}", "gcs.vehicle")
            self.summary.modes.append(self.mode)
        if self._armed_seen is not None and self.armed != self._armed_seen:
            self.event("info", "armed" if self.armed else "disarmed", "gcs.vehicle")
        self._armed_seen = self.armed

    def _follow_reset(self, t_v: float, raw: np.ndarray, vel: np.ndarray) -> None:
        """An estimator reset moves the vehicle's local frame under it (PX4's EKF on a GPS or height
        reset, ArduPilot's EKF lane switch): the reported position jumps where the vehicle did not move.
        The mission origin moves with the frame, so the plan stays where it was over the ground and the
        vehicle's position targets (in its new frame) too; each jump is an event and in the summary."""
        last = self._last_report
        if last is not None and 0.0 < t_v - last[0] <= RESET_MAX_GAP_S:
            jump = raw - (last[1] + 0.5 * (last[2] + vel) * (t_v - last[0]))
            if float(np.linalg.norm(jump)) > RESET_JUMP_M:
                self.origin_ned = self.origin_ned + jump
                self.raw_positions.clear()  # the ground height is taken in the new frame only
                self.summary.estimator_resets.append([float(x) for x in jump])
                self.event("warning", f"estimator reset: the vehicle's local frame jumped by "
                           f"{np.round(jump, 2).tolist()} m; the mission origin follows it")  # fmt: skip
        if last is None or t_v > last[0]:
            self._last_report = (t_v, raw, vel)

    def _judge(self, t_v: float, pos: np.ndarray, vel: np.ndarray) -> None:
        """The reported position against the plan of the phase being streamed (gcs.offboard.judge)."""
        ref = self.judge.reference(t_v)
        if ref is None:
            return
        d_pos = pos - ref[0]
        err = float(np.linalg.norm(d_pos))
        self.judge.add(err)
        if self.fleet is not None and self.judge.active in ("fleet-start", "trajectory", "hold"):
            self.fleet.track(t_v, vec_from_ned(pos, self.traj.frame))
        if self.judge.active == "trajectory" and err > self.o.max_error_m:
            # the reported position itself, whatever the setpoint loop managed to send meanwhile; raised
            # once the report is recorded (_on_message)
            self._beyond = FlightAborted(
                f"tracking error {err:.2f} m (reported position against the plan at vehicle "
                f"time {t_v:.2f} s) is beyond {self.o.max_error_m:g} m",
                ExitCode.TRACKING,
            )
        self.record("/tracking_error", "gcs.TrackingError", {
            "timestamp": stamp(self.clock.now_ns()), "pos_error_m": d_pos.tolist(), "norm_m": err,
            "vel_error_mps": (vel - ref[1]).tolist(), "phase": self.judge.active,
        })  # fmt: skip

    def _q(self) -> np.ndarray:
        return telemetry.attitude_wxyz(self.s.latest)

    @property
    def mode(self) -> str:
        return self.s.vehicle.mode if self.s.vehicle is not None else "?"

    @property
    def armed(self) -> bool:
        return bool(self.s.vehicle is not None and self.s.vehicle.armed)

    def estimate_now(self, lead_s: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Position and velocity (NED) predicted to this instant (plus ``lead_s``) in the vehicle's time."""
        return self.filter.predict_to(self.vehicle_time_s() + lead_s)

    @property
    def lead_s(self) -> float:
        """How far ahead of our vehicle-clock estimate a setpoint sent now is applied.

        The clock estimate lags the vehicle by the least downlink delay; the setpoint then takes the uplink
        delay: together about the least TIMESYNC round trip of the last few seconds. Not the median: an
        answer waits in our socket until the next tick drains it, which inflates a round trip without
        delaying any setpoint (measured at 5x simulation speed: the median-based lead doubled the RMS
        error). Jitter beyond the least delay is not predictable and is not compensated.
        """
        if not self.rtts_s:
            return 0.0
        return min(min(self.rtts_s), MAX_LEAD_S)

    def _timesync(self) -> None:
        now = self.clock.monotonic()
        if now >= self._next_timesync_s:
            self._next_timesync_s = now + TIMESYNC_PERIOD_S
            self.s.send(messages.timesync_request(round(now * 1e9)))

    def vehicle_time_s(self) -> float:
        """The vehicle's time now (seconds since its boot), estimated from its messages."""
        return self.vclock.now(self.clock.monotonic())

    def _check_link(self) -> None:
        """Link lost: nothing from the vehicle — heartbeat or telemetry — for ``heartbeat_timeout_s``.

        Heartbeats come once a second; on a lossy link two lost in a row would race a 3 s timeout while
        telemetry still arrives at 30 Hz, so any of the vehicle's messages proves the link alive."""
        v = self.s.vehicle
        last = max(self.last_vehicle_msg_s, v.last_heartbeat_s if v is not None else -math.inf)
        if v is None or self.clock.monotonic() - last > self.o.heartbeat_timeout_s:
            raise FlightAborted(f"heartbeat lost for more than {self.o.heartbeat_timeout_s:g} s (nothing "
                                "from the vehicle)", ExitCode.LINK_LOST)  # fmt: skip

    def _wait(self, cond: Callable[[], bool], timeout_s: float, what: str) -> None:
        deadline = self.clock.monotonic() + timeout_s
        while not cond():
            if self.clock.monotonic() > deadline:
                raise FlightAborted(f"{what}: not reached within {timeout_s:g} s", ExitCode.PREFLIGHT)
            self._drain(0.05)
            self._check_link()
            self._idle_status()

    # -- streaming ---------------------------------------------------------------------------------
    def _send(self, sp: Setpoint) -> None:
        v = self.s.vehicle
        assert v is not None
        boot_ms = int((self.clock.monotonic() - self._boot0) * 1000)
        if self.o.mode == "position":
            msg = position_target_message(sp, boot_ms, v.sysid, v.compid, origin_ned_m=self.origin_ned)
        else:
            msg = attitude_target_message(sp, boot_ms, v.sysid, v.compid)
        self.s.send(msg)
        self.summary.setpoints += 1
        self.record("/setpoint", "gcs.Setpoint", sp.record(stamp(self.clock.now_ns()), self.o.mode))
        if self.o.mode == "position":
            self.scene.setpoint_position(sp.pos_ned_m, sp.yaw_rad, sp.acc_ned_mps2)
        else:
            self.scene.setpoint(sp.pos_ned_m, sp.q_wxyz, sp.thrust_n)

    def _stream(
        self,
        gen: SetpointGenerator,
        duration_s: float,
        *,
        require_offboard: bool,
        track: bool,
        until: Callable[[float], bool] | None = None,
        phase: str | None = None,
    ) -> None:
        """Stream ``gen`` for ``duration_s`` (trajectory time from 0) at the rate, on an absolute schedule.

        The ticks keep our clock's schedule; the trajectory time ``t`` is the vehicle's time since the start.
        ``until(t)``, when given, is polled every tick and ends the stream when true (used to switch modes
        without a gap in the setpoints: PX4 leaves OFFBOARD when they stop). With ``phase``, the vehicle's
        reported positions are judged against ``gen``'s plan meanwhile (gcs.offboard.judge).
        """
        period = 1.0 / self.o.rate_hz
        t0 = self.clock.monotonic()
        tv0 = self.vehicle_time_s() + self.lead_s
        t_last = 0.0
        k = 0
        if phase is not None:  # a frozen start is judged against the start (its reference time never comes)
            start = math.inf if isinstance(gen, _Frozen) else tv0
            self.judge.begin(phase, gen.traj, start, final=isinstance(gen, _Final))
        try:
            self._stream_loop(gen, duration_s, require_offboard, track, until, period, t0, tv0, t_last, k)
        finally:
            if phase is not None:
                self.judge.end()

    def _correction(self, engage: bool) -> Correction | None:
        """The observer's estimate while gcs commands the vehicle (in its offboard mode, in the air). It
        engages (resets) on the first tick of a phase that requires the offboard mode (``engage``) and is
        released when the vehicle leaves that mode (a land or hold command streamed until it switches)."""
        f = self.filter
        if not isinstance(f, DisturbanceFilter):
            return None
        if self.mode != self.offboard_mode:
            self._release()
            return None
        if not f.engaged:
            if not engage:
                return self._last_correction
            f.engage(self.vehicle_time_s(), self.hover_disturbance_ned_mps2)
            self._estimates.clear()
        return f.correction()

    def _stream_loop(
        self,
        gen: SetpointGenerator,
        duration_s: float,
        require_offboard: bool,
        track: bool,
        until: Callable[[float], bool] | None,
        period: float,
        t0: float,
        tv0: float,
        t_last: float,
        k: int,
    ) -> None:
        self._drain(0.0, budget_s=0.5 * period)
        while True:
            lead = self.lead_s
            t = max(self.vehicle_time_s() + lead - tv0, t_last)  # the time at which this setpoint applies
            t_last = t
            if until is not None and until(t):
                return
            if t > duration_s:
                if until is None:
                    return
                raise FlightAborted(f"timed out after {duration_s:g} s while streaming", ExitCode.PREFLIGHT)
            self._check_link()
            if self.fleet is not None:
                self.fleet.tick(self.vehicle_time_s())  # another's fault; lockstep: the fleet's pace
            if require_offboard and self.mode != self.offboard_mode:
                raise FlightAborted(f"the vehicle left {self.offboard_mode} (now {self.mode}); not "
                                    "fighting it", ExitCode.LEFT_OFFBOARD)  # fmt: skip
            # Without fresh telemetry the estimate is an extrapolation: fly the feed-forward alone and judge
            # nothing until the link-loss rule decides (a frozen or vanished vehicle is not a tracking error).
            fresh = self.clock.monotonic() - self.last_telemetry_s < TELEMETRY_STALE_S
            corr = self._correction(require_offboard)
            pos, vel = self.estimate_now(lead)
            if fresh:
                sp = gen.setpoint(min(t, duration_s), pos, vel, corr)
            else:
                sp = gen.setpoint(min(t, duration_s), correction=corr)
            self._send(sp)
            if corr is not None and sp.specific_thrust_ned is not None:
                assert isinstance(self.filter, DisturbanceFilter)
                self.filter.command(self.vehicle_time_s() + lead, sp.specific_thrust_ned, sp.vel_ned_mps,
                                    sp.saturated)  # fmt: skip
            self.ticks.append(self.clock.monotonic())
            if track and fresh:
                err = pos - sp.pos_ned_m
                norm = float(np.linalg.norm(err))
                self.errors.append(norm)
                if norm > self.o.max_error_m:
                    raise FlightAborted(f"tracking error {norm:.2f} m at t={t:.2f} s is beyond "
                                        f"{self.o.max_error_m:g} m", ExitCode.TRACKING)  # fmt: skip
                if k % max(1, int(self.o.rate_hz / 5)) == 0:
                    frac = min(t / max(duration_s, 1e-9), 1.0)
                    bar = "#" * int(20 * frac) + "-" * (20 - int(20 * frac))
                    recent = self.ticks[-50:]
                    rate = (len(recent) - 1) / (recent[-1] - recent[0]) if len(recent) > 2 else 0.0
                    self.status(f"t={t:6.2f}s [{bar}] err {norm:5.3f} m  {rate:5.1f} Hz  mode {self.mode}")
            elif not track:
                self._idle_status()
            # Telemetry after the send: the setpoint leaves at a steady instant after the wake-up, whatever
            # arrived; the estimate is predicted to each send anyway.
            self._timesync()
            self._drain(0.0, budget_s=0.5 * period)  # the next setpoint first, whatever is still waiting
            self._ask_again()
            k += 1
            now = self.clock.monotonic()
            while t0 + (k + 1) * period <= now:  # slots wholly missed are skipped, never sent in a burst
                k += 1
                self.summary.ticks_skipped += 1
            self.clock.sleep_until(t0 + k * period)

    # -- the flight --------------------------------------------------------------------------------
    def transfer_to_start(self, pos_ned: np.ndarray) -> Trajectory | None:
        """A rest-to-rest min-snap segment from the current hover point to the trajectory's start."""
        start = self.traj.position(self.traj.start_time)
        here = vec_from_ned(pos_ned, self.traj.frame)
        dist = float(np.linalg.norm(start - here))
        if dist < 0.05:
            return None
        yaw0 = float(self.traj.yaw(self.traj.start_time))
        duration = max(2.0, 2.0 * dist / self.o.transfer_speed_mps)
        wp = Waypoints(
            times=np.array([0.0, duration]),
            pos=np.vstack([here, start]),
            yaw=np.array([yaw0, yaw0]),
            stops=np.zeros(2, dtype=bool),
        )
        return plan_waypoints(wp, method="min_snap", yaw_method="min_jerk", frame=self.traj.frame)

    @property
    def autopilot(self) -> Autopilot:
        """The procedures of the vehicle's autopilot (gcs.link.autopilot), as its heartbeat names it."""
        v = self.s.vehicle
        cached = self._autopilot
        if v is None or cached is None or cached[0] != v.autopilot:
            ap = autopilot_for(self.s, self.clock)  # raises without a vehicle, or for another autopilot
            assert v is not None
            self._autopilot = cached = (v.autopilot, ap)
        return cached[1]

    @property
    def ardupilot(self) -> bool:
        """The vehicle is an ArduPilot (what the flight does about it is :attr:`autopilot`'s)."""
        return bool(self.s.vehicle is not None and self.s.vehicle.is_ardupilot)

    @property
    def offboard_mode(self) -> str:
        """The mode in which the vehicle follows our setpoints: PX4 OFFBOARD, ArduPilot GUIDED."""
        return self.autopilot.offboard_mode

    def event(self, level: str, text: str, name: str = "gcs.flight") -> None:
        """A ``foxglove.Log`` on ``/events``; ``name`` says who: ``gcs.flight.<phase>`` for a phase of the
        flight, ``gcs.vehicle`` for what the vehicle did."""
        self.record("/events", "foxglove.Log", m.log(self.clock.now_ns(), level, text, name))

    @contextmanager
    def phase(self, name: str, detail: str = "") -> Iterator[PhaseResult]:
        """A phase of the flight as two events: its start, and its end with its duration and result (done,
        or the reason it failed, at error level)."""
        t0 = self.clock.monotonic()
        self.event("info", f"{name}: started{f' ({detail})' if detail else ''}", f"gcs.flight.{name}")
        outer, self._phase_name = self._phase_name, name
        self.status(f"{name}…{f' ({detail})' if detail else ''}")
        result = PhaseResult(detail)
        try:
            yield result
        except (GcsError, KeyboardInterrupt) as exc:
            why = "interrupted (Ctrl-C)" if isinstance(exc, KeyboardInterrupt) else str(exc)
            took = self.clock.monotonic() - t0
            self.event("error", f"{name}: failed after {took:.2f} s: {why}", f"gcs.flight.{name}")
            self.progress(phase_line(name, took, why, failed=True))
            raise
        finally:
            self._phase_name = outer
        took = self.clock.monotonic() - t0
        self.event("info", f"{name}: done in {took:.2f} s", f"gcs.flight.{name}")
        self.progress(phase_line(name, took, result.detail))

    def _idle_status(self) -> None:
        """The status line while gcs waits for the vehicle (readiness, take-off, landing), 5 times a second:
        the phase, the height above the mission origin, the mode and the arming state."""
        now = self.clock.monotonic()
        if now < self._next_status_s:
            return
        self._next_status_s = now + 0.2
        alt = -float(self.last_pos_ned[2]) if math.isfinite(self.last_pos_ned[2]) else math.nan
        state = "armed" if self.armed else "disarmed"
        self.status(f"{self._phase_name or 'waiting'}: alt {alt:5.2f} m  mode {self.mode}  {state}")

    def run(self) -> FlightSummary:
        """The whole flight; a command that is refused or never answered ends it as a FlightAborted."""
        try:
            return self._run()
        except (LinkTimeout, CommandRejected, ParamNotSet) as exc:
            raise FlightAborted(f"{exc}", ExitCode.PREFLIGHT) from exc

    def _run(self) -> FlightSummary:
        self.scene.static()
        with self.phase("connect") as done:
            self.s.wait_heartbeat(timeout_s=self.o.discovery_timeout_s)
            ap = self._check_autopilot()
            v = self.s.vehicle
            assert v is not None
            state = "armed" if v.armed else "disarmed"
            done.detail = f"{ap.name}, system {v.sysid}, component {v.compid}, mode {self.mode}, {state}"
            self.event("info", f"connected to {done.detail}", "gcs.flight.connect")
        self.mode_before = None if v.armed else v.custom_mode
        self.streams = StreamMonitor(ap.flight_streams(attitude_target=self.o.mode == "attitude"),
                                     self.clock.monotonic)  # fmt: skip
        with self.phase("telemetry"):
            preflight.request_streams(self)
        with self.phase("ready"):
            preflight.wait_ready(self)
        if self.o.mission_origin_geo is not None:
            with self.phase("place", "the mission origin about the vehicle's GPS origin") as done:
                done.detail = onboard.place_mission(self, self.o.mission_origin_geo)
        with self.phase("params"):
            self._read_params()
            preflight.set_flight_params(self)
        with self.phase("fence"):
            self._upload_fence()
        with self.phase("origin"):
            preflight.set_origin(self)
        if self.o.upload_mission is not None:
            with self.phase("mission", f"the plan's {self.o.upload_mission} as the vehicle's mission"):
                onboard.upload_mission(self, "path" if self.o.upload_mission == "path" else "waypoints")
        self._take_off()
        if self.o.mode == "attitude":
            with self.phase("hover-calibration"):
                preflight.calibrate_hover(self)
        pos, _ = self.estimate_now()
        transfer = self.transfer_to_start(pos)
        first = transfer if transfer is not None else self.traj
        hold_start = _Frozen(self._generator(first))
        engage = ap.engage()
        if engage is not None:  # PX4 wants setpoints streaming before OFFBOARD; GUIDED follows them at once
            with self.phase("offboard", ap.offboard_mode):
                self._stream(hold_start, self.o.prestream_s, require_offboard=False, track=False)
                self._switch_to_offboard(hold_start, engage)
            # From where the vehicle is now: in gusts the autopilot's own hold wanders (measured: 16-23 cm
            # in 3 m/s of wind with 2 m/s gusts), and a transfer from where it was would start that far off.
            pos, _ = self.estimate_now()
            transfer = self.transfer_to_start(pos)
        started = self.vehicle_time_s()  # the flight's duration is the vehicle's, like its trajectory time
        if transfer is not None:
            with self.phase("transfer", f"{transfer.duration:.2f} s to the trajectory's start"):
                self._stream(self._generator(transfer), transfer.duration,
                             require_offboard=True, track=False, phase="transfer")  # fmt: skip
        if self.fleet is not None:
            with self.phase("fleet-start", "the fleet's start, then this vehicle's offset"):
                self.fleet.wait_start(lambda s: self._stream(_Frozen(self._generator(self.traj)), s,
                                                             require_offboard=True, track=False,
                                                             phase="fleet-start"),
                                      self.vehicle_time_s)  # fmt: skip
        self.errors.clear()
        self.ticks.clear()
        main = self._generator(self.traj)
        what = f"{self.traj.duration:.2f} s, {self.o.mode} mode, {self.o.rate_hz:g} Hz"
        with self.phase("trajectory", what):
            self._stream(main, self.traj.duration, require_offboard=True, track=True, phase="trajectory")
        self._finish_stats()
        with self.phase("hold", f"{self.o.hold_final_s:g} s on the final frame"):
            self._stream(_Final(main), self.o.hold_final_s, require_offboard=True, track=False, phase="hold")
        if self.fleet is not None:
            self.fleet.left()
        self.summary.duration_s = self.vehicle_time_s() - started
        self._finish_stats()
        self.land_or_hold(main)
        self.summary.result = "completed"
        return self.summary

    def _arm(self) -> None:
        """Arm (gcs.link.procedures.Arming: asked again while temporarily rejected), reading the telemetry
        meanwhile; a refusal carries the vehicle's own reasons (its STATUSTEXTs: "PreArm: …", "Arming
        denied", PX4's EVENT ids)."""
        with self.phase("arm"):
            try:
                self._until_done(self.autopilot.arm())
            except ArmRefused as exc:
                raise FlightAborted(f"{exc}", ExitCode.PREFLIGHT) from exc

    def _until_done(self, step: Step) -> None:
        """Poll ``step`` between telemetry reads until it is done (its own deadlines bound it): again at its
        due time, or after ``STEP_POLL_S`` when it waits for the vehicle."""
        while not step.poll():
            wait_s = step.due_s - self.clock.monotonic()
            self._drain(min(wait_s, STEP_POLL_S) if wait_s > 0 else STEP_POLL_S)
            self._idle_status()

    def _ask_again(self) -> None:
        """While streaming: a needed telemetry stream that fell short is asked for again (without waiting);
        looked at twice a second, not on every tick of the setpoint loop."""
        now = self.clock.monotonic()
        if now < self._next_stream_check_s:
            return
        self._next_stream_check_s = now + STREAM_CHECK_PERIOD_S
        due = self.streams.due_again()
        if due:
            preflight.ask_again(self, due)

    def _check_autopilot(self) -> Autopilot:
        """The autopilot's procedures; one gcs cannot fly ends the flight here."""
        try:
            ap = self.autopilot
        except UnsupportedAutopilot as exc:
            self.summary.autopilot = str(exc.autopilot)
            raise FlightAborted(f"{exc}", ExitCode.PREFLIGHT) from exc
        self.summary.autopilot = ap.name
        return ap

    def _param(self, name: str) -> float | None:
        try:
            value = self.s.read_param(name, retries=2, timeout_s=0.5)
        except LinkTimeout:
            return None
        self.summary.params[name] = value
        return value

    def _read_params(self) -> None:
        """The autopilot's offboard-loss timeout bounds our period (PX4's ``COM_OF_LOSS_T``); in attitude
        mode its hover thrust makes the thrust model (PX4's ``MPC_THR_HOVER``, ArduPilot's
        ``MOT_THST_HOVER``; both measured again in the hover, see preflight.calibrate_hover) and its
        attitude lag enters the observer's model (PX4's, from ``MC_ROLL_P`` and ``MC_PITCH_P``)."""
        ap = self.autopilot
        loss = ap.offboard_loss(self._param)
        if loss is not None:
            if not loss.read:
                self.event("warning", f"{loss.param} not readable: assuming {ap.name}'s default "
                           f"{loss.timeout_s:g} s")  # fmt: skip
            period_s = 1.0 / self.o.rate_hz
            if period_s > loss.timeout_s / 4:
                why = (f"--rate {self.o.rate_hz:g} Hz: the period {period_s:g} s is more than a quarter of "
                       f"the offboard-loss timeout, {loss.param} = {loss.timeout_s:g} s; one lost datagram "
                       "would put it in failsafe")  # fmt: skip
                raise FlightAborted(why, ExitCode.PREFLIGHT)
        if self.o.mode != "attitude":
            return
        self._thrust_from_hover_param(ap.hover_thrust_param)
        lag = ap.attitude_lag(self._param)
        if lag is not None:
            self.attitude_lag_s = lag.lag_s
            self.event("info", f"disturbance observer: {ap.name}'s tilt lags an attitude setpoint by "
                       f"{lag.lag_s * 1000:.0f} ms (its {', '.join(lag.params)}): commands enter the model "
                       "that late")  # fmt: skip

    def _thrust_from_hover_param(self, name: str) -> None:
        hover = self._param(name)
        if hover is None:
            self.event("warning", f"{name} not readable: thrust model from the vehicle file")
        else:
            self.set_hover_thrust(hover, f"{name} = {hover:.4g}")

    def set_hover_thrust(self, hover: float, source: str) -> None:
        try:
            self.thrust_model = dataclasses.replace(
                ThrustModel.from_hover(self.vehicle, hover), source=source
            )
        except GcsError as exc:
            raise FlightAborted(f"{source}: {exc}", ExitCode.PREFLIGHT) from exc
        self.summary.hover_thrust = hover
        self.summary.thrust_model = (
            f"{self.thrust_model.max_thrust_n:.3f} N at 1.0 ({self.thrust_model.source})"
        )
        self.event("info", f"thrust model: {self.summary.thrust_model}")

    def _upload_fence(self) -> None:
        """Before arming: the mission's fence on the vehicle (PX4 or ArduPilot parameters, each read back);
        a parameter that cannot be set stops the flight here, before anything has moved."""
        if self.o.vehicle_fence is None:
            return
        wanted = self.autopilot.fence(self.o.vehicle_fence, self.traj.frame)
        up = self.fence_upload = FenceUpload(wanted)
        pos, _ = self.estimate_now()
        radius = self.o.vehicle_fence.radius_m
        off_m = math.hypot(float(pos[0]), float(pos[1]))
        if radius is not None and off_m > radius:
            raise FlightAborted(f"vehicle fence: the vehicle stands {off_m:.2f} m from the mission origin, "
                                "outside "
                                f"the mission's fence (radius {radius:g} m): it would refuse to arm, or fail "
                                "safe at once; move it inside, or fly with --vehicle-fence off",
                                ExitCode.PREFLIGHT)  # fmt: skip
        try:
            if wanted.polygon_xy_m is not None:
                onboard.upload_fence_polygon(self, wanted.polygon_xy_m)
            up.apply(lambda name: self.s.read_param(name, retries=5, timeout_s=0.5), self._write_param,
                     home_offset_m=math.hypot(float(pos[0]), float(pos[1])))  # fmt: skip
        except LinkTimeout as exc:
            why = (
                f"vehicle fence: {exc}: the vehicle answers no parameter requests (one that requires "
                "signing ignores unsigned ones); the mission's fence cannot be put on it "
                "(--vehicle-fence off flies without)"
            )
            raise FlightAborted(why, ExitCode.PREFLIGHT) from exc
        except ParamNotSet as exc:
            raise FlightAborted(
                f"vehicle fence: {exc} (--vehicle-fence off flies without the mission's "
                "fence on the vehicle)",
                ExitCode.PREFLIGHT,
            ) from exc
        finally:
            self.summary.vehicle_fence = self._fence_dict()
        if up.set:
            told = ", ".join(f"{k} = {v:g}" for k, v in up.set.items())
            self.event("info", f"vehicle fence: {told} (were {up.before})")
        for note in up.notes:
            self.event("warning", f"vehicle fence: {note}")
        self.summary.vehicle_fence = self._fence_dict()
        if up.kept:
            self._check_held_fence(*up.in_force())

    def _check_held_fence(self, radius_m: float | None, ceiling_m: float | None) -> None:
        """With a tighter fence of the vehicle's own kept, the trajectory must stay inside that one too
        (else the vehicle would fail safe mid-mission): refused before arming. Its parameters are put back
        by :meth:`restore_vehicle_fence` as after any flight."""
        if radius_m is None:
            return
        far = MAX_FENCE_HEIGHT_M
        z = (
            None
            if ceiling_m is None
            else (-far, ceiling_m)
            if self.traj.frame == "enu"
            else (-ceiling_m, far)
        )
        held = Fence(radius_m=radius_m, z_m=z)
        try:
            check_fence(self.traj, held)
        except FenceViolation as exc:
            c = exc.check
            why = (
                f"the vehicle's own fence (radius {radius_m:g} m, ceiling {ceiling_m} m), kept because it is "
                "tighter than the mission's, would stop the flight: the trajectory leaves it by "
                f"{c.excess_m:.3g} m in {c.segment_label} at t={c.t_s:.3f} s (beyond its {c.face}); widen "
                "the vehicle's fence or shrink the mission's"
            )
            raise FlightAborted(why, ExitCode.PREFLIGHT) from exc

    def _write_param(self, name: str, value: float, is_int: bool) -> float:
        return procedures.write_param(self.s, name, value, is_int)

    def _put_back(self, changes: FlightParams | FenceUpload, what: str, *, in_air_ok: bool) -> None:
        """Restore ``changes`` unless the vehicle is still armed (and ``in_air_ok`` is not) or the link is
        lost; why not, or what failed, is noted and an event."""
        if self.armed and not in_air_ok:
            changes.notes.append("left set: the vehicle is still armed")
        elif self.clock.monotonic() - self.last_vehicle_msg_s > self.o.heartbeat_timeout_s:
            changes.notes.append("left set: the link to the vehicle is lost")
        else:
            changes.restore(self._write_param)
        if not changes.restored:
            self.event("warning", f"{what}: {changes.notes[-1]}")

    def _fence_dict(self) -> dict[str, Any] | None:
        if self.fence_upload is None:
            return None
        out = self.fence_upload.as_dict()
        out["polygon"] = None if self.fence_list is None else self.fence_list.as_dict()
        return out

    def restore_vehicle_fence(self) -> None:
        """After the flight: the fence parameters as they were before it, then the fence list — once the
        vehicle has disarmed (a vehicle still in the air keeps the mission's fence) and while the link is
        alive."""
        up = self.fence_upload
        if up is None:
            return
        if up.set:
            self._put_back(up, "vehicle fence", in_air_ok=False)
        onboard.restore_lists(self, fence=True)
        self.summary.vehicle_fence = self._fence_dict()

    def _take_off(self) -> None:
        """Arm and take off the autopilot's way: to the trajectory's start height where the autopilot climbs
        to the height it is given (ArduPilot), else to its own take-off height (PX4: MIS_TAKEOFF_ALT)."""
        if self.autopilot.climbs_to_given_height:
            self._take_off_ardupilot()
        else:
            self._take_off_px4()

    def _start_height_m(self, pos_ned: np.ndarray) -> float:
        """The trajectory's start height above ``pos_ned`` (at least 1 m)."""
        start_ned = vec_to_ned(self.traj.position(self.traj.start_time), self.traj.frame)
        return max(1.0, float(-(start_ned[2] - pos_ned[2])))

    def _take_off_ardupilot(self) -> None:
        """ArduPilot's way: its arming mode (GUIDED), arm, take off to the trajectory's start height; done in
        its hold mode within 10 % of that height, steady."""
        ap = self.autopilot
        pos, _ = self.estimate_now()
        alt_m = self._start_height_m(pos)
        ap.prepare_arm()
        self._arm()
        ground_z = float(pos[2])

        def climbed() -> bool:
            p, vel = self.estimate_now()
            return self.mode == ap.hold_mode and ground_z - p[2] > 0.9 * alt_m and abs(vel[2]) < 0.2

        with self.phase("take-off", f"to {alt_m:.2f} m"):
            ap.take_off(alt_m)
            self._wait(climbed, self.o.takeoff_timeout_s, "takeoff")

    def _take_off_px4(self) -> None:
        """PX4's way: its arming mode (HOLD), arm, take off to its own height; done in its hold mode above
        0.5 m, steady."""
        ap = self.autopilot
        pos, _ = self.estimate_now()
        ap.prepare_arm()
        self._arm()
        with self.phase("take-off", "to the autopilot's take-off height"):
            ap.take_off(self._start_height_m(pos))  # PX4: MIS_TAKEOFF_ALT above home, whatever is asked
            self._wait(self._took_off, self.o.takeoff_timeout_s, "takeoff")

    def _generator(self, traj: Trajectory) -> SetpointGenerator:
        return SetpointGenerator(traj, self.vehicle, self.o.gains, attitude=self.o.mode == "attitude",
                                 thrust_model=self.thrust_model,
                                 drag_n_per_mps=self.feedforward_drag_n_per_mps)  # fmt: skip

    def _switch_to_offboard(
        self, gen: SetpointGenerator, step: Step | None = None, timeout_s: float = COMMAND_TIMEOUT_S
    ) -> None:
        """Into the autopilot's offboard mode while the setpoints keep streaming (PX4: OFFBOARD, confirmed by
        the heartbeat); ``step``: the autopilot's ``engage()`` already made."""
        step = step if step is not None else self.autopilot.engage()
        if step is not None:
            self._command_streaming(gen, step, timeout_s)

    def _command_streaming(self, gen: SetpointGenerator, step: Step, timeout_s: float) -> None:
        """Stream ``gen`` while the link's ``step`` (a command re-sent until answered, confirmed by the
        heartbeat) is polled each tick, until it is done; a refusal ends the flight (exit 13)."""

        def done(t: float) -> bool:
            try:
                return step.poll()
            except CommandRejected as exc:
                raise FlightAborted(f"{exc.command} refused by the vehicle (MAV_RESULT {exc.result})",
                                    ExitCode.PREFLIGHT) from exc  # fmt: skip

        self._stream(gen, timeout_s, require_offboard=False, track=False, until=done)

    def _took_off(self) -> bool:
        pos, vel = self.estimate_now()
        return self.mode == self.autopilot.hold_mode and -pos[2] > 0.5 and abs(vel[2]) < 0.2

    def _finish_stats(self) -> None:
        self._estimated()
        self.summary.rms_error_m, self.summary.max_error_m = self.judge.totals()
        self.summary.phases = self.judge.by_phase()
        if self.errors:
            e = np.asarray(self.errors)
            self.summary.rms_error_filtered_m = float(np.sqrt(np.mean(e**2)))
            self.summary.max_error_filtered_m = float(np.max(e))
        if len(self.ticks) > 2:
            t = np.asarray(self.ticks)
            periods = np.diff(t)
            err = np.abs(periods - 1.0 / self.o.rate_hz) * 1e3
            self.summary.rate_hz = float((t.size - 1) / (t[-1] - t[0]))
            self.summary.period_p50_ms = float(np.percentile(err, 50))
            self.summary.period_p99_ms = float(np.percentile(err, 99))

    def hold(self) -> None:
        """Stop where the vehicle is: PX4 HOLD; ArduPilot stays in GUIDED on a position-only target (its
        LOITER follows the pilot's sticks, and with none the throttle is low: a copter fell out of the
        sky)."""
        self._release()
        ap = self.autopilot
        ap.hold()
        if ap.holds_on_target:
            pos, _ = self.estimate_now()
            self._hold_at(pos)

    def _hold_at(self, pos_ned: np.ndarray, yaw_rad: float | None = None) -> None:
        """ArduPilot: a position-only GUIDED target (velocity and acceleration zero: nothing to extrapolate),
        sent a few times against loss."""
        self._release()
        v = self.s.vehicle
        assert v is not None
        boot_ms = int((self.clock.monotonic() - self._boot0) * 1000)
        msg = position_hold_message(pos_ned + self.origin_ned, yaw_rad, boot_ms, v.sysid, v.compid)
        for _ in range(3):
            self.s.send(msg)
            self._drain(0.02)

    def final_ned(self) -> np.ndarray:
        return vec_to_ned(self.traj.position(self.traj.end_time), self.traj.frame)

    def land_or_hold(self, gen: SetpointGenerator | None = None) -> None:
        """Land and wait for the disarm (or hold, ``--no-land``, and watch the hold); with ``gen`` (the
        trajectory's generator) the vehicle is first held on its final frame: PX4 gets the command while the
        final setpoint keeps streaming, ArduPilot a position-only target there."""
        ap = self.autopilot
        final = _Final(gen) if gen is not None else None
        if final is not None and ap.holds_on_target:
            yaw = float(final.setpoint(0.0).yaw_rad)
            self._hold_at(self.final_ned(), yaw)
        if not self.o.land:
            if final is None:
                self.hold()
                return
            step = ap.hold_streaming()
            with self.phase("hold-confirm", f"{self.o.hold_confirm_s:g} s in {ap.hold_mode} without gcs"):
                if step is not None:
                    self._release()  # the autopilot's from the command on
                    self._command_streaming(final, step, COMMAND_TIMEOUT_S)
                self._confirm_hold()
            self.scene.flush_path()
            return
        step = ap.land_streaming() if final is not None and self.mode == ap.offboard_mode else None
        with self.phase("land"):
            if final is None or step is None:
                ap.land()  # it disarms on touchdown
            else:
                self._release()  # the autopilot's from the command on
                self._command_streaming(final, step, COMMAND_TIMEOUT_S)
        with self.phase("touchdown", "until the vehicle disarms") as done:
            self._wait(lambda: not self.armed, self.o.land_timeout_s, "landing and disarm")
            done.detail = "disarmed"
            if gen is not None:
                err = float(np.linalg.norm((self.last_pos_ned - self.final_ned())[:2]))
                done.detail += f", {err * 100:.1f} cm from the final waypoint"
        self.scene.flush_path()
        if gen is not None:
            self.summary.landing_error_m = float(np.linalg.norm((self.last_pos_ned - self.final_ned())[:2]))
            self.event("info", f"landed {self.summary.landing_error_m * 100:.1f} cm from the final waypoint",
                       "gcs.flight.touchdown")  # fmt: skip

    def _confirm_hold(self) -> None:
        """``--no-land``: the vehicle must keep the final frame on its own — still armed, in its hold mode,
        within 0.5 m of it — for ``hold_confirm_s`` after gcs stopped commanding it."""
        want = self.autopilot.hold_mode
        end = self.clock.monotonic() + self.o.hold_confirm_s
        worst = 0.0
        while self.clock.monotonic() < end:
            self._drain(0.05)
            self._check_link()
            err = float(np.linalg.norm(self.last_pos_ned - self.final_ned()))
            worst = max(worst, err)
            if self.mode != want or not self.armed or err > HOLD_TOLERANCE_M:
                raise FlightAborted(f"the hold at the final frame did not hold: {err:.2f} m from it, mode "
                                    f"{self.mode}, {'armed' if self.armed else 'disarmed'}",
                                    ExitCode.LEFT_OFFBOARD)  # fmt: skip
        self.summary.hold_error_m = worst

    def abort(self, reason: FlightAborted) -> None:
        """After an abort: tracking, Ctrl-C, a failed log: hold, then land; otherwise leave the vehicle be."""
        self._finish_stats()
        if self.fleet is not None:
            self.fleet.left()
        self.summary.result = f"aborted: {reason}"
        recover = reason.exit_code in (ExitCode.TRACKING, ExitCode.INTERRUPTED, ExitCode.LOG_FAILED,
                                       ExitCode.FLEET)  # fmt: skip
        by_fleet = reason.exit_code == ExitCode.FLEET and self.fleet is not None
        fleet_hold = by_fleet and self.fleet is not None and not self.fleet.land_on_fault
        land = self.o.land and not fleet_hold
        then = ("holding, then landing" if land else "holding") if recover else "leaving it be"
        label = ExitCode(reason.exit_code).label
        self.event("error", f"abort ({label}): {reason}; {then}", "gcs.flight.abort")
        if recover:
            try:
                with self.phase("abort-hold"):
                    self.hold()
                if land:
                    self.land_or_hold()
            except GcsError:
                pass

    def restore(self) -> None:
        """After the flight: the parameters gcs set (failsafes, options, the fence) back as they were, once
        the vehicle has disarmed and while the link is alive. After a confirmed ``--no-land`` hold the
        failsafes go back in the air: the vehicle was asked to stay, and a GCS failsafe of gcs's would land
        it once gcs's heartbeats stop (the fence stays until the user lands it)."""
        fp = self.flight_params
        hovering = not self.o.land and not math.isnan(self.summary.hold_error_m)
        with self.phase("restore", "parameters, fence and mode as before the flight"):
            if fp.set:
                self._put_back(fp, "flight parameters", in_air_ok=hovering)
                self.summary.flight_params = fp.as_dict()
            self.restore_vehicle_fence()
            onboard.restore_lists(self, fence=False)
            self._restore_mode()

    def _restore_mode(self) -> None:
        """Landed and disarmed: the mode the vehicle was in before the flight (PX4 would otherwise sit in
        OFFBOARD, the last mode chosen; ArduPilot in LAND). OFFBOARD itself is never restored: HOLD
        instead."""
        v = self.s.vehicle
        want = self.mode_before
        if v is None or want is None or self.armed or not self.o.land:
            return
        if self.clock.monotonic() - self.last_vehicle_msg_s > self.o.heartbeat_timeout_s:
            return
        try:
            self.autopilot.restore_mode(want)
        except GcsError as exc:
            self.event("warning", f"mode not restored: {exc}")


class _Final(SetpointGenerator):
    """The setpoint at the end of ``gen``'s trajectory, whatever the time asked (landing, hold)."""

    def __init__(self, gen: SetpointGenerator) -> None:
        super().__init__(gen.traj, gen.vehicle, gen.gains, attitude=gen.attitude,
                         thrust_model=gen.thrust_model, drag_n_per_mps=gen.drag_n_per_mps)  # fmt: skip

    def setpoint(
        self, t: float, est_pos_ned_m: np.ndarray | None = None, est_vel_ned_mps: np.ndarray | None = None,
        correction: Correction | None = None,
    ) -> Setpoint:  # fmt: skip
        return super().setpoint(self.traj.end_time, est_pos_ned_m, est_vel_ned_mps, correction)


class _Frozen(SetpointGenerator):
    """The setpoint at trajectory time 0 of ``gen``, whatever the time asked (pre-streaming, mode switch)."""

    def __init__(self, gen: SetpointGenerator) -> None:
        super().__init__(gen.traj, gen.vehicle, gen.gains, attitude=gen.attitude,
                         thrust_model=gen.thrust_model, drag_n_per_mps=gen.drag_n_per_mps)  # fmt: skip

    def setpoint(
        self, t: float, est_pos_ned_m: np.ndarray | None = None, est_vel_ned_mps: np.ndarray | None = None,
        correction: Correction | None = None,
    ) -> Setpoint:  # fmt: skip
        return super().setpoint(self.traj.start_time, est_pos_ned_m, est_vel_ned_mps, correction)
