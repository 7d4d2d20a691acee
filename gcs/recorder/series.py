"""A flight read back from its logs as time series, on one clock: the flight's.

A flight with the bundled vehicle writes two logs (docs/recorder.md): gcs's (the plan, the setpoints, the
telemetry gcs received and its own tracking error, the events) and the vehicle's, ``<log>-vehicle.mcap``
(its ground truth ``/sim/truth``, its MAVLink). Each process stamps its log with its own clock, started at
its own wall time, so the vehicle's log is put on the flight's clock by the vehicle's time,
``time_boot_ms``, which both logs carry in the vehicle's MAVLink messages (those of its state now,
:data:`STAMPED_NOW`):

- the flight log stamps a message when gcs read it: at ``E_f + time_boot_ms`` or later (in lockstep exactly
  then, the vehicle's acknowledgements), so ``E_f`` is the least ``log time − time_boot_ms`` of
  ``/mavlink/in``;
- the vehicle log (``gcs sim --record``) stamps its truth samples ``E_v`` + their simulated time and what
  the vehicle sends with the latest truth sample's stamp; a message carries the time of the 1 ms step it
  was sent in, truncated to the millisecond (so at most 1 ms less), and it was sent at most a truth period
  less one step after that sample. So ``log time − time_boot_ms`` of every message is at least
  ``E_v − period + 1 ms`` and at most ``E_v + 1 ms``: ``E_v`` is at least the largest less 1 ms and at
  most the least plus a period less 1 ms. In lockstep both bounds are met (the vehicle acknowledges every
  grant, one a period less a step after a truth sample; some truncation loses a millisecond), and ``E_v``
  is exact.

A truth sample stamped T in the vehicle log is at ``T − E_v + E_f`` on the flight's clock. A merged log,
with both sides in one file, is placed the same way (an offset of 0 when the merge aligned it already).

Positions and velocities are in the mission's frame (ENU or NED, the plan's) and relative to the mission
origin: gcs's telemetry is (the reported position minus the origin, which gcs places in the vehicle's local
frame before take-off and moves with an estimator reset); the origin is read back as the reported
``LOCAL_POSITION_NED`` minus the telemetry gcs wrote for it, and taken from the truth the same way. gcs's
telemetry is placed at the vehicle time of its report (not when gcs read it: up to a lockstep quantum
later).

The plan on the flight's clock: gcs samples the plan ahead of its estimate of the vehicle's time by about a
round trip, so a setpoint applies later than it was sent (:attr:`FlightSeries.lead_ns`; 10 ms in lockstep).
Where the plan's start applies (:attr:`FlightSeries.plan_start_ns`) is read back from gcs's own
``/tracking_error`` of the trajectory phase, which compared each report with the plan at that report's
vehicle time: the reference is the position less the error, and its plan time is solved for; without
those, it is when the plan's start was sent.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from gcs.flightlog import vehicle_log_path
from gcs.planning.trajectory import Trajectory
from gcs.recorder.reader import LogError, inspect, iter_records

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

TRUTH_SCHEMA = "gcs.GroundTruth"
_MS = 1_000_000
# The vehicle's messages whose time_boot_ms is when they were sent (its state now): the clocks' evidence
STAMPED_NOW = frozenset({"SYSTEM_TIME", "ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED",
                         "GLOBAL_POSITION_INT"})  # fmt: skip


@dataclass(frozen=True)
class Samples:
    """Positions and velocities at times: ``t_ns`` on the flight's clock (Unix-epoch ns), ``pos`` (n, 3) m
    and ``vel`` (n, 3) m/s in the mission frame, from the mission origin."""

    t_ns: IntArray
    pos: FloatArray
    vel: FloatArray

    def between(self, start_ns: int, end_ns: int) -> Samples:
        keep = (self.t_ns >= start_ns) & (self.t_ns <= end_ns)
        return Samples(self.t_ns[keep], self.pos[keep], self.vel[keep])

    def __len__(self) -> int:
        return int(self.t_ns.size)


@dataclass(frozen=True)
class Setpoints:
    """What gcs commanded (``/setpoint``), at the times it sent it: positions and velocities in the mission
    frame, the trajectory time each was sampled at, the normalised thrust, the setpoint interface."""

    t_ns: IntArray
    t_traj_s: FloatArray
    pos: FloatArray
    vel: FloatArray
    thrust: FloatArray
    modes: tuple[str, ...]

    def __len__(self) -> int:
        return int(self.t_ns.size)


@dataclass(frozen=True)
class Event:
    t_ns: int
    level: int
    name: str
    message: str


@dataclass
class FlightSeries:
    """Everything :func:`load_flight` read: see the module's documentation for the clock and the frames."""

    path: Path
    vehicle_path: Path | None = None  # where the truth came from (the flight log itself for a merged log)
    trajectory: Trajectory | None = None
    frame: str = "enu"  # the mission frame: the plan's
    metadata: dict[str, str] = field(default_factory=dict)
    events: list[Event] = field(default_factory=list)
    setpoints: Setpoints | None = None
    estimate: Samples | None = None  # gcs's telemetry (the vehicle's estimate), at the report's vehicle time
    truth: Samples | None = None  # the simulator's ground truth, on the flight's clock
    tracking_t_ns: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    tracking_m: FloatArray = field(default_factory=lambda: np.zeros(0))  # gcs's /tracking_error norm
    tracking_phase: tuple[str, ...] = ()
    reported_thrust_t_ns: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    reported_thrust: FloatArray = field(default_factory=lambda: np.zeros(0))  # ATTITUDE_TARGET's thrust
    truth_offset_ns: int | None = None  # added to the vehicle log's times
    plan_start_ns: int | None = None  # when the plan's start time applies on the vehicle (flight clock)
    lead_ns: int = 0  # how long after it was sent a setpoint applies (gcs samples the plan that far ahead)
    notes: list[str] = field(default_factory=list)  # what could not be done, for the plot

    @property
    def start_ns(self) -> int | None:
        """The first setpoint's time: the start of a flight's time axis."""
        return int(self.setpoints.t_ns[0]) if self.setpoints is not None and len(self.setpoints) else None

    @property
    def end_ns(self) -> int | None:
        return int(self.setpoints.t_ns[-1]) if self.setpoints is not None and len(self.setpoints) else None

    def reference_t_ns(self) -> IntArray:
        """When each setpoint applies on the vehicle: sent, plus the lead gcs gave it (:attr:`lead_ns`)."""
        assert self.setpoints is not None
        return self.setpoints.t_ns + self.lead_ns

    def trajectory_time(self, t_ns: npt.ArrayLike) -> FloatArray | None:
        """The plan's time (s) at flight times, as the trajectory phase flew it (:attr:`plan_start_ns`)."""
        if self.plan_start_ns is None or self.trajectory is None:
            return None
        return self.trajectory.start_time + (np.asarray(t_ns, dtype=np.int64) - self.plan_start_ns) / 1e9

    # -- what the flight was ----------------------------------------------------------------------
    @property
    def mission(self) -> str:
        return self.metadata.get("mission") or self.path.stem

    @property
    def vehicle(self) -> str | None:
        """The vehicle model's name from the flight's ``vehicle model: NAME (...)`` event."""
        for e in self.events:
            if e.message.startswith("vehicle model: "):
                return e.message[len("vehicle model: ") :].split(" (", 1)[0].strip() or None
        return None

    @property
    def mode(self) -> str | None:
        if self.setpoints is None or not self.setpoints.modes:
            return None
        return "/".join(sorted(set(self.setpoints.modes)))

    @property
    def result(self) -> str:
        """``completed``, ``aborted: why`` (the flight's last word in ``/events``), ``plan only`` (no
        setpoints), or that the log does not say (a flight killed before it could)."""
        if self.setpoints is None:
            return "plan only"
        for e in reversed(self.events):
            if e.name == "gcs.fly":
                return "completed" if e.message == "flight completed" else f"aborted: {e.message}"
        return "no result in the log (unfinished?)"


