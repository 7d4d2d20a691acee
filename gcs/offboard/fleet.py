"""A fleet from one gcs process: each vehicle flown by its own :class:`~gcs.offboard.flight.Flight` (its own
link, telemetry, estimator, aborts and restore) on its own thread, all tied by one :class:`FleetCoordinator`:

- **one start**: every vehicle flies to its trajectory's first frame and holds there; when every vehicle
  still flying is there, each starts its trajectory after its own ``start_s`` (fleet time 0 is that start).
  In lockstep a waiting vehicle is not granted time (its clock stands still, nothing times out); on real
  time it streams its hold.
- **faults isolated**: a vehicle whose flight aborts (link loss, failsafe, tracking, refused preflight)
  holds and lands by its own rules; the others go on (``continue``), hold where they are (``hold-all``, the
  default: they stay in the air for the operator, as ``--no-land``) or land (``land-all``): the first fault
  decides, and each of the others ends with ExitCode.FLEET naming it.
- **one log**: everything each flight records goes to one MCAP under ``/<id>`` (``/v1/telemetry``...), its
  frames renamed ``<id>/base_link`` (``map`` and ``map_ned`` are shared) and its transforms on the one
  ``/tf``, so Foxglove shows the fleet as one scene.
- **separation flown**: each vehicle's reported positions from its hold at the start (waiting for the fleet,
  then its ``start_s``) through its trajectory and final hold, on fleet time, interpolated at
  ``SEPARATION_RATE_HZ`` for every pair over the time both were reported: the smallest distance, the pair
  and the time. (The plan's separation, gcs.fleet.separation, also holds each vehicle at its last point
  forever after; a flown vehicle lands instead, and its landing is not part of this.)

Bundled vehicles start where the fleet puts them: each on the ground below its mission's first waypoint
(its home is the fleet origin moved there), and every flight places its mission about the fleet origin
through its vehicle's GPS origin (``FlightOptions.mission_origin_geo``), as a real fleet must.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from gcs.errors import GcsError
from gcs.exitcode import ExitCode
from gcs.offboard.aborted import FlightAborted

if TYPE_CHECKING:
    from gcs.plan_api import Plan
    from gcs.recorder import Recorder

OnFault = Literal["continue", "hold-all", "land-all"]
ON_FAULT: tuple[OnFault, ...] = ("continue", "hold-all", "land-all")
SEPARATION_RATE_HZ = 20.0
PACE_QUANTUM_S = 0.02  # lockstep: a vehicle may run this far ahead of the slowest on fleet time
PACE_WAIT_S = 30.0  # wall seconds a vehicle waits for a slower one before it stops waiting for it
START_POLL_S = 0.05  # wall seconds between looks at the start barrier (lockstep: the vehicle waits frozen)
REAL_TIME_HOLD_S = 0.1  # vehicle seconds streamed per look on real time
SHARED_FRAMES = frozenset({"map", "map_ned"})
SHARED_TOPICS = frozenset({"/tf"})  # Foxglove's frame tree: every vehicle's transforms on one topic
PX4_DEFAULT_HOME = (47.397742, 8.545594, 488.0)  # where the bundled vehicle starts without a home


@dataclass(frozen=True)
class FleetMember:
    """One vehicle of the fleet: its plan (mission frame = the fleet's shared frame), when its trajectory
    starts after the fleet's start, and how to reach it: ``link`` (a connection string) and ``sysid``, or
    the bundled vehicle (``link`` None) of ``instance``."""

    id: str
    plan: Plan
    start_s: float = 0.0
    link: str | None = None
    sysid: int | None = None
    instance: int = 0
    changes: dict[str, Any] = field(default_factory=dict)  # this vehicle's FlightOptions changes
    offset_m: tuple[float, float] = (0.0, 0.0)  # its mission moved by this (x, y) in the shared frame


@dataclass(frozen=True)
class FleetFlightOptions:
    """How the fleet flies: the fault policy, the shared frame's origin (lat, lon, alt; default: the
    bundled vehicle's default home), the bundled vehicles' speed and lockstep, and the flight options'
    changes for every vehicle (``FlightOptions`` fields). ``start_timeout_s``: wall seconds the first
    vehicle at the start waits for the last."""

    on_fault: OnFault = "hold-all"
    origin_geo: tuple[float, float, float] | None = None
    speed: float = 1.0
    lockstep: bool = True
    start_timeout_s: float = 300.0
    changes: dict[str, Any] = field(default_factory=dict)


@dataclass
class FleetSummary:
    """What the fleet did: each vehicle's flight summary (``vehicles``: their ``as_dict()`` with ``id`` and
    ``exit_code``), the smallest separation flown and between whom, and the first fault."""

    result: str = "not flown"
    exit_code: int = 0
    vehicles: list[dict[str, Any]] = field(default_factory=list)
    min_separation_flown_m: float = math.nan
    min_separation_pair: list[str] = field(default_factory=list)
    min_separation_t_s: float = math.nan
    on_fault: str = "hold-all"
    first_fault: str | None = None
    log: str | None = None

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class FleetCoordinator:
    """The fleet's shared state, for every vehicle's thread (a lock and a condition guard it)."""

    def __init__(self, ids: Sequence[str], on_fault: OnFault, *, start_timeout_s: float = 300.0,
                 wall: Callable[[], float] = time.monotonic) -> None:  # fmt: skip
        if on_fault not in ON_FAULT:
            raise ValueError(f"on_fault: expected one of {', '.join(ON_FAULT)}, got {on_fault!r}")
        self.ids = list(ids)
        self.on_fault = on_fault
        self.start_timeout_s = start_timeout_s
        self.wall = wall
        self._cv = threading.Condition()
        self.at_start: set[str] = set()
        self.out: set[str] = set()  # flights that ended (or failed) before or without the start
        self.fault: tuple[str, str, int] | None = None  # (id, why, exit code) of the first fault
        self.tracks: dict[str, list[tuple[float, np.ndarray]]] = {i: [] for i in self.ids}
        self.start_v: dict[str, float] = {}  # each vehicle's vehicle time at fleet time 0
        self.start_s: dict[str, float] = {}
        self.fleet_t: dict[str, float] = {}  # the fleet time of each vehicle streaming (lockstep pace)
        self.started = False  # the start barrier opened: fleet time 0 has come

    def hooks(self, vehicle_id: str, start_s: float, *, lockstep: bool,
              offset_m: tuple[float, float] = (0.0, 0.0)) -> VehicleHooks:  # fmt: skip
        self.start_s[vehicle_id] = start_s
        return VehicleHooks(self, vehicle_id, start_s, lockstep=lockstep, offset_m=offset_m)

    def report(self, vehicle_id: str, reason: FlightAborted | GcsError) -> None:
        """``vehicle_id``'s flight aborted: the first such fault decides the others' fate."""
        with self._cv:
            caused_by_fleet = isinstance(reason, FlightAborted) and reason.exit_code == ExitCode.FLEET
            if self.fault is None and not caused_by_fleet:
                code = int(getattr(reason, "exit_code", ExitCode.FAILED))
                self.fault = (vehicle_id, str(reason), code)
            self.out.add(vehicle_id)
            self._cv.notify_all()

    def finished(self, vehicle_id: str) -> None:
        with self._cv:
            self.out.add(vehicle_id)
            self.fleet_t.pop(vehicle_id, None)
            self._cv.notify_all()

    def pace(self, vehicle_id: str, fleet_t_s: float) -> None:
        """Lockstep: hold ``vehicle_id`` (its clock stands still) while another vehicle still streaming is
        more than ``PACE_QUANTUM_S`` behind it on fleet time."""
        deadline = self.wall() + PACE_WAIT_S
        with self._cv:
            self.fleet_t[vehicle_id] = fleet_t_s
            self._cv.notify_all()
            while self.fault is None or self.on_fault == "continue":
                behind = [
                    t for v, t in self.fleet_t.items() if v != vehicle_id and t < fleet_t_s - PACE_QUANTUM_S
                ]
                if not behind or self.wall() > deadline:
                    return
                self._cv.wait(0.05)

    def leave(self, vehicle_id: str) -> None:
        with self._cv:
            self.fleet_t.pop(vehicle_id, None)
            self._cv.notify_all()

    def all_at_start(self) -> bool:
        """Whether every vehicle still flying is at the start (then the fleet has started, for good)."""
        with self._cv:
            ready = set(self.ids) <= (self.at_start | self.out)
            if ready and (self.fault is None or self.on_fault == "continue"):
                self.started = True  # a fault before this: the fleet never started (its vehicles land)
            return ready

    def separation(self) -> tuple[float, list[str], float]:
        """The smallest distance flown between any two vehicles, the pair, and the fleet time."""
        series = {}
        for vid, samples in self.tracks.items():
            if vid not in self.start_v or len(samples) < 2:
                continue
            t = np.array([tv - self.start_v[vid] for tv, _ in samples])
            p = np.array([pos for _, pos in samples])
            keep = np.concatenate([[True], np.diff(t) > 0])
            series[vid] = (t[keep], p[keep])
        best: tuple[float, list[str], float] = (math.inf, [], math.nan)
        ids = sorted(series)
        for a_i, a in enumerate(ids):
            for b in ids[a_i + 1 :]:
                (ta, pa), (tb, pb) = series[a], series[b]
                lo, hi = max(ta[0], tb[0]), min(ta[-1], tb[-1])
                if hi <= lo:
                    continue
                grid = np.linspace(lo, hi, max(2, int((hi - lo) * SEPARATION_RATE_HZ) + 1))
                qa = np.column_stack([np.interp(grid, ta, pa[:, k]) for k in range(3)])
                qb = np.column_stack([np.interp(grid, tb, pb[:, k]) for k in range(3)])
                d = np.linalg.norm(qa - qb, axis=1)
                k = int(np.argmin(d))
                if d[k] < best[0]:
                    best = (float(d[k]), [a, b], float(grid[k]))
        return best


class VehicleHooks:
    """One vehicle's :class:`~gcs.offboard.fleet_hooks.FleetHooks`."""

    def __init__(self, fleet: FleetCoordinator, vehicle_id: str, start_s: float, *, lockstep: bool,
                 offset_m: tuple[float, float] = (0.0, 0.0)) -> None:  # fmt: skip
        self.fleet = fleet
        self.id = vehicle_id
        self.start_s = start_s
        self.lockstep = lockstep
        self.offset_m = np.array([offset_m[0], offset_m[1], 0.0])
        self._stopped = False
        self._land = fleet.on_fault == "land-all"

    @property
    def land_on_fault(self) -> bool:
        """``land-all``; and whatever the policy, a vehicle stopped before the fleet started (a fleet that
        cannot start is not held in the air)."""
        return self._land

    def tick(self, vehicle_time_s: float) -> None:
        self.check()
        start = self.fleet.start_v.get(self.id)
        if self.lockstep and start is not None:
            self.fleet.pace(self.id, vehicle_time_s - start)
            self.check()

    def left(self) -> None:
        self.fleet.leave(self.id)

    def check(self) -> None:
        f = self.fleet
        fault = f.fault
        if self._stopped or fault is None or fault[0] == self.id or f.on_fault == "continue":
            return
        self._stopped = True
        if not f.started:
            self._land = True
        then = "landing" if self._land else "holding"
        before = "" if f.started else ", before the fleet's start"
        raise FlightAborted(f"fleet: {fault[0]} failed ({ExitCode(fault[2]).label}: {fault[1]}){before}; "
                            f"{then} (--on-fault {f.on_fault})", ExitCode.FLEET)  # fmt: skip

    def wait_start(self, stream_for: Callable[[float], None], now: Callable[[], float]) -> None:
        f = self.fleet
        with f._cv:
            f.at_start.add(self.id)
            f._cv.notify_all()
        deadline = f.wall() + f.start_timeout_s
        while not f.all_at_start():
            self.check()
            if f.wall() > deadline:
                missing = sorted(set(f.ids) - f.at_start - f.out)
                raise FlightAborted(f"fleet: {', '.join(missing)} not at the start within "
                                    f"{f.start_timeout_s:g} s (wall)", ExitCode.PREFLIGHT)  # fmt: skip
            if self.lockstep:  # its clock stands still: nothing to stream, nothing times out
                with f._cv:
                    f._cv.wait(START_POLL_S)
            else:
                stream_for(REAL_TIME_HOLD_S)
        self.check()
        with f._cv:
            f.start_v[self.id] = now()  # fleet time 0: from here this vehicle keeps the fleet's pace
        if self.start_s > 0:
            stream_for(self.start_s)

    def track(self, vehicle_time_s: float, pos_m: np.ndarray) -> None:
        self.fleet.tracks[self.id].append((vehicle_time_s, np.array(pos_m, dtype=float) + self.offset_m))


