"""``gcs.fly``: a mission flown exactly as ``gcs fly`` flies it, returning its :class:`FlightSummary`.

The composition of a flight: plan (:func:`gcs.plan_api.plan`), check the log paths, start the bundled
vehicle (:mod:`gcs.bundled`) or open the link, set up signing, fly (:class:`gcs.offboard.flight.Flight`),
handle an abort (hold, then land), restore the vehicle's parameters, stop, close the log.

Aborts raise: ``gcs.fly`` returns only when the flight completed and its log was written. Otherwise it
raises :class:`FlightAborted` — ``exit_code`` (a :class:`gcs.exitcode.ExitCode`: why) and ``summary`` (the
:class:`FlightSummary` of what was flown, ``result`` "aborted: …"; "completed" when only the log failed after
landing, with ``log_error``) — after the vehicle was held and landed (tracking, Ctrl-C, a failed log) or
left to its autopilot (link lost, left offboard, refused in preflight). Errors before the flight (an invalid
mission, an unusable log path, a link that cannot be opened) are the usual typed errors, with no summary.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcs.bundled import BundledVehicle, start_bundled_vehicle
from gcs.clock import Clock, WallClock
from gcs.errors import GcsError, InfeasibleTrajectory, PlanningError
from gcs.exitcode import ExitCode
from gcs.flightlog import FlightLog, LogFolder, check_logs, log_bytes_needed, vehicle_log_path
from gcs.offboard.flight import FlightAborted, FlightOptions
from gcs.offboard.flight import FlightSummary as _FlightSummary
from gcs.plan_api import Plan, as_mission, plan
from gcs.progress import phase_line

if TYPE_CHECKING:
    from gcs.link import MavlinkSession
    from gcs.link.transport import Transport
    from gcs.mission import Mission
    from gcs.offboard.fleet_hooks import FleetHooks
    from gcs.recorder import Recorder
    from gcs.recorder.writer import LiveSink
    from gcs.vehicle import Vehicle

__all__ = [
    "DISCOVERY_WALL_S",
    "FlightAborted",
    "FlightOptions",
    "FlightSummary",
    "FlyUsageError",
    "ScenarioFileError",
    "SimOptions",
    "default_options",
    "fly",
    "vehicle_model",
]

DISCOVERY_WALL_S = 10.0  # how long a flight waits for the vehicle's first heartbeat (s of wall time)
VEHICLE_MESSAGES = 20  # the vehicle's last warnings and errors kept in the summary


class FlyUsageError(GcsError):
    """Arguments that do not go together, or a file the flight cannot use: nothing was started (exit 2)."""

    exit_code = ExitCode.USAGE


class ScenarioFileError(FlyUsageError):
    """The bundled vehicle's scenario file cannot be used; the message says where and why."""


@dataclass(frozen=True)
class SimOptions:
    """How the bundled vehicle is started (``link=None``): ``gcs fly``'s ``--instance`` (ports 14540 + i,
    system 1 + i), ``--sim-speed`` (its clock runs this many times real time, and so does the flight's),
    ``--scenario`` (a scenario file, docs/sim.md), ``--sim-arg`` (more ``gcs sim`` arguments) and
    ``--require-signing`` (it rejects unsigned traffic; needs ``signing_key``). ``lockstep`` (default
    True, ``gcs fly --lockstep``): its time advances only as the flight grants it, so the flight is the same
    at any ``speed`` (``math.inf``: as fast as the machine goes) and load; False: it runs on its own clock
    ``speed`` times real time."""

    instance: int = 0
    speed: float = 1.0
    lockstep: bool = True
    scenario: str | Path | None = None
    args: tuple[str, ...] = ()
    require_signing: bool = False
    home: tuple[float, float, float] | None = None  # where it starts (lat, lon, alt); None: the mission's


FlightSummary = _FlightSummary  # what the flight, the link and the log did; ``gcs fly --json`` is its asdict