def _to_frame(ned: FloatArray, frame: str) -> FloatArray:
    """NED vectors (n, 3) in the mission frame: ENU is x = east, y = north, z = up."""
    if frame != "enu" or ned.size == 0:
        return ned
    return np.column_stack([ned[:, 1], ned[:, 0], -ned[:, 2]])


def _array(rows: list[list[float]], width: int) -> FloatArray:
    return np.array(rows, dtype=float).reshape(-1, width)


@dataclass
class _Raw:
    """One file's records of interest, as read."""

    trajectory: dict[str, Any] | None = None
    setpoints: list[tuple[int, float, list[float], list[float], float, str]] = field(default_factory=list)
    # (vehicle time ms or None, log time, pos NED, vel NED, origin NED or None)
    telemetry: list[tuple[int | None, int, list[float], list[float], list[float] | None]] = field(
        default_factory=list
    )
    tracking: list[tuple[int, float, str]] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    truth: list[tuple[int, list[float], list[float], str]] = field(default_factory=list)
    # STAMPED_NOW messages heard by gcs (/mavlink/in: sysid, log ns, boot ms) and said by the vehicle
    heard: list[tuple[int, int, int]] = field(default_factory=list)
    thrust: list[tuple[int, int, float]] = field(default_factory=list)  # (sysid, boot ms, thrust)
    judged: list[tuple[int, list[float], str]] = field(default_factory=list)  # (boot ms, ref NED, phase)
    said: list[tuple[int, int]] = field(default_factory=list)  # (/sim/mavlink/out: log ns, boot ms)


