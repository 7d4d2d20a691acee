"""Telemetry streams: asking the vehicle for the messages a flight needs, and checking the rates that arrive.

ArduPilot streams nothing but HEARTBEAT until a ground station asks (its stream-rate parameters, ``MAV1_*``
in 4.7 and ``SR0_*`` before, are 0 by default); PX4 streams a fixed set per link mode. So gcs asks for every
message it uses with MAV_CMD_SET_MESSAGE_INTERVAL (its interval in µs in param 2), falls back to the older
REQUEST_DATA_STREAM groups where the command is refused, measures the rate of each message over a sliding
window of our clock, and asks again when a needed one falls short (a reconnected link, a vehicle rebooted,
a MAVProxy in between with its own 4 Hz streams). Rates are in the flight clock's seconds (a SITL's speed-up
counted in), so they compare with the vehicle's own time.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.link import mav, messages
from gcs.link.errors import CommandRejected, LinkTimeout

if TYPE_CHECKING:
    from gcs.link.session import MavlinkSession

RATE_WINDOW_S = 2.0  # arrivals counted over the last 2 s
REQUEST_AGAIN_S = 1.0  # a short stream is asked for again at most this often


@dataclass(frozen=True)
class Stream:
    """A message the flight asks for: at ``request_hz``; ``min_hz`` > 0 when the flight cannot fly below it
    (0: informative, used when it comes)."""

    name: str
    msg_id: int
    request_hz: float
    min_hz: float = 0.0
    # REQUEST_DATA_STREAM group that carries it on ArduPilot (the fallback), or None
    data_stream: int | None = None


def flight_streams(*, attitude_target: bool = False, ardupilot: bool = False) -> tuple[Stream, ...]:
    """What a flight uses. The outer loop needs the position at 20 Hz or better (at 4 Hz, MAVProxy's
    default, a 2.4 m/s flight peaked at 0.43 m of error); 50 Hz is asked for."""
    m = mavlink
    ds = m.MAV_DATA_STREAM_POSITION, m.MAV_DATA_STREAM_EXTRA1, m.MAV_DATA_STREAM_EXTENDED_STATUS
    streams = [
        Stream("LOCAL_POSITION_NED", m.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50.0, 20.0, ds[0]),
        Stream("ATTITUDE_QUATERNION", m.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, 50.0, 0.0, ds[1]),
        Stream("ATTITUDE", m.MAVLINK_MSG_ID_ATTITUDE, 10.0, 0.0, ds[1]),
        Stream("GLOBAL_POSITION_INT", m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 5.0, 0.0, ds[0]),
        Stream("SYS_STATUS", m.MAVLINK_MSG_ID_SYS_STATUS, 2.0, 0.0, ds[2]),
        Stream("GPS_RAW_INT", m.MAVLINK_MSG_ID_GPS_RAW_INT, 2.0, 0.0, ds[2]),
        Stream("EXTENDED_SYS_STATE", m.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 2.0, 0.0, ds[2]),
        Stream("HOME_POSITION", m.MAVLINK_MSG_ID_HOME_POSITION, 0.5, 0.0, None),
    ]
    if ardupilot:
        extra3 = m.MAV_DATA_STREAM_EXTRA3  # where ArduCopter sends it
        streams.append(Stream("EKF_STATUS_REPORT", m.MAVLINK_MSG_ID_EKF_STATUS_REPORT, 2.0, 0.0, extra3))
    else:
        streams.append(Stream("ESTIMATOR_STATUS", m.MAVLINK_MSG_ID_ESTIMATOR_STATUS, 2.0, 0.0, None))
    if attitude_target:
        streams.append(Stream("ATTITUDE_TARGET", m.MAVLINK_MSG_ID_ATTITUDE_TARGET, 20.0, 0.0, None))
    return tuple(streams)


class StreamMonitor:
    """Arrival times of the vehicle's messages (``observe``), their rates, and the requests for them."""

    def __init__(self, streams: tuple[Stream, ...], now: Callable[[], float]) -> None:
        self.streams = streams
        self.now = now
        self._arrivals: dict[str, deque[float]] = {s.name: deque(maxlen=400) for s in streams}
        self._asked_s: dict[str, float] = {}
        self.requests = 0  # SET_MESSAGE_INTERVAL commands sent (every stream, every time)
        self.refused: dict[str, int] = {}  # name → the MAV_RESULT of a refused interval request

    def observe(self, name: str) -> None:
        q = self._arrivals.get(name)
        if q is not None:
            q.append(self.now())

    def seen(self, name: str) -> bool:
        """Whether the message ever arrived (ArduPilot sends no LOCAL_POSITION_NED before its EKF has an
        origin, whatever is asked: that is readiness, not a rate)."""
        return bool(self._arrivals.get(name))

    def rate_hz(self, name: str) -> float:
        """Messages per second over the last ``RATE_WINDOW_S`` (0 when fewer than two arrived)."""
        q = self._arrivals.get(name)
        if not q:
            return 0.0
        now = self.now()
        recent = [t for t in q if now - t <= RATE_WINDOW_S]
        if len(recent) < 2:
            return 0.0
        span = max(now - recent[0], recent[-1] - recent[0])
        return (len(recent) - 1) / span if span > 0 else 0.0

    def short(self) -> list[Stream]:
        """The needed streams arriving below their minimum rate."""
        return [s for s in self.streams if s.min_hz > 0 and self.rate_hz(s.name) < s.min_hz]

    def rates(self) -> dict[str, float]:
        return {s.name: round(self.rate_hz(s.name), 1) for s in self.streams}

    def interval_commands(self, which: list[Stream] | None = None) -> list[tuple[str, tuple[float, ...]]]:
        """(name, COMMAND_LONG params) of SET_MESSAGE_INTERVAL for ``which`` (default: all), noted as
        asked."""
        out: list[tuple[str, tuple[float, ...]]] = []
        now = self.now()
        for s in self.streams if which is None else which:
            self._asked_s[s.name] = now
            out.append((s.name, (float(s.msg_id), 1e6 / s.request_hz, 0.0, 0.0, 0.0, 0.0, 0.0)))
        self.requests += len(out)
        return out

    def due_again(self) -> list[Stream]:
        """Needed streams that are short and were not asked for in the last ``REQUEST_AGAIN_S``."""
        now = self.now()
        return [s for s in self.short() if now - self._asked_s.get(s.name, -1e18) >= REQUEST_AGAIN_S]

    def data_stream_requests(self) -> list[tuple[int, int]]:
        """(stream id, rate Hz) of REQUEST_DATA_STREAM for the streams whose interval request was refused."""
        groups: dict[int, float] = {}
        for s in self.streams:
            if s.name in self.refused and s.data_stream is not None:
                groups[s.data_stream] = max(groups.get(s.data_stream, 0.0), s.request_hz)
        return [(g, max(1, round(hz))) for g, hz in sorted(groups.items())]