def vehicle_model(vehicle: Vehicle, *, where: str, drag_known: bool, observer: bool) -> str:
    """What the setpoints' model is, for the summary. The file's air drag enters the feed-forward only when
    the file describes the vehicle (``--vehicle``, the mission's ``vehicle:``, the bundled vehicle flying
    its own file): measured on ArduCopter SITL (square, attitude mode), the default file's drag made the
    copter lead by up to 20 cm on a 2.4 m/s leg, none made it lag by as much. Otherwise none is assumed and
    the disturbance observer estimates it in flight."""
    drag = f"drag {vehicle.linear_drag_coeff:g} N·s/m from the file" if drag_known else "no drag assumed"
    found = "; the disturbance observer corrects it in flight" if observer else "; no observer"
    return f"{vehicle.name} ({where}), {drag}{found}"


def _sim_names_vehicle(sim: SimOptions) -> bool:
    """Whether the bundled vehicle is told to fly a vehicle file of its own (the scenario's, a ``--vehicle``
    in its arguments), checked before anything starts: a bad scenario is a located error (exit 2)."""
    named = any(a == "--vehicle" or a.startswith("--vehicle=") for a in sim.args)
    if sim.scenario is None:
        return named
    from sim.scenario import ScenarioError, load_scenario

    try:
        scenario = load_scenario(sim.scenario)
    except ScenarioError as exc:
        raise ScenarioFileError(str(exc)) from None
    return named or scenario.vehicle is not None


def _vehicle_file(mission: Mission, vehicle: str | Path | None) -> Path | None:
    if vehicle is not None:
        return Path(vehicle)
    return Path(mission.vehicle_path) if mission.vehicle_path else None


def _defaults(mission: Mission, *, bundled: bool, speed: float, drag_known: bool) -> FlightOptions:
    corridor = mission.planner.corridor
    # A bundled vehicle starts as a process (seconds of imports, in wall time): 10 s of it, whatever the
    # clock's speed (at 5x, 10 s of flight time were 2 s: a loaded machine missed it). In lockstep (an
    # infinite or any speed) its clock waits for it anyway: the link has its own wall-clock limit.
    discovery_s = DISCOVERY_WALL_S * max(speed, 1.0) if bundled and math.isfinite(speed) else DISCOVERY_WALL_S
    return FlightOptions(
        max_error_m=corridor.width_m if corridor and corridor.width_m else 1.0,
        discovery_timeout_s=discovery_s,
        vehicle_fence=mission.fence,
        drag_known=drag_known,
    )


def default_options(
    mission: str | Path | Mission | Plan,
    *,
    link: object = None,
    sim: SimOptions | None = None,
    vehicle: str | Path | None = None,
    **changes: Any,
) -> FlightOptions:
    """The options ``gcs fly`` flies ``mission`` with when given no flags (``gcs.fly(options=None)``), with
    ``changes`` (FlightOptions fields) applied: the tracking bound is the corridor's width (else 1 m), the
    mission's fence is put on the vehicle, the vehicle file's drag is flown when it describes the vehicle
    (``vehicle``, the mission's ``vehicle:``, or the bundled vehicle flying that file), the first heartbeat
    is waited for 10 s of wall time. ``link``, ``sim``, ``vehicle``: as given to :func:`fly` (only whether
    ``link`` is None matters)."""
    if isinstance(mission, Plan):
        m, file = mission.mission, mission.vehicle_file
    else:
        m = as_mission(mission)
        file = _vehicle_file(m, vehicle)
    bundled = link is None
    sim = sim or SimOptions()
    own = bundled and _sim_names_vehicle(sim)
    drag_known = file is not None or (bundled and not own)
    base = _defaults(m, bundled=bundled, speed=sim.speed if bundled else 1.0, drag_known=drag_known)
    return dataclasses.replace(base, **changes)