def _read(path: Path) -> _Raw:
    raw = _Raw()
    last_lpn: tuple[int, int, list[float]] | None = None  # (sysid, boot ms, NED position) of the latest
    judged: tuple[list[float], str] | None = None  # the tracking error written for it: (error, phase)
    for rec in iter_records(path):
        schema, topic = rec.schema, rec.topic
        if schema == "gcs.MavlinkMessage":
            if topic not in ("/mavlink/in", "/sim/mavlink/out"):
                continue
            msg = rec.decoded()
            tb = msg["fields"].get("time_boot_ms")
            if not isinstance(tb, int):
                continue
            now = msg["name"] in STAMPED_NOW
            if topic == "/sim/mavlink/out":
                if now:
                    raw.said.append((rec.log_time_ns, tb))
                continue
            if now:
                raw.heard.append((int(msg["sysid"]), rec.log_time_ns, tb))
            f = msg["fields"]
            if msg["name"] == "LOCAL_POSITION_NED":
                last_lpn = (int(msg["sysid"]), tb, [float(f["x"]), float(f["y"]), float(f["z"])])
            elif msg["name"] == "ATTITUDE_TARGET":
                raw.thrust.append((int(msg["sysid"]), tb, float(f["thrust"])))
        elif schema == "gcs.Trajectory":
            if raw.trajectory is None:
                raw.trajectory = rec.decoded()
        elif schema == "gcs.Setpoint":
            d = rec.decoded()
            raw.setpoints.append((rec.log_time_ns, float(d["t_traj_s"]), d["pos_ned_m"], d["vel_ned_mps"],
                                  float(d["thrust_norm"]), str(d["mode"])))  # fmt: skip
        elif schema == "gcs.Telemetry":
            d = rec.decoded()
            pos = [float(x) for x in d["pos_ned_m"]]
            if last_lpn is not None:  # the report this telemetry was written for: read just before it
                origin = [r - p for r, p in zip(last_lpn[2], pos, strict=True)]
                raw.telemetry.append((last_lpn[1], rec.log_time_ns, pos, d["vel_ned_mps"], origin))
                if judged is not None:  # the judge's reference: the position less its error
                    ref = [p - e for p, e in zip(pos, judged[0], strict=True)]
                    raw.judged.append((last_lpn[1], ref, judged[1]))
                last_lpn, judged = None, None
            else:
                raw.telemetry.append((None, rec.log_time_ns, pos, d["vel_ned_mps"], None))
        elif schema == "gcs.TrackingError":
            d = rec.decoded()
            raw.tracking.append((rec.log_time_ns, float(d["norm_m"]), str(d.get("phase", ""))))
            judged = ([float(x) for x in d["pos_error_m"]], str(d.get("phase", "")))
        elif schema == "foxglove.Log" and topic == "/events":
            d = rec.decoded()
            raw.events.append(Event(rec.log_time_ns, int(d["level"]), str(d["name"]), str(d["message"])))
        elif schema == TRUTH_SCHEMA:
            d = rec.decoded()
            raw.truth.append((rec.log_time_ns, d["pos_m"], d["vel_mps"], str(d.get("frame", "ned"))))
    return raw