def _frames(value: Any, prefix: str) -> Any:
    """``value`` (a JSON-able message) with every frame id but the shared ones renamed ``prefix/<id>``."""
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            if k in ("frame_id", "parent_frame_id", "child_frame_id") and isinstance(v, str) and v and (
                    v not in SHARED_FRAMES):  # fmt: skip
                out[k] = f"{prefix}/{v}"
            else:
                out[k] = _frames(v, prefix)
        return out
    if isinstance(value, list):
        return [_frames(v, prefix) for v in value]
    return value


def namespaced(shared: Recorder, vehicle_id: str) -> Recorder:
    """A view of the fleet's recorder for one vehicle: topics under ``/<id>``, frames ``<id>/...``."""
    from gcs.recorder import Recorder

    class _Namespaced(Recorder):
        def __init__(self) -> None:  # a view: no file of its own
            # its own name: the bundled vehicle's log is named after it (<fleet>-<id>-vehicle.mcap)
            self.path = shared.path.with_name(f"{shared.path.stem}-{vehicle_id}{shared.path.suffix}")
            self.clock = shared.clock

        def write(self, topic: str, schema: str, message: dict[str, Any] | bytes,
                  log_time_ns: int | None = None) -> None:  # fmt: skip
            body = _frames(message, vehicle_id) if isinstance(message, dict) else message
            name = topic if topic in SHARED_TOPICS else f"/{vehicle_id}{topic}"
            shared.write(name, schema, body, log_time_ns)

        def close(self) -> None:  # the fleet closes the shared one
            return None

    return _Namespaced()