def _signing_key(key: bytes | str | Path | None) -> tuple[bytes | None, Path | None]:
    """The 32 key bytes, and the file they came from (given as a path: 64 hex characters, private)."""
    if key is None:
        return None, None
    if isinstance(key, bytes):
        if len(key) != 32:
            raise FlyUsageError("a MAVLink 2 signing key is 32 bytes")
        return key, None
    from gcs.link.keys import read_signing_key

    return read_signing_key(Path(key)), Path(key)


def _flyable(p: Plan) -> None:
    """Only a plan checked against its limits, meeting every one, is flown (exit 3 otherwise)."""
    if p.report is None:
        raise PlanningError("the plan was not checked against its limits (feasibility=False): not flown")
    if not p.report.feasible:
        raise InfeasibleTrajectory("; ".join(p.violations))


def _flight_clock(given: Clock | None, link_clock: Clock | None) -> Clock:
    """A link that keeps time (a ``clock`` attribute: a session, a lockstep transport) is flown on it."""
    if link_clock is None:
        return given if given is not None else WallClock()
    if given is not None and given is not link_clock:
        raise ValueError("this link brings its own clock: pass clock=None, or that clock")
    return link_clock


@dataclass(frozen=True)
class _Setup:
    """Everything a flight needs, checked before anything starts or connects."""

    plan: Plan
    options: FlightOptions
    model: str  # the summary's vehicle_model
    sim: SimOptions | None  # the bundled vehicle, and how it is started
    sim_vehicle_file: Path | None  # the file it is told to fly
    log_path: Path | None
    vehicle_log: Path | None
    recorder: Recorder | None  # one given, left open
    live: LiveSink | None  # the live view the flight's recorder tees to (left running)
    key: bytes | None
    key_file: Path | None


def fly(
    mission: str | Path | Mission | Plan,
    *,
    link: str | Transport | MavlinkSession | None = None,
    clock: Clock | None = None,
    recorder: str | Path | LogFolder | Recorder | None = None,
    options: FlightOptions | None = None,
    vehicle: str | Path | None = None,
    sim: SimOptions | None = None,
    sysid: int | None = None,
    signing_key: bytes | str | Path | None = None,
    realtime: bool = False,
    status: Callable[[str], None] | None = None,
    on_abort: Callable[[FlightAborted], None] | None = None,
    live: LiveSink | None = None,
    progress: Callable[[str], None] | None = None,
    fleet: FleetHooks | None = None,
) -> FlightSummary:
    """Plan ``mission`` (a file, a Mission, or a :class:`Plan` from :func:`gcs.plan`) and fly it.

    ``link``: None — the bundled vehicle, started for the flight as ``gcs sim`` and stopped after it
    (``sim``: how); a connection string (``"udpin:127.0.0.1:14540"``, ``"tcp:127.0.0.1:5760"``,
    ``"/dev/ttyACM0:57600"``); or an open transport (``send``/``recv``/``close``) or ``MavlinkSession``,
    which stay open. ``clock``: the flight's time (default wall time; a SITL sped up K times:
    ``ScaledClock(K)``); a link with a ``clock`` attribute (a session, a lockstep transport) brings its
    own, and so does the bundled vehicle. ``recorder``: None — no log; a path (with the bundled vehicle its
    own log beside it, ``<log>-vehicle.mcap``); a :class:`LogFolder` (a new timestamped log in it); or an
    open ``Recorder`` (left open). ``options``: :class:`FlightOptions` taken as given; None —
    :func:`default_options`. ``vehicle``: a vehicle file (``--vehicle``); ``sysid``: the system to fly
    (default: the bundled vehicle's, else the first heard); ``signing_key``: MAVLink 2 signing (a key file
    or the 32 bytes); ``realtime``: ask SCHED_FIFO for this thread (real-time flights only); ``status``: a
    live status line; ``on_abort``: called with the reason when the flight aborts, before the vehicle is
    held and landed; ``live``: a started :class:`gcs.recorder.live.LiveServer` (``gcs fly --live``) that
    serves everything the flight's log records as it is written (needs a ``recorder`` path or folder; left
    running); ``progress``: a line per phase as it ends — plan, start vehicle, connect, ..., touchdown — with
    its duration and result (``gcs fly`` prints them); ``fleet``: this flight is one vehicle of a fleet
    (:func:`gcs.offboard.fleet.fly_fleet` gives each its hooks: the shared start, the others' faults).

    Returns the :class:`FlightSummary` of a completed flight; raises :class:`FlightAborted` (carrying the
    summary and the ``ExitCode``) otherwise — see the module's documentation.
    """
    bundled = link is None
    if not bundled and sim is not None:
        raise FlyUsageError("sim options are for the bundled vehicle (link=None): a vehicle connected to "
                            "is what it is")  # fmt: skip
    if bundled and clock is not None:
        raise ValueError("the bundled vehicle brings its clock (SimOptions.speed): pass clock=None")
    link_clock = None if bundled else _flight_clock(clock, getattr(link, "clock", None))
    t0 = time.perf_counter()
    setup = _prepare(mission, bundled=bundled, recorder=recorder, options=options, vehicle=vehicle,
                     sim=sim, signing_key=signing_key, live=live)  # fmt: skip
    if progress is not None:
        p = setup.plan
        tr = p.trajectory
        what = f"{tr.method}, {tr.segment_count} segments, {tr.duration:.2f} s"
        progress(phase_line("plan", time.perf_counter() - t0, what))
    spec = None
    if isinstance(link, str):
        from gcs.link import parse_connection

        spec = parse_connection(link)  # a malformed string is refused before anything starts (exit 4)
    return _fly(setup, link=link, spec=spec, clock=link_clock, sysid=sysid, realtime=realtime,
                status=status, on_abort=on_abort, progress=progress, fleet=fleet)  # fmt: skip