def _flight_epoch(raw: _Raw, sysid: int | None) -> int | None:
    """``E_f``: the least log time − boot time of what gcs heard from the vehicle."""
    c = [t - tb * _MS for s, t, tb in raw.heard if sysid is None or s == sysid]
    return min(c) if c else None


def _vehicle_epoch(raw: _Raw) -> int | None:
    """``E_v`` from the bounds every message the vehicle said puts on it (the module's documentation): at
    least the largest ``log time − boot time`` less 1 ms, at most the least plus a truth period less 1 ms;
    the upper bound when they leave a range (met in lockstep: an acknowledgement a period after a truth
    sample), the lower when they disagree."""
    if not raw.said:
        return None
    c = np.array([t - tb * _MS for t, tb in raw.said], dtype=np.int64)
    times = np.unique(np.array([t for t, *_ in raw.truth], dtype=np.int64))
    period = int(np.median(np.diff(times))) if times.size > 1 else _MS
    lower = int(c.max()) - _MS
    upper = int(c.min()) + period - _MS
    return max(lower, upper)


def _target(raw: _Raw) -> int | None:
    """The system gcs flew: the one whose reports became telemetry (the most ``/mavlink/in`` messages)."""
    counts = Counter(s for s, _, _ in raw.heard)
    return counts.most_common(1)[0][0] if counts else None


def sibling_vehicle_log(path: str | Path) -> Path | None:
    """``<stem>-vehicle.mcap`` beside a flight log, if it exists (and is not the file itself)."""
    p = Path(path)
    v = vehicle_log_path(p)
    return v if v.is_file() and v != p else None