def request_streams(session: MavlinkSession, monitor: StreamMonitor, *, data_streams: bool) -> None:
    """SET_MESSAGE_INTERVAL for every stream of ``monitor`` (each waiting briefly for its ACK; a refusal or
    silence is noted in ``monitor.refused``), then — ``data_streams``, ArduPilot — REQUEST_DATA_STREAM for
    the groups of those refused. An unanswered request is not fatal: the rates that arrive are what counts."""
    for name, params in monitor.interval_commands():
        try:
            session.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, *params, retries=1, timeout_s=0.3,
                            name=f"SET_MESSAGE_INTERVAL {name}")  # fmt: skip
        except CommandRejected as exc:
            monitor.refused[name] = exc.result
        except LinkTimeout:
            monitor.refused[name] = -1
    v = session.vehicle
    assert v is not None
    if data_streams:
        for stream_id, hz in monitor.data_stream_requests():
            session.send(messages.request_data_stream(v.sysid, v.compid, stream_id, hz))


def ask_again(
    session: MavlinkSession, monitor: StreamMonitor, due: list[Stream], *, data_streams: bool
) -> None:
    """Ask again for streams that fell short, without waiting for an answer (the flight may be streaming):
    SET_MESSAGE_INTERVAL, or REQUEST_DATA_STREAM for its group where the interval was refused and
    ``data_streams`` (ArduPilot's fallback is fire-and-forget: a lost request or a rebooted vehicle would
    otherwise never recover)."""
    v = session.vehicle
    assert v is not None
    by_name = {st.name: st for st in due}
    for name, params in monitor.interval_commands(due):
        st = by_name[name]
        if name in monitor.refused and data_streams and st.data_stream is not None:
            hz = max(1, round(st.request_hz))
            session.send(messages.request_data_stream(v.sysid, v.compid, st.data_stream, hz))
        else:
            session.send_command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, *params)