def _prepare(
    mission: str | Path | Mission | Plan,
    *,
    bundled: bool,
    recorder: str | Path | LogFolder | Recorder | None,
    options: FlightOptions | None,
    vehicle: str | Path | None,
    sim: SimOptions | None,
    signing_key: bytes | str | Path | None,
    live: LiveSink | None = None,
) -> _Setup:
    """Check and plan, in the order ``gcs fly`` always did: the options, the mission, the scenario, the
    plan, the log paths."""
    from gcs.recorder import Recorder

    sim_o = (sim or SimOptions()) if bundled else None
    if sim_o is not None and not (sim_o.speed > 0 and (sim_o.lockstep or math.isfinite(sim_o.speed))):
        raise FlyUsageError(f"the bundled vehicle's speed must be positive (max: in lockstep only), got "
                            f"{sim_o.speed}")  # fmt: skip
    if sim_o is not None and not 0 <= sim_o.instance <= 254:
        raise FlyUsageError(f"the bundled vehicle's instance must be 0 to 254 (its system id is 1 + "
                            f"instance, at most 255), got {sim_o.instance}")  # fmt: skip
    if live is not None and (recorder is None or isinstance(recorder, Recorder)):
        raise FlyUsageError("live serves what the flight's log records: give a recorder path or "
                            "LogFolder (an open Recorder takes its own: Recorder(live=...))")  # fmt: skip
    key, key_file = _signing_key(signing_key)
    if sim_o is not None and sim_o.require_signing and key is None:
        raise FlyUsageError("require_signing needs a signing key")
    if isinstance(mission, Plan) and vehicle is not None:
        raise FlyUsageError("a Plan was planned for its vehicle: give the vehicle file to gcs.plan")
    m = mission.mission if isinstance(mission, Plan) else as_mission(mission)
    own = sim_o is not None and _sim_names_vehicle(sim_o)
    p = mission if isinstance(mission, Plan) else plan(m, vehicle=vehicle)
    _flyable(p)
    flies_file = sim_o is not None and not own  # the bundled vehicle flies the file planned with
    if options is None:
        drag_known = p.vehicle_file is not None or flies_file
        speed = sim_o.speed if sim_o is not None else 1.0
        options = _defaults(m, bundled=bundled, speed=speed, drag_known=drag_known)
    given = p.vehicle_file is not None and (m.vehicle_path is None or Path(m.vehicle_path) != p.vehicle_file)
    where = "--vehicle" if given else "the mission's vehicle file" if m.vehicle_path else "the default file"
    where += ", flown by the bundled vehicle" if flies_file else ""
    model = vehicle_model(p.vehicle, where=where, drag_known=options.drag_known,
                          observer=options.estimate_disturbance and options.mode == "attitude")  # fmt: skip
    rec = None
    if isinstance(recorder, Recorder):
        rec, log_path = recorder, recorder.path
    elif isinstance(recorder, LogFolder):
        log_path = recorder.new_log(m.name)
    elif recorder is not None:
        log_path = Path(recorder)
    else:
        log_path = None
    vehicle_log = vehicle_log_path(log_path) if sim_o is not None and log_path is not None else None
    need = log_bytes_needed(p.trajectory.duration, options.rate_hz)
    check_logs(None if rec is not None else log_path, make_folder=isinstance(recorder, LogFolder),
               vehicle_log=vehicle_log, need_bytes=need)  # fmt: skip
    return _Setup(p, options, model, sim_o, p.vehicle_file if flies_file else None, log_path, vehicle_log,
                  rec, live, key, key_file)  # fmt: skip