def load_flight(path: str | Path, vehicle: str | Path | None = None) -> FlightSeries:
    """Read a flight (or plan) log, and the ground truth: from ``vehicle`` (a vehicle log) when given, else
    from the file itself when it has ``/sim/truth`` (a merged log), else from the sibling
    ``<stem>-vehicle.mcap`` when it exists. Raises :class:`LogError` for a file that cannot be read."""
    p = Path(path)
    if not p.is_file():
        raise LogError(f"{p}: no such file")
    vp = Path(vehicle) if vehicle is not None else None
    if vp is not None and not vp.is_file():
        raise LogError(f"{vp}: no such file")
    raw = _read(p)
    out = FlightSeries(path=p)
    try:  # the recorder's ("gcs"; a merged log has the vehicle's too: the one naming the mission first)
        found = [md for name, md in inspect(p).metadata if name == "gcs"]
        out.metadata = next((md for md in found if "mission" in md), found[0] if found else {})
    except LogError:
        out.metadata = {}
    if raw.trajectory is not None:
        out.trajectory = Trajectory.from_dict(raw.trajectory)
        out.frame = out.trajectory.frame
    frame = out.frame
    out.events = raw.events
    if raw.setpoints:
        rows = sorted(raw.setpoints, key=lambda r: r[0])
        out.setpoints = Setpoints(
            t_ns=np.array([r[0] for r in rows], dtype=np.int64),
            t_traj_s=np.array([r[1] for r in rows], dtype=float),
            pos=_to_frame(_array([r[2] for r in rows], 3), frame),
            vel=_to_frame(_array([r[3] for r in rows], 3), frame),
            thrust=np.array([r[4] for r in rows], dtype=float),
            modes=tuple(r[5] for r in rows),
        )
    if raw.tracking:
        out.tracking_t_ns = np.array([r[0] for r in raw.tracking], dtype=np.int64)
        out.tracking_m = np.array([r[1] for r in raw.tracking], dtype=float)
        out.tracking_phase = tuple(r[2] for r in raw.tracking)
    sysid = _target(raw)
    e_f = _flight_epoch(raw, sysid)
    sent = _sent_start(out)
    judged = _judged_start(raw, out.trajectory, frame, e_f, sent)
    out.plan_start_ns = judged if judged is not None else sent
    out.lead_ns = judged - sent if judged is not None and sent is not None else 0
    # gcs's telemetry at the vehicle time of its report; the mission origin from the same pairs
    origins: list[tuple[int, list[float]]] = []
    tel_t: list[int] = []
    for tb, t_log, _, _, origin in raw.telemetry:
        t = e_f + tb * _MS if (tb is not None and e_f is not None) else t_log
        tel_t.append(t)
        if origin is not None:
            origins.append((t, origin))
    if raw.telemetry:
        order = np.argsort(np.array(tel_t, dtype=np.int64), kind="stable")
        out.estimate = Samples(
            t_ns=np.array(tel_t, dtype=np.int64)[order],
            pos=_to_frame(_array([r[2] for r in raw.telemetry], 3)[order], frame),
            vel=_to_frame(_array([r[3] for r in raw.telemetry], 3)[order], frame),
        )
    if raw.thrust and e_f is not None:
        rows_t = sorted((e_f + tb * _MS, th) for s, tb, th in raw.thrust if s == sysid)
        out.reported_thrust_t_ns = np.array([r[0] for r in rows_t], dtype=np.int64)
        out.reported_thrust = np.array([r[1] for r in rows_t], dtype=float)
    # the ground truth: which file, then on the flight's clock, from the mission origin
    vraw: _Raw | None = None
    if vp is not None:
        vraw, out.vehicle_path = _read(vp), vp
    elif raw.truth:
        vraw, out.vehicle_path = raw, p
    elif (sib := sibling_vehicle_log(p)) is not None:
        vraw, out.vehicle_path = _read(sib), sib
    if vraw is not None and vraw.truth:
        e_v = _vehicle_epoch(vraw)
        if e_f is not None and e_v is not None:
            out.truth_offset_ns = e_f - e_v
        else:
            out.truth_offset_ns = 0
            out.notes.append("truth placed by its log times (no vehicle MAVLink in both logs to align them)")
        out.truth = _truth(vraw, out.truth_offset_ns, origins, frame)
        if not origins:
            out.notes.append("truth from the vehicle's origin (the mission origin is not in the log)")
    elif out.vehicle_path is not None:
        out.notes.append(f"{out.vehicle_path.name}: no ground truth ({TRUTH_SCHEMA}) in it")
    return out