def _moved(
    origin_geo: tuple[float, float, float], xy_m: tuple[float, float], frame: str
) -> tuple[float, float, float]:
    """``origin_geo`` moved by the mission-frame (x, y) offset, on the ground (WGS-84)."""
    import pymap3d

    from gcs.frames import vec_to_ned

    n, e, _ = vec_to_ned(np.array([xy_m[0], xy_m[1], 0.0]), frame)
    lat, lon, alt = pymap3d.ned2geodetic(float(n), float(e), 0.0, *origin_geo)
    return float(lat), float(lon), float(alt)


def bundled_home(member: FleetMember, origin_geo: tuple[float, float, float]) -> tuple[float, float, float]:
    """Where a bundled vehicle starts: on the ground below its mission's first waypoint (its offset too)."""
    traj = member.plan.trajectory
    first = traj.position(traj.start_time)
    return _moved(origin_geo, (float(first[0]) + member.offset_m[0], float(first[1]) + member.offset_m[1]),
                  traj.frame)  # fmt: skip


def fly_fleet(
    vehicles: Sequence[FleetMember],
    options: FleetFlightOptions,
    *,
    log_path: str | None = None,
    progress: Callable[[str], None] | None = None,
) -> FleetSummary:
    """Fly ``vehicles`` together (module docstring); returns the :class:`FleetSummary` (its ``exit_code`` 0
    when every flight completed, else the first fault's)."""
    import gcs
    from gcs.clock import WallClock
    from gcs.recorder import Recorder

    origin = options.origin_geo or PX4_DEFAULT_HOME
    coord = FleetCoordinator(
        [v.id for v in vehicles], options.on_fault, start_timeout_s=options.start_timeout_s
    )
    rec = (
        Recorder(log_path, clock=WallClock(), metadata={"fleet": ",".join(v.id for v in vehicles)})
        if log_path
        else None
    )
    results: dict[str, dict[str, Any]] = {}

    def one(v: FleetMember) -> None:
        bundled = v.link is None
        hooks = coord.hooks(v.id, v.start_s, lockstep=bundled and options.lockstep, offset_m=v.offset_m)
        sim = gcs.SimOptions(instance=v.instance, speed=options.speed, lockstep=options.lockstep,
                             home=bundled_home(v, origin)) if bundled else None  # fmt: skip
        mission_origin = _moved(origin, v.offset_m, v.plan.trajectory.frame)
        changes = {**options.changes, **v.changes, "mission_origin_geo": mission_origin}
        opts = gcs.default_options(v.plan, link=v.link, sim=sim, **changes)
        say = (lambda line: progress(f"[{v.id}] {line}")) if progress is not None else None
        try:
            # real time: each vehicle's loop thread asks SCHED_FIFO, as one gcs fly does (lockstep: never)
            realtime = not (bundled and options.lockstep) and options.speed == 1.0
            s = gcs.fly(v.plan, link=v.link, sim=sim, sysid=v.sysid, options=opts, realtime=realtime,
                        recorder=namespaced(rec, v.id) if rec is not None else None, fleet=hooks,
                        on_abort=lambda r: coord.report(v.id, r), progress=say)  # fmt: skip
            results[v.id] = {"id": v.id, "exit_code": 0, **s.as_dict(), "log": log_path}
        except FlightAborted as exc:
            coord.report(v.id, exc)
            body = exc.summary.as_dict() if exc.summary is not None else {"result": f"aborted: {exc}"}
            results[v.id] = {"id": v.id, "exit_code": int(exc.exit_code), **body, "log": log_path}
        except GcsError as exc:
            coord.report(v.id, exc)
            results[v.id] = {"id": v.id, "exit_code": int(exc.exit_code), "result": f"failed: {exc}"}
        finally:
            coord.finished(v.id)

    threads = [
        threading.Thread(target=one, args=(v,), name=f"gcs-fleet-{v.id}", daemon=True) for v in vehicles
    ]
    try:
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        if rec is not None:
            rec.close()
    return _summary(vehicles, results, coord, options, log_path)


def _summary(vehicles: Sequence[FleetMember], results: dict[str, dict[str, Any]], coord: FleetCoordinator,
             options: FleetFlightOptions, log_path: str | None) -> FleetSummary:  # fmt: skip
    out = FleetSummary(on_fault=options.on_fault, log=log_path)
    out.vehicles = [results.get(v.id, {"id": v.id, "exit_code": int(ExitCode.FAILED), "result": "not flown"})
                    for v in vehicles]  # fmt: skip
    d, pair, t = coord.separation()
    if pair:
        out.min_separation_flown_m, out.min_separation_pair, out.min_separation_t_s = d, pair, t
    if coord.fault is not None:
        vid, why, code = coord.fault
        out.first_fault = f"{vid}: {why}"
        out.exit_code = code
        out.result = f"aborted: {vid} ({ExitCode(code).label})"
    else:
        failed = [r for r in out.vehicles if r["exit_code"] != 0]
        out.exit_code = failed[0]["exit_code"] if failed else 0
        out.result = "completed" if not failed else f"aborted: {failed[0]['id']}"
    return out