def _start(setup: _Setup) -> BundledVehicle:
    sim = setup.sim
    assert sim is not None
    return start_bundled_vehicle(
        instance=sim.instance, speed=sim.speed, record=setup.vehicle_log,
        signing_key=setup.key_file or setup.key, require_signing=sim.require_signing,
        vehicle_file=setup.sim_vehicle_file, extra_args=sim.args,
        scenario=Path(sim.scenario) if sim.scenario is not None else None, lockstep=sim.lockstep,
        home=sim.home if sim.home is not None else _home_of(setup.plan.mission),
    )  # fmt: skip


def _home_of(mission: Any) -> tuple[float, float, float] | None:
    """The mission's home for the bundled vehicle (none: the vehicle's default, PX4 SITL's)."""
    h = mission.home
    return None if h is None else (h.lat_deg, h.lon_deg, h.alt_m)


def _session(link: Any, spec: Any, bv: BundledVehicle | None, clock: Clock, sysid: int | None,
             tap: Any) -> tuple[Any, Any]:  # fmt: skip
    """The session to fly with, and the transport gcs opened for it (None: the caller's, left open)."""
    from gcs.link import MavlinkSession, open_transport

    if isinstance(link, MavlinkSession):
        if sysid is not None:
            raise ValueError("sysid is the session's own (target_sysid) when a session is given")
        if tap is not None:
            link.tap = tap
        return link, None
    if bv is not None:
        transport = opened = bv.open()
        sysid = bv.sysid if sysid is None else sysid  # system 1 + i, whoever else is on the port
    elif spec is not None:
        transport = opened = open_transport(spec)
    else:
        transport, opened = link, None  # a transport of the caller's
    return MavlinkSession(transport, clock=clock, target_sysid=sysid, tap=tap), opened