def _sent_start(flight: FlightSeries) -> int | None:
    """When (flight clock) the setpoint for the plan's start time was sent, from the trajectory phase's
    setpoints (trajectory time strictly inside the plan's span; a transfer to the start has its own
    trajectory time from 0, a final hold the plan's end): the last such setpoint's time less its trajectory
    time. None without a plan or such setpoints."""
    traj, sp = flight.trajectory, flight.setpoints
    if traj is None or sp is None:
        return None
    inside = np.flatnonzero((sp.t_traj_s > traj.start_time + 1e-9) & (sp.t_traj_s < traj.end_time - 1e-9))
    if inside.size == 0:
        return None
    j = int(inside[-1])
    return int(sp.t_ns[j]) - round((float(sp.t_traj_s[j]) - traj.start_time) * 1e9)


def _judged_start(
    raw: _Raw, traj: Trajectory | None, frame: str, e_f: int | None, sent: int | None
) -> int | None:
    """When (flight clock) the plan's start time applies on the vehicle, as gcs judged the flight: each
    ``/tracking_error`` of the trajectory phase is the reported position less the plan at the report's
    vehicle time less that start; the plan time of each reference is solved for (Newton's method along the
    plan from the sent start), and the start is the median of report time less plan time. None when the
    log has no such errors (or the plan does not move)."""
    rows = [(tb, ref) for tb, ref, phase in raw.judged if phase == "trajectory"]
    if traj is None or e_f is None or sent is None or not rows:
        return None
    t_v = e_f + np.array([r[0] for r in rows], dtype=np.int64) * _MS
    ref = _to_frame(_array([r[1] for r in rows], 3), frame)
    t = traj.start_time + (t_v - sent) / 1e9
    ok = np.zeros(t.size, dtype=bool)
    for _ in range(6):
        t = np.clip(t, traj.start_time, traj.end_time)
        p, v = traj.position(t), traj.position(t, 1)
        vv = np.sum(v * v, axis=1)
        ok = vv > 0.01  # moving at 0.1 m/s at least: its time is well defined
        t[ok] += np.sum((ref - p) * v, axis=1)[ok] / vv[ok]
    inside = (t > traj.start_time) & (t < traj.end_time)
    good = ok & inside & (np.linalg.norm(traj.position(np.clip(t, traj.start_time, traj.end_time)) - ref,
                                         axis=1) < 1e-6)  # fmt: skip
    if not good.any():
        return None
    return int(np.median(t_v[good] - np.round((t[good] - traj.start_time) * 1e9).astype(np.int64)))


def _truth(raw: _Raw, offset_ns: int, origins: list[tuple[int, list[float]]], frame: str) -> Samples:
    rows = sorted(raw.truth, key=lambda r: r[0])
    t = np.array([r[0] for r in rows], dtype=np.int64) + offset_ns
    pos = _array([r[1] for r in rows], 3)
    vel = _array([r[2] for r in rows], 3)
    enu = np.array([r[3] == "enu" for r in rows])
    if enu.any():  # a truth in ENU: back to NED first
        pos[enu] = pos[enu][:, [1, 0, 2]] * [1, 1, -1]
        vel[enu] = vel[enu][:, [1, 0, 2]] * [1, 1, -1]
    if origins:
        ot = np.array([o[0] for o in origins], dtype=np.int64)
        ov = _array([o[1] for o in origins], 3)
        k = np.clip(np.searchsorted(ot, t, side="right") - 1, 0, len(ot) - 1)  # the origin then
        pos = pos - ov[k]
    return Samples(t, _to_frame(pos, frame), _to_frame(vel, frame))


def moving_rate(t_ns: npt.ArrayLike, window_s: float = 1.0) -> tuple[IntArray, FloatArray]:
    """Rate (Hz) of events at times ``t_ns``: how many fell in the ``window_s`` ending at each event (the
    window half open, (t − w, t]) over ``window_s``; from the first full window on."""
    t = np.sort(np.asarray(t_ns, dtype=np.int64))
    if t.size == 0:
        return t, np.zeros(0)
    w = round(window_s * 1e9)
    at = t[t >= t[0] + w]
    counts = np.searchsorted(t, at, side="right") - np.searchsorted(t, at - w, side="right")
    return at, counts / window_s