def _fly(
    setup: _Setup,
    *,
    link: Any,
    spec: Any,
    clock: Clock | None,
    sysid: int | None,
    realtime: bool,
    status: Callable[[str], None] | None,
    on_abort: Callable[[FlightAborted], None] | None,
    progress: Callable[[str], None] | None = None,
    fleet: FleetHooks | None = None,
) -> FlightSummary:
    """The flight itself, everything checked: start or open, fly, abort, restore, stop, close."""
    from gcs.offboard.flight import Flight
    from gcs.recorder import Recorder
    from gcs.recorder import messages as m
    from gcs.recorder.plan_log import record_plan

    p = setup.plan
    bv: BundledVehicle | None = None
    opened: Any = None  # the transport gcs opened (closed after the flight)
    session: Any = None
    tap_before = getattr(link, "tap", None)
    log = FlightLog(setup.recorder)
    own_log = False
    aborted: FlightAborted | None = None
    try:
        if setup.sim is not None:
            t0 = time.perf_counter()
            bv = _start(setup)
            if progress is not None:
                progress(phase_line("start vehicle", time.perf_counter() - t0,
                                    f"gcs sim, instance {setup.sim.instance}"))  # fmt: skip
        flight_clock = bv.clock if bv is not None else clock
        assert flight_clock is not None
        if setup.recorder is None and setup.log_path is not None:
            meta = {"mission": p.mission.name, "source": p.mission.source}
            log = FlightLog(Recorder(setup.log_path, clock=flight_clock, metadata=meta, live=setup.live))
            own_log = True
        if log.rec is not None:
            record_plan(log.rec, p.trajectory, p.mission)

        def tap(direction: str, msg: Any) -> None:
            log.write(f"/mavlink/{direction}", "gcs.MavlinkMessage", m.mavlink_record(direction, msg))

        session, opened = _session(link, spec, bv, flight_clock, sysid, tap if log.rec is not None else None)
        if setup.key is not None:
            session.setup_signing(setup.key)
        flight = Flight(session, p.trajectory, p.vehicle, setup.options, flight_clock, record=log.write,
                        status=status, home=p.mission.home, progress=progress, fleet=fleet)  # fmt: skip
        flight.summary.vehicle_model = setup.model
        flight.event("info", f"vehicle model: {setup.model}")
        if realtime:
            from gcs.offboard.realtime import request_realtime

            flight.summary.realtime = request_realtime()
            flight.event("info", flight.summary.realtime)
        try:
            flight.run()
            log.note("/events", "foxglove.Log", m.log(flight_clock.now_ns(), "info", "flight completed",
                                                      "gcs.fly"))  # fmt: skip
        except KeyboardInterrupt:
            aborted = FlightAborted("interrupted (Ctrl-C): holding, then landing", ExitCode.INTERRUPTED)
            if on_abort is not None:
                on_abort(aborted)
            flight.abort(aborted)
        except FlightAborted as reason:
            aborted = reason
            if on_abort is not None:
                on_abort(reason)
            flight.abort(reason)  # ExitCode.LOG_FAILED: the vehicle is fine; abort holds, then lands
            log.note("/events", "foxglove.Log", m.log(flight_clock.now_ns(), "error", str(reason), "gcs.fly"))
        flight.restore()  # parameters and fence, once landed and disarmed; noted in the summary otherwise
    finally:
        if opened is not None:
            opened.close()
        if session is link and link is not None:
            link.tap = tap_before
        if bv is not None:
            bv.stop()
        if own_log:
            log.close()  # a failure is reported with the summary (the file is repairable up to it)
    return _summary(flight, session, setup.log_path, log, aborted)


def _summary(flight: Any, session: Any, log_path: Path | None, log: FlightLog,
             aborted: FlightAborted | None) -> FlightSummary:  # fmt: skip
    """The flight's summary with the link's and the log's; raised with the abort, if there was one."""
    from gcs.link.mav import MAV_SEVERITY_WARNING

    summary: FlightSummary = flight.summary
    summary.log = str(log_path) if log_path is not None else None
    # the vehicle's own warnings and errors, as it said them last
    said = session.recent_statustext(-math.inf, MAV_SEVERITY_WARNING)
    summary.vehicle_messages = said[-VEHICLE_MESSAGES:]
    summary.link = session.counters()  # what gcs received and dropped (other systems, bad data, ...)
    summary.log_error = str(log.failed) if log.failed is not None else None
    if aborted is not None:
        aborted.summary = summary
        raise aborted
    if log.failed is not None:
        raise FlightAborted(str(log.failed), ExitCode.LOG_FAILED, summary)
    return summary
